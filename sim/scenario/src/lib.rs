//! Scenario files (TOML): what to run. Parsing rejects unknown keys; every error names the file,
//! the line and the field and says what was expected. [`Scenario::resolve`] then checks the
//! scenario against the map (cities exist, starts are on land and the robot fits, routes can be
//! planned) so a scenario that cannot run is refused before the run.

pub mod floor;
pub mod keys;
pub mod lab;
pub mod levitation;
pub mod overrides;
mod resolve;
mod shown;
pub mod supervisor;

pub use overrides::Override;
pub use resolve::{display_path, fit_point, point_clearance, MAX_FILE_BYTES};

use robots::{MocapConfig, OdometryNoise, Pose2, ProfileOverrides, RobotProfile, SimWorldConfig};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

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
    /// A `--set` that cannot be taken (`flag`: the flag as given).
    #[error("{flag}: `{field}`: {message}")]
    Override {
        flag: String,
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
    #[serde(default)]
    pub policy: PolicySection,
    /// Real robots over ROS 2 (robots with `backend = "ros2"`).
    #[serde(default)]
    pub ros2: robots::ros2_config::Ros2Config,
    /// PhaseSpace poses (robots with `pose_source = "phasespace"`).
    #[serde(default)]
    pub phasespace: robots::phasespace::PhaseSpaceConfig,
    #[serde(default)]
    pub watchdog: robots::WatchdogConfig,
    /// The twin beside real robots.
    #[serde(default)]
    pub shadow: robots::ShadowConfig,
}

/// Which policy drives the robots of a route task.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySection {
    #[serde(default)]
    pub kind: PolicyKind,
    /// `maddpg`: the actors' weights (safetensors as `acoustobots train` writes them), relative
    /// to the scenario file; the shipped UK weights when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyKind {
    /// A* on the occupancy grid, followed by the waypoint follower (with recovery, give-way).
    #[default]
    Planner,
    /// The trained MADDPG actor on each robot's own observation (docs/policy.md).
    Maddpg,
}

impl std::fmt::Display for PolicyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // pad, so that table columns ({:<8}) line up.
        f.pad(match self {
            Self::Planner => "planner",
            Self::Maddpg => "maddpg",
        })
    }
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
    /// Integral gain of the height feedback on the focus (1/s); 0 runs the trap open loop.
    pub feedback_gain: f64,
    /// Largest bead integration step (s); absent: chosen from the stiffest trap and the floor's
    /// vibration (`levitation::auto_bead_dt`).
    pub bead_dt: Option<f64>,
    /// The bead's integrator: "trap-split" (the trap's linear part exact,
    /// `acoustics::trap_split`), "velocity-verlet" or "rk4".
    pub integrator: acoustics::bead::Integrator,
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
            feedback_gain: 2.0,
            bead_dt: None,
            integrator: acoustics::bead::Integrator::TrapSplit,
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
    /// `sim` (default) or `ros2`: a real TurtleBot3.
    #[serde(default)]
    pub backend: Option<Spanned<lab::Backend>>,
    /// Real robots: the ROS namespace of its topics (default: the id).
    #[serde(default)]
    pub namespace: Option<Spanned<String>>,
    /// Real robots: `topic` (/<ns>/pose, default), `phasespace` or `odometry`.
    #[serde(default)]
    pub pose_source: Option<Spanned<lab::PoseSourceKind>>,
    /// PhaseSpace: the robot's rigid body id, and what to add to its heading (degrees).
    #[serde(default)]
    pub rigid_id: Option<u32>,
    #[serde(default)]
    pub heading_offset_deg: f64,
    /// Its board's UDP address ("192.168.1.23" or "127.0.0.1:54007"): frames go only here.
    #[serde(default)]
    pub board_address: Option<Spanned<String>>,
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

#[derive(Debug, Clone, Deserialize, serde::Serialize)]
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
    /// The start heading as written (degrees), so the file can be written back exactly.
    pub heading_deg: f64,
    /// Named start (city), if any.
    pub start_name: Option<String>,
    /// Route task: the cities to visit in order.
    pub route: Vec<Waypoint>,
    pub script: Vec<[f64; 3]>,
    pub odometry: OdometryNoise,
    pub mocap: MocapConfig,
    /// Its board's clock offset from the nominal carrier (ppm).
    pub board_clock_ppm: f64,
    /// How it is reached: the simulator, or a real robot's topics and board.
    pub link: lab::RobotLinkSpec,
}

/// Where a scenario's keys are written, so that errors found after loading (planning, the trap
/// planner) can name the line.
#[derive(Debug, Clone, Default)]
pub struct Source {
    pub file: String,
    text: String,
    /// Keys set by `--set`, with their flags: errors about them name the flag.
    overrides: Vec<(String, String)>,
}

impl Source {
    pub fn new(file: &str, text: &str, overrides: &[Override]) -> Self {
        Self {
            file: file.into(),
            text: text.into(),
            overrides: overrides
                .iter()
                .map(|o| (o.key.clone(), o.flag.clone()))
                .collect(),
        }
    }
}

/// A scenario file's text, if it is a regular file within [`MAX_FILE_BYTES`].
pub(crate) fn read_scenario_text(path: &Path) -> Result<String, ScenarioError> {
    userfile::read_text(path, MAX_FILE_BYTES).map_err(|source| ScenarioError::Io {
        file: path.display().to_string(),
        source,
    })
}

/// A scenario checked against its map.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: String,
    pub source: Source,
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
    /// Extra layers as the file names them: name → path (relative to the file).
    pub layers: BTreeMap<String, PathBuf>,
    /// Things the run should tell the user (moved cities, moved starts).
    pub notes: Vec<String>,
    pub policy: PolicySection,
    /// Settings for real robots (defaults when every robot is simulated).
    pub lab: lab::LabSpec,
}

impl Scenario {
    /// Whether the robots are real (every one: a run does not mix).
    pub fn is_real(&self) -> bool {
        self.robots
            .iter()
            .any(|r| r.link.backend == lab::Backend::Ros2)
    }
}

pub use userfile::line_of;

pub(crate) struct Ctx<'a> {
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
