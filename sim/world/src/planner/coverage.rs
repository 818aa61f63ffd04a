//! The coverage task (the paper's second task): a team of robots shares a set of target positions
//! (cities) and a path-length budget, and plans who visits what, in which order, to maximise
//! informative coverage.
//!
//! # Definitions
//!
//! * **Route** of robot k: its start, then its targets in order; each leg is planned by
//!   [`plan_leg`] for the robot's own footprint radius (A*, relaxed near both ends, smoothed). The
//!   **driven path** is the legs' polylines joined; a robot with no targets stays at its start.
//!   Its **length** is the driven path's length (m). Routes are open: robots do not return.
//! * **Budget** ([`Budget`]): a cap on the team's total length, on each robot's length, or both.
//! * **Informative coverage** of a plan: Σ w(c) over the land cells c whose centre lies within
//!   the sensing radius of *some* robot's driven path — each cell counted once per team, however
//!   many robots pass it. w is the caller's per-cell weight (|∇φ|, so cells where φ changes fast
//!   count more), row-major like [`OccupancyGrid::index`]; sea cells never count.
//! * **Achievable total**: the same sum over the land cells within the sensing radius of some cell
//!   a robot could reach at all (from its start, under its footprint rule relaxed at its start and
//!   at every target), budget aside. It bounds the coverage of every plan; the reported fraction is
//!   coverage / achievable (0 when nothing is achievable). It is not the budget-limited optimum.
//! * **Collisions**: no two routes may be in conflict as defined in [`super::conflict`] (robots
//!   start together and drive at one constant speed; a finished robot waits at its last target;
//!   bodies must stay ρa + ρb + margin apart for all pairs of moments within the time slack).
//!   This is a hard constraint of the planner; the final plan is checked again and the result
//!   reported in [`CoveragePlan::conflicts`].
//!
//! # Objective
//!
//! Plans are compared lexicographically: more targets reached first (visiting the cities is the
//! mission, and success needs them all), then more informative coverage, then a shorter total
//! length. Only plans within the budget and free of conflicts are ever considered.
//!
//! # Algorithm ([`plan_coverage`])
//!
//! 1. Legs: every robot-start → target and target → target leg, per distinct footprint radius,
//!    planned once; a leg that cannot be planned makes that step unavailable for those robots.
//! 2. Greedy insertion: repeatedly, over every unassigned target t, robot k and position i in k's
//!    route, evaluate inserting t there: feasible if all legs exist and the budget holds; score =
//!    marginal informative coverage of the team / extra metres (extra floored at 1 mm). Candidates
//!    are ranked by score (highest first), then fewer extra metres, then lowest t, k, i; the first
//!    one that creates no conflict is applied. Stop when no candidate is feasible.
//! 3. Local search, best improvement, until no move improves the plan (or `max_rounds`): 2-opt
//!    (reverse a stretch of one route), relocate (move a target to any position of any route),
//!    swap (exchange two targets between two robots), exchange (replace a visited target by an
//!    unvisited one), insert (an unvisited target anywhere). Moves are ranked by the objective,
//!    ties by their fixed enumeration order; the best conflict-free improving move is applied.
//! 4. Portfolio: the same local search also starts from [`baseline_plan`]; the better of the two
//!    results (objective above; greedy wins ties) is returned, so the planner never does worse than
//!    the baseline.
//!
//! Everything is deterministic: fixed enumeration orders, fixed tie rules, no hashing.

use serde::Serialize;

use super::astar::reachable_cells;
use super::conflict::{find_conflicts, pair_conflict, Conflict, ConflictCheck, Track};
use super::route::{plan_leg, PlannerConfig};
use super::{CostModel, Endpoint, Footprint, PlanError};
use crate::mapper::OccupancyGrid;

/// A robot of the team.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct CoverageRobot {
    /// Start position on the floor (m).
    pub start: [f64; 2],
    /// Footprint radius ρ (m).
    pub footprint_radius: f64,
}

/// The path-length budget: a cap on the team's total length, on each robot's length, or both
/// (`None` = no cap of that kind).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct Budget {
    /// Σ over robots of route length ≤ total (m).
    pub total: Option<f64>,
    /// Every robot's route length ≤ per_robot (m).
    pub per_robot: Option<f64>,
}

/// Slack on budget comparisons (m).
const BUDGET_EPS: f64 = 1e-9;

impl Budget {
    /// A cap on the team's total length.
    pub fn total(metres: f64) -> Self {
        Self {
            total: Some(metres),
            per_robot: None,
        }
    }

    /// The same cap on every robot's length.
    pub fn per_robot(metres: f64) -> Self {
        Self {
            total: None,
            per_robot: Some(metres),
        }
    }

    /// Whether route lengths `lengths` (one per robot) respect the budget.
    pub fn allows(&self, lengths: &[f64]) -> bool {
        self.total
            .is_none_or(|t| lengths.iter().sum::<f64>() <= t + BUDGET_EPS)
            && self
                .per_robot
                .is_none_or(|p| lengths.iter().all(|&l| l <= p + BUDGET_EPS))
    }
}

/// How the coverage task is planned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct CoverageConfig {
    /// Cells whose centre is within this distance (m) of a driven path are covered.
    pub sensing_radius: f64,
    /// Relaxation radius of every leg (see [`PlannerConfig::relax_radius`]).
    pub relax_radius: Option<f64>,
    /// The soft coast cost of every leg.
    pub cost: CostModel,
    /// The conflict check between robots.
    pub conflicts: ConflictCheck,
    /// At most this many improving moves in each local search.
    pub max_rounds: usize,
}

