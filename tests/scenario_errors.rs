//! Bad scenario files: `acoustobots run` refuses them before the run with exit code 2 and a
//! message naming the file, the line and the field and saying what was expected; the library
//! (`Scenario::from_str`, `Twin::new`) returns the same errors typed.

#[path = "common/mod.rs"]
mod common;
use common::TempDir;

use sim::planner::PlanError;
use sim::scenario::{Scenario, ScenarioError};
use sim::twin::{Twin, TwinError};
use std::path::Path;
use std::process::Command;

/// A valid route scenario; the cases below change one line (numbered in the comments).
const BASE: &str = r#"name = "bad"
seed = 1
duration = 20.0
[task]
kind = "route"
tolerance = 0.2
[[robots]]
id = "tb3_1"
profile = "burger"
start = "London"
route = ["Liverpool", "Edinburgh"]
"#;

/// BASE with 1-based line `n` replaced by `with` (which may hold several lines).
fn replace_line(n: usize, with: &str) -> String {
    let mut lines: Vec<&str> = BASE.lines().collect();
    assert!(n >= 1 && n <= lines.len());
    lines[n - 1] = with;
    lines.join("\n") + "\n"
}

/// Runs `acoustobots run` on `text` written to a file; returns (file path, stderr) after
/// checking it was refused with exit code 2, printed nothing on stdout, wrote no output folder
/// and did not panic.
fn refused(text: &str) -> (String, String) {
    let dir = TempDir::new("errors");
    let file = dir.0.join("bad.toml");
    std::fs::write(&file, text).unwrap();
    refused_path(&file, &dir)
}

fn refused_path(file: &Path, dir: &TempDir) -> (String, String) {
    let out = dir.0.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .arg("run")
        .arg(file)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .expect("the acoustobots binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        o.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(
        !out.exists(),
        "refused before the run, yet {} exists",
        out.display()
    );
    (file.display().to_string(), stderr)
}

/// stderr says `file:line:` (as `file:line:` or `file:line:column:`), names `field` and
/// contains each of `says`.
fn says(stderr: &str, file: &str, line: usize, field: &str, says: &[&str]) {
    let at = format!("{file}:{line}:");
    assert!(stderr.contains(&at), "expected `{at}` in: {stderr}");
    assert!(
        stderr.contains(field),
        "expected the field `{field}` in: {stderr}"
    );
    for s in says {
        assert!(stderr.contains(s), "expected `{s}` in: {stderr}");
    }
}

fn from_str(text: &str) -> Result<(Scenario, sim::mapper::FloorMap), ScenarioError> {
    Scenario::from_str(text, "bad.toml", Path::new("."))
}

/// The library's error for `text` is `Invalid` at `line` for `field`.
fn invalid_at(text: &str, line: usize, field: &str) -> String {
    match from_str(text) {
        Err(e @ ScenarioError::Invalid { .. }) => {
            let ScenarioError::Invalid {
                line: l, field: f, ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!((*l, f.as_str()), (line, field), "{e}");
            e.to_string()
        }
        Err(e) => panic!("expected an Invalid error at line {line} for {field}, got {e:?}"),
        Ok(_) => panic!("expected an error at line {line} for {field}, got Ok"),
    }
}

#[test]
fn the_base_scenario_is_valid() {
    let (sc, map) = from_str(BASE).expect("BASE resolves");
    assert_eq!(sc.robots.len(), 1);
    Twin::new(sc, &map).expect("BASE plans");
}

#[test]
fn an_unknown_key_is_refused_with_its_line_and_the_keys_expected() {
    // Line 3 is the new key.
    let text = replace_line(2, "seed = 1\nspead = 1");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        3,
        "spead",
        &["unknown field", "expected one of", "`seed`"],
    );
    let e = from_str(&text).unwrap_err();
    assert!(
        matches!(
            e,
            ScenarioError::Syntax {
                line: 3,
                column: 1,
                ..
            }
        ),
        "{e:?}"
    );

    // Inside a table the message says which table.
    let text = replace_line(6, "tolerance = 0.2\nspeed = 1");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        7,
        "speed",
        &["task", "unknown field", "`tolerance`"],
    );

    // And inside [[robots]].
    let text = replace_line(9, "profile = \"burger\"\nstart_posee = [1.0, 1.0]");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        10,
        "start_posee",
        &["unknown field", "`start_pose`"],
    );
}

