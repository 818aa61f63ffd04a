//! Scenario files (TOML): what to run. Parsing rejects unknown keys; every error names the file,
//! the line and the field and says what was expected. [`Scenario::resolve`] then checks the
//! scenario against the map (cities exist, starts are on land and the robot fits, routes can be
//! planned) so a scenario that cannot run is refused before the run.

pub mod floor;
pub mod levitation;
pub mod supervisor;

use robots::{MocapConfig, OdometryNoise, Pose2, ProfileOverrides, RobotProfile, SimWorldConfig};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;
use world::mapper::{FloorMap, OccupancyGrid};

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read the scenario: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}:{line}: `{field}`: {message}")]
    Invalid {
        file: String,
        line: usize,
        field: String,
        message: String,
    },
    #[error("{file}: map: {source}")]
    Map {
        file: String,
        #[source]
        source: world::mapper::MapError,
    },
}

/// The follower passes an approach point at least this close (m); a city counts as reached
/// within `tolerance`, so approach points are fitted within `tolerance` less this.
pub const FOLLOWER_MIN_TOLERANCE: f64 = 0.02;

/// The scenario file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub seed: u64,
    /// Longest simulated time (s); the run ends earlier when every robot has finished its task.
    pub duration: Spanned<f64>,
    #[serde(default)]
    pub map: MapSection,
    pub task: TaskSection,
    pub robots: Spanned<Vec<RobotSection>>,
    #[serde(default = "default_rates")]
    pub rates: Spanned<Rates>,
    #[serde(default)]
    pub world: SimWorldSection,
    #[serde(default)]
    pub outputs: Outputs,
    #[serde(default = "default_levitation")]
    pub levitation: Spanned<LevitationSection>,
    #[serde(default)]
    pub floor: crate::floor::Floor,
    #[serde(default)]
    pub supervisor: crate::supervisor::SupervisorConfig,
}

/// Every robot's board and bead.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LevitationSection {
    pub enabled: bool,
    /// A board preset ("acoustobots-8x8", "openmpd-16x16") or a board JSON file.
    pub board: String,
    /// A bead preset ("eps-0.5mm" … "eps-1.5mm").
    pub bead: String,
    pub bead_radius: Option<f64>,
    pub bead_density: Option<f64>,
    pub bead_sound_speed: Option<f64>,
    /// Transducer P_ref (Pa·m at 1 m); the acoustics default when absent.
    pub p_ref: Option<f64>,
    /// Phase levels per period of the board's quantiser; the board's own (128) when absent.
    pub phase_levels: Option<u32>,
    /// Board surface height above the floor (m).
    pub mount_height: f64,
    /// Number of height levels from 1 to 10 cm.
    pub levels: usize,
    pub mapping: crate::levitation::HeightMapping,
    /// "paper" (1–10 cm on every board) or "holdable" (spread over what the board holds).
    pub level_heights: crate::levitation::LevelHeights,
    /// Phase updates per second (capped by the board's link).
    pub update_rate_hz: f64,
    /// Largest focus move per phase update (m).
    pub max_focus_step: f64,
    /// Height-sensor noise (m, standard deviation).
    pub height_noise: f64,
    /// Largest bead integration step (s); absent: chosen from the stiffest trap and the floor's
    /// vibration (`levitation::auto_bead_dt`).
    pub bead_dt: Option<f64>,
    /// Evaluate the radiation force exactly at every step instead of the cached lattice.
    pub exact_force: bool,
    /// Pin the display to the level nearest this height (m), whatever φ says (tests, sweeps).
    pub fixed_height: Option<f64>,
    /// Boards closer than this (m, centre to centre) add their fields to each other's beads in
    /// full, faded out to 1.5× it (`levitation::neighbour_weight`).
    pub neighbour_range: f64,
}

impl Default for LevitationSection {
    fn default() -> Self {
        Self {
            enabled: true,
            board: "acoustobots-8x8".into(),
            bead: "eps-1mm".into(),
            bead_radius: None,
            bead_density: None,
            bead_sound_speed: None,
            p_ref: None,
            phase_levels: None,
            mount_height: 0.2,
            levels: 10,
            mapping: crate::levitation::HeightMapping::Linear,
            level_heights: crate::levitation::LevelHeights::Paper,
            update_rate_hz: 1300.0,
            max_focus_step: 1e-4,
            height_noise: 2e-4,
            bead_dt: None,
            exact_force: false,
            fixed_height: None,
            neighbour_range: 1.0,
        }
    }
}

