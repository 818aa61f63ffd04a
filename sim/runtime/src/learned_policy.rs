//! The learned policy on a robot: the trained MADDPG actor alone on the robot's own
//! observation (decentralised), at the policy rate. Each decision builds the observation from
//! the robot's estimated cell, its teammates' cells and the goal's cell (the grid world's
//! builder), rolls the greedy actor out to the goal on the grid, turns the cells into
//! waypoints (line-of-sight smoothing, resampling) and hands them to the waypoint follower.

use std::sync::Arc;

use rand::SeedableRng;

use marl::actor::Actor;
use marl::floor::{nearest_free, FloorFrame};
use marl::gridworld::{apply_move, distance, MOVES};
use marl::observation::{observation_dim, observe};
use marl::waypoints::{resample_spacing, smooth};
use marl::{Cell, GridMap};
use robots::{RobotView, Twist};

use crate::policy_node::{FollowerConfig, Policy, TeamView, WaypointFollower};

/// The weights trained by the project on the UK map (README: "The learned policy").
pub const UK_WEIGHTS: &[u8] = include_bytes!("../../../assets/policy/uk-maddpg.safetensors");
/// Spacing of the resampled waypoints (m): the grid's 10 cm cells.
const WAYPOINT_SPACING: f64 = 0.1;
/// Grid steps a rollout may take (the grid world's episode limit).
const ROLLOUT_STEPS: usize = 100;
/// Sampled rollouts tried when the greedy one does not arrive.
const SAMPLED_ROLLOUTS: usize = 16;
/// Within this distance (cells) of the goal the grid world counts an agent done.
const GOAL_RADIUS: f32 = 1.5;

/// Whether `actor` takes a robot's observation (a two-agent grid world's 55 values) to the 9
/// actions.
pub fn check_actor(actor: &Actor) -> Result<(), String> {
    let dim = observation_dim(2, 3);
    if actor.inputs() != dim || actor.outputs() != MOVES.len() {
        return Err(format!(
            "the actor maps {} inputs to {} actions; a robot's observation has {dim} values and 9 actions",
            actor.inputs(),
            actor.outputs()
        ));
    }
    Ok(())
}

/// One robot's learned policy over a route of goals.
pub struct LearnedPolicy {
    actor: Actor,
    map: Arc<GridMap>,
    frame: FloorFrame,
    cfg: FollowerConfig,
    /// The robot's place in the team (its teammates are the others).
    index: usize,
    goals: Vec<[f64; 2]>,
    tolerances: Vec<f64>,
    leg: usize,
    obs: Vec<f32>,
    /// The rollout's cells (scratch, kept for telemetry and tests).
    cells: Vec<Cell>,
    /// The last rollout, smoothed.
    planned: Rollout,
}

impl LearnedPolicy {
    /// `actor` must pass [`check_actor`].
    pub fn new(
        actor: Actor,
        map: Arc<GridMap>,
        frame: FloorFrame,
        cfg: FollowerConfig,
        index: usize,
        goals: Vec<[f64; 2]>,
        tolerances: Vec<f64>,
    ) -> Self {
        let dim = observation_dim(2, 3);
        Self {
            actor,
            map,
            frame,
            cfg,
            index,
            goals,
            tolerances,
            leg: 0,
            obs: vec![0.0; dim],
            cells: Vec::with_capacity(ROLLOUT_STEPS + 1),
            planned: Rollout {
                at: None,
                cells: Vec::new(),
                reached: false,
            },
        }
    }

    /// The cells of the last rollout (the start first).
    pub fn rollout(&self) -> &[Cell] {
        &self.cells
    }

