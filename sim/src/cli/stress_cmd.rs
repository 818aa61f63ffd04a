//! `acoustobots stress`: a sweep file's cells in parallel, a CSV, the survival map, the worst
//! cell's time trace and the safe envelope.

use super::run_cmd::num;
use crate::figure::{survival_map, time_trace, Trace};
use crate::shard;
use crate::stress::{exact, Cell, CellResult, Sweep, WorstTrace};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct StressArgs {
    /// Sweep file (TOML), e.g. scenarios/stress/turn-rate-height.toml
    pub file: PathBuf,
    /// Write cells.csv, survival.png and worst.png here (created if missing)
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Print one JSON object instead of the human summary
    #[arg(long)]
    pub json: bool,
    /// No progress bar
    #[arg(long, short)]
    pub quiet: bool,
    /// Re-run the worst cell and save it as a Rerun recording (.rrd); open it with
    /// `rerun FILE` (pip install rerun-sdk==0.36.3)
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    #[command(flatten)]
    pub shard: crate::shard::ShardArgs,
}

/// Re-runs `cell` of `sweep` with a Rerun recording written to `rrd`.
#[cfg(feature = "rerun")]
fn record_cell(sweep: &Sweep, cell: &crate::stress::Cell, rrd: &std::path::Path) -> Result<()> {
    let text = sweep.cell_scenario(cell).map_err(anyhow::Error::msg)?;
    let name = format!("{} (cell {})", sweep.file, cell.index);
    let (scenario, map) = crate::scenario::Scenario::from_str(&text, &name, &sweep.base_dir)?;
    let twin = crate::twin::Twin::new(scenario, &map)?;
    let sinks = crate::rerun_log::RerunSinks {
        connect: None,
        spawn: false,
        rrd: Some(rrd.to_path_buf()),
    };
    crate::cli::run_cmd::run_recorded(&twin, &map, &sinks, cell.seed, Vec::new(), |_, _| {})?;
    Ok(())
}

#[cfg(not(feature = "rerun"))]
fn record_cell(_: &Sweep, _: &crate::stress::Cell, _: &std::path::Path) -> Result<()> {
    anyhow::bail!(
        "this acoustobots was built without Rerun (cargo feature `rerun`): --rrd needs it"
    )
}

#[derive(Serialize)]
struct CellJson<'a> {
    cell: usize,
    values: Vec<String>,
    seed: u64,
    survived: bool,
    not_holdable: bool,
    time_to_drop: Option<f64>,
    drop_cause: &'a str,
    max_dev_trap: f64,
    max_dev_target: f64,
}

#[derive(Serialize)]
struct StressJson<'a> {
    sweep: &'a str,
    axes: Vec<&'a str>,
    cells: Vec<CellJson<'a>>,
    survived: usize,
    envelope: String,
    worst: Option<usize>,
    wall_time: f64,
    cells_per_second: f64,
    threads: usize,
}

pub fn run(args: &StressArgs) -> Result<()> {
    let sweep = Sweep::load_with(&args.file, &args.set.set)?;
    if let Some(shard) = args.shard.resolve()? {
        return run_shard(args, &sweep, &shard);
    }
    if let Some(dir) = &args.out {
        crate::cli::run_cmd::prepare_out(dir, "--out")?;
    }
    if let Some(rrd) = &args.rrd {
        crate::cli::run_cmd::prepare_file(rrd, "--rrd")?;
    }
    let (results, wall, trace) = run_cells(&sweep, &sweep.cells(), args.out.as_deref(), args)?;
    finish(
        (&sweep, &results, trace),
        wall,
        args.out.as_deref(),
        args.rrd.as_deref(),
        args.json,
    )
}

/// The whole sweep's outputs from its results: the worst cell's recording, cells.csv and the
/// figures, then the summary (also what `merge` gives a sweep run as shards). The worst cell's
/// trace is drawn from `trace` when it holds that cell, else from a second run of it.
pub fn finish(
    (sweep, results, trace): (&Sweep, &[CellResult], Option<WorstTrace>),
    wall: f64,
    out: Option<&Path>,
    rrd: Option<&Path>,
    json: bool,
) -> Result<()> {
    let worst = sweep.worst(results);
    if let (Some(rrd), Some(w)) = (rrd, worst) {
        record_cell(sweep, &w.cell, rrd)?;
    }
    if let Some(dir) = out {
        write_outputs(sweep, (results, trace), dir)?;
    }
    if json {
        let j = stress_json(sweep, results, wall);
        println!("{}", super::run_cmd::clean_json(&j, false)?);
    } else {
        print_outcome(sweep, results, wall, out);
    }
    Ok(())
}

