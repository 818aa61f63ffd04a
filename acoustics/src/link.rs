//! Board links: where a board's wire frames go. A real board takes them over its link (UDP for
//! AcoustoBots); a simulated board has a [`NullLink`] or a [`RecordingLink`]. The acoustic
//! controller is the same either way, as autd3's controller is the same whatever its link.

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
}

/// A link that drops every frame: a simulated board with nothing attached.
#[derive(Debug, Clone, Copy, Default)]
pub struct NullLink;

impl BoardLink for NullLink {
    fn send(&mut self, _t: f64, _frame: &[u8]) -> Result<(), LinkError> {
        Ok(())
    }
}

/// A link that keeps every frame with its send time (tests, and checking what would go out).
#[derive(Debug, Clone, Default)]
pub struct RecordingLink {
    pub frames: Vec<(f64, Vec<u8>)>,
    pub switched_off: bool,
}

impl BoardLink for RecordingLink {
    fn send(&mut self, t: f64, frame: &[u8]) -> Result<(), LinkError> {
        self.frames.push((t, frame.to_vec()));
        Ok(())
    }
    fn switch_off(&mut self) -> Result<(), LinkError> {
        self.switched_off = true;
        Ok(())
    }
}
