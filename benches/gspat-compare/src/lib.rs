//! GS-PAT on equal terms: `acoustics::GsPat` beside autd3-gain-holo 38.1.0's `GSPAT`.
//!
//! Both solve the same points (fixed seed) on the same transducer positions with the same
//! iteration count (20) and the same amplitude rule, single-threaded, and both read out every
//! drive. The common model for the comparison is autd3's: 40 kHz, c0 = 340 m/s and
//! P_ref = T4010A1_AMPLITUDE / 4π = 4.386 Pa·m, so a target in Pa means the same to both and the
//! clamping of amplitudes to 1 (full drive) happens at the same place.
//!
//! Amplitude mode: ours `AmplitudeMode::Amplitude` (A_t = min(|h_t|, 1)); autd3
//! `EmissionConstraint::Clamp(Intensity::MIN, Intensity::MAX)` (intensity = round(255·|q_t|),
//! clamped to 0..=255): the same rule, autd3's quantised to 8 bits (and its phases too).
//!
//! Differences that remain: autd3 is f32 and assumes omnidirectional transducers (`Sphere`,
//! D = 1); ours is f64 with the 4.5 mm piston directivity D = 2J1(ka sinθ)/(ka sinθ), and returns
//! continuous activations. autd3's loop does one more R·p product than ours (21 vs 20) for the
//! same 20 phase updates; it rebuilds its propagation matrix on every call, as ours does.

use std::num::NonZeroUsize;

use acoustics::{Acoustic, Activation, AmplitudeMode, ArrayField, Board, GsPat, GsPatOptions};
use autd3_core::{
    common::{mm, METER, T4010A1_AMPLITUDE},
    environment::Environment,
    firmware::{Drive, Intensity},
    gain::{Gain, GainCalculator, GainCalculatorGenerator, TransducerMask},
    geometry::{Device, Geometry, Point3, Transducer, UnitQuaternion, Vector3},
};
use autd3_gain_holo::{EmissionConstraint, GSPATOption, Pa, GSPAT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// GS-PAT iterations for both libraries.
pub const ITERATIONS: usize = 20;
/// Target |p| at every point, Pa (under the common model below).
pub const TARGET_PA: f64 = 500.0;
/// Separation of the two facing 16×16 boards of the 512-transducer case, m.
pub const PAIR_SEPARATION: f64 = 0.2388;
/// Smallest distance between two points of a problem, m.
pub const MIN_SEPARATION: f64 = 0.02;

/// autd3's transducer amplitude in our units: P0 = T4010A1_AMPLITUDE / 4π (Pa·mm) → Pa·m.
pub fn autd3_p_ref() -> f64 {
    (T4010A1_AMPLITUDE / mm) as f64 / (4.0 * std::f64::consts::PI) / 1000.0
}

/// The common model: our piston model with autd3's sound speed (340 m/s) and transducer amplitude.
pub fn common_model() -> Acoustic {
    let mut m = Acoustic::default();
    m.medium.sound_speed = (Environment::new().sound_speed / METER) as f64;
    m.transducer.p_ref = autd3_p_ref();
    m
}

/// The common model with a vanishing piston radius: D = 1, autd3's `Sphere` directivity.
pub fn sphere_model() -> Acoustic {
    let mut m = common_model();
    m.transducer.piston_radius = 1e-9;
    m
}

/// Our GS-PAT options for the comparison.
pub fn our_options() -> GsPatOptions {
    GsPatOptions {
        iterations: ITERATIONS,
        mode: AmplitudeMode::Amplitude,
        weighted: false,
    }
}

/// autd3's GSPAT options for the comparison.
pub fn autd3_options() -> GSPATOption {
    GSPATOption {
        repeat: NonZeroUsize::new(ITERATIONS).expect("ITERATIONS > 0"),
        constraint: EmissionConstraint::Clamp(Intensity::MIN, Intensity::MAX),
    }
}

/// One benchmark case: a board and the box its points are drawn from.
#[derive(Debug, Clone)]
pub struct Case {
    pub label: &'static str,
    pub board: Board,
    /// x and y range (±, m) and z range (m) of the points.
    pub half_width: f64,
    pub z: (f64, f64),
}

/// 64 (8×8 at 10.5 mm), 256 (16×16 at 10.5 mm), 512 (two 16×16 facing, 0.2388 m apart).
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            label: "64 (8×8)",
            board: Board::acoustobots_8x8(),
            half_width: 0.04,
            z: (0.03, 0.08),
        },
        Case {
            label: "256 (16×16)",
            board: Board::openmpd_16x16(),
            half_width: 0.06,
            z: (0.03, 0.15),
        },
        Case {
            label: "512 (2×16×16 facing)",
            board: Board::openmpd_pair(PAIR_SEPARATION),
            half_width: 0.06,
            z: (0.06, 0.18),
        },
    ]
}

