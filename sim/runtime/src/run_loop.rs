//! The run loop, written once for every fleet, board and policy: at each base step, in order,
//! the named stages
//!
//!   policies (recovery included) → supervisor → fleet advance → contacts → boards → referee →
//!   telemetry
//!
//! on the fleet's clock. Policies fire at `policy_hz` on the first base step at or after each
//! tick; the supervisor gates what they decide before it is sent; the fleet advances one base
//! step and says what happened; each board takes its level from φ at its robot's estimate and
//! advances; the referee judges from the ground truth where the fleet has one (the robot's
//! estimate where it does not); telemetry rows go to the observer and, if kept, to the output.
//! Nothing here needs a simulator: ground truth, where present, only sharpens the referee and
//! lets simulated boards feel each other.

use crate::board::{Board, BoardStep};
use crate::events::{Event, EventKind};
use crate::levitation::{fade_in, neighbour_weight, Emitters, LevelTable, Neighbour};
use crate::policy_node::{Policy, TeamView};
use crate::referee::{mark_covered, Judged, RobotRecord};
use crate::safety_supervisor::GateInput;
use crate::telemetry_logger::TelemetryRow;
use acoustics::{ArrayField, BoardFrame, PoseState, C64};
use robots::{BackendError, Fleet, FleetEvent, Pose2, RobotView, Truth};
use scenario::{Scenario, TaskKind};
use std::sync::Arc;
use world::mapper::{Coverage, FieldLayer, FloorMap};

pub use crate::telemetry_logger::RunObserver;

#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error("robot `{robot}`: board: {why}")]
    Board { robot: String, why: String },
    #[error("robot `{robot}`: {source}")]
    Fleet {
        robot: String,
        #[source]
        source: BackendError,
    },
}

/// What the loop is told of the run: the scenario (rates, task, supervisor, floor), the map
/// and φ, each robot's waypoints, and the display levels where the robots carry boards.
pub struct RunSpec<'a> {
    pub scenario: &'a Scenario,
    pub map: &'a FloorMap,
    pub field: &'a FieldLayer,
    pub routes: &'a [Vec<scenario::Waypoint>],
    pub display: Option<&'a LevelTable>,
    /// Boards within this (m) feel each other's fields in full ([`neighbour_weight`]).
    pub neighbour_range: f64,
    /// The boards' nominal carrier (Hz), which their clock offsets shift.
    pub carrier_hz: f64,
    /// Keep the telemetry rows in the output.
    pub keep_telemetry: bool,
    /// Set from outside (Ctrl-C): the run ends after the step under way, robots stopped,
    /// boards off, everything so far kept.
    pub interrupt: Option<&'a std::sync::atomic::AtomicBool>,
}

/// The parts that differ between simulation and reality.
pub struct Team<'a> {
    pub fleet: &'a mut dyn Fleet,
    /// One board per robot (None: the robot carries none).
    pub boards: Vec<Option<&'a mut dyn Board>>,
    pub policies: Vec<Box<dyn Policy + 'a>>,
}

/// What a run leaves: the records, the rows and events, the team's coverage.
pub struct LoopOutput {
    pub records: Vec<RobotRecord>,
    pub telemetry: Vec<TelemetryRow>,
    pub events: Vec<Event>,
    /// Ψ: visits per cell, all robots together.
    pub coverage: Coverage,
    /// Coverage task: cells within the sensing radius of a driven path.
    pub covered: Vec<bool>,
    pub steps: u64,
    pub sim_time: f64,
}

/// The loop's state over one run.
struct Run<'s, 't, 'o> {
    spec: &'s RunSpec<'s>,
    team: &'s mut Team<'t>,
    observer: Option<&'o mut dyn RunObserver>,
    out: LoopOutput,
    /// Events up to here have been shown to the observer.
    observed: usize,
    step: u64,
    /// Where the referee put each robot at the end of the last step.
    judged_before: Vec<Pose2>,
    /// Where each robot last marked the cells it covers.
    covered_from: Vec<Option<[f64; 2]>>,
    /// Each board's field in its own frame with its drive, for the beads that feel it
    /// (simulated fields only).
    emitters: Emitters,
}