impl Default for CoverageConfig {
    /// Sensing radius 0.2 m (two cells), default leg planning and conflict check, 200 moves.
    fn default() -> Self {
        Self {
            sensing_radius: 0.2,
            relax_radius: None,
            cost: CostModel::default(),
            conflicts: ConflictCheck::default(),
            max_rounds: 200,
        }
    }
}

/// The coverage task's inputs.
#[derive(Debug, Clone, Copy)]
pub struct CoverageProblem<'a> {
    pub grid: &'a OccupancyGrid,
    pub robots: &'a [CoverageRobot],
    /// Target positions (m), shared by the team; each is visited by at most one robot.
    pub targets: &'a [[f64; 2]],
    /// Per-cell weights (|∇φ|), row-major, one per grid cell, finite and ≥ 0.
    pub weights: &'a [f64],
    pub budget: Budget,
}

/// One robot's part of a plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotRoute {
    /// Indices into the problem's targets, in visiting order.
    pub targets: Vec<usize>,
    /// The driven path (m): the start, then the smoothed legs joined.
    pub path: Vec<[f64; 2]>,
    /// Length of each leg (m), start → first target first.
    pub leg_lengths: Vec<f64>,
    /// Length of `path` (m).
    pub length: f64,
}

/// A plan for the coverage task and its figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoveragePlan {
    /// One route per robot, in the problem's order.
    pub robots: Vec<RobotRoute>,
    /// Targets visited by some robot, ascending.
    pub reached: Vec<usize>,
    /// Targets nobody visits, ascending.
    pub unreached: Vec<usize>,
    /// Informative coverage: Σ w over covered land cells.
    pub coverage: f64,
    /// The achievable total (module documentation).
    pub achievable: f64,
    /// coverage / achievable, or 0 when nothing is achievable.
    pub coverage_fraction: f64,
    /// Covered cells, row-major indices, ascending.
    pub covered_cells: Vec<usize>,
    pub budget: Budget,
    /// Σ of the robots' route lengths (m).
    pub budget_used: f64,
    /// Pairs of robots in conflict in this plan (empty for any plan the planner makes).
    pub conflicts: Vec<Conflict>,
    /// All targets reached, within the budget, with no conflicts.
    pub success: bool,
}

/// A planned leg with its covered cells.
#[derive(Debug, Clone)]
struct LegInfo {
    points: Vec<[f64; 2]>,
    length: f64,
    cover: Vec<u32>,
}

/// Precomputed legs and coverage sets for one problem.
struct Ctx<'a> {
    p: &'a CoverageProblem<'a>,
    cfg: &'a CoverageConfig,
    /// Radius class of each robot (robots with equal radii share legs).
    class_of: Vec<usize>,
    /// legs[class][from * T + to]: `from` is a node (robot starts 0..R, then targets R..R+T),
    /// `to` a target.
    legs: Vec<Vec<Option<LegInfo>>>,
    /// Cells covered by each robot standing at its start.
    start_cover: Vec<Vec<u32>>,
    /// Land mask.
    land: Vec<bool>,
    achievable: f64,
}

/// Row-major indices of the cells whose centre is within `radius` of the polyline.
fn covered_by(grid: &OccupancyGrid, points: &[[f64; 2]], radius: f64) -> Vec<u32> {
    let s = grid.cell_size();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d] - radius);
            hi[d] = hi[d].max(p[d] + radius);
        }
    }
    let range = |lo: f64, hi: f64, n: usize| {
        let a = ((lo / s - 0.5).floor().max(0.0)) as usize;
        let b = ((hi / s - 0.5).ceil().max(0.0) as usize).min(n - 1);
        a..=b
    };
    let mut out = Vec::new();
    for r in range(lo[1], hi[1], grid.rows()) {
        for c in range(lo[0], hi[0], grid.cols()) {
            let q = grid.cell_center((c, r));
            if distance_to_polyline(q, points) <= radius + 1e-12 {
                out.push(grid.index((c, r)) as u32);
            }
        }
    }
    out.sort_unstable();
    out
}

