//! A parsed scenario checked against its map: every number against its range
//! ([`crate::keys`]), then what only the map can say (cities, land, room for the body, the
//! levitation presets), so that a scenario that cannot run is refused before the run.

use crate::keys;
use crate::levitation::LevitationSpec;
use crate::PolicyKind;
use crate::{
    line_of, Ctx, LevitationSection, RobotSection, RobotSpec, Scenario, ScenarioError,
    ScenarioFile, Source, TaskKind, Waypoint, FOLLOWER_MIN_TOLERANCE,
};
use robots::{Pose2, RobotProfile, SimWorldConfig};
use std::path::Path;
use toml::Spanned;
use world::mapper::{FloorMap, OccupancyGrid};

/// Largest scenario, sweep or board file read (bytes): hand-written files are a few kB.
pub const MAX_FILE_BYTES: u64 = 4 << 20;

/// Most robots, route waypoints per robot and script commands per robot a scenario may hold.
pub const MAX_ROBOTS: usize = 100;
pub const MAX_ROUTE: usize = 1000;
pub const MAX_SCRIPT: usize = 100_000;
/// Most extra φ layers a scenario may load.
pub const MAX_LAYERS: usize = 16;

impl Scenario {
    /// Reads, parses and resolves a scenario file against its map.
    pub fn load(path: &Path) -> Result<(Scenario, FloorMap), ScenarioError> {
        let text = crate::read_scenario_text(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_str(&text, &path.display().to_string(), base)
    }

    /// Parses and resolves scenario text; relative layer paths resolve against `base`.
    pub fn from_str(
        text: &str,
        file: &str,
        base: &Path,
    ) -> Result<(Scenario, FloorMap), ScenarioError> {
        let sf = ScenarioFile::parse(text, file)?;
        let cx = Ctx { file, text, base };
        check_ranges(&cx)?;
        let map = load_map(&sf, &cx)?;
        let scenario = Self::resolve(&sf, &cx, &map)?;
        Ok((scenario, map))
    }

    fn resolve(sf: &ScenarioFile, cx: &Ctx, map: &FloorMap) -> Result<Scenario, ScenarioError> {
        let rates = *sf.rates.get_ref();
        let duration = *sf.duration.get_ref();
        if duration * rates.base_hz < 1.0 {
            return Err(cx.err(
                sf.duration.span(),
                "duration",
                format!("{duration} s is shorter than one base step (1/rates.base_hz = {} s): nothing would run", 1.0 / rates.base_hz),
            ));
        }
        if rates.policy_hz > rates.base_hz {
            return Err(cx.at(
                "rates.policy_hz",
                "expected at most rates.base_hz: the policy cannot outpace base_ctrl",
            ));
        }
        if sf.policy.kind == PolicyKind::Maddpg && *sf.task.kind.get_ref() != TaskKind::Route {
            return Err(cx.at(
                "policy.kind",
                "the maddpg policy drives route tasks (task.kind = \"route\"); coverage and scripts use the planner",
            ));
        }
        let field = sf.map.field.get_ref().clone();
        if map.layer(&field).is_none() {
            let known: Vec<&String> = map.layers.keys().collect();
            return Err(cx.err(
                sf.map.field.span(),
                "map.field",
                format!("no layer `{field}`; the map has {known:?}"),
            ));
        }
        let mut world = SimWorldConfig {
            dt: 1.0 / rates.base_hz,
            ..Default::default()
        };
        if let Some(v) = sf.world.penetration_tolerance {
            world.penetration_tolerance = v;
        }
        if let Some(v) = sf.world.contact_debounce {
            world.contact_debounce = v;
        }
        let mut notes = Vec::new();
        let robots = resolve_robots(sf, cx, map, &mut notes)?;
        let targets = resolve_targets(sf, cx, map, &robots)?;
        let budget = sf.task.budget.as_ref().map(|b| *b.get_ref());
        if *sf.task.kind.get_ref() == TaskKind::Coverage && (targets.is_empty() || budget.is_none())
        {
            return Err(cx.err(
                sf.task.kind.span(),
                "task",
                "the coverage task needs `targets` (cities) and a `budget` (m)",
            ));
        }
        notes.extend(moved_city_notes(map, &robots, &targets));
        let links: Vec<_> = robots.iter().map(|r| r.link.clone()).collect();
        let lab = crate::lab::check_team(sf, cx, &links)?;
        Ok(Scenario {
            file: cx.file.into(),
            source: Source::new(cx.file, cx.text, &[]),
            name: sf.name.clone(),
            description: sf.description.clone(),
            seed: sf.seed,
            duration,
            task: *sf.task.kind.get_ref(),
            tolerance: *sf.task.tolerance.get_ref(),
            clearance_margin: *sf.task.clearance_margin.get_ref(),
            targets,
            budget,
            sensing_radius: sf.task.sensing_radius,
            robots,
            rates,
            world,
            outputs: sf.outputs.clone(),
            levitation: resolve_levitation(&sf.levitation, cx)?,
            floor: check_floor(&sf.floor, cx)?,
            supervisor: sf.supervisor,
            field,
            layers: sf
                .map
                .layers
                .iter()
                .map(|(k, v)| (k.clone(), v.get_ref().clone()))
                .collect(),
            notes,
            policy: sf.policy.clone(),
            lab,
        })
    }
}

/// Every number of the file against its key's range, named by its own line.
fn check_ranges(cx: &Ctx) -> Result<(), ScenarioError> {
    let table: toml::Table =
        toml::from_str(cx.text).map_err(|e| crate::syntax_error(&e, cx.text, cx.file))?;
    keys::check_table(&table).map_err(|e| cx.at(&e.path, e.message))
}

fn load_map(sf: &ScenarioFile, cx: &Ctx) -> Result<FloorMap, ScenarioError> {
    if sf.map.name.get_ref() != "uk" {
        return Err(cx.err(
            sf.map.name.span(),
            "map.name",
            format!("unknown map `{}`; expected \"uk\"", sf.map.name.get_ref()),
        ));
    }
    let mut map = FloorMap::uk().map_err(|source| ScenarioError::Map {
        file: cx.file.into(),
        source,
    })?;
    if sf.map.layers.len() > MAX_LAYERS {
        let n = sf.map.layers.len();
        return Err(cx.at(
            "map.layers",
            format!("{n} layers: expected at most {MAX_LAYERS}"),
        ));
    }
    for (name, path) in &sf.map.layers {
        let p = cx.base.join(path.get_ref());
        map.load_layer_csv(name, &p)
            .map_err(|e| cx.err(path.span(), format!("map.layers.{name}"), e.to_string()))?;
    }
    Ok(map)
}

/// A city by name, or an error listing the map's cities.
fn city(
    cx: &Ctx,
    map: &FloorMap,
    name: &Spanned<String>,
    field: &str,
) -> Result<(String, [f64; 2]), ScenarioError> {
    map.city(name.get_ref())
        .map(|c| (c.name.clone(), c.pos))
        .ok_or_else(|| {
            let known: Vec<&str> = map.cities.iter().map(|c| c.name.as_str()).collect();
            cx.err(
                name.span(),
                field,
                format!(
                    "unknown city `{}`; expected one of: {}",
                    name.get_ref(),
                    known.join(", ")
                ),
            )
        })
}

fn resolve_robots(
    sf: &ScenarioFile,
    cx: &Ctx,
    map: &FloorMap,
    notes: &mut Vec<String>,
) -> Result<Vec<RobotSpec>, ScenarioError> {
    let n = sf.robots.get_ref().len();
    if !(1..=MAX_ROBOTS).contains(&n) {
        return Err(cx.err(
            sf.robots.span(),
            "robots",
            format!("{n} [[robots]] entries: expected 1 to {MAX_ROBOTS}"),
        ));
    }
    let mut robots: Vec<RobotSpec> = Vec::new();
    for (i, r) in sf.robots.get_ref().iter().enumerate() {
        let id = r.id.get_ref().trim().to_string();
        if id.is_empty() || robots.iter().any(|s| s.id == id) {
            return Err(cx.err(
                r.id.span(),
                format!("robots[{i}].id"),
                format!("expected a unique, non-empty id, got `{id}`"),
            ));
        }
        let spec = resolve_robot(sf, cx, map, i, id, notes)?;
        if let Some(other) = robots.iter().find(|o| {
            o.start
                .xy()
                .iter()
                .zip(spec.start.xy())
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
                < o.profile.footprint_radius + spec.profile.footprint_radius
        }) {
            let path = if r.start.is_some() {
                "start"
            } else {
                "start_pose"
            };
            return Err(cx.at(
                &format!("robots.{i}.{path}"),
                format!("robot `{}` would start overlapping robot `{}`: their bodies ({} m and {} m radius) need more room between the starts", spec.id, other.id, spec.profile.footprint_radius, other.profile.footprint_radius),
            ));
        }
        robots.push(spec);
    }
    Ok(robots)
}

fn resolve_robot(
    sf: &ScenarioFile,
    cx: &Ctx,
    map: &FloorMap,
    i: usize,
    id: String,
    notes: &mut Vec<String>,
) -> Result<RobotSpec, ScenarioError> {
    let r = &sf.robots.get_ref()[i];
    let f = |name: &str| format!("robots[{i}].{name}");
    let margin = *sf.task.clearance_margin.get_ref();
    let tolerance = *sf.task.tolerance.get_ref();
    let profile = RobotProfile::preset(r.profile.get_ref())
        .and_then(|p| p.with(&r.overrides))
        .map_err(|e| cx.err(r.profile.span(), f("profile"), e.to_string()))?;
    let (start, start_name) = resolve_start(cx, map, r, i, &profile, margin, &id, notes)?;
    if r.route.len() > MAX_ROUTE || r.script.get_ref().len() > MAX_SCRIPT {
        let (key, n, max) = if r.route.len() > MAX_ROUTE {
            ("route", r.route.len(), MAX_ROUTE)
        } else {
            ("script", r.script.get_ref().len(), MAX_SCRIPT)
        };
        let msg = format!("{n} entries: expected at most {max}");
        return Err(cx.at(&format!("robots.{i}.{key}"), msg));
    }
    let mut route = Vec::new();
    for w in &r.route {
        let (name, pos) = city(cx, map, w, &f("route"))?;
        let approach = approach_point(&map.grid, pos, profile.footprint_radius + margin, tolerance)
            .ok_or_else(|| cx.err(w.span(), f("route"), format!(
                "a {} (radius {} m, plus the {margin} m clearance margin) cannot get within the task tolerance of {tolerance} m of {name}: the coast is too close; raise task.tolerance or lower task.clearance_margin",
                profile.name, profile.footprint_radius)))?;
        route.push(Waypoint {
            name,
            pos,
            approach,
        });
    }
    let script = r.script.get_ref().clone();
    if script.windows(2).any(|w| w[1][0] < w[0][0]) {
        return Err(cx.err(
            r.script.span(),
            f("script"),
            "expected [t, v, ω] triples with non-decreasing t",
        ));
    }
    let missing = match *sf.task.kind.get_ref() {
        TaskKind::Route if route.is_empty() => Some((
            "route",
            "the route task needs a `route` of cities for every robot",
        )),
        TaskKind::Script if script.is_empty() => {
            Some(("script", "the script task needs a `script` for every robot"))
        }
        _ => None,
    };
    if let Some((key, why)) = missing {
        return Err(cx.err(r.id.span(), f(key), why));
    }
    let heading_deg = match &r.start_pose {
        Some(pose) => pose.get_ref().get(2).copied().unwrap_or(0.0),
        None => r.heading_deg,
    };
    let link = crate::lab::resolve_link(cx, r, i, &id, sf.levitation.get_ref().enabled, notes)?;
    Ok(RobotSpec {
        id,
        profile,
        start,
        heading_deg,
        start_name,
        route,
        script,
        odometry: r.odometry,
        mocap: r.mocap,
        board_clock_ppm: *r.board_clock_ppm.get_ref(),
        link,
    })
}

/// A robot's start: a city (moved to where the body plus the margin fits, and said so) or an
/// explicit pose where the body fits.
#[allow(clippy::too_many_arguments)]
fn resolve_start(
    cx: &Ctx,
    map: &FloorMap,
    r: &RobotSection,
    i: usize,
    profile: &RobotProfile,
    margin: f64,
    id: &str,
    notes: &mut Vec<String>,
) -> Result<(Pose2, Option<String>), ScenarioError> {
    let f = |name: &str| format!("robots[{i}].{name}");
    match (&r.start, &r.start_pose) {
        (Some(name), None) => {
            let (cname, pos) = city(cx, map, name, &f("start"))?;
            // Fitted with the clearance margin, like every approach point: a start where only
            // the bare body fits is one the planner cannot leave.
            let room = profile.footprint_radius + margin;
            let fitted = fit_point(&map.grid, pos, room).ok_or_else(|| {
                cx.err(name.span(), f("start"), format!(
                    "a {} (radius {} m, plus the {margin} m clearance margin) fits nowhere on land near {cname}",
                    profile.name, profile.footprint_radius))
            })?;
            let moved = (fitted[0] - pos[0]).hypot(fitted[1] - pos[1]);
            if moved > 1e-9 {
                notes.push(format!("robot `{id}`: {cname} is too close to the coast for a {} of radius {} m plus the {margin} m clearance margin; it starts {moved:.2} m away, at ({:.2}, {:.2})", profile.name, profile.footprint_radius, fitted[0], fitted[1]));
            }
            let theta = r.heading_deg.to_radians();
            Ok((Pose2::new(fitted[0], fitted[1], theta), Some(cname)))
        }
        (None, Some(pose)) => {
            let v = pose.get_ref();
            let bad = |why: String| cx.err(pose.span(), f("start_pose"), why);
            if !(v.len() == 2 || v.len() == 3) {
                return Err(bad("expected [x, y] or [x, y, heading°]".into()));
            }
            let p = [v[0], v[1]];
            let [w, h] = map.grid.extent();
            match map.grid.cell_at(p) {
                None => {
                    return Err(bad(format!(
                        "({}, {}) is off the {w:.1} m × {h:.1} m floor",
                        p[0], p[1]
                    )))
                }
                Some(c) if !map.grid.is_free(c) => {
                    return Err(bad(format!(
                        "({}, {}) is in the sea (cell {c:?}); robots drive on land",
                        p[0], p[1]
                    )))
                }
                Some(_) => {}
            }
            let room = point_clearance(&map.grid, p);
            if room < profile.footprint_radius {
                return Err(bad(format!(
                    "a {} of radius {} m does not fit at ({}, {}): the coast is {room:.3} m away",
                    profile.name, profile.footprint_radius, p[0], p[1]
                )));
            }
            let theta = v.get(2).copied().unwrap_or(0.0).to_radians();
            Ok((Pose2::new(p[0], p[1], theta), None))
        }
        (Some(s), Some(_)) => Err(cx.err(
            s.span(),
            f("start"),
            "give either `start` (a city) or `start_pose`, not both",
        )),
        (None, None) => Err(cx.err(
            r.id.span(),
            f("start"),
            "expected `start = \"<city>\"` or `start_pose = [x, y, heading°]`",
        )),
    }
}

/// The coverage task's targets, each once, with approach points fitted for the widest robot.
fn resolve_targets(
    sf: &ScenarioFile,
    cx: &Ctx,
    map: &FloorMap,
    robots: &[RobotSpec],
) -> Result<Vec<Waypoint>, ScenarioError> {
    let margin = *sf.task.clearance_margin.get_ref();
    let tolerance = *sf.task.tolerance.get_ref();
    let widest = robots
        .iter()
        .map(|r| r.profile.footprint_radius)
        .fold(0.0, f64::max)
        + margin;
    let mut targets: Vec<Waypoint> = Vec::new();
    for t in &sf.task.targets {
        let (name, pos) = city(cx, map, t, "task.targets")?;
        if targets.iter().any(|w| w.name == name) {
            return Err(cx.err(
                t.span(),
                "task.targets",
                format!("{name} is listed twice: each target counts once"),
            ));
        }
        let approach = approach_point(&map.grid, pos, widest, tolerance)
            .ok_or_else(|| cx.err(t.span(), "task.targets", format!("no robot body of radius {widest:.2} m (with the clearance margin) fits within the task tolerance of {tolerance} m of {name}")))?;
        targets.push(Waypoint {
            name,
            pos,
            approach,
        });
    }
    Ok(targets)
}

fn moved_city_notes(map: &FloorMap, robots: &[RobotSpec], targets: &[Waypoint]) -> Vec<String> {
    map.moved_cities()
        .filter(|c| {
            robots.iter().any(|r| {
                r.start_name.as_deref() == Some(&c.name) || r.route.iter().any(|w| w.name == c.name)
            }) || targets.iter().any(|t| t.name == c.name)
        })
        .map(|c| format!("{} lies on a sea cell of the 10 cm grid; it was moved {:.2} m to the nearest land cell", c.name, c.moved_by()))
        .collect()
}

/// Distance from a floor point to the nearest sea cell or floor edge (m): the room a robot
/// body centred there has before it touches the coast colliders.
pub fn point_clearance(grid: &OccupancyGrid, p: [f64; 2]) -> f64 {
    grid.clearance_at(p)
}

/// `p` itself if a body of `radius` fits there, else the nearest point of a 1 cm lattice around
/// `p` (within 0.5 m) where it does, on the same land as `p` (a city by the sea is never moved
/// across it; a point in the sea may move to any land).
pub fn fit_point(grid: &OccupancyGrid, p: [f64; 2], radius: f64) -> Option<[f64; 2]> {
    if point_clearance(grid, p) >= radius {
        return Some(p);
    }
    let land = grid.cell_at(p).filter(|&c| grid.is_free(c)).and_then(|c| {
        let any_free = world::planner::Footprint::new(0.0).ok()?;
        Some(world::planner::reachable_cells(grid, &any_free, c))
    });
    let same_land = |c| land.as_ref().is_none_or(|l| l[grid.index(c)]);
    const STEP: f64 = 0.01;
    const REACH: i32 = 50;
    let mut best: Option<(f64, [f64; 2])> = None;
    for i in -REACH..=REACH {
        for j in -REACH..=REACH {
            let d = STEP * f64::from(i).hypot(f64::from(j));
            if d > STEP * f64::from(REACH) || best.is_some_and(|(bd, _)| d >= bd) {
                continue;
            }
            let q = [p[0] + STEP * f64::from(i), p[1] + STEP * f64::from(j)];
            if grid
                .cell_at(q)
                .is_some_and(|c| grid.is_free(c) && same_land(c))
                && point_clearance(grid, q) >= radius
            {
                best = Some((d, q));
            }
        }
    }
    best.map(|(_, q)| q)
}

/// Where a body of `radius` drives to reach `pos`: the nearest point where it fits
/// ([`fit_point`]), if that is close enough for the follower to bring `pos` within `tolerance`.
pub(crate) fn approach_point(
    grid: &OccupancyGrid,
    pos: [f64; 2],
    radius: f64,
    tolerance: f64,
) -> Option<[f64; 2]> {
    fit_point(grid, pos, radius)
        .filter(|a| (a[0] - pos[0]).hypot(a[1] - pos[1]) <= tolerance - FOLLOWER_MIN_TOLERANCE)
}

/// The board, bead and medium of `[levitation]` (numbers already in range).
fn resolve_levitation(
    sec: &Spanned<LevitationSection>,
    cx: &Ctx,
) -> Result<Option<LevitationSpec>, ScenarioError> {
    use acoustics::bead::{BeadConfig, ForceEval};
    use acoustics::{Acoustic, Board, ControllerConfig, Particle};
    let l = sec.get_ref();
    if !l.enabled {
        return Ok(None);
    }
    let bad = |field: &str, msg: String| cx.at(&format!("levitation.{field}"), msg);
    let mut board = match Board::preset(&l.board) {
        Ok(b) => b,
        Err(_) => Board::load(&cx.base.join(&l.board)).map_err(|e| bad("board", format!("`{}` is neither a board preset (acoustobots-8x8, openmpd-16x16) nor a readable board file: {e}", l.board)))?,
    };
    if let Some(n) = l.phase_levels {
        board.phase_levels = n;
        board
            .validate()
            .map_err(|e| bad("phase_levels", format!("{n} levels: {e}")))?;
    }
    let mut particle = Particle::preset(&l.bead).map_err(|e| bad("bead", e.to_string()))?;
    particle.radius = l.bead_radius.unwrap_or(particle.radius);
    particle.density = l.bead_density.unwrap_or(particle.density);
    particle.sound_speed = l.bead_sound_speed.unwrap_or(particle.sound_speed);
    let mut model = Acoustic::default();
    model.transducer.p_ref = l.p_ref.unwrap_or(model.transducer.p_ref);
    let mut bead = BeadConfig::for_model(&model);
    bead.integrator = l.integrator;
    if l.exact_force {
        bead.force_eval = ForceEval::Exact;
    }
    let controller = ControllerConfig {
        update_rate_hz: l.update_rate_hz,
        max_focus_step: l.max_focus_step,
        feedback_gain: l.feedback_gain,
        ..ControllerConfig::default()
    };
    Ok(Some(LevitationSpec {
        board,
        board_name: l.board.clone(),
        model,
        particle,
        bead_name: l.bead.clone(),
        mount_height: l.mount_height,
        levels: l.levels,
        mapping: l.mapping,
        level_heights: l.level_heights,
        fixed_height: l.fixed_height,
        neighbour_range: l.neighbour_range,
        controller,
        height_noise: l.height_noise,
        bead,
        bead_dt: l.bead_dt,
    }))
}

/// The floor's one cross-field rule (each number is already in range): a band runs upwards.
fn check_floor(f: &crate::floor::Floor, cx: &Ctx) -> Result<crate::floor::Floor, ScenarioError> {
    let v = &f.vibration;
    if v.f_hi < v.f_lo {
        return Err(cx.at(
            "floor.vibration.f_hi",
            format!("expected f_hi ≥ f_lo = {} Hz, got {}", v.f_lo, v.f_hi),
        ));
    }
    Ok(f.clone())
}

impl Source {
    /// `file:line` of the key at dotted `path` (indices as numbers), or of the nearest enclosing
    /// key that the file spells out.
    pub fn at(&self, path: &str) -> String {
        // The last --set at the key, inside it or about the table that holds it.
        let set = |(k, _): &&(String, String)| {
            crate::overrides::covers(k, path) || crate::overrides::covers(path, k)
        };
        if let Some((_, flag)) = self.overrides.iter().rev().find(set) {
            return flag.clone();
        }
        format!(
            "{}:{}",
            self.file,
            line_of(&self.text, keys::span_of(&self.text, path).start)
        )
    }
}

impl Ctx<'_> {
    /// An error at the key `path` (dotted, indices as numbers), named by its own line.
    pub(crate) fn at(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        self.err(keys::span_of(self.text, path), display_path(path), message)
    }
}

/// `robots.0.odometry.wheel_std` as the messages write it: `robots[0].odometry.wheel_std`.
pub fn display_path(path: &str) -> String {
    let mut out = String::new();
    for part in path.split('.') {
        if part.parse::<usize>().is_ok() {
            out.push_str(&format!("[{part}]"));
        } else {
            if !out.is_empty() {
                out.push('.');
            }
            out.push_str(part);
        }
    }
    out
}
