//! `acoustobots check`: the links of a scenario's real robots, checked without driving them —
//! topics matched with the right types, poses and odometry arriving and fresh, the tracker's
//! rigid bodies seen, the boards reachable — told in words a lab user can act on.

use crate::scenario::lab::PoseSpec;
use crate::scenario::{RobotSpec, Scenario};
use anyhow::Result;
use robots::backend::wrap_angle;
use robots::phasespace::PhaseSpaceFeed;
use robots::{Pose2, PoseFeed};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scenario file (TOML) with real robots (`backend = "ros2"`) or board addresses
    pub file: PathBuf,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Listen this long (s) before judging (DDS discovery takes a moment)
    #[arg(long, default_value_t = 3.0, value_parser = super::number_in(0.5, 600.0, "s"))]
    pub wait: f64,
}

/// One thing checked.
pub struct Finding {
    pub robot: String,
    pub what: &'static str,
    pub ok: bool,
    pub text: String,
}

impl Finding {
    fn new(robot: &str, what: &'static str, ok: bool, text: String) -> Self {
        Self {
            robot: robot.into(),
            what,
            ok,
            text,
        }
    }
}

pub fn run(args: &CheckArgs) -> Result<()> {
    let (sc, _) = Scenario::load_with(&args.file, &args.set.set)?;
    let boards = sc.robots.iter().any(|r| r.link.board.is_some());
    if !sc.is_real() && !boards {
        println!(
            "{}: every robot is simulated and no board address is named: nothing to check",
            sc.file
        );
        return Ok(());
    }
    let wait = Duration::from_secs_f64(args.wait);
    let began = std::time::Instant::now();
    let feed = phasespace_feed(&sc)?;
    let (mut findings, mut poses) = ros_findings(&sc, wait)?;
    if let Some(feed) = &feed {
        // The tracker gets the whole wait, whether or not ROS 2 listened meanwhile.
        std::thread::sleep(wait.saturating_sub(began.elapsed()));
        findings.extend(phasespace_findings(&sc, feed, args.wait));
        for (r, pose) in sc.robots.iter().zip(poses.iter_mut()) {
            if let PoseSpec::PhaseSpace {
                rigid_id,
                heading_offset,
            } = r.link.poses
            {
                *pose = feed.rigid(rigid_id, heading_offset).take().map(|(p, _)| p);
            }
        }
    }
    findings.extend(
        sc.robots
            .iter()
            .zip(&poses)
            .filter_map(|(r, p)| Some(placement(r, (*p)?))),
    );
    findings.extend(board_findings(&sc));
    print_findings(&sc, &findings);
    let bad = findings.iter().filter(|f| !f.ok).count();
    anyhow::ensure!(
        bad == 0,
        "{bad} problem(s) found: fix them before `acoustobots run {}`",
        sc.file
    );
    Ok(())
}

fn print_findings(sc: &Scenario, findings: &[Finding]) {
    println!("{}: {} robot(s)", sc.file, sc.robots.len());
    let mut robot = None;
    for f in findings {
        if robot != Some(&f.robot) {
            println!(
                "{}",
                if f.robot.is_empty() {
                    "the run"
                } else {
                    &f.robot
                }
            );
            robot = Some(&f.robot);
        }
        let mark = if f.ok { "ok " } else { "BAD" };
        println!("  {mark} {:<8} {}", f.what, f.text);
    }
}

/// Whether a robot stands where the scenario starts it: its odometry is anchored there.
pub fn placement(r: &RobotSpec, pose: Pose2) -> Finding {
    let s = r.start;
    let d = pose.distance_to(s.xy());
    let turn = wrap_angle(pose.theta - s.theta).to_degrees();
    let name = r.start_name.as_deref().unwrap_or("its start_pose");
    let here = format!(
        "at ({:.2}, {:.2}) facing {:.0}°",
        pose.x,
        pose.y,
        pose.theta.to_degrees()
    );
    if d <= PLACED_WITHIN && turn.abs() <= PLACED_TURN {
        let text = format!("{here}: at {name}, {:.0} mm and {turn:.0}° off", d * 1e3);
        return Finding::new(&r.id, "start", true, text);
    }
    let off_floor = !((0.0..=FLOOR[0]).contains(&pose.x) && (0.0..=FLOOR[1]).contains(&pose.y));
    let frame = if off_floor {
        " (that is off the 4 m × 3 m floor: is the tracker's frame the floor's? see [phasespace] origin)"
    } else {
        ""
    };
    let text = format!(
        "{here}, {d:.2} m and {turn:.0}° from {name} ({:.2}, {:.2}) facing {:.0}°{frame}: its odometry is anchored at the start, so put it there, or set start_pose = [{:.2}, {:.2}, {:.0}]",
        s.x,
        s.y,
        s.theta.to_degrees(),
        pose.x,
        pose.y,
        pose.theta.to_degrees()
    );
    Finding::new(&r.id, "start", false, text)
}

