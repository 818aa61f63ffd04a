//! Shadow mode: the twin runs beside the real robots on the very commands they are sent,
//! re-anchored on reality's poses every so often, and says how far apart the two are. Error
//! that grows between anchors is what the twin does not model (a wheel bias, slip, a wrong
//! profile); a divergence event marks the first time it passes the threshold.

use crate::backend::{BackendError, RobotBackend, Twist};
use crate::fleet::{Fleet, FleetEvent, RobotView, Truth};
use crate::sim_backend::SimWorld;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShadowConfig {
    pub enabled: bool,
    /// Twin and reality further apart than this (m) is a divergence.
    pub threshold: f64,
    /// The twin is put back on reality's poses this often (s).
    pub reanchor_every: f64,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            threshold: 0.05,
            reanchor_every: 2.0,
        }
    }
}

/// What shadowing one robot found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ShadowStats {
    /// Largest and mean distance (m) between twin and reality, over every step.
    pub max_error: f64,
    pub mean_error: f64,
    /// Times the error passed the threshold, and the first time (s).
    pub divergences: u32,
    pub first_divergence: Option<f64>,
    #[serde(skip)]
    sum: f64,
    #[serde(skip)]
    steps: u64,
}

/// A real fleet with its twin alongside.
pub struct ShadowFleet<F: Fleet> {
    pub real: F,
    twin: SimWorld,
    cfg: ShadowConfig,
    error: Vec<f64>,
    /// Above the threshold now (it must fall below half of it to count again).
    apart: Vec<bool>,
    stats: Vec<ShadowStats>,
    anchored_at: f64,
}

impl<F: Fleet> ShadowFleet<F> {
    /// `twin` must hold the same robots in the same order, with the same base period.
    pub fn new(real: F, twin: SimWorld, cfg: ShadowConfig) -> Self {
        let n = real.len();
        Self {
            real,
            twin,
            cfg,
            error: vec![0.0; n],
            apart: vec![false; n],
            stats: vec![ShadowStats::default(); n],
            anchored_at: 0.0,
        }
    }

    pub fn stats(&self) -> &[ShadowStats] {
        &self.stats
    }

    fn compare(&mut self, t: f64) -> Vec<FleetEvent> {
        let mut events = Vec::new();
        for i in 0..self.real.len() {
            let real = self.real.view(i).estimate;
            let e = self.twin.true_pose(i).distance_to(real.xy());
            self.error[i] = e;
            let s = &mut self.stats[i];
            s.max_error = s.max_error.max(e);
            s.sum += e;
            s.steps += 1;
            s.mean_error = s.sum / s.steps as f64;
            if e > self.cfg.threshold && !self.apart[i] {
                self.apart[i] = true;
                s.divergences += 1;
                s.first_divergence.get_or_insert(t);
                events.push(FleetEvent::Diverged {
                    robot: self.real.id(i).to_string(),
                    error: e,
                    threshold: self.cfg.threshold,
                });
            } else if e < 0.5 * self.cfg.threshold {
                self.apart[i] = false;
            }
        }
        if t - self.anchored_at >= self.cfg.reanchor_every - 1e-9 {
            for i in 0..self.real.len() {
                self.twin.reanchor(i, self.real.view(i).estimate);
            }
            self.anchored_at = t;
        }
        events
    }
}

impl<F: Fleet> Fleet for ShadowFleet<F> {
    fn len(&self) -> usize {
        self.real.len()
    }
    fn id(&self, i: usize) -> &str {
        self.real.id(i)
    }
    fn now(&self) -> f64 {
        self.real.now()
    }
    fn step_period(&self) -> f64 {
        self.real.step_period()
    }
    fn view(&self, i: usize) -> RobotView {
        self.real.view(i)
    }
    fn send(&mut self, i: usize, cmd: Twist) -> Result<(), BackendError> {
        self.real.send(i, cmd)?;
        // Already checked finite by the real fleet.
        let _ = self.twin.robot(i).send_cmd(cmd);
        Ok(())
    }
    fn advance_to(&mut self, t: f64) -> Result<Vec<FleetEvent>, BackendError> {
        let mut events = self.real.advance_to(t)?;
        // A robot the watchdog holds stands still in reality: so it does in the twin.
        for e in &events {
            if let FleetEvent::Stopped { robot, .. } = e {
                if let Some(i) = self.twin.robot_index(robot) {
                    let _ = self.twin.robot(i).send_cmd(Twist::default());
                }
            }
        }
        while self.twin.time() + 0.5 * self.twin.dt() < t {
            self.twin.step();
        }
        // The twin's own contacts are not reality's.
        self.twin.drain_events();
        events.extend(self.compare(t));
        Ok(events)
    }
    fn truth(&self, _i: usize) -> Option<Truth> {
        None
    }
    fn stop(&mut self) {
        self.real.stop();
    }
    fn shadow_error(&self, i: usize) -> Option<f64> {
        Some(self.error[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Pose2;
    use crate::profile::{ProfileOverrides, RobotProfile};
    use crate::sim_backend::{SimRobotConfig, SimWorldConfig};

    fn world(v_max: Option<f64>) -> SimWorld {
        let profile = RobotProfile::burger()
            .with(&ProfileOverrides {
                v_max,
                ..Default::default()
            })
            .unwrap();
        let robot = SimRobotConfig {
            id: "tb3_1".into(),
            profile,
            start: Pose2::new(1.0, 1.0, 0.0),
            odometry: Default::default(),
            mocap: Default::default(),
        };
        SimWorld::new(SimWorldConfig::default(), &[], vec![robot], 1).unwrap()
    }

    #[test]
    fn a_slower_reality_parts_from_the_twin_and_reanchoring_brings_it_back() {
        // "Reality" is a world whose robot cannot go faster than 0.1 m/s; the twin's can do 0.22.
        let cfg = ShadowConfig {
            enabled: true,
            threshold: 0.05,
            reanchor_every: 2.0,
        };
        let mut f = ShadowFleet::new(world(Some(0.1)), world(None), cfg);
        let dt = f.step_period();
        let mut diverged_at = None;
        for k in 1..=300 {
            f.send(0, Twist { v: 0.2, w: 0.0 }).unwrap();
            let ev = f.advance_to(k as f64 * dt).unwrap();
            if ev.iter().any(|e| matches!(e, FleetEvent::Diverged { .. })) {
                diverged_at.get_or_insert(k as f64 * dt);
            }
        }
        // Apart at 0.1 m/s once the ramps are done: 5 cm well before the first re-anchor at 2 s.
        let at = diverged_at.expect("a divergence");
        assert!(at > 0.5 && at < 2.0, "diverged at {at} s");
        let s = f.stats()[0];
        assert_eq!(s.first_divergence, Some(at));
        // Re-anchored at 2 s, the two part again at 0.1 m/s: a second excursion, counted once,
        // reaching only 0.1 m by 3 s (the first reached 0.1 m/s × 2 s less the ramps).
        assert_eq!(s.divergences, 2, "{s:?}");
        assert!(s.max_error < 0.2 && s.max_error > 0.15, "{s:?}");
        let now = f.shadow_error(0).unwrap();
        assert!((now - 0.1).abs() < 0.01, "{now}");
    }
}
