//! Local expansions of a neighbouring board's field near a bead, about the nodes of a lattice
//! (the bead is never farther than a radius ρ from the node that serves it).
//!
//! Boards that stand still over a robot step are summed into one expansion of p itself, to
//! fourth order with far-field fourth derivatives ([`Plain`], [`plain_at`]): one evaluation a
//! force, however many there are.
//!
//! A board that moves is taken between its places at the step's two ends, each with its own
//! phase, so it is evaluated alone: as an expansion of its envelope ([`Envelope`],
//! [`envelope_at`]). A board a few decimetres away sends the bead nearly one spherical wave:
//! p(r) = A(r)·e^{ik|r − o|}, o the board's centre, with an envelope A that varies on the scale
//! 1/(k·sin α), α the half-angle the board subtends (≈ 9 mm for an 8 cm board 0.25 m away),
//! not on 1/k (1.4 mm). A is expanded to third order about the node, from the field's exact p,
//! ∇p, Hessian and third derivatives there (Leibniz with the derivatives of e^{−ik|r − o|}), and
//! at r the phase e^{ik|r − o|} is put back exactly. It is as accurate at λ/20 for a board
//! 0.15 m away, and at λ/12 for one 0.25 m away, as p expanded itself at λ/40 (the unit tests
//! below), so a ringing bead moves on to another node, which costs a new share of every
//! transducer's terms, far less often.

use crate::field::{FieldDerivs, C64, SYM3, SYM4};
use crate::isa::Isa;

/// Terms of p, ∇p and the Hessian row by row (or of A's), before the third derivatives
/// ([`SYM3`] order) and, in a [`Plain`] expansion, the far-field fourth ([`SYM4`] order).
const D_TERMS: usize = 13;
const S3_AT: usize = D_TERMS;
const S4_AT: usize = D_TERMS + 10;

/// Where component (i, j, l) of a symmetric three-index tensor sits in [`SYM3`] order, and
/// (i, j, l, q) of a four-index one in [`SYM4`] order.
const AT3: [[[usize; 3]; 3]; 3] = {
    let mut t = [[[0; 3]; 3]; 3];
    let mut m = 0;
    while m < SYM3.len() {
        let [a, b, c] = SYM3[m];
        let perms = [
            [a, b, c],
            [a, c, b],
            [b, a, c],
            [b, c, a],
            [c, a, b],
            [c, b, a],
        ];
        let mut p = 0;
        while p < perms.len() {
            let [i, j, l] = perms[p];
            t[i][j][l] = m;
            p += 1;
        }
        m += 1;
    }
    t
};
const AT4: [[[[usize; 3]; 3]; 3]; 3] = {
    let mut t = [[[[0; 3]; 3]; 3]; 3];
    let mut code = 0;
    while code < 81 {
        let idx = [code / 27, code / 9 % 3, code / 3 % 3, code % 3];
        // sorted, by counting how many of each index there are
        let mut count = [0; 3];
        let mut n = 0;
        while n < 4 {
            count[idx[n]] += 1;
            n += 1;
        }
        let mut m = 0;
        while m < SYM4.len() {
            let s = SYM4[m];
            let mut c = [0; 3];
            let mut n = 0;
            while n < 4 {
                c[s[n]] += 1;
                n += 1;
            }
            if c[0] == count[0] && c[1] == count[1] && c[2] == count[2] {
                t[idx[0]][idx[1]][idx[2]][idx[3]] = m;
            }
            m += 1;
        }
        code += 1;
    }
    t
};

/// `$body` once for each (i, j) of [`crate::field::SYM`], in its order, with i and j bound to
/// literals: every index into the tables is then a constant (a loop over it was left rolled,
/// each index loaded).
macro_rules! each_sym {
    (|$i:ident, $j:ident| $body:block) => {
        each_sym!(@ $i $j $body; 0 0, 1 1, 2 2, 0 1, 0 2, 1 2)
    };
    (@ $i:ident $j:ident $body:block; $($a:literal $b:literal),*) => {
        $({
            let ($i, $j): (usize, usize) = ($a, $b);
            $body
        })*
    };
}

/// `$body` once for each (i, j, l) of [`SYM3`], m its place there, all bound to literals (as
/// [`each_sym`]).
macro_rules! each_sym3 {
    (|$m:ident, $i:ident, $j:ident, $l:ident| $body:block) => {
        each_sym3!(@ $m $i $j $l $body;
            0 0 0 0, 1 0 0 1, 2 0 0 2, 3 0 1 1, 4 0 1 2, 5 0 2 2, 6 1 1 1, 7 1 1 2, 8 1 2 2, 9 2 2 2)
    };
    (@ $m:ident $i:ident $j:ident $l:ident $body:block; $($n:literal $a:literal $b:literal $c:literal),*) => {
        $({
            let ($m, $i, $j, $l): (usize, usize, usize, usize) = ($n, $a, $b, $c);
            $body
        })*
    };
}

