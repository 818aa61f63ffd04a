//! `run --mcap FILE`: the run as an MCAP file with ROS 2 messages (CDR-encoded, `ros2msg`
//! schemas embedded), so `ros2 bag`, Foxglove, PlotJuggler and Rerun open a simulated run the
//! way they open a real one. Per robot, under its namespace: `/<id>/pose`
//! (geometry_msgs/PoseStamped, true pose), `/<id>/odom` (nav_msgs/Odometry, wheel odometry and
//! body velocity), `/<id>/cmd_vel` (geometry_msgs/Twist, the command base_ctrl holds),
//! `/<id>/bead` (geometry_msgs/PointStamped, world m) and `/<id>/board`
//! (acoustobots_msgs/BoardState: target, command, level, focus, trap, margin, pressure, flags);
//! events on `/rosout` (rcl_interfaces/Log, `name` = the robot). Times are simulated time
//! from 0, in the log time and in every header stamp.

use crate::telemetry_logger::TelemetryRow;
use crate::twin::{Event, RunObserver};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
#[error("{path}: {why}")]
pub struct McapError {
    path: String,
    why: String,
}

/// The message types written, with their ros2msg definitions (dependencies after the
/// separator, as `ros2 bag` embeds them).
const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const TWIST: &str = "Vector3 linear\nVector3 angular\n";

fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(&format!("{}\nMSG: {name}\n{text}", "=".repeat(80)));
    }
    s
}

fn schemas() -> Vec<(&'static str, String)> {
    let time = ("builtin_interfaces/Time", TIME);
    let header = ("std_msgs/Header", HEADER);
    let point = ("geometry_msgs/Point", POINT);
    let quat = ("geometry_msgs/Quaternion", QUATERNION);
    let pose = ("geometry_msgs/Pose", POSE);
    let vec3 = ("geometry_msgs/Vector3", VECTOR3);
    let twist = ("geometry_msgs/Twist", TWIST);
    let pwc = (
        "geometry_msgs/PoseWithCovariance",
        "Pose pose\nfloat64[36] covariance\n",
    );
    let twc = (
        "geometry_msgs/TwistWithCovariance",
        "Twist twist\nfloat64[36] covariance\n",
    );
    vec![
        ("geometry_msgs/msg/PoseStamped", definition("std_msgs/Header header\nPose pose\n", &[header, time, pose, point, quat])),
        ("geometry_msgs/msg/Twist", definition(TWIST, &[vec3])),
        ("geometry_msgs/msg/PointStamped", definition("std_msgs/Header header\nPoint point\n", &[header, time, point])),
        ("nav_msgs/msg/Odometry", definition(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[header, time, pwc, pose, point, quat, twc, twist, vec3],
        )),
        ("acoustobots_msgs/msg/BoardState", definition(
            "std_msgs/Header header\nfloat64 target_h\nfloat64 cmd_h\nuint32 level\nfloat64 focus_z\nfloat64 trap_h\nfloat64 margin\nfloat64 pressure\nstring flags\n",
            &[header, time],
        )),
        ("rcl_interfaces/msg/Log", definition(
            "uint8 DEBUG=10\nuint8 INFO=20\nuint8 WARN=30\nuint8 ERROR=40\nuint8 FATAL=50\nbuiltin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n",
            &[time],
        )),
    ]
}

/// CDR (XCDR1, little endian) as ROS 2 writes it: a 4-byte header, then each primitive aligned
/// to its size from the end of the header.
struct Cdr(Vec<u8>);

impl Cdr {
    fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while (self.0.len() - 4) % n != 0 {
            self.0.push(0);
        }
    }
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    fn time(&mut self, t: f64) {
        let ns = (t.max(0.0) * 1e9).round() as u64;
        self.i32((ns / 1_000_000_000) as i32);
        self.u32((ns % 1_000_000_000) as u32);
    }
    fn header(&mut self, t: f64, frame: &str) {
        self.time(t);
        self.string(frame);
    }
    fn pose(&mut self, x: f64, y: f64, z: f64, theta: f64) {
        for v in [x, y, z, 0.0, 0.0, (theta / 2.0).sin(), (theta / 2.0).cos()] {
            self.f64(v);
        }
    }
    fn zeros(&mut self, n: usize) {
        (0..n).for_each(|_| self.f64(0.0));
    }
}

/// Writes a run as MCAP while it goes ([`RunObserver`]); [`McapLog::finish`] writes the index.
pub struct McapLog {
    path: String,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
    /// The first error; the run goes on and `finish` reports it.
    error: Option<String>,
}

impl McapLog {
    pub fn create(path: &Path) -> Result<Self, McapError> {
        let err = |why: String| McapError {
            path: path.display().to_string(),
            why,
        };
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        // Uncompressed: every MCAP reader opens it, whatever compression it was built with.
        let opts = mcap::WriteOptions::new().compression(None).profile("ros2");
        let mut writer = opts
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        let mut ids = BTreeMap::new();
        for (name, text) in schemas() {
            let id = writer
                .add_schema(name, "ros2msg", text.as_bytes())
                .map_err(|e| err(e.to_string()))?;
            ids.insert(name, id);
        }
        Ok(Self {
            path: path.display().to_string(),
            writer,
            schemas: ids,
            channels: BTreeMap::new(),
            sequence: 0,
            error: None,
        })
    }