/// Runs `cells` with a progress bar, each finished cell going to `dir`/cells.partial.csv at
/// once (a sweep cut short keeps them); the results in cell order, the wall time and the worst
/// cell's trace.
fn run_cells(
    sweep: &Sweep,
    cells: &[Cell],
    dir: Option<&Path>,
    args: &StressArgs,
) -> Result<(Vec<CellResult>, f64, Option<WorstTrace>)> {
    let pb = super::run_cmd::bar(cells.len() as u64, args.quiet || args.json, "cells");
    let started = std::time::Instant::now();
    let partial = match dir {
        Some(dir) => Some(std::sync::Mutex::new(PartialCells::create(sweep, dir)?)),
        None => None,
    };
    let (results, trace) = sweep.run_cells_traced(cells, |r| {
        if let Some(p) = &partial {
            if let Ok(mut p) = p.lock() {
                p.push(sweep, r);
            }
        }
        pb.inc(1)
    })?;
    if let Some(p) = partial {
        let p = p
            .into_inner()
            .map_err(|_| anyhow::anyhow!("a cell failed while writing"))?;
        p.finish()?;
    }
    pb.finish_and_clear();
    Ok((results, started.elapsed().as_secs_f64(), trace))
}

/// One shard's cells into `--out`/shard-I-of-N: results.csv (exact) and shard.json, for
/// `acoustobots merge`.
fn run_shard(args: &StressArgs, sweep: &Sweep, r: &shard::Resolved) -> Result<()> {
    let dir = super::shard_dir(args.out.as_deref(), r, &args.file)?;
    anyhow::ensure!(
        args.rrd.is_none(),
        "--rrd records the sweep's worst cell, which is known only once the shards are merged: \
         give --rrd to `acoustobots merge`"
    );
    let all = sweep.cells();
    let cells: Vec<Cell> = all
        .iter()
        .filter(|c| r.shard.owns(c.index))
        .cloned()
        .collect();
    let mut manifest = shard::Manifest::new(
        shard::Kind::Stress,
        &args.file,
        super::set_flags(&args.set),
        sweep.fingerprint()?,
        r.shard,
    );
    if !args.json {
        let (n, total) = (cells.len(), all.len());
        println!(
            "shard {} ({}): {n} of {total} cells into {}",
            r.shard,
            r.from,
            dir.display()
        );
    }
    let (results, wall, _) = run_cells(sweep, &cells, Some(&dir), args)?;
    exact::write(&dir.join("results.csv"), &results)
        .with_context(|| format!("writing {}", dir.join("results.csv").display()))?;
    std::fs::remove_file(dir.join("cells.partial.csv"))?;
    manifest.items = all.len();
    manifest.done = results.iter().map(|c| c.cell.index as u64).collect();
    manifest.wall_seconds = wall;
    manifest.write(&dir)?;
    if args.json {
        let j = stress_json(sweep, &results, wall);
        println!("{}", super::run_cmd::clean_json(&j, false)?);
    } else {
        print_counts(&results);
        println!(
            "  {} s wall; when every shard is done: acoustobots merge {}",
            num(wall, 1),
            dir.parent().unwrap_or(&dir).display()
        );
    }
    Ok(())
}

/// cells.csv (in cell order, replacing cells.partial.csv), survival.png and worst.png.
fn write_outputs(
    sweep: &Sweep,
    (results, trace): (&[CellResult], Option<WorstTrace>),
    dir: &Path,
) -> Result<()> {
    sweep.write_csv(&dir.join("cells.csv"), results)?;
    // A merged sweep had no partial file here.
    let _ = std::fs::remove_file(dir.join("cells.partial.csv"));
    // The two figures side by side: after the cells, they are what is left to wait for.
    let (map, worst) = rayon::join(
        || survival_map(&dir.join("survival.png"), &sweep.survival_grid(results)),
        || match sweep.worst(results) {
            Some(w) => write_trace(sweep, (w, trace), &dir.join("worst.png")),
            None => Ok(()),
        },
    );
    map?;
    worst
}

