//! Gor'kov potential, radiation force and trap stiffness for a small sphere (radius ≪ λ).
//!
//! U = K1·|p|² − K2·|∇p|²,  F = −∇U  (physics.md §2; p is the complex *peak* amplitude)
//! K1 = (V/4)·(1/(ρ0 c0²) − 1/(ρp cp²)),  K2 = (3V/4)·(ρp − ρ0)/(ω² ρ0 (ρ0 + 2ρp)).
//! These equal Bruus's U = V[f1 ⟨p²⟩/(2ρ0c0²) − 3ρ0 f2 ⟨v²⟩/4] with ⟨p²⟩ = |p|²/2 and
//! v = ∇p/(iωρ0). Checked: 1 mm EPS (29.36 kg/m³, 1052 m/s) in AcousTools air gives
//! K1 = 7.39e-15, K2 = 1.95e-20 (SI).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{positive, AcousticsError, Result};
use crate::field::{ArrayField, FieldDerivs};
use crate::medium::Acoustic;

/// A levitated sphere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Particle {
    /// Radius, m.
    pub radius: f64,
    /// Density, kg/m³.
    pub density: f64,
    /// Speed of sound in the particle, m/s.
    pub sound_speed: f64,
}

impl Default for Particle {
    fn default() -> Self {
        Particle::eps(0.001)
    }
}

impl Particle {
    /// Expanded-polystyrene bead of the given radius. Density 29.36 kg/m³ and sound speed
    /// 1052 m/s as in AcousTools (sources give 19–30 kg/m³ and 1052–2600 m/s; K1 changes by
    /// < 0.5 % over that speed range, the mass linearly with density).
    pub fn eps(radius: f64) -> Particle {
        Particle {
            radius,
            density: 29.36,
            sound_speed: 1052.0,
        }
    }
    /// Presets by name: `eps-0.5mm`, `eps-0.75mm`, `eps-1mm`, `eps-1.25mm`, `eps-1.5mm`.
    pub fn preset(name: &str) -> Result<Particle> {
        let r = match name {
            "eps-0.5mm" => 0.0005,
            "eps-0.75mm" => 0.00075,
            "eps-1mm" | "eps" => 0.001,
            "eps-1.25mm" => 0.00125,
            "eps-1.5mm" => 0.0015,
            _ => {
                return Err(AcousticsError::Unknown {
                    what: "bead preset",
                    given: name.to_string(),
                    expected: "eps-0.5mm, eps-0.75mm, eps-1mm, eps-1.25mm or eps-1.5mm (set bead_radius, bead_density and bead_sound_speed for other beads)",
                })
            }
        };
        Ok(Particle::eps(r))
    }
    /// Checks the fields.
    pub fn validate(&self) -> Result<()> {
        positive("bead.radius", self.radius)?;
        positive("bead.density", self.density)?;
        positive("bead.sound_speed", self.sound_speed)?;
        Ok(())
    }
    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3)
    }
    /// Mass, kg.
    pub fn mass(&self) -> f64 {
        self.volume() * self.density
    }
}

/// The two Gor'kov coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gorkov {
    pub k1: f64,
    pub k2: f64,
}

impl Gorkov {
    /// Coefficients for `particle` in `model`'s medium at its frequency.
    pub fn new(particle: &Particle, model: &Acoustic) -> Result<Gorkov> {
        particle.validate()?;
        model.validate()?;
        let v = particle.volume();
        let (r0, c0) = (model.medium.density, model.medium.sound_speed);
        let (rp, cp) = (particle.density, particle.sound_speed);
        let w = model.omega();
        Ok(Gorkov {
            k1: v / 4.0 * (1.0 / (r0 * c0 * c0) - 1.0 / (rp * cp * cp)),
            k2: 3.0 * v / 4.0 * (rp - r0) / (w * w * r0 * (r0 + 2.0 * rp)),
        })
    }

    /// U = K1|p|² − K2|∇p|², J.
    #[inline]
    pub fn potential(&self, f: &FieldDerivs) -> f64 {
        let g2: f64 = f.grad.iter().map(|c| c.norm_sqr()).sum();
        self.k1 * f.p.norm_sqr() - self.k2 * g2
    }

    /// F = −∇U = −2K1 Re(p̄ ∇p) + 2K2 Re(H ∇p̄), N.
    #[inline]
    pub fn force(&self, f: &FieldDerivs) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (j, o) in out.iter_mut().enumerate() {
            let a = (f.p.conj() * f.grad[j]).re;
            let mut b = 0.0;
            for i in 0..3 {
                b += (f.grad[i].conj() * f.hess[i][j]).re;
            }
            *o = -2.0 * self.k1 * a + 2.0 * self.k2 * b;
        }
        out
    }

    /// Force at `r` for the field `field`, with a NaN guard.
    pub fn force_at(&self, field: &ArrayField, r: [f64; 3]) -> Result<[f64; 3]> {
        let f = self.force(&field.derivs(r));
        if f.iter().all(|v| v.is_finite()) {
            Ok(f)
        } else {
            Err(AcousticsError::NonFinite {
                context: format!("radiation force at {r:?}"),
            })
        }
    }

    /// Potential at `r`.
    pub fn potential_at(&self, field: &ArrayField, r: [f64; 3]) -> f64 {
        self.potential(&field.derivs(r))
    }

    /// Trap stiffness: the Jacobian ∂F_i/∂x_j (N/m) at `r`, by central differences of the
    /// analytic force with step `STIFFNESS_STEP` (truncation ≈ (k h)²/6 ≈ 1e-7 relative).
    pub fn stiffness_at(&self, field: &ArrayField, r: [f64; 3]) -> Result<Matrix3<f64>> {
        let h = STIFFNESS_STEP;
        let mut j = Matrix3::zeros();
        for c in 0..3 {
            let mut a = r;
            let mut b = r;
            a[c] += h;
            b[c] -= h;
            let fa = self.force_at(field, a)?;
            let fb = self.force_at(field, b)?;
            for i in 0..3 {
                j[(i, c)] = (fa[i] - fb[i]) / (2.0 * h);
            }
        }
        Ok(j)
    }
}

/// Finite-difference step for the stiffness, m.
pub const STIFFNESS_STEP: f64 = 1e-6;

/// Convenience: force as a vector.
pub fn force_vec(g: &Gorkov, f: &FieldDerivs) -> Vector3<f64> {
    Vector3::from(g.force(f))
}
