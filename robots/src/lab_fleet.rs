//! The fleet of real robots: the same [`Fleet`] the simulator is, on the wall clock. Each robot
//! has a [`RobotLink`] (ROS 2 topics, or a test double) that takes velocity commands and brings
//! odometry and, where the robot's poses come over it, poses; or a [`PoseFeed`] of tracker poses
//! (PhaseSpace). Commands leave through base_ctrl — quantised, speed, acceleration and jerk
//! limited — at the base rate, whatever the policy asks; the watchdog zeroes a robot the moment
//! its poses go stale or its link falls silent, and dropping the fleet stops every robot.

use crate::backend::{BackendError, Health, Odometry, Pose2, PoseSample, Twist};
use crate::base_ctrl::BaseCtrl;
use crate::fleet::{estimate, DriveState, Fleet, FleetEvent, RobotView, Truth};
use crate::profile::RobotProfile;
use crate::watchdog::{StopReason, Vitals, WatchdogConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What arrived over a robot's link since it was last asked.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Received {
    /// The newest pose, in the floor frame (a pose topic).
    pub pose: Option<Pose2>,
    /// The newest odometry, in the robot's own odom frame (zero where it was switched on).
    pub odometry: Option<(Pose2, Twist)>,
}

/// One real robot's link: commands out, odometry (and maybe poses) in. Never blocks.
pub trait RobotLink: Send {
    /// Publishes a velocity command (already through base_ctrl). An error is a health fault.
    fn publish(&mut self, cmd: Twist) -> Result<(), String>;
    /// What arrived since the last call.
    fn take(&mut self) -> Received;
}

/// Tracker poses of one robot (PhaseSpace): the newest since the last call, floor frame, with
/// its confidence.
pub trait PoseFeed: Send {
    fn take(&mut self) -> Option<(Pose2, f64)>;
}

/// Where a real robot's poses come from.
pub enum PoseSource {
    /// Over its link (geometry_msgs/PoseStamped on /<ns>/pose).
    Link,
    /// A tracker feed of its own.
    Feed(Box<dyn PoseFeed>),
    /// None: the robot runs on odometry alone and the watchdog does not wait for poses.
    Odometry,
}

/// One real robot as the scenario gives it.
pub struct LabRobot {
    pub id: String,
    pub profile: RobotProfile,
    /// Where the robot stands at the start: its odometry is anchored here.
    pub start: Pose2,
    pub link: Box<dyn RobotLink>,
    pub poses: PoseSource,
}

/// How late the fleet's steps ran against the wall clock.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Lateness {
    /// Steps that began more than one base period after their time.
    pub late_steps: u64,
    /// The worst delay (s).
    pub worst: f64,
}

struct Robot {
    cfg: LabRobot,
    base: BaseCtrl,
    tracked: Option<PoseSample>,
    odometry: Odometry,
    odometry_at: Option<f64>,
    fault: Option<String>,
    stopped: Option<StopReason>,
}

/// Real robots on the wall clock.
pub struct LabFleet {
    robots: Vec<Robot>,
    dt: f64,
    watchdog: WatchdogConfig,
    /// Tracker poses at or below this confidence are dropped.
    min_cond: f64,
    /// Set from outside (Ctrl-C): waiting for the robots gives up.
    interrupt: Arc<AtomicBool>,
    clock: Instant,
    /// The time reached (s): the last step's scheduled end.
    t: f64,
    lateness: Lateness,
}

/// Anchors odometry from the robot's odom frame at its start pose in the floor frame.
pub fn anchored(start: Pose2, odom: Pose2) -> Pose2 {
    let (s, c) = start.theta.sin_cos();
    Pose2 {
        x: start.x + c * odom.x - s * odom.y,
        y: start.y + s * odom.x + c * odom.y,
        theta: crate::backend::wrap_angle(start.theta + odom.theta),
    }
}