/// Runs `team` for the scenario's duration, or until every robot is done.
pub fn run_loop(
    spec: &RunSpec<'_>,
    team: &mut Team<'_>,
    observer: Option<&mut dyn RunObserver>,
    mut progress: impl FnMut(f64, f64),
) -> Result<LoopOutput, LoopError> {
    let mut run = Run::new(spec, team, observer);
    let out = run.steps(&mut progress);
    // Every exit stops the robots and switches the boards off, a failed run's too.
    run.team.fleet.stop();
    run.switch_off();
    out?;
    run.out.steps = run.step;
    run.out.sim_time = run.team.fleet.now();
    Ok(run.out)
}

impl<'s, 't, 'o> Run<'s, 't, 'o> {
    /// The stages, base step after base step, until the duration or every robot is done.
    fn steps(&mut self, progress: &mut impl FnMut(f64, f64)) -> Result<(), LoopError> {
        let sc = self.spec.scenario;
        let dt = self.team.fleet.step_period();
        let telemetry_every = (sc.rates.base_hz / sc.rates.telemetry_hz).round().max(1.0) as u64;
        let max_steps = (sc.duration / dt).round() as u64;
        let mut policy_k: u64 = 0;
        while self.step < max_steps {
            let t = self.team.fleet.now();
            // The policy fires at k / policy_hz, on the first base step at or after that time.
            if t + 1e-9 >= policy_k as f64 / sc.rates.policy_hz {
                self.policies(t)?;
                policy_k += 1;
            }
            let happened = self
                .team
                .fleet
                .advance_to((self.step + 1) as f64 * dt)
                .map_err(|source| LoopError::Fleet {
                    robot: String::new(),
                    source,
                })?;
            self.step += 1;
            let t = self.team.fleet.now();
            self.fleet_events(happened);
            let views: Vec<RobotView> = (0..self.len()).map(|i| self.team.fleet.view(i)).collect();
            let truths: Vec<Option<Truth>> =
                (0..self.len()).map(|i| self.team.fleet.truth(i)).collect();
            self.boards(t, dt, &views, &truths)?;
            self.referee(t, &views, &truths);
            if self.step.is_multiple_of(telemetry_every) {
                self.telemetry(t, &views, &truths);
            }
            self.show_events();
            if self.step.is_multiple_of(1000) {
                progress(t, sc.duration);
            }
            if self.interrupted() || self.out.records.iter().all(|r| r.finish.is_some()) {
                break;
            }
        }
        progress(self.team.fleet.now(), sc.duration);
        Ok(())
    }

    /// Switches every board's output off (amplitudes 0) through its link.
    fn switch_off(&mut self) {
        for (i, b) in self.team.boards.iter_mut().enumerate() {
            if let Some(Err(e)) = b.as_deref_mut().map(|b| b.node_mut().link.switch_off()) {
                let why = format!("switching the board off: {e}");
                let t = self.team.fleet.now();
                let kind = EventKind::LinkDown { why };
                self.out
                    .events
                    .push(Event::new(t, &self.out.records[i].id, kind));
            }
        }
    }

