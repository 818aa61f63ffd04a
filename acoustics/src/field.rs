//! The piston field of a board and its analytic first and second derivatives.
//!
//! p(r) = Σ_t P_ref · g_t · A_t · D(θ_t) / d_t · exp(i(k d_t + φ_t))  (physics.md §1)
//!
//! with g_t the channel's `amplitude_gain`, (A_t, φ_t) the *emitted* activation, d_t the distance
//! and θ_t the angle from the transducer's normal. Each transducer sits in a baffle: a point
//! behind its face (n̂·(r − r_t) ≤ 0) gets nothing from it. The time convention is exp(−iωt): a wave
//! travelling away from the source has phase +k·d. Everything is in the array frame.
//!
//! The hot path ([`ArrayField::derivs`]) allocates nothing; per transducer it costs one sqrt,
//! one sin_cos, one directivity evaluation and ~200 flops.

use nalgebra::Complex;
use serde::{Deserialize, Serialize};
use wide::f64x2;

use crate::board::Board;
use crate::directivity::{directivity_g, directivity_q};
use crate::error::{AcousticsError, Result};
use crate::medium::Acoustic;

/// Complex number, f64.
pub type C64 = Complex<f64>;

/// What one transducer emits: amplitude A ∈ [0, 1] and phase φ (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Activation {
    pub amplitude: f64,
    pub phase: f64,
}

impl Activation {
    /// Full amplitude with the given phase.
    pub fn on(phase: f64) -> Self {
        Activation {
            amplitude: 1.0,
            phase,
        }
    }
}

/// Indices of the 6 independent Hessian components: xx, yy, zz, xy, xz, yz.
pub const SYM: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// Indices i ≤ j ≤ l of the 10 independent components of a symmetric third-order tensor.
pub const SYM3: [[usize; 3]; 10] = [
    [0, 0, 0],
    [0, 0, 1],
    [0, 0, 2],
    [0, 1, 1],
    [0, 1, 2],
    [0, 2, 2],
    [1, 1, 1],
    [1, 1, 2],
    [1, 2, 2],
    [2, 2, 2],
];

/// Indices i ≤ j ≤ l ≤ q of the 15 independent components of a symmetric fourth-order tensor.
pub const SYM4: [[usize; 4]; 15] = [
    [0, 0, 0, 0],
    [0, 0, 0, 1],
    [0, 0, 0, 2],
    [0, 0, 1, 1],
    [0, 0, 1, 2],
    [0, 0, 2, 2],
    [0, 1, 1, 1],
    [0, 1, 1, 2],
    [0, 1, 2, 2],
    [0, 2, 2, 2],
    [1, 1, 1, 1],
    [1, 1, 1, 2],
    [1, 1, 2, 2],
    [1, 2, 2, 2],
    [2, 2, 2, 2],
];

/// Pressure, its gradient and its Hessian at one point (Pa, Pa/m, Pa/m²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldDerivs {
    pub p: C64,
    pub grad: [C64; 3],
    pub hess: [[C64; 3]; 3],
}

impl FieldDerivs {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.p.re.is_finite()
            && self.p.im.is_finite()
            && self
                .grad
                .iter()
                .all(|c| c.re.is_finite() && c.im.is_finite())
            && self
                .hess
                .iter()
                .flatten()
                .all(|c| c.re.is_finite() && c.im.is_finite())
    }
}

impl std::ops::AddAssign for FieldDerivs {
    /// Coherent superposition (same frequency): p, ∇p and the Hessian add.
    fn add_assign(&mut self, o: FieldDerivs) {
        self.p += o.p;
        for i in 0..3 {
            self.grad[i] += o.grad[i];
            for j in 0..3 {
                self.hess[i][j] += o.hess[i][j];
            }
        }
    }
}

impl std::ops::Add for FieldDerivs {
    type Output = FieldDerivs;
    fn add(mut self, o: FieldDerivs) -> FieldDerivs {
        self += o;
        self
    }
}

impl std::ops::Mul<C64> for FieldDerivs {
    type Output = FieldDerivs;
    /// The field of a drive scaled (and turned) by `w`: p, ∇p and the Hessian scale alike.
    fn mul(mut self, w: C64) -> FieldDerivs {
        self.p *= w;
        for i in 0..3 {
            self.grad[i] *= w;
            for j in 0..3 {
                self.hess[i][j] *= w;
            }
        }
        self
    }
}

/// Complex values per transducer in [`UnitTerms`]: f, ∇f (3) and the Hessian (6, [`SYM`] order).
pub const UNIT_TERMS: usize = 10;

/// One transducer's unit-drive field at a point: f = D(θ)·exp(ikd)/d, ∇f, Hessian of f.
pub type UnitTerms = [C64; UNIT_TERMS];

