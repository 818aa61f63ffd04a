//! telemetry_logger: time-stamped rows per robot and step, and events, written as CSV.
//! The columns are documented in the README ("Telemetry"); `TelemetryRow`'s field order is
//! the column order.

use crate::events::Event;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One robot at one base_ctrl step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TelemetryRow {
    /// Simulated time at the end of the step (s).
    pub t: f64,
    pub robot: String,
    /// True pose (floor m, rad).
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    /// Command as base_ctrl holds it (quantised to 0.01, clamped).
    pub cmd_v: f64,
    pub cmd_w: f64,
    /// Body velocity driven in the step and its rate of change.
    pub v: f64,
    pub w: f64,
    pub acc: f64,
    pub ang_acc: f64,
    /// Wheel speeds (rad/s).
    pub wheel_left: f64,
    pub wheel_right: f64,
    /// Wheel odometry pose.
    pub odom_x: f64,
    pub odom_y: f64,
    pub odom_theta: f64,
    /// The controller's pose estimate (tracker when fresh, else odometry).
    pub est_x: f64,
    pub est_y: f64,
    /// φ sensed at the true pose.
    pub phi: f64,
    /// Index of the next waypoint (route task).
    pub waypoint: usize,
    pub blocked: bool,
    pub contacts: u32,
    /// Levitation columns (empty when levitation is off): bead world position (m), its height
    /// above the board (empty once dropped), the height φ at the true pose asks for, the
    /// controller's command, the level (1–n), the focus height, the trap's equilibrium height
    /// for that focus (where the bead should sit, also while the focus moves), the trap margin,
    /// the peak probe pressure (Pa) and the supervisor's flags.
    pub bead_x: Option<f64>,
    pub bead_y: Option<f64>,
    pub bead_z: Option<f64>,
    pub bead_h: Option<f64>,
    pub target_h: Option<f64>,
    pub cmd_h: Option<f64>,
    pub level: Option<usize>,
    pub focus_z: Option<f64>,
    pub trap_h: Option<f64>,
    pub margin: Option<f64>,
    pub pressure: Option<f64>,
    pub flags: Option<String>,
}

/// An event as events.csv writes it: the kind's name and a sentence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    pub t: f64,
    pub robot: String,
    /// note, contact, waypoint, done, drop, safety, link_down, divergence.
    pub kind: String,
    pub detail: String,
}

impl From<&Event> for EventRecord {
    fn from(e: &Event) -> Self {
        Self {
            t: e.t,
            robot: e.robot.clone(),
            kind: e.kind.name().to_string(),
            detail: e.kind.to_string(),
        }
    }
}

/// The events as events.csv rows.
pub fn event_records(events: &[Event]) -> Vec<EventRecord> {
    events.iter().map(EventRecord::from).collect()
}

#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    #[error("{path}: {source}")]
    Csv {
        path: String,
        #[source]
        source: csv::Error,
    },
}

/// Writes rows to `path` as CSV with a header.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<(), TelemetryError> {
    let err = |source| TelemetryError::Csv {
        path: path.display().to_string(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    w.flush().map_err(|e| err(e.into()))?;
    Ok(())
}

/// Reads rows written by [`write_csv`].
pub fn read_csv<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>, TelemetryError> {
    let err = |source| TelemetryError::Csv {
        path: path.display().to_string(),
        source,
    };
    let mut r = csv::Reader::from_path(path).map_err(err)?;
    r.deserialize().collect::<Result<Vec<T>, _>>().map_err(err)
}