    fn new(
        spec: &'s RunSpec<'s>,
        team: &'s mut Team<'t>,
        observer: Option<&'o mut dyn RunObserver>,
    ) -> Self {
        let sc = spec.scenario;
        let mut coverage = spec.map.coverage();
        let records = (0..team.fleet.len())
            .map(|i| {
                let mut r =
                    RobotRecord::new(team.fleet.id(i), &spec.routes[i], spec.map.coverage());
                let start = sc.robots[i].start.xy();
                coverage.visit(start);
                r.visits.visit(start);
                r.safety = team.boards[i]
                    .as_ref()
                    .map(|_| crate::safety_supervisor::Supervisor::new(sc.supervisor));
                r
            })
            .collect();
        let mut events: Vec<Event> = sc.notes.iter().map(|m| Event::note(m)).collect();
        if let Some(table) = spec.display {
            events.extend(table.notes.iter().map(|m| Event::note(m)));
        }
        let grid = &spec.map.grid;
        let judged_before = (0..team.fleet.len())
            .map(|i| Judged::from(&team.fleet.view(i), team.fleet.truth(i).as_ref()).pose)
            .collect();
        Self {
            judged_before,
            covered_from: vec![None; team.fleet.len()],
            emitters: Emitters::default(),
            spec,
            team,
            observer,
            out: LoopOutput {
                records,
                telemetry: Vec::new(),
                events,
                coverage,
                covered: vec![false; grid.cols() * grid.rows()],
                steps: 0,
                sim_time: 0.0,
            },
            observed: 0,
            step: 0,
        }
    }

    fn len(&self) -> usize {
        self.out.records.len()
    }

    /// Policies and supervisor: every robot decides from its view and the team's; a robot with
    /// a board has its command gated on the trap margin before it is sent.
    fn policies(&mut self, t: f64) -> Result<(), LoopError> {
        let n = self.len();
        let views: Vec<RobotView> = (0..n).map(|i| self.team.fleet.view(i)).collect();
        let under_way: Vec<bool> = self.team.policies.iter().map(|p| !p.done(t)).collect();
        let team = TeamView {
            robots: &views,
            under_way: &under_way,
        };
        for (i, view) in views.iter().enumerate() {
            let mut cmd = self.team.policies[i].decide(view, &team);
            for kind in self.team.policies[i].take_events() {
                self.out
                    .events
                    .push(Event::new(t, &self.out.records[i].id, kind));
            }
            if let Some((gated, event)) = self.supervise(i, cmd, view.estimate) {
                cmd = gated;
                if let Some(action) = event {
                    let kind = EventKind::Safety { action };
                    self.out
                        .events
                        .push(Event::new(t, &self.out.records[i].id, kind));
                }
            }
            self.team
                .fleet
                .send(i, cmd)
                .map_err(|source| LoopError::Fleet {
                    robot: self.out.records[i].id.clone(),
                    source,
                })?;
        }
        Ok(())
    }

    /// The supervisor's gate for robot `i`, while its board holds a bead.
    fn supervise(
        &mut self,
        i: usize,
        cmd: robots::Twist,
        pose: Pose2,
    ) -> Option<(robots::Twist, Option<crate::events::Safety>)> {
        let table = self.spec.display?;
        let board = self.team.boards[i].as_ref().filter(|b| !b.dropped())?;
        let profile = &self.spec.scenario.robots[i].profile;
        let input = GateInput {
            pose,
            level: &table.levels[board.node().level],
            floor: &self.spec.scenario.floor,
            lin_acc: profile.lin_acc_max,
            footprint: profile.footprint_radius,
        };
        let safety = self.out.records[i].safety.as_mut()?;
        Some(safety.gate_command(cmd, &input))
    }

    /// Whether the run was interrupted; the first time, says so in a halt event.
    fn interrupted(&mut self) -> bool {
        let stop = self
            .spec
            .interrupt
            .is_some_and(|i| i.load(std::sync::atomic::Ordering::Relaxed));
        if stop
            && !self
                .out
                .events
                .iter()
                .any(|e| matches!(e.kind, EventKind::Halt { .. }))
        {
            let why = "interrupted (Ctrl-C): every robot stopped, every board switched off".into();
            let t = self.team.fleet.now();
            self.out
                .events
                .push(Event::new(t, "", EventKind::Halt { why }));
            self.show_events();
        }
        stop
    }

