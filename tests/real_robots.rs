//! Real robots against independent peers on loopback, in wall-clock time: a TurtleBot3 emulator
//! written with Cyclone DDS in Python (tests/reference/tb3_emulator.py; PyPI `cyclonedds`, in the
//! repository's .venv) on the ROS 2 topic and type names, a UDP listener standing in for the
//! board, and a recorded PhaseSpace stream. The shipped lab scenario drives the emulated robot
//! over both cities; the watchdog, Ctrl-C and shadow mode are checked at the robot's end.
//! Needs the `ros2` feature: `cargo test --features sim/ros2 --test real_robots`.

mod common;

use common::{reader_venv, workspace, TempDir};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const LAB: &str = "scenarios/lab/london-liverpool-edinburgh-ros2.toml";
/// Cyclone DDS on loopback only, finding its peers by unicast (this host's lo has no multicast).
const CYCLONE_LO: &str = r#"<General><Interfaces><NetworkInterface name="lo" multicast="false"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers></Discovery>"#;

/// One test at a time: they run in wall-clock time on two cores, and share loopback.
static SERIAL: Mutex<()> = Mutex::new(());

fn wall() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Where the route's robot starts (London, facing north), from the simulated scenario.
fn london() -> [f64; 2] {
    let o = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .current_dir(workspace())
        .args([
            "run",
            "scenarios/london-liverpool-edinburgh.toml",
            "--json",
            "-q",
        ])
        .output()
        .expect("run the simulated route");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("summary JSON");
    let s = &v["robots"][0]["start"];
    [s[0].as_f64().unwrap(), s[1].as_f64().unwrap()]
}

/// The emulator process, killed when dropped; its log of commands received.
struct Emulator {
    child: Child,
    log: PathBuf,
}

impl Emulator {
    fn start(dir: &Path, domain: u16, start: [f64; 2], extra: &[&str]) -> Self {
        let log = dir.join("emulator.jsonl");
        let script = workspace().join("tests/reference/tb3_emulator.py");
        let robot = format!("tb3_1:{},{},90", start[0], start[1]);
        let child = Command::new(reader_venv().join("bin/python"))
            .arg(&script)
            .args(["--domain", &domain.to_string(), "--robot", &robot])
            .args(["--log", log.to_str().unwrap(), "--duration", "90"])
            .args(extra)
            .env("CYCLONEDDS_URI", CYCLONE_LO)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the emulator");
        // Its participant up before the run looks for it.
        std::thread::sleep(Duration::from_millis(1500));
        Self { child, log }
    }

    /// (wall time, v, w) of every command received, and when it stopped publishing poses.
    fn commands(&self) -> (Vec<(f64, f64, f64)>, Option<f64>) {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let mut cmds = Vec::new();
        let mut stopped = None;
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line).expect("emulator log line");
            let t = v["t"].as_f64().unwrap();
            if v.get("poses_stopped").is_some() {
                stopped = Some(t);
            } else {
                cmds.push((t, v["v"].as_f64().unwrap(), v["w"].as_f64().unwrap()));
            }
        }
        (cmds, stopped)
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Frames a board would have received: (wall time, bytes).
struct BoardListener {
    port: u16,
    frames: Arc<Mutex<Vec<(f64, Vec<u8>)>>>,
}

impl BoardListener {
    fn start() -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let port = socket.local_addr().unwrap().port();
        let frames: Arc<Mutex<Vec<(f64, Vec<u8>)>>> = Default::default();
        let keep = frames.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            let until = Instant::now() + Duration::from_secs(120);
            while Instant::now() < until {
                if let Ok(n) = socket.recv(&mut buf) {
                    keep.lock().unwrap().push((wall(), buf[..n].to_vec()));
                }
            }
        });
        Self { port, frames }
    }

    fn address_flag(&self) -> String {
        format!("robots.0.board_address=\"127.0.0.1:{}\"", self.port)
    }

    fn frames(&self) -> Vec<(f64, Vec<u8>)> {
        self.frames.lock().unwrap().clone()
    }
}

