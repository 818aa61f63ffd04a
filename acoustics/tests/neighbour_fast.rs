//! The fast path with neighbouring boards (own field from the cache, neighbours' field from a
//! local Taylor expansion) agrees with the exact total force, and a 1 s trajectory with the exact
//! one.
mod common;

use acoustics::*;
use common::{framed, placed, trap_at, weight};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

type Layout = Vec<(Arc<ArrayField>, BoardFrame)>;

/// Cases: a side-by-side neighbour 0.25 m away along y driving its own 2 cm trap; the same plus a
/// facing board 6 cm above (random drive at half amplitude).
fn layouts(board: &Board, model: &Acoustic, trap: &Trap) -> Vec<(&'static str, Layout)> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let a2: Vec<Activation> = (0..board.len())
        .map(|_| Activation {
            amplitude: rng.random_range(0.2..0.5),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        })
        .collect();
    let side = framed(board, model, (0.0, [0.0, 0.25, 0.0]), &trap.activations);
    let facing = framed(board, model, (std::f64::consts::PI, [0.0, 0.0, 0.06]), &a2);
    vec![
        ("neighbour at 0.25 m", vec![side.clone()]),
        (
            "neighbour at 0.25 m + facing board at 6 cm",
            vec![side, facing],
        ),
    ]
}

/// A bead at rest at height `eq` on the board's axis.
fn at_rest(eq: f64) -> BeadState {
    BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq),
        velocity: Vector3::zeros(),
    }
}

fn boards(l: &Layout) -> Vec<NeighbourBoard<'_>> {
    l.iter()
        .map(|(field, frame)| NeighbourBoard {
            field,
            frame: *frame,
        })
        .collect()
}

/// A board over a span: its fields and frames at the two ends, its factor 1.
fn span<'a>([a, b]: [&'a Arc<ArrayField>; 2], [fa, fb]: [BoardFrame; 2]) -> NeighbourSpan<'a> {
    NeighbourSpan {
        start: NeighbourBoard {
            field: a,
            frame: fa,
        },
        end: NeighbourBoard {
            field: b,
            frame: fb,
        },
        scale: [C64::new(1.0, 0.0); 2],
    }
}

/// `f` with another drive.
fn driven(model: &Acoustic, f: &ArrayField, acts: &[Activation]) -> Arc<ArrayField> {
    let g = ArrayField::from_sources(model, f.positions(), f.given_normals(), None, acts);
    Arc::new(g.unwrap())
}

/// A neighbour that changes its drive has its share of the expansion made again about the same
/// centre, the others' kept: the force equals that of an expansion built afresh from the new
/// neighbours about that centre, to the bit.
#[test]
fn a_changed_neighbour_is_expanded_again_and_the_others_are_kept() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let st = at_rest(eq);
    let cfg = BeadConfig::for_model(&model);
    let (_, l) = layouts(&board, &model, &trap)
        .pop()
        .expect("two-neighbour layout");
    let mut changed = l.clone();
    let turned: Vec<Activation> = l[1]
        .0
        .drive()
        .iter()
        .map(|a| Activation {
            phase: a.phase + 0.4,
            ..*a
        })
        .collect();
    changed[1].0 = driven(&model, &l[1].0, &turned);
    let mut kept = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    // c a node of the expansions' lattice, r within its cell: both served by the one centre.
    let c = kept.neighbour_expansion_centre([1e-5, 0.0, eq]).unwrap();
    let r = [c[0] + 1e-5, c[1] + 2e-5, c[2] + 1e-5];
    assert_eq!(kept.neighbour_expansion_centre(r), Some(c));
    kept.set_neighbours(&boards(&l)).unwrap();
    kept.radiation_force_fast(c);
    kept.set_neighbours(&boards(&changed)).unwrap();
    let mut fresh = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    fresh.set_neighbours(&boards(&changed)).unwrap();
    fresh.radiation_force_fast(c);
    assert_eq!(kept.radiation_force_fast(r), fresh.radiation_force_fast(r));
    // and the change is felt: the old neighbours give another force there.
    let mut old = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    old.set_neighbours(&boards(&l)).unwrap();
    old.radiation_force_fast(c);
    assert_ne!(old.radiation_force_fast(r), fresh.radiation_force_fast(r));
}

