//! The scenario and sweep fuzzer's cases, shared by tests/scenario_fuzz.rs (hundreds of
//! cases in the test suite) and sim/benches/fuzz.rs (10⁵ cases, 0 panics expected).
#![allow(dead_code)]

use proptest::prelude::*;
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;

/// The route scenario as shipped, and two scripted ones (contacts with the coast and between
/// robots), each with a short duration so that most mutants run.
pub fn bases() -> Vec<String> {
    let route = include_str!("../../scenarios/london-liverpool-edinburgh.toml")
        .replace("duration = 120.0", "duration = 4.0");
    let script = r#"name = "fuzz script"
seed = 2
duration = 3.0
[task]
kind = "script"
[[robots]]
id = "a"
profile = "burger"
start_pose = [1.6, 0.9, 0.0]
script = [[0.0, 0.22, 0.0], [1.0, -0.22, 2.84], [2.0, 0.0, 0.0]]
[[robots]]
id = "b"
start_pose = [2.1, 0.9, 180.0]
script = [[0.0, 0.2, 0.0], [2.5, 0.0, 0.0]]
odometry = { wheel_std = 0.05 }
[rates]
policy_hz = 10.0
base_hz = 100.0
telemetry_hz = 50.0
[world]
penetration_tolerance = 0.001
contact_debounce = 0.5
[levitation]
enabled = false
"#
    .to_string();
    // Levitation (board, bead, acoustics at the board rate) costs ~100× the robots alone: it
    // stays on, as shipped, in the route base only, so that the search stays quick.
    let crossing = include_str!("../../scenarios/crossing-routes.toml")
        .replace("duration = 30.0", "duration = 3.0")
        + "\n[levitation]\nenabled = false\n";
    [route, script, crossing, every_key()].into()
}

/// Numbers a mutation may put in place of any number of the file.
pub const EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "5e-324",
    "-0",
    "-0.0",
    "0",
    "0.0",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999999999",
    "1e6",
    "1e5",
    "100000",
    "0.001",
    "1e-9",
    "-1",
    "3",
    "0.5",
    "30",
];

/// Lines a mutation may insert anywhere.
pub const SNIPPETS: &[&str] = &[
    "[[robots]]",
    "id = \"tb3_1\"",
    "id = \"\"",
    "id = \"z\"",
    "start = \"Leeds\"",
    "start = \"Belfast\"",
    "start_pose = [1.9, 0.9, 0.0]",
    "start_pose = [2.1, 0.95]",
    "start_pose = []",
    "start_pose = [1e308, -1e308, 1e308]",
    "heading_deg = 1e308",
    "profile = \"waffle_pi\"",
    "route = [\"Edinburgh\", \"London\", \"Belfast\"]",
    "route = [\"Aberdeen\"]",
    "script = [[0.0, 0.22, 2.84], [0.5, -0.22, -2.84], [1.0, 0.0, 0.0]]",
    "script = [[1e308, 1e308, 1e308]]",
    "script = [[0.0, 1e308, -1e308], [1.0, 0.0, 0.0]]",
    "overrides = { v_max = 1e308, w_max = 1e308 }",
    "overrides = { footprint_radius = 1e-9 }",
    "overrides = { footprint_radius = 2.0 }",
    "overrides = { wheel_separation = 1e-300, wheel_radius = 1e300 }",
    "overrides = { lin_acc_max = 1e308, lin_jerk_max = 1e308 }",
    "overrides = { lin_jerk_max = 1e-3, ang_jerk_max = 1e-3 }",
    "overrides = { mass = 1e-300 }",
    "odometry = { wheel_std = 1e308 }",
    "mocap = { rate_hz = 1e308 }",
    "mocap = { rate_hz = 0.0 }",
    "mocap = { dropout = 1.0 }",
    "mocap = { pos_std = 1e308, heading_std = 1e308 }",
    "[task]",
    "kind = \"script\"",
    "kind = \"coverage\"",
    "targets = [\"Leeds\", \"Cardiff\"]",
    "budget = 1e308",
    "budget = 2.0",
    "clearance_margin = 0.5",
    "tolerance = 1e308",
    "tolerance = 1e-300",
    "[rates]",
    "base_hz = 100000",
    "base_hz = 1e-3",
    "policy_hz = 1e-300",
    "telemetry_hz = 1e-300",
    "[world]",
    "penetration_tolerance = 1e308",
    "contact_debounce = 1e308",
    "[map]",
    "field = \"noise\"",
    "layers = { noise = \"does-not-exist.csv\" }",
    "layers = { noise = \"/dev/null\" }",
    "[levitation]",
    "enabled = true",
    "enabled = false",
    "board = \"openmpd-16x16\"",
    "board = \"no-such-board.json\"",
    "bead = \"eps-1.5mm\"",
    "bead = \"lead-shot\"",
    "bead_radius = 1e308",
    "bead_density = 0.0",
    "p_ref = 1e308",
    "[outputs]",
    "telemetry = false",
    "seed = 18446744073709551615",
    "duration = 1e-300",
    "duration = 0.5",
];

