//! What the end-to-end tests share.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh folder under the system's temporary one, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// `tag` names the test file, so leftovers say where they came from.
    pub fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let p = std::env::temp_dir().join(format!(
            "acoustobots-{tag}-{}-{}-{nanos}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&p).expect("create temp dir");
        Self(p)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The repository's root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The venv with the independent readers (Rerun, MCAP): set up now if missing, by
/// scripts/setup-test-venv.sh (needs python3 with venv and pip, and PyPI, the first time).
pub fn reader_venv() -> PathBuf {
    let script = workspace().join("scripts/setup-test-venv.sh");
    let o = std::process::Command::new("bash")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        o.status.success(),
        "{} failed, so the recording cannot be read back with the independent readers \
         (python3 with venv and pip, and network to PyPI, are needed once): {}",
        script.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())
}

/// Runs the README's main job with `flag FILE` (a recording: `--rrd`, `--mcap`) and `--out`
/// in a fresh folder; returns the folder (removed when dropped), the recording's path and the
/// output folder, after checking the run succeeded and wrote the recording.
pub fn record_main_job(flag: &str, name: &str) -> (TempDir, PathBuf, PathBuf) {
    let dir = TempDir::new(&format!("record{}", flag.trim_start_matches('-')));
    let (rec, out) = (dir.path().join(name), dir.path().join("out"));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .current_dir(workspace())
        .args([
            "run",
            "scenarios/london-liverpool-edinburgh.toml",
            "-q",
            flag,
        ])
        .arg(&rec)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("the acoustobots binary runs");
    assert!(
        o.status.success(),
        "run {flag} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(rec.is_file(), "no recording at {}", rec.display());
    (dir, rec, out)
}
