//! The levitation side of each robot: the mapper's φ becomes one of the discrete height levels,
//! acoustic_controller turns the height into phases at the board's rate, and the bead is
//! integrated in the world frame under the field of the array riding on the robot's continuous
//! pose (plus floor bumps and vibration), so braking, turning, bumps and impacts act on it
//! through the physics alone.

use acoustics::bead::{DropCause, Integrator, PoseState};
use acoustics::{Activation, ArrayField, BoardFrame, HeightReport, TrapModel, C64};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rayon::prelude::*;
use robots::StepMotion;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use world::mapper::FloorMap;

pub use scenario::floor::{Bump, Floor, Vibration};
pub use scenario::levitation::{HeightMapping, LevelHeights, LevitationSpec};

/// One height level: what it asks for and what is commanded.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Level {
    /// The level's height (m): k cm for level k of 10.
    pub height: f64,
    pub holdable: bool,
    /// The height actually commanded: this one if holdable, else the nearest holdable.
    pub commanded: f64,
    /// The planner's report for the commanded height.
    pub report: HeightReport,
    /// Axial natural frequency of the commanded trap (rad/s) and the bead's Stokes damping rate
    /// 6πμR/m (1/s): the oscillator the supervisor uses to predict vertical disturbances.
    pub axial_omega: f64,
    pub damping_rate: f64,
}

/// The levels of a board and bead, with the planner's verdict on each.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LevelTable {
    pub levels: Vec<Level>,
    /// φ thresholds between levels (n − 1 of them).
    pub thresholds: Vec<f64>,
    /// The level every φ maps to, when the scenario pins the height.
    pub fixed: Option<usize>,
    pub notes: Vec<String>,
    /// Highest natural frequency of the holdable traps (rad/s, any axis): what bounds the step.
    pub omega_max: f64,
}

