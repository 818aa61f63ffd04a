//! safety_supervisor: keeps people safe from the sound and the bead in its trap. It caps the
//! acoustic pressure where a hand or face could be (a ring of probe points above the board) on
//! every frame before it leaves ([`PressureCap`], applied by each board's node), and it watches
//! the trap's margin — the holding accelerations the trap planner predicts for the current level
//! against the accelerations the robot is about to demand (its braking limit, the centripetal
//! v·ω, floor bumps ahead at the current speed) — slowing the robot, or stopping it, before the
//! bead would fall. Every intervention is an event; [`Supervisor`] holds one robot's safety
//! state and counts them.

use crate::events::Safety;
use crate::levitation::Level;
use acoustics::{
    dequantise, quantise, wire_frame, Acoustic, Activation, ArrayField, Board, QuantiseOptions, C64,
};
use robots::{Pose2, Twist};
use scenario::floor::{Floor, Vibration};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    (0..PROBES)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / PROBES as f64;
            [
                c[0] + cfg.probe_radius * a.cos(),
                c[1] + cfg.probe_radius * a.sin(),
                c[2] + cfg.probe_height,
            ]
        })
        .collect()
}

/// Probes on the ring about the focus where the cap takes its peak.
const PROBES: usize = 8;

/// One transducer's full-drive field at every probe, real parts then imaginary (Pa): a frame's
/// probe pressures are then whole-array multiply-adds, which the compiler vectorises.
type ProbeUnits = [[f64; PROBES]; 2];

/// The pressure cap, applied to every frame before it leaves: the peak |p| at the probes of the
/// activations about to be emitted is computed, and a frame over the limit is scaled down
/// (amplitudes re-quantised as the board will emit them, checked again) until it is not.
#[derive(Debug, Clone)]
pub struct PressureCap {
    pub limit: f64,
    /// Every transducer's full-drive field at the probes: the probes sit still in the array
    /// frame, so a frame's probe pressures are one weighted sum each.
    units: Vec<ProbeUnits>,
}

/// A frame after the cap: what is emitted and sent, its probe pressure, and the pressure and
/// scale of the frame as the controller made it when the cap changed it.
#[derive(Debug, Clone, PartialEq)]
pub struct Capped {
    pub activations: Arc<[Activation]>,
    pub frame: Option<Arc<[u8]>>,
    pub pressure: f64,
    pub scaled: Option<(f64, f64)>,
}

impl PressureCap {
    /// The cap for `cfg` on `board` in `model`.
    pub fn new(cfg: &SupervisorConfig, board: &Board, model: &Acoustic) -> Result<Self, String> {
        let probes = probes(cfg, board.centre());
        let full = vec![Activation::on(0.0); board.len()];
        let f = ArrayField::new(board, model, &full).map_err(|e| e.to_string())?;
        let units = (0..f.len())
            .map(|t| {
                let at = |r: [f64; 3]| f.coefficient(t) * f.propagator(t, r);
                let u: [C64; PROBES] = std::array::from_fn(|k| at(probes[k]));
                [u.map(|u| u.re), u.map(|u| u.im)]
            })
            .collect();
        Ok(Self {
            limit: cfg.pressure_limit,
            units,
        })
    }

    /// Peak |p| (Pa) at the probes for `activations` (NaN when they are not one per transducer).
    pub fn pressure(&self, activations: &[Activation]) -> f64 {
        if self.units.len() != activations.len() {
            return f64::NAN;
        }
        // Each transducer's phasor once (kept, or a sin/cos), then every probe's sum in order: the
        // complex product u·c written out as num-complex does it, so the same bits.
        let (mut re, mut im) = ([0.0; PROBES], [0.0; PROBES]);
        for (a, [ur, ui]) in activations.iter().zip(&self.units) {
            let u = acoustics::unit_phasor(a.phase);
            let (cr, ci) = (a.amplitude * u.re, a.amplitude * u.im);
            for k in 0..PROBES {
                re[k] += ur[k] * cr - ui[k] * ci;
                im[k] += ur[k] * ci + ui[k] * cr;
            }
        }
        (0..PROBES)
            .map(|k| C64::new(re[k], im[k]).norm())
            .fold(0.0, f64::max)
    }

    /// `activations` (with `frame`, their wire frame) as they may leave: unchanged when within
    /// the limit, else scaled down and re-quantised until they are; all off when nothing else
    /// is (a frame whose pressure cannot be computed is never sent as it is).
    pub fn apply(
        &self,
        board: &Board,
        activations: Arc<[Activation]>,
        frame: Option<Arc<[u8]>>,
    ) -> Capped {
        let p = self.pressure(&activations);
        if p <= self.limit {
            return Capped {
                activations,
                frame,
                pressure: p,
                scaled: None,
            };
        }
        let opts = QuantiseOptions::default();
        let mut scale = if p.is_finite() { self.limit / p } else { 0.0 };
        for _ in 0..8 {
            let scaled: Vec<Activation> = activations
                .iter()
                .map(|a| Activation {
                    amplitude: a.amplitude * scale,
                    phase: a.phase,
                })
                .collect();
            let emitted = quantise(board, &scaled, opts).and_then(|q| {
                let acts = dequantise(board, &q, opts)?;
                Ok((acts, wire_frame(board, &q).ok()))
            });
            if let Ok((acts, frame)) = emitted {
                let pq = self.pressure(&acts);
                if pq <= self.limit {
                    return Capped {
                        activations: acts.into(),
                        frame: frame.map(Into::into),
                        pressure: pq,
                        scaled: Some((p, scale)),
                    };
                }
                // Amplitude quantisation left it a hair over: a little lower.
                scale *= 0.99 * self.limit / pq.max(self.limit);
            } else {
                scale *= 0.9;
            }
        }
        let off = activations.iter().map(|a| Activation {
            amplitude: 0.0,
            phase: a.phase,
        });
        let off: Vec<Activation> = off.collect();
        let frame = quantise(board, &off, opts)
            .ok()
            .and_then(|q| wire_frame(board, &q).ok());
        Capped {
            activations: off.into(),
            frame: frame.map(Into::into),
            pressure: 0.0,
            scaled: Some((p, 0.0)),
        }
    }
}

/// One robot's safety state over a run: the speed gate and the pressure cap, with what they saw.
#[derive(Debug, Clone)]
pub struct Supervisor {
    pub cfg: SupervisorConfig,
    pub flags: Flags,
    /// Trap margin at the last policy step (infinite before the first).
    pub margin: f64,
    pub min_margin: f64,
    pub interventions: u32,
    /// Probe pressure of the last frame sent, and the peak over every frame sent (Pa).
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
    /// A supervisor for a robot's board.
    pub fn new(cfg: SupervisorConfig) -> Self {
        Self {
            cfg,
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

    /// Takes what the board's pressure cap did since the last step: the pressure of its last
    /// frame, the peak over its frames, and the intervention when it started capping.
    pub fn observe_cap(&mut self, last: f64, peak: f64, started: Option<Safety>) -> Option<Safety> {
        self.pressure = last;
        self.peak_pressure = self.peak_pressure.max(peak);
        let started = started?;
        self.interventions += 1;
        self.flags.pressure_limited = true;
        Some(started)
    }
}