#[derive(Debug, Clone)]
pub enum Mutation {
    ReplaceByte(usize, u8),
    DeleteByte(usize),
    InsertByte(usize, u8),
    DuplicateLine(usize),
    DropLine(usize),
    SwapLines(usize, usize),
    InsertLine(usize, usize),
    ReplaceNumber(usize, usize),
}

pub fn mutation() -> impl Strategy<Value = Mutation> {
    let idx = any::<usize>();
    prop_oneof![
        (idx, any::<u8>()).prop_map(|(i, b)| Mutation::ReplaceByte(i, b)),
        (
            idx,
            prop::sample::select(b"[]{}=,\"'#.\n -0123456789e".to_vec())
        )
            .prop_map(|(i, b)| Mutation::ReplaceByte(i, b)),
        idx.prop_map(Mutation::DeleteByte),
        (idx, any::<u8>()).prop_map(|(i, b)| Mutation::InsertByte(i, b)),
        idx.prop_map(Mutation::DuplicateLine),
        idx.prop_map(Mutation::DropLine),
        (idx, idx).prop_map(|(i, j)| Mutation::SwapLines(i, j)),
        (idx, 0..SNIPPETS.len()).prop_map(|(i, s)| Mutation::InsertLine(i, s)),
        (idx, 0..EXTREMES.len()).prop_map(|(i, x)| Mutation::ReplaceNumber(i, x)),
        (idx, 0..EXTREMES.len()).prop_map(|(i, x)| Mutation::ReplaceNumber(i, x)),
    ]
}

