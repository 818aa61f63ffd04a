//! `acoustobots run`: a scenario headless at full speed, with a summary and optional files.

use crate::mapper::FloorMap;
use crate::mcap_log::McapLog;
use crate::scenario::{PolicyKind, Scenario};
use crate::shard;
use crate::telemetry_logger::{All, RunFiles};
use crate::twin::{RunObserver, RunOptions, RunOutput, RunSummary, Twin};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/london-liverpool-edinburgh.toml
    pub file: PathBuf,
    /// Write telemetry.csv and events.csv here as the run goes (whole rows at least every
    /// second, so a run cut short keeps them), then summary.json and run.png; with --trials, a
    /// seed-S folder per trial, trials.jsonl (a line per trial as it ends) and trials.json.
    /// Checked before the run; created if missing
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of the human summary
    #[arg(long)]
    pub json: bool,
    /// Repeat with seeds seed, seed+1, …, seed+N−1 (in parallel; N at most 100000) and report
    /// rates; Rerun (--rrd, --rerun…) records the first trial only
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub trials: u64,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Record the run (the first trial with --trials) as MCAP with ROS 2 messages: pose, odom,
    /// cmd_vel, bead and board state under each robot's namespace, events on /rosout. Opens in
    /// Foxglove, PlotJuggler, `ros2 bag` and Rerun
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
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
    #[command(flatten)]
    pub shard: shard::ShardArgs,
}

impl RunArgs {
    /// Whether any Rerun output was asked for.
    fn wants_rerun(&self) -> bool {
        self.rerun || self.rerun_spawn || self.rerun_url.is_some() || self.rrd.is_some()
    }
}

/// Runs one trial, its telemetry and events streamed to `files` and, when asked, to Rerun
/// (the recording gets the static map first).
#[cfg(feature = "rerun")]
fn run_one(
    twin: &Twin,
    map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    files: Vec<&mut dyn RunObserver>,
    progress: impl FnMut(f64, f64),
) -> Result<RunOutput> {
    use crate::rerun_log::{local_url, RerunSinks, DEFAULT_PORT};
    if !args.wants_rerun() {
        return Ok(twin.run_observed(seed, NOTHING_KEPT, Some(&mut All(files)), progress)?);
    }
    let sinks = RerunSinks {
        connect: args
            .rerun_url
            .clone()
            .or_else(|| args.rerun.then(|| local_url(DEFAULT_PORT))),
        spawn: args.rerun_spawn,
        rrd: args.rrd.clone(),
    };
    run_recorded(twin, map, &sinks, seed, files, progress)
}

/// Telemetry goes to observers (files, Rerun) as the run goes, never into memory.
const NOTHING_KEPT: RunOptions = RunOptions { telemetry: false };

/// Runs one trial logged to the given Rerun sinks (`run --rrd`, and `stress --rrd` for its
/// worst cell), and to `also` (the run's files, an MCAP file).
#[cfg(feature = "rerun")]
pub fn run_recorded(
    twin: &Twin,
    map: &FloorMap,
    sinks: &crate::rerun_log::RerunSinks,
    seed: u64,
    mut also: Vec<&mut dyn RunObserver>,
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
    // The recording and the others, each borrowed for the run only.
    let mut all: Vec<&mut dyn RunObserver> = also
        .iter_mut()
        .map(|o| &mut **o as &mut dyn RunObserver)
        .collect();
    all.push(&mut obs);
    let out = twin.run_observed(seed, NOTHING_KEPT, Some(&mut All(all)), progress)?;
    obs.finish()?;
    Ok(out)
}

#[cfg(not(feature = "rerun"))]
fn run_one(
    twin: &Twin,
    _map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    files: Vec<&mut dyn RunObserver>,
    progress: impl FnMut(f64, f64),
) -> Result<RunOutput> {
    anyhow::ensure!(
        !args.wants_rerun(),
        "this acoustobots was built without Rerun (cargo feature `rerun`): --rerun, --rerun-spawn, --rerun-url and --rrd need it"
    );
    Ok(twin.run_observed(seed, NOTHING_KEPT, Some(&mut All(files)), progress)?)
}

