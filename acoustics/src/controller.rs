//! acoustic_controller: height command → trap → phases, at a capped rate (physics.md §6, the
//! paper's `acoustic_controller`).
//!
//! - Update rate: `update_rate_hz`, capped by the board link (≈ 1300 Hz for AcoustoBots).
//! - The focus for a height comes from the trap planner (physics, not a fixed offset), tabulated
//!   at start-up every `table_step` over the planner's range and interpolated.
//! - On a height change the focus moves in steps of at most `max_focus_step` per update.
//! - Feedback: a measured height ĥ (a simulated board: h + N(0, σ²) from [`HeightSensor`]), low-passed with time constant
//!   `feedback_filter_s`, drives a slow integral correction of the focus (gain `feedback_gain`
//!   1/s, clamped to ±`max_correction`; errors within `feedback_deadband` are not integrated),
//!   so ĥ → h*. Why the filter and the dead band: the focus is re-solved only when it has moved
//!   by [`FOCUS_REUSE`], and the quantised trap's equilibrium is a staircase in the focus height,
//!   so the correction reaches the bead through a relay. Integrating the raw height, the
//!   correction swings with the bead's lightly damped ≈ 10 Hz axial oscillation and the relay
//!   switches in step with it: a self-sustained ring of ~1 mm at 4 cm; and between two stairs
//!   the integrator hunts for ever, each switch a kick. Low-passed (the swing shrinks by 1/(ωτ))
//!   and with a dead band wider than a stair, the bead held at rest stays put
//!   (tests/controller.rs measures both designs).
//! - Anti-windup: the correction integrates only while the focus holds still, from three filter
//!   time constants after its last move and after the first measurement (the bead and the
//!   filter lag a moving trap, and the filter starts from one noisy reading; integrating either
//!   would push the focus off).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

use crate::board::Board;
use crate::error::{positive, AcousticsError, Result};
use crate::field::Activation;
use crate::frame::{quantise, wire_frame, QuantiseOptions, Quantised};
use crate::gorkov::Particle;
use crate::medium::Acoustic;
use crate::sensor::HeightSensor;
use crate::signature::Signature;
use crate::trap::TrapModel;

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Requested phase-update rate, Hz (capped by the board's link).
    pub update_rate_hz: f64,
    /// Largest focus move per update, m.
    pub max_focus_step: f64,
    /// Integral feedback gain on the focus, 1/s (0: open loop).
    pub feedback_gain: f64,
    /// Time constant of the low-pass on the measured height before it is integrated, s
    /// (0: none; see the module doc for why it is there).
    pub feedback_filter_s: f64,
    /// Height errors within this band are not integrated, m (0: none; see the module doc).
    pub feedback_deadband: f64,
    /// Clamp of the feedback correction, m.
    pub max_correction: f64,
    /// Heights tabulated by the planner: [min, max] and step, m.
    pub table_range: [f64; 2],
    pub table_step: f64,
    pub signature: Signature,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            update_rate_hz: 1300.0,
            max_focus_step: 1e-4,
            feedback_gain: 2.0,
            feedback_filter_s: 0.25,
            feedback_deadband: 1e-4,
            max_correction: 3e-3,
            table_range: [0.01, 0.10],
            table_step: 0.0025,
            signature: Signature::default(),
        }
    }
}

/// One phase update sent to the board.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseUpdate {
    pub t: f64,
    pub focus: [f64; 3],
    /// What the board emits (quantised, calibration included). Shared with the controller's
    /// last solution: a focus that did not move hands out the same drive without copying it.
    pub activations: Arc<[Activation]>,
    pub quantised: Arc<Quantised>,
    /// Wire frame, when the board has a format.
    pub frame: Option<Arc<[u8]>>,
    /// The measured height used for this update, if any.
    pub measured_height: Option<f64>,
}

/// What building a controller plans (the costly part), to be kept and given back to
/// [`AcousticController::from_plan`]: the focus and sag tables and the planner's peaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerPlan {
    pub table: Vec<(f64, f64)>,
    pub sag: Vec<(f64, f64)>,
    pub peaks: [Option<Option<(f64, f64)>>; 2],
}