/// acc += cf · u, term by term: the accumulation of the direct paths ([`ArrayField::combine`]
/// does the same products and sums two lanes at a time), so that all agree to the bit.
#[inline(always)]
fn accumulate(acc: &mut [C64; UNIT_TERMS], cf: C64, u: &UnitTerms) {
    for (a, x) in acc.iter_mut().zip(u) {
        *a += cf * x;
    }
}

impl FieldDerivs {
    /// The ten independent components as re, im pairs: p, ∇p, the Hessian in [`SYM`] order
    /// (what interpolation sums, contiguously).
    #[inline(always)]
    pub fn to_flat(&self) -> [f64; 2 * UNIT_TERMS] {
        let t: [C64; UNIT_TERMS] = std::array::from_fn(|m| match m {
            0 => self.p,
            1..=3 => self.grad[m - 1],
            _ => {
                let (i, j) = SYM[m - 4];
                self.hess[i][j]
            }
        });
        std::array::from_fn(|k| if k % 2 == 0 { t[k / 2].re } else { t[k / 2].im })
    }

    /// The inverse of [`FieldDerivs::to_flat`] (the Hessian made symmetric).
    #[inline(always)]
    pub fn from_flat(v: &[f64; 2 * UNIT_TERMS]) -> FieldDerivs {
        from_terms(&std::array::from_fn(|m| C64::new(v[2 * m], v[2 * m + 1])))
    }
}

#[inline(always)]
fn from_terms(acc: &[C64; UNIT_TERMS]) -> FieldDerivs {
    let mut hess = [[C64::new(0.0, 0.0); 3]; 3];
    for (m, &(i, j)) in SYM.iter().enumerate() {
        hess[i][j] = acc[4 + m];
        hess[j][i] = acc[4 + m];
    }
    FieldDerivs {
        p: acc[0],
        grad: [acc[1], acc[2], acc[3]],
        hess,
    }
}

/// A board with its activations, precomputed for fast evaluation (structure of arrays).
#[derive(Debug, Clone)]
pub struct ArrayField {
    k: f64,
    ka2: f64,
    pos: Vec<[f64; 3]>,
    normal: Vec<[f64; 3]>,
    gain: Vec<f64>,
    p_ref: f64,
    coef: Vec<C64>,
    /// The normals and activations as given, for [`ArrayField::has_sources`] (no sqrt or
    /// sin/cos) and for `set_sources` to keep `coef` when the drive is the same.
    given_normal: Vec<[f64; 3]>,
    drive: Vec<Activation>,
    min_d2: f64,
    /// The same transducers in lanes (chunks of eight), when the directivity is within its
    /// series (then `derivs`, `unit_terms_into` and `combine` run there).
    pub(crate) lanes: Option<crate::field_lanes::Lanes>,
}

/// What a new drive changed in a field ([`ArrayField::change_since`]): the transducers whose
/// coefficient changed, driven by the change (new − old). The field is linear in the drive, so
/// a point's field under the old drive plus this one's there is its field under the new: a
/// feedback re-solve that flips a few phase levels costs the chunks of the few, not the board's.
#[derive(Debug, Clone, Default)]
pub(crate) struct DriveChange {
    lanes: crate::field_lanes::Lanes,
    pos: Vec<[f64; 3]>,
    normal: Vec<[f64; 3]>,
    coef: Vec<C64>,
    /// Σ|Δc| over Σ|c| of the new drive: how large a part of the field changed.
    pub weight: f64,
}

impl DriveChange {
    /// The change's field, gradient and Hessian at `r`, in f32 lanes as
    /// [`ArrayField::derivs_f32`] takes a whole board's.
    pub fn derivs_f32(&self, r: [f64; 3]) -> FieldDerivs {
        from_terms(&self.lanes.derivs_f32(r))
    }
}

/// e^{iφ}, as `C64::from_polar(1.0, φ)` gives it, kept for the phases this thread saw last: a
/// board's drives come from its phase levels, so the same few hundred phases come back frame
/// after frame, and a kept one costs a hash and a compare instead of a sin/cos. The same bits
/// whether kept or not.
pub fn unit_phasor(phase: f64) -> C64 {
    use std::cell::RefCell;
    const SLOTS: usize = 1024;
    thread_local! {
        // Every slot starts as φ = +0: e^{i0} = 1.
        static KEPT: RefCell<Box<[(u64, C64)]>> =
            RefCell::new(vec![(0, C64::new(1.0, 0.0)); SLOTS].into_boxed_slice());
    }
    let bits = phase.to_bits();
    let slot = (bits.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - SLOTS.trailing_zeros())) as usize;
    KEPT.with(|kept| {
        let mut kept = kept.borrow_mut();
        let e = &mut kept[slot];
        if e.0 != bits {
            *e = (bits, C64::from_polar(1.0, phase));
        }
        e.1
    })
}

/// `a` wrapped to (−π, π], as `atan2` gives an angle.
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a - TAU * (a / TAU).round();
    if w <= -PI {
        w + TAU
    } else if w > PI {
        w - TAU
    } else {
        w
    }
}

