//! Stress-sweep throughput, one core against all cores:
//! `cargo bench -p sim --no-default-features --bench stress`. The sweep is
//! scenarios/stress/collision-speed.toml (16 cells: 4 speeds × 4 heights, 6 s each, a bumper
//! stop into the coast); each iteration runs every cell in a rayon pool of the given size (the
//! trap planners are memoised per process, so after the first iteration a cell is its
//! simulation only). Prints cells per second (median of five sweeps) and the speed-up.

use criterion::{criterion_group, criterion_main, Criterion};
use sim::stress::Sweep;
use std::path::Path;
use std::time::Instant;

fn stress(c: &mut Criterion) {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/stress/collision-speed.toml");
    let sweep = Sweep::load(&file).expect("the shipped sweep loads");
    let cells = sweep.cells().len();
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut group = c.benchmark_group("stress");
    group.sample_size(10);
    let mut rates = Vec::new();
    for threads in [1, all] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        // Warm the planners and each thread's allocator arena (the first sweeps on a new pool
        // run slower), then the median of five timed sweeps for the headline figure (one sweep
        // alone swings by a third on a shared two-core host).
        for _ in 0..3 {
            pool.install(|| sweep.run(|_| {})).expect("the sweep runs");
        }
        let mut times: Vec<f64> = (0..5)
            .map(|_| {
                let t0 = Instant::now();
                pool.install(|| sweep.run(|_| {})).expect("the sweep runs");
                t0.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        let rate = cells as f64 / times[2];
        println!("{cells} cells on {threads} thread(s): {rate:.1} cells/s (median of 5 sweeps)");
        rates.push(rate);
        group.bench_function(format!("collision-speed, {threads} thread(s)"), |b| {
            b.iter(|| pool.install(|| sweep.run(|_| {})).map(|r| r.len()))
        });
    }
    if let [one, many] = rates[..] {
        println!("speed-up on {all} threads: {:.2}×", many / one);
    }
    group.finish();
}

criterion_group!(benches, stress);
criterion_main!(benches);
