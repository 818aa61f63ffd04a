//! The AcoustoBots digital twin: the world (map, field φ, coverage Ψ), scenarios, planning,
//! the multi-rate loop and its nodes, telemetry and the `acoustobots` command line.

pub mod cli;
pub mod figure;
pub mod levitation;
pub mod mapper;
pub mod planner;
pub mod policy_node;
#[cfg(feature = "rerun")]
pub mod rerun_log;
pub mod safety_supervisor;
pub mod scenario;
pub mod stress;
pub mod telemetry_logger;
pub mod twin;
