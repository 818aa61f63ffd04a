//! `acoustobots show`: a resolved scenario written back as a scenario file with every default
//! filled in (the robot's whole profile, the bead's figures, the supervisor's settings), so
//! that what a run will use can be read, and the file runs to the same result.

use crate::floor::Floor;
use crate::lab::{Backend, PoseSourceKind, PoseSpec, RobotLinkSpec};
use crate::levitation::{HeightMapping, LevelHeights, LevitationSpec};
use crate::supervisor::SupervisorConfig;
use crate::{Outputs, Rates, RobotSpec, Scenario, TaskKind};
use robots::{MocapConfig, OdometryNoise, RobotProfile};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Serialize)]
struct Shown<'a> {
    name: &'a str,
    description: &'a str,
    seed: u64,
    duration: f64,
    map: ShownMap<'a>,
    task: ShownTask,
    robots: Vec<ShownRobot>,
    rates: Rates,
    world: ShownWorld,
    outputs: &'a Outputs,
    levitation: ShownLevitation,
    floor: &'a Floor,
    supervisor: &'a SupervisorConfig,
    policy: &'a crate::PolicySection,
    #[serde(skip_serializing_if = "Option::is_none")]
    ros2: Option<&'a robots::ros2_config::Ros2Config>,
    #[serde(skip_serializing_if = "Option::is_none")]
    phasespace: Option<&'a robots::phasespace::PhaseSpaceConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    watchdog: Option<&'a robots::WatchdogConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    shadow: Option<&'a robots::ShadowConfig>,
}

/// A real robot's keys (or a simulated one's board address).
#[derive(Serialize)]
struct ShownLink {
    backend: Backend,
    namespace: String,
    pose_source: PoseSourceKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    rigid_id: Option<u32>,
    heading_offset_deg: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    board_address: Option<String>,
}

#[derive(Serialize)]
struct ShownMap<'a> {
    name: &'static str,
    field: &'a str,
    layers: &'a BTreeMap<String, PathBuf>,
}

#[derive(Serialize)]
struct ShownTask {
    kind: TaskKind,
    tolerance: f64,
    clearance_margin: f64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    targets: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    budget: Option<f64>,
    sensing_radius: f64,
}

#[derive(Serialize)]
struct ShownRobot {
    id: String,
    profile: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    start: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    start_pose: Option<[f64; 3]>,
    heading_deg: f64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    route: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    script: Vec<[f64; 3]>,
    board_clock_ppm: f64,
    overrides: ShownProfile,
    odometry: OdometryNoise,
    mocap: MocapConfig,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    link: Option<ShownLink>,
}

/// Every figure of the profile, as overrides, so the defaults show.
#[derive(Serialize)]
struct ShownProfile {
    v_max: f64,
    w_max: f64,
    lin_acc_max: f64,
    ang_acc_max: f64,
    lin_jerk_max: f64,
    ang_jerk_max: f64,
    wheel_separation: f64,
    wheel_radius: f64,
    mass: f64,
    footprint_radius: f64,
}

#[derive(Serialize)]
struct ShownWorld {
    penetration_tolerance: f64,
    contact_debounce: f64,
}

#[derive(Serialize, Default)]
struct ShownLevitation {
    enabled: bool,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    on: Option<ShownBoard>,
}

#[derive(Serialize)]
struct ShownBoard {
    board: String,
    bead: String,
    bead_radius: f64,
    bead_density: f64,
    bead_sound_speed: f64,
    p_ref: f64,
    phase_levels: u32,
    mount_height: f64,
    levels: usize,
    mapping: HeightMapping,
    level_heights: LevelHeights,
    update_rate_hz: f64,
    max_focus_step: f64,
    height_noise: f64,
    feedback_gain: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    bead_dt: Option<f64>,
    integrator: acoustics::bead::Integrator,
    exact_force: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    fixed_height: Option<f64>,
    neighbour_range: f64,
}

