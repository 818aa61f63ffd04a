//! The greedy policy over fixed seeds, as the paper's table reports it: success rate, mean
//! reward, steps and collisions, with every episode's cells for the trajectory figure.

use std::sync::Arc;

use serde::Serialize;

use crate::actor::Actor;
use crate::grid::{Cell, GridMap};
use crate::gridworld::{EnvConfig, EpisodeMetrics, GridWorld};
use crate::MarlError;

/// One greedy episode.
#[derive(Debug, Clone, Serialize)]
pub struct EvalEpisode {
    pub seed: u64,
    pub metrics: EpisodeMetrics,
    pub goal: Cell,
    /// Each agent's cells, the start first.
    pub paths: Vec<Vec<Cell>>,
}

/// The table's figures over the episodes.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct EvalSummary {
    pub episodes: usize,
    pub success_rate: f64,
    pub mean_reward: f64,
    pub std_reward: f64,
    pub mean_steps: f64,
    pub mean_collisions: f64,
}

/// Runs `count` greedy episodes; episode k is reset with seed `first_seed + k`.
pub fn greedy_episodes(
    map: Arc<GridMap>,
    cfg: EnvConfig,
    actors: &mut [Actor],
    first_seed: u64,
    count: usize,
) -> Result<Vec<EvalEpisode>, MarlError> {
    let mut env = GridWorld::new(map, cfg)?;
    let (n, dim) = (env.agents(), env.obs_dim());
    if actors.len() != n {
        return Err(MarlError::Config(format!(
            "{} actors for {n} agents",
            actors.len()
        )));
    }
    if let Some((i, a)) = actors
        .iter()
        .enumerate()
        .find(|(_, a)| a.inputs() != dim || a.outputs() != crate::gridworld::N_ACTIONS)
    {
        return Err(MarlError::Config(format!(
            "actor {i} maps {} inputs to {} actions; this grid world has {dim}-value observations and 9 actions",
            a.inputs(),
            a.outputs()
        )));
    }
    let mut actions = vec![0u8; n];
    let mut out = Vec::with_capacity(count);
    for k in 0..count as u64 {
        let seed = first_seed.wrapping_add(k);
        env.reset(Some(seed))?;
        let mut paths: Vec<Vec<Cell>> = env.positions().iter().map(|&p| vec![p]).collect();
        loop {
            for (i, a) in actions.iter_mut().enumerate() {
                *a = actors[i].act(&env.observations()[i * dim..(i + 1) * dim]) as u8;
            }
            let finished = env.step(&actions)?.finished();
            for (path, &p) in paths.iter_mut().zip(env.positions()) {
                path.push(p);
            }
            if finished {
                break;
            }
        }
        out.push(EvalEpisode {
            seed,
            metrics: *env.metrics(),
            goal: env.goal(),
            paths,
        });
    }
    Ok(out)
}

/// Means over the episodes (the reward's standard deviation is the population one).
pub fn summarise(episodes: &[EvalEpisode]) -> EvalSummary {
    let n = episodes.len().max(1) as f64;
    let mean = |f: &dyn Fn(&EpisodeMetrics) -> f64| {
        episodes.iter().map(|e| f(&e.metrics)).sum::<f64>() / n
    };
    let mean_reward = mean(&|m| m.total_reward as f64);
    let var = mean(&|m| (m.total_reward as f64 - mean_reward).powi(2));
    EvalSummary {
        episodes: episodes.len(),
        success_rate: mean(&|m| f64::from(u8::from(m.success))),
        mean_reward,
        std_reward: var.sqrt(),
        mean_steps: mean(&|m| m.steps as f64),
        mean_collisions: mean(&|m| m.collisions as f64),
    }
}