/// q = (ka·sinθ)² below which the piston directivity 2J₁(x)/x is positive whatever θ: J₁'s first
/// zero is at x = 3.8317 (q = 14.68); at q = 14 (x = 3.74) G is still 0.02, far from rounding.
const DIRECTIVITY_POSITIVE_BELOW: f64 = 14.0;

/// Whether two slices hold the same bits, `xor` giving each pair's differing bits. No early
/// exit, so the loop vectorises: a neighbour's board is compared with what it was every step,
/// and most of the time it is the same.
fn same_bits<T>(a: &[T], b: &[T], xor: impl Fn(&T, &T) -> u64) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0, |d, (x, y)| d | xor(x, y)) == 0
}

fn f64_xor(x: &f64, y: &f64) -> u64 {
    x.to_bits() ^ y.to_bits()
}

fn drive_xor(x: &Activation, y: &Activation) -> u64 {
    f64_xor(&x.amplitude, &y.amplitude) | f64_xor(&x.phase, &y.phase)
}

impl ArrayField {
    /// Builds the field of `board` under `model` for `activations` (one per transducer).
    pub fn new(board: &Board, model: &Acoustic, activations: &[Activation]) -> Result<Self> {
        model.validate()?;
        board.validate()?;
        let k = model.wavenumber();
        let a = model.transducer.piston_radius;
        let mut f = ArrayField {
            k,
            ka2: (k * a) * (k * a),
            pos: board.transducers.iter().map(|t| t.position).collect(),
            normal: board.transducers.iter().map(|t| t.normal).collect(),
            gain: board.transducers.iter().map(|t| t.amplitude_gain).collect(),
            p_ref: model.transducer.p_ref,
            coef: vec![C64::new(0.0, 0.0); board.len()],
            given_normal: Vec::new(),
            drive: Vec::new(),
            min_d2: 1e-18,
            lanes: None,
        };
        f.set_lanes();
        f.set_activations(activations)?;
        Ok(f)
    }

    /// The field of a bare list of sources (e.g. a neighbouring board with its transducers
    /// already expressed in this frame): positions (m), unit normals, optional channel gains
    /// (1 when `None`) and activations, all of one length. Same model as [`ArrayField::new`].
    pub fn from_sources(
        model: &Acoustic,
        positions: &[[f64; 3]],
        normals: &[[f64; 3]],
        gains: Option<&[f64]>,
        activations: &[Activation],
    ) -> Result<Self> {
        model.validate()?;
        let k = model.wavenumber();
        let a = model.transducer.piston_radius;
        let mut f = ArrayField {
            k,
            ka2: (k * a) * (k * a),
            pos: Vec::new(),
            normal: Vec::new(),
            gain: Vec::new(),
            p_ref: model.transducer.p_ref,
            coef: Vec::new(),
            given_normal: Vec::new(),
            drive: Vec::new(),
            min_d2: 1e-18,
            lanes: None,
        };
        f.set_sources(positions, normals, gains, activations)?;
        Ok(f)
    }

