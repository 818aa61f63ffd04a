//! The fast (cached, interpolated) force path agrees with the exact one; neighbouring boards add
//! coherently.
mod common;

use acoustics::*;
use common::{framed, placed, trap_at, weight};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Worst |F_cache − F_exact| / (m g) over random points within ±`half` of the equilibrium.
fn worst_force_error(h: f64, cfg: ForceCacheConfig, half: f64, n: usize) -> f64 {
    let (_b, model, bead, trap, eq) = trap_at(h);
    let g = Gorkov::new(&bead, &model).unwrap();
    let mut cache = ForceCache::new(cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = 0.0f64;
    for _ in 0..n {
        let r = [
            rng.random_range(-half..half),
            rng.random_range(-half..half),
            eq + rng.random_range(-half..half),
        ];
        let fc = cache.force(&trap.field, &g, r);
        let fe = g.force(&trap.field.derivs(r));
        let e =
            ((fc[0] - fe[0]).powi(2) + (fc[1] - fe[1]).powi(2) + (fc[2] - fe[2]).powi(2)).sqrt();
        worst = worst.max(e);
    }
    worst / weight(&bead)
}

#[test]
fn cached_force_matches_exact_within_0_3_percent_of_weight() {
    let lambda = Acoustic::default().wavelength();
    for div in [16.0, 24.0, 32.0, 48.0] {
        let cfg = ForceCacheConfig {
            spacing: lambda / div,
            ..ForceCacheConfig::default()
        };
        let e = worst_force_error(0.02, cfg, 1.5e-3, 400);
        println!("h = λ/{div}: worst |ΔF|/mg = {e:.2e} (2 cm trap, ±1.5 mm)");
    }
    let mut worst = 0.0f64;
    for h in [0.01, 0.02, 0.03, 0.04] {
        let e = worst_force_error(h, ForceCacheConfig::default(), 2e-3, 2000);
        println!("default h = λ/48, trap {h} m, ±2 mm: worst |ΔF|/mg = {e:.2e}");
        worst = worst.max(e);
    }
    assert!(worst < 3e-3, "{worst}"); // measured 1.8e-3 (1 cm trap)
}

fn sim(h: f64, cfg: BeadConfig, off: [f64; 3]) -> (BeadSim, f64) {
    let (board, model, bead, trap, eq) = trap_at(h);
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(off[0], off[1], eq + off[2]),
        velocity: Vector3::zeros(),
    };
    let mut s = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    s.capture_centre = [0.0, 0.0, eq];
    (s, eq)
}

/// Worst position difference between the fast and exact paths over 1 s.
fn trajectory_gap(h: f64, off: [f64; 3], motion: &impl ArrayMotion, drag: bool) -> (f64, f64) {
    let model = Acoustic::default();
    let mut c = BeadConfig::for_model(&model);
    c.drag = drag;
    let (mut fast, _) = sim(h, c, off);
    let (mut exact, _) = sim(h, c.exact(), off);
    fast.state = BeadSim::release_in_array(motion, 0.0, fast.state.position.into());
    exact.state = fast.state;
    let mut gap = 0.0f64;
    let mut amp = 0.0f64;
    let eq = fast.capture_centre;
    while exact.state.t < 1.0 - 1e-9 {
        assert!(fast.step(motion).unwrap().is_none(), "fast path dropped");
        assert!(exact.step(motion).unwrap().is_none(), "exact path dropped");
        gap = gap.max((fast.state.position - exact.state.position).norm());
        let ra = exact.position_in_array(motion);
        amp = amp.max((ra - Vector3::from(eq)).norm());
    }
    let st = fast.cache_stats();
    println!(
        "trap {h} m, offset {off:?}, drag {drag}: 1 s gap {gap:.2e} m (excursion {amp:.2e} m); cache {st:?}"
    );
    assert!(st.interpolated > 9_000, "cache not used: {st:?}");
    (gap, amp)
}

#[test]
fn trajectory_over_one_second_matches_exact() {
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    let moving = |t: f64| PoseState {
        position: Vector3::new(0.1 * t, 0.0, 0.0),
        velocity: Vector3::new(0.1, 0.0, 0.0),
        ..PoseState::at_rest(Vector3::zeros())
    };
    for (h, off, drag) in [
        (0.02, [5e-4, 0.0, 0.0], true),
        (0.02, [5e-4, 3e-4, 2e-4], false),
        (0.03, [0.0, 5e-4, 2e-4], false),
    ] {
        let (gap, amp) = trajectory_gap(h, off, &still, drag);
        assert!(gap < 1e-5 && gap < 0.02 * amp, "gap {gap} of {amp}");
    }
    let (gap, amp) = trajectory_gap(0.02, [5e-4, 0.0, 0.0], &moving, true);
    assert!(gap < 1e-5 && gap < 0.02 * amp, "gap {gap} of {amp}");
}

