//! `acoustobots evaluate`: the paper's evaluation (its Table 1) as a command. Each scenario is
//! run over fixed seeds with its policy; one row per scenario: success rate, collisions per
//! trial, path length, time, and for coverage the informative coverage and the budget used.

use super::run_cmd::{clean_json, num};
use crate::scenario::{Scenario, TaskKind};
use crate::twin::{RunOptions, RunSummary, Twin};
use anyhow::{Context, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The scenarios the paper evaluates, as shipped.
pub const SHIPPED: [&str; 4] = [
    "scenarios/london-liverpool-edinburgh.toml",
    "scenarios/london-liverpool-edinburgh-maddpg.toml",
    "scenarios/coverage-two-robots.toml",
    "scenarios/crossing-routes.toml",
];

#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// Scenario files (default: the four shipped ones)
    pub files: Vec<PathBuf>,
    /// Trials per scenario: seeds first-seed … first-seed + N − 1
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub seeds: u64,
    /// The first seed
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Write evaluation.json and evaluation.png here (created if missing)
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Print one JSON object instead of the table
    #[arg(long)]
    pub json: bool,
    /// No progress bars
    #[arg(long, short)]
    pub quiet: bool,
}

/// One row of the table: a scenario over its trials, mean values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    pub scenario: String,
    pub file: String,
    pub task: TaskKind,
    /// The policy that drove the robots: "planner" (A* routes or the coverage plan, a
    /// pure-pursuit follower with recovery) or "maddpg" (the learned actor, docs/policy.md).
    pub policy: crate::scenario::PolicyKind,
    pub robots: usize,
    pub trials: usize,
    pub seeds: [u64; 2],
    /// Share of trials that succeeded, and the seeds that did not.
    pub success_rate: f64,
    pub failed_seeds: Vec<u64>,
    pub collisions_per_trial: f64,
    /// The team's distance driven (m) and the time until every robot finished (s; the
    /// run's end when one did not).
    pub path_length: f64,
    pub time: f64,
    /// Coverage task: driven informative coverage as a share of the achievable, and the
    /// budget used (m).
    pub coverage_fraction: Option<f64>,
    pub budget_used: Option<f64>,
    /// Longest any robot was held against an obstacle in any trial (s).
    pub longest_blocked: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluation {
    pub rows: Vec<EvalRow>,
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n > 0 {
        s / n as f64
    } else {
        0.0
    }
}

/// The row for `runs` of one scenario.
pub fn row(file: &Path, runs: &[RunSummary], robots: usize, seeds: [u64; 2]) -> EvalRow {
    let first = &runs[0];
    let cov = |f: fn(&crate::twin::CoverageSummary) -> f64| {
        first
            .coverage
            .as_ref()
            .map(|_| mean(runs.iter().filter_map(|r| r.coverage.as_ref().map(f))))
    };
    EvalRow {
        scenario: first.scenario.clone(),
        file: file.display().to_string(),
        task: first.task,
        policy: first.policy,
        robots,
        trials: runs.len(),
        seeds,
        success_rate: mean(runs.iter().map(|r| f64::from(u8::from(r.success)))),
        failed_seeds: runs.iter().filter(|r| !r.success).map(|r| r.seed).collect(),
        collisions_per_trial: mean(
            runs.iter()
                .map(|r| r.robots.iter().map(|x| f64::from(x.collisions)).sum()),
        ),
        path_length: mean(
            runs.iter()
                .map(|r| r.robots.iter().map(|x| x.distance).sum()),
        ),
        time: mean(runs.iter().map(|r| {
            r.robots
                .iter()
                .map(|x| x.finish_time.unwrap_or(r.sim_time))
                .fold(0.0, f64::max)
        })),
        coverage_fraction: cov(|c| c.driven_fraction),
        budget_used: cov(|c| c.budget_used),
        longest_blocked: runs
            .iter()
            .flat_map(|r| r.robots.iter().map(|x| x.longest_blocked))
            .fold(0.0, f64::max),
    }
}

/// Runs every seed of one scenario (in parallel) and makes its row.
fn evaluate_file(file: &Path, args: &EvaluateArgs) -> Result<EvalRow> {
    let (scenario, map) = Scenario::load_with(file, &args.set.set)?;
    let robots = scenario.robots.len();
    let twin = Twin::new(scenario, &map)?;
    let last = args
        .first_seed
        .checked_add(args.seeds - 1)
        .with_context(|| format!("seeds from {} run past {}", args.first_seed, u64::MAX))?;
    let pb = super::run_cmd::bar(
        args.seeds,
        args.json || args.quiet,
        &file.display().to_string(),
    );
    let runs: Vec<RunSummary> = (args.first_seed..=last)
        .into_par_iter()
        .map(|seed| {
            let out = twin.run(seed, RunOptions { telemetry: false }, |_, _| {});
            pb.inc(1);
            out.map(|o| o.summary)
        })
        .collect::<Result<_, _>>()?;
    pb.finish_and_clear();
    Ok(row(file, &runs, robots, [args.first_seed, last]))
}

fn print_table(e: &Evaluation) {
    println!(
        "{:<44} {:<8} {:<9} {:>6} {:>7} {:>9} {:>10} {:>8} {:>7} {:>9} {:>9}",
        "scenario",
        "policy",
        "task",
        "robots",
        "trials",
        "success",
        "collisions",
        "path m",
        "time s",
        "coverage",
        "budget m"
    );
    for r in &e.rows {
        let opt = |x: Option<f64>, pct: bool| match x {
            Some(v) if pct => format!("{} %", num(100.0 * v, 0)),
            Some(v) => num(v, 2),
            None => "—".into(),
        };
        println!(
            "{:<44} {:<8} {:<9} {:>6} {:>7} {:>7} % {:>10} {:>8} {:>7} {:>9} {:>9}",
            super::super::figure::short(&r.scenario, 44),
            r.policy,
            format!("{:?}", r.task).to_lowercase(),
            r.robots,
            r.trials,
            num(100.0 * r.success_rate, 0),
            num(r.collisions_per_trial, 2),
            num(r.path_length, 2),
            num(r.time, 1),
            opt(r.coverage_fraction, true),
            opt(r.budget_used, false),
        );
        if !r.failed_seeds.is_empty() {
            println!("    failed seeds: {:?}", r.failed_seeds);
        }
    }
}

pub fn run(args: &EvaluateArgs) -> Result<()> {
    let files: Vec<PathBuf> = if args.files.is_empty() {
        SHIPPED.iter().map(PathBuf::from).collect()
    } else {
        args.files.clone()
    };
    if let Some(dir) = &args.out {
        super::run_cmd::prepare_out(dir, "--out")?;
    }
    let rows = files
        .iter()
        .map(|f| evaluate_file(f, args))
        .collect::<Result<Vec<_>>>()?;
    let e = Evaluation { rows };
    if let Some(dir) = &args.out {
        let json = dir.join("evaluation.json");
        std::fs::write(&json, clean_json(&e, true)? + "\n")
            .with_context(|| format!("writing {}", json.display()))?;
        crate::figure::evaluation_figure(&dir.join("evaluation.png"), &e.rows)?;
    }
    if args.json {
        println!("{}", clean_json(&e, false)?);
    } else {
        print_table(&e);
    }
    Ok(())
}