    /// Replaces every source (positions, normals, gains, activations), reusing the storage:
    /// no allocation once the capacity suffices. Normals are normalised here.
    pub fn set_sources(
        &mut self,
        positions: &[[f64; 3]],
        normals: &[[f64; 3]],
        gains: Option<&[f64]>,
        activations: &[Activation],
    ) -> Result<()> {
        let n = positions.len();
        for (context, got) in [
            ("normals vs positions", normals.len()),
            ("activations vs positions", activations.len()),
            ("gains vs positions", gains.map_or(n, |g| g.len())),
        ] {
            if got != n {
                return Err(AcousticsError::LengthMismatch {
                    context,
                    expected: n,
                    got,
                });
            }
        }
        let all_finite = |v: &[f64]| v.iter().fold(true, |ok, x| ok & x.is_finite());
        let finite = all_finite(positions.as_flattened()) && all_finite(normals.as_flattened());
        for (i, (p, nv)) in positions.iter().zip(normals).enumerate() {
            if !finite && !p.iter().chain(nv.iter()).all(|v| v.is_finite()) {
                return Err(AcousticsError::NonFinite {
                    context: format!("source {i} position/normal"),
                });
            }
            let l2 = nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2];
            if l2 < 1e-24 {
                return Err(AcousticsError::InvalidParameter {
                    name: "source normal",
                    value: l2.sqrt(),
                    reason: "must be non-zero",
                });
            }
        }
        if let Some(g) = gains {
            if let Some(&bad) = g.iter().find(|&&g| !(g.is_finite() && g >= 0.0)) {
                return Err(AcousticsError::InvalidParameter {
                    name: "source gain",
                    value: bad,
                    reason: "must be finite and ≥ 0",
                });
            }
        }
        // A board that only moved keeps its coefficients (no sin/cos per transducer).
        let same_drive = self.coef.len() == n
            && self.gains_are(gains)
            && same_bits(activations, &self.drive, drive_xor);
        self.pos.clear();
        self.pos.extend_from_slice(positions);
        if !same_bits(
            normals.as_flattened(),
            self.given_normal.as_flattened(),
            f64_xor,
        ) {
            self.given_normal.clear();
            self.given_normal.extend_from_slice(normals);
            self.normal.clear();
            self.normal.extend(normals.iter().map(|nv| {
                let l = (nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]).sqrt();
                [nv[0] / l, nv[1] / l, nv[2] / l]
            }));
        }
        self.set_lanes();
        if same_drive {
            return Ok(());
        }
        self.gain.clear();
        match gains {
            Some(g) => self.gain.extend_from_slice(g),
            None => self.gain.resize(n, 1.0),
        }
        self.coef.clear();
        self.coef.resize(n, C64::new(0.0, 0.0));
        self.drive.clear();
        self.set_activations(activations)
    }

    /// The gains are these (1 for every transducer when `None`).
    fn gains_are(&self, gains: Option<&[f64]>) -> bool {
        match gains {
            Some(g) => g == self.gain.as_slice(),
            None => self.gain.iter().all(|&g| g == 1.0),
        }
    }

    /// The lanes' geometry (when the directivity's series covers every angle: q ≤ (ka)²).
    fn set_lanes(&mut self) {
        if self.ka2 >= crate::directivity::Q_SERIES {
            self.lanes = None;
            return;
        }
        let lanes = self.lanes.get_or_insert_with(Default::default);
        (lanes.k, lanes.ka2, lanes.min_d2) = (self.k, self.ka2, self.min_d2);
        lanes.set_geometry(&self.pos, &self.normal);
    }

    /// Whether `set_sources` with these arguments would leave the field as it is (the same
    /// positions, normals, gains and activations, to the bit): a neighbour that has not moved
    /// and not changed its drive needs no new expansion.
    pub fn has_sources(
        &self,
        positions: &[[f64; 3]],
        normals: &[[f64; 3]],
        gains: Option<&[f64]>,
        activations: &[Activation],
    ) -> bool {
        let n = self.pos.len();
        if positions.len() != n || normals.len() != n || activations.len() != n {
            return false;
        }
        // A board that moved differs at its first transducer: no need to look further.
        if n > 0 && !same_bits(&positions[0], &self.pos[0], f64_xor) {
            return false;
        }
        same_bits(positions.as_flattened(), self.pos.as_flattened(), f64_xor)
            && same_bits(activations, &self.drive, drive_xor)
            && same_bits(
                normals.as_flattened(),
                self.given_normal.as_flattened(),
                f64_xor,
            )
            && self.gains_are(gains)
    }

    /// True when `activations` are this field's drive, bit for bit.
    pub fn has_drive(&self, activations: &[Activation]) -> bool {
        same_bits(activations, &self.drive, drive_xor)
    }

    /// Transducer positions (this field's frame), m.
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.pos
    }

    /// The normals as they were given (before normalising).
    pub fn given_normals(&self) -> &[[f64; 3]] {
        &self.given_normal
    }

    /// What each transducer emits.
    pub fn drive(&self) -> &[Activation] {
        &self.drive
    }

    /// Each transducer's channel gain (1 when none was given).
    pub fn gains(&self) -> &[f64] {
        &self.gain
    }

    /// Replaces the activations (no allocation).
    pub fn set_activations(&mut self, activations: &[Activation]) -> Result<()> {
        if activations.len() != self.pos.len() {
            return Err(AcousticsError::LengthMismatch {
                context: "activations vs transducers",
                expected: self.pos.len(),
                got: activations.len(),
            });
        }
        for a in activations {
            if !a.phase.is_finite() {
                return Err(AcousticsError::InvalidParameter {
                    name: "activation.phase",
                    value: a.phase,
                    reason: "must be finite",
                });
            }
            if !(0.0..=1.0).contains(&a.amplitude) {
                return Err(AcousticsError::InvalidParameter {
                    name: "activation.amplitude",
                    value: a.amplitude,
                    reason: "must be in [0, 1]",
                });
            }
        }
        for ((c, a), g) in self.coef.iter_mut().zip(activations).zip(&self.gain) {
            let u = unit_phasor(a.phase);
            // from_polar(r, φ) is (r·cos φ, r·sin φ): the same products.
            let r = self.p_ref * g * a.amplitude;
            *c = C64::new(r * u.re, r * u.im);
        }
        self.drive.clear();
        self.drive.extend_from_slice(activations);
        if let Some(l) = self.lanes.as_mut() {
            l.set_coefs(&self.coef);
        }
        Ok(())
    }

    /// Number of transducers.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// True when there are no transducers.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Wavenumber used, 1/m.
    pub fn wavenumber(&self) -> f64 {
        self.k
    }

    /// Unit-drive propagator of transducer `t` to point `r`: D(θ)/d · exp(i k d) (1/m).
    #[inline]
    pub fn propagator(&self, t: usize, r: [f64; 3]) -> C64 {
        let (m, kd) = self.propagator_polar(t, r);
        C64::from_polar(m, kd)
    }

    /// The propagator's argument, arg(D(θ)/d · exp(i k d)) in (−π, π] (None where it is 0),
    /// without its sin/cos and atan2: k·d, and π more where the directivity is negative.
    pub fn propagator_arg(&self, t: usize, r: [f64; 3]) -> Option<f64> {
        if self.ka2 < DIRECTIVITY_POSITIVE_BELOW {
            // The directivity is positive in every direction (ka below its first zero): only
            // the face decides, and the series need not be summed for its sign.
            let (d2, z) = self.seen_from(t, r);
            return (z > 0.0).then(|| wrap_pi(self.k * d2.sqrt()));
        }
        let (m, kd) = self.propagator_polar(t, r);
        match m {
            m if m > 0.0 => Some(wrap_pi(kd)),
            m if m < 0.0 => Some(wrap_pi(kd + std::f64::consts::PI)),
            _ => None,
        }
    }

    /// d² (at least the near-field floor) and z = n·(r − p) of transducer `t` seen from `r`.
    #[inline(always)]
    fn seen_from(&self, t: usize, r: [f64; 3]) -> (f64, f64) {
        let (p, n) = (self.pos[t], self.normal[t]);
        let (rx, ry, rz) = (r[0] - p[0], r[1] - p[1], r[2] - p[2]);
        let d2 = (rx * rx + ry * ry + rz * rz).max(self.min_d2);
        (d2, n[0] * rx + n[1] * ry + n[2] * rz)
    }

    /// D(θ)/d and k·d of transducer `t` at `r` (0 and 0 behind its face).
    #[inline(always)]
    fn propagator_polar(&self, t: usize, r: [f64; 3]) -> (f64, f64) {
        let (d2, z) = self.seen_from(t, r);
        let d = d2.sqrt();
        if z <= 0.0 {
            // Behind its face: a transducer in a baffle does not radiate backwards.
            return (0.0, 0.0);
        }
        let q = self.ka2 * (1.0 - z * z / d2);
        let g = directivity_g(q);
        (g / d, self.k * d)
    }

    /// Complex pressure at `r` (Pa).
    #[inline]
    pub fn pressure(&self, r: [f64; 3]) -> C64 {
        let mut acc = C64::new(0.0, 0.0);
        for t in 0..self.pos.len() {
            acc += self.coef[t] * self.propagator(t, r);
        }
        acc
    }

    /// Unit-drive terms of transducer `t` at `r`: f = D(θ)·exp(ikd)/d, ∇f and the Hessian of f
    /// (6 components in [`SYM`] order). The field is Σ_t coef_t · f_t.
    #[inline(always)]
    fn unit_terms(&self, t: usize, r: [f64; 3]) -> UnitTerms {
        let k = self.k;
        let ka2 = self.ka2;
        let pt = self.pos[t];
        let n = self.normal[t];
        let rv = [r[0] - pt[0], r[1] - pt[1], r[2] - pt[2]];
        let d2 = (rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]).max(self.min_d2);
        let inv_d2 = 1.0 / d2;
        let d = d2.sqrt();
        let inv_d = 1.0 / d;
        let z = n[0] * rv[0] + n[1] * rv[1] + n[2] * rv[2];
        if z <= 0.0 {
            // Behind its face (see `propagator`): nothing, nor any derivative.
            return [C64::new(0.0, 0.0); UNIT_TERMS];
        }
        let z2 = z * z;
        let q = ka2 * (1.0 - z2 * inv_d2);
        let (g, g1, g2) = directivity_q(q);
        // u = cos²θ = z²/d²; q = ka²(1 − u)
        let inv_d4 = inv_d2 * inv_d2;
        let a1 = 2.0 * z * inv_d2;
        let a2 = 2.0 * z2 * inv_d4;
        let mut gq = [0.0; 3];
        for i in 0..3 {
            gq[i] = -ka2 * (a1 * n[i] - a2 * rv[i]);
        }
        let c_nn = 2.0 * inv_d2;
        let c_nr = -4.0 * z * inv_d4;
        let c_id = -2.0 * z2 * inv_d4;
        let c_rr = 8.0 * z2 * inv_d4 * inv_d2;
        // E = exp(ikd)/d and its radial derivatives
        let (s, c) = (k * d).sin_cos();
        let e = C64::new(c * inv_d, s * inv_d);
        let w = C64::new(-inv_d, k); // ik − 1/d
        let e1 = e * w;
        let e2 = e * (w * w + inv_d2);
        let rh = [rv[0] * inv_d, rv[1] * inv_d, rv[2] * inv_d];
        // f = G·E: ∇f = G·E'·r̂ + E·∇G, and with ∇E = E'·r̂, H_E = (E'' − E'/d)·r̂r̂ᵀ + (E'/d)·I,
        // Hf = G·H_E + E·H_G + E'·(r̂ ∇Gᵀ + ∇G r̂ᵀ): complex factors times real tensors.
        let gg = [g1 * gq[0], g1 * gq[1], g1 * gq[2]];
        let e1_over_d = e1 * inv_d;
        let alpha = (e2 - e1_over_d) * g;
        let beta = e1_over_d * g;
        let g1_ka2 = g1 * ka2;
        let mut gf = [C64::new(0.0, 0.0); 3];
        for i in 0..3 {
            gf[i] = e1 * (g * rh[i]) + e * gg[i];
        }
        let mut hf = [C64::new(0.0, 0.0); 6];
        for (m, &(i, j)) in SYM.iter().enumerate() {
            let rr = rh[i] * rh[j];
            let mut hu =
                c_nn * n[i] * n[j] + c_nr * (n[i] * rv[j] + rv[i] * n[j]) + c_rr * rv[i] * rv[j];
            if i == j {
                hu += c_id;
            }
            let h_g = g2 * gq[i] * gq[j] - g1_ka2 * hu;
            let sym = rh[j] * gg[i] + rh[i] * gg[j];
            let mut h = alpha * rr + e * h_g + e1 * sym;
            if i == j {
                h += beta;
            }
            hf[m] = h;
        }
        [
            e * g,
            gf[0],
            gf[1],
            gf[2],
            hf[0],
            hf[1],
            hf[2],
            hf[3],
            hf[4],
            hf[5],
        ]
    }

    /// Complex drive coefficient of transducer `t`: P_ref · gain · A · e^{iφ} (Pa·m).
    pub fn coefficient(&self, t: usize) -> C64 {
        self.coef[t]
    }

    /// Every transducer's drive coefficient, in order.
    pub(crate) fn coefficients(&self) -> &[C64] {
        &self.coef
    }

    /// The change from the coefficients `old` (this field's before its last `set_activations`)
    /// to its own, into `out`. False (`out` then unusable) where the lanes do not run, nothing
    /// changed, or more than half the transducers did (a whole evaluation is as cheap then).
    pub(crate) fn change_since(&self, old: &[C64], out: &mut DriveChange) -> bool {
        let Some(l) = self.lanes.as_ref().filter(|_| old.len() == self.coef.len()) else {
            return false;
        };
        let changed = self.coef.iter().zip(old).filter(|(c, o)| c != o).count();
        if changed == 0 || 2 * changed > self.coef.len() {
            return false;
        }
        let (mut moved, mut whole) = (0.0, 0.0);
        out.pos.clear();
        out.normal.clear();
        out.coef.clear();
        for (t, (&c, &o)) in self.coef.iter().zip(old).enumerate() {
            whole += c.norm();
            if c != o {
                out.pos.push(self.pos[t]);
                out.normal.push(self.normal[t]);
                out.coef.push(c - o);
                moved += (c - o).norm();
            }
        }
        if !(whole > 0.0 && moved.is_finite()) {
            return false;
        }
        out.weight = moved / whole;
        (out.lanes.k, out.lanes.ka2, out.lanes.min_d2) = (l.k, l.ka2, l.min_d2);
        out.lanes.set_geometry(&out.pos, &out.normal);
        out.lanes.set_coefs(&out.coef);
        true
    }

    /// Pressure, gradient and Hessian at `r`, analytic. Allocation-free.
    #[inline]
    pub fn derivs(&self, r: [f64; 3]) -> FieldDerivs {
        match &self.lanes {
            Some(l) => from_terms(&l.derivs(r)),
            None => self.derivs_reference(r),
        }
    }

    /// [`ArrayField::derivs`] one transducer at a time with libm's sin/cos: the reference the
    /// lane path is tested and benchmarked against (and the path for pistons too wide for
    /// the directivity's series).
    pub fn derivs_reference(&self, r: [f64; 3]) -> FieldDerivs {
        self.sum_terms(r, (0..self.pos.len()).map(|t| (t, self.coef[t])))
    }

    /// Σ cf · (f_t, ∇f_t, Hf_t)(r) over (transducer, coefficient) pairs: the field of a drive.
    #[inline]
    fn sum_terms(&self, r: [f64; 3], terms: impl Iterator<Item = (usize, C64)>) -> FieldDerivs {
        let mut acc = [C64::new(0.0, 0.0); UNIT_TERMS];
        for (t, cf) in terms {
            accumulate(&mut acc, cf, &self.unit_terms(t, r));
        }
        from_terms(&acc)
    }

    /// How many f64 `unit_terms_into` fills: 20 per transducer (re and im of f, ∇f and the
    /// Hessian), padded to whole chunks of eight on the lane path.
    pub fn unit_terms_len(&self) -> usize {
        self.lanes
            .as_ref()
            .map_or(2 * UNIT_TERMS * self.pos.len(), |l| l.store_len())
    }

    /// Writes every transducer's unit-drive terms at `r` into `out` ([`ArrayField::unit_terms_len`]
    /// f64: f, ∇f, Hessian in [`SYM`] order, in an order of the field's own) and returns the
    /// field of the current drive there, bit for bit what [`ArrayField::derivs`] gives. The
    /// terms do not depend on the drive: [`ArrayField::combine`] turns them into the field of
    /// any later drive for a fraction of the cost of a direct evaluation (benches/bead.rs).
    pub fn unit_terms_into(&self, r: [f64; 3], out: &mut [f64]) -> FieldDerivs {
        debug_assert_eq!(out.len(), self.unit_terms_len());
        if let Some(l) = &self.lanes {
            return from_terms(&l.unit_terms_into(r, out));
        }
        let mut acc = [C64::new(0.0, 0.0); UNIT_TERMS];
        for (t, slot) in out.chunks_exact_mut(2 * UNIT_TERMS).enumerate() {
            let u = self.unit_terms(t, r);
            for (m, v) in u.iter().enumerate() {
                (slot[2 * m], slot[2 * m + 1]) = (v.re, v.im);
            }
            accumulate(&mut acc, self.coef[t], &u);
        }
        from_terms(&acc)
    }

    /// The field of the current drive from unit terms stored by [`ArrayField::unit_terms_into`]
    /// at some point (the same sums in the same order as a direct evaluation there: equal bits).
    pub fn combine(&self, units: &[f64]) -> FieldDerivs {
        debug_assert_eq!(units.len(), self.unit_terms_len());
        if let Some(l) = &self.lanes {
            return from_terms(&l.combine(units));
        }
        // (re, im) pairs in SSE2 registers: lane 0 cf.re·u.re + (−cf.im)·u.im, lane 1
        // cf.re·u.im + cf.im·u.re — the products and sums of `accumulate`, so the same bits.
        let mut acc = [f64x2::ZERO; UNIT_TERMS];
        for (cf, u) in self.coef.iter().zip(units.chunks_exact(2 * UNIT_TERMS)) {
            let a = f64x2::splat(cf.re);
            let b = f64x2::from([-cf.im, cf.im]);
            for (m, s) in acc.iter_mut().enumerate() {
                let (re, im) = (u[2 * m], u[2 * m + 1]);
                *s += a * f64x2::from([re, im]) + b * f64x2::from([im, re]);
            }
        }
        let acc: [C64; UNIT_TERMS] = std::array::from_fn(|m| {
            let [re, im] = acc[m].to_array();
            C64::new(re, im)
        });
        from_terms(&acc)
    }

    /// What a local Taylor expansion of this field about `r` needs: p, ∇p and the Hessian (as
    /// [`ArrayField::derivs`] gives them, to the bit), the third derivatives ([`SYM3`] order)
    /// and the far-field fourth ([`ArrayField::far_field_fourth`], [`SYM4`] order). The third
    /// derivatives are analytic, in the same pass, where the lane path runs; for pistons
    /// too wide for it, central differences of exact Hessians (step 10 µm, O((k h)²) ≈ 1e-5).
    pub fn expansion_terms(&self, r: [f64; 3]) -> (FieldDerivs, [C64; 10], [C64; 15]) {
        if let Some(l) = &self.lanes {
            let (d, t3, t4) = l.expansion_terms(r);
            return (from_terms(&d), t3, t4);
        }
        (
            self.derivs(r),
            self.third_by_differences(r, 1e-5),
            self.far_field_fourth(r),
        )
    }

    /// [`ArrayField::expansion_terms`] without the fourth derivatives (to the bit, in a
    /// shorter pass).
    pub fn third_terms(&self, r: [f64; 3]) -> (FieldDerivs, [C64; 10]) {
        if let Some(l) = &self.lanes {
            let (d, t3) = l.third_terms(r);
            return (from_terms(&d), t3);
        }
        (self.derivs(r), self.third_by_differences(r, 1e-5))
    }

    /// [`ArrayField::derivs`] in f32 lanes (summed in f64), for the bead's fast path (the force
    /// cache's nodes, the warm-up after a new drive): each order within 5e-6 of what the
    /// transducers bring to it (tests/field.rs), the force within 6e-5 of the bead's weight of
    /// the f64 one near the traps (tests/fast_path.rs), against the cache's 1.8e-3. The f64
    /// path where the lanes do not run.
    pub fn derivs_f32(&self, r: [f64; 3]) -> FieldDerivs {
        match &self.lanes {
            Some(l) => from_terms(&l.derivs_f32(r)),
            None => self.derivs(r),
        }
    }

    /// [`ArrayField::third_terms`] in f32 lanes (summed in f64), for a neighbouring board's
    /// share of a bead's field: within 2e-5 of what the transducers bring to each order up to
    /// 1.5 m away (tests/field.rs), where a moving board's force is known to 1.9e-2 of the
    /// bead's weight (the span's interpolation, tests/neighbour_fast.rs). The f64 path where
    /// the lanes do not run.
    pub fn third_terms_f32(&self, r: [f64; 3]) -> (FieldDerivs, [C64; 10]) {
        if let Some(l) = &self.lanes {
            let (d, t3) = l.third_terms_f32(r);
            return (from_terms(&d), t3);
        }
        self.third_terms(r)
    }

    /// Third derivatives at `r` ([`SYM3`] order) by central differences of exact Hessians with
    /// step `h` (the three differences that give a component averaged).
    pub fn third_by_differences(&self, r: [f64; 3], h: f64) -> [C64; 10] {
        let hp: [[[C64; 3]; 3]; 3] = std::array::from_fn(|l| {
            let (mut a, mut b) = (r, r);
            a[l] += h;
            b[l] -= h;
            let (da, db) = (self.derivs(a), self.derivs(b));
            std::array::from_fn(|i| {
                std::array::from_fn(|j| (da.hess[i][j] - db.hess[i][j]) * (0.5 / h))
            })
        });
        SYM3.map(|[i, j, l]| (hp[l][i][j] + hp[j][i][l] + hp[i][j][l]) * (1.0 / 3.0))
    }

    /// Fourth derivatives of the field at `r` in the far-field (plane-wave) approximation of
    /// each transducer, ∂⁴f_t ≈ k⁴ n̂n̂n̂n̂ f_t (n̂ the unit vector from the source to `r`), summed
    /// with the drive, in [`SYM4`] order, one transducer at a time. The relative error is
    /// O(1/(k d)) plus the directivity's angular variation: meant for the highest-order terms of
    /// a local Taylor expansion about `r` of a field from distant sources (the lane
    /// [`ArrayField::expansion_terms`] computes the same terms in its own pass).
    pub fn far_field_fourth(&self, r: [f64; 3]) -> [C64; 15] {
        let k4 = self.k.powi(4);
        let mut t4 = [C64::new(0.0, 0.0); 15];
        for t in 0..self.pos.len() {
            let p = self.pos[t];
            let rv = [r[0] - p[0], r[1] - p[1], r[2] - p[2]];
            let d = (rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2])
                .max(self.min_d2)
                .sqrt();
            let nh = [rv[0] / d, rv[1] / d, rv[2] / d];
            let c4 = self.coef[t] * self.propagator(t, r) * k4;
            for (m, &[i, j, l, q]) in SYM4.iter().enumerate() {
                t4[m] += c4 * (nh[i] * nh[j] * nh[l] * nh[q]);
            }
        }
        t4
    }

    /// Checks the point is not on a transducer and finite.
    pub fn check_point(&self, r: [f64; 3]) -> Result<()> {
        if !r.iter().all(|v| v.is_finite()) {
            return Err(AcousticsError::NonFinite {
                context: format!("field point {r:?}"),
            });
        }
        for (t, p) in self.pos.iter().enumerate() {
            let d2 = (r[0] - p[0]).powi(2) + (r[1] - p[1]).powi(2) + (r[2] - p[2]).powi(2);
            if d2 < 1e-12 {
                return Err(AcousticsError::OnTransducer {
                    point: r,
                    transducer: t,
                });
            }
        }
        Ok(())
    }

    /// Complex pressure at a batch of points, checked.
    pub fn pressure_batch(&self, points: &[[f64; 3]]) -> Result<Vec<C64>> {
        points
            .iter()
            .map(|&r| {
                self.check_point(r)?;
                let p = self.pressure(r);
                if p.re.is_finite() && p.im.is_finite() {
                    Ok(p)
                } else {
                    Err(AcousticsError::NonFinite {
                        context: format!("pressure at {r:?}"),
                    })
                }
            })
            .collect()
    }

    /// Pressure, gradient and Hessian at a batch of points, checked.
    pub fn derivs_batch(&self, points: &[[f64; 3]]) -> Result<Vec<FieldDerivs>> {
        points
            .iter()
            .map(|&r| {
                self.check_point(r)?;
                let d = self.derivs(r);
                if d.is_finite() {
                    Ok(d)
                } else {
                    Err(AcousticsError::NonFinite {
                        context: format!("field derivatives at {r:?}"),
                    })
                }
            })
            .collect()
    }
}

/// Complex pressure at `points` for `board` driven with `activations` (AcousTools-style API).
pub fn pressure(
    board: &Board,
    model: &Acoustic,
    activations: &[Activation],
    points: &[[f64; 3]],
) -> Result<Vec<C64>> {
    ArrayField::new(board, model, activations)?.pressure_batch(points)
}

/// Pressure, gradient and Hessian at `points`.
pub fn pressure_derivs(
    board: &Board,
    model: &Acoustic,
    activations: &[Activation],
    points: &[[f64; 3]],
) -> Result<Vec<FieldDerivs>> {
    ArrayField::new(board, model, activations)?.derivs_batch(points)
}
