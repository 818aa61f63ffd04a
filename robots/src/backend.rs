//! The backend trait: everything a controller may do to one robot, and nothing more. The
//! waypoint follower and the policy are written against it only, so the simulated backend can
//! be swapped for a real one (ROS 2 cmd_vel/odom and PhaseSpace poses) without touching them.

use serde::{Deserialize, Serialize};

/// Velocity command or measured body velocity: v forward (m/s), w counter-clockwise (rad/s).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub v: f64,
    pub w: f64,
}

impl Twist {
    /// The command, if both components are finite (a command is refused whole otherwise).
    pub fn checked(self, robot: &str) -> Result<Twist, BackendError> {
        if self.v.is_finite() && self.w.is_finite() {
            Ok(self)
        } else {
            Err(BackendError::NonFiniteCommand {
                robot: robot.to_string(),
                v: self.v,
                w: self.w,
            })
        }
    }
}

/// Planar pose in the floor frame: x east, y north (m), heading theta from +x, CCW (rad).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }
    pub fn xy(&self) -> [f64; 2] {
        [self.x, self.y]
    }
    pub fn distance_to(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.x).hypot(p[1] - self.y)
    }
    /// The pose after driving at constant (v, w) for `dt` seconds: the exact arc of a unicycle.
    pub fn advanced(&self, t: Twist, dt: f64) -> Pose2 {
        self.advanced_from(self.theta.sin_cos(), t, dt)
    }
    /// [`Pose2::advanced`] given the sin and cos of this pose's heading.
    pub(crate) fn advanced_from(&self, (sin, cos): (f64, f64), t: Twist, dt: f64) -> Pose2 {
        let dth = t.w * dt;
        let (s, c) = arc_factors(dth);
        let d = t.v * dt;
        Pose2 {
            x: self.x + d * (cos * s - sin * c),
            y: self.y + d * (sin * s + cos * c),
            theta: wrap_angle(self.theta + dth),
        }
    }
}

/// sin(x)/x and (1 − cos x)/x: by their Taylor series for |x| < 0.05 (every turn a robot makes
/// in a 10 ms step: the first term left out is below 3e-21, and straight lines stay exact), from
/// libm's sin above. The bead's step asks for the array's pose some forty times a robot step.
fn arc_factors(x: f64) -> (f64, f64) {
    if x.abs() < 0.05 {
        let x2 = x * x;
        let s = 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0)));
        let c =
            x / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0 * (1.0 - x2 / 90.0))));
        (s, c)
    } else {
        // 1 − cos x = 2 sin²(x/2), without the cancellation.
        let h = (0.5 * x).sin();
        (x.sin() / x, 2.0 * h * h / x)
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    if a > -std::f64::consts::PI && a <= std::f64::consts::PI {
        // Already wrapped (the usual case): skip the remainder, a library call.
        return a;
    }
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// A pose from an external tracker (PhaseSpace-like), stamped with its capture time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseSample {
    pub t: f64,
    pub pose: Pose2,
    /// Tracking confidence; ≤ 0 is invalid (PhaseSpace's `cond`).
    pub cond: f64,
}

/// Wheel odometry as the robot publishes it (nav_msgs/Odometry, planar part).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub t: f64,
    pub pose: Pose2,
    pub twist: Twist,
}

/// What the robot says of itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// The drive is stopped by contact with an obstacle or another robot.
    pub blocked: bool,
    /// Seconds since the last valid tracker pose (infinite if none yet).
    pub pose_age: f64,
    /// Contacts counted so far.
    pub contacts: u32,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BackendError {
    #[error("robot `{0}` is not known to this backend")]
    UnknownRobot(String),
    #[error("command for robot `{robot}` is not finite: v={v}, w={w}")]
    NonFiniteCommand { robot: String, v: f64, w: f64 },
    #[error("robot `{robot}` link is down: {why}")]
    LinkDown { robot: String, why: String },
}

/// Everything a controller may do to one robot.
pub trait RobotBackend {
    /// The robot's id, as in the scenario file.
    fn id(&self) -> &str;
    /// The backend's clock (s). Simulated time for the simulator, wall time for real robots.
    fn now(&self) -> f64;
    /// Sends a velocity command (the robot quantises and limits it, as the firmware does).
    fn send_cmd(&mut self, cmd: Twist) -> Result<(), BackendError>;
    /// The latest external tracker pose, if any valid one has arrived.
    fn tracked_pose(&self) -> Option<PoseSample>;
    /// The latest wheel odometry.
    fn odometry(&self) -> Odometry;
    fn health(&self) -> Health;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series against libm's sin: sin(x)/x, and (1 − cos x)/x as 2·sin²(x/2)/x (no
    /// cancellation), to rounding; they meet libm's at the switch.
    #[test]
    fn arc_factors_series_are_libms_to_rounding() {
        let mut worst = 0.0f64;
        for k in 1..5000 {
            let x = k as f64 * 1e-5;
            for x in [x, -x] {
                let (s, c) = arc_factors(x);
                let (ws, wc) = (x.sin() / x, 2.0 * (0.5 * x).sin().powi(2) / x);
                worst = worst.max(((s - ws) / ws).abs()).max(((c - wc) / wc).abs());
            }
        }
        assert!(worst < 1e-15, "{worst}"); // measured 4.4e-16
        let (below, above) = (arc_factors(0.05 - 1e-15), arc_factors(0.05));
        assert!((below.0 - above.0).abs() < 1e-15 && (below.1 - above.1).abs() < 1e-15);
        assert_eq!(arc_factors(0.0), (1.0, 0.0), "straight lines stay straight");
    }

    #[test]
    fn arc_matches_small_step_integration() {
        let start = Pose2::new(1.0, 2.0, 0.3);
        let t = Twist { v: 0.2, w: 1.5 };
        let exact = start.advanced(t, 1.0);
        let mut p = start;
        for _ in 0..100_000 {
            p = p.advanced(Twist { v: t.v, w: 0.0 }, 1e-5);
            p.theta += t.w * 1e-5;
        }
        assert!(
            (p.x - exact.x).abs() < 1e-5 && (p.y - exact.y).abs() < 1e-5,
            "{p:?} vs {exact:?}"
        );
        // A full turn returns to the start.
        let full = start.advanced(Twist { v: 0.2, w: 1.0 }, std::f64::consts::TAU);
        assert!(full.distance_to(start.xy()) < 1e-12);
    }

    #[test]
    fn wrap_stays_in_range() {
        for k in -20..20 {
            let a = wrap_angle(k as f64 * 1.1);
            assert!(a > -std::f64::consts::PI && a <= std::f64::consts::PI);
            assert!(
                ((a - k as f64 * 1.1) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - k as f64 * 1.1) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
