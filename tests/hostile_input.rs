//! Careless and hostile input, class by class, through the real binary: what once panicked,
//! aborted, hung, ran silently wrong or failed without saying where now exits with status 2
//! and one line naming the file, the line and the key (or the flag) and what was expected.

#[path = "common/mod.rs"]
mod common;
use common::TempDir;

use std::path::Path;
use std::process::Command;

/// A short route scenario; each case appends to it or replaces one of its lines.
const BASE: &str = r#"name = "hostile"
seed = 1
duration = 20.0
[task]
kind = "route"
tolerance = 0.2
[[robots]]
id = "tb3_1"
start = "London"
route = ["Liverpool"]
"#;

/// The coverage task, for its own keys.
const COVERAGE: &str = r#"name = "hostile coverage"
seed = 1
duration = 60.0
[task]
kind = "coverage"
targets = ["Leeds", "Manchester"]
budget = 6.0
sensing_radius = 0.15
[[robots]]
id = "a"
start = "London"
[levitation]
enabled = false
"#;

/// Writes `files` into a fresh folder, runs `acoustobots ARGS` there and checks it was refused:
/// exit status 2, one `error:` line, no panic, nothing on stdout. Returns stderr.
fn refused(files: &[(&str, &str)], args: &[&str]) -> String {
    let dir = TempDir::new("hostile");
    for (name, text) in files {
        std::fs::write(dir.0.join(name), text).expect("write input");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(args)
        .current_dir(&dir.0)
        .output()
        .expect("the acoustobots binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(stderr.starts_with("error: "), "{stderr}");
    stderr
}

/// 1-based line of the first line of `text` that contains `marker`.
fn line_of(text: &str, marker: &str) -> usize {
    text.lines()
        .position(|l| l.contains(marker))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("`{marker}` not in the text"))
}

/// A scenario `text` given to `run` is refused at the line holding `marker`, naming `key`
/// and each of `says`.
fn scenario_refused(text: &str, marker: &str, key: &str, says: &[&str]) {
    let stderr = refused(&[("bad.toml", text)], &["run", "bad.toml", "-q"]);
    let at = format!("bad.toml:{}:", line_of(text, marker));
    assert!(stderr.contains(&at), "expected `{at}` in: {stderr}");
    assert!(
        stderr.contains(&format!("`{key}`")),
        "expected `{key}` in: {stderr}"
    );
    for s in says {
        assert!(stderr.contains(s), "expected `{s}` in: {stderr}");
    }
}

fn with(extra: &str) -> String {
    format!("{BASE}{extra}\n")
}

/// A sweep over `key` with `axis` (`values = …` or `range = … steps = …`) on a base scenario.
fn sweep(key: &str, axis: &str) -> String {
    format!("name = \"hostile sweep\"\nbase = \"base.toml\"\n[[axes]]\nname = \"x\"\nkey = \"{key}\"\n{axis}\n")
}

/// The stress base: a script on open ground, levitation pinned at 2 cm.
const STRESS_BASE: &str = r#"name = "stress base"
seed = 1
duration = 1.0
[task]
kind = "script"
[[robots]]
id = "tb3_0"
start_pose = [1.75, 0.85, 0.0]
script = [[0.0, 0.1, 0.0]]
[levitation]
fixed_height = 0.02
"#;

/// A board JSON of the 8×8 preset, changed by `edit`.
fn board_json(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let b = acoustics::Board::preset("acoustobots-8x8").expect("preset");
    let mut v: serde_json::Value = serde_json::from_str(&b.to_json()).expect("board json");
    edit(&mut v);
    v.to_string()
}

// ---- what panicked or aborted ----

#[test]
fn sweep_steps_beyond_the_cap_are_refused_before_anything_is_allocated() {
    for steps in ["18446744073709551615", "2000000000"] {
        let s = sweep(
            "levitation.fixed_height",
            &format!("range = [0.01, 0.02]\nsteps = {steps}"),
        );
        let e = refused(
            &[("base.toml", STRESS_BASE), ("sweep.toml", &s)],
            &["stress", "sweep.toml", "-q"],
        );
        assert!(
            e.contains(&format!("sweep.toml:{}:", line_of(&s, "name = \"x\""))),
            "{e}"
        );
        assert!(e.contains("`axes[0]`") && e.contains("100000"), "{e}");
    }
}

#[test]
fn a_board_larger_than_the_cap_is_refused_by_flag_and_by_file() {
    let e = refused(&[], &["field", "--grid", "100000"]);
    assert!(e.contains("--grid") && e.contains("1..=32"), "{e}");
    let big = board_json(|v| {
        let t = v["transducers"][0].clone();
        let ts: Vec<serde_json::Value> = (0..2000)
            .map(|i| {
                let mut t = t.clone();
                t["position"] = serde_json::json!([
                    0.0105 * f64::from(i % 50),
                    0.0105 * f64::from(i / 50),
                    0.0
                ]);
                t
            })
            .collect();
        v["transducers"] = serde_json::Value::Array(ts);
    });
    let e = refused(
        &[("big.json", &big)],
        &["trap", "--board", "big.json", "--height", "0.02"],
    );
    assert!(e.contains("2000 transducers: expected 1 to 1024"), "{e}");
}

#[test]
fn a_device_given_as_any_input_file_is_refused_before_it_is_read() {
    let layer = with("[map]\nlayers = { noise = \"/dev/zero\" }");
    let board = with("[levitation]\nboard = \"/dev/zero\"");
    let base = "name = \"s\"\nbase = \"/dev/zero\"\n[[axes]]\nname = \"x\"\nvalues = [1]\n";
    let cases: Vec<(Vec<(&str, &str)>, Vec<&str>)> = vec![
        (vec![], vec!["run", "/dev/zero"]),
        (vec![], vec!["stress", "/dev/zero"]),
        (vec![], vec!["map", "--telemetry", "/dev/zero"]),
        (
            vec![],
            vec!["trap", "--board", "/dev/zero", "--height", "0.02"],
        ),
        (
            vec![],
            vec!["trap", "--medium", "/dev/zero", "--height", "0.02"],
        ),
        (vec![("bad.toml", layer.as_str())], vec!["run", "bad.toml"]),
        (vec![("bad.toml", board.as_str())], vec!["run", "bad.toml"]),
        (vec![("sweep.toml", base)], vec!["stress", "sweep.toml"]),
    ];
    for (files, args) in cases {
        let e = refused(&files, &args);
        assert!(e.contains("not a regular file"), "{args:?}: {e}");
    }
    // A named pipe: refused without waiting for a writer that never comes.
    let dir = TempDir::new("hostile-fifo");
    let fifo = dir.0.join("pipe.toml");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    let fifo = fifo.display().to_string();
    let e = refused(&[], &["run", fifo.as_str()]);
    assert!(e.contains("not a regular file"), "{e}");
}

// ---- what hung ----

#[test]
fn settings_that_would_never_end_are_refused_with_their_bound() {
    let t = with("[levitation]\nbead_dt = 1e-300");
    scenario_refused(
        &t,
        "bead_dt",
        "levitation.bead_dt",
        &["[1e-6, 0.002] s", "1e-300"],
    );
    let t = with("[floor]\nbumps = [{ at = [1.0, 1.0], height = 0.001, radius = 1e6 }]");
    scenario_refused(&t, "bumps", "floor.bumps[0].radius", &["[0.005, 0.5] m"]);
    let t = BASE.replace("duration = 20.0", "duration = 1e7");
    scenario_refused(&t, "duration", "duration", &["[0.01, 1e6] s"]);
    let s = sweep(
        "floor.bumps",
        "values = [[{ at = [1.8, 0.85], height = 0.001, radius = 1e6 }]]",
    );
    let e = refused(
        &[("base.toml", STRESS_BASE), ("sweep.toml", &s)],
        &["stress", "sweep.toml", "-q"],
    );
    assert!(
        e.contains("`axes[0].values`") && e.contains("floor.bumps[0].radius"),
        "{e}"
    );
    let e = refused(&[], &["trap", "--grid", "300", "--table"]);
    assert!(e.contains("1..=32"), "{e}");
    // Counts: robots, waypoints.
    let many: String = (0..101)
        .map(|k| format!("[[robots]]\nid = \"r{k}\"\nstart = \"London\"\nroute = [\"Leeds\"]\n"))
        .collect();
    let t = format!("{}{many}", BASE.split("[[robots]]").next().unwrap_or(BASE));
    scenario_refused(
        &t,
        "[[robots]]",
        "robots",
        &["101 [[robots]] entries: expected 1 to 100"],
    );
    let layers: String = (0..17).map(|k| format!("l{k} = \"x.csv\", ")).collect();
    let t = with(&format!(
        "[map]\nlayers = {{ {} }}",
        layers.trim_end_matches(", ")
    ));
    scenario_refused(
        &t,
        "layers",
        "map.layers",
        &["17 layers: expected at most 16"],
    );
    let keys: Vec<String> = (0..33)
        .map(|_| "\"levitation.fixed_height\"".to_string())
        .collect();
    let axis = format!("keys = [{}]\nvalues = [0.02]", keys.join(", "));
    let s = sweep("levitation.fixed_height", &axis);
    let files = [("base.toml", STRESS_BASE), ("sweep.toml", s.as_str())];
    let e = refused(&files, &["stress", "sweep.toml", "-q"]);
    assert!(e.contains("34 keys: expected at most 32 per axis"), "{e}");
    let long = vec!["\"Leeds\""; 1001].join(", ");
    let t = BASE.replace("route = [\"Liverpool\"]", &format!("route = [{long}]"));
    scenario_refused(
        &t,
        "route = [",
        "robots[0].route",
        &["1001 entries: expected at most 1000"],
    );
}

// ---- what ran silently wrong ----

#[test]
fn supervisor_settings_that_switch_safety_off_are_refused() {
    for (line, key) in [
        ("pressure_limit = nan", "supervisor.pressure_limit"),
        ("pressure_limit = inf", "supervisor.pressure_limit"),
        ("pressure_limit = 0", "supervisor.pressure_limit"),
        ("probe_height = nan", "supervisor.probe_height"),
        ("probe_radius = nan", "supervisor.probe_radius"),
        ("lookahead = nan", "supervisor.lookahead"),
        ("lookahead = -1", "supervisor.lookahead"),
        ("min_margin = nan", "supervisor.min_margin"),
        ("min_margin = 1.5", "supervisor.min_margin"),
    ] {
        let t = with(&format!("[supervisor]\n{line}"));
        scenario_refused(&t, line, key, &["expected a number in"]);
    }
}

/// A limit within range but below what the traps need is run as asked, and said so up front.
#[test]
fn a_pressure_limit_below_the_traps_needs_is_said_before_the_bead_drops() {
    let dir = TempDir::new("hostile");
    let t = with("[supervisor]\npressure_limit = 100.0");
    std::fs::write(dir.0.join("low.toml"), &t).expect("write");
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(["run", "low.toml", "-q"])
        .current_dir(&dir.0)
        .output()
        .expect("runs");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains(
            "note: supervisor.pressure_limit (100 Pa) is below the peak the traps of level(s) 1, 2"
        ),
        "{out}"
    );
    assert!(out.contains("DROPPED"), "{out}");
}

