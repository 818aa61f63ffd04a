//! The field, its gradient and its Hessian summed over transducers in lanes of f64 (or f32, for
//! the bead's fast path and neighbours' shares: [`Lanes::derivs_f32`]): what
//! [`crate::field::ArrayField::derivs`], `unit_terms_into` and `combine` run when the piston's
//! directivity is within its power series (k·a < 4, every shipped transducer).
//!
//! The transducers are held as structure of arrays in chunks of 8, padded with silent ones; the
//! propagator's sin/cos is a polynomial (no libm call), so each lane's terms are plain
//! arithmetic the compiler vectorises. The code is compiled for AVX-512, AVX2 and plain x86-64
//! and chosen at run time ([`Isa`]); no multiply-add is fused and every lane of a chunk is summed
//! in one fixed order, so every variant gives the same bits: results do not depend on the
//! machine.

use crate::directivity::{directivity_series, directivity_series_g3, series_g3_in, series_in};
use crate::field::{C64, SYM, UNIT_TERMS};
use crate::isa::Isa;
use crate::real::Real;

/// Transducers per chunk: the layout of the stores and of the sums' lanes.
pub(crate) const L: usize = 8;

/// Re and im of the ten unit terms (f, ∇f, Hessian in [`SYM`] order), lane by lane.
type Terms<T, const N: usize> = ([V<T, N>; UNIT_TERMS], [V<T, N>; UNIT_TERMS]);

#[inline(always)]
fn zero_terms<T: Lane, const N: usize>() -> Terms<T, N> {
    let z = V::<T, N>::splat(0.0);
    ([z; UNIT_TERMS], [z; UNIT_TERMS])
}

// Each body is generic in its vector width: N lanes at a time, G = 8/N groups of them per chunk.
// Group h of a chunk is lanes h·N… of the 8-lane layout and is summed into accumulator h, so
// every lane adds the same transducers in the same order whatever the width: the same bits.
// AVX-512 and AVX2 take a chunk in halves of 4 lanes, the baseline (SSE2) in quarters of 2. A
// whole chunk at once spilled AVX2's 16 registers (in halves the ten-robot fleet, mostly
// neighbours' expansions, runs 1.8× faster: docs/benchmarks.md), and built beside the halves
// the compiler left much of AVX-512's copy unvectorised; in halves both are vector code
// throughout.
crate::isa::variants!(derivs_in(s: &Lanes, r: [f64; 3]) -> [C64; UNIT_TERMS] => derivs_body::<f64, 4, 2>, derivs_body::<f64, 2, 4>);
crate::isa::variants!(unit_terms_in(s: &Lanes, r: [f64; 3], out: &mut [f64]) -> [C64; UNIT_TERMS] => unit_terms_body::<4, 2>, unit_terms_body::<2, 4>);
crate::isa::variants!(combine_in(s: &Lanes, units: &[f64]) -> [C64; UNIT_TERMS] => combine_body::<4, 2>, combine_body::<2, 4>);
crate::isa::variants!(expansion_in(s: &Lanes, r: [f64; 3]) -> ExpansionTerms => expansion_body::<f64, 4, 2, true>, expansion_body::<f64, 2, 4, true>);
crate::isa::variants!(third_in(s: &Lanes, r: [f64; 3]) -> ([C64; UNIT_TERMS], [C64; 10]) => third_body::<f64, 4, 2>, third_body::<f64, 2, 4>);
// In f32 a chunk is one AVX2 vector (8 lanes), or two of the baseline's four.
crate::isa::variants!(derivs_in_f32(s: &Lanes, r: [f64; 3]) -> [C64; UNIT_TERMS] => derivs_body::<f32, 8, 1>, derivs_body::<f32, 4, 2>);
crate::isa::variants!(third_in_f32(s: &Lanes, r: [f64; 3]) -> ([C64; UNIT_TERMS], [C64; 10]) => third_body::<f32, 8, 1>, third_body::<f32, 4, 2>);

/// p, ∇p and the Hessian ([`UNIT_TERMS`], as `derivs` gives them), the exact third derivatives
/// ([`crate::field::SYM3`] order) and the far-field fourth ([`crate::field::SYM4`] order).
pub(crate) type ExpansionTerms = ([C64; UNIT_TERMS], [C64; 10], [C64; 15]);

/// Transducers as structure of arrays in one float type, padded to a multiple of [`L`] with
/// silent ones (no drive, 1 m below, facing up); `cr`, `ci` the drive coefficients.
#[derive(Debug, Clone, Default)]
pub(crate) struct Geometry<T> {
    px: Vec<T>,
    py: Vec<T>,
    pz: Vec<T>,
    nx: Vec<T>,
    ny: Vec<T>,
    nz: Vec<T>,
    cr: Vec<T>,
    ci: Vec<T>,
}

impl Geometry<f64> {
    fn set(&mut self, pos: &[[f64; 3]], normal: &[[f64; 3]]) {
        let mp = pos.len().div_ceil(L) * L;
        // Generic, not `dyn Iterator`: a moving neighbour's board is set again every refresh.
        fn fill(v: &mut Vec<f64>, from: &[[f64; 3]], axis: usize, pad: f64, len: usize) {
            v.clear();
            v.extend(from.iter().map(|p| p[axis]));
            v.resize(len, pad);
        }
        fill(&mut self.px, pos, 0, 0.0, mp);
        fill(&mut self.py, pos, 1, 0.0, mp);
        fill(&mut self.pz, pos, 2, -1.0, mp);
        fill(&mut self.nx, normal, 0, 0.0, mp);
        fill(&mut self.ny, normal, 1, 0.0, mp);
        fill(&mut self.nz, normal, 2, 1.0, mp);
    }

