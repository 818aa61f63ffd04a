//! The board on each robot behind one trait: take a display level, advance with the run, report
//! its state. Every board runs the same [`BoardNode`] — the acoustic controller, the safety
//! supervisor's pressure cap on every frame and a [`BoardLink`] that carries its frames. The
//! simulated board ([`crate::sim_board::SimBoard`]) adds the bead, its height sensor and the
//! floor under it; a real board ([`LinkedBoard`]) is the node alone, its frames going out over
//! the link.

use crate::events::Safety;
use crate::levitation::{DropRecord, Fidelity, Neighbour};
use crate::safety_supervisor::{Capped, PressureCap};
use acoustics::bead::PoseState;
use acoustics::{AcousticController, Activation, BoardLink, PhaseUpdate};
use robots::StepMotion;
use std::sync::Arc;

/// One base step as a board sees it.
#[derive(Debug, Clone, Copy)]
pub struct BoardStep<'a> {
    pub t0: f64,
    pub t1: f64,
    /// The robot's true motion over the step, where the fleet has ground truth (a simulated
    /// bead rides on it; a real board needs none).
    pub motion: Option<&'a StepMotion>,
    /// The height the display should show, from φ at the true pose (for fidelity), if known.
    pub target: Option<f64>,
    /// Other boards near this one, in its array frame (simulated interference).
    pub neighbours: &'a [Neighbour],
}

/// A board's state for the telemetry and the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardState {
    /// Display level (index) and the height commanded for it (m).
    pub level: usize,
    pub command: f64,
    pub focus_z: f64,
    /// Equilibrium of the trap the board emits at its focus (where the bead should sit).
    pub trap_h: f64,
    /// The bead's world position and height above the board, where it is simulated; the
    /// height is None once dropped.
    pub bead: Option<[f64; 3]>,
    pub bead_height: Option<f64>,
    pub dropped: bool,
}

/// What a board says of its run, for the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardReport {
    pub dropped: Option<DropRecord>,
    pub fidelity: Fidelity,
    /// The bead's step near its trap and while it swings wide (s), and the steps taken.
    pub bead_dt: f64,
    pub bead_dt_far: f64,
    pub bead_steps: u64,
    /// How many other boards' fields the bead felt, on average over the robot steps it was held.
    pub neighbours_felt: f64,
    pub max_trap_offset: f64,
    /// False for a real board (no simulated bead).
    pub bead_simulated: bool,
    /// The simulated bead's force-cache counters (None on a real board).
    pub force_cache: Option<acoustics::ForceCacheStats>,
}

/// Everything the run loop may do to one robot's board.
pub trait Board {
    /// Commands display level `level`, whose height is `height` (m, already holdable).
    fn command_level(&mut self, level: usize, height: f64);
    /// Advances over one base step; returns the bead's drop when it happened in this step.
    fn advance(&mut self, step: &BoardStep<'_>) -> Result<Option<DropRecord>, String>;
    fn state(&self) -> BoardState;
    /// Whether the bead is known to be lost (cheap; a real board without a sensor never knows).
    fn dropped(&self) -> bool;
    fn report(&self) -> BoardReport;
    fn node(&self) -> &BoardNode;
    fn node_mut(&mut self) -> &mut BoardNode;
    /// The array's pose at `t` within `motion` (mount, floor and vibration included).
    fn array_pose(&self, motion: &StepMotion, t: f64) -> PoseState;
}

/// The part of every board that is the same in simulation and reality: the acoustic
/// controller, the drive scale set by the pressure cap, and the link its frames go out on.
pub struct BoardNode {
    pub controller: AcousticController,
    pub link: Box<dyn BoardLink>,
    pub level: usize,
    /// Latest emitted activations (after the pressure cap).
    pub activations: Arc<[Activation]>,
    /// The safety supervisor's pressure cap, applied to every frame before it is sent.
    pub cap: Option<PressureCap>,
    /// Probe pressure of the last frame and the peak over every frame sent (Pa).
    pub last_pressure: f64,
    pub peak_pressure: f64,
    /// Set when the cap starts scaling frames (after frames it left as they were).
    pub cap_started: Option<Safety>,
    capping: bool,
    /// The controller's last frame and what the cap made of it (the controller reuses a
    /// solution while its focus moves less than 20 µm: no need to check it again).
    last: Option<(Arc<[Activation]>, Capped)>,
    /// Frames sent, and the first link error (reported once, as a link-down event).
    pub frames_sent: u64,
    pub link_error: Option<String>,
    link_error_reported: bool,
}

impl BoardNode {
    pub fn new(
        controller: AcousticController,
        link: Box<dyn BoardLink>,
        level: usize,
        cap: Option<PressureCap>,
    ) -> Self {
        Self {
            controller,
            link,
            level,
            activations: Arc::from([]),
            cap,
            last_pressure: 0.0,
            peak_pressure: 0.0,
            cap_started: None,
            capping: false,
            last: None,
            frames_sent: 0,
            link_error: None,
            link_error_reported: false,
        }
    }

    /// Commands a level; a height the controller cannot hold keeps the old level.
    pub fn command_level(&mut self, level: usize, height: f64) {
        if level != self.level && self.controller.command_height(height).is_ok() {
            self.level = level;
        }
    }