/// The board's 128-byte frame, decoded as the firmware does: the start flag on byte 0, 64 phase
/// levels (0–127) and 64 amplitude levels (0–64).
fn decode(frame: &[u8]) -> (Vec<u8>, Vec<u8>) {
    assert_eq!(frame.len(), 128, "an AcoustoBots frame is 128 bytes");
    assert!(frame[0] >= 128, "byte 0 carries the start-of-frame flag");
    let mut phases = frame[..64].to_vec();
    phases[0] -= 128;
    assert!(phases.iter().all(|&p| p < 128), "phase levels are 0–127");
    let amps = frame[64..].to_vec();
    assert!(amps.iter().all(|&a| a <= 64), "amplitude levels are 0–64");
    (phases, amps)
}

fn acoustobots(domain: u16, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_acoustobots"));
    c.current_dir(workspace())
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string());
    c
}

/// `acoustobots run` of the lab scenario with a JSON summary and its files in `out`.
fn run_json(domain: u16, out: &Path) -> Command {
    let mut c = acoustobots(domain, &["run", LAB, "--json", "-q", "--out"]);
    c.arg(out);
    c
}

/// The standard output of a command that must have succeeded (its output in the message if not).
fn succeeded(o: &Output) -> String {
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

fn summary(out: &Output) -> serde_json::Value {
    serde_json::from_str(&succeeded(out)).expect("summary JSON")
}

/// The shipped lab scenario against the emulator: both cities in wall-clock time, the board fed
/// decodable frames no faster than its rate and left off, and the shadow twin (on, with no bias)
/// staying with reality.
fn route_against_emulator(domain: u16, stamped: bool) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realroute");
    let start = london();
    let extra: &[&str] = if stamped { &["--stamped"] } else { &[] };
    let emu = Emulator::start(dir.path(), domain, start, extra);
    let board = BoardListener::start();
    let out_dir = dir.path().join("out");
    let distro = if stamped {
        "ros2.distro=\"jazzy\""
    } else {
        "ros2.distro=\"humble\""
    };
    let began = Instant::now();
    let o = run_json(domain, &out_dir)
        .args([
            "--set",
            &board.address_flag(),
            "--set",
            distro,
            "--set",
            "shadow.enabled=true",
        ])
        .output()
        .unwrap();
    let took = began.elapsed().as_secs_f64();
    let s = summary(&o);
    let robot = &s["robots"][0];
    assert_eq!(s["success"], true, "{s}");
    let reached: Vec<&str> = robot["waypoints"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|w| w["reached"] == true)
        .map(|w| w["name"].as_str().unwrap())
        .collect();
    assert_eq!(reached, ["Liverpool", "Edinburgh"]);
    // Wall-clock time: the run took about as long as the robot drove.
    let sim_time = s["sim_time"].as_f64().unwrap();
    assert!(
        took >= sim_time,
        "{sim_time} s driven in {took} s of wall time"
    );
    assert!(
        (s["real_time_factor"].as_f64().unwrap() - 1.0).abs() < 0.05,
        "{s}"
    );
    // The robot really moved: the emulator received the route's commands.
    let (cmds, _) = emu.commands();
    assert!(
        cmds.iter().any(|c| c.1 > 0.1),
        "no driving command reached the emulator"
    );
    assert_eq!(
        cmds.last().map(|c| (c.1, c.2)),
        Some((0.0, 0.0)),
        "the robot is left stopped"
    );
    // The board: frames it can decode, no faster than 1300 per second, switched off at the end.
    let frames = board.frames();
    assert!(frames.len() > 100, "{} frames", frames.len());
    for (_, f) in &frames {
        decode(f);
    }
    let (_, last) = frames.last().unwrap();
    assert!(
        decode(last).1.iter().all(|&a| a == 0),
        "the last frame switches the board off"
    );
    let on: Vec<f64> = frames
        .iter()
        .filter(|(_, f)| decode(f).1.iter().any(|&a| a > 0))
        .map(|(t, _)| *t)
        .collect();
    assert!(on.len() > 100, "frames with the trap on");
    // Paced: the newest frame of each base step (100 Hz, under the board's 1300/s), no more.
    let steps = s["steps"].as_u64().unwrap() as usize;
    let span = on.last().unwrap() - on.first().unwrap();
    assert!(
        on.len() <= steps + 1 && on.len() as f64 >= 0.95 * steps as f64,
        "{} frames with the trap on for {steps} steps",
        on.len()
    );
    assert!(
        (on.len() - 1) as f64 <= span * 1300.0 + 1.0,
        "{} frames in {span} s",
        on.len()
    );
    // Shadow: the twin stays with an unbiased robot.
    let shadow = &s["lab"]["shadow"][0];
    assert_eq!(shadow["divergences"], 0, "{shadow}");
    assert!(shadow["max_error"].as_f64().unwrap() < 0.03, "{shadow}");
    let telemetry = std::fs::read_to_string(out_dir.join("telemetry.csv")).unwrap();
    assert!(telemetry.lines().next().unwrap().ends_with("shadow_error"));
}