#[test]
fn coverage_settings_that_gave_negative_zero_or_double_counts_are_refused() {
    for (from, to, key) in [
        (
            "sensing_radius = 0.15",
            "sensing_radius = 0",
            "task.sensing_radius",
        ),
        (
            "sensing_radius = 0.15",
            "sensing_radius = 1e308",
            "task.sensing_radius",
        ),
        ("budget = 6.0", "budget = 1e-300", "task.budget"),
    ] {
        let t = COVERAGE.replace(from, to);
        scenario_refused(&t, to, key, &["expected a number in"]);
    }
    let t = COVERAGE.replace(
        "[\"Leeds\", \"Manchester\"]",
        "[\"Leeds\", \"Leeds\", \"Leeds\"]",
    );
    scenario_refused(&t, "targets", "task.targets", &["Leeds is listed twice"]);
}

#[test]
fn a_layer_whose_span_overflows_is_refused_at_its_line_and_column() {
    let row = |k: usize| {
        (0..30)
            .map(|j| if (j + k) % 2 == 0 { "1e308" } else { "-1e308" })
            .collect::<Vec<_>>()
            .join(",")
    };
    let csv: String = (0..40).map(|k| row(k) + "\n").collect();
    let t = with("[map]\nfield = \"noise\"\nlayers = { noise = \"noise.csv\" }");
    let e = refused(
        &[("bad.toml", &t), ("noise.csv", &csv)],
        &["run", "bad.toml"],
    );
    assert!(e.contains("noise.csv:1") && e.contains("1e100"), "{e}");
    assert!(
        e.contains(&format!("bad.toml:{}:", line_of(&t, "layers"))),
        "{e}"
    );
}

