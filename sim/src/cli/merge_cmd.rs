//! `acoustobots merge`: shards of a batch (`stress`, `run --trials`, `train` run with `--shard`
//! or as array jobs) joined into exactly what one machine would have written.

use crate::shard::{self, Kind};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Shard folders (DIR/shard-I-of-N, as a command run with --shard writes them), or the
    /// folders that hold them (the --out the shards were given)
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Write the merged result here (default: the folder holding the shards, when they share one)
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The sweep or scenario file, when it is no longer where the shards read it (on another
    /// machine, say); it must be the same, and is checked
    #[arg(long, value_name = "FILE")]
    pub input: Option<PathBuf>,
    /// A sweep: re-run its worst cell into this Rerun recording (.rrd)
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Print one JSON object instead of the human summary (a sweep, a set of trials)
    #[arg(long)]
    pub json: bool,
    /// A training: episodes in the curves' moving average
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub window: u64,
}

pub fn run(a: &MergeArgs) -> Result<()> {
    let found = shard::gather(&a.dirs)?;
    let out = out_dir(a.out.as_deref(), &found)?;
    let m = &found[0].manifest;
    let source = a.input.clone().unwrap_or_else(|| PathBuf::from(&m.source));
    if !a.json {
        let kind = format!("{:?}", m.kind).to_lowercase();
        println!(
            "merging {} {kind} shards of {} into {}",
            m.shards,
            m.source,
            out.display()
        );
    }
    anyhow::ensure!(
        a.rrd.is_none() || m.kind == Kind::Stress,
        "--rrd records a sweep's worst cell; these are shards of {}",
        m.source
    );
    match m.kind {
        Kind::Stress => merge_stress(&found, &source, &out, a),
        Kind::Trials => super::run_cmd::merge_trials(&found, &source, &out, a.json),
        Kind::Train => super::policy_cmds::merge_training(&found, &out, a.window),
    }
}

/// `--out`, else the one folder every shard is in.
fn out_dir(out: Option<&Path>, found: &[shard::Found]) -> Result<PathBuf> {
    if let Some(o) = out {
        return Ok(o.to_path_buf());
    }
    let parent = |f: &shard::Found| f.dir.parent().map(Path::to_path_buf).unwrap_or_default();
    let first = parent(&found[0]);
    if let Some(other) = found.iter().find(|f| parent(f) != first) {
        anyhow::bail!(
            "the shards are in different folders ({} and {}): give --out DIR",
            found[0].dir.display(),
            other.dir.display()
        );
    }
    Ok(first)
}

fn merge_stress(found: &[shard::Found], source: &Path, out: &Path, a: &MergeArgs) -> Result<()> {
    use crate::stress::{exact, Sweep};
    let m = &found[0].manifest;
    let set = m
        .set
        .iter()
        .map(|s| s.parse())
        .collect::<Result<Vec<_>, String>>();
    let sweep = Sweep::load_with(source, &set.map_err(anyhow::Error::msg)?)?;
    anyhow::ensure!(
        sweep.fingerprint()? == m.fingerprint,
        "{}: is not the sweep the shards ran (it changed since, or --input names another)",
        source.display()
    );
    let mut results = Vec::new();
    for f in found {
        let path = f.dir.join("results.csv");
        let rs = exact::read(&path).map_err(anyhow::Error::msg)?;
        let ran: Vec<u64> = rs.iter().map(|r| r.cell.index as u64).collect();
        anyhow::ensure!(
            ran == f.manifest.done,
            "{}: holds other cells than its shard.json says",
            path.display()
        );
        results.extend(rs);
    }
    results.sort_by_key(|r| r.cell.index);
    let cells = sweep.cells();
    let whole =
        results.len() == cells.len() && results.iter().zip(&cells).all(|(r, c)| r.cell == *c);
    anyhow::ensure!(
        whole,
        "the shards hold {} cells between them, not the sweep's {} one each",
        results.len(),
        cells.len()
    );
    super::run_cmd::prepare_out(out, "--out")?;
    if let Some(rrd) = &a.rrd {
        super::run_cmd::prepare_file(rrd, "--rrd")?;
    }
    let wall = found
        .iter()
        .map(|f| f.manifest.wall_seconds)
        .fold(0.0, f64::max);
    super::stress_cmd::finish(
        (&sweep, &results, None),
        wall,
        Some(out),
        a.rrd.as_deref(),
        a.json,
    )
    .with_context(|| format!("writing the merged sweep in {}", out.display()))
}