/// The complex terms of an expansion, or of one board's share of it, re and im apart: the
/// weighted sums of shares that force evaluations make are then plain vector arithmetic.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Terms<const N: usize> {
    re: [f64; N],
    im: [f64; N],
}

/// p, ∇p, the Hessian, the third derivatives and the far-field fourth.
pub(crate) type Plain = Terms<{ D_TERMS + 10 + 15 }>;
/// The envelope A, ∇A, its Hessian and third derivatives.
pub(crate) type Envelope = Terms<{ D_TERMS + 10 }>;

impl<const N: usize> Terms<N> {
    pub fn zero() -> Self {
        Terms {
            re: [0.0; N],
            im: [0.0; N],
        }
    }

    #[inline(always)]
    fn at(&self, m: usize) -> C64 {
        C64::new(self.re[m], self.im[m])
    }

    #[inline(always)]
    fn set(&mut self, m: usize, c: C64) {
        (self.re[m], self.im[m]) = (c.re, c.im);
    }

    /// p, ∇p and the Hessian (or A's).
    #[inline(always)]
    fn derivs(&self) -> FieldDerivs {
        FieldDerivs {
            p: self.at(0),
            grad: [self.at(1), self.at(2), self.at(3)],
            hess: [0, 1, 2].map(|i| [0, 1, 2].map(|j| self.at(4 + 3 * i + j))),
        }
    }
}

/// Weighted sums of terms, with the products and sums of complex arithmetic term by term.
pub(crate) trait AddScaled: Sized {
    /// += w · part.
    fn add_scaled(&mut self, part: &Self, w: C64);
    /// wa · a + wb · b, in one pass (a span's two ends).
    fn mix(a: (&Self, C64), b: (&Self, C64)) -> Self;
}

/// [`AddScaled`] for terms of one length, by instruction-set variants of their own (of a known
/// length, so that the loops vectorise whole).
macro_rules! add_scaled_for {
    ($t:ty, $add:ident, $mix:ident) => {
        crate::isa::variants!($add(acc: &mut $t, part: &$t, w: C64) -> () => add_scaled_body, add_scaled_body);
        crate::isa::variants!($mix(a: (&$t, C64), b: (&$t, C64)) -> $t => mix_body, mix_body);

        impl AddScaled for $t {
            #[inline]
            fn add_scaled(&mut self, part: &$t, w: C64) {
                $add(Isa::current(), self, part, w);
            }
            #[inline]
            fn mix(a: (&$t, C64), b: (&$t, C64)) -> $t {
                $mix(Isa::current(), a, b)
            }
        }
    };
}
add_scaled_for!(Plain, add_scaled_plain, mix_plain);
add_scaled_for!(Envelope, add_scaled_envelope, mix_envelope);

#[inline(always)]
fn add_scaled_body<const N: usize>(acc: &mut Terms<N>, part: &Terms<N>, w: C64) {
    for m in 0..N {
        let (a, b) = (part.re[m], part.im[m]);
        acc.re[m] += a * w.re - b * w.im;
        acc.im[m] += a * w.im + b * w.re;
    }
}

#[inline(always)]
fn mix_body<const N: usize>((a, wa): (&Terms<N>, C64), (b, wb): (&Terms<N>, C64)) -> Terms<N> {
    let mut out = Terms::zero();
    for m in 0..N {
        let (ar, ai, br, bi) = (a.re[m], a.im[m], b.re[m], b.im[m]);
        out.re[m] = (ar * wa.re - ai * wa.im) + (br * wb.re - bi * wb.im);
        out.im[m] = (ar * wa.im + ai * wa.re) + (br * wb.im + bi * wb.re);
    }
    out
}

/// Terms taken in a board's own frame, turned by `m` ([`crate::board_frame::BoardFrame::matrix`])
/// into the frame it is placed in: every derivative is a symmetric tensor, each index turned by
/// M (an expansion about a point is one about the placed point, and the envelope's phase
/// k|r − o| does not change under a rigid map). Each index in turn, on the full tensor.
pub(crate) fn turned<const N: usize>(t: &Terms<N>, m: &[[f64; 3]; 3]) -> Terms<N> {
    Terms {
        re: turned_parts(&t.re, m),
        im: turned_parts(&t.im, m),
    }
}

