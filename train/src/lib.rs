//! Training the paper's navigation policy: MADDPG with tch on the grid world (maddpg), one
//! seed's run with its checkpoints (trainer), the training file (config), several seeds side by
//! side with a progress bar (seeds) and the learning curves (curves).

pub mod config;
pub mod maddpg;
pub mod seeds;
pub mod trainer;

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Io(String),
    #[error("cannot resume: {0}")]
    Resume(String),
    #[error("training diverged: {0}")]
    Diverged(String),
    #[error(transparent)]
    Marl(#[from] marl::MarlError),
}