    /// The teammate the observation shows: the nearest other robot, or, alone, one already
    /// done at the goal (a state the actor saw in training whenever its partner finished first).
    fn teammate(&self, me: Cell, goal: Cell, team: &TeamView<'_>) -> Cell {
        team.robots
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != self.index)
            .map(|(_, r)| self.frame.to_cell(r.estimate.xy()))
            .min_by_key(|c| (c[0] - me[0]).pow(2) + (c[1] - me[1]).pow(2))
            .unwrap_or(goal)
    }

    /// The greedy actor from `start` towards `goal`; where the greedy policy falls into a loop
    /// (it does, a third of the time even on its training map), samples of the policy as
    /// trained (Gumbel noise, a fixed stream per cell so runs repeat) until one arrives.
    fn roll_out(&mut self, start: Cell, mate: Cell, goal: Cell) -> bool {
        if self.roll_out_once(start, mate, goal, None) {
            return true;
        }
        let seed = (start[0] as u64) << 32 | start[1] as u64;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..SAMPLED_ROLLOUTS).any(|_| self.roll_out_once(start, mate, goal, Some(&mut rng)))
    }

    /// One rollout, greedy or sampled; the teammate is held where it is now.
    fn roll_out_once(
        &mut self,
        start: Cell,
        mate: Cell,
        goal: Cell,
        mut noise: Option<&mut rand_chacha::ChaCha8Rng>,
    ) -> bool {
        self.cells.clear();
        self.cells.push(start);
        let mut here = start;
        for _ in 0..ROLLOUT_STEPS {
            if distance(here, goal) < GOAL_RADIUS {
                return true;
            }
            observe(
                &self.map,
                here,
                std::iter::once(mate),
                goal,
                3,
                &mut self.obs,
            );
            let a = match noise.as_deref_mut() {
                Some(rng) => self.actor.sample(&self.obs, rng),
                None => self.actor.act(&self.obs),
            };
            here = apply_move(&self.map, here, a);
            self.cells.push(here);
        }
        distance(here, goal) < GOAL_RADIUS
    }

    /// What the actor decides from: the robot's cell, its teammate's and the goal's. A coastal
    /// city's cell may be inflated away: its goal is then the nearest free cell, as the
    /// training's candidates were; and cutting a corner can take the robot onto an inflated
    /// cell, where the actor never was: it decides from the nearest free cell instead.
    fn situation(&self, p: [f64; 2], team: &TeamView<'_>) -> Situation {
        let free = |c: Cell| {
            if self.map.is_free(c) {
                c
            } else {
                nearest_free(&self.map, c).unwrap_or(c)
            }
        };
        let me = free(self.frame.to_cell(p));
        let goal = free(self.frame.to_cell(self.goals[self.leg]));
        Situation {
            leg: self.leg,
            me,
            mate: self.teammate(me, goal, team),
            goal,
        }
    }

    /// The waypoint follower for the current leg from the robot's position `p`: the smoothed
    /// rollout, re-anchored at `p` every tick; the rollout itself is made again only when its
    /// inputs change (the actor is deterministic, so it would come out the same).
    fn plan(&mut self, p: [f64; 2], at: Situation) -> WaypointFollower {
        if self.planned.at != Some(at) {
            let reached = self.roll_out(at.me, at.mate, at.goal);
            let cells = smooth(&self.map, &self.cells);
            self.planned = Rollout {
                at: Some(at),
                cells,
                reached,
            };
        }
        let r = &self.planned;
        let mut poly: Vec<[f64; 2]> = vec![p];
        poly.extend(r.cells.iter().skip(1).map(|&c| self.frame.to_floor(c)));
        if r.reached {
            poly.push(self.goals[self.leg]);
        }
        let path = resample_spacing(&poly, WAYPOINT_SPACING);
        let last = path.len() - 1;
        let tol = if r.reached {
            self.tolerances[self.leg]
        } else {
            0.5 * self.frame.cell_size()
        };
        WaypointFollower::new(self.cfg, path, &[last], vec![tol])
    }
}

/// A smoothed rollout and what it was made from.
struct Rollout {
    /// None before the first.
    at: Option<Situation>,
    cells: Vec<Cell>,
    reached: bool,
}

/// The inputs of a rollout: while they stay the same, so does the rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Situation {
    leg: usize,
    me: Cell,
    mate: Cell,
    goal: Cell,
}

impl Policy for LearnedPolicy {
    fn decide(&mut self, me: &RobotView, team: &TeamView<'_>) -> Twist {
        if self.leg >= self.goals.len() {
            return Twist::default();
        }
        let p = me.estimate.xy();
        let g = self.goals[self.leg];
        if (p[0] - g[0]).hypot(p[1] - g[1]) <= self.tolerances[self.leg] {
            self.leg += 1;
            return self.decide(me, team);
        }
        let at = self.situation(p, team);
        self.plan(p, at).command(me.estimate)
    }
    fn done(&self, _t: f64) -> bool {
        self.leg >= self.goals.len()
    }
    fn next_waypoint(&self) -> usize {
        self.leg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped actor, rolled out on the grid from London, reaches Liverpool, then Edinburgh.
    #[test]
    fn the_shipped_actor_rolls_out_from_london_to_liverpool_and_edinburgh() {
        let (map, frame) = marl::floor::uk().unwrap();
        let floor = world::mapper::FloorMap::uk().unwrap();
        let city = |n: &str| floor.city(n).unwrap().pos;
        let actor = Actor::from_safetensors(UK_WEIGHTS, 0).unwrap();
        check_actor(&actor).unwrap();
        let cfg = FollowerConfig::for_limits(0.22, 2.84);
        let goals = vec![city("Liverpool"), city("Edinburgh")];
        let mut p = LearnedPolicy::new(actor, Arc::new(map), frame, cfg, 0, goals, vec![0.2, 0.2]);
        let team = TeamView {
            robots: &[],
            under_way: &[],
        };
        for (from, to) in [("London", 0), ("Liverpool", 1)] {
            p.leg = to;
            let start = frame.to_cell(city(from));
            let goal = nearest_free(&p.map, frame.to_cell(p.goals[to])).unwrap();
            let mate = p.teammate(start, goal, &team);
            assert!(
                p.roll_out(start, mate, goal),
                "{from} → leg {to}: {:?}",
                p.rollout()
            );
        }
    }
}