fn stress_json<'a>(sweep: &'a Sweep, results: &'a [CellResult], wall: f64) -> StressJson<'a> {
    let values = |r: &CellResult| {
        let labels = sweep.axes.iter().zip(&r.cell.at).map(|(a, &k)| a.label(k));
        labels.collect()
    };
    StressJson {
        sweep: &sweep.name,
        axes: sweep.axes.iter().map(|a| a.name.as_str()).collect(),
        cells: results
            .iter()
            .map(|r| CellJson {
                cell: r.cell.index,
                values: values(r),
                seed: r.cell.seed,
                survived: r.survived,
                not_holdable: r.not_holdable,
                time_to_drop: r.time_to_drop,
                drop_cause: &r.drop_cause,
                max_dev_trap: r.max_dev_trap,
                max_dev_target: r.max_dev_target,
            })
            .collect(),
        survived: results.iter().filter(|r| r.survived).count(),
        envelope: sweep.envelope(results),
        worst: sweep.worst(results).map(|w| w.cell.index),
        wall_time: wall,
        cells_per_second: results.len() as f64 / wall.max(1e-9),
        threads: rayon::current_num_threads(),
    }
}

fn print_outcome(sweep: &Sweep, results: &[CellResult], wall: f64, out: Option<&std::path::Path>) {
    println!(
        "{} — {} cells ({} axes × {} seeds)",
        sweep.name,
        results.len(),
        sweep.axes.len(),
        sweep.seeds.len()
    );
    print_counts(results);
    if let Some(w) = sweep.worst(results) {
        println!(
            "  worst cell {} ({}, seed {}): {}",
            w.cell.index,
            sweep.describe(&w.cell),
            w.cell.seed,
            describe_outcome(w)
        );
    }
    println!(
        "  {} s wall, {} cells/s on {} threads",
        num(wall, 1),
        num(results.len() as f64 / wall.max(1e-9), 2),
        rayon::current_num_threads()
    );
    if let Some(dir) = out {
        println!("  wrote {}", dir.display());
    }
    println!("{}", sweep.envelope(results));
}

fn print_counts(results: &[CellResult]) {
    let nh = results.iter().filter(|r| r.not_holdable).count();
    let dropped = results
        .iter()
        .filter(|r| !r.survived && !r.not_holdable)
        .count();
    let held = results.len() - dropped - nh;
    println!("  held {held}, dropped {dropped}, not holdable {nh}");
}

fn describe_outcome(r: &CellResult) -> String {
    match (r.survived, r.time_to_drop) {
        (true, _) => format!(
            "held; max deviation {} mm from the trap centre, {} mm from the target height",
            num(r.max_dev_trap * 1e3, 2),
            num(r.max_dev_target * 1e3, 2)
        ),
        (false, Some(t)) if !r.not_holdable => {
            format!("dropped at {} s: {}", num(t, 3), r.drop_cause)
        }
        _ => r.drop_cause.clone(),
    }
}

/// Draws the worst cell's trace: from its run's telemetry when `trace` kept it, else from a
/// second run of the cell (a merged sweep: no shard knew which cell was the worst).
fn write_trace(
    sweep: &Sweep,
    (w, trace): (&CellResult, Option<WorstTrace>),
    path: &std::path::Path,
) -> Result<()> {
    let rows = match trace.filter(|t| t.cell == w.cell.index) {
        Some(t) => t.rows,
        None => sweep.run_cell(&w.cell, true)?.1,
    };
    let trace = Trace {
        title: format!(
            "worst cell {}: {} (seed {}) — {}",
            w.cell.index,
            sweep.describe(&w.cell),
            w.cell.seed,
            if w.survived { "held" } else { "dropped" }
        ),
        rows,
        drop: w
            .time_to_drop
            .filter(|_| !w.survived)
            .map(|t| (t, w.drop_cause.clone())),
    };
    time_trace(path, &trace)?;
    Ok(())
}

/// cells.partial.csv: every cell as it finishes (in the order they finish), flushed at once;
/// removed once cells.csv (in cell order) is written.
struct PartialCells {
    path: PathBuf,
    writer: csv::Writer<std::fs::File>,
    error: Option<csv::Error>,
}

impl PartialCells {
    fn create(sweep: &Sweep, dir: &std::path::Path) -> Result<Self> {
        let path = dir.join("cells.partial.csv");
        let mut writer = csv::Writer::from_path(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        writer.write_record(sweep.csv_header())?;
        writer.flush()?;
        Ok(Self {
            path,
            writer,
            error: None,
        })
    }

    fn push(&mut self, sweep: &Sweep, r: &CellResult) {
        let written = self.writer.write_record(sweep.csv_record(r));
        let flushed = written.and_then(|()| Ok(self.writer.flush()?));
        if let (Err(e), None) = (flushed, &self.error) {
            self.error = Some(e);
        }
    }

    /// Reports a write that failed during the sweep.
    fn finish(self) -> Result<()> {
        if let Some(e) = self.error {
            return Err(e).with_context(|| format!("writing {}", self.path.display()));
        }
        Ok(())
    }
}
