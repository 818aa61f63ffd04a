//! PhaseSpace poses without ROS: the lab bridge's JSON records
//! (`{"rigids":[{"id","x","y","z","qx","qy","qz","qw","heading_y","cond"}]}`, millimetres, Y up)
//! over UDP or from a recorded file, turned into floor poses (x east, y north in metres, yaw CCW
//! from east) per rigid body. The floor plane is the tracker's (x, z); with Y up and a
//! right-handed frame, +z points south, so floor y = −z.

use crate::backend::{wrap_angle, Pose2};
use crate::lab_fleet::PoseFeed;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where the records come from and how to read them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhaseSpaceConfig {
    /// UDP address to listen on (the bridge sends here).
    pub listen: String,
    /// A recorded stream (JSON lines) to play instead of listening.
    pub file: Option<PathBuf>,
    /// Records of a file without a `t` (s) are played at this rate.
    pub rate_hz: f64,
    /// Samples at or below this confidence are dropped.
    pub min_cond: f64,
    /// Where the tracker's origin lies on the floor (m).
    pub origin: [f64; 2],
}

impl Default for PhaseSpaceConfig {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:9090".into(),
            file: None,
            rate_hz: 240.0,
            min_cond: 0.8,
            origin: [0.0, 0.0],
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PhaseSpaceError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}:{line}: not a PhaseSpace record ({why}); expected {{\"rigids\":[{{\"id\":…,\"x\":…,\"z\":…,\"qw\":…,\"cond\":…}}]}}")]
    Record {
        file: String,
        line: usize,
        why: String,
    },
    #[error("cannot listen for PhaseSpace records on {addr}: {source}")]
    Listen {
        addr: String,
        #[source]
        source: std::io::Error,
    },
}

/// One rigid body as the bridge writes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rigid {
    pub id: u32,
    pub x: f64,
    #[serde(default)]
    pub y: f64,
    pub z: f64,
    #[serde(default)]
    pub qx: f64,
    #[serde(default)]
    pub qy: f64,
    #[serde(default)]
    pub qz: f64,
    #[serde(default)]
    pub qw: f64,
    /// Heading about Y (degrees), used where the quaternion is missing.
    #[serde(default)]
    pub heading_y: Option<f64>,
    pub cond: f64,
}

/// One record: every rigid body at one instant; `t` (s) only in recorded files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    pub rigids: Vec<Rigid>,
}

impl Rigid {
    /// The yaw about the vertical (rad, CCW seen from above), from the quaternion (the body's
    /// x axis projected on the floor) or, without one, from `heading_y`.
    pub fn yaw(&self) -> Option<f64> {
        let n = self.qw * self.qw + self.qx * self.qx + self.qy * self.qy + self.qz * self.qz;
        if n > 1e-12 {
            let (w, x, y, z) = (self.qw, self.qx, self.qy, self.qz);
            let east = 1.0 - 2.0 * (y * y + z * z) / n;
            let south = 2.0 * (x * z - w * y) / n;
            return Some((-south).atan2(east));
        }
        self.heading_y.map(f64::to_radians)
    }

    /// The floor pose, given the tracker origin on the floor and the robot's heading offset.
    pub fn floor_pose(&self, origin: [f64; 2], heading_offset: f64) -> Option<(Pose2, f64)> {
        let yaw = self.yaw()?;
        let p = Pose2 {
            x: origin[0] + self.x * 1e-3,
            y: origin[1] - self.z * 1e-3,
            theta: wrap_angle(yaw + heading_offset),
        };
        (p.x.is_finite() && p.y.is_finite() && p.theta.is_finite() && self.cond.is_finite())
            .then_some((p, self.cond))
    }
}

/// The newest sample of each rigid body, with a count that tells new from seen.
#[derive(Debug, Default)]
struct Latest {
    rigids: HashMap<u32, (Rigid, u64)>,
    records: u64,
    /// Per rigid body: samples taken, and those above the confidence threshold.
    counts: HashMap<u32, (u64, u64)>,
    min_cond: f64,
}

/// What the feed has seen of one rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub id: u32,
    pub samples: u64,
    /// Samples above the confidence threshold (the ones a robot uses).
    pub confident: u64,
    pub last_cond: f64,
}

/// The records arriving, shared by every robot's [`RigidFeed`]. A thread reads them until the
/// feed is dropped.
pub struct PhaseSpaceFeed {
    latest: Arc<Mutex<Latest>>,
    rejected: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    origin: [f64; 2],
}

