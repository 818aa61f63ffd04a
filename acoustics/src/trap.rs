//! Traps and the trap planner: which focus puts the bead's equilibrium at a commanded height,
//! and which heights can be held at all, with their stiffness and holding accelerations.
//!
//! The board is taken upright (gravity along −z of the array frame). The equilibrium and every
//! limit are found from the force field itself (no fixed offsets): the bead sits where the
//! axial radiation force balances its weight, usually below the focus.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::board::Board;
use crate::error::{AcousticsError, Result};
use crate::field::{Activation, ArrayField};
use crate::frame::{dequantise, quantise, QuantiseOptions};
use crate::gorkov::{Gorkov, Particle};
use crate::gspat::{GsPat, GsPatOptions};
use crate::medium::Acoustic;
use crate::signature::Signature;

/// Standard gravity, m/s².
pub const G0: f64 = 9.80665;

/// Everything a trap depends on.
#[derive(Debug, Clone)]
pub struct TrapModel {
    pub board: Board,
    pub model: Acoustic,
    pub particle: Particle,
    pub signature: Signature,
    /// Quantise phases/amplitudes to the board's levels (what the board really emits).
    pub quantise: bool,
    pub gravity: f64,
    gorkov: Gorkov,
    solver: GsPat,
}

/// One trap: focus, the activations emitted, and the field they make.
#[derive(Debug, Clone)]
pub struct Trap {
    pub focus: [f64; 3],
    /// Emitted activations (signature and quantisation included).
    pub activations: Vec<Activation>,
    pub field: ArrayField,
}

/// What the planner says about one commanded height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeightReport {
    /// Commanded bead height h*, m (array frame z).
    pub height: f64,
    pub holdable: bool,
    /// Why not, when not holdable.
    pub reason: Option<String>,
    /// Focus that puts the equilibrium at h* (m), when found.
    pub focus_z: Option<f64>,
    pub equilibrium_z: Option<f64>,
    /// focus − equilibrium, m (> 0: the bead hangs below the focus).
    pub sag: Option<f64>,
    /// Restoring stiffness −∂F_i/∂x_i at the equilibrium, N/m (x, y, z).
    pub stiffness: Option<[f64; 3]>,
    /// Natural frequencies √(k/m)/2π, Hz (x, y, z).
    pub frequency_hz: Option<[f64; 3]>,
    /// Largest upward array acceleration held (quasi-static), m/s².
    pub accel_up: Option<f64>,
    /// Largest downward array acceleration held, m/s² (> g means the trap can pull down).
    pub accel_down: Option<f64>,
    /// Largest lateral accelerations held along x and y, m/s².
    pub accel_lateral: Option<[f64; 2]>,
    /// |p| at the focus, Pa.
    pub focus_pressure: Option<f64>,
}

impl TrapModel {
    /// A trap model with gravity G0 and quantisation on.
    pub fn new(
        board: Board,
        model: Acoustic,
        particle: Particle,
        signature: Signature,
    ) -> Result<TrapModel> {
        let gorkov = Gorkov::new(&particle, &model)?;
        let solver = GsPat::new(&board, &model)?;
        Ok(TrapModel {
            board,
            model,
            particle,
            signature,
            quantise: true,
            gravity: G0,
            gorkov,
            solver,
        })
    }

    /// Gor'kov coefficients in use.
    pub fn gorkov(&self) -> &Gorkov {
        &self.gorkov
    }

    /// Emitted activations for a single focus: GS-PAT for one point (phase-only), the signature
    /// added, quantised and dequantised when `quantise` is set.
    pub fn activations(&mut self, focus: [f64; 3]) -> Result<Vec<Activation>> {
        let mut acts = self
            .solver
            .solve(&[focus], &[1000.0], &GsPatOptions::default())?;
        let sig = self.signature.phases(&self.board, [focus[0], focus[1]]);
        for (a, s) in acts.iter_mut().zip(sig) {
            a.phase += s;
        }
        if self.quantise {
            let q = quantise(&self.board, &acts, QuantiseOptions::default())?;
            acts = dequantise(&self.board, &q, QuantiseOptions::default())?;
        }
        Ok(acts)
    }

    /// The trap for a focus.
    pub fn trap(&mut self, focus: [f64; 3]) -> Result<Trap> {
        let activations = self.activations(focus)?;
        let field = ArrayField::new(&self.board, &self.model, &activations)?;
        Ok(Trap {
            focus,
            activations,
            field,
        })
    }

    fn weight(&self) -> f64 {
        self.particle.mass() * self.gravity
    }