#[test]
fn new_activations_recombine_the_stored_nodes() {
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    // The unit terms are kept only when asked for (they are off by default).
    let memo = ForceCacheConfig {
        memo_bytes: 32 << 20,
        ..ForceCacheConfig::for_wavelength(model.wavelength())
    };
    let config = BeadConfig {
        force_eval: ForceEval::Cached(memo),
        ..BeadConfig::for_model(&model)
    };
    let (mut s, eq) = sim(0.02, config, [3e-4, 0.0, 0.0]);
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    s.run_until(0.05, &still).unwrap();
    let before = s.cache_stats();
    assert!(
        before.interpolated > 0 && before.node_evals > 0,
        "{before:?}"
    );
    assert_eq!((before.invalidations, before.recombined), (0, 0));
    // The same activations, as a fresh vector (what the controller sends when the quantised
    // phases did not change): nothing goes stale.
    let (_b, _m, _p, trap, _) = trap_at(0.02);
    s.set_activations(&trap.activations.clone()).unwrap();
    assert_eq!(s.cache_stats().invalidations, 0);
    let g = Gorkov::new(&bead, &model).unwrap();
    // One transducer one phase level (2π/128) on: the stored nodes are recombined from their
    // unit terms (no transducer is evaluated again, no warm-up) and the force at the bead, in a
    // cell it has been in, is the new one (the nodes' fields are, to the bit: tests/field.rs).
    let at = s.position_in_array(&still);
    let at = [at.x, at.y, at.z];
    let mut one = trap.activations.clone();
    one[27].phase += std::f64::consts::TAU / 128.0;
    s.set_activations(&one).unwrap();
    let f1 = ArrayField::new(&Board::acoustobots_8x8(), &model, &one).unwrap();
    let (got, want) = (s.radiation_force_fast(at), g.force(&f1.derivs(at)));
    let err = (0..3).map(|i| (got[i] - want[i]).abs()).fold(0.0, f64::max);
    assert!(err < 3e-3 * weight(&bead), "{got:?} vs {want:?}");
    let st = s.cache_stats();
    assert_eq!((st.invalidations, st.clears), (1, 0), "{st:?}");
    assert_eq!(
        st.node_evals, before.node_evals,
        "no transducer evaluated again: {st:?}"
    );
    assert_eq!(st.recombined, 64, "one cell's nodes: {st:?}");
    assert_eq!(st.interpolated, before.interpolated + 1, "{st:?}");
    // A trap 1 mm higher (every phase changes): a warm-up of direct evaluations, then the
    // stored nodes are recombined for the new drive and the force is the new exact one.
    let (_b, _m, _p, trap2, _) = trap_at(0.021);
    s.set_activations(&trap2.activations).unwrap();
    let cfg = memo;
    let r = [1e-4, 2e-4, eq];
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let f = s.radiation_force_fast(r);
        let e = g.force(&trap2.field.derivs(r));
        worst = worst
            .max(((f[0] - e[0]).powi(2) + (f[1] - e[1]).powi(2) + (f[2] - e[2]).powi(2)).sqrt());
    }
    let st2 = s.cache_stats();
    assert!(worst < 1e-3 * weight(&bead), "{worst}");
    assert_eq!(st2.invalidations, 2);
    assert!(
        st2.interpolated >= st.interpolated + 200 - cfg.warmup_evals as u64 - 1,
        "the cache serves the new drive after the warm-up: {st2:?}"
    );
    assert!(st2.recombined > st.recombined, "{st2:?}");
    // Fresh cells near the bead reuse nodes already stored: no node is evaluated twice.
    assert!(st2.node_evals - st.node_evals < 64, "{st2:?}");
}

#[test]
fn nodes_beyond_the_memo_budget_are_evaluated_directly_and_agree() {
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let g = Gorkov::new(&bead, &model).unwrap();
    let (_b, _m, _p, trap, eq) = trap_at(0.02);
    let (_b, _m, _p, trap2, _) = trap_at(0.021);
    let mut worst = 0.0f64;
    for memo_bytes in [0, 64 * 64 * 160, 32 << 20] {
        let cfg = ForceCacheConfig {
            memo_bytes,
            ..ForceCacheConfig::default()
        };
        let mut cache = ForceCache::new(cfg);
        let mut forces = Vec::new();
        for (k, t) in [&trap, &trap2, &trap].into_iter().enumerate() {
            if k > 0 {
                cache.invalidate();
            }
            for i in 0..50 {
                let r = [2e-5 * i as f64, -1e-5 * i as f64, eq + 3e-5 * i as f64];
                let f = cache.force(&t.field, &g, r);
                let e = g.force(&t.field.derivs(r));
                worst = worst.max((0..3).map(|a| (f[a] - e[a]).abs()).fold(0.0, f64::max));
                forces.push(f);
            }
        }
        let st = cache.stats();
        println!("memo {memo_bytes} B: {st:?}");
        if memo_bytes == 0 {
            assert_eq!(st.recombined, 0, "{st:?}");
        } else {
            assert!(st.recombined > 0, "{st:?}");
        }
    }
    assert!(worst < 3e-3 * weight(&bead), "{worst}");
}