/// Checks, creating nothing, that `dir` is a folder this process can write in, or one it can
/// create: so that a long planning step is not followed by a refusal.
pub fn check_out(dir: &Path, flag: &str) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{flag} {}: exists and is not a folder", dir.display());
    }
    let dot = Path::new(".");
    let nearest = dir
        .ancestors()
        .map(|a| if a.as_os_str().is_empty() { dot } else { a })
        .find(|a| a.exists())
        .unwrap_or(dot);
    if !nearest.is_dir() {
        let why = format!("{} is not a folder", nearest.display());
        anyhow::bail!("{flag} {}: cannot create the folder: {why}", dir.display());
    }
    let probe = nearest.join(format!(".acoustobots-write-check-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .and_then(|()| std::fs::remove_file(&probe))
        .with_context(|| {
            format!(
                "{flag} {}: cannot write in {}",
                dir.display(),
                nearest.display()
            )
        })
}

/// Makes `dir` (an output folder) and checks that it can be written, before any run.
pub fn prepare_out(dir: &Path, flag: &str) -> Result<()> {
    check_out(dir, flag)?;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag} {}: cannot create the folder", dir.display()))?;
    let probe = dir.join(".acoustobots-write-check");
    std::fs::write(&probe, b"")
        .with_context(|| format!("{flag} {}: cannot write in the folder", dir.display()))?;
    std::fs::remove_file(&probe)
        .with_context(|| format!("{flag} {}: cannot write in the folder", dir.display()))?;
    Ok(())
}

/// Checks, before any run, that the file `path` can be written (it is created empty).
pub fn prepare_file(path: &Path, flag: &str) -> Result<()> {
    if path.is_dir() {
        anyhow::bail!("{flag} {}: is a folder; expected a file", path.display());
    }
    std::fs::File::create(path)
        .with_context(|| format!("{flag} {}: cannot create the file", path.display()))?;
    Ok(())
}

/// `value` as JSON with no negative zero (NaN and infinities are null already), its fields in
/// their declared order; `pretty` for files people read.
pub fn clean_json<T: Serialize>(value: &T, pretty: bool) -> Result<String> {
    let text = if pretty {
        serde_json::to_string_pretty(value)?
    } else {
        serde_json::to_string(value)?
    };
    Ok(without_negative_zero(&text))
}

/// JSON text with every number token that is a negative zero (`-0.0`, `-0`, `-0e0`) written
/// as `0.0`; strings are left alone.
fn without_negative_zero(json: &str) -> String {
    let mut out = String::with_capacity(json.len());
    let (mut in_string, mut escaped) = (false, false);
    let mut chars = json.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        if in_string {
            out.push(c);
            (in_string, escaped) = match (escaped, c) {
                (true, _) => (true, false),
                (false, '\\') => (true, true),
                (false, '"') => (false, false),
                _ => (true, false),
            };
            continue;
        }
        if c != '-' {
            in_string = c == '"';
            out.push(c);
            continue;
        }
        let mut end = i + 1;
        while let Some(&(j, d)) = chars.peek() {
            if !(d.is_ascii_digit() || matches!(d, '.' | 'e' | 'E' | '+' | '-')) {
                break;
            }
            end = j + d.len_utf8();
            chars.next();
        }
        let token = &json[i..end];
        out.push_str(if token.parse::<f64>() == Ok(0.0) {
            "0.0"
        } else {
            token
        });
    }
    out
}

/// Success rate and collisions over a set of trials (the paper's Table 1 columns); `runs`,
/// each trial's summary in seed order, is written from the spool ([`TrialSpool`]).
#[derive(Debug, Clone, Serialize)]
pub struct TrialSet {
    pub scenario: String,
    pub trials: usize,
    pub seeds: [u64; 2],
    pub success_rate: f64,
    pub collisions_per_trial: f64,
    pub mean_sim_time: f64,
    pub mean_real_time_factor: f64,
    /// A scenario driven by the learned policy: the planner's figures on the same seeds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<Baseline>,
}

/// The planner on the same scenario and seeds, beside another policy.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Baseline {
    pub success_rate: f64,
    pub collisions_per_trial: f64,
    pub mean_sim_time: f64,
}