fn default_levitation() -> Spanned<LevitationSection> {
    Spanned::new(0..0, LevitationSection::default())
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSection {
    /// Built-in map; only "uk" for now.
    #[serde(default = "default_map")]
    pub name: Spanned<String>,
    /// Extra field layers: name → CSV grid file (relative to the scenario file).
    #[serde(default)]
    pub layers: BTreeMap<String, Spanned<PathBuf>>,
    /// The layer φ the robots sense ("population" by default).
    #[serde(default = "default_field")]
    pub field: Spanned<String>,
}

impl Default for MapSection {
    fn default() -> Self {
        Self {
            name: default_map(),
            layers: BTreeMap::new(),
            field: default_field(),
        }
    }
}

fn default_rates() -> Spanned<Rates> {
    Spanned::new(0..0, Rates::default())
}
fn default_script() -> Spanned<Vec<[f64; 3]>> {
    Spanned::new(0..0, Vec::new())
}
fn default_map() -> Spanned<String> {
    Spanned::new(0..0, "uk".into())
}
fn default_field() -> Spanned<String> {
    Spanned::new(0..0, world::mapper::POPULATION_LAYER.into())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// Each robot visits its `route` of cities in order.
    Route,
    /// The team shares `targets` and a path-length `budget`.
    Coverage,
    /// Each robot plays its `script` of timed [v, ω] commands (tests, manoeuvres).
    Script,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    pub kind: Spanned<TaskKind>,
    /// A waypoint counts as reached when the robot's centre is within this distance (m).
    #[serde(default = "default_tolerance")]
    pub tolerance: Spanned<f64>,
    /// Extra distance (m) the planner keeps between a robot's body and the coast, like Nav2's
    /// inflation: the follower cuts corners a little and stops with some overshoot.
    #[serde(default = "default_margin")]
    pub clearance_margin: Spanned<f64>,
    /// Coverage task: the shared target cities.
    #[serde(default)]
    pub targets: Vec<Spanned<String>>,
    /// Coverage task: path-length budget of the team (m).
    #[serde(default)]
    pub budget: Option<Spanned<f64>>,
    /// Coverage task: cells within this distance of a driven path count as covered (m).
    #[serde(default = "default_sensing")]
    pub sensing_radius: f64,
}

fn default_tolerance() -> Spanned<f64> {
    Spanned::new(0..0, 0.15)
}
fn default_margin() -> Spanned<f64> {
    Spanned::new(0..0, 0.05)
}
fn default_sensing() -> f64 {
    0.15
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    pub id: Spanned<String>,
    #[serde(default = "default_profile")]
    pub profile: Spanned<String>,
    /// Start at a city (its floor position)…
    #[serde(default)]
    pub start: Option<Spanned<String>>,
    /// …or at an explicit pose [x, y] or [x, y, heading°] in floor metres.
    #[serde(default)]
    pub start_pose: Option<Spanned<Vec<f64>>>,
    /// Heading at a city start (degrees from east, counter-clockwise).
    #[serde(default)]
    pub heading_deg: f64,
    #[serde(default)]
    pub overrides: ProfileOverrides,
    /// Route task: cities to visit in order.
    #[serde(default)]
    pub route: Vec<Spanned<String>>,
    /// Script task: [t (s), v (m/s), ω (rad/s)] commands, each held until the next.
    #[serde(default = "default_script")]
    pub script: Spanned<Vec<[f64; 3]>>,
    #[serde(default)]
    pub odometry: OdometryNoise,
    #[serde(default)]
    pub mocap: MocapConfig,
    /// The board's clock offset from the nominal carrier (parts per million): boards with
    /// independent crystals drive at slightly different frequencies, so two boards' fields at
    /// a bead beat at the difference.
    #[serde(default = "zero_ppm")]
    pub board_clock_ppm: Spanned<f64>,
}

fn zero_ppm() -> Spanned<f64> {
    Spanned::new(0..0, 0.0)
}

fn default_profile() -> Spanned<String> {
    Spanned::new(0..0, "burger".into())
}

/// Node rates (Hz), design.md's table.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    pub policy_hz: f64,
    /// base_ctrl and the rigid-body world.
    pub base_hz: f64,
    /// Telemetry rows per robot per second (at most base_hz; each row is a base step).
    pub telemetry_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            policy_hz: 10.0,
            base_hz: 100.0,
            telemetry_hz: 100.0,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimWorldSection {
    pub penetration_tolerance: Option<f64>,
    pub contact_debounce: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Outputs {
    /// Write telemetry.csv and events.csv when the run has an output folder.
    pub telemetry: bool,
}

impl Default for Outputs {
    fn default() -> Self {
        Self { telemetry: true }
    }
}

/// A route waypoint: a city, and the point the robot drives to so as to reach it.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoint {
    pub name: String,
    /// The city's floor position; "reached" is judged against it.
    pub pos: [f64; 2],
    /// The nearest point where the robot's body fits on land (== `pos` unless the city is
    /// closer to the coast than the footprint radius); within the task tolerance of `pos`.
    pub approach: [f64; 2],
}

/// A robot ready to simulate.
#[derive(Debug, Clone)]
pub struct RobotSpec {
    pub id: String,
    pub profile: RobotProfile,
    pub start: Pose2,
    /// Named start (city), if any.
    pub start_name: Option<String>,
    /// Route task: the cities to visit in order.
    pub route: Vec<Waypoint>,
    pub script: Vec<[f64; 3]>,
    pub odometry: OdometryNoise,
    pub mocap: MocapConfig,
    /// Its board's clock offset from the nominal carrier (ppm).
    pub board_clock_ppm: f64,
}

/// A scenario checked against its map.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: String,
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub duration: f64,
    pub task: TaskKind,
    pub tolerance: f64,
    pub clearance_margin: f64,
    /// Coverage task: the shared targets (approach points fitted for the widest robot).
    pub targets: Vec<Waypoint>,
    pub budget: Option<f64>,
    pub sensing_radius: f64,
    pub robots: Vec<RobotSpec>,
    pub rates: Rates,
    pub world: SimWorldConfig,
    pub outputs: Outputs,
    /// Every robot's board and bead (None: levitation off).
    pub levitation: Option<crate::levitation::LevitationSpec>,
    pub floor: crate::floor::Floor,
    pub supervisor: crate::supervisor::SupervisorConfig,
    /// The layer φ the robots sense.
    pub field: String,
    /// Things the run should tell the user (moved cities, moved starts).
    pub notes: Vec<String>,
}

