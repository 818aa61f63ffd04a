//! The fleet: every robot of a run behind one trait, so the run loop is written once for the
//! simulator, for real robots and for a shadow run. A fleet has ids and a clock, a view of each
//! robot (what the robot itself reports: estimate, odometry, health, its drive), takes commands,
//! advances to a time and says what happened; ground truth only where there is one.

use crate::backend::{BackendError, Health, Odometry, Pose2, PoseSample, RobotBackend, Twist};
use crate::sim_backend::{ContactEvent, SimWorld, StepMotion};

/// Tracker poses older than this (s), or with confidence at or below [`MIN_COND`], are not
/// used; the estimate falls back to wheel odometry.
pub const MAX_POSE_AGE: f64 = 0.05;
pub const MIN_COND: f64 = 0.8;

/// The controller's pose estimate: the tracker's when fresh and confident, else odometry.
pub fn estimate(now: f64, tracked: Option<PoseSample>, odometry: &Odometry) -> Pose2 {
    match tracked {
        Some(s) if now - s.t <= MAX_POSE_AGE && s.cond > MIN_COND => s.pose,
        _ => odometry.pose,
    }
}

/// What the robot's drive reports: the command it holds (after its own quantising and limits),
/// its accelerations and its wheel speeds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveState {
    pub command: Twist,
    /// Linear (m/s²) and angular (rad/s²) acceleration over the last step.
    pub acceleration: (f64, f64),
    /// Left and right wheel speeds (rad/s).
    pub wheels: (f64, f64),
}

/// One robot as its controllers see it: nothing here needs a simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotView {
    pub t: f64,
    pub estimate: Pose2,
    pub tracked: Option<PoseSample>,
    pub odometry: Odometry,
    pub health: Health,
    pub drive: DriveState,
}

/// Ground truth of one robot over the step just taken (simulators only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    pub pose: Pose2,
    pub velocity: Twist,
    /// The continuous motion within the step (what a simulated board rides on).
    pub motion: StepMotion,
}

/// Something a fleet reports from an advance.
#[derive(Debug, Clone, PartialEq)]
pub enum FleetEvent {
    Contact(ContactEvent),
    /// A robot's link went down (real robots: no messages within the watchdog's time).
    LinkDown {
        robot: String,
        why: String,
    },
    /// The watchdog stopped a robot (zero velocity sent at once).
    Stopped {
        robot: String,
        reason: crate::watchdog::StopReason,
    },
    /// What tripped the watchdog is well again: the robot takes commands again.
    Released {
        robot: String,
    },
    /// A shadow twin and reality parted by more than the threshold.
    Diverged {
        robot: String,
        error: f64,
        threshold: f64,
    },
}

/// Every robot of a run.
pub trait Fleet {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn id(&self, i: usize) -> &str;
    /// The fleet's clock (s): simulated time, or wall time since the run started.
    fn now(&self) -> f64;
    /// The base control period (s): commands take effect on this grid.
    fn step_period(&self) -> f64;
    fn view(&self, i: usize) -> RobotView;
    /// Sends robot `i` a velocity command (the robot quantises and limits it).
    fn send(&mut self, i: usize, cmd: Twist) -> Result<(), BackendError>;
    /// Advances to `t` (s): the simulator steps, real robots wait. Returns what happened.
    fn advance_to(&mut self, t: f64) -> Result<Vec<FleetEvent>, BackendError>;
    /// Robot `i`'s ground truth, where the fleet has one (None for real robots).
    fn truth(&self, i: usize) -> Option<Truth>;
    /// Stops every robot now (zero velocity): every exit from a run calls it.
    fn stop(&mut self) {}
    /// How far a shadow twin's robot `i` is from where reality put it (m), in shadow runs.
    fn shadow_error(&self, _i: usize) -> Option<f64> {
        None
    }
}

impl Fleet for SimWorld {
    fn len(&self) -> usize {
        self.robot_count()
    }
    fn id(&self, i: usize) -> &str {
        self.robot_id(i)
    }
    fn now(&self) -> f64 {
        self.time()
    }
    fn step_period(&self) -> f64 {
        self.dt()
    }
    fn view(&self, i: usize) -> RobotView {
        let base = self.base_ctrl(i);
        let (tracked, odometry, health) = self.sensed(i);
        RobotView {
            t: self.time(),
            estimate: estimate(self.time(), tracked, &odometry),
            tracked,
            odometry,
            health,
            drive: DriveState {
                command: base.command(),
                acceleration: base.acceleration(),
                wheels: base.wheel_speeds(),
            },
        }
    }
    fn send(&mut self, i: usize, cmd: Twist) -> Result<(), BackendError> {
        self.robot(i).send_cmd(cmd)
    }
    fn advance_to(&mut self, t: f64) -> Result<Vec<FleetEvent>, BackendError> {
        while self.time() + 0.5 * self.dt() < t {
            self.step();
        }
        Ok(self
            .drain_events()
            .into_iter()
            .map(FleetEvent::Contact)
            .collect())
    }
    fn truth(&self, i: usize) -> Option<Truth> {
        Some(Truth {
            pose: self.true_pose(i),
            velocity: self.true_velocity(i),
            motion: *self.last_motion(i),
        })
    }
}