/// The planner's figures for `twin`'s scenario on `seeds`, when its robots run another policy
/// (so that `--trials` reports the learned policy beside the planner); None otherwise.
fn planner_figures(twin: &Twin, map: &FloorMap, seeds: &[u64]) -> Result<Option<Tally>> {
    let mut sc = twin.scenario().clone();
    if sc.policy.kind == PolicyKind::Planner {
        return Ok(None);
    }
    sc.policy.kind = PolicyKind::Planner;
    let planner = Twin::new(sc, map)?;
    let runs = seeds
        .par_iter()
        .map(|&s| planner.run(s, RunOptions { telemetry: false }, |_, _| {}))
        .collect::<Result<Vec<_>, _>>()?;
    let mut tally = Tally::default();
    for (&seed, r) in seeds.iter().zip(&runs) {
        tally.add(seed, &r.summary);
    }
    Ok(Some(tally))
}

/// What the set sums of one trial (the paper's columns).
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
struct Figures {
    seed: u64,
    success: bool,
    collisions: f64,
    sim_time: f64,
    real_time_factor: f64,
}

/// Each trial's figures: nothing else per trial is held but its spool offset. Summed in seed
/// order, so the set is the same whatever order the trials end in and whichever machines ran
/// them.
#[derive(Debug, Default)]
struct Tally(Vec<Figures>);

impl Tally {
    fn add(&mut self, seed: u64, s: &RunSummary) {
        let collisions = s.robots.iter().map(|r| f64::from(r.collisions)).sum();
        self.0.push(Figures {
            seed,
            success: s.success,
            collisions,
            sim_time: s.sim_time,
            real_time_factor: s.real_time_factor,
        });
    }

    fn set(&mut self, scenario: &str, seeds: [u64; 2]) -> TrialSet {
        self.0.sort_by_key(|f| f.seed);
        let n = self.0.len().max(1) as f64;
        let sum = |f: fn(&Figures) -> f64| self.0.iter().map(f).sum::<f64>();
        TrialSet {
            scenario: scenario.to_string(),
            trials: self.0.len(),
            seeds,
            success_rate: sum(|f| f64::from(u8::from(f.success))) / n,
            collisions_per_trial: sum(|f| f.collisions) / n,
            mean_sim_time: sum(|f| f.sim_time) / n,
            mean_real_time_factor: sum(|f| f.real_time_factor) / n,
            planner: None,
        }
    }

    fn baseline(&mut self, seeds: [u64; 2]) -> Baseline {
        let set = self.set("", seeds);
        Baseline {
            success_rate: set.success_rate,
            collisions_per_trial: set.collisions_per_trial,
            mean_sim_time: set.mean_sim_time,
        }
    }

    /// Written exactly (every float reads back to the same bits), for a shard.
    fn write(&self, path: &Path) -> Result<()> {
        let mut w =
            csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
        for f in &self.0 {
            w.serialize(f)?;
        }
        w.flush()?;
        Ok(())
    }

    fn read(path: &Path) -> Result<Tally> {
        let mut rd =
            csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
        let rows = rd
            .deserialize()
            .enumerate()
            .map(|(k, r)| r.with_context(|| format!("{}: record {}", path.display(), k + 1)));
        Ok(Tally(rows.collect::<Result<_>>()?))
    }
}

/// Trial summaries as JSON lines, one per trial as it finishes (in `--out`'s trials.jsonl, or a
/// temporary file): a killed run keeps every finished trial, and memory stays flat.
struct TrialSpool {
    path: PathBuf,
    temporary: bool,
    file: std::fs::File,
    /// (seed, byte offset, length) of each line.
    index: Vec<(u64, u64, usize)>,
    written: u64,
    tally: Tally,
}

