//! Nothing lost when a run is cut short, and memory flat however long the run or however many
//! trials: telemetry, events and trial summaries are streamed to disk as the run goes. Each
//! test watches a real `acoustobots` process (its own test binary, so that no other test's
//! processes share the measurements).

#[path = "common/mod.rs"]
mod common;
use common::TempDir;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One Burger driving circles on open ground for `duration` s, levitating its bead.
fn circles(duration: f64, levitation: bool) -> String {
    format!(
        r#"name = "circles"
seed = 3
duration = {duration:?}
[task]
kind = "script"
[[robots]]
id = "tb3_0"
start_pose = [1.75, 0.85, 0.0]
script = [[0.0, 0.05, 0.3]]
[levitation]
enabled = {levitation}
"#
    )
}

fn spawn(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the acoustobots binary starts")
}

/// Peak resident memory (kB) of a running process, from /proc.
fn peak_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Waits for `child` to exit, sampling its peak memory all along; returns (status, peak kB).
fn watch(mut child: Child) -> (std::process::ExitStatus, u64) {
    let mut peak = 0;
    loop {
        if let Some(kb) = peak_kb(child.id()) {
            peak = peak.max(kb);
        }
        if let Some(status) = child.try_wait().expect("wait") {
            return (status, peak);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The complete lines of a file cut off at any byte (the last one may be partial).
fn whole_lines(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).expect("read");
    let complete = text.rfind('\n').map_or("", |i| &text[..=i]);
    complete.lines().map(str::to_string).collect()
}

#[test]
fn a_killed_run_leaves_its_telemetry_up_to_the_kill() {
    let dir = TempDir::new("long-kill");
    std::fs::write(dir.0.join("long.toml"), circles(1e5, true)).expect("write");
    let mut child = spawn(&dir.0, &["run", "long.toml", "--out", "out", "-q"]);
    let telemetry = dir.0.join("out/telemetry.csv");
    // Let it run until rows have reached the disk, and a little more.
    let started = Instant::now();
    while std::fs::metadata(&telemetry).map_or(0, |m| m.len()) < 100_000 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no telemetry reached the disk"
        );
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the run ended early"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().expect("SIGKILL"); // a real signal, which no process can catch
    let status = child.wait().expect("wait");
    assert!(!status.success());
    let lines = whole_lines(&telemetry);
    assert!(lines[0].starts_with("t,robot,x,y,theta"), "{}", lines[0]);
    let joined = lines.join("\n") + "\n";
    let mut reader = csv::Reader::from_reader(joined.as_bytes());
    let rows: Vec<sim::telemetry_logger::TelemetryRow> = reader
        .deserialize()
        .collect::<Result<_, _>>()
        .expect("every whole row parses");
    assert!(rows.len() > 1000, "only {} rows", rows.len());
    assert!(
        rows.windows(2).all(|w| w[1].t > w[0].t),
        "rows in time order"
    );
    // The levitation columns are there in every row.
    assert!(rows
        .iter()
        .all(|r| r.level.is_some() && r.pressure.is_some()));
    assert!(dir.0.join("out/events.csv").exists());
}

#[test]
fn memory_of_a_ten_thousand_second_run_stays_flat() {
    let dir = TempDir::new("long-memory");
    std::fs::write(dir.0.join("long.toml"), circles(1e4, false)).expect("write");
    let child = spawn(&dir.0, &["run", "long.toml", "--out", "out", "-q"]);
    let (status, peak) = watch(child);
    assert!(status.success());
    // 10^6 rows were written: kept in memory they would take about 300 MB.
    let rows = whole_lines(&dir.0.join("out/telemetry.csv")).len() - 1;
    assert_eq!(rows, 1_000_000);
    assert!(peak < 100 * 1024, "peak resident memory {peak} kB");
}

#[test]
fn memory_of_many_trials_stays_flat_and_each_summary_is_on_disk_as_it_ends() {
    let dir = TempDir::new("long-trials");
    std::fs::write(dir.0.join("short.toml"), circles(5.0, false)).expect("write");
    let args = [
        "run",
        "short.toml",
        "--trials",
        "400",
        "--out",
        "out",
        "-q",
        "--json",
    ];
    let (status, peak) = watch(spawn(&dir.0, &args));
    assert!(status.success());
    let spooled = whole_lines(&dir.0.join("out/trials.jsonl"));
    assert_eq!(spooled.len(), 400);
    let set: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.0.join("out/trials.json")).expect("trials.json"),
    )
    .expect("trials.json parses");
    let seeds: Vec<u64> = set["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| r["seed"].as_u64().expect("seed"))
        .collect();
    assert_eq!(seeds, (3..403).collect::<Vec<u64>>(), "runs in seed order");
    assert!(dir.0.join("out/seed-402/telemetry.csv").exists());
    // Held in memory, 400 trials' telemetry and summaries took about 340 MB.
    assert!(peak < 100 * 1024, "peak resident memory {peak} kB");
}

#[test]
fn a_killed_trial_set_keeps_every_finished_trial() {
    let dir = TempDir::new("long-trials-kill");
    std::fs::write(dir.0.join("short.toml"), circles(5.0, false)).expect("write");
    let args = [
        "run",
        "short.toml",
        "--trials",
        "100000",
        "--out",
        "out",
        "-q",
    ];
    let mut child = spawn(&dir.0, &args);
    let spool = dir.0.join("out/trials.jsonl");
    let started = Instant::now();
    while std::fs::read_to_string(&spool).map_or(0, |t| t.lines().count()) < 50 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no trial reached the disk"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("wait");
    let lines = whole_lines(&spool);
    assert!(lines.len() >= 50);
    for l in &lines {
        let s: sim::twin::RunSummary = serde_json::from_str(l).expect("a whole trial summary");
        assert!(dir
            .0
            .join(format!("out/seed-{}/summary.json", s.seed))
            .exists());
    }
    assert!(
        !dir.0.join("out/trials.json").exists(),
        "the set is written only at the end"
    );
}
