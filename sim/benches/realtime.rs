//! Real-time factor of the shipped scenarios (simulated seconds per wall second), one core:
//! `cargo bench -p sim --no-default-features --bench realtime`. Each scenario runs twice: with
//! full physics (board, controller and bead on every robot, as shipped) and navigation only
//! (levitation off: base_ctrl, rapier2d, sensors, planner and follower). Telemetry is off, as in
//! a sweep; each iteration is one whole run of a planned twin.

use criterion::{criterion_group, criterion_main, Criterion};
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;
use std::time::Instant;

const SCENARIOS: [&str; 3] = [
    "london-liverpool-edinburgh.toml",
    "crossing-routes.toml",
    "fleet-ten-robots.toml",
];

fn realtime(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut group = c.benchmark_group("run");
    group.sample_size(10);
    for name in SCENARIOS {
        let (scenario, map) = Scenario::load(&dir.join(name)).expect("shipped scenarios load");
        for full in [true, false] {
            let mut sc = scenario.clone();
            if !full {
                sc.levitation = None;
            }
            let twin = Twin::new(sc, &map).expect("shipped scenarios plan");
            let opts = RunOptions { telemetry: false };
            let label = format!(
                "{name} ({})",
                if full {
                    "full physics"
                } else {
                    "navigation only"
                }
            );
            // One timed run for the headline figure, then criterion's statistics.
            let t0 = Instant::now();
            let out = twin
                .run(twin.scenario().seed, opts, |_, _| {})
                .expect("shipped scenarios run");
            let wall = t0.elapsed().as_secs_f64();
            println!(
                "{label}: {:.1} s simulated in {:.4} s: real-time factor {:.0}×",
                out.summary.sim_time,
                wall,
                out.summary.sim_time / wall
            );
            group.bench_function(label, |b| {
                b.iter(|| {
                    twin.run(twin.scenario().seed, opts, |_, _| {})
                        .map(|o| o.summary.steps)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, realtime);
criterion_main!(benches);