#[test]
fn a_wrong_type_names_the_field_and_the_type_expected() {
    let (file, err) = refused(&replace_line(2, "seed = \"x\""));
    says(
        &err,
        &file,
        2,
        "`seed`",
        &["invalid type", "string", "expected u64"],
    );
    let (file, err) = refused(&replace_line(6, "tolerance = \"wide\""));
    says(&err, &file, 6, "task.tolerance", &["expected f64"]);
    let (file, err) = refused(&replace_line(11, "route = \"Liverpool\""));
    says(
        &err,
        &file,
        11,
        "route",
        &["invalid type", "expected a sequence"],
    );
}

#[test]
fn an_unknown_city_is_refused_with_the_cities_known() {
    let text = replace_line(11, "route = [\"Liverpool\", \"Atlantis\"]");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        11,
        "robots[0].route",
        &["unknown city `Atlantis`", "expected one of", "Edinburgh"],
    );
    invalid_at(&text, 11, "robots[0].route");
    let text = replace_line(10, "start = \"Gotham\"");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        10,
        "robots[0].start",
        &["unknown city `Gotham`"],
    );
}

#[test]
fn a_start_in_the_sea_or_off_the_floor_is_refused() {
    // (0.5, 3.5) is open sea north-west of Scotland.
    let text = replace_line(10, "start_pose = [0.5, 3.5, 0.0]");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        10,
        "robots[0].start_pose",
        &["in the sea", "land"],
    );
    invalid_at(&text, 10, "robots[0].start_pose");
    let text = replace_line(10, "start_pose = [3.5, 1.0]");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        10,
        "robots[0].start_pose",
        &["off the", "floor"],
    );
    let text = replace_line(10, "start = \"London\"\nstart_pose = [2.0, 0.8]");
    let (file, err) = refused(&text);
    says(&err, &file, 10, "robots[0].start", &["not both"]);
}

#[test]
fn a_robot_that_cannot_fit_is_refused() {
    // (2.1, 0.95) in East Anglia has 0.18 m to the coast: room for a Burger (0.10 m), not for a
    // Waffle Pi (0.22 m).
    let burger = replace_line(10, "start_pose = [2.1, 0.95, 0.0]");
    from_str(&burger).expect("a burger fits at (2.1, 0.95)");
    let text = burger.replace("profile = \"burger\"", "profile = \"waffle_pi\"");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        10,
        "robots[0].start_pose",
        &["waffle_pi", "does not fit", "coast"],
    );
    invalid_at(&text, 10, "robots[0].start_pose");

    // A Waffle Pi cannot get within the 0.2 m tolerance of Liverpool at all.
    let text = replace_line(9, "profile = \"waffle_pi\"");
    let (file, err) = refused(&text);
    says(
        &err,
        &file,
        11,
        "robots[0].route",
        &["waffle_pi", "Liverpool", "tolerance"],
    );
}

#[test]
fn a_waffle_route_to_edinburgh_is_refused_by_the_planner_as_too_narrow() {
    // With a tolerance wide enough for every city, the route itself is the problem: the land
    // between England and Scotland is too narrow for a Waffle Pi plus the clearance margin.
    let text = replace_line(6, "tolerance = 0.5")
        .replace("profile = \"burger\"", "profile = \"waffle_pi\"")
        .replace(
            "route = [\"Liverpool\", \"Edinburgh\"]",
            "route = [\"Edinburgh\"]",
        );
    let (sc, map) = from_str(&text).expect("parses and resolves");
    match Twin::new(sc, &map) {
        Err(TwinError::Plan { robot, source, .. }) => {
            assert_eq!(robot, "tb3_1");
            assert!(
                matches!(&source, PlanError::TooNarrow { .. })
                    || matches!(&source, PlanError::Leg { source, .. } if matches!(**source, PlanError::TooNarrow { .. })),
                "{source:?}"
            );
        }
        Err(e) => panic!("expected a planning error, got {e:?}"),
        Ok(_) => panic!("a Waffle Pi route to Edinburgh was planned"),
    }
    let (file, err) = refused(&text);
    assert!(err.contains(&file), "{err}");
    for s in ["tb3_1", "cannot plan", "too narrow", "0.27 m"] {
        assert!(err.contains(s), "expected `{s}` in: {err}");
    }
    // Each cause is said once, not repeated down the error chain.
    assert_eq!(err.matches("too narrow").count(), 1, "{err}");
}

#[test]
fn a_missing_file_is_named() {
    let dir = TempDir::new("errors");
    let file = dir.0.join("no-such-scenario.toml");
    let (name, err) = refused_path(&file, &dir);
    assert!(err.contains(&name), "{err}");
    assert!(err.contains("cannot read"), "{err}");
    assert_eq!(err.matches("No such file").count(), 1, "said once: {err}");
}

