//! Grid-world speed: joint steps per second on one core, one environment and a batch of 64,
//! with random actions drawn beforehand, on the paper's 40×40 map:
//! `cargo bench -p marl --bench gridworld`. The independent Python implementation of the same
//! rules runs beside it with `python3 tests/reference/gridworld.py bench 200000`.

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use marl::gridworld::{Batch, EnvConfig, GridWorld};
use marl::GridMap;

const STEPS: usize = 10_000;

fn actions(n: usize) -> Vec<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..n).map(|_| rng.random_range(0..9)).collect()
}

fn gridworld(c: &mut Criterion) {
    let map = Arc::new(GridMap::paper());
    let mut g = c.benchmark_group("gridworld");
    g.throughput(Throughput::Elements(STEPS as u64));
    let acts = actions(2 * STEPS);
    g.bench_function("one environment, joint steps", |b| {
        let mut env = GridWorld::new(map.clone(), EnvConfig::default()).unwrap();
        env.reset(Some(0)).unwrap();
        b.iter(|| {
            for a in acts.chunks(2) {
                if env.step(a).unwrap().finished() {
                    env.reset(None).unwrap();
                }
            }
        })
    });
    let envs = 64;
    let acts = actions(2 * envs * (STEPS / envs));
    g.bench_function("batch of 64, joint steps", |b| {
        let mut batch = Batch::new(map.clone(), EnvConfig::default(), envs, 0).unwrap();
        b.iter(|| {
            for a in acts.chunks(2 * envs) {
                batch.step(a).unwrap();
            }
        })
    });
    g.finish();
}

criterion_group!(benches, gridworld);
criterion_main!(benches);
