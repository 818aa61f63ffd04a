//! Boards as data: transducer positions, normals, calibration, phase levels, link limits.
//!
//! Coordinates are the *array frame*: metres, origin at the board centre, z along the
//! normal of an upward board. The order of `transducers` is the order of the wire frame.
//!
//! # Board file (JSON)
//!
//! ```json
//! {
//!   "name": "my board",
//!   "phase_levels": 128,
//!   "amplitude_levels": 128,
//!   "max_update_rate_hz": 1300.0,
//!   "frame_format": "acoustobots",
//!   "grid": { "nx": 8, "ny": 8, "pitch": 0.0105 },
//!   "transducers": [
//!     { "position": [x, y, z], "normal": [0, 0, 1], "phase_offset": 0.0, "amplitude_gain": 1.0 }
//!   ]
//! }
//! ```
//! Give either `grid` (a centred, row-major grid at z = 0, normals +z, index = iy·nx + ix,
//! x fastest) or an explicit `transducers` list. `phase_offset` (rad) is the phase the hardware
//! adds to that channel (it is subtracted before quantisation); `amplitude_gain` (0..1] scales
//! its output. `frame_format` is `"acoustobots"` (N phase bytes then N amplitude bytes, +128 on
//! byte 0), `"openmpd"` (same layout without the flag) or `"none"`. Defaults: 128 levels,
//! no rate cap (`null`), format `"none"`, offsets 0, gains 1, normal +z.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{AcousticsError, Result};

/// One transducer of a board.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transducer {
    /// Centre of the emitting face, array frame, m.
    pub position: [f64; 3],
    /// Unit normal (emission direction).
    #[serde(default = "default_normal")]
    pub normal: [f64; 3],
    /// Phase the hardware adds to this channel, rad.
    #[serde(default)]
    pub phase_offset: f64,
    /// Relative output of this channel, (0, 1].
    #[serde(default = "one")]
    pub amplitude_gain: f64,
}

fn default_normal() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn one() -> f64 {
    1.0
}
fn levels128() -> u32 {
    128
}

/// How activations are packed for the board's link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FrameFormat {
    /// N phase bytes then N amplitude bytes; +128 on byte 0 as the start-of-frame flag.
    AcoustoBots,
    /// N phase bytes then N amplitude bytes, no flag (one OpenMPD board).
    OpenMpd,
    /// No wire format.
    #[default]
    None,
}