#[test]
fn duplicate_robot_ids_are_refused_at_the_second() {
    let text = format!("{BASE}[[robots]]\nid = \"tb3_2\"\nstart = \"Leeds\"\nroute = [\"Liverpool\"]\n[[robots]]\nid = \"tb3_1\"\nstart = \"Leicester\"\nroute = [\"Liverpool\"]\n");
    let (file, err) = refused(&text);
    says(&err, &file, 17, "robots[2].id", &["unique", "tb3_1"]);
    invalid_at(&text, 17, "robots[2].id");
}

#[test]
fn non_positive_or_non_finite_durations_are_refused() {
    for (value, shown) in [
        ("-5.0", "-5"),
        ("0.0", "0"),
        ("nan", "NaN"),
        ("inf", "inf"),
        ("-0.0", "-0"),
    ] {
        let text = replace_line(3, &format!("duration = {value}"));
        let (file, err) = refused(&text);
        says(
            &err,
            &file,
            3,
            "duration",
            &["expected a number in [0.01, 1e6] s", shown],
        );
        invalid_at(&text, 3, "duration");
    }
    let text = replace_line(3, "duration = 1e9");
    let (file, err) = refused(&text);
    says(&err, &file, 3, "duration", &["[0.01, 1e6] s", "1e9"]);
}

#[test]
fn a_toml_syntax_error_gives_line_and_column() {
    let text = replace_line(6, "tolerance = ");
    let (file, err) = refused(&text);
    assert!(err.contains(&format!("{file}:6:")), "{err}");
    let text = replace_line(8, "id = \"tb3_1");
    let (file, err) = refused(&text);
    assert!(err.contains(&format!("{file}:8:")), "{err}");
}

#[test]
fn other_checked_fields_name_their_line() {
    let cases: &[(usize, &str, usize, &str, &str)] = &[
        (5, "kind = \"dance\"", 5, "kind", "unknown variant `dance`"),
        (6, "tolerance = -0.1", 6, "task.tolerance", "[0.02, 1] m"),
        (
            9,
            "profile = \"roomba\"",
            9,
            "robots[0].profile",
            "unknown robot profile",
        ),
        (11, "route = []", 8, "robots[0].route", "needs a `route`"),
        // Regression (found by tests/scenario_fuzz.rs): a 1e308 Hz mocap was accepted and
        // hung the run, drawing every sample inside the first base step.
        (
            9,
            "profile = \"burger\"\nmocap = { rate_hz = 1e308 }",
            10,
            "robots[0].mocap.rate_hz",
            "[0, 10000] Hz",
        ),
        (
            9,
            "profile = \"burger\"\noverrides = { v_max = -1.0 }",
            10,
            "robots[0].overrides.v_max",
            "[0.001, 5] m/s",
        ),
    ];
    for &(n, with, line, field, msg) in cases {
        let (file, err) = refused(&replace_line(n, with));
        says(&err, &file, line, field, &[msg]);
    }
}

/// The `[levitation]` keys added with the coupled twin's later work name their field.
#[test]
fn bad_levitation_keys_name_their_field() {
    let cases: &[(&str, &str, &str)] = &[
        ("phase_levels = 1", "levitation.phase_levels", "[2, 256]"),
        // The AcoustoBots frame flags bit 7 of its first byte: 200 levels do not fit.
        ("phase_levels = 200", "levitation.phase_levels", "≤ 128"),
        (
            "neighbour_range = 0.0",
            "levitation.neighbour_range",
            "[0.01, 10] m",
        ),
        ("bead_dt = 0.01", "levitation.bead_dt", "[1e-6, 0.002] s"),
    ];
    for &(with, field, msg) in cases {
        // Each key is named at its own line, below the section's.
        let text = format!("{BASE}[levitation]\n{with}\n");
        let e = invalid_at(&text, 13, field);
        assert!(e.contains(msg), "{with}: {e}");
    }
    // An integrator that does not exist names those that do.
    let (file, err) = refused(&format!("{BASE}[levitation]\nintegrator = \"leapfrog\"\n"));
    says(
        &err,
        &file,
        13,
        "integrator",
        &[
            "unknown variant `leapfrog`",
            "`trap-split`",
            "`velocity-verlet`",
        ],
    );
}

