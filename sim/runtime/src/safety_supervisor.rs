//! safety_supervisor: keeps people safe from the sound and the bead in its trap. It caps the
//! acoustic pressure where a hand or face could be (a ring of probe points above the board) by
//! lowering the drive amplitude, and it watches the trap's margin — the holding accelerations the
//! trap planner predicts for the current level against the accelerations the robot is about to
//! demand (its braking limit, the centripetal v·ω, floor bumps ahead at the current speed) —
//! slowing the robot, or stopping it, before the bead would fall. Every intervention is an event.
//! [`Supervisor`] holds one robot's safety state: both checks live there, and nowhere else.

use crate::board::BoardNode;
use crate::events::Safety;
use crate::levitation::Level;
use robots::{Pose2, Twist};
use scenario::floor::{Floor, Vibration};
use serde::{Deserialize, Serialize};

pub use scenario::supervisor::SupervisorConfig;

/// Health flags, published every step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Flags {
    pub margin_low: bool,
    pub slowed: bool,
    pub stopped: bool,
    pub pressure_limited: bool,
    pub dropped: bool,
}

impl Flags {
    /// Compact text for telemetry: the set flags joined by '|', or "ok".
    pub fn code(&self) -> String {
        let names = [
            (self.margin_low, "margin_low"),
            (self.slowed, "slowed"),
            (self.stopped, "stopped"),
            (self.pressure_limited, "pressure_limited"),
            (self.dropped, "dropped"),
        ];
        let set: Vec<&str> = names
            .iter()
            .filter(|(on, _)| *on)
            .map(|(_, n)| *n)
            .collect();
        if set.is_empty() {
            "ok".into()
        } else {
            set.join("|")
        }
    }
}

/// The accelerations the robot would demand of the trap (array frame: x forward, y left, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    pub forward: f64,
    pub sideways: f64,
    pub vertical: f64,
}

/// Demand at speed `v`, turn rate `w`, braking limit `lin_acc`, on `floor` ahead of `pose`, for
/// a trap whose axial oscillator is `level`'s. Vertical: the shock response to each bump ahead
/// and the response to the vibration band, both through the trap's own resonance.
#[allow(clippy::too_many_arguments)]
pub fn demand(
    v: f64,
    w: f64,
    lin_acc: f64,
    pose: Pose2,
    floor: &Floor,
    lookahead: f64,
    footprint: f64,
    level: &Level,
) -> Demand {
    let (omega, gamma) = (level.axial_omega, level.damping_rate);
    let (s, c) = pose.theta.sin_cos();
    let vertical = floor
        .bumps
        .iter()
        .filter(|b| {
            let d = [b.at[0] - pose.x, b.at[1] - pose.y];
            let along = d[0] * c + d[1] * s;
            let across = (-d[0] * s + d[1] * c).abs();
            along > -b.radius && along < lookahead + b.radius && across < b.radius + footprint
        })
        .map(|b| b.shock_response(v.abs(), omega, gamma))
        .fold(0.0, f64::max);
    let vib = vibration_response(&floor.vibration, omega, gamma);
    Demand {
        forward: lin_acc,
        sideways: (v * w).abs(),
        vertical: vertical + vib,
    }
}

/// ω²·(3σ of the bead's displacement relative to the trap) under the vibration band: each
/// tone's base acceleration through the oscillator's transfer function, summed in power.
fn vibration_response(vb: &Vibration, omega: f64, gamma: f64) -> f64 {
    if vb.rms <= 0.0 || omega <= 0.0 {
        return 0.0;
    }
    let power: f64 = vb
        .components()
        .map(|(amp, wf)| {
            let base = amp * wf * wf;
            let x = base / ((omega * omega - wf * wf).powi(2) + (gamma * wf).powi(2)).sqrt();
            0.5 * x * x
        })
        .sum();
    3.0 * omega * omega * power.sqrt()
}

/// 1 − demand/hold for the worst axis (negative: the trap cannot hold it).
pub fn margin(level: &Level, d: &Demand) -> f64 {
    let r = &level.report;
    let lat = r.accel_lateral.unwrap_or([0.0, 0.0]);
    let vert = r.accel_up.unwrap_or(0.0).min(r.accel_down.unwrap_or(0.0));
    let ratio = |demand: f64, hold: f64| {
        if hold > 0.0 {
            demand / hold
        } else {
            f64::INFINITY
        }
    };
    1.0 - ratio(d.forward, lat[0])
        .max(ratio(d.sideways, lat[1]))
        .max(ratio(d.vertical, vert))
}

/// What the supervisor did to a command.
#[derive(Debug, Clone, PartialEq)]
pub struct Gated {
    pub cmd: Twist,
    pub margin: f64,
    pub flags: Flags,
    /// Set when the command was changed.
    pub intervention: Option<Safety>,
}

