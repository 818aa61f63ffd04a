//! Do two robots' planned paths bring them too close at about the same time?
//!
//! Model: all robots set off together at t = 0 and drive their polylines at the same constant
//! speed, so time is arc length s; a robot that has finished waits at its last point (it still
//! occupies the floor there), and a robot with no path waits at its start.
//!
//! Robots a and b (radii ρa, ρb) are in conflict when there are arc lengths s and s′ with
//! |s − s′| ≤ Δ (the *time slack*, in metres of arc length: how far out of step the robots may
//! drift) such that |pa(s) − pb(s′)| < ρa + ρb + margin. The check samples s along robot a every
//! `step` metres (up to the time both have stopped, plus Δ) and measures the exact distance from
//! pa(s) to the piece of b's path between s − Δ and s + Δ; so a conflict deeper than step/2 is never
//! missed. One [`Conflict`] is reported per pair: the earliest sample in conflict.

use serde::Serialize;

/// Parameters of the conflict check (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ConflictCheck {
    /// Δ (m of arc length): the robots may be this far out of step. 0 checks exactly equal times.
    pub time_slack: f64,
    /// Sampling step along the first robot (m).
    pub step: f64,
    /// Extra distance (m) kept between bodies, on top of ρa + ρb.
    pub margin: f64,
}

impl Default for ConflictCheck {
    /// Δ = 0.3 m (≈ 1.4 s at a Burger's 0.22 m/s), 1 cm sampling, no extra margin.
    fn default() -> Self {
        Self {
            time_slack: 0.3,
            step: 0.01,
            margin: 0.0,
        }
    }
}

/// Two robots too close at about the same time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Conflict {
    /// The robots (indices into the input, a < b).
    pub a: usize,
    pub b: usize,
    /// Arc length (m) along a's path, and the arc length along b's path of its closest point.
    pub s_a: f64,
    pub s_b: f64,
    /// Their distance (m), and the least distance allowed (ρa + ρb + margin).
    pub distance: f64,
    pub required: f64,
}

/// A polyline with cumulative arc lengths.
#[derive(Debug, Clone)]
pub(crate) struct Track<'a> {
    pts: &'a [[f64; 2]],
    cum: Vec<f64>,
}

