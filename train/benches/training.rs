//! Training speed: episodes of MADDPG per second on one core (one libtorch thread), on the
//! paper's map with its settings, measured on a learner that has started updating (the first
//! 200 episodes are played before timing): `cargo bench -p train --bench training`.
//! Episodes shorten as the policy learns, so this is the early, slowest figure; the whole run's
//! is `acoustobots train training/paper-40x40.toml`'s wall time.

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use train::config::TrainFile;
use train::trainer::SeedRun;

const EPISODES: u64 = 50;

fn training(c: &mut Criterion) {
    tch::set_num_threads(1);
    let file = TrainFile::default();
    let map = Arc::new(file.grid_map().unwrap());
    let dir = std::env::temp_dir().join(format!("acoustobots-bench-train-{}", std::process::id()));
    let mut run = SeedRun::start(&file, map, 0, dir, false).unwrap();
    for _ in 0..200 {
        run.episode().unwrap();
    }
    let mut g = c.benchmark_group("training");
    g.sample_size(10);
    g.throughput(Throughput::Elements(EPISODES));
    g.bench_function("episodes, paper map, one thread", |b| {
        b.iter(|| {
            for _ in 0..EPISODES {
                run.episode().unwrap();
            }
        })
    });
    g.finish();
}

criterion_group!(benches, training);
criterion_main!(benches);