    fn set_coefs(&mut self, coef: &[C64]) {
        let mp = self.px.len();
        self.cr.clear();
        self.cr.extend(coef.iter().map(|c| c.re));
        self.cr.resize(mp, 0.0);
        self.ci.clear();
        self.ci.extend(coef.iter().map(|c| c.im));
        self.ci.resize(mp, 0.0);
    }
}

impl Geometry<f32> {
    /// The f64 lanes' transducers (padding included), rounded: contiguous conversions.
    fn narrow_geometry(&mut self, g: &Geometry<f64>) {
        narrow(&mut self.px, &g.px);
        narrow(&mut self.py, &g.py);
        narrow(&mut self.pz, &g.pz);
        narrow(&mut self.nx, &g.nx);
        narrow(&mut self.ny, &g.ny);
        narrow(&mut self.nz, &g.nz);
    }

    /// The f64 lanes' drive coefficients, rounded.
    fn narrow_coefs(&mut self, g: &Geometry<f64>) {
        narrow(&mut self.cr, &g.cr);
        narrow(&mut self.ci, &g.ci);
    }
}

fn narrow(v: &mut Vec<f32>, from: &[f64]) {
    v.clear();
    v.extend(from.iter().map(|&x| x as f32));
}

/// The transducers in lanes of f64 (the field as the planner and the exact path take it) and of
/// f32 (a fast path's own error is far larger: see [`Lanes::third_terms_f32`]).
#[derive(Debug, Clone, Default)]
pub(crate) struct Lanes {
    f64s: Geometry<f64>,
    f32s: Geometry<f32>,
    pub k: f64,
    pub ka2: f64,
    pub min_d2: f64,
    isa: Option<Isa>,
}

impl Lanes {
    pub fn set_geometry(&mut self, pos: &[[f64; 3]], normal: &[[f64; 3]]) {
        self.f64s.set(pos, normal);
        self.f32s.narrow_geometry(&self.f64s);
        self.isa.get_or_insert_with(Isa::current);
    }

    pub fn set_coefs(&mut self, coef: &[C64]) {
        self.f64s.set_coefs(coef);
        self.f32s.narrow_coefs(&self.f64s);
    }

    /// Lanes of transducers (padded), a multiple of [`L`].
    fn len(&self) -> usize {
        self.f64s.px.len()
    }

    fn isa(&self) -> Isa {
        self.isa.unwrap_or_else(Isa::portable)
    }

    /// Σ_t coef_t · (f_t, ∇f_t, Hf_t)(r).
    pub fn derivs(&self, r: [f64; 3]) -> [C64; UNIT_TERMS] {
        derivs_in(self.isa(), self, r)
    }

    /// f64 `unit_terms_into` fills: 20 per transducer, padded to whole chunks.
    pub fn store_len(&self) -> usize {
        self.len() / L * CHUNK_F64
    }

    /// The same, every transducer's unit terms written to `out` ([`Lanes::store_len`] f64, in
    /// the lanes' own order: for [`Lanes::combine`] only).
    pub fn unit_terms_into(&self, r: [f64; 3], out: &mut [f64]) -> [C64; UNIT_TERMS] {
        unit_terms_in(self.isa(), self, r, out)
    }

    /// What a local Taylor expansion about `r` needs ([`ExpansionTerms`]) in one pass: the
    /// first ten exactly as [`Lanes::derivs`] gives them (same bits).
    pub fn expansion_terms(&self, r: [f64; 3]) -> ExpansionTerms {
        expansion_in(self.isa(), self, r)
    }

    /// The same without the fourth derivatives (their arithmetic is left out of the pass): the
    /// first ten and the third derivatives to the bit.
    pub fn third_terms(&self, r: [f64; 3]) -> ([C64; UNIT_TERMS], [C64; 10]) {
        third_in(self.isa(), self, r)
    }

    /// [`Lanes::derivs`] in f32 lanes (their partial sums added in f64).
    pub fn derivs_f32(&self, r: [f64; 3]) -> [C64; UNIT_TERMS] {
        derivs_in_f32(self.isa(), self, r)
    }

    /// [`Lanes::third_terms`] in f32 lanes (their partial sums added in f64): a chunk is one AVX2
    /// vector, not two. Each order within 5e-6 (over the board) and 2e-5 (1.5 m away: the phase
    /// k·d in f32) of what the transducers bring to it (tests/field.rs).
    pub fn third_terms_f32(&self, r: [f64; 3]) -> ([C64; UNIT_TERMS], [C64; 10]) {
        third_in_f32(self.isa(), self, r)
    }

    /// The sum of the current drive over stored unit terms: the same products and sums as
    /// [`Lanes::derivs`] at the point they were stored at, so the same bits.
    pub fn combine(&self, units: &[f64]) -> [C64; UNIT_TERMS] {
        combine_in(self.isa(), self, units)
    }
}

/// What the lanes need of their float beyond arithmetic: their copy of the transducers, sin/cos
/// and the directivity's series to that float's precision.
pub(crate) trait Lane: Real {
    fn geometry(s: &Lanes) -> &Geometry<Self>;
    fn sin_cos(x: Self) -> (Self, Self);
    fn directivity(q: Self) -> (Self, Self, Self);
    fn directivity_g3(q: Self) -> Self;
}

