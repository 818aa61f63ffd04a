//! The multi-agent grid world with the PettingZoo parallel-API shape: `reset` gives every
//! agent's observation, `step` takes every agent's action and gives observations, rewards,
//! terminations, truncations and infos. The rules are ../shared/docs/marl.md's, in its order.
//!
//! Nothing is allocated per step: every per-agent buffer is sized at construction and a step
//! returns views into them.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::grid::{Cell, GridMap};
use crate::observation::{observation_dim, observe};
use crate::MarlError;

/// The nine actions as (dx, dy) added to (x, y); 8 is "stay".
pub const MOVES: [Cell; 9] = [
    [-1, 0],
    [1, 0],
    [0, -1],
    [0, 1],
    [-1, -1],
    [-1, 1],
    [1, -1],
    [1, 1],
    [0, 0],
];
pub const N_ACTIONS: usize = MOVES.len();

/// The reward's weights, the paper's values by default (marl.md, "Reward per agent and step").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// Obstacle proximity: below this distance (cells) the penalty ramps in.
    pub obstacle_radius: f32,
    /// Obstacle proximity: the penalty on an obstacle's edge, −w·(1 − d/radius).
    pub obstacle_penalty: f32,
    /// An agent is done when its distance to the goal falls below this (cells).
    pub goal_radius: f32,
    pub goal_reward: f32,
    /// Per cell of progress towards the goal.
    pub progress: f32,
    pub step_cost: f32,
    /// More when the agent did not move.
    pub idle_cost: f32,
    /// To both agents of a pair on the same cell.
    pub collision: f32,
    /// To each agent once all are done.
    pub team_bonus: f32,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            obstacle_radius: 2.0,
            obstacle_penalty: 0.5,
            goal_radius: 1.5,
            goal_reward: 20.0,
            progress: 2.0,
            step_cost: 0.02,
            idle_cost: 0.05,
            collision: 2.0,
            team_bonus: 10.0,
        }
    }
}

/// The environment's settings, the paper's by default.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub agents: usize,
    /// Truncation after this many steps.
    pub max_steps: u32,
    /// The obstacle patch is (2r + 1)² cells around the agent.
    pub view_radius: usize,
    pub rewards: RewardWeights,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            agents: 2,
            max_steps: 100,
            view_radius: 3,
            rewards: RewardWeights::default(),
        }
    }
}

/// Most agents a grid world takes (the critic's input grows with the square of it).
pub const MAX_AGENTS: usize = 16;

/// An episode's figures (marl.md's episode metrics).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct EpisodeMetrics {
    /// Sum over agents and steps.
    pub total_reward: f32,
    /// Every agent reached the goal.
    pub success: bool,
    pub steps: u32,
    /// Same-cell events, once per pair and step.
    pub collisions: u32,
    /// Mean over agents of the distance (cells) to the goal, at the end.
    pub mean_distance: f32,
}

/// What one step gives back, per agent (views into the environment's own buffers).
#[derive(Debug)]
pub struct Step<'a> {
    /// `agents × obs_dim` values, agent by agent.
    pub observations: &'a [f32],
    pub rewards: &'a [f32],
    pub terminated: &'a [bool],
    pub truncated: &'a [bool],
    /// The step's infos: the episode so far.
    pub info: &'a EpisodeMetrics,
}

impl Step<'_> {
    /// The episode is over (every agent done, or the step limit).
    pub fn finished(&self) -> bool {
        self.terminated
            .iter()
            .zip(self.truncated)
            .all(|(&d, &t)| d || t)
    }
}

#[derive(Debug, Clone)]
pub struct GridWorld {
    map: Arc<GridMap>,
    cfg: EnvConfig,
    rng: ChaCha8Rng,
    goal: Cell,
    pos: Vec<Cell>,
    /// Took the "not at the goal" branch this step (collisions are among these).
    under_way: Vec<bool>,
    t: u32,
    obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    metrics: EpisodeMetrics,
    started: bool,
    /// Scratch for drawing candidates (sized once, so a reset allocates nothing).
    order: Vec<usize>,
}

