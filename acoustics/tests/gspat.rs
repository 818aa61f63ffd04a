//! GS-PAT reaches its targets. Tolerances below are measured (printed) and asserted with margin.
use acoustics::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_points(rng: &mut ChaCha8Rng, n: usize, spread: f64, z: (f64, f64)) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.random_range(-spread..spread),
                rng.random_range(-spread..spread),
                rng.random_range(z.0..z.1),
            ]
        })
        .collect()
}

/// Achieved |p|/target at each point, for the board the solution was made for.
fn ratios(
    board: &Board,
    m: &Acoustic,
    acts: &[Activation],
    pts: &[[f64; 3]],
    targets: &[f64],
) -> Vec<f64> {
    let f = ArrayField::new(board, m, acts).unwrap();
    pts.iter()
        .zip(targets)
        .map(|(p, t)| f.pressure(*p).norm() / t)
        .collect()
}

fn spread(r: &[f64]) -> f64 {
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    r.iter().map(|v| (v / mean - 1.0).abs()).fold(0.0, f64::max)
}

/// The closed form for one point gives GS-PAT's phases to rounding, the same bytes once
/// quantised, off-axis and low over the board (where transducers see the point from the side),
/// with weaker transducers, where some transducers are behind the point (silent, phase 0), and
/// with pistons wide enough (k·a = 5.1) that the directivity turns negative at wide angles.
#[test]
fn the_single_focus_is_gs_pats_one_point_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut weak = Board::acoustobots_8x8();
    for t in weak.transducers.iter_mut().step_by(7) {
        t.amplitude_gain = 0.4;
    }
    let mut wide = Acoustic::default();
    wide.transducer.piston_radius = 0.007;
    // J1's first zero: beyond it (q = (k·a·sin θ)² > 3.8317²) the piston's directivity is negative.
    let sidelobe = |m: &Acoustic, b: &Board, p: [f64; 3]| {
        let ka = m.wavenumber() * m.transducer.piston_radius;
        b.transducers.iter().any(|t| {
            let d: Vec<f64> = (0..3).map(|i| p[i] - t.position[i]).collect();
            let r2: f64 = d.iter().map(|x| x * x).sum();
            let z: f64 = (0..3).map(|i| d[i] * t.normal[i]).sum();
            z > 0.0 && ka * ka * (1.0 - z * z / r2) > 3.8317f64.powi(2)
        })
    };
    let mut worst = 0.0f64;
    let mut negative = 0;
    // The pair 0.1 m apart: points above the top board are behind its faces.
    for (b, m) in [
        (weak, Acoustic::default()),
        (Board::openmpd_pair(0.1), Acoustic::default()),
        (Board::acoustobots_8x8(), wide),
    ] {
        let mut s = GsPat::new(&b, &m).unwrap();
        for p in random_points(&mut rng, 200, 0.06, (0.004, 0.2)) {
            negative += sidelobe(&m, &b, p) as usize;
            let closed = s.single_focus(p).unwrap();
            let solved = s.solve(&[p], &[1000.0], &GsPatOptions::default()).unwrap();
            for (c, g) in closed.iter().zip(&solved) {
                assert_eq!(c.amplitude, 1.0);
                let d = (c.phase - g.phase).rem_euclid(std::f64::consts::TAU);
                worst = worst.max(d.min(std::f64::consts::TAU - d));
                assert!(
                    c.phase.abs() <= std::f64::consts::PI,
                    "{} not wrapped",
                    c.phase
                );
            }
            let opts = QuantiseOptions::default();
            let (qc, qs) = (
                quantise(&b, &closed, opts).unwrap(),
                quantise(&b, &solved, opts).unwrap(),
            );
            assert_eq!(qc.phase, qs.phase, "quantised phases differ at {p:?}");
        }
    }
    println!(
        "single focus against GS-PAT's one point: largest phase difference {worst:.2e} rad \
         ({negative} points with a transducer in its sidelobe)"
    );
    assert!(worst < 1e-12, "{worst}");
    assert!(
        negative > 20,
        "the wide pistons' sidelobes were not reached: {negative}"
    );
    // Behind every face: the solver's error.
    let s = GsPat::new(&Board::acoustobots_8x8(), &Acoustic::default()).unwrap();
    let behind = s.single_focus([0.0, 0.0, -0.05]).unwrap_err().to_string();
    let solved = GsPat::new(&Board::acoustobots_8x8(), &Acoustic::default())
        .unwrap()
        .solve(&[[0.0, 0.0, -0.05]], &[1.0], &GsPatOptions::default())
        .unwrap_err()
        .to_string();
    assert_eq!(behind, solved);
    assert!(s.single_focus([0.0, 0.0, f64::NAN]).is_err());
}