impl Lane for f64 {
    #[inline(always)]
    fn geometry(s: &Lanes) -> &Geometry<f64> {
        &s.f64s
    }
    #[inline(always)]
    fn sin_cos(x: f64) -> (f64, f64) {
        sin_cos(x)
    }
    #[inline(always)]
    fn directivity(q: f64) -> (f64, f64, f64) {
        directivity_series(q)
    }
    #[inline(always)]
    fn directivity_g3(q: f64) -> f64 {
        directivity_series_g3(q)
    }
}

impl Lane for f32 {
    #[inline(always)]
    fn geometry(s: &Lanes) -> &Geometry<f32> {
        &s.f32s
    }
    #[inline(always)]
    fn sin_cos(x: f32) -> (f32, f32) {
        // GS-PAT's f32 sin/cos, unfused (the lanes' bits must not depend on the instruction set).
        crate::gspat_f32::sin_cos::<false>(x)
    }
    #[inline(always)]
    fn directivity(q: f32) -> (f32, f32, f32) {
        series_in::<f32, 12>(q)
    }
    #[inline(always)]
    fn directivity_g3(q: f32) -> f32 {
        series_g3_in::<f32, 12>(q)
    }
}

/// For every group `h` of every chunk, `$body` with `$o` the group's first transducer.
macro_rules! for_groups {
    ($s:expr, $n:expr, $g:expr, |$o:ident, $h:ident| $body:block) => {
        debug_assert_eq!($n * $g, L);
        for c in 0..$s.len() / L {
            for $h in 0..$g {
                let $o = c * L + $h * $n;
                $body
            }
        }
    };
}

#[inline(always)]
fn derivs_body<T: Lane, const N: usize, const G: usize>(
    s: &Lanes,
    r: [f64; 3],
) -> [C64; UNIT_TERMS] {
    let mut acc = [zero_terms::<T, N>(); G];
    for_groups!(s, N, G, |o, h| {
        let u = chunk_terms(s, &Chunk::at(s, o, r));
        accumulate(&mut acc[h], s, o, &u);
    });
    reduce(&acc)
}

/// f64 a chunk's unit terms take in a store: `[part][m][lane]` (part 0 re, 1 im), so that each
/// term of the 8 lanes is one contiguous vector.
const CHUNK_F64: usize = 2 * UNIT_TERMS * L;

/// Where term `k` of the vector at transducer offset `o` lies in a store.
#[inline(always)]
fn stored<const N: usize>(o: usize, k: usize) -> std::ops::Range<usize> {
    let start = o / L * CHUNK_F64 + k * L + o % L;
    start..start + N
}

#[inline(always)]
fn unit_terms_body<const N: usize, const G: usize>(
    s: &Lanes,
    r: [f64; 3],
    out: &mut [f64],
) -> [C64; UNIT_TERMS] {
    let mut acc = [zero_terms::<f64, N>(); G];
    for_groups!(s, N, G, |o, h| {
        let u = chunk_terms(s, &Chunk::at(s, o, r));
        accumulate(&mut acc[h], s, o, &u);
        macro_rules! store {
            ($($m:literal)*) => {$(
                out[stored::<N>(o, $m)].copy_from_slice(&u.0[$m].0);
                out[stored::<N>(o, UNIT_TERMS + $m)].copy_from_slice(&u.1[$m].0);
            )*};
        }
        store!(0 1 2 3 4 5 6 7 8 9);
    });
    reduce(&acc)
}

#[inline(always)]
fn combine_body<const N: usize, const G: usize>(s: &Lanes, units: &[f64]) -> [C64; UNIT_TERMS] {
    let mut acc = [zero_terms::<f64, N>(); G];
    for_groups!(s, N, G, |o, h| {
        let at = |k: usize| V::<f64, N>::load(&units[stored::<N>(o, k)]);
        let mut u = zero_terms::<f64, N>();
        // Written out (see `accumulate`).
        macro_rules! load {
            ($($m:literal)*) => {$(
                u.0[$m] = at($m);
                u.1[$m] = at(UNIT_TERMS + $m);
            )*};
        }
        load!(0 1 2 3 4 5 6 7 8 9);
        accumulate(&mut acc[h], s, o, &u);
    });
    reduce(&acc)
}

/// The far-field fourth derivatives f·n̂n̂n̂n̂ ([`crate::field::SYM4`] order) of terms `f`
/// (already multiplied by k⁴) arriving along `nh`.
#[inline(always)]
fn far_fourth<T: Lane, const N: usize>(f: Cx<T, N>, nh: &[V<T, N>; 3]) -> [Cx<T, N>; 15] {
    let zero = V::<T, N>::splat(0.0);
    let mut t4 = [(zero, zero); 15];
    macro_rules! fourth {
        ($($m:literal)*) => {$({
            let [i, j, l, q] = crate::field::SYM4[$m];
            t4[$m] = scale(f, nh[i] * nh[j] * nh[l] * nh[q]);
        })*};
    }
    fourth!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);
    t4
}

