//! The twin: a scenario on its map, planned, then run on the simulated fleet and boards through
//! the one loop ([`crate::run_loop`]); the summary of what the referee saw.

use crate::board::{Board, BoardReport, LinkedBoard};
use crate::learned_policy::LearnedPolicy;
use crate::levitation::{DropRecord, Fidelity, LevelTable, LevitationSpec};
use crate::policy_node::{FollowerConfig, GiveWay, Policy, ScriptPlayer, WaypointFollower};
use crate::recovery::{Recovering, RecoveryConfig, Replanner};
use crate::referee::RobotRecord;
use crate::run_loop::{run_loop, LoopError, LoopOutput, RunSpec, Team};
use crate::safety_supervisor::PressureCap;
use crate::sim_board::SimBoard;
use crate::telemetry_logger::TelemetryRow;
use acoustics::{AcousticController, NullLink};
use robots::{Fleet, SimRobotConfig, SimWorld};
use scenario::{Scenario, TaskKind, Waypoint, FOLLOWER_MIN_TOLERANCE};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;
use world::mapper::{Coverage, FieldLayer, FloorMap, OccupancyGrid};
use world::planner::{
    plan_coverage, plan_route_with, Budget, CoverageConfig, CoveragePlan, CoverageProblem,
    CoverageRobot, PlannerConfig, RoutePlan,
};

pub use crate::events::Event;
pub use crate::referee::WaypointResult;
pub use crate::run_loop::RunObserver;

#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// The board and bead of `[levitation]` cannot serve (`at`: the section's `file:line`).
    #[error("{at}: `levitation`: {why}")]
    LevitationSetup { at: String, why: String },
    #[error("{file}: robot `{robot}`: levitation: {why}")]
    Levitation {
        file: String,
        robot: String,
        why: String,
    },
    /// `at`: the `file:line` of the route (or the coverage targets) that cannot be planned.
    #[error("{at}: robot `{robot}`: cannot plan its route: {source}")]
    Plan {
        at: String,
        robot: String,
        #[source]
        source: world::planner::PlanError,
    },
    /// `[policy]` cannot be served (`at`: the key's `file:line`).
    #[error("{at}: {why}")]
    Policy { at: String, why: String },
    #[error("{file}: {source}")]
    World {
        file: String,
        #[source]
        source: robots::WorldError,
    },
    /// Real robots cannot be reached or run.
    #[error("{file}: {why}")]
    Lab { file: String, why: String },
    #[error("{file}: robot `{robot}`: {source}")]
    Backend {
        file: String,
        robot: String,
        #[source]
        source: robots::BackendError,
    },
}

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
    /// Longest stretch a contact held its drive (s): pressed against the coast or a robot.
    pub longest_blocked: f64,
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
    /// The policy that drove the robots.
    #[serde(default)]
    pub policy: scenario::PolicyKind,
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
    /// Real robots: how the run kept time, the watchdog, the shadow twin (absent in simulation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lab: Option<LabSummary>,
}

/// What a run on real robots adds to its summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabSummary {
    /// The DDS domain the robots were reached on.
    pub domain: u16,
    /// Why the run stopped before its end (Ctrl-C), if it did.
    pub halted: Option<String>,
    /// Base steps that began more than one period late, and the worst delay (s).
    pub late_steps: u64,
    pub worst_lateness: f64,
    /// Times the watchdog stopped a robot.
    pub watchdog_stops: usize,
    /// Shadow mode: per robot, how far the twin and reality parted.
    pub shadow: Vec<ShadowSummary>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShadowSummary {
    pub robot: String,
    #[serde(flatten)]
    pub stats: robots::shadow::ShadowStats,
}

/// A board link that could not be opened: every frame reports why.
struct DownLink(String);

impl acoustics::BoardLink for DownLink {
    fn send(&mut self, _t: f64, _frame: &[u8]) -> Result<(), acoustics::LinkError> {
        Err(acoustics::LinkError::Down(self.0.clone()))
    }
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
/// ([`crate::policy_node::give_way`]). A robot that has finished its task is parked, not yielded to.
pub const GIVE_WAY_GAP: f64 = 0.3;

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
    /// Coverage task: robots that can reach none of the targets from their start (they fail).
    stranded: Vec<bool>,
    /// The map's grid, shared by the policies that replan.
    grid: Arc<OccupancyGrid>,
    /// `policy.kind = "maddpg"`: the grid world and the actors.
    learned: Option<LearnedSetup>,
    /// How real robots are reached, where this build can ([`crate::lab_run`]).
    pub(crate) lab: Option<Arc<dyn crate::lab_connector::LabConnector>>,
    /// Set from outside (Ctrl-C): runs end cleanly after the step under way.
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
}

