//! policy_node: the decision makers behind the [`Policy`] trait. A policy sees its robot's
//! [`RobotView`] and a read-only [`TeamView`], nothing simulation-only, so the same code drives
//! a simulated or a real robot. For now: a waypoint follower along a planned polyline (the
//! baseline policy), a script player (timed commands, for tests and manoeuvres), and give-way
//! as a wrapper around any policy.

use crate::events::EventKind;
use robots::backend::wrap_angle;
use robots::{Pose2, RobotView, Twist};

pub use robots::fleet::{estimate, MAX_POSE_AGE, MIN_COND};

/// The team as a policy sees it, read-only: every robot's view, in scenario order, and whether
/// each is still under way (its policy not done).
#[derive(Debug, Clone, Copy)]
pub struct TeamView<'a> {
    pub robots: &'a [RobotView],
    pub under_way: &'a [bool],
}

/// A decision maker for one robot. It sees its own robot's view and the team's; the loop
/// sends its command after the safety supervisor has seen it.
pub trait Policy {
    /// The command for now.
    fn decide(&mut self, me: &RobotView, team: &TeamView<'_>) -> Twist;
    /// Whether the task is over at `t` (the robot may still be stopping).
    fn done(&self, t: f64) -> bool;
    /// Index of the next waypoint, for policies that follow waypoints (telemetry).
    fn next_waypoint(&self) -> usize {
        0
    }
    /// What the policy did that the run should record (recoveries), since the last call.
    fn take_events(&mut self) -> Vec<EventKind> {
        Vec::new()
    }
}

/// Gains and geometry of the follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Pure-pursuit look-ahead along the path (m).
    pub lookahead: f64,
    /// Turn in place above this heading error (rad).
    pub turn_in_place: f64,
    /// ω = gain · heading error, clamped by the robot.
    pub heading_gain: f64,
    /// Speed is scaled down within this distance of the final waypoint (m).
    pub slow_radius: f64,
    pub v_max: f64,
    pub w_max: f64,
}

impl FollowerConfig {
    pub fn for_limits(v_max: f64, w_max: f64) -> Self {
        Self {
            lookahead: 0.15,
            turn_in_place: 0.35,
            heading_gain: 2.5,
            slow_radius: 0.3,
            v_max,
            w_max,
        }
    }
}

/// Follows a polyline through waypoints in order: a waypoint counts as passed when the estimate
/// comes within `tolerance`; after the last one it stops and reports done.
#[derive(Debug, Clone)]
pub struct WaypointFollower {
    cfg: FollowerConfig,
    path: Vec<[f64; 2]>,
    /// Arc length along `path` of each waypoint.
    waypoint_s: Vec<f64>,
    /// Cumulative arc length at each path vertex.
    cum: Vec<f64>,
    /// Per waypoint: it counts as passed when the estimate comes this close (m).
    tolerances: Vec<f64>,
    next: usize,
    /// Progress along the path (m): the projection never moves backwards.
    s: f64,
}

impl WaypointFollower {
    /// `waypoint_indices[k]` is the index in `path` of waypoint k, passed within `tolerances[k]`.
    pub fn new(
        cfg: FollowerConfig,
        path: Vec<[f64; 2]>,
        waypoint_indices: &[usize],
        tolerances: Vec<f64>,
    ) -> Self {
        let mut cum = vec![0.0; path.len()];
        for i in 1..path.len() {
            cum[i] = cum[i - 1] + (path[i][0] - path[i - 1][0]).hypot(path[i][1] - path[i - 1][1]);
        }
        let waypoint_s = waypoint_indices
            .iter()
            .map(|&i| cum[i.min(path.len().saturating_sub(1))])
            .collect();
        Self {
            cfg,
            path,
            waypoint_s,
            cum,
            tolerances,
            next: 0,
            s: 0.0,
        }
    }

    /// Index of the next waypoint to reach (== count when done).
    pub fn next_index(&self) -> usize {
        self.next
    }
    pub fn is_done(&self) -> bool {
        self.next >= self.waypoint_s.len()
    }
    pub fn path(&self) -> &[[f64; 2]] {
        &self.path
    }

