//! Training curves in Rerun (`train --rerun/--rrd`): each seed's moving averages streamed as
//! its episodes end, on the `episode` timeline at `curves/<curve>/seed-<s>`, and the mean over
//! seeds at `curves/<curve>/mean` once they are all in.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, Result};

use marl::metrics::EpisodeRow;

use crate::policy_figures::{mean_std, smoothed, CURVES};
use crate::rerun_log::{local_url, RerunLogger, RerunSinks, DEFAULT_PORT};

/// A recording of training curves.
pub struct CurveLog {
    logger: RerunLogger,
    window: usize,
    /// Per seed, the last `window` episodes' curve values (for the live moving averages).
    recent: Mutex<HashMap<u64, VecDeque<[f64; CURVES.len()]>>>,
}

impl CurveLog {
    /// A recording to a viewer on this machine (`connect`) and/or a file; None when neither.
    pub fn open(connect: bool, rrd: Option<PathBuf>, window: usize) -> Result<Option<Self>> {
        if !connect && rrd.is_none() {
            return Ok(None);
        }
        let sinks = RerunSinks {
            connect: connect.then(|| local_url(DEFAULT_PORT)),
            spawn: false,
            rrd,
        };
        Ok(Some(Self {
            logger: RerunLogger::open(&sinks, "training curves")?,
            window: window.max(1),
            recent: Mutex::new(HashMap::new()),
        }))
    }

    /// One episode's row, as it ends: its seed's moving averages. Logging errors do not stop
    /// training; the flush at the end reports a broken sink.
    pub fn episode(&self, row: &EpisodeRow) {
        let values = CURVES.map(|c| (c.get)(row));
        let means = {
            let Ok(mut recent) = self.recent.lock() else {
                return;
            };
            let q = recent.entry(row.seed).or_default();
            q.push_back(values);
            if q.len() > self.window {
                q.pop_front();
            }
            let n = q.len() as f64;
            std::array::from_fn::<f64, { CURVES.len() }, _>(|k| {
                q.iter().map(|v| v[k]).sum::<f64>() / n
            })
        };
        let rec = self.logger.recording();
        rec.set_time_sequence("episode", row.episode as i64);
        for (c, m) in CURVES.iter().zip(means) {
            let _ = rec.log(
                format!("curves/{}/seed-{}", c.entity, row.seed),
                &rerun::Scalars::single(m),
            );
        }
    }

    /// The mean over seeds of each curve; with `per_seed`, each seed's curves too (when they
    /// were not streamed: curves drawn again from disk). Then flushes.
    pub fn finish(self, seeds: &[Vec<EpisodeRow>], per_seed: bool) -> Result<()> {
        let rec = self.logger.recording();
        for c in &CURVES {
            let curves = smoothed(seeds, c, self.window);
            if per_seed {
                for (rows, curve) in seeds.iter().zip(&curves) {
                    for (row, &v) in rows.iter().zip(curve) {
                        rec.set_time_sequence("episode", row.episode as i64);
                        rec.log(
                            format!("curves/{}/seed-{}", c.entity, row.seed),
                            &rerun::Scalars::single(v),
                        )?;
                    }
                }
            }
            for (i, (m, _)) in mean_std(&curves).iter().enumerate() {
                rec.set_time_sequence("episode", i as i64);
                rec.log(
                    format!("curves/{}/mean", c.entity),
                    &rerun::Scalars::single(*m),
                )?;
            }
        }
        rec.flush_blocking()
            .context("flushing the Rerun recording")?;
        Ok(())
    }
}