#[test]
fn the_route_reaches_both_cities_over_ros2_with_twist() {
    route_against_emulator(31, false);
}

#[test]
fn the_route_reaches_both_cities_over_ros2_with_twist_stamped() {
    route_against_emulator(32, true);
}

#[test]
fn the_watchdog_stops_the_robot_within_a_control_period_of_stale_poses() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realwatchdog");
    let emu = Emulator::start(dir.path(), 34, london(), &["--stop-poses-after", "1.5"]);
    let o = acoustobots(
        34,
        &[
            "run",
            LAB,
            "--json",
            "-q",
            "--set",
            "duration=4",
            "--set",
            "levitation.enabled=false",
        ],
    )
    .output()
    .unwrap();
    let s = summary(&o);
    assert_eq!(s["lab"]["watchdog_stops"], 1, "{s}");
    let (cmds, stopped) = emu.commands();
    let stopped = stopped.expect("the emulator stopped its poses");
    let moving_before = cmds.iter().any(|c| c.0 < stopped && c.1 > 0.05);
    assert!(
        moving_before,
        "the robot was driving when its poses stopped"
    );
    // Stale 200 ms after the last pose; zero within one base period (10 ms) of that, plus the
    // emulator's own 10 ms loop and loopback latency.
    let first_zero = cmds
        .iter()
        .find(|c| c.0 > stopped && c.1 == 0.0 && c.2 == 0.0)
        .expect("a zero command after the poses stopped")
        .0;
    let late = first_zero - stopped;
    eprintln!(
        "watchdog: zero velocity at the robot {:.0} ms after its last pose",
        late * 1e3
    );
    assert!(
        late <= 0.2 + 0.01 + 0.04,
        "zero velocity {late:.3} s after the last pose"
    );
    assert!(
        late >= 0.15,
        "stopped {late:.3} s after the last pose: before they were stale"
    );
    assert!(
        cmds.iter()
            .filter(|c| c.0 >= first_zero)
            .all(|c| c.1 == 0.0 && c.2 == 0.0),
        "nothing but zero after the watchdog tripped"
    );
}

