//! The piston directivity D(θ) = 2·J1(x)/x, x = k·a·sinθ, and its derivatives.
//!
//! The field code needs D as a function of q = x² (smooth in position, even in x):
//! G(q) = 2 J1(x)/x, G'(q) = −J2(x)/x², G''(q) = J3(x)/(2x³), from
//! d/dx [J_n(x)/xⁿ] = −J_{n+1}(x)/xⁿ. J0 and J1 come from `puruspe` (rational approximations to
//! double precision); J2, J3 by upward recurrence for x ≥ 1 and by their power series below,
//! where the recurrence would cancel.

/// (G, dG/dq, d²G/dq²) at q = x² ≥ 0.
#[inline]
pub fn directivity_q(q: f64) -> (f64, f64, f64) {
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
