//! The `acoustobots` subcommands (the binary in main.rs only parses and dispatches).

pub mod acoustics_cmds;
pub mod evaluate_cmd;
pub mod map_cmd;
pub mod run_cmd;
pub mod stress_cmd;
