//! The training file (TOML): the map, the environment, MADDPG's settings and the run's length.
//! Every key has a default (the paper's); unknown keys are errors that name their line.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use marl::gridworld::EnvConfig;
use marl::replay::MapSpec;
use marl::GridMap;

use crate::maddpg::MaddpgConfig;
use crate::TrainError;

/// Largest training file read.
pub const MAX_TRAIN_FILE_BYTES: u64 = 1 << 20;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainFile {
    /// `paper-40x40`, `uk`, or a text map's path (relative to the training file).
    pub map: MapSpec,
    /// Spawn candidates for a text map ([x, y] cells); the named maps bring their own.
    pub candidates: Vec<[i32; 2]>,
    /// Episodes per seed.
    pub episodes: u64,
    /// Seeds 0..seeds are trained.
    pub seeds: u64,
    /// A checkpoint every this many episodes (and at the end).
    pub checkpoint_every: u64,
    pub env: EnvConfig,
    pub maddpg: MaddpgConfig,
    /// The folder the text map is relative to (the training file's).
    #[serde(skip)]
    pub base: PathBuf,
}

impl Default for TrainFile {
    fn default() -> Self {
        Self {
            map: MapSpec::Paper,
            candidates: Vec::new(),
            episodes: 20_000,
            seeds: 5,
            checkpoint_every: 1000,
            env: EnvConfig::default(),
            maddpg: MaddpgConfig::default(),
            base: PathBuf::from("."),
        }
    }
}

impl TrainFile {
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let text = userfile::read_text(path, MAX_TRAIN_FILE_BYTES)
            .map_err(|e| TrainError::Io(format!("{}: {e}", path.display())))?;
        let mut file = Self::from_str(&text, &path.display().to_string())?;
        file.base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(file)
    }

    /// Parses a training file's text; `name` is used in errors.
    pub fn from_str(text: &str, name: &str) -> Result<Self, TrainError> {
        let file: Self = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| userfile::line_of(text, s.start));
            let at = line.map_or(String::new(), |l| format!(":{l}"));
            TrainError::Config(format!("{name}{at}: {}", e.message()))
        })?;
        file.check()
            .map_err(|m| TrainError::Config(format!("{name}: {m}")))?;
        Ok(file)
    }

    fn check(&self) -> Result<(), String> {
        let m = &self.maddpg;
        let checks: [(bool, &str); 12] = [
            (
                (1..=10_000_000).contains(&self.episodes),
                "episodes: expected 1..=10000000",
            ),
            ((1..=1000).contains(&self.seeds), "seeds: expected 1..=1000"),
            (self.checkpoint_every >= 1, "checkpoint_every: expected ≥ 1"),
            (
                (1..=65_536).contains(&m.batch),
                "maddpg.batch: expected 1..=65536",
            ),
            (
                (1..=10_000_000).contains(&m.buffer),
                "maddpg.buffer: expected 1..=10000000",
            ),
            (m.update_every >= 1, "maddpg.update_every: expected ≥ 1"),
            (
                (0.0..=1.0).contains(&m.gamma),
                "maddpg.gamma: expected [0, 1]",
            ),
            ((0.0..=1.0).contains(&m.tau), "maddpg.tau: expected [0, 1]"),
            (
                m.actor_lr > 0.0 && m.actor_lr < 1.0 && m.critic_lr > 0.0 && m.critic_lr < 1.0,
                "maddpg.actor_lr and critic_lr: expected (0, 1)",
            ),
            (
                (1..=4096).contains(&m.hidden),
                "maddpg.hidden: expected 1..=4096",
            ),
            (
                m.grad_clip > 0.0 && m.logit_penalty >= 0.0 && m.logit_penalty.is_finite(),
                "maddpg.grad_clip > 0 and logit_penalty ≥ 0",
            ),
            (
                m.temperature > 0.0 && m.temperature.is_finite(),
                "maddpg.temperature: expected > 0",
            ),
        ];
        match checks.iter().find(|(ok, _)| !ok) {
            Some((_, msg)) => Err((*msg).to_string()),
            None => Ok(()),
        }
    }

    /// The map, with the candidates of the training file for a text map.
    pub fn grid_map(&self) -> Result<GridMap, TrainError> {
        let map = self.map.load(&self.base).map_err(TrainError::Marl)?;
        match self.map {
            MapSpec::Text(_) => Ok(map.with_candidates(self.candidates.clone())?),
            _ => Ok(map),
        }
    }

    /// The settings that make a run what it is (a resume must match them); the run's length
    /// and checkpoint spacing may change between resumes.
    pub fn fingerprint(&self) -> String {
        let core = Self {
            episodes: 0,
            seeds: 0,
            checkpoint_every: 0,
            base: PathBuf::new(),
            ..self.clone()
        };
        toml::to_string(&core).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_training_files_hold_the_defaults_they_say() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let paper = TrainFile::load(&root.join("training/paper-40x40.toml")).unwrap();
        assert_eq!(paper.fingerprint(), TrainFile::default().fingerprint());
        assert_eq!((paper.episodes, paper.seeds), (20_000, 5));
        let uk = TrainFile::load(&root.join("training/uk.toml")).unwrap();
        assert_eq!(uk.map, MapSpec::Uk);
        assert_eq!(uk.maddpg, MaddpgConfig::default());
    }

    #[test]
    fn unknown_keys_and_bad_values_name_their_line() {
        let e = TrainFile::from_str("episodes = 10\n[maddpg]\nbatsh = 64\n", "t.toml").unwrap_err();
        assert!(
            e.to_string().starts_with("t.toml:3:") && e.to_string().contains("batsh"),
            "{e}"
        );
        let e = TrainFile::from_str("[maddpg]\ngamma = 1.5\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("maddpg.gamma"), "{e}");
        let e = TrainFile::from_str("map = 3\n", "t.toml").unwrap_err();
        assert!(e.to_string().starts_with("t.toml:1:"), "{e}");
    }
}
