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
use crate::gspat::GsPat;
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
    /// [`TrapModel::peak`] once found, for continuous and for quantised phases (clones made
    /// after it share it).
    peak: [Option<Option<(f64, f64)>>; 2],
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
            peak: [None; 2],
        })
    }

    /// Gor'kov coefficients in use.
    pub fn gorkov(&self) -> &Gorkov {
        &self.gorkov
    }

    /// Emitted activations for a single focus: GS-PAT's one-point solution (phase-only, in
    /// closed form: [`GsPat::single_focus`]), the signature added, quantised and dequantised
    /// when `quantise` is set.
    pub fn activations(&mut self, focus: [f64; 3]) -> Result<Vec<Activation>> {
        let mut acts = self.solver.single_focus(focus)?;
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

    /// Bisects a stable crossing of the net axial force in [a, b] (up below, down above).
    fn bisect_crossing(&self, field: &ArrayField, xy: [f64; 2], a: f64, b: f64) -> Result<f64> {
        let (mut a, mut b) = (a, b);
        // 40 halvings of the scan step: below f64's resolution of z
        for _ in 0..40 {
            let m = 0.5 * (a + b);
            if self.net_z(field, [xy[0], xy[1], m])? > 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        Ok(0.5 * (a + b))
    }

    /// The stable axial equilibrium of `trap` on the vertical through (x, y): the one nearest
    /// the focus within [focus − 0.75λ, focus + 0.4λ], else — a weak trap sags further — the
    /// highest one in the [`Self::SAG_SEARCH_WAVELENGTHS`] below that window (stepped at λ/32,
    /// then bisected). (The old window alone missed the sag of every trap above ≈ 43 mm on the 8×8
    /// board; its largest holdable sag is 2.5λ. Further down, a crossing belongs to the board's
    /// near field, not to this focus.)
    pub fn equilibrium(&self, trap: &Trap, xy: [f64; 2]) -> Result<Option<f64>> {
        self.equilibrium_near(trap, xy, trap.focus[2])
    }

    /// [`TrapModel::equilibrium`], choosing within the window the crossing nearest `z_ref`
    /// (a standing wave has one every λ/2: the quantised trap's should be the continuous one's).
    pub fn equilibrium_near(&self, trap: &Trap, xy: [f64; 2], z_ref: f64) -> Result<Option<f64>> {
        let lam = self.model.wavelength();
        let zf = trap.focus[2];
        let floor = self.particle.radius * 1.01;
        let lo = (zf - 0.75 * lam).max(floor);
        let hi = zf + 0.4 * lam;
        let n = 120;
        let step = (hi - lo) / n as f64;
        let mut best: Option<f64> = None;
        let mut z_prev = lo;
        let mut f_prev = self.net_z(&trap.field, [xy[0], xy[1], lo])?;
        for i in 1..=n {
            let z = lo + (hi - lo) * i as f64 / n as f64;
            let f = self.net_z(&trap.field, [xy[0], xy[1], z])?;
            if f_prev > 0.0 && f <= 0.0 {
                // stable crossing (net force up below, down above)
                let root = self.bisect_crossing(&trap.field, xy, z_prev, z)?;
                if best.is_none_or(|bz| (root - z_ref).abs() < (bz - z_ref).abs()) {
                    best = Some(root);
                }
            }
            z_prev = z;
            f_prev = f;
        }
        if best.is_some() || step <= 0.0 {
            return Ok(best);
        }
        // Below the window, stepping down at λ/32 (the crossing is then bisected; tests/trap_range.rs
        // checks against a 0.05 mm scan): the first stable crossing met is the highest.
        let step = lam / 32.0;
        let bottom = (lo - Self::SAG_SEARCH_WAVELENGTHS * lam).max(floor);
        let (mut z_hi, mut f_hi) = (lo, self.net_z(&trap.field, [xy[0], xy[1], lo])?);
        while z_hi - step > bottom {
            let z = z_hi - step;
            let f = self.net_z(&trap.field, [xy[0], xy[1], z])?;
            if f > 0.0 && f_hi <= 0.0 {
                return Ok(Some(self.bisect_crossing(&trap.field, xy, z, z_hi)?));
            }
            (z_hi, f_hi) = (z, f);
        }
        Ok(None)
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
        if (eq - height).abs() > 1e-6 {
            return Err(AcousticsError::NoSolution(format!(
                "the focus search for {:.2} mm ended at an equilibrium of {:.2} mm",
                height * 1e3,
                eq * 1e3
            )));
        }
        if !quantised {
            return Ok((trap, eq));
        }
        let c = self.board.centre();
        let qt = self.trap(trap.focus)?;
        match self.equilibrium_near(&qt, [c[0], c[1]], eq)? {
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
        let (mut last_err, mut stalled) = (f64::INFINITY, 0);
        for _ in 0..40 {
            let trap = self.trap([c[0], c[1], zf])?;
            let Some(eq) = self.equilibrium(&trap, [c[0], c[1]])? else {
                break;
            };
            let err = height - eq;
            if err.abs() < 1e-8 {
                return Ok((trap, eq));
            }
            // Near the top the step converges slowly or not at all: leave it to the scan.
            stalled = if err.abs() > 0.5 * last_err {
                stalled + 1
            } else {
                0
            };
            if stalled >= 3 {
                break;
            }
            last_err = err.abs();
            zf += err;
            if !(zf > 0.0 && zf < 1.0) {
                break;
            }
        }
        // Near the top of the range the equilibrium hardly follows the focus (and then falls
        // as the trap weakens), so the step above overshoots: scan the foci instead.
        self.plan_by_scan(height)
    }

    /// How far below the equilibrium search's window (in wavelengths) a sagging trap is followed.
    pub const SAG_SEARCH_WAVELENGTHS: f64 = 4.0;

    /// Focus spacing of the scan in [`TrapModel::plan_by_scan`] and [`TrapModel::holdable_range`] (m).
    pub const FOCUS_SCAN_STEP: f64 = 1e-3;
    /// Highest focus scanned (m).
    pub const FOCUS_SCAN_TOP: f64 = 0.25;
    /// The scan stops this far (m) above the focus of the highest equilibrium seen.
    pub const FOCUS_SCAN_PAST: f64 = 0.02;

    /// The equilibrium of the trap focused at `zf` on the board's axis, if it has one.
    pub fn equilibrium_for(&mut self, zf: f64) -> Result<Option<(Trap, f64)>> {
        let c = self.board.centre();
        let trap = self.trap([c[0], c[1], zf])?;
        Ok(self.equilibrium(&trap, [c[0], c[1]])?.map(|eq| (trap, eq)))
    }

    /// The lowest focus at or above `height` whose equilibrium reaches `height`: foci scanned
    /// upwards every [`Self::FOCUS_SCAN_STEP`], the crossing then bisected.
    fn plan_by_scan(&mut self, height: f64) -> Result<(Trap, f64)> {
        let peak = self.peak()?;
        if peak.is_none_or(|(h, _)| height > h) {
            return Err(self.unreachable(height, peak));
        }
        // Near the board a trap sits above its focus: the focus for `height` may lie below it.
        if let Some(found) = self.plan_below(height)? {
            return Ok(found);
        }
        let mut prev: Option<f64> = None;
        let mut zf = height;
        let mut misses = 0u32;
        while zf <= Self::FOCUS_SCAN_TOP
            && f64::from(misses) * Self::FOCUS_SCAN_STEP <= Self::FOCUS_SCAN_PAST
        {
            match self.equilibrium_for(zf)? {
                Some((_, eq)) if eq >= height => return self.bisect_focus(height, prev, zf),
                Some(_) => {
                    prev = Some(zf);
                    misses = 0;
                }
                None => {
                    prev = None;
                    misses += 1;
                }
            }
            zf += Self::FOCUS_SCAN_STEP;
        }
        Err(self.unreachable(height, peak))
    }

    /// Why no focus holds `height`, given the highest equilibrium of any focus.
    fn unreachable(&self, height: f64, peak: Option<(f64, f64)>) -> AcousticsError {
        AcousticsError::NoSolution(match peak {
            Some((h, f)) => format!(
                "no focus holds {:.2} mm: the highest stable axial equilibrium of any focus is \
                 {:.2} mm (focus {:.1} mm)",
                height * 1e3,
                h * 1e3,
                f * 1e3
            ),
            None => "no stable axial equilibrium near a focus at any height: the axial radiation \
                     force never balances the weight"
                .into(),
        })
    }

    /// When the trap focused at `height` sits above it, the lower focus whose equilibrium is
    /// `height` (scanned down, then bisected); `None` when the trap there does not sit above.
    fn plan_below(&mut self, height: f64) -> Result<Option<(Trap, f64)>> {
        match self.equilibrium_for(height)? {
            Some((_, eq)) if eq > height => {}
            _ => return Ok(None),
        }
        let mut zf = height;
        let floor = self.particle.radius;
        while zf - Self::FOCUS_SCAN_STEP > floor {
            let lower = zf - Self::FOCUS_SCAN_STEP;
            match self.equilibrium_for(lower)? {
                Some((_, eq)) if eq > height => zf = lower,
                Some(_) => return self.bisect_focus(height, Some(lower), zf).map(Some),
                None => break,
            }
        }
        Err(AcousticsError::NoSolution(format!(
            "no focus holds {:.2} mm: it is below the lowest stable axial equilibrium of any focus",
            height * 1e3
        )))
    }

    /// The focus in (`below`, `at`] whose equilibrium is `height` (bisection; `below`, when
    /// known, reaches less than `height`).
    fn bisect_focus(&mut self, height: f64, below: Option<f64>, at: f64) -> Result<(Trap, f64)> {
        let (mut a, mut b) = (below.unwrap_or(at), at);
        // 22 halvings of the 1 mm scan step: 0.24 nm of focus
        for _ in 0..22 {
            let m = 0.5 * (a + b);
            match self.equilibrium_for(m)? {
                Some((_, e)) if e >= height => b = m,
                _ => a = m,
            }
        }
        self.equilibrium_for(b)?.ok_or_else(|| {
            AcousticsError::NoSolution(format!(
                "the trap focused at {:.2} mm lost its equilibrium",
                b * 1e3
            ))
        })
    }

    /// The highest equilibrium over the foci scanned every [`Self::FOCUS_SCAN_STEP`] from one
    /// bead diameter up, and its focus.
    pub fn peak(&mut self) -> Result<Option<(f64, f64)>> {
        if let Some(p) = self.peak[usize::from(self.quantise)] {
            return Ok(p);
        }
        let mut best: Option<(f64, f64)> = None;
        let mut zf = (2.0 * self.particle.radius).max(Self::FOCUS_SCAN_STEP);
        while zf <= Self::FOCUS_SCAN_TOP {
            if let Some((_, eq)) = self.equilibrium_for(zf)? {
                if best.is_none_or(|(h, _)| eq > h) {
                    best = Some((eq, zf));
                }
            }
            // Past the highest equilibrium the trap only weakens as its focus rises.
            if best.is_some_and(|(_, f)| zf > f + Self::FOCUS_SCAN_PAST) {
                break;
            }
            zf += Self::FOCUS_SCAN_STEP;
        }
        self.peak[usize::from(self.quantise)] = Some(best);
        Ok(best)
    }

    /// This model with the peak that [`TrapModel::plan`] searches against already found, so
    /// that clones planning heights in parallel do not each scan for it.
    /// The peaks found so far (continuous and quantised phases), for [`TrapModel::with_peaks`].
    pub fn peaks(&self) -> [Option<Option<(f64, f64)>>; 2] {
        self.peak
    }

    /// This planner with peaks found before (by an identical planner): no search again.
    pub fn with_peaks(mut self, peaks: [Option<Option<(f64, f64)>>; 2]) -> Self {
        self.peak = peaks;
        self
    }

    pub fn with_peak(mut self) -> Result<Self> {
        let quantised = self.quantise;
        self.quantise = false;
        let found = self.peak();
        self.quantise = quantised;
        found?;
        Ok(self)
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

    /// The heights this board, drive and bead can hold on the board's axis: from the lowest
    /// to the highest holdable equilibrium over every focus (a scan of foci every
    /// [`Self::FOCUS_SCAN_STEP`], the top refined between them), each with the planner's
    /// report. `None` when no height can be held.
    pub fn holdable_range(&mut self) -> Result<Option<HoldableRange>> {
        let r = self.particle.radius;
        let Some((_, f_best)) = self.peak()? else {
            return Ok(None);
        };
        let top = self.refine_top(f_best)?;
        // The top equilibrium may not hold sideways: step down to the first holdable height.
        let step = 0.25e-3;
        let mut highest = None;
        let mut h = top;
        while h > 2.0 * r {
            let rep = self.report(h)?;
            if rep.holdable {
                highest = Some(rep);
                break;
            }
            h -= step;
        }
        let Some(highest) = highest else {
            return Ok(None);
        };
        let mut h = 2.0 * r;
        let lowest = loop {
            let rep = self.report(h)?;
            if rep.holdable || h >= highest.height {
                break rep;
            }
            h += step;
        };
        Ok(Some(HoldableRange { lowest, highest }))
    }

    /// The highest equilibrium of foci within one scan step of `zf` (golden-section search).
    fn refine_top(&mut self, zf: f64) -> Result<f64> {
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (zf - Self::FOCUS_SCAN_STEP, zf + Self::FOCUS_SCAN_STEP);
        let eq = |s: &mut Self, z: f64| -> Result<f64> {
            Ok(s.equilibrium_for(z)?.map_or(f64::NEG_INFINITY, |(_, e)| e))
        };
        let mut best = eq(self, zf)?;
        for _ in 0..24 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            let (ec, ed) = (eq(self, c)?, eq(self, d)?);
            best = best.max(ec).max(ed);
            if ec > ed {
                b = d;
            } else {
                a = c;
            }
        }
        Ok(best)
    }

    /// Reports for every height in `heights`.
    pub fn table(&mut self, heights: &[f64]) -> Result<Vec<HeightReport>> {
        heights.iter().map(|&h| self.report(h)).collect()
    }
}

/// The lowest and highest heights a board, drive and bead hold, with their reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HoldableRange {
    pub lowest: HeightReport,
    pub highest: HeightReport,
}

/// The 1–10 cm range in 1 cm steps.
pub fn standard_heights() -> Vec<f64> {
    (1..=10).map(|i| i as f64 * 0.01).collect()
}