/// What the learned policy needs, loaded once per twin.
struct LearnedSetup {
    map: Arc<marl::GridMap>,
    frame: marl::floor::FloorFrame,
    actors: Vec<marl::actor::Actor>,
}

impl LearnedSetup {
    /// The UK grid world and the actors of `[policy]`'s weights (the shipped ones by default).
    fn new(scenario: &Scenario) -> Result<Option<Self>, TwinError> {
        if scenario.policy.kind != scenario::PolicyKind::Maddpg {
            return Ok(None);
        }
        let err = |key: &str, why: String| TwinError::Policy {
            at: scenario.source.at(key),
            why,
        };
        let (map, frame) = marl::floor::uk().map_err(|e| err("policy.kind", e.to_string()))?;
        let actors = (0..2)
            .map(|i| match &scenario.policy.weights {
                Some(w) => {
                    let base = std::path::Path::new(&scenario.file)
                        .parent()
                        .unwrap_or(std::path::Path::new("."));
                    marl::actor::Actor::load(&base.join(w), i)
                }
                None => marl::actor::Actor::from_safetensors(crate::learned_policy::UK_WEIGHTS, i),
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| err("policy.weights", e.to_string()))?;
        for a in &actors {
            crate::learned_policy::check_actor(a).map_err(|e| err("policy.weights", e))?;
        }
        Ok(Some(Self {
            map: Arc::new(map),
            frame,
            actors,
        }))
    }
}

/// The levitation set-up shared by every run of a twin: levels and a prototype controller
/// (building its focus table runs the trap planner, so it is done once).
struct LevitationSetup {
    spec: LevitationSpec,
    table: LevelTable,
    controller: AcousticController,
}

/// Everything the level table and the controller's focus table depend on.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct PlanKey {
    board: acoustics::Board,
    model: acoustics::Acoustic,
    particle: acoustics::Particle,
    controller: acoustics::ControllerConfig,
    levels: usize,
    mapping: crate::levitation::HeightMapping,
    level_heights: crate::levitation::LevelHeights,
    fixed_height: Option<f64>,
    bead_dt: Option<f64>,
    field: String,
    /// The board's and bead's names as the scenario gives them: the table's notes quote them.
    board_name: String,
    bead_name: String,
}

type Built = std::sync::Arc<(LevelTable, AcousticController)>;

/// Trap plans made in this process. Both tables run the trap planner (about a second), so
/// trials, sweeps and tests that share a board and bead pay once; a handful of entries at most,
/// so a list compared by value serves.
fn plans() -> &'static std::sync::Mutex<Vec<(PlanKey, Built)>> {
    static PLANS: std::sync::OnceLock<std::sync::Mutex<Vec<(PlanKey, Built)>>> =
        std::sync::OnceLock::new();
    PLANS.get_or_init(Default::default)
}

/// The level table and the controller for `key`: from the plan on disk when there is one
/// ([`crate::trap_cache`]), else planned and stored. Either way the controller is built from
/// its plan, so a run starts from the same state whether the plan was cached or not.
fn planned(
    spec: &LevitationSpec,
    map: &FloorMap,
    field: &str,
    key: &PlanKey,
) -> Result<(LevelTable, AcousticController), String> {
    let key_text = serde_json::to_string(key).map_err(|e| e.to_string())?;
    let (table, plan) = match crate::trap_cache::load(&key_text) {
        Some(hit) => hit,
        None => {
            let table = LevelTable::build(spec, map, field)?;
            let c = AcousticController::new(
                spec.board.clone(),
                spec.model,
                spec.particle,
                spec.controller,
            )
            .map_err(|e| e.to_string())?;
            crate::trap_cache::store(&key_text, &table, &c.plan());
            (table, c.plan())
        }
    };
    let controller = AcousticController::from_plan(
        spec.board.clone(),
        spec.model,
        spec.particle,
        spec.controller,
        plan,
    )
    .map_err(|e| e.to_string())?;
    Ok((table, controller))
}