/// Byte ranges of the number literals in `text` (digits with their sign, dot and exponent).
pub fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            || (matches!(text[i], b'-' | b'+') && text.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_word = i > 0 && (text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_');
        if starts && !after_word {
            let s = i;
            i += 1;
            while i < text.len()
                && (text[i].is_ascii_digit()
                    || matches!(text[i], b'.' | b'e' | b'E' | b'_')
                    || (matches!(text[i], b'-' | b'+') && matches!(text[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

pub fn apply(text: &str, muts: &[Mutation]) -> String {
    let mut b = text.as_bytes().to_vec();
    for m in muts {
        match *m {
            Mutation::ReplaceByte(i, x) if !b.is_empty() => {
                let n = b.len();
                b[i % n] = x;
            }
            Mutation::DeleteByte(i) if !b.is_empty() => {
                let n = b.len();
                b.remove(i % n);
            }
            Mutation::InsertByte(i, x) => {
                let n = b.len() + 1;
                b.insert(i % n, x);
            }
            Mutation::ReplaceNumber(i, x) => {
                let nums = numbers(&b);
                if !nums.is_empty() {
                    let (s, e) = nums[i % nums.len()];
                    b.splice(s..e, EXTREMES[x].bytes());
                }
            }
            Mutation::DuplicateLine(_)
            | Mutation::DropLine(_)
            | Mutation::SwapLines(..)
            | Mutation::InsertLine(..) => {
                let mut lines: Vec<Vec<u8>> =
                    b.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
                let n = lines.len();
                match *m {
                    Mutation::DuplicateLine(i) => {
                        let l = lines[i % n].clone();
                        lines.insert(i % n, l);
                    }
                    Mutation::DropLine(i) => {
                        lines.remove(i % n);
                    }
                    Mutation::SwapLines(i, j) => lines.swap(i % n, j % n),
                    Mutation::InsertLine(i, s) => {
                        lines.insert(i % (n + 1), SNIPPETS[s].as_bytes().to_vec())
                    }
                    _ => unreachable!(),
                }
                b = lines.join(&b'\n');
            }
            _ => {}
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// At most this many base steps × robots are simulated per case, so that every case is quick.
pub const MAX_WORK: f64 = 20_000.0;

/// Parses, plans and (when short) runs `text`. Errors are fine; a panic fails the property.
pub fn exercise(text: &str) -> &'static str {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let (scenario, map) = match Scenario::from_str(text, "fuzz.toml", &base) {
        Ok(x) => x,
        Err(e) => {
            // Every refusal names the file.
            assert!(e.to_string().starts_with("fuzz.toml"), "{e}");
            return "refused";
        }
    };
    let work = scenario.duration * scenario.rates.base_hz * scenario.robots.len() as f64;
    let twin = match Twin::new(scenario, &map) {
        Ok(t) => t,
        Err(_) => return "not planned",
    };
    if work.is_nan() || work > MAX_WORK {
        return "too long to run";
    }
    let seed = twin.scenario().seed;
    match twin.run(seed, RunOptions { telemetry: true }, |_, _| {}) {
        Ok(out) => {
            let s = &out.summary;
            assert!(s.sim_time.is_finite() && s.sim_time >= 0.0, "{s:?}");
            for r in &s.robots {
                assert!(r.distance.is_finite() && r.distance >= 0.0, "{r:?}");
            }
            for row in &out.telemetry {
                assert!(row.x.is_finite() && row.y.is_finite(), "{row:?}");
            }
            "ran"
        }
        Err(_) => "run refused",
    }
}

/// A scripted scenario that writes out every key of `[levitation]`, `[supervisor]`, `[floor]`
/// and `[world]`, so that number replacements reach each of them.
pub fn every_key() -> String {
    r#"name = "fuzz every key"
seed = 4
duration = 1.0
[task]
kind = "script"
[[robots]]
id = "tb3_0"
start_pose = [1.75, 0.85, 0.0]
script = [[0.0, 0.1, 0.5], [0.5, 0.0, 0.0]]
board_clock_ppm = 5.0
[world]
penetration_tolerance = 0.001
contact_debounce = 0.5
[levitation]
enabled = true
board = "acoustobots-8x8"
bead = "eps-1mm"
bead_radius = 0.001
bead_density = 29.36
bead_sound_speed = 1052.0
p_ref = 8.02
phase_levels = 128
mount_height = 0.2
levels = 10
mapping = "linear"
level_heights = "paper"
update_rate_hz = 1300.0
max_focus_step = 0.0001
height_noise = 0.0002
bead_dt = 0.0002
exact_force = false
fixed_height = 0.02
neighbour_range = 1.0
[supervisor]
gate = true
min_margin = 0.3
lookahead = 0.3
pressure_limit = 503.0
probe_height = 0.15
probe_radius = 0.05
[floor]
bumps = [{ at = [1.85, 0.85], height = 0.002, radius = 0.03 }]
[floor.vibration]
rms = 0.0001
f_lo = 10.0
f_hi = 100.0
tones = 8
"#
    .to_string()
}

/// `text` (valid TOML) with the numeric key `key` of the range table (its `*` taken as index
/// 0) set to the literal `value`, written as is, so that even an integer TOML cannot hold
/// reaches the parser.
pub fn set_key(text: &str, key: &str, value: &str) -> String {
    let Ok(mut table) = toml::from_str::<toml::Table>(text) else {
        return text.to_string();
    };
    let path = key.replace('*', "0");
    let mark = toml::Value::String("@@value@@".into());
    if sim::stress::set_path(&mut table, &path, &mark).is_err() {
        return text.to_string();
    }
    toml::to_string(&table)
        .unwrap_or_default()
        .replace("\"@@value@@\"", value)
}

/// Which key of the range table, and which extreme.
pub fn key_setting() -> impl Strategy<Value = (usize, usize)> {
    (
        0..sim::scenario::keys::SCENARIO_KEYS.len(),
        0..EXTREMES.len(),
    )
}

/// `text` with each picked key set to its picked extreme.
pub fn set_keys(text: &str, picks: &[(usize, usize)]) -> String {
    picks.iter().fold(text.to_string(), |t, &(k, x)| {
        set_key(&t, sim::scenario::keys::SCENARIO_KEYS[k].key, EXTREMES[x])
    })
}

/// Shipped sweep files, read relative to scenarios/stress.
pub fn sweep_bases() -> Vec<String> {
    [
        include_str!("../../scenarios/stress/turn-rate-height.toml"),
        include_str!("../../scenarios/stress/bumps-speed.toml"),
        include_str!("../../scenarios/stress/vibration-band.toml"),
        include_str!("../../scenarios/stress/jerk-stop.toml"),
    ]
    .map(str::to_string)
    .into()
}

/// Most cells of a mutated sweep whose scenarios are built.
pub const MAX_SWEEP_CELLS: usize = 16;

/// Loads a sweep and builds its cells' scenarios (without running them).
pub fn exercise_sweep(text: &str) -> &'static str {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/stress");
    let sweep = match sim::stress::Sweep::from_str(text, "fuzz-sweep.toml", &dir) {
        Ok(s) => s,
        Err(e) => {
            // Refusals name the sweep or its base scenario.
            let m = e.to_string();
            assert!(
                m.starts_with("fuzz-sweep.toml") || m.contains("base.toml"),
                "{m}"
            );
            return "refused";
        }
    };
    let mut stage = "cells built";
    for cell in sweep.cells().iter().take(MAX_SWEEP_CELLS) {
        let Ok(text) = sweep.cell_scenario(cell) else {
            stage = "cell refused";
            continue;
        };
        if Scenario::from_str(&text, &sweep.file, &sweep.base_dir).is_err() {
            stage = "cell refused";
        }
    }
    stage
}

/// The five kinds of case, as strategies that the tests and the bench draw from alike.
pub fn mutated_scenarios() -> impl Strategy<Value = String> {
    (0..bases().len(), prop::collection::vec(mutation(), 1..6))
        .prop_map(|(w, m)| apply(&bases()[w], &m))
}

/// Only number replacements: the file stays valid TOML, so the checks after parsing (and the
/// run) see the extreme values.
pub fn extreme_numbers() -> impl Strategy<Value = String> {
    let picks = prop::collection::vec((any::<usize>(), 0..EXTREMES.len()), 1..5);
    (0..bases().len(), picks).prop_map(|(w, p)| {
        let muts: Vec<Mutation> = p
            .into_iter()
            .map(|(i, x)| Mutation::ReplaceNumber(i, x))
            .collect();
        apply(&bases()[w], &muts)
    })
}

/// Only whole inserted lines: valid-looking keys in odd places and odd combinations.
pub fn inserted_lines() -> impl Strategy<Value = String> {
    let picks = prop::collection::vec((any::<usize>(), 0..SNIPPETS.len()), 1..5);
    (0..bases().len(), picks).prop_map(|(w, p)| {
        let muts: Vec<Mutation> = p
            .into_iter()
            .map(|(i, s)| Mutation::InsertLine(i, s))
            .collect();
        apply(&bases()[w], &muts)
    })
}

/// Every numeric key of the range table, in every base, set to extreme values.
pub fn every_key_extremes() -> impl Strategy<Value = String> {
    (0..bases().len(), prop::collection::vec(key_setting(), 1..4))
        .prop_map(|(w, p)| set_keys(&bases()[w], &p))
}

/// Sweep files, mutated like scenarios.
pub fn mutated_sweeps() -> impl Strategy<Value = String> {
    (
        0..sweep_bases().len(),
        prop::collection::vec(mutation(), 1..6),
    )
        .prop_map(|(w, m)| apply(&sweep_bases()[w], &m))
}