/// p, ∇p and the Hessian taken in a board's own frame, turned by `m`
/// ([`crate::BoardFrame::matrix`]) into the frame it is placed in: ∇p′ = M∇p, H′ = M·H·Mᵀ (p is
/// a scalar): the expansions' turning, on these terms alone.
pub fn turned_derivs(d: &FieldDerivs, m: &[[f64; 3]; 3]) -> FieldDerivs {
    let mut t = Terms::<D_TERMS>::zero();
    let all = std::iter::once(&d.p)
        .chain(&d.grad)
        .chain(d.hess.iter().flatten());
    for (k, c) in all.enumerate() {
        t.set(k, *c);
    }
    turned(&t, m).derivs()
}

/// [`turned`] for the real or the imaginary parts (the map is real).
fn turned_parts<const N: usize>(v: &[f64; N], m: &[[f64; 3]; 3]) -> [f64; N] {
    let mut out = [0.0; N];
    out[0] = v[0];
    for a in 0..3 {
        out[1 + a] = m[a][0] * v[1] + m[a][1] * v[2] + m[a][2] * v[3];
    }
    let h: [f64; 9] = std::array::from_fn(|q| v[4 + q]);
    out[4..13].copy_from_slice(&turn_each_index(h, m));
    // Third derivatives, when the terms have them; then fourth.
    if N > S3_AT {
        let full: [f64; 27] = std::array::from_fn(|c| v[S3_AT + AT3[c / 9][c / 3 % 3][c % 3]]);
        let full = turn_each_index(full, m);
        for (q, &[i, j, l]) in SYM3.iter().enumerate() {
            out[S3_AT + q] = full[9 * i + 3 * j + l];
        }
    }
    if N > S4_AT {
        let full: [f64; 81] =
            std::array::from_fn(|c| v[S4_AT + AT4[c / 27][c / 9 % 3][c / 3 % 3][c % 3]]);
        let full = turn_each_index(full, m);
        for (q, s) in SYM4.iter().enumerate() {
            out[S4_AT + q] = full[27 * s[0] + 9 * s[1] + 3 * s[2] + s[3]];
        }
    }
    out
}

/// A full tensor of L = 3ⁿ components (row-major, n indices of 3) with every index turned by
/// `m`: one index at a time, 3·L products each (the index of stride `stride` runs in the middle
/// of each block of 3·stride components).
#[inline(always)]
fn turn_each_index<const L: usize>(mut cur: [f64; L], m: &[[f64; 3]; 3]) -> [f64; L] {
    let mut stride = L / 3;
    while stride >= 1 {
        let prev = cur;
        for block in (0..L).step_by(3 * stride) {
            for inner in block..block + stride {
                let x = [prev[inner], prev[inner + stride], prev[inner + 2 * stride]];
                for (a, row) in m.iter().enumerate() {
                    cur[inner + a * stride] = row[0] * x[0] + row[1] * x[1] + row[2] * x[2];
                }
            }
        }
        stride /= 3;
    }
    cur
}

/// Packs what [`crate::field::ArrayField::expansion_terms`] gives.
pub(crate) fn plain_terms((d, s3, s4): (FieldDerivs, [C64; 10], [C64; 15])) -> Plain {
    let mut t = Plain::zero();
    let hess = d.hess.iter().flatten();
    let all = std::iter::once(&d.p)
        .chain(&d.grad)
        .chain(hess)
        .chain(&s3)
        .chain(&s4);
    for (m, c) in all.enumerate() {
        t.set(m, *c);
    }
    t
}

/// The field at `r` of a [`Plain`] expansion about `c`: p to fourth order in r − c, ∇p to third
/// and the Hessian to second.
#[inline]
pub(crate) fn plain_at(t: &Plain, c: [f64; 3], r: [f64; 3]) -> FieldDerivs {
    plain_at_in(Isa::current(), t, c, r)
}

// Compiled for the wider instruction sets too (more registers, three-operand forms): the same
// operations in the same order, so the same bits on every CPU.
crate::isa::variants!(plain_at_in(t: &Plain, c: [f64; 3], r: [f64; 3]) -> FieldDerivs => plain_at_body, plain_at_body);
crate::isa::variants!(envelope_at_in(a: &Envelope, c: [f64; 3], o: [f64; 3], k: f64, r: [f64; 3]) -> FieldDerivs => envelope_at_body, envelope_at_body);

