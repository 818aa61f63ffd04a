//! The simulated board: the same [`BoardNode`] as a real board, plus the bead integrated in the
//! world frame under the field of the array riding on the robot's continuous true pose (floor
//! bumps and vibration included), and the height sensor that feeds the controller. Braking,
//! turning, bumps and impacts act on the bead through the physics alone.

use crate::board::{Board, BoardNode, BoardReport, BoardState, BoardStep};
use crate::levitation::{
    array_pose, omega2_at, DropRecord, Fidelity, Floor, LevelTable, LevitationSpec, Neighbour,
    Shake, StepPlan,
};
use crate::safety_supervisor::PressureCap;
use acoustics::bead::{ArrayMotion, BeadConfig, BeadSim, BeadState, PoseState};
use acoustics::{AcousticController, BoardLink, HeightSensor, LinearTrap};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::StepMotion;

/// Running sums of the display's fidelity, over every bead step while the bead is held.
#[derive(Debug, Clone, Default)]
struct FidelitySums {
    err_sum: f64,
    err_max: f64,
    within: f64,
    time: f64,
    time_at_level: Vec<f64>,
    /// Largest distance of the bead from its trap's equilibrium (m).
    max_trap_offset: f64,
}

/// One robot's simulated board and bead.
pub struct SimBoard {
    pub node: BoardNode,
    pub bead: BeadSim,
    sensor: HeightSensor,
    floor: Floor,
    mount: f64,
    vib: Shake,
    /// The robot's motion over the last step (where the bead is now).
    motion: StepMotion,
    dropped: Option<DropRecord>,
    sums: FidelitySums,
    /// The level each level shows ([`LevelTable::shown`]).
    shown: Vec<usize>,
    /// The holdable traps' ω² by equilibrium height, for the trap-split integrator
    /// ([`LevelTable::linear_traps`]).
    traps: Vec<(f64, [f64; 3])>,
    /// The bead's steps per update period, and how many are left of the current one.
    plan: StepPlan,
    left: u32,
    steps: u64,
    /// Robot steps advanced, and the neighbouring boards felt over them (summed).
    robot_steps: u64,
    felt: u64,
    /// Whether the bead has stepped in the current base step (under its motion).
    stepped_here: bool,
}

/// The axial equilibrium on the board's axis of what `node` emits now, if it has one.
fn emitted_equilibrium(node: &BoardNode, c: [f64; 3]) -> Option<f64> {
    let planner = node.controller.planner();
    let field =
        acoustics::ArrayField::new(&planner.board, &planner.model, &node.activations).ok()?;
    let trap = acoustics::Trap {
        focus: [c[0], c[1], node.controller.focus_z()],
        activations: node.activations.to_vec(),
        field,
    };
    planner.equilibrium(&trap, [c[0], c[1]]).ok().flatten()
}

/// The base's vibration tones for one board: the floor's band with random phases.
fn shake_for(floor: &Floor, start: f64, seed: u64) -> Shake {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_1e71);
    let vb = &floor.vibration;
    let tones = if vb.rms > 0.0 {
        vb.components()
            .map(|(a, w)| (a, w, rng.random::<f64>() * std::f64::consts::TAU))
            .collect()
    } else {
        Vec::new()
    };
    Shake { tones, start }
}