impl Scenario {
    /// The scenario as a file with every default written out.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        let shown = Shown {
            name: &self.name,
            description: &self.description,
            seed: self.seed,
            duration: self.duration,
            map: ShownMap {
                name: "uk",
                field: &self.field,
                layers: &self.layers,
            },
            task: ShownTask {
                kind: self.task,
                tolerance: self.tolerance,
                clearance_margin: self.clearance_margin,
                targets: self.targets.iter().map(|t| t.name.clone()).collect(),
                budget: self.budget,
                sensing_radius: self.sensing_radius,
            },
            robots: self.robots.iter().map(shown_robot).collect(),
            rates: self.rates,
            world: ShownWorld {
                penetration_tolerance: self.world.penetration_tolerance,
                contact_debounce: self.world.contact_debounce,
            },
            outputs: &self.outputs,
            policy: &self.policy,
            levitation: ShownLevitation {
                enabled: self.levitation.is_some(),
                on: self.levitation.as_ref().map(shown_board),
            },
            floor: &self.floor,
            supervisor: &self.supervisor,
            ros2: self.is_real().then_some(&self.lab.ros2),
            phasespace: self.is_real().then_some(&self.lab.phasespace),
            watchdog: self.is_real().then_some(&self.lab.watchdog),
            shadow: self.is_real().then_some(&self.lab.shadow),
        };
        toml::to_string(&shown)
    }
}

fn shown_robot(r: &RobotSpec) -> ShownRobot {
    let deg = r.heading_deg;
    ShownRobot {
        id: r.id.clone(),
        profile: r.profile.name.clone(),
        start: r.start_name.clone(),
        start_pose: r
            .start_name
            .is_none()
            .then_some([r.start.x, r.start.y, deg]),
        heading_deg: if r.start_name.is_some() { deg } else { 0.0 },
        route: r.route.iter().map(|w| w.name.clone()).collect(),
        script: r.script.clone(),
        board_clock_ppm: r.board_clock_ppm,
        overrides: shown_profile(&r.profile),
        odometry: r.odometry,
        mocap: r.mocap,
        link: shown_link(&r.link),
    }
}

fn shown_link(l: &RobotLinkSpec) -> Option<ShownLink> {
    if l.backend == Backend::Sim && l.board.is_none() {
        return None;
    }
    let (pose_source, rigid_id, heading) = match l.poses {
        PoseSpec::Topic => (PoseSourceKind::Topic, None, 0.0),
        PoseSpec::Odometry => (PoseSourceKind::Odometry, None, 0.0),
        PoseSpec::PhaseSpace {
            rigid_id,
            heading_offset,
        } => (
            PoseSourceKind::Phasespace,
            Some(rigid_id),
            heading_offset.to_degrees(),
        ),
    };
    Some(ShownLink {
        backend: l.backend,
        namespace: l.namespace.clone(),
        pose_source,
        rigid_id,
        heading_offset_deg: heading,
        board_address: l.board.map(|a| a.to_string()),
    })
}

fn shown_profile(p: &RobotProfile) -> ShownProfile {
    ShownProfile {
        v_max: p.v_max,
        w_max: p.w_max,
        lin_acc_max: p.lin_acc_max,
        ang_acc_max: p.ang_acc_max,
        lin_jerk_max: p.lin_jerk_max,
        ang_jerk_max: p.ang_jerk_max,
        wheel_separation: p.wheel_separation,
        wheel_radius: p.wheel_radius,
        mass: p.mass,
        footprint_radius: p.footprint_radius,
    }
}

fn shown_board(l: &LevitationSpec) -> ShownBoard {
    ShownBoard {
        board: l.board_name.clone(),
        bead: l.bead_name.clone(),
        bead_radius: l.particle.radius,
        bead_density: l.particle.density,
        bead_sound_speed: l.particle.sound_speed,
        p_ref: l.model.transducer.p_ref,
        phase_levels: l.board.phase_levels,
        mount_height: l.mount_height,
        levels: l.levels,
        mapping: l.mapping,
        level_heights: l.level_heights,
        update_rate_hz: l.controller.update_rate_hz,
        max_focus_step: l.controller.max_focus_step,
        height_noise: l.height_noise,
        feedback_gain: l.controller.feedback_gain,
        bead_dt: l.bead_dt,
        integrator: l.bead.integrator,
        exact_force: l.bead.force_eval == acoustics::bead::ForceEval::Exact,
        fixed_height: l.fixed_height,
        neighbour_range: l.neighbour_range,
    }
}