fn distance_to_polyline(q: [f64; 2], points: &[[f64; 2]]) -> f64 {
    if points.len() == 1 {
        return (q[0] - points[0][0]).hypot(q[1] - points[0][1]);
    }
    points
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let l2 = d[0] * d[0] + d[1] * d[1];
            let t = if l2 > 0.0 {
                (((q[0] - a[0]) * d[0] + (q[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (q[0] - a[0] - d[0] * t).hypot(q[1] - a[1] - d[1] * t)
        })
        .fold(f64::INFINITY, f64::min)
}

fn check_point(
    grid: &OccupancyGrid,
    point: [f64; 2],
    which: Endpoint,
) -> Result<(), Box<PlanError>> {
    match grid.cell_at(point) {
        None => Err(Box::new(PlanError::OffFloor { which, point })),
        Some(cell) if !grid.is_free(cell) => {
            Err(Box::new(PlanError::Blocked { which, point, cell }))
        }
        Some(_) => Ok(()),
    }
}

fn validate(p: &CoverageProblem, cfg: &CoverageConfig) -> Result<(), PlanError> {
    let g = p.grid;
    if p.robots.is_empty() {
        return Err(PlanError::NoRobots);
    }
    let n = g.cols() * g.rows();
    if p.weights.len() != n {
        return Err(PlanError::WeightsShape {
            expected: n,
            got: p.weights.len(),
        });
    }
    if let Some((index, &value)) = p
        .weights
        .iter()
        .enumerate()
        .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
    {
        return Err(PlanError::BadWeight { index, value });
    }
    let non_negative = |what, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(PlanError::BadParameter {
                what,
                value: v,
                expected: "a finite, non-negative number",
            })
        }
    };
    non_negative("sensing radius", cfg.sensing_radius)?;
    non_negative("conflict time slack", cfg.conflicts.time_slack)?;
    non_negative("conflict margin", cfg.conflicts.margin)?;
    if !(cfg.conflicts.step.is_finite() && cfg.conflicts.step > 0.0) {
        return Err(PlanError::BadParameter {
            what: "conflict sampling step",
            value: cfg.conflicts.step,
            expected: "a finite, positive number",
        });
    }
    if let Some(t) = p.budget.total {
        non_negative("total budget", t)?;
    }
    if let Some(b) = p.budget.per_robot {
        non_negative("per-robot budget", b)?;
    }
    for (robot, r) in p.robots.iter().enumerate() {
        let wrap = |source| PlanError::Robot { robot, source };
        Footprint::new(r.footprint_radius).map_err(|e| wrap(Box::new(e)))?;
        check_point(g, r.start, Endpoint::Start).map_err(wrap)?;
    }
    for (target, &t) in p.targets.iter().enumerate() {
        check_point(g, t, Endpoint::Goal).map_err(|source| PlanError::Target { target, source })?;
    }
    for a in 0..p.robots.len() {
        for b in a + 1..p.robots.len() {
            let (ra, rb) = (p.robots[a], p.robots[b]);
            let distance = (ra.start[0] - rb.start[0]).hypot(ra.start[1] - rb.start[1]);
            let required = ra.footprint_radius + rb.footprint_radius + cfg.conflicts.margin;
            if distance < required - 1e-9 {
                return Err(PlanError::StartsOverlap {
                    a,
                    b,
                    distance,
                    required,
                });
            }
        }
    }
    Ok(())
}

impl<'a> Ctx<'a> {
    fn new(p: &'a CoverageProblem<'a>, cfg: &'a CoverageConfig) -> Result<Self, PlanError> {
        validate(p, cfg)?;
        let g = p.grid;
        let (nr, nt) = (p.robots.len(), p.targets.len());
        // Radius classes in order of first appearance.
        let mut radii: Vec<f64> = Vec::new();
        let class_of: Vec<usize> = p
            .robots
            .iter()
            .map(|r| {
                let bits = r.footprint_radius.to_bits();
                match radii.iter().position(|x| x.to_bits() == bits) {
                    Some(i) => i,
                    None => {
                        radii.push(r.footprint_radius);
                        radii.len() - 1
                    }
                }
            })
            .collect();
        let node_point = |node: usize| {
            if node < nr {
                p.robots[node].start
            } else {
                p.targets[node - nr]
            }
        };
        let mut legs = Vec::with_capacity(radii.len());
        for (class, &radius) in radii.iter().enumerate() {
            let planner = PlannerConfig {
                footprint_radius: radius,
                relax_radius: cfg.relax_radius,
                cost: cfg.cost,
            };
            let mut table = vec![None; (nr + nt) * nt];
            for from in 0..nr + nt {
                if from < nr && class_of[from] != class {
                    continue;
                }
                for to in 0..nt {
                    if from == nr + to {
                        continue;
                    }
                    if let Ok(leg) = plan_leg(g, &planner, node_point(from), p.targets[to]) {
                        let cover = covered_by(g, &leg.points, cfg.sensing_radius);
                        table[from * nt + to] = Some(LegInfo {
                            length: leg.length,
                            points: leg.points,
                            cover,
                        });
                    }
                }
            }
            legs.push(table);
        }
        let start_cover = p
            .robots
            .iter()
            .map(|r| covered_by(g, &[r.start], cfg.sensing_radius))
            .collect();
        let land: Vec<bool> = (0..g.rows())
            .flat_map(|r| (0..g.cols()).map(move |c| (c, r)))
            .map(|cell| g.is_free(cell))
            .collect();
        let achievable = achievable_total(p, cfg, &land);
        Ok(Self {
            p,
            cfg,
            class_of,
            legs,
            start_cover,
            land,
            achievable,
        })
    }

    fn leg(&self, robot: usize, from: Option<usize>, to: usize) -> Option<&LegInfo> {
        let (nr, nt) = (self.p.robots.len(), self.p.targets.len());
        let node = from.map_or(robot, |t| nr + t);
        self.legs[self.class_of[robot]][node * nt + to].as_ref()
    }

    /// The legs of a route, or None if one is missing.
    fn route_legs(&self, robot: usize, route: &[usize]) -> Option<Vec<&LegInfo>> {
        let mut prev = None;
        route
            .iter()
            .map(|&t| {
                let leg = self.leg(robot, prev, t);
                prev = Some(t);
                leg
            })
            .collect()
    }

    fn route_length(&self, robot: usize, route: &[usize]) -> Option<f64> {
        self.route_legs(robot, route)
            .map(|legs| legs.iter().map(|l| l.length).sum())
    }

    fn path(&self, robot: usize, route: &[usize]) -> Vec<[f64; 2]> {
        let mut out = vec![self.p.robots[robot].start];
        for leg in self
            .route_legs(robot, route)
            .expect("routes use planned legs")
        {
            out.extend(leg.points.iter().skip(1));
        }
        out
    }

    /// Covered-cell mask of the team.
    fn covered(&self, routes: &[Vec<usize>]) -> Vec<bool> {
        let mut mask = vec![false; self.land.len()];
        for (k, route) in routes.iter().enumerate() {
            for &i in &self.start_cover[k] {
                mask[i as usize] = true;
            }
            for leg in self.route_legs(k, route).expect("routes use planned legs") {
                for &i in &leg.cover {
                    mask[i as usize] = true;
                }
            }
        }
        mask
    }

    fn coverage(&self, routes: &[Vec<usize>]) -> f64 {
        self.covered(routes)
            .iter()
            .zip(&self.land)
            .zip(self.p.weights)
            .filter(|((&c, &l), _)| c && l)
            .map(|(_, &w)| w)
            .sum()
    }

    /// Lengths of all routes if every leg exists and the budget holds.
    fn feasible_lengths(&self, routes: &[Vec<usize>]) -> Option<Vec<f64>> {
        let lengths: Option<Vec<f64>> = routes
            .iter()
            .enumerate()
            .map(|(k, r)| self.route_length(k, r))
            .collect();
        lengths.filter(|l| self.p.budget.allows(l))
    }

    fn key(&self, routes: &[Vec<usize>], lengths: &[f64]) -> Key {
        Key {
            targets: routes.iter().map(Vec::len).sum(),
            coverage: self.coverage(routes),
            length: lengths.iter().sum(),
        }
    }

    /// Whether the routes of robots in `changed` are free of conflicts with every other robot.
    fn conflict_free(&self, routes: &[Vec<usize>], changed: &[usize]) -> bool {
        let paths: Vec<Vec<[f64; 2]>> = routes
            .iter()
            .enumerate()
            .map(|(k, r)| self.path(k, r))
            .collect();
        let tracks: Vec<Track> = paths.iter().map(|p| Track::new(p)).collect();
        let radius = |k: usize| self.p.robots[k].footprint_radius;
        for a in 0..routes.len() {
            for b in a + 1..routes.len() {
                if !(changed.contains(&a) || changed.contains(&b)) {
                    continue;
                }
                if pair_conflict(
                    (a, &tracks[a], radius(a)),
                    (b, &tracks[b], radius(b)),
                    &self.cfg.conflicts,
                )
                .is_some()
                {
                    return false;
                }
            }
        }
        true
    }

    fn plan(&self, routes: Vec<Vec<usize>>) -> CoveragePlan {
        let robots: Vec<RobotRoute> = routes
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let leg_lengths: Vec<f64> = self
                    .route_legs(k, r)
                    .expect("routes use planned legs")
                    .iter()
                    .map(|l| l.length)
                    .collect();
                RobotRoute {
                    targets: r.clone(),
                    path: self.path(k, r),
                    length: leg_lengths.iter().sum(),
                    leg_lengths,
                }
            })
            .collect();
        let mut reached: Vec<usize> = routes.iter().flatten().copied().collect();
        reached.sort_unstable();
        let unreached: Vec<usize> = (0..self.p.targets.len())
            .filter(|t| reached.binary_search(t).is_err())
            .collect();
        let mask = self.covered(&routes);
        let covered_cells: Vec<usize> = (0..mask.len())
            .filter(|&i| mask[i] && self.land[i])
            .collect();
        let coverage = self.coverage(&routes);
        let lengths: Vec<f64> = robots.iter().map(|r| r.length).collect();
        let within = self.p.budget.allows(&lengths);
        let input: Vec<(&[[f64; 2]], f64)> = robots
            .iter()
            .zip(self.p.robots)
            .map(|(r, spec)| (r.path.as_slice(), spec.footprint_radius))
            .collect();
        let conflicts = find_conflicts(&input, &self.cfg.conflicts);
        let success = unreached.is_empty() && within && conflicts.is_empty();
        CoveragePlan {
            robots,
            reached,
            unreached,
            coverage,
            achievable: self.achievable,
            coverage_fraction: if self.achievable > 0.0 {
                coverage / self.achievable
            } else {
                0.0
            },
            covered_cells,
            budget: self.p.budget,
            budget_used: lengths.iter().sum(),
            conflicts,
            success,
        }
    }
}