#[test]
fn one_point_is_the_single_focus_and_hits_the_target() {
    let b = Board::acoustobots_8x8();
    let m = Acoustic::default();
    let mut s = GsPat::new(&b, &m).unwrap();
    let p = [0.004, -0.002, 0.05];
    let single = s.single_focus(p).unwrap();
    let ph = s.solve(&[p], &[1.0], &GsPatOptions::default()).unwrap();
    let f1 = ArrayField::new(&b, &m, &single).unwrap().pressure(p).norm();
    let f2 = ArrayField::new(&b, &m, &ph).unwrap().pressure(p).norm();
    assert!((f1 - f2).abs() < 1e-9 * f1);
    // Amplitude mode: a reachable target is met exactly (single point, no crosstalk).
    let amp = s
        .solve(
            &[p],
            &[0.5 * f1],
            &GsPatOptions {
                mode: AmplitudeMode::Amplitude,
                iterations: 20,
                weighted: false,
            },
        )
        .unwrap();
    let r = ratios(&b, &m, &amp, &[p], &[0.5 * f1]);
    println!("1 point, amplitude mode: |p|/target = {:.6}", r[0]);
    assert!((r[0] - 1.0).abs() < 1e-9);
}

fn separated_points(
    rng: &mut ChaCha8Rng,
    n: usize,
    spread: f64,
    z: (f64, f64),
    min_sep: f64,
) -> Vec<[f64; 3]> {
    let mut v: Vec<[f64; 3]> = Vec::new();
    while v.len() < n {
        let p = random_points(rng, 1, spread, z)[0];
        if v.iter().all(|q| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
                >= min_sep
        }) {
            v.push(p);
        }
    }
    v
}

/// Worst |p|/target − 1 over 20 random problems, for (plain GS-PAT, weighted extension), in
/// amplitude mode with reachable targets, and the phase-only uniformity (max deviation from the mean).
fn measure(
    board: &Board,
    n: usize,
    spread_xy: f64,
    z: (f64, f64),
    min_sep: f64,
    target: f64,
    seed: u64,
) -> [f64; 3] {
    let m = Acoustic::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = GsPat::new(board, &m).unwrap();
    let mut worst = [0.0f64; 3];
    for _ in 0..20 {
        let pts = separated_points(&mut rng, n, spread_xy, z, min_sep);
        let targets: Vec<f64> = (0..n)
            .map(|_| target * rng.random_range(0.8..1.2))
            .collect();
        for (k, weighted) in [false, true].into_iter().enumerate() {
            let o = GsPatOptions {
                mode: AmplitudeMode::Amplitude,
                iterations: 20,
                weighted,
            };
            let acts = s.solve(&pts, &targets, &o).unwrap();
            let r = ratios(board, &m, &acts, &pts, &targets);
            worst[k] = worst[k].max(r.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max));
        }
        let eq = vec![1.0; n];
        let acts = s.solve(&pts, &eq, &GsPatOptions::default()).unwrap();
        worst[2] = worst[2].max(spread(&ratios(board, &m, &acts, &pts, &eq)));
    }
    println!(
        "{n} points on {} transducers: worst |p|/target error: plain {:.3}, weighted {:.4}; phase-only uniformity {:.3}",
        board.len(), worst[0], worst[1], worst[2]
    );
    worst
}

/// 4 points (≥ 2 cm apart, 5–8 cm up) on the 8×8 board, 32 points (≥ 2 cm apart) between two
/// 16×16 boards (the paper's 512-transducer case). Measured worst errors are printed; asserted
/// bounds are those measurements with margin (see the crate README).
#[test]
fn four_and_thirty_two_points_reach_their_targets() {
    let w4 = measure(
        &Board::acoustobots_8x8(),
        4,
        0.02,
        (0.05, 0.08),
        0.02,
        300.0,
        42,
    );
    let w32 = measure(
        &Board::openmpd_pair(0.2388),
        32,
        0.06,
        (0.06, 0.18),
        0.02,
        300.0,
        43,
    );
    assert!(w4[0] < 0.65, "plain 4: {w4:?}");
    assert!(w4[1] < 0.03, "weighted 4: {w4:?}");
    assert!(w32[0] < 1.5, "plain 32: {w32:?}");
    assert!(w32[1] < 0.15, "weighted 32: {w32:?}");
}

#[test]
fn batch_solves_equal_single_solves() {
    let b = Board::openmpd_16x16();
    let m = Acoustic::default();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let problems: Vec<gspat::Problem> = (0..8)
        .map(|_| gspat::Problem {
            points: random_points(&mut rng, 8, 0.03, (0.05, 0.1)),
            targets: vec![1.0; 8],
        })
        .collect();
    let opts = GsPatOptions::default();
    let batch = gspat::solve_batch(&b, &m, &problems, &opts).unwrap();
    let mut s = GsPat::new(&b, &m).unwrap();
    for (p, sol) in problems.iter().zip(&batch) {
        assert_eq!(&s.solve(&p.points, &p.targets, &opts).unwrap(), sol);
    }
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let b = Board::acoustobots_8x8();
    let mut s = GsPat::new(&b, &Acoustic::default()).unwrap();
    let o = GsPatOptions::default();
    assert!(s.solve(&[], &[], &o).is_err());
    assert!(s.solve(&[[0.0, 0.0, 0.05]], &[1.0, 2.0], &o).is_err());
    assert!(s.solve(&[[0.0, 0.0, f64::NAN]], &[1.0], &o).is_err());
    assert!(s.solve(&[[0.0, 0.0, 0.05]], &[-1.0], &o).is_err());
    assert!(s.solve(&[b.transducers[3].position], &[1.0], &o).is_err());
}
