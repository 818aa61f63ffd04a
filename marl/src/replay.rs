//! Episode replays, so that the grid world can be checked against any other implementation:
//! a JSON file names the map, the goal, the starts and every step's actions; the output gives
//! every step's rewards, terminations, truncations and observations, ending with the episode.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::grid::{Cell, GridMap};
use crate::gridworld::{EnvConfig, GridWorld};
use crate::MarlError;

/// Largest replay file read (a 100-step episode of 16 agents is a few kB).
pub const MAX_REPLAY_BYTES: u64 = 16 << 20;
/// Largest text map read.
pub const MAX_MAP_BYTES: u64 = 1 << 20;

/// Which map: `paper-40x40`, `uk`, or the path of a text map (relative to the replay file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum MapSpec {
    Paper,
    Uk,
    Text(PathBuf),
}

impl From<String> for MapSpec {
    fn from(s: String) -> Self {
        match s.as_str() {
            "paper-40x40" => Self::Paper,
            "uk" => Self::Uk,
            _ => Self::Text(PathBuf::from(s)),
        }
    }
}

impl From<MapSpec> for String {
    fn from(m: MapSpec) -> Self {
        match m {
            MapSpec::Paper => "paper-40x40".into(),
            MapSpec::Uk => "uk".into(),
            MapSpec::Text(p) => p.display().to_string(),
        }
    }
}

impl MapSpec {
    /// The map, a text map's path taken relative to `base` (the folder of the file naming it).
    /// A text map has no candidates (replays name their cells).
    pub fn load(&self, base: &Path) -> Result<GridMap, MarlError> {
        match self {
            Self::Paper => Ok(GridMap::paper()),
            Self::Uk => Ok(crate::floor::uk()?.0),
            Self::Text(p) => {
                let path = base.join(p);
                let text = userfile::read_text(&path, MAX_MAP_BYTES)
                    .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))?;
                GridMap::from_text(&text, Vec::new())
                    .map_err(|e| MarlError::Map(format!("{}: {e}", path.display())))
            }
        }
    }
}

/// A replay file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Replay {
    pub map: MapSpec,
    pub goal: Cell,
    pub starts: Vec<Cell>,
    pub actions: Vec<Vec<u8>>,
}

/// One step of a replay's output.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayStep {
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub observations: Vec<Vec<f32>>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayOutput {
    pub steps: Vec<ReplayStep>,
}

impl Replay {
    /// Reads a replay file; errors name the file, line and column.
    pub fn load(path: &Path) -> Result<(Self, GridMap), MarlError> {
        let text = userfile::read_text(path, MAX_REPLAY_BYTES)
            .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))?;
        let replay: Self = serde_json::from_str(&text)
            .map_err(|e| MarlError::Io(format!("{}: {e}", path.display())))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let map = replay.map.load(base)?;
        Ok((replay, map))
    }

    /// Plays the actions from the given cells with the paper's settings (as many agents as
    /// starts), one output step per joint action, stopping when the episode ends; actions after
    /// the end are an error, so that a mismatch is not hidden.
    pub fn run(&self, map: GridMap) -> Result<ReplayOutput, MarlError> {
        let cfg = EnvConfig {
            agents: self.starts.len(),
            ..EnvConfig::default()
        };
        let mut env = GridWorld::new(Arc::new(map), cfg)?;
        env.reset_to(self.goal, &self.starts)?;
        let dim = env.obs_dim();
        let mut steps = Vec::with_capacity(self.actions.len());
        for (t, actions) in self.actions.iter().enumerate() {
            let s = env
                .step(actions)
                .map_err(|e| MarlError::Config(format!("actions[{t}]: {e}")))?;
            steps.push(ReplayStep {
                rewards: s.rewards.to_vec(),
                terminated: s.terminated.to_vec(),
                truncated: s.truncated.to_vec(),
                observations: s.observations.chunks(dim).map(<[f32]>::to_vec).collect(),
            });
            if s.finished() && t + 1 < self.actions.len() {
                return Err(MarlError::Config(format!(
                    "actions[{}]: the episode ended at step {} ({} joint actions given)",
                    t + 1,
                    t + 1,
                    self.actions.len()
                )));
            }
        }
        Ok(ReplayOutput { steps })
    }
}
