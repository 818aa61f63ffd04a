//! Property test: mutated scenario files (random byte replacements and deletions, duplicated,
//! dropped, swapped or inserted lines, numbers replaced by extreme values) go through
//! `Scenario::from_str`, `Twin::new` and, when short enough, a run. Every outcome must be an
//! `Ok` or an `Err`: never a panic (proptest reports a panic as a failing case, shrunk).

use proptest::prelude::*;
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;

/// The route scenario as shipped, and two scripted ones (contacts with the coast and between
/// robots), each with a short duration so that most mutants run.
fn bases() -> [String; 3] {
    let route = include_str!("../scenarios/london-liverpool-edinburgh.toml")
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
    let crossing = include_str!("../scenarios/crossing-routes.toml")
        .replace("duration = 30.0", "duration = 3.0")
        + "\n[levitation]\nenabled = false\n";
    [route, script, crossing]
}

/// Numbers a mutation may put in place of any number of the file.
const EXTREMES: &[&str] = &[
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
const SNIPPETS: &[&str] = &[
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
enum Mutation {
    ReplaceByte(usize, u8),
    DeleteByte(usize),
    InsertByte(usize, u8),
    DuplicateLine(usize),
    DropLine(usize),
    SwapLines(usize, usize),
    InsertLine(usize, usize),
    ReplaceNumber(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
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
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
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

fn apply(text: &str, muts: &[Mutation]) -> String {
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
const MAX_WORK: f64 = 20_000.0;

/// Parses, plans and (when short) runs `text`. Errors are fine; a panic fails the property.
fn exercise(text: &str) -> &'static str {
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

#[test]
fn the_unmutated_bases_run() {
    for b in bases() {
        assert_eq!(exercise(&b), "ran", "{b}");
    }
}

#[test]
fn the_number_finder_finds_the_numbers() {
    let t = b"seed = 1\nduration = 120.0 # s\nx = [-1.5e-3, 2]\nid = \"tb3_1\"";
    let found: Vec<&[u8]> = numbers(t).iter().map(|&(s, e)| &t[s..e]).collect();
    assert_eq!(found, [&b"1"[..], b"120.0", b"-1.5e-3", b"2"]);
}

/// The mutants are not all refused at parsing: a fixed sample of them reaches every stage,
/// so the properties below really exercise resolving, planning and running.
#[test]
fn the_mutants_reach_every_stage() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strat = (0..3usize, prop::collection::vec(mutation(), 1..4));
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..300 {
        let (which, muts) = strat.new_tree(&mut runner).unwrap().current();
        *seen
            .entry(exercise(&apply(&bases()[which], &muts)))
            .or_insert(0) += 1;
    }
    for stage in ["refused", "ran"] {
        assert!(seen.get(stage).copied().unwrap_or(0) >= 20, "{seen:?}");
    }
    eprintln!("{seen:?}");
}

/// 256 cases per property; PROPTEST_CASES=5000 for a longer search.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        max_shrink_iters: 2000,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_scenarios_give_errors_never_panics(
        which in 0..3usize,
        muts in prop::collection::vec(mutation(), 1..6),
    ) {
        let text = apply(&bases()[which], &muts);
        exercise(&text);
    }

    /// Only number replacements: the file stays valid TOML, so the checks after parsing (and
    /// the run) see the extreme values.
    #[test]
    fn extreme_numbers_give_errors_never_panics(
        which in 0..3usize,
        picks in prop::collection::vec((any::<usize>(), 0..EXTREMES.len()), 1..5),
    ) {
        let muts: Vec<Mutation> = picks.into_iter().map(|(i, x)| Mutation::ReplaceNumber(i, x)).collect();
        let text = apply(&bases()[which], &muts);
        exercise(&text);
    }

    /// Only whole inserted lines: valid-looking keys in odd places and odd combinations.
    #[test]
    fn inserted_lines_give_errors_never_panics(
        which in 0..3usize,
        picks in prop::collection::vec((any::<usize>(), 0..SNIPPETS.len()), 1..5),
    ) {
        let muts: Vec<Mutation> = picks.into_iter().map(|(i, s)| Mutation::InsertLine(i, s)).collect();
        let text = apply(&bases()[which], &muts);
        exercise(&text);
    }
}
