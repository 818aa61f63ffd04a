//! Board links: where a board's wire frames go. A real board takes them over its link (UDP for
//! AcoustoBots); a simulated board has a [`NullLink`] or a [`RecordingLink`]. The acoustic
//! controller is the same either way, as autd3's controller is the same whatever its link.

use std::sync::{Arc, Mutex};

/// Why a link refused a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("board link is down: {0}")]
    Down(String),
}

/// Frames out to a board (and, for links that have it, status back).
pub trait BoardLink: Send {
    /// Sends one wire frame at time `t` (s, the run's clock).
    fn send(&mut self, t: f64, frame: &[u8]) -> Result<(), LinkError>;
    /// Switches the board's output off (amplitudes 0), on every exit from a run.
    fn switch_off(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
    /// The end of a base step: a link that paces frames sends the newest one now.
    fn flush(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
}

/// A link that drops every frame: a simulated board with nothing attached.
#[derive(Debug, Clone, Copy, Default)]
pub struct NullLink;

impl BoardLink for NullLink {
    fn send(&mut self, _t: f64, _frame: &[u8]) -> Result<(), LinkError> {
        Ok(())
    }
}

/// What a [`RecordingLink`] has seen.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    /// Every frame with its send time.
    pub frames: Vec<(f64, Vec<u8>)>,
    pub switched_off: bool,
}

/// A link that keeps every frame with its send time (tests, and checking what would go out).
/// Clones share one record, so a clone kept aside reads what the board's copy was sent.
#[derive(Debug, Clone, Default)]
pub struct RecordingLink(Arc<Mutex<Recorded>>);

impl RecordingLink {
    /// A copy of what has been recorded so far.
    pub fn recorded(&self) -> Recorded {
        self.0.lock().map(|r| r.clone()).unwrap_or_default()
    }
    fn with(&self, f: impl FnOnce(&mut Recorded)) -> Result<(), LinkError> {
        let mut r = self.0.lock().map_err(|e| LinkError::Down(e.to_string()))?;
        f(&mut r);
        Ok(())
    }
}

impl BoardLink for RecordingLink {
    fn send(&mut self, t: f64, frame: &[u8]) -> Result<(), LinkError> {
        self.with(|r| r.frames.push((t, frame.to_vec())))
    }
    fn switch_off(&mut self) -> Result<(), LinkError> {
        self.with(|r| r.switched_off = true)
    }
}