/// A robot within this of its start (m, degrees) stands there.
const PLACED_WITHIN: f64 = 0.05;
const PLACED_TURN: f64 = 10.0;
/// The floor (m).
const FLOOR: [f64; 2] = [4.0, 3.0];

fn phasespace_feed(sc: &Scenario) -> Result<Option<PhaseSpaceFeed>> {
    let tracked = sc
        .robots
        .iter()
        .any(|r| matches!(r.link.poses, PoseSpec::PhaseSpace { .. }));
    if !tracked {
        return Ok(None);
    }
    Ok(Some(PhaseSpaceFeed::start(
        &sc.lab.phasespace,
        std::path::Path::new(""),
    )?))
}

fn phasespace_findings(sc: &Scenario, feed: &PhaseSpaceFeed, wait: f64) -> Vec<Finding> {
    let (records, junk) = feed.counts();
    let seen = feed.seen();
    let ps = &sc.lab.phasespace;
    let source = ps
        .file
        .as_ref()
        .map_or_else(|| format!("UDP {}", ps.listen), |f| f.display().to_string());
    let mut out = Vec::new();
    if junk > 0 {
        out.push(Finding::new(
            "",
            "tracker",
            false,
            format!("{junk} datagram(s) on {source} were not PhaseSpace JSON records"),
        ));
    }
    for r in &sc.robots {
        let PoseSpec::PhaseSpace { rigid_id, .. } = r.link.poses else {
            continue;
        };
        let f = match seen.iter().find(|s| s.id == rigid_id) {
            Some(s) if s.confident > 0 => Finding::new(&r.id, "tracker", true, format!("rigid body {rigid_id} tracked: {} of {} samples in {wait} s from {source} above confidence {}", s.confident, s.samples, ps.min_cond)),
            Some(s) => Finding::new(&r.id, "tracker", false, format!("rigid body {rigid_id} is seen ({} samples), never with confidence above {} (last {:.2}): its poses are dropped; check its markers are in the cameras' view", s.samples, ps.min_cond, s.last_cond)),
            None if records == 0 => Finding::new(&r.id, "tracker", false, format!("no PhaseSpace record arrived on {source} in {wait} s: is the bridge running and sending to this address?")),
            None => Finding::new(&r.id, "tracker", false, format!("records arrive, but none has rigid body {rigid_id} (seen: {:?}): check `rigid_id`", seen.iter().map(|s| s.id).collect::<Vec<_>>())),
        };
        out.push(f);
    }
    out
}

fn board_findings(sc: &Scenario) -> Vec<Finding> {
    let Some(lev) = sc.levitation.as_ref() else {
        return Vec::new();
    };
    let rate = lev.board.max_update_rate_hz.unwrap_or(1300.0);
    sc.robots
        .iter()
        .filter_map(|r| Some((r, r.link.board?)))
        .map(|(r, addr)| {
            let probe = acoustics::off_frame(&lev.board)
                .map_err(|e| e.to_string())
                .and_then(|off| acoustics::UdpLink::new(addr, rate, off).map_err(|e| e.to_string()))
                .and_then(|mut l| l.probe(Duration::from_millis(300)).map_err(|e| e.to_string()));
            match probe {
                Ok(true) => Finding::new(&r.id, "board", true, format!("{addr}: reachable (an off frame was sent and not refused)")),
                Ok(false) => Finding::new(&r.id, "board", false, format!("{addr}: the port refused the frame: is the board powered and its firmware listening on this port?")),
                Err(e) => Finding::new(&r.id, "board", false, format!("{addr}: {e}")),
            }
        })
        .collect()
}

/// What ROS 2 says of each robot, and each robot's newest pose from its pose topic.
type RosHeard = (Vec<Finding>, Vec<Option<Pose2>>);

