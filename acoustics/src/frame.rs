//! Quantisation to the board's levels and the board's wire frame (physics.md §6).
//!
//! Commanded phase = emitted phase − the channel's `phase_offset`; phase byte
//! = round(φ/2π · L) mod L. Amplitude as PWM duty: duty = asin(A)/π ∈ [0, ½],
//! byte = round(L_A · duty) (the fundamental of a duty-D square wave is ∝ sin(πD), so byte
//! L_A/2 is full power: 64 on the AcoustoBots board). A pulse shorter than 50 % moves its centre,
//! i.e. its phase, by (L_A/2 − byte)/2 amplitude levels; with `duty_phase_compensation` the phase
//! byte is advanced by that amount (as OpenMPD does) and [`dequantise`] models the board
//! undoing it. The firmware's sign convention for that shift is not published: if it differs,
//! turn compensation off.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::board::{Board, FrameFormat};
use crate::error::{AcousticsError, Result};
use crate::field::Activation;

/// Bytes ready for a board: one phase level and one amplitude level per transducer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Quantised {
    pub phase: Vec<u8>,
    pub amplitude: Vec<u8>,
}

/// Quantisation options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QuantiseOptions {
    pub duty_phase_compensation: bool,
}

impl Default for QuantiseOptions {
    fn default() -> Self {
        QuantiseOptions {
            duty_phase_compensation: true,
        }
    }
}

fn wrap_level(v: f64, levels: u32) -> u32 {
    let l = levels as f64;
    let r = v.round().rem_euclid(l);
    (r as u32) % levels
}

/// Quantises emitted activations for `board`.
pub fn quantise(board: &Board, emitted: &[Activation], opts: QuantiseOptions) -> Result<Quantised> {
    if emitted.len() != board.len() {
        return Err(AcousticsError::LengthMismatch {
            context: "activations vs transducers (quantise)",
            expected: board.len(),
            got: emitted.len(),
        });
    }
    if board.phase_levels > 256 || board.amplitude_levels > 510 {
        return Err(AcousticsError::InvalidBoard(
            "levels do not fit one byte per transducer".into(),
        ));
    }
    let lp = board.phase_levels as f64;
    let la = board.amplitude_levels as f64;
    let mut q = Quantised {
        phase: Vec::with_capacity(board.len()),
        amplitude: Vec::with_capacity(board.len()),
    };
    for (t, a) in board.transducers.iter().zip(emitted) {
        if !(a.phase.is_finite() && a.amplitude.is_finite()) {
            return Err(AcousticsError::NonFinite {
                context: "activation given to quantise".into(),
            });
        }
        let amp = a.amplitude.clamp(0.0, 1.0);
        let duty = amp.asin() / PI;
        let ab = (la * duty).round().clamp(0.0, la / 2.0);
        let mut level = (a.phase - t.phase_offset) / (2.0 * PI) * lp;
        if opts.duty_phase_compensation {
            level += (la / 2.0 - ab) / 2.0 * lp / la;
        }
        q.phase.push(wrap_level(level, board.phase_levels) as u8);
        q.amplitude.push(ab as u8);
    }
    Ok(q)
}

/// What the board emits for quantised bytes (phase offsets and duty shift included).
pub fn dequantise(board: &Board, q: &Quantised, opts: QuantiseOptions) -> Result<Vec<Activation>> {
    if q.phase.len() != board.len() || q.amplitude.len() != board.len() {
        return Err(AcousticsError::LengthMismatch {
            context: "quantised bytes vs transducers",
            expected: board.len(),
            got: q.phase.len().min(q.amplitude.len()),
        });
    }
    let lp = board.phase_levels as f64;
    let la = board.amplitude_levels as f64;
    Ok(board
        .transducers
        .iter()
        .zip(q.phase.iter().zip(&q.amplitude))
        .map(|(t, (&pb, &ab))| {
            let ab = (ab as f64).min(la / 2.0);
            let mut level = pb as f64;
            if opts.duty_phase_compensation {
                level -= (la / 2.0 - ab) / 2.0 * lp / la;
            }
            Activation {
                amplitude: (PI * ab / la).sin().clamp(0.0, 1.0),
                phase: level / lp * 2.0 * PI + t.phase_offset,
            }
        })
        .collect())
}

/// The board's wire frame. AcoustoBots: N phase bytes then N amplitude bytes, +128 on byte 0.
pub fn wire_frame(board: &Board, q: &Quantised) -> Result<Vec<u8>> {
    if q.phase.len() != board.len() || q.amplitude.len() != board.len() {
        return Err(AcousticsError::LengthMismatch {
            context: "quantised bytes vs transducers (frame)",
            expected: board.len(),
            got: q.phase.len(),
        });
    }
    match board.frame_format {
        FrameFormat::None => Err(AcousticsError::InvalidBoard(format!(
            "board `{}` has no wire frame format",
            board.name
        ))),
        FrameFormat::AcoustoBots | FrameFormat::OpenMpd => {
            let mut f = Vec::with_capacity(2 * board.len());
            f.extend_from_slice(&q.phase);
            f.extend_from_slice(&q.amplitude);
            if board.frame_format == FrameFormat::AcoustoBots {
                if f[0] >= 128 {
                    return Err(AcousticsError::InvalidBoard(
                        "phase byte 0 ≥ 128 collides with the start flag".into(),
                    ));
                }
                f[0] += 128;
            }
            Ok(f)
        }
    }
}

/// The frame that switches `board` off: every amplitude 0 (phases 0).
pub fn off_frame(board: &Board) -> Result<Vec<u8>> {
    let zero = Quantised {
        phase: vec![0; board.len()],
        amplitude: vec![0; board.len()],
    };
    wire_frame(board, &zero)
}

/// Lower-case hex of a frame.
pub fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
