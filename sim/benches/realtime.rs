//! Real-time factor of the shipped scenarios (simulated seconds per wall second), one core:
//! `cargo bench -p sim --bench realtime`. Telemetry is off, as in a sweep; each iteration is
//! one whole run from a planned twin.

use criterion::{criterion_group, criterion_main, Criterion};
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;
use std::time::Instant;

const SCENARIOS: [&str; 2] = ["london-liverpool-edinburgh.toml", "crossing-routes.toml"];

fn realtime(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut group = c.benchmark_group("run");
    for name in SCENARIOS {
        let Ok((scenario, map)) = Scenario::load(&dir.join(name)) else {
            eprintln!("skipping {name}: it does not load");
            continue;
        };
        let twin = Twin::new(scenario, &map).expect("shipped scenarios plan");
        let opts = RunOptions { telemetry: false };
        // One timed run for the headline figure, then criterion's statistics.
        let t0 = Instant::now();
        let out = twin.run(twin.scenario().seed, opts, |_, _| {}).expect("shipped scenarios run");
        let wall = t0.elapsed().as_secs_f64();
        println!("{name}: {:.1} s simulated in {:.4} s: real-time factor {:.0}×", out.summary.sim_time, wall, out.summary.sim_time / wall);
        group.bench_function(name, |b| b.iter(|| twin.run(twin.scenario().seed, opts, |_, _| {}).map(|o| o.summary.steps)));
    }
    group.finish();
}

criterion_group!(benches, realtime);
criterion_main!(benches);
