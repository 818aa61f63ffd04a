//! A shard's cell results written exactly (every float as the shortest text that reads back to
//! the same bits), so that the merged sweep ranks, plots and rounds them exactly as one machine
//! would have: results.csv in a shard's folder.

use super::{Cell, CellResult};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One row of results.csv: a [`CellResult`] flattened (`at` as `;`-joined value indices).
#[derive(Debug, Serialize, Deserialize)]
struct Row {
    cell: usize,
    at: String,
    seed: u64,
    survived: bool,
    not_holdable: bool,
    time_to_drop: Option<f64>,
    drop_cause: String,
    max_dev_trap: f64,
    max_dev_target: f64,
    mean_err: f64,
    min_margin: f64,
    max_speed: f64,
    max_acc: f64,
    max_turn: f64,
    collisions: u32,
    interventions: u32,
    sim_time: f64,
}

impl From<&CellResult> for Row {
    fn from(r: &CellResult) -> Self {
        let at: Vec<String> = r.cell.at.iter().map(usize::to_string).collect();
        Row {
            cell: r.cell.index,
            at: at.join(";"),
            seed: r.cell.seed,
            survived: r.survived,
            not_holdable: r.not_holdable,
            time_to_drop: r.time_to_drop,
            drop_cause: r.drop_cause.clone(),
            max_dev_trap: r.max_dev_trap,
            max_dev_target: r.max_dev_target,
            mean_err: r.mean_err,
            min_margin: r.min_margin,
            max_speed: r.max_speed,
            max_acc: r.max_acc,
            max_turn: r.max_turn,
            collisions: r.collisions,
            interventions: r.interventions,
            sim_time: r.sim_time,
        }
    }
}

impl Row {
    fn into_result(self) -> Result<CellResult, String> {
        let at = if self.at.is_empty() {
            Vec::new()
        } else {
            let parts = self.at.split(';').map(str::parse::<usize>);
            parts
                .collect::<Result<_, _>>()
                .map_err(|e| format!("`at` {}: {e}", self.at))?
        };
        Ok(CellResult {
            cell: Cell {
                index: self.cell,
                at,
                seed: self.seed,
            },
            survived: self.survived,
            not_holdable: self.not_holdable,
            time_to_drop: self.time_to_drop,
            drop_cause: self.drop_cause,
            max_dev_trap: self.max_dev_trap,
            max_dev_target: self.max_dev_target,
            mean_err: self.mean_err,
            min_margin: self.min_margin,
            max_speed: self.max_speed,
            max_acc: self.max_acc,
            max_turn: self.max_turn,
            collisions: self.collisions,
            interventions: self.interventions,
            sim_time: self.sim_time,
        })
    }
}

/// Writes `results` to `path`.
pub fn write(path: &Path, results: &[CellResult]) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    for r in results {
        w.serialize(Row::from(r))?;
    }
    w.flush()?;
    Ok(())
}

/// Reads results.csv back; an error names the file and the record.
pub fn read(path: &Path) -> Result<Vec<CellResult>, String> {
    let mut rd = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    rd.deserialize::<Row>()
        .enumerate()
        .map(|(k, row)| {
            let at = |e: String| format!("{}: record {}: {e}", path.display(), k + 1);
            row.map_err(|e| at(e.to_string()))?
                .into_result()
                .map_err(at)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn every_float_reads_back_to_the_same_bits() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut any = || loop {
            let x = f64::from_bits(rng.random::<u64>());
            if !x.is_nan() {
                break x;
            }
        };
        let results: Vec<CellResult> = (0..200)
            .map(|k| CellResult {
                cell: Cell {
                    index: k,
                    at: vec![k % 3, k % 5],
                    seed: u64::MAX - k as u64,
                },
                survived: k % 2 == 0,
                not_holdable: k % 7 == 0,
                time_to_drop: (k % 3 == 0).then(&mut any),
                drop_cause: if k % 4 == 0 {
                    "Lateral, \"quoted\"".into()
                } else {
                    String::new()
                },
                max_dev_trap: any(),
                max_dev_target: any(),
                mean_err: any(),
                min_margin: if k % 5 == 0 { f64::NAN } else { any() },
                max_speed: any(),
                max_acc: 1e-310,
                max_turn: -0.0,
                collisions: k as u32,
                interventions: u32::MAX,
                sim_time: any(),
            })
            .collect();
        let dir = std::env::temp_dir().join(format!("acoustobots-exact-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("results.csv");
        write(&path, &results).unwrap();
        let back = read(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        let bits = |r: &CellResult| {
            let f = [
                r.max_dev_trap,
                r.max_dev_target,
                r.mean_err,
                r.min_margin,
                r.max_speed,
                r.max_acc,
                r.max_turn,
                r.sim_time,
            ];
            (
                f.map(f64::to_bits),
                r.time_to_drop.map(f64::to_bits),
                r.cell.clone(),
                r.drop_cause.clone(),
                r.survived,
                r.not_holdable,
                r.collisions,
                r.interventions,
            )
        };
        assert_eq!(back.len(), results.len());
        for (a, b) in results.iter().zip(&back) {
            // NaN reads back as NaN (its payload aside).
            if a.min_margin.is_nan() {
                assert!(b.min_margin.is_nan());
                let (mut a, mut b) = (a.clone(), b.clone());
                a.min_margin = 0.0;
                b.min_margin = 0.0;
                assert_eq!(bits(&a), bits(&b));
            } else {
                assert_eq!(bits(a), bits(b));
            }
        }
    }
}