    /// What the fleet reported: contacts (counted by the referee), links, the watchdog,
    /// divergences; all logged as events.
    fn fleet_events(&mut self, happened: Vec<FleetEvent>) {
        let t = self.team.fleet.now();
        for e in happened {
            let (at, robot, kind) = match e {
                FleetEvent::Contact(c) => {
                    let i = self.index_of(&c.robot);
                    self.out.records[i].count_contact(&c.other, c.counted);
                    let kind = EventKind::Contact {
                        other: c.other,
                        speed: c.speed,
                        counted: c.counted,
                    };
                    (c.t, c.robot, kind)
                }
                FleetEvent::LinkDown { robot, why } => (t, robot, EventKind::LinkDown { why }),
                FleetEvent::Stopped { robot, reason } => {
                    (t, robot, EventKind::WatchdogStop { reason })
                }
                FleetEvent::Released { robot } => (t, robot, EventKind::WatchdogRelease),
                FleetEvent::Diverged {
                    robot,
                    error,
                    threshold,
                } => (t, robot, EventKind::Divergence { error, threshold }),
            };
            self.out.events.push(Event::new(at, &robot, kind));
        }
    }

    fn index_of(&self, robot: &str) -> usize {
        (0..self.len())
            .find(|&i| self.out.records[i].id == robot)
            .unwrap_or(0)
    }

    /// What each board's bead feels of the other boards over the step (simulated fields only:
    /// it needs both robots' true motion).
    fn neighbours(
        &mut self,
        t: f64,
        dt: f64,
        truths: &[Option<Truth>],
    ) -> Result<Vec<Vec<Neighbour>>, LoopError> {
        let boards = &self.team.boards;
        let t0 = t - dt;
        // Each board's pose at the step's two ends, once (every pair needs both boards').
        let poses: Vec<Option<[PoseState; 2]>> = (0..boards.len())
            .map(|i| {
                let (b, tr) = (boards[i].as_deref()?, truths[i].as_ref()?);
                Some([b.array_pose(&tr.motion, t0), b.array_pose(&tr.motion, t)])
            })
            .collect();
        let pairs = self.pairs_in_range(t0, t, truths, &poses);
        let fields = self.fields_felt(&pairs)?;
        let mut felt = vec![Vec::new(); poses.len()];
        for (i, j, scale) in pairs {
            // Both poses and the field are there for every pair in range.
            let (Some([mine0, mine1]), Some([theirs0, theirs1]), Some(field)) =
                (&poses[i], &poses[j], &fields[j])
            else {
                continue;
            };
            felt[i].push(Neighbour {
                field: field.clone(),
                start: BoardFrame::between(theirs0, mine0),
                end: BoardFrame::between(theirs1, mine1),
                scale,
            });
        }
        Ok(felt)
    }

    /// The pairs (bead's board i, board j) whose fields reach, with j's factor at i's bead at
    /// the step's ends `t0` and `t`.
    fn pairs_in_range(
        &self,
        t0: f64,
        t: f64,
        truths: &[Option<Truth>],
        poses: &[Option<[PoseState; 2]>],
    ) -> Vec<(usize, usize, [C64; 2])> {
        let n = poses.len();
        let mut pairs = Vec::new();
        for (i, j) in (0..n).flat_map(|i| (0..n).map(move |j| (i, j))) {
            let (Some(my), Some(their)) = (truths[i].as_ref(), truths[j].as_ref()) else {
                continue;
            };
            if i == j || poses[i].is_none() || poses[j].is_none() {
                continue;
            }
            let scale = neighbour_scale(self.spec, (i, my), (j, their), t0, t);
            if scale != [C64::default(); 2] {
                pairs.push((i, j, scale));
            }
        }
        pairs
    }

    /// The field of each board some bead of `pairs` feels (None for the others), in its own
    /// frame with its drive.
    fn fields_felt(
        &mut self,
        pairs: &[(usize, usize, [C64; 2])],
    ) -> Result<Vec<Option<Arc<ArrayField>>>, LoopError> {
        let boards = &self.team.boards;
        let mut fields = vec![None; boards.len()];
        for &(_, j, _) in pairs {
            if let (None, Some(o)) = (&fields[j], boards[j].as_deref()) {
                let node = o.node();
                let f = self
                    .emitters
                    .field(j, node.controller.planner(), &node.activations);
                fields[j] = Some(f.map_err(|why| LoopError::Board {
                    robot: self.out.records[j].id.clone(),
                    why,
                })?);
            }
        }
        Ok(fields)
    }

