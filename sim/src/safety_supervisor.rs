//! safety_supervisor: keeps people safe from the sound and the bead in its trap. It caps the
//! acoustic pressure where a hand or face could be (a ring of probe points above the board) by
//! lowering the drive amplitude, and it watches the trap's margin — the holding accelerations the
//! trap planner predicts for the current level against the accelerations the robot is about to
//! demand (its braking limit, the centripetal v·ω, floor bumps ahead at the current speed) —
//! slowing the robot, or stopping it, before the bead would fall. Every intervention is an event.

use crate::levitation::{Floor, Level};
use robots::{Pose2, Twist};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Gate the robot's speed on the trap margin (false: only watch and report).
    pub gate: bool,
    /// Smallest margin (1 − demand/hold) allowed before the gate slows the robot.
    pub min_margin: f64,
    /// How far ahead (m) to look for bumps on the robot's heading.
    pub lookahead: f64,
    /// Peak |p| allowed at the probe points (Pa). Default 503 Pa peak = 356 Pa rms = 145 dB re
    /// 20 µPa: the ACGIH ceiling for airborne ultrasound (25–100 kHz) without coupling to the
    /// body; their 115 dB ceiling applies where skin could touch a coupling medium.
    pub pressure_limit: f64,
    /// Probe ring: height above the board and radius (m).
    pub probe_height: f64,
    pub probe_radius: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            gate: true,
            min_margin: 0.3,
            lookahead: 0.3,
            pressure_limit: 503.0,
            probe_height: 0.15,
            probe_radius: 0.05,
        }
    }
}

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
fn vibration_response(vb: &crate::levitation::Vibration, omega: f64, gamma: f64) -> f64 {
    if vb.rms <= 0.0 || omega <= 0.0 {
        return 0.0;
    }
    let n = vb.tones.max(1);
    let amp = vb.rms * (2.0 / n as f64).sqrt();
    let power: f64 = (0..n)
        .map(|k| {
            let wf = std::f64::consts::TAU
                * (vb.f_lo + (vb.f_hi - vb.f_lo) * (k as f64 + 0.5) / n as f64);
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
    /// Set when the command was changed: a sentence for the event log.
    pub intervention: Option<String>,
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
            intervention: Some(format!(
                "stopped: trap margin {m:.2} below {:.2} even at rest",
                cfg.min_margin
            )),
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
        intervention: Some(format!(
            "slowed from {:.3} to {:.3} m/s: trap margin {m:.2} below {:.2}",
            cmd.v, v, cfg.min_margin
        )),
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