impl TrialSpool {
    fn create(out: Option<&Path>) -> Result<Self> {
        let (path, temporary) = match out {
            Some(dir) => (dir.join("trials.jsonl"), false),
            None => {
                let nanos = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos());
                let name = format!("acoustobots-trials-{}-{nanos}.jsonl", std::process::id());
                (std::env::temp_dir().join(name), true)
            }
        };
        // A temporary spool is a new file, never one that was there (or a link planted there).
        let file = if temporary {
            std::fs::File::options()
                .write(true)
                .create_new(true)
                .open(&path)
        } else {
            std::fs::File::create(&path)
        }
        .with_context(|| format!("creating {}", path.display()))?;
        Ok(Self {
            path,
            temporary,
            file,
            index: Vec::new(),
            written: 0,
            tally: Tally::default(),
        })
    }

    fn push(&mut self, seed: u64, s: &RunSummary) -> Result<()> {
        self.push_line(seed, &clean_json(s, false)?)?;
        self.tally.add(seed, s);
        Ok(())
    }

    /// A trial's summary line as it is (`line` without its newline).
    fn push_line(&mut self, seed: u64, line: &str) -> Result<()> {
        use std::io::Write;
        self.file
            .write_all(format!("{line}\n").as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))?;
        self.index.push((seed, self.written, line.len()));
        self.written += line.len() as u64 + 1;
        Ok(())
    }

    /// The set as one JSON object, its `runs` read back from the spool in seed order.
    fn write_set(&mut self, set: &TrialSet, out: &mut dyn std::io::Write) -> Result<()> {
        use std::io::{Read, Seek, SeekFrom};
        let head = clean_json(set, false)?;
        let head = head.strip_suffix('}').unwrap_or(&head);
        write!(out, "{head},\"runs\":[")?;
        self.index.sort_by_key(|&(seed, _, _)| seed);
        let mut reader = std::fs::File::open(&self.path)?;
        let mut line = Vec::new();
        for (k, &(_, at, len)) in self.index.iter().enumerate() {
            reader.seek(SeekFrom::Start(at))?;
            line.resize(len, 0);
            reader.read_exact(&mut line)?;
            out.write_all(if k == 0 { b"" } else { b"," })?;
            out.write_all(&line)?;
        }
        writeln!(out, "]}}")?;
        Ok(())
    }
}

impl Drop for TrialSpool {
    fn drop(&mut self) {
        if self.temporary {
            let _ = std::fs::remove_file(&self.path);
        }
    }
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

/// `x` with `digits` decimals, "n/a" where it could not be computed, and never "-0.00".
pub fn num(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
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
        print_robot(r);
    }
    if let Some(c) = &s.coverage {
        println!(
            "  coverage: {}/{} targets ({}), informative coverage {} driven ({} % of achievable {}; plan {}), budget {}/{} m (plan {} m)",
            c.reached.len(),
            c.targets.len(),
            c.reached.join(", "),
            num(c.driven_coverage, 2),
            num(100.0 * c.driven_fraction, 0),
            num(c.achievable, 2),
            num(c.planned_coverage, 2),
            num(c.budget_used, 2),
            num(c.budget, 2),
            num(c.planned_length, 2)
        );
    }
    match &s.lab {
        Some(lab) => print_lab(s, lab),
        None => println!(
            "  simulated {} s in {} s wall: {}× real time ({} steps)",
            num(s.sim_time, 1),
            num(s.wall_time, 3),
            num(s.real_time_factor, 0),
            s.steps
        ),
    }
}

fn print_lab(s: &RunSummary, lab: &crate::twin::LabSummary) {
    println!(
        "  ran {} s on real robots (ROS 2 domain {}, {} steps; {} began late, worst by {} ms); watchdog stops: {}",
        num(s.sim_time, 1),
        lab.domain,
        s.steps,
        lab.late_steps,
        num(lab.worst_lateness * 1e3, 0),
        lab.watchdog_stops
    );
    for sh in &lab.shadow {
        let first = sh
            .stats
            .first_divergence
            .map_or(String::new(), |t| format!(", first at {} s", num(t, 2)));
        println!(
            "  shadow {}: twin and reality apart by {} mm at most, {} mm on average; {} divergence(s){first}",
            sh.robot,
            num(sh.stats.max_error * 1e3, 0),
            num(sh.stats.mean_error * 1e3, 0),
            sh.stats.divergences
        );
    }
    if let Some(why) = &lab.halted {
        println!("  halted: {why}");
    }
}

fn print_robot(r: &crate::twin::RobotSummary) {
    let state = if r.success { "success" } else { "failed" };
    println!("  robot {} ({}): {state}", r.id, r.profile);
    for w in &r.waypoints {
        match w.t {
            Some(t) => println!("    reached {:<12} at {:>7} s", w.name, num(t, 2)),
            None => println!("    missed  {}", w.name),
        }
    }
    match r.planned_length {
        Some(p) => println!(
            "    planned {} m, driven {} m",
            num(p, 2),
            num(r.distance, 2)
        ),
        None => println!("    driven {} m", num(r.distance, 2)),
    }
    println!(
        "    collisions: {} ({} coast, {} robot)",
        r.collisions, r.coast_collisions, r.robot_collisions
    );
    if let Some(l) = &r.levitation {
        print_levitation(l);
    }
    if let Some(t) = r.finish_time {
        println!("    finished at {} s", num(t, 2));
    }
}

