//! The floor under the robots: bumps the base rides over and vibration of the base.

use serde::{Deserialize, Serialize};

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

    /// The shock response of a trap to crossing this bump at speed `v`: the bead as a damped
    /// oscillator (natural frequency `omega`, damping rate `gamma` = c/m) driven by the base's
    /// vertical acceleration; returns ω²·max|x_rel|, the quasi-static acceleration that would
    /// displace it as far. Near resonance this is many times the base's peak acceleration: a
    /// levitated bead is lightly damped (Q ≈ 10).
    pub fn shock_response(&self, v: f64, omega: f64, gamma: f64) -> f64 {
        if v.abs() < 1e-9 || omega <= 0.0 {
            return 0.0;
        }
        let v = v.abs();
        let cross = 2.0 * self.radius / v;
        // The crossing and five free periods after it, at 100 steps per period or per crossing.
        let period = std::f64::consts::TAU / omega;
        let dt = (period.min(cross) / 100.0).max(1e-5);
        let k = std::f64::consts::PI * v / self.radius;
        let (mut x, mut xd, mut peak) = (0.0f64, 0.0f64, 0.0f64);
        let steps = ((cross + 5.0 * period) / dt).ceil() as usize;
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