/// Forgets the plans made in this process, so that the next twin reads them from disk (or plans
/// again): what a new process does (the start-up benchmark).
pub fn forget_plans() {
    if let Ok(mut m) = plans().lock() {
        m.clear();
    }
}

impl LevitationSetup {
    fn new(scenario: &Scenario, map: &FloorMap) -> Result<Option<Self>, TwinError> {
        let Some(spec) = scenario.levitation.clone() else {
            return Ok(None);
        };
        let err = |why: String| TwinError::LevitationSetup {
            at: scenario.source.at("levitation"),
            why,
        };
        let key = PlanKey {
            board: spec.board.clone(),
            model: spec.model,
            particle: spec.particle,
            controller: spec.controller,
            levels: spec.levels,
            mapping: spec.mapping,
            level_heights: spec.level_heights,
            fixed_height: spec.fixed_height,
            bead_dt: spec.bead_dt,
            field: scenario.field.clone(),
            board_name: spec.board_name.clone(),
            bead_name: spec.bead_name.clone(),
        };
        let hit = plans()
            .lock()
            .ok()
            .and_then(|m| m.iter().find(|(k, _)| *k == key).map(|(_, b)| b.clone()));
        let built = match hit {
            Some(b) => b,
            None => {
                let b: Built =
                    std::sync::Arc::new(planned(&spec, map, &scenario.field, &key).map_err(err)?);
                if let Ok(mut m) = plans().lock() {
                    m.push((key, b.clone()));
                }
                b
            }
        };
        // φ's quantiles depend on the layer's values, not only its name: never from the memo.
        let mut table = built.0.clone();
        table.thresholds =
            crate::levitation::thresholds(&spec, map, &scenario.field).map_err(err)?;
        table
            .notes
            .extend(cap_note(&spec, &table, &built.1, &scenario.supervisor));
        Ok(Some(Self {
            spec,
            table,
            controller: built.1.clone(),
        }))
    }
}

/// Says so when the pressure limit is below what some level's trap makes at the probes: the cap
/// will scale those frames down, and a trap's force goes with the square of the scale.
fn cap_note(
    spec: &LevitationSpec,
    table: &LevelTable,
    controller: &AcousticController,
    cfg: &scenario::supervisor::SupervisorConfig,
) -> Option<String> {
    let cap = PressureCap::new(cfg, &spec.board, &spec.model).ok()?;
    let mut planner = controller.planner().clone();
    let c = spec.board.centre();
    let mut over: Vec<(usize, f64)> = Vec::new();
    for (k, level) in table.levels.iter().enumerate() {
        let Some(z) = level.report.focus_z else {
            continue;
        };
        let Ok(trap) = planner.trap([c[0], c[1], z]) else {
            continue;
        };
        let p = cap.pressure(&trap.activations);
        if p > cfg.pressure_limit {
            over.push((k + 1, p));
        }
    }
    let worst = over.iter().map(|&(_, p)| p).fold(0.0, f64::max);
    let scale = cfg.pressure_limit / worst;
    let levels: Vec<String> = over.iter().map(|(k, _)| k.to_string()).collect();
    (!over.is_empty()).then(|| format!(
        "supervisor.pressure_limit ({} Pa) is below the peak the traps of level(s) {} make at the probes (up to {worst:.0} Pa): the cap scales those frames to as little as {:.0} %, the trap's force to {:.0} % of what was planned, and the bead may drop",
        cfg.pressure_limit, levels.join(", "), 100.0 * scale, 100.0 * scale * scale))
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
    /// Peak |p| at the probe points (Pa) over every frame the board emitted: the cap scales a
    /// frame over the limit before it leaves, so this is at most the limit.
    pub peak_pressure: f64,
    /// The supervisor's limit on it (Pa).
    pub pressure_limit: f64,
    /// Smallest trap margin seen at a policy step (1 − demand/hold).
    pub min_margin: f64,
    pub interventions: u32,
    /// The bead's integration step (s), as chosen for the run: while it swings near its trap,
    /// and beyond ([`crate::levitation::LONG_STEP_AMPLITUDE_WAVELENGTHS`]), and the steps
    /// taken.
    pub bead_dt: f64,
    #[serde(default)]
    pub bead_dt_far: f64,
    #[serde(default)]
    pub bead_steps: u64,
    /// How many other boards' fields the bead felt (within `levitation.neighbour_range`, or
    /// fading out beyond it), on average over the robot steps it was held.
    #[serde(default)]
    pub neighbours_felt: f64,
    /// Largest distance of the bead from its trap's equilibrium (the board's axis laterally,
    /// the current focus's equilibrium vertically), m, at every bead step while it was held.
    pub max_trap_offset: f64,
    /// Whether the bead was simulated (false on a real board: its bead is not observed, and
    /// `survived` and `fidelity` say nothing).
    #[serde(default = "yes")]
    pub bead_simulated: bool,
    /// How the simulated bead's force was evaluated: interpolations, lattice nodes evaluated
    /// whole, recombined and brought up to date by a small change of drive, cells entered, direct
    /// evaluations near a source, new drives, clears
    /// (the force cache's counters; absent on a real board).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_cache: Option<acoustics::ForceCacheStats>,
}