impl LabFleet {
    pub fn new(
        robots: Vec<LabRobot>,
        dt: f64,
        watchdog: WatchdogConfig,
        min_cond: f64,
        interrupt: Arc<AtomicBool>,
    ) -> Self {
        let robots = robots
            .into_iter()
            .map(|cfg| Robot {
                base: BaseCtrl::new(&cfg.profile),
                odometry: Odometry {
                    t: 0.0,
                    pose: cfg.start,
                    twist: Twist::default(),
                },
                cfg,
                tracked: None,
                odometry_at: None,
                fault: None,
                stopped: None,
            })
            .collect();
        Self {
            robots,
            dt,
            watchdog,
            min_cond,
            interrupt,
            clock: Instant::now(),
            t: 0.0,
            lateness: Lateness::default(),
        }
    }

    /// Waits until every robot has sent odometry (and a pose, where poses are expected), then
    /// starts the clock. Err: for each robot still silent, what is missing.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), Vec<String>> {
        let until = Instant::now() + timeout;
        loop {
            self.poll(0.0);
            let missing = self.missing();
            if missing.is_empty() {
                break;
            }
            if Instant::now() >= until || self.interrupt.load(Ordering::Relaxed) {
                return Err(missing);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.clock = Instant::now();
        Ok(())
    }

    fn missing(&self) -> Vec<String> {
        let mut out = Vec::new();
        for r in &self.robots {
            if r.odometry_at.is_none() {
                out.push(format!("`{}`: no odometry yet", r.cfg.id));
            }
            if !matches!(r.cfg.poses, PoseSource::Odometry) && r.tracked.is_none() {
                out.push(format!("`{}`: no pose yet", r.cfg.id));
            }
        }
        out
    }

    pub fn lateness(&self) -> Lateness {
        self.lateness
    }

    /// Zero velocity to every robot now (every exit from a run).
    pub fn stop_all(&mut self) {
        for r in &mut self.robots {
            r.base.halt();
            let _ = r.cfg.link.publish(Twist::default());
        }
    }

    /// Takes what arrived on every link, stamped `now`.
    fn poll(&mut self, now: f64) {
        let min_cond = self.min_cond;
        for r in &mut self.robots {
            let got = r.cfg.link.take();
            if let Some((odom, twist)) = got.odometry {
                if finite(&odom) && twist.v.is_finite() && twist.w.is_finite() {
                    r.odometry = Odometry {
                        t: now,
                        pose: anchored(r.cfg.start, odom),
                        twist,
                    };
                    r.odometry_at = Some(now);
                } else {
                    r.fault = Some(format!("odometry not finite: {odom:?} {twist:?}"));
                }
            }
            // A pose topic carries no confidence: only a tracker feed's is judged.
            let pose = match &mut r.cfg.poses {
                PoseSource::Link => got.pose.map(|p| (p, 1.0)),
                PoseSource::Feed(feed) => feed.take().filter(|(_, c)| *c > min_cond),
                PoseSource::Odometry => None,
            };
            if let Some((pose, cond)) = pose.filter(|(p, _)| finite(p)) {
                r.tracked = Some(PoseSample { t: now, pose, cond });
            }
        }
    }

    /// The watchdog's word on robot `i` now, with the event when it changes.
    fn watch(&mut self, i: usize) -> Option<FleetEvent> {
        let now = self.t;
        let r = &mut self.robots[i];
        let vitals = Vitals {
            now,
            pose_at: match r.cfg.poses {
                PoseSource::Odometry => Some(now),
                _ => r.tracked.map(|s| s.t),
            },
            odometry_at: r.odometry_at,
            fault: r.fault.as_deref(),
        };
        let verdict = self.watchdog.check(&vitals);
        let robot = r.cfg.id.clone();
        match (verdict, r.stopped.is_some()) {
            (Some(reason), false) => {
                r.base.halt();
                r.stopped = Some(reason.clone());
                Some(FleetEvent::Stopped { robot, reason })
            }
            (None, true) => {
                r.stopped = None;
                r.fault = None;
                Some(FleetEvent::Released { robot })
            }
            _ => None,
        }
    }

    /// Sleeps until `t` on the fleet's clock (returns at once when already past it).
    fn sleep_until(&mut self, t: f64) {
        let now = self.clock.elapsed().as_secs_f64();
        if now < t {
            std::thread::sleep(Duration::from_secs_f64(t - now));
        } else if now - t > self.dt {
            self.lateness.late_steps += 1;
            self.lateness.worst = self.lateness.worst.max(now - t);
        }
    }
}

fn finite(p: &Pose2) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()
}

