//! A Rerun recording of the README's main job, read back with the official reader of the same
//! version (PyPI rerun-sdk 0.36.3 in the repository's .venv, installed on first use by
//! scripts/setup-test-venv.sh): `rerun rrd verify`, then tests/rerun_record.py checks entity
//! paths, the sim_time time line and values against the run's telemetry and summary.
#![cfg(feature = "rerun")]

#[path = "common/mod.rs"]
mod common;
use common::{reader_venv, record_main_job, workspace};

use std::process::Command;

#[test]
fn recording_of_the_main_job_reads_back() {
    let venv = reader_venv();
    assert!(
        venv.join("bin/rerun").is_file(),
        "no rerun in {}",
        venv.display()
    );
    let (_dir, rrd, out) = record_main_job("--rrd", "run.rrd");

    let verify = Command::new(venv.join("bin/rerun"))
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .expect("rerun runs");
    assert!(
        verify.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );

    let check = Command::new(venv.join("bin/python"))
        .arg(workspace().join("tests/rerun_record.py"))
        .arg(&rrd)
        .arg(&out)
        .output()
        .expect("python runs");
    assert!(
        check.status.success(),
        "{}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    println!("{}", String::from_utf8_lossy(&check.stdout));
}

/// `stress --rrd` records its worst cell: here a trap moved too fast, so the bead drops and the
/// recording must hold the drop marker and the bead's series, on sim_time.
#[test]
fn stress_records_its_worst_cell() {
    let venv = reader_venv();
    let dir = std::env::temp_dir().join(format!(
        "acoustobots-test-rerun-stress-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("worst.rrd");
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .current_dir(workspace())
        .args([
            "stress",
            "scenarios/stress/trap-move-rate.toml",
            "-q",
            "--rrd",
        ])
        .arg(&rrd)
        .output()
        .expect("the acoustobots binary runs");
    assert!(
        o.status.success(),
        "stress --rrd failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("worst cell") && stdout.contains("dropped"),
        "{stdout}"
    );
    let script = r#"
import sys
import rerun as rr
chunks = list(rr.experimental.RrdReader(sys.argv[1]).stream().to_chunks())
paths = {str(c.entity_path) for c in chunks}
need = ["/world/floor/drops/tb3_0", "/series/height/tb3_0/actual", "/boards/tb3_0/phases"]
missing = [p for p in need if p not in paths]
assert not missing, f"missing {missing}; have {sorted(paths)[:40]}"
assert any("sim_time" in [str(t) for t in c.timeline_names] for c in chunks if str(c.entity_path) == "/world/floor/drops/tb3_0"), "drop marker not on sim_time"
print("ok")
"#;
    let check = Command::new(venv.join("bin/python"))
        .arg("-c")
        .arg(script)
        .arg(&rrd)
        .output()
        .expect("python runs");
    assert!(
        check.status.success(),
        "reading the stress recording: {}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