impl LevelTable {
    /// The levels' heights (1–10 cm, or the part of it the board holds: [`LevelHeights`]),
    /// judged by the trap planner; an error if nothing holds.
    pub fn build(spec: &LevitationSpec, map: &FloorMap, field: &str) -> Result<Self, String> {
        let mut planner = TrapModel::new(
            spec.board.clone(),
            spec.model,
            spec.particle,
            spec.controller.signature,
        )
        .and_then(TrapModel::with_peak)
        .map_err(|e| e.to_string())?;
        let n = spec.levels.max(1);
        let heights = level_heights(spec, &mut planner)?;
        // Heights are judged independently: in parallel, collected in order.
        let reports: Vec<HeightReport> = heights
            .par_iter()
            .map(|&h| planner.clone().report(h).map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?;
        let holdable: Vec<usize> = (0..n).filter(|&k| reports[k].holdable).collect();
        if holdable.is_empty() {
            return Err(format!(
                "no height from 1 to 10 cm can be held by {} with {}",
                spec.board_name, spec.bead_name
            ));
        }
        let p = &spec.particle;
        let damping =
            6.0 * std::f64::consts::PI * spec.model.medium.viscosity * p.radius / p.mass();
        let nearest =
            |k: usize| nearest_of(holdable.iter().copied(), &heights, heights[k]).unwrap_or(k);
        let levels: Vec<Level> = (0..n)
            .map(|k| {
                let near = nearest(k);
                let f = reports[near].frequency_hz.map_or(0.0, |f| f[2]);
                Level {
                    height: heights[k],
                    holdable: near == k,
                    commanded: heights[near],
                    report: reports[near].clone(),
                    axial_omega: std::f64::consts::TAU * f,
                    damping_rate: damping,
                }
            })
            .collect();
        let notes = substitution_notes(spec, &levels, &reports);
        let thresholds = thresholds(spec, map, field)?;
        let (f_max, at) = holdable
            .iter()
            .filter_map(|&k| Some((reports[k].frequency_hz?.into_iter().fold(0.0, f64::max), k)))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        let omega_max = std::f64::consts::TAU * f_max;
        if let Some(dt) = spec.bead_dt.filter(|&dt| omega_max * dt > MAX_OMEGA_DT) {
            return Err(format!(
                "bead_dt = {dt} s is too long for the stiffest trap ({f_max:.0} Hz at {:.0} mm): \
                 ω·dt = {:.2}, where velocity Verlet needs < 2 to be stable and ≲ 0.3 to be \
                 accurate; use at most {:.2e} s or leave bead_dt out to have it chosen",
                heights[at] * 1e3,
                omega_max * dt,
                AUTO_OMEGA_DT / omega_max
            ));
        }
        let fixed = spec
            .fixed_height
            .map(|h| nearest_of(0..n, &heights, h).unwrap_or(0));
        Ok(Self {
            levels,
            thresholds,
            notes,
            fixed,
            omega_max,
        })
    }

    /// The holdable levels' traps as the trap-split integrator takes them: (equilibrium height,
    /// ω² along the array's x, y, z), by height.
    pub fn linear_traps(&self) -> Vec<(f64, [f64; 3])> {
        let mut traps: Vec<(f64, [f64; 3])> = self
            .levels
            .iter()
            .filter(|l| l.holdable)
            .filter_map(|l| {
                let f = l.report.frequency_hz?;
                Some((
                    l.report.equilibrium_z?,
                    f.map(|f| (std::f64::consts::TAU * f).powi(2)),
                ))
            })
            .filter(|(z, w)| z.is_finite() && w.iter().all(|w| w.is_finite()))
            .collect();
        traps.sort_by(|a, b| a.0.total_cmp(&b.0));
        traps
    }

    /// The level whose height level `level` shows: itself when holdable, else the holdable
    /// one it stands in for (what time at a level counts).
    pub fn shown(&self, level: usize) -> usize {
        let h = self.levels[level].commanded;
        self.levels
            .iter()
            .position(|l| l.height == h)
            .unwrap_or(level)
    }

    /// The height commanded for φ (the level's, or the holdable one it stands in for).
    pub fn commanded_for(&self, phi: f64) -> f64 {
        self.levels[self.level_of(phi)].commanded
    }

    /// The level index for φ.
    pub fn level_of(&self, phi: f64) -> usize {
        self.fixed
            .unwrap_or_else(|| self.thresholds.partition_point(|&t| t <= phi))
    }

    /// The level to command for φ when `current` is commanded: `current` until φ leaves its band
    /// by more than [`LEVEL_HYSTERESIS`] of the band it enters, so that a robot on a threshold,
    /// its pose estimate jittering across it, does not move the trap up and down every step
    /// (such chatter shakes the bead out of its trap).
    pub fn level_near(&self, phi: f64, current: usize) -> usize {
        match self.fixed {
            Some(k) => k,
            None => level_near(&self.thresholds, phi, current),
        }
    }
}

/// Share of a level's φ band that φ must enter before the display moves to that level: wider
/// than the φ a 1 mm pose jitter moves, narrow enough that the display lags little (a Burger
/// circling across a threshold for 10⁴ s: the command changes exactly as often as the target,
/// 93 % of the time within ±5 mm of it).
pub const LEVEL_HYSTERESIS: f64 = 0.05;

/// [`LevelTable::level_near`] over the φ `thresholds` between levels (φ ∈ [0, 1]).
pub fn level_near(thresholds: &[f64], phi: f64, current: usize) -> usize {
    let t = thresholds;
    let next = t.partition_point(|&x| x <= phi);
    if next == current || current > t.len() || next.abs_diff(current) > 1 {
        return next;
    }
    let lo = |k: usize| if k == 0 { 0.0 } else { t[k - 1] };
    let hi = |k: usize| t.get(k).copied().unwrap_or(1.0);
    let margin = LEVEL_HYSTERESIS * (hi(next) - lo(next)).max(0.0);
    // How far φ has gone into the band it enters.
    let inside = if next > current {
        phi - lo(next)
    } else {
        hi(next) - phi
    };
    if inside > margin {
        next
    } else {
        current
    }
}

/// The levels' heights: evenly over 1–10 cm, or over the part of it the board holds.
fn level_heights(spec: &LevitationSpec, planner: &mut TrapModel) -> Result<Vec<f64>, String> {
    let n = spec.levels.max(1);
    let (lo, hi) = match spec.level_heights {
        LevelHeights::Paper => (0.01, 0.10),
        LevelHeights::Holdable => {
            let range = planner.holdable_range().map_err(|e| e.to_string())?;
            let r = range.ok_or_else(|| {
                format!("{} holds no {} anywhere", spec.board_name, spec.bead_name)
            })?;
            (r.lowest.height.max(0.01), r.highest.height.min(0.10))
        }
    };
    Ok((0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n.max(2) - 1) as f64)
        .collect())
}