#[test]
fn fast_neighbour_force_matches_exact_total_within_0_5_percent_of_weight() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let w = weight(&bead);
    let lambda = model.wavelength();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (name, l) in layouts(&board, &model, &trap) {
        let st = at_rest(eq);
        let cfg = BeadConfig::for_model(&model);
        let mut fast = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
        let exact = {
            let mut e =
                BeadSim::new(&board, &model, &bead, &trap.activations, cfg.exact(), st).unwrap();
            e.set_neighbours(&boards(&l)).unwrap();
            e
        };
        let nb = boards(&l);
        fast.set_neighbours(&nb).unwrap();
        // λ/40 beside a far board, λ/80 with one 6 cm away.
        let radius = fast.neighbour_expansion_radius();
        // past the warm-up (own field exact for the first evaluations)
        for _ in 0..100 {
            fast.radiation_force_fast([0.0, 0.0, eq]);
        }
        let (mut worst, mut change) = (0.0f64, 0.0f64);
        let mut worst_case = true;
        for _ in 0..1500 {
            let r = [
                rng.random_range(-2e-3..2e-3),
                rng.random_range(-2e-3..2e-3),
                eq + rng.random_range(-2e-3..2e-3),
            ];
            // Every other point at a corner of its lattice cell, just inside the radius from the
            // centre that serves it: the worst case.
            let r = if worst_case {
                let c = fast.neighbour_expansion_centre(r).unwrap();
                let corner = [0, 1, 2].map(|i| {
                    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    c[i] + side * 0.999 * radius / 3f64.sqrt()
                });
                assert_eq!(fast.neighbour_expansion_centre(corner), Some(c));
                corner
            } else {
                r
            };
            worst_case = !worst_case;
            let ff = fast.radiation_force_fast(r);
            let fe = exact.radiation_force(r).unwrap();
            let f0 = trap.field.derivs(r);
            let f0 = Gorkov::new(&bead, &model).unwrap().force(&f0);
            let e = (0..3).map(|i| (ff[i] - fe[i]).powi(2)).sum::<f64>().sqrt() / w;
            worst = worst.max(e);
            change = change.max((0..3).map(|i| (fe[i] - f0[i]).abs()).fold(0.0, f64::max) / w);
        }
        println!(
            "{name}: worst |F_fast − F_exact| / mg = {worst:.2e} over ±2 mm (expansion radius λ/{:.0}); neighbours change the force by up to {change:.3} mg",
            lambda / radius
        );
        // The bounds the docs state: 2.7e-4 beside the board 0.25 m away, 2.0e-3 with the
        // facing one (mostly the own field's interpolation).
        let bound = if l.len() == 1 { 3e-4 } else { 2.5e-3 };
        assert!(worst < bound, "{name}: {worst}");
    }
}

#[test]
fn fast_neighbour_trajectory_matches_exact_over_one_second() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let moving = |t: f64| PoseState {
        position: Vector3::new(0.1 * t, 0.0, 0.0),
        velocity: Vector3::new(0.1, 0.0, 0.0),
        ..PoseState::at_rest(Vector3::zeros())
    };
    for (name, l) in layouts(&board, &model, &trap) {
        let cfg = BeadConfig::for_model(&model);
        let st = BeadSim::release_in_array(&moving, 0.0, [5e-4, 0.0, eq]);
        let mut fast = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
        let mut exact =
            BeadSim::new(&board, &model, &bead, &trap.activations, cfg.exact(), st).unwrap();
        fast.capture_centre = [0.0, 0.0, eq];
        exact.capture_centre = [0.0, 0.0, eq];
        let (mut gap, mut amp) = (0.0f64, 0.0f64);
        let mut tf = 0.0;
        let mut te = 0.0;
        // set_neighbours every 10 ms as the twin does (here the layout is fixed)
        while exact.state.t < 1.0 - 1e-9 {
            let nb = boards(&l);
            fast.set_neighbours(&nb).unwrap();
            exact.set_neighbours(&nb).unwrap();
            for _ in 0..100 {
                let a = std::time::Instant::now();
                assert!(
                    fast.step(&moving).unwrap().is_none(),
                    "{name}: fast dropped"
                );
                let b = std::time::Instant::now();
                assert!(
                    exact.step(&moving).unwrap().is_none(),
                    "{name}: exact dropped"
                );
                te += b.elapsed().as_secs_f64();
                tf += (b - a).as_secs_f64();
                gap = gap.max((fast.state.position - exact.state.position).norm());
                let ra = exact.position_in_array(&moving);
                amp = amp.max((ra - Vector3::new(0.0, 0.0, eq)).norm());
            }
        }
        println!(
            "{name}: 1 s gap {gap:.2e} m (excursion {amp:.2e} m); step time fast {tf:.3} s, exact {te:.3} s; cache {:?}",
            fast.cache_stats()
        );
        assert!(gap < 1e-5 && gap < 0.02 * amp, "{name}: gap {gap} of {amp}");
    }
}

