//! The floor under the robots: bumps the base rides over and vibration of the base.

use serde::{Deserialize, Serialize};

/// A bump crossed in more trap periods than this drives the bead quasi-statically, but for the
/// steps of the raised cosine's acceleration at its edges, which ring: the response is the
/// step response's peak, a closed form (the test below checks it against the integration).
pub const QUASI_STATIC_PERIODS: f64 = 50.0;

/// A floor bump: a raised-cosine hump of `height` and radius `radius` centred at `at`; the base
/// (and the board on it) rises as the robot's centre crosses it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    pub at: [f64; 2],
    pub height: f64,
    pub radius: f64,
}

impl Bump {
    /// The hump's height (m) under floor point `p`.
    pub fn lift(&self, p: [f64; 2]) -> f64 {
        let d = (p[0] - self.at[0]).hypot(p[1] - self.at[1]);
        if d >= self.radius {
            0.0
        } else {
            0.5 * self.height * (1.0 + (std::f64::consts::PI * d / self.radius).cos())
        }
    }
    /// Peak vertical acceleration of the base when crossing the bump's centre at speed `v`:
    /// h/2·(πv/R)².
    pub fn peak_accel(&self, v: f64) -> f64 {
        0.5 * self.height * (std::f64::consts::PI * v / self.radius).powi(2)
    }

    /// ω²·max|x_rel| for a slow crossing: the base's acceleration A = h/2·(πv/R)² switches on
    /// as a step where the robot's centre meets the bump, and a damped oscillator overshoots a
    /// step by exp(−ζπ/√(1−ζ²)) of it (ζ = γ/2ω; none when critically damped or more).
    pub fn slow_crossing_response(&self, v: f64, omega: f64, gamma: f64) -> f64 {
        let zeta = gamma / (2.0 * omega);
        let overshoot = if zeta < 1.0 {
            (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp()
        } else {
            0.0
        };
        self.peak_accel(v) * (1.0 + overshoot)
    }

    /// The shock response of a trap to crossing this bump at speed `v`: the bead as a damped
    /// oscillator (natural frequency `omega`, damping rate `gamma` = c/m) driven by the base's
    /// vertical acceleration; returns ω²·max|x_rel|, the quasi-static acceleration that would
    /// displace it as far. Near resonance this is many times the base's peak acceleration: a
    /// levitated bead is lightly damped (Q ≈ 10). A crossing slower than
    /// [`QUASI_STATIC_PERIODS`] trap periods is answered in closed form
    /// ([`Bump::slow_crossing_response`]): the integration would take as long as the crossing,
    /// without end for a near-zero speed.
    pub fn shock_response(&self, v: f64, omega: f64, gamma: f64) -> f64 {
        if !(v.is_finite() && omega.is_finite() && gamma.is_finite())
            || v.abs() < 1e-9
            || omega <= 0.0
        {
            return 0.0;
        }
        let v = v.abs();
        let cross = 2.0 * self.radius / v;
        // The crossing and five free periods after it, at 100 steps per period or per crossing.
        let period = std::f64::consts::TAU / omega;
        if cross > QUASI_STATIC_PERIODS * period {
            return self.slow_crossing_response(v, omega, gamma);
        }
        let dt = (period.min(cross) / 100.0).max(1e-5);
        let k = std::f64::consts::PI * v / self.radius;
        let (mut x, mut xd, mut peak) = (0.0f64, 0.0f64, 0.0f64);
        // Bounded whatever the trap: a period of seconds would otherwise ask for millions.
        let steps = (((cross + 5.0 * period) / dt).ceil() as usize).min(200_000);
        let base_acc = |t: f64| {
            if t < cross {
                -0.5 * self.height * k * k * (k * t - std::f64::consts::PI).cos()
            } else {
                0.0
            }
        };
        for i in 0..steps {
            let t = i as f64 * dt;
            // Semi-implicit Euler: stable and accurate enough at 100 steps per period.
            let a = -base_acc(t) - gamma * xd - omega * omega * x;
            xd += a * dt;
            x += xd * dt;
            peak = peak.max(x.abs());
        }
        omega * omega * peak
    }
}

/// Vibration of the base: a sum of `tones` sinusoids with random phases and frequencies spread
/// evenly over [f_lo, f_hi], scaled so the vertical displacement has RMS `rms` (m). A flat,
/// band-limited spectrum: motor and wheel-tread harmonics of a TurtleBot3 fall in 10–100 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vibration {
    pub rms: f64,
    pub f_lo: f64,
    pub f_hi: f64,
    pub tones: usize,
}

impl Vibration {
    /// The tones as (amplitude m, angular frequency rad/s): `tones` of equal amplitude (at
    /// least one) at the centres of equal slices of [f_lo, f_hi], together of RMS `rms`.
    pub fn components(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let n = self.tones.max(1);
        let amp = self.rms * (2.0 / n as f64).sqrt();
        (0..n).map(move |k| {
            let f = self.f_lo + (self.f_hi - self.f_lo) * (k as f64 + 0.5) / n as f64;
            (amp, std::f64::consts::TAU * f)
        })
    }
}

impl Default for Vibration {
    fn default() -> Self {
        Self {
            rms: 0.0,
            f_lo: 10.0,
            f_hi: 100.0,
            tones: 8,
        }
    }
}

/// The floor under the robots: bumps and vibration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Floor {
    pub bumps: Vec<Bump>,
    pub vibration: Vibration,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Just faster than the switch, the integrated response equals the closed form for light,
    /// moderate and critical damping; slower crossings (a crawl, a bump of a kilometre) take
    /// the closed form and end at once.
    #[test]
    fn a_slow_crossing_is_the_step_response_and_a_crawl_ends() {
        let bump = Bump {
            at: [0.0, 0.0],
            height: 0.002,
            radius: 0.03,
        };
        let omega = std::f64::consts::TAU * 10.0;
        for gamma in [omega / 10.0, omega, 2.0 * omega] {
            let cross = 0.99 * QUASI_STATIC_PERIODS * std::f64::consts::TAU / omega;
            let v = 2.0 * bump.radius / cross;
            let integrated = bump.shock_response(v, omega, gamma);
            let closed = bump.slow_crossing_response(v, omega, gamma);
            assert!(
                (integrated / closed - 1.0).abs() < 0.03,
                "{integrated} vs {closed}"
            );
        }
        let huge = Bump {
            radius: 1e6,
            ..bump
        };
        let g = omega / 10.0;
        assert_eq!(
            huge.shock_response(0.22, omega, g),
            huge.slow_crossing_response(0.22, omega, g)
        );
        assert_eq!(
            bump.shock_response(2e-9, omega, g),
            bump.slow_crossing_response(2e-9, omega, g)
        );
    }
}
