//! base_ctrl: turns [v, ω] commands into the wheel motion the robot really does. Commands are
//! quantised to 0.01 (the TurtleBot3 firmware takes linear.x and angular.z × 100 as integers);
//! each axis then tracks its command without ever exceeding its speed, acceleration or jerk
//! limit. The limits hold exactly at the controller's discrete steps, which is what the
//! telemetry records and the tests check.

use crate::backend::Twist;
use crate::profile::RobotProfile;
use serde::{Deserialize, Serialize};

/// The firmware's command resolution.
pub const COMMAND_QUANTUM: f64 = 0.01;

/// Limits of one axis (linear: m/s, m/s², m/s³; angular: rad/s, rad/s², rad/s³).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisLimits {
    pub vel: f64,
    pub acc: f64,
    pub jerk: f64,
}

/// Velocity and acceleration of one axis after the last step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AxisState {
    pub vel: f64,
    pub acc: f64,
}

impl AxisState {
    /// Advances one step of `dt` towards `target`. Each step the acceleration changes by at most
    /// jerk·dt and stays within ±acc; among those choices it takes the one closest to reaching the
    /// target for which braking at full jerk afterwards still stops short of the target and of
    /// ±vel, so the speed never overshoots a constant target or the limit.
    pub fn step(&mut self, target: f64, lim: &AxisLimits, dt: f64) {
        let target = target.clamp(-lim.vel, lim.vel);
        let dj = lim.jerk * dt;
        let lo = (self.acc - dj).max(-lim.acc);
        let hi = (self.acc + dj).min(lim.acc);
        let acc = if target >= self.vel {
            // Largest a in [lo, hi] whose rise (this step, then ramping down at full jerk) fits.
            max_acc_within(target - self.vel, dj, dt).clamp(lo, hi)
        } else {
            -max_acc_within(self.vel - target, dj, dt).clamp(-hi, -lo)
        };
        self.acc = acc;
        self.vel = (self.vel + acc * dt).clamp(-lim.vel, lim.vel);
    }
}

/// The largest acceleration a ≥ 0 such that dt·Σₖ max(a − k·dj, 0) ≤ budget: the velocity gained
/// by accelerating at a this step and then ramping down by dj per step until zero.
fn max_acc_within(budget: f64, dj: f64, dt: f64) -> f64 {
    if budget <= 0.0 {
        return 0.0;
    }
    // On a ∈ [n·dj, (n+1)·dj] the sum is dt·((n+1)·a − dj·n(n+1)/2), reaching dt·dj·m(m+1)/2
    // (m = n + 1) at the top of the piece: the piece holding the budget has the smallest m with
    // m(m+1) ≥ 2·budget/(dt·dj). Then invert the piece.
    let b = 2.0 * budget / (dt * dj);
    let m = ((-1.0 + (1.0 + 4.0 * b).sqrt()) / 2.0).ceil().max(1.0);
    // Guard the rounding of the square root at piece boundaries.
    let m = if (m - 1.0) * m >= b && m > 1.0 {
        m - 1.0
    } else {
        m
    };
    let n = m - 1.0;
    (budget / dt + dj * n * (n + 1.0) / 2.0) / (n + 1.0)
}

/// Quantises a command component to the firmware's 0.01 steps.
pub fn quantise(x: f64) -> f64 {
    (x / COMMAND_QUANTUM).round() * COMMAND_QUANTUM
}

/// The robot's velocity controller: one limited axis for v and one for ω.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseCtrl {
    pub lin_limits: AxisLimits,
    pub ang_limits: AxisLimits,
    pub wheel_separation: f64,
    pub wheel_radius: f64,
    command: Twist,
    lin: AxisState,
    ang: AxisState,
}

impl BaseCtrl {
    pub fn new(p: &RobotProfile) -> Self {
        Self {
            lin_limits: AxisLimits {
                vel: p.v_max,
                acc: p.lin_acc_max,
                jerk: p.lin_jerk_max,
            },
            ang_limits: AxisLimits {
                vel: p.w_max,
                acc: p.ang_acc_max,
                jerk: p.ang_jerk_max,
            },
            wheel_separation: p.wheel_separation,
            wheel_radius: p.wheel_radius,
            command: Twist::default(),
            lin: AxisState::default(),
            ang: AxisState::default(),
        }
    }

    /// Accepts a command as the firmware does: quantised, and clamped to the speed limits.
    /// Non-finite components are treated as 0 (the firmware's integer parse cannot carry NaN).
    pub fn set_command(&mut self, cmd: Twist) -> Twist {
        let q = |x: f64, lim: f64| {
            if x.is_finite() {
                quantise(x).clamp(-lim, lim)
            } else {
                0.0
            }
        };
        self.command = Twist {
            v: q(cmd.v, self.lin_limits.vel),
            w: q(cmd.w, self.ang_limits.vel),
        };
        self.command
    }