/// `n` random points in the case's box, pairwise ≥ `MIN_SEPARATION` apart (fixed seed).
pub fn points(case: &Case, n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts: Vec<[f64; 3]> = Vec::with_capacity(n);
    let mut tries = 0usize;
    while pts.len() < n {
        tries += 1;
        assert!(tries < 1_000_000, "cannot place {n} points ≥ 2 cm apart");
        let p = [
            rng.random_range(-case.half_width..case.half_width),
            rng.random_range(-case.half_width..case.half_width),
            rng.random_range(case.z.0..case.z.1),
        ];
        let far = pts.iter().all(|q| {
            let d2: f64 = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum();
            d2 >= MIN_SEPARATION * MIN_SEPARATION
        });
        if far {
            pts.push(p);
        }
    }
    pts
}

/// The same transducer positions as `board`, in mm, as an autd3 geometry (one device per ≤ 256
/// transducers with a common normal; rotation from +z to that normal).
pub fn autd3_geometry(board: &Board) -> Geometry {
    let mut devices = Vec::new();
    let mut start = 0;
    while start < board.len() {
        let normal = board.transducers[start].normal;
        let mut end = start;
        while end < board.len() && end - start < 256 && board.transducers[end].normal == normal {
            end += 1;
        }
        let n = Vector3::new(normal[0] as f32, normal[1] as f32, normal[2] as f32);
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &n).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI)
        });
        let trs = board.transducers[start..end]
            .iter()
            .map(|t| Transducer::new(to_autd3_point(t.position)))
            .collect();
        devices.push(Device::new(rot, trs));
        start = end;
    }
    Geometry::new(devices)
}

/// Metres (ours) → autd3's length unit (mm).
pub fn to_autd3_point(p: [f64; 3]) -> Point3 {
    let f = |v: f64| (v * 1000.0) as f32 * mm;
    Point3::new(f(p[0]), f(p[1]), f(p[2]))
}

/// The foci of a problem for autd3.
pub fn autd3_foci(points: &[[f64; 3]], target: f64) -> Vec<(Point3, autd3_gain_holo::Amplitude)> {
    points
        .iter()
        .map(|&p| (to_autd3_point(p), target as f32 * Pa))
        .collect()
}

/// One autd3 GSPAT solve; every drive is written into `out` (cleared first).
pub fn autd3_solve(
    geometry: &Geometry,
    env: &Environment,
    foci: Vec<(Point3, autd3_gain_holo::Amplitude)>,
    option: GSPATOption,
    out: &mut Vec<Drive>,
) {
    out.clear();
    let mut g = GSPAT::new(foci, option)
        .init(geometry, env, &TransducerMask::AllEnabled)
        .expect("autd3 GSPAT init");
    for dev in geometry.iter() {
        let calc = g.generate(dev);
        out.extend(dev.iter().map(|tr| calc.calc(tr)));
    }
}

/// autd3 drives as our activations: amplitude = intensity / 255, phase = byte · 2π / 256.
pub fn drives_to_activations(drives: &[Drive]) -> Vec<Activation> {
    drives
        .iter()
        .map(|d| Activation {
            amplitude: d.intensity.0 as f64 / 255.0,
            phase: d.phase.radian() as f64,
        })
        .collect()
}