/// Where the passing board of these tests is at time `t`: 0.25 m off along y, driving along x
/// at 0.44 m/s (two TurtleBot3s passing at full speed).
fn passing_at(t: f64) -> [f64; 3] {
    [0.44 * t, 0.25, 0.0]
}

/// A board passing 0.25 m abreast at 0.44 m/s relative (both robots at full speed), set over
/// 10 ms spans as the twin sets it each robot step: at any time within a span the force is that
/// with the board where it really is then, to 2.5e-2 of the weight (the interpolation between
/// the span's ends, 1.8e-2 measured; holding the board 2 ms at a time was up to 0.71 off: the example
/// `neighbour_hold_error`), and a board that stands still is felt as with `set_neighbours`.
#[test]
fn a_passing_board_is_interpolated_across_the_step() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let w = weight(&bead);
    let gorkov = Gorkov::new(&bead, &model).unwrap();
    let st = at_rest(eq);
    let cfg = BeadConfig::for_model(&model);
    let mut fast = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    let mut exact =
        BeadSim::new(&board, &model, &bead, &trap.activations, cfg.exact(), st).unwrap();
    let at = |t: f64| placed(&board, 0.0, passing_at(t));
    let normals = at(0.0).1;
    // The board's own field, placed by a frame at each end of a span; the truth below is the
    // board with its transducers moved.
    let frame_at = |t: f64| framed(&board, &model, (0.0, passing_at(t)), &trap.activations);
    let own = frame_at(0.0).0;
    let r = [0.0, 0.0, eq];
    // And a corner of the moving board's lattice cell about r, just inside its radius from the
    // node: where its envelope is farthest from its centre.
    let corner = {
        let rho = DISTANT_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS * model.wavelength();
        let spacing = 2.0 * rho / 3f64.sqrt();
        let c = r.map(|x| (x / spacing).round() * spacing);
        [
            c[0] + 0.999 * rho / 3f64.sqrt(),
            c[1] - 0.999 * rho / 3f64.sqrt(),
            c[2] + 0.999 * rho / 3f64.sqrt(),
        ]
    };
    let (mut worst, mut worst_exact, mut effect) = (0.0f64, 0.0f64, 0.0f64);
    let (dt, scale) = (0.01, [C64::new(1.0, 0.0); 2]);
    for step in -30..30 {
        let (t0, t1) = (step as f64 * dt, (step + 1) as f64 * dt);
        let span = [NeighbourSpan {
            start: NeighbourBoard {
                field: &own,
                frame: frame_at(t0).1,
            },
            end: NeighbourBoard {
                field: &own,
                frame: frame_at(t1).1,
            },
            scale,
        }];
        fast.set_neighbours_over([t0, t1], &span).unwrap();
        exact.set_neighbours_over([t0, t1], &span).unwrap();
        for (q, r) in (0..=10).flat_map(|q| [(q, r), (q, corner)]) {
            let t = t0 + q as f64 * 1e-3;
            let p = at(t).0;
            let truth =
                ArrayField::from_sources(&model, &p, &normals, None, &trap.activations).unwrap();
            let mut d = trap.field.derivs(r);
            d += truth.derivs(r);
            let ft = gorkov.force(&d);
            fast.set_evaluation_time(t);
            exact.set_evaluation_time(t);
            let gap = |f: [f64; 3]| (0..3).map(|i| (f[i] - ft[i]).powi(2)).sum::<f64>().sqrt() / w;
            worst = worst.max(gap(fast.radiation_force_fast(r)));
            worst_exact = worst_exact.max(gap(exact.radiation_force(r).unwrap()));
            let alone = gorkov.force(&trap.field.derivs(r));
            effect = effect.max(gap(alone));
        }
    }
    // A board that moves is served by its envelope, on the lattice of its own distance's band
    // (it ends the span between 0.25 and 0.4 m away: distant).
    let lambda = model.wavelength();
    let radius = fast
        .moving_neighbour_expansion_radius(0)
        .expect("one neighbour");
    let want = 1.0 / DISTANT_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS;
    assert!(
        (lambda / radius - want).abs() < 1e-9,
        "λ/{}",
        lambda / radius
    );
    println!(
        "passing board: worst |F − F_true| / mg = {worst:.2e} (direct sums at positions between the ends {worst_exact:.2e}); the board changes the force by up to {effect:.2} mg"
    );
    assert!(effect > 0.5, "the passing board must matter here: {effect}");
    assert!(worst < 2.5e-2, "{worst}");
    // The direct sums take the board at its true position: only rounding is left.
    assert!(worst_exact < 1e-9, "{worst_exact}");
    // A board standing still over the span: as set with `set_neighbours`.
    let still = NeighbourBoard {
        field: &own,
        frame: frame_at(0.0).1,
    };
    let mut held = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    held.set_neighbours(&[still]).unwrap();
    let mut spanned = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    spanned
        .set_neighbours_over(
            [1.0, 1.01],
            &[NeighbourSpan {
                start: still,
                end: still,
                scale,
            }],
        )
        .unwrap();
    spanned.set_evaluation_time(1.005);
    let (a, b) = (
        held.radiation_force_fast(r),
        spanned.radiation_force_fast(r),
    );
    let gap = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() / w;
    assert!(gap < 1e-12, "{gap}");
}

