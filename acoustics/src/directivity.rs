//! The piston directivity D(θ) = 2·J1(x)/x, x = k·a·sinθ, and its derivatives.
//!
//! The field code needs D as a function of q = x² (smooth in position, even in x):
//! G(q) = 2 J1(x)/x, G'(q) = −J2(x)/x², G''(q) = J3(x)/(2x³), from
//! d/dx [J_n(x)/xⁿ] = −J_{n+1}(x)/xⁿ. J0 and J1 come from `puruspe` (rational approximations to
//! double precision); J2, J3 by upward recurrence for x ≥ 1 and by their power series below,
//! where the recurrence would cancel.

use crate::real::Real;

/// Terms of the power series kept (q < [`Q_SERIES`]).
const N_SERIES: usize = 20;

/// Below this q = x² (x < 4) the power series is used; above it, `puruspe`'s J0, J1.
///
/// Error bound of the series on [0, 16): the first dropped term of G is
/// 4²⁰/(20!·21!) < 1e-19, and rounding in Horner's scheme is bounded by
/// u·Σ|terms| ≤ 1.1e-16 · 2·I1(4)/4 ≈ 5.4e-16 absolute (I1 the modified Bessel function, the
/// series with all signs positive); G', G'' are smaller still. |G| ≤ 1, so this is ~1e-15 of the
/// on-axis value. `directivity_q_reference` (puruspe + power series below x = 1, the original
/// implementation) agrees to 2e-15 over the range (test in field.rs of the tests).
pub const Q_SERIES: f64 = 16.0;

/// Coefficients c_m of G = Σ c_m wᵐ, w = −q/4: 1/(m!(m+1)!), and of G', G'' likewise.
const fn series_coefs(n: usize, scale: f64) -> [f64; N_SERIES] {
    // 1/(m!(m+n)!) · scale
    let mut c = [0.0; N_SERIES];
    let mut fact_m = 1.0;
    let mut fact_mn = 1.0;
    let mut i = 1;
    while i <= n {
        fact_mn *= i as f64;
        i += 1;
    }
    let mut m = 0;
    while m < N_SERIES {
        c[m] = scale / (fact_m * fact_mn);
        fact_m *= (m + 1) as f64;
        fact_mn *= (m + 1 + n) as f64;
        m += 1;
    }
    c
}

const C_G: [f64; N_SERIES] = series_coefs(1, 1.0);
const C_G1: [f64; N_SERIES] = series_coefs(2, -0.25);
const C_G2: [f64; N_SERIES] = series_coefs(3, 1.0 / 16.0);
const C_G3: [f64; N_SERIES] = series_coefs(4, -1.0 / 64.0);

/// Σ c_m wᵐ over the first M terms as four interleaved Horner chains in w⁴ (c_{4i+j} in chain
/// j), joined by w, w² and w³: a dependency chain a quarter as long as plain Horner's, which is
/// what bounds the cost of the field's inner loop. M = [`N_SERIES`] in f64; in f32, 12 terms
/// leave out less than 6·10⁻¹² (the first dropped term of G at w = −q/4 = −4, 4¹²/(12!·13!)).
#[inline(always)]
pub(crate) fn series<T: Real, const M: usize>(c: &[f64; N_SERIES], w: T, w2: T, w4: T) -> T {
    const { assert!(M.is_multiple_of(4) && M <= N_SERIES) };
    let mut acc = [T::default(); 4];
    let mut m = M;
    while m >= 4 {
        m -= 4;
        for (j, a) in acc.iter_mut().enumerate() {
            *a = *a * w4 + T::of(c[m + j]);
        }
    }
    (acc[0] + w * acc[1]) + w2 * (acc[2] + w * acc[3])
}

/// (G, G', G'') by the first M terms of the power series, for q < [`Q_SERIES`], in T.
#[inline(always)]
pub(crate) fn series_in<T: Real, const M: usize>(q: T) -> (T, T, T) {
    let w = T::of(-0.25) * q.max(T::default());
    let w2 = w * w;
    let w4 = w2 * w2;
    (
        series::<T, M>(&C_G, w, w2, w4),
        series::<T, M>(&C_G1, w, w2, w4),
        series::<T, M>(&C_G2, w, w2, w4),
    )
}

/// d³G/dq³ by the first M terms of its power series, in T.
#[inline(always)]
pub(crate) fn series_g3_in<T: Real, const M: usize>(q: T) -> T {
    let w = T::of(-0.25) * q.max(T::default());
    let w2 = w * w;
    series::<T, M>(&C_G3, w, w2, w2 * w2)
}

