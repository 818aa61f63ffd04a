//! The learned policy's commands: `gridworld replay` (an episode replayed for checking against
//! another implementation), `train` (MADDPG over seeds; needs the `train` feature and
//! libtorch), and `eval` (the greedy policy over fixed seeds, with the trajectory figure).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};

use marl::actor::Actor;
use marl::evaluate::{greedy_episodes, summarise, EvalSummary};
use marl::gridworld::EnvConfig;
use marl::metrics::EpisodeRow;
use marl::replay::{MapSpec, Replay};

use crate::policy_figures;

#[derive(Debug, clap::Subcommand)]
pub enum GridworldCmd {
    /// Replay an episode from a JSON file of cells and actions; print every step's rewards,
    /// terminations, truncations and observations
    #[command(
        long_about = "Replay an episode of the grid world so that it can be checked against any other \
implementation. FILE is JSON: {\"map\": \"paper-40x40\" | \"uk\" | a path to a text map, \"goal\": [x, y], \
\"starts\": [[x, y], …], \"actions\": [[a_1, …, a_N], …]} with cells (x: column, y: row from the top) and \
actions 0–8 as docs/policy.md gives them. The episode runs with the paper's rewards and 100-step limit and \
must not end before the last joint action.\n\nExample:\n  acoustobots gridworld replay episode.json --json"
    )]
    Replay(ReplayArgs),
}

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    pub file: PathBuf,
    /// Print {"steps": [{"rewards", "terminated", "truncated", "observations"}, …]} instead of a table
    #[arg(long)]
    pub json: bool,
}

pub fn run_gridworld(cmd: &GridworldCmd) -> Result<()> {
    let GridworldCmd::Replay(a) = cmd;
    let (replay, map) = Replay::load(&a.file)?;
    let out = replay
        .run(map)
        .with_context(|| a.file.display().to_string())?;
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!("step  rewards                      terminated     truncated");
    for (t, s) in out.steps.iter().enumerate() {
        let r: Vec<String> = s.rewards.iter().map(|r| format!("{r:8.3}")).collect();
        println!(
            "{:>4}  {:<28} {:<14} {:?}",
            t + 1,
            r.join(" "),
            format!("{:?}", s.terminated),
            s.truncated
        );
    }
    Ok(())
}

/// `acoustobots train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// The training file (TOML): map, environment, MADDPG settings; docs/policy.md lists the keys
    pub file: PathBuf,
    /// Train seeds 0..N (default: the file's `seeds`)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: Option<u64>,
    /// Episodes per seed (default: the file's `episodes`)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub episodes: Option<u64>,
    /// Output folder: seed-<s>/{metrics.csv, actors.safetensors, checkpoint.*}, curves.png, summary.json
    #[arg(long, default_value = "out/train")]
    pub out: PathBuf,
    /// Go on from the checkpoints in --out (the same training file; --episodes may grow)
    #[arg(long)]
    pub resume: bool,
    /// Seeds trained at once (default: the cores)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub jobs: Option<u64>,
    /// Episodes in the curves' moving average
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub window: u64,
    /// Stream the curves to a Rerun viewer on this machine (port 9876)
    #[arg(long)]
    pub rerun: bool,
    /// Save the curves as a Rerun recording (.rrd)
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// No progress bar
    #[arg(short, long)]
    pub quiet: bool,
    /// Train nothing: draw the curves and the summary again from the seed-*/metrics.csv in
    /// --out (another --window, say); needs no libtorch
    #[arg(long)]
    pub plot_only: bool,
    #[command(flatten)]
    pub shard: crate::shard::ShardArgs,
}

/// Per seed, the mean over its last episodes (a tenth of the run, at most 1000), then the mean
/// and standard deviation of those across seeds: how the paper reports its 112.6 ± 8.3.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrainSummary {
    pub seeds: usize,
    pub episodes: usize,
    pub last_episodes: usize,
    pub reward_mean: f64,
    pub reward_std: f64,
    pub success_mean: f64,
    pub success_std: f64,
    pub steps_mean: f64,
    pub collisions_mean: f64,
    pub per_seed: Vec<[f64; 3]>,
}