    /// Boards: each takes its level from φ at its robot's estimate and advances over the step
    /// (its pressure cap checks every frame before it leaves); a drop is an event, and so is the
    /// cap starting to scale frames.
    fn boards(
        &mut self,
        t: f64,
        dt: f64,
        views: &[RobotView],
        truths: &[Option<Truth>],
    ) -> Result<(), LoopError> {
        let Some(table) = self.spec.display else {
            return Ok(());
        };
        let neighbours = self.neighbours(t, dt, truths)?;
        let field = self.spec.field;
        for i in 0..self.len() {
            let Some(board) = self.team.boards[i].as_deref_mut() else {
                continue;
            };
            let phi = field.at(views[i].estimate.xy());
            let level = table.level_near(phi, board.node().level);
            board.command_level(level, table.levels[level].commanded);
            let target = truths[i]
                .as_ref()
                .map(|tr| table.commanded_for(field.at(tr.pose.xy())));
            let step = BoardStep {
                t0: t - dt,
                t1: t,
                motion: truths[i].as_ref().map(|tr| &tr.motion),
                target,
                neighbours: &neighbours[i],
            };
            let record = &mut self.out.records[i];
            let dropped = board.advance(&step).map_err(|why| LoopError::Board {
                robot: record.id.clone(),
                why,
            })?;
            if let Some(d) = dropped {
                if let Some(s) = record.safety.as_mut() {
                    s.flags.dropped = true;
                }
                let t_drop = d.t;
                let kind = EventKind::Drop { record: d };
                self.out.events.push(Event::new(t_drop, &record.id, kind));
            }
            let node = board.node_mut();
            node.flush();
            if let Some(why) = node.new_link_error() {
                let kind = EventKind::LinkDown { why };
                self.out.events.push(Event::new(t, &record.id, kind));
            }
            let started = node.cap_started.take();
            let (last, peak) = (node.last_pressure, node.peak_pressure);
            let capped = record
                .safety
                .as_mut()
                .and_then(|s| s.observe_cap(last, peak, started));
            if let Some(action) = capped {
                let kind = EventKind::Safety { action };
                self.out.events.push(Event::new(t, &record.id, kind));
            }
        }
        Ok(())
    }

    /// Referee: judges each robot's step (waypoints, done, distance, coverage).
    fn referee(&mut self, t: f64, views: &[RobotView], truths: &[Option<Truth>]) {
        let sc = self.spec.scenario;
        for i in 0..self.len() {
            let now = Judged::from(&views[i], truths[i].as_ref());
            let before = std::mem::replace(&mut self.judged_before[i], now.pose);
            let done = self.team.policies[i].done(t);
            self.out.coverage.visit(now.pose.xy());
            // A robot that has not moved covers the cells it has marked already.
            let xy = now.pose.xy();
            if sc.task == TaskKind::Coverage && self.covered_from[i] != Some(xy) {
                let grid = &self.spec.map.grid;
                mark_covered(grid, xy, sc.sensing_radius, &mut self.out.covered);
                self.covered_from[i] = Some(xy);
            }
            let events = self.out.records[i].judge(t, before, now, done, sc.tolerance);
            self.out.events.extend(events);
        }
    }

    /// Telemetry: one row per robot, to the observer and (if kept) the output.
    fn telemetry(&mut self, t: f64, views: &[RobotView], truths: &[Option<Truth>]) {
        if !self.spec.keep_telemetry && self.observer.is_none() {
            return;
        }
        for i in 0..self.len() {
            let row = self.row(i, t, &views[i], truths[i].as_ref());
            if let Some(o) = self.observer.as_deref_mut() {
                o.on_telemetry(&row);
                if let Some(b) = self.team.boards[i].as_deref() {
                    o.on_phases(t, &row.robot, &b.node().activations);
                }
            }
            if self.spec.keep_telemetry {
                self.out.telemetry.push(row);
            }
        }
    }