#[test]
fn ctrl_c_stops_the_robot_and_switches_the_board_off() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realsigint");
    let emu = Emulator::start(dir.path(), 35, london(), &[]);
    let board = BoardListener::start();
    let out_dir = dir.path().join("out");
    let mut child = acoustobots(35, &["run", LAB, "-q", "--out", out_dir.to_str().unwrap()])
        .args(["--set", &board.address_flag()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the robot is driving, then interrupt the process as a terminal would.
    let until = Instant::now() + Duration::from_secs(20);
    while !emu.commands().0.iter().any(|c| c.1 > 0.1) {
        assert!(Instant::now() < until, "the robot never started driving");
        std::thread::sleep(Duration::from_millis(50));
    }
    let sent = wall();
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    eprintln!(
        "Ctrl-C: the process exited {:.0} ms after SIGINT",
        (wall() - sent) * 1e3
    );
    assert_eq!(status.code(), Some(130), "exit status after Ctrl-C");
    std::thread::sleep(Duration::from_millis(300));
    let (cmds, _) = emu.commands();
    let last = cmds.last().unwrap();
    assert!(
        last.0 > sent && (last.1, last.2) == (0.0, 0.0),
        "the last command, after Ctrl-C, is zero: {last:?}"
    );
    let frames = board.frames();
    let (t, f) = frames.last().unwrap();
    assert!(
        *t > sent && decode(f).1.iter().all(|&a| a == 0),
        "the board is switched off after Ctrl-C"
    );
    // Nothing lost: the files of the run so far, the halt said.
    let events = std::fs::read_to_string(out_dir.join("events.csv")).unwrap();
    assert!(events.contains("halt"), "{events}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert!(summary["lab"]["halted"]
        .as_str()
        .unwrap()
        .contains("Ctrl-C"));
}

#[test]
fn shadow_mode_reports_where_a_biased_robot_parts_from_the_twin() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realshadow");
    let _emu = Emulator::start(dir.path(), 36, london(), &["--bias", "1.3"]);
    let out_dir = dir.path().join("out");
    let rrd = out_dir.join("run.rrd");
    let o = run_json(36, &out_dir)
        .args(["--rrd", rrd.to_str().unwrap()])
        .args([
            "--set",
            "shadow.enabled=true",
            "--set",
            "levitation.enabled=false",
        ])
        .output()
        .unwrap();
    let s = summary(&o);
    let shadow = &s["lab"]["shadow"][0];
    assert!(shadow["divergences"].as_u64().unwrap() >= 1, "{shadow}");
    assert!(shadow["max_error"].as_f64().unwrap() > 0.05, "{shadow}");
    let events = std::fs::read_to_string(out_dir.join("events.csv")).unwrap();
    assert!(events.contains("divergence"), "{events}");
    // Rerun has the error as a series, read back by the official reader.
    let read = Command::new(reader_venv().join("bin/python"))
        .args(["-c", SHADOW_SERIES])
        .arg(&rrd)
        .output()
        .unwrap();
    let text = succeeded(&read);
    let rows: usize = text.trim().parse().unwrap();
    assert!(rows > 10, "{rows} shadow_error samples in the recording");
}

/// Counts the rows of series/shadow_error/tb3_1 in a recording.
const SHADOW_SERIES: &str = r#"
import sys
import rerun.experimental as rrx
n = sum(c.num_rows for c in rrx.RrdReader(sys.argv[1]).stream().to_chunks()
        if c.entity_path == "/series/shadow_error/tb3_1" and not c.is_static)
print(n)
"#;