/// The acoustic controller of one board.
#[derive(Debug, Clone)]
pub struct AcousticController {
    planner: TrapModel,
    /// The planner's board centre, where the focus sits laterally (a mean over the
    /// transducers: taken once, not at every update).
    centre: [f64; 3],
    config: ControllerConfig,
    rate: f64,
    /// The feedback filter's gain per update, 1 − e^(−period/τ) (1 with no filter): the same
    /// every update, so taken once.
    filter_gain: f64,
    /// (height, focus − height) for heights that can be held.
    table: Vec<(f64, f64)>,
    /// (focus, focus − equilibrium of the quantised trap there) for the same heights: the board
    /// emits quantised phases, whose equilibrium sits a few tens of µm off the planned height.
    sag: Vec<(f64, f64)>,
    command: f64,
    focus_z: f64,
    correction: f64,
    /// The low-passed measured height, and the time integration is held off from: the focus's
    /// last move, or the filter's first reading.
    filtered: Option<f64>,
    hold_off_from: f64,
    next_t: f64,
    /// The last solved focus height and what it emitted: a focus that moved less than
    /// `FOCUS_REUSE` since is not solved again (its quantised phases would not change).
    last: Option<Solved>,
}

/// y at `x` on a table of (x, y) increasing in x: linear between entries, the end values beyond.
fn interpolate(t: &[(f64, f64)], x: f64) -> f64 {
    let i = t.partition_point(|&(xi, _)| xi < x);
    match (i.checked_sub(1).map(|k| t[k]), t.get(i)) {
        (Some((x0, y0)), Some(&(x1, y1))) => y0 + (x - x0) / (x1 - x0) * (y1 - y0),
        (Some((_, y)), None) | (None, Some(&(_, y))) => y,
        (None, None) => 0.0,
    }
}

/// A solved focus height and what it emits: activations, quantised bytes, wire frame.
type Solved = (f64, Arc<[Activation]>, Arc<Quantised>, Option<Arc<[u8]>>);

/// Focus moves below this (m) reuse the last solution: one phase level (2π/128) is a path
/// difference of λ/128 ≈ 67 µm, so a 20 µm move shifts no channel's phase by more than
/// 0.3 of a level; re-solving for it would only flip the rounding of a few channels.
pub const FOCUS_REUSE: f64 = 2e-5;

