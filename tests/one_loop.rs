//! The one run loop needs nothing simulation-only: it runs a route on a scripted fleet that has
//! no ground truth (a unicycle integrating the commands it is sent, as a real robot's odometry
//! would report), with a board whose link records its frames, and the frames the acoustic
//! controller makes reach the link at the board's rate.

use acoustics::{AcousticController, RecordingLink};
use robots::{
    BackendError, DriveState, Fleet, FleetEvent, Health, Odometry, Pose2, RobotView, Truth, Twist,
};
use sim::board::{Board, LinkedBoard};
use sim::events::EventKind;
use sim::run_loop::{run_loop, Team};
use sim::safety_supervisor::PressureCap;
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;

/// A fleet of perfect unicycles: the pose integrates the last command exactly; no tracker, no
/// truth, no contacts. What a fleet of real robots looks like to the loop.
struct ScriptedFleet {
    ids: Vec<String>,
    dt: f64,
    t: f64,
    poses: Vec<Pose2>,
    cmds: Vec<Twist>,
    sent: usize,
}

impl ScriptedFleet {
    fn new(starts: &[(String, Pose2)], dt: f64) -> Self {
        Self {
            ids: starts.iter().map(|(id, _)| id.clone()).collect(),
            dt,
            t: 0.0,
            poses: starts.iter().map(|&(_, p)| p).collect(),
            cmds: vec![Twist::default(); starts.len()],
            sent: 0,
        }
    }
}

impl Fleet for ScriptedFleet {
    fn len(&self) -> usize {
        self.ids.len()
    }
    fn id(&self, i: usize) -> &str {
        &self.ids[i]
    }
    fn now(&self) -> f64 {
        self.t
    }
    fn step_period(&self) -> f64 {
        self.dt
    }
    fn view(&self, i: usize) -> RobotView {
        let odometry = Odometry {
            t: self.t,
            pose: self.poses[i],
            twist: self.cmds[i],
        };
        RobotView {
            t: self.t,
            estimate: self.poses[i],
            tracked: None,
            odometry,
            health: Health::default(),
            drive: DriveState {
                command: self.cmds[i],
                ..Default::default()
            },
        }
    }
    fn send(&mut self, i: usize, cmd: Twist) -> Result<(), BackendError> {
        self.cmds[i] = cmd;
        self.sent += 1;
        Ok(())
    }
    fn advance_to(&mut self, t: f64) -> Result<Vec<FleetEvent>, BackendError> {
        while self.t + 0.5 * self.dt < t {
            for (p, c) in self.poses.iter_mut().zip(&self.cmds) {
                *p = p.advanced(*c, self.dt);
            }
            self.t += self.dt;
        }
        Ok(Vec::new())
    }
    fn truth(&self, _i: usize) -> Option<Truth> {
        None
    }
}

const ROUTE: &str = r#"
name = "fake fleet"
seed = 5
duration = 40.0
[task]
kind = "route"
tolerance = 0.2
[[robots]]
id = "r1"
start = "London"
heading_deg = 90.0
route = ["Birmingham"]
"#;

