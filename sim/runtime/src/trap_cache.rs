//! Trap plans kept on disk between runs: the level table and the controller's plan of a board,
//! bead and display, keyed by everything that decides them, so that a run of a scenario seen
//! before starts at once. One JSON file per plan under `$ACOUSTOBOTS_CACHE`, else
//! `$XDG_CACHE_HOME/acoustobots/traps`, else `~/.cache/acoustobots/traps`; safe to delete
//! (a missing, unreadable or stale file is planned again and rewritten).

use crate::levitation::LevelTable;
use acoustics::ControllerPlan;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Bumped whenever what a plan file holds changes.
const FORMAT: u32 = 1;

/// The crate's version and a fingerprint of the planning code (build.rs): a plan made by any
/// other build is planned again.
fn version() -> String {
    format!(
        "{} {}",
        env!("CARGO_PKG_VERSION"),
        env!("TRAP_PLANNER_FINGERPRINT")
    )
}

/// Largest plan file read (bytes): a few tens of kB are written.
const MAX_BYTES: u64 = 16 << 20;

#[derive(Serialize, Deserialize)]
struct Entry {
    format: u32,
    version: String,
    /// The key in full: a file is used only for exactly this key, whatever its name's hash.
    key: String,
    table: LevelTable,
    controller: ControllerPlan,
}

/// The folder plans live in, if there is one.
pub fn folder() -> Option<PathBuf> {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    env("ACOUSTOBOTS_CACHE")
        .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("acoustobots/traps")))
        .or_else(|| env("HOME").map(|d| d.join(".cache/acoustobots/traps")))
}

/// FNV-1a: a file name for a key (the key itself is checked inside the file).
fn hash(key: &str) -> u64 {
    key.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn path_of(key: &str) -> Option<PathBuf> {
    Some(folder()?.join(format!("{:016x}.json", hash(key))))
}

/// Every float of a JSON value as its bits (JSON's decimal floats read back a unit in the last
/// place off, and a cached plan must give the very run a fresh one gives), or back.
fn exact(v: &mut serde_json::Value, to_bits: bool) {
    use serde_json::Value;
    match v {
        Value::Number(n) if to_bits && n.is_f64() => {
            let bits = n.as_f64().unwrap_or(f64::NAN).to_bits();
            *v = Value::String(format!("{FLOAT_TAG}{bits:016x}"));
        }
        Value::String(s) if !to_bits => {
            let bits = s
                .strip_prefix(FLOAT_TAG)
                .and_then(|h| u64::from_str_radix(h, 16).ok());
            if let Some(n) = bits.and_then(|b| serde_json::Number::from_f64(f64::from_bits(b))) {
                *v = Value::Number(n);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(|x| exact(x, to_bits)),
        Value::Object(o) => o.values_mut().for_each(|x| exact(x, to_bits)),
        _ => {}
    }
}

/// Marks a float written as its bits.
const FLOAT_TAG: &str = "f64:";

/// The plan stored for `key`, if a readable file of this format and version holds it.
pub fn load(key: &str) -> Option<(LevelTable, ControllerPlan)> {
    let text = userfile::read_text(&path_of(key)?, MAX_BYTES).ok()?;
    let mut v: serde_json::Value = serde_json::from_str(&text).ok()?;
    exact(&mut v, false);
    let e: Entry = serde_json::from_value(v).ok()?;
    (e.format == FORMAT && e.version == version() && e.key == key)
        .then_some((e.table, e.controller))
}

/// Stores the plan for `key` (written whole, then renamed: a reader never sees half a file).
/// A cache that cannot be written is no error: the next run plans again.
pub fn store(key: &str, table: &LevelTable, controller: &ControllerPlan) {
    let Some(path) = path_of(key) else { return };
    let entry = Entry {
        format: FORMAT,
        version: version(),
        key: key.into(),
        table: table.clone(),
        controller: controller.clone(),
    };
    let Ok(mut v) = serde_json::to_value(&entry) else {
        return;
    };
    exact(&mut v, true);
    let json = v.to_string();
    // Unique to the writer, so two threads storing the same plan never share a file.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_extension(format!("tmp{}-{n}", std::process::id()));
    let written = path
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|()| std::fs::write(&tmp, json))
        .and_then(|()| std::fs::rename(&tmp, &path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
}