impl Fleet for LabFleet {
    fn len(&self) -> usize {
        self.robots.len()
    }
    fn id(&self, i: usize) -> &str {
        &self.robots[i].cfg.id
    }
    fn now(&self) -> f64 {
        self.t
    }
    fn step_period(&self) -> f64 {
        self.dt
    }
    fn view(&self, i: usize) -> RobotView {
        let r = &self.robots[i];
        RobotView {
            t: self.t,
            estimate: estimate(self.t, r.tracked, &r.odometry),
            tracked: r.tracked,
            odometry: r.odometry,
            // The watchdog's hold is not a bumper stop: the policies need not recover from it.
            health: Health {
                blocked: false,
                pose_age: r.tracked.map_or(f64::INFINITY, |s| self.t - s.t),
                contacts: 0,
            },
            drive: DriveState {
                command: r.base.command(),
                acceleration: r.base.acceleration(),
                wheels: r.base.wheel_speeds(),
            },
        }
    }
    fn send(&mut self, i: usize, cmd: Twist) -> Result<(), BackendError> {
        let r = &mut self.robots[i];
        r.base.set_command(cmd.checked(&r.cfg.id)?);
        Ok(())
    }
    /// Publishes each robot's limited velocity for the step (zero where the watchdog holds
    /// it), waits for the wall clock to reach `t`, then takes what arrived.
    fn advance_to(&mut self, t: f64) -> Result<Vec<FleetEvent>, BackendError> {
        let mut events = Vec::new();
        for i in 0..self.robots.len() {
            events.extend(self.watch(i));
            let r = &mut self.robots[i];
            let cmd = if r.stopped.is_some() {
                Twist::default()
            } else {
                r.base.update(self.dt)
            };
            if let Err(e) = r.cfg.link.publish(cmd) {
                r.fault.get_or_insert(format!("cmd_vel not sent: {e}"));
            }
        }
        self.sleep_until(t);
        self.t = t;
        self.poll(t);
        Ok(events)
    }
    fn truth(&self, _i: usize) -> Option<Truth> {
        None
    }
    fn stop(&mut self) {
        self.stop_all();
    }
}

