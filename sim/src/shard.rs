//! Shards: one machine's share of a batch (a sweep's cells, a study's trials, a training's
//! seeds), from `--shard I/N` or from the array-job environment of Slurm or a Kubernetes
//! Indexed Job, and the manifest each shard leaves so that `acoustobots merge` can check that
//! the shards belong together before joining them.
//!
//! Item k (a cell index, a trial's offset, a training seed) belongs to shard k mod N: neighbouring
//! items cost about the same, so round robin balances the machines.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The manifest's name in a shard's folder; written last, so its presence means "finished".
pub const MANIFEST: &str = "shard.json";
/// Bumped when what a shard writes changes shape.
const FORMAT: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    #[error("{0}")]
    Spec(String),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("the shards do not belong together: {0}")]
    Mismatch(String),
}

fn file_err(path: &Path, message: impl Into<String>) -> ShardError {
    ShardError::File {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Shard `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// The most shards a batch may be cut into.
pub const MAX_SHARDS: usize = 100_000;

impl std::str::FromStr for Shard {
    type Err = String;

    /// `I/N`, 0 ≤ I < N.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("expected I/N with 0 ≤ I < N ≤ {MAX_SHARDS} (e.g. 0/8), got `{s}`");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Whether item `k` is this shard's.
    pub fn owns(&self, k: usize) -> bool {
        k % self.count == self.index
    }

    /// The shard's folder under the batch's `--out`.
    pub fn dir_name(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

/// Where a shard came from, for the line that tells the user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    pub shard: Shard,
    pub from: String,
}

/// The shard of this process: `--shard I/N`, else the array job's environment (`env` looks a
/// variable up; `shards` is `--shards N`, the count Kubernetes does not give). None runs the
/// whole batch (also `--shard 0/1`).
pub fn resolve(
    flag: Option<Shard>,
    shards: Option<usize>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Resolved>, ShardError> {
    let spec = |m: String| ShardError::Spec(m);
    let resolved = match (flag, shards) {
        (Some(_), Some(_)) => {
            return Err(spec(
                "give --shard I/N or --shards N (its index from the environment), not both".into(),
            ))
        }
        (Some(shard), None) => Some(Resolved {
            shard,
            from: "--shard".into(),
        }),
        (None, count) => from_env(count, env)?,
    };
    Ok(resolved.filter(|r| r.shard.count > 1))
}

fn env_number(
    env: &dyn Fn(&str) -> Option<String>,
    name: &str,
) -> Result<Option<usize>, ShardError> {
    match env(name) {
        None => Ok(None),
        Some(v) => v
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| ShardError::Spec(format!("{name}={v}: expected a whole number ≥ 0"))),
    }
}

/// Slurm: with --shards N the array's task ids are the shard indices (so that the failed ones
/// can be resubmitted alone, `sbatch --array=3,7`); without it the array is the whole batch,
/// SLURM_ARRAY_TASK_ID counted from SLURM_ARRAY_TASK_MIN in SLURM_ARRAY_TASK_STEPs of
/// SLURM_ARRAY_TASK_COUNT. Kubernetes: JOB_COMPLETION_INDEX of --shards N.
fn from_env(
    count: Option<usize>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Resolved>, ShardError> {
    let spec = |m: String| ShardError::Spec(m);
    let check = |index: usize, count: usize, from: String| {
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(spec(format!(
                "{from}: shard {index} of {count} is not one of 0..{count} (at most {MAX_SHARDS} shards)"
            )));
        }
        Ok(Some(Resolved {
            shard: Shard { index, count },
            from,
        }))
    };
    if let Some(id) = env_number(env, "SLURM_ARRAY_TASK_ID")? {
        if let Some(n) = count {
            return check(id, n, format!("SLURM_ARRAY_TASK_ID={id} of --shards {n}"));
        }
        let min = env_number(env, "SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = env_number(env, "SLURM_ARRAY_TASK_STEP")?
            .unwrap_or(1)
            .max(1);
        let Some(n) = env_number(env, "SLURM_ARRAY_TASK_COUNT")? else {
            return Err(spec(format!(
                "SLURM_ARRAY_TASK_ID={id} is set but SLURM_ARRAY_TASK_COUNT is not: pass --shards N"
            )));
        };
        if id < min || (id - min) % step != 0 {
            return Err(spec(format!(
                "SLURM_ARRAY_TASK_ID={id} is not on the array's range (from {min} in steps of {step})"
            )));
        }
        let from = format!("SLURM_ARRAY_TASK_ID={id} of SLURM_ARRAY_TASK_COUNT={n}");
        return check((id - min) / step, n, from);
    }
    if let Some(index) = env_number(env, "JOB_COMPLETION_INDEX")? {
        let Some(n) = count else {
            return Err(spec(format!(
                "JOB_COMPLETION_INDEX={index} is set (a Kubernetes Indexed Job) but not how many \
                 shards there are: pass --shards N (the Job's completions), or --shard 0/1 to run everything"
            )));
        };
        return check(
            index,
            n,
            format!("JOB_COMPLETION_INDEX={index} of --shards {n}"),
        );
    }
    match count {
        Some(n) if n > 1 => Err(spec(format!(
            "--shards {n} takes the shard's index from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX, \
             and neither is set: give --shard I/{n}"
        ))),
        _ => Ok(None),
    }
}

/// `--shard` and `--shards`, shared by every batch command.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ShardArgs {
    /// Run only shard I of N (0-based) into --out/shard-I-of-N, for `acoustobots merge` to join.
    /// Without it, a Slurm array task (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT) or a
    /// Kubernetes Indexed Job pod (JOB_COMPLETION_INDEX, with --shards) is its own shard;
    /// --shard 0/1 runs everything
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    /// How many shards there are, the index coming from the environment: a Kubernetes Indexed
    /// Job's JOB_COMPLETION_INDEX, or SLURM_ARRAY_TASK_ID taken as the index itself (an array
    /// numbered 0..N-1, whose failed tasks can then be resubmitted alone)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=MAX_SHARDS as u64))]
    pub shards: Option<u64>,
}

impl ShardArgs {
    /// This process's shard, from the flags or the environment.
    pub fn resolve(&self) -> Result<Option<Resolved>, ShardError> {
        let env = |k: &str| std::env::var(k).ok();
        resolve(self.shard, self.shards.map(|n| n as usize), &env)
    }
}

/// What kind of batch a shard is a share of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Stress,
    Trials,
    Train,
}

impl Kind {
    fn command(self) -> &'static str {
        match self {
            Kind::Stress => "stress",
            Kind::Trials => "run --trials",
            Kind::Train => "train",
        }
    }
}

/// What a finished shard says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub kind: Kind,
    /// The acoustobots version that ran it.
    pub version: String,
    /// The input file as the command was given it, and its `--set` overrides.
    pub source: String,
    pub set: Vec<String>,
    /// SHA-256 of everything that decides the results (the batch's resolved inputs).
    pub fingerprint: String,
    pub shard: usize,
    pub shards: usize,
    /// Items in the whole batch, and the ones this shard ran.
    pub items: usize,
    pub done: Vec<u64>,
    /// How long the shard took (s): not part of the results.
    pub wall_seconds: f64,
}

impl Manifest {
    pub fn new(
        kind: Kind,
        source: &Path,
        set: Vec<String>,
        fingerprint: String,
        shard: Shard,
    ) -> Self {
        Manifest {
            format: FORMAT,
            kind,
            version: env!("CARGO_PKG_VERSION").to_string(),
            source: source.display().to_string(),
            set,
            fingerprint,
            shard: shard.index,
            shards: shard.count,
            items: 0,
            done: Vec::new(),
            wall_seconds: 0.0,
        }
    }

    /// Writes `dir/shard.json` atomically (a temporary file renamed into place).
    pub fn write(&self, dir: &Path) -> Result<(), ShardError> {
        let path = dir.join(MANIFEST);
        let tmp = dir.join(format!("{MANIFEST}.tmp"));
        let text =
            serde_json::to_string_pretty(self).map_err(|e| file_err(&path, e.to_string()))?;
        std::fs::write(&tmp, text + "\n").map_err(|e| file_err(&tmp, e.to_string()))?;
        std::fs::rename(&tmp, &path).map_err(|e| file_err(&path, e.to_string()))
    }

    pub fn read(dir: &Path) -> Result<Self, ShardError> {
        let path = dir.join(MANIFEST);
        let text =
            userfile::read_text(&path, 64 << 20).map_err(|e| file_err(&path, e.to_string()))?;
        let m: Manifest = serde_json::from_str(&text)
            .map_err(|e| file_err(&path, format!("not a shard manifest: {e}")))?;
        if m.format != FORMAT {
            return Err(file_err(
                &path,
                format!(
                    "written in shard format {}, this acoustobots reads {FORMAT}",
                    m.format
                ),
            ));
        }
        Ok(m)
    }
}

/// SHA-256 of `parts` (each length-prefixed, so that no two lists hash alike), as hex.
pub fn fingerprint<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// A finished shard: its folder and manifest.
#[derive(Debug, Clone)]
pub struct Found {
    pub dir: PathBuf,
    pub manifest: Manifest,
}

/// The shards under `dirs` (each a shard's folder, or a folder holding shard-I-of-N folders),
/// checked to be one whole batch: the same kind, version, inputs and count, every shard once.
pub fn gather(dirs: &[PathBuf]) -> Result<Vec<Found>, ShardError> {
    let mut found = Vec::new();
    for d in dirs {
        if d.join(MANIFEST).is_file() {
            found.push(Found {
                dir: d.clone(),
                manifest: Manifest::read(d)?,
            });
            continue;
        }
        let before = found.len();
        for sub in shard_dirs(d)? {
            if !sub.join(MANIFEST).is_file() {
                return Err(file_err(
                    &sub,
                    format!(
                        "has no {MANIFEST}: this shard did not finish; run it again with the same \
                     command and its --shard (or resubmit its array index), then merge"
                    ),
                ));
            }
            found.push(Found {
                manifest: Manifest::read(&sub)?,
                dir: sub,
            });
        }
        if found.len() == before {
            return Err(file_err(
                d,
                format!("neither a shard ({MANIFEST}) nor a folder of shard-I-of-N folders"),
            ));
        }
    }
    check_together(&found)?;
    found.sort_by_key(|f| f.manifest.shard);
    Ok(found)
}

/// The shard-I-of-N folders in `d`, in name order.
fn shard_dirs(d: &Path) -> Result<Vec<PathBuf>, ShardError> {
    let entries = std::fs::read_dir(d).map_err(|e| file_err(d, e.to_string()))?;
    let mut subs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .filter(|e| e.path().is_dir())
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("shard-")
                .is_some_and(|r| r.contains("-of-"))
        })
        .map(|e| e.path())
        .collect();
    subs.sort();
    Ok(subs)
}

fn check_together(found: &[Found]) -> Result<(), ShardError> {
    let Some(first) = found.first() else {
        return Err(ShardError::Mismatch("no shards were given".into()));
    };
    let m0 = &first.manifest;
    let d0 = first.dir.display();
    for f in &found[1..] {
        let m = &f.manifest;
        let d = f.dir.display();
        let differ = |what: &str, a: &str, b: &str| {
            Err(ShardError::Mismatch(format!(
                "{d0} is {what} {a}, {d} is {what} {b}"
            )))
        };
        if m.kind != m0.kind {
            return differ("a shard of", m0.kind.command(), m.kind.command());
        }
        if m.version != m0.version {
            return differ("from acoustobots", &m0.version, &m.version);
        }
        if m.fingerprint != m0.fingerprint {
            return Err(ShardError::Mismatch(format!(
                "{d0} ran {} {}{} and {d} ran {} {}{}, with other inputs (the file or a --set \
                 differs, or the file changed between them)",
                m0.kind.command(),
                m0.source,
                sets(&m0.set),
                m.kind.command(),
                m.source,
                sets(&m.set)
            )));
        }
        if m.shards != m0.shards {
            return differ(
                "one of shards",
                &m0.shards.to_string(),
                &m.shards.to_string(),
            );
        }
    }
    let n = m0.shards;
    let mut seen: Vec<Option<&Path>> = vec![None; n];
    for f in found {
        let k = f.manifest.shard;
        match seen.get(k) {
            None => return Err(file_err(&f.dir, format!("says it is shard {k} of {n}"))),
            Some(Some(other)) => {
                return Err(ShardError::Mismatch(format!(
                    "shard {k}/{n} is given twice: {} and {}",
                    other.display(),
                    f.dir.display()
                )))
            }
            Some(None) => seen[k] = Some(&f.dir),
        }
    }
    let missing: Vec<String> = (0..n)
        .filter(|&k| seen[k].is_none())
        .map(|k| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(ShardError::Mismatch(format!(
            "{} of {n} shards missing: {} (run them with --shard K/{n}, or resubmit those array \
             indices: sbatch --array={}), then merge again",
            missing.len(),
            missing.join(", "),
            missing.join(",")
        )));
    }
    Ok(())
}

/// Every item the shards ran between them (cells, seeds), sorted.
pub fn done_items(found: &[Found]) -> Vec<u64> {
    let mut items: Vec<u64> = found
        .iter()
        .flat_map(|f| f.manifest.done.iter().copied())
        .collect();
    items.sort_unstable();
    items
}

/// `src`'s files hard-linked into `dst` (copied where a link cannot be made, as across file
/// systems), folders made as needed; what `dst` held under the same names is replaced.
pub fn link_tree(src: &Path, dst: &Path) -> Result<(), ShardError> {
    std::fs::create_dir_all(dst).map_err(|e| file_err(dst, e.to_string()))?;
    let entries = std::fs::read_dir(src).map_err(|e| file_err(src, e.to_string()))?;
    for e in entries {
        let e = e.map_err(|e| file_err(src, e.to_string()))?;
        let (from, to) = (e.path(), dst.join(e.file_name()));
        if from.is_dir() {
            link_tree(&from, &to)?;
            continue;
        }
        match std::fs::remove_file(&to) {
            Err(err) if err.kind() != std::io::ErrorKind::NotFound => {
                return Err(file_err(&to, err.to_string()))
            }
            _ => {}
        }
        if std::fs::hard_link(&from, &to).is_err() {
            std::fs::copy(&from, &to).map_err(|err| file_err(&to, err.to_string()))?;
        }
    }
    Ok(())
}

fn sets(set: &[String]) -> String {
    set.iter().map(|s| format!(" --set {s}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_of<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn flags_and_environments_give_the_same_shard() {
        let flag = resolve(Some("3/8".parse().unwrap()), None, &env_of(&[])).unwrap();
        let slurm = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        let k8s = env_of(&[("JOB_COMPLETION_INDEX", "3")]);
        let want = Shard { index: 3, count: 8 };
        assert_eq!(flag.unwrap().shard, want);
        assert_eq!(resolve(None, None, &slurm).unwrap().unwrap().shard, want);
        assert_eq!(resolve(None, Some(8), &k8s).unwrap().unwrap().shard, want);
        // An array numbered from 1 in steps of 2 (--array=1-15:2) is still shards 0..8.
        let stepped = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        assert_eq!(resolve(None, None, &stepped).unwrap().unwrap().shard, want);
        // With --shards the task id is the index: the failed shards resubmitted alone
        // (--array=3,7) keep their numbers.
        let resubmitted = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        let seven = Shard {
            index: 7,
            count: 16,
        };
        assert_eq!(
            resolve(None, Some(16), &resubmitted)
                .unwrap()
                .unwrap()
                .shard,
            seven
        );
        // The flag wins over the environment, and 0/1 is the whole batch.
        assert_eq!(
            resolve(Some("0/1".parse().unwrap()), None, &slurm).unwrap(),
            None
        );
        assert_eq!(resolve(None, None, &env_of(&[])).unwrap(), None);
    }

    #[test]
    fn impossible_shards_are_refused_with_what_to_do() {
        for bad in ["8/8", "1/0", "-1/4", "a/b", "3", "1/100001"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let k8s = env_of(&[("JOB_COMPLETION_INDEX", "3")]);
        let e = resolve(None, None, &k8s).unwrap_err().to_string();
        assert!(e.contains("--shards N"), "{e}");
        let e = resolve(None, Some(2), &k8s).unwrap_err().to_string();
        assert!(e.contains("shard 3 of 2"), "{e}");
        let e = resolve(None, Some(4), &env_of(&[]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--shard I/4"), "{e}");
        let off = env_of(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        assert!(resolve(None, None, &off).is_err());
        let junk = env_of(&[("SLURM_ARRAY_TASK_ID", "x")]);
        assert!(resolve(None, None, &junk)
            .unwrap_err()
            .to_string()
            .contains("SLURM_ARRAY_TASK_ID=x"));
        assert!(resolve(Some("0/2".parse().unwrap()), Some(2), &env_of(&[])).is_err());
    }

    #[test]
    fn every_item_has_exactly_one_shard() {
        for n in 1..7 {
            for k in 0..50 {
                let owners = (0..n)
                    .filter(|&i| Shard { index: i, count: n }.owns(k))
                    .count();
                assert_eq!(owners, 1, "item {k} of {n} shards");
            }
        }
    }

    #[test]
    fn fingerprints_tell_lists_apart() {
        let a = fingerprint([b"ab".as_slice(), b"c"]);
        assert_eq!(a.len(), 64);
        assert_ne!(a, fingerprint([b"a".as_slice(), b"bc"]));
        assert_eq!(a, fingerprint([b"ab".as_slice(), b"c"]));
    }
}
