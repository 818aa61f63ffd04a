//! The twin: a scenario on its map, run on one simulated clock. Each base_ctrl step the rigid-
//! body world advances; the policy runs at its own rate; mocap samples at its own inside the
//! world; the referee (not the controllers) judges waypoints from the true pose.

use crate::mapper::{Coverage, FloorMap, OccupancyGrid};
use crate::planner::{plan_route_with, PlannerConfig, RoutePlan};
use crate::policy_node::{estimate_pose, FollowerConfig, ScriptPlayer, WaypointFollower};
use crate::scenario::{Scenario, TaskKind};
use crate::telemetry_logger::{Event, TelemetryRow};
use robots::{ContactKind, Pose2, RobotBackend, SimRobotConfig, SimWorld, Twist};
use serde::{Deserialize, Serialize};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    #[error("{file}: robot `{robot}`: cannot plan its route: {source}")]
    Plan {
        file: String,
        robot: String,
        #[source]
        source: crate::planner::PlanError,
    },
    #[error("{file}: {source}")]
    World {
        file: String,
        #[source]
        source: robots::WorldError,
    },
    #[error("{file}: robot `{robot}`: {source}")]
    Backend {
        file: String,
        robot: String,
        #[source]
        source: robots::BackendError,
    },
    #[error("{0}")]
    Unsupported(String),
}

/// The follower passes an approach point at least this close (m).
pub const FOLLOWER_MIN_TOLERANCE: f64 = 0.02;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// What to keep while running.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    pub telemetry: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { telemetry: true }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointResult {
    pub name: String,
    pub reached: bool,
    /// Simulated time it was first reached (s).
    pub t: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    pub id: String,
    pub profile: String,
    pub start: [f64; 2],
    pub waypoints: Vec<WaypointResult>,
    pub success: bool,
    /// Length of the planned route (m), if the task plans one.
    pub planned_length: Option<f64>,
    /// Distance actually driven (m, true path).
    pub distance: f64,
    /// Collisions counted (contact starts, debounced) with the coast and with robots.
    pub collisions: u32,
    pub coast_collisions: u32,
    pub robot_collisions: u32,
    /// When the robot finished its task (s).
    pub finish_time: Option<f64>,
    /// Cells of the grid the robot's centre passed through.
    pub cells_visited: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub file: String,
    pub seed: u64,
    pub task: TaskKind,
    pub success: bool,
    pub sim_time: f64,
    pub wall_time: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    pub steps: u64,
    pub robots: Vec<RobotSummary>,
    pub notes: Vec<String>,
}

pub struct RunOutput {
    pub summary: RunSummary,
    pub telemetry: Vec<TelemetryRow>,
    pub events: Vec<Event>,
    /// Ψ: visits per cell, all robots together.
    pub coverage: Coverage,
    pub plans: Vec<Option<RoutePlan>>,
}

enum Controller {
    Follower(WaypointFollower),
    Script(ScriptPlayer),
}

impl Controller {
    fn tick(&mut self, robot: &mut dyn RobotBackend) -> Result<Twist, robots::BackendError> {
        match self {
            Controller::Follower(f) => f.tick(robot),
            Controller::Script(s) => s.tick(robot),
        }
    }
    fn done(&self, t: f64) -> bool {
        match self {
            Controller::Follower(f) => f.done(),
            Controller::Script(s) => s.done(t),
        }
    }
    fn next_waypoint(&self) -> usize {
        match self {
            Controller::Follower(f) => f.next_waypoint(),
            Controller::Script(_) => 0,
        }
    }
}

/// Boxes (centre, half extents) covering the sea cells, merged along rows, plus walls just
/// outside the floor: the coast colliders of the rigid-body world.
pub fn coast_boxes(grid: &OccupancyGrid) -> Vec<([f64; 2], [f64; 2])> {
    let s = grid.cell_size();
    let mut out = Vec::new();
    for r in 0..grid.rows() {
        let mut c = 0;
        while c < grid.cols() {
            if grid.is_free((c, r)) {
                c += 1;
                continue;
            }
            let c0 = c;
            while c < grid.cols() && !grid.is_free((c, r)) {
                c += 1;
            }
            let half = [(c - c0) as f64 * s / 2.0, s / 2.0];
            out.push(([c0 as f64 * s + half[0], (r as f64 + 0.5) * s], half));
        }
    }
    let [w, h] = grid.extent();
    let t = 0.5;
    out.push(([w / 2.0, -t], [w / 2.0 + t, t]));
    out.push(([w / 2.0, h + t], [w / 2.0 + t, t]));
    out.push(([-t, h / 2.0], [t, h / 2.0 + t]));
    out.push(([w + t, h / 2.0], [t, h / 2.0 + t]));
    out
}

/// A scenario ready to run: its world, plans and controllers. Build with [`Twin::new`].
pub struct Twin<'m> {
    scenario: Scenario,
    map: &'m FloorMap,
    plans: Vec<Option<RoutePlan>>,
}