/// With `FOURTH` false the fourth derivatives are not summed (and come back zero): the compiler
/// leaves their arithmetic out of the pass.
#[inline(always)]
fn expansion_body<T: Lane, const N: usize, const G: usize, const FOURTH: bool>(
    s: &Lanes,
    r: [f64; 3],
) -> ExpansionTerms {
    let mut acc = [zero_terms::<T, N>(); G];
    let zero = (V::<T, N>::splat(0.0), V::<T, N>::splat(0.0));
    let (mut t3, mut t4) = ([[zero; 10]; G], [[zero; 15]; G]);
    for_groups!(s, N, G, |o, h| {
        let ch = Chunk::at(s, o, r);
        let u = chunk_terms(s, &ch);
        accumulate(&mut acc[h], s, o, &u);
        let (u3, u4) = chunk_higher(s, &ch);
        let g = T::geometry(s);
        let cf = (
            V::<T, N>::load(&g.cr[o..o + N]),
            V::<T, N>::load(&g.ci[o..o + N]),
        );
        let (t3, t4) = (&mut t3[h], &mut t4[h]);
        // Written out (see `accumulate`).
        macro_rules! acc3 {
            ($($m:literal)*) => {$( t3[$m] = add(t3[$m], mul(cf, u3[$m])); )*};
        }
        acc3!(0 1 2 3 4 5 6 7 8 9);
        macro_rules! acc4 {
            ($($m:literal)*) => {$( t4[$m] = add(t4[$m], mul(cf, u4[$m])); )*};
        }
        if FOURTH {
            acc4!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);
        }
    });
    let t4 = if FOURTH {
        reduce_cx(&t4)
    } else {
        [C64::new(0.0, 0.0); 15]
    };
    (reduce(&acc), reduce_cx(&t3), t4)
}

/// [`expansion_body`] without the fourth derivatives.
#[inline(always)]
fn third_body<T: Lane, const N: usize, const G: usize>(
    s: &Lanes,
    r: [f64; 3],
) -> ([C64; UNIT_TERMS], [C64; 10]) {
    let (d, t3, _) = expansion_body::<T, N, G, false>(s, r);
    (d, t3)
}

/// Complex sums kept by group, `[h][m]`, each added in the fixed tree of [`reduce`].
#[inline(always)]
fn reduce_cx<T: Lane, const N: usize, const G: usize, const M: usize>(
    t: &[[Cx<T, N>; M]; G],
) -> [C64; M] {
    reduce_parts::<T, N, G, M>(|h, m| t[h][m])
}

/// M complex sums, sum m of group h being `part(h, m)` (re, im), each added in the fixed tree
/// of [`reduce_lanes`]. A loop, not `from_fn`, which was left out of line (a call per pass).
#[inline(always)]
fn reduce_parts<T: Lane, const N: usize, const G: usize, const M: usize>(
    part: impl Fn(usize, usize) -> Cx<T, N>,
) -> [C64; M] {
    let mut out = [C64::new(0.0, 0.0); M];
    for (m, o) in out.iter_mut().enumerate() {
        *o = C64::new(
            reduce_lanes::<T, N, G>(|h| part(h, m).0),
            reduce_lanes::<T, N, G>(|h| part(h, m).1),
        );
    }
    out
}

/// Unit-drive third derivatives of the N transducers of a vector at a point, exact, and fourth in
/// the far field (k⁴ n̂n̂n̂n̂ f). With f = G(q)·E(d) as in [`chunk_terms`]:
/// ∂ᵢⱼₗf = Gᵢⱼₗ E + Σ₃ Gᵢⱼ Eₗ + Σ₃ Gᵢ Eⱼₗ + G Eᵢⱼₗ (Σ₃ over the three placements of the odd index
/// out), Gᵢⱼₗ = G‴ qᵢqⱼqₗ + G″ Σ₃ qᵢⱼqₗ + G′ qᵢⱼₗ, and radially
/// Eᵢⱼₗ = (E‴ − 3E″/d + 3E′/d²) r̂ᵢr̂ⱼr̂ₗ + (E″/d − E′/d²) Σ₃ δᵢⱼ r̂ₗ. Every index is a literal
/// of the macros below, so each term is straight-line vector code.
#[inline(always)]
fn chunk_higher<T: Lane, const N: usize>(
    s: &Lanes,
    ch: &Chunk<T, N>,
) -> ([Cx<T, N>; 10], [Cx<T, N>; 15]) {
    let Chunk {
        n,
        rv,
        rh,
        inv_d,
        inv_d2,
        z,
        z2,
        q,
        gq: qi,
        g,
        g1,
        g2,
        e,
        e1,
        e2,
        w,
        ww,
    } = *ch;
    let (zero, two, ka2) = (
        V::<T, N>::splat(0.0),
        V::<T, N>::splat(2.0),
        V::<T, N>::splat(s.ka2),
    );
    let g3 = q.map(T::directivity_g3);
    let inv_d4 = inv_d2 * inv_d2;
    let inv_d6 = inv_d4 * inv_d2;
    // E‴ = E·(w³ + 3w/d² − 2/d³)
    let www = mul(ww, w);
    let three_inv_d2 = V::<T, N>::splat(3.0) * inv_d2;
    let e3 = mul(
        e,
        (
            www.0 + w.0 * three_inv_d2 - two * inv_d2 * inv_d,
            www.1 + w.1 * three_inv_d2,
        ),
    );
    let c_rrr = add(
        add(e3, scale(e2, V::<T, N>::splat(-3.0) * inv_d)),
        scale(e1, three_inv_d2),
    );
    let c_dr = add(scale(e2, inv_d), scale(e1, -inv_d2));
    let a_rad = add(e2, scale(e1, -inv_d));
    let b_rad = scale(e1, inv_d);
    // u = 1/d² and its derivatives; q = ka²(1 − z²u), z = n·(r − p); G's and E's derivatives.
    let ui = xyz(|i| V::<T, N>::splat(-2.0) * rv[i] * inv_d4);
    let gi = xyz(|i| g1 * qi[i]);
    let el = xyz(|i| scale(e1, rh[i]));
    let (mut uij, mut qij, mut gij) = ([[zero; 3]; 3], [[zero; 3]; 3], [[zero; 3]; 3]);
    let mut ejl = [[(zero, zero); 3]; 3];
    macro_rules! pair {
        ($($i:literal $j:literal)*) => {$({
            let mut u = V::<T, N>::splat(8.0) * rv[$i] * rv[$j] * inv_d6;
            let mut ee = scale(a_rad, rh[$i] * rh[$j]);
            if $i == $j {
                u = u - two * inv_d4;
                ee = add(ee, b_rad);
            }
            let qq = -(ka2
                * (two * n[$i] * n[$j] * inv_d2
                    + two * z * (n[$i] * ui[$j] + n[$j] * ui[$i])
                    + z2 * u));
            let gg = g2 * qi[$i] * qi[$j] + g1 * qq;
            (uij[$i][$j], uij[$j][$i]) = (u, u);
            (qij[$i][$j], qij[$j][$i]) = (qq, qq);
            (gij[$i][$j], gij[$j][$i]) = (gg, gg);
            (ejl[$i][$j], ejl[$j][$i]) = (ee, ee);
        })*};
    }
    pair!(0 0 0 1 0 2 1 1 1 2 2 2);
    let mut t3 = [(zero, zero); 10];
    macro_rules! third {
        ($($m:literal)*) => {$({
            let [i, j, l] = crate::field::SYM3[$m];
            // Σ₃ δ·rv and Σ₃ δ·r̂ over the placements of the odd index out.
            let (mut drv, mut drh) = (zero, zero);
            for (a, b, x) in [(i, j, l), (i, l, j), (j, l, i)] {
                if a == b {
                    drv = drv + rv[x];
                    drh = drh + rh[x];
                }
            }
            let uijl = V::<T, N>::splat(8.0) * drv * inv_d6
                - V::<T, N>::splat(48.0) * rv[i] * rv[j] * rv[l] * inv_d6 * inv_d2;
            let qijl = -(ka2
                * (two * (n[i] * n[j] * ui[l] + n[l] * n[i] * ui[j] + n[l] * n[j] * ui[i])
                    + two * z * (n[i] * uij[j][l] + n[j] * uij[i][l] + n[l] * uij[i][j])
                    + z2 * uijl));
            let g_ijl = g3 * qi[i] * qi[j] * qi[l]
                + g2 * (qij[i][l] * qi[j] + qi[i] * qij[j][l] + qij[i][j] * qi[l])
                + g1 * qijl;
            let e_ijl = add(scale(c_rrr, rh[i] * rh[j] * rh[l]), scale(c_dr, drh));
            let t = add(scale(e, g_ijl), scale(e_ijl, g));
            let ge = add(add(scale(el[l], gij[i][j]), scale(el[j], gij[i][l])), scale(el[i], gij[j][l]));
            let eg = add(add(scale(ejl[j][l], gi[i]), scale(ejl[i][l], gi[j])), scale(ejl[i][j], gi[l]));
            t3[$m] = add(add(t, ge), eg);
        })*};
    }
    third!(0 1 2 3 4 5 6 7 8 9);
    (
        t3,
        far_fourth(scale(e, g * V::<T, N>::splat(s.k.powi(4))), &rh),
    )
}