#[cfg(not(feature = "ros2"))]
fn ros_findings(sc: &Scenario, _wait: Duration) -> Result<RosHeard> {
    let poses = vec![None; sc.robots.len()];
    let findings = if sc.is_real() {
        vec![Finding::new("", "ros2", false, "this acoustobots was built without ROS 2: build it with `cargo build --release -p sim --features ros2`".into())]
    } else {
        Vec::new()
    };
    Ok((findings, poses))
}

#[cfg(feature = "ros2")]
fn ros_findings(sc: &Scenario, wait: Duration) -> Result<RosHeard> {
    ros::findings(sc, wait)
}

#[cfg(feature = "ros2")]
mod ros {
    use super::{Finding, RosHeard};
    use crate::scenario::lab::PoseSpec;
    use crate::scenario::Scenario;
    use anyhow::Result;
    use robots::ros2_config::Reliability;
    use robots::RobotLink;
    use ros2_backend::{topic_name, Endpoint, Ros2Link, Session};
    use std::time::{Duration, Instant};

    /// When each robot's pose and odometry last arrived, listening for `wait`.
    struct Heard {
        pose: Option<Instant>,
        odom: Option<Instant>,
        last: Option<robots::Pose2>,
    }

    pub fn findings(sc: &Scenario, wait: Duration) -> Result<RosHeard> {
        if !sc.is_real() {
            return Ok((Vec::new(), vec![None; sc.robots.len()]));
        }
        let cfg = &sc.lab.ros2;
        let mut session = Session::open(cfg)?;
        let mut links: Vec<Ros2Link> = sc
            .robots
            .iter()
            .map(|r| session.link(&r.link.namespace, r.link.poses == PoseSpec::Topic))
            .collect::<Result<_, _>>()?;
        let mut heard: Vec<Heard> = links
            .iter()
            .map(|_| Heard {
                pose: None,
                odom: None,
                last: None,
            })
            .collect();
        let start = Instant::now();
        while start.elapsed() < wait {
            for (l, h) in links.iter_mut().zip(&mut heard) {
                let got = l.take();
                let now = Instant::now();
                h.pose = got.pose.map(|_| now).or(h.pose);
                h.last = got.pose.or(h.last);
                h.odom = got.odometry.map(|_| now).or(h.odom);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let graph = session.graph();
        let networks: Vec<String> = cfg.networks.iter().map(|n| n.to_string()).collect();
        let mut out = vec![Finding::new(
            "",
            "ros2",
            !graph.is_empty(),
            if graph.is_empty() {
                format!("no other DDS participant answered on domain {} over {} in {:.0} s: is the robot on this domain (ROS_DOMAIN_ID) and network ([ros2] networks)?", session.domain(), networks.join(", "), wait.as_secs_f64())
            } else {
                format!(
                    "domain {}, {} endpoint(s) discovered over {}",
                    session.domain(),
                    graph.len(),
                    networks.join(", ")
                )
            },
        )];
        let secs = wait.as_secs_f64();
        for ((r, l), h) in sc.robots.iter().zip(&links).zip(&heard) {
            let ns = &r.link.namespace;
            out.push(cmd_vel(&r.id, &graph, &topic_name(ns, "cmd_vel"), cfg));
            let wd = &sc.lab.watchdog;
            let mut streams = vec![Stream {
                what: "odom",
                topic: topic_name(ns, "odom"),
                want: "nav_msgs/msg/Odometry",
                ours: cfg.qos.odom.reliability,
                count: l.received.1,
                age: h.odom.map(|t| t.elapsed().as_secs_f64()),
                fresh: wd.link_timeout,
            }];
            if r.link.poses == PoseSpec::Topic {
                streams.insert(
                    0,
                    Stream {
                        what: "pose",
                        topic: topic_name(ns, "pose"),
                        want: "geometry_msgs/msg/PoseStamped",
                        ours: cfg.qos.pose.reliability,
                        count: l.received.0,
                        age: h.pose.map(|t| t.elapsed().as_secs_f64()),
                        fresh: wd.pose_timeout,
                    },
                );
            }
            out.extend(streams.iter().map(|st| arriving(&r.id, &graph, st, secs)));
        }
        Ok((out, heard.iter().map(|h| h.last).collect()))
    }

    fn on<'g>(graph: &'g [Endpoint], topic: &str, writer: bool) -> Vec<&'g Endpoint> {
        graph
            .iter()
            .filter(|e| e.topic == topic && e.writer == writer)
            .collect()
    }