    fn row(&self, i: usize, t: f64, view: &RobotView, truth: Option<&Truth>) -> TelemetryRow {
        let Judged {
            pose,
            velocity: vel,
            ..
        } = Judged::from(view, truth);
        let d = &view.drive;
        let mut row = TelemetryRow {
            t,
            robot: self.out.records[i].id.clone(),
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            cmd_v: d.command.v,
            cmd_w: d.command.w,
            v: vel.v,
            w: vel.w,
            acc: d.acceleration.0,
            ang_acc: d.acceleration.1,
            wheel_left: d.wheels.0,
            wheel_right: d.wheels.1,
            odom_x: view.odometry.pose.x,
            odom_y: view.odometry.pose.y,
            odom_theta: view.odometry.pose.theta,
            est_x: view.estimate.x,
            est_y: view.estimate.y,
            phi: self.spec.field.at(pose.xy()),
            waypoint: self.team.policies[i].next_waypoint(),
            blocked: view.health.blocked,
            contacts: view.health.contacts,
            shadow_error: self.team.fleet.shadow_error(i),
            ..Default::default()
        };
        self.levitation_columns(i, pose, &mut row);
        row
    }

    fn levitation_columns(&self, i: usize, pose: Pose2, row: &mut TelemetryRow) {
        let (Some(table), Some(board)) = (self.spec.display, self.team.boards[i].as_deref()) else {
            return;
        };
        let s = board.state();
        let safety = self.out.records[i].safety.as_ref();
        row.bead_x = s.bead.map(|b| b[0]);
        row.bead_y = s.bead.map(|b| b[1]);
        row.bead_z = s.bead.map(|b| b[2]);
        row.bead_h = s.bead_height;
        row.target_h = Some(table.commanded_for(self.spec.field.at(pose.xy())));
        row.cmd_h = Some(s.command);
        row.level = Some(table.shown(s.level) + 1);
        row.focus_z = Some(s.focus_z);
        row.trap_h = Some(s.trap_h);
        row.margin = safety.and_then(|s| s.margin.is_finite().then_some(s.margin));
        row.pressure = safety.map(|s| s.pressure);
        row.flags = safety.map(|s| s.flags.code());
    }

    fn show_events(&mut self) {
        if let Some(o) = self.observer.as_deref_mut() {
            self.out.events[self.observed..]
                .iter()
                .for_each(|e| o.on_event(e));
        }
        self.observed = self.out.events.len();
    }
}

/// The factor board `j`'s field carries at board `i`'s bead at the step's start `t0` and end
/// `t`: the weight by the robots' distance then, the fade-in, and the clocks' phase.
fn neighbour_scale(
    spec: &RunSpec<'_>,
    (i, my): (usize, &Truth),
    (j, their): (usize, &Truth),
    t0: f64,
    t: f64,
) -> [C64; 2] {
    let range = spec.neighbour_range;
    let at = |tt: f64, d: f64| {
        let w = neighbour_weight(d, range) * fade_in(tt).0;
        let phase = clock_phase(spec, i, j, tt);
        // Clocks that agree (the usual case) turn nothing: no sin/cos, the same bits as
        // `from_polar` (cos 0 = 1, sin ±0 = ±0).
        if phase == 0.0 {
            C64::new(w, w * phase)
        } else {
            C64::from_polar(w, phase)
        }
    };
    let d0 = their.motion.start.distance_to(my.motion.start.xy());
    let d1 = their.pose.distance_to(my.pose.xy());
    [at(t0, d0), at(t, d1)]
}

/// The phase (rad) board `j`'s field has turned through against board `i`'s by `t`: their
/// carriers differ by the clocks' offsets, so their fields beat at the difference.
fn clock_phase(spec: &RunSpec<'_>, i: usize, j: usize, t: f64) -> f64 {
    let robots = &spec.scenario.robots;
    let dppm = robots[j].board_clock_ppm - robots[i].board_clock_ppm;
    -std::f64::consts::TAU * spec.carrier_hz * dppm * 1e-6 * t
}