/// (G, dG/dq, d²G/dq²) at q = x² ≥ 0.
///
/// q < 16: the power series (three polynomials of degree 19, ~130 flops, no branches or libm
/// calls); above, `puruspe` as before.
#[inline]
pub fn directivity_q(q: f64) -> (f64, f64, f64) {
    let q = q.max(0.0);
    if q < Q_SERIES {
        directivity_series(q)
    } else {
        directivity_q_reference(q)
    }
}

/// (G, G', G'') by the power series alone, for q < [`Q_SERIES`] (no branch: the field's lanes
/// call it where every q is known to be in range).
#[inline(always)]
pub fn directivity_series(q: f64) -> (f64, f64, f64) {
    series_in::<f64, N_SERIES>(q)
}

/// d³G/dq³ = −J4(x)/(4x⁴) by the power series, for q < [`Q_SERIES`] (the field's third
/// derivatives).
#[inline(always)]
pub fn directivity_series_g3(q: f64) -> f64 {
    series_g3_in::<f64, N_SERIES>(q)
}

/// G(q) alone (see [`directivity_q`]).
#[inline]
pub fn directivity_g(q: f64) -> f64 {
    let q = q.max(0.0);
    if q < Q_SERIES {
        let w = -0.25 * q;
        let w2 = w * w;
        series::<f64, N_SERIES>(&C_G, w, w2, w2 * w2)
    } else {
        directivity(q.sqrt())
    }
}

/// The original (G, G', G'') evaluation: power series (12 terms) for q < 1, J0/J1 from `puruspe`
/// with upward recurrence above. Kept as the reference for [`directivity_q`].
pub fn directivity_q_reference(q: f64) -> (f64, f64, f64) {
    let q = q.max(0.0);
    if q < 1.0 {
        // Power series in w = q/4: J_n(x)/xⁿ = Σ (−w)^m / (2ⁿ m! (m+n)!).
        let w = -0.25 * q;
        // G = 2 J1/x = Σ w^m / (m!(m+1)!); G' = −J2/x² = −Σ w^m/(4 m!(m+2)!);
        // G'' = J3/(2x³) = Σ w^m/(16 m!(m+3)!)
        let (mut g, mut g1, mut g2) = (0.0, 0.0, 0.0);
        let mut wm = 1.0; // w^m / m!
                          // (m+1)!, (m+2)!, (m+3)!
        let (mut f1, mut f2, mut f3) = (1.0, 2.0, 6.0);
        for m in 0..12 {
            g += wm / f1;
            g1 += wm / f2;
            g2 += wm / f3;
            let mf = (m + 1) as f64;
            wm *= w / mf;
            f1 *= mf + 1.0;
            f2 *= mf + 2.0;
            f3 *= mf + 3.0;
        }
        (g, -0.25 * g1, g2 / 16.0)
    } else {
        let x = q.sqrt();
        let j0 = puruspe::Jn(0, x);
        let j1 = puruspe::Jn(1, x);
        let inv = 1.0 / x;
        let j2 = 2.0 * inv * j1 - j0;
        let j3 = 4.0 * inv * j2 - j1;
        (2.0 * j1 * inv, -j2 * inv * inv, 0.5 * j3 * inv * inv * inv)
    }
}

/// D(θ) = 2 J1(x)/x for x = k a sinθ (J1 from `puruspe`; 1 at x = 0).
#[inline]
pub fn directivity(x: f64) -> f64 {
    if x.abs() < 1e-8 {
        1.0
    } else {
        2.0 * puruspe::Jn(1, x.abs()) / x.abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Horner series agrees with the puruspe-based reference over the whole series range
    /// and just above it (G, G', G'' absolute; |G| ≤ 1, |G'| ≤ 1/8, |G''| ≤ 1/96).
    #[test]
    fn series_matches_reference() {
        let mut worst = [0.0f64; 3];
        for i in 0..=20_000 {
            let q = 16.5 * i as f64 / 20_000.0;
            let a = directivity_q(q);
            let b = directivity_q_reference(q);
            worst[0] = worst[0].max((a.0 - b.0).abs());
            worst[1] = worst[1].max((a.1 - b.1).abs());
            worst[2] = worst[2].max((a.2 - b.2).abs());
            assert!((directivity_g(q) - a.0).abs() < 1e-15);
        }
        println!(
            "series vs reference, worst |ΔG|, |ΔG'|, |ΔG''| = {:.2e} {:.2e} {:.2e}",
            worst[0], worst[1], worst[2]
        );
        assert!(worst.iter().all(|&w| w < 1e-14), "{worst:?}");
    }
}