/// A bead ringing across the face between two cells of a moving board's lattice keeps the node
/// that served it while it is within the radius ρ (the farthest the nearest node can be) instead
/// of a new share at each crossing, and the force there stays within the passing board's bound
/// of the board where it truly is; beyond ρ the nearest node serves.
#[test]
fn a_bead_crossing_a_cell_face_keeps_its_moving_neighbours_node() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let w = weight(&bead);
    let gorkov = Gorkov::new(&bead, &model).unwrap();
    let cfg = BeadConfig::for_model(&model);
    let mut fast =
        BeadSim::new(&board, &model, &bead, &trap.activations, cfg, at_rest(eq)).unwrap();
    // The passing board, over one robot step.
    let frame_at = |t: f64| framed(&board, &model, (0.0, passing_at(t)), &trap.activations);
    let own = frame_at(0.0).0;
    let end = |t: f64| NeighbourBoard {
        field: &own,
        frame: frame_at(t).1,
    };
    let span = NeighbourSpan {
        start: end(0.0),
        end: end(0.01),
        scale: [C64::new(1.0, 0.0); 2],
    };
    fast.set_neighbours_over([0.0, 0.01], &[span]).unwrap();
    let t = 0.005;
    fast.set_evaluation_time(t);
    let (p, normals) = placed(&board, 0.0, passing_at(t));
    let truth = ArrayField::from_sources(&model, &p, &normals, None, &trap.activations).unwrap();
    let rho = fast.moving_neighbour_expansion_radius(0).unwrap();
    let h = 2.0 * rho / 3f64.sqrt();
    // Node A nearest the trap; the face to +x half a spacing on.
    let a = [0.0, 0.0, eq].map(|x| (x / h).round() * h);
    let across = |dx: f64| [a[0] + 0.5 * h + dx, a[1], a[2]];
    let mut worst = 0.0f64;
    let mut force_at = |fast: &mut BeadSim, r: [f64; 3]| {
        let f = fast.radiation_force_fast(r);
        let mut d = trap.field.derivs(r);
        d += truth.derivs(r);
        let ft = gorkov.force(&d);
        worst = worst.max((0..3).map(|i| (f[i] - ft[i]).powi(2)).sum::<f64>().sqrt() / w);
        fast.moving_neighbour_expansion_centre(0)
    };
    assert_eq!(force_at(&mut fast, across(-0.1 * h)), Some(a));
    // Back and forth across the face, up to 0.7 h from A (< ρ = 0.87 h): A serves throughout.
    for dx in [0.1, -0.1, 0.2, -0.2, 0.1] {
        assert_eq!(force_at(&mut fast, across(dx * h)), Some(a), "{dx}");
    }
    // 0.95 h from A: beyond ρ, so the nearest node, one spacing along x.
    let b = [a[0] + h, a[1], a[2]];
    assert_eq!(force_at(&mut fast, across(0.45 * h)), Some(b));
    // And B keeps serving back across the face.
    assert_eq!(force_at(&mut fast, across(-0.2 * h)), Some(b));
    println!("across a face: worst |F − F_true| / mg = {worst:.2e}");
    assert!(worst < 2.5e-2, "{worst}");
}