impl AcousticController {
    /// Builds the controller and its focus table (runs the planner; ~0.1–1 s).
    pub fn new(
        board: Board,
        model: Acoustic,
        particle: Particle,
        config: ControllerConfig,
    ) -> Result<Self> {
        positive("update_rate_hz", config.update_rate_hz)?;
        positive("max_focus_step", config.max_focus_step)?;
        positive("table_step", config.table_step)?;
        for (name, value) in [
            ("feedback_filter_s", config.feedback_filter_s),
            ("feedback_deadband", config.feedback_deadband),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(AcousticsError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and ≥ 0",
                });
            }
        }
        let mut planner = TrapModel::new(board, model, particle, config.signature)?.with_peak()?;
        let [lo, hi] = config.table_range;
        let n = ((hi - lo) / config.table_step).round().max(0.0) as usize;
        // Heights are planned independently: in parallel, collected in order.
        let mut planned: Vec<(f64, f64, f64)> = (0..=n)
            .into_par_iter()
            .filter_map(|i| {
                let h = lo + i as f64 * config.table_step;
                let (trap, eq) = planner.clone().plan(h).ok()?;
                Some((h, trap.focus[2], eq))
            })
            .collect();
        // The top of what the board holds lies between two table steps: tabulate it too, so
        // that every holdable height can be commanded.
        planner.quantise = false;
        let top = planner.peak()?;
        let top_trap = match top {
            Some((_, zf)) => planner.equilibrium_for(zf)?,
            None => None,
        };
        planner.quantise = true;
        if let Some((trap, h)) = top_trap {
            if h <= hi && planned.last().is_some_and(|l| h > l.0) {
                // The quantised trap the board emits at that focus, as `plan` gives it.
                let c = planner.board.centre();
                let qt = planner.trap(trap.focus)?;
                if let Some(qeq) = planner.equilibrium_near(&qt, [c[0], c[1]], h)? {
                    planned.push((h, trap.focus[2], qeq));
                }
            }
        }
        let plan = ControllerPlan {
            table: planned.iter().map(|&(h, f, _)| (h, f - h)).collect(),
            sag: planned.iter().map(|&(_, f, eq)| (f, f - eq)).collect(),
            peaks: planner.peaks(),
        };
        Self::with_planner(planner, config, plan)
    }

    /// What [`AcousticController::new`] planned, to keep (a cache on disk, say).
    pub fn plan(&self) -> ControllerPlan {
        ControllerPlan {
            table: self.table.clone(),
            sag: self.sag.clone(),
            peaks: self.planner.peaks(),
        }
    }

    /// The controller [`AcousticController::new`] would build, from its plan: nothing is
    /// planned again, so it must be the plan of the same board, model, particle and config.
    pub fn from_plan(
        board: Board,
        model: Acoustic,
        particle: Particle,
        config: ControllerConfig,
        plan: ControllerPlan,
    ) -> Result<Self> {
        let planner =
            TrapModel::new(board, model, particle, config.signature)?.with_peaks(plan.peaks);
        Self::with_planner(planner, config, plan)
    }

    fn with_planner(
        planner: TrapModel,
        config: ControllerConfig,
        plan: ControllerPlan,
    ) -> Result<Self> {
        let ControllerPlan { table, sag, .. } = plan;
        if table.is_empty() || table.len() != sag.len() {
            return Err(AcousticsError::NoSolution(
                "no height in the table range can be held".into(),
            ));
        }
        let rate = match planner.board.max_update_rate_hz {
            Some(cap) => config.update_rate_hz.min(cap),
            None => config.update_rate_hz,
        };
        let h0 = table[0].0;
        let tau = config.feedback_filter_s;
        let filter_gain = if tau > 0.0 {
            1.0 - (-(1.0 / rate) / tau).exp()
        } else {
            1.0
        };
        Ok(AcousticController {
            focus_z: h0 + table[0].1,
            command: h0,
            centre: planner.board.centre(),
            planner,
            config,
            rate,
            filter_gain,
            table,
            sag,
            correction: 0.0,
            filtered: None,
            hold_off_from: f64::NEG_INFINITY,
            next_t: 0.0,
            last: None,
        })
    }

    /// Effective update rate, Hz.
    pub fn update_rate(&self) -> f64 {
        self.rate
    }
    /// Heights the planner could hold, with their focus offsets (m).
    pub fn table(&self) -> &[(f64, f64)] {
        &self.table
    }
    /// Current commanded height.
    pub fn command(&self) -> f64 {
        self.command
    }
    /// Current focus height.
    pub fn focus_z(&self) -> f64 {
        self.focus_z
    }
    /// Current feedback correction of the focus, m.
    pub fn correction(&self) -> f64 {
        self.correction
    }

    /// Where the bead sits in the trap the board emits with its focus at `focus_z`: the
    /// quantised trap's equilibrium, from the planner's table (focus less the sag, interpolated;
    /// the end sags beyond it). Where a bead should be while the focus moves between levels,
    /// too. Assumes full drive (a drive scaled down by the safety supervisor's pressure cap holds
    /// the bead a little lower).
    pub fn equilibrium_for_focus(&self, focus_z: f64) -> f64 {
        focus_z - interpolate(&self.sag, focus_z)
    }

    /// Whether the planner found `h` holdable (within the tabulated range).
    pub fn can_hold(&self, h: f64) -> bool {
        let first = self.table[0].0;
        let last = self.table[self.table.len() - 1].0;
        h >= first - 1e-12 && h <= last + 1e-12
    }

    /// Sets the height command h*. Errors (and keeps the old command) outside what can be held.
    pub fn command_height(&mut self, h: f64) -> Result<()> {
        if !h.is_finite() || !self.can_hold(h) {
            return Err(AcousticsError::InvalidParameter {
                name: "height command",
                value: h,
                reason: "outside the heights the planner can hold for this board and bead",
            });
        }
        self.command = h;
        Ok(())
    }

    /// Commands `h` with the focus already where the planner puts it (no rate-limited approach):
    /// the state of a controller that has held `h` for a while, for starting a run.
    pub fn start_at(&mut self, h: f64) -> Result<()> {
        self.command_height(h)?;
        self.correction = 0.0;
        self.filtered = None;
        self.hold_off_from = f64::NEG_INFINITY;
        self.focus_z = h + self.focus_offset(h);
        Ok(())
    }

    /// Focus offset (focus − bead) interpolated from the table.
    pub fn focus_offset(&self, h: f64) -> f64 {
        interpolate(&self.table, h)
    }

    /// When the next phase update is due (s).
    pub fn next_update(&self) -> f64 {
        self.next_t
    }

    /// The trap planner, with the board and medium it plans for.
    pub fn planner(&self) -> &TrapModel {
        &self.planner
    }

    /// Whether a phase update is due at `t` (a height reading is taken only then).
    pub fn is_due(&self, t: f64) -> bool {
        t + 1e-12 >= self.next_t
    }

    /// [`AcousticController::update`] fed by `sensor` reading the bead's true height `h`: the
    /// reading is taken only when an update is due (a simulated board; a real one reads its own
    /// sensor, if it has one).
    pub fn update_sensed(
        &mut self,
        t: f64,
        h: f64,
        sensor: &mut HeightSensor,
    ) -> Result<Option<PhaseUpdate>> {
        let reading = if self.is_due(t) {
            Some(sensor.measure(h)?)
        } else {
            None
        };
        self.update(t, reading)
    }

    /// Called at any rate; returns a phase update when one is due at time `t`.
    /// `measured` (array-frame bead height from a sensor), when given, drives the feedback.
    pub fn update(&mut self, t: f64, measured: Option<f64>) -> Result<Option<PhaseUpdate>> {
        if !t.is_finite() {
            return Err(AcousticsError::NonFinite {
                context: "controller time".into(),
            });
        }
        if !self.is_due(t) {
            return Ok(None);
        }
        let period = 1.0 / self.rate;
        self.next_t = if self.next_t + period > t {
            self.next_t + period
        } else {
            t + period
        };
        if measured.is_some_and(|h| !h.is_finite()) {
            return Err(AcousticsError::NonFinite {
                context: "measured height given to the controller".into(),
            });
        }
        let tau = self.config.feedback_filter_s;
        if let Some(hm) = measured {
            let a = self.filter_gain;
            let f = match self.filtered {
                Some(f) => f + a * (hm - f),
                None => {
                    // The filter starts from one noisy reading: let it settle before integrating.
                    self.hold_off_from = t;
                    hm
                }
            };
            self.filtered = Some(f);
            if t - self.hold_off_from >= 3.0 * tau {
                let e = self.command - f;
                let e = e.signum() * (e.abs() - self.config.feedback_deadband).max(0.0);
                let mc = self.config.max_correction;
                self.correction =
                    (self.correction + self.config.feedback_gain * e * period).clamp(-mc, mc);
            }
        }
        let target = self.command + self.focus_offset(self.command) + self.correction;
        let step = self.config.max_focus_step;
        if (target - self.focus_z).abs() > step {
            self.hold_off_from = t;
        }
        self.focus_z += (target - self.focus_z).clamp(-step, step);
        let c = self.centre;
        let focus = [c[0], c[1], self.focus_z];
        let (activations, quantised, frame) = match &self.last {
            Some((z, a, q, f)) if (z - self.focus_z).abs() < FOCUS_REUSE => {
                (a.clone(), q.clone(), f.clone())
            }
            _ => {
                let q_opts = QuantiseOptions::default();
                self.planner.quantise = false;
                let emitted_ideal = self.planner.activations(focus)?;
                self.planner.quantise = true;
                let quantised = quantise(&self.planner.board, &emitted_ideal, q_opts)?;
                let activations =
                    crate::frame::dequantise(&self.planner.board, &quantised, q_opts)?;
                let frame: Option<Arc<[u8]>> = wire_frame(&self.planner.board, &quantised)
                    .ok()
                    .map(Into::into);
                let (activations, quantised): (Arc<[Activation]>, _) =
                    (activations.into(), Arc::new(quantised));
                self.last = Some((
                    self.focus_z,
                    activations.clone(),
                    quantised.clone(),
                    frame.clone(),
                ));
                (activations, quantised, frame)
            }
        };
        Ok(Some(PhaseUpdate {
            t,
            focus,
            activations,
            quantised,
            frame,
            measured_height: measured,
        }))
    }
}
