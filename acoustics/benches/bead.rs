//! Bead steps per second with the full 64-transducer force (and the raw field evaluation).
//!
//!     cargo bench -p acoustics --bench bead
use acoustics::*;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Vector3;
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default()).unwrap();
    let (trap, eq) = tm.plan(0.02).unwrap();
    let mut g = c.benchmark_group("bead");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    g.throughput(Throughput::Elements(1));
    g.bench_function("field_derivs_64", |b| {
        b.iter(|| black_box(trap.field.derivs(black_box([0.0005, 0.0, eq]))))
    });
    let motion = |t: f64| PoseState {
        position: Vector3::new(0.1 * t, 0.0, 0.0),
        velocity: Vector3::new(0.1, 0.0, 0.0),
        ..PoseState::at_rest(Vector3::zeros())
    };
    for integ in [Integrator::VelocityVerlet, Integrator::Rk4] {
        let mut cfg = BeadConfig::for_model(&model);
        cfg.integrator = integ;
        let st = BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, eq]);
        let mut sim = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
        sim.capture_centre = [0.0, 0.0, eq];
        g.bench_function(format!("step_{integ:?}"), |b| {
            b.iter(|| {
                if sim.step(&motion).unwrap().is_some() {
                    sim.reset(BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, eq]));
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