/// One note per commanded substitute, naming every level it stands in for.
fn substitution_notes(
    spec: &LevitationSpec,
    levels: &[Level],
    reports: &[HeightReport],
) -> Vec<String> {
    let mut notes = Vec::new();
    for (sub, lv) in levels.iter().enumerate().filter(|(_, l)| l.holdable) {
        let replaced: Vec<usize> = (0..levels.len())
            .filter(|&k| k != sub && !levels[k].holdable && levels[k].commanded == lv.height)
            .collect();
        if let (Some(&first), Some(&last)) = (replaced.first(), replaced.last()) {
            notes.push(format!(
                "levels {}–{} ({:.0}–{:.0} mm) cannot be held by {} with {} ({}); {:.0} mm is commanded instead",
                first + 1,
                last + 1,
                levels[first].height * 1e3,
                levels[last].height * 1e3,
                spec.board_name,
                spec.bead_name,
                reports[first].reason.as_deref().unwrap_or("the planner found no trap"),
                lv.height * 1e3
            ));
        }
    }
    notes
}

/// φ thresholds between the levels: equal steps, or equal shares of the land's φ.
pub fn thresholds(spec: &LevitationSpec, map: &FloorMap, field: &str) -> Result<Vec<f64>, String> {
    let n = spec.levels.max(1);
    Ok(match spec.mapping {
        HeightMapping::Linear => (1..n).map(|k| k as f64 / n as f64).collect(),
        HeightMapping::Quantile => {
            let layer = map
                .layer(field)
                .ok_or_else(|| format!("no layer `{field}`"))?;
            let mut land: Vec<f64> = map.grid.free_cells().map(|c| layer.value(c)).collect();
            land.sort_by(f64::total_cmp);
            (1..n)
                .map(|k| land.get(k * land.len() / n).copied().unwrap_or(1.0))
                .collect()
        }
    })
}

/// The index among `candidates` whose height is nearest `h` (the first of equals).
pub fn nearest_of(
    candidates: impl Iterator<Item = usize>,
    heights: &[f64],
    h: f64,
) -> Option<usize> {
    candidates.min_by(|&a, &b| (heights[a] - h).abs().total_cmp(&(heights[b] - h).abs()))
}

/// How a bead was lost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DropRecord {
    pub t: f64,
    /// Floor position of the robot (m).
    pub at: [f64; 2],
    pub cause: DropCause,
}

/// Fidelity of the height display over a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Fidelity {
    /// Mean and max |target − actual| (m): target is the commanded level's height from φ at the
    /// true pose, actual the bead's height above the board.
    pub mean_error: f64,
    pub max_error: f64,
    /// Share of the levitated time within ±5 mm.
    pub within_5mm: f64,
    /// Seconds spent at each level (by the level commanded).
    pub time_at_level: Vec<f64>,
}

/// Another board near a bead: its field, and where it sits in that bead's array frame.
#[derive(Debug, Clone)]
pub struct Neighbour {
    /// Its field in its own array frame, emitting its drive as its board emits it.
    pub field: Arc<ArrayField>,
    /// Where its array frame sits in the bead's at the start and at the end of the step.
    pub start: BoardFrame,
    pub end: BoardFrame,
    /// The factor its field carries at the step's start and end: [`neighbour_weight`] and
    /// the fade-in, turned by its clock's phase against the bead's board.
    pub scale: [C64; 2],
}

/// How much of another board's field a bead feels, by centre distance `d`: all of it within
/// `range`, none beyond 1.5·`range`, a raised cosine between. The far field of an 8×8 board
/// falls only as 1/d (sideways, along its twin-trap axis: 51 Pa at 0.22 m, 12 at 0.6, 5.6 at
/// 1 m, against kPa in the trap), and a field switched on at once kicks a 4 cm bead by up to a
/// millimetre; faded in over 0.5·range it does not.
pub fn neighbour_weight(d: f64, range: f64) -> f64 {
    let u = ((d - range) / (0.5 * range)).clamp(0.0, 1.0);
    // Inside the range and beyond the fade (most pairs) without a cosine: the same values.
    if u == 0.0 {
        return 1.0;
    }
    if u == 1.0 {
        return 0.0;
    }
    0.5 * (1.0 + (std::f64::consts::PI * u).cos())
}