#[test]
fn trap_heights_that_are_not_heights_are_refused_by_the_flag() {
    for h in ["nan", "inf", "0", "-0.02"] {
        let e = refused(&[], &["trap", "--height", h]);
        assert!(
            e.contains("--height") && e.contains("[0.005, 0.2] m"),
            "{h}: {e}"
        );
    }
}

#[test]
fn durations_boards_and_vibration_that_meant_nothing_are_refused() {
    let t = BASE.replace("duration = 20.0", "duration = 1e-300");
    scenario_refused(&t, "duration", "duration", &["[0.01, 1e6] s"]);
    let t = BASE.replace("duration = 20.0", "duration = 0.05")
        + "[rates]\nbase_hz = 10.0\npolicy_hz = 10.0\n";
    scenario_refused(&t, "duration", "duration", &["shorter than one base step"]);
    let t = with("[levitation]\nmount_height = 1e308");
    scenario_refused(
        &t,
        "mount_height",
        "levitation.mount_height",
        &["[0.05, 2] m"],
    );
    let t = with("[floor]\nvibration = { rms = 0.001, tones = 0 }");
    scenario_refused(&t, "vibration", "floor.vibration.tones", &["[1, 1000]"]);
    let stacked = board_json(|v| {
        for t in v["transducers"].as_array_mut().into_iter().flatten() {
            t["position"] = serde_json::json!([0.0, 0.0, 0.0]);
        }
    });
    let twisted = board_json(|v| v["transducers"][3]["phase_offset"] = serde_json::json!(1e308));
    for (board, says) in [
        (stacked, "transducers 0 and 1 are"),
        (twisted, "phase_offset in [−2π, 2π]"),
    ] {
        let t = with("[levitation]\nboard = \"board.json\"");
        let e = refused(
            &[("bad.toml", &t), ("board.json", &board)],
            &["run", "bad.toml"],
        );
        assert!(e.contains(says), "{e}");
        assert!(
            e.contains(&format!("bad.toml:{}:", line_of(&t, "board.json"))),
            "{e}"
        );
    }
}