    fn point_at(&self, s: f64) -> [f64; 2] {
        let i = self
            .cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.path.len().max(2) - 1);
        if self.path.len() < 2 {
            return self.path.first().copied().unwrap_or([0.0, 0.0]);
        }
        let (a, b) = (self.path[i - 1], self.path[i]);
        let len = self.cum[i] - self.cum[i - 1];
        let u = if len > 0.0 {
            ((s - self.cum[i - 1]) / len).clamp(0.0, 1.0)
        } else {
            1.0
        };
        [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]
    }

    /// Projects `p` on the path, searching forward from the current progress within a window
    /// that ends at the next waypoint: a path that doubles back passes close to its own later
    /// legs, and progress that jumped onto one would skip the waypoints between (a waypoint is
    /// passed only by coming within its tolerance).
    fn project(&mut self, p: [f64; 2]) {
        let next_wp = self
            .waypoint_s
            .get(self.next)
            .copied()
            .unwrap_or(f64::INFINITY);
        let window = (self.s + 2.0 * self.cfg.lookahead + 0.2).min(next_wp);
        let mut best = (f64::INFINITY, self.s);
        for i in 1..self.path.len() {
            if self.cum[i] < self.s {
                continue;
            }
            if self.cum[i - 1] > window {
                break;
            }
            let (a, b) = (self.path[i - 1], self.path[i]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let len2 = d[0] * d[0] + d[1] * d[1];
            let u = if len2 > 0.0 {
                (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + u * d[0], a[1] + u * d[1]];
            let dist = (p[0] - q[0]).hypot(p[1] - q[1]);
            let s = (self.cum[i - 1] + u * len2.sqrt()).min(next_wp);
            if dist < best.0 && s >= self.s {
                best = (dist, s);
            }
        }
        self.s = best.1;
    }

    /// The command for estimated pose `pose`.
    pub fn command(&mut self, pose: Pose2) -> Twist {
        if self.is_done() || self.path.is_empty() {
            return Twist::default();
        }
        let wp = self.point_at(self.waypoint_s[self.next]);
        if pose.distance_to(wp) <= self.tolerances.get(self.next).copied().unwrap_or(0.0) {
            self.s = self.s.max(self.waypoint_s[self.next]);
            self.next += 1;
            if self.is_done() {
                return Twist::default();
            }
        }
        self.project(pose.xy());
        let s_wp = self.waypoint_s[self.next];
        let target = if self.s + self.cfg.lookahead >= s_wp {
            self.point_at(s_wp)
        } else {
            self.point_at(self.s + self.cfg.lookahead)
        };
        let err = wrap_angle((target[1] - pose.y).atan2(target[0] - pose.x) - pose.theta);
        let w = (self.cfg.heading_gain * err).clamp(-self.cfg.w_max, self.cfg.w_max);
        if err.abs() > self.cfg.turn_in_place {
            return Twist { v: 0.0, w };
        }
        let last = self.next + 1 == self.waypoint_s.len();
        let slow = if last {
            (pose.distance_to(wp) / self.cfg.slow_radius).clamp(0.25, 1.0)
        } else {
            1.0
        };
        Twist {
            v: self.cfg.v_max * err.cos() * slow,
            w,
        }
    }
}

impl Policy for WaypointFollower {
    fn decide(&mut self, me: &RobotView, _team: &TeamView<'_>) -> Twist {
        self.command(me.estimate)
    }
    fn done(&self, _t: f64) -> bool {
        self.is_done()
    }
    fn next_waypoint(&self) -> usize {
        self.next_index()
    }
}

/// Right of way among robots following paths: robots listed earlier in the scenario have it.
/// A robot waits (zero twist) while a robot with the right of way is within `reach` of it
/// (centre to centre, m) and ahead of it (within ±90° of its heading), so two paths that cross
/// are passed one robot at a time. `with_right_of_way`: those robots' poses as the tracker
/// reports them. Head-on on one corridor it cannot help (the robot with the right of way still
/// meets the one waiting): that needs a policy that plans around robots.
pub fn give_way(cmd: Twist, me: Pose2, with_right_of_way: &[Pose2], reach: f64) -> Twist {
    let blocked = with_right_of_way.iter().any(|o| {
        let (dx, dy) = (o.x - me.x, o.y - me.y);
        dx.hypot(dy) < reach && dx * me.theta.cos() + dy * me.theta.sin() > 1e-9
    });
    if blocked {
        Twist::default()
    } else {
        cmd
    }
}

/// Plays timed [t, v, ω] commands: each holds from its time until the next one's.
#[derive(Debug, Clone)]
pub struct ScriptPlayer {
    script: Vec<[f64; 3]>,
}

impl ScriptPlayer {
    pub fn new(script: Vec<[f64; 3]>) -> Self {
        Self { script }
    }
    pub fn command_at(&self, t: f64) -> Twist {
        let n = self.script.partition_point(|c| c[0] <= t);
        n.checked_sub(1).map_or(Twist::default(), |i| Twist {
            v: self.script[i][1],
            w: self.script[i][2],
        })
    }
    /// The script is over once its last command (held forever) has started and is a stop.
    pub fn is_done(&self, t: f64) -> bool {
        self.script
            .last()
            .is_none_or(|c| t >= c[0] && c[1] == 0.0 && c[2] == 0.0)
    }
}

impl Policy for ScriptPlayer {
    fn decide(&mut self, me: &RobotView, _team: &TeamView<'_>) -> Twist {
        self.command_at(me.t)
    }
    fn done(&self, t: f64) -> bool {
        self.is_done(t)
    }
}

/// Give-way around any policy: while robot `index` is under way, it waits (zero twist) for a
/// robot listed before it that is under way too, ahead and within `reach` ([`give_way`]).
pub struct GiveWay<P> {
    pub inner: P,
    pub index: usize,
    pub reach: f64,
}

impl<P: Policy> Policy for GiveWay<P> {
    fn decide(&mut self, me: &RobotView, team: &TeamView<'_>) -> Twist {
        let cmd = self.inner.decide(me, team);
        if !team.under_way.get(self.index).copied().unwrap_or(false) {
            return cmd;
        }
        let ahead: Vec<Pose2> = (0..self.index.min(team.robots.len()))
            .filter(|&j| team.under_way[j])
            .map(|j| team.robots[j].estimate)
            .collect();
        give_way(cmd, me.estimate, &ahead, self.reach)
    }
    fn done(&self, t: f64) -> bool {
        self.inner.done(t)
    }
    fn next_waypoint(&self) -> usize {
        self.inner.next_waypoint()
    }
    fn take_events(&mut self) -> Vec<EventKind> {
        self.inner.take_events()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_gives_way_only_to_one_ahead_and_within_reach() {
        let go = Twist { v: 0.2, w: 0.1 };
        let me = Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2); // facing +y
        let wait = |o: Pose2| give_way(go, me, &[o], 0.5);
        assert_eq!(
            wait(Pose2::new(1.2, 1.3, 0.0)),
            Twist::default(),
            "ahead, 0.36 m"
        );
        assert_eq!(wait(Pose2::new(1.0, 0.7, 0.0)), go, "behind");
        assert_eq!(wait(Pose2::new(1.0, 1.6, 0.0)), go, "ahead but 0.6 m away");
        assert_eq!(wait(Pose2::new(1.45, 1.0, 0.0)), go, "abeam is not ahead");
        assert_eq!(
            give_way(go, me, &[], 0.5),
            go,
            "nobody has the right of way"
        );
    }

    #[test]
    fn follower_heads_for_the_path_and_turns_in_place_when_facing_away() {
        let cfg = FollowerConfig::for_limits(0.22, 2.84);
        let mut f = WaypointFollower::new(cfg, vec![[0.0, 0.0], [1.0, 0.0]], &[1], vec![0.1]);
        let c = f.command(Pose2::new(0.0, 0.0, 0.0));
        assert!(c.v > 0.2 && c.w.abs() < 1e-9, "{c:?}");
        let c = f.command(Pose2::new(0.0, 0.0, std::f64::consts::PI));
        assert_eq!(c.v, 0.0);
        assert!(c.w.abs() > 1.0);
        // Left of the path, facing along it: steer right (negative ω).
        let c = f.command(Pose2::new(0.3, 0.1, 0.0));
        assert!(c.w < 0.0, "{c:?}");
        let c = f.command(Pose2::new(0.95, 0.0, 0.0));
        assert_eq!(c, Twist::default());
        assert!(f.is_done());
    }

    #[test]
    fn script_holds_each_command_until_the_next() {
        let p = ScriptPlayer::new(vec![[0.0, 0.1, 0.0], [2.0, 0.0, 1.0], [3.0, 0.0, 0.0]]);
        assert_eq!(p.command_at(1.99), Twist { v: 0.1, w: 0.0 });
        assert_eq!(p.command_at(2.0), Twist { v: 0.0, w: 1.0 });
        assert!(!p.is_done(2.5) && p.is_done(3.0));
    }
}
