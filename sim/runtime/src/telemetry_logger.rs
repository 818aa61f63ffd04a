//! telemetry_logger: time-stamped rows per robot and step, and events, written as CSV.
//! The columns are documented in docs/outputs.md; `TelemetryRow`'s field order is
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
    /// Shadow runs: how far the twin's robot is from where reality put it (m).
    pub shadow_error: Option<f64>,
}

/// Watches a run as it goes (the Rerun logger is one): the loop calls it with every telemetry
/// row (each robot at each telemetry step, whether or not telemetry is kept) and with every
/// event, in order.
pub trait RunObserver {
    /// One robot at one telemetry step.
    fn on_telemetry(&mut self, row: &TelemetryRow);
    /// An event, soon after it happened (at the end of its base step; notes first).
    fn on_event(&mut self, event: &Event);
    /// The board's latest activations (one per transducer, the board's order) of robot `robot`
    /// at `t`, with levitation on: at each telemetry step, right after its row.
    fn on_phases(&mut self, _t: f64, _robot: &str, _activations: &[acoustics::Activation]) {}
}

/// An event as events.csv writes it: the kind's name and a sentence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    pub t: f64,
    pub robot: String,
    /// note, contact, waypoint, done, drop, safety, link_down, divergence, watchdog_stop,
    /// watchdog_release, halt.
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

/// Largest CSV read back (bytes): a day of ten robots at 100 rows/s is about 30 GB, so
/// this admits weeks of telemetry and refuses a device or a runaway file.
pub const MAX_CSV_BYTES: u64 = 1 << 40;

/// Reads rows written by [`write_csv`] or [`CsvStream`].
pub fn read_csv<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>, TelemetryError> {
    let mut rows = Vec::new();
    for_each_row(path, |r| rows.push(r))?;
    Ok(rows)
}

/// Reads rows one at a time (a long run's telemetry need not fit in memory).
pub fn for_each_row<T: for<'de> Deserialize<'de>>(
    path: &Path,
    mut f: impl FnMut(T),
) -> Result<(), TelemetryError> {
    let err = |source| TelemetryError::Csv {
        path: path.display().to_string(),
        source,
    };
    let file = userfile::open(path, MAX_CSV_BYTES).map_err(|e| err(e.into()))?;
    let mut r = csv::Reader::from_reader(std::io::BufReader::new(file));
    for row in r.deserialize() {
        f(row.map_err(err)?);
    }
    Ok(())
}

/// Rows streamed to a CSV file as a run goes: whole rows reach the file at least every
/// [`FLUSH_EVERY`] (and every [`FLUSH_ROWS`] rows), so a run that is killed leaves every row up
/// to about a second before, and memory stays flat however long the run.
pub struct CsvStream {
    path: String,
    /// Rows since the last flush, formatted; a fresh writer (without header) after each flush.
    rows: csv::Writer<Vec<u8>>,
    pending: usize,
    file: std::fs::File,
    flushed: std::time::Instant,
    /// Longest a row waits ([`FLUSH_EVERY`] unless a test says otherwise).
    every: std::time::Duration,
}

/// Most rows held before they go to the file (a few hundred kB).
pub const FLUSH_ROWS: usize = 2048;

/// Longest a written row waits before it reaches the file.
pub const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

impl CsvStream {
    /// Creates (or truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, TelemetryError> {
        Self::create_every(path, FLUSH_EVERY)
    }

    /// [`CsvStream::create`] with rows reaching the file at least every `every`.
    pub fn create_every(path: &Path, every: std::time::Duration) -> Result<Self, TelemetryError> {
        let file = std::fs::File::create(path).map_err(|e| TelemetryError::Csv {
            path: path.display().to_string(),
            source: e.into(),
        })?;
        Ok(Self {
            path: path.display().to_string(),
            rows: csv::Writer::from_writer(Vec::new()),
            pending: 0,
            file,
            flushed: std::time::Instant::now(),
            every,
        })
    }

    /// Adds a row (the header comes with the first); moves whole rows to the file when due.
    pub fn write<T: Serialize>(&mut self, row: &T) -> Result<(), TelemetryError> {
        self.rows
            .serialize(row)
            .map_err(|source| TelemetryError::Csv {
                path: self.path.clone(),
                source,
            })?;
        self.pending += 1;
        if self.pending >= FLUSH_ROWS {
            return self.flush();
        }
        self.flush_if_due()
    }

    /// Moves the rows written so far to the file if some have waited [`FLUSH_EVERY`].
    pub fn flush_if_due(&mut self) -> Result<(), TelemetryError> {
        if self.pending > 0 && self.flushed.elapsed() >= self.every {
            self.flush()?;
        }
        Ok(())
    }

    /// Moves every whole row written so far to the file.
    pub fn flush(&mut self) -> Result<(), TelemetryError> {
        use std::io::Write;
        let err = |e: std::io::Error| TelemetryError::Csv {
            path: self.path.clone(),
            source: e.into(),
        };
        let fresh = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        let rows = std::mem::replace(&mut self.rows, fresh);
        let buf = rows.into_inner().map_err(|e| err(e.into_error()))?;
        self.file.write_all(&buf).map_err(err)?;
        self.pending = 0;
        self.flushed = std::time::Instant::now();
        Ok(())
    }
}

impl Drop for CsvStream {
    fn drop(&mut self) {
        // A run that fails still leaves its rows; an error here has nowhere left to go.
        let _ = self.flush();
    }
}