fn yes() -> bool {
    true
}

/// Coverage task: whether each robot given no targets can reach none of them at all (as the
/// planner plans legs: the footprint with the clearance margin, relaxed only at its own cell).
fn stranded(
    scenario: &Scenario,
    map: &FloorMap,
    robots: &[CoverageRobot],
    routes: &[Vec<Waypoint>],
) -> Vec<bool> {
    robots
        .iter()
        .zip(routes)
        .map(|(r, route)| {
            let cfg = PlannerConfig {
                relax_radius: Some(0.0),
                ..PlannerConfig::new(r.footprint_radius)
            };
            route.is_empty()
                && scenario
                    .targets
                    .iter()
                    .all(|t| plan_route_with(&map.grid, &cfg, r.start, &[t.approach]).is_err())
        })
        .collect()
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
        let length = world::planner::path_length(&pts);
        legs.push(world::planner::RouteLeg {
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
        for (i, r) in scenario.robots.iter().enumerate() {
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
                                at: scenario.source.at(&format!("robots.{i}.route")),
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
        let learned = LearnedSetup::new(&scenario)?;
        Ok(Self {
            learned,
            stranded: vec![false; scenario.robots.len()],
            scenario,
            map,
            plans,
            routes,
            coverage_plan: None,
            weights,
            levitation,
            grid: Arc::new(map.grid.clone()),
            lab: None,
            interrupt: None,
        })
    }

    fn new_coverage(
        mut scenario: Scenario,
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
            at: scenario.source.at("task.targets"),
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
        let stranded = stranded(&scenario, map, &robots, &routes);
        for (r, _) in scenario.robots.iter().zip(&stranded).filter(|(_, &s)| s) {
            let note = format!(
                "robot `{}` can reach none of the targets from its start: it is reported as failed",
                r.id
            );
            scenario.notes.push(note);
        }
        Ok(Self {
            scenario,
            map,
            plans,
            routes,
            coverage_plan: Some(plan),
            weights,
            levitation,
            stranded,
            grid: Arc::new(map.grid.clone()),
            lab: None,
            interrupt: None,
            learned: None,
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

    /// [`Twin::run`] with an observer fed telemetry rows and events as the run goes: the
    /// simulated fleet, boards and policies, through the one loop.
    pub fn run_observed(
        &self,
        seed: u64,
        opts: RunOptions,
        observer: Option<&mut dyn RunObserver>,
        progress: impl FnMut(f64, f64),
    ) -> Result<RunOutput, TwinError> {
        if self.scenario.is_real() {
            return self.run_lab(seed, opts, observer, progress);
        }
        let mut world = self.sim_world(seed)?;
        let mut boards = self.sim_boards(&world, seed, |i| self.board_link(i))?;
        let boards = boards
            .iter_mut()
            .map(|b| b.as_mut().map(|b| b as &mut dyn Board))
            .collect();
        self.run_team(seed, &mut world, boards, opts, observer, progress)
    }

    /// Where robot `i`'s board frames go: its board's UDP address, if the scenario names one
    /// (a link that cannot open is reported once as a link-down event), else nowhere.
    pub fn board_link(&self, i: usize) -> Box<dyn acoustics::BoardLink> {
        let (Some(addr), Some(ls)) = (self.scenario.robots[i].link.board, self.levitation.as_ref())
        else {
            return Box::new(NullLink);
        };
        let board = &ls.spec.board;
        // No faster than the board takes frames.
        let rate = board.max_update_rate_hz.unwrap_or(1300.0);
        match acoustics::off_frame(board)
            .map_err(|e| acoustics::LinkError::Down(e.to_string()))
            .and_then(|off| acoustics::UdpLink::new(addr, rate, off))
        {
            Ok(link) => Box::new(link),
            Err(e) => Box::new(DownLink(e.to_string())),
        }
    }

    /// Real boards (one per robot that names a board address, with levitation on): the
    /// acoustic controller and the pressure cap, frames out over UDP.
    pub fn linked_boards(&self) -> Result<Vec<Option<LinkedBoard>>, TwinError> {
        let sc = &self.scenario;
        let Some(ls) = self.levitation.as_ref() else {
            return Ok(sc.robots.iter().map(|_| None).collect());
        };
        (0..sc.robots.len())
            .map(|i| {
                if sc.robots[i].link.board.is_none() {
                    return Ok(None);
                }
                let (level, cap) = self.board_start(ls, i)?;
                let mount = ls.spec.mount_height;
                let start = (level, ls.table.levels[level].commanded);
                LinkedBoard::new(ls.controller.clone(), self.board_link(i), cap, start, mount)
                    .map(Some)
                    .map_err(|why| self.board_error(i, why))
            })
            .collect()
    }

    /// Runs the scenario's policies on `fleet` with `boards`, through the one loop: the
    /// simulator's fleet or real robots, simulated boards or real ones.
    pub fn run_team<'a>(
        &self,
        seed: u64,
        fleet: &'a mut dyn Fleet,
        boards: Vec<Option<&'a mut dyn Board>>,
        opts: RunOptions,
        observer: Option<&mut dyn RunObserver>,
        progress: impl FnMut(f64, f64),
    ) -> Result<RunOutput, TwinError> {
        let sc = &self.scenario;
        let started = Instant::now();
        let spec = self.run_spec(opts);
        let mut team = Team {
            boards,
            fleet,
            policies: self.policies(),
        };
        let out = run_loop(&spec, &mut team, observer, progress).map_err(|e| match e {
            LoopError::Board { robot, why } => TwinError::Levitation {
                file: sc.file.clone(),
                robot,
                why,
            },
            LoopError::Fleet { robot, source } => TwinError::Backend {
                file: sc.file.clone(),
                robot,
                source,
            },
        })?;
        let wall = started.elapsed().as_secs_f64();
        let reports: Vec<Option<BoardReport>> = team
            .boards
            .iter()
            .map(|b| b.as_deref().map(|b| b.report()))
            .collect();
        Ok(self.output(seed, wall, out, &reports))
    }

    /// Runs of this twin end cleanly once `flag` is set (Ctrl-C).
    pub fn with_interrupt(mut self, flag: Arc<std::sync::atomic::AtomicBool>) -> Self {
        self.interrupt = Some(flag);
        self
    }

    pub(crate) fn interrupt_flag(&self) -> Arc<std::sync::atomic::AtomicBool> {
        self.interrupt.clone().unwrap_or_default()
    }

    /// What the loop needs of this twin's scenario.
    pub fn run_spec(&self, opts: RunOptions) -> RunSpec<'_> {
        let lev = self.levitation.as_ref();
        RunSpec {
            scenario: &self.scenario,
            map: self.map,
            field: self.field(),
            routes: &self.routes,
            display: lev.map(|l| &l.table),
            neighbour_range: lev.map_or(0.0, |l| l.spec.neighbour_range),
            carrier_hz: lev.map_or(0.0, |l| l.spec.model.transducer.frequency),
            keep_telemetry: opts.telemetry,
            interrupt: self.interrupt.as_deref(),
        }
    }

    /// The layer φ the robots sense.
    pub fn field(&self) -> &'m FieldLayer {
        self.map
            .layer(&self.scenario.field)
            .unwrap_or_else(|| self.map.population())
    }

    /// The simulated fleet: the robots on rapier2d among the coast's colliders.
    pub fn sim_world(&self, seed: u64) -> Result<SimWorld, TwinError> {
        let sc = &self.scenario;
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
        SimWorld::new(sc.world, &coast_boxes(&self.map.grid), robot_cfgs, seed).map_err(|source| {
            TwinError::World {
                file: sc.file.clone(),
                source,
            }
        })
    }

    /// One simulated board per robot (with levitation on), at the level φ gives its start, its
    /// frames going out on `link(robot index)`.
    pub fn sim_boards(
        &self,
        world: &SimWorld,
        seed: u64,
        link: impl Fn(usize) -> Box<dyn acoustics::BoardLink>,
    ) -> Result<Vec<Option<SimBoard>>, TwinError> {
        let sc = &self.scenario;
        let Some(ls) = self.levitation.as_ref() else {
            return Ok(sc.robots.iter().map(|_| None).collect());
        };
        (0..sc.robots.len())
            .map(|i| {
                let (level, cap) = self.board_start(ls, i)?;
                SimBoard::new(
                    &ls.spec,
                    &ls.table,
                    &ls.controller,
                    level,
                    world.last_motion(i),
                    &sc.floor,
                    seed.wrapping_add(i as u64),
                    link(i),
                    Some(cap),
                )
                .map(Some)
                .map_err(|why| self.board_error(i, why))
            })
            .collect()
    }

    /// Robot `i`'s board at the start: the level φ gives its start, and its pressure cap.
    fn board_start(
        &self,
        ls: &LevitationSetup,
        i: usize,
    ) -> Result<(usize, PressureCap), TwinError> {
        let sc = &self.scenario;
        let level = ls.table.level_of(self.field().at(sc.robots[i].start.xy()));
        let cap = PressureCap::new(&sc.supervisor, &ls.spec.board, &ls.spec.model)
            .map_err(|why| self.board_error(i, why))?;
        Ok((level, cap))
    }

    fn board_error(&self, i: usize, why: String) -> TwinError {
        TwinError::Levitation {
            file: self.scenario.file.clone(),
            robot: self.scenario.robots[i].id.clone(),
            why,
        }
    }

    /// Each robot's policy: the waypoint follower along its plan, recovering from bumper
    /// stops by backing off and replanning, and giving way to robots listed before it; or its
    /// script.
    pub fn policies(&self) -> Vec<Box<dyn Policy>> {
        let sc = &self.scenario;
        let max_radius = sc
            .robots
            .iter()
            .map(|r| r.profile.footprint_radius)
            .fold(0.0, f64::max);
        sc.robots
            .iter()
            .zip(self.plans.iter().zip(&self.routes))
            .enumerate()
            .map(|(index, (r, (plan, route)))| -> Box<dyn Policy> {
                let Some(p) = plan else {
                    return Box::new(ScriptPlayer::new(r.script.clone()));
                };
                // Pass each approach point close enough that the city is within tolerance.
                let tolerances: Vec<f64> = route
                    .iter()
                    .map(|w| (sc.tolerance - dist(w.approach, w.pos)).max(FOLLOWER_MIN_TOLERANCE))
                    .collect();
                let cfg = FollowerConfig::for_limits(r.profile.v_max, r.profile.w_max);
                if let Some(l) = &self.learned {
                    let goals = route.iter().map(|w| w.approach).collect();
                    let actor = l.actors[index % l.actors.len()].clone();
                    return Box::new(LearnedPolicy::new(
                        actor,
                        l.map.clone(),
                        l.frame,
                        cfg,
                        index,
                        goals,
                        tolerances,
                    ));
                }
                let follower = WaypointFollower::new(
                    cfg,
                    p.polyline(),
                    &p.waypoint_indices(),
                    tolerances.clone(),
                );
                let replanner = Replanner {
                    grid: self.grid.clone(),
                    config: PlannerConfig::new(r.profile.footprint_radius + sc.clearance_margin),
                };
                let goals = route.iter().map(|w| w.approach).collect();
                let recovering = Recovering::new(
                    follower,
                    cfg,
                    goals,
                    tolerances,
                    replanner,
                    RecoveryConfig::default(),
                );
                Box::new(GiveWay {
                    inner: recovering,
                    index,
                    reach: 2.0 * max_radius + GIVE_WAY_GAP,
                })
            })
            .collect()
    }

    /// The run's output: the loop's records summarised, with the boards' reports.
    fn output(
        &self,
        seed: u64,
        wall: f64,
        out: LoopOutput,
        reports: &[Option<BoardReport>],
    ) -> RunOutput {
        let sc = &self.scenario;
        let robots: Vec<RobotSummary> = out
            .records
            .iter()
            .zip(reports)
            .enumerate()
            .map(|(i, (rec, rep))| self.robot_summary(i, rec, rep.as_ref()))
            .collect();
        let coverage = self.coverage_summary(&out, &robots);
        let summary = RunSummary {
            scenario: sc.name.clone(),
            file: sc.file.clone(),
            seed,
            task: sc.task,
            policy: sc.policy.kind,
            success: coverage
                .as_ref()
                .map_or(robots.iter().all(|r| r.success), |c| c.success),
            sim_time: out.sim_time,
            wall_time: wall,
            real_time_factor: if wall > 0.0 {
                out.sim_time / wall
            } else {
                f64::INFINITY
            },
            steps: out.steps,
            robots,
            coverage,
            notes: sc
                .notes
                .iter()
                .chain(self.levitation.iter().flat_map(|ls| ls.table.notes.iter()))
                .cloned()
                .collect(),
            lab: None,
        };
        RunOutput {
            summary,
            telemetry: out.telemetry,
            events: out.events,
            coverage: out.coverage,
            plans: self.plans.clone(),
        }
    }

    fn robot_summary(
        &self,
        i: usize,
        rec: &RobotRecord,
        rep: Option<&BoardReport>,
    ) -> RobotSummary {
        let sc = &self.scenario;
        let r = &sc.robots[i];
        let success = match sc.task {
            TaskKind::Route | TaskKind::Coverage => {
                !self.stranded[i] && rec.waypoints.iter().all(|w| w.reached)
            }
            TaskKind::Script => rec.finish.is_some(),
        };
        let levitation = self
            .levitation
            .as_ref()
            .zip(rep)
            .zip(rec.safety.as_ref())
            .map(|((ls, rep), safety)| LevitationSummary {
                board: ls.spec.board_name.clone(),
                bead: ls.spec.bead_name.clone(),
                survived: rep.dropped.is_none(),
                dropped: rep.dropped.clone(),
                fidelity: rep.fidelity.clone(),
                level_heights: ls.table.levels.iter().map(|l| l.height).collect(),
                level_commanded: ls.table.levels.iter().map(|l| l.commanded).collect(),
                peak_pressure: safety.peak_pressure,
                pressure_limit: sc.supervisor.pressure_limit,
                min_margin: safety.min_margin,
                interventions: safety.interventions,
                bead_dt: rep.bead_dt,
                bead_dt_far: rep.bead_dt_far,
                bead_steps: rep.bead_steps,
                neighbours_felt: rep.neighbours_felt,
                max_trap_offset: rep.max_trap_offset,
                bead_simulated: rep.bead_simulated,
                force_cache: rep.force_cache,
            });
        RobotSummary {
            id: r.id.clone(),
            profile: r.profile.name.clone(),
            start: r.start.xy(),
            waypoints: rec.waypoints.clone(),
            success,
            planned_length: self.plans[i].as_ref().map(|p| p.length),
            distance: rec.distance,
            collisions: rec.collisions(),
            coast_collisions: rec.coast_collisions,
            robot_collisions: rec.robot_collisions,
            finish_time: rec.finish,
            longest_blocked: rec.longest_blocked,
            cells_visited: rec.visits.visited_count(),
            levitation,
        }
    }

    fn coverage_summary(
        &self,
        out: &LoopOutput,
        robots: &[RobotSummary],
    ) -> Option<CoverageSummary> {
        let plan = self.coverage_plan.as_ref()?;
        let sc = &self.scenario;
        let reached: Vec<String> = out
            .records
            .iter()
            .flat_map(|r| &r.waypoints)
            .filter(|w| w.reached)
            .map(|w| w.name.clone())
            .collect();
        let grid = &self.map.grid;
        let driven: f64 = out
            .covered
            .iter()
            .enumerate()
            .filter(|&(k, &c)| c && grid.is_free((k % grid.cols(), k / grid.cols())))
            .map(|(k, _)| self.weights[k])
            .sum();
        let used: f64 = robots.iter().map(|r| r.distance).sum();
        let budget = sc.budget.unwrap_or(f64::INFINITY);
        Some(CoverageSummary {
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
        })
    }
}