    /// Takes a phase update: the pressure cap passes or scales it, then its frame is sent and
    /// its activations are what the board emits.
    pub fn apply(&mut self, u: PhaseUpdate) {
        // The same drive again (shared with the controller's last solution, or equal): what the
        // cap made of it stands, and nothing is cloned. An equal drive in another `Arc` is kept
        // as the one to compare with, so that its repeats are found by address.
        let same = match &mut self.last {
            Some((raw, _)) if Arc::ptr_eq(raw, &u.activations) => true,
            Some((raw, _)) if *raw == u.activations => {
                *raw = u.activations.clone();
                true
            }
            _ => false,
        };
        if !same {
            let capped = match &self.cap {
                Some(cap) => {
                    let board = &self.controller.planner().board;
                    cap.apply(board, u.activations.clone(), u.frame)
                }
                None => Capped {
                    activations: u.activations.clone(),
                    frame: u.frame,
                    pressure: f64::NAN,
                    scaled: None,
                },
            };
            self.activations = capped.activations.clone();
            self.last = Some((u.activations, capped));
        }
        // Set above when it was not the same drive.
        let Some((_, capped)) = &self.last else {
            return;
        };
        match (capped.scaled, self.capping) {
            (Some((pressure, scale)), false) => {
                let limit = self.cap.as_ref().map_or(f64::INFINITY, |c| c.limit);
                self.cap_started = Some(Safety::PressureCapped {
                    pressure,
                    limit,
                    scale,
                });
                self.capping = true;
            }
            (None, true) => self.capping = false,
            _ => {}
        }
        if capped.pressure.is_finite() {
            self.last_pressure = capped.pressure;
            self.peak_pressure = self.peak_pressure.max(capped.pressure);
        }
        if let Some(frame) = &capped.frame {
            match self.link.send(u.t, frame) {
                Ok(()) => self.frames_sent += 1,
                Err(e) => {
                    self.link_error.get_or_insert(e.to_string());
                }
            }
        }
    }

    /// The end of a base step: a pacing link sends its newest frame.
    pub fn flush(&mut self) {
        if let Err(e) = self.link.flush() {
            self.link_error.get_or_insert(e.to_string());
        }
    }

    /// The link's first error, the first time it is asked for.
    pub fn new_link_error(&mut self) -> Option<String> {
        if self.link_error_reported {
            return None;
        }
        self.link_error_reported = self.link_error.is_some();
        self.link_error.clone()
    }

    /// The node's part of a board's state (no bead: a simulated board adds it).
    pub fn state(&self) -> BoardState {
        let c = &self.controller;
        BoardState {
            level: self.level,
            command: c.command(),
            focus_z: c.focus_z(),
            trap_h: c.equilibrium_for_focus(c.focus_z()),
            bead: None,
            bead_height: None,
            dropped: false,
        }
    }
}

/// A board without a simulated bead: the node, its frames going out over the link at the
/// controller's rate. A real board, or a recording one in tests.
pub struct LinkedBoard {
    pub node: BoardNode,
    mount: f64,
}

impl LinkedBoard {
    /// Starts the controller holding `height` (level `level`), `mount` m above the floor. A
    /// board that leaves the simulator always has the pressure cap.
    pub fn new(
        controller: AcousticController,
        link: Box<dyn BoardLink>,
        cap: PressureCap,
        (level, height): (usize, f64),
        mount: f64,
    ) -> Result<Self, String> {
        let mut node = BoardNode::new(controller, link, level, Some(cap));
        node.controller
            .start_at(height)
            .map_err(|e| e.to_string())?;
        Ok(Self { node, mount })
    }
}

impl Board for LinkedBoard {
    fn command_level(&mut self, level: usize, height: f64) {
        self.node.command_level(level, height);
    }
    fn advance(&mut self, step: &BoardStep<'_>) -> Result<Option<DropRecord>, String> {
        // One update per period of the controller's rate, on its own grid.
        loop {
            let t = self.node.controller.next_update().max(step.t0);
            if t >= step.t1 - 1e-12 {
                return Ok(None);
            }
            match self.node.controller.update(t, None) {
                Ok(Some(u)) => self.node.apply(u),
                Ok(None) => return Ok(None),
                Err(e) => return Err(e.to_string()),
            }
        }
    }
    fn state(&self) -> BoardState {
        self.node.state()
    }
    fn dropped(&self) -> bool {
        false
    }
    fn report(&self) -> BoardReport {
        BoardReport {
            dropped: None,
            fidelity: Fidelity::default(),
            bead_dt: 0.0,
            bead_dt_far: 0.0,
            bead_steps: 0,
            neighbours_felt: 0.0,
            max_trap_offset: 0.0,
            bead_simulated: false,
            force_cache: None,
        }
    }
    fn node(&self) -> &BoardNode {
        &self.node
    }
    fn node_mut(&mut self) -> &mut BoardNode {
        &mut self.node
    }
    fn array_pose(&self, motion: &StepMotion, t: f64) -> PoseState {
        let none = crate::levitation::Shake::default();
        crate::levitation::array_pose(motion, t, self.mount, &Default::default(), &none)
    }
}
