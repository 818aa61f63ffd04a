//! The levitation side of each robot: the mapper's φ becomes one of the discrete height levels,
//! acoustic_controller turns the height into phases at the board's rate, and the bead is
//! integrated in the world frame under the field of the array riding on the robot's continuous
//! pose (plus floor bumps and vibration), so braking, turning, bumps and impacts act on it
//! through the physics alone.

use crate::mapper::FloorMap;
use acoustics::bead::{BeadConfig, BeadSim, BeadState, DropCause, PoseState};
use acoustics::{
    Acoustic, AcousticController, Activation, ArrayField, Board, ControllerConfig, HeightReport,
    Particle, TrapModel,
};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use robots::StepMotion;
use serde::{Deserialize, Serialize};

/// How φ ∈ [0, 1] picks a height level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeightMapping {
    /// Level k of n when φ ∈ [(k−1)/n, k/n).
    #[default]
    Linear,
    /// Equal shares of the land cells per level (φ's quantiles over land).
    Quantile,
}

/// A floor bump: a raised-cosine hump of `height` and radius `radius` centred at `at`; the base
/// (and the board on it) rises as the robot's centre crosses it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    pub at: [f64; 2],
    pub height: f64,
    pub radius: f64,
}

impl Bump {
    fn lift(&self, p: [f64; 2]) -> f64 {
        let d = (p[0] - self.at[0]).hypot(p[1] - self.at[1]);
        if d >= self.radius {
            0.0
        } else {
            0.5 * self.height * (1.0 + (std::f64::consts::PI * d / self.radius).cos())
        }
    }
    /// Peak vertical acceleration of the base when crossing the bump's centre at speed `v`:
    /// h/2·(πv/R)².
    pub fn peak_accel(&self, v: f64) -> f64 {
        0.5 * self.height * (std::f64::consts::PI * v / self.radius).powi(2)
    }

    /// The shock response of a trap to crossing this bump at speed `v`: the bead as a damped
    /// oscillator (natural frequency `omega`, damping rate `gamma` = c/m) driven by the base's
    /// vertical acceleration; returns ω²·max|x_rel|, the quasi-static acceleration that would
    /// displace it as far. Near resonance this is many times the base's peak acceleration: a
    /// levitated bead is lightly damped (Q ≈ 10).
    pub fn shock_response(&self, v: f64, omega: f64, gamma: f64) -> f64 {
        if v.abs() < 1e-9 || omega <= 0.0 {
            return 0.0;
        }
        let v = v.abs();
        let cross = 2.0 * self.radius / v;
        // The crossing and five free periods after it, at 100 steps per period or per crossing.
        let period = std::f64::consts::TAU / omega;
        let dt = (period.min(cross) / 100.0).max(1e-5);
        let k = std::f64::consts::PI * v / self.radius;
        let (mut x, mut xd, mut peak) = (0.0f64, 0.0f64, 0.0f64);
        let steps = ((cross + 5.0 * period) / dt).ceil() as usize;
        let base_acc = |t: f64| {
            if t < cross {
                -0.5 * self.height * k * k * (k * t - std::f64::consts::PI).cos()
            } else {
                0.0
            }
        };
        for i in 0..steps {
            let t = i as f64 * dt;
            // Semi-implicit Euler: stable and accurate enough at 100 steps per period.
            let a = -base_acc(t) - gamma * xd - omega * omega * x;
            xd += a * dt;
            x += xd * dt;
            peak = peak.max(x.abs());
        }
        omega * omega * peak
    }
}

/// Vibration of the base: a sum of `tones` sinusoids with random phases and frequencies spread
/// evenly over [f_lo, f_hi], scaled so the vertical displacement has RMS `rms` (m). A flat,
/// band-limited spectrum: motor and wheel-tread harmonics of a TurtleBot3 fall in 10–100 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vibration {
    pub rms: f64,
    pub f_lo: f64,
    pub f_hi: f64,
    pub tones: usize,
}

