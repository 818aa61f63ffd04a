//! End-to-end tests of `acoustobots run`: the README's main job, the motion limits seen in the
//! telemetry, robot–robot and robot–coast contacts, and determinism. Every run goes through the
//! binary; telemetry is read back from the files it writes with `read_csv`.

#[path = "common/mod.rs"]
mod common;
use common::TempDir;

use serde_json::Value;
use sim::scenario::{point_clearance, Scenario};
use sim::telemetry_logger::{read_csv, EventRecord as Event, TelemetryRow};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROUTE: &str = "scenarios/london-liverpool-edinburgh.toml";

/// The burger's limits (robots/src/profile.rs): v_max, w_max, Nav2 acceleration limits and the
/// project's jerk limits.
const V_MAX: f64 = 0.22;
const W_MAX: f64 = 2.84;
const LIN_ACC: f64 = 2.5;
const ANG_ACC: f64 = 3.2;
const LIN_JERK: f64 = 10.0;
const ANG_JERK: f64 = 16.0;
const BURGER_RADIUS: f64 = 0.10;
/// base_hz = telemetry_hz = 100 in every scenario here: one row per robot per base step.
const DT: f64 = 0.01;
/// Floating-point slack on limits recomputed by differencing (errors are ~1e-12).
const EPS: f64 = 1e-6;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn acoustobots(args: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_acoustobots"));
    c.current_dir(workspace()).args(args);
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().expect("the acoustobots binary runs")
}