impl PhaseSpaceFeed {
    /// Starts listening (or playing the file) as the config says; `base` resolves a relative
    /// file.
    pub fn start(cfg: &PhaseSpaceConfig, base: &Path) -> Result<Self, PhaseSpaceError> {
        let feed = Self {
            latest: Arc::new(Mutex::new(Latest {
                min_cond: cfg.min_cond,
                ..Default::default()
            })),
            rejected: Default::default(),
            stop: Default::default(),
            origin: cfg.origin,
        };
        match &cfg.file {
            Some(f) => {
                let path = base.join(f);
                let records = read_records(&path)?;
                let (latest, stop) = (feed.latest.clone(), feed.stop.clone());
                let rate = cfg.rate_hz;
                std::thread::spawn(move || play(&records, rate, &latest, &stop));
            }
            None => {
                let socket =
                    UdpSocket::bind(&cfg.listen).map_err(|source| PhaseSpaceError::Listen {
                        addr: cfg.listen.clone(),
                        source,
                    })?;
                let _ = socket.set_read_timeout(Some(Duration::from_millis(50)));
                let (latest, rejected, stop) = (
                    feed.latest.clone(),
                    feed.rejected.clone(),
                    feed.stop.clone(),
                );
                std::thread::spawn(move || listen(&socket, &latest, &rejected, &stop));
            }
        }
        Ok(feed)
    }

    /// A robot's view of the feed: rigid body `id`, its heading offset (rad).
    pub fn rigid(&self, id: u32, heading_offset: f64) -> RigidFeed {
        RigidFeed {
            latest: self.latest.clone(),
            id,
            heading_offset,
            origin: self.origin,
            seen: 0,
        }
    }

    /// Records taken so far, and datagrams that were not records.
    pub fn counts(&self) -> (u64, u64) {
        let records = self.latest.lock().map_or(0, |l| l.records);
        (records, self.rejected.load(Ordering::Relaxed))
    }

    /// The rigid bodies seen so far, by id.
    pub fn seen(&self) -> Vec<Seen> {
        let Ok(l) = self.latest.lock() else {
            return Vec::new();
        };
        let mut v: Vec<Seen> = l
            .rigids
            .iter()
            .map(|(id, (r, _))| {
                let (samples, confident) = l.counts.get(id).copied().unwrap_or_default();
                Seen {
                    id: *id,
                    samples,
                    confident,
                    last_cond: r.cond,
                }
            })
            .collect();
        v.sort_by_key(|s| s.id);
        v
    }
}

impl Drop for PhaseSpaceFeed {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn take_record(latest: &Mutex<Latest>, rec: &Record) {
    if let Ok(mut l) = latest.lock() {
        l.records += 1;
        let n = l.records;
        let min_cond = l.min_cond;
        for r in &rec.rigids {
            l.rigids.insert(r.id, (*r, n));
            let c = l.counts.entry(r.id).or_default();
            c.0 += 1;
            c.1 += u64::from(r.cond > min_cond);
        }
    }
}

/// A recorded stream: one JSON record per line (blank lines skipped).
pub fn read_records(path: &Path) -> Result<Vec<Record>, PhaseSpaceError> {
    let file = path.display().to_string();
    let text = userfile::read_text(path, 256 << 20).map_err(|source| PhaseSpaceError::Io {
        file: file.clone(),
        source,
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| PhaseSpaceError::Record {
                file: file.clone(),
                line: i + 1,
                why: e.to_string(),
            })
        })
        .collect()
}

fn play(records: &[Record], rate_hz: f64, latest: &Mutex<Latest>, stop: &AtomicBool) {
    let start = Instant::now();
    for (k, rec) in records.iter().enumerate() {
        let at = rec.t.unwrap_or(k as f64 / rate_hz);
        let wait = at - start.elapsed().as_secs_f64();
        if wait > 0.0 {
            // A time past any sleep (a `t` of 1e300) ends the playback.
            let Ok(d) = Duration::try_from_secs_f64(wait) else {
                return;
            };
            std::thread::sleep(d);
        }
        if stop.load(Ordering::Relaxed) {
            return;
        }
        take_record(latest, rec);
    }
}

