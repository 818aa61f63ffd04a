//! Real robots in a scenario: which backend drives each robot (`sim` or `ros2`), where its
//! poses come from, where its board listens; and, for the run, the ROS 2, PhaseSpace, watchdog
//! and shadow settings. Nothing else in a scenario changes between simulation and the lab, and
//! nothing is sent to an address the scenario does not name.

use crate::{Ctx, RobotSection, ScenarioError, ScenarioFile};
use robots::phasespace::PhaseSpaceConfig;
use robots::ros2_config::Ros2Config;
use robots::{ShadowConfig, WatchdogConfig};
use serde::{Deserialize, Serialize};
use std::net::{IpAddr, SocketAddr};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The rigid-body simulator.
    #[default]
    Sim,
    /// A real TurtleBot3 over ROS 2.
    Ros2,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSourceKind {
    /// geometry_msgs/PoseStamped on /<ns>/pose (the paper's /tb3_1/pose).
    #[default]
    Topic,
    /// The PhaseSpace bridge's JSON records (`[phasespace]`), rigid body `rigid_id`.
    Phasespace,
    /// No tracker: odometry alone.
    Odometry,
}

/// Where a real robot's poses come from, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseSpec {
    Topic,
    PhaseSpace { rigid_id: u32, heading_offset: f64 },
    Odometry,
}

/// A robot's link to the world, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLinkSpec {
    pub backend: Backend,
    /// ROS namespace (its topics are /<namespace>/cmd_vel, …).
    pub namespace: String,
    pub poses: PoseSpec,
    /// Where its board's frames go (UDP), if anywhere.
    pub board: Option<SocketAddr>,
}

/// The run's settings for real robots (`[ros2]`, `[phasespace]`, `[watchdog]`, `[shadow]`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabSpec {
    pub ros2: Ros2Config,
    pub phasespace: PhaseSpaceConfig,
    pub watchdog: WatchdogConfig,
    pub shadow: ShadowConfig,
}

/// The board's UDP port when an address names none.
pub const BOARD_PORT: u16 = 54007;

/// `host:port` or a bare IP (port 54007). IP literals only: no name lookups.
pub fn parse_board_address(s: &str) -> Result<SocketAddr, String> {
    let s = s.trim();
    if let Ok(a) = s.parse::<SocketAddr>() {
        return Ok(a);
    }
    s.parse::<IpAddr>()
        .map(|ip| SocketAddr::new(ip, BOARD_PORT))
        .map_err(|_| format!("expected an IP address with or without a port (\"192.168.1.23\" or \"127.0.0.1:{BOARD_PORT}\"), got `{s}`"))
}

pub(crate) fn resolve_link(
    cx: &Ctx,
    r: &RobotSection,
    i: usize,
    id: &str,
    levitation: bool,
    notes: &mut Vec<String>,
) -> Result<RobotLinkSpec, ScenarioError> {
    let at = |key: &str, msg: String| cx.at(&format!("robots.{i}.{key}"), msg);
    let backend = r.backend.as_ref().map_or(Backend::Sim, |b| *b.get_ref());
    let namespace = r
        .namespace
        .as_ref()
        .map_or(id, |n| n.get_ref())
        .trim_matches('/')
        .to_string();
    if namespace.is_empty()
        || !namespace
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        || namespace.starts_with(|c: char| c.is_ascii_digit())
    {
        return Err(at("namespace", format!("`{namespace}` is not a ROS namespace: letters, digits, `_` and `/`, not starting with a digit (set `namespace`, or an id that is one)")));
    }
    let kind = r
        .pose_source
        .as_ref()
        .map_or(PoseSourceKind::Topic, |p| *p.get_ref());
    let poses = match (kind, r.rigid_id) {
        (PoseSourceKind::Phasespace, Some(id)) => PoseSpec::PhaseSpace {
            rigid_id: id,
            heading_offset: r.heading_offset_deg.to_radians(),
        },
        (PoseSourceKind::Phasespace, None) => {
            return Err(at(
                "pose_source",
                "PhaseSpace poses need the robot's `rigid_id` (the tracker's rigid body id)".into(),
            ))
        }
        (PoseSourceKind::Topic, _) => PoseSpec::Topic,
        (PoseSourceKind::Odometry, _) => PoseSpec::Odometry,
    };
    let board = match &r.board_address {
        Some(a) => Some(parse_board_address(a.get_ref()).map_err(|m| at("board_address", m))?),
        None => None,
    };
    // With levitation off nothing goes to the board, not even an off frame.
    let board = board.filter(|a| {
        if !levitation {
            notes.push(format!(
                "robot `{id}`: levitation is off: nothing is sent to its board at {a}"
            ));
        }
        levitation
    });
    Ok(RobotLinkSpec {
        backend,
        namespace,
        poses,
        board,
    })
}