fn print_levitation(l: &crate::twin::LevitationSummary) {
    if !l.bead_simulated {
        println!(
            "    board {}: frames out over its link (the bead on a real board is not observed)",
            l.board
        );
        print_pressure(l);
        return;
    }
    let step = if l.bead_dt_far < l.bead_dt {
        format!(
            "step {} ms, {} ms while swinging wide; {} steps",
            num(l.bead_dt * 1e3, 3),
            num(l.bead_dt_far * 1e3, 3),
            l.bead_steps
        )
    } else {
        format!("step {} ms", num(l.bead_dt * 1e3, 3))
    };
    let bead = format!("{} on {}, {step}", l.bead, l.board);
    match &l.dropped {
        None => println!("    bead ({bead}): held the whole run"),
        Some(d) => println!(
            "    bead ({bead}): DROPPED at {} s at ({}, {}): {:?}",
            num(d.t, 3),
            num(d.at[0], 2),
            num(d.at[1], 2),
            d.cause
        ),
    }
    let f = &l.fidelity;
    println!(
        "    height fidelity: mean error {} mm, max {} mm, {} % of the time within ±5 mm",
        num(f.mean_error * 1e3, 1),
        num(f.max_error * 1e3, 1),
        num(100.0 * f.within_5mm, 0)
    );
    let levels: Vec<String> = f
        .time_at_level
        .iter()
        .enumerate()
        .filter(|(_, t)| **t > 0.0)
        .map(|(k, t)| format!("L{} {} s", k + 1, num(*t, 1)))
        .collect();
    let levels = if levels.is_empty() {
        "n/a".to_string()
    } else {
        levels.join(", ")
    };
    println!("    time at level: {levels}");
    if l.neighbours_felt > 0.0 {
        println!(
            "    interference: the fields of {} other boards felt on average",
            num(l.neighbours_felt, 1)
        );
    }
    print_pressure(l);
}

fn print_pressure(l: &crate::twin::LevitationSummary) {
    println!(
        "    peak probe pressure {} Pa over every frame (limit {} Pa), min trap margin {}, safety interventions {}",
        num(l.peak_pressure, 0),
        num(l.pressure_limit, 0),
        num(l.min_margin, 2),
        l.interventions
    );
}

/// One trial: its files streamed under `dir` (when given), its summary.json, and for a single
/// run the run.png figure.
fn trial(
    twin: &Twin,
    map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    dir: Option<&Path>,
    progress: impl FnMut(f64, f64),
) -> Result<RunSummary> {
    let telemetry = twin.scenario().outputs.telemetry;
    let first = seed == args.seed.unwrap_or(twin.scenario().seed);
    let mut files = match dir {
        Some(d) if telemetry => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            Some(RunFiles::create(d)?)
        }
        _ => None,
    };
    // Only the first trial is recorded (Rerun, MCAP).
    let mut mcap = match (&args.mcap, first) {
        (Some(p), true) => Some(McapLog::create(p)?),
        _ => None,
    };
    let mut observers: Vec<&mut dyn RunObserver> = Vec::new();
    if let Some(f) = files.as_mut() {
        observers.push(f);
    }
    if let Some(m) = mcap.as_mut() {
        observers.push(m);
    }
    let out = if first {
        run_one(twin, map, args, seed, observers, progress)?
    } else {
        twin.run_observed(seed, NOTHING_KEPT, Some(&mut All(observers)), progress)?
    };
    mcap.map(McapLog::finish).transpose()?;
    let kept = files.map(RunFiles::finish).transpose()?;
    if let Some(d) = dir {
        let json = clean_json(&out.summary, true)?;
        std::fs::write(d.join("summary.json"), json + "\n")
            .with_context(|| format!("writing {}", d.join("summary.json").display()))?;
        if let (Some(rows), 1) = (kept, args.trials) {
            let sc = twin.scenario();
            let title = format!("{} (seed {seed})", out.summary.scenario);
            let png = d.join("run.png");
            crate::figure::run_figure(&png, map, &sc.field, &title, &rows, &out.events)?;
        }
    }
    Ok(out.summary)
}

