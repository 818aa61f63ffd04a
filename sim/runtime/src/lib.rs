//! The runtime: the one run loop ([`run_loop`]) as named stages over the [`robots::Fleet`],
//! [`board::Board`] and [`policy_node::Policy`] traits, and what it runs with — the display
//! levels and the simulated board (levitation, sim_board), the safety supervisor, the referee,
//! typed events and telemetry — plus the twin that assembles a simulated run from a scenario.

pub mod board;
pub mod events;
pub mod lab_connector;
pub mod lab_run;
pub mod learned_policy;
pub mod levitation;
pub mod policy_node;
pub mod recovery;
pub mod referee;
pub mod run_loop;
pub mod safety_supervisor;
pub mod sim_board;
pub mod telemetry_logger;
pub mod trap_cache;
pub mod twin;
