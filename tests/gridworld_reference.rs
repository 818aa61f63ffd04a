//! The grid world against an independent implementation: tests/reference/gridworld.py, written
//! in plain Python from the rules (docs/policy.md), generates 150 episodes of random and
//! goal-seeking moves; `acoustobots gridworld replay --json` and the Python replay must give the
//! same rewards, terminations, truncations and observations at every step.

mod common;

use common::{workspace, TempDir};
use serde_json::Value;
use std::process::Command;

fn python(args: &[&str]) -> String {
    let script = workspace().join("tests/reference/gridworld.py");
    let o = Command::new("python3")
        .arg(&script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).expect("utf-8")
}

fn replay_rust(file: &std::path::Path) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .args(["gridworld", "replay"])
        .arg(file)
        .arg("--json")
        .output()
        .expect("acoustobots runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("JSON")
}

/// Numbers equal to f32 precision, flags and lengths exactly.
fn same(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (k, (p, q)) in x.iter().zip(y).enumerate() {
                same(p, q, &format!("{at}[{k}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: keys");
            for (k, p) in x {
                same(p, &y[k], &format!("{at}.{k}"));
            }
        }
        (Value::Number(p), Value::Number(q)) => {
            let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
            assert!((p - q).abs() <= 1e-5 * (1.0 + q.abs()), "{at}: {p} vs {q}");
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn replays_agree_with_an_independent_python_implementation() {
    let dir = TempDir::new("gridworld-reference");
    let episodes = python(&["random", "150", "7"]);
    let files: Vec<String> = episodes
        .lines()
        .enumerate()
        .map(|(k, line)| {
            let file = dir.path().join(format!("episode-{k}.json"));
            std::fs::write(&file, line).unwrap();
            file.display().to_string()
        })
        .collect();
    // One Python process replays every file (its distance transform is made once).
    let args: Vec<&str> = std::iter::once("replay")
        .chain(files.iter().map(String::as_str))
        .collect();
    let py_out = python(&args);
    let py_lines: Vec<&str> = py_out.lines().collect();
    assert_eq!(py_lines.len(), files.len());
    let (mut terminated, mut truncated, mut collisions, mut bumps) = (0, 0, 0, 0);
    for (k, (file, py)) in files.iter().zip(py_lines).enumerate() {
        let (rust, py) = (
            replay_rust(std::path::Path::new(file)),
            serde_json::from_str::<Value>(py).unwrap(),
        );
        same(&rust, &py, &format!("episode {k}"));
        let steps = rust["steps"].as_array().unwrap();
        let last = steps.last().unwrap();
        terminated += usize::from(
            last["terminated"]
                .as_array()
                .unwrap()
                .iter()
                .all(|v| v == true),
        );
        truncated += usize::from(
            last["truncated"]
                .as_array()
                .unwrap()
                .iter()
                .any(|v| v == true),
        );
        for s in steps {
            let r: Vec<f64> = s["rewards"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            collisions += usize::from(r.iter().any(|&x| x < -1.5 && x > -3.0));
            bumps += usize::from(r.iter().any(|&x| x < -0.2 && x > -0.6));
        }
    }
    // The corpus must reach the cases that matter, or agreeing would prove little.
    assert!(
        terminated >= 5 && truncated >= 5,
        "{terminated} successes, {truncated} truncations"
    );
    assert!(
        collisions >= 5 && bumps >= 20,
        "{collisions} collision steps, {bumps} near-obstacle steps"
    );
}