pub fn run(args: &RunArgs) -> Result<()> {
    let (scenario, map): (Scenario, FloorMap) = Scenario::load_with(&args.file, &args.set.set)?;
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
    // Checked before planning (which can take seconds), created after it (a scenario that
    // cannot be planned leaves nothing behind).
    if let Some(dir) = &args.out {
        check_out(dir, "--out")?;
    }
    if let Some(parent) = args.rrd.as_deref().and_then(Path::parent) {
        check_out(parent, "--rrd")?;
    }
    if let Some(parent) = args.mcap.as_deref().and_then(Path::parent) {
        check_out(parent, "--mcap")?;
    }
    let shard = trials_shard(args)?;
    if scenario.is_real() && args.trials > 1 {
        anyhow::bail!(
            "{}: the robots are real (`backend = \"ros2\"`): --trials runs many at once and cannot; run once",
            args.file.display()
        );
    }
    let twin = crate::lab_links::prepare(Twin::new(scenario, &map)?, args.trials == 1);
    if let Some(dir) = &args.out {
        prepare_out(dir, "--out")?;
    }
    if let Some(rrd) = &args.rrd {
        prepare_file(rrd, "--rrd")?;
    }
    if let Some(mcap) = &args.mcap {
        prepare_file(mcap, "--mcap")?;
    }
    if args.trials == 1 {
        return run_single(&twin, &map, args, seed);
    }
    run_trials(&twin, &map, args, seed, shard.as_ref())
}

/// The shard of `--trials`: one from the environment is ignored by a single run (an array of
/// single runs), one from `--shard` is an error there; a shard records nothing.
fn trials_shard(args: &RunArgs) -> Result<Option<shard::Resolved>> {
    let flagged = args.shard.shard.is_some() || args.shard.shards.is_some();
    if args.trials == 1 {
        anyhow::ensure!(
            !flagged || args.shard.resolve()?.is_none(),
            "--shard and --shards split the trials of --trials N, and this run has one"
        );
        return Ok(None);
    }
    let shard = args.shard.resolve()?;
    if shard.is_some() && (args.wants_rerun() || args.mcap.is_some()) {
        anyhow::bail!(
            "a shard of --trials records nothing (--rrd, --mcap, --rerun…): record the first \
             trial with a plain `acoustobots run` of its seed"
        );
    }
    Ok(shard)
}

fn run_single(twin: &Twin, map: &FloorMap, args: &RunArgs, seed: u64) -> Result<()> {
    let steps = (twin.scenario().duration * 10.0).ceil() as u64;
    let pb = bar(steps, args.quiet || args.json, "simulating (0.1 s)");
    let summary = trial(twin, map, args, seed, args.out.as_deref(), |t, _| {
        pb.set_position((t * 10.0) as u64)
    })?;
    pb.finish_and_clear();
    if args.json {
        println!("{}", clean_json(&summary, false)?);
    } else {
        print_summary(&summary);
        if let Some(dir) = &args.out {
            println!("  wrote {}", dir.display());
        }
    }
    if crate::lab_links::interrupted() {
        return Err(crate::lab_links::Interrupted.into());
    }
    Ok(())
}

/// `--trials`: the seeds in parallel, or one shard's share of them.
fn run_trials(
    twin: &Twin,
    map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    shard: Option<&shard::Resolved>,
) -> Result<()> {
    let out = match shard {
        Some(r) => Some(super::shard_dir(args.out.as_deref(), r, &args.file)?),
        None => args.out.clone(),
    };
    let offsets: Vec<u64> = (0..args.trials)
        .filter(|&k| shard.is_none_or(|r| r.shard.owns(k as usize)))
        .collect();
    if let (Some(r), false) = (shard, args.json) {
        let (n, dir) = (
            offsets.len(),
            out.as_deref().unwrap_or(Path::new(".")).display(),
        );
        println!(
            "shard {} ({}): {n} of {} trials into {dir}",
            r.shard, r.from, args.trials
        );
    }
    let started = std::time::Instant::now();
    let mut spool = run_seeds(twin, map, args, seed, &offsets, out.as_deref())?;
    let seeds = [seed, seed + args.trials - 1];
    let ran: Vec<u64> = offsets.iter().map(|k| seed + k).collect();
    let mut planner = planner_figures(twin, map, &ran)?;
    if let (Some(r), Some(dir)) = (shard, out.as_deref()) {
        let wall = started.elapsed().as_secs_f64();
        return finish_trials_shard(twin, args, seed, r, dir, &spool, planner.as_ref(), wall);
    }
    let mut set = spool.tally.set(&twin.scenario().name, seeds);
    set.planner = planner.as_mut().map(|p| p.baseline(seeds));
    report_trials(&mut spool, &set, out.as_deref(), args.json)
}

