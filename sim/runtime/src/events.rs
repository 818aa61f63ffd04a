//! Typed events of a run: what happened, to which robot, when. Consumers match on the kind; the
//! sentence for a person (events.csv's `detail`, the Rerun log) is made here, once.

use crate::levitation::DropRecord;
use robots::ContactKind;
use serde::{Deserialize, Serialize};
use std::fmt;

/// What the safety supervisor did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum Safety {
    /// The gate lowered the speed so the trap keeps `min` margin.
    Slowed {
        from: f64,
        to: f64,
        margin: f64,
        min: f64,
    },
    /// Even at rest the margin is below `min`: the robot is held.
    Stopped { margin: f64, min: f64 },
    /// The probe pressure was above the limit: the drive was scaled to `scale`.
    PressureCapped {
        pressure: f64,
        limit: f64,
        scale: f64,
    },
}

impl fmt::Display for Safety {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Safety::Slowed {
                from,
                to,
                margin,
                min,
            } => write!(
                f,
                "slowed from {from:.3} to {to:.3} m/s: trap margin {margin:.2} below {min:.2}"
            ),
            Safety::Stopped { margin, min } => write!(
                f,
                "stopped: trap margin {margin:.2} below {min:.2} even at rest"
            ),
            Safety::PressureCapped {
                pressure,
                limit,
                scale,
            } => write!(
                f,
                "probe pressure {pressure:.0} Pa above the {limit:.0} Pa limit: drive scaled to {scale:.2}"
            ),
        }
    }
}

/// What a robot's recovery did after a bumper stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "step", rename_all = "snake_case")]
pub enum Recovery {
    /// Blocked by a contact: reversing away from it.
    BackingOff,
    /// A new route from where it stopped, of `length` m.
    Replanned { length: f64 },
    /// No more tries: the robot stops where it is.
    GaveUp { why: String },
}

impl fmt::Display for Recovery {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Recovery::BackingOff => f.write_str("blocked by a contact: backing off"),
            Recovery::Replanned { length } => {
                write!(f, "replanned from where it stopped: {length:.2} m to go")
            }
            Recovery::GaveUp { why } => write!(f, "gave up: {why}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// Something said about the run as a whole (start moved, levels substituted).
    Note {
        text: String,
    },
    /// A contact started; `counted` is false within the debounce of the same pair's last one.
    Contact {
        other: ContactKind,
        speed: f64,
        counted: bool,
    },
    /// The referee saw waypoint `index` (`name`) reached.
    Waypoint {
        index: usize,
        name: String,
    },
    /// The task is finished and the robot has stopped.
    Done,
    /// The bead was lost.
    Drop {
        record: DropRecord,
    },
    Safety {
        action: Safety,
    },
    /// Recovery after a bumper stop, try `attempt`.
    Recovery {
        attempt: u32,
        action: Recovery,
    },
    /// A robot's or board's link went down.
    LinkDown {
        why: String,
    },
    /// Reality and the twin parted by more than the threshold (shadow runs).
    Divergence {
        error: f64,
        threshold: f64,
    },
    /// The watchdog stopped the robot (zero velocity at once).
    WatchdogStop {
        #[serde(flatten)]
        reason: robots::StopReason,
    },
    /// What stopped it is well again: it takes commands again.
    WatchdogRelease,
    /// The run was stopped before its end (Ctrl-C): every robot stopped, every board off.
    Halt {
        why: String,
    },
}

impl EventKind {
    /// The kind's name, as events.csv writes it.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::Note { .. } => "note",
            EventKind::Contact { .. } => "contact",
            EventKind::Waypoint { .. } => "waypoint",
            EventKind::Done => "done",
            EventKind::Drop { .. } => "drop",
            EventKind::Safety { .. } => "safety",
            EventKind::Recovery { .. } => "recovery",
            EventKind::LinkDown { .. } => "link_down",
            EventKind::Divergence { .. } => "divergence",
            EventKind::WatchdogStop { .. } => "watchdog_stop",
            EventKind::WatchdogRelease => "watchdog_release",
            EventKind::Halt { .. } => "halt",
        }
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EventKind::Note { text } => f.write_str(text),
            EventKind::Contact {
                other,
                speed,
                counted,
            } => {
                let again = if *counted { "" } else { " (same collision)" };
                write!(f, "with {other} at {speed:.3} m/s{again}")
            }
            EventKind::Waypoint { name, .. } => write!(f, "reached {name}"),
            EventKind::Done => f.write_str("task finished, robot stopped"),
            EventKind::Drop { record: d } => write!(
                f,
                "bead lost at ({:.3}, {:.3}): {:?}",
                d.at[0], d.at[1], d.cause
            ),
            EventKind::Safety { action } => action.fmt(f),
            EventKind::Recovery { attempt, action } => write!(f, "try {attempt}: {action}"),
            EventKind::LinkDown { why } => write!(f, "link down: {why}"),
            EventKind::Divergence { error, threshold } => write!(
                f,
                "twin and reality {:.0} mm apart (threshold {:.0} mm)",
                error * 1e3,
                threshold * 1e3
            ),
            EventKind::WatchdogStop { reason } => write!(f, "watchdog stopped the robot: {reason}"),
            EventKind::WatchdogRelease => f.write_str("watchdog released the robot"),
            EventKind::Halt { why } => f.write_str(why),
        }
    }
}

/// Something that happened, for the events file, the summary and the observers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub t: f64,
    /// The robot's id; empty for the run as a whole.
    pub robot: String,
    pub kind: EventKind,
}

impl Event {
    pub fn new(t: f64, robot: &str, kind: EventKind) -> Self {
        Self {
            t,
            robot: robot.to_string(),
            kind,
        }
    }
    pub fn note(text: &str) -> Self {
        Self::new(
            0.0,
            "",
            EventKind::Note {
                text: text.to_string(),
            },
        )
    }
}
