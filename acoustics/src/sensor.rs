//! The bead-height sensor of a simulated board: the true height plus seeded Gaussian noise. It
//! lives beside the bead simulation, not in the controller: a real board feeds the controller
//! its own readings (or none).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{AcousticsError, Result};

/// A height sensor with noise N(0, σ²), its own random stream.
#[derive(Debug, Clone)]
pub struct HeightSensor {
    rng: ChaCha8Rng,
    noise: Normal<f64>,
}

impl HeightSensor {
    /// σ (m) must be finite and ≥ 0.
    pub fn new(sigma: f64, seed: u64) -> Result<Self> {
        let noise = Normal::new(0.0, sigma)
            .ok()
            .filter(|_| sigma.is_finite() && sigma >= 0.0)
            .ok_or(AcousticsError::InvalidParameter {
                name: "height sensor noise",
                value: sigma,
                reason: "must be finite and ≥ 0",
            })?;
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            noise,
        })
    }

    /// One reading of the true height `h` (m).
    pub fn measure(&mut self, h: f64) -> Result<f64> {
        if !h.is_finite() {
            return Err(AcousticsError::NonFinite {
                context: "true height given to the height sensor".into(),
            });
        }
        Ok(h + self.noise.sample(&mut self.rng))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_scatter_with_the_given_sigma_and_repeat_with_the_seed() {
        let mut s = HeightSensor::new(1e-3, 7).unwrap();
        let r: Vec<f64> = (0..20_000)
            .map(|_| s.measure(0.03).unwrap() - 0.03)
            .collect();
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        let sd = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
        assert!(mean.abs() < 3e-5, "mean {mean}");
        assert!((sd - 1e-3).abs() < 2e-5, "sd {sd}");
        let mut again = HeightSensor::new(1e-3, 7).unwrap();
        assert_eq!(again.measure(0.03).unwrap() - 0.03, r[0]);
        assert!(HeightSensor::new(f64::NAN, 1).is_err());
        assert!(HeightSensor::new(-1.0, 1).is_err());
        assert!(s.measure(f64::INFINITY).is_err());
    }
}