pub fn summarise_training(seeds: &[Vec<EpisodeRow>]) -> TrainSummary {
    let episodes = seeds.iter().map(Vec::len).min().unwrap_or(0);
    let last = (episodes / 10).clamp(1, 1000).min(episodes.max(1));
    let tail = |rows: &[EpisodeRow], f: fn(&EpisodeRow) -> f64| {
        let t = &rows[rows.len().saturating_sub(last)..];
        t.iter().map(f).sum::<f64>() / t.len().max(1) as f64
    };
    let per_seed: Vec<[f64; 4]> = seeds
        .iter()
        .map(|r| {
            [
                tail(r, |x| x.total_reward as f64),
                tail(r, |x| x.success as f64),
                tail(r, |x| x.steps as f64),
                tail(r, |x| x.collisions as f64),
            ]
        })
        .collect();
    // Across seeds: each seed's figure is one "curve" of one point.
    let stat = |k: usize| {
        let points: Vec<Vec<f64>> = per_seed.iter().map(|s| vec![s[k]]).collect();
        policy_figures::mean_std(&points)
            .first()
            .copied()
            .unwrap_or((0.0, 0.0))
    };
    let ((reward_mean, reward_std), (success_mean, success_std)) = (stat(0), stat(1));
    TrainSummary {
        seeds: seeds.len(),
        episodes,
        last_episodes: last,
        reward_mean,
        reward_std,
        success_mean,
        success_std,
        steps_mean: stat(2).0,
        collisions_mean: stat(3).0,
        per_seed: per_seed.iter().map(|s| [s[0], s[1], s[2]]).collect(),
    }
}

/// `train`: the curves again from disk with --plot-only, else training.
pub fn run_train(a: &TrainArgs) -> Result<()> {
    if a.plot_only {
        let rows = read_seed_rows(&a.out)?;
        let curves = open_curves(a)?;
        finish_training(&a.out, a.window, &rows, None)?;
        return finish_curves(curves, &rows, false);
    }
    train_and_plot(a)
}

/// SHA-256 of what decides a training: the training file's bytes, the seeds and the episodes.
pub fn training_fingerprint(file: &Path, seeds: u64, episodes: u64) -> Result<String> {
    let text = userfile::read_text(file, 16 << 20)?;
    let counts = format!("{seeds}|{episodes}");
    Ok(crate::shard::fingerprint([
        text.as_bytes(),
        counts.as_bytes(),
    ]))
}

/// `merge` of `train` shards (their inputs already checked alike): every seed's folder in
/// `out`, then the curves and summary as one machine would have drawn them.
pub fn merge_training(found: &[crate::shard::Found], out: &Path, window: u64) -> Result<()> {
    let m = &found[0].manifest;
    let seeds = crate::shard::done_items(found);
    anyhow::ensure!(
        seeds.len() == m.items && seeds.iter().enumerate().all(|(k, &s)| s == k as u64),
        "the shards trained seeds {seeds:?} between them, not 0..{}",
        m.items
    );
    super::run_cmd::prepare_out(out, "--out")?;
    for f in found {
        for s in &f.manifest.done {
            let name = format!("seed-{s}");
            crate::shard::link_tree(&f.dir.join(&name), &out.join(&name))?;
        }
    }
    let rows = read_seed_rows(out)?;
    let wall = found
        .iter()
        .map(|f| f.manifest.wall_seconds)
        .fold(0.0, f64::max);
    finish_training(out, window, &rows, Some(wall))
}

/// Every seed-<s>/metrics.csv under `out`, in seed order.
fn read_seed_rows(out: &Path) -> Result<Vec<Vec<EpisodeRow>>> {
    let mut seeds: Vec<(u64, PathBuf)> = std::fs::read_dir(out)
        .with_context(|| format!("reading {}", out.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let s = name.strip_prefix("seed-")?.parse().ok()?;
            Some((s, e.path().join("metrics.csv")))
        })
        .filter(|(_, p)| p.is_file())
        .collect();
    seeds.sort();
    anyhow::ensure!(
        !seeds.is_empty(),
        "{}: no seed-<s>/metrics.csv to plot",
        out.display()
    );
    seeds
        .iter()
        .map(|(_, p)| Ok(marl::metrics::read_rows(p)?))
        .collect()
}