/// The achievable total (module documentation).
fn achievable_total(p: &CoverageProblem, cfg: &CoverageConfig, land: &[bool]) -> f64 {
    let g = p.grid;
    let n = g.cols() * g.rows();
    let mut reach = vec![false; n];
    for r in p.robots {
        let planner = PlannerConfig {
            footprint_radius: r.footprint_radius,
            relax_radius: cfg.relax_radius,
            cost: cfg.cost,
        };
        let radius = planner.relax_radius_for(g);
        let mut fp = Footprint::new(r.footprint_radius)
            .expect("validated")
            .relaxed_at(r.start, radius);
        for &t in p.targets {
            fp = fp.relaxed_at(t, radius);
        }
        let start = g.cell_at(r.start).expect("validated");
        for (i, seen) in reachable_cells(g, &fp, start).into_iter().enumerate() {
            reach[i] |= seen;
        }
    }
    // A cell counts if its centre is within the sensing radius of a reachable cell's square.
    let s = g.cell_size();
    let span = (cfg.sensing_radius / s).ceil() as i64 + 1;
    let mut ok = vec![false; n];
    for i in (0..n).filter(|&i| reach[i]) {
        let (c0, r0) = ((i % g.cols()) as i64, (i / g.cols()) as i64);
        let (x0, y0) = (c0 as f64 * s, r0 as f64 * s);
        for r in (r0 - span)..=(r0 + span) {
            for c in (c0 - span)..=(c0 + span) {
                if !g.contains(c, r) {
                    continue;
                }
                let q = g.cell_center((c as usize, r as usize));
                let dx = (x0 - q[0]).max(0.0).max(q[0] - (x0 + s));
                let dy = (y0 - q[1]).max(0.0).max(q[1] - (y0 + s));
                if dx.hypot(dy) <= cfg.sensing_radius + 1e-12 {
                    ok[g.index((c as usize, r as usize))] = true;
                }
            }
        }
    }
    (0..n)
        .filter(|&i| ok[i] && land[i])
        .map(|i| p.weights[i])
        .sum()
}