impl GridWorld {
    pub fn new(map: Arc<GridMap>, cfg: EnvConfig) -> Result<Self, MarlError> {
        if !(1..=MAX_AGENTS).contains(&cfg.agents) {
            return Err(MarlError::Config(format!(
                "agents: expected 1..={MAX_AGENTS}, got {}",
                cfg.agents
            )));
        }
        if cfg.max_steps == 0 || cfg.view_radius > 16 {
            return Err(MarlError::Config(format!(
                "max_steps must be ≥ 1 and view_radius ≤ 16, got {} and {}",
                cfg.max_steps, cfg.view_radius
            )));
        }
        let n = cfg.agents;
        let dim = observation_dim(n, cfg.view_radius);
        let k = map.candidates().len();
        Ok(Self {
            map,
            cfg,
            rng: ChaCha8Rng::seed_from_u64(0),
            goal: [0, 0],
            pos: vec![[0, 0]; n],
            under_way: vec![false; n],
            t: 0,
            obs: vec![0.0; n * dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            metrics: EpisodeMetrics::default(),
            started: false,
            order: Vec::with_capacity(k),
        })
    }

    pub fn map(&self) -> &GridMap {
        &self.map
    }
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }
    pub fn agents(&self) -> usize {
        self.cfg.agents
    }
    pub fn obs_dim(&self) -> usize {
        observation_dim(self.cfg.agents, self.cfg.view_radius)
    }
    pub fn goal(&self) -> Cell {
        self.goal
    }
    pub fn positions(&self) -> &[Cell] {
        &self.pos
    }
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }
    /// The episode so far.
    pub fn metrics(&self) -> &EpisodeMetrics {
        &self.metrics
    }

    /// Starts an episode: the goal drawn uniformly from the map's candidates, the starts distinct
    /// other candidates drawn without replacement. `Some(seed)` reseeds the generator; `None`
    /// goes on with its stream (the next episode of a training run).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<&[f32], MarlError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let n = self.cfg.agents;
        let k = self.map.candidates().len();
        if k < n + 1 {
            return Err(MarlError::Config(format!(
                "{n} agents need {} spawn candidates (a goal and distinct starts), the map has {k}",
                n + 1
            )));
        }
        // A partial Fisher–Yates shuffle of the candidate indices: the first draw is the goal.
        let map = self.map.clone();
        let cands = map.candidates();
        self.order.clear();
        self.order.extend(0..k);
        for slot in 0..=n {
            let j = self.rng.random_range(slot..k);
            self.order.swap(slot, j);
        }
        for i in 0..n {
            self.pos[i] = cands[self.order[i + 1]];
        }
        self.start(cands[self.order[0]]);
        Ok(&self.obs)
    }

    /// Starts an episode at given cells (for replays and for the robot's planner).
    pub fn reset_to(&mut self, goal: Cell, starts: &[Cell]) -> Result<&[f32], MarlError> {
        if starts.len() != self.cfg.agents {
            return Err(MarlError::Config(format!(
                "{} starts for {} agents",
                starts.len(),
                self.cfg.agents
            )));
        }
        for (what, c) in std::iter::once(("goal", &goal)).chain(starts.iter().map(|c| ("start", c)))
        {
            if !self.map.is_free(*c) {
                return Err(MarlError::Config(format!(
                    "{what} {c:?} is not a free cell of the {}×{} map",
                    self.map.width(),
                    self.map.height()
                )));
            }
        }
        self.pos.copy_from_slice(starts);
        self.start(goal);
        Ok(&self.obs)
    }

    fn start(&mut self, goal: Cell) {
        self.goal = goal;
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.rewards.fill(0.0);
        self.t = 0;
        self.metrics = EpisodeMetrics::default();
        self.started = true;
        self.observe_all();
    }

    /// One joint step. Errors on a wrong number of actions, an action outside 0–8, or a step
    /// after the episode ended (reset first).
    pub fn step(&mut self, actions: &[u8]) -> Result<Step<'_>, MarlError> {
        self.check_actions(actions)?;
        let w = self.cfg.rewards;
        for (i, &a) in actions.iter().enumerate() {
            self.rewards[i] = self.agent_reward(i, a as usize, &w);
        }
        self.collide(&w);
        if self.terminated.iter().all(|&d| d) {
            self.rewards.iter_mut().for_each(|r| *r += w.team_bonus);
            self.metrics.success = true;
        }
        self.t += 1;
        if self.t >= self.cfg.max_steps && !self.metrics.success {
            for (tr, &d) in self.truncated.iter_mut().zip(&self.terminated) {
                *tr = !d;
            }
        }
        self.metrics.steps = self.t;
        self.metrics.total_reward += self.rewards.iter().sum::<f32>();
        self.metrics.mean_distance = self.mean_distance();
        self.observe_all();
        Ok(Step {
            observations: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: &self.truncated,
            info: &self.metrics,
        })
    }

    fn check_actions(&self, actions: &[u8]) -> Result<(), MarlError> {
        if !self.started
            || self
                .terminated
                .iter()
                .zip(&self.truncated)
                .all(|(&d, &t)| d || t)
        {
            return Err(MarlError::Config(
                "step called with no episode under way: reset first".into(),
            ));
        }
        if actions.len() != self.cfg.agents {
            return Err(MarlError::Config(format!(
                "{} actions for {} agents",
                actions.len(),
                self.cfg.agents
            )));
        }
        match actions.iter().position(|&a| a as usize >= N_ACTIONS) {
            Some(i) => Err(MarlError::Config(format!(
                "agent {i}: action {} is not one of 0–8",
                actions[i]
            ))),
            None => Ok(()),
        }
    }

    /// Moves agent `i` and returns its reward for the step, terms 1–3 of marl.md in order.
    fn agent_reward(&mut self, i: usize, action: usize, w: &RewardWeights) -> f32 {
        self.under_way[i] = false;
        // Agent i's own flag is only set below, so here it still says "done before this step".
        if self.terminated[i] {
            return 0.0; // term 2: an agent already done neither moves nor scores
        }
        let before = self.pos[i];
        let prev = distance(before, self.goal);
        self.pos[i] = apply_move(&self.map, before, action);
        let mut r = 0.0;
        let d = self.map.obstacle_distance(self.pos[i]);
        if d < w.obstacle_radius {
            r -= w.obstacle_penalty * (1.0 - d / w.obstacle_radius);
        }
        let now = distance(self.pos[i], self.goal);
        if now < w.goal_radius {
            self.terminated[i] = true;
            return r + w.goal_reward;
        }
        self.under_way[i] = true;
        r += w.progress * (prev - now) - w.step_cost;
        if self.pos[i] == before {
            r -= w.idle_cost;
        }
        r
    }

    /// Term 3's last part: −w to both agents of each pair, still under way, on one cell.
    fn collide(&mut self, w: &RewardWeights) {
        let n = self.cfg.agents;
        for i in 0..n {
            for j in i + 1..n {
                if self.under_way[i] && self.under_way[j] && self.pos[i] == self.pos[j] {
                    self.rewards[i] -= w.collision;
                    self.rewards[j] -= w.collision;
                    self.metrics.collisions += 1;
                }
            }
        }
    }

    fn mean_distance(&self) -> f32 {
        self.pos
            .iter()
            .map(|&p| distance(p, self.goal))
            .sum::<f32>()
            / self.pos.len() as f32
    }

    fn observe_all(&mut self) {
        let dim = self.obs_dim();
        for i in 0..self.cfg.agents {
            let others = self
                .pos
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, &p)| p);
            observe(
                &self.map,
                self.pos[i],
                others,
                self.goal,
                self.cfg.view_radius,
                &mut self.obs[i * dim..(i + 1) * dim],
            );
        }
    }
}

