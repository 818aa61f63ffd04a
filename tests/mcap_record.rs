//! An MCAP recording of the README's main job (`run --mcap`), read back with an independent
//! reader (PyPI mcap with its ROS 2 decoder, in the repository's .venv, installed on first use
//! by scripts/setup-test-venv.sh): topics, ROS 2 types, times and values against the same
//! run's telemetry.csv and events.csv.

#[path = "common/mod.rs"]
mod common;
use common::{reader_venv, record_main_job, workspace};

use sim::telemetry_logger::{read_csv, EventRecord, TelemetryRow};
use std::process::Command;

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + b.abs())
}

#[test]
fn mcap_of_the_main_job_reads_back_with_ros2_types_times_and_values() {
    let venv = reader_venv();
    let (_dir, mcap, out) = record_main_job("--mcap", "run.mcap");
    let o = Command::new(venv.join("bin/python"))
        .arg(workspace().join("tests/mcap_record.py"))
        .arg(&mcap)
        .output()
        .expect("python runs");
    assert!(
        o.status.success(),
        "reader: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&o.stdout).expect("reader JSON");
    let rows: Vec<TelemetryRow> = read_csv(&out.join("telemetry.csv")).expect("telemetry");
    let events: Vec<EventRecord> = read_csv(&out.join("events.csv")).expect("events");
    assert_eq!(read["profile"], "ros2");
    let topic = |name: &str, schema: &str| -> Vec<serde_json::Value> {
        let t = &read["topics"][name];
        assert_eq!(t["schema"], schema, "{name}");
        assert_eq!(t["schema_encoding"], "ros2msg", "{name}");
        assert_eq!(t["encoding"], "cdr", "{name}");
        t["messages"].as_array().expect("messages").clone()
    };
    let num = |v: &serde_json::Value| v.as_f64().expect("a number");
    // One message per telemetry row on each robot topic, at the row's time, with its values.
    let checks: [(&str, &str, fn(&TelemetryRow) -> Vec<f64>); 5] = [
        ("/tb3_1/pose", "geometry_msgs/msg/PoseStamped", |r| {
            vec![r.x, r.y, r.theta]
        }),
        ("/tb3_1/odom", "nav_msgs/msg/Odometry", |r| {
            vec![r.odom_x, r.odom_y, r.odom_theta, r.v, r.w]
        }),
        ("/tb3_1/cmd_vel", "geometry_msgs/msg/Twist", |r| {
            vec![r.cmd_v, r.cmd_w]
        }),
        ("/tb3_1/bead", "geometry_msgs/msg/PointStamped", |r| {
            vec![
                r.bead_x.unwrap_or(f64::NAN),
                r.bead_y.unwrap_or(f64::NAN),
                r.bead_z.unwrap_or(f64::NAN),
            ]
        }),
        ("/tb3_1/board", "acoustobots_msgs/msg/BoardState", |r| {
            vec![
                r.target_h.unwrap_or(f64::NAN),
                r.cmd_h.unwrap_or(f64::NAN),
                r.level.unwrap_or(0) as f64,
                r.focus_z.unwrap_or(f64::NAN),
                r.pressure.unwrap_or(f64::NAN),
            ]
        }),
    ];
    for (name, schema, want) in checks {
        let msgs = topic(name, schema);
        // The bead is published while there is one (the main job's is held throughout).
        let rows: Vec<&TelemetryRow> = rows
            .iter()
            .filter(|r| name != "/tb3_1/bead" || r.bead_x.is_some())
            .collect();
        assert_eq!(msgs.len(), rows.len(), "{name}");
        for (m, r) in msgs.iter().zip(rows) {
            assert_eq!(m[0].as_u64(), Some(ns(r.t)), "{name} log time");
            if !m[1].is_null() {
                assert_eq!(m[1].as_u64(), Some(ns(r.t)), "{name} header stamp");
            }
            let got = m[2].as_array().expect("values");
            for (k, w) in want(r).into_iter().enumerate() {
                let g = num(&got[k]);
                // Angles come back from a quaternion: equal as directions.
                let angle = k == 2 && (name.ends_with("/pose") || name.ends_with("/odom"));
                let ok = if angle {
                    close(g.sin(), w.sin()) && close(g.cos(), w.cos())
                } else {
                    close(g, w)
                };
                assert!(ok, "{name} at t = {}: value {k}: {g} against {w}", r.t);
            }
        }
    }
    let board = topic("/tb3_1/board", "acoustobots_msgs/msg/BoardState");
    let same = |v: &serde_json::Value, want: Option<f64>| match want {
        Some(w) => close(num(v), w),
        None => v.is_null(),
    };
    for (m, r) in board.iter().zip(&rows) {
        assert_eq!(m[2][5].as_str(), r.flags.as_deref());
        assert!(same(&m[2][6], r.trap_h), "trap_h at {}", r.t);
        assert!(same(&m[2][7], r.margin), "margin at {}", r.t);
    }
    // Every event on /rosout, in order, named by its robot, with its kind and sentence.
    let log = topic("/rosout", "rcl_interfaces/msg/Log");
    assert_eq!(log.len(), events.len());
    for (m, e) in log.iter().zip(&events) {
        assert_eq!(m[0].as_u64(), Some(ns(e.t)));
        let level = match e.kind.as_str() {
            "drop" | "link_down" => 40,
            "contact" | "safety" | "divergence" => 30,
            _ => 20,
        };
        assert_eq!(m[2][0].as_u64(), Some(level), "{e:?}");
        assert_eq!(m[2][1].as_str(), Some(e.robot.as_str()));
        assert_eq!(
            m[2][2].as_str(),
            Some(format!("{}: {}", e.kind, e.detail).as_str())
        );
    }
}
