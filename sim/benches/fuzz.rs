//! The scenario and sweep fuzzer at scale, a benchmark-style command rather than a test:
//! `cargo bench -p sim --no-default-features --bench fuzz` runs 10⁵ cases (FUZZ_CASES to
//! change it), split evenly over the five kinds of case of tests/scenario_fuzz.rs and over
//! the machine's cores, each part from its own fixed seed. It prints, per kind, how far the
//! cases got (refused, planned, ran…), the cases per second, and the number of panics, which
//! must be 0, and any case that runs past a minute, a hang: it prints the case and exits with
//! status 1 for either.

#[path = "../../tests/fuzz/cases.rs"]
mod cases;

use cases::*;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One kind of case: a name, its strategy and whether its cases are sweep files.
type Kind = (&'static str, fn() -> BoxedStrategy<String>, bool);

const KINDS: [Kind; 5] = [
    ("mutated scenarios", || mutated_scenarios().boxed(), false),
    ("extreme numbers", || extreme_numbers().boxed(), false),
    ("inserted lines", || inserted_lines().boxed(), false),
    (
        "every key at extremes",
        || every_key_extremes().boxed(),
        false,
    ),
    ("mutated sweeps", || mutated_sweeps().boxed(), true),
];

/// A case running longer than this is a hang: the bench prints it and fails.
const HANG: Duration = Duration::from_secs(60);

/// The case a thread is on, and since when.
type Current = Mutex<(Instant, String)>;

/// Runs `n` cases of `kind` from `seed`; returns the stages reached and the panics.
fn run(
    kind: &Kind,
    n: usize,
    seed: u64,
    current: &Current,
) -> (BTreeMap<&'static str, usize>, usize) {
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &bytes);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    let strategy = (kind.1)();
    let mut stages = BTreeMap::new();
    let mut panics = 0;
    for _ in 0..n {
        let text = strategy.new_tree(&mut runner).expect("a case").current();
        if let Ok(mut c) = current.lock() {
            *c = (Instant::now(), text.clone());
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            if kind.2 {
                exercise_sweep(&text)
            } else {
                exercise(&text)
            }
        }));
        match outcome {
            Ok(stage) => *stages.entry(stage).or_insert(0) += 1,
            Err(_) => {
                eprintln!("panic on this case:\n{text}\n");
                panics += 1;
            }
        }
    }
    (stages, panics)
}

/// Exits with the case's text if a thread has been on one case for longer than [`HANG`].
fn watchdog(currents: &[Current], done: &std::sync::atomic::AtomicBool) {
    while !done.load(std::sync::atomic::Ordering::Relaxed) {
        for c in currents {
            if let Ok(c) = c.lock() {
                if c.0.elapsed() > HANG {
                    eprintln!("hang: a case ran past {HANG:?}:\n{}", c.1);
                    std::process::exit(1);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn main() {
    // Trap plans of the mutated boards go to a folder of the run's own, not the user's cache.
    let cache = std::env::temp_dir().join(format!("acoustobots-fuzz-cache-{}", std::process::id()));
    std::env::set_var("ACOUSTOBOTS_CACHE", &cache);
    let total: usize = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per_part = total.div_ceil(KINDS.len() * threads);
    println!(
        "{total} cases: {} kinds × {threads} threads × {per_part}",
        KINDS.len()
    );
    let mut all_panics = 0;
    for (k, kind) in KINDS.iter().enumerate() {
        let started = Instant::now();
        let currents: Vec<Current> = (0..threads)
            .map(|_| Mutex::new((Instant::now(), String::new())))
            .collect();
        let done = std::sync::atomic::AtomicBool::new(false);
        let parts: Vec<_> = std::thread::scope(|s| {
            s.spawn(|| watchdog(&currents, &done));
            let handles: Vec<_> = currents
                .iter()
                .enumerate()
                .map(|(t, c)| s.spawn(move || run(kind, per_part, (k * 1000 + t) as u64, c)))
                .collect();
            let parts = handles
                .into_iter()
                .map(|h| h.join().expect("a fuzz thread"))
                .collect();
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            parts
        });
        let mut stages: BTreeMap<&str, usize> = BTreeMap::new();
        let mut panics = 0;
        for (st, p) in parts {
            st.into_iter()
                .for_each(|(k, v)| *stages.entry(k).or_insert(0) += v);
            panics += p;
        }
        let secs = started.elapsed().as_secs_f64();
        let n = per_part * threads;
        println!(
            "{:<24} {n} cases in {secs:.1} s ({:.0}/s): {stages:?}, panics {panics}",
            kind.0,
            n as f64 / secs
        );
        all_panics += panics;
    }
    println!("panics: {all_panics}");
    let _ = std::fs::remove_dir_all(&cache);
    if all_panics > 0 {
        std::process::exit(1);
    }
}
