//! The application: the `acoustobots` command line, stress sweeps, figures and Rerun logging,
//! over the crates that hold the rest (each re-exported here under its old module name):
//! `world` (mapper, planner), `scenario`, `runtime` (the one loop and what it runs with).

pub mod cli;
pub mod figure;
pub mod lab_links;
pub mod mcap_log;
pub mod policy_figures;
#[cfg(feature = "rerun")]
pub mod policy_rerun;
#[cfg(feature = "rerun")]
pub mod rerun_log;
pub mod shard;
pub mod stress;

pub use ::scenario;
pub use runtime::{
    board, events, levitation, policy_node, recovery, referee, run_loop, safety_supervisor,
    sim_board, telemetry_logger, twin,
};
pub use world::{mapper, planner};