impl Default for Vibration {
    fn default() -> Self {
        Self {
            rms: 0.0,
            f_lo: 10.0,
            f_hi: 100.0,
            tones: 8,
        }
    }
}

/// The floor under the robots: bumps and vibration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Floor {
    pub bumps: Vec<Bump>,
    pub vibration: Vibration,
}

/// Everything that decides a robot's levitation, resolved from the scenario.
#[derive(Debug, Clone)]
pub struct LevitationSpec {
    pub board: Board,
    pub board_name: String,
    pub model: Acoustic,
    pub particle: Particle,
    pub bead_name: String,
    /// Board surface height above the floor (m).
    pub mount_height: f64,
    pub levels: usize,
    pub mapping: HeightMapping,
    /// Pin every robot to the level nearest this height (m), whatever φ says.
    pub fixed_height: Option<f64>,
    /// Boards within this (m) add their fields in full ([`neighbour_weight`]).
    pub neighbour_range: f64,
    pub controller: ControllerConfig,
    /// Bead settings; its `dt` is replaced by the step chosen for the run ([`Levitator::new`]).
    pub bead: BeadConfig,
    /// The scenario's largest bead step (s); `None`: [`auto_bead_dt`].
    pub bead_dt: Option<f64>,
}

/// One height level: what it asks for and what is commanded.
#[derive(Debug, Clone, Serialize)]
pub struct Level {
    /// The level's height (m): k cm for level k of 10.
    pub height: f64,
    pub holdable: bool,
    /// The height actually commanded: this one if holdable, else the nearest holdable.
    pub commanded: f64,
    /// The planner's report for the commanded height.
    #[serde(skip)]
    pub report: HeightReport,
    /// Axial natural frequency of the commanded trap (rad/s) and the bead's Stokes damping rate
    /// 6πμR/m (1/s): the oscillator the supervisor uses to predict vertical disturbances.
    pub axial_omega: f64,
    pub damping_rate: f64,
}

/// The levels of a board and bead, with the planner's verdict on each.
#[derive(Debug, Clone)]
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
    /// Heights 1..n cm from 1 to 10 cm, judged by the trap planner; `None` if nothing holds.
    pub fn build(spec: &LevitationSpec, map: &FloorMap, field: &str) -> Result<Self, String> {
        let planner = TrapModel::new(
            spec.board.clone(),
            spec.model,
            spec.particle,
            spec.controller.signature,
        )
        .map_err(|e| e.to_string())?;
        let n = spec.levels.max(1);
        let heights: Vec<f64> = (0..n)
            .map(|k| 0.01 + 0.09 * k as f64 / (n.max(2) - 1) as f64)
            .collect();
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
        let nearest = |k: usize| {
            *holdable
                .iter()
                .min_by(|&&a, &&b| {
                    (heights[a] - heights[k])
                        .abs()
                        .total_cmp(&(heights[b] - heights[k]).abs())
                })
                .unwrap_or(&k)
        };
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
        // One note per commanded substitute, naming every level it stands in for.
        let mut notes = Vec::new();
        for &sub in &holdable {
            let replaced: Vec<usize> = (0..n).filter(|&k| k != sub && nearest(k) == sub).collect();
            if let (Some(&first), Some(&last)) = (replaced.first(), replaced.last()) {
                notes.push(format!(
                    "levels {}–{} ({:.0}–{:.0} mm) cannot be held by {} with {} ({}); {:.0} mm is commanded instead",
                    first + 1,
                    last + 1,
                    heights[first] * 1e3,
                    heights[last] * 1e3,
                    spec.board_name,
                    spec.bead_name,
                    reports[first].reason.as_deref().unwrap_or("the planner found no trap"),
                    heights[sub] * 1e3
                ));
            }
        }
        let thresholds = match spec.mapping {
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
        };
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
        let fixed = spec.fixed_height.map(|h| {
            (0..n)
                .min_by(|&a, &b| (heights[a] - h).abs().total_cmp(&(heights[b] - h).abs()))
                .unwrap_or(0)
        });
        Ok(Self {
            levels,
            thresholds,
            notes,
            fixed,
            omega_max,
        })
    }

    /// The level index for φ.
    pub fn level_of(&self, phi: f64) -> usize {
        self.fixed
            .unwrap_or_else(|| self.thresholds.partition_point(|&t| t <= phi))
    }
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