/// Each board's field in its own array frame with the drive it emits, made again only when the
/// drive changes: every bead that feels the board takes its field from there and places it by a
/// frame ([`BoardFrame`]), with no transducer moved.
#[derive(Debug, Default)]
pub struct Emitters(Vec<Option<Emitted>>);

/// A drive and the field that emits it.
type Emitted = (Arc<[Activation]>, Arc<ArrayField>);

impl Emitters {
    /// Board `j`'s field (`planner`'s board in its medium) emitting `activations`.
    pub fn field(
        &mut self,
        j: usize,
        planner: &TrapModel,
        activations: &Arc<[Activation]>,
    ) -> Result<Arc<ArrayField>, String> {
        if self.0.len() <= j {
            self.0.resize(j + 1, None);
        }
        // Held, so its address cannot come back as another drive's; a new drive with the same
        // values keeps the field too.
        if let Some((a, f)) = &self.0[j] {
            if Arc::ptr_eq(a, activations) || f.has_drive(activations) {
                return Ok(f.clone());
            }
        }
        let tr = &planner.board.transducers;
        let positions: Vec<[f64; 3]> = tr.iter().map(|t| t.position).collect();
        let normals: Vec<[f64; 3]> = tr.iter().map(|t| t.normal).collect();
        let field =
            ArrayField::from_sources(&planner.model, &positions, &normals, None, activations)
                .map_err(|e| format!("board {j}'s field as its neighbours feel it: {e}"))?;
        let field = Arc::new(field);
        self.0[j] = Some((activations.clone(), field.clone()));
        Ok(field)
    }
}

/// Largest bead step chosen automatically, s: a neighbour passing at the fastest relative
/// speed two TurtleBot3s reach (0.44 m/s) turns its field's phase at the bead by k·v ≈ 320 rad/s,
/// 0.3 rad a millisecond.
pub const MAX_AUTO_BEAD_DT: f64 = 1e-3;
/// ω·dt of the stiffest trap that the automatic step allows for [`Integrator::TrapSplit`], which
/// integrates the trap's linear part exactly: its error is that of the remainder (the trap's
/// anharmonicity, the stiffness table's interpolation, the pressure cap's scaling), not of ω·dt.
/// Measured on the paper's route run open loop (tests/levitation.rs): at one step per update
/// throughout (ω·dt = 0.56 at 1300 Hz) the bead's height is within 1.23 µm of a fine Verlet run
/// (mean 0.13 µm), Verlet at its automatic step, three times as many, within 0.97 µm (mean
/// 0.15 µm).
pub const AUTO_OMEGA_DT_SPLIT: f64 = 0.6;
/// ω·dt of the stiffest trap that the automatic step allows: velocity Verlet's frequency comes
/// out (ω·dt)²/24 ≈ 0.2 % high. Measured on the paper's route run open loop
/// (tests/levitation.rs): the bead's height within 1 µm (0.97; the test allows 2) of a run at a
/// step 16 times smaller, the error falling as dt². At ω·dt = 0.3 it is 2.2 µm, but a bead shaken out of a trap moved too
/// fast (scenarios/stress/trap-move-rate.toml) then leaves at the swing after the one a fine
/// step shows: Verlet's amplitude error is enough where the bead barely escapes.
pub const AUTO_OMEGA_DT: f64 = 0.2;
/// ω·dt above which a scenario's own `bead_dt` is refused.
pub const MAX_OMEGA_DT: f64 = 1.0;
/// Steps per period of the highest vibration tone that the automatic step allows.
pub const STEPS_PER_VIBRATION_PERIOD: f64 = 20.0;

