//! The twin: a scenario on its map, run on one simulated clock. Each base_ctrl step the rigid-
//! body world advances; the policy runs at its own rate; mocap samples at its own inside the
//! world; the referee (not the controllers) judges waypoints from the true pose.

use crate::levitation::{
    fade_in, neighbour_weight, DropRecord, Fidelity, LevelTable, LevitationSpec, Levitator,
    Neighbour,
};
use crate::mapper::{Coverage, FloorMap, OccupancyGrid};
use crate::planner::{
    plan_coverage, plan_route_with, Budget, CoverageConfig, CoveragePlan, CoverageProblem,
    CoverageRobot, PlannerConfig, RoutePlan,
};
use crate::policy_node::{estimate_pose, give_way, FollowerConfig, ScriptPlayer, WaypointFollower};
use crate::safety_supervisor::{self, Flags};
use crate::scenario::{Scenario, TaskKind, Waypoint};
use crate::telemetry_logger::{Event, TelemetryRow};
use acoustics::AcousticController;
use robots::{ContactKind, Pose2, RobotBackend, SimRobotConfig, SimWorld, Twist};
use serde::{Deserialize, Serialize};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    #[error("{file}: robot `{robot}`: levitation: {why}")]
    Levitation {
        file: String,
        robot: String,
        why: String,
    },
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