// ---- what failed without saying where ----

#[test]
fn values_that_failed_mid_run_are_refused_at_load_with_their_key() {
    for (line, key) in [
        (
            "odometry = { left_bias = nan }",
            "robots[0].odometry.left_bias",
        ),
        (
            "odometry = { wheel_std = 1e308 }",
            "robots[0].odometry.wheel_std",
        ),
        (
            "mocap = { heading_std = 1e308 }",
            "robots[0].mocap.heading_std",
        ),
        ("overrides = { v_max = 1e308 }", "robots[0].overrides.v_max"),
    ] {
        let t = BASE.replace("id = \"tb3_1\"", &format!("id = \"tb3_1\"\n{line}"));
        scenario_refused(&t, line, key, &["expected a number in"]);
    }
    for (line, key) in [
        ("height_noise = 1e308", "levitation.height_noise"),
        ("p_ref = 1e308", "levitation.p_ref"),
    ] {
        scenario_refused(
            &with(&format!("[levitation]\n{line}")),
            line,
            key,
            &["expected a number in"],
        );
    }
    let t = with("[supervisor]\npressure_limit = -503");
    scenario_refused(
        &t,
        "pressure_limit",
        "supervisor.pressure_limit",
        &["[50, 10000] Pa"],
    );
}

#[test]
fn errors_found_after_parsing_name_their_line() {
    // Two robots one on top of the other: the second's start.
    let t = format!(
        "{BASE}[[robots]]\nid = \"tb3_2\"\nstart_pose = [1.80, 0.85, 0.0]\nroute = [\"Leeds\"]\n"
    )
    .replace("start = \"London\"", "start_pose = [1.75, 0.85, 0.0]");
    scenario_refused(
        &t,
        "[1.80",
        "robots[1].start_pose",
        &["would start overlapping robot `tb3_1`"],
    );
    // A city across the sea.
    let t = BASE.replace("route = [\"Liverpool\"]", "route = [\"Belfast\"]");
    scenario_refused(&t, "Belfast", "robots[0].route", &["Belfast"]);
    // [world] and [floor]: the sub-field, at its own line.
    let t = with("[world]\ncontact_debounce = 0.5\npenetration_tolerance = -1");
    scenario_refused(
        &t,
        "penetration",
        "world.penetration_tolerance",
        &["[0, 0.05] m"],
    );
    let t = with("[floor.vibration]\nrms = 0.001\nf_lo = 50.0\nf_hi = 20.0");
    scenario_refused(&t, "f_hi", "floor.vibration.f_hi", &["f_hi ≥ f_lo"]);
    // No level of this board and bead holds: said at the [levitation] line.
    let t = with("[levitation]\nbead_density = 25000.0");
    scenario_refused(&t, "[levitation]", "levitation", &[]);
}