#[cfg(feature = "train")]
fn train_and_plot(a: &TrainArgs) -> Result<()> {
    use train::config::TrainFile;
    use train::seeds::{train_seeds, SeedsOptions};
    let file = TrainFile::load(&a.file)?;
    let seeds = a.seeds.unwrap_or(file.seeds);
    let episodes = a.episodes.unwrap_or(file.episodes);
    let shard = a.shard.resolve()?;
    if shard.is_some() && (a.rerun || a.rrd.is_some()) {
        anyhow::bail!("a shard of training streams no curves (--rerun, --rrd): merge the shards, then `train --plot-only --rrd F`");
    }
    let out = match &shard {
        Some(r) => super::shard_dir(Some(&a.out), r, &a.file)?,
        None => a.out.clone(),
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let jobs = a
        .jobs
        .map(|j| j as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = SeedsOptions {
        seeds: (0..seeds)
            .filter(|&k| shard.as_ref().is_none_or(|r| r.shard.owns(k as usize)))
            .collect(),
        episodes,
        resume: a.resume,
        jobs,
        progress: !a.quiet,
    };
    let curves = open_curves(a)?;
    let live = |row: &EpisodeRow| {
        if let Some(c) = &curves {
            c.episode(row);
        }
    };
    let start = std::time::Instant::now();
    if let Some(r) = &shard {
        println!(
            "shard {} ({}): seeds {:?} of 0..{seeds} into {}",
            r.shard,
            r.from,
            opts.seeds,
            out.display()
        );
    }
    let rows = train_seeds(&file, &out, &opts, &live)?;
    let wall = start.elapsed().as_secs_f64();
    if let Some(r) = &shard {
        let print = training_fingerprint(&a.file, seeds, episodes)?;
        let kind = crate::shard::Kind::Train;
        let mut m = crate::shard::Manifest::new(kind, &a.file, Vec::new(), print, r.shard);
        m.items = seeds as usize;
        m.done = opts.seeds.clone();
        m.wall_seconds = wall;
        m.write(&out)?;
        println!(
            "  {wall:.0} s; when every shard is done: acoustobots merge {}",
            a.out.display()
        );
        return Ok(());
    }
    finish_training(&a.out, a.window, &rows, Some(wall))?;
    finish_curves(curves, &rows, true)
}

#[cfg(not(feature = "train"))]
fn train_and_plot(_: &TrainArgs) -> Result<()> {
    anyhow::bail!(
        "this acoustobots was built without training, which needs libtorch: run \
         scripts/setup-libtorch.sh, then `cargo run --release -p sim --features train -- train FILE` \
         (README, \"The learned policy\")"
    )
}

/// Curves, summary and Rerun after training (`wall_s`), or from metrics already on disk.
pub fn finish_training(
    out: &Path,
    window: u64,
    rows: &[Vec<EpisodeRow>],
    wall_s: Option<f64>,
) -> Result<()> {
    let window = window as usize;
    // Redrawn from disk, the summary keeps the training's own time.
    let wall_s = wall_s.or_else(|| recorded_wall(out));
    let png = out.join("curves.png");
    policy_figures::learning_curves(&png, rows, window)?;
    let s = summarise_training(rows);
    let json = serde_json::json!({"summary": &s, "wall_seconds": wall_s});
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&json)?,
    )
    .with_context(|| format!("writing {}", out.join("summary.json").display()))?;
    let took = wall_s.map_or(String::new(), |w| format!(" in {w:.0} s"));
    println!(
        "{} seeds × {} episodes{took}; over each seed's last {} episodes: total reward {:.1} ± {:.1}, \
         success {:.0} % ± {:.0} %, {:.1} steps, {:.3} collisions",
        s.seeds,
        s.episodes,
        s.last_episodes,
        s.reward_mean,
        s.reward_std,
        100.0 * s.success_mean,
        100.0 * s.success_std,
        s.steps_mean,
        s.collisions_mean
    );
    println!(
        "wrote {} and {}",
        png.display(),
        out.join("summary.json").display()
    );
    Ok(())
}

/// `wall_seconds` of an earlier summary.json in `out`.
fn recorded_wall(out: &Path) -> Option<f64> {
    let text = userfile::read_text(&out.join("summary.json"), 1 << 20).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["wall_seconds"].as_f64()
}