    fn cmd_vel(
        robot: &str,
        graph: &[Endpoint],
        topic: &str,
        cfg: &robots::ros2_config::Ros2Config,
    ) -> Finding {
        let want = cfg.cmd_vel_type().ros_name();
        let readers = on(graph, topic, false);
        let (ok, text) = if readers.is_empty() {
            (false, format!("nothing subscribes to {topic}: is the robot's bringup running, in namespace `{}`?", topic.trim_start_matches('/').trim_end_matches("/cmd_vel")))
        } else if let Some(other) = readers.iter().find(|e| e.type_name != want) {
            let fix = if other.type_name.ends_with("TwistStamped") {
                "[ros2] distro = \"jazzy\" (or cmd_vel = \"twist_stamped\")"
            } else {
                "[ros2] cmd_vel = \"twist\""
            };
            (false, format!("the robot takes {topic} as {}, this scenario would send {want}: it would drop every command without a word; set {fix}", other.type_name))
        } else if cfg.qos.cmd_vel.reliability == Reliability::BestEffort
            && readers.iter().any(|e| e.reliable)
        {
            (false, format!("the robot subscribes to {topic} reliably; a best-effort publisher does not match it: set [ros2.qos.cmd_vel] reliability = \"reliable\""))
        } else {
            (
                true,
                format!("{topic}: {} subscriber(s), {want}", readers.len()),
            )
        };
        Finding::new(robot, "cmd_vel", ok, text)
    }

    /// A topic a robot should be publishing, and what was heard of it.
    struct Stream {
        what: &'static str,
        topic: String,
        want: &'static str,
        ours: Reliability,
        count: u64,
        /// How old the newest message is (s), if one came.
        age: Option<f64>,
        /// The watchdog's limit on that age (s).
        fresh: f64,
    }

    fn arriving(robot: &str, graph: &[Endpoint], st: &Stream, secs: f64) -> Finding {
        let (topic, want, what) = (&st.topic, st.want, st.what);
        let writers = on(graph, topic, true);
        let (ok, text) = match st.age {
            Some(a) if a <= st.fresh => (true, format!("{topic}: {} in {secs:.0} s ({:.0} Hz), newest {:.0} ms old", st.count, st.count as f64 / secs, a * 1e3)),
            Some(a) => (false, format!("{topic}: the newest arrived {:.0} ms ago, older than the watchdog's {:.0} ms: the robot would be stopped", a * 1e3, st.fresh * 1e3)),
            None if writers.is_empty() => (false, format!("nothing publishes {topic}")),
            None => match writers.iter().find(|e| e.type_name != want) {
                Some(w) => (false, format!("{topic} is published as {}, this scenario reads {want}", w.type_name)),
                None if st.ours == Reliability::Reliable && writers.iter().all(|e| !e.reliable) => (false, format!("{topic} is published best-effort and read reliably: they do not match; set [ros2.qos.{what}] reliability = \"best_effort\"")),
                None => (false, format!("a publisher of {topic} is there, but nothing arrived in {secs:.0} s")),
            },
        };
        Finding::new(robot, what, ok, text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_away_from_its_start_is_told_where_to_go() {
        let lab = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/lab/london-liverpool-edinburgh-ros2.toml");
        let (sc, _) = Scenario::load(&lab).unwrap();
        let r = &sc.robots[0];
        let s = r.start;
        let near = placement(r, Pose2::new(s.x + 0.02, s.y, s.theta + 0.05));
        assert!(near.ok && near.text.contains("at London"), "{}", near.text);
        let turned = placement(r, Pose2::new(s.x, s.y, s.theta + 1.0));
        assert!(!turned.ok && turned.text.contains("57°"), "{}", turned.text);
        let away = placement(r, Pose2::new(1.0, 1.0, 0.0));
        assert!(
            !away.ok && away.text.contains("start_pose = [1.00, 1.00, 0]"),
            "{}",
            away.text
        );
        assert!(!away.text.contains("off the"), "{}", away.text);
        let off = placement(r, Pose2::new(-2.0, 5.0, 0.0));
        assert!(off.text.contains("off the 4 m × 3 m floor"), "{}", off.text);
    }
}
