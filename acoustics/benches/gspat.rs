//! GS-PAT solutions per second: 1, 8, 32 points on 64, 256, 512 transducers, one core and all
//! cores (rayon over a batch of independent solves), the f64 solver (`f64/…`) beside the f32
//! SIMD one (`f32/…`, the instruction set chosen at run time). Published: 17,000/s for 32 points
//! on 512 transducers on a GTX 1660 (Plasencia et al. 2020).
//!
//!     cargo bench -p acoustics --bench gspat
use acoustics::{gspat, Acoustic, Board, GsPat, GsPatF32, GsPatOptions};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

fn points(rng: &mut ChaCha8Rng, n: usize, z: (f64, f64)) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.random_range(-0.04..0.04),
                rng.random_range(-0.04..0.04),
                rng.random_range(z.0..z.1),
            ]
        })
        .collect()
}

fn boards() -> Vec<(Board, (f64, f64))> {
    vec![
        (Board::acoustobots_8x8(), (0.03, 0.10)),
        (Board::openmpd_16x16(), (0.03, 0.15)),
        (Board::openmpd_pair(0.2388), (0.06, 0.18)),
    ]
}

fn bench(c: &mut Criterion) {
    let m = Acoustic::default();
    let opts = GsPatOptions::default();
    let mut g = c.benchmark_group("gspat_one_core");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for (b, z) in boards() {
        for n in [1usize, 8, 32] {
            let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
            let pts = points(&mut rng, n, z);
            let t = vec![1000.0; n];
            let mut s = GsPat::new(&b, &m).unwrap();
            let mut s32 = GsPatF32::new(&b, &m).unwrap();
            let mut out = Vec::new();
            g.throughput(Throughput::Elements(1));
            let id = |p: &str| BenchmarkId::new(format!("{p}/M{}", b.len()), format!("N{n}"));
            g.bench_function(id("f64"), |bch| {
                bch.iter(|| {
                    s.solve_into(black_box(&pts), &t, &opts, &mut out).unwrap();
                    black_box(&out);
                })
            });
            g.bench_function(id("f32"), |bch| {
                bch.iter(|| {
                    s32.solve_into(black_box(&pts), &t, &opts, &mut out)
                        .unwrap();
                    black_box(&out);
                })
            });
            if n == 1 {
                // What the controller runs for its own trap: the one-point solution in closed form.
                g.bench_function(id("single_focus"), |bch| {
                    bch.iter(|| black_box(s.single_focus(black_box(pts[0])).unwrap()))
                });
            }
        }
    }
    g.finish();
    let mut g = c.benchmark_group("gspat_all_cores");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(10);
    let batch = 64;
    for (b, z) in boards() {
        for n in [1usize, 8, 32] {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + n as u64);
            let probs: Vec<gspat::Problem> = (0..batch)
                .map(|_| gspat::Problem {
                    points: points(&mut rng, n, z),
                    targets: vec![1000.0; n],
                })
                .collect();
            g.throughput(Throughput::Elements(batch as u64));
            let id = |p: &str| BenchmarkId::new(format!("{p}/M{}", b.len()), format!("N{n}"));
            let (s, s32) = (GsPat::new(&b, &m).unwrap(), GsPatF32::new(&b, &m).unwrap());
            g.bench_function(id("f64"), |bch| {
                bch.iter(|| black_box(gspat::solve_batch_with(&s, &probs, &opts).unwrap()))
            });
            g.bench_function(id("f32"), |bch| {
                bch.iter(|| black_box(gspat::solve_batch_with(&s32, &probs, &opts).unwrap()))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