/// The eight lanes of one sum (group h's vector from `part(h)`) added in the fixed tree of
/// [`reduce`].
#[inline(always)]
fn reduce_lanes<T: Lane, const N: usize, const G: usize>(part: impl Fn(usize) -> V<T, N>) -> f64 {
    let groups: [V<T, N>; G] = std::array::from_fn(part);
    let v: [f64; L] = std::array::from_fn(|l| groups[l / N].0[l % N].wide());
    let a: [f64; 4] = std::array::from_fn(|i| v[i] + v[i + 4]);
    (a[0] + a[2]) + (a[1] + a[3])
}

/// acc += coef · u, lane by lane (the one place the drive meets the terms).
#[inline(always)]
fn accumulate<T: Lane, const N: usize>(
    acc: &mut Terms<T, N>,
    s: &Lanes,
    o: usize,
    u: &Terms<T, N>,
) {
    let g = T::geometry(s);
    let (cr, ci) = (
        V::<T, N>::load(&g.cr[o..o + N]),
        V::<T, N>::load(&g.ci[o..o + N]),
    );
    // Written out term by term: as a loop over the terms the compiler vectorises across them
    // (10, masked) instead of across the lanes.
    macro_rules! term {
        ($($m:literal)*) => {$(
            acc.0[$m] = acc.0[$m] + (cr * u.0[$m] - ci * u.1[$m]);
            acc.1[$m] = acc.1[$m] + (cr * u.1[$m] + ci * u.0[$m]);
        )*};
    }
    term!(0 1 2 3 4 5 6 7 8 9);
}

/// The lanes summed in a fixed tree: (l, l+4), then (l, l+2), then (0, 1).
#[inline(always)]
fn reduce<T: Lane, const N: usize, const G: usize>(acc: &[Terms<T, N>; G]) -> [C64; UNIT_TERMS] {
    reduce_parts::<T, N, G, UNIT_TERMS>(|h, m| (acc[h].0[m], acc[h].1[m]))
}

/// What every term of the N transducers of one vector at a point starts from: the geometry, the
/// directivity G(q) with two derivatives and the propagator E(d) = exp(ikd)/d with two
/// (silenced behind the face), and w = ik − 1/d (E′ = E·w).
#[derive(Clone, Copy)]
struct Chunk<T: Lane, const N: usize> {
    n: [V<T, N>; 3],
    rv: [V<T, N>; 3],
    rh: [V<T, N>; 3],
    inv_d: V<T, N>,
    inv_d2: V<T, N>,
    z: V<T, N>,
    z2: V<T, N>,
    q: V<T, N>,
    /// ∇q.
    gq: [V<T, N>; 3],
    g: V<T, N>,
    g1: V<T, N>,
    g2: V<T, N>,
    e: Cx<T, N>,
    e1: Cx<T, N>,
    e2: Cx<T, N>,
    w: Cx<T, N>,
    ww: Cx<T, N>,
}

