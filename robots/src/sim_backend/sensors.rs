//! Simulated sensors: wheel odometry with noise, and a PhaseSpace-like motion-capture pose source.

use crate::backend::{Odometry, Pose2, PoseSample, Twist};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Wheel-encoder noise: each wheel's travel per step is scaled by (1 + bias + N(0, std)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Relative standard deviation of each wheel's travel per step.
    pub wheel_std: f64,
    /// Relative systematic error of the left and right wheel radius.
    pub left_bias: f64,
    pub right_bias: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        Self {
            wheel_std: 0.02,
            left_bias: 0.0,
            right_bias: 0.0,
        }
    }
}

/// Motion capture (PhaseSpace: 240 Hz rigid bodies, millimetre noise, occasional dropouts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    pub rate_hz: f64,
    /// Position noise standard deviation (m).
    pub pos_std: f64,
    /// Heading noise standard deviation (rad).
    pub heading_std: f64,
    /// Probability that a sample is lost (its `cond` is then 0 and it is not delivered).
    pub dropout: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            rate_hz: 240.0,
            pos_std: 0.001,
            heading_std: 0.003,
            dropout: 0.02,
        }
    }
}

pub(crate) struct WheelOdometry {
    pub noise: OdometryNoise,
    pub odom: Odometry,
    rng: ChaCha8Rng,
}

impl WheelOdometry {
    pub fn new(start: Pose2, noise: OdometryNoise, rng: ChaCha8Rng) -> Self {
        Self {
            noise,
            odom: Odometry {
                t: 0.0,
                pose: start,
                twist: Twist::default(),
            },
            rng,
        }
    }

    /// Integrates the wheels' travel over one step in which the body moved at `actual`.
    pub fn update(&mut self, t: f64, actual: Twist, dt: f64, wheel_separation: f64) {
        let half = wheel_separation / 2.0;
        let std = self.noise.wheel_std.max(0.0);
        let mut noisy = |d: f64, bias: f64| {
            let n = if std > 0.0 && d != 0.0 {
                Normal::new(0.0, std)
                    .map(|n| n.sample(&mut self.rng))
                    .unwrap_or(0.0)
            } else {
                0.0
            };
            d * (1.0 + bias + n)
        };
        let dl = noisy((actual.v - actual.w * half) * dt, self.noise.left_bias);
        let dr = noisy((actual.v + actual.w * half) * dt, self.noise.right_bias);
        let twist = Twist {
            v: (dl + dr) / (2.0 * dt),
            w: (dr - dl) / (wheel_separation * dt),
        };
        self.odom = Odometry {
            t,
            pose: self.odom.pose.advanced(twist, dt),
            twist,
        };
    }
}

pub(crate) struct Mocap {
    pub cfg: MocapConfig,
    pub latest: Option<PoseSample>,
    next_index: u64,
    rng: ChaCha8Rng,
}

impl Mocap {
    pub fn new(cfg: MocapConfig, rng: ChaCha8Rng) -> Self {
        Self {
            cfg,
            latest: None,
            next_index: 0,
            rng,
        }
    }

    /// Emits every sample due in (t0, t1], sampling the true pose along the step's arc.
    pub fn sample_step(&mut self, t0: f64, t1: f64, motion: &super::StepMotion) {
        if self.cfg.rate_hz.is_nan() || self.cfg.rate_hz <= 0.0 {
            return;
        }
        loop {
            // Sample k is taken at exactly k / rate: no drift from accumulated additions.
            let ts = self.next_index as f64 / self.cfg.rate_hz;
            if ts > t1 {
                break;
            }
            self.next_index += 1;
            if ts <= t0 && self.next_index > 1 {
                continue;
            }
            let truth = motion.pose_at(ts);
            if self.rng.random::<f64>() < self.cfg.dropout {
                continue;
            }
            let g = |rng: &mut ChaCha8Rng, std: f64| {
                Normal::new(0.0, std.max(0.0))
                    .map(|n| n.sample(rng))
                    .unwrap_or(0.0)
            };
            let pose = Pose2 {
                x: truth.x + g(&mut self.rng, self.cfg.pos_std),
                y: truth.y + g(&mut self.rng, self.cfg.pos_std),
                theta: crate::backend::wrap_angle(
                    truth.theta + g(&mut self.rng, self.cfg.heading_std),
                ),
            };
            let cond = 0.85 + 0.15 * self.rng.random::<f64>();
            self.latest = Some(PoseSample { t: ts, pose, cond });
        }
    }
}