    /// Net axial force (radiation − weight) at (x, y, z).
    fn net_z(&self, field: &ArrayField, r: [f64; 3]) -> Result<f64> {
        Ok(self.gorkov.force_at(field, r)?[2] - self.weight())
    }

    /// The stable axial equilibrium nearest the focus, on the vertical through (x, y).
    /// Searches z ∈ [focus − 0.75λ, focus + 0.4λ].
    pub fn equilibrium(&self, trap: &Trap, xy: [f64; 2]) -> Result<Option<f64>> {
        let lam = self.model.wavelength();
        let zf = trap.focus[2];
        let lo = (zf - 0.75 * lam).max(self.particle.radius * 1.01);
        let hi = zf + 0.4 * lam;
        let n = 120;
        let mut best: Option<f64> = None;
        let mut z_prev = lo;
        let mut f_prev = self.net_z(&trap.field, [xy[0], xy[1], lo])?;
        for i in 1..=n {
            let z = lo + (hi - lo) * i as f64 / n as f64;
            let f = self.net_z(&trap.field, [xy[0], xy[1], z])?;
            if f_prev > 0.0 && f <= 0.0 {
                // stable crossing (net force up below, down above): bisect
                let (mut a, mut b) = (z_prev, z);
                // 40 halvings of the 61 µm scan step: below f64's resolution of z
                for _ in 0..40 {
                    let m = 0.5 * (a + b);
                    if self.net_z(&trap.field, [xy[0], xy[1], m])? > 0.0 {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                let root = 0.5 * (a + b);
                if best.is_none_or(|bz| (root - zf).abs() < (bz - zf).abs()) {
                    best = Some(root);
                }
            }
            z_prev = z;
            f_prev = f;
        }
        Ok(best)
    }

    /// Finds the focus height whose trap has its stable equilibrium at `height` (on the
    /// board axis through the centre). Returns (trap, equilibrium z).
    pub fn plan(&mut self, height: f64) -> Result<(Trap, f64)> {
        crate::error::positive("height", height)?;
        let quantised = self.quantise;
        // Root-find on the continuous phases (quantisation makes eq(z_f) a staircase), then
        // evaluate the quantised trap the board really emits at that focus.
        self.quantise = false;
        let found = self.plan_continuous(height);
        self.quantise = quantised;
        let (trap, eq) = found?;
        if !quantised {
            return Ok((trap, eq));
        }
        let c = self.board.centre();
        let qt = self.trap(trap.focus)?;
        match self.equilibrium(&qt, [c[0], c[1]])? {
            Some(qeq) => Ok((qt, qeq)),
            None => Err(AcousticsError::NoSolution(format!(
                "the quantised trap at focus {:.2} mm has no stable equilibrium",
                trap.focus[2] * 1e3
            ))),
        }
    }

    fn plan_continuous(&mut self, height: f64) -> Result<(Trap, f64)> {
        let c = self.board.centre();
        let mut zf = height;
        let mut last_err = f64::INFINITY;
        for _ in 0..40 {
            let trap = self.trap([c[0], c[1], zf])?;
            let eq = self.equilibrium(&trap, [c[0], c[1]])?.ok_or_else(|| {
                AcousticsError::NoSolution(format!(
                    "no stable axial equilibrium near a focus at {:.2} mm: the axial radiation force \
                     never balances the weight",
                    zf * 1e3
                ))
            })?;
            let err = height - eq;
            if err.abs() < 1e-8 {
                return Ok((trap, eq));
            }
            last_err = err;
            zf += err;
            if !(zf > 0.0 && zf < 1.0) {
                break;
            }
        }
        Err(AcousticsError::NoSolution(format!(
            "focus search for height {:.2} mm did not converge (last error {:.3} mm)",
            height * 1e3,
            last_err * 1e3
        )))
    }

    /// Stiffness matrix ∂F/∂x at `r` for `trap`.
    pub fn stiffness(&self, trap: &Trap, r: [f64; 3]) -> Result<Matrix3<f64>> {
        self.gorkov.stiffness_at(&trap.field, r)
    }

    /// Quasi-static holding accelerations at the equilibrium `eq` of `trap`:
    /// (up, down, [lateral x, lateral y]).
    pub fn holding(&self, trap: &Trap, eq: [f64; 3]) -> Result<(f64, f64, [f64; 2])> {
        let m = self.particle.mass();
        let lam = self.model.wavelength();
        let steps = 200;
        let span = 0.6 * lam;
        // Up: the bead lags below; net upward force available.
        let mut up: f64 = 0.0;
        for i in 1..=steps {
            let z = eq[2] - span * i as f64 / steps as f64;
            if z <= self.particle.radius {
                break;
            }
            let f = self.net_z(&trap.field, [eq[0], eq[1], z])?;
            if f <= 0.0 {
                break;
            }
            up = up.max(f / m);
        }
        // Down: the bead rises; downward restoring force available (gravity included).
        let mut down: f64 = 0.0;
        for i in 1..=steps {
            let z = eq[2] + span * i as f64 / steps as f64;
            let f = -self.net_z(&trap.field, [eq[0], eq[1], z])?;
            if f <= 0.0 {
                break;
            }
            down = down.max(f / m);
        }
        // Lateral: displace along x or y, let the bead re-settle axially, take the restoring force.
        let mut lat = [0.0f64; 2];
        for (axis, l) in lat.iter_mut().enumerate() {
            let mut z = eq[2];
            for i in 1..=steps {
                let s = span * i as f64 / steps as f64;
                let mut r = eq;
                r[axis] += s;
                // re-settle axially within ±λ/8 of the last z
                let w = lam / 8.0;
                let (mut a, mut b) = (z - w, z + w);
                let fa = self.net_z(&trap.field, [r[0], r[1], a])?;
                let fb = self.net_z(&trap.field, [r[0], r[1], b])?;
                if !(fa > 0.0 && fb < 0.0) {
                    break; // the weight can no longer be held here
                }
                // 24 halvings of λ/4: 0.13 nm, far below what moves the force
                for _ in 0..24 {
                    let mid = 0.5 * (a + b);
                    let r3 = [r[0], r[1], mid];
                    if self.net_z(&trap.field, r3)? > 0.0 {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
                z = 0.5 * (a + b);
                r[2] = z;
                let f = -self.gorkov.force_at(&trap.field, r)?[axis];
                if f <= 0.0 {
                    break;
                }
                *l = l.max(f / m);
            }
        }
        Ok((up, down, lat))
    }

    /// Full report for one commanded height. Never fails for physics reasons: an unholdable
    /// height comes back with `holdable = false` and the reason.
    pub fn report(&mut self, height: f64) -> Result<HeightReport> {
        let mut rep = HeightReport {
            height,
            holdable: false,
            reason: None,
            focus_z: None,
            equilibrium_z: None,
            sag: None,
            stiffness: None,
            frequency_hz: None,
            accel_up: None,
            accel_down: None,
            accel_lateral: None,
            focus_pressure: None,
        };
        if !(height.is_finite() && height > self.particle.radius) {
            rep.reason = Some("height must exceed the bead radius".into());
            return Ok(rep);
        }
        let (trap, eq) = match self.plan(height) {
            Ok(v) => v,
            Err(AcousticsError::NoSolution(s)) => {
                rep.reason = Some(s);
                return Ok(rep);
            }
            Err(e) => return Err(e),
        };
        let c = self.board.centre();
        let r = [c[0], c[1], eq];
        rep.focus_z = Some(trap.focus[2]);
        rep.equilibrium_z = Some(eq);
        rep.sag = Some(trap.focus[2] - eq);
        rep.focus_pressure = Some(trap.field.pressure(trap.focus).norm());
        let j = self.stiffness(&trap, r)?;
        let k = [-j[(0, 0)], -j[(1, 1)], -j[(2, 2)]];
        let m = self.particle.mass();
        rep.stiffness = Some(k);
        rep.frequency_hz = Some(k.map(|ki| {
            if ki > 0.0 {
                (ki / m).sqrt() / (2.0 * std::f64::consts::PI)
            } else {
                0.0
            }
        }));
        let (up, down, lat) = self.holding(&trap, r)?;
        rep.accel_up = Some(up);
        rep.accel_down = Some(down);
        rep.accel_lateral = Some(lat);
        let sym = 0.5 * (j + j.transpose());
        let eig = sym.symmetric_eigenvalues();
        if eig.iter().any(|&e| e >= 0.0) {
            rep.reason = Some(format!(
                "equilibrium not stable in all directions (stiffness eigenvalues {:.3e}, {:.3e}, {:.3e} N/m)",
                -eig[0], -eig[1], -eig[2]
            ));
        } else if up <= 0.0 || down <= 0.0 || lat.iter().any(|&a| a <= 0.0) {
            rep.reason = Some("no holding margin in some direction".into());
        } else {
            rep.holdable = true;
        }
        Ok(rep)
    }

    /// Reports for every height in `heights`.
    pub fn table(&mut self, heights: &[f64]) -> Result<Vec<HeightReport>> {
        heights.iter().map(|&h| self.report(h)).collect()
    }
}

/// The 1–10 cm range in 1 cm steps.
pub fn standard_heights() -> Vec<f64> {
    (1..=10).map(|i| i as f64 * 0.01).collect()
}