/// Watches a run as it goes (the Rerun logger is one): [`Twin::run_observed`] calls it with
/// every telemetry row (each robot at each telemetry step, whether or not telemetry is kept)
/// and with every event, in order. [`Twin::run`] has none and does none of this work.
pub trait RunObserver {
    /// One robot at one telemetry step.
    fn on_telemetry(&mut self, row: &TelemetryRow);
    /// An event, soon after it happened (at the end of its base step; notes first).
    fn on_event(&mut self, event: &Event);
    /// The board's latest activations (one per transducer, the board's order) of robot `robot`
    /// at `t`, with levitation on: at each telemetry step, right after its row.
    fn on_phases(&mut self, _t: f64, _robot: &str, _activations: &[acoustics::Activation]) {}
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
    /// The bead: survival, fidelity, pressure, safety (None with levitation off).
    pub levitation: Option<LevitationSummary>,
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
    /// The coverage task's figures (coverage task only).
    pub coverage: Option<CoverageSummary>,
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

/// A robot following a path waits while one with the right of way, still under way, is ahead of
/// it and closer than both bodies plus this (m): room to brake and for the other to pass
/// ([`give_way`]). A robot that has finished its task is parked, not yielded to.
pub const GIVE_WAY_GAP: f64 = 0.3;

enum Controller {
    Follower(WaypointFollower),
    Script(ScriptPlayer),
}

impl Controller {
    /// The policy's command for the robot now (sent after the safety supervisor has seen it).
    fn decide(&mut self, robot: &dyn RobotBackend) -> Twist {
        match self {
            Controller::Follower(f) => f.decide(robot),
            Controller::Script(s) => s.decide(robot),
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

/// Marks the cells whose centre is within `radius` of `p` (the planner's coverage definition).
fn mark_covered(grid: &OccupancyGrid, p: [f64; 2], radius: f64, covered: &mut [bool]) {
    let s = grid.cell_size();
    let reach = (radius / s).ceil() as i64 + 1;
    let (c0, r0) = ((p[0] / s).floor() as i64, (p[1] / s).floor() as i64);
    for r in r0 - reach..=r0 + reach {
        for c in c0 - reach..=c0 + reach {
            if grid.contains(c, r) {
                let cell = (c as usize, r as usize);
                if dist(grid.cell_center(cell), p) <= radius {
                    covered[grid.index(cell)] = true;
                }
            }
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

/// The coverage task's outcome: the plan's figures and what the robots really drove.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoverageSummary {
    pub targets: Vec<String>,
    pub reached: Vec<String>,
    /// Informative coverage the plan promised: Σ |∇φ| over covered land cells.
    pub planned_coverage: f64,
    /// The same measure over the paths actually driven.
    pub driven_coverage: f64,
    /// Upper bound: what any reachable path could cover (planner's definition).
    pub achievable: f64,
    pub driven_fraction: f64,
    pub budget: f64,
    pub planned_length: f64,
    pub budget_used: f64,
    /// All targets reached, within budget, without collisions.
    pub success: bool,
}

/// A scenario ready to run: its world, plans and controllers. Build with [`Twin::new`].
pub struct Twin<'m> {
    scenario: Scenario,
    map: &'m FloorMap,
    plans: Vec<Option<RoutePlan>>,
    /// Each robot's waypoints in order (its route, or its share of the coverage targets).
    routes: Vec<Vec<Waypoint>>,
    coverage_plan: Option<CoveragePlan>,
    /// |∇φ| per cell: the coverage task's weights.
    weights: Vec<f64>,
    levitation: Option<LevitationSetup>,
}

/// The levitation set-up shared by every run of a twin: levels and a prototype controller
/// (building its focus table runs the trap planner, so it is done once).
struct LevitationSetup {
    spec: LevitationSpec,
    table: LevelTable,
    controller: AcousticController,
}

impl LevitationSetup {
    fn new(scenario: &Scenario, map: &FloorMap) -> Result<Option<Self>, TwinError> {
        let Some(spec) = scenario.levitation.clone() else {
            return Ok(None);
        };
        let err = |why: String| TwinError::Levitation {
            file: scenario.file.clone(),
            robot: "every robot".into(),
            why,
        };
        // Both run the trap planner (about a second): memoised per process on everything they
        // depend on, so trials, sweeps and tests that share a board and bead pay once.
        type Built = std::sync::Arc<(LevelTable, AcousticController)>;
        static MEMO: std::sync::OnceLock<
            std::sync::Mutex<std::collections::HashMap<String, Built>>,
        > = std::sync::OnceLock::new();
        let key = format!(
            "{:?}|{:?}|{:?}|{:?}|{}|{:?}|{:?}|{}",
            spec.board,
            spec.model,
            spec.particle,
            spec.controller,
            spec.levels,
            spec.mapping,
            spec.fixed_height,
            scenario.field
        );
        let memo = MEMO.get_or_init(Default::default);
        let hit = memo.lock().ok().and_then(|m| m.get(&key).cloned());
        let built = match hit {
            Some(b) => b,
            None => {
                let table = LevelTable::build(&spec, map, &scenario.field).map_err(err)?;
                let controller = AcousticController::new(
                    spec.board.clone(),
                    spec.model,
                    spec.particle,
                    spec.controller,
                )
                .map_err(|e| err(e.to_string()))?;
                let b: Built = std::sync::Arc::new((table, controller));
                if let Ok(mut m) = memo.lock() {
                    m.insert(key, b.clone());
                }
                b
            }
        };
        Ok(Some(Self {
            spec,
            table: built.0.clone(),
            controller: built.1.clone(),
        }))
    }
}

/// Levitation figures of one robot's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevitationSummary {
    pub board: String,
    pub bead: String,
    pub survived: bool,
    pub dropped: Option<DropRecord>,
    pub fidelity: Fidelity,
    /// Heights (m) of the levels, and what was commanded for each.
    pub level_heights: Vec<f64>,
    pub level_commanded: Vec<f64>,
    /// Peak |p| at the probe points (Pa), as sampled at 10 Hz: a drive above the limit is
    /// scaled at the sample that finds it, so the peak can exceed the limit for up to 0.1 s.
    pub peak_pressure: f64,
    /// The supervisor's limit on it (Pa).
    pub pressure_limit: f64,
    /// Smallest trap margin seen at a policy step (1 − demand/hold).
    pub min_margin: f64,
    pub interventions: u32,
    /// The bead's integration step (s), as chosen for the run.
    pub bead_dt: f64,
    /// Largest distance of the bead from its trap's equilibrium (the board's axis laterally,
    /// the current focus's equilibrium vertically), m, at every bead step while it was held.
    pub max_trap_offset: f64,
}

/// Splits a joined polyline at the given waypoint positions, in order: the legs of a plan.
fn legs_at(path: &[[f64; 2]], points: &[[f64; 2]]) -> RoutePlan {
    let mut legs = Vec::new();
    let mut from = 0;
    for p in points {
        let to = (from..path.len())
            .find(|&j| dist(path[j], *p) < 1e-9 && j > from)
            .unwrap_or(path.len() - 1);
        let pts = path[from..=to].to_vec();
        let length = crate::planner::path_length(&pts);
        legs.push(crate::planner::RouteLeg {
            from: path[from],
            to: path[to],
            cells: Vec::new(),
            points: pts,
            length,
        });
        from = to;
    }
    let length = legs.iter().map(|l| l.length).sum();
    RoutePlan { legs, length }
}

impl<'m> Twin<'m> {
    /// Plans every robot's task; a task that cannot be planned is refused here, before the run.
    pub fn new(scenario: Scenario, map: &'m FloorMap) -> Result<Self, TwinError> {
        let field = map
            .layer(&scenario.field)
            .unwrap_or_else(|| map.population());
        let weights = field.gradient_magnitudes().values().to_vec();
        if scenario.task == TaskKind::Coverage {
            return Self::new_coverage(scenario, map, weights);
        }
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
                TaskKind::Script | TaskKind::Coverage => None,
            });
        }
        let routes = scenario.robots.iter().map(|r| r.route.clone()).collect();
        let levitation = LevitationSetup::new(&scenario, map)?;
        Ok(Self {
            scenario,
            map,
            plans,
            routes,
            coverage_plan: None,
            weights,
            levitation,
        })
    }

