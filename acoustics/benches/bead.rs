//! Bead steps per second with the full 64-transducer force, exact and cached (fast) paths, and
//! the raw field evaluation. Prints steps/s and the real-time factor first (1 s of simulated
//! time per run, bead released 0.5 mm off a 2 cm trap on an array moving at 0.1 m/s; median of
//! 7 runs after one warm-up run, which also fills the cache), then the criterion figures.
//!
//!     cargo bench -p acoustics --bench bead
use acoustics::*;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Vector3;
use std::hint::black_box;
use std::time::{Duration, Instant};

fn motion(t: f64) -> PoseState {
    PoseState {
        position: Vector3::new(0.1 * t, 0.0, 0.0),
        velocity: Vector3::new(0.1, 0.0, 0.0),
        ..PoseState::at_rest(Vector3::zeros())
    }
}

struct Setup {
    board: Board,
    model: Acoustic,
    bead: Particle,
    trap: Trap,
    eq: f64,
    /// The trap's linear part for the trap split: the planner's stiffness over the bead's mass.
    linear: LinearTrap,
}

/// The integrators compared, each at the step the twin gives it: 0.1 ms for Verlet and RK4 (the
/// bench's long-standing figure), one 1300 Hz update for the trap split.
const INTEGRATORS: [(Integrator, f64); 3] = [
    (Integrator::VelocityVerlet, 1e-4),
    (Integrator::TrapSplit, 1.0 / 1300.0),
    (Integrator::Rk4, 1e-4),
];

fn setup() -> Setup {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default()).unwrap();
    let (trap, eq) = tm.plan(0.02).unwrap();
    let k = tm.stiffness(&trap, [0.0, 0.0, eq]).unwrap();
    let linear = LinearTrap {
        centre: [0.0, 0.0, eq],
        omega2: [0, 1, 2].map(|i| -k[(i, i)] / bead.mass()),
    };
    Setup {
        board,
        model,
        bead,
        trap,
        eq,
        linear,
    }
}

fn make_sim(s: &Setup, cfg: BeadConfig) -> BeadSim {
    let st = BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, s.eq]);
    let mut sim = BeadSim::new(&s.board, &s.model, &s.bead, &s.trap.activations, cfg, st).unwrap();
    sim.capture_centre = [0.0, 0.0, s.eq];
    sim.set_linear_trap(s.linear).unwrap();
    sim
}

/// Steps/s and real-time factor for 1 s of simulated time.
fn report(s: &Setup) {
    println!("bead steps per second, 1 s simulated per run, median of 7 (one core):");
    println!("| path | integrator | dt | µs/step | steps/s | real-time factor |");
    println!("|---|---|---|---|---|---|");
    for (integ, dt) in INTEGRATORS {
        for (name, exact) in [("exact", true), ("fast (cached)", false)] {
            let mut cfg = BeadConfig::for_model(&s.model);
            (cfg.integrator, cfg.dt) = (integ, dt);
            if exact {
                cfg = cfg.exact();
            }
            let mut sim = make_sim(s, cfg);
            let mut times = Vec::new();
            for run in 0..8 {
                sim.reset(BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, s.eq]));
                let t0 = Instant::now();
                let d = sim.run_until(1.0, &motion).unwrap();
                let el = t0.elapsed().as_secs_f64();
                assert!(d.is_none(), "bead dropped in the benchmark");
                if run > 0 {
                    times.push(el);
                }
            }
            times.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let med = times[times.len() / 2];
            let steps = (1.0 / cfg.dt).round();
            println!(
                "| {name} | {integ:?} | {:.3} ms | {:.3} | {:.0} | {:.0}× |",
                cfg.dt * 1e3,
                med / steps * 1e6,
                steps / med,
                1.0 / med
            );
        }
    }
}

/// Closed loop holding 2 cm for 2 s (after a 2 s fill): controller at 1300 Hz with noisy height
/// feedback, set_activations, bead step; wall time of each part per simulated second.
fn closed_loop(s: &Setup, exact: bool) {
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    let mut c = AcousticController::new(
        s.board.clone(),
        s.model,
        s.bead,
        ControllerConfig::default(),
    )
    .unwrap();
    let mut sensor = acoustics::HeightSensor::new(2e-4, 1).unwrap();
    c.command_height(0.02).unwrap();
    for i in 0..200 {
        c.update(i as f64 * 1e-3, None).unwrap();
    }
    let first = c.update(1.0, None).unwrap().unwrap();
    let mut cfg = BeadConfig::for_model(&s.model);
    if exact {
        cfg = cfg.exact();
    }
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, s.eq),
        velocity: Vector3::zeros(),
    };
    let mut sim = BeadSim::new(&s.board, &s.model, &s.bead, &first.activations, cfg, st).unwrap();
    sim.capture_centre = [0.0, 0.0, s.eq];
    let mut t = [0.0f64; 3];
    // the first pass fills the cache; the second is timed
    for _ in 0..2 {
        t = [0.0; 3];
        let t_start = sim.state.t;
        while sim.state.t < t_start + 2.0 {
            let h = sim.state.position.z;
            let t0 = Instant::now();
            let u = c.update_sensed(1.0 + sim.state.t, h, &mut sensor).unwrap();
            let t1 = Instant::now();
            if let Some(u) = u {
                sim.set_activations(&u.activations).unwrap();
            }
            let t2 = Instant::now();
            assert!(sim.step(&still).unwrap().is_none());
            let t3 = Instant::now();
            t[0] += (t1 - t0).as_secs_f64();
            t[1] += (t2 - t1).as_secs_f64();
            t[2] += (t3 - t2).as_secs_f64();
        }
    }
    let total: f64 = t.iter().sum();
    println!(
        "| closed loop, {} | controller {:.1} / set_activations {:.1} / step {:.1} ms per simulated s | {:.0}× |",
        if exact { "exact" } else { "fast" },
        t[0] * 500.0,
        t[1] * 500.0,
        t[2] * 500.0,
        2.0 / total
    );
}

