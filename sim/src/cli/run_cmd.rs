//! `acoustobots run`: a scenario headless at full speed, with a summary and optional files.

use crate::mapper::FloorMap;
use crate::scenario::Scenario;
use crate::telemetry_logger::{event_records, write_csv};
use crate::twin::{RunOptions, RunOutput, RunSummary, Twin};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/london-liverpool-edinburgh.toml
    pub file: PathBuf,
    /// Write telemetry.csv, events.csv and summary.json here (created if missing)
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of the human summary
    #[arg(long)]
    pub json: bool,
    /// Repeat with seeds seed, seed+1, …, seed+N−1 (in parallel) and report rates; Rerun
    /// (--rrd, --rerun…) records the first trial only
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub trials: u64,
    /// Override the scenario's seed
    #[arg(long)]
    pub seed: Option<u64>,
    /// No progress bar
    #[arg(long, short)]
    pub quiet: bool,
    /// Stream the run to a Rerun viewer already running on this machine (127.0.0.1:9876; start
    /// one with `rerun --bind 127.0.0.1`); see --rerun-url
    #[arg(long)]
    pub rerun: bool,
    /// Spawn a Rerun viewer (bound to 127.0.0.1) and stream the run to it
    #[arg(long)]
    pub rerun_spawn: bool,
    /// Stream to the Rerun viewer at this gRPC URL (implies --rerun)
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
    /// Save a Rerun recording (.rrd) of the run; with --trials, of the first trial only.
    /// Open it with `rerun FILE` (pip install rerun-sdk==0.36.3)
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
}

impl RunArgs {
    /// Whether any Rerun output was asked for.
    fn wants_rerun(&self) -> bool {
        self.rerun || self.rerun_spawn || self.rerun_url.is_some() || self.rrd.is_some()
    }
}

/// Runs one trial, logged to Rerun when asked (the recording gets the static map first).
#[cfg(feature = "rerun")]
fn run_one(
    twin: &Twin,
    map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    opts: RunOptions,
    progress: impl FnMut(f64, f64),
) -> Result<RunOutput> {
    use crate::rerun_log::{local_url, RerunSinks, DEFAULT_PORT};
    if !args.wants_rerun() {
        return Ok(twin.run(seed, opts, progress)?);
    }
    let sinks = RerunSinks {
        connect: args
            .rerun_url
            .clone()
            .or_else(|| args.rerun.then(|| local_url(DEFAULT_PORT))),
        spawn: args.rerun_spawn,
        rrd: args.rrd.clone(),
    };
    run_recorded(twin, map, &sinks, seed, opts, progress)
}

/// Runs one trial logged to the given Rerun sinks (`run --rrd`, and `stress --rrd` for its
/// worst cell).
#[cfg(feature = "rerun")]
pub fn run_recorded(
    twin: &Twin,
    map: &FloorMap,
    sinks: &crate::rerun_log::RerunSinks,
    seed: u64,
    opts: RunOptions,
    progress: impl FnMut(f64, f64),
) -> Result<RunOutput> {
    use crate::rerun_log::{RerunLogger, RerunObserver};
    let sc = twin.scenario();
    let mut logger = RerunLogger::open(sinks, &format!("{} (seed {seed})", sc.name))?;
    logger.log_static_map(
        map,
        &sc.field,
        &sc.robots,
        twin.plans(),
        sc.levitation.as_ref(),
    )?;
    let mut obs = RerunObserver {
        logger,
        error: None,
    };
    let out = twin.run_observed(seed, opts, Some(&mut obs), progress)?;
    obs.finish()?;
    Ok(out)
}

#[cfg(not(feature = "rerun"))]
fn run_one(
    twin: &Twin,
    _map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    opts: RunOptions,
    progress: impl FnMut(f64, f64),
) -> Result<RunOutput> {
    anyhow::ensure!(
        !args.wants_rerun(),
        "this acoustobots was built without Rerun (cargo feature `rerun`): --rerun, --rerun-spawn, --rerun-url and --rrd need it"
    );
    Ok(twin.run(seed, opts, progress)?)
}