/// The bead step when the scenario gives none: at most [`MAX_AUTO_BEAD_DT`], ω_max·dt ≤
/// [`AUTO_OMEGA_DT`] for the stiffest trap (ω_max rad/s; [`AUTO_OMEGA_DT_SPLIT`] with the
/// trap-split integrator), and [`STEPS_PER_VIBRATION_PERIOD`] steps per period of the floor's
/// highest vibration tone. (tests/levitation.rs measures the error of a run at this step
/// against runs at smaller ones.)
pub fn auto_bead_dt(omega_max: f64, floor: &Floor, integrator: Integrator) -> f64 {
    let mut dt = MAX_AUTO_BEAD_DT;
    if omega_max > 0.0 {
        let omega_dt = match integrator {
            Integrator::TrapSplit => AUTO_OMEGA_DT_SPLIT,
            Integrator::VelocityVerlet | Integrator::Rk4 => AUTO_OMEGA_DT,
        };
        dt = dt.min(omega_dt / omega_max);
    }
    if floor.vibration.rms > 0.0 && floor.vibration.f_hi > 0.0 {
        dt = dt.min(1.0 / (STEPS_PER_VIBRATION_PERIOD * floor.vibration.f_hi));
    }
    dt
}

/// ω² of the trap whose equilibrium is at height `z`, interpolated linearly between the
/// [`LevelTable::linear_traps`] about it (the nearest one's beyond them; none: 0, which makes
/// the trap-split integrator velocity Verlet).
pub fn omega2_at(traps: &[(f64, [f64; 3])], z: f64) -> [f64; 3] {
    let i = traps.partition_point(|t| t.0 < z);
    match (i.checked_sub(1).and_then(|j| traps.get(j)), traps.get(i)) {
        (Some(&(za, wa)), Some(&(zb, wb))) => {
            let s = ((z - za) / (zb - za)).clamp(0.0, 1.0);
            std::array::from_fn(|k| wa[k] + s * (wb[k] - wa[k]))
        }
        (Some(&(_, w)), None) | (None, Some(&(_, w))) => w,
        (None, None) => [0.0; 3],
    }
}

/// The fewest steps of at most `dt` that make up the controller's update `period`: steps divide
/// it so that every phase update falls on a step boundary (a drive switched in mid-step would
/// make the integration first order in the step).
pub fn steps_per_period(dt: f64, period: f64) -> u32 {
    (period / dt * (1.0 - 1e-9))
        .ceil()
        .clamp(1.0, u32::MAX as f64) as u32
}

/// The amplitude, in wavelengths, of the bead's swing about its trap within which the
/// trap-split integrator takes its long step: λ/4, half the capture region's axial reach (λ/2),
/// where a standing wave's axial force falls to zero (its potential's crest). Beyond it, as for a
/// bead shaken loose, the update period is taken in Verlet's steps, and a drop is timed to them.
/// What decides it is measured, not the force's linearity (within λ/16 it is within 30 % of
/// linear): over the paper's route run open loop the split's error is 1.23 µm at λ/4 against
/// 1.04 µm at λ/16 (Verlet at its own step 0.97 µm), and of the fifteen stress sweeps' 979
/// cells every verdict and every drop time is the same as at λ/16 but one, 4 phase levels at
/// 4 cm, whose bead leaves 3.8 ms (five updates) before a fine Verlet run's where λ/16 is
/// 0.03 ms off; a bead shaken loose leaves at the step it leaves at λ/16 for any threshold up to
/// λ/2 (tests/levitation.rs). After the main job's focus moves the bead rings at up to 1.4 mm,
/// within it: 4.5 k fewer steps.
pub const LONG_STEP_AMPLITUDE_WAVELENGTHS: f64 = 1.0 / 4.0;

/// The bead's steps per update period: `near` while it swings within `amplitude` (m) of its
/// trap, `far` beyond (the same when the scenario fixes the step or the integrator is not the
/// trap split).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepPlan {
    pub period: f64,
    pub near: u32,
    pub far: u32,
    pub amplitude: f64,
}

impl StepPlan {
    /// The plan for `spec` on `floor`, its stiffest trap at ω_max (rad/s), at `update_rate`.
    pub fn new(spec: &LevitationSpec, omega_max: f64, floor: &Floor, update_rate: f64) -> Self {
        let period = 1.0 / update_rate;
        let n = |integrator| {
            let dt = spec
                .bead_dt
                .unwrap_or_else(|| auto_bead_dt(omega_max, floor, integrator));
            steps_per_period(dt, period)
        };
        StepPlan {
            period,
            near: n(spec.bead.integrator),
            far: n(Integrator::VelocityVerlet),
            amplitude: LONG_STEP_AMPLITUDE_WAVELENGTHS * spec.model.wavelength(),
        }
    }