    fn new_coverage(
        scenario: Scenario,
        map: &'m FloorMap,
        weights: Vec<f64>,
    ) -> Result<Self, TwinError> {
        let robots: Vec<CoverageRobot> = scenario
            .robots
            .iter()
            .map(|r| CoverageRobot {
                start: r.start.xy(),
                footprint_radius: r.profile.footprint_radius + scenario.clearance_margin,
            })
            .collect();
        let targets: Vec<[f64; 2]> = scenario.targets.iter().map(|t| t.approach).collect();
        let budget = scenario.budget.unwrap_or(f64::INFINITY);
        let problem = CoverageProblem {
            grid: &map.grid,
            robots: &robots,
            targets: &targets,
            weights: &weights,
            budget: Budget::total(budget),
        };
        let cfg = CoverageConfig {
            sensing_radius: scenario.sensing_radius,
            relax_radius: Some(0.0),
            ..CoverageConfig::default()
        };
        let plan = plan_coverage(&problem, &cfg).map_err(|source| TwinError::Plan {
            file: scenario.file.clone(),
            robot: "team".into(),
            source,
        })?;
        let routes: Vec<Vec<Waypoint>> = plan
            .robots
            .iter()
            .map(|r| {
                r.targets
                    .iter()
                    .map(|&k| scenario.targets[k].clone())
                    .collect()
            })
            .collect();
        let plans = plan
            .robots
            .iter()
            .zip(&routes)
            .map(|(r, wps)| {
                (!wps.is_empty())
                    .then(|| legs_at(&r.path, &wps.iter().map(|w| w.approach).collect::<Vec<_>>()))
            })
            .collect();
        let levitation = LevitationSetup::new(&scenario, map)?;
        Ok(Self {
            scenario,
            map,
            plans,
            routes,
            coverage_plan: Some(plan),
            weights,
            levitation,
        })
    }

    /// The coverage task's plan, if this is one.
    pub fn coverage_plan(&self) -> Option<&CoveragePlan> {
        self.coverage_plan.as_ref()
    }

    /// Each robot's waypoints in order.
    pub fn routes(&self) -> &[Vec<Waypoint>] {
        &self.routes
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
        progress: impl FnMut(f64, f64),
    ) -> Result<RunOutput, TwinError> {
        self.run_observed(seed, opts, None, progress)
    }