/// Success rate and collisions over a set of trials (the paper's Table 1 columns).
#[derive(Debug, Clone, Serialize)]
pub struct TrialSet {
    pub scenario: String,
    pub trials: usize,
    pub seeds: [u64; 2],
    pub success_rate: f64,
    pub collisions_per_trial: f64,
    pub mean_sim_time: f64,
    pub mean_real_time_factor: f64,
    pub runs: Vec<RunSummary>,
}

/// A progress bar (hidden when `quiet`).
pub fn bar(len: u64, quiet: bool, msg: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    let style =
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(msg.to_string());
    pb
}

/// Writes the run's files; with `figure` (the map and φ's layer), run.png too (it needs telemetry).
fn write_outputs(
    dir: &Path,
    out: &RunOutput,
    telemetry: bool,
    figure: Option<(&FloorMap, &str)>,
) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output folder {}", dir.display()))?;
    if telemetry {
        write_csv(&dir.join("telemetry.csv"), &out.telemetry)?;
        write_csv(&dir.join("events.csv"), &event_records(&out.events))?;
    }
    let json = serde_json::to_string_pretty(&out.summary)?;
    std::fs::write(dir.join("summary.json"), json + "\n")
        .with_context(|| format!("writing {}", dir.join("summary.json").display()))?;
    if let Some((map, field)) = figure {
        let title = format!("{} (seed {})", out.summary.scenario, out.summary.seed);
        crate::figure::run_figure(
            &dir.join("run.png"),
            map,
            field,
            &title,
            &out.telemetry,
            &out.events,
        )?;
    }
    Ok(())
}

pub fn print_summary(s: &RunSummary) {
    println!(
        "{} — seed {} — {}",
        s.scenario,
        s.seed,
        if s.success {
            "SUCCESS"
        } else {
            "NOT COMPLETED"
        }
    );
    for n in &s.notes {
        println!("  note: {n}");
    }
    for r in &s.robots {
        println!(
            "  robot {} ({}): {}",
            r.id,
            r.profile,
            if r.success { "success" } else { "failed" }
        );
        for w in &r.waypoints {
            match w.t {
                Some(t) => println!("    reached {:<12} at {:7.2} s", w.name, t),
                None => println!("    missed  {}", w.name),
            }
        }
        if let Some(p) = r.planned_length {
            println!("    planned {:.2} m, driven {:.2} m", p, r.distance);
        } else {
            println!("    driven {:.2} m", r.distance);
        }
        println!(
            "    collisions: {} ({} coast, {} robot)",
            r.collisions, r.coast_collisions, r.robot_collisions
        );
        if let Some(l) = &r.levitation {
            match &l.dropped {
                None => println!(
                    "    bead ({} on {}, step {:.3} ms): held the whole run",
                    l.bead,
                    l.board,
                    l.bead_dt * 1e3
                ),
                Some(d) => println!(
                    "    bead ({} on {}, step {:.3} ms): DROPPED at {:.3} s at ({:.2}, {:.2}): {:?}",
                    l.bead,
                    l.board,
                    l.bead_dt * 1e3,
                    d.t,
                    d.at[0],
                    d.at[1],
                    d.cause
                ),
            }
            let f = &l.fidelity;
            println!(
                "    height fidelity: mean error {:.1} mm, max {:.1} mm, {:.0} % of the time within ±5 mm",
                f.mean_error * 1e3,
                f.max_error * 1e3,
                100.0 * f.within_5mm
            );
            let levels: Vec<String> = f
                .time_at_level
                .iter()
                .enumerate()
                .filter(|(_, t)| **t > 0.0)
                .map(|(k, t)| format!("L{} {:.1} s", k + 1, t))
                .collect();
            println!("    time at level: {}", levels.join(", "));
            println!(
                "    peak probe pressure {:.0} Pa over every frame (limit {:.0} Pa), min trap margin {:.2}, safety interventions {}",
                l.peak_pressure, l.pressure_limit, l.min_margin, l.interventions
            );
        }
        if let Some(t) = r.finish_time {
            println!("    finished at {t:.2} s");
        }
    }
    if let Some(c) = &s.coverage {
        println!(
            "  coverage: {}/{} targets ({}), informative coverage {:.2} driven ({:.0} % of achievable {:.2}; plan {:.2}), budget {:.2}/{:.2} m (plan {:.2} m)",
            c.reached.len(),
            c.targets.len(),
            c.reached.join(", "),
            c.driven_coverage,
            100.0 * c.driven_fraction,
            c.achievable,
            c.planned_coverage,
            c.budget_used,
            c.budget,
            c.planned_length
        );
    }
    println!(
        "  simulated {:.1} s in {:.3} s wall: {:.0}× real time ({} steps)",
        s.sim_time, s.wall_time, s.real_time_factor, s.steps
    );
}

