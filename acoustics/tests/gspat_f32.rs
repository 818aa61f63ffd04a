//! The f32 SIMD solver against the f64 one: the same activations to f32 accuracy and the same
//! pressures at the points, on every shipped board, in both amplitude modes, with the code
//! compiled for this CPU and the portable code alike. Errors are printed (measured) and
//! asserted with margin.
use acoustics::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn problem(rng: &mut ChaCha8Rng, n: usize, spread: f64, z: (f64, f64)) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            let x = rng.random_range(-spread..spread);
            let y = rng.random_range(-spread..spread);
            [x, y, rng.random_range(z.0..z.1)]
        })
        .collect()
}

fn boards() -> Vec<(&'static str, Board, (f64, f64))> {
    vec![
        ("8x8", Board::acoustobots_8x8(), (0.03, 0.10)),
        ("16x16", Board::openmpd_16x16(), (0.03, 0.15)),
        ("pair", Board::openmpd_pair(0.2388), (0.06, 0.18)),
    ]
}

/// Largest |a − b| of the complex drives, and of |p|/target at the points under the f64 field.
fn compare(
    board: &Board,
    m: &Acoustic,
    a: &[Activation],
    b: &[Activation],
    pts: &[[f64; 3]],
    t: &[f64],
) -> (f64, f64) {
    let c = |v: &Activation| C64::from_polar(v.amplitude, v.phase);
    let drive = a
        .iter()
        .zip(b)
        .map(|(x, y)| (c(x) - c(y)).norm())
        .fold(0.0, f64::max);
    let fa = ArrayField::new(board, m, a).unwrap();
    let fb = ArrayField::new(board, m, b).unwrap();
    let p = pts
        .iter()
        .zip(t)
        .map(|(p, t)| ((fa.pressure(*p).norm() - fb.pressure(*p).norm()) / t).abs())
        .fold(0.0, f64::max);
    (drive, p)
}

#[test]
fn f32_solutions_match_f64_on_every_board_and_mode() {
    let m = Acoustic::default();
    let detected = Isa::detect();
    println!("this CPU: {}", detected.name());
    for (name, b, z) in boards() {
        let mut exact = GsPat::new(&b, &m).unwrap();
        let mut fast = GsPatF32::new(&b, &m).unwrap();
        let mut plain = GsPatF32::with_isa(&b, &m, Isa::portable()).unwrap();
        assert_eq!(fast.isa(), detected);
        for mode in [AmplitudeMode::PhaseOnly, AmplitudeMode::Amplitude] {
            let opts = GsPatOptions {
                mode,
                ..GsPatOptions::default()
            };
            for n in [1usize, 8, 32] {
                let mut rng = ChaCha8Rng::seed_from_u64(n as u64 + 17);
                let (mut worst_drive, mut worst_p) = ([0.0f64; 2], [0.0f64; 2]);
                for _ in 0..5 {
                    let pts = problem(&mut rng, n, 0.04, z);
                    // Reachable in amplitude mode: 2 kPa spread over the points.
                    let t = vec![2000.0 / (n as f64).sqrt(); n];
                    let want = exact.solve(&pts, &t, &opts).unwrap();
                    for (k, s) in [&mut fast, &mut plain].into_iter().enumerate() {
                        let got = s.solve(&pts, &t, &opts).unwrap();
                        assert_eq!(got.len(), b.len());
                        let (d, p) = compare(&b, &m, &want, &got, &pts, &t);
                        worst_drive[k] = worst_drive[k].max(d);
                        worst_p[k] = worst_p[k].max(p);
                    }
                }
                println!(
                    "{name} {mode:?} N{n}: drive error {:.2e} ({} code), {:.2e} (portable); \
                     |p|/target error {:.2e}, {:.2e}",
                    worst_drive[0],
                    detected.name(),
                    worst_drive[1],
                    worst_p[0],
                    worst_p[1]
                );
                let (worst_drive, worst_p) = (
                    worst_drive[0].max(worst_drive[1]),
                    worst_p[0].max(worst_p[1]),
                );
                assert!(
                    worst_drive < 5e-3,
                    "{name} {mode:?} N{n}: drive {worst_drive}"
                );
                assert!(worst_p < 3e-3, "{name} {mode:?} N{n}: pressure {worst_p}");
            }
        }
    }
}

#[test]
fn the_f32_solver_refuses_what_the_f64_one_refuses() {
    let b = Board::acoustobots_8x8();
    let m = Acoustic::default();
    let mut s = GsPatF32::new(&b, &m).unwrap();
    let opts = GsPatOptions::default();
    assert!(s.solve(&[], &[], &opts).is_err());
    assert!(s.solve(&[[0.0, 0.0, 0.05]], &[1.0, 2.0], &opts).is_err());
    assert!(s.solve(&[[0.0, 0.0, 0.05]], &[-1.0], &opts).is_err());
    assert!(s.solve(&[[f64::NAN, 0.0, 0.05]], &[1.0], &opts).is_err());
    let e = s.solve(&[[0.0, 0.0, -0.05]], &[1.0], &opts).unwrap_err();
    assert!(e.to_string().contains("behind every transducer"), "{e}");
    let weighted = GsPatOptions {
        weighted: true,
        ..opts
    };
    assert!(s.solve(&[[0.0, 0.0, 0.05]], &[1.0], &weighted).is_err());
    // A piston too large for the f32 directivity series is refused at construction.
    let mut big = m;
    big.transducer.piston_radius = 0.01;
    assert!(GsPatF32::new(&b, &big).is_err());
}