    /// [`Twin::run`] with an observer fed telemetry rows and events as the run goes.
    pub fn run_observed(
        &self,
        seed: u64,
        opts: RunOptions,
        mut observer: Option<&mut dyn RunObserver>,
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
            .zip(self.plans.iter().zip(&self.routes))
            .map(|(r, (plan, route))| match plan {
                Some(p) => Controller::Follower(WaypointFollower::new(
                    FollowerConfig::for_limits(r.profile.v_max, r.profile.w_max),
                    p.polyline(),
                    &p.waypoint_indices(),
                    // Pass each approach point close enough that the city is within tolerance.
                    route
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
        let max_radius = sc
            .robots
            .iter()
            .map(|r| r.profile.footprint_radius)
            .fold(0.0, f64::max);
        let mut covered = vec![false; self.map.grid.cols() * self.map.grid.rows()];
        let mut referee: Vec<Vec<WaypointResult>> = self
            .routes
            .iter()
            .map(|route| {
                route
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

        let lev_setup = self.levitation.as_ref();
        let mut levs: Vec<Option<Levitator>> = Vec::with_capacity(n);
        for i in 0..n {
            levs.push(match lev_setup {
                Some(ls) => {
                    let level = ls.table.level_of(field.at(sc.robots[i].start.xy()));
                    Some(
                        Levitator::new(
                            &ls.spec,
                            &ls.table,
                            &ls.controller,
                            level,
                            world.last_motion(i),
                            &sc.floor,
                            seed.wrapping_add(i as u64),
                        )
                        .map_err(|why| TwinError::Levitation {
                            file: file.clone(),
                            robot: sc.robots[i].id.clone(),
                            why,
                        })?,
                    )
                }
                None => None,
            });
        }
        if let Some(ls) = lev_setup {
            events.extend(ls.table.notes.iter().map(|m| Event {
                t: 0.0,
                robot: String::new(),
                kind: "note".into(),
                detail: m.clone(),
            }));
        }
        let probes = lev_setup
            .map(|ls| safety_supervisor::probes(&sc.supervisor, ls.spec.board.centre()))
            .unwrap_or_default();
        let mut flags = vec![Flags::default(); n];
        let mut margins = vec![f64::INFINITY; n];
        let mut min_margin = vec![f64::INFINITY; n];
        let mut interventions = vec![0u32; n];
        let mut peak_pressure = vec![0.0f64; n];
        let mut pressure = vec![0.0f64; n];

        let dt = world.dt();
        let telemetry_every = (sc.rates.base_hz / sc.rates.telemetry_hz).round().max(1.0) as u64;
        let max_steps = (sc.duration / dt).round() as u64;
        let mut policy_k: u64 = 0;
        // Events up to here have been shown to the observer.
        let mut observed_events = 0;
        let started = Instant::now();
        let mut step: u64 = 0;
        while step < max_steps {
            let t = world.time();
            // The policy fires at k / policy_hz, on the first base step at or after that time.
            if t + 1e-9 >= policy_k as f64 / sc.rates.policy_hz {
                // Robots still under way, as the tracker sees them (right of way in order).
                let moving: Vec<Option<Pose2>> = (0..n)
                    .map(|i| (!controllers[i].done(t)).then(|| estimate_pose(&world.robot(i))))
                    .collect();
                for (i, c) in controllers.iter_mut().enumerate() {
                    let mut cmd = c.decide(&world.robot(i));
                    if let (Controller::Follower(_), Some(me)) = (&*c, moving[i]) {
                        let ahead: Vec<Pose2> = moving[..i].iter().flatten().copied().collect();
                        cmd = give_way(cmd, me, &ahead, 2.0 * max_radius + GIVE_WAY_GAP);
                    }
                    if let (Some(ls), Some(lev)) =
                        (lev_setup, levs[i].as_ref().filter(|l| l.dropped.is_none()))
                    {
                        let profile = &sc.robots[i].profile;
                        let g = safety_supervisor::gate(
                            &sc.supervisor,
                            cmd,
                            estimate_pose(&world.robot(i)),
                            &ls.table.levels[lev.level],
                            &sc.floor,
                            profile.lin_acc_max,
                            profile.footprint_radius,
                        );
                        let was = flags[i];
                        if g.intervention.is_some()
                            && (g.flags.slowed != was.slowed || g.flags.stopped != was.stopped)
                        {
                            interventions[i] += 1;
                            events.push(Event {
                                t,
                                robot: sc.robots[i].id.clone(),
                                kind: "safety".into(),
                                detail: g.intervention.clone().unwrap_or_default(),
                            });
                        }
                        flags[i] = Flags {
                            pressure_limited: was.pressure_limited,
                            ..g.flags
                        };
                        margins[i] = g.margin;
                        min_margin[i] = min_margin[i].min(g.margin);
                        cmd = g.cmd;
                    }
                    world
                        .robot(i)
                        .send_cmd(cmd)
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
            // Boards that pass close add up: each bead feels the boards within range, as they
            // move across the step.
            let range = lev_setup.map_or(0.0, |ls| ls.spec.neighbour_range);
            let t0 = t - dt;
            let neighbours: Vec<Vec<Neighbour>> = (0..n)
                .map(|i| {
                    let Some(me) = levs[i].as_ref() else {
                        return Vec::new();
                    };
                    let at = |l: &Levitator, j: usize, when: f64| {
                        l.array_pose_at(world.last_motion(j), when, &sc.floor)
                    };
                    let (mine0, mine1) = (at(me, i, t0), at(me, i, t));
                    (0..n)
                        .filter(|&j| j != i)
                        .filter_map(|j| {
                            let d = world.true_pose(j).distance_to(world.true_pose(i).xy());
                            let w = neighbour_weight(d, range) * fade_in(t).0;
                            let o = levs[j].as_ref().filter(|_| w > 0.0)?;
                            let (theirs0, theirs1) = (at(o, j, t0), at(o, j, t));
                            Some(o.as_neighbour((&theirs0, &mine0), (&theirs1, &mine1), w))
                        })
                        .collect()
                })
                .collect();
            for i in 0..n {
                let pose = world.true_pose(i);
                if let (Some(ls), Some(lev)) = (lev_setup, levs[i].as_mut()) {
                    let was_dropped = lev.dropped.is_some();
                    let est = estimate_pose(&world.robot(i));
                    lev.command_level(&ls.table, ls.table.level_of(field.at(est.xy())));
                    let target = ls.table.levels[ls.table.level_of(field.at(pose.xy()))].commanded;
                    lev.advance(world.last_motion(i), &sc.floor, target, &neighbours[i])
                        .map_err(|why| TwinError::Levitation {
                            file: file.clone(),
                            robot: sc.robots[i].id.clone(),
                            why,
                        })?;
                    if let (false, Some(d)) = (was_dropped, &lev.dropped) {
                        flags[i].dropped = true;
                        events.push(Event {
                            t: d.t,
                            robot: sc.robots[i].id.clone(),
                            kind: "drop".into(),
                            detail: format!(
                                "bead lost at ({:.3}, {:.3}): {:?}",
                                d.at[0], d.at[1], d.cause
                            ),
                        });
                    }
                    // The supervisor samples the pressure probes at 10 Hz.
                    if step.is_multiple_of(10) && lev.dropped.is_none() {
                        pressure[i] = lev.probe_pressure(&probes);
                        peak_pressure[i] = peak_pressure[i].max(pressure[i]);
                        // 1 % hysteresis: amplitude quantisation keeps a scaled drive a hair off the limit.
                        if pressure[i] > 1.01 * sc.supervisor.pressure_limit {
                            lev.drive_scale *= sc.supervisor.pressure_limit / pressure[i];
                            interventions[i] += 1;
                            flags[i].pressure_limited = true;
                            events.push(Event {
                                t,
                                robot: sc.robots[i].id.clone(),
                                kind: "safety".into(),
                                detail: format!("probe pressure {:.0} Pa above the {:.0} Pa limit: drive scaled to {:.2}", pressure[i], sc.supervisor.pressure_limit, lev.drive_scale),
                            });
                        }
                    }
                }
                distance[i] += pose.distance_to(before[i].xy());
                coverage.visit(pose.xy());
                per_robot_cov[i].visit(pose.xy());
                if sc.task == TaskKind::Coverage {
                    mark_covered(&self.map.grid, pose.xy(), sc.sensing_radius, &mut covered);
                }
                if let Some(k) = referee[i].iter().position(|w| !w.reached) {
                    let next = &mut referee[i][k];
                    if pose.distance_to(self.routes[i][k].pos) <= sc.tolerance {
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
                if (opts.telemetry || observer.is_some()) && step.is_multiple_of(telemetry_every) {
                    let base = world.base_ctrl(i);
                    let (acc, ang_acc) = base.acceleration();
                    let (wl, wr) = base.wheel_speeds();
                    let cmd = base.command();
                    let handle = world.robot(i);
                    let odom = handle.odometry().pose;
                    let est = estimate_pose(&handle);
                    let health = handle.health();
                    let row = TelemetryRow {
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
                        ..Default::default()
                    };
                    let mut row = row;
                    if let (Some(ls), Some(lev)) = (lev_setup, levs[i].as_ref()) {
                        let b = lev.bead_position();
                        row.bead_x = Some(b[0]);
                        row.bead_y = Some(b[1]);
                        row.bead_z = Some(b[2]);
                        row.bead_h = lev
                            .dropped
                            .is_none()
                            .then(|| lev.bead_height(world.last_motion(i), &sc.floor));
                        row.target_h =
                            Some(ls.table.levels[ls.table.level_of(field.at(pose.xy()))].commanded);
                        row.cmd_h = Some(lev.controller.command());
                        row.level = Some(lev.level + 1);
                        row.focus_z = Some(lev.controller.focus_z());
                        row.trap_h = Some(
                            lev.controller
                                .equilibrium_for_focus(lev.controller.focus_z()),
                        );
                        row.margin = margins[i].is_finite().then_some(margins[i]);
                        row.pressure = Some(pressure[i]);
                        row.flags = Some(flags[i].code());
                    }
                    if let Some(o) = observer.as_deref_mut() {
                        o.on_telemetry(&row);
                        if let Some(lev) = levs[i].as_ref() {
                            o.on_phases(t, &row.robot, &lev.activations);
                        }
                    }
                    if opts.telemetry {
                        telemetry.push(row);
                    }
                }
            }
            if let Some(o) = observer.as_deref_mut() {
                events[observed_events..].iter().for_each(|e| o.on_event(e));
                observed_events = events.len();
            }
            if step.is_multiple_of(1000) {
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
                    TaskKind::Route | TaskKind::Coverage => wps.iter().all(|w| w.reached),
                    TaskKind::Script => finish[i].is_some(),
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
                    levitation: lev_setup.zip(levs[i].as_ref()).map(|(ls, lev)| {
                        LevitationSummary {
                            board: ls.spec.board_name.clone(),
                            bead: ls.spec.bead_name.clone(),
                            survived: lev.dropped.is_none(),
                            dropped: lev.dropped.clone(),
                            fidelity: lev.fidelity(),
                            level_heights: ls.table.levels.iter().map(|l| l.height).collect(),
                            level_commanded: ls.table.levels.iter().map(|l| l.commanded).collect(),
                            peak_pressure: peak_pressure[i],
                            pressure_limit: sc.supervisor.pressure_limit,
                            min_margin: min_margin[i],
                            interventions: interventions[i],
                            bead_dt: lev.bead.config.dt,
                            max_trap_offset: lev.max_trap_offset,
                        }
                    }),
                }
            })
            .collect();
        let coverage_summary = self.coverage_plan.as_ref().map(|plan| {
            let reached: Vec<String> = referee
                .iter()
                .flatten()
                .filter(|w| w.reached)
                .map(|w| w.name.clone())
                .collect();
            let driven: f64 = covered
                .iter()
                .enumerate()
                .filter(|&(k, &c)| {
                    c && self
                        .map
                        .grid
                        .is_free((k % self.map.grid.cols(), k / self.map.grid.cols()))
                })
                .map(|(k, _)| self.weights[k])
                .sum();
            let used: f64 = robots.iter().map(|r| r.distance).sum();
            let budget = sc.budget.unwrap_or(f64::INFINITY);
            CoverageSummary {
                targets: sc.targets.iter().map(|t| t.name.clone()).collect(),
                success: reached.len() == sc.targets.len()
                    && used <= budget
                    && robots.iter().all(|r| r.collisions == 0),
                reached,
                planned_coverage: plan.coverage,
                driven_coverage: driven,
                achievable: plan.achievable,
                driven_fraction: if plan.achievable > 0.0 {
                    driven / plan.achievable
                } else {
                    0.0
                },
                budget,
                planned_length: plan.budget_used,
                budget_used: used,
            }
        });
        let summary = RunSummary {
            scenario: sc.name.clone(),
            file,
            seed,
            task: sc.task,
            success: coverage_summary
                .as_ref()
                .map_or(robots.iter().all(|r| r.success), |c| c.success),
            sim_time,
            wall_time: wall,
            real_time_factor: if wall > 0.0 {
                sim_time / wall
            } else {
                f64::INFINITY
            },
            steps: step,
            robots,
            coverage: coverage_summary,
            notes: sc
                .notes
                .iter()
                .chain(lev_setup.iter().flat_map(|ls| ls.table.notes.iter()))
                .cloned()
                .collect(),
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