#[test]
fn the_loop_runs_a_route_on_a_fleet_without_ground_truth_and_a_board_on_a_recording_link() {
    let (sc, map) = Scenario::from_str(ROUTE, "fake.toml", Path::new(".")).expect("loads");
    let lev = sc.levitation.clone().expect("levitation is on by default");
    let starts: Vec<(String, Pose2)> = sc.robots.iter().map(|r| (r.id.clone(), r.start)).collect();
    let twin = Twin::new(sc, &map).expect("plans");
    let spec = twin.run_spec(RunOptions { telemetry: true });
    let table = spec.display.expect("levels");
    let level = table.level_of(spec.field.at(starts[0].1.xy()));
    let controller =
        AcousticController::new(lev.board.clone(), lev.model, lev.particle, lev.controller)
            .expect("controller");
    let rate = controller.update_rate();
    let link = RecordingLink::default();
    let cap = PressureCap::new(&twin.scenario().supervisor, &lev.board, &lev.model).expect("cap");
    let mut board = LinkedBoard::new(
        controller,
        Box::new(link.clone()),
        cap,
        (level, table.levels[level].commanded),
        lev.mount_height,
    )
    .expect("board");
    let mut fleet = ScriptedFleet::new(&starts, 0.01);
    let mut team = Team {
        fleet: &mut fleet,
        boards: vec![Some(&mut board as &mut dyn Board)],
        policies: twin.policies(),
    };
    let out = run_loop(&spec, &mut team, None, |_, _| {}).expect("the loop runs");
    drop(team);

    // The referee judged from the robot's own estimate: it reached Birmingham and stopped.
    let rec = &out.records[0];
    assert!(
        rec.waypoints.iter().all(|w| w.reached),
        "{:?}",
        rec.waypoints
    );
    assert!(rec.finish.is_some(), "finished");
    assert!(out
        .events
        .iter()
        .any(|e| matches!(&e.kind, EventKind::Waypoint { name, .. } if name == "Birmingham")));
    assert!(fleet.sent >= 10, "commands were sent: {}", fleet.sent);
    // Telemetry comes from the fleet's view: the estimate, no bead (the board simulates none).
    let last = out.telemetry.last().expect("rows");
    assert_eq!((last.x, last.y), (last.est_x, last.est_y));
    assert!(last.bead_h.is_none() && last.level.is_some());

    // Every update went out as a frame, one per period of the controller's rate.
    let recorded = link.recorded();
    assert!(
        recorded.switched_off,
        "the loop switches the board off when it ends"
    );
    let frames = &recorded.frames;
    let expected = (out.sim_time * rate).floor() as usize;
    assert!(
        frames.len().abs_diff(expected) <= 1,
        "{} frames for {:.2} s at {rate} Hz",
        frames.len(),
        out.sim_time
    );
    let period = 1.0 / rate;
    for w in frames.windows(2) {
        assert!(
            ((w[1].0 - w[0].0) - period).abs() < 1e-9,
            "{} → {}",
            w[0].0,
            w[1].0
        );
    }
    let n = lev.board.len();
    assert!(
        frames.iter().all(|(_, f)| f.len() == 2 * n && f[0] >= 128),
        "AcoustoBots frames"
    );
    assert_eq!(board.node.frames_sent as usize, frames.len());
    // A board off the simulator has the pressure cap too: nothing it sent was above the limit.
    let limit = twin.scenario().supervisor.pressure_limit;
    assert!(
        board.node.peak_pressure <= limit,
        "{}",
        board.node.peak_pressure
    );
    assert!(
        board.node.peak_pressure > 0.5 * limit,
        "the cap saw real frames"
    );
    // The display changed levels on the way, and the frames followed the focus.
    let distinct = frames
        .iter()
        .map(|(_, f)| f)
        .collect::<std::collections::HashSet<_>>();
    assert!(distinct.len() > 10, "{} distinct frames", distinct.len());
}

/// Ctrl-C reaches the loop as a flag: the run ends after the step under way with a halt event,
/// what ran so far kept, the fleet stopped.
#[test]
fn an_interrupt_ends_the_run_after_its_step_with_a_halt_event() {
    let (sc, map) = Scenario::from_str(ROUTE, "fake.toml", Path::new(".")).expect("loads");
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let twin = Twin::new(sc, &map).expect("plans").with_interrupt(flag);
    let out = twin
        .run(1, RunOptions { telemetry: true }, |_, _| {})
        .expect("runs");
    assert_eq!(out.summary.steps, 1, "one step, then the interrupt is seen");
    assert!(!out.summary.success);
    let halts: Vec<_> = out
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::Halt { .. }))
        .collect();
    assert_eq!(halts.len(), 1, "{:?}", out.events);
    assert!(halts[0].kind.to_string().contains("Ctrl-C"));
    assert_eq!(out.telemetry.len(), 1, "the step that ran is kept");
}

/// A scenario of real robots on a twin that was given no way to reach them (a build without
/// ROS 2) is refused with the command that builds one that can.
#[test]
fn real_robots_without_a_connector_say_how_to_build_one() {
    let real = ROUTE.replace("[[robots]]\n", "[[robots]]\nbackend = \"ros2\"\n");
    assert_ne!(real, ROUTE);
    let (sc, map) = Scenario::from_str(&real, "lab.toml", Path::new(".")).expect("loads");
    assert!(sc.is_real());
    let twin = Twin::new(sc, &map).expect("plans");
    let err = twin
        .run(1, RunOptions::default(), |_, _| {})
        .err()
        .expect("refused");
    let msg = err.to_string();
    assert!(
        msg.starts_with("lab.toml:") && msg.contains("--features ros2"),
        "{msg}"
    );
}