/// The objective (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    targets: usize,
    coverage: f64,
    length: f64,
}

impl Key {
    /// Strictly better by the objective, with tolerances on the floating parts.
    fn better_than(&self, other: &Key, cov_eps: f64) -> bool {
        if self.targets != other.targets {
            return self.targets > other.targets;
        }
        if (self.coverage - other.coverage).abs() > cov_eps {
            return self.coverage > other.coverage;
        }
        self.length < other.length - 1e-9
    }

    /// Total order for ranking candidates (best first when sorted ascending).
    fn rank(&self, other: &Key) -> std::cmp::Ordering {
        other
            .targets
            .cmp(&self.targets)
            .then(other.coverage.total_cmp(&self.coverage))
            .then(self.length.total_cmp(&other.length))
    }
}

fn assigned(routes: &[Vec<usize>], nt: usize) -> Vec<bool> {
    let mut a = vec![false; nt];
    for &t in routes.iter().flatten() {
        a[t] = true;
    }
    a
}

/// Step 2 of the algorithm: greedy insertion by marginal coverage per metre.
fn greedy(ctx: &Ctx, mut routes: Vec<Vec<usize>>) -> Vec<Vec<usize>> {
    let nt = ctx.p.targets.len();
    loop {
        let Some(lengths) = ctx.feasible_lengths(&routes) else {
            return routes;
        };
        let base = ctx.coverage(&routes);
        let taken = assigned(&routes, nt);
        // (score, extra, t, k, i)
        let mut cands: Vec<(f64, f64, usize, usize, usize)> = Vec::new();
        for t in (0..nt).filter(|&t| !taken[t]) {
            for k in 0..routes.len() {
                for i in 0..=routes[k].len() {
                    let mut trial = routes.clone();
                    trial[k].insert(i, t);
                    let Some(new_len) = ctx.feasible_lengths(&trial) else {
                        continue;
                    };
                    let extra = new_len[k] - lengths[k];
                    let gain = ctx.coverage(&trial) - base;
                    cands.push((gain / extra.max(1e-3), extra, t, k, i));
                }
            }
        }
        cands.sort_by(|a, b| {
            b.0.total_cmp(&a.0)
                .then(a.1.total_cmp(&b.1))
                .then((a.2, a.3, a.4).cmp(&(b.2, b.3, b.4)))
        });
        let applied = cands.iter().find_map(|&(_, _, t, k, i)| {
            let mut trial = routes.clone();
            trial[k].insert(i, t);
            ctx.conflict_free(&trial, &[k]).then_some(trial)
        });
        match applied {
            Some(next) => routes = next,
            None => return routes,
        }
    }
}

/// A candidate plan produced by a local-search move: the new routes and the robots it changes.
type Move = (Vec<Vec<usize>>, Vec<usize>);

/// Every local-search move from `routes`, in the fixed enumeration order, with the robots it
/// changes.
fn moves(routes: &[Vec<usize>], nt: usize) -> Vec<Move> {
    let mut out = Vec::new();
    let nr = routes.len();
    let taken = assigned(routes, nt);
    // 2-opt: reverse routes[k][i..=j].
    for k in 0..nr {
        for i in 0..routes[k].len() {
            for j in i + 1..routes[k].len() {
                let mut r = routes.to_vec();
                r[k][i..=j].reverse();
                out.push((r, vec![k]));
            }
        }
    }
    // Relocate: remove routes[k][i], insert into routes[k2] at j.
    for k in 0..nr {
        for i in 0..routes[k].len() {
            for k2 in 0..nr {
                let slots = routes[k2].len() + usize::from(k2 != k);
                for j in 0..slots {
                    if k2 == k && j == i {
                        continue;
                    }
                    let mut r = routes.to_vec();
                    let t = r[k].remove(i);
                    r[k2].insert(j, t);
                    out.push((r, if k == k2 { vec![k] } else { vec![k, k2] }));
                }
            }
        }
    }
    // Swap between two robots.
    for k in 0..nr {
        for k2 in k + 1..nr {
            for i in 0..routes[k].len() {
                for j in 0..routes[k2].len() {
                    let mut r = routes.to_vec();
                    let (a, b) = (r[k][i], r[k2][j]);
                    r[k][i] = b;
                    r[k2][j] = a;
                    out.push((r, vec![k, k2]));
                }
            }
        }
    }
    // Exchange a visited target for an unvisited one; insert an unvisited one.
    for u in (0..nt).filter(|&u| !taken[u]) {
        for k in 0..nr {
            for i in 0..routes[k].len() {
                let mut r = routes.to_vec();
                r[k][i] = u;
                out.push((r, vec![k]));
            }
            for i in 0..=routes[k].len() {
                let mut r = routes.to_vec();
                r[k].insert(i, u);
                out.push((r, vec![k]));
            }
        }
    }
    out
}