impl<T: Lane, const N: usize> Chunk<T, N> {
    /// The N transducers of `s` from `o` on, seen from `r`.
    #[inline(always)]
    fn at(s: &Lanes, o: usize, r: [f64; 3]) -> Chunk<T, N> {
        let at = |v: &[T]| V::<T, N>::load(&v[o..o + N]);
        let g = T::geometry(s);
        let p = [at(&g.px), at(&g.py), at(&g.pz)];
        let n = [at(&g.nx), at(&g.ny), at(&g.nz)];
        let (k, ka2) = (V::<T, N>::splat(s.k), V::<T, N>::splat(s.ka2));
        let rv = [
            V::<T, N>::splat(r[0]) - p[0],
            V::<T, N>::splat(r[1]) - p[1],
            V::<T, N>::splat(r[2]) - p[2],
        ];
        let d2 = (rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]).max(V::<T, N>::splat(s.min_d2));
        let one = V::<T, N>::splat(1.0);
        let inv_d2 = one / d2;
        let d = d2.sqrt();
        let inv_d = one / d;
        let z = n[0] * rv[0] + n[1] * rv[1] + n[2] * rv[2];
        let front = V::<T, N>::select_gt(z, V::<T, N>::splat(0.0), one, V::<T, N>::splat(0.0));
        let z2 = z * z;
        let q = ka2 * (one - z2 * inv_d2);
        let (g, g1, g2) = q.map3(T::directivity);
        let inv_d4 = inv_d2 * inv_d2;
        let a1 = V::<T, N>::splat(2.0) * z * inv_d2;
        let a2 = V::<T, N>::splat(2.0) * z2 * inv_d4;
        let gq = xyz(|i| -(ka2 * (a1 * n[i] - a2 * rv[i])));
        let (sn, cs) = (k * d).map2(T::sin_cos);
        // Behind the face the whole transducer is silenced through E.
        let e = (cs * inv_d * front, sn * inv_d * front);
        let w = (-inv_d, k);
        let e1 = mul(e, w);
        let ww = mul(w, w);
        let e2 = mul(e, (ww.0 + inv_d2, ww.1));
        let rh = [rv[0] * inv_d, rv[1] * inv_d, rv[2] * inv_d];
        Chunk {
            n,
            rv,
            rh,
            inv_d,
            inv_d2,
            z,
            z2,
            q,
            gq,
            g,
            g1,
            g2,
            e,
            e1,
            e2,
            w,
            ww,
        }
    }
}

/// Unit-drive terms of the N transducers of a vector at a point (see `ArrayField::unit_terms`
/// for the formulas: f = G·E with E = exp(ikd)/d, G the piston directivity in q = (ka sinθ)²),
/// written in whole-vector operations so that each is one vector instruction.
#[inline(always)]
fn chunk_terms<T: Lane, const N: usize>(s: &Lanes, ch: &Chunk<T, N>) -> Terms<T, N> {
    let Chunk {
        n,
        rv,
        inv_d,
        inv_d2,
        z,
        z2,
        gq,
        g,
        g1,
        g2,
        e,
        e1,
        e2,
        rh,
        ..
    } = *ch;
    let ka2 = V::<T, N>::splat(s.ka2);
    let inv_d4 = inv_d2 * inv_d2;
    let c_nn = V::<T, N>::splat(2.0) * inv_d2;
    let c_nr = V::<T, N>::splat(-4.0) * z * inv_d4;
    let c_id = V::<T, N>::splat(-2.0) * z2 * inv_d4;
    let c_rr = V::<T, N>::splat(8.0) * z2 * inv_d4 * inv_d2;
    let gg = [g1 * gq[0], g1 * gq[1], g1 * gq[2]];
    let e1_over_d = scale(e1, inv_d);
    let alpha = scale((e2.0 - e1_over_d.0, e2.1 - e1_over_d.1), g);
    let beta = scale(e1_over_d, g);
    let g1_ka2 = g1 * ka2;
    let mut out = zero_terms();
    let mut put = |m: usize, v: Cx<T, N>| {
        out.0[m] = v.0;
        out.1[m] = v.1;
    };
    put(0, scale(e, g));
    // Written out component by component (see `accumulate`: as loops they would be vectorised
    // across the components instead of the lanes).
    macro_rules! gradient {
        ($($i:literal)*) => {$(
            put(1 + $i, add(scale(e1, g * rh[$i]), scale(e, gg[$i])));
        )*};
    }
    gradient!(0 1 2);
    macro_rules! hessian {
        ($($m:literal)*) => {$({
            let (i, j) = SYM[$m];
            let rr = rh[i] * rh[j];
            let mut hu = c_nn * n[i] * n[j] + c_nr * (n[i] * rv[j] + rv[i] * n[j]) + c_rr * rv[i] * rv[j];
            if i == j {
                hu = hu + c_id;
            }
            let h_g = g2 * gq[i] * gq[j] - g1_ka2 * hu;
            let sym = rh[j] * gg[i] + rh[i] * gg[j];
            let mut h = add(add(scale(alpha, rr), scale(e, h_g)), scale(e1, sym));
            if i == j {
                h = add(h, beta);
            }
            put(4 + $m, h);
        })*};
    }
    hessian!(0 1 2 3 4 5);
    out
}

/// N lanes of T; every operation is a loop over the lanes the compiler turns into one vector
/// instruction (or two, or N scalar ones, as the instruction set allows).
#[derive(Debug, Clone, Copy)]
struct V<T, const N: usize>([T; N]);