    /// Steps for the next update period, for a bead swinging `amplitude` (m) about its trap.
    pub fn steps(&self, amplitude: f64) -> u32 {
        if self.near < self.far && amplitude <= self.amplitude {
            self.near
        } else {
            self.far.max(self.near)
        }
    }
}

/// Seconds over which the base's vibration fades in (raised cosine) from the bead's release.
pub const VIBRATION_RAMP_S: f64 = 0.5;

/// The base's vertical vibration: tones (amplitude m, ω rad/s, phase rad), faded in over
/// [`VIBRATION_RAMP_S`] from `start`. Without the fade the bead, released at rest in its trap,
/// would start with the board's vibration velocity (0.9 m/s for 1 mm RMS at 100 Hz): a kick
/// that no steadily vibrating base gives.
#[derive(Debug, Clone, Default)]
pub struct Shake {
    pub tones: Vec<(f64, f64, f64)>,
    pub start: f64,
}

/// The fade-in of disturbances from a bead's release `since` seconds ago: a raised cosine over
/// [`VIBRATION_RAMP_S`], and its rate (1/s). The beads start at rest in their own traps; a
/// vibration or a neighbour's field present in full from the first step would kick them.
pub fn fade_in(since: f64) -> (f64, f64) {
    let u = (since / VIBRATION_RAMP_S).clamp(0.0, 1.0);
    // Faded in (every step after the first half second) without a sine or cosine: the same
    // values (cos π = −1 in f64).
    if u == 1.0 {
        return (1.0, 0.0);
    }
    let rate = if u < 1.0 {
        0.5 * std::f64::consts::PI / VIBRATION_RAMP_S * (std::f64::consts::PI * u).sin()
    } else {
        0.0
    };
    (0.5 * (1.0 - (std::f64::consts::PI * u).cos()), rate)
}

impl Shake {
    /// Vertical displacement (m) and rate (m/s) at `t`.
    pub fn at(&self, t: f64) -> (f64, f64) {
        if self.tones.is_empty() {
            return (0.0, 0.0);
        }
        let (env, env_rate) = fade_in(t - self.start);
        let (mut z, mut zr) = (0.0, 0.0);
        for &(a, w, ph) in &self.tones {
            let (sn, cs) = (w * t + ph).sin_cos();
            z += a * sn;
            zr += a * w * cs;
        }
        (env * z, env * zr + env_rate * z)
    }
}