/// Step 3: best-improvement local search.
fn local_search(ctx: &Ctx, mut routes: Vec<Vec<usize>>) -> Vec<Vec<usize>> {
    let nt = ctx.p.targets.len();
    let cov_eps = 1e-9 * ctx.achievable.max(1.0);
    for _ in 0..ctx.cfg.max_rounds {
        let Some(lengths) = ctx.feasible_lengths(&routes) else {
            break;
        };
        let current = ctx.key(&routes, &lengths);
        let mut improving: Vec<(Key, usize, Move)> = moves(&routes, nt)
            .into_iter()
            .enumerate()
            .filter_map(|(order, (r, changed))| {
                let l = ctx.feasible_lengths(&r)?;
                let key = ctx.key(&r, &l);
                key.better_than(&current, cov_eps)
                    .then_some((key, order, (r, changed)))
            })
            .collect();
        improving.sort_by(|a, b| a.0.rank(&b.0).then(a.1.cmp(&b.1)));
        match improving
            .into_iter()
            .find(|(_, _, (r, changed))| ctx.conflict_free(r, changed))
        {
            Some((_, _, (r, _))) => routes = r,
            None => break,
        }
    }
    routes
}

/// The trivial baseline: targets in index order, each appended to the end of the route of the
/// robot whose appended leg is shortest (ties: lowest robot index) among those where the append
/// keeps the plan within the budget and free of conflicts; a target no robot can take is skipped.
fn baseline_routes(ctx: &Ctx) -> Vec<Vec<usize>> {
    let nr = ctx.p.robots.len();
    let mut routes = vec![Vec::new(); nr];
    for t in 0..ctx.p.targets.len() {
        let mut options: Vec<(f64, usize)> = (0..nr)
            .filter_map(|k| {
                let leg = ctx.leg(k, routes[k].last().copied(), t)?;
                let mut trial = routes.clone();
                trial[k].push(t);
                ctx.feasible_lengths(&trial)?;
                Some((leg.length, k))
            })
            .collect();
        options.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        if let Some(k) = options.into_iter().map(|(_, k)| k).find(|&k| {
            let mut trial = routes.clone();
            trial[k].push(t);
            ctx.conflict_free(&trial, &[k])
        }) {
            routes[k].push(t);
        }
    }
    routes
}

/// The trivial baseline plan (see the algorithm notes in the module documentation): no coverage
/// awareness and no reordering. Useful as a reference figure.
pub fn baseline_plan(
    problem: &CoverageProblem,
    config: &CoverageConfig,
) -> Result<CoveragePlan, PlanError> {
    let ctx = Ctx::new(problem, config)?;
    Ok(ctx.plan(baseline_routes(&ctx)))
}