/// A recorded PhaseSpace stream (millimetres, Y up, a −70° heading offset) drives the run's
/// poses; the emulator sends odometry only. Low-confidence samples, placed far away, must never
/// show up in the estimate.
#[test]
fn a_recorded_phasespace_stream_drives_the_poses() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realphasespace");
    let start = london();
    let _emu = Emulator::start(dir.path(), 33, start, &["--no-pose"]);
    // The robot "seen" at London, then moving north, for 6 s at 100 Hz; the tracker's
    // x is east (mm), z is south (mm), yaw about Y is heading − offset.
    let offset = -70f64;
    let mut rec = String::new();
    for k in 0..600 {
        let t = k as f64 * 0.01;
        // Still at its start for 2 s (where `check` sees it), then north at 0.2 m/s.
        let (x, y) = (start[0], start[1] + 0.2 * (t - 2.0).max(0.0));
        let yaw = (90.0 - offset).to_radians() / 2.0;
        let (cond, x) = if k % 10 == 5 {
            (0.4, x + 1.0)
        } else {
            (0.95, x)
        };
        rec.push_str(&format!(
            "{{\"t\":{t},\"rigids\":[{{\"id\":7,\"x\":{},\"y\":300.0,\"z\":{},\"qx\":0,\"qy\":{},\"qz\":0,\"qw\":{},\"cond\":{cond}}}]}}\n",
            x * 1e3,
            -y * 1e3,
            yaw.sin(),
            yaw.cos()
        ));
    }
    let file = dir.path().join("phasespace.jsonl");
    std::fs::write(&file, rec).unwrap();
    let out_dir = dir.path().join("out");
    let tracked = [
        "--set".to_string(),
        "robots.0.pose_source=\"phasespace\"".into(),
        "--set".into(),
        "robots.0.rigid_id=7".into(),
        "--set".into(),
        format!("robots.0.heading_offset_deg={offset}"),
        "--set".into(),
        format!("phasespace.file=\"{}\"", file.display()),
        "--set".into(),
        "levitation.enabled=false".into(),
    ];
    // `check` sees the rigid body in the stream, with its confidence.
    let checked = acoustobots(33, &["check", LAB, "--wait", "1"])
        .args(&tracked)
        .output()
        .unwrap();
    let text = succeeded(&checked);
    assert!(text.contains("ok  tracker  rigid body 7 tracked"), "{text}");
    assert!(text.contains("above confidence 0.8"), "{text}");
    let o = run_json(33, &out_dir)
        .args(&tracked)
        .args(["--set", "duration=4"])
        .output()
        .unwrap();
    summary(&o);
    let rows = std::fs::read_to_string(out_dir.join("telemetry.csv")).unwrap();
    let mut lines = rows.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (ex, ey, th) = (col("est_x"), col("est_y"), col("theta"));
    let mut ys = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let (x, y, theta): (f64, f64, f64) = (
            f[ex].parse().unwrap(),
            f[ey].parse().unwrap(),
            f[th].parse().unwrap(),
        );
        assert!(
            (x - start[0]).abs() < 1e-6,
            "est_x {x}: the recording's line, never a low-confidence sample"
        );
        assert!(
            (theta - std::f64::consts::FRAC_PI_2).abs() < 1e-6,
            "heading {theta} with the offset applied"
        );
        ys.push(y);
    }
    assert!(
        ys.windows(2).all(|w| w[1] >= w[0] - 1e-9),
        "the estimate follows the recording forward"
    );
    let moved = ys.last().unwrap() - ys.first().unwrap();
    assert!(
        moved > 0.3,
        "the poses moved {moved} m over the run, as recorded"
    );
}

/// `check` against the emulator: a robot that takes TwistStamped while the scenario would send
/// Twist is named with the setting to change; set right, every link passes, without driving.
#[test]
fn check_names_a_cmd_vel_type_mismatch_and_passes_when_the_links_are_right() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new("realcheck");
    let emu = Emulator::start(dir.path(), 37, london(), &["--stamped"]);
    let board = BoardListener::start();
    let check = |extra: &[&str]| {
        acoustobots(
            37,
            &["check", LAB, "--wait", "2", "--set", &board.address_flag()],
        )
        .args(extra)
        .output()
        .unwrap()
    };
    let wrong = check(&[]);
    let text = String::from_utf8_lossy(&wrong.stdout);
    assert_eq!(wrong.status.code(), Some(2), "{text}");
    assert!(
        text.contains("BAD cmd_vel") && text.contains("geometry_msgs/msg/TwistStamped"),
        "{text}"
    );
    assert!(
        text.contains("distro = \"jazzy\""),
        "the fix is named: {text}"
    );
    assert!(
        text.contains("ok  pose") && text.contains("ok  odom") && text.contains("ok  board"),
        "{text}"
    );
    assert!(
        text.contains("ok  start") && text.contains("at London"),
        "the robot stands at its start: {text}"
    );
    let right = check(&["--set", "ros2.distro=\"jazzy\""]);
    let text = succeeded(&right);
    assert!(!text.contains("BAD"), "{text}");
    // Checking drives nothing; the board got only off frames.
    assert!(emu.commands().0.is_empty(), "check sent commands");
    assert!(board
        .frames()
        .iter()
        .all(|(_, f)| decode(f).1.iter().all(|&a| a == 0)));
}