/// Runs trials seed + k for each k of `offsets`, each into `out`/seed-S, spooled.
fn run_seeds(
    twin: &Twin,
    map: &FloorMap,
    args: &RunArgs,
    seed: u64,
    offsets: &[u64],
    out: Option<&Path>,
) -> Result<TrialSpool> {
    let spool = std::sync::Mutex::new(TrialSpool::create(out)?);
    let pb = bar(offsets.len() as u64, args.quiet || args.json, "trials");
    offsets.par_iter().try_for_each(|&k| -> Result<()> {
        let dir = out.map(|d| d.join(format!("seed-{}", seed + k)));
        let summary = trial(twin, map, args, seed + k, dir.as_deref(), |_, _| {})?;
        spool
            .lock()
            .map_err(|_| anyhow::anyhow!("a trial failed while writing its summary"))?
            .push(seed + k, &summary)?;
        pb.inc(1);
        Ok(())
    })?;
    pb.finish_and_clear();
    spool
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a trial failed while writing its summary"))
}

/// SHA-256 of what decides a set of trials: the scenario with every default written out, and
/// the seeds.
fn trials_fingerprint(twin: &Twin, seed: u64, trials: u64) -> Result<String> {
    let text = twin.scenario().to_toml()?;
    let seeds = format!("{seed}+{trials}");
    Ok(shard::fingerprint([text.as_bytes(), seeds.as_bytes()]))
}

/// A shard's trials: figures.csv (and planner.csv) exactly, then shard.json.
fn finish_trials_shard(
    twin: &Twin,
    args: &RunArgs,
    seed: u64,
    r: &shard::Resolved,
    dir: &Path,
    spool: &TrialSpool,
    planner: Option<&Tally>,
    wall: f64,
) -> Result<()> {
    spool.tally.write(&dir.join("figures.csv"))?;
    if let Some(p) = planner {
        p.write(&dir.join("planner.csv"))?;
    }
    let set = super::set_flags(&args.set);
    let print = trials_fingerprint(twin, seed, args.trials)?;
    let mut m = shard::Manifest::new(shard::Kind::Trials, &args.file, set, print, r.shard);
    m.items = args.trials as usize;
    m.done = spool.tally.0.iter().map(|f| f.seed).collect();
    m.done.sort_unstable();
    m.wall_seconds = wall;
    m.write(dir)?;
    if !args.json {
        let ok = spool.tally.0.iter().filter(|f| f.success).count();
        println!("  {ok} of {} succeeded", spool.tally.0.len());
        let parent = dir.parent().unwrap_or(dir).display();
        println!("  when every shard is done: acoustobots merge {parent}");
    }
    Ok(())
}

/// trials.json in `out` (when given), and the set printed or as JSON.
fn report_trials(
    spool: &mut TrialSpool,
    set: &TrialSet,
    out: Option<&Path>,
    json: bool,
) -> Result<()> {
    if let Some(dir) = out {
        let path = dir.join("trials.json");
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?,
        );
        spool.write_set(set, &mut f)?;
    }
    if json {
        spool.write_set(set, &mut std::io::stdout().lock())?;
        return Ok(());
    }
    println!(
        "{} — {} trials, seeds {}..={}",
        set.scenario, set.trials, set.seeds[0], set.seeds[1]
    );
    println!(
        "  success rate        {} %",
        num(100.0 * set.success_rate, 1)
    );
    println!("  collisions / trial  {}", num(set.collisions_per_trial, 2));
    println!("  mean sim time       {} s", num(set.mean_sim_time, 1));
    println!(
        "  mean real-time      {}×",
        num(set.mean_real_time_factor, 0)
    );
    if let Some(b) = set.planner {
        println!(
            "  the planner, same seeds: success rate {} %, collisions / trial {}, mean sim time {} s",
            num(100.0 * b.success_rate, 1),
            num(b.collisions_per_trial, 2),
            num(b.mean_sim_time, 1)
        );
    }
    if let Some(dir) = out {
        println!("  wrote {}", dir.display());
    }
    Ok(())
}