/// Our activations rounded to 8 bits as autd3 does (256 phase levels, 255 amplitude steps).
pub fn quantise_8bit(acts: &[Activation]) -> Vec<Activation> {
    let tau = std::f64::consts::TAU;
    acts.iter()
        .map(|a| Activation {
            amplitude: (a.amplitude * 255.0).round().clamp(0.0, 255.0) / 255.0,
            phase: (a.phase / tau * 256.0).round().rem_euclid(256.0) * tau / 256.0,
        })
        .collect()
}

/// |p|/target at each point under `model` for these activations.
pub fn ratios(
    board: &Board,
    model: &Acoustic,
    acts: &[Activation],
    points: &[[f64; 3]],
    target: f64,
) -> Vec<f64> {
    let f = ArrayField::new(board, model, acts).expect("valid activations");
    points
        .iter()
        .map(|&p| f.pressure(p).norm() / target)
        .collect()
}

/// Mean, min and max of |p|/target.
#[derive(Debug, Clone, Copy)]
pub struct Quality {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

impl Quality {
    pub fn of(r: &[f64]) -> Quality {
        Quality {
            mean: r.iter().sum::<f64>() / r.len() as f64,
            min: r.iter().copied().fold(f64::INFINITY, f64::min),
            max: r.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

impl std::fmt::Display for Quality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.3} ({:.3}–{:.3})", self.mean, self.min, self.max)
    }
}

/// Our solve under `model` (single-threaded).
pub fn ours_solve(board: &Board, model: &Acoustic, points: &[[f64; 3]]) -> Vec<Activation> {
    let mut s = GsPat::new(board, model).expect("solver");
    s.solve(points, &vec![TARGET_PA; points.len()], &our_options())
        .expect("solve")
}

/// The same with the f32 SIMD solver.
pub fn ours_solve_f32(board: &Board, model: &Acoustic, points: &[[f64; 3]]) -> Vec<Activation> {
    let mut s = acoustics::GsPatF32::new(board, model).expect("solver");
    s.solve(points, &vec![TARGET_PA; points.len()], &our_options())
        .expect("solve")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_model_is_autd3s() {
        assert!((autd3_p_ref() - 4.3859).abs() < 1e-3, "{}", autd3_p_ref());
        assert_eq!(common_model().medium.sound_speed, 340.0);
    }

    #[test]
    fn geometry_matches_board() {
        for c in cases() {
            let g = autd3_geometry(&c.board);
            assert_eq!(g.num_transducers(), c.board.len());
            let mut i = 0;
            for dev in g.iter() {
                let n = c.board.transducers[i].normal;
                let ax = dev.axial_direction();
                assert!((ax.z - n[2] as f32).abs() < 1e-6);
                for tr in dev.iter() {
                    let p = c.board.transducers[i].position;
                    let q = tr.position();
                    assert!((q.x as f64 - p[0] * 1000.0).abs() < 1e-3);
                    assert!((q.z as f64 - p[2] * 1000.0).abs() < 1e-3);
                    i += 1;
                }
            }
        }
    }

    /// With D = 1 for both, the two libraries compute the same hologram up to f32 and 8 bits.
    #[test]
    fn same_algorithm_under_sphere_model() {
        let m = sphere_model();
        let env = Environment::new();
        for c in cases() {
            for n in [1usize, 8] {
                let pts = points(&c, n, 7);
                let g = autd3_geometry(&c.board);
                let mut d = Vec::new();
                autd3_solve(
                    &g,
                    &env,
                    autd3_foci(&pts, TARGET_PA),
                    autd3_options(),
                    &mut d,
                );
                let a = ratios(&c.board, &m, &drives_to_activations(&d), &pts, TARGET_PA);
                let o = ratios(
                    &c.board,
                    &m,
                    &ours_solve(&c.board, &m, &pts),
                    &pts,
                    TARGET_PA,
                );
                for (x, y) in a.iter().zip(&o) {
                    assert!((x - y).abs() < 0.03, "{} N{n}: autd3 {x} ours {y}", c.label);
                }
            }
        }
    }
}