/// telemetry.csv and events.csv of one run, written as it goes ([`CsvStream`]); keeps a
/// thinned copy of the rows (at most [`KEPT_ROWS`], evenly spread in time) for figures.
pub struct RunFiles {
    telemetry: CsvStream,
    events: CsvStream,
    kept: Thinned,
    /// The first error writing; the run goes on, and the caller reports it at the end.
    pub error: Option<TelemetryError>,
}

/// Most rows [`RunFiles`] keeps in memory for figures.
pub const KEPT_ROWS: usize = 50_000;

impl RunFiles {
    /// Creates `dir/telemetry.csv` and `dir/events.csv`.
    pub fn create(dir: &Path) -> Result<Self, TelemetryError> {
        Self::create_every(dir, FLUSH_EVERY)
    }

    /// [`RunFiles::create`] with rows reaching the files at least every `every`.
    pub fn create_every(dir: &Path, every: std::time::Duration) -> Result<Self, TelemetryError> {
        Ok(Self {
            telemetry: CsvStream::create_every(&dir.join("telemetry.csv"), every)?,
            events: CsvStream::create_every(&dir.join("events.csv"), every)?,
            kept: Thinned::default(),
            error: None,
        })
    }

    /// Flushes both files; returns the kept rows and the first error, if any.
    pub fn finish(mut self) -> Result<Vec<TelemetryRow>, TelemetryError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.telemetry.flush()?;
        self.events.flush()?;
        Ok(std::mem::take(&mut self.kept).rows())
    }

    fn keep_error(&mut self, r: Result<(), TelemetryError>) {
        if let (Err(e), None) = (r, &self.error) {
            self.error = Some(e);
        }
    }
}

impl RunObserver for RunFiles {
    fn on_telemetry(&mut self, row: &TelemetryRow) {
        let r = self.telemetry.write(row);
        self.keep_error(r);
        // An event written long ago reaches the file even when no other follows.
        let r = self.events.flush_if_due();
        self.keep_error(r);
        self.kept.push(row);
    }
    fn on_event(&mut self, event: &Event) {
        let r = self.events.write(&EventRecord::from(event));
        self.keep_error(r);
    }
}

/// Rows of whole telemetry steps, every `stride`-th step, the stride doubling whenever more
/// than [`KEPT_ROWS`] are held: an even thinning over however long a run.
#[derive(Default)]
struct Thinned {
    rows: Vec<(u64, TelemetryRow)>,
    stride: u64,
    step: u64,
    last_t: Option<f64>,
}

impl Thinned {
    fn push(&mut self, row: &TelemetryRow) {
        if self.last_t.is_some_and(|t| t != row.t) {
            self.step += 1;
        }
        self.last_t = Some(row.t);
        let stride = self.stride.max(1);
        if self.step % stride == 0 {
            self.rows.push((self.step, row.clone()));
        }
        if self.rows.len() > KEPT_ROWS {
            self.stride = stride * 2;
            let s = self.stride;
            self.rows.retain(|(k, _)| k % s == 0);
        }
    }

    fn rows(self) -> Vec<TelemetryRow> {
        self.rows.into_iter().map(|(_, r)| r).collect()
    }
}

/// Observers fed alike (the run's files, an MCAP file, a Rerun recording).
pub struct All<'a>(pub Vec<&'a mut dyn RunObserver>);

impl RunObserver for All<'_> {
    fn on_telemetry(&mut self, row: &TelemetryRow) {
        self.0.iter_mut().for_each(|o| o.on_telemetry(row));
    }
    fn on_event(&mut self, event: &Event) {
        self.0.iter_mut().for_each(|o| o.on_event(event));
    }
    fn on_phases(&mut self, t: f64, robot: &str, activations: &[acoustics::Activation]) {
        self.0
            .iter_mut()
            .for_each(|o| o.on_phases(t, robot, activations));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn temp(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("telemetry-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn lines(p: &Path) -> usize {
        std::fs::read_to_string(p).unwrap().lines().count()
    }

    /// A row waits in memory at most the flush interval, whether or not another row follows;
    /// rows reach the file whole, the header once.
    #[test]
    fn a_row_reaches_the_file_within_the_interval_even_when_no_other_follows() {
        let dir = temp("stream");
        let p = dir.join("t.csv");
        let every = Duration::from_millis(50);
        let mut s = CsvStream::create_every(&p, every).unwrap();
        s.write(&TelemetryRow::default()).unwrap();
        assert_eq!(lines(&p), 0, "held until the interval has passed");
        std::thread::sleep(2 * every);
        s.flush_if_due().unwrap();
        assert_eq!(lines(&p), 2, "header and the row");
        s.write(&TelemetryRow {
            t: 1.0,
            ..Default::default()
        })
        .unwrap();
        std::thread::sleep(2 * every);
        s.write(&TelemetryRow {
            t: 2.0,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(
            lines(&p),
            4,
            "the due write took both rows out, no second header"
        );
        let rows: Vec<TelemetryRow> = read_csv(&p).unwrap();
        assert_eq!(
            rows.iter().map(|r| r.t).collect::<Vec<_>>(),
            [0.0, 1.0, 2.0]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// An event written once reaches events.csv within the interval, carried out by the
    /// telemetry rows that follow it.
    #[test]
    fn a_lone_event_reaches_events_csv_with_the_next_rows() {
        let dir = temp("files");
        let every = Duration::from_millis(50);
        let mut files = RunFiles::create_every(&dir, every).unwrap();
        let e = Event::new(0.5, "tb3_1", crate::events::EventKind::Done);
        files.on_event(&e);
        std::thread::sleep(2 * every);
        files.on_telemetry(&TelemetryRow::default());
        assert_eq!(lines(&dir.join("events.csv")), 2, "header and the event");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
