//! `--set KEY=VALUE` and `acoustobots show`, through the binary: an override changes a run
//! exactly as editing the file would, a bad one is refused naming its flag, and `show` prints
//! a file that runs to the same result; completions and the man page cover every subcommand.

#[path = "common/mod.rs"]
mod common;
use common::TempDir;
use std::path::Path;
use std::process::Command;

fn acoustobots(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the acoustobots binary runs")
}

/// The summary of `run FILE --json ARGS`, without what differs between two runs of the same
/// scenario from two files (the file's name, wall time, real-time factor).
fn summary(dir: &Path, file: &str, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["run", file, "--json", "-q"];
    all.extend_from_slice(args);
    let o = acoustobots(dir, &all);
    assert!(
        o.status.success(),
        "{all:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("summary JSON");
    let m = v.as_object_mut().expect("an object");
    for k in ["file", "wall_time", "real_time_factor"] {
        m.remove(k);
    }
    v
}

fn shipped(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    std::fs::read_to_string(p).expect("a shipped scenario")
}

#[test]
fn an_override_changes_the_run_exactly_as_editing_the_file_would() {
    let dir = TempDir::new("overrides");
    let text = shipped("crossing-routes.toml");
    std::fs::write(dir.path().join("base.toml"), &text).expect("write");
    let sets: [(&str, toml::Value); 5] = [
        ("levitation.enabled", toml::Value::Boolean(false)),
        ("robots.0.overrides.v_max", toml::Value::Float(0.15)),
        ("robots.1.heading_deg", toml::Value::Float(45.0)),
        ("rates.telemetry_hz", toml::Value::Float(50.0)),
        ("task.tolerance", toml::Value::Float(0.25)),
    ];
    // The same changes made by hand to the text, as a user would edit the file.
    let edit = |text: &str, from: &str, to: &str| {
        assert!(text.contains(from), "no `{from}` in the scenario");
        text.replacen(from, to, 1)
    };
    let mut edited = edit(&text, "tolerance = 0.15", "tolerance = 0.25");
    edited = edit(
        &edited,
        "id = \"tb3_1\"\n",
        "id = \"tb3_1\"\noverrides = { v_max = 0.15 }\n",
    );
    edited = edit(&edited, "heading_deg = 135.0", "heading_deg = 45.0");
    edited = edit(&edited, "telemetry_hz = 100.0", "telemetry_hz = 50.0");
    edited.push_str("\n[levitation]\nenabled = false\n");
    std::fs::write(dir.path().join("edited.toml"), edited).expect("write");
    let flags: Vec<String> = sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
    let mut args = Vec::new();
    for f in &flags {
        args.extend(["--set", f.as_str()]);
    }
    let by_flag = summary(dir.path(), "base.toml", &args);
    let by_edit = summary(dir.path(), "edited.toml", &[]);
    assert_eq!(by_flag, by_edit);
    // And it did change the run.
    assert_ne!(by_flag, summary(dir.path(), "base.toml", &[]));
    assert!(by_flag["robots"][0]["levitation"].is_null());
}

#[test]
fn a_bad_override_is_refused_naming_its_flag() {
    let dir = TempDir::new("overrides-bad");
    std::fs::write(
        dir.path().join("s.toml"),
        shipped("london-liverpool-edinburgh.toml"),
    )
    .expect("write");
    for (set, says) in [
        (
            "levitation.bead_dt=1e-300",
            "`levitation.bead_dt`: expected a number in [1e-6, 0.002] s",
        ),
        (
            "robots.0.profile=roomba",
            "`robots[0].profile`: unknown robot profile `roomba`",
        ),
        (
            "robots.0.route=[\"Belfast\"]",
            "`robots[0].route`: a burger",
        ),
        (
            "task.tolerance=abc",
            "`task.tolerance`: invalid type: string \"abc\"",
        ),
        (
            "rates.policy_hz=1000",
            "`rates.policy_hz`: expected at most rates.base_hz",
        ),
        (
            "robots.0.profle=burger",
            "`robots[0].profle`: unknown field `profle`",
        ),
        (
            "robots.7.profile=burger",
            "index 7 past the array's 1 items",
        ),
        // An error about the table the key sits in names the flag too.
        ("levitation.bead_density=25000.0", "`levitation`"),
    ] {
        let o = acoustobots(dir.path(), &["run", "s.toml", "-q", "--set", set]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(
            e.starts_with(&format!("error: --set {set}: ")),
            "{set}: {e}"
        );
        assert!(e.contains(says), "{set}: {e}");
    }
    // The same on the other commands that read scenarios.
    let sweep = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/stress/jerk-stop.toml");
    let sweep = sweep.display().to_string();
    for args in [
        vec![
            "evaluate",
            "s.toml",
            "-q",
            "--set",
            "levitation.bead_dt=1e-300",
        ],
        vec![
            "stress",
            sweep.as_str(),
            "-q",
            "--set",
            "levitation.bead_dt=1e-300",
        ],
        vec!["show", "s.toml", "--set", "levitation.bead_dt=1e-300"],
    ] {
        let o = acoustobots(dir.path(), &args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("--set levitation.bead_dt=1e-300: `levitation.bead_dt`: expected"),
            "{args:?}: {e}"
        );
    }
    // An error elsewhere still names the file's own line.
    let o = acoustobots(
        dir.path(),
        &["run", "s.toml", "-q", "--set", "robots.0.profile=waffle_pi"],
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.starts_with("error: s.toml:18: `robots[0].route`: a waffle_pi"),
        "{e}"
    );
    // The last --set of a key is the one that counts, and the one named.
    let twice = [
        "run",
        "s.toml",
        "-q",
        "--set",
        "levitation.bead_dt=1e-300",
        "--set",
        "levitation.bead_dt=3.0",
    ];
    let e = String::from_utf8_lossy(&acoustobots(dir.path(), &twice).stderr).into_owned();
    assert!(
        e.starts_with("error: --set levitation.bead_dt=3.0: "),
        "{e}"
    );
    // Refused as the flag is read: no KEY=VALUE, or a path deeper than any key.
    for (set, says) in [
        ("no-equals-sign", "expected KEY=VALUE"),
        (
            "a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q=1",
            "a key path has at most 16 parts",
        ),
    ] {
        let o = acoustobots(dir.path(), &["run", "s.toml", "--set", set]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("'--set <KEY=VALUE>'") && e.contains(says), "{e}");
    }
}

#[test]
fn show_prints_a_file_that_runs_to_the_same_result() {
    let dir = TempDir::new("show");
    for (name, extra) in [
        ("london-liverpool-edinburgh.toml", vec![]),
        (
            "crossing-routes.toml",
            vec!["--set", "levitation.enabled=false"],
        ),
        ("coverage-two-robots.toml", vec!["--set", "duration=8.0"]),
    ] {
        std::fs::write(dir.path().join(name), shipped(name)).expect("write");
        let mut args = vec!["show", name];
        args.extend(&extra);
        let o = acoustobots(dir.path(), &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let shown = String::from_utf8(o.stdout).expect("utf-8");
        // Every default is written out.
        for key in [
            "[robots.overrides]",
            "lin_jerk_max",
            "[supervisor]",
            "pressure_limit",
            "[world]",
        ] {
            assert!(shown.contains(key), "{name}: no {key} in\n{shown}");
        }
        std::fs::write(dir.path().join("shown.toml"), &shown).expect("write");
        assert_eq!(
            summary(dir.path(), "shown.toml", &[]),
            summary(dir.path(), name, &extra),
            "{name}"
        );
        // And shown again, it is the same file.
        let again = acoustobots(dir.path(), &["show", "shown.toml"]);
        assert_eq!(String::from_utf8_lossy(&again.stdout), shown);
    }
}

/// Shell completions and the man page come from the same clap definitions as `--help`: every
/// subcommand and the new flags are in them.
#[test]
fn completions_and_the_man_page_cover_every_subcommand() {
    let dir = TempDir::new("man");
    let subcommands = [
        "run", "show", "field", "trap", "solve", "map", "stress", "evaluate",
    ];
    for shell in ["bash", "zsh", "fish"] {
        let o = acoustobots(dir.path(), &["completions", shell]);
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        for s in subcommands {
            assert!(text.contains(s), "{shell}: no {s}");
        }
        // bash and zsh spell the flag out, fish names it `-l set`.
        assert!(
            text.contains("--set") || text.contains("-l set "),
            "{shell}: no --set"
        );
    }
    let o = acoustobots(dir.path(), &["man"]);
    assert!(o.status.success());
    let roff = String::from_utf8_lossy(&o.stdout);
    assert!(roff.starts_with(".ie") && roff.contains(".TH acoustobots 1"));
    for s in subcommands {
        assert!(
            roff.contains(&format!(".TH acoustobots-{s} ")),
            "no page for {s}"
        );
    }
}