/// A phased array as data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Board {
    pub name: String,
    pub transducers: Vec<Transducer>,
    /// Phase levels per period (quantisation).
    pub phase_levels: u32,
    /// Amplitude (duty) levels per period; duty = byte / levels.
    pub amplitude_levels: u32,
    /// Largest phase-update rate the link takes, Hz (None: no cap).
    pub max_update_rate_hz: Option<f64>,
    pub frame_format: FrameFormat,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSpec {
    nx: usize,
    ny: usize,
    pitch: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoardFile {
    #[serde(default)]
    name: String,
    #[serde(default = "levels128")]
    phase_levels: u32,
    #[serde(default = "levels128")]
    amplitude_levels: u32,
    #[serde(default)]
    max_update_rate_hz: Option<f64>,
    #[serde(default)]
    frame_format: FrameFormat,
    #[serde(default)]
    grid: Option<GridSpec>,
    #[serde(default)]
    transducers: Vec<Transducer>,
}

/// Positions of a centred nx × ny grid at z = `z`, row-major (x fastest).
pub fn grid_positions(nx: usize, ny: usize, pitch: f64, z: f64) -> Vec<[f64; 3]> {
    let mut v = Vec::with_capacity(nx * ny);
    let x0 = -(nx as f64 - 1.0) * pitch / 2.0;
    let y0 = -(ny as f64 - 1.0) * pitch / 2.0;
    for iy in 0..ny {
        for ix in 0..nx {
            v.push([x0 + ix as f64 * pitch, y0 + iy as f64 * pitch, z]);
        }
    }
    v
}

/// Most transducers a board may have: a 32×32 array (every computation scales with the count;
/// the largest research arrays are two 16×16).
pub const MAX_TRANSDUCERS: usize = 1024;

/// Largest board file read (bytes): 1024 transducers take about 200 kB.
pub const MAX_BOARD_FILE_BYTES: u64 = 4 << 20;

/// Closest two transducers' centres may be (m): 10 mm transducers sit at 10.5 mm.
pub const MIN_TRANSDUCER_SPACING: f64 = 1e-3;

impl Board {
    /// A centred upward grid board with ideal calibration.
    pub fn grid(name: &str, nx: usize, ny: usize, pitch: f64) -> Result<Board> {
        if nx == 0 || ny == 0 || nx.saturating_mul(ny) > MAX_TRANSDUCERS {
            return Err(AcousticsError::InvalidBoard(format!(
                "a {nx}×{ny} grid: expected 1 to {MAX_TRANSDUCERS} transducers (32×32)"
            )));
        }
        crate::error::positive("pitch", pitch)?;
        if !(MIN_TRANSDUCER_SPACING..=0.1).contains(&pitch) {
            return Err(AcousticsError::InvalidBoard(format!(
                "pitch {pitch} m: expected {MIN_TRANSDUCER_SPACING} to 0.1 m"
            )));
        }
        let transducers = grid_positions(nx, ny, pitch, 0.0)
            .into_iter()
            .map(|position| Transducer {
                position,
                normal: default_normal(),
                phase_offset: 0.0,
                amplitude_gain: 1.0,
            })
            .collect();
        Ok(Board {
            name: name.to_string(),
            transducers,
            phase_levels: 128,
            amplitude_levels: 128,
            max_update_rate_hz: None,
            frame_format: FrameFormat::None,
        })
    }

    /// The AcoustoBots 8×8 board: 10.5 mm pitch, ±36.75 mm, 128 phase levels, zero offsets,
    /// UDP link to an ESP32 taking ≈ 1300 frames/s, frame 64 phase + 64 amplitude bytes.
    pub fn acoustobots_8x8() -> Board {
        Self::acoustobots_with_pitch(8, 0.0105)
    }

    /// An AcoustoBots-style board with another size or pitch (for sweeps).
    pub fn acoustobots_with_pitch(n: usize, pitch: f64) -> Board {
        let mut b = Board::grid("acoustobots-8x8", n.max(1), n.max(1), pitch.abs().max(1e-6))
            .unwrap_or_else(|_| unreachable!("inputs sanitised above"));
        if n != 8 || pitch != 0.0105 {
            b.name = format!("acoustobots-{n}x{n}");
        }
        b.max_update_rate_hz = Some(1300.0);
        b.frame_format = FrameFormat::AcoustoBots;
        b
    }

    /// One OpenMPD 16×16 board (10.5 mm pitch, 128 levels, 10 kHz updates at divider 4).
    pub fn openmpd_16x16() -> Board {
        let mut b = Board::grid("openmpd-16x16", 16, 16, 0.0105)
            .unwrap_or_else(|_| unreachable!("constant inputs"));
        b.max_update_rate_hz = Some(10_000.0);
        b.frame_format = FrameFormat::OpenMpd;
        b
    }

    /// Two OpenMPD 16×16 boards facing each other, `separation` m apart, centred on z = 0
    /// plane of the bottom board (bottom at z = 0 facing +z, top at z = separation facing −z).
    /// 512 transducers: the GS-PAT paper's setup.
    pub fn openmpd_pair(separation: f64) -> Board {
        let mut b = Self::openmpd_16x16();
        let top: Vec<Transducer> = b
            .transducers
            .iter()
            .map(|t| Transducer {
                position: [t.position[0], t.position[1], separation],
                normal: [0.0, 0.0, -1.0],
                ..*t
            })
            .collect();
        b.transducers.extend(top);
        b.name = "openmpd-pair-16x16".into();
        b.frame_format = FrameFormat::None;
        b
    }

    /// Board by preset name: `acoustobots-8x8` (alias `acoustobots`), `openmpd-16x16`
    /// (alias `openmpd`), `openmpd-pair`.
    pub fn preset(name: &str) -> Result<Board> {
        match name {
            "acoustobots-8x8" | "acoustobots" => Ok(Self::acoustobots_8x8()),
            "openmpd-16x16" | "openmpd" => Ok(Self::openmpd_16x16()),
            "openmpd-pair" => Ok(Self::openmpd_pair(0.2388)),
            other => Err(AcousticsError::InvalidBoard(format!(
                "unknown preset `{other}` (acoustobots-8x8, openmpd-16x16, openmpd-pair)"
            ))),
        }
    }

    /// Parses a board file (format in the module docs).
    pub fn from_json_str(s: &str) -> Result<Board> {
        let f: BoardFile = serde_json::from_str(s).map_err(|e| AcousticsError::Load {
            path: "<board json>".into(),
            reason: e.to_string(),
        })?;
        let mut transducers = f.transducers;
        if let Some(g) = f.grid {
            if !transducers.is_empty() {
                return Err(AcousticsError::InvalidBoard(
                    "give either `grid` or `transducers`, not both".into(),
                ));
            }
            transducers = Board::grid("", g.nx, g.ny, g.pitch)?.transducers;
        }
        let b = Board {
            name: if f.name.is_empty() {
                "custom".into()
            } else {
                f.name
            },
            transducers,
            phase_levels: f.phase_levels,
            amplitude_levels: f.amplitude_levels,
            max_update_rate_hz: f.max_update_rate_hz,
            frame_format: f.frame_format,
        };
        b.validate()?;
        Ok(b)
    }

    /// Loads a board file from disk (a regular file of at most [`MAX_BOARD_FILE_BYTES`]).
    pub fn load(path: &std::path::Path) -> Result<Board> {
        let s =
            userfile::read_text(path, MAX_BOARD_FILE_BYTES).map_err(|e| AcousticsError::Load {
                path: path.display().to_string(),
                reason: e.to_string(),
            })?;
        Self::from_json_str(&s).map_err(|e| match e {
            AcousticsError::Load { reason, .. } => AcousticsError::Load {
                path: path.display().to_string(),
                reason,
            },
            other => other,
        })
    }

    /// Writes the board as an explicit board file (JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks positions finite, normals unit, gains in (0,1], levels ≥ 2, rate > 0.
    pub fn validate(&self) -> Result<()> {
        if self.transducers.is_empty() || self.transducers.len() > MAX_TRANSDUCERS {
            return Err(AcousticsError::InvalidBoard(format!(
                "{} transducers: expected 1 to {MAX_TRANSDUCERS}",
                self.transducers.len()
            )));
        }
        if self.phase_levels < 2 || self.amplitude_levels < 2 {
            return Err(AcousticsError::InvalidBoard("levels must be ≥ 2".into()));
        }
        if self.frame_format == FrameFormat::AcoustoBots && self.phase_levels > 128 {
            return Err(AcousticsError::InvalidBoard(
                "acoustobots frame needs phase_levels ≤ 128 (bit 7 of byte 0 is the flag)".into(),
            ));
        }
        if matches!(
            self.frame_format,
            FrameFormat::AcoustoBots | FrameFormat::OpenMpd
        ) && (self.phase_levels > 256 || self.amplitude_levels > 256)
        {
            return Err(AcousticsError::InvalidBoard(
                "byte frames need levels ≤ 256".into(),
            ));
        }
        if let Some(r) = self.max_update_rate_hz {
            crate::error::positive("max_update_rate_hz", r)?;
        }
        for (i, t) in self.transducers.iter().enumerate() {
            if !t.position.iter().all(|v| v.is_finite()) {
                return Err(AcousticsError::InvalidBoard(format!(
                    "transducer {i}: position not finite"
                )));
            }
            let n = Vector3::from(t.normal).norm();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
                return Err(AcousticsError::InvalidBoard(format!(
                    "transducer {i}: normal must be a unit vector (|n| = {n})"
                )));
            }
            let tau = std::f64::consts::TAU;
            if !(t.amplitude_gain > 0.0 && t.amplitude_gain <= 1.0 && t.phase_offset.abs() <= tau) {
                return Err(AcousticsError::InvalidBoard(format!(
                    "transducer {i}: expected amplitude_gain in (0, 1] and phase_offset in [−2π, 2π] rad, got {} and {}",
                    t.amplitude_gain, t.phase_offset
                )));
            }
        }
        self.check_spacing()
    }

    /// No two transducers closer than [`MIN_TRANSDUCER_SPACING`]: two at one place are a typo.
    fn check_spacing(&self) -> Result<()> {
        let ts = &self.transducers;
        for (i, a) in ts.iter().enumerate() {
            for (j, b) in ts.iter().enumerate().skip(i + 1) {
                let d = Vector3::from(a.position) - Vector3::from(b.position);
                if d.norm() < MIN_TRANSDUCER_SPACING {
                    return Err(AcousticsError::InvalidBoard(format!(
                        "transducers {i} and {j} are {:.2e} m apart: expected at least {MIN_TRANSDUCER_SPACING} m",
                        d.norm()
                    )));
                }
            }
        }
        Ok(())
    }

    /// Number of transducers.
    pub fn len(&self) -> usize {
        self.transducers.len()
    }
    /// True when the board has no transducers.
    pub fn is_empty(&self) -> bool {
        self.transducers.is_empty()
    }
    /// Mean of transducer positions.
    pub fn centre(&self) -> [f64; 3] {
        let n = self.transducers.len().max(1) as f64;
        let mut c = [0.0; 3];
        for t in &self.transducers {
            for (ci, pi) in c.iter_mut().zip(t.position) {
                *ci += pi / n;
            }
        }
        c
    }
}
