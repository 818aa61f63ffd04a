//! Property test: mutated scenario files (random byte replacements and deletions, duplicated,
//! dropped, swapped or inserted lines, numbers replaced by extreme values, every numeric key of
//! every section set to extreme values) and mutated sweep files go through
//! `Scenario::from_str`, `Twin::new` and, when short enough, a run (sweeps: `Sweep::from_str`
//! and every cell's scenario). Every outcome must be an `Ok` or an `Err`: never a panic
//! (proptest reports a panic as a failing case, shrunk). The same cases run 10⁵ at a time in
//! `cargo bench -p sim --bench fuzz`.

#[path = "fuzz/cases.rs"]
mod cases;

use cases::*;
use proptest::prelude::*;

#[test]
fn the_unmutated_bases_run() {
    for b in bases() {
        assert_eq!(exercise(&b), "ran", "{b}");
    }
}

#[test]
fn the_number_finder_finds_the_numbers() {
    let t = b"seed = 1\nduration = 120.0 # s\nx = [-1.5e-3, 2]\nid = \"tb3_1\"";
    let found: Vec<&[u8]> = numbers(t).iter().map(|&(s, e)| &t[s..e]).collect();
    assert_eq!(found, [&b"1"[..], b"120.0", b"-1.5e-3", b"2"]);
}

/// The mutants are not all refused at parsing: a fixed sample of them reaches every stage,
/// so the properties below really exercise resolving, planning and running.
#[test]
fn the_mutants_reach_every_stage() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strat = (0..bases().len(), prop::collection::vec(mutation(), 1..4));
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..300 {
        let (which, muts) = strat.new_tree(&mut runner).unwrap().current();
        *seen
            .entry(exercise(&apply(&bases()[which], &muts)))
            .or_insert(0) += 1;
    }
    for stage in ["refused", "ran"] {
        assert!(seen.get(stage).copied().unwrap_or(0) >= 20, "{seen:?}");
    }
    eprintln!("{seen:?}");
}

/// 256 cases per property; PROPTEST_CASES=5000 for a longer search.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        max_shrink_iters: 2000,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_scenarios_give_errors_never_panics(text in mutated_scenarios()) {
        exercise(&text);
    }

    #[test]
    fn extreme_numbers_give_errors_never_panics(text in extreme_numbers()) {
        exercise(&text);
    }

    #[test]
    fn inserted_lines_give_errors_never_panics(text in inserted_lines()) {
        exercise(&text);
    }

    #[test]
    fn every_key_at_extreme_values_gives_errors_never_panics(text in every_key_extremes()) {
        exercise(&text);
    }

    /// Loading mutated sweeps and building their cells' scenarios.
    #[test]
    fn mutated_sweeps_give_errors_never_panics(text in mutated_sweeps()) {
        exercise_sweep(&text);
    }
}

/// Each key of the range table, set to a value outside its range in the every-key base, is
/// refused naming that key: the table is what the loader checks.
#[test]
fn each_key_out_of_range_is_refused_naming_it() {
    // Keys that TOML must give as integers (as the file's types say): past the top by one.
    let integral = [
        "levitation.levels",
        "levitation.phase_levels",
        "floor.vibration.tones",
    ];
    for r in sim::scenario::keys::SCENARIO_KEYS {
        if r.key == "seed" {
            continue; // its top is the largest integer TOML can write
        }
        let value = if integral.contains(&r.key) {
            format!("{}", r.hi as i64 + 1)
        } else {
            format!("{:e}", r.hi * 2.0 + 1.0)
        };
        let text = set_key(&every_key(), r.key, &value);
        let err = sim::scenario::Scenario::from_str(&text, "k.toml", std::path::Path::new("."))
            .err()
            .unwrap_or_else(|| panic!("{} = {value} was accepted", r.key));
        let shown = sim::scenario::display_path(&r.key.replace('*', "0"));
        let e = err.to_string();
        assert!(
            e.contains(&format!("`{shown}`: expected a number in")),
            "{} = {value}: {e}",
            r.key
        );
    }
}

/// The shipped sweeps load and build their cells.
#[test]
fn the_unmutated_sweeps_build_their_cells() {
    for s in sweep_bases() {
        assert_eq!(exercise_sweep(&s), "cells built");
    }
}
