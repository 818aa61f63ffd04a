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
    if v.abs() < 1e15 {
        // The same integer as below, without the two library calls plain x86-64 makes.
        return (round_small(v) as i64).rem_euclid(levels as i64) as u32;
    }
    let l = levels as f64;
    let r = v.round().rem_euclid(l);
    (r as u32) % levels
}

/// `x.round()` (half away from zero) for |x| < 2⁵², which x86-64 without SSE4.1 calls the
/// library for: x − trunc(x) is exact there, so the tie test is too.
fn round_small(x: f64) -> f64 {
    let t = x as i64 as f64;
    let r = if (x - t).abs() >= 0.5 {
        t + x.signum()
    } else {
        t
    };
    r.copysign(x)
}

/// asin(A)/π, the PWM duty of amplitude A ∈ [0, 1]; ½ exactly at full drive (asin(1) and π
/// are the doubles nearest π/2 and π), without the library call most transducers would make.
fn duty(amp: f64) -> f64 {
    if amp == 1.0 {
        0.5
    } else {
        amp.asin() / PI
    }
}

/// sin(π·ab/L_A), the amplitude of duty byte `ab`: 1 exactly at full duty (sin is 1 to the
/// last bit within 1e-8 of π/2), without the library call.
fn amplitude_of(ab: f64, la: f64) -> f64 {
    if 2.0 * ab == la {
        1.0
    } else {
        (PI * ab / la).sin().clamp(0.0, 1.0)
    }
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
    // Most frames give every transducer one amplitude: its byte and phase shift once.
    let mut last: Option<(u64, f64, f64)> = None;
    for (t, a) in board.transducers.iter().zip(emitted) {
        if !(a.phase.is_finite() && a.amplitude.is_finite()) {
            return Err(AcousticsError::NonFinite {
                context: "activation given to quantise".into(),
            });
        }
        let (ab, shift) = match last {
            Some((bits, ab, shift)) if bits == a.amplitude.to_bits() => (ab, shift),
            _ => {
                let amp = a.amplitude.clamp(0.0, 1.0);
                let ab = round_small(la * duty(amp)).clamp(0.0, la / 2.0);
                let shift = (la / 2.0 - ab) / 2.0 * lp / la;
                last = Some((a.amplitude.to_bits(), ab, shift));
                (ab, shift)
            }
        };
        let mut level = (a.phase - t.phase_offset) / (2.0 * PI) * lp;
        if opts.duty_phase_compensation {
            level += shift;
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
                amplitude: amplitude_of(ab, la),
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The shortcuts give the library's bits: round half away from zero (ties, signs, zeros,
    /// the edge of the exact range), the wrapped level, full duty and full amplitude.
    #[test]
    fn the_shortcuts_give_the_library_calls_bits() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -2.5,
            0.49999999999999994,
            -0.3,
            1e15 - 0.5,
        ];
        xs.extend((0..20_000).map(|_| rng.random_range(-3000.0..3000.0)));
        xs.extend((0..2_000).map(|_| rng.random_range(-1e14..1e14)));
        xs.extend((-600..600).map(|i| i as f64 * 0.5));
        for &x in &xs {
            assert_eq!(
                round_small(x).to_bits(),
                x.round().to_bits(),
                "round({x:e})"
            );
            for levels in [128, 100, 256, 7] {
                let l = levels as f64;
                let old = (x.round().rem_euclid(l) as u32) % levels;
                assert_eq!(wrap_level(x, levels), old, "wrap_level({x:e}, {levels})");
            }
        }
        assert_eq!(duty(1.0).to_bits(), (1.0f64.asin() / PI).to_bits());
        for la in (2..=510).step_by(2) {
            let la = la as f64;
            let ab = la / 2.0;
            let sin = (PI * ab / la).sin().clamp(0.0, 1.0);
            assert_eq!(amplitude_of(ab, la).to_bits(), sin.to_bits(), "levels {la}");
        }
    }
}