    pub fn command(&self) -> Twist {
        self.command
    }

    /// One control step of `dt`: returns the body velocity actually driven during the step.
    pub fn update(&mut self, dt: f64) -> Twist {
        self.lin.step(self.command.v, &self.lin_limits, dt);
        self.ang.step(self.command.w, &self.ang_limits, dt);
        self.velocity()
    }

    pub fn velocity(&self) -> Twist {
        Twist {
            v: self.lin.vel,
            w: self.ang.vel,
        }
    }

    /// (linear m/s², angular rad/s²) of the last step.
    pub fn acceleration(&self) -> (f64, f64) {
        (self.lin.acc, self.ang.acc)
    }

    /// Left and right wheel angular speeds (rad/s) for the current body velocity.
    pub fn wheel_speeds(&self) -> (f64, f64) {
        let half = self.wheel_separation / 2.0;
        let v = self.velocity();
        (
            (v.v - v.w * half) / self.wheel_radius,
            (v.v + v.w * half) / self.wheel_radius,
        )
    }

    /// The drive is stopped dead (a contact): speeds and accelerations drop to zero and the
    /// command is cleared, so the robot does not push on until it is commanded again.
    pub fn halt(&mut self) {
        self.lin = AxisState::default();
        self.ang = AxisState::default();
        self.command = Twist::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIM: AxisLimits = AxisLimits {
        vel: 0.22,
        acc: 2.5,
        jerk: 10.0,
    };

    #[test]
    fn max_acc_inverts_the_rise() {
        let (dj, dt) = (0.1, 0.01);
        for &budget in &[1e-5, 1e-3, 0.05, 0.2, 0.0005, 0.0015, 0.003] {
            let a = max_acc_within(budget, dj, dt);
            let rise: f64 = (0..10_000).map(|k| (a - k as f64 * dj).max(0.0) * dt).sum();
            assert!(
                (rise - budget).abs() < 1e-12,
                "budget {budget}: rise {rise}"
            );
        }
    }

    #[test]
    fn reaches_a_constant_target_without_overshoot() {
        let mut s = AxisState::default();
        let mut peak = 0.0_f64;
        for _ in 0..200 {
            s.step(0.2, &LIM, 0.01);
            peak = peak.max(s.vel);
        }
        assert!((s.vel - 0.2).abs() < 1e-12 && s.acc.abs() < 1e-12, "{s:?}");
        assert!(peak <= 0.2 + 1e-12);
        // Continuous-time minimum to 0.2 m/s with these limits: the jerk-limited S-curve,
        // 2·sqrt(0.2/10) = 0.283 s (the acceleration limit is never reached): it takes ≥ 28 steps.
        let mut s = AxisState::default();
        let steps = (1..).find(|_| {
            s.step(0.2, &LIM, 0.01);
            (s.vel - 0.2).abs() < 1e-9
        });
        assert!(steps.unwrap() >= 28, "reached in {steps:?} steps");
    }

    #[test]
    fn quantises_like_the_firmware() {
        let mut b = BaseCtrl::new(&RobotProfile::burger());
        assert_eq!(
            b.set_command(Twist {
                v: 0.1234,
                w: -1.006
            }),
            Twist { v: 0.12, w: -1.01 }
        );
        assert_eq!(
            b.set_command(Twist {
                v: 5.0,
                w: f64::NAN
            }),
            Twist { v: 0.22, w: 0.0 }
        );
    }

    proptest! {
        /// Whatever the command sequence, speed, acceleration and jerk stay within the limits.
        #[test]
        fn limits_hold_for_any_command_sequence(
            cmds in prop::collection::vec((-1.0f64..1.0, -5.0f64..5.0, 1usize..60), 1..20),
        ) {
            let p = RobotProfile::burger();
            let mut b = BaseCtrl::new(&p);
            let dt = 0.01;
            let (mut v0, mut w0, mut a0, mut al0) = (0.0, 0.0, 0.0, 0.0);
            for (v, w, n) in cmds {
                b.set_command(Twist { v, w });
                for _ in 0..n {
                    let t = b.update(dt);
                    let (a, al) = ((t.v - v0) / dt, (t.w - w0) / dt);
                    prop_assert!(t.v.abs() <= p.v_max + 1e-12 && t.w.abs() <= p.w_max + 1e-12);
                    prop_assert!(a.abs() <= p.lin_acc_max + 1e-9, "acc {}", a);
                    prop_assert!(al.abs() <= p.ang_acc_max + 1e-9, "ang acc {}", al);
                    prop_assert!(((a - a0) / dt).abs() <= p.lin_jerk_max + 1e-6, "jerk {}", (a - a0) / dt);
                    prop_assert!(((al - al0) / dt).abs() <= p.ang_jerk_max + 1e-6);
                    (v0, w0, a0, al0) = (t.v, t.w, a, al);
                }
            }
        }
    }
}