/// The move rule: `from` plus the action's step, clipped onto the grid; into an obstacle the
/// agent stays.
pub fn apply_move(map: &GridMap, from: Cell, action: usize) -> Cell {
    let m = MOVES[action];
    let next = map.clip([from[0] + m[0], from[1] + m[1]]);
    if map.is_obstacle(next) {
        from
    } else {
        next
    }
}

/// Euclidean distance between cells.
pub fn distance(a: Cell, b: Cell) -> f32 {
    (((a[0] - b[0]).pow(2) + (a[1] - b[1]).pow(2)) as f32).sqrt()
}

/// A batch of environments stepping together on one map (for throughput: rollouts and
/// benchmarks). A finished environment starts its next episode from its own stream.
#[derive(Debug, Clone)]
pub struct Batch {
    envs: Vec<GridWorld>,
    finished: Vec<bool>,
}

impl Batch {
    /// `count` environments; environment k is seeded `seed + k`.
    pub fn new(
        map: Arc<GridMap>,
        cfg: EnvConfig,
        count: usize,
        seed: u64,
    ) -> Result<Self, MarlError> {
        let mut envs = Vec::with_capacity(count);
        for k in 0..count {
            let mut env = GridWorld::new(map.clone(), cfg)?;
            env.reset(Some(seed.wrapping_add(k as u64)))?;
            envs.push(env);
        }
        Ok(Self {
            finished: vec![false; count],
            envs,
        })
    }

    pub fn envs(&self) -> &[GridWorld] {
        &self.envs
    }

    /// Steps every environment with its agents' actions (`count × agents`, environment by
    /// environment); environments whose episode ended are reset first. Returns how many
    /// episodes ended in this step.
    pub fn step(&mut self, actions: &[u8]) -> Result<usize, MarlError> {
        let n = self.envs.first().map_or(0, GridWorld::agents);
        if actions.len() != n * self.envs.len() {
            return Err(MarlError::Config(format!(
                "{} actions for {} environments of {n} agents",
                actions.len(),
                self.envs.len()
            )));
        }
        let mut ended = 0;
        for (k, env) in self.envs.iter_mut().enumerate() {
            if self.finished[k] {
                env.reset(None)?;
            }
            let step = env.step(&actions[k * n..(k + 1) * n])?;
            self.finished[k] = step.finished();
            ended += usize::from(self.finished[k]);
        }
        Ok(ended)
    }
}