impl SimBoard {
    /// A board at rest at `start`, its bead released at the equilibrium of `level`; frames go
    /// out on `link` through the pressure `cap`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        spec: &LevitationSpec,
        table: &LevelTable,
        controller: &AcousticController,
        level: usize,
        start: &StepMotion,
        floor: &Floor,
        seed: u64,
        link: Box<dyn BoardLink>,
        cap: Option<PressureCap>,
    ) -> Result<Self, String> {
        let sensor =
            HeightSensor::new(spec.height_noise, seed ^ 0x4e01_5e5e).map_err(|e| e.to_string())?;
        let mut node = BoardNode::new(controller.clone(), link, level, cap);
        let lv = &table.levels[level];
        node.controller
            .start_at(lv.commanded)
            .map_err(|e| e.to_string())?;
        if let Some(u) = node
            .controller
            .update(start.t0, None)
            .map_err(|e| e.to_string())?
        {
            node.apply(u);
        }
        let vib = shake_for(floor, start.t0, seed);
        let c = spec.board.centre();
        // Released at rest where the first frame really holds it: the pressure cap may have
        // scaled that frame below the planner's full drive, which holds the bead lower.
        let planned = lv.report.equilibrium_z.unwrap_or(lv.commanded);
        let eq = emitted_equilibrium(&node, c).unwrap_or(planned);
        let motion = |t: f64| array_pose(start, t, spec.mount_height, floor, &vib);
        let state: BeadState = BeadSim::release_in_array(&motion, start.t0, [c[0], c[1], eq]);
        let plan = StepPlan::new(spec, table.omega_max, floor, node.controller.update_rate());
        let config = BeadConfig {
            dt: plan.period / plan.steps(f64::INFINITY) as f64,
            ..spec.bead
        };
        let mut bead = BeadSim::new(
            &spec.board,
            &spec.model,
            &spec.particle,
            &node.activations,
            config,
            state,
        )
        .map_err(|e| e.to_string())?;
        let traps = table.linear_traps();
        bead.capture_centre = [c[0], c[1], eq];
        bead.set_linear_trap(LinearTrap {
            centre: bead.capture_centre,
            omega2: omega2_at(&traps, eq),
        })
        .map_err(|e| e.to_string())?;
        Ok(Self {
            node,
            bead,
            sensor,
            floor: floor.clone(),
            mount: spec.mount_height,
            vib,
            motion: *start,
            dropped: None,
            sums: FidelitySums {
                time_at_level: vec![0.0; table.levels.len()],
                ..Default::default()
            },
            shown: (0..table.levels.len()).map(|k| table.shown(k)).collect(),
            traps,
            plan,
            left: 0,
            steps: 0,
            robot_steps: 0,
            felt: 0,
            stepped_here: false,
        })
    }

    /// The neighbouring boards over the step, at both its ends: the bead feels each one's field
    /// interpolated between them ([`BeadSim::set_neighbours_over`]).
    fn set_neighbours(
        &mut self,
        motion: &StepMotion,
        neighbours: &[Neighbour],
    ) -> Result<(), String> {
        let spans: Vec<acoustics::NeighbourSpan<'_>> = neighbours
            .iter()
            .map(|nb| acoustics::NeighbourSpan {
                start: acoustics::NeighbourBoard {
                    field: &nb.field,
                    frame: nb.start,
                },
                end: acoustics::NeighbourBoard {
                    field: &nb.field,
                    frame: nb.end,
                },
                scale: nb.scale,
            })
            .collect();
        self.bead
            .set_neighbours_over([motion.t0, motion.t0 + motion.dt], &spans)
            .map_err(|e| e.to_string())
    }

    /// One bead step from `t`: the controller (fed by the sensor) when due, then the bead.
    /// Returns the drop, if the bead was lost in it.
    fn bead_step(
        &mut self,
        t: f64,
        motion: &StepMotion,
        m: &impl ArrayMotion,
        h: f64,
    ) -> Result<Option<DropRecord>, String> {
        let dt = self.bead.config.dt;
        // Steps divide the update period (`StepPlan`): an update due within half a step
        // is applied at this step boundary, which is where it falls up to rounding.
        let update = self
            .node
            .controller
            .update_sensed(t + 0.5 * dt, h, &mut self.sensor)
            .map_err(|e| e.to_string())?;
        if let Some(u) = update {
            // The capture region follows the moving trap: the equilibrium of the focus where it
            // is now, not of the level it is heading for.
            let c = &self.node.controller;
            let eq = c.equilibrium_for_focus(c.focus_z());
            self.bead.capture_centre[2] = eq;
            self.bead
                .set_linear_trap(LinearTrap {
                    centre: self.bead.capture_centre,
                    omega2: omega2_at(&self.traps, eq),
                })
                .map_err(|e| e.to_string())?;
            // Held, not just its address: a freed drive's memory could come back as the new one.
            let before = self.node.activations.clone();
            self.node.apply(u);
            // Most updates hand on the same shared drive: nothing to compare or set.
            if !std::sync::Arc::ptr_eq(&before, &self.node.activations) {
                self.bead
                    .set_activations(&self.node.activations)
                    .map_err(|e| e.to_string())?;
            }
        }
        let dropped = self.bead.step(m).map_err(|e| e.to_string())?;
        Ok(dropped.map(|d| DropRecord {
            t: d.t,
            at: motion.pose_at(d.t).xy(),
            cause: d.cause,
        }))
    }

    /// Adds one held bead step of `dt` to the fidelity sums, against `target`.
    fn record(&mut self, m: &impl ArrayMotion, target: f64, dt: f64) {
        let ra = self.bead_in_array(m);
        let c = self.bead.capture_centre;
        let offset = ((ra.x - c[0]).powi(2) + (ra.y - c[1]).powi(2) + (ra.z - c[2]).powi(2)).sqrt();
        let s = &mut self.sums;
        s.max_trap_offset = s.max_trap_offset.max(offset);
        let err = (target - ra.z).abs();
        s.err_sum += err * dt;
        s.err_max = s.err_max.max(err);
        if err <= 0.005 {
            s.within += dt;
        }
        s.time += dt;
        // Time counts at the level really shown, not at one the board stands in for.
        s.time_at_level[self.shown[self.node.level]] += dt;
    }

    /// The bead's array-frame position now under `m`: as the last step found it when that
    /// step was given `m` too (the caller's word), else turned into the array frame.
    fn bead_in_array(&self, m: &impl ArrayMotion) -> Vector3<f64> {
        self.bead
            .position_in_array_after_step()
            .filter(|_| self.stepped_here)
            .unwrap_or_else(|| self.bead.position_in_array(m))
    }

    /// At an update period's start: its steps, long while the bead swings near its trap.
    fn plan_period(&mut self, m: &impl ArrayMotion, ra: Vector3<f64>) {
        let amplitude = self
            .bead
            .trap_amplitude_at(&m.pose_at(self.bead.state.t), ra);
        let n = self.plan.steps(amplitude);
        self.bead.config.dt = self.plan.period / n as f64;
        self.left = n;
    }

    /// Integrates the bead over the step, the neighbours' fields interpolated across it.
    fn integrate(
        &mut self,
        motion: &StepMotion,
        target: f64,
        neighbours: &[Neighbour],
    ) -> Result<(), String> {
        self.robot_steps += 1;
        self.felt += neighbours.len() as u64;
        if !neighbours.is_empty() {
            self.set_neighbours(motion, neighbours)?;
        } else if self.bead.neighbour_count() > 0 {
            self.bead.set_neighbours(&[]).map_err(|e| e.to_string())?;
        }
        let t1 = motion.t0 + motion.dt;
        let mount = self.mount;
        let (floor, vib) = (
            std::mem::take(&mut self.floor),
            std::mem::take(&mut self.vib),
        );
        // The bead step, the drop test, the controller and the error all ask for the pose at the
        // same instants: one evaluation each.
        let last = std::cell::Cell::new(None::<(f64, PoseState)>);
        let m = |t: f64| match last.get() {
            Some((tl, p)) if tl == t => p,
            _ => {
                let p = array_pose(motion, t, mount, &floor, &vib);
                last.set(Some((t, p)));
                p
            }
        };
        let mut result = Ok(());
        // Steps before this one were given another motion: their array-frame positions stand
        // for this motion's only up to rounding.
        self.stepped_here = false;
        loop {
            let ra = self.bead_in_array(&m);
            if self.left == 0 {
                self.plan_period(&m, ra);
            }
            let (t, dt) = (self.bead.state.t, self.bead.config.dt);
            if t + 0.5 * dt >= t1 {
                break;
            }
            self.left -= 1;
            self.steps += 1;
            let step = self.bead_step(t, motion, &m, ra.z);
            self.stepped_here = true;
            match step {
                Ok(None) => self.record(&m, target, dt),
                Ok(Some(d)) => {
                    self.dropped = Some(d);
                    break;
                }
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        (self.floor, self.vib) = (floor, vib);
        result
    }
}

impl Board for SimBoard {
    fn command_level(&mut self, level: usize, height: f64) {
        self.node.command_level(level, height);
    }

    fn advance(&mut self, step: &BoardStep<'_>) -> Result<Option<DropRecord>, String> {
        let motion = step
            .motion
            .ok_or("a simulated board rides on the robot's true motion, and the fleet has none")?;
        self.motion = *motion;
        if self.dropped.is_some() {
            return Ok(None);
        }
        let target = step.target.unwrap_or(f64::NAN);
        self.integrate(motion, target, step.neighbours)?;
        Ok(self.dropped.clone())
    }

    fn state(&self) -> BoardState {
        let p = self.bead.state.position;
        let m = |t: f64| self.array_pose(&self.motion, t);
        BoardState {
            bead: Some([p.x, p.y, p.z]),
            bead_height: self
                .dropped
                .is_none()
                .then(|| self.bead.position_in_array(&m).z),
            dropped: self.dropped.is_some(),
            ..self.node.state()
        }
    }

    fn dropped(&self) -> bool {
        self.dropped.is_some()
    }

    fn report(&self) -> BoardReport {
        let s = &self.sums;
        let share = |x: f64| if s.time > 0.0 { x / s.time } else { 0.0 };
        BoardReport {
            dropped: self.dropped.clone(),
            fidelity: Fidelity {
                mean_error: share(s.err_sum),
                max_error: s.err_max,
                within_5mm: share(s.within),
                time_at_level: s.time_at_level.clone(),
            },
            bead_dt: self.plan.period / self.plan.near as f64,
            bead_dt_far: self.plan.period / self.plan.far.max(self.plan.near) as f64,
            bead_steps: self.steps,
            neighbours_felt: self.felt as f64 / self.robot_steps.max(1) as f64,
            max_trap_offset: s.max_trap_offset,
            bead_simulated: true,
            force_cache: Some(self.bead.cache_stats()),
        }
    }

    fn node(&self) -> &BoardNode {
        &self.node
    }
    fn node_mut(&mut self) -> &mut BoardNode {
        &mut self.node
    }

    fn array_pose(&self, motion: &StepMotion, t: f64) -> PoseState {
        array_pose(motion, t, self.mount, &self.floor, &self.vib)
    }
}