/// `merge` of `run --trials` shards: the seed folders, trials.jsonl and trials.json in `out`,
/// as one machine would have written them. `source` is the scenario, checked against the shards.
pub fn merge_trials(found: &[shard::Found], source: &Path, out: &Path, json: bool) -> Result<()> {
    let m = &found[0].manifest;
    let seeds = shard::done_items(found);
    let (first, last) = (
        seeds.first().copied().unwrap_or(0),
        seeds.last().copied().unwrap_or(0),
    );
    let whole = seeds.len() == m.items && seeds.windows(2).all(|w| w[1] == w[0] + 1);
    anyhow::ensure!(
        whole,
        "the shards ran {} trials between them, not the {} of seeds {first}.. ",
        seeds.len(),
        m.items
    );
    let set: Vec<crate::scenario::Override> = m
        .set
        .iter()
        .map(|s| s.parse())
        .collect::<Result<_, String>>()
        .map_err(anyhow::Error::msg)?;
    let (scenario, map) = Scenario::load_with(source, &set)?;
    let twin = Twin::new(scenario, &map)?;
    anyhow::ensure!(
        trials_fingerprint(&twin, first, m.items as u64)? == m.fingerprint,
        "{}: is not the scenario the shards ran (it changed since, or --input names another)",
        source.display()
    );
    prepare_out(out, "--out")?;
    let mut spool = TrialSpool::create(Some(out))?;
    let mut planner = Tally::default();
    for f in found {
        for line in userfile::read_text(&f.dir.join("trials.jsonl"), 1 << 32)?.lines() {
            let v: serde_json::Value = serde_json::from_str(line).with_context(|| {
                format!(
                    "{}: a line is not JSON",
                    f.dir.join("trials.jsonl").display()
                )
            })?;
            let s = v["seed"]
                .as_u64()
                .with_context(|| format!("{}: a line has no seed", f.dir.display()))?;
            spool.push_line(s, line)?;
        }
        spool
            .tally
            .0
            .extend(Tally::read(&f.dir.join("figures.csv"))?.0);
        if f.dir.join("planner.csv").is_file() {
            planner.0.extend(Tally::read(&f.dir.join("planner.csv"))?.0);
        }
        for s in &f.manifest.done {
            let name = format!("seed-{s}");
            if f.dir.join(&name).is_dir() {
                shard::link_tree(&f.dir.join(&name), &out.join(&name))?;
            }
        }
    }
    anyhow::ensure!(
        spool.index.len() == m.items,
        "the shards' trials.jsonl hold {} trials, not {}",
        spool.index.len(),
        m.items
    );
    let seeds = [first, last];
    let mut set = spool.tally.set(&twin.scenario().name, seeds);
    set.planner = (!planner.0.is_empty()).then(|| planner.baseline(seeds));
    report_trials(&mut spool, &set, Some(out), json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_that_cannot_be_computed_say_so_and_no_zero_is_negative() {
        assert_eq!(num(f64::NAN, 2), "n/a");
        assert_eq!(num(f64::INFINITY, 0), "n/a");
        assert_eq!(num(-0.0, 2), "0.00");
        assert_eq!(num(-0.004, 2), "0.00");
        assert_eq!(num(-0.006, 2), "-0.01");
        assert_eq!(num(12.345, 1), "12.3");
    }

    #[test]
    fn json_loses_its_negative_zeros_and_nothing_else() {
        let v = serde_json::json!({"a": -0.0, "b": [-0.0, -0.05, 0.0, -1e-3], "s": "-0.0 stays", "c": -0});
        let text = clean_json(&v, false).unwrap();
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back["a"].to_string(), "0.0");
        assert_eq!(back["b"].to_string(), "[0.0,-0.05,0.0,-0.001]");
        assert_eq!(back["s"], "-0.0 stays");
        assert_eq!(
            without_negative_zero("[-0e0,\"\\\"-0\",-0]"),
            "[0.0,\"\\\"-0\",0.0]"
        );
    }
}
