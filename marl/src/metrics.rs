//! Per-episode training metrics: the rows of metrics.csv, written by the trainer and read by
//! the curves and by `--resume`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::gridworld::EpisodeMetrics;
use crate::MarlError;

/// The per-episode row of metrics.csv.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    pub seed: u64,
    pub episode: u64,
    pub total_reward: f32,
    pub success: u8,
    pub steps: u32,
    pub collisions: u32,
    pub mean_distance: f32,
}

impl EpisodeRow {
    pub fn new(seed: u64, episode: u64, m: &EpisodeMetrics) -> Self {
        Self {
            seed,
            episode,
            total_reward: m.total_reward,
            success: u8::from(m.success),
            steps: m.steps,
            collisions: m.collisions,
            mean_distance: m.mean_distance,
        }
    }
}

/// Reads a metrics.csv back.
pub fn read_rows(path: &Path) -> Result<Vec<EpisodeRow>, MarlError> {
    let file = userfile::open(path, 1 << 30)
        .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))?;
    csv::Reader::from_reader(file)
        .deserialize()
        .enumerate()
        .map(|(k, r)| {
            r.map_err(|e| MarlError::Io(format!("{}: row {}: {e}", path.display(), k + 2)))
        })
        .collect()
}