#[test]
fn exact_switch_reproduces_the_direct_sum_bit_for_bit() {
    let model = Acoustic::default();
    let (mut s, eq) = sim(
        0.02,
        BeadConfig::for_model(&model).exact(),
        [3e-4, 0.0, 0.0],
    );
    let (_b, _m, bead, trap, _) = trap_at(0.02);
    let g = Gorkov::new(&bead, &model).unwrap();
    for i in 0..100 {
        let r = [1e-5 * i as f64, 0.0, eq];
        assert_eq!(s.radiation_force_fast(r), g.force(&trap.field.derivs(r)));
    }
    assert_eq!(s.cache_stats(), ForceCacheStats::default());
}

fn union_board(own: &Board, pos: &[[f64; 3]], nor: &[[f64; 3]]) -> Board {
    let mut b = own.clone();
    b.name = "union".into();
    for (p, n) in pos.iter().zip(nor) {
        b.transducers.push(Transducer {
            position: *p,
            normal: *n,
            phase_offset: 0.0,
            amplitude_gain: 1.0,
        });
    }
    b
}

#[test]
fn neighbours_sum_coherently_like_one_array_over_the_union() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let g = Gorkov::new(&bead, &model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // Facing board 6 cm above (rotated by π about x), and a side-by-side board 8 cm along y.
    let cases = [
        (std::f64::consts::PI, [0.0, 0.0, 0.06]),
        (0.0, [0.0, 0.08, 0.0]),
    ];
    for (angle, shift) in cases {
        let (pos, nor) = placed(&board, angle, shift);
        let acts: Vec<Activation> = (0..pos.len())
            .map(|_| Activation {
                amplitude: rng.random_range(0.2..1.0),
                phase: rng.random_range(0.0..std::f64::consts::TAU),
            })
            .collect();
        let cfg = BeadConfig::for_model(&model);
        let st = BeadState {
            t: 0.0,
            position: Vector3::new(0.0, 0.0, eq),
            velocity: Vector3::zeros(),
        };
        let mut s = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
        let (field, frame) = framed(&board, &model, (angle, shift), &acts);
        s.set_neighbours(&[NeighbourBoard {
            field: &field,
            frame,
        }])
        .unwrap();
        let ub = union_board(&board, &pos, &nor);
        let all: Vec<Activation> = trap.activations.iter().chain(&acts).copied().collect();
        let uf = ArrayField::new(&ub, &model, &all).unwrap();
        let mut worst = 0.0f64;
        let mut change = 0.0f64;
        for _ in 0..50 {
            let r = [
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
                rng.random_range(0.01..0.04),
            ];
            let d1 = s.total_derivs(r);
            let d2 = uf.derivs(r);
            worst = worst.max((d1.p - d2.p).norm() / d2.p.norm());
            let f1 = s.radiation_force(r).unwrap();
            let f2 = g.force(&d2);
            let f0 = g.force(&trap.field.derivs(r));
            let n2 = (f2[0].powi(2) + f2[1].powi(2) + f2[2].powi(2)).sqrt();
            for i in 0..3 {
                worst = worst.max((f1[i] - f2[i]).abs() / n2);
                change = change.max((f1[i] - f0[i]).abs() / weight(&bead));
            }
            for i in 0..3 {
                worst = worst.max((d1.grad[i] - d2.grad[i]).norm() / (d2.p.norm() * 733.0));
            }
        }
        println!("neighbour {angle:.2} rad {shift:?}: worst relative diff vs union {worst:.2e}; force change up to {change:.2} mg");
        assert!(worst < 1e-12, "{worst}");
        assert!(change > 0.1, "a near neighbour should matter: {change}");
        // Removing the neighbours gives back the own field.
        s.set_neighbours(&[]).unwrap();
        assert_eq!(
            s.total_derivs([0.0, 0.0, eq]),
            trap.field.derivs([0.0, 0.0, eq])
        );
    }
}

