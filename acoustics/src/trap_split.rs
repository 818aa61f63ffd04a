//! The trap-split integrator: velocity Verlet with the trap's linear part integrated exactly.
//!
//! Near its trap the bead is a stiff oscillator, ẍ ≈ −A(x − c(t)), plus a small remainder g:
//! the trap's anharmonicity, gravity and drag, the neighbours' fields, the array's turning. With
//! A = R·diag(ω²)·Rᵀ (the trap's ω² along the array's axes, R the array's rotation) and c(t)
//! the trap centre in the world, one step is a Strang splitting (the impulse method of
//! Grubmüller et al. 1991 and Tuckerman et al. 1992): half a kick of g, the exact harmonic flow
//! about c(t) for the whole step, half a kick of g. One force evaluation a step, symmetric and
//! second order like Verlet, but its error scales with how far A is from the force's true
//! Jacobian, not with ω·dt: exact for a harmonic trap at any step, and velocity Verlet itself
//! (to rounding) when no trap is given (ω² = 0).
//!
//! Over a step the centre moves in a straight line from c(t₀) to c(t₁) and R is frozen at the
//! step's middle rotation; both are exact choices for the split (the remainder kick uses the
//! same A and c), so they only decide how small g is.

use nalgebra::{UnitQuaternion, Vector3};

/// A trap's linear part: the array-frame point the bead is pulled to (m) and ω² = k/m along the
/// array's x, y and z axes (1/s²). The default, no stiffness, makes the split velocity Verlet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinearTrap {
    pub centre: [f64; 3],
    pub omega2: [f64; 3],
}

impl LinearTrap {
    /// The amplitude of the bead's oscillation about the trap, m: the largest over the axes of
    /// √(y² + (ẏ/ω)²), for the array-frame offset y from the centre and the velocity ẏ relative
    /// to the array (both along the array's axes). Infinite where an axis has no stiffness, or
    /// for a state that is not finite.
    pub fn amplitude(&self, r: Vector3<f64>, w: Vector3<f64>) -> f64 {
        let mut a = 0.0f64;
        for i in 0..3 {
            let y = r[i] - self.centre[i];
            let ai = if self.omega2[i] > 0.0 {
                (y * y + w[i] * w[i] / self.omega2[i]).sqrt()
            } else {
                f64::INFINITY
            };
            // A non-finite state reads as infinitely far (`max` would pass over a NaN).
            a = a.max(if ai.is_nan() { f64::INFINITY } else { ai });
        }
        a
    }
}

/// The harmonic flow over one step `dt` along each axis, for ω² (≤ 0 taken as 0, a free drift):
/// y' = cos(ωdt)·y + sin(ωdt)/ω·ẏ, ẏ' = −ω·sin(ωdt)·y + cos(ωdt)·ẏ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow {
    dt: f64,
    /// ω² as given (what [`Flow::is`] compares) and as used (0 where not positive).
    omega2: [f64; 3],
    used: [f64; 3],
    cos: [f64; 3],
    sin_by_w: [f64; 3],
    w_sin: [f64; 3],
}

impl Flow {
    pub fn new(omega2: [f64; 3], dt: f64) -> Self {
        let mut f = Flow {
            dt,
            omega2,
            used: [0.0; 3],
            cos: [1.0; 3],
            sin_by_w: [dt; 3],
            w_sin: [0.0; 3],
        };
        for (i, &w2) in omega2.iter().enumerate() {
            // NaN and negative stiffness fall through to the drift.
            if w2 > 0.0 {
                let w = w2.sqrt();
                let (s, c) = (w * dt).sin_cos();
                (f.used[i], f.cos[i], f.sin_by_w[i], f.w_sin[i]) = (w2, c, s / w, w * s);
            }
        }
        f
    }

    /// Whether this is the flow of `omega2` over `dt`.
    pub fn is(&self, omega2: [f64; 3], dt: f64) -> bool {
        self.dt == dt && self.omega2 == omega2
    }

    /// (y, ẏ) carried over the step.
    fn apply(&self, y: Vector3<f64>, w: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let y1 = Vector3::from_fn(|i, _| self.cos[i] * y[i] + self.sin_by_w[i] * w[i]);
        let w1 = Vector3::from_fn(|i, _| self.cos[i] * w[i] - self.w_sin[i] * y[i]);
        (y1, w1)
    }

    /// The remainder g = a + diag(ω²)·y, in the trap's axes.
    fn remainder(&self, a: Vector3<f64>, y: Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| a[i] + self.used[i] * y[i])
    }
}

/// Where the trap is over a step: its world centre at both ends, and the rotation (array →
/// world) of its axes.
#[derive(Debug, Clone, Copy)]
pub struct StepTrap {
    pub c0: Vector3<f64>,
    pub c1: Vector3<f64>,
    pub axes: UnitQuaternion<f64>,
}