/// Boards handed on as the twin's run loop hands them (one shared field while the drive holds,
/// a new one when it changes, placed by a frame each step) are felt exactly as boards given
/// afresh each step (equal fields, never shared, compared in full): a board that drives past,
/// stops, changes its drive while it stands and drives on gives the same forces to the bit at
/// every instant.
#[test]
fn shared_boards_are_felt_as_boards_compared_in_full() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let st = at_rest(eq);
    let cfg = BeadConfig::for_model(&model);
    let mut shared = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    let mut compared = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, st).unwrap();
    // Where the board is at the end of each 10 ms step: moving, standing for four steps, moving.
    let x_at = |step: i32| 0.0044 * f64::from(step.clamp(-8, 0) + (step - 4).max(0));
    let turned: Vec<Activation> = trap
        .activations
        .iter()
        .map(|a| Activation {
            amplitude: a.amplitude,
            phase: a.phase + 0.3,
        })
        .collect();
    let place = |x: f64| framed(&board, &model, (0.0, [x, 0.25, 0.0]), &trap.activations).1;
    let (plain, other) = (
        framed(&board, &model, (0.0, [0.0; 3]), &trap.activations).0,
        framed(&board, &model, (0.0, [0.0; 3]), &turned).0,
    );
    let r = [2e-5, -1e-5, eq];
    for step in -8..8 {
        let (t0, t1) = (f64::from(step) * 0.01, f64::from(step + 1) * 0.01);
        // The drive turns while the board stands (steps 2 and 3).
        let (field, acts) = if step == 2 || step == 3 {
            (&other, &turned)
        } else {
            (&plain, &trap.activations)
        };
        let fresh = [0, 1].map(|_| driven(&model, field, acts));
        let frames = [place(x_at(step)), place(x_at(step + 1))];
        shared
            .set_neighbours_over([t0, t1], &[span([field, field], frames)])
            .unwrap();
        compared
            .set_neighbours_over([t0, t1], &[span([&fresh[0], &fresh[1]], frames)])
            .unwrap();
        for q in 0..=4 {
            let t = t0 + f64::from(q) * 2.5e-3;
            shared.set_evaluation_time(t);
            compared.set_evaluation_time(t);
            let (a, b) = (
                shared.radiation_force_fast(r),
                compared.radiation_force_fast(r),
            );
            assert_eq!(
                a.map(f64::to_bits),
                b.map(f64::to_bits),
                "step {step}, t {t}"
            );
        }
    }
}

/// A neighbour placed by a frame that is not finite, or in another medium, is refused with an
/// error naming it, and the bead goes on feeling the boards it felt, to the bit.
#[test]
fn a_refused_neighbour_leaves_the_last_ones_in_force() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let cfg = BeadConfig::for_model(&model);
    let (_, l) = layouts(&board, &model, &trap)
        .pop()
        .expect("two-neighbour layout");
    let mut s = BeadSim::new(&board, &model, &bead, &trap.activations, cfg, at_rest(eq)).unwrap();
    s.set_neighbours(&boards(&l)).unwrap();
    let r = [1e-5, 0.0, eq];
    let before = s.radiation_force_fast(r);
    let mut lost = boards(&l);
    lost[1].frame.shift.x = f64::NAN;
    match s.set_neighbours(&lost) {
        Err(AcousticsError::NonFinite { context }) => assert!(context.contains("neighbour 1")),
        other => panic!("a NaN frame was taken: {other:?}"),
    }
    let mut warm = model;
    warm.medium.sound_speed += 5.0;
    let elsewhere = framed(&board, &warm, (0.0, [0.0, 0.25, 0.0]), &trap.activations);
    let mixed = [
        boards(&l)[0],
        NeighbourBoard {
            field: &elsewhere.0,
            frame: elsewhere.1,
        },
    ];
    assert!(matches!(
        s.set_neighbours(&mixed),
        Err(AcousticsError::InvalidParameter {
            name: "neighbour wavenumber",
            ..
        })
    ));
    assert_eq!(s.neighbour_count(), 2);
    assert_eq!(s.radiation_force_fast(r), before);
}
