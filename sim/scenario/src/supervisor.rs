//! The safety supervisor's settings (`[supervisor]`).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Gate the robot's speed on the trap margin (false: only watch and report).
    pub gate: bool,
    /// Smallest margin (1 − demand/hold) allowed before the gate slows the robot.
    pub min_margin: f64,
    /// How far ahead (m) to look for bumps on the robot's heading.
    pub lookahead: f64,
    /// Peak |p| allowed at the probe points (Pa). Default 503 Pa peak = 356 Pa rms = 145 dB re
    /// 20 µPa: the ACGIH ceiling for airborne ultrasound (25–100 kHz) without coupling to the
    /// body; their 115 dB ceiling applies where skin could touch a coupling medium.
    pub pressure_limit: f64,
    /// Probe ring: height above the board and radius (m).
    pub probe_height: f64,
    pub probe_radius: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            gate: true,
            min_margin: 0.3,
            lookahead: 0.3,
            pressure_limit: 503.0,
            probe_height: 0.15,
            probe_radius: 0.05,
        }
    }
}