#[test]
fn spelled_values_are_reported_as_given() {
    for (sig, says) in [
        ("foo", "unknown signature `foo`"),
        ("vortex:1e9", "unknown signature `vortex:1e9`"),
    ] {
        let e = refused(&[], &["trap", "--height", "0.02", "--signature", sig]);
        assert!(e.contains(says), "{e}");
    }
    let t = with("[levitation]\nbead = \"steel-1mm\"");
    scenario_refused(
        &t,
        "steel",
        "levitation.bead",
        &["unknown bead preset `steel-1mm`"],
    );
    let t = with("[levitation]\nbead_radius = 0.1");
    scenario_refused(
        &t,
        "bead_radius",
        "levitation.bead_radius",
        &["[1e-5, 0.0025] m", "wavelength"],
    );
}

#[test]
fn a_bad_base_file_is_blamed_on_itself() {
    let base = STRESS_BASE.replace("duration = 1.0", "duration = -1.0");
    let s = sweep("levitation.fixed_height", "values = [0.02]");
    let e = refused(
        &[("base.toml", &base), ("sweep.toml", &s)],
        &["stress", "sweep.toml", "-q"],
    );
    assert!(
        e.contains(&format!("base.toml:{}:", line_of(&base, "duration"))),
        "{e}"
    );
    assert!(!e.contains("sweep.toml"), "{e}");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_run() {
    // A run of 1e6 s would take hours: refusing at once is the only way to finish.
    let long = BASE
        .replace("duration = 20.0", "duration = 1e6")
        .replace("kind = \"route\"", "kind = \"script\"")
        .replace("route = [\"Liverpool\"]", "script = [[0.0, 0.1, 0.3]]");
    let files = [("long.toml", long.as_str()), ("a-file", "")];
    let e = refused(&files, &["run", "long.toml", "--out", "a-file"]);
    assert!(
        e.contains("--out a-file: exists and is not a folder"),
        "{e}"
    );
    let e = refused(
        &files,
        &["run", "long.toml", "--rrd", "no/such/folder/x.rrd"],
    );
    assert!(
        e.contains("--rrd no/such/folder/x.rrd: cannot create the file"),
        "{e}"
    );
    let s = sweep("levitation.fixed_height", "values = [0.02]");
    let files = [
        ("base.toml", STRESS_BASE),
        ("sweep.toml", s.as_str()),
        ("a-file", ""),
    ];
    let e = refused(&files, &["stress", "sweep.toml", "--out", "a-file/x"]);
    assert!(
        e.contains("--out a-file/x: cannot create the folder"),
        "{e}"
    );
}

#[test]
fn every_shipped_scenario_and_sweep_lies_within_the_key_ranges() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for dir in ["scenarios", "scenarios/stress"] {
        for entry in std::fs::read_dir(root.join(dir)).expect("scenarios") {
            let p = entry.expect("entry").path();
            if p.extension().is_some_and(|e| e == "toml") {
                let text = std::fs::read_to_string(&p).expect("read");
                let table: toml::Table = toml::from_str(&text).expect("toml");
                if table.contains_key("axes") {
                    sim::stress::Sweep::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                } else {
                    sim::scenario::keys::check_table(&table)
                        .unwrap_or_else(|e| panic!("{}: {e:?}", p.display()));
                }
            }
        }
    }
}