    fn write(&mut self, topic: &str, schema: &'static str, t: f64, data: Cdr) {
        if self.error.is_some() {
            return;
        }
        let r = self.channel(topic, schema).and_then(|channel_id| {
            self.sequence = self.sequence.wrapping_add(1);
            let ns = (t.max(0.0) * 1e9).round() as u64;
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            };
            self.writer
                .write_to_known_channel(&header, &data.0)
                .map_err(|e| e.to_string())
        });
        if let Err(e) = r {
            self.error = Some(e);
        }
    }

    fn channel(&mut self, topic: &str, schema: &'static str) -> Result<u16, String> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = self.schemas.get(schema).copied().unwrap_or(0);
        let id = self
            .writer
            .add_channel(schema_id, topic, "cdr", &BTreeMap::new())
            .map_err(|e| e.to_string())?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes the summary and index; reports the first error of the run, if any.
    pub fn finish(mut self) -> Result<(), McapError> {
        let err = |why: String| McapError {
            path: self.path.clone(),
            why,
        };
        if let Some(e) = self.error.take() {
            return Err(err(e));
        }
        self.writer
            .finish()
            .map(drop)
            .map_err(|e| err(e.to_string()))
    }
}

/// A robot id as a ROS 2 name: letters, digits and underscores, not starting with a digit
/// (`tb3_1` stays as it is; `robot 2` becomes `robot_2`); none for the team's own events.
pub fn namespace(id: &str) -> String {
    if id.is_empty() {
        return String::new();
    }
    let mut s: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert(0, 'r');
    }
    s
}

impl RunObserver for McapLog {
    fn on_telemetry(&mut self, r: &TelemetryRow) {
        let ns = &namespace(&r.robot);
        let mut pose = Cdr::new();
        pose.header(r.t, "map");
        pose.pose(r.x, r.y, 0.0, r.theta);
        self.write(
            &format!("/{ns}/pose"),
            "geometry_msgs/msg/PoseStamped",
            r.t,
            pose,
        );
        let mut odom = Cdr::new();
        odom.header(r.t, "odom");
        odom.string(&format!("{ns}/base_footprint"));
        odom.pose(r.odom_x, r.odom_y, 0.0, r.odom_theta);
        odom.zeros(36);
        for v in [r.v, 0.0, 0.0, 0.0, 0.0, r.w] {
            odom.f64(v);
        }
        odom.zeros(36);
        self.write(&format!("/{ns}/odom"), "nav_msgs/msg/Odometry", r.t, odom);
        let mut cmd = Cdr::new();
        for v in [r.cmd_v, 0.0, 0.0, 0.0, 0.0, r.cmd_w] {
            cmd.f64(v);
        }
        self.write(
            &format!("/{ns}/cmd_vel"),
            "geometry_msgs/msg/Twist",
            r.t,
            cmd,
        );
        if let (Some(x), Some(y), Some(z)) = (r.bead_x, r.bead_y, r.bead_z) {
            let mut bead = Cdr::new();
            bead.header(r.t, "map");
            [x, y, z].into_iter().for_each(|v| bead.f64(v));
            self.write(
                &format!("/{ns}/bead"),
                "geometry_msgs/msg/PointStamped",
                r.t,
                bead,
            );
        }
        if let Some(level) = r.level {
            let mut b = Cdr::new();
            b.header(r.t, &format!("{ns}/board"));
            b.f64(r.target_h.unwrap_or(f64::NAN));
            b.f64(r.cmd_h.unwrap_or(f64::NAN));
            b.u32(level as u32);
            for v in [r.focus_z, r.trap_h, r.margin, r.pressure] {
                b.f64(v.unwrap_or(f64::NAN));
            }
            b.string(r.flags.as_deref().unwrap_or(""));
            self.write(
                &format!("/{ns}/board"),
                "acoustobots_msgs/msg/BoardState",
                r.t,
                b,
            );
        }
    }

    fn on_event(&mut self, e: &Event) {
        let record = crate::telemetry_logger::EventRecord::from(e);
        let level = match record.kind.as_str() {
            "drop" | "link_down" | "watchdog_stop" | "halt" => 40,
            "contact" | "safety" | "divergence" => 30,
            _ => 20,
        };
        let mut log = Cdr::new();
        log.time(e.t);
        log.u8(level);
        log.string(&namespace(&record.robot));
        log.string(&format!("{}: {}", record.kind, record.detail));
        log.string("");
        log.string("");
        log.u32(0);
        self.write("/rosout", "rcl_interfaces/msg/Log", e.t, log);
    }
}
