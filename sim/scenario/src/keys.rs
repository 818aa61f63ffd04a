//! Every number a scenario may hold, with the range it must lie in: one table that the scenario
//! loader, the sweep axes and command-line overrides all check against, so a key's bounds and
//! message are written once. The ranges are physical (what a TurtleBot3, a 40 kHz board and an
//! EPS bead can be) and practical (no setting that would hang the run or exhaust memory).

use std::ops::Range;
use toml::Value;

/// The range of one key: a closed interval, its unit and why it has those bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyRange {
    /// Dotted path; `*` matches any array index.
    pub key: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub unit: &'static str,
    pub why: &'static str,
}

const fn k(key: &'static str, lo: f64, hi: f64, unit: &'static str, why: &'static str) -> KeyRange {
    KeyRange {
        key,
        lo,
        hi,
        unit,
        why,
    }
}

/// Most parts of a dotted key path: the deepest scenario key has 5 (`robots.0.script.3.1`).
pub const MAX_KEY_PARTS: usize = 16;

/// Largest simulated duration (s): 11.6 days; telemetry is streamed, so only time limits it.
pub const MAX_DURATION: f64 = 1e6;

/// Every numeric key of a scenario file.
pub const SCENARIO_KEYS: &[KeyRange] = &[
    // TOML integers are 64-bit signed.
    k("seed", 0.0, i64::MAX as f64, "", "a 64-bit seed"),
    k(
        "duration",
        0.01,
        MAX_DURATION,
        "s",
        "at least one base step, at most 11.6 days",
    ),
    k(
        "task.tolerance",
        0.02,
        1.0,
        "m",
        "the follower passes points within 2 cm",
    ),
    k(
        "task.clearance_margin",
        0.0,
        0.5,
        "m",
        "a margin kept from the coast",
    ),
    k("task.budget", 0.1, 1000.0, "m", "the team's path length"),
    k(
        "task.sensing_radius",
        0.01,
        1.0,
        "m",
        "a sensor's reach on a 4 m × 3 m floor",
    ),
    k("robots.*.heading_deg", -360.0, 360.0, "°", "a heading"),
    k("robots.*.start_pose.0", 0.0, 10.0, "m", "floor x"),
    k("robots.*.start_pose.1", 0.0, 10.0, "m", "floor y"),
    k("robots.*.start_pose.2", -360.0, 360.0, "°", "a heading"),
    k(
        "robots.*.script.*.0",
        0.0,
        MAX_DURATION,
        "s",
        "a time within the run",
    ),
    // Commands beyond a robot's limits are allowed: base_ctrl clamps them, and tests say so.
    k(
        "robots.*.script.*.1",
        -100.0,
        100.0,
        "m/s",
        "a speed command",
    ),
    k(
        "robots.*.script.*.2",
        -1000.0,
        1000.0,
        "rad/s",
        "a turn-rate command",
    ),
    k(
        "robots.*.board_clock_ppm",
        -1000.0,
        1000.0,
        "ppm",
        "a crystal's offset",
    ),
    k(
        "robots.*.overrides.v_max",
        0.001,
        5.0,
        "m/s",
        "a small robot's top speed",
    ),
    k(
        "robots.*.overrides.w_max",
        0.001,
        50.0,
        "rad/s",
        "a small robot's top turn rate",
    ),
    k(
        "robots.*.overrides.lin_acc_max",
        0.001,
        1000.0,
        "m/s²",
        "an acceleration limit",
    ),
    k(
        "robots.*.overrides.ang_acc_max",
        0.001,
        1e4,
        "rad/s²",
        "an acceleration limit",
    ),
    // Up to 1e12: no jerk limit at all, for comparison.
    k(
        "robots.*.overrides.lin_jerk_max",
        0.01,
        1e12,
        "m/s³",
        "a jerk limit",
    ),
    k(
        "robots.*.overrides.ang_jerk_max",
        0.01,
        1e12,
        "rad/s³",
        "a jerk limit",
    ),
    k(
        "robots.*.overrides.wheel_separation",
        0.05,
        1.0,
        "m",
        "a small robot's track",
    ),
    k(
        "robots.*.overrides.wheel_radius",
        0.005,
        0.5,
        "m",
        "a wheel",
    ),
    k("robots.*.overrides.mass", 0.1, 100.0, "kg", "a small robot"),
    k(
        "robots.*.overrides.footprint_radius",
        0.03,
        0.5,
        "m",
        "a small robot's body",
    ),
    k(
        "robots.*.odometry.wheel_std",
        0.0,
        0.5,
        "",
        "relative wheel noise per step",
    ),
    k(
        "robots.*.odometry.left_bias",
        -0.5,
        0.5,
        "",
        "relative wheel-radius error",
    ),
    k(
        "robots.*.odometry.right_bias",
        -0.5,
        0.5,
        "",
        "relative wheel-radius error",
    ),
    k(
        "robots.*.mocap.rate_hz",
        0.0,
        10_000.0,
        "Hz",
        "0 (no tracker) up to 10 kHz",
    ),
    k("robots.*.mocap.pos_std", 0.0, 0.1, "m", "a tracker's noise"),
    k(
        "robots.*.mocap.heading_std",
        0.0,
        0.5,
        "rad",
        "a tracker's noise",
    ),
    k("robots.*.mocap.dropout", 0.0, 1.0, "", "a probability"),
    k("rates.policy_hz", 0.1, 1000.0, "Hz", "a policy's rate"),
    k("rates.base_hz", 1.0, 100_000.0, "Hz", "base_ctrl's rate"),
    k(
        "rates.telemetry_hz",
        0.01,
        100_000.0,
        "Hz",
        "rows per robot per second",
    ),
    k(
        "world.penetration_tolerance",
        0.0,
        0.05,
        "m",
        "rapier's allowed overlap",
    ),
    k(
        "world.contact_debounce",
        0.0,
        10.0,
        "s",
        "a contact's hold-off",
    ),
    k(
        "levitation.bead_radius",
        1e-5,
        2.5e-3,
        "m",
        "Gor'kov's model needs a bead small against the 8.6 mm wavelength",
    ),
    k(
        "levitation.bead_density",
        1.0,
        25_000.0,
        "kg/m³",
        "foam to tungsten",
    ),
    k(
        "levitation.bead_sound_speed",
        50.0,
        20_000.0,
        "m/s",
        "a solid's speed of sound",
    ),
    k(
        "levitation.p_ref",
        0.1,
        100.0,
        "Pa·m",
        "a transducer's pressure at 1 m",
    ),
    k(
        "levitation.phase_levels",
        2.0,
        256.0,
        "",
        "one byte per transducer",
    ),
    k(
        "levitation.mount_height",
        0.05,
        2.0,
        "m",
        "a board on a robot",
    ),
    k("levitation.levels", 1.0, 100.0, "", "display levels"),
    k(
        "levitation.update_rate_hz",
        1.0,
        100_000.0,
        "Hz",
        "phase updates per second",
    ),
    k(
        "levitation.max_focus_step",
        1e-6,
        0.01,
        "m",
        "a focus move per update",
    ),
    k(
        "levitation.height_noise",
        0.0,
        0.2,
        "m",
        "a height sensor's noise; stress sweeps go far beyond any sensor",
    ),
    k(
        "levitation.feedback_gain",
        0.0,
        100.0,
        "1/s",
        "an integral correction of the focus; beyond 1/(10 ms) it would chase the bead's ringing",
    ),
    k(
        "levitation.bead_dt",
        1e-6,
        2e-3,
        "s",
        "trap periods are ~10 ms; below 1 µs the run would not end",
    ),
    k(
        "levitation.fixed_height",
        0.005,
        0.2,
        "m",
        "a bead height above the board",
    ),
    k(
        "levitation.neighbour_range",
        0.01,
        10.0,
        "m",
        "a board's reach",
    ),
    k("floor.bumps.*.at.*", 0.0, 10.0, "m", "a floor point"),
    k(
        "floor.bumps.*.height",
        -0.05,
        0.05,
        "m",
        "a bump or dip the base rides over",
    ),
    k(
        "floor.bumps.*.radius",
        0.005,
        0.5,
        "m",
        "a bump on a 4 m × 3 m floor",
    ),
    k("floor.vibration.rms", 0.0, 0.01, "m", "a base's vibration"),
    k(
        "floor.vibration.f_lo",
        0.1,
        5000.0,
        "Hz",
        "a vibration band",
    ),
    k(
        "floor.vibration.f_hi",
        0.1,
        5000.0,
        "Hz",
        "a vibration band",
    ),
    k(
        "floor.vibration.tones",
        1.0,
        1000.0,
        "",
        "tones in the band",
    ),
    k(
        "supervisor.min_margin",
        0.0,
        0.95,
        "",
        "1 − demand/hold: 1 would never let the robot move",
    ),
    k(
        "supervisor.lookahead",
        0.01,
        2.0,
        "m",
        "how far ahead to look for bumps",
    ),
    k(
        "supervisor.pressure_limit",
        50.0,
        10_000.0,
        "Pa",
        "a peak pressure at the probes",
    ),
    k(
        "supervisor.probe_height",
        0.01,
        1.0,
        "m",
        "a probe above the board",
    ),
    k("supervisor.probe_radius", 0.0, 0.5, "m", "the probe ring"),
];