impl<T: Lane, const N: usize> V<T, N> {
    #[inline(always)]
    fn splat(x: f64) -> V<T, N> {
        V([T::of(x); N])
    }
    #[inline(always)]
    fn load(s: &[T]) -> V<T, N> {
        let mut v = [T::default(); N];
        v.copy_from_slice(s);
        V(v)
    }
    #[inline(always)]
    fn map(self, f: impl Fn(T) -> T) -> V<T, N> {
        V(std::array::from_fn(|l| f(self.0[l])))
    }
    #[inline(always)]
    fn map2(self, f: impl Fn(T) -> (T, T)) -> (V<T, N>, V<T, N>) {
        let (mut a, mut b) = ([T::default(); N], [T::default(); N]);
        for l in 0..N {
            (a[l], b[l]) = f(self.0[l]);
        }
        (V(a), V(b))
    }
    #[inline(always)]
    fn map3(self, f: impl Fn(T) -> (T, T, T)) -> (V<T, N>, V<T, N>, V<T, N>) {
        let z = [T::default(); N];
        let (mut a, mut b, mut c) = (z, z, z);
        for l in 0..N {
            (a[l], b[l], c[l]) = f(self.0[l]);
        }
        (V(a), V(b), V(c))
    }
    #[inline(always)]
    fn sqrt(self) -> V<T, N> {
        self.map(T::sqrt)
    }
    #[inline(always)]
    fn max(self, o: V<T, N>) -> V<T, N> {
        V(std::array::from_fn(|l| self.0[l].max(o.0[l])))
    }
    /// a > b ? x : y, lane by lane.
    #[inline(always)]
    fn select_gt(a: V<T, N>, b: V<T, N>, x: V<T, N>, y: V<T, N>) -> V<T, N> {
        V(std::array::from_fn(|l| {
            if a.0[l] > b.0[l] {
                x.0[l]
            } else {
                y.0[l]
            }
        }))
    }
}