impl<'a> Track<'a> {
    pub(crate) fn new(pts: &'a [[f64; 2]]) -> Self {
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                s += (p[0] - pts[i - 1][0]).hypot(p[1] - pts[i - 1][1]);
            }
            cum.push(s);
        }
        Self { pts, cum }
    }

    pub(crate) fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Position at arc length s, clamped to the path (the waiting rule).
    fn at(&self, s: f64) -> [f64; 2] {
        let n = self.pts.len();
        if n == 1 || s <= 0.0 {
            return self.pts[0];
        }
        if s >= self.length() {
            return self.pts[n - 1];
        }
        let i = self.cum.partition_point(|&c| c <= s).clamp(1, n - 1);
        let (s0, s1) = (self.cum[i - 1], self.cum[i]);
        let t = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
        let (a, b) = (self.pts[i - 1], self.pts[i]);
        [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
    }

    /// Least distance from p to the path between arc lengths lo ≤ hi (clamped), with the arc
    /// length where it is reached.
    fn closest_in_window(&self, p: [f64; 2], lo: f64, hi: f64) -> (f64, f64) {
        let len = self.length();
        let (lo, hi) = (lo.clamp(0.0, len), hi.clamp(0.0, len));
        let q = self.at(lo);
        let mut best = ((p[0] - q[0]).hypot(p[1] - q[1]), lo);
        if hi <= lo {
            return best;
        }
        let first = self.cum.partition_point(|&c| c <= lo).max(1);
        for i in first..self.pts.len() {
            let (s0, s1) = (self.cum[i - 1].max(lo), self.cum[i].min(hi));
            if s1 > s0 {
                let (a, b) = (self.at(s0), self.at(s1));
                let d = [b[0] - a[0], b[1] - a[1]];
                let l2 = d[0] * d[0] + d[1] * d[1];
                let t = if l2 > 0.0 {
                    (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let c = [a[0] + d[0] * t, a[1] + d[1] * t];
                let dist = (p[0] - c[0]).hypot(p[1] - c[1]);
                if dist < best.0 {
                    best = (dist, s0 + (s1 - s0) * t);
                }
            }
            if self.cum[i] >= hi {
                break;
            }
        }
        best
    }
}

/// The earliest conflict between two tracks, if any.
pub(crate) fn pair_conflict(
    (ia, ta, ra): (usize, &Track, f64),
    (ib, tb, rb): (usize, &Track, f64),
    check: &ConflictCheck,
) -> Option<Conflict> {
    let required = ra + rb + check.margin;
    let slack = check.time_slack.max(0.0);
    let end = ta.length().max(tb.length()) + slack;
    let step = if check.step > 0.0 { check.step } else { 0.01 };
    let samples = (end / step).ceil() as usize;
    (0..=samples).find_map(|k| {
        let s = (k as f64 * step).min(end);
        let p = ta.at(s);
        let (distance, s_b) = tb.closest_in_window(p, s - slack, s + slack);
        (distance < required - 1e-9).then_some(Conflict {
            a: ia,
            b: ib,
            s_a: s,
            s_b,
            distance,
            required,
        })
    })
}

/// Every pair of robots in conflict (module documentation), one [`Conflict`] per pair, pairs in
/// order (0, 1), (0, 2), …, (1, 2), …. `robots` holds each robot's path (at least one point) and
/// footprint radius.
///
/// # Panics
/// If a path is empty.
pub fn find_conflicts(robots: &[(&[[f64; 2]], f64)], check: &ConflictCheck) -> Vec<Conflict> {
    assert!(
        robots.iter().all(|(p, _)| !p.is_empty()),
        "every robot needs a path of at least one point (its start)"
    );
    let tracks: Vec<Track> = robots.iter().map(|(p, _)| Track::new(p)).collect();
    let mut out = Vec::new();
    for a in 0..robots.len() {
        for b in a + 1..robots.len() {
            if let Some(c) = pair_conflict(
                (a, &tracks[a], robots[a].1),
                (b, &tracks[b], robots[b].1),
                check,
            ) {
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_at_the_same_time_conflicts_but_not_when_far_out_of_step() {
        // a goes east along y = 1, b goes north along x = 1: both reach (1, 1) at s = 1.
        let a = [[0.0, 1.0], [2.0, 1.0]];
        let b = [[1.0, 0.0], [1.0, 2.0]];
        let c = find_conflicts(&[(&a, 0.1), (&b, 0.1)], &ConflictCheck::default());
        assert_eq!(c.len(), 1);
        // With 0.3 m of slack, a at (s, 1) meets b's stretch around (1, 1) from s ≈ 0.8 on.
        assert!((c[0].s_a - 0.81).abs() < 1e-9, "{:?}", c[0]);
        assert!(c[0].distance < 0.2 && c[0].required == 0.2);
        // In exact step, their distance is √2 |1 − s|: below 0.2 from s ≈ 0.859 on.
        let exact = ConflictCheck {
            time_slack: 0.0,
            ..Default::default()
        };
        let c = find_conflicts(&[(&a, 0.1), (&b, 0.1)], &exact);
        assert!((c[0].s_a - 0.86).abs() < 1e-9, "{:?}", c[0]);
        // b starts 1.5 m further back: it crosses (1, 1) at s = 2.5, when a has parked at (2, 1).
        let b_late = [[1.0, -1.5], [1.0, 2.0]];
        assert!(find_conflicts(&[(&a, 0.1), (&b_late, 0.1)], &ConflictCheck::default()).is_empty());
        // …but with 2 m of slack they may meet.
        let loose = ConflictCheck {
            time_slack: 2.0,
            ..Default::default()
        };
        assert_eq!(
            find_conflicts(&[(&a, 0.1), (&b_late, 0.1)], &loose).len(),
            1
        );
    }

    #[test]
    fn a_parked_robot_blocks_a_later_one() {
        // a stops at (1, 1) after 1 m; b passes (1, 1) at s = 3.
        let a = [[0.0, 1.0], [1.0, 1.0]];
        let b = [[1.0, -2.0], [1.0, 3.0]];
        let c = find_conflicts(&[(&a, 0.1), (&b, 0.1)], &ConflictCheck::default());
        assert_eq!(c.len(), 1);
        assert!(c[0].s_a > 2.5, "{:?}", c[0]);
        // A robot without a path waits at its start.
        let still = [[1.0, 0.5]];
        assert_eq!(
            find_conflicts(&[(&still, 0.1), (&b, 0.1)], &ConflictCheck::default()).len(),
            1
        );
        // Parallel lanes 0.3 m apart never conflict at 0.1 m radii.
        let p = [[0.0, 0.0], [3.0, 0.0]];
        let q = [[0.0, 0.3], [3.0, 0.3]];
        assert!(find_conflicts(&[(&p, 0.1), (&q, 0.1)], &ConflictCheck::default()).is_empty());
        assert_eq!(
            find_conflicts(&[(&p, 0.16), (&q, 0.16)], &ConflictCheck::default()).len(),
            1
        );
    }
}
