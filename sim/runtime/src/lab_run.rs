//! A run on real robots: the same twin, policies, supervisor and loop, with the robots' links
//! (given by a [`LabConnector`]: the ROS 2 backend, where the build has it), tracker poses, the
//! boards' UDP links, the watchdog, Ctrl-C, and the shadow twin beside them where asked.

use crate::board::Board;
use crate::events::EventKind;
use crate::lab_connector::{Connected, LabConnector};
use crate::run_loop::RunObserver;
use crate::twin::{LabSummary, RunOptions, RunOutput, ShadowSummary, Twin, TwinError};
use robots::phasespace::PhaseSpaceFeed;
use robots::{Fleet, LabFleet, LabRobot, PoseSource, ShadowFleet};
use scenario::lab::PoseSpec;
use std::sync::Arc;
use std::time::Duration;

/// How long a run waits for every robot's first odometry and pose.
pub const READY_TIMEOUT: Duration = Duration::from_secs(10);

impl<'m> Twin<'m> {
    /// This twin can run real robots, their links opened by `connector`.
    pub fn with_lab(mut self, connector: Arc<dyn LabConnector>) -> Self {
        self.lab = Some(connector);
        self
    }

    fn lab_error(&self, why: impl Into<String>) -> TwinError {
        TwinError::Lab {
            file: self.scenario().file.clone(),
            why: why.into(),
        }
    }

    /// The real fleet: links connected, poses flowing, clock started.
    fn lab_fleet(
        &self,
        connector: &dyn LabConnector,
    ) -> Result<(LabFleet, Connected, Option<PhaseSpaceFeed>), TwinError> {
        let sc = self.scenario();
        let mut connected = connector.connect(sc).map_err(|e| self.lab_error(e))?;
        let tracked = sc
            .robots
            .iter()
            .any(|r| matches!(r.link.poses, PoseSpec::PhaseSpace { .. }));
        let feed = tracked
            .then(|| PhaseSpaceFeed::start(&sc.lab.phasespace, std::path::Path::new("")))
            .transpose()
            .map_err(|e| self.lab_error(e.to_string()))?;
        let links = std::mem::take(&mut connected.links);
        if links.len() != sc.robots.len() {
            return Err(self.lab_error(format!(
                "{} links for {} robots",
                links.len(),
                sc.robots.len()
            )));
        }
        let robots = sc
            .robots
            .iter()
            .zip(links)
            .map(|(r, link)| LabRobot {
                id: r.id.clone(),
                profile: r.profile.clone(),
                start: r.start,
                link,
                poses: match (r.link.poses, &feed) {
                    (
                        PoseSpec::PhaseSpace {
                            rigid_id,
                            heading_offset,
                        },
                        Some(f),
                    ) => PoseSource::Feed(Box::new(f.rigid(rigid_id, heading_offset))),
                    (PoseSpec::Odometry, _) => PoseSource::Odometry,
                    _ => PoseSource::Link,
                },
            })
            .collect();
        let min_cond = sc.lab.phasespace.min_cond;
        let interrupt = self.interrupt_flag();
        let mut fleet = LabFleet::new(
            robots,
            sc.world.dt,
            sc.lab.watchdog,
            min_cond,
            interrupt.clone(),
        );
        fleet.wait_ready(READY_TIMEOUT).map_err(|missing| {
            if interrupt.load(std::sync::atomic::Ordering::Relaxed) {
                return self.lab_error("interrupted (Ctrl-C) while waiting for the robots: nothing was driven");
            }
            self.lab_error(format!(
                "the robots did not answer within {} s ({}); `acoustobots check {}` says what is wrong with each link",
                READY_TIMEOUT.as_secs(),
                missing.join("; "),
                sc.file
            ))
        })?;
        Ok((fleet, connected, feed))
    }

    /// Runs the scenario on its real robots (with the shadow twin where `[shadow]` asks).
    pub(crate) fn run_lab(
        &self,
        seed: u64,
        opts: RunOptions,
        observer: Option<&mut dyn RunObserver>,
        progress: impl FnMut(f64, f64),
    ) -> Result<RunOutput, TwinError> {
        let connector = self.lab.clone().ok_or_else(|| {
            self.lab_error("this scenario drives real robots (`backend = \"ros2\"`), and this acoustobots was built without ROS 2: build it with `cargo build --release -p sim --features ros2`")
        })?;
        let sc = self.scenario();
        let mut boards = self.linked_boards()?;
        let (fleet, connected, _feed) = self.lab_fleet(connector.as_ref())?;
        let boards: Vec<Option<&mut dyn Board>> = boards
            .iter_mut()
            .map(|b| b.as_mut().map(|b| b as &mut dyn Board))
            .collect();
        let (mut out, lateness, shadow) = if sc.lab.shadow.enabled {
            let mut shadow = ShadowFleet::new(fleet, self.sim_world(seed)?, sc.lab.shadow);
            let out = self.run_team(seed, &mut shadow, boards, opts, observer, progress)?;
            let stats = (0..shadow.len())
                .map(|i| ShadowSummary {
                    robot: shadow.id(i).to_string(),
                    stats: shadow.stats()[i],
                })
                .collect();
            (out, shadow.real.lateness(), stats)
        } else {
            let mut fleet = fleet;
            let out = self.run_team(seed, &mut fleet, boards, opts, observer, progress)?;
            (out, fleet.lateness(), Vec::new())
        };
        let halted = out.events.iter().find_map(|e| match &e.kind {
            EventKind::Halt { why } => Some(why.clone()),
            _ => None,
        });
        out.summary.lab = Some(LabSummary {
            domain: connected.domain,
            halted,
            late_steps: lateness.late_steps,
            worst_lateness: lateness.worst,
            watchdog_stops: out
                .events
                .iter()
                .filter(|e| matches!(e.kind, EventKind::WatchdogStop { .. }))
                .count(),
            shadow,
        });
        Ok(out)
    }
}