impl Drop for LabFleet {
    /// A panic or an early return still leaves every robot stopped.
    fn drop(&mut self) {
        self.stop_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// A link that records what it is sent and delivers what the test queues.
    #[derive(Clone, Default)]
    struct Fake(Arc<Mutex<(Vec<Twist>, Received)>>);

    impl RobotLink for Fake {
        fn publish(&mut self, cmd: Twist) -> Result<(), String> {
            self.0.lock().unwrap().0.push(cmd);
            Ok(())
        }
        fn take(&mut self) -> Received {
            std::mem::take(&mut self.0.lock().unwrap().1)
        }
    }

    fn fleet(link: Fake) -> LabFleet {
        let robot = LabRobot {
            id: "tb3_1".into(),
            profile: RobotProfile::burger(),
            start: Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
            link: Box::new(link),
            poses: PoseSource::Link,
        };
        LabFleet::new(
            vec![robot],
            0.01,
            WatchdogConfig::default(),
            0.8,
            Default::default(),
        )
    }

    fn deliver(link: &Fake, pose: bool) {
        let mut g = link.0.lock().unwrap();
        g.1.odometry = Some((Pose2::new(0.1, 0.0, 0.0), Twist::default()));
        if pose {
            g.1.pose = Some(Pose2::new(1.0, 2.1, 1.5));
        }
    }

    #[test]
    fn odometry_is_anchored_at_the_start_pose() {
        let p = anchored(
            Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
            Pose2::new(0.1, 0.0, 0.2),
        );
        assert!(
            (p.x - 1.0).abs() < 1e-12
                && (p.y - 2.1).abs() < 1e-12
                && (p.theta - (std::f64::consts::FRAC_PI_2 + 0.2)).abs() < 1e-12
        );
    }

    #[test]
    fn commands_leave_through_base_ctrl_and_the_watchdog_zeroes_them() {
        let link = Fake::default();
        let mut f = fleet(link.clone());
        deliver(&link, true);
        f.wait_ready(Duration::from_secs(1)).unwrap();
        // The policy asks far beyond the Burger's limits: what leaves is ramped and clamped.
        f.send(0, Twist { v: 5.0, w: -40.0 }).unwrap();
        let mut k = 0;
        for _ in 0..10 {
            k += 1;
            deliver(&link, true);
            assert!(f.advance_to(k as f64 * 0.01).unwrap().is_empty());
        }
        let sent = link.0.lock().unwrap().0.clone();
        let p = RobotProfile::burger();
        for w in sent.windows(2) {
            assert!(
                w[1].v <= p.v_max + 1e-12
                    && (w[1].v - w[0].v).abs() <= p.lin_acc_max * 0.01 + 1e-12
            );
        }
        assert!(sent.last().unwrap().v > 0.0);
        // Poses stop: still driving until 200 ms have passed, then zero at once.
        let mut stopped_at = None;
        while stopped_at.is_none() {
            k += 1;
            deliver(&link, false);
            let ev = f.advance_to(k as f64 * 0.01).unwrap();
            if let Some(FleetEvent::Stopped { reason, .. }) = ev.first() {
                assert!(matches!(reason, StopReason::StalePose { .. }));
                stopped_at = Some(k);
            }
        }
        let age = (stopped_at.unwrap() - 11) as f64 * 0.01;
        assert!(
            age > 0.2 && age <= 0.2 + 0.01 + 1e-9,
            "tripped {age} s after the last pose"
        );
        assert_eq!(*link.0.lock().unwrap().0.last().unwrap(), Twist::default());
        // Poses come back: the robot is released, with its ramp starting from rest.
        deliver(&link, true);
        k += 1;
        f.advance_to(k as f64 * 0.01).unwrap();
        k += 1;
        let ev = f.advance_to(k as f64 * 0.01).unwrap();
        assert!(
            matches!(ev.first(), Some(FleetEvent::Released { .. })),
            "{ev:?}"
        );
    }

    #[test]
    fn stopping_and_dropping_send_zero() {
        let link = Fake::default();
        let mut f = fleet(link.clone());
        deliver(&link, true);
        f.wait_ready(Duration::from_secs(1)).unwrap();
        f.send(0, Twist { v: 0.1, w: 0.0 }).unwrap();
        f.advance_to(0.01).unwrap();
        f.stop();
        assert_eq!(*link.0.lock().unwrap().0.last().unwrap(), Twist::default());
        link.0.lock().unwrap().0.clear();
        drop(f);
        assert_eq!(link.0.lock().unwrap().0, vec![Twist::default()]);
    }

    #[test]
    fn low_confidence_poses_are_dropped_and_silence_is_reported() {
        struct Feed(f64);
        impl PoseFeed for Feed {
            fn take(&mut self) -> Option<(Pose2, f64)> {
                Some((Pose2::new(1.0, 1.0, 0.0), self.0))
            }
        }
        let link = Fake::default();
        let robot = LabRobot {
            id: "tb3_2".into(),
            profile: RobotProfile::burger(),
            start: Pose2::default(),
            link: Box::new(link.clone()),
            poses: PoseSource::Feed(Box::new(Feed(0.5))),
        };
        let mut f = LabFleet::new(
            vec![robot],
            0.01,
            WatchdogConfig::default(),
            0.8,
            Default::default(),
        );
        deliver(&link, false);
        let missing = f.wait_ready(Duration::from_millis(50)).unwrap_err();
        assert_eq!(missing, vec!["`tb3_2`: no pose yet".to_string()]);
    }
}