/// Why a value is refused: the concrete path (indices kept) and what was expected.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyError {
    pub path: String,
    pub message: String,
}

impl KeyRange {
    /// Whether the range's pattern matches `path` (`*` matches any index).
    fn matches(&self, path: &[&str]) -> bool {
        let pat: Vec<&str> = self.key.split('.').collect();
        pat.len() == path.len()
            && pat
                .iter()
                .zip(path)
                .all(|(p, s)| p == s || (*p == "*" && s.parse::<usize>().is_ok()))
    }

    /// `x` if it lies in the range, else what was expected.
    pub fn check(&self, x: f64) -> Result<f64, String> {
        if x.is_finite() && (self.lo..=self.hi).contains(&x) {
            return Ok(x);
        }
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        Err(format!(
            "expected a number in [{}, {}]{unit} ({}), got {}",
            short(self.lo),
            short(self.hi),
            self.why,
            short(x)
        ))
    }
}

/// A number as people write it: 1e-6, 0.5, 100000.
pub use acoustics::error::show as short;

/// The range of the key at `path` (dotted, indices as numbers), if it is a numeric key.
pub fn range_of(path: &str) -> Option<&'static KeyRange> {
    let parts: Vec<&str> = path.split('.').collect();
    SCENARIO_KEYS.iter().find(|r| r.matches(&parts))
}