#[inline(always)]
fn plain_at_body(t: &Plain, c: [f64; 3], r: [f64; 3]) -> FieldDerivs {
    let dl = [r[0] - c[0], r[1] - c[1], r[2] - c[2]];
    let z = C64::new(0.0, 0.0);
    // Contractions with δ: q1 = Q·δ, q2 = Q·δδ, q3 = Q·δδδ; t1 = T·δ, t2 = T·δδ.
    let mut q2 = [[z; 3]; 3];
    let mut t1 = [[z; 3]; 3];
    each_sym!(|i, j| {
        let mut acc2 = z;
        let mut acc1 = z;
        for k in 0..3 {
            let q = |l: usize| t.at(S4_AT + AT4[i][j][k][l]);
            let q1 = q(0) * dl[0] + q(1) * dl[1] + q(2) * dl[2];
            acc2 += q1 * dl[k];
            acc1 += t.at(S3_AT + AT3[i][j][k]) * dl[k];
        }
        (q2[i][j], q2[j][i]) = (acc2, acc2);
        (t1[i][j], t1[j][i]) = (acc1, acc1);
    });
    let d = t.derivs();
    let h = &d.hess;
    let mut out = FieldDerivs::default();
    let mut q3 = [z; 3];
    let mut t2 = [z; 3];
    let mut h1 = [z; 3];
    for i in 0..3 {
        for j in 0..3 {
            q3[i] += q2[i][j] * dl[j];
            t2[i] += t1[i][j] * dl[j];
            h1[i] += h[i][j] * dl[j];
            out.hess[i][j] = h[i][j] + t1[i][j] + q2[i][j] * 0.5;
        }
        out.grad[i] = d.grad[i] + h1[i] + t2[i] * 0.5 + q3[i] * (1.0 / 6.0);
    }
    let mut p = d.p;
    for i in 0..3 {
        p += (d.grad[i] + h1[i] * 0.5 + t2[i] * (1.0 / 6.0) + q3[i] * (1.0 / 24.0)) * dl[i];
    }
    out.p = p;
    out
}

/// e^{iφ} for a phase φ = k|r − o| ≥ 0, by the lanes' sin/cos (within 4e-16 of libm's; inline
/// in the evaluation's own instruction set, where libm's was a call each time).
#[inline(always)]
fn unit_phase(phi: f64) -> C64 {
    let (s, c) = crate::field_lanes::sin_cos(phi);
    C64::new(c, s)
}

/// The phase φ = k|r − o| at r: its gradient, Hessian and third derivatives, and |r − o|.
struct Phase {
    d1: [f64; 3],
    d2: [[f64; 3]; 3],
    u: [f64; 3],
    dist: f64,
    k: f64,
}

impl Phase {
    /// ∇φ = k·u, ∂ᵢⱼφ = k(δᵢⱼ − uᵢuⱼ)/R, u the unit vector from o (written out: it is taken
    /// at every evaluation of a moving board).
    #[inline(always)]
    fn at(r: [f64; 3], o: [f64; 3], k: f64) -> Phase {
        let v = [r[0] - o[0], r[1] - o[1], r[2] - o[2]];
        let dist = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let inv = 1.0 / dist;
        let u = [v[0] * inv, v[1] * inv, v[2] * inv];
        let kr = k * inv;
        let mut d2 = [[0.0; 3]; 3];
        each_sym!(|i, j| {
            let x = kr * (if i == j { 1.0 } else { 0.0 } - u[i] * u[j]);
            (d2[i][j], d2[j][i]) = (x, x);
        });
        Phase {
            d1: [k * u[0], k * u[1], k * u[2]],
            d2,
            u,
            dist,
            k,
        }
    }

    /// ∂ᵢⱼₗφ = −(k/R²)(δᵢⱼuₗ + δᵢₗuⱼ + δⱼₗuᵢ − 3uᵢuⱼuₗ).
    fn d3(&self, [i, j, l]: [usize; 3]) -> f64 {
        let u = &self.u;
        let delta = |a: usize, b: usize| f64::from(u8::from(a == b));
        let s =
            delta(i, j) * u[l] + delta(i, l) * u[j] + delta(j, l) * u[i] - 3.0 * u[i] * u[j] * u[l];
        -self.k / (self.dist * self.dist) * s
    }
}