fn ok_json(args: &[&str], envs: &[(&str, &str)]) -> Value {
    let o = acoustobots(args, envs);
    assert!(
        o.status.success(),
        "{args:?} exited {:?}: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    serde_json::from_str(&out)
        .unwrap_or_else(|e| panic!("{args:?}: not one JSON object ({e}): {out}"))
}

/// A finished run with --out: its summary.json, telemetry and events.
struct Run {
    summary: Value,
    telemetry: Vec<TelemetryRow>,
    events: Vec<Event>,
    dir: TempDir,
}

impl Run {
    fn robot(&self, id: &str) -> &Value {
        self.summary["robots"]
            .as_array()
            .expect("robots array")
            .iter()
            .find(|r| r["id"] == id)
            .unwrap_or_else(|| panic!("no robot {id} in {}", self.summary))
    }
    fn rows(&self, id: &str) -> Vec<&TelemetryRow> {
        let rows: Vec<&TelemetryRow> = self.telemetry.iter().filter(|r| r.robot == id).collect();
        assert!(!rows.is_empty(), "no telemetry for {id}");
        rows
    }
}

fn run_file(file: &Path, extra: &[&str]) -> Run {
    let dir = TempDir::new("run");
    let out = dir.path().join("out");
    let mut args = vec![
        "run",
        file.to_str().expect("utf-8 path"),
        "--quiet",
        "--out",
        out.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    let o = acoustobots(&args, &[]);
    assert!(
        o.status.success(),
        "{args:?} exited {:?}: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).expect("summary.json written"),
    )
    .expect("summary.json is JSON");
    let telemetry = read_csv(&out.join("telemetry.csv")).expect("telemetry.csv reads back");
    let events = read_csv(&out.join("events.csv")).expect("events.csv reads back");
    Run {
        summary,
        telemetry,
        events,
        dir,
    }
}

/// Writes `text` as a scenario file in a temp dir and runs it.
fn run_text(text: &str) -> Run {
    let dir = TempDir::new("scenario");
    let file = dir.path().join("scenario.toml");
    std::fs::write(&file, text).expect("write scenario");
    run_file(&file, &[])
}

fn f(v: &Value) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn floor_map() -> sim::mapper::FloorMap {
    let text = std::fs::read_to_string(workspace().join(ROUTE)).expect("route scenario");
    Scenario::from_str(&text, ROUTE, &workspace().join("scenarios"))
        .expect("route scenario resolves")
        .1
}

// ---------------------------------------------------------------------------------------------
// 1. The README's main job.

#[test]
fn main_job_drives_london_liverpool_edinburgh_on_land_and_says_so() {
    let s = ok_json(&["run", ROUTE, "--json"], &[]);
    assert_eq!(s["success"], true, "{s}");
    assert_eq!(s["task"], "route");
    let robots = s["robots"].as_array().expect("robots");
    assert_eq!(robots.len(), 1);
    let r = &robots[0];
    assert_eq!(r["id"], "tb3_1");
    assert_eq!(r["profile"], "burger");
    assert_eq!(r["success"], true);
    let wps = r["waypoints"].as_array().expect("waypoints");
    let names: Vec<&str> = wps.iter().map(|w| w["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["Liverpool", "Edinburgh"]);
    for w in wps {
        assert_eq!(w["reached"], true, "{w}");
    }
    let (tl, te) = (f(&wps[0]["t"]), f(&wps[1]["t"]));
    assert!(
        0.0 < tl && tl < te,
        "Liverpool at {tl} s, Edinburgh at {te} s"
    );
    assert!(te <= f(&s["sim_time"]) + 1e-9);
    assert_eq!(r["collisions"], 0);
    assert_eq!(r["coast_collisions"], 0);
    assert_eq!(r["robot_collisions"], 0);
    let (planned, driven) = (f(&r["planned_length"]), f(&r["distance"]));
    assert!(planned > 1.0, "planned {planned} m");
    assert!(
        (driven - planned).abs() <= 0.2 * planned,
        "driven {driven} m vs planned {planned} m"
    );
    assert!(r["finish_time"].is_number(), "the robot finished: {r}");
}

#[test]
fn main_job_telemetry_stays_on_land_and_reaches_each_city_in_order() {
    let run = run_file(&workspace().join(ROUTE), &[]);
    let map = floor_map();
    for row in run.rows("tb3_1") {
        let room = point_clearance(&map.grid, [row.x, row.y]);
        assert!(
            room >= BURGER_RADIUS - 0.002,
            "t = {}: body {:.4} m into the sea at ({}, {})",
            row.t,
            BURGER_RADIUS - room,
            row.x,
            row.y
        );
        assert!(!row.blocked, "t = {}: blocked on a clean route", row.t);
    }
    let reached: Vec<&str> = run
        .events
        .iter()
        .filter(|e| e.kind == "waypoint")
        .map(|e| e.detail.as_str())
        .collect();
    assert_eq!(reached, ["reached Liverpool", "reached Edinburgh"]);
    assert!(run.events.iter().all(|e| e.kind != "contact"));
    // The summary's distance is the telemetry's path length (one row per step).
    let rows = run.rows("tb3_1");
    let start = &run.robot("tb3_1")["start"];
    let mut prev = [f(&start[0]), f(&start[1])];
    let mut len = 0.0;
    for r in &rows {
        len += (r.x - prev[0]).hypot(r.y - prev[1]);
        prev = [r.x, r.y];
    }
    let d = f(&run.robot("tb3_1")["distance"]);
    assert!(
        (len - d).abs() < 1e-6,
        "telemetry path {len} m, summary {d} m"
    );
}

// ---------------------------------------------------------------------------------------------
// 2. Velocity, acceleration and jerk limits, recomputed from the logged velocities.

/// Checks one robot's rows against the burger's limits and returns (max |v|, max |ω|,
/// max |dv/dt|, max |jerk|) seen, so callers can check the limits were actually approached.
///
/// Acceleration and jerk are recomputed by differencing the logged v and ω (dt = 0.01), with the
/// robot at rest at t = 0. A step where `blocked` is true is a bumper stop: the world refused
/// the step and base_ctrl was halted dead (velocity and acceleration to zero at once), which is
/// an impact, not driving, so the acceleration of that step and the jerk of that step and the
/// next are not judged against the limits.
fn check_limits(rows: &[&TelemetryRow]) -> [f64; 4] {
    let mut seen = [0.0_f64; 4];
    let (mut v0, mut w0, mut a0, mut b0) = (0.0, 0.0, 0.0, 0.0);
    let mut prev_blocked = false;
    let mut t0 = 0.0;
    for (k, r) in rows.iter().enumerate() {
        let ctx = format!("{} row {k} (t = {})", r.robot, r.t);
        assert!((r.t - t0 - DT).abs() < 1e-9, "{ctx}: rows not {DT} s apart");
        assert!(r.v.abs() <= V_MAX + 1e-12, "{ctx}: |v| = {} > {V_MAX}", r.v);
        assert!(r.w.abs() <= W_MAX + 1e-12, "{ctx}: |ω| = {} > {W_MAX}", r.w);
        assert!(
            r.acc.abs() <= LIN_ACC + 1e-12,
            "{ctx}: logged acc {}",
            r.acc
        );
        assert!(
            r.ang_acc.abs() <= ANG_ACC + 1e-12,
            "{ctx}: logged ang_acc {}",
            r.ang_acc
        );
        for (name, c, lim) in [("cmd_v", r.cmd_v, V_MAX), ("cmd_w", r.cmd_w, W_MAX)] {
            assert!(
                (c * 100.0 - (c * 100.0).round()).abs() < 1e-6,
                "{ctx}: {name} = {c} is not a multiple of 0.01"
            );
            assert!(c.abs() <= lim + 1e-12, "{ctx}: {name} = {c} beyond {lim}");
        }
        let a = (r.v - v0) / DT;
        let b = (r.w - w0) / DT;
        if !r.blocked {
            assert!(a.abs() <= LIN_ACC + EPS, "{ctx}: dv/dt = {a} > {LIN_ACC}");
            assert!(b.abs() <= ANG_ACC + EPS, "{ctx}: dω/dt = {b} > {ANG_ACC}");
            seen[2] = seen[2].max(a.abs());
            if !prev_blocked {
                let (ja, jb) = ((a - a0) / DT, (b - b0) / DT);
                assert!(ja.abs() <= LIN_JERK + EPS, "{ctx}: jerk {ja} > {LIN_JERK}");
                assert!(
                    jb.abs() <= ANG_JERK + EPS,
                    "{ctx}: angular jerk {jb} > {ANG_JERK}"
                );
                seen[3] = seen[3].max(ja.abs());
            }
        }
        seen[0] = seen[0].max(r.v.abs());
        seen[1] = seen[1].max(r.w.abs());
        (v0, w0, a0, b0, t0, prev_blocked) = (r.v, r.w, a, b, r.t, r.blocked);
    }
    seen
}

#[test]
fn route_telemetry_never_exceeds_the_burgers_velocity_acceleration_and_jerk_limits() {
    let run = run_file(&workspace().join(ROUTE), &[]);
    let rows = run.rows("tb3_1");
    assert!(rows.len() > 500, "{} rows", rows.len());
    let [v, w, _, _] = check_limits(&rows);
    // The route is driven near full speed, so the limits are really exercised.
    assert!(v > 0.2, "max |v| {v}");
    assert!(w > 0.5, "max |ω| {w}");
}

/// A script that slams between full forward, full reverse and spins in both directions,
/// including commands beyond the limits (clamped) and off the 0.01 grid (quantised), on open
/// land in the Midlands where it cannot reach the coast.
const BRUTAL: &str = r#"
name = "brutal"
seed = 3
duration = 10.0
[task]
kind = "script"
[[robots]]
id = "tb3_1"
profile = "burger"
start_pose = [1.9, 0.9, 0.0]
script = [
    [0.0, 0.22, 0.0],
    [0.6, -0.22, 0.0],
    [1.2, 0.22, 2.84],
    [1.5, -0.22, -2.84],
    [1.8, 0.0, 2.84],
    [3.3, 0.0, -2.84],
    [3.4, 0.0, 2.84],
    [3.5, 0.22, 0.0],
    [3.55, -0.22, 0.0],
    [3.6, 0.22, 0.0],
    [3.7, 5.0, -100.0],
    [4.1, -0.1234567, 1.98765],
    [4.5, 0.0, 0.0],
]
"#;

#[test]
fn a_brutal_script_still_never_exceeds_the_limits() {
    let run = run_text(BRUTAL);
    let rows = run.rows("tb3_1");
    let [v, w, a, j] = check_limits(&rows);
    assert!(
        rows.iter().all(|r| !r.blocked),
        "the script stays on open land"
    );
    // The script asks for instant changes (and a 1.5 s spin, long enough to reach full ω under
    // the jerk limit): the limits are reached, not just respected.
    assert!(v > V_MAX - 1e-3, "max |v| {v}");
    assert!(w > W_MAX - 1e-2, "max |ω| {w}");
    assert!(a > 1.0, "max |dv/dt| {a}");
    assert!(j > LIN_JERK - 1e-3, "max jerk {j}");
    let r = run.robot("tb3_1");
    assert_eq!(r["collisions"], 0, "{r}");
    assert_eq!(r["success"], true, "the script ends with a stop: {r}");
}

// ---------------------------------------------------------------------------------------------
// 3. Two robots driven into each other.

const HEAD_ON: &str = r#"
name = "head-on"
seed = 5
duration = 10.0
[task]
kind = "script"
[[robots]]
id = "west"
start_pose = [1.6, 0.9, 0.0]
script = [[0.0, 0.2, 0.0], [3.0, 0.0, 0.0]]
[[robots]]
id = "east"
start_pose = [2.1, 0.9, 180.0]
script = [[0.0, 0.2, 0.0], [3.0, 0.0, 0.0]]
"#;

#[test]
fn two_robots_driven_head_on_collide_once_each_and_never_overlap() {
    let run = run_text(HEAD_ON);
    for id in ["west", "east"] {
        let r = run.robot(id);
        // They keep pushing for ~2 s after meeting: one collision, not one per push.
        assert_eq!(r["robot_collisions"], 1, "{id}: {r}");
        assert_eq!(r["coast_collisions"], 0, "{id}: {r}");
        assert_eq!(r["collisions"], 1, "{id}: {r}");
        let contact = run
            .events
            .iter()
            .find(|e| e.kind == "contact" && e.robot == id)
            .unwrap_or_else(|| panic!("no contact event for {id}: {:?}", run.events));
        let other = if id == "west" { "east" } else { "west" };
        assert!(contact.detail.contains(other), "{contact:?}");
        // Closing at 0.4 m/s over a 0.3 m gap: they meet just before 1 s.
        assert!(contact.t > 0.7 && contact.t < 1.5, "{contact:?}");
        check_limits(&run.rows(id));
    }
    let (w, e) = (run.rows("west"), run.rows("east"));
    assert_eq!(w.len(), e.len());
    let mut closest = f64::INFINITY;
    let mut blocked = 0;
    for (a, b) in w.iter().zip(&e) {
        assert_eq!(a.t, b.t);
        let d = (a.x - b.x).hypot(a.y - b.y);
        closest = closest.min(d);
        assert!(
            d >= 2.0 * BURGER_RADIUS - 0.002,
            "t = {}: centres {d} m apart, bodies overlap",
            a.t
        );
        blocked += usize::from(a.blocked) + usize::from(b.blocked);
    }
    // They really met (and the bumper stopped them) rather than stopping short.
    assert!(closest < 2.0 * BURGER_RADIUS + 0.01, "closest {closest} m");
    assert!(blocked > 0, "no step was blocked");
    // Both stop where they met, on the line between their starts.
    let (lw, le) = (w.last().unwrap(), e.last().unwrap());
    assert!(lw.x < le.x && (lw.y - 0.9).abs() < 0.01 && (le.y - 0.9).abs() < 0.01);
}

// ---------------------------------------------------------------------------------------------
// 4. A robot driven into the coast.

/// Starts on land in East Anglia at (2.1, 0.95) facing east; the sea begins at x = 2.5 on that
/// row, so the body touches it with its centre at x = 2.4.
const INTO_THE_SEA: &str = r#"
name = "into the sea"
seed = 9
duration = 10.0
[task]
kind = "script"
[[robots]]
id = "tb3_1"
start_pose = [2.1, 0.95, 0.0]
script = [[0.0, 0.22, 0.0], [4.0, 0.0, 0.0]]
"#;

#[test]
fn a_robot_driven_into_the_coast_is_stopped_there_and_the_contact_counted() {
    let run = run_text(INTO_THE_SEA);
    let map = floor_map();
    let rows = run.rows("tb3_1");
    for r in &rows {
        let room = point_clearance(&map.grid, [r.x, r.y]);
        assert!(
            room >= BURGER_RADIUS - 0.002,
            "t = {}: body {:.4} m into the sea at ({}, {})",
            r.t,
            BURGER_RADIUS - room,
            r.x,
            r.y
        );
    }
    let s = run.robot("tb3_1");
    assert_eq!(s["coast_collisions"], 1, "{s}");
    assert_eq!(s["robot_collisions"], 0, "{s}");
    let hits: Vec<&Event> = run.events.iter().filter(|e| e.kind == "contact").collect();
    assert!(
        !hits.is_empty() && hits[0].detail.contains("coast"),
        "{hits:?}"
    );
    // It was really pushing into the coast (blocked), and ends against it.
    assert!(rows.iter().any(|r| r.blocked));
    let last = rows.last().unwrap();
    let room = point_clearance(&map.grid, [last.x, last.y]);
    assert!(room < BURGER_RADIUS + 0.01, "ends {room} m from the coast");
    assert!((last.x - 2.4).abs() < 0.01, "ends at x = {}", last.x);
    assert!((last.y - 0.95).abs() < 0.01, "ends at y = {}", last.y);
    check_limits(&rows);
}

// ---------------------------------------------------------------------------------------------
// 5. Determinism.

fn telemetry_bytes(file: &Path, seed: &str) -> (Vec<u8>, Run) {
    let run = run_file(file, &["--seed", seed]);
    let bytes = std::fs::read(run.dir.path().join("out/telemetry.csv")).expect("telemetry.csv");
    (bytes, run)
}

#[test]
fn same_scenario_and_seed_give_byte_identical_telemetry_and_another_seed_differs() {
    let route = workspace().join(ROUTE);
    let (a, _) = telemetry_bytes(&route, "1");
    let (b, _) = telemetry_bytes(&route, "1");
    assert!(a.len() > 10_000);
    assert!(a == b, "two runs with seed 1 wrote different telemetry");
    let (c, _) = telemetry_bytes(&route, "2");
    assert!(
        a != c,
        "seed 2 wrote the same telemetry as seed 1 (no noise?)"
    );

    // Two robots in contact, too.
    let dir = TempDir::new("head-on");
    let file = dir.path().join("head-on.toml");
    std::fs::write(&file, HEAD_ON).unwrap();
    let (a, _) = telemetry_bytes(&file, "5");
    let (b, _) = telemetry_bytes(&file, "5");
    assert!(
        a == b,
        "two head-on runs with seed 5 wrote different telemetry"
    );
}

/// The trial set's JSON without the wall-clock figures.
fn trials_without_wall_time(threads: &str) -> Value {
    let mut v = ok_json(
        &["run", ROUTE, "--trials", "4", "--json"],
        &[("RAYON_NUM_THREADS", threads)],
    );
    let obj = v.as_object_mut().expect("object");
    assert!(obj.remove("mean_real_time_factor").is_some());
    for r in obj["runs"].as_array_mut().expect("runs") {
        let r = r.as_object_mut().unwrap();
        assert!(r.remove("wall_time").is_some());
        assert!(r.remove("real_time_factor").is_some());
    }
    v
}

#[test]
fn trials_are_reproducible_and_independent_of_the_thread_count() {
    let a = trials_without_wall_time("2");
    assert_eq!(a["trials"], 4);
    let seeds: Vec<u64> = a["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds, [1, 2, 3, 4]);
    assert_eq!(a["success_rate"], 1.0, "{a}");
    let b = trials_without_wall_time("2");
    assert_eq!(a, b, "two --trials 4 runs differ");
    let c = trials_without_wall_time("1");
    assert_eq!(a, c, "RAYON_NUM_THREADS=1 and 2 differ");
    // The seeds are really different runs.
    let runs = a["runs"].as_array().unwrap();
    assert_ne!(
        runs[0]["robots"][0]["distance"],
        runs[1]["robots"][0]["distance"]
    );
}

// ---------------------------------------------------------------------------------------------
// The two-robot scenario of scenarios/.

#[test]
fn crossing_routes_scenario_gives_way_and_no_body_enters_another() {
    let run = run_file(&workspace().join("scenarios/crossing-routes.toml"), &[]);
    let robots = run.summary["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 2);
    // The follower gives way at the crossing (tb3_1 has the right of way), so both reach their
    // cities without touching (the scenario's comment); and whatever a policy does, both sides
    // count the same contacts, each counted one has its event, and neither body enters the
    // other or the sea.
    assert_eq!(run.summary["success"], true, "{}", run.summary);
    let c1 = run.robot("tb3_1")["robot_collisions"].as_u64().unwrap();
    let c2 = run.robot("tb3_2")["robot_collisions"].as_u64().unwrap();
    assert_eq!((c1, c2), (0, 0));
    for id in ["tb3_1", "tb3_2"] {
        assert_eq!(run.robot(id)["coast_collisions"], 0);
        let counted = run
            .events
            .iter()
            .filter(|e| {
                e.kind == "contact" && e.robot == id && !e.detail.contains("same collision")
            })
            .count() as u64;
        assert_eq!(counted, c1, "{id}: {:?}", run.events);
    }
    let (a, b) = (run.rows("tb3_1"), run.rows("tb3_2"));
    for (p, q) in a.iter().zip(&b) {
        let d = (p.x - q.x).hypot(p.y - q.y);
        assert!(d >= 2.0 * BURGER_RADIUS - 0.002, "t = {}: {d} m", p.t);
    }
    let map = floor_map();
    for r in &run.telemetry {
        assert!(point_clearance(&map.grid, [r.x, r.y]) >= BURGER_RADIUS - 0.002);
    }
}

#[test]
fn trial_seeds_past_u64_max_are_refused_not_a_panic() {
    // Regression: trial k runs seed + k, which overflowed (a panic in debug builds).
    let max = u64::MAX.to_string();
    let o = acoustobots(
        &["run", ROUTE, "--trials", "2", "--seed", &max, "--json"],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("--seed") && err.contains("--trials"), "{err}");
    // The largest seed alone is fine.
    let s = ok_json(&["run", ROUTE, "--seed", &max, "--json"], &[]);
    assert_eq!(s["seed"].as_u64(), Some(u64::MAX));
}

/// The trap plans kept on disk between runs: a second run takes them and runs exactly as the
/// first; a corrupted or stale file is planned again (same run) and rewritten; the folder is
/// safe to delete.
#[test]
fn a_run_from_cached_trap_plans_equals_a_freshly_planned_one() {
    let dir = TempDir::new("trap-cache");
    let cache = dir.path().join("cache");
    let cache_s = cache.display().to_string();
    let envs = [("ACOUSTOBOTS_CACHE", cache_s.as_str())];
    let run = |name: &str| -> Vec<u8> {
        let out = dir.path().join(name);
        let out_s = out.display().to_string();
        let args = [
            "run",
            "scenarios/london-liverpool-edinburgh.toml",
            "-q",
            "--out",
            out_s.as_str(),
        ];
        let o = acoustobots(&args, &envs);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(out.join("telemetry.csv")).expect("telemetry")
    };
    let files = || -> Vec<std::path::PathBuf> {
        std::fs::read_dir(&cache)
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default()
    };
    let fresh = run("fresh");
    let plans = files();
    assert_eq!(plans.len(), 1, "one plan for one board and bead: {plans:?}");
    let written = std::fs::read_to_string(&plans[0]).expect("the plan");
    let stamp = || {
        std::fs::metadata(&plans[0])
            .and_then(|m| m.modified())
            .expect("mtime")
    };
    let before = stamp();
    assert_eq!(
        run("cached"),
        fresh,
        "the cached plan runs exactly as a fresh one"
    );
    assert_eq!(stamp(), before, "a hit reads the plan and writes nothing");
    std::fs::write(&plans[0], "not a plan").expect("corrupt it");
    assert_eq!(run("after-corruption"), fresh);
    assert_eq!(
        std::fs::read_to_string(&plans[0]).expect("rewritten"),
        written
    );
    let stale = written.replacen("\"version\":\"", "\"version\":\"0.0.0 ", 1);
    std::fs::write(&plans[0], stale).expect("make it stale");
    assert_eq!(run("after-staleness"), fresh);
    assert_eq!(
        std::fs::read_to_string(&plans[0]).expect("rewritten"),
        written
    );
    std::fs::remove_dir_all(&cache).expect("delete the cache");
    assert_eq!(run("after-deletion"), fresh);
}