/// Checks a command against the trap margin and, if gating, lowers its speed until the margin
/// is at least `min_margin` (bisection on |v|), or stops the robot when even v = 0 is too much.
pub fn gate(
    cfg: &SupervisorConfig,
    cmd: Twist,
    pose: Pose2,
    level: &Level,
    floor: &Floor,
    lin_acc: f64,
    footprint: f64,
) -> Gated {
    let m_at = |v: f64| {
        margin(
            level,
            &demand(
                v,
                cmd.w,
                lin_acc,
                pose,
                floor,
                cfg.lookahead,
                footprint,
                level,
            ),
        )
    };
    let m = m_at(cmd.v);
    let mut flags = Flags {
        margin_low: m < cfg.min_margin,
        ..Default::default()
    };
    if !cfg.gate || m >= cfg.min_margin {
        return Gated {
            cmd,
            margin: m,
            flags,
            intervention: None,
        };
    }
    if m_at(0.0) < cfg.min_margin {
        flags.stopped = true;
        return Gated {
            cmd: Twist::default(),
            margin: m,
            flags,
            intervention: Some(Safety::Stopped {
                margin: m,
                min: cfg.min_margin,
            }),
        };
    }
    let (mut lo, mut hi) = (0.0, cmd.v.abs());
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if m_at(mid) >= cfg.min_margin {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    flags.slowed = true;
    let v = lo.copysign(cmd.v);
    Gated {
        cmd: Twist { v, w: cmd.w },
        margin: m_at(v),
        flags,
        intervention: Some(Safety::Slowed {
            from: cmd.v,
            to: v,
            margin: m,
            min: cfg.min_margin,
        }),
    }
}

/// Probe points in the array frame: a ring of 8 at `probe_height` above a board centred at `c`.
pub fn probes(cfg: &SupervisorConfig, c: [f64; 3]) -> Vec<[f64; 3]> {
    (0..8)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 8.0;
            [
                c[0] + cfg.probe_radius * a.cos(),
                c[1] + cfg.probe_radius * a.sin(),
                c[2] + cfg.probe_height,
            ]
        })
        .collect()
}

/// The supervisor's pressure probes are read every this many base steps (10 Hz at 100 Hz).
pub const PRESSURE_CHECK_EVERY: u64 = 10;

/// One robot's safety state over a run: the speed gate and the pressure cap, with what they saw.
#[derive(Debug, Clone)]
pub struct Supervisor {
    pub cfg: SupervisorConfig,
    probes: Vec<[f64; 3]>,
    pub flags: Flags,
    /// Trap margin at the last policy step (infinite before the first).
    pub margin: f64,
    pub min_margin: f64,
    pub interventions: u32,
    /// Probe pressure at the last check, and its peak (Pa).
    pub pressure: f64,
    pub peak_pressure: f64,
}

/// What the gate needs of the robot and its display.
#[derive(Debug, Clone, Copy)]
pub struct GateInput<'a> {
    pub pose: Pose2,
    pub level: &'a Level,
    pub floor: &'a Floor,
    pub lin_acc: f64,
    pub footprint: f64,
}

impl Supervisor {
    /// A supervisor for a board centred at `centre` (array frame).
    pub fn new(cfg: SupervisorConfig, centre: [f64; 3]) -> Self {
        Self {
            cfg,
            probes: probes(&cfg, centre),
            flags: Flags::default(),
            margin: f64::INFINITY,
            min_margin: f64::INFINITY,
            interventions: 0,
            pressure: 0.0,
            peak_pressure: 0.0,
        }
    }

    /// Gates a policy's command on the trap margin. An intervention is returned (and counted)
    /// when the gate starts, or changes between, slowing and stopping.
    pub fn gate_command(&mut self, cmd: Twist, g: &GateInput<'_>) -> (Twist, Option<Safety>) {
        let out = gate(
            &self.cfg,
            cmd,
            g.pose,
            g.level,
            g.floor,
            g.lin_acc,
            g.footprint,
        );
        let was = self.flags;
        let changed = out.flags.slowed != was.slowed || out.flags.stopped != was.stopped;
        let event = out.intervention.filter(|_| changed);
        if event.is_some() {
            self.interventions += 1;
        }
        self.flags = Flags {
            pressure_limited: was.pressure_limited,
            ..out.flags
        };
        self.margin = out.margin;
        self.min_margin = self.min_margin.min(out.margin);
        (out.cmd, event)
    }

    /// Reads the probes for the board's current drive and, above the limit, scales the drive
    /// down to it (with 1 % hysteresis: amplitude quantisation keeps a scaled drive a hair off
    /// the limit).
    pub fn cap_pressure(&mut self, node: &mut BoardNode) -> Option<Safety> {
        self.pressure = node.probe_pressure(&self.probes);
        self.peak_pressure = self.peak_pressure.max(self.pressure);
        let limit = self.cfg.pressure_limit;
        if self.pressure <= 1.01 * limit {
            return None;
        }
        node.drive_scale *= limit / self.pressure;
        self.interventions += 1;
        self.flags.pressure_limited = true;
        Some(Safety::PressureCapped {
            pressure: self.pressure,
            limit,
            scale: node.drive_scale,
        })
    }
}