/// Plans the coverage task (module documentation: definitions, objective, algorithm).
///
/// Errors: no robots, weights of the wrong shape or value, bad parameters, a robot start or a
/// target off the floor or in the sea (wrapped in [`PlanError::Robot`] / [`PlanError::Target`]),
/// robots starting on top of each other. Targets no robot can reach, or that do not fit in the
/// budget, are not errors: they are reported in [`CoveragePlan::unreached`] and `success` is false.
pub fn plan_coverage(
    problem: &CoverageProblem,
    config: &CoverageConfig,
) -> Result<CoveragePlan, PlanError> {
    let ctx = Ctx::new(problem, config)?;
    let empty = vec![Vec::new(); problem.robots.len()];
    let ours = local_search(&ctx, greedy(&ctx, empty));
    let base = local_search(&ctx, baseline_routes(&ctx));
    let cov_eps = 1e-9 * ctx.achievable.max(1.0);
    let key = |r: &[Vec<usize>]| {
        let l = ctx.feasible_lengths(r).expect("plans stay feasible");
        ctx.key(r, &l)
    };
    let best = if key(&base).better_than(&key(&ours), cov_eps) {
        base
    } else {
        ours
    };
    Ok(ctx.plan(best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testutil::open;
    use proptest::prelude::*;

    fn uniform(g: &OccupancyGrid, w: f64) -> Vec<f64> {
        vec![w; g.cols() * g.rows()]
    }

    fn problem<'a>(
        g: &'a OccupancyGrid,
        robots: &'a [CoverageRobot],
        targets: &'a [[f64; 2]],
        weights: &'a [f64],
        budget: Budget,
    ) -> CoverageProblem<'a> {
        CoverageProblem {
            grid: g,
            robots,
            targets,
            weights,
            budget,
        }
    }

    fn robot(start: [f64; 2]) -> CoverageRobot {
        CoverageRobot {
            start,
            footprint_radius: 0.1,
        }
    }

    #[test]
    fn budget_rules() {
        assert!(Budget::default().allows(&[1e9]));
        assert!(Budget::total(3.0).allows(&[1.0, 2.0]));
        assert!(!Budget::total(3.0).allows(&[1.0, 2.1]));
        assert!(Budget::per_robot(2.0).allows(&[2.0, 2.0]));
        assert!(!Budget::per_robot(2.0).allows(&[0.0, 2.1]));
        let both = Budget {
            total: Some(3.0),
            per_robot: Some(2.0),
        };
        assert!(!both.allows(&[2.0, 1.5]) && both.allows(&[2.0, 1.0]));
    }

    /// One robot in the middle of an open 4 m × 1 m strip, a target 1.5 m to each side; budget
    /// for one of them. The east half is where φ changes fast (weight 1 vs 0.01), so the right
    /// choice is the east target; the baseline takes target 0 (west) by index order.
    #[test]
    fn picks_the_informative_target_when_the_budget_allows_one() {
        let g = open(40, 10, 0.1);
        let weights: Vec<f64> = (0..g.rows())
            .flat_map(|r| (0..g.cols()).map(move |c| (c, r)))
            .map(|(c, _)| if c >= 20 { 1.0 } else { 0.01 })
            .collect();
        let robots = [robot([2.0, 0.5])];
        let targets = [[0.5, 0.5], [3.5, 0.5]];
        let p = problem(&g, &robots, &targets, &weights, Budget::total(2.0));
        let cfg = CoverageConfig::default();
        let base = baseline_plan(&p, &cfg).unwrap();
        assert_eq!(base.robots[0].targets, vec![0]);
        let plan = plan_coverage(&p, &cfg).unwrap();
        assert_eq!(plan.robots[0].targets, vec![1]);
        assert_eq!(
            (plan.reached.clone(), plan.unreached.clone()),
            (vec![1], vec![0])
        );
        assert!(!plan.success);
        assert!(
            plan.coverage > 2.0 * base.coverage,
            "{} vs {}",
            plan.coverage,
            base.coverage
        );
        assert!(plan.budget_used <= 2.0 && (plan.budget_used - 1.5).abs() < 1e-9);
        assert!(plan.coverage_fraction > 0.0 && plan.coverage_fraction <= 1.0);
        assert!(plan.conflicts.is_empty());
    }

    /// Target 0 far east, target 1 halfway there: index order (baseline) drives to 0 and back to
    /// 1 and runs out of budget; inserting 1 before 0 reaches both.
    #[test]
    fn ordering_reaches_all_targets_where_index_order_cannot() {
        let g = open(40, 10, 0.1);
        let w = uniform(&g, 1.0);
        let robots = [robot([0.5, 0.5])];
        let targets = [[3.5, 0.5], [2.0, 0.5]];
        let p = problem(&g, &robots, &targets, &w, Budget::per_robot(3.2));
        let cfg = CoverageConfig::default();
        let base = baseline_plan(&p, &cfg).unwrap();
        assert_eq!(base.reached, vec![0]);
        let plan = plan_coverage(&p, &cfg).unwrap();
        assert_eq!(plan.robots[0].targets, vec![1, 0]);
        assert!(plan.success, "{plan:?}");
        assert!((plan.budget_used - 3.0).abs() < 1e-6);
    }

    /// Two robots at opposite ends with a per-robot budget: each takes the targets on its side,
    /// and they do not meet in the middle.
    #[test]
    fn two_robots_split_the_targets() {
        let g = open(40, 10, 0.1);
        let w = uniform(&g, 1.0);
        let robots = [robot([0.5, 0.5]), robot([3.5, 0.5])];
        let targets = [[3.0, 0.3], [1.0, 0.7], [1.6, 0.5], [2.4, 0.5]];
        let p = problem(&g, &robots, &targets, &w, Budget::per_robot(1.5));
        let plan = plan_coverage(&p, &CoverageConfig::default()).unwrap();
        assert!(plan.success, "{plan:?}");
        let mut a = plan.robots[0].targets.clone();
        a.sort_unstable();
        let mut b = plan.robots[1].targets.clone();
        b.sort_unstable();
        assert_eq!((a, b), (vec![1, 2], vec![0, 3]));
        assert!(plan.conflicts.is_empty());
        // Deterministic.
        assert_eq!(plan_coverage(&p, &CoverageConfig::default()).unwrap(), plan);
    }

    /// Two robots whose direct routes cross at the same moment: the planner must not return that.
    #[test]
    fn crossing_routes_at_the_same_time_are_avoided() {
        let g = open(30, 30, 0.1);
        let w = uniform(&g, 1.0);
        // Robot 0 west → target 0 east; robot 1 south → target 1 north; both cross the centre
        // at s ≈ 1.2.
        let robots = [robot([0.3, 1.5]), robot([1.5, 0.3])];
        let targets = [[2.7, 1.5], [1.5, 2.7]];
        let cfg = CoverageConfig::default();
        let p = problem(&g, &robots, &targets, &w, Budget::default());
        let plan = plan_coverage(&p, &cfg).unwrap();
        assert!(plan.conflicts.is_empty(), "{:?}", plan.conflicts);
        // The straight assignment would collide at the centre.
        let straight = [[robots[0].start, targets[0]], [robots[1].start, targets[1]]];
        let input: Vec<(&[[f64; 2]], f64)> = straight.iter().map(|p| (p.as_slice(), 0.1)).collect();
        assert_eq!(find_conflicts(&input, &cfg.conflicts).len(), 1);
        // Every target is still reached (the planner finds orders or assignments that work).
        assert!(plan.success, "{plan:?}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let g = OccupancyGrid::from_fn(10, 10, 0.1, |c, _| c < 8);
        let w = uniform(&g, 1.0);
        let cfg = CoverageConfig::default();
        let rs = [robot([0.5, 0.5])];
        let ts = [[0.95, 0.5]];
        assert!(matches!(
            plan_coverage(&problem(&g, &rs, &ts, &w, Budget::default()), &cfg),
            Err(PlanError::Target { target: 0, .. })
        ));
        assert!(matches!(
            plan_coverage(&problem(&g, &rs, &[], &w[1..], Budget::default()), &cfg),
            Err(PlanError::WeightsShape { .. })
        ));
        let mut bad = w.clone();
        bad[7] = -1.0;
        assert!(matches!(
            plan_coverage(&problem(&g, &rs, &[], &bad, Budget::default()), &cfg),
            Err(PlanError::BadWeight { index: 7, .. })
        ));
        let close = [robot([0.3, 0.3]), robot([0.4, 0.35])];
        assert!(matches!(
            plan_coverage(&problem(&g, &close, &[], &w, Budget::default()), &cfg),
            Err(PlanError::StartsOverlap { a: 0, b: 1, .. })
        ));
        assert!(matches!(
            plan_coverage(&problem(&g, &[], &[], &w, Budget::default()), &cfg),
            Err(PlanError::NoRobots)
        ));
        let at_sea = [robot([0.85, 0.5])];
        assert!(matches!(
            plan_coverage(&problem(&g, &at_sea, &[], &w, Budget::default()), &cfg),
            Err(PlanError::Robot { robot: 0, .. })
        ));
    }

    #[test]
    fn coverage_counts_land_cells_near_the_path_once() {
        // Land is columns 0..8; the strip beyond is sea with a large weight that must not count.
        let g = OccupancyGrid::from_fn(10, 6, 0.1, |c, _| c < 8);
        let mut w = uniform(&g, 1.0);
        for r in 0..6 {
            w[r * 10 + 8] = 100.0;
            w[r * 10 + 9] = 100.0;
        }
        let rs = [robot([0.25, 0.25])];
        let ts = [[0.65, 0.25]];
        let cfg = CoverageConfig {
            sensing_radius: 0.1,
            ..Default::default()
        };
        let plan = plan_coverage(&problem(&g, &rs, &ts, &w, Budget::default()), &cfg).unwrap();
        // Every covered cell is land and within the sensing radius of the driven path, and with
        // unit weights on land the coverage is the number of covered cells.
        for &i in &plan.covered_cells {
            let (c, r) = (i % 10, i / 10);
            let q = g.cell_center((c, r));
            assert!(distance_to_polyline(q, &plan.robots[0].path) <= 0.1 + 1e-12);
            assert!(c < 8, "sea cell {c},{r} counted");
        }
        assert!((plan.coverage - plan.covered_cells.len() as f64).abs() < 1e-9);
        assert!(plan.coverage_fraction <= 1.0);
    }

    /// Free-cell mask, robot start cells, target cells, budget, per-robot?, weights.
    type Case = (
        Vec<bool>,
        Vec<(usize, usize)>,
        Vec<(usize, usize)>,
        f64,
        bool,
        Vec<f64>,
    );

    fn arb_case() -> impl Strategy<Value = Case> {
        (
            proptest::collection::vec(proptest::bool::weighted(0.85), 14 * 10),
            proptest::collection::vec((0usize..14, 0usize..10), 1..3),
            proptest::collection::vec((0usize..14, 0usize..10), 0..5),
            0.0f64..3.0,
            any::<bool>(),
            proptest::collection::vec(0.0f64..2.0, 14 * 10),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]
        #[test]
        fn plans_respect_the_budget_and_visit_each_target_at_most_once(
            (cells, starts, goals, budget, per_robot, w) in arb_case()
        ) {
            let force: Vec<_> = starts.iter().chain(&goals).copied().collect();
            let g = OccupancyGrid::from_fn(14, 10, 0.1, |c, r| cells[r * 14 + c] || force.contains(&(c, r)));
            let mut robots: Vec<CoverageRobot> = Vec::new();
            for &s in &starts {
                let p = g.cell_center(s);
                if robots.iter().all(|r| (r.start[0] - p[0]).hypot(r.start[1] - p[1]) >= 0.2) {
                    robots.push(CoverageRobot { start: p, footprint_radius: 0.05 + 0.05 * (robots.len() % 2) as f64 });
                }
            }
            let targets: Vec<[f64; 2]> = goals.iter().map(|&c| g.cell_center(c)).collect();
            let budget = if per_robot { Budget::per_robot(budget) } else { Budget::total(budget) };
            let cfg = CoverageConfig { max_rounds: 20, ..Default::default() };
            let p = problem(&g, &robots, &targets, &w, budget);
            let plan = plan_coverage(&p, &cfg).unwrap();
            let lengths: Vec<f64> = plan.robots.iter().map(|r| r.length).collect();
            prop_assert!(budget.allows(&lengths), "{:?} over {:?}", lengths, budget);
            for r in &plan.robots {
                prop_assert!((r.length - crate::planner::path_length(&r.path)).abs() < 1e-9);
            }
            let mut seen = vec![0usize; targets.len()];
            for &t in plan.robots.iter().flat_map(|r| &r.targets) {
                seen[t] += 1;
            }
            prop_assert!(seen.iter().all(|&n| n <= 1), "{:?}", seen);
            prop_assert_eq!(plan.reached.len() + plan.unreached.len(), targets.len());
            prop_assert!(plan.conflicts.is_empty());
            prop_assert!(plan.coverage <= plan.achievable + 1e-9);
            prop_assert_eq!(plan.success, plan.unreached.is_empty());
            let base = baseline_plan(&p, &cfg).unwrap();
            prop_assert!(
                plan.reached.len() > base.reached.len()
                    || (plan.reached.len() == base.reached.len() && plan.coverage >= base.coverage - 1e-9),
                "planner {:?}/{} below baseline {:?}/{}", plan.reached, plan.coverage, base.reached, base.coverage
            );
        }
    }
}
