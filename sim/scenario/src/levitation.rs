//! What decides a robot's levitation, resolved from the scenario: board, medium, bead, levels,
//! the height mapping and the controller's settings.

use acoustics::bead::BeadConfig;
use acoustics::{Acoustic, Board, ControllerConfig, Particle};
use serde::{Deserialize, Serialize};

/// How φ ∈ [0, 1] picks a height level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeightMapping {
    /// Level k of n when φ ∈ [(k−1)/n, k/n).
    #[default]
    Linear,
    /// Equal shares of the land cells per level (φ's quantiles over land).
    Quantile,
}

/// Which heights the display's levels stand for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LevelHeights {
    /// The paper's scale: level k of n at 1 + 9(k−1)/(n−1) cm on every board, so a height means
    /// the same value whichever board shows it; a level the board cannot hold shows the nearest
    /// one it can (and the run says so).
    #[default]
    Paper,
    /// The levels spread evenly over the part of 1–10 cm this board and bead can hold: every
    /// level a distinct height, at the cost of a scale that differs between boards.
    Holdable,
}

/// Everything that decides a robot's levitation, resolved from the scenario.
#[derive(Debug, Clone)]
pub struct LevitationSpec {
    pub board: Board,
    pub board_name: String,
    pub model: Acoustic,
    pub particle: Particle,
    pub bead_name: String,
    /// Board surface height above the floor (m).
    pub mount_height: f64,
    pub levels: usize,
    pub mapping: HeightMapping,
    pub level_heights: LevelHeights,
    /// Pin every robot to the level nearest this height (m), whatever φ says.
    pub fixed_height: Option<f64>,
    /// Boards within this (m) add their fields in full, fading out by 1.5× the range.
    pub neighbour_range: f64,
    pub controller: ControllerConfig,
    /// σ of the simulated board's bead-height sensor (m).
    pub height_noise: f64,
    /// Bead settings; its `dt` is replaced by the step chosen for the run.
    pub bead: BeadConfig,
    /// The scenario's largest bead step (s); `None`: chosen from the stiffest trap.
    pub bead_dt: Option<f64>,
}
