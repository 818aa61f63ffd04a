//! The watchdog of a real robot: it stops the robot at once (zero velocity, drive ramp
//! dropped) when its poses go stale, its link falls silent or its link reports a fault, and says
//! which. It releases the robot when what tripped it is well again.

use serde::{Deserialize, Serialize};
use std::fmt;

/// When the watchdog trips (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Poses older than this stop the robot.
    pub pose_timeout: f64,
    /// No odometry for this long means the robot's link is lost.
    pub link_timeout: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            pose_timeout: 0.2,
            link_timeout: 0.5,
        }
    }
}

/// Why a robot was stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum StopReason {
    /// The newest pose is `age` s old (none yet: infinite).
    StalePose { age: f64 },
    /// No odometry for `age` s.
    LinkLost { age: f64 },
    /// The link reported a fault (a refused publish, a message that made no sense).
    Health { what: String },
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let age = |a: &f64| {
            if a.is_finite() {
                format!("{:.0} ms ago", a * 1e3)
            } else {
                "never".to_string()
            }
        };
        match self {
            StopReason::StalePose { age: a } => {
                write!(f, "poses stale: the last arrived {}", age(a))
            }
            StopReason::LinkLost { age: a } => {
                write!(f, "link lost: odometry last arrived {}", age(a))
            }
            StopReason::Health { what } => write!(f, "health: {what}"),
        }
    }
}

/// What the watchdog knows of one robot at a moment: arrival times of its newest pose and
/// odometry (fleet clock, s), and a fault its link reported.
#[derive(Debug, Clone, Copy)]
pub struct Vitals<'a> {
    pub now: f64,
    pub pose_at: Option<f64>,
    pub odometry_at: Option<f64>,
    pub fault: Option<&'a str>,
}

impl WatchdogConfig {
    /// Why the robot must stop now, or None. Faults first, then the link, then the poses.
    pub fn check(&self, v: &Vitals<'_>) -> Option<StopReason> {
        let age = |at: Option<f64>| at.map_or(f64::INFINITY, |a| v.now - a);
        if let Some(what) = v.fault {
            return Some(StopReason::Health { what: what.into() });
        }
        let odo = age(v.odometry_at);
        if odo > self.link_timeout {
            return Some(StopReason::LinkLost { age: odo });
        }
        let pose = age(v.pose_at);
        (pose > self.pose_timeout).then_some(StopReason::StalePose { age: pose })
    }

    /// Checks the timeouts are usable (positive, finite).
    pub fn validate(&self) -> Result<(), String> {
        for (name, x) in [
            ("pose_timeout", self.pose_timeout),
            ("link_timeout", self.link_timeout),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(format!(
                    "{name} must be a positive number of seconds, got {x}"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(now: f64, pose: Option<f64>, odo: Option<f64>) -> Option<StopReason> {
        WatchdogConfig::default().check(&Vitals {
            now,
            pose_at: pose,
            odometry_at: odo,
            fault: None,
        })
    }

    #[test]
    fn trips_exactly_past_each_timeout() {
        assert_eq!(at(1.0, Some(0.81), Some(0.9)), None);
        assert!(
            matches!(at(1.0, Some(0.79), Some(0.9)), Some(StopReason::StalePose { age }) if (age - 0.21).abs() < 1e-12)
        );
        assert!(matches!(
            at(1.0, Some(0.99), Some(0.49)),
            Some(StopReason::LinkLost { .. })
        ));
        assert!(
            matches!(at(1.0, None, Some(1.0)), Some(StopReason::StalePose { age }) if age.is_infinite())
        );
    }

    #[test]
    fn a_fault_wins_and_is_named() {
        let r = WatchdogConfig::default().check(&Vitals {
            now: 1.0,
            pose_at: Some(1.0),
            odometry_at: Some(1.0),
            fault: Some("cmd_vel publish refused"),
        });
        assert_eq!(
            r.map(|r| r.to_string()).as_deref(),
            Some("health: cmd_vel publish refused")
        );
    }

    #[test]
    fn bad_timeouts_are_refused() {
        let c = WatchdogConfig {
            pose_timeout: f64::NAN,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("pose_timeout"));
    }
}
