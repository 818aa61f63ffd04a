//! The referee: judges the run from the best pose there is (the ground truth in a simulation,
//! the robot's estimate on real robots), never from what the controllers believe. Waypoints
//! reached, tasks finished, distance driven, cells visited and covered, collisions counted:
//! one [`RobotRecord`] per robot, kept as the run goes.

use crate::events::{Event, EventKind};
use crate::safety_supervisor::Supervisor;
use robots::{ContactKind, Pose2, RobotView, Truth, Twist};
use scenario::Waypoint;
use serde::{Deserialize, Serialize};
use world::mapper::{Coverage, OccupancyGrid};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointResult {
    pub name: String,
    pub reached: bool,
    /// Time it was first reached (s).
    pub t: Option<f64>,
}

/// One robot's record of the run.
#[derive(Debug, Clone)]
pub struct RobotRecord {
    pub id: String,
    /// Its waypoints (positions judged against) and what became of them.
    route: Vec<[f64; 2]>,
    pub waypoints: Vec<WaypointResult>,
    pub distance: f64,
    pub finish: Option<f64>,
    pub coast_collisions: u32,
    pub robot_collisions: u32,
    /// Cells its centre passed through.
    pub visits: Coverage,
    /// Its safety supervisor (robots carrying a board).
    pub safety: Option<Supervisor>,
    /// Longest stretch its drive was held by a contact (s), and when the current one began.
    pub longest_blocked: f64,
    blocked_since: Option<f64>,
}

/// Where a robot is judged to be after a step, how fast it moves, and whether a contact
/// holds its drive.
#[derive(Debug, Clone, Copy)]
pub struct Judged {
    pub pose: Pose2,
    pub velocity: Twist,
    pub blocked: bool,
}

impl Judged {
    /// From what the fleet says of a robot: its ground truth where there is one, else its own
    /// estimate and odometry.
    pub fn from(view: &RobotView, truth: Option<&Truth>) -> Self {
        let (pose, velocity) = match truth {
            Some(t) => (t.pose, t.velocity),
            None => (view.estimate, view.odometry.twist),
        };
        Self {
            pose,
            velocity,
            blocked: view.health.blocked,
        }
    }
}

impl RobotRecord {
    pub fn new(id: &str, route: &[Waypoint], visits: Coverage) -> Self {
        Self {
            id: id.to_string(),
            route: route.iter().map(|w| w.pos).collect(),
            waypoints: route
                .iter()
                .map(|w| WaypointResult {
                    name: w.name.clone(),
                    reached: false,
                    t: None,
                })
                .collect(),
            distance: 0.0,
            finish: None,
            coast_collisions: 0,
            robot_collisions: 0,
            visits,
            safety: None,
            longest_blocked: 0.0,
            blocked_since: None,
        }
    }

    pub fn collisions(&self) -> u32 {
        self.coast_collisions + self.robot_collisions
    }

    /// Counts a contact that the fleet reported (debounced repeats are not collisions).
    pub fn count_contact(&mut self, other: &ContactKind, counted: bool) {
        match (counted, other) {
            (false, _) => {}
            (true, ContactKind::Coast) => self.coast_collisions += 1,
            (true, ContactKind::Robot(_)) => self.robot_collisions += 1,
        }
    }

    /// Judges one step that ended at `t` with the robot moved from `before` to `now`; `done`:
    /// its policy says the task is over. Returns the events it saw.
    pub fn judge(
        &mut self,
        t: f64,
        before: Pose2,
        now: Judged,
        done: bool,
        tolerance: f64,
    ) -> Vec<Event> {
        let mut events = Vec::new();
        self.time_blocked(t, now.blocked);
        self.distance += now.pose.distance_to(before.xy());
        self.visits.visit(now.pose.xy());
        if let Some(k) = self.waypoints.iter().position(|w| !w.reached) {
            if now.pose.distance_to(self.route[k]) <= tolerance {
                let w = &mut self.waypoints[k];
                w.reached = true;
                w.t = Some(t);
                let name = w.name.clone();
                events.push(Event::new(
                    t,
                    &self.id,
                    EventKind::Waypoint { index: k, name },
                ));
            }
        }
        let still = now.velocity.v.abs() < 1e-9 && now.velocity.w.abs() < 1e-9;
        if self.finish.is_none() && done && still {
            self.finish = Some(t);
            events.push(Event::new(t, &self.id, EventKind::Done));
        }
        events
    }
}

impl RobotRecord {
    /// Times the stretches a contact holds the drive (pressed against an obstacle).
    fn time_blocked(&mut self, t: f64, blocked: bool) {
        match (blocked, self.blocked_since) {
            (true, None) => self.blocked_since = Some(t),
            (true, Some(t0)) => self.longest_blocked = self.longest_blocked.max(t - t0),
            (false, _) => self.blocked_since = None,
        }
    }
}

/// Marks the cells whose centre is within `radius` of `p` (the planner's coverage definition).
pub fn mark_covered(grid: &OccupancyGrid, p: [f64; 2], radius: f64, covered: &mut [bool]) {
    let s = grid.cell_size();
    let reach = (radius / s).ceil() as i64 + 1;
    let (c0, r0) = ((p[0] / s).floor() as i64, (p[1] / s).floor() as i64);
    for r in r0 - reach..=r0 + reach {
        for c in c0 - reach..=c0 + reach {
            if grid.contains(c, r) {
                let cell = (c as usize, r as usize);
                let q = grid.cell_center(cell);
                if (q[0] - p[0]).hypot(q[1] - p[1]) <= radius {
                    covered[grid.index(cell)] = true;
                }
            }
        }
    }
}
