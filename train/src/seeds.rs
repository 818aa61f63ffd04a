//! Several seeds trained side by side: one libtorch thread each (libtorch's own pool only
//! fights itself on small networks), as many at once as there are cores, one progress bar.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use indicatif::{ProgressBar, ProgressStyle};

use crate::config::TrainFile;
use crate::trainer::SeedRun;
use crate::TrainError;
use marl::metrics::EpisodeRow;

/// Options of a multi-seed run.
#[derive(Debug, Clone)]
pub struct SeedsOptions {
    pub seeds: Vec<u64>,
    pub episodes: u64,
    pub resume: bool,
    pub jobs: usize,
    pub progress: bool,
}

/// What to do with each episode's row as it ends (from the seeds' threads).
pub type OnEpisode<'a> = &'a (dyn Fn(&EpisodeRow) + Sync);

/// Trains every seed into `out/seed-<s>/` and returns each seed's rows, in seed order;
/// `on_episode` sees every new row as it comes (live curves).
pub fn train_seeds(
    file: &TrainFile,
    out: &Path,
    opts: &SeedsOptions,
    on_episode: OnEpisode<'_>,
) -> Result<Vec<Vec<EpisodeRow>>, TrainError> {
    // libtorch takes its inter-op setting once per process.
    static THREADS: std::sync::Once = std::sync::Once::new();
    THREADS.call_once(|| {
        tch::set_num_threads(1);
        tch::set_num_interop_threads(1);
    });
    let map = Arc::new(file.grid_map()?);
    let total = opts.seeds.len() as u64 * opts.episodes;
    let bar = if opts.progress {
        ProgressBar::new(total).with_style(
            ProgressStyle::with_template(
                "{spinner} {bar:40} {pos}/{len} episodes, {per_sec}, ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        )
    } else {
        ProgressBar::hidden()
    };
    let next = AtomicU64::new(0);
    let results: Mutex<Vec<Option<Result<Vec<EpisodeRow>, TrainError>>>> =
        Mutex::new((0..opts.seeds.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..opts.jobs.clamp(1, opts.seeds.len().max(1)) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst) as usize;
                let Some(&seed) = opts.seeds.get(k) else {
                    break;
                };
                let r = train_one(file, map.clone(), seed, out, opts, &bar, on_episode);
                if let Ok(mut v) = results.lock() {
                    v[k] = Some(r);
                }
            });
        }
    });
    bar.finish_and_clear();
    let results = results
        .into_inner()
        .map_err(|_| TrainError::Io("a seed's thread panicked".into()))?;
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(TrainError::Io("a seed did not run".into()))))
        .collect()
}

fn train_one(
    file: &TrainFile,
    map: Arc<marl::GridMap>,
    seed: u64,
    out: &Path,
    opts: &SeedsOptions,
    bar: &ProgressBar,
    on_episode: OnEpisode<'_>,
) -> Result<Vec<EpisodeRow>, TrainError> {
    let dir = out.join(format!("seed-{seed}"));
    let mut run = SeedRun::start(file, map, seed, dir, opts.resume)?;
    bar.inc(run.episodes_done().min(opts.episodes));
    while run.episodes_done() < opts.episodes {
        let row = run.episode()?;
        on_episode(&row);
        bar.inc(1);
        if run.episodes_done() % file.checkpoint_every == 0 {
            run.save()?;
            bar.set_message(format!("seed {seed}: reward {:.1}", row.total_reward));
        }
    }
    run.save()?;
    Ok(run.rows)
}