macro_rules! lanewise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<T: Lane, const N: usize> std::ops::$tr for V<T, N> {
            type Output = V<T, N>;
            #[inline(always)]
            fn $f(self, o: V<T, N>) -> V<T, N> {
                V(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl<T: Lane, const N: usize> std::ops::Neg for V<T, N> {
    type Output = V<T, N>;
    #[inline(always)]
    fn neg(self) -> V<T, N> {
        self.map(|x| -x)
    }
}

/// `[f(0), f(1), f(2)]`, written out: `[0, 1, 2].map(f)` left its closure out of line (48
/// calls a field evaluation, 3 % of the main job's instructions).
#[inline(always)]
fn xyz<T>(f: impl Fn(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

/// Complex numbers as (re, im) vectors, multiplied as `num_complex` does.
type Cx<T, const N: usize> = (V<T, N>, V<T, N>);

#[inline(always)]
fn mul<T: Lane, const N: usize>(a: Cx<T, N>, b: Cx<T, N>) -> Cx<T, N> {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

#[inline(always)]
fn scale<T: Lane, const N: usize>(a: Cx<T, N>, x: V<T, N>) -> Cx<T, N> {
    (a.0 * x, a.1 * x)
}

#[inline(always)]
fn add<T: Lane, const N: usize>(a: Cx<T, N>, b: Cx<T, N>) -> Cx<T, N> {
    (a.0 + b.0, a.1 + b.1)
}

/// (sin x, cos x) for 0 ≤ x ≲ 10⁶: x = q·π/2 + r by Cody–Waite reduction (π/2 in three parts,
/// the first exact in 24 bits), the Cephes minimax polynomials on |r| ≤ π/4 (≈ 1 ulp), the
/// quadrant by selects on q mod 4 (in floats: the conversion to an integer would not vectorise).
#[inline(always)]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const P1: f64 = 1.570_796_251_296_997_070_31;
    const P2: f64 = 7.549_789_415_861_596_353_35e-8;
    const P3: f64 = 5.390_302_858_158_119_052_90e-15;
    const S: [f64; 6] = [
        1.589_623_015_765_465_680_60e-10,
        -2.505_074_776_285_780_728_66e-8,
        2.755_731_362_138_572_452_13e-6,
        -1.984_126_982_958_953_859_96e-4,
        8.333_333_333_322_118_588_78e-3,
        -1.666_666_666_666_663_072_95e-1,
    ];
    const C: [f64; 6] = [
        -1.135_853_652_138_768_173_00e-11,
        2.087_570_084_197_473_167_78e-9,
        -2.755_731_417_929_673_881_12e-7,
        2.480_158_728_885_170_453_48e-5,
        -1.388_888_888_887_305_641_16e-3,
        4.166_666_666_666_659_292_18e-2,
    ];
    let qf = (x * std::f64::consts::FRAC_2_PI).round_ties_even();
    let quadrant = qf - 4.0 * (qf * 0.25).floor();
    let r = ((x - qf * P1) - qf * P2) - qf * P3;
    let z = r * r;
    let ps = S.iter().fold(0.0, |acc, &c| acc * z + c);
    let pc = C.iter().fold(0.0, |acc, &c| acc * z + c);
    let s = r + r * z * ps;
    let c = 1.0 - 0.5 * z + z * z * pc;
    let odd = quadrant == 1.0 || quadrant == 3.0;
    let (sn, cs) = if odd { (c, s) } else { (s, c) };
    let sn = if quadrant >= 2.0 { -sn } else { sn };
    let cs = if quadrant == 1.0 || quadrant == 2.0 {
        -cs
    } else {
        cs
    };
    (sn, cs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 16×16 board's lanes under a drive of scattered amplitudes and phases.
    fn scattered_drive() -> Lanes {
        let b = crate::Board::openmpd_16x16();
        let acts: Vec<crate::Activation> = (0..b.len())
            .map(|t| crate::Activation {
                amplitude: 0.3 + 0.7 * ((t * 37 % 101) as f64 / 101.0),
                phase: t as f64 * 0.7,
            })
            .collect();
        let f = crate::ArrayField::new(&b, &crate::Acoustic::default(), &acts).unwrap();
        f.lanes.expect("the shipped piston is within the series")
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let fast = scattered_drive();
        let mut plain = fast.clone();
        plain.isa = Some(Isa::portable());
        assert_eq!(fast.isa(), Isa::current());
        let mut store = (vec![0.0; fast.store_len()], vec![0.0; fast.store_len()]);
        for k in 0..50 {
            let r = [
                0.003 * k as f64 - 0.07,
                0.002 * k as f64 - 0.05,
                0.01 + 0.004 * k as f64,
            ];
            assert_eq!(fast.derivs(r), plain.derivs(r), "at {r:?}");
            assert_eq!(
                fast.unit_terms_into(r, &mut store.0),
                plain.unit_terms_into(r, &mut store.1)
            );
            assert_eq!(store.0, store.1);
            assert_eq!(fast.combine(&store.0), plain.combine(&store.0));
            assert_eq!(fast.expansion_terms(r), plain.expansion_terms(r));
            assert_eq!(fast.third_terms(r), plain.third_terms(r));
            assert_eq!(fast.third_terms_f32(r), plain.third_terms_f32(r));
            assert_eq!(fast.derivs_f32(r), plain.derivs_f32(r));
        }
    }

    /// Every vector width (a chunk at once, in halves, in quarters) adds the same transducers in
    /// the same order: the same bits, whichever width an instruction set is given.
    #[test]
    fn every_vector_width_gives_the_same_bits() {
        let s = scattered_drive();
        let n = s.store_len();
        let (mut s8, mut s4, mut s2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for k in 0..40 {
            let r = [
                0.07 - 0.0035 * k as f64,
                0.0021 * k as f64 - 0.04,
                0.005 + 0.006 * k as f64,
            ];
            let d = derivs_body::<f64, 8, 1>(&s, r);
            assert_eq!(d, derivs_body::<f64, 4, 2>(&s, r), "at {r:?}");
            assert_eq!(d, derivs_body::<f64, 2, 4>(&s, r), "at {r:?}");
            let e = expansion_body::<f64, 8, 1, true>(&s, r);
            assert_eq!(e, expansion_body::<f64, 4, 2, true>(&s, r), "at {r:?}");
            assert_eq!(e, expansion_body::<f64, 2, 4, true>(&s, r), "at {r:?}");
            assert_eq!(e.0, d, "the expansion's first terms are the field's");
            let third = third_body::<f64, 4, 2>(&s, r);
            assert_eq!(
                third,
                (e.0, e.1),
                "the third-order pass is the expansion's to the bit"
            );
            assert_eq!(third, third_body::<f64, 2, 4>(&s, r), "at {r:?}");
            let third32 = third_body::<f32, 8, 1>(&s, r);
            assert_eq!(third32, third_body::<f32, 4, 2>(&s, r), "at {r:?}");
            assert_eq!(third32, third_body::<f32, 2, 4>(&s, r), "at {r:?}");
            assert_eq!(third32.0, derivs_body::<f32, 4, 2>(&s, r), "at {r:?}");
            let u = unit_terms_body::<8, 1>(&s, r, &mut s8);
            assert_eq!(u, unit_terms_body::<4, 2>(&s, r, &mut s4));
            assert_eq!(u, unit_terms_body::<2, 4>(&s, r, &mut s2));
            assert_eq!((&s8, &s8), (&s4, &s2), "stores in one layout");
            let c = combine_body::<8, 1>(&s, &s8);
            assert_eq!(c, d, "recombined terms are the field's");
            assert_eq!(c, combine_body::<4, 2>(&s, &s8));
            assert_eq!(c, combine_body::<2, 4>(&s, &s8));
        }
    }

    #[test]
    fn sin_cos_is_within_two_ulp_of_libm_over_a_boards_phases() {
        let mut worst = 0.0f64;
        // To 1200 rad: k·d for a neighbour 1.5 m away, with room.
        for k in 0..480_000 {
            let x = k as f64 * 2.5e-3 + 1e-7 * (k % 7) as f64;
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            worst = worst.max((s - ws).abs()).max((c - wc).abs());
        }
        assert!(worst < 4e-16, "worst error {worst}");
    }

    /// The f32 lanes' sin/cos against libm's f64 at the f32 argument, to 1100 rad (k·d for a
    /// board 1.5 m away): its own error, apart from the argument's rounding to f32.
    #[test]
    fn sin_cos_f32_is_within_two_ulp_of_f32_over_a_neighbours_phases() {
        let mut worst = 0.0f64;
        for k in 0..1_100_000 {
            let x = k as f32 * 1e-3 + 1e-4 * (k % 7) as f32;
            let (s, c) = <f32 as Lane>::sin_cos(x);
            let (ws, wc) = (x as f64).sin_cos();
            worst = worst.max((s as f64 - ws).abs()).max((c as f64 - wc).abs());
        }
        println!("sin_cos_f32 to 1100 rad: worst error {worst:.2e}");
        assert!(worst < 2.0 * f32::EPSILON as f64, "worst error {worst}");
    }
}
