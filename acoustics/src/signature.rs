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

impl Signature {
    /// Parses `none`, `twin`, `twin:<angle deg>`, `vortex`, `vortex:<charge>`.
    pub fn parse(s: &str) -> Result<Signature> {
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        let bad = |value: f64| AcousticsError::InvalidParameter {
            name: "signature",
            value,
            reason: "expected none | twin[:angle_deg] | vortex[:charge]",
        };
        match (kind, arg) {
            ("none", None) => Ok(Signature::None),
            ("twin", None) => Ok(Signature::Twin { angle: 0.0 }),
            ("twin", Some(a)) => {
                let deg: f64 = a.trim().parse().map_err(|_| bad(f64::NAN))?;
                if !deg.is_finite() {
                    return Err(bad(deg));
                }
                Ok(Signature::Twin {
                    angle: deg.to_radians(),
                })
            }
            ("vortex", None) => Ok(Signature::Vortex { charge: 1 }),
            ("vortex", Some(a)) => {
                let c: i32 = a.trim().parse().map_err(|_| bad(f64::NAN))?;
                Ok(Signature::Vortex { charge: c })
            }
            _ => Err(bad(f64::NAN)),
        }
    }

    /// The phase this signature adds to each transducer of `board` for a focus whose
    /// projection on the board is (cx, cy).
    pub fn phases(&self, board: &Board, centre: [f64; 2]) -> Vec<f64> {
        board
            .transducers
            .iter()
            .map(|t| {
                let dx = t.position[0] - centre[0];
                let dy = t.position[1] - centre[1];
                match *self {
                    Signature::None => 0.0,
                    Signature::Twin { angle } => {
                        if dx * angle.cos() + dy * angle.sin() > 0.0 {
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