/// Largest board clock offset a scenario may give (ppm).
pub const MAX_CLOCK_PPM: f64 = 1000.0;

/// Highest mocap rate a scenario may ask for (Hz).
pub const MAX_MOCAP_HZ: f64 = 10_000.0;

/// 1-based line of a byte offset.
pub fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    /// Folder that relative paths in the scenario resolve against.
    base: &'a Path,
}

impl Ctx<'_> {
    fn err(
        &self,
        span: Range<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.into(),
            line: line_of(self.text, span.start),
            field: field.into(),
            message: message.into(),
        }
    }

    fn positive(&self, v: &Spanned<f64>, field: &str) -> Result<f64, ScenarioError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                field,
                format!("expected a finite number > 0, got {x}"),
            ))
        }
    }
}

impl ScenarioFile {
    /// Parses scenario text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| syntax_error(&e, text, file))
    }
}

/// A TOML parse error of `text` as `file:line:column`, with the key path when toml knows it.
pub fn syntax_error(e: &toml::de::Error, text: &str, file: &str) -> ScenarioError {
    let at = e.span().map(|s| s.start).unwrap_or(0);
    let column = text[..at.min(text.len())]
        .rfind('\n')
        .map_or(at, |nl| at - nl - 1)
        + 1;
    // A type error's message ("invalid type: string \"x\", expected u64") does not say which
    // field; toml keeps the key path but shows it only when it has no input text.
    let mut bare = e.clone();
    bare.set_input(None);
    let keys = bare.to_string().lines().find_map(|l| {
        l.strip_prefix("in `")
            .and_then(|k| k.strip_suffix('`'))
            .map(str::to_string)
    });
    let message = e.message().trim();
    ScenarioError::Syntax {
        file: file.into(),
        line: line_of(text, at),
        column,
        message: match keys {
            Some(k) => format!("`{k}`: {message}"),
            None => message.to_string(),
        },
    }
}