pub fn run(args: &RunArgs) -> Result<()> {
    let (scenario, map): (Scenario, FloorMap) = Scenario::load(&args.file)?;
    let seed = args.seed.unwrap_or(scenario.seed);
    // Trial k runs seed + k: refuse a set of seeds that would run past u64::MAX.
    if seed.checked_add(args.trials - 1).is_none() {
        anyhow::bail!(
            "{}: seeds {seed}..{seed}+{} run past {}; choose a smaller --seed or fewer --trials",
            args.file.display(),
            args.trials - 1,
            u64::MAX
        );
    }
    let telemetry = scenario.outputs.telemetry && args.out.is_some();
    let twin = Twin::new(scenario, &map)?;
    let sc = twin.scenario();
    if args.trials == 1 {
        let steps = (sc.duration * 10.0).ceil() as u64;
        let pb = bar(steps, args.quiet || args.json, "simulating (0.1 s)");
        let out = run_one(&twin, &map, args, seed, RunOptions { telemetry }, |t, _| {
            pb.set_position((t * 10.0) as u64)
        })?;
        pb.finish_and_clear();
        if let Some(dir) = &args.out {
            write_outputs(
                dir,
                &out,
                telemetry,
                telemetry.then_some((&map, sc.field.as_str())),
            )?;
        }
        if args.json {
            println!("{}", serde_json::to_string(&out.summary)?);
        } else {
            print_summary(&out.summary);
            if let Some(dir) = &args.out {
                println!("  wrote {}", dir.display());
            }
        }
        return Ok(());
    }
    let pb = bar(args.trials, args.quiet || args.json, "trials");
    let results: Vec<Result<RunOutput>> = (0..args.trials)
        .into_par_iter()
        .map(|k| {
            // Only the first trial is logged to Rerun.
            let out = if k == 0 {
                run_one(&twin, &map, args, seed, RunOptions { telemetry }, |_, _| {})?
            } else {
                twin.run(seed + k, RunOptions { telemetry }, |_, _| {})?
            };
            if let Some(dir) = &args.out {
                write_outputs(
                    &dir.join(format!("seed-{}", seed + k)),
                    &out,
                    telemetry,
                    None,
                )?;
            }
            pb.inc(1);
            Ok(out)
        })
        .collect();
    pb.finish_and_clear();
    let runs: Vec<RunSummary> = results
        .into_iter()
        .map(|r| r.map(|o| o.summary))
        .collect::<Result<_>>()?;
    let n = runs.len() as f64;
    let set = TrialSet {
        scenario: sc.name.clone(),
        trials: runs.len(),
        seeds: [seed, seed + args.trials - 1],
        success_rate: runs.iter().filter(|r| r.success).count() as f64 / n,
        collisions_per_trial: runs
            .iter()
            .map(|r| r.robots.iter().map(|x| x.collisions as f64).sum::<f64>())
            .sum::<f64>()
            / n,
        mean_sim_time: runs.iter().map(|r| r.sim_time).sum::<f64>() / n,
        mean_real_time_factor: runs.iter().map(|r| r.real_time_factor).sum::<f64>() / n,
        runs,
    };
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        std::fs::write(
            dir.join("trials.json"),
            serde_json::to_string_pretty(&set)? + "\n",
        )?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&set)?);
    } else {
        println!(
            "{} — {} trials, seeds {}..={}",
            set.scenario, set.trials, set.seeds[0], set.seeds[1]
        );
        println!("  success rate        {:.1} %", 100.0 * set.success_rate);
        println!("  collisions / trial  {:.2}", set.collisions_per_trial);
        println!("  mean sim time       {:.1} s", set.mean_sim_time);
        println!("  mean real-time      {:.0}×", set.mean_real_time_factor);
    }
    Ok(())
}