/// Another board near a bead, in that bead's array frame.
#[derive(Debug, Clone)]
pub struct Neighbour {
    /// Transducer positions at the start and at the end of the step (the bead's array frame
    /// then), and normals at the end.
    pub positions_start: Vec<[f64; 3]>,
    pub positions: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
    /// Its drive, amplitudes scaled by [`neighbour_weight`].
    pub activations: Vec<Activation>,
}

/// How much of another board's field a bead feels, by centre distance `d`: all of it within
/// `range`, none beyond 1.5·`range`, a raised cosine between. The far field of an 8×8 board
/// falls only as 1/d (sideways, along its twin-trap axis: 51 Pa at 0.22 m, 12 at 0.6, 5.6 at
/// 1 m, against kPa in the trap), and a field switched on at once kicks a 4 cm bead by up to a
/// millimetre; faded in over 0.5·range it does not.
pub fn neighbour_weight(d: f64, range: f64) -> f64 {
    let u = ((d - range) / (0.5 * range)).clamp(0.0, 1.0);
    0.5 * (1.0 + (std::f64::consts::PI * u).cos())
}

/// Seconds between refreshes of the neighbours' positions within a step (linear between the
/// step's ends): a board passing at 0.22 m/s turns its field's phase at the bead by k·v·Δt,
/// 0.3 rad in 2 ms, where holding it for the whole 10 ms step would jump 1.6 rad at a time.
pub const NEIGHBOUR_REFRESH_S: f64 = 2e-3;

/// One robot's board, controller and bead during a run.
pub struct Levitator {
    pub controller: AcousticController,
    pub bead: BeadSim,
    board: Board,
    model: Acoustic,
    mount: f64,
    vib: Shake,
    pub level: usize,
    pub dropped: Option<DropRecord>,
    /// Latest emitted activations (for the supervisor and the log).
    pub activations: Vec<Activation>,
    /// Amplitude scale applied by the safety supervisor (1 = none).
    pub drive_scale: f64,
    err_sum: f64,
    err_max: f64,
    /// Largest distance of the bead from its trap's equilibrium (m), at every step.
    pub max_trap_offset: f64,
    within: f64,
    time: f64,
    time_at_level: Vec<f64>,
}

/// Largest bead step chosen automatically, s.
pub const MAX_AUTO_BEAD_DT: f64 = 2.5e-4;
/// ω·dt of the stiffest trap that the automatic step allows: velocity Verlet's phase error is
/// (ω·dt)²/24 ≈ 0.2 % of a period.
pub const AUTO_OMEGA_DT: f64 = 0.2;
/// ω·dt above which a scenario's own `bead_dt` is refused.
pub const MAX_OMEGA_DT: f64 = 1.0;
/// Steps per period of the highest vibration tone that the automatic step allows.
pub const STEPS_PER_VIBRATION_PERIOD: f64 = 20.0;

/// The bead step when the scenario gives none: at most [`MAX_AUTO_BEAD_DT`], ω_max·dt ≤
/// [`AUTO_OMEGA_DT`] for the stiffest trap (ω_max rad/s), and [`STEPS_PER_VIBRATION_PERIOD`]
/// steps per period of the floor's highest vibration tone. (tests/levitation.rs compares a run
/// at this step with one at an eighth of it.)
pub fn auto_bead_dt(omega_max: f64, floor: &Floor) -> f64 {
    let mut dt = MAX_AUTO_BEAD_DT;
    if omega_max > 0.0 {
        dt = dt.min(AUTO_OMEGA_DT / omega_max);
    }
    if floor.vibration.rms > 0.0 && floor.vibration.f_hi > 0.0 {
        dt = dt.min(1.0 / (STEPS_PER_VIBRATION_PERIOD * floor.vibration.f_hi));
    }
    dt
}

