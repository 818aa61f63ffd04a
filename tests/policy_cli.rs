//! The learned policy's commands through the binary, none needing libtorch: `train --plot-only`
//! (curves, summary and a Rerun recording from metrics on disk, read back by the official
//! reader), `eval` against the library's own greedy evaluation, and `gridworld replay` refusing
//! bad files with the file, line and what was expected.

mod common;

use common::{reader_venv, workspace, TempDir};
use std::path::Path;
use std::process::{Command, Output};

fn acoustobots(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .current_dir(workspace())
        .args(args)
        .output()
        .expect("the acoustobots binary runs")
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The official reader finds `curves/<each of need>` in the recording, on the episode timeline.
fn curves_in_recording(rrd: &Path, need: &[&str]) {
    let script = r#"
import sys
import rerun as rr
chunks = list(rr.experimental.RrdReader(sys.argv[1]).stream().to_chunks())
paths = {str(c.entity_path) for c in chunks}
missing = [p for p in sys.argv[2:] if "/curves/" + p not in paths]
assert not missing, f"missing {missing}; have {sorted(paths)}"
curves = [c for c in chunks if str(c.entity_path).startswith("/curves")]
assert all("episode" in [str(t) for t in c.timeline_names] for c in curves), "not on the episode timeline"
print("ok")
"#;
    let check = Command::new(reader_venv().join("bin/python"))
        .arg("-c")
        .arg(script)
        .arg(rrd)
        .args(need)
        .output()
        .expect("python runs");
    assert!(
        check.status.success(),
        "reading {}: {}{}",
        rrd.display(),
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
}

/// Two seeds of made-up metrics: seed s, episode e has total reward 10·s + e.
fn write_metrics(out: &Path, episodes: u64) {
    for s in 0..2u64 {
        let dir = out.join(format!("seed-{s}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut csv =
            String::from("seed,episode,total_reward,success,steps,collisions,mean_distance\n");
        for e in 0..episodes {
            csv += &format!("{s},{e},{},{},{},0,1.5\n", 10 * s + e, e % 2, 100 - e);
        }
        std::fs::write(dir.join("metrics.csv"), csv).unwrap();
    }
}

#[test]
fn plot_only_draws_the_curves_summary_and_recording_from_the_metrics_on_disk() {
    let dir = TempDir::new("policy-plot");
    let out = dir.path().join("train");
    write_metrics(&out, 40);
    let rrd = dir.path().join("curves.rrd");
    let args = [
        "train",
        "training/paper-40x40.toml",
        "--plot-only",
        "--window",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--rrd",
        rrd.to_str().unwrap(),
    ];
    let text = ok(&acoustobots(&args));
    assert!(text.contains("2 seeds × 40 episodes"), "{text}");
    let png = std::fs::read(out.join("curves.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // The last tenth (4 episodes) of each seed: rewards 36..39 and 46..49, means 37.5 and 47.5;
    // across seeds 42.5 ± 5. Success: half of them.
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let sum = &s["summary"];
    assert_eq!(sum["last_episodes"], 4);
    assert!(
        (sum["reward_mean"].as_f64().unwrap() - 42.5).abs() < 1e-9,
        "{sum}"
    );
    assert!(
        (sum["reward_std"].as_f64().unwrap() - 5.0).abs() < 1e-9,
        "{sum}"
    );
    assert!(
        (sum["success_mean"].as_f64().unwrap() - 0.5).abs() < 1e-9,
        "{sum}"
    );
    curves_in_recording(
        &rrd,
        &[
            "total_reward/seed-0",
            "total_reward/seed-1",
            "total_reward/mean",
            "success/mean",
        ],
    );
    // Nothing to plot is an error that says where it looked.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = acoustobots(&[
        "train",
        "x.toml",
        "--plot-only",
        "--out",
        empty.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no seed-<s>/metrics.csv"));
}

#[test]
fn eval_reports_what_the_library_computes_and_draws_the_trajectories() {
    let dir = TempDir::new("policy-eval");
    let weights = "assets/policy/uk-maddpg.safetensors";
    let args = [
        "eval",
        weights,
        "--map",
        "uk",
        "--episodes",
        "60",
        "--first-seed",
        "5",
        "--json",
        "--out",
        dir.path().to_str().unwrap(),
    ];
    let got: serde_json::Value = serde_json::from_str(&ok(&acoustobots(&args))).unwrap();
    let (map, _) = marl::floor::uk().unwrap();
    let mut actors: Vec<_> = (0..2)
        .map(|i| marl::actor::Actor::load(&workspace().join(weights), i).unwrap())
        .collect();
    let eps = marl::evaluate::greedy_episodes(
        std::sync::Arc::new(map),
        marl::gridworld::EnvConfig::default(),
        &mut actors,
        5,
        60,
    )
    .unwrap();
    let want = serde_json::to_value(marl::evaluate::summarise(&eps)).unwrap();
    assert_eq!(got, want);
    let png = std::fs::read(dir.path().join("trajectories.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Weights of another shape are refused in words.
    let small = marl::actor::Actor::new(vec![marl::actor::Dense {
        inputs: 3,
        outputs: 9,
        weight: vec![0.1; 27],
        bias: vec![0.0; 9],
    }])
    .unwrap();
    let file = dir.path().join("small.safetensors");
    std::fs::write(&file, marl::actor::to_safetensors(&[small.clone(), small])).unwrap();
    let o = acoustobots(&["eval", file.to_str().unwrap(), "--episodes", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("maps 3 inputs") && err.contains("55-value observations"),
        "{err}"
    );
}

#[test]
fn replay_files_with_errors_are_refused_naming_the_place() {
    let dir = TempDir::new("policy-replay");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"map\": \"paper-40x40\",\n \"goal\": [19, 3],\n \"starts\": [[16, 37], [31, 30]],\n \"actions\": [[1, 12]]}").unwrap();
    let o = acoustobots(&["gridworld", "replay", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("actions[0]") && err.contains("agent 1") && err.contains("0–8"),
        "{err}"
    );
    std::fs::write(&bad, "{\"map\": \"paper-40x40\",\n \"gaol\": [19, 3]}").unwrap();
    let err = String::from_utf8_lossy(
        &acoustobots(&["gridworld", "replay", bad.to_str().unwrap()]).stderr,
    )
    .into_owned();
    assert!(
        err.contains("bad.json") && err.contains("line 2") && err.contains("gaol"),
        "{err}"
    );
    std::fs::write(&bad, "{\"map\": \"paper-40x40\", \"goal\": [0, 0], \"starts\": [[16, 37], [31, 30]], \"actions\": []}").unwrap();
    let err = String::from_utf8_lossy(
        &acoustobots(&["gridworld", "replay", bad.to_str().unwrap()]).stderr,
    )
    .into_owned();
    assert!(err.contains("goal [0, 0] is not a free cell"), "{err}");
}

#[test]
fn trials_of_the_learned_policy_report_the_planner_beside_it() {
    let json = |file: &str| -> serde_json::Value {
        let args = ["run", file, "--trials", "3", "--json", "-q"];
        serde_json::from_str(&ok(&acoustobots(&args))).unwrap()
    };
    let learned = json("scenarios/london-liverpool-edinburgh-maddpg.toml");
    assert_eq!(learned["success_rate"], 1.0);
    assert_eq!(
        learned["planner"]["success_rate"], 1.0,
        "{}",
        learned["planner"]
    );
    assert_eq!(learned["runs"][0]["policy"], "maddpg");
    // The planner's own scenario has no second column.
    let planner = json("scenarios/london-liverpool-edinburgh.toml");
    assert!(planner.get("planner").is_none());
    assert_eq!(planner["runs"][0]["policy"], "planner");
}

/// Curves streamed while training (as `train --rrd` does) hold each seed's moving averages and,
/// at the end, the mean; the official reader finds them on the episode timeline.
#[test]
fn curves_streamed_episode_by_episode_are_in_the_recording() {
    let dir = TempDir::new("policy-live");
    let rrd = dir.path().join("live.rrd");
    let log = sim::policy_rerun::CurveLog::open(false, Some(rrd.clone()), 5)
        .unwrap()
        .unwrap();
    let rows: Vec<Vec<marl::metrics::EpisodeRow>> = (0..2u64)
        .map(|seed| {
            (0..30u64)
                .map(|episode| marl::metrics::EpisodeRow {
                    seed,
                    episode,
                    total_reward: episode as f32,
                    success: (episode % 2) as u8,
                    steps: 100,
                    collisions: 0,
                    mean_distance: 1.0,
                })
                .collect()
        })
        .collect();
    for k in 0..30 {
        for seed in &rows {
            log.episode(&seed[k]);
        }
    }
    log.finish(&rows, false).unwrap();
    let need: Vec<String> = ["total_reward", "success", "steps", "collisions", "distance"]
        .iter()
        .flat_map(|c| ["seed-0", "seed-1", "mean"].map(|s| format!("{c}/{s}")))
        .collect();
    curves_in_recording(&rrd, &need.iter().map(String::as_str).collect::<Vec<_>>());
}