/// Tokens of `text` that show a NaN, an infinity or a negative zero.
fn bad_numbers(text: &str) -> Vec<String> {
    text.split(|c: char| c.is_whitespace() || ",:;()[]{}\"=%×".contains(c))
        .filter(|t| {
            let l = t.to_ascii_lowercase();
            l == "nan"
                || l == "inf"
                || l == "-inf"
                || (t.starts_with('-') && t.parse::<f64>() == Ok(0.0))
        })
        .map(str::to_string)
        .collect()
}

#[test]
fn summaries_never_show_nan_infinities_or_negative_zero() {
    // One base step, a coverage run that ends long before its budget, a trial set.
    let one_step = STRESS_BASE.replace("duration = 1.0", "duration = 0.01");
    let coverage = COVERAGE.replace("duration = 60.0", "duration = 1.0");
    let dir = TempDir::new("hostile");
    std::fs::write(dir.0.join("one.toml"), &one_step).expect("write");
    std::fs::write(dir.0.join("cov.toml"), &coverage).expect("write");
    for args in [
        vec!["run", "one.toml", "-q"],
        vec!["run", "one.toml", "-q", "--json"],
        vec!["run", "cov.toml", "-q"],
        vec!["run", "cov.toml", "-q", "--json"],
        vec!["run", "one.toml", "-q", "--trials", "3"],
        vec!["run", "one.toml", "-q", "--trials", "3", "--json"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
            .args(&args)
            .current_dir(&dir.0)
            .output()
            .expect("runs");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.contains("seed"), "{args:?}: {out}");
        assert_eq!(bad_numbers(&out), Vec::<String>::new(), "{args:?}: {out}");
    }
}

/// A reader that goes before the summary is printed (`acoustobots run … --json | head -c 0`):
/// the run ends as `cat` would, by the pipe's signal, with its outputs written and no panic.
#[cfg(unix)]
#[test]
fn a_reader_that_closes_the_pipe_ends_the_run_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let dir = TempDir::new("hostile");
    std::fs::write(
        dir.0.join("pipe.toml"),
        with("[levitation]\nenabled = false"),
    )
    .expect("write");
    let mut child = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(["run", "pipe.toml", "-q", "--json", "--out", "out"])
        .current_dir(&dir.0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    // The read end closed before the run has printed anything.
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("ends");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    // SIGPIPE is 13 on Linux, macOS and the BSDs.
    assert_eq!(o.status.signal(), Some(13), "{:?}: {err}", o.status);
    assert!(
        dir.0.join("out").join("summary.json").is_file(),
        "outputs written first"
    );
}
