//! GS-PAT solutions per second, ours (`acoustics::GsPat`, one core; `gspat::solve_batch`, all
//! cores) beside autd3-gain-holo 38.1.0's `GSPAT` (one core), on the same points, transducers,
//! iteration count and amplitude rule, with the accuracy of each solution under our field model.
//! Published GS-PAT: 17,000/s for 32 points on 512 transducers (GTX 1660, Plasencia et al. 2020).
//!
//!     cargo bench -p gspat-compare
//!
//! See `src/lib.rs` for the common model and what still differs between the two.
use std::collections::HashMap;
use std::hint::black_box;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use acoustics::gspat;
use autd3_core::environment::Environment;
use criterion::{BenchmarkId, Criterion, Throughput};
use gspat_compare::*;

const POINTS: [usize; 3] = [1, 8, 32];
const BATCH: usize = 64;
const SAMPLES_ONE: usize = 20;
const SAMPLES_ALL: usize = 10;
const PUBLISHED_GPU: f64 = 17_000.0;

/// (iterations, elapsed) of every call criterion made, per benchmark id.
static TIMES: Mutex<Option<HashMap<String, Vec<(u64, Duration)>>>> = Mutex::new(None);

fn record(id: &str, iters: u64, d: Duration) {
    let mut g = TIMES.lock().unwrap();
    g.get_or_insert_with(HashMap::new)
        .entry(id.to_string())
        .or_default()
        .push((iters, d));
}

/// Median seconds per iteration over the last `samples` calls (criterion's measurement samples;
/// the calls before them are its warm-up).
fn median_secs(id: &str, samples: usize) -> Option<f64> {
    let g = TIMES.lock().unwrap();
    let v = g.as_ref()?.get(id)?;
    let tail = &v[v.len().saturating_sub(samples)..];
    let mut per: Vec<f64> = tail
        .iter()
        .filter(|(i, _)| *i > 0)
        .map(|(i, d)| d.as_secs_f64() / *i as f64)
        .collect();
    if per.is_empty() {
        return None;
    }
    per.sort_by(f64::total_cmp);
    Some(per[per.len() / 2])
}

fn seed(ci: usize, n: usize) -> u64 {
    1000 * ci as u64 + n as u64
}

fn id(lib: &str, m: usize, n: usize) -> String {
    format!("{lib}/M{m}/N{n}")
}

/// Benchmarks `f` (which solves `per` problems) as `lib/M{m}/N{n}`, recording its times.
fn timed(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    lib: &str,
    m: usize,
    n: usize,
    per: u64,
    mut f: impl FnMut(),
) {
    let key = id(lib, m, n);
    g.bench_function(
        BenchmarkId::new(format!("{lib}/M{m}"), format!("N{n}")),
        |b| {
            b.iter_custom(|iters| {
                let t0 = Instant::now();
                for _ in 0..iters {
                    f();
                }
                let d = t0.elapsed();
                record(&key, iters * per, d);
                d
            })
        },
    );
}

fn bench(c: &mut Criterion) {
    let model = common_model();
    let env = Environment::new();
    let targets_of = |n: usize| vec![TARGET_PA; n];

    let mut g = c.benchmark_group("one_core");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(SAMPLES_ONE)
        .throughput(Throughput::Elements(1));
    for (ci, case) in cases().iter().enumerate() {
        let m = case.board.len();
        let geometry = autd3_geometry(&case.board);
        for n in POINTS {
            let pts = points(case, n, seed(ci, n));
            let t = targets_of(n);
            let opts = our_options();
            let mut out = Vec::new();
            let mut f64_solver = acoustics::GsPat::new(&case.board, &model).unwrap();
            let mut f32_solver = acoustics::GsPatF32::new(&case.board, &model).unwrap();
            timed(&mut g, "ours", m, n, 1, || {
                f64_solver
                    .solve_into(black_box(&pts), &t, &opts, &mut out)
                    .unwrap();
                black_box(&out);
            });
            timed(&mut g, "ours_f32", m, n, 1, || {
                f32_solver
                    .solve_into(black_box(&pts), &t, &opts, &mut out)
                    .unwrap();
                black_box(&out);
            });
            let foci = autd3_foci(&pts, TARGET_PA);
            let option = autd3_options();
            let mut drives = Vec::new();
            let key = id("autd3", m, n);
            g.bench_function(
                BenchmarkId::new(format!("autd3/M{m}"), format!("N{n}")),
                |b| {
                    b.iter_custom(|iters| {
                        let t0 = Instant::now();
                        for _ in 0..iters {
                            autd3_solve(
                                &geometry,
                                &env,
                                black_box(foci.clone()),
                                option,
                                &mut drives,
                            );
                            black_box(&drives);
                        }
                        let d = t0.elapsed();
                        record(&key, iters, d);
                        d
                    })
                },
            );
        }
    }
    g.finish();

    let mut g = c.benchmark_group("all_cores");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(SAMPLES_ALL)
        .throughput(Throughput::Elements(BATCH as u64));
    for (ci, case) in cases().iter().enumerate() {
        let m = case.board.len();
        for n in POINTS {
            let pr = gspat::Problem {
                points: points(case, n, seed(ci, n)),
                targets: targets_of(n),
            };
            let probs = vec![pr; BATCH];
            let opts = our_options();
            let f64_solver = acoustics::GsPat::new(&case.board, &model).unwrap();
            let f32_solver = acoustics::GsPatF32::new(&case.board, &model).unwrap();
            timed(&mut g, "ours_all", m, n, BATCH as u64, || {
                black_box(gspat::solve_batch_with(&f64_solver, black_box(&probs), &opts).unwrap());
            });
            timed(&mut g, "ours_f32_all", m, n, BATCH as u64, || {
                black_box(gspat::solve_batch_with(&f32_solver, black_box(&probs), &opts).unwrap());
            });
        }
    }
    g.finish();
}