/// The bead settings with the largest step ≤ `config.dt` that divides the controller's update
/// period, so that every phase update falls on a step boundary: a drive switched in mid-step
/// would make the integration first order in the step.
pub fn aligned_step(config: BeadConfig, update_rate: f64) -> BeadConfig {
    let period = 1.0 / update_rate;
    let n = (period / config.dt * (1.0 - 1e-9)).ceil().max(1.0);
    BeadConfig {
        dt: period / n,
        ..config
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
    let (s, c) = p.theta.sin_cos();
    let lift = |q: [f64; 2]| floor.bumps.iter().map(|b| b.lift(q)).sum::<f64>();
    let (shake, shake_rate) = vib.at(t);
    // Vertical rate of the bump lift along the direction of travel (central difference, 1 mm).
    let h = 1e-3;
    let dz_ds = (lift([p.x + h * c, p.y + h * s]) - lift([p.x - h * c, p.y - h * s])) / (2.0 * h);
    PoseState {
        position: Vector3::new(p.x, p.y, mount + lift(p.xy()) + shake),
        orientation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.theta),
        velocity: Vector3::new(v.v * c, v.v * s, v.v * dz_ds + shake_rate),
        angular_velocity: Vector3::new(0.0, 0.0, v.w),
    }
}

impl Levitator {
    /// A board at rest at `start`, its bead released at the equilibrium of `level`.
    pub fn new(
        spec: &LevitationSpec,
        table: &LevelTable,
        controller: &AcousticController,
        level: usize,
        start: &StepMotion,
        floor: &Floor,
        seed: u64,
    ) -> Result<Self, String> {
        let mut controller = controller.clone();
        controller.reseed(seed ^ 0x4e01_5e5e);
        let lv = &table.levels[level];
        controller
            .start_at(lv.commanded)
            .map_err(|e| e.to_string())?;
        let upd = controller
            .update(start.t0, None)
            .map_err(|e| e.to_string())?;
        let activations = upd.map(|u| u.activations).unwrap_or_default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1e71);
        let vb = &floor.vibration;
        let n = vb.tones.max(1);
        let amp = vb.rms * (2.0 / n as f64).sqrt();
        let tones: Vec<(f64, f64, f64)> = if vb.rms > 0.0 {
            (0..n)
                .map(|k| {
                    let f = vb.f_lo + (vb.f_hi - vb.f_lo) * (k as f64 + 0.5) / n as f64;
                    (
                        amp,
                        std::f64::consts::TAU * f,
                        rng.random::<f64>() * std::f64::consts::TAU,
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        let vib = Shake {
            tones,
            start: start.t0,
        };
        let c = spec.board.centre();
        let eq = lv.report.equilibrium_z.unwrap_or(lv.commanded);
        let motion = |t: f64| array_pose(start, t, spec.mount_height, floor, &vib);
        let state: BeadState = BeadSim::release_in_array(&motion, start.t0, [c[0], c[1], eq]);
        let mut bead = BeadSim::new(
            &spec.board,
            &spec.model,
            &spec.particle,
            &activations,
            aligned_step(
                BeadConfig {
                    dt: spec
                        .bead_dt
                        .unwrap_or_else(|| auto_bead_dt(table.omega_max, floor)),
                    ..spec.bead
                },
                controller.update_rate(),
            ),
            state,
        )
        .map_err(|e| e.to_string())?;
        bead.capture_centre = [c[0], c[1], eq];
        Ok(Self {
            controller,
            bead,
            board: spec.board.clone(),
            model: spec.model,
            mount: spec.mount_height,
            vib,
            level,
            dropped: None,
            activations,
            drive_scale: 1.0,
            err_sum: 0.0,
            err_max: 0.0,
            max_trap_offset: 0.0,
            within: 0.0,
            time: 0.0,
            time_at_level: vec![0.0; table.levels.len()],
        })
    }

    /// The array's pose at `t` within the step `motion` (floor and vibration included).
    pub fn array_pose_at(&self, motion: &StepMotion, t: f64, floor: &Floor) -> PoseState {
        array_pose(motion, t, self.mount, floor, &self.vib)
    }

    /// This board as another robot's bead sees it over a step: transducer positions in the
    /// other array's frame at the step's start (`mine0`, `theirs0`) and end (`mine1`,
    /// `theirs1`), normals at the end, and this board's drive scaled by `weight`.
    pub fn as_neighbour(
        &self,
        (mine0, theirs0): (&PoseState, &PoseState),
        (mine1, theirs1): (&PoseState, &PoseState),
        weight: f64,
    ) -> Neighbour {
        let seen = |mine: &PoseState, theirs: &PoseState, r: [f64; 3]| {
            let p = theirs.to_array(mine.to_world(Vector3::from(r)));
            [p.x, p.y, p.z]
        };
        let tr = &self.board.transducers;
        Neighbour {
            positions_start: tr
                .iter()
                .map(|t| seen(mine0, theirs0, t.position))
                .collect(),
            positions: tr
                .iter()
                .map(|t| seen(mine1, theirs1, t.position))
                .collect(),
            normals: tr
                .iter()
                .map(|t| {
                    let n = theirs1.orientation.inverse()
                        * (mine1.orientation * Vector3::from(t.normal));
                    [n.x, n.y, n.z]
                })
                .collect(),
            activations: self
                .activations
                .iter()
                .map(|a| Activation {
                    amplitude: a.amplitude * weight,
                    phase: a.phase,
                })
                .collect(),
        }
    }

    /// The bead's height above the board (array frame z), now.
    pub fn bead_height(&self, motion: &StepMotion, floor: &Floor) -> f64 {
        let m = |t: f64| array_pose(motion, t, self.mount, floor, &self.vib);
        self.bead.position_in_array(&m).z
    }

    /// World position of the bead.
    pub fn bead_position(&self) -> [f64; 3] {
        let p = self.bead.state.position;
        [p.x, p.y, p.z]
    }

    /// Commands a level (the supervisor has already mapped it to a holdable height).
    pub fn command_level(&mut self, table: &LevelTable, level: usize) {
        if level != self.level
            && self
                .controller
                .command_height(table.levels[level].commanded)
                .is_ok()
        {
            self.level = level;
        }
    }

    /// Integrates the bead over one step of robot motion, updating the phases whenever the
    /// controller is due. `target` is the height the display should show (from φ at the true pose).
    pub fn advance(
        &mut self,
        motion: &StepMotion,
        floor: &Floor,
        target: f64,
        neighbours: &[Neighbour],
    ) -> Result<(), String> {
        if self.dropped.is_some() {
            return Ok(());
        }
        // Other boards nearby, moved linearly across the step every NEIGHBOUR_REFRESH_S.
        let mut moved: Vec<Vec<[f64; 3]>> =
            neighbours.iter().map(|nb| nb.positions.clone()).collect();
        let mut next_refresh = f64::NEG_INFINITY;
        if neighbours.is_empty() && !self.bead.neighbours().is_empty() {
            self.bead.set_neighbours(&[]).map_err(|e| e.to_string())?;
        }
        let t1 = motion.t0 + motion.dt;
        let vib = std::mem::take(&mut self.vib);
        let mount = self.mount;
        // The bead step, the drop test, the controller and the error all ask for the pose at the
        // same instants: one evaluation each.
        let last = std::cell::Cell::new(None::<(f64, PoseState)>);
        let m = |t: f64| match last.get() {
            Some((tl, p)) if tl == t => p,
            _ => {
                let p = array_pose(motion, t, mount, floor, &vib);
                last.set(Some((t, p)));
                p
            }
        };
        let dt = self.bead.config.dt;
        let mut result = Ok(());
        while self.bead.state.t + 0.5 * dt < t1 {
            let t = self.bead.state.t;
            if !neighbours.is_empty() && t + 0.5 * dt >= next_refresh {
                // Where the boards are at the end of the coming stretch (the bead's step asks
                // for the neighbours as they are at its end).
                let u = ((t + NEIGHBOUR_REFRESH_S - motion.t0) / motion.dt).clamp(0.0, 1.0);
                for (nb, out) in neighbours.iter().zip(&mut moved) {
                    for ((o, a), b) in out.iter_mut().zip(&nb.positions_start).zip(&nb.positions) {
                        *o = std::array::from_fn(|k| a[k] + u * (b[k] - a[k]));
                    }
                }
                let boards: Vec<acoustics::NeighbourBoard<'_>> = neighbours
                    .iter()
                    .zip(&moved)
                    .map(|(nb, pos)| acoustics::NeighbourBoard {
                        positions: pos,
                        normals: &nb.normals,
                        gains: None,
                        activations: &nb.activations,
                    })
                    .collect();
                if let Err(e) = self.bead.set_neighbours(&boards) {
                    result = Err(e.to_string());
                    break;
                }
                next_refresh = t + NEIGHBOUR_REFRESH_S;
            }
            let h = self.bead.position_in_array(&m).z;
            // Steps divide the update period (`aligned_step`): an update due within half a step
            // is applied at this step boundary, which is where it falls up to rounding.
            match self.controller.update(t + 0.5 * dt, Some(h)) {
                Ok(Some(u)) => {
                    // The capture region follows the moving trap: the equilibrium of the focus
                    // where it is now, not of the level it is heading for.
                    let c = &self.controller;
                    self.bead.capture_centre[2] = c.equilibrium_for_focus(c.focus_z());
                    self.activations = u.activations;
                    if self.drive_scale < 1.0 {
                        for a in &mut self.activations {
                            a.amplitude *= self.drive_scale;
                        }
                    }
                    if let Err(e) = self.bead.set_activations(&self.activations) {
                        result = Err(e.to_string());
                        break;
                    }
                }
                Ok(None) => {}
                Err(e) => {
                    result = Err(e.to_string());
                    break;
                }
            }
            match self.bead.step(&m) {
                Ok(Some(d)) => {
                    let p = motion.pose_at(d.t);
                    self.dropped = Some(DropRecord {
                        t: d.t,
                        at: p.xy(),
                        cause: d.cause,
                    });
                    break;
                }
                Ok(None) => {}
                Err(e) => {
                    result = Err(e.to_string());
                    break;
                }
            }
            let ra = self.bead.position_in_array(&m);
            let c = self.bead.capture_centre;
            let offset =
                ((ra.x - c[0]).powi(2) + (ra.y - c[1]).powi(2) + (ra.z - c[2]).powi(2)).sqrt();
            self.max_trap_offset = self.max_trap_offset.max(offset);
            let err = (target - ra.z).abs();
            self.err_sum += err * dt;
            self.err_max = self.err_max.max(err);
            if err <= 0.005 {
                self.within += dt;
            }
            self.time += dt;
            self.time_at_level[self.level] += dt;
        }
        self.vib = vib;
        result
    }

    /// Peak |p| (Pa) over probe points given in the array frame, for the current activations.
    pub fn probe_pressure(&self, probes: &[[f64; 3]]) -> f64 {
        match ArrayField::new(&self.board, &self.model, &self.activations) {
            Ok(f) => probes
                .iter()
                .map(|&r| f.pressure(r).norm())
                .fold(0.0, f64::max),
            Err(_) => f64::NAN,
        }
    }

    pub fn fidelity(&self) -> Fidelity {
        Fidelity {
            mean_error: if self.time > 0.0 {
                self.err_sum / self.time
            } else {
                0.0
            },
            max_error: self.err_max,
            within_5mm: if self.time > 0.0 {
                self.within / self.time
            } else {
                0.0
            },
            time_at_level: self.time_at_level.clone(),
        }
    }
}