#[test]
fn the_learned_policy_is_refused_where_it_cannot_serve_naming_the_key() {
    // Only route tasks: a scripted robot with policy = "maddpg" is refused at `policy.kind`.
    let script = BASE
        .replace("kind = \"route\"", "kind = \"script\"")
        .replace(
            "route = [\"Liverpool\", \"Edinburgh\"]",
            "script = [[0.0, 0.1, 0.0]]",
        )
        + "[policy]\nkind = \"maddpg\"\n";
    let line = script.lines().count();
    let (file, err) = refused(&script);
    says(&err, &file, line, "policy.kind", &["route tasks"]);
    // A weights file that is not there is refused at `policy.weights`, before anything runs.
    let missing = format!("{BASE}[policy]\nkind = \"maddpg\"\nweights = \"nowhere.safetensors\"\n");
    let line = missing.lines().count();
    let (file, err) = refused(&missing);
    says(&err, &file, line, "nowhere.safetensors", &[]);
    // A kind that does not exist names the two that do.
    let (file, err) = refused(&format!("{BASE}[policy]\nkind = \"dqn\"\n"));
    says(
        &err,
        &file,
        BASE.lines().count() + 2,
        "dqn",
        &["planner", "maddpg"],
    );
}

#[test]
fn real_robot_keys_are_checked_naming_their_line() {
    let second = "[[robots]]\nid = \"tb3_2\"\nstart = \"Leeds\"\nroute = [\"Edinburgh\"]\nbackend = \"ros2\"\n";
    // A run is all simulated or all real: the second robot's backend is refused.
    let mixed = format!("{BASE}{second}");
    let line = mixed
        .lines()
        .position(|l| l.starts_with("backend"))
        .unwrap()
        + 1;
    let e = invalid_at(&mixed, line, "robots[1].backend");
    assert!(e.contains("mixing"), "{e}");
    let real = BASE.replace("route = [", "backend = \"ros2\"\nroute = [");
    let with = |extra: &str| {
        real.replace(
            "backend = \"ros2\"\n",
            &format!("backend = \"ros2\"\n{extra}\n"),
        )
    };
    let line_of =
        |text: &str, key: &str| text.lines().position(|l| l.starts_with(key)).unwrap() + 1;
    // PhaseSpace poses need the rigid body.
    let t = with("pose_source = \"phasespace\"");
    let e = invalid_at(&t, line_of(&t, "pose_source"), "robots[0].pose_source");
    assert!(e.contains("rigid_id"), "{e}");
    // A board address is an IP (a port optional), and needs levitation on.
    let t = with("board_address = \"the-board\"");
    let e = invalid_at(&t, line_of(&t, "board_address"), "robots[0].board_address");
    assert!(e.contains("expected an IP address"), "{e}");
    // With levitation off, nothing goes to the board, and the run says so.
    let (sc, _) =
        from_str(&(with("board_address = \"10.0.0.7\"") + "[levitation]\nenabled = false\n"))
            .unwrap();
    assert_eq!(sc.robots[0].link.board, None);
    assert!(
        sc.notes
            .iter()
            .any(|n| n.contains("nothing is sent to its board at 10.0.0.7:54007")),
        "{:?}",
        sc.notes
    );
    let (sc, _) = from_str(&with("board_address = \"10.0.0.7\"")).unwrap();
    assert_eq!(
        sc.robots[0].link.board,
        Some("10.0.0.7:54007".parse().unwrap()),
        "port 54007 by default"
    );
    assert_eq!(
        sc.robots[0].link.namespace, "tb3_1",
        "the id is the namespace by default"
    );
    // A namespace ROS cannot take.
    let t = with("namespace = \"1st robot\"");
    invalid_at(&t, line_of(&t, "namespace"), "robots[0].namespace");
    // Shadow mode shadows real robots only; the watchdog's timeouts must be positive.
    let t = format!("{BASE}[shadow]\nenabled = true\n");
    let e = invalid_at(&t, line_of(&t, "enabled"), "shadow.enabled");
    assert!(e.contains("real robots"), "{e}");
    let t = format!("{real}[watchdog]\npose_timeout = -1.0\n");
    let e = invalid_at(&t, line_of(&t, "[watchdog]"), "watchdog");
    assert!(e.contains("pose_timeout"), "{e}");
    // An unknown ROS distribution names the known ones.
    let (file, err) = refused(&format!("{real}[ros2]\ndistro = \"rolling\"\n"));
    says(
        &err,
        &file,
        real.lines().count() + 2,
        "distro",
        &["humble", "jazzy"],
    );
}