/// The Rerun recording of the curves, when --rerun or --rrd asks for one.
#[cfg(feature = "rerun")]
type Curves = crate::policy_rerun::CurveLog;
#[cfg(feature = "rerun")]
fn open_curves(a: &TrainArgs) -> Result<Option<Curves>> {
    Curves::open(a.rerun, a.rrd.clone(), a.window as usize)
}
#[cfg(feature = "rerun")]
fn finish_curves(c: Option<Curves>, rows: &[Vec<EpisodeRow>], streamed: bool) -> Result<()> {
    c.map_or(Ok(()), |c| c.finish(rows, !streamed))
}

/// Without Rerun: asking for it is an error, and there is nothing to log.
#[cfg(not(feature = "rerun"))]
enum Curves {}
#[cfg(not(feature = "rerun"))]
impl Curves {
    #[allow(dead_code)] // called only with the trainer
    fn episode(&self, _: &EpisodeRow) {
        match *self {}
    }
}
#[cfg(not(feature = "rerun"))]
fn open_curves(a: &TrainArgs) -> Result<Option<Curves>> {
    anyhow::ensure!(
        !a.rerun && a.rrd.is_none(),
        "built without Rerun (the `rerun` feature)"
    );
    Ok(None)
}
#[cfg(not(feature = "rerun"))]
fn finish_curves(_: Option<Curves>, _: &[Vec<EpisodeRow>], _: bool) -> Result<()> {
    Ok(())
}

/// `acoustobots eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The actors: an actors.safetensors (or checkpoint.safetensors) that `train` wrote
    pub weights: PathBuf,
    /// The map: paper-40x40, uk, or a text map (then --candidates names its spawn cells)
    #[arg(long, default_value = "paper-40x40")]
    pub map: String,
    /// Spawn candidates of a text map, as x,y;x,y;…
    #[arg(long)]
    pub candidates: Option<String>,
    /// Greedy episodes
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub episodes: u64,
    /// Episode k is reset with seed first-seed + k (training seeds its episodes otherwise)
    #[arg(long, default_value_t = 1_000_000)]
    pub first_seed: u64,
    /// Output folder: eval.json and trajectories.png
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Episodes drawn in the trajectory figure
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=20))]
    pub figure_episodes: u64,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
}

pub fn run_eval(a: &EvalArgs) -> Result<()> {
    let spec = MapSpec::from(a.map.clone());
    let mut map = spec.load(Path::new("."))?;
    if let Some(c) = &a.candidates {
        map = map.with_candidates(parse_cells(c)?)?;
    }
    let cfg = EnvConfig::default();
    let mut actors = (0..cfg.agents)
        .map(|i| Actor::load(&a.weights, i))
        .collect::<Result<Vec<_>, _>>()?;
    let map = Arc::new(map);
    let eps = greedy_episodes(
        map.clone(),
        cfg,
        &mut actors,
        a.first_seed,
        a.episodes as usize,
    )?;
    let s = summarise(&eps);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print_eval(&s);
    }
    if let Some(out) = &a.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let json = serde_json::json!({"summary": s, "episodes": eps});
        std::fs::write(out.join("eval.json"), serde_json::to_string(&json)?)?;
        let shown = &eps[..eps.len().min(a.figure_episodes as usize)];
        policy_figures::trajectories(&out.join("trajectories.png"), &map, shown, 20)?;
        // With --json, standard output holds the JSON alone.
        if !a.json {
            println!("wrote {}/eval.json and trajectories.png", out.display());
        }
    }
    Ok(())
}

fn print_eval(s: &EvalSummary) {
    println!(
        "{} greedy episodes: success {:.1} %, total reward {:.1} ± {:.1}, {:.1} steps, {:.3} collisions an episode",
        s.episodes,
        100.0 * s.success_rate,
        s.mean_reward,
        s.std_reward,
        s.mean_steps,
        s.mean_collisions
    );
}

fn parse_cells(s: &str) -> Result<Vec<[i32; 2]>> {
    s.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (x, y) = p
                .split_once(',')
                .with_context(|| format!("--candidates: `{p}` is not x,y"))?;
            Ok([x.trim().parse()?, y.trim().parse()?])
        })
        .collect()
}
