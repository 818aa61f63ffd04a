//! Levitation signatures: the phase patterns added to a focus to make a trap (physics.md §4).

use serde::{Deserialize, Serialize};

use crate::board::Board;
use crate::error::{AcousticsError, Result};

/// A levitation signature. Its centre is the focus's projection on the board plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Signature {
    /// A plain focus (no trap from one side).
    None,
    /// Twin trap: +π on one half. `angle` (rad, from +x in the board plane) is the direction
    /// across the dividing line: transducers with (p − c)·(cos α, sin α) > 0 get +π.
    /// angle 0 → the halves are x < c_x and x > c_x, the pressure node is the plane x = c_x.
    Twin { angle: f64 },
    /// Vortex trap of topological charge `charge`: phase += charge · atan2(y − c_y, x − c_x).
    Vortex { charge: i32 },
}

impl Default for Signature {
    fn default() -> Self {
        Signature::Twin { angle: 0.0 }
    }
}

/// Largest vortex charge: the phase winds |l| turns round the board, which the 28 (8×8) or 60
/// (16×16) transducers of its edge sample only while |l| stays well below half their count.
pub const MAX_VORTEX_CHARGE: i32 = 16;

impl Signature {
    /// Parses `none`, `twin`, `twin:<angle deg>`, `vortex`, `vortex:<charge>`.
    pub fn parse(s: &str) -> Result<Signature> {
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        let bad = |expected| AcousticsError::Unknown {
            what: "signature",
            given: s.to_string(),
            expected,
        };
        match (kind, arg) {
            ("none", None) => Ok(Signature::None),
            ("twin", None) => Ok(Signature::Twin { angle: 0.0 }),
            ("twin", Some(a)) => {
                let deg = a.trim().parse::<f64>().ok().filter(|d| d.abs() <= 360.0);
                let deg =
                    deg.ok_or_else(|| bad("twin:ANGLE with the angle in degrees, −360 to 360"))?;
                Ok(Signature::Twin {
                    angle: deg.to_radians(),
                })
            }
            ("vortex", None) => Ok(Signature::Vortex { charge: 1 }),
            ("vortex", Some(a)) => {
                let c = a
                    .trim()
                    .parse::<i32>()
                    .ok()
                    .filter(|c| c.abs() <= MAX_VORTEX_CHARGE);
                let c = c.ok_or_else(|| bad("vortex:CHARGE with an integer charge, −16 to 16"))?;
                Ok(Signature::Vortex { charge: c })
            }
            _ => Err(bad("none, twin[:angle_deg] or vortex[:charge]")),
        }
    }

    /// The phase this signature adds to each transducer of `board` for a focus whose
    /// projection on the board is (cx, cy).
    pub fn phases(&self, board: &Board, centre: [f64; 2]) -> Vec<f64> {
        // The twin's dividing line once, not per transducer (a solve at every focus move).
        let (cos, sin) = match *self {
            Signature::Twin { angle } => (angle.cos(), angle.sin()),
            _ => (1.0, 0.0),
        };
        board
            .transducers
            .iter()
            .map(|t| {
                let dx = t.position[0] - centre[0];
                let dy = t.position[1] - centre[1];
                match *self {
                    Signature::None => 0.0,
                    Signature::Twin { .. } => {
                        if dx * cos + dy * sin > 0.0 {
                            std::f64::consts::PI
                        } else {
                            0.0
                        }
                    }
                    Signature::Vortex { charge } => charge as f64 * dy.atan2(dx),
                }
            })
            .collect()
    }
}
