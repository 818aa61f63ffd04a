//! The fast path with neighbouring boards (own field from the cache, neighbours' field from a
//! local Taylor expansion) agrees with the exact total force, and a 1 s trajectory with the exact
//! one.
mod common;

use acoustics::*;
use common::{placed, trap_at, weight};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type Layout = Vec<(Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<Activation>)>;

/// Cases: a side-by-side neighbour 0.25 m away along y driving its own 2 cm trap; the same plus a
/// facing board 6 cm above (random drive at half amplitude).
fn layouts(board: &Board, trap: &Trap) -> Vec<(&'static str, Layout)> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (p1, n1) = placed(board, 0.0, [0.0, 0.25, 0.0]);
    let (p2, n2) = placed(board, std::f64::consts::PI, [0.0, 0.0, 0.06]);
    let a2: Vec<Activation> = (0..p2.len())
        .map(|_| Activation {
            amplitude: rng.random_range(0.2..0.5),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        })
        .collect();
    let side = (p1, n1, trap.activations.clone());
    vec![
        ("neighbour at 0.25 m", vec![side.clone()]),
        (
            "neighbour at 0.25 m + facing board at 6 cm",
            vec![side, (p2, n2, a2)],
        ),
    ]
}

fn boards(l: &Layout) -> Vec<NeighbourBoard<'_>> {
    l.iter()
        .map(|(p, n, a)| NeighbourBoard {
            positions: p,
            normals: n,
            gains: None,
            activations: a,
        })
        .collect()
}

/// A neighbour that changes its drive has its share of the expansion made again about the same
/// centre, the others' kept: the force equals that of an expansion built afresh from the new
/// neighbours about that centre, to the bit.
#[test]
fn a_changed_neighbour_is_expanded_again_and_the_others_are_kept() {
    let (board, model, bead, trap, eq) = trap_at(0.02);
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq),
        velocity: Vector3::zeros(),
    };
    let cfg = BeadConfig::for_model(&model);
    let (_, l) = layouts(&board, &trap).pop().expect("two-neighbour layout");
    let mut changed = l.clone();
    for a in changed[1].2.iter_mut() {
        a.phase += 0.4;
    }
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
    let radius = NEIGHBOUR_RECENTRE_WAVELENGTHS * lambda;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (name, l) in layouts(&board, &trap) {
        let st = BeadState {
            t: 0.0,
            position: Vector3::new(0.0, 0.0, eq),
            velocity: Vector3::zeros(),
        };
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
            1.0 / NEIGHBOUR_RECENTRE_WAVELENGTHS
        );
        assert!(worst < 5e-3, "{name}: {worst}");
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
    for (name, l) in layouts(&board, &trap) {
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