impl<'m> Twin<'m> {
    /// Plans every robot's task; a task that cannot be planned is refused here, before the run.
    pub fn new(scenario: Scenario, map: &'m FloorMap) -> Result<Self, TwinError> {
        let mut plans = Vec::new();
        for r in &scenario.robots {
            plans.push(match scenario.task {
                TaskKind::Route => {
                    // Waypoints are approach points where the body fits, so no leg needs the
                    // planner's coastal relaxation.
                    let wps: Vec<[f64; 2]> = r.route.iter().map(|w| w.approach).collect();
                    let cfg = PlannerConfig {
                        relax_radius: Some(0.0),
                        ..PlannerConfig::new(r.profile.footprint_radius + scenario.clearance_margin)
                    };
                    Some(
                        plan_route_with(&map.grid, &cfg, r.start.xy(), &wps).map_err(|source| {
                            TwinError::Plan {
                                file: scenario.file.clone(),
                                robot: r.id.clone(),
                                source,
                            }
                        })?,
                    )
                }
                TaskKind::Script => None,
                TaskKind::Coverage => {
                    return Err(TwinError::Unsupported(
                        "the coverage task is not wired into `run` yet".into(),
                    ))
                }
            });
        }
        Ok(Self {
            scenario,
            map,
            plans,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Each robot's planned route (None where its task plans none).
    pub fn plans(&self) -> &[Option<RoutePlan>] {
        &self.plans
    }

    /// Runs with the scenario's seed replaced by `seed`; `progress(t, duration)` is called now
    /// and then with simulated time.
    pub fn run(
        &self,
        seed: u64,
        opts: RunOptions,
        mut progress: impl FnMut(f64, f64),
    ) -> Result<RunOutput, TwinError> {
        let sc = &self.scenario;
        let file = sc.file.clone();
        let robot_cfgs = sc
            .robots
            .iter()
            .map(|r| SimRobotConfig {
                id: r.id.clone(),
                profile: r.profile.clone(),
                start: r.start,
                odometry: r.odometry,
                mocap: r.mocap,
            })
            .collect();
        let mut world = SimWorld::new(sc.world, &coast_boxes(&self.map.grid), robot_cfgs, seed)
            .map_err(|source| TwinError::World {
                file: file.clone(),
                source,
            })?;
        let mut controllers: Vec<Controller> = sc
            .robots
            .iter()
            .zip(&self.plans)
            .map(|(r, plan)| match plan {
                Some(p) => Controller::Follower(WaypointFollower::new(
                    FollowerConfig::for_limits(r.profile.v_max, r.profile.w_max),
                    p.polyline(),
                    &p.waypoint_indices(),
                    // Pass each approach point close enough that the city is within tolerance.
                    r.route
                        .iter()
                        .map(|w| {
                            (sc.tolerance - dist(w.approach, w.pos)).max(FOLLOWER_MIN_TOLERANCE)
                        })
                        .collect(),
                )),
                None => Controller::Script(ScriptPlayer::new(r.script.clone())),
            })
            .collect();
        let field = self
            .map
            .layer(&sc.field)
            .unwrap_or_else(|| self.map.population());
        let n = sc.robots.len();
        let mut referee: Vec<Vec<WaypointResult>> = sc
            .robots
            .iter()
            .map(|r| {
                r.route
                    .iter()
                    .map(|w| WaypointResult {
                        name: w.name.clone(),
                        reached: false,
                        t: None,
                    })
                    .collect()
            })
            .collect();
        let mut distance = vec![0.0; n];
        let mut finish: Vec<Option<f64>> = vec![None; n];
        let mut collisions = vec![(0u32, 0u32); n];
        let mut coverage = self.map.coverage();
        let mut per_robot_cov: Vec<Coverage> = (0..n).map(|_| self.map.coverage()).collect();
        let mut telemetry = Vec::new();
        let mut events: Vec<Event> = sc
            .notes
            .iter()
            .map(|m| Event {
                t: 0.0,
                robot: String::new(),
                kind: "note".into(),
                detail: m.clone(),
            })
            .collect();
        for (i, r) in sc.robots.iter().enumerate() {
            coverage.visit(r.start.xy());
            per_robot_cov[i].visit(r.start.xy());
        }

        let dt = world.dt();
        let telemetry_every = (sc.rates.base_hz / sc.rates.telemetry_hz).round().max(1.0) as u64;
        let max_steps = (sc.duration / dt).round() as u64;
        let mut policy_k: u64 = 0;
        let started = Instant::now();
        let mut step: u64 = 0;
        while step < max_steps {
            let t = world.time();
            // The policy fires at k / policy_hz, on the first base step at or after that time.
            if t + 1e-9 >= policy_k as f64 / sc.rates.policy_hz {
                for (i, c) in controllers.iter_mut().enumerate() {
                    c.tick(&mut world.robot(i))
                        .map_err(|source| TwinError::Backend {
                            file: file.clone(),
                            robot: sc.robots[i].id.clone(),
                            source,
                        })?;
                }
                policy_k += 1;
            }
            let before: Vec<Pose2> = (0..n).map(|i| world.true_pose(i)).collect();
            world.step();
            step += 1;
            let t = world.time();
            for e in world.drain_events() {
                let i = world.robot_index(&e.robot).unwrap_or(0);
                if e.counted {
                    match e.other {
                        ContactKind::Coast => collisions[i].0 += 1,
                        ContactKind::Robot(_) => collisions[i].1 += 1,
                    }
                }
                events.push(Event {
                    t: e.t,
                    robot: e.robot.clone(),
                    kind: "contact".into(),
                    detail: format!(
                        "with {} at {:.3} m/s{}",
                        e.other,
                        e.speed,
                        if e.counted { "" } else { " (same collision)" }
                    ),
                });
            }
            for i in 0..n {
                let pose = world.true_pose(i);
                distance[i] += pose.distance_to(before[i].xy());
                coverage.visit(pose.xy());
                per_robot_cov[i].visit(pose.xy());
                if let Some(k) = referee[i].iter().position(|w| !w.reached) {
                    let next = &mut referee[i][k];
                    if pose.distance_to(sc.robots[i].route[k].pos) <= sc.tolerance {
                        next.reached = true;
                        next.t = Some(t);
                        events.push(Event {
                            t,
                            robot: sc.robots[i].id.clone(),
                            kind: "waypoint".into(),
                            detail: format!("reached {}", next.name),
                        });
                    }
                }
                let vel = world.true_velocity(i);
                if finish[i].is_none()
                    && controllers[i].done(t)
                    && vel.v.abs() < 1e-9
                    && vel.w.abs() < 1e-9
                {
                    finish[i] = Some(t);
                    events.push(Event {
                        t,
                        robot: sc.robots[i].id.clone(),
                        kind: "done".into(),
                        detail: "task finished, robot stopped".into(),
                    });
                }
                if opts.telemetry && step % telemetry_every == 0 {
                    let base = world.base_ctrl(i);
                    let (acc, ang_acc) = base.acceleration();
                    let (wl, wr) = base.wheel_speeds();
                    let cmd = base.command();
                    let handle = world.robot(i);
                    let odom = handle.odometry().pose;
                    let est = estimate_pose(&handle);
                    let health = handle.health();
                    telemetry.push(TelemetryRow {
                        t,
                        robot: sc.robots[i].id.clone(),
                        x: pose.x,
                        y: pose.y,
                        theta: pose.theta,
                        cmd_v: cmd.v,
                        cmd_w: cmd.w,
                        v: vel.v,
                        w: vel.w,
                        acc,
                        ang_acc,
                        wheel_left: wl,
                        wheel_right: wr,
                        odom_x: odom.x,
                        odom_y: odom.y,
                        odom_theta: odom.theta,
                        est_x: est.x,
                        est_y: est.y,
                        phi: field.at(pose.xy()),
                        waypoint: controllers[i].next_waypoint(),
                        blocked: health.blocked,
                        contacts: health.contacts,
                    });
                }
            }
            if step % 1000 == 0 {
                progress(t, sc.duration);
            }
            if finish.iter().all(Option::is_some) {
                break;
            }
        }
        progress(world.time(), sc.duration);
        let wall = started.elapsed().as_secs_f64();
        let sim_time = world.time();
        let robots: Vec<RobotSummary> = (0..n)
            .map(|i| {
                let r = &sc.robots[i];
                let wps = referee[i].clone();
                let success = match sc.task {
                    TaskKind::Route => wps.iter().all(|w| w.reached),
                    _ => finish[i].is_some(),
                };
                RobotSummary {
                    id: r.id.clone(),
                    profile: r.profile.name.clone(),
                    start: r.start.xy(),
                    waypoints: wps,
                    success,
                    planned_length: self.plans[i].as_ref().map(|p| p.length),
                    distance: distance[i],
                    collisions: collisions[i].0 + collisions[i].1,
                    coast_collisions: collisions[i].0,
                    robot_collisions: collisions[i].1,
                    finish_time: finish[i],
                    cells_visited: per_robot_cov[i].visited_count(),
                }
            })
            .collect();
        let summary = RunSummary {
            scenario: sc.name.clone(),
            file,
            seed,
            task: sc.task,
            success: robots.iter().all(|r| r.success),
            sim_time,
            wall_time: wall,
            real_time_factor: if wall > 0.0 {
                sim_time / wall
            } else {
                f64::INFINITY
            },
            steps: step,
            robots,
            notes: sc.notes.clone(),
        };
        Ok(RunOutput {
            summary,
            telemetry,
            events,
            coverage,
            plans: self.plans.clone(),
        })
    }
}