impl Scenario {
    /// Reads, parses and resolves a scenario file against its map.
    pub fn load(path: &Path) -> Result<(Scenario, FloorMap), ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_str(&text, &file, base)
    }

    /// Parses and resolves scenario text; relative layer paths resolve against `base`.
    pub fn from_str(
        text: &str,
        file: &str,
        base: &Path,
    ) -> Result<(Scenario, FloorMap), ScenarioError> {
        let sf = ScenarioFile::parse(text, file)?;
        let cx = Ctx { file, text, base };
        if sf.map.name.get_ref() != "uk" {
            return Err(cx.err(
                sf.map.name.span(),
                "map.name",
                format!("unknown map `{}`; expected \"uk\"", sf.map.name.get_ref()),
            ));
        }
        let mut map = FloorMap::uk().map_err(|source| ScenarioError::Map {
            file: file.into(),
            source,
        })?;
        for (name, path) in &sf.map.layers {
            let p = base.join(path.get_ref());
            map.load_layer_csv(name, &p)
                .map_err(|e| cx.err(path.span(), format!("map.layers.{name}"), e.to_string()))?;
        }
        let scenario = Self::resolve(&sf, &cx, &map)?;
        Ok((scenario, map))
    }

    fn resolve(sf: &ScenarioFile, cx: &Ctx, map: &FloorMap) -> Result<Scenario, ScenarioError> {
        let duration = cx.positive(&sf.duration, "duration")?;
        if duration > 1e6 {
            return Err(cx.err(sf.duration.span(), "duration", "expected at most 1e6 s"));
        }
        let tolerance = cx.positive(&sf.task.tolerance, "task.tolerance")?;
        let margin = *sf.task.clearance_margin.get_ref();
        if !(margin.is_finite() && (0.0..=0.5).contains(&margin)) {
            return Err(cx.err(
                sf.task.clearance_margin.span(),
                "task.clearance_margin",
                format!("expected a distance in [0, 0.5] m, got {margin}"),
            ));
        }
        let rates = *sf.rates.get_ref();
        for (field, v) in [
            ("policy_hz", rates.policy_hz),
            ("base_hz", rates.base_hz),
            ("telemetry_hz", rates.telemetry_hz),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 100_000.0) {
                return Err(cx.err(
                    sf.rates.span(),
                    format!("rates.{field}"),
                    format!("expected a rate in (0, 100000] Hz, got {v}"),
                ));
            }
        }
        if rates.policy_hz > rates.base_hz {
            return Err(cx.err(
                sf.rates.span(),
                "rates.policy_hz",
                "expected at most rates.base_hz: the policy cannot outpace base_ctrl",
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
        if !(world.penetration_tolerance.is_finite()
            && world.penetration_tolerance >= 0.0
            && world.contact_debounce.is_finite()
            && world.contact_debounce >= 0.0)
        {
            return Err(cx.err(
                0..0,
                "world",
                "penetration_tolerance and contact_debounce must be finite and ≥ 0",
            ));
        }

        let city =
            |name: &Spanned<String>, field: &str| -> Result<(String, [f64; 2]), ScenarioError> {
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
            };
        let mut notes: Vec<String> = Vec::new();
        let mut robots = Vec::new();
        if sf.robots.get_ref().is_empty() {
            return Err(cx.err(
                sf.robots.span(),
                "robots",
                "expected at least one [[robots]] entry",
            ));
        }
        for (i, r) in sf.robots.get_ref().iter().enumerate() {
            let f = |name: &str| format!("robots[{i}].{name}");
            let id = r.id.get_ref().trim().to_string();
            if id.is_empty() || robots.iter().any(|s: &RobotSpec| s.id == id) {
                return Err(cx.err(
                    r.id.span(),
                    f("id"),
                    format!("expected a unique, non-empty id, got `{id}`"),
                ));
            }
            let profile = RobotProfile::preset(r.profile.get_ref())
                .and_then(|p| p.with(&r.overrides))
                .map_err(|e| cx.err(r.profile.span(), f("profile"), e.to_string()))?;
            let (start, start_name) = match (&r.start, &r.start_pose) {
                (Some(name), None) => {
                    let (cname, pos) = city(name, &f("start"))?;
                    let theta = r.heading_deg.to_radians();
                    if !theta.is_finite() {
                        return Err(cx.err(
                            name.span(),
                            f("heading_deg"),
                            "expected a finite angle",
                        ));
                    }
                    // Fitted with the clearance margin, like every approach point: a start
                    // where only the bare body fits is one the planner cannot leave.
                    let room = profile.footprint_radius + margin;
                    let fitted = fit_point(&map.grid, pos, room).ok_or_else(|| {
                        cx.err(
                            name.span(),
                            f("start"),
                            format!(
                                "a {} (radius {} m, plus the {margin} m clearance margin) fits nowhere on land near {cname}",
                                profile.name, profile.footprint_radius
                            ),
                        )
                    })?;
                    let moved = (fitted[0] - pos[0]).hypot(fitted[1] - pos[1]);
                    if moved > 1e-9 {
                        notes.push(format!("robot `{id}`: {cname} is too close to the coast for a {} of radius {} m plus the {margin} m clearance margin; it starts {moved:.2} m away, at ({:.2}, {:.2})", profile.name, profile.footprint_radius, fitted[0], fitted[1]));
                    }
                    (Pose2::new(fitted[0], fitted[1], theta), Some(cname))
                }
                (None, Some(pose)) => {
                    let v = pose.get_ref();
                    if !(v.len() == 2 || v.len() == 3) || v.iter().any(|x| !x.is_finite()) {
                        return Err(cx.err(
                            pose.span(),
                            f("start_pose"),
                            "expected [x, y] or [x, y, heading°] with finite numbers",
                        ));
                    }
                    let p = [v[0], v[1]];
                    match map.grid.cell_at(p) {
                        None => {
                            return Err(cx.err(
                                pose.span(),
                                f("start_pose"),
                                format!(
                                    "({}, {}) is off the {:.1} m × {:.1} m floor",
                                    p[0],
                                    p[1],
                                    map.grid.extent()[0],
                                    map.grid.extent()[1]
                                ),
                            ))
                        }
                        Some(c) if !map.grid.is_free(c) => {
                            return Err(cx.err(
                                pose.span(),
                                f("start_pose"),
                                format!(
                                    "({}, {}) is in the sea (cell {c:?}); robots drive on land",
                                    p[0], p[1]
                                ),
                            ))
                        }
                        Some(_) => {}
                    }
                    let room = point_clearance(&map.grid, p);
                    if room < profile.footprint_radius {
                        return Err(cx.err(pose.span(), f("start_pose"), format!("a {} of radius {} m does not fit at ({}, {}): the coast is {room:.3} m away", profile.name, profile.footprint_radius, p[0], p[1])));
                    }
                    (
                        Pose2::new(p[0], p[1], v.get(2).copied().unwrap_or(0.0).to_radians()),
                        None,
                    )
                }
                (Some(s), Some(_)) => {
                    return Err(cx.err(
                        s.span(),
                        f("start"),
                        "give either `start` (a city) or `start_pose`, not both",
                    ))
                }
                (None, None) => {
                    return Err(cx.err(
                        r.id.span(),
                        f("start"),
                        "expected `start = \"<city>\"` or `start_pose = [x, y, heading°]`",
                    ))
                }
            };
            let mut route = Vec::new();
            for w in &r.route {
                let (name, pos) = city(w, &f("route"))?;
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
            if script.iter().any(|c| c.iter().any(|x| !x.is_finite()))
                || script.windows(2).any(|w| w[1][0] < w[0][0])
            {
                return Err(cx.err(
                    r.script.span(),
                    f("script"),
                    "expected [t, v, ω] triples of finite numbers with non-decreasing t",
                ));
            }
            match *sf.task.kind.get_ref() {
                TaskKind::Route if route.is_empty() => {
                    return Err(cx.err(
                        r.id.span(),
                        f("route"),
                        "the route task needs a `route` of cities for every robot",
                    ))
                }
                TaskKind::Script if script.is_empty() => {
                    return Err(cx.err(
                        r.id.span(),
                        f("script"),
                        "the script task needs a `script` for every robot",
                    ))
                }
                _ => {}
            }
            for (name, v) in [
                ("odometry.wheel_std", r.odometry.wheel_std),
                ("mocap.rate_hz", r.mocap.rate_hz),
                ("mocap.pos_std", r.mocap.pos_std),
                ("mocap.heading_std", r.mocap.heading_std),
                ("mocap.dropout", r.mocap.dropout),
            ] {
                // Every mocap sample is drawn inside the base step, so an absurd rate (1e308 Hz)
                // would hang the run: cap it well above PhaseSpace's 960 Hz.
                let max = match name {
                    "mocap.dropout" => 1.0,
                    "mocap.rate_hz" => MAX_MOCAP_HZ,
                    _ => f64::INFINITY,
                };
                if !(v.is_finite() && v >= 0.0 && v <= max) {
                    return Err(cx.err(
                        r.id.span(),
                        f(name),
                        format!(
                            "expected a finite number ≥ 0{}, got {v}",
                            if max.is_finite() {
                                format!(" and ≤ {max}")
                            } else {
                                String::new()
                            }
                        ),
                    ));
                }
            }
            let ppm = *r.board_clock_ppm.get_ref();
            if !(ppm.is_finite() && ppm.abs() <= MAX_CLOCK_PPM) {
                return Err(cx.err(
                    r.board_clock_ppm.span(),
                    f("board_clock_ppm"),
                    format!("expected a finite offset within ±{MAX_CLOCK_PPM} ppm (crystals are within ±50), got {ppm}"),
                ));
            }
            robots.push(RobotSpec {
                id,
                profile,
                start,
                start_name,
                route,
                script,
                odometry: r.odometry,
                mocap: r.mocap,
                board_clock_ppm: ppm,
            });
        }
        let widest = robots
            .iter()
            .map(|r| r.profile.footprint_radius)
            .fold(0.0, f64::max)
            + margin;
        let mut targets = Vec::new();
        for t in &sf.task.targets {
            let (name, pos) = city(t, "task.targets")?;
            let approach = approach_point(&map.grid, pos, widest, tolerance)
                .ok_or_else(|| cx.err(t.span(), "task.targets", format!("no robot body of radius {widest:.2} m (with the clearance margin) fits within the task tolerance of {tolerance} m of {name}")))?;
            targets.push(Waypoint {
                name,
                pos,
                approach,
            });
        }
        let budget = match &sf.task.budget {
            Some(b) => Some(cx.positive(b, "task.budget")?),
            None => None,
        };
        if *sf.task.kind.get_ref() == TaskKind::Coverage && (targets.is_empty() || budget.is_none())
        {
            return Err(cx.err(
                sf.task.kind.span(),
                "task",
                "the coverage task needs `targets` (cities) and a `budget` (m)",
            ));
        }
        for c in map.moved_cities() {
            let used = robots.iter().any(|r| {
                r.start_name.as_deref() == Some(&c.name) || r.route.iter().any(|w| w.name == c.name)
            }) || targets.iter().any(|t| t.name == c.name);
            if used {
                notes.push(format!("{} lies on a sea cell of the 10 cm grid; it was moved {:.2} m to the nearest land cell", c.name, c.moved_by()));
            }
        }
        Ok(Scenario {
            file: cx.file.into(),
            name: sf.name.clone(),
            description: sf.description.clone(),
            seed: sf.seed,
            duration,
            task: *sf.task.kind.get_ref(),
            tolerance,
            clearance_margin: margin,
            targets,
            budget,
            sensing_radius: sf.task.sensing_radius,
            robots,
            rates,
            world,
            outputs: sf.outputs.clone(),
            levitation: resolve_levitation(&sf.levitation, cx, cx.base)?,
            floor: check_floor(&sf.floor, cx)?,
            supervisor: sf.supervisor,
            field,
            notes,
        })
    }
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
fn approach_point(
    grid: &OccupancyGrid,
    pos: [f64; 2],
    radius: f64,
    tolerance: f64,
) -> Option<[f64; 2]> {
    fit_point(grid, pos, radius)
        .filter(|a| (a[0] - pos[0]).hypot(a[1] - pos[1]) <= tolerance - FOLLOWER_MIN_TOLERANCE)
}

fn resolve_levitation(
    sec: &Spanned<LevitationSection>,
    cx: &Ctx,
    base: &Path,
) -> Result<Option<crate::levitation::LevitationSpec>, ScenarioError> {
    use acoustics::bead::{BeadConfig, ForceEval};
    use acoustics::{Acoustic, Board, ControllerConfig, Particle};
    let l = sec.get_ref();
    if !l.enabled {
        return Ok(None);
    }
    let bad = |field: &str, msg: String| cx.err(sec.span(), format!("levitation.{field}"), msg);
    let mut board = match Board::preset(&l.board) {
        Ok(b) => b,
        Err(_) => Board::load(&base.join(&l.board)).map_err(|e| bad("board", format!("`{}` is neither a board preset (acoustobots-8x8, openmpd-16x16) nor a readable board file: {e}", l.board)))?,
    };
    if let Some(n) = l.phase_levels {
        if !(2..=256).contains(&n) {
            return Err(bad(
                "phase_levels",
                format!("expected 2 to 256 levels (one byte per transducer), got {n}"),
            ));
        }
        board.phase_levels = n;
        board
            .validate()
            .map_err(|e| bad("phase_levels", format!("{n} levels: {e}")))?;
    }
    let mut particle = Particle::preset(&l.bead).map_err(|e| bad("bead", e.to_string()))?;
    for (name, slot, v) in [
        ("bead_radius", &mut particle.radius, l.bead_radius),
        ("bead_density", &mut particle.density, l.bead_density),
        (
            "bead_sound_speed",
            &mut particle.sound_speed,
            l.bead_sound_speed,
        ),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("expected a finite number > 0, got {v}")));
            }
            *slot = v;
        }
    }
    let mut model = Acoustic::default();
    if let Some(p) = l.p_ref {
        if !(p.is_finite() && p > 0.0) {
            return Err(bad(
                "p_ref",
                format!("expected a finite number > 0, got {p}"),
            ));
        }
        model.transducer.p_ref = p;
    }
    for (name, v) in [
        ("mount_height", l.mount_height),
        ("update_rate_hz", l.update_rate_hz),
        ("max_focus_step", l.max_focus_step),
        ("neighbour_range", l.neighbour_range),
    ]
    .into_iter()
    .chain(l.bead_dt.map(|dt| ("bead_dt", dt)))
    {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, format!("expected a finite number > 0, got {v}")));
        }
    }
    if !(l.height_noise.is_finite() && l.height_noise >= 0.0) {
        return Err(bad(
            "height_noise",
            format!("expected a finite number ≥ 0, got {}", l.height_noise),
        ));
    }
    if let Some(dt) = l.bead_dt.filter(|&dt| dt > 2e-3) {
        return Err(bad(
            "bead_dt",
            format!("expected at most 2 ms (trap periods are ~10 ms), got {dt}"),
        ));
    }
    if let Some(h) = l.fixed_height {
        if !(h.is_finite() && (0.005..=0.2).contains(&h)) {
            return Err(bad(
                "fixed_height",
                format!("expected a height in [0.005, 0.2] m, got {h}"),
            ));
        }
    }
    if !(1..=100).contains(&l.levels) {
        return Err(bad(
            "levels",
            format!("expected 1 to 100 levels, got {}", l.levels),
        ));
    }
    let mut bead = BeadConfig::for_model(&model);
    if l.exact_force {
        bead.force_eval = ForceEval::Exact;
    }
    let controller = ControllerConfig {
        update_rate_hz: l.update_rate_hz,
        max_focus_step: l.max_focus_step,
        ..ControllerConfig::default()
    };
    Ok(Some(crate::levitation::LevitationSpec {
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

fn check_floor(f: &crate::floor::Floor, cx: &Ctx) -> Result<crate::floor::Floor, ScenarioError> {
    for (k, b) in f.bumps.iter().enumerate() {
        if !(b.at.iter().all(|x| x.is_finite())
            && b.height.is_finite()
            && b.radius.is_finite()
            && b.radius > 0.0
            && b.height.abs() < 0.05)
        {
            return Err(cx.err(
                0..0,
                format!("floor.bumps[{k}]"),
                "expected finite `at`, |height| < 0.05 m and radius > 0",
            ));
        }
    }
    let v = &f.vibration;
    if !(v.rms.is_finite()
        && v.rms >= 0.0
        && v.rms < 0.01
        && v.f_lo.is_finite()
        && v.f_hi.is_finite()
        && v.f_lo > 0.0
        && v.f_hi >= v.f_lo
        && v.f_hi < 5000.0
        && v.tones <= 1000)
    {
        return Err(cx.err(
            0..0,
            "floor.vibration",
            "expected 0 ≤ rms < 0.01 m, 0 < f_lo ≤ f_hi < 5000 Hz, tones ≤ 1000",
        ));
    }
    Ok(f.clone())
}