/// The rotation halfway between `q0` and `q1` (normalised mean, on the same hemisphere): within
/// O(θ³) of the slerp for a turn θ over the step.
pub fn mid_rotation(q0: &UnitQuaternion<f64>, q1: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let (a, b) = (q0.quaternion(), q1.quaternion());
    let b = if a.dot(b) < 0.0 { -b } else { *b };
    UnitQuaternion::new_normalize(a + b)
}

/// One step from (x, v) with the world acceleration `a0` there; `accel(x₁, v)` is the world
/// acceleration at the step's end for a predicted velocity (drag depends on it; predicted to
/// first order as Verlet does). Returns x₁, v₁ and the acceleration at x₁.
pub fn step(
    flow: &Flow,
    trap: &StepTrap,
    x: Vector3<f64>,
    v: Vector3<f64>,
    a0: Vector3<f64>,
    mut accel: impl FnMut(Vector3<f64>, Vector3<f64>) -> Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let h = 0.5 * flow.dt;
    // Seven turns a step: as a matrix (one conversion, then nine products each way).
    let q = trap.axes.to_rotation_matrix();
    let qt = q.inverse();
    let u = (trap.c1 - trap.c0) / flow.dt;
    // In the trap's axes, relative to its centre moving at u (c̈ = 0, so ÿ = ẍ).
    let y0 = qt * (x - trap.c0);
    let g0 = flow.remainder(qt * a0, y0);
    let (y1, w1) = flow.apply(y0, qt * (v - u) + h * g0);
    let x1 = trap.c1 + q * y1;
    let a1 = accel(x1, u + q * (w1 + h * g0));
    let g1 = flow.remainder(qt * a1, y1);
    (x1, u + q * (w1 + h * g1), a1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotation() -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1)
    }

    /// A harmonic trap with axes `q`, centre moving at constant velocity: the exact state at t.
    fn harmonic_exact(
        omega2: [f64; 3],
        q: &UnitQuaternion<f64>,
        c: impl Fn(f64) -> Vector3<f64>,
        u: Vector3<f64>,
        (y0, w0): (Vector3<f64>, Vector3<f64>),
        t: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (mut y, mut w) = (Vector3::zeros(), Vector3::zeros());
        for i in 0..3 {
            let om = omega2[i].sqrt();
            y[i] = y0[i] * (om * t).cos() + w0[i] * (om * t).sin() / om;
            w[i] = -y0[i] * om * (om * t).sin() + w0[i] * (om * t).cos();
        }
        (c(t) + q * y, u + q * w)
    }

    /// For a purely harmonic, anisotropic, tilted trap whose centre drifts, the split is the
    /// exact solution at any step (to rounding), where Verlet at ω·dt = 0.6 is far off.
    #[test]
    fn a_harmonic_trap_is_integrated_exactly_at_a_long_step() {
        let omega2 = [731.0f64.powi(2), 380.0f64.powi(2), 170.0f64.powi(2)];
        let q = rotation();
        let u = Vector3::new(0.2, -0.05, 0.01);
        let c = |t: f64| Vector3::new(0.1, 0.2, 0.05) + t * u;
        let accel = |x: Vector3<f64>, t: f64| {
            let y = q.inverse_transform_vector(&(x - c(t)));
            q * Vector3::from_fn(|i, _| -omega2[i] * y[i])
        };
        let start = (
            Vector3::new(1e-3, -5e-4, 2e-4),
            Vector3::new(0.0, 0.02, -0.01),
        );
        let dt = 0.6 / 731.0;
        let flow = Flow::new(omega2, dt);
        let (mut x, mut v) = (c(0.0) + q * start.0, u + q * start.1);
        let mut a = accel(x, 0.0);
        let mut worst = 0.0f64;
        for n in 0..200 {
            let t0 = n as f64 * dt;
            let trap = StepTrap {
                c0: c(t0),
                c1: c(t0 + dt),
                axes: q,
            };
            (x, v, a) = step(&flow, &trap, x, v, a, |x1, _| accel(x1, t0 + dt));
            let (xe, ve) = harmonic_exact(omega2, &q, c, u, start, t0 + dt);
            worst = worst
                .max((x - xe).norm() / 1e-3)
                .max((v - ve).norm() / 0.73);
        }
        assert!(worst < 1e-11, "{worst:e}");
    }

    /// A Duffing trap (a cubic softening along each axis) with drag, its stiffness handed to the
    /// split 5 % off: the split converges at second order, and at ω·dt = 0.56 it is more than
    /// ten times nearer a fine Verlet reference than Verlet at 0.19, three times as many steps
    /// (measured: 5.6 µm against 129 µm after 0.25 s).
    #[test]
    fn an_anharmonic_trap_converges_at_second_order_and_beats_verlet_at_a_third_of_the_steps() {
        let omega2 = [731.0f64.powi(2), 400.0f64.powi(2), 600.0f64.powi(2)];
        let q = rotation();
        let c = Vector3::new(0.0, 0.0, 0.01);
        // The trap softens by a tenth at 0.6 mm and the stiffness handed to the split is 5 %
        // off, as a trap table interpolated between levels would be.
        let accel = |x: Vector3<f64>, v: Vector3<f64>| {
            let y = q.inverse_transform_vector(&(x - c));
            let f = Vector3::from_fn(|i, _| -omega2[i] * y[i] * (1.0 - (y[i] / 1.9e-3).powi(2)));
            q * f - 2.0 * v
        };
        let run = |dt: f64, given: [f64; 3], t_end: f64| {
            let flow = Flow::new(given, dt);
            let trap = StepTrap {
                c0: c,
                c1: c,
                axes: q,
            };
            let (mut x, mut v) = (c + q * Vector3::new(6e-4, -4e-4, 5e-4), Vector3::zeros());
            let mut a = accel(x, v);
            for _ in 0..(t_end / dt).round() as usize {
                (x, v, a) = step(&flow, &trap, x, v, a, accel);
            }
            x
        };
        let given = omega2.map(|w| 0.95 * w);
        let period = 1.0 / 1300.0;
        let t_end = 0.25;
        let reference = run(period / 512.0, [0.0; 3], t_end);
        let err = |x: Vector3<f64>| (x - reference).norm();
        let split = err(run(period, given, t_end));
        let split_half = err(run(period / 2.0, given, t_end));
        let verlet = err(run(period / 3.0, [0.0; 3], t_end));
        println!(
            "after {t_end} s: split at {:.3} ms {:.3e} m, at half {:.3e}; Verlet at a third {:.3e}",
            period * 1e3,
            split,
            split_half,
            verlet
        );
        assert!(split < 0.1 * verlet, "{split:e} against {verlet:e}");
        let order = (split / split_half).log2();
        assert!((1.7..2.4).contains(&order), "2^{order:.2}");
    }

    #[test]
    fn with_no_stiffness_the_split_is_velocity_verlet() {
        let accel = |x: Vector3<f64>, v: Vector3<f64>| -4e5 * x - 3.0 * v;
        let dt = 2e-4;
        let trap = StepTrap {
            c0: Vector3::new(0.3, 0.1, 0.0),
            c1: Vector3::new(0.30004, 0.1, 0.0),
            axes: rotation(),
        };
        let flow = Flow::new([0.0, -1.0, f64::NAN], dt);
        let (x, v) = (
            Vector3::new(1e-3, 2e-4, -3e-4),
            Vector3::new(0.01, 0.0, 0.02),
        );
        let a0 = accel(x, v);
        let (x1, v1, _) = step(&flow, &trap, x, v, a0, accel);
        let vh = v + 0.5 * dt * a0;
        let xv = x + dt * vh;
        let vv = vh + 0.5 * dt * accel(xv, v + dt * a0);
        // To rounding: the turns into the trap's axes and back, of offsets 0.3 m from its centre.
        assert!((x1 - xv).norm() < 1e-15, "{:e}", (x1 - xv).norm());
        assert!(
            (v1 - vv).norm() < 1e-13 * vv.norm(),
            "{:e}",
            (v1 - vv).norm()
        );
    }

    #[test]
    fn the_amplitude_is_the_harmonic_oscillations_along_its_widest_axis() {
        let trap = LinearTrap {
            centre: [0.0, 0.0, 0.01],
            omega2: [4.0e4, 1.0e4, 9.0e4],
        };
        // Along y: 0.3 mm off, moving at 0.4 mm·100/s: √(0.3² + 0.4²) = 0.5 mm.
        let r = Vector3::new(1e-4, 3e-4, 0.01);
        let w = Vector3::new(0.0, 0.04, 0.0);
        assert!((trap.amplitude(r, w) - 5e-4).abs() < 1e-15);
        let soft = LinearTrap {
            omega2: [4.0e4, 0.0, 9.0e4],
            ..trap
        };
        assert_eq!(soft.amplitude(r, w), f64::INFINITY);
        assert_eq!(
            trap.amplitude(r, Vector3::new(f64::NAN, 0.0, 0.0)),
            f64::INFINITY
        );
    }

    #[test]
    fn the_middle_rotation_is_the_half_turn_on_either_hemisphere() {
        let q0 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
        let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.26);
        let want = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.23);
        for q1 in [q1, UnitQuaternion::new_unchecked(-*q1.quaternion())] {
            assert!(mid_rotation(&q0, &q1).angle_to(&want) < 1e-15);
        }
    }
}
