//! Recovery after a bumper stop, as a TurtleBot3 user of Nav2 expects: a robot whose drive is
//! stopped by a contact backs off, replans from where it is to the waypoints it has left, and
//! tries again, a bounded number of times; then it gives up with an event and stops. It never
//! sits pressed against an obstacle until the run ends.

use crate::events::{EventKind, Recovery};
use crate::policy_node::{FollowerConfig, Policy, TeamView, WaypointFollower};
use robots::{Pose2, RobotView, Twist};
use std::sync::Arc;
use world::mapper::OccupancyGrid;
use world::planner::{plan_route_with, PlannerConfig, RoutePlan};

/// How a robot recovers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryConfig {
    /// Reverse at this speed (m/s) for `back_off_s` seconds.
    pub back_off_speed: f64,
    pub back_off_s: f64,
    /// Back-offs and replans before giving up.
    pub max_attempts: u32,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        Self {
            back_off_speed: 0.1,
            back_off_s: 1.0,
            max_attempts: 3,
        }
    }
}

/// Plans a route from a point through waypoints (the route planner on the robot's map).
pub struct Replanner {
    pub grid: Arc<OccupancyGrid>,
    pub config: PlannerConfig,
}

impl Replanner {
    /// From `from`, where a robot stopped after backing off. As the route was planned (no
    /// relaxation: approach points fit the body), else relaxed within one cell of the ends, for
    /// a robot still too close to the coast to leave its cell; never more, so the new path does
    /// not hug the coast near its goal.
    pub fn plan(&self, from: [f64; 2], waypoints: &[[f64; 2]]) -> Result<RoutePlan, String> {
        let with = |relax: f64| PlannerConfig {
            relax_radius: Some(relax),
            ..self.config
        };
        plan_route_with(&self.grid, &with(0.0), from, waypoints)
            .or_else(|_| plan_route_with(&self.grid, &with(self.grid.cell_size()), from, waypoints))
            .map_err(|e| e.to_string())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Following,
    BackingOff { until: f64 },
    GaveUp,
}

/// A waypoint follower with recovery.
pub struct Recovering {
    follower: WaypointFollower,
    cfg: FollowerConfig,
    /// Every waypoint's approach point and tolerance, in order.
    goals: Vec<[f64; 2]>,
    tolerances: Vec<f64>,
    /// Waypoints passed before the current follower's path began.
    passed: usize,
    replanner: Replanner,
    recovery: RecoveryConfig,
    phase: Phase,
    attempts: u32,
    /// Contacts the robot had reported at the last decision.
    contacts: u32,
    events: Vec<EventKind>,
}

impl Recovering {
    pub fn new(
        follower: WaypointFollower,
        cfg: FollowerConfig,
        goals: Vec<[f64; 2]>,
        tolerances: Vec<f64>,
        replanner: Replanner,
        recovery: RecoveryConfig,
    ) -> Self {
        Self {
            follower,
            cfg,
            goals,
            tolerances,
            passed: 0,
            replanner,
            recovery,
            phase: Phase::Following,
            attempts: 0,
            contacts: 0,
            events: Vec::new(),
        }
    }

    fn give_up(&mut self, why: String) -> Twist {
        self.phase = Phase::GaveUp;
        let attempt = self.attempts;
        let action = Recovery::GaveUp { why };
        self.events.push(EventKind::Recovery { attempt, action });
        Twist::default()
    }

    /// A new path from `pose` through the waypoints not yet passed.
    fn replan(&mut self, pose: Pose2) -> Twist {
        let next = self.passed + self.follower.next_index();
        let plan = match self.replanner.plan(pose.xy(), &self.goals[next..]) {
            Ok(p) => p,
            Err(e) => return self.give_up(format!("no route from where it stopped: {e}")),
        };
        self.follower = WaypointFollower::new(
            self.cfg,
            plan.polyline(),
            &plan.waypoint_indices(),
            self.tolerances[next..].to_vec(),
        );
        self.passed = next;
        self.phase = Phase::Following;
        let attempt = self.attempts;
        let action = Recovery::Replanned {
            length: plan.length,
        };
        self.events.push(EventKind::Recovery { attempt, action });
        self.follower.command(pose)
    }
}

impl Policy for Recovering {
    fn decide(&mut self, me: &RobotView, _team: &TeamView<'_>) -> Twist {
        // A bumper stop shows as a new contact (the drive's blocked flag flickers while the
        // base creeps against the obstacle, so it may be clear at a 10 Hz decision).
        let hit = me.health.blocked || me.health.contacts > self.contacts;
        self.contacts = me.health.contacts;
        match self.phase {
            Phase::GaveUp => Twist::default(),
            // A robot that has finished stays where it stopped, whatever touches it.
            Phase::Following if hit && !self.follower.is_done() => {
                if self.attempts >= self.recovery.max_attempts {
                    let n = self.attempts;
                    return self.give_up(format!("still blocked after {n} recoveries"));
                }
                self.attempts += 1;
                let until = me.t + self.recovery.back_off_s;
                self.phase = Phase::BackingOff { until };
                let attempt = self.attempts;
                let action = Recovery::BackingOff;
                self.events.push(EventKind::Recovery { attempt, action });
                self.back_off()
            }
            Phase::Following => self.follower.command(me.estimate),
            Phase::BackingOff { until } if me.t + 1e-9 >= until => self.replan(me.estimate),
            Phase::BackingOff { .. } => self.back_off(),
        }
    }
    fn done(&self, _t: f64) -> bool {
        self.phase == Phase::GaveUp || self.follower.is_done()
    }
    fn next_waypoint(&self) -> usize {
        self.passed + self.follower.next_index()
    }
    fn take_events(&mut self) -> Vec<EventKind> {
        std::mem::take(&mut self.events)
    }
}

impl Recovering {
    fn back_off(&self) -> Twist {
        Twist {
            v: -self.recovery.back_off_speed,
            w: 0.0,
        }
    }
}
