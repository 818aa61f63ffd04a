//! Batches over many machines: a sweep run as separate processes with the environment set as a
//! Slurm array and a Kubernetes Indexed Job set it, then `acoustobots merge`d, equals the
//! single-process run byte for byte; so do trials (but for their timings) and training curves;
//! merge refuses shards that do not belong together, naming what to do.

mod common;

use common::TempDir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ARRAY_VARS: [&str; 5] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_STEP",
    "JOB_COMPLETION_INDEX",
];

/// The binary with no array-job variables inherited from whatever runs the tests.
fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_acoustobots"));
    for v in ARRAY_VARS {
        c.env_remove(v);
    }
    c
}

fn ok(o: Output) -> String {
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

fn refused(o: Output) -> String {
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Six simulated cells (how fast the trap may move × speed), 2 s each: the bead drops in two.
fn sweep(dir: &Path) -> PathBuf {
    let text = r#"name = "shards"
duration = 2.0
[scenario]
name = "London westwards, φ falling"
seed = 1
duration = 2.0
[scenario.task]
kind = "script"
[[scenario.robots]]
id = "tb3_0"
start_pose = [2.14, 0.61, 180.0]
script = [[0.0, 0.0, 0.0]]
[scenario.supervisor]
gate = false
[[axes]]
name = "focus_step"
key = "levitation.max_focus_step"
unit = "m/update"
values = [1e-4, 1e-3, 3e-3]
[[axes]]
name = "speed"
unit = "m/s"
values = [0.1, 0.22]
[manoeuvre]
script = [[0.0, "speed", 0.0], [1.8, 0.0, 0.0]]
"#;
    let path = dir.join("sweep.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn stress(file: &Path, out: &Path) -> Command {
    let mut c = bin();
    c.arg("stress").arg(file).arg("--out").arg(out).arg("-q");
    c
}

fn merge(dirs: &[&Path]) -> Command {
    let mut c = bin();
    c.arg("merge").args(dirs);
    c
}

fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
        );
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn a_sweep_run_as_slurm_and_kubernetes_shards_merges_into_the_single_run_byte_for_byte() {
    let tmp = TempDir::new("shards");
    let file = sweep(tmp.path());
    let one = tmp.path().join("one");
    ok(stress(&file, &one).output().unwrap());
    let csv = std::fs::read_to_string(one.join("cells.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7, "{csv}");
    assert!(
        csv.contains(",false,false,"),
        "no cell dropped, so the worst cell is not tested: {csv}"
    );

    // Slurm: the array tasks through deploy/slurm's scripts, as `sbatch --array=0-2` runs them.
    let slurm = tmp.path().join("slurm");
    let script = |name: &str| {
        let mut c = Command::new("bash");
        c.arg(common::workspace().join("deploy/slurm").join(name));
        c.env("ACOUSTOBOTS", env!("CARGO_BIN_EXE_acoustobots"));
        for v in ARRAY_VARS {
            c.env_remove(v);
        }
        c
    };
    for id in 0..3 {
        let mut c = script("shard.sbatch");
        c.arg("stress").arg(&file).arg("--out").arg(&slurm);
        c.env("SHARDS", "3")
            .env("SLURM_ARRAY_TASK_ID", id.to_string());
        let said = ok(c.output().unwrap());
        assert!(
            said.contains(&format!("shard {id}/3 (SLURM_ARRAY_TASK_ID={id}")),
            "{said}"
        );
    }
    ok(script("merge.sbatch").env("OUT", &slurm).output().unwrap());
    same_files(&one, &slurm, &["cells.csv", "survival.png", "worst.png"]);

    // Kubernetes: JOB_COMPLETION_INDEX from 0 with the count given, more shards than some
    // have cells for; each pod's folder given to merge on its own, the result put elsewhere.
    let k8s = tmp.path().join("k8s");
    for i in 0..4 {
        let mut c = stress(&file, &k8s);
        c.arg("--shards")
            .arg("4")
            .env("JOB_COMPLETION_INDEX", i.to_string());
        ok(c.output().unwrap());
    }
    let merged = tmp.path().join("merged");
    let pods: Vec<PathBuf> = (0..4)
        .map(|i| k8s.join(format!("shard-{i}-of-4")))
        .collect();
    let pods: Vec<&Path> = pods.iter().map(PathBuf::as_path).collect();
    let said = ok(merge(&pods).arg("--out").arg(&merged).output().unwrap());
    same_files(&one, &merged, &["cells.csv", "survival.png", "worst.png"]);
    let envelope = |s: &str| {
        s.lines()
            .find(|l| l.starts_with("safe envelope"))
            .map(String::from)
    };
    let single = ok(stress(&file, &tmp.path().join("again")).output().unwrap());
    assert_eq!(envelope(&said), envelope(&single));
    assert!(envelope(&said).is_some(), "{said}");

    // Each cell ran on exactly one shard.
    let mut cells: Vec<String> = Vec::new();
    for p in &pods {
        let text = std::fs::read_to_string(p.join("results.csv")).unwrap();
        cells.extend(
            text.lines()
                .skip(1)
                .map(|l| l.split(',').next().unwrap().to_string()),
        );
    }
    cells.sort();
    assert_eq!(cells, ["0", "1", "2", "3", "4", "5"]);
}

#[test]
fn merge_refuses_shards_that_do_not_belong_together() {
    let tmp = TempDir::new("shards-refused");
    let file = sweep(tmp.path());
    let out = tmp.path().join("out");
    let shard = |k: usize, out: &Path, extra: &[&str]| {
        let mut c = stress(&file, out);
        c.arg("--shard").arg(format!("{k}/3")).args(extra);
        ok(c.output().unwrap());
    };
    for k in [0, 2] {
        shard(k, &out, &[]);
    }
    let e = refused(merge(&[&out]).output().unwrap());
    assert!(
        e.contains("1 of 3 shards missing: 1") && e.contains("--shard K/3"),
        "{e}"
    );

    // A shard run with another --set is another sweep.
    shard(1, &out, &["--set", "supervisor.gate=true"]);
    let e = refused(merge(&[&out]).output().unwrap());
    assert!(
        e.contains("other inputs") && e.contains("supervisor.gate=true"),
        "{e}"
    );
    shard(1, &out, &[]);
    ok(merge(&[&out]).output().unwrap());

    // The same shard twice.
    let s0 = out.join("shard-0-of-3");
    let e = refused(merge(&[&out, &s0]).output().unwrap());
    assert!(e.contains("shard 0/3 is given twice"), "{e}");

    // Another version of acoustobots.
    let manifest = out.join("shard-1-of-3/shard.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let version = format!("\"version\": \"{}\"", env!("CARGO_PKG_VERSION"));
    assert!(text.contains(&version), "{text}");
    std::fs::write(&manifest, text.replace(&version, "\"version\": \"0.0.1\"")).unwrap();
    let e = refused(merge(&[&out]).output().unwrap());
    assert!(e.contains("from acoustobots 0.0.1"), "{e}");
    std::fs::write(&manifest, &text).unwrap();

    // A shard that did not finish (no manifest) is named, with how to rerun it.
    std::fs::remove_file(out.join("shard-2-of-3/shard.json")).unwrap();
    let e = refused(merge(&[&out]).output().unwrap());
    assert!(
        e.contains("shard-2-of-3") && e.contains("did not finish"),
        "{e}"
    );
    shard(2, &out, &[]);

    // The sweep file edited after the shards ran.
    let edited = std::fs::read_to_string(&file)
        .unwrap()
        .replace("3e-3", "2e-3");
    std::fs::write(&file, edited).unwrap();
    let e = refused(merge(&[&out]).output().unwrap());
    assert!(e.contains("is not the sweep the shards ran"), "{e}");

    // Shards of another command.
    let trials = tmp.path().join("trials");
    let mut c = bin();
    let main_job = common::workspace().join("scenarios/london-liverpool-edinburgh.toml");
    c.arg("run")
        .arg(&main_job)
        .args([
            "--trials",
            "2",
            "--shard",
            "0/3",
            "-q",
            "--set",
            "levitation.enabled=false",
        ])
        .arg("--out")
        .arg(&trials);
    ok(c.output().unwrap());
    let e = refused(
        merge(&[&out.join("shard-1-of-3"), &trials])
            .output()
            .unwrap(),
    );
    assert!(
        e.contains("a shard of stress") && e.contains("run --trials"),
        "{e}"
    );

    // A shard needs somewhere to write, and the environment's index needs its count.
    let e = refused(
        bin()
            .arg("stress")
            .arg(&file)
            .args(["--shard", "1/2"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("needs --out DIR"), "{e}");
    let e = refused(
        stress(&file, &out)
            .env("JOB_COMPLETION_INDEX", "1")
            .output()
            .unwrap(),
    );
    assert!(e.contains("pass --shards N"), "{e}");
}

/// trials.json without what depends on the machine's speed.
fn without_timings(v: serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => m
            .into_iter()
            .filter(|(k, _)| !k.contains("real_time") && k != "wall_time")
            .map(|(k, v)| (k, without_timings(v)))
            .collect(),
        serde_json::Value::Array(a) => a.into_iter().map(without_timings).collect(),
        other => other,
    }
}

#[test]
fn trials_run_as_shards_merge_into_the_single_runs_set() {
    let tmp = TempDir::new("shards-trials");
    let main_job = common::workspace().join("scenarios/london-liverpool-edinburgh-maddpg.toml");
    let run = |out: &Path| {
        let mut c = bin();
        c.arg("run")
            .arg(&main_job)
            .args(["--trials", "5", "--seed", "3", "-q"]);
        c.args(["--set", "levitation.enabled=false"])
            .arg("--out")
            .arg(out);
        c
    };
    let one = tmp.path().join("one");
    ok(run(&one).output().unwrap());
    let many = tmp.path().join("many");
    for id in 0..2 {
        let mut c = run(&many);
        c.env("SLURM_ARRAY_TASK_ID", id.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "2");
        ok(c.output().unwrap());
    }
    let said = ok(merge(&[&many]).output().unwrap());
    assert!(said.contains("the planner, same seeds"), "{said}");
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("trials.json")).unwrap()).unwrap()
    };
    let (a, b) = (read(&one), read(&many));
    assert_eq!(a["trials"], 5);
    assert!(a["planner"].is_object(), "{a}");
    assert_eq!(without_timings(a), without_timings(b));
    assert_eq!(
        std::fs::read_to_string(many.join("trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        5
    );
    for s in 3..8 {
        same_files(
            &one.join(format!("seed-{s}")),
            &many.join(format!("seed-{s}")),
            &["telemetry.csv", "events.csv"],
        );
    }
}

#[test]
fn training_shards_merge_into_the_curves_of_all_their_seeds() {
    use sim::shard::{Kind, Manifest, Shard};
    let tmp = TempDir::new("shards-train");
    let rows = |seed: u64| -> Vec<marl::metrics::EpisodeRow> {
        (0..300)
            .map(|e| marl::metrics::EpisodeRow {
                seed,
                episode: e,
                total_reward: (e as f32 * 0.1 + seed as f32).sin() * 10.0 + e as f32 * 0.05,
                success: u8::from((e + seed) % 3 == 0),
                steps: 20 + (e % 7) as u32,
                collisions: (e % 2) as u32,
                mean_distance: 5.0 / (1.0 + e as f32),
            })
            .collect()
    };
    let write_seed = |dir: &Path, seed: u64| {
        let d = dir.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&d).unwrap();
        let mut w = csv::Writer::from_path(d.join("metrics.csv")).unwrap();
        for r in rows(seed) {
            w.serialize(r).unwrap();
        }
        w.flush().unwrap();
    };
    let all = tmp.path().join("all");
    for s in 0..3 {
        write_seed(&all, s);
    }
    let file = common::workspace().join("training/paper-40x40.toml");
    ok(bin()
        .arg("train")
        .arg(&file)
        .arg("--out")
        .arg(&all)
        .arg("--plot-only")
        .output()
        .unwrap());
    let sharded = tmp.path().join("sharded");
    for index in 0..2 {
        let shard = Shard { index, count: 2 };
        let dir = sharded.join(shard.dir_name());
        let seeds: Vec<u64> = (0..3).filter(|&s| shard.owns(s as usize)).collect();
        for &s in &seeds {
            write_seed(&dir, s);
        }
        let mut m = Manifest::new(Kind::Train, &file, Vec::new(), "same inputs".into(), shard);
        m.items = 3;
        m.done = seeds;
        m.write(&dir).unwrap();
    }
    ok(merge(&[&sharded]).output().unwrap());
    same_files(&all, &sharded, &["curves.png", "seed-2/metrics.csv"]);
    let summary = |d: &Path| -> serde_json::Value {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                .unwrap();
        v["summary"].clone()
    };
    assert_eq!(summary(&all), summary(&sharded));
    assert_eq!(summary(&all)["seeds"], 3);
}