/// The envelope's terms about `c` of a field with p, ∇p, Hessian `d` and third derivatives `s3`
/// ([`SYM3`] order) there, for a board centred at `o` (wavenumber `k`): the derivatives of
/// A = p·e^{−iφ} by Leibniz, e^{−iφ}'s being e^{−iφ} times
/// e₁ = −iφᵢ, e₂ = −iφᵢⱼ − φᵢφⱼ, e₃ = −iφᵢⱼₗ − Σ₃φᵢⱼφₗ + iφᵢφⱼφₗ.
#[inline]
pub(crate) fn envelope_terms(
    (d, s3): (&FieldDerivs, &[C64; 10]),
    c: [f64; 3],
    o: [f64; 3],
    k: f64,
) -> Envelope {
    envelope_terms_in(Isa::current(), d, s3, c, o, k)
}

crate::isa::variants!(envelope_terms_in(d: &FieldDerivs, s3: &[C64; 10], c: [f64; 3], o: [f64; 3], k: f64) -> Envelope => envelope_terms_body, envelope_terms_body);

#[inline(always)]
fn envelope_terms_body(
    d: &FieldDerivs,
    s3: &[C64; 10],
    c: [f64; 3],
    o: [f64; 3],
    k: f64,
) -> Envelope {
    let ph = Phase::at(c, o, k);
    let (f1, f2) = (&ph.d1, &ph.d2);
    let e1 = f1.map(|x| C64::new(0.0, -x));
    let e2 = |i: usize, j: usize| C64::new(-f1[i] * f1[j], -f2[i][j]);
    let back = unit_phase(k * ph.dist).conj();
    let mut t = Envelope::zero();
    t.set(0, d.p * back);
    for i in 0..3 {
        t.set(1 + i, (d.grad[i] + d.p * e1[i]) * back);
        for j in 0..3 {
            let a = d.hess[i][j] + d.grad[i] * e1[j] + d.grad[j] * e1[i] + d.p * e2(i, j);
            t.set(4 + 3 * i + j, a * back);
        }
    }
    each_sym3!(|m, i, j, l| {
        let sum3 = f2[i][j] * f1[l] + f2[i][l] * f1[j] + f2[j][l] * f1[i];
        let e3 = C64::new(-sum3, -ph.d3([i, j, l]) + f1[i] * f1[j] * f1[l]);
        let h = &d.hess;
        let a = s3[m]
            + h[i][j] * e1[l]
            + h[i][l] * e1[j]
            + h[j][l] * e1[i]
            + d.grad[i] * e2(j, l)
            + d.grad[j] * e2(i, l)
            + d.grad[l] * e2(i, j)
            + d.p * e3;
        t.set(S3_AT + m, a * back);
    });
    t
}

/// The field at `r` (p, ∇p, Hessian) of a board centred at `o` whose envelope about `c` has the
/// terms `a`: the envelope to third order in r − c, its gradient to second and its Hessian to
/// first, times the exact phase e^{ik|r − o|} and its derivatives.
#[inline]
pub(crate) fn envelope_at(
    a: &Envelope,
    c: [f64; 3],
    o: [f64; 3],
    k: f64,
    r: [f64; 3],
) -> FieldDerivs {
    envelope_at_in(Isa::current(), a, c, o, k, r)
}

#[inline(always)]
fn envelope_at_body(a: &Envelope, c: [f64; 3], o: [f64; 3], k: f64, r: [f64; 3]) -> FieldDerivs {
    let dl = [r[0] - c[0], r[1] - c[1], r[2] - c[2]];
    let z = C64::new(0.0, 0.0);
    // t1 = T·δ (the third derivatives contracted once), t2 = T·δδ, h1 = H·δ.
    let mut t1 = [[z; 3]; 3];
    each_sym!(|i, j| {
        let t = |l: usize| a.at(S3_AT + AT3[i][j][l]);
        let v = t(0) * dl[0] + t(1) * dl[1] + t(2) * dl[2];
        (t1[i][j], t1[j][i]) = (v, v);
    });
    let hess = |i: usize, j: usize| a.at(4 + 3 * i + j);
    let (mut t2, mut h1) = ([z; 3], [z; 3]);
    for i in 0..3 {
        for j in 0..3 {
            t2[i] += t1[i][j] * dl[j];
            h1[i] += hess(i, j) * dl[j];
        }
    }
    let mut grad = [z; 3];
    let mut env = a.at(0);
    for i in 0..3 {
        grad[i] = a.at(1 + i) + h1[i] + t2[i] * 0.5;
        env += (a.at(1 + i) + h1[i] * 0.5 + t2[i] * (1.0 / 6.0)) * dl[i];
    }
    let ph = Phase::at(r, o, k);
    let (f1, f2) = (&ph.d1, &ph.d2);
    let turn = unit_phase(k * ph.dist);
    let i_env = C64::new(-env.im, env.re);
    let mut out = FieldDerivs {
        p: env * turn,
        ..FieldDerivs::default()
    };
    for i in 0..3 {
        out.grad[i] = (grad[i] + i_env * f1[i]) * turn;
    }
    each_sym!(|i, j| {
        let cross = grad[i] * f1[j] + grad[j] * f1[i];
        let h = hess(i, j) + t1[i][j] + C64::new(-cross.im, cross.re) + i_env * f2[i][j]
            - env * (f1[i] * f1[j]);
        let h = h * turn;
        (out.hess[i][j], out.hess[j][i]) = (h, h);
    });
    out
}