/// Checks every number in `value`, set at `path`, against its key's range (tables and arrays
/// are walked, so an axis may set a whole `floor.bumps`). The first offender is returned.
pub fn check_value(path: &str, value: &Value) -> Result<(), KeyError> {
    let bad = |message: String| KeyError {
        path: path.to_string(),
        message,
    };
    match value {
        Value::Integer(i) => match range_of(path) {
            Some(r) => r.check(*i as f64).map(drop).map_err(bad),
            None => Ok(()),
        },
        Value::Float(x) => match range_of(path) {
            Some(r) => r.check(*x).map(drop).map_err(bad),
            None => Ok(()),
        },
        Value::Table(t) => t
            .iter()
            .try_for_each(|(key, v)| check_value(&join(path, key), v)),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .try_for_each(|(i, v)| check_value(&join(path, &i.to_string()), v)),
        _ => Ok(()),
    }
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// Byte span of the value at dotted `path` in TOML `text` (the nearest enclosing value when a
/// part is missing), so an error found in the parsed table can name its line.
pub fn span_of(text: &str, path: &str) -> Range<usize> {
    use toml::de::{DeTable, DeValue};
    let Ok(root) = DeTable::parse(text) else {
        return 0..0;
    };
    let mut span = 0..0;
    let mut node: Option<&DeValue> = None;
    let mut table = Some(root.get_ref());
    for part in path.split('.') {
        let next = match (table, node) {
            (Some(t), _) => t.get(part),
            (None, Some(DeValue::Array(a))) => part.parse::<usize>().ok().and_then(|i| a.get(i)),
            _ => None,
        };
        let Some(v) = next else { break };
        span = v.span();
        node = Some(v.get_ref());
        table = v.get_ref().as_table();
    }
    span
}

/// Checks every number of a scenario table against [`SCENARIO_KEYS`].
pub fn check_table(table: &toml::Table) -> Result<(), KeyError> {
    table.iter().try_for_each(|(key, v)| check_value(key, v))
}

/// Sets a dotted path in a TOML table (creating tables on the way; `*` runs over an array).
pub fn set_path(table: &mut toml::Table, path: &str, v: &Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.len() > MAX_KEY_PARTS {
        return Err(format!(
            "a key path has at most {MAX_KEY_PARTS} parts, this one {}",
            parts.len()
        ));
    }
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{path}` is not a dotted key path"));
    }
    fn set_in(node: &mut Value, parts: &[&str], v: &Value, path: &str) -> Result<(), String> {
        let Some((&head, rest)) = parts.split_first() else {
            *node = v.clone();
            return Ok(());
        };
        match node {
            Value::Table(t) => {
                let child = t
                    .entry(head.to_string())
                    .or_insert_with(|| Value::Table(toml::Table::new()));
                set_in(child, rest, v, path)
            }
            Value::Array(a) => {
                if head == "*" {
                    if a.is_empty() {
                        return Err(format!("`{path}`: the array at `*` is empty"));
                    }
                    a.iter_mut().try_for_each(|e| set_in(e, rest, v, path))
                } else {
                    let k: usize = head.parse().map_err(|_| {
                        format!("`{path}`: `{head}` indexes an array: use a number or *")
                    })?;
                    let n = a.len();
                    let e = a
                        .get_mut(k)
                        .ok_or_else(|| format!("`{path}`: index {k} past the array's {n} items"))?;
                    set_in(e, rest, v, path)
                }
            }
            _ => Err(format!("`{path}`: `{head}` is inside a value, not a table")),
        }
    }
    let mut root = Value::Table(std::mem::take(table));
    let r = set_in(&mut root, &parts, v, path);
    if let Value::Table(t) = root {
        *table = t;
    }
    r
}