/// Accuracy of one solve of each library, |p|/target under our piston model (and D = 1).
fn quality() -> HashMap<(usize, usize), [Quality; 6]> {
    let piston = common_model();
    let sphere = sphere_model();
    let env = Environment::new();
    let mut q = HashMap::new();
    println!("\n|p|/target at the points, mean (min–max), target {TARGET_PA} Pa, {ITERATIONS} iterations");
    println!(
        "{:<22} {:>3}  {:<22} {:<22} {:<22} | D = 1: {:<22} {:<22}",
        "transducers", "N", "ours", "ours 8-bit", "autd3", "ours (D = 1)", "autd3"
    );
    for (ci, case) in cases().iter().enumerate() {
        let b = &case.board;
        let geometry = autd3_geometry(b);
        for n in POINTS {
            let pts = points(case, n, seed(ci, n));
            let ours = ours_solve(b, &piston, &pts);
            let ours_s = ours_solve(b, &sphere, &pts);
            let mut d = Vec::new();
            autd3_solve(
                &geometry,
                &env,
                autd3_foci(&pts, TARGET_PA),
                autd3_options(),
                &mut d,
            );
            let autd = drives_to_activations(&d);
            let r = [
                Quality::of(&ratios(b, &piston, &ours, &pts, TARGET_PA)),
                Quality::of(&ratios(b, &piston, &quantise_8bit(&ours), &pts, TARGET_PA)),
                Quality::of(&ratios(b, &piston, &autd, &pts, TARGET_PA)),
                Quality::of(&ratios(b, &sphere, &ours_s, &pts, TARGET_PA)),
                Quality::of(&ratios(b, &sphere, &autd, &pts, TARGET_PA)),
                Quality::of(&ratios(
                    b,
                    &piston,
                    &ours_solve_f32(b, &piston, &pts),
                    &pts,
                    TARGET_PA,
                )),
            ];
            println!(
                "{:<22} {:>3}  {:<22} {:<22} {:<22} |        {:<22} {:<22}",
                case.label,
                n,
                r[0].to_string(),
                r[1].to_string(),
                r[2].to_string(),
                r[3].to_string(),
                r[4].to_string()
            );
            q.insert((b.len(), n), r);
        }
    }
    q
}

fn fmt_rate(r: Option<f64>) -> String {
    match r {
        Some(v) if v >= 1e5 => format!("{:.0} k", v / 1e3),
        Some(v) if v >= 1e3 => format!("{:.1} k", v / 1e3),
        Some(v) => format!("{v:.0}"),
        None => "—".into(),
    }
}

fn summary(q: &HashMap<(usize, usize), [Quality; 6]>) {
    println!(
        "\nGS-PAT solutions/s (median of criterion's samples; all cores = rayon, {} threads, batch {BATCH}); \
         published: {PUBLISHED_GPU:.0}/s for 32 points on 512 transducers (GPU)",
        rayon::current_num_threads()
    );
    println!("| transducers | points | ours f64 1 core | ours f32 1 core | ours f64 all cores | ours f32 all cores | autd3 1 core | f32/f64 (1 core) | ours f32/autd3 (1 core) | |p|/target ours f64 | ours f32 | autd3 |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for case in cases() {
        let m = case.board.len();
        for n in POINTS {
            let rate = |lib: &str, s: usize| median_secs(&id(lib, m, n), s).map(|t| 1.0 / t);
            let ours = rate("ours", SAMPLES_ONE);
            let fast = rate("ours_f32", SAMPLES_ONE);
            let all = rate("ours_all", SAMPLES_ALL);
            let fast_all = rate("ours_f32_all", SAMPLES_ALL);
            let autd = rate("autd3", SAMPLES_ONE);
            let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
                (Some(a), Some(b)) => format!("{:.2}×", a / b),
                _ => "—".into(),
            };
            let r = &q[&(m, n)];
            println!(
                "| {} | {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                case.label,
                fmt_rate(ours),
                fmt_rate(fast),
                fmt_rate(all),
                fmt_rate(fast_all),
                fmt_rate(autd),
                ratio(fast, ours),
                ratio(fast, autd),
                r[0],
                r[5],
                r[2]
            );
        }
    }
    println!(
        "(ours f32 runs the {} code, chosen at run time)",
        acoustics::Isa::detect().name()
    );
}

fn main() {
    let m = common_model();
    println!(
        "common model: {} kHz, c0 {} m/s, P_ref {:.4} Pa·m (autd3's T4010A1), piston a {} mm (autd3: D = 1)",
        m.transducer.frequency / 1e3,
        m.medium.sound_speed,
        m.transducer.p_ref,
        m.transducer.piston_radius * 1e3
    );
    let q = quality();
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
    summary(&q);
}
