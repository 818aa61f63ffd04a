//! Start-up: the time from reading the main job's scenario to its first step (load and resolve
//! the scenario against the map, plan or fetch the traps, build the simulated fleet and the
//! boards), with the trap plans cached on disk (the second run of a scenario) and without
//! (every plan made): `cargo bench -p sim --no-default-features --bench startup`. The disk
//! cache lives in a fresh folder for the run; the in-process memo is emptied before every
//! iteration, so each one is what a new process does.

use criterion::{criterion_group, criterion_main, Criterion};
use sim::scenario::Scenario;
use sim::twin::{forget_plans, Twin};
use std::path::Path;

fn to_first_step(file: &Path) -> usize {
    forget_plans();
    let (scenario, map) = Scenario::load(file).expect("the main job loads");
    let twin = Twin::new(scenario, &map).expect("it plans");
    let world = twin.sim_world(1).expect("the fleet");
    let boards = twin
        .sim_boards(&world, 1, |_| Box::new(acoustics::NullLink))
        .expect("the boards");
    boards.len()
}

fn startup(c: &mut Criterion) {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/london-liverpool-edinburgh.toml");
    let cache =
        std::env::temp_dir().join(format!("acoustobots-bench-cache-{}", std::process::id()));
    std::env::set_var("ACOUSTOBOTS_CACHE", &cache);
    let mut group = c.benchmark_group("startup");
    group.sample_size(10);
    group.bench_function("main job, trap plans cached on disk", |b| {
        to_first_step(&file); // the first run writes the cache
        b.iter(|| to_first_step(&file))
    });
    group.bench_function("main job, every plan made", |b| {
        b.iter(|| {
            let _ = std::fs::remove_dir_all(&cache);
            to_first_step(&file)
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&cache);
}

criterion_group!(benches, startup);
criterion_main!(benches);