/// Steps/s with a neighbouring board 0.25 m away along y (driving its own 2 cm trap), neighbours
/// set every 100 steps (10 ms) as the twin does: exact total field vs the fast path.
fn neighbour_report(s: &Setup) {
    let pos: Vec<[f64; 3]> = s.board.transducers.iter().map(|t| t.position).collect();
    let nor: Vec<[f64; 3]> = s.board.transducers.iter().map(|t| t.normal).collect();
    let neighbour = std::sync::Arc::new(
        ArrayField::from_sources(&s.model, &pos, &nor, None, &s.trap.activations).unwrap(),
    );
    let frame = BoardFrame::new(nalgebra::Rotation3::identity(), [0.0, 0.25, 0.0]);
    println!(
        "| with a neighbour at 0.25 m | integrator | dt | µs/step | steps/s | real-time factor |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, exact) in [("exact", true), ("fast", false)] {
        let mut cfg = BeadConfig::for_model(&s.model);
        if exact {
            cfg = cfg.exact();
        }
        let mut sim = make_sim(s, cfg);
        let mut times = Vec::new();
        for run in 0..8 {
            sim.reset(BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, s.eq]));
            let t0 = Instant::now();
            for _ in 0..100 {
                sim.set_neighbours(&[NeighbourBoard {
                    field: &neighbour,
                    frame,
                }])
                .unwrap();
                for _ in 0..100 {
                    assert!(sim.step(&motion).unwrap().is_none(), "bead dropped");
                }
            }
            if run > 0 {
                times.push(t0.elapsed().as_secs_f64());
            }
        }
        times.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let med = times[times.len() / 2];
        println!(
            "| {name} | VelocityVerlet | 0.1 ms | {:.3} | {:.0} | {:.0}× |",
            med / 1e4 * 1e6,
            1e4 / med,
            1.0 / med
        );
    }
}

fn bench(c: &mut Criterion) {
    let s = setup();
    report(&s);
    neighbour_report(&s);
    println!("| closed loop (2 cm hold, controller 1300 Hz, noisy feedback) | wall time per part | real-time factor |");
    println!("|---|---|---|");
    closed_loop(&s, true);
    closed_loop(&s, false);
    let mut g = c.benchmark_group("bead");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    g.throughput(Throughput::Elements(1));
    g.bench_function("field_derivs_64", |b| {
        b.iter(|| black_box(s.trap.field.derivs(black_box([0.0005, 0.0, s.eq]))))
    });
    // The same in f32 lanes (the bead's fast path: the force cache's nodes, the warm-up).
    g.bench_function("field_derivs_64_f32", |b| {
        b.iter(|| black_box(s.trap.field.derivs_f32(black_box([0.0005, 0.0, s.eq]))))
    });
    // The same one transducer at a time with libm (the path before the eight-lane kernel).
    g.bench_function("field_derivs_64_reference", |b| {
        b.iter(|| {
            black_box(
                s.trap
                    .field
                    .derivs_reference(black_box([0.0005, 0.0, s.eq])),
            )
        })
    });
    // A neighbour's share of the local expansion at a bead 0.25 m away: the field with its
    // exact third derivatives (one pass) and far-field fourth, against the way it was made
    // before, the field plus central differences of six exact Hessians plus the far-field
    // fourth (now one transducer at a time: its eight-lane pass went with its last user).
    let far = [0.0005, 0.25, s.eq];
    g.bench_function("field_expansion_share_64", |b| {
        b.iter(|| black_box(s.trap.field.expansion_terms(black_box(far))))
    });
    // A moving neighbour's share: the field and its third derivatives, in f64 and in f32 (what
    // the bead uses).
    g.bench_function("field_third_share_64", |b| {
        b.iter(|| black_box(s.trap.field.third_terms(black_box(far))))
    });
    g.bench_function("field_third_share_64_f32", |b| {
        b.iter(|| black_box(s.trap.field.third_terms_f32(black_box(far))))
    });
    g.bench_function("field_expansion_share_64_differences", |b| {
        b.iter(|| {
            let r = black_box(far);
            let f = &s.trap.field;
            black_box((
                f.derivs(r),
                f.third_by_differences(r, 1e-5),
                f.far_field_fourth(r),
            ))
        })
    });
    // What the force cache pays per node after a new drive: the stored unit terms recombined.
    let mut units = vec![0.0; s.trap.field.unit_terms_len()];
    s.trap
        .field
        .unit_terms_into([0.0005, 0.0, s.eq], &mut units);
    g.bench_function("field_combine_64", |b| {
        b.iter(|| black_box(s.trap.field.combine(black_box(&units))))
    });
    for (integ, dt) in INTEGRATORS {
        for (name, exact) in [("exact", true), ("fast", false)] {
            let mut cfg = BeadConfig::for_model(&s.model);
            (cfg.integrator, cfg.dt) = (integ, dt);
            if exact {
                cfg = cfg.exact();
            }
            let mut sim = make_sim(&s, cfg);
            g.bench_function(format!("step_{name}_{integ:?}"), |b| {
                b.iter(|| {
                    if sim.step(&motion).unwrap().is_some() || sim.state.t > 1.0 {
                        sim.reset(BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, s.eq]));
                    }
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