/// The array's pose and rates at time t, for a step of robot motion and the floor.
pub fn array_pose(
    motion: &StepMotion,
    t: f64,
    mount: f64,
    floor: &Floor,
    vib: &Shake,
) -> PoseState {
    let p = motion.pose_at(t);
    let v = motion.velocity_at(t);
    // One sin/cos, of the half angle, for both the quaternion and the heading.
    let (sh, ch) = (0.5 * p.theta).sin_cos();
    let (s, c) = (2.0 * sh * ch, (ch - sh) * (ch + sh));
    let lift = |q: [f64; 2]| floor.bumps.iter().map(|b| b.lift(q)).sum::<f64>();
    let (shake, shake_rate) = vib.at(t);
    // Vertical rate of the bump lift along the direction of travel (central difference, 1 mm).
    let h = 1e-3;
    let dz_ds = (lift([p.x + h * c, p.y + h * s]) - lift([p.x - h * c, p.y - h * s])) / (2.0 * h);
    PoseState {
        position: Vector3::new(p.x, p.y, mount + lift(p.xy()) + shake),
        // What `from_axis_angle` about z makes of θ.
        orientation: UnitQuaternion::new_unchecked(Quaternion::new(ch, 0.0, 0.0, sh)),
        velocity: Vector3::new(v.v * c, v.v * s, v.v * dz_ds + shake_rate),
        angular_velocity: Vector3::new(0.0, 0.0, v.w),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A board's field is made once a drive: handed on while the drive is the same (the same
    /// `Arc`, or equal values), made again for a new one, and placed by its frame where its
    /// transducers would be.
    #[test]
    fn a_board_field_is_made_again_only_for_a_new_drive() {
        let planner = TrapModel::new(
            acoustics::Board::acoustobots_8x8(),
            acoustics::Acoustic::default(),
            acoustics::Particle::eps(0.5e-3),
            acoustics::Signature::default(),
        )
        .unwrap();
        let acts: Arc<[Activation]> = vec![Activation::default(); planner.board.len()].into();
        let mut emitters = Emitters::default();
        let a = emitters.field(1, &planner, &acts).unwrap();
        let same: Arc<[Activation]> = acts.to_vec().into();
        assert!(Arc::ptr_eq(
            &a,
            &emitters.field(1, &planner, &same).unwrap()
        ));
        let turned: Arc<[Activation]> = vec![Activation::on(0.5); planner.board.len()].into();
        let b = emitters.field(1, &planner, &turned).unwrap();
        assert!(!Arc::ptr_eq(&a, &b));
        assert!(b.has_drive(&turned));
        let mine = PoseState::at_rest(Vector3::new(1.0, 1.0, 0.2));
        let theirs = PoseState::at_rest(Vector3::new(1.004, 1.25, 0.2));
        let frame = BoardFrame::between(&theirs, &mine);
        for (p, t) in b.positions().iter().zip(&planner.board.transducers) {
            let q = frame.place(*p);
            let want = mine.to_array(theirs.to_world(Vector3::from(t.position)));
            assert!((Vector3::from(q) - want).norm() < 1e-15);
        }
    }

    /// The weight by distance and the fade-in are the raised cosines they are said to be, to
    /// the bit, on their flat ends too (where no cosine is taken).
    #[test]
    fn the_weight_and_the_fade_in_are_raised_cosines_to_the_bit() {
        use std::f64::consts::PI;
        let weight = |u: f64| 0.5 * (1.0 + (PI * u.clamp(0.0, 1.0)).cos());
        for d in [0.0, 0.5, 1.0, 1.1, 1.25, 1.4999, 1.5, 2.0, 30.0] {
            let want = weight((d - 1.0) / 0.5);
            assert_eq!(neighbour_weight(d, 1.0).to_bits(), want.to_bits(), "{d}");
        }
        assert!(neighbour_weight(f64::NAN, 1.0).is_nan());
        for t in [0.0, 0.1, 0.25, 0.4999, 0.5, 0.7, 100.0] {
            let u = (t / VIBRATION_RAMP_S).clamp(0.0, 1.0);
            let want = 0.5 * (1.0 - (PI * u).cos());
            assert_eq!(fade_in(t).0.to_bits(), want.to_bits(), "{t}");
        }
        assert_eq!(fade_in(0.7).1, 0.0);
        assert!(fade_in(0.25).1 > 0.0);
    }

    #[test]
    fn the_level_moves_only_once_phi_is_well_inside_the_next_band() {
        let t = [0.1, 0.2, 0.3];
        // Up from level 1 ([0.1, 0.2)) into level 2 ([0.2, 0.3)): 5 % of 0.1 = 0.005 inside.
        assert_eq!(level_near(&t, 0.204, 1), 1);
        assert_eq!(level_near(&t, 0.206, 1), 2);
        // Down from level 2 into level 1.
        assert_eq!(level_near(&t, 0.196, 2), 2);
        assert_eq!(level_near(&t, 0.194, 2), 1);
        // Inside its own band, or two bands away, the level is φ's.
        assert_eq!(level_near(&t, 0.25, 2), 2);
        assert_eq!(level_near(&t, 0.31, 1), 3);
        // The top band runs to φ = 1, the bottom from 0.
        assert_eq!(level_near(&t, 0.302, 2), 2);
        assert_eq!(level_near(&t, 0.098, 1), 1);
        assert_eq!(level_near(&t, 0.09, 1), 0);
    }

    /// φ jittering across a threshold by less than the margin never moves the level; a
    /// steady walk across it moves it once.
    #[test]
    fn jitter_across_a_threshold_does_not_chatter() {
        let t = [0.5];
        let mut level = 0;
        let mut changes = 0;
        for k in 0..1000 {
            let jitter = if k % 2 == 0 { 0.02 } else { -0.02 };
            let phi = 0.3 + 0.4 * f64::from(k) / 1000.0 + jitter;
            let next = level_near(&t, phi, level);
            changes += usize::from(next != level);
            level = next;
        }
        assert_eq!((level, changes), (1, 1));
    }
}