/// Checks the run's robots together: one backend for all, unique namespaces and rigid ids,
/// valid watchdog and shadow settings, and shadowing only of real robots.
pub(crate) fn check_team(
    sf: &ScenarioFile,
    cx: &Ctx,
    links: &[RobotLinkSpec],
) -> Result<LabSpec, ScenarioError> {
    let real = links.iter().filter(|l| l.backend == Backend::Ros2).count();
    if real != 0 && real != links.len() {
        let i = links
            .iter()
            .position(|l| l.backend != links[0].backend)
            .unwrap_or(0);
        return Err(cx.at(&format!("robots.{i}.backend"), "every robot of a run is simulated (`sim`) or every one is real (`ros2`): mixing them is not supported; shadow mode ([shadow] enabled = true) runs the twin beside real robots".to_string()));
    }
    for (i, l) in links.iter().enumerate() {
        if let Some(j) = links[..i].iter().position(|o| o.namespace == l.namespace) {
            return Err(cx.at(
                &format!("robots.{i}.namespace"),
                format!(
                    "namespace `{}` is robot {j}'s too: each robot needs its own topics",
                    l.namespace
                ),
            ));
        }
        let rigid = |l: &RobotLinkSpec| match l.poses {
            PoseSpec::PhaseSpace { rigid_id, .. } => Some(rigid_id),
            _ => None,
        };
        if let Some(id) = rigid(l).filter(|id| links[..i].iter().any(|o| rigid(o) == Some(*id))) {
            return Err(cx.at(
                &format!("robots.{i}.rigid_id"),
                format!("rigid body {id} is already another robot's"),
            ));
        }
        if let Some(j) = l
            .board
            .and_then(|b| links[..i].iter().position(|o| o.board == Some(b)))
        {
            return Err(cx.at(
                &format!("robots.{i}.board_address"),
                format!("robot {j}'s board has this address too"),
            ));
        }
    }
    sf.watchdog.validate().map_err(|m| cx.at("watchdog", m))?;
    let shadow = sf.shadow;
    if shadow.enabled && real == 0 {
        return Err(cx.at(
            "shadow.enabled",
            "shadow mode runs the twin beside real robots: set the robots' `backend = \"ros2\"`"
                .to_string(),
        ));
    }
    if !(shadow.threshold.is_finite()
        && shadow.threshold > 0.0
        && shadow.reanchor_every.is_finite()
        && shadow.reanchor_every > 0.0)
    {
        return Err(cx.at(
            "shadow",
            "threshold (m) and reanchor_every (s) must be positive".to_string(),
        ));
    }
    let ps = &sf.phasespace;
    if !(ps.min_cond.is_finite()
        && (1.0..=10_000.0).contains(&ps.rate_hz)
        && ps.origin.iter().all(|x| x.is_finite()))
    {
        return Err(cx.at(
            "phasespace",
            "rate_hz must be from 1 to 10000 Hz (PhaseSpace tracks at 240), min_cond and origin finite numbers".to_string(),
        ));
    }
    if ps.file.is_none()
        && links
            .iter()
            .any(|l| matches!(l.poses, PoseSpec::PhaseSpace { .. }))
    {
        ps.listen.parse::<SocketAddr>().map_err(|_| {
            cx.at(
                "phasespace.listen",
                format!(
                    "expected an address to listen on, like \"127.0.0.1:9090\", got `{}`",
                    ps.listen
                ),
            )
        })?;
    }
    Ok(LabSpec {
        ros2: sf.ros2.clone(),
        phasespace: PhaseSpaceConfig {
            file: ps.file.as_ref().map(|f| cx.base.join(f)),
            ..ps.clone()
        },
        watchdog: sf.watchdog,
        shadow,
    })
}