fn listen(socket: &UdpSocket, latest: &Mutex<Latest>, rejected: &AtomicU64, stop: &AtomicBool) {
    let mut buf = vec![0u8; 65536];
    while !stop.load(Ordering::Relaxed) {
        let Ok(n) = socket.recv(&mut buf) else {
            continue;
        };
        match serde_json::from_slice::<Record>(&buf[..n]) {
            Ok(rec) => take_record(latest, &rec),
            Err(_) => {
                rejected.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// One robot's rigid body in the feed.
pub struct RigidFeed {
    latest: Arc<Mutex<Latest>>,
    id: u32,
    heading_offset: f64,
    origin: [f64; 2],
    seen: u64,
}

impl PoseFeed for RigidFeed {
    fn take(&mut self) -> Option<(Pose2, f64)> {
        let l = self.latest.lock().ok()?;
        let (rigid, n) = l.rigids.get(&self.id)?;
        if *n == self.seen {
            return None;
        }
        self.seen = *n;
        rigid.floor_pose(self.origin, self.heading_offset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rigid(x: f64, z: f64, yaw_deg: f64, cond: f64) -> Rigid {
        let h = yaw_deg.to_radians() / 2.0;
        Rigid {
            id: 3,
            x,
            y: 250.0,
            z,
            qx: 0.0,
            qy: h.sin(),
            qz: 0.0,
            qw: h.cos(),
            heading_y: None,
            cond,
        }
    }

    #[test]
    fn millimetres_y_up_become_floor_metres_north_up() {
        // 1.5 m east of the origin and 0.5 m south of it (+z), turned 30° CCW about up.
        let (p, cond) = rigid(1500.0, 500.0, 30.0, 0.95)
            .floor_pose([0.2, 2.0], (-70f64).to_radians())
            .unwrap();
        assert!(
            (p.x - 1.7).abs() < 1e-12 && (p.y - 1.5).abs() < 1e-12,
            "{p:?}"
        );
        assert!(
            (p.theta - (-40f64).to_radians()).abs() < 1e-12,
            "{}",
            p.theta.to_degrees()
        );
        assert_eq!(cond, 0.95);
        // A body turned so its x axis points along −z (north) has yaw +90°.
        let north = rigid(0.0, 0.0, 90.0, 1.0).yaw().unwrap();
        assert!((north - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn heading_y_stands_in_for_a_missing_quaternion() {
        let r = Rigid {
            qy: 0.0,
            qw: 0.0,
            heading_y: Some(45.0),
            ..rigid(0.0, 0.0, 0.0, 1.0)
        };
        assert!((r.yaw().unwrap() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!(Rigid {
            heading_y: None,
            ..r
        }
        .yaw()
        .is_none());
    }

    #[test]
    fn a_bad_line_is_named() {
        let dir = std::env::temp_dir().join(format!("ps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bad.jsonl");
        std::fs::write(&f, "{\"rigids\":[]}\n\n{\"rigids\":[{\"id\":1}]}\n").unwrap();
        let e = read_records(&f).unwrap_err().to_string();
        assert!(
            e.contains("bad.jsonl:3:") && e.contains("missing field"),
            "{e}"
        );
    }

    #[test]
    fn udp_records_reach_each_rigid_feed_once() {
        let cfg = PhaseSpaceConfig {
            listen: "127.0.0.1:0".into(),
            ..Default::default()
        };
        // Port 0 cannot be sent to: bind a known free port first.
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = probe.local_addr().unwrap();
        drop(probe);
        let feed = PhaseSpaceFeed::start(
            &PhaseSpaceConfig {
                listen: addr.to_string(),
                ..cfg
            },
            Path::new("."),
        )
        .unwrap();
        let mut robot = feed.rigid(3, 0.0);
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let rec = Record {
            t: None,
            rigids: vec![rigid(1000.0, -2000.0, 0.0, 0.9)],
        };
        let bytes = serde_json::to_vec(&rec).unwrap();
        let mut got = None;
        for _ in 0..100 {
            tx.send_to(&bytes, addr).unwrap();
            tx.send_to(b"not json", addr).unwrap();
            std::thread::sleep(Duration::from_millis(10));
            got = robot.take();
            if got.is_some() {
                break;
            }
        }
        let (p, _) = got.expect("no record arrived");
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12);
        std::thread::sleep(Duration::from_millis(30));
        assert!(feed.counts().1 >= 1, "the junk datagram is counted");
        let seen = feed.seen();
        assert_eq!(seen.len(), 1);
        assert!(
            seen[0].id == 3 && seen[0].confident == seen[0].samples && seen[0].samples >= 1,
            "{seen:?}"
        );
    }
}