#[test]
fn a_far_neighbour_changes_nothing_measurable() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    // The same board with the same trap, 20 m away along x, facing the bead (normal −x: turned
    // a quarter about y).
    let (field, _) = framed(&board, &model, (0.0, [0.0; 3]), &trap.activations);
    let turn =
        nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
    let frame = BoardFrame::new(turn, [20.0, 0.0, eq]);
    assert!((Vector3::from(frame.turn([0.0, 0.0, 1.0])) + Vector3::x()).norm() < 1e-15);
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq),
        velocity: Vector3::zeros(),
    };
    let mut s = BeadSim::new(
        &board,
        &model,
        &bead,
        &trap.activations,
        BeadConfig::for_model(&model),
        st,
    )
    .unwrap();
    let f0 = s.radiation_force([2e-4, 0.0, eq]).unwrap();
    s.set_neighbours(&[NeighbourBoard {
        field: &field,
        frame,
    }])
    .unwrap();
    let f1 = s.radiation_force([2e-4, 0.0, eq]).unwrap();
    let d = (0..3).map(|i| (f1[i] - f0[i]).abs()).fold(0.0, f64::max) / weight(&bead);
    println!("neighbour 20 m away: force change {d:.2e} of the weight");
    assert!(d < 1e-3, "{d}");
}

/// Closed loop with the controller (noisy height feedback, 1300 Hz updates, quantised phases),
/// holding 2 cm for 2 s: how often the activations really change, how much of the time the
/// cache serves the force, and the fast loop's final height against the exact loop's.
#[test]
fn closed_loop_hold_uses_the_cache_and_matches_exact() {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    let run = |cfg: BeadConfig| {
        let mut c =
            AcousticController::new(board.clone(), model, bead, ControllerConfig::default())
                .unwrap();
        let mut sensor = acoustics::HeightSensor::new(2e-4, 1).unwrap();
        c.command_height(0.02).unwrap();
        let (_, _, _, _, eq) = trap_at(0.02);
        // start with the focus already at the 2 cm trap
        for i in 0..200 {
            c.update(i as f64 * 1e-3, None).unwrap();
        }
        let first = c.update(1.0, None).unwrap().unwrap();
        let st = BeadState {
            t: 0.0,
            position: Vector3::new(0.0, 0.0, eq),
            velocity: Vector3::zeros(),
        };
        let mut sim = BeadSim::new(&board, &model, &bead, &first.activations, cfg, st).unwrap();
        sim.capture_centre = [0.0, 0.0, eq];
        let (mut updates, mut changed) = (0, 0);
        let mut last = first.activations.clone();
        let t0 = std::time::Instant::now();
        while sim.state.t < 2.0 {
            let h = sim.state.position.z;
            if let Some(u) = c.update_sensed(1.0 + sim.state.t, h, &mut sensor).unwrap() {
                updates += 1;
                if u.activations != last {
                    changed += 1;
                    last.clone_from(&u.activations);
                }
                sim.set_activations(&u.activations).unwrap();
            }
            assert!(sim.step(&still).unwrap().is_none());
        }
        let el = t0.elapsed().as_secs_f64();
        (
            sim.state.position.z,
            updates,
            changed,
            sim.cache_stats(),
            el,
        )
    };
    let (hf, updates, changed, st, el_f) = run(BeadConfig::for_model(&model));
    let (he, _, _, _, el_e) = run(BeadConfig::for_model(&model).exact());
    println!(
        "closed loop 2 s: {updates} updates, {changed} changed the activations; cache {st:?}; \
         final h fast {:.4} mm exact {:.4} mm; loop wall time fast {el_f:.3} s exact {el_e:.3} s (incl. controller)",
        hf * 1e3,
        he * 1e3
    );
    assert!((hf - he).abs() < 2e-5, "{hf} vs {he}");
}

/// The force from the field in f32 lanes (the fast path's warm-up and its cache's nodes)
/// against f64, within ±2 mm of the traps of 1–4 cm.
#[test]
fn f32_field_force_is_within_a_small_part_of_the_caches_error() {
    let mut worst = 0.0f64;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for h in [0.01, 0.02, 0.03, 0.04] {
        let (_b, model, bead, trap, eq) = trap_at(h);
        let g = Gorkov::new(&bead, &model).unwrap();
        for _ in 0..2000 {
            let half = 2e-3;
            let r = [
                rng.random_range(-half..half),
                rng.random_range(-half..half),
                eq + rng.random_range(-half..half),
            ];
            let (fa, fe) = (
                g.force(&trap.field.derivs_f32(r)),
                g.force(&trap.field.derivs(r)),
            );
            let e = ((fa[0] - fe[0]).powi(2) + (fa[1] - fe[1]).powi(2) + (fa[2] - fe[2]).powi(2))
                .sqrt();
            worst = worst.max(e / weight(&bead));
        }
        println!("trap {h} m: worst |ΔF|/mg so far {worst:.2e}");
    }
    assert!(worst < 1e-4, "{worst}");
}
