//! The learned policy's world: the multi-agent grid world the paper trains MADDPG in
//! (gridworld, with its map in grid and the observation builder it shares with the robots),
//! episode replays for checking against other implementations (replay), the trained actor in
//! plain Rust (actor), and grid paths turned into robot waypoints (waypoints).

pub mod actor;
pub mod evaluate;
pub mod floor;
pub mod grid;
pub mod gridworld;
pub mod metrics;
pub mod observation;
pub mod replay;
pub mod waypoints;

pub use grid::{Cell, GridMap};
pub use gridworld::{Batch, EnvConfig, EpisodeMetrics, GridWorld, RewardWeights, Step};

/// Errors of this crate: maps, settings, weights and replay files.
#[derive(Debug, thiserror::Error)]
pub enum MarlError {
    #[error("grid map: {0}")]
    Map(String),
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Io(String),
}