/// Shares of one board kept at most: the lattice centres a bead in its trap keeps coming back
/// to while that board stands still.
const SHARES_KEPT: usize = 32;

/// One board's shares about the lattice nodes the bead has been near since the board last
/// moved or changed its drive (then they are dropped).
#[derive(Debug, Clone)]
pub(crate) struct Shares<T>(Vec<([i32; 3], T)>);

impl<T> Default for Shares<T> {
    fn default() -> Self {
        Shares(Vec::new())
    }
}

impl<T> Shares<T> {
    /// The share about the lattice node `key`, made by `make` if it is not kept.
    pub fn about(&mut self, key: [i32; 3], make: impl FnOnce() -> T) -> &T {
        let at = match self.0.iter().position(|(k, _)| *k == key) {
            Some(at) => at,
            None => {
                if self.0.len() >= SHARES_KEPT {
                    self.0.clear();
                }
                self.0.push((key, make()));
                self.0.len() - 1
            }
        };
        &self.0[at].1
    }

    pub fn clear(&mut self) {
        self.0.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::Board;
    use crate::field::{Activation, ArrayField};
    use crate::medium::Acoustic;

    /// The unrolled index lists are the tables, in their order.
    #[test]
    fn the_unrolled_index_lists_are_the_tables() {
        let mut pairs = Vec::new();
        each_sym!(|i, j| {
            pairs.push((i, j));
        });
        assert_eq!(pairs, crate::field::SYM.to_vec());
        let mut triples = Vec::new();
        each_sym3!(|m, i, j, l| {
            triples.push((m, [i, j, l]));
        });
        assert_eq!(
            triples,
            SYM3.iter().copied().enumerate().collect::<Vec<_>>()
        );
    }

    /// Every component of the full index tensors finds its independent one: the sorted indices.
    #[test]
    fn symmetric_tensor_tables_point_at_the_sorted_indices() {
        for i in 0..3 {
            for j in 0..3 {
                for l in 0..3 {
                    let mut s = [i, j, l];
                    s.sort_unstable();
                    assert_eq!(SYM3[AT3[i][j][l]], s);
                    for q in 0..3 {
                        let mut s = [i, j, l, q];
                        s.sort_unstable();
                        assert_eq!(SYM4[AT4[i][j][l][q]], s);
                    }
                }
            }
        }
    }

    /// A board's terms taken in its own frame and turned are the terms of the board placed
    /// (its transducers moved and turned) at the placed point: p's to fourth order, the
    /// envelope's to third, to rounding against their size.
    #[test]
    fn terms_in_the_own_frame_turned_are_those_of_the_placed_board() {
        use crate::board_frame::BoardFrame;
        use nalgebra::Rotation3;
        let model = Acoustic::default();
        let k = model.wavenumber();
        let own = board_at(&model, [0.0; 3], true, [0.01, 0.0, 0.03]);
        let frame = BoardFrame::new(
            Rotation3::from_euler_angles(0.2, -0.15, 2.3),
            [0.21, -0.12, 0.01],
        );
        let pos: Vec<[f64; 3]> = own.positions().iter().map(|&p| frame.place(p)).collect();
        let nor: Vec<[f64; 3]> = own.given_normals().iter().map(|&n| frame.turn(n)).collect();
        let placed = ArrayField::from_sources(&model, &pos, &nor, None, own.drive()).unwrap();
        let m = frame.matrix();
        // A point in front of the placed board, off its axis (behind it a piston sends nothing).
        let c = frame.place([0.03, -0.02, 0.05]);
        let c_own = frame.to_own(c);
        let close = |a: &[f64], b: &[f64], what: &str| {
            let size = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            for (q, (x, y)) in a.iter().zip(b).enumerate() {
                assert!(
                    (x - y).abs() < 1e-9 * size,
                    "{what} term {q}: {x:e} against {y:e}"
                );
            }
        };
        let want = plain_terms(placed.expansion_terms(c));
        let got = turned(&plain_terms(own.expansion_terms(c_own)), &m);
        close(&got.re, &want.re, "plain re");
        close(&got.im, &want.im, "plain im");
        let o_own = [0.0, 0.0, 0.0];
        let (d, s3) = placed.third_terms(c);
        let want = envelope_terms((&d, &s3), c, frame.place(o_own), k);
        let (d, s3) = own.third_terms(c_own);
        let got = turned(&envelope_terms((&d, &s3), c_own, o_own, k), &m);
        close(&got.re, &want.re, "envelope re");
        close(&got.im, &want.im, "envelope im");
    }

    /// An 8×8 board centred at `o`, facing `up` or down, focused at `focus`.
    fn board_at(model: &Acoustic, o: [f64; 3], up: bool, focus: [f64; 3]) -> ArrayField {
        let b = Board::acoustobots_8x8();
        let flip = if up { 1.0 } else { -1.0 };
        let pos: Vec<[f64; 3]> = b
            .transducers
            .iter()
            .map(|t| [o[0] + t.position[0], o[1] + flip * t.position[1], o[2]])
            .collect();
        let normals = vec![[0.0, 0.0, flip]; pos.len()];
        let k = model.wavenumber();
        let drive: Vec<Activation> = pos
            .iter()
            .map(|p| Activation {
                amplitude: 1.0,
                phase: -k * dist(*p, focus),
            })
            .collect();
        ArrayField::from_sources(model, &pos, &normals, None, &drive).unwrap()
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    /// Worst relative errors of p, ∇p (against k|p|) and the Hessian (against k²|p|) over
    /// points at distance `rho` from `c` in 26 directions (the faces, edges and corners of a
    /// cube about c).
    fn worst(
        f: &ArrayField,
        c: [f64; 3],
        rho: f64,
        k: f64,
        approx: impl Fn([f64; 3]) -> FieldDerivs,
    ) -> [f64; 3] {
        let mut w = [0.0f64; 3];
        for code in 0..27 {
            let d = [code / 9, code / 3 % 3, code % 3].map(|v| v as f64 - 1.0);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if n == 0.0 {
                continue;
            }
            let r = [0, 1, 2].map(|i| c[i] + rho * d[i] / n);
            let (a, e) = (approx(r), f.derivs(r));
            let scale = e.p.norm();
            w[0] = w[0].max((a.p - e.p).norm() / scale);
            let g = (0..3)
                .map(|i| (a.grad[i] - e.grad[i]).norm_sqr())
                .sum::<f64>();
            w[1] = w[1].max(g.sqrt() / (k * scale));
            let h = (0..9)
                .map(|m| (a.hess[m / 3][m % 3] - e.hess[m / 3][m % 3]).norm_sqr())
                .sum::<f64>();
            w[2] = w[2].max(h.sqrt() / (k * k * scale));
        }
        w
    }

    /// At its own centre the envelope gives the field back (the Leibniz terms and the
    /// modulation undo each other), and its error falls as the fourth power of the radius for p
    /// (a third-order expansion): a wrong derivative would leave a lower power.
    #[test]
    fn the_envelope_gives_the_field_back_and_converges_at_fourth_order() {
        let model = Acoustic::default();
        let k = model.wavenumber();
        let o = [0.0, 0.25, 0.0];
        let f = board_at(&model, o, true, [0.0, 0.25, 0.05]);
        let c = [0.0, 0.0, 0.05];
        let (d, s3, _) = f.expansion_terms(c);
        let t = envelope_terms((&d, &s3), c, o, k);
        let back = worst(&f, c, 0.0, k, |_| envelope_at(&t, c, o, k, c));
        assert!(back.iter().all(|&e| e < 1e-12), "{back:?}");
        let lambda = model.wavelength();
        let err = |rho: f64| worst(&f, c, rho, k, |r| envelope_at(&t, c, o, k, r));
        let (e1, e2) = (err(lambda / 8.0), err(lambda / 16.0));
        // p to third order, ∇p to second, the Hessian to first: ratios 16, 8, 4 as ρ halves.
        for (m, want) in [16.0, 8.0, 4.0].into_iter().enumerate() {
            let ratio = e1[m] / e2[m];
            assert!(
                ratio > 0.8 * want && ratio < 1.25 * want,
                "term {m}: ratio {ratio}"
            );
        }
    }

    /// A moving board takes the band its own distance falls in: the bands run from the farthest
    /// in, each finer than the one beyond it, and a board just inside a band's edge takes the
    /// finer band's radius (the one its accuracy was checked for), never a wider one.
    #[test]
    fn a_moving_board_takes_the_band_of_its_distance() {
        use crate::bead::{moving_recentre_wavelengths as rho_at, MOVING_NEIGHBOUR_BANDS as B};
        for w in B.windows(2) {
            let ((far, wide), (near, fine)) = (w[0], w[1]);
            assert!(far > near && wide > fine, "{w:?}");
            assert_eq!(rho_at(far), wide);
            assert_eq!(rho_at(far - 1e-9), fine);
            assert_eq!(rho_at(near), fine);
        }
        assert_eq!(rho_at(10.0), B[0].1);
        assert_eq!(B[B.len() - 1].0, 0.0);
    }

    /// The radii the bead uses: for a board 0.25 m away the envelope at λ/12, for one 0.15 m
    /// away at λ/20, and for one in each wider band of `MOVING_NEIGHBOUR_BANDS` at its own
    /// (0.4 m: λ/8, 0.5 m: λ/6, 0.75 m: λ/5, 1 m: λ/4) is at least as accurate, in p, ∇p and
    /// the Hessian alike, as p expanded itself at λ/40 (the radius used before); for a board
    /// facing the bead 6 cm above, at λ/100 as p at λ/80. Each band is checked at its near
    /// edge, where its envelope varies fastest.
    #[test]
    fn the_envelope_at_the_wider_radius_is_as_accurate_as_the_plain_expansion_was() {
        let model = Acoustic::default();
        let (k, lambda) = (model.wavenumber(), model.wavelength());
        let cases = [
            ("0.25 m abreast", [0.0, 0.25, 0.0], true, 0.05, 12.0, 40.0),
            (
                "0.25 m abreast, bead at 1 cm",
                [0.0, 0.25, 0.0],
                true,
                0.01,
                12.0,
                40.0,
            ),
            (
                "0.25 m on the diagonal",
                [0.177, 0.177, 0.0],
                true,
                0.03,
                12.0,
                40.0,
            ),
            ("0.15 m abreast", [0.0, 0.15, 0.0], true, 0.01, 20.0, 40.0),
            (
                "0.15 m abreast, bead at 5 cm",
                [0.0, 0.15, 0.0],
                true,
                0.05,
                20.0,
                40.0,
            ),
            (
                "facing 6 cm above",
                [0.0, 0.0, 0.11],
                false,
                0.05,
                100.0,
                80.0,
            ),
        ];
        // The bands beyond the distant one, each at its near edge: abreast (the bead at 5 and
        // 1 cm) and on the diagonal (at 3 cm).
        let bands = crate::bead::MOVING_NEIGHBOUR_BANDS
            .iter()
            .filter(|&&(from, _)| from > crate::bead::DISTANT_NEIGHBOUR_M)
            .flat_map(|&(d, rho)| {
                let diag = d / 2f64.sqrt();
                [
                    (format!("{d} m abreast"), [0.0, d, 0.0], 0.05),
                    (format!("{d} m abreast, bead at 1 cm"), [0.0, d, 0.0], 0.01),
                    (format!("{d} m on the diagonal"), [diag, diag, 0.0], 0.03),
                ]
                .map(|(name, o, h)| (name, o, true, h, 1.0 / rho, 40.0))
            });
        let cases = cases
            .into_iter()
            .map(|(name, o, up, h, e, p)| (name.to_string(), o, up, h, e, p))
            .chain(bands);
        for (name, o, up, h, env_div, plain_div) in cases {
            let focus = if up { [o[0], o[1], h] } else { [0.0, 0.0, h] };
            let f = board_at(&model, o, up, focus);
            let c = [0.0, 0.0, h];
            let (d, s3, _) = f.expansion_terms(c);
            let t = envelope_terms((&d, &s3), c, o, k);
            let env = worst(&f, c, lambda / env_div, k, |r| envelope_at(&t, c, o, k, r));
            let p = plain_terms(f.expansion_terms(c));
            let plain = worst(&f, c, lambda / plain_div, k, |r| plain_at(&p, c, r));
            let show = |e: [f64; 3]| e.map(|x| format!("{x:.1e}")).join(", ");
            println!(
                "{name}: envelope at λ/{env_div}: {}; p itself at λ/{plain_div}: {} (p, ∇p, H)",
                show(env),
                show(plain)
            );
            for m in 0..3 {
                assert!(
                    env[m] <= plain[m],
                    "{name}: term {m}: {env:?} against {plain:?}"
                );
            }
        }
    }
}
