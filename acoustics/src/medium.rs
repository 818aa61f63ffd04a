//! Physical constants of the air and of the transducer, every one a parameter.
//!
//! The sources disagree (see `shared/docs/physics.md` §1); defaults are chosen per constant:
//!
//! | constant | default | source | alternatives |
//! |---|---|---|---|
//! | frequency | 40 kHz | Murata MA40S4S | — |
//! | c0 | 343 m/s | AcousTools (air, 20 °C) | 346 (OpenMPD), 343.24 (levitate) |
//! | ρ0 | 1.2 kg/m³ | AcousTools | 1.184 (OpenMPD), 1.2041 (levitate) |
//! | μ (air viscosity) | 1.81e-5 Pa·s | air at 20 °C | — |
//! | P_ref | 8.02 Pa·m (peak, at 1 m on axis) | OpenMPD (the GS-PAT code the paper uses) | 3.4 (AcousTools: 0.17 Pa·m/V × 20 Vpp), 6 (levitate, documented there as *not* rms) |
//! | piston radius a | 4.5 mm | AcousTools | 5 mm (OpenMPD) |
//!
//! P_ref is the largest uncertainty: forces scale with P_ref², so 8.02 gives 5.6× the forces of 3.4.
//! 8.02 is the default because it agrees with the Murata MA40S4S datasheet (120 dB SPL at 0.3 m for
//! 10 Vrms ⇒ 6 Pa·m rms ⇒ 8.5 Pa·m peak; a 20 Vpp square drive has a 12.7 V-peak fundamental
//! ⇒ ≈ 7.6 Pa·m), whereas with 3.4 the model cannot hold a 1 mm EPS bead above ~2.5 cm on an 8×8
//! twin trap, against the paper's 1–10 cm. Set it to your board's measured value.

use serde::{Deserialize, Serialize};

use crate::error::{positive, within, Result};

/// The propagation medium (air).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Medium {
    /// Speed of sound c0, m/s.
    pub sound_speed: f64,
    /// Density ρ0, kg/m³.
    pub density: f64,
    /// Dynamic viscosity μ, Pa·s (for drag).
    pub viscosity: f64,
}

impl Default for Medium {
    fn default() -> Self {
        Medium {
            sound_speed: 343.0,
            density: 1.2,
            viscosity: 1.81e-5,
        }
    }
}

impl Medium {
    /// Checks every field is finite and positive.
    pub fn validate(&self) -> Result<()> {
        // Gases and liquids a levitator might work in, air at 343 m/s and 1.2 kg/m³ among them.
        within("medium.sound_speed", self.sound_speed, 100.0, 2000.0)?;
        within("medium.density", self.density, 0.01, 2000.0)?;
        within("medium.viscosity", self.viscosity, 1e-7, 1.0)?;
        Ok(())
    }
}

/// The transducer's far-field piston model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransducerModel {
    /// Drive frequency, Hz.
    pub frequency: f64,
    /// Peak pressure amplitude on axis at 1 m for full drive (A = 1), Pa·m.
    pub p_ref: f64,
    /// Effective piston radius a, m.
    pub piston_radius: f64,
}

impl Default for TransducerModel {
    fn default() -> Self {
        TransducerModel {
            frequency: 40_000.0,
            p_ref: 8.02,
            piston_radius: 0.0045,
        }
    }
}

impl TransducerModel {
    /// Checks every field is finite and positive.
    pub fn validate(&self) -> Result<()> {
        // Ultrasonic transducers from audio-adjacent to MHz, of a few millimetres.
        within("transducer.frequency", self.frequency, 1e3, 1e6)?;
        within("transducer.p_ref", self.p_ref, 0.1, 100.0)?;
        // A vanishing radius is the point source, which tests compare against.
        positive("transducer.piston_radius", self.piston_radius)?;
        within("transducer.piston_radius", self.piston_radius, 0.0, 0.05)?;
        Ok(())
    }
}

/// Medium and transducer together: the whole acoustic model, with derived constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Acoustic {
    pub medium: Medium,
    pub transducer: TransducerModel,
}

impl Acoustic {
    /// Validates both parts.
    pub fn validate(&self) -> Result<()> {
        self.medium.validate()?;
        self.transducer.validate()
    }
    /// Wavenumber k = 2π f / c0, 1/m.
    pub fn wavenumber(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.transducer.frequency / self.medium.sound_speed
    }
    /// Angular frequency ω = 2π f, rad/s.
    pub fn omega(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.transducer.frequency
    }
    /// Wavelength λ = c0 / f, m.
    pub fn wavelength(&self) -> f64 {
        self.medium.sound_speed / self.transducer.frequency
    }
}
