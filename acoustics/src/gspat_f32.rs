//! GS-PAT in single precision with SIMD: the algorithm of [`crate::gspat`] (same steps, same
//! conventions, same results to f32 accuracy) laid out for vector units.
//!
//! - Transducers are held as structure of arrays, padded to a multiple of 16 (silent ones), so
//!   every loop runs over whole vectors of 16 (one AVX-512 register, two AVX2 ones).
//! - The propagator's sin/cos and the piston directivity are polynomials (no libm calls in the
//!   loops), so the propagation matrix of a point is built in one vectorised pass.
//! - R = F·Bᵀ is a Hermitian Gram matrix scaled by column (B = conj F / Σ|F|²): only its upper
//!   triangle is summed.
//! - The whole solve is compiled three times (AVX-512, AVX2 + FMA, portable) and the variant is
//!   chosen at run time from what the CPU reports ([`Isa::current`]), so one binary runs
//!   everywhere and uses the widest unit it finds.
//!
//! Error against the f64 solver (acoustics/tests/gspat_f32.rs, 1–32 points on the 8×8, 16×16 and
//! 512-transducer pair, both amplitude modes, both code variants): one point, every complex
//! drive within 2e-5 of full drive and |p| within 2e-7 of the target; 32 points, drives within
//! 2.9e-3 and |p| within 1.6e-3 of the target (the worst: phase-only on the 16×16). The boards'
//! phase step is 2π/256 = 0.025 rad.

use crate::board::Board;
use crate::error::{AcousticsError, Result};
use crate::field::Activation;
use crate::gspat::{check_problem, AmplitudeMode, GsPatOptions};
use crate::isa::Isa;
use crate::medium::Acoustic;

/// Vector width the loops are written in (f32 lanes of one AVX-512 register).
const LANES: usize = 16;
/// Terms of the directivity's power series in f32: the first dropped one is below 1e-8 for
/// q ≤ 16 (4¹⁰/(10!·11!)), under f32's 6e-8.
const SERIES: usize = 10;
/// Largest (k·a)² the series covers (|x| = k·a·sinθ ≤ 4).
const MAX_KA2: f64 = 16.0;
/// Columns of the Gram matrix summed together (independent accumulators hide the FMA latency and
/// each row of F is loaded once for all of them).
const BLOCK: usize = 4;

/// Transducers as structure of arrays (f32, padded with silent ones to a multiple of [`LANES`]).
#[derive(Debug, Clone)]
struct Geometry {
    px: Vec<f32>,
    py: Vec<f32>,
    pz: Vec<f32>,
    nx: Vec<f32>,
    ny: Vec<f32>,
    nz: Vec<f32>,
    gain: Vec<f32>,
    k: f32,
    ka2: f32,
    /// c_m of G(q) = Σ c_m wᵐ, w = −q/4: 1/(m!(m+1)!).
    series: [f32; SERIES],
}

/// Buffers of one solve: F (n × mp, re/im), the scaled Gram matrix R by column (n × np), the
/// point amplitudes x and R x, and the hologram h in both forms.
#[derive(Debug, Clone, Default)]
struct Work {
    fr: Vec<f32>,
    fi: Vec<f32>,
    inv_norm: Vec<f32>,
    rr: Vec<f32>,
    ri: Vec<f32>,
    xr: Vec<f32>,
    xi: Vec<f32>,
    hr: Vec<f32>,
    hi: Vec<f32>,
    yr: Vec<f32>,
    yi: Vec<f32>,
    amp: Vec<f32>,
    phase: Vec<f32>,
}

/// A reusable single-precision GS-PAT solver for one board.
#[derive(Debug, Clone)]
pub struct GsPatF32 {
    geo: Geometry,
    work: Work,
    isa: Isa,
    p_ref: f64,
    m: usize,
    /// The problem in f32, kept between solves (no allocation once they are large enough).
    pts: Vec<[f32; 3]>,
    amps: Vec<f32>,
}

impl GsPatF32 {
    /// Solver for `board` under `model`, using the widest instruction set the CPU has.
    pub fn new(board: &Board, model: &Acoustic) -> Result<GsPatF32> {
        Self::with_isa(board, model, Isa::current())
    }

    /// Solver that runs the code compiled for `isa` (to compare the variants).
    pub fn with_isa(board: &Board, model: &Acoustic, isa: Isa) -> Result<GsPatF32> {
        model.validate()?;
        board.validate()?;
        let k = model.wavenumber();
        let ka2 = (k * model.transducer.piston_radius).powi(2);
        if ka2 > MAX_KA2 {
            return Err(AcousticsError::InvalidParameter {
                name: "piston radius",
                value: model.transducer.piston_radius,
                reason:
                    "k·a above 4: the f32 solver's directivity series does not reach; use GsPat",
            });
        }
        let m = board.len();
        let mp = m.div_ceil(LANES) * LANES;
        let pad = |v: Vec<f32>, fill: f32| {
            let mut v = v;
            v.resize(mp, fill);
            v
        };
        let col = |f: &dyn Fn(&crate::board::Transducer) -> f64| {
            board
                .transducers
                .iter()
                .map(|t| f(t) as f32)
                .collect::<Vec<f32>>()
        };
        let mut series = [0.0f32; SERIES];
        let mut c = 1.0f64;
        for (m, s) in series.iter_mut().enumerate() {
            if m > 0 {
                c /= (m * (m + 1)) as f64;
            }
            *s = c as f32;
        }
        // Silent padding sits 1 m below the board, facing up, with no gain.
        let geo = Geometry {
            px: pad(col(&|t| t.position[0]), 0.0),
            py: pad(col(&|t| t.position[1]), 0.0),
            pz: pad(col(&|t| t.position[2]), -1.0),
            nx: pad(col(&|t| t.normal[0]), 0.0),
            ny: pad(col(&|t| t.normal[1]), 0.0),
            nz: pad(col(&|t| t.normal[2]), 1.0),
            gain: pad(col(&|t| t.amplitude_gain), 0.0),
            k: k as f32,
            ka2: ka2 as f32,
            series,
        };
        Ok(GsPatF32 {
            geo,
            work: Work::default(),
            isa,
            p_ref: model.transducer.p_ref,
            m,
            pts: Vec::new(),
            amps: Vec::new(),
        })
    }

    /// The instruction set this solver runs.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// As [`crate::GsPat::solve_into`] (the published algorithm; `weighted` is f64 only).
    pub fn solve_into(
        &mut self,
        points: &[[f64; 3]],
        targets: &[f64],
        opts: &GsPatOptions,
        out: &mut Vec<Activation>,
    ) -> Result<()> {
        check_problem(None, points, targets)?;
        if opts.weighted {
            return Err(AcousticsError::InvalidParameter {
                name: "weighted",
                value: 1.0,
                reason: "weighted GS-PAT is in the f64 solver only (GsPat)",
            });
        }
        self.pts.clear();
        self.pts.extend(points.iter().map(|p| p.map(|v| v as f32)));
        self.amps.clear();
        self.amps
            .extend(targets.iter().map(|t| (t / self.p_ref) as f32));
        let (pts, amps) = (&self.pts, &self.amps);
        match run_solve(
            self.isa,
            &self.geo,
            &mut self.work,
            pts,
            amps,
            opts.iterations,
        ) {
            Ok(()) => {}
            Err(Refused::Behind(j)) => {
                return Err(AcousticsError::NoSolution(format!(
                    "point {:?} is behind every transducer's face: a board in a baffle radiates \
                     only in front of it",
                    points[j]
                )))
            }
            Err(Refused::OnTransducer(j, t)) => {
                return Err(AcousticsError::OnTransducer {
                    point: points[j],
                    transducer: t,
                })
            }
        }
        out.clear();
        out.reserve(self.m);
        for t in 0..self.m {
            let amplitude = match opts.mode {
                AmplitudeMode::PhaseOnly => 1.0,
                AmplitudeMode::Amplitude => (self.work.amp[t] as f64).min(1.0),
            };
            let phase = self.work.phase[t] as f64;
            if !(phase.is_finite() && amplitude.is_finite()) {
                return Err(AcousticsError::NonFinite {
                    context: format!("GS-PAT (f32) activation of transducer {t}"),
                });
            }
            out.push(Activation { amplitude, phase });
        }
        Ok(())
    }

    /// Solves and returns the activations.
    pub fn solve(
        &mut self,
        points: &[[f64; 3]],
        targets: &[f64],
        opts: &GsPatOptions,
    ) -> Result<Vec<Activation>> {
        let mut out = Vec::new();
        self.solve_into(points, targets, opts, &mut out)?;
        Ok(out)
    }
}

/// Why a point cannot be solved for.
#[derive(Debug, Clone, Copy)]
enum Refused {
    /// Point j is behind every transducer.
    Behind(usize),
    /// Point j sits on transducer t (within 1 µm).
    OnTransducer(usize, usize),
}

// The solve compiled for the instruction set; with FMA the multiply-adds are fused.
crate::isa::variants!(run_solve(
    geo: &Geometry,
    work: &mut Work,
    pts: &[[f32; 3]],
    amps: &[f32],
    iterations: usize
) -> std::result::Result<(), Refused> => solve_body::<true>, solve_body::<false>);

/// The four steps of GS-PAT (see `gspat`), inlined into each instruction-set variant; `F`:
/// multiply-adds are fused.
#[inline(always)]
fn solve_body<const F: bool>(
    geo: &Geometry,
    w: &mut Work,
    pts: &[[f32; 3]],
    amps: &[f32],
    iterations: usize,
) -> std::result::Result<(), Refused> {
    let n = pts.len();
    let mp = geo.px.len();
    let np = n.div_ceil(LANES) * LANES;
    w.fr.resize(n * mp, 0.0);
    w.fi.resize(n * mp, 0.0);
    w.inv_norm.resize(n, 0.0);
    // 1. F per point, and 1/Σ|F|².
    for (j, p) in pts.iter().enumerate() {
        let fr = &mut w.fr[j * mp..(j + 1) * mp];
        let fi = &mut w.fi[j * mp..(j + 1) * mp];
        let (s, nearest) = propagate::<F>(geo, *p, fr, fi);
        if nearest.0 < 1e-12 {
            return Err(Refused::OnTransducer(j, nearest.1));
        }
        if !(s > 0.0) {
            return Err(Refused::Behind(j));
        }
        w.inv_norm[j] = (1.0 / s) as f32;
    }
    // 2. R[j,l] = Σ_t F[j,t] conj(F[l,t]) / Σ|F_l|², from the Gram matrix's upper triangle;
    // stored by column (rr[l·np + j]) so that R x is a sum of columns, with no reductions.
    w.rr.clear();
    w.rr.resize(n * np, 0.0);
    w.ri.clear();
    w.ri.resize(n * np, 0.0);
    for j in 0..n {
        let row = j * mp..(j + 1) * mp;
        let (ar, ai) = (&w.fr[row.clone()], &w.fi[row]);
        let mut l = j;
        while l < n {
            let block = (n - l).min(BLOCK);
            let g = gram_row::<F>(ar, ai, &w.fr, &w.fi, l, block, mp);
            for (b, &(gr, gi)) in g.iter().enumerate().take(block) {
                let l = l + b;
                w.rr[l * np + j] = gr * w.inv_norm[l];
                w.ri[l * np + j] = gi * w.inv_norm[l];
                w.rr[j * np + l] = gr * w.inv_norm[j];
                w.ri[j * np + l] = -gi * w.inv_norm[j];
            }
            l += block;
        }
    }
    // 3. x = a; y = R x, x_j = a_j y_j / |y_j|.
    w.xr.clear();
    w.xr.extend_from_slice(amps);
    w.xi.clear();
    w.xi.resize(n, 0.0);
    w.yr.resize(np, 0.0);
    w.yi.resize(np, 0.0);
    for _ in 0..iterations {
        w.yr.fill(0.0);
        w.yi.fill(0.0);
        for l in 0..n {
            let col = l * np..(l + 1) * np;
            let (cr, ci) = (&w.rr[col.clone()], &w.ri[col]);
            axpy::<F>(cr, ci, w.xr[l], w.xi[l], &mut w.yr, &mut w.yi);
        }
        for j in 0..n {
            let (yr, yi) = (w.yr[j], w.yi[j]);
            let mag = (yr * yr + yi * yi).sqrt();
            (w.xr[j], w.xi[j]) = if mag > 0.0 {
                (yr * (amps[j] / mag), yi * (amps[j] / mag))
            } else {
                (amps[j], 0.0)
            };
        }
    }
    // Phases referenced to point 0; x'_j = x_j / Σ|F_j|² folds B's scaling in.
    let mag0 = (w.xr[0] * w.xr[0] + w.xi[0] * w.xi[0]).sqrt();
    let (cr, ci) = if mag0 > 0.0 {
        (w.xr[0] / mag0, -w.xi[0] / mag0)
    } else {
        (1.0, 0.0)
    };
    // 4. h_t = Σ_j conj(F[j,t]) x'_j.
    w.hr.clear();
    w.hr.resize(mp, 0.0);
    w.hi.clear();
    w.hi.resize(mp, 0.0);
    for j in 0..n {
        let (xr, xi) = (w.xr[j] * cr - w.xi[j] * ci, w.xr[j] * ci + w.xi[j] * cr);
        let (xr, xi) = (xr * w.inv_norm[j], xi * w.inv_norm[j]);
        let row = j * mp..(j + 1) * mp;
        back_propagate::<F>(&w.fr[row.clone()], &w.fi[row], xr, xi, &mut w.hr, &mut w.hi);
    }
    w.amp.resize(mp, 0.0);
    w.phase.resize(mp, 0.0);
    polar(&w.hr, &w.hi, &mut w.amp, &mut w.phase);
    Ok(())
}

/// F[t] = gain_t · D(θ_t)/d_t · exp(i k d_t) for one point, into (fr, fi); returns Σ|F|² and
/// the nearest transducer (squared distance, index).
#[inline(always)]
fn propagate<const F: bool>(
    g: &Geometry,
    p: [f32; 3],
    fr: &mut [f32],
    fi: &mut [f32],
) -> (f64, (f32, usize)) {
    let mut acc = [0.0f32; LANES];
    let mut nearest = [f32::INFINITY; LANES];
    let chunks = g.px.len() / LANES;
    for c in 0..chunks {
        let span = c * LANES..(c + 1) * LANES;
        let lane = |v: &Vec<f32>| -> [f32; LANES] { lanes(&v[span.clone()]) };
        let (px, py, pz) = (lane(&g.px), lane(&g.py), lane(&g.pz));
        let (nx, ny, nz, gain) = (lane(&g.nx), lane(&g.ny), lane(&g.nz), lane(&g.gain));
        let mut re = [0.0f32; LANES];
        let mut im = [0.0f32; LANES];
        for l in 0..LANES {
            let (rx, ry, rz) = (p[0] - px[l], p[1] - py[l], p[2] - pz[l]);
            let d2 = madd::<F>(rx, rx, madd::<F>(ry, ry, rz * rz));
            nearest[l] = nearest[l].min(d2);
            let d2 = d2.max(1e-18);
            let d = d2.sqrt();
            let inv_d = 1.0 / d;
            let z = madd::<F>(nx[l], rx, madd::<F>(ny[l], ry, nz[l] * rz));
            let cos_t = z * inv_d;
            let q = g.ka2 * madd::<F>(-cos_t, cos_t, 1.0);
            let amp = if z > 0.0 {
                gain[l] * directivity::<F>(&g.series, q) * inv_d
            } else {
                0.0
            };
            let (s, c) = sin_cos::<F>(g.k * d);
            re[l] = amp * c;
            im[l] = amp * s;
            acc[l] = madd::<F>(amp, amp, acc[l]);
        }
        fr[span.clone()].copy_from_slice(&re);
        fi[span].copy_from_slice(&im);
    }
    // Which transducer is nearest is looked for only when one is too near (rare).
    let d2 = nearest.iter().fold(f32::INFINITY, |a, &b| a.min(b));
    let at = if d2 < 1e-12 {
        nearest_transducer(g, p)
    } else {
        0
    };
    (acc.iter().map(|&v| v as f64).sum(), (d2, at))
}

#[cold]
fn nearest_transducer(g: &Geometry, p: [f32; 3]) -> usize {
    let d2 =
        |t: usize| (p[0] - g.px[t]).powi(2) + (p[1] - g.py[t]).powi(2) + (p[2] - g.pz[t]).powi(2);
    (0..g.px.len())
        .min_by(|&a, &b| d2(a).total_cmp(&d2(b)))
        .unwrap_or(0)
}

/// 16 values of a slice of 16 (the chunks are whole by construction).
#[inline(always)]
fn lanes(s: &[f32]) -> [f32; LANES] {
    let mut out = [0.0; LANES];
    out.copy_from_slice(s);
    out
}

/// G(q) = 2 J1(x)/x, q = x², by its power series in w = −q/4 (Horner).
#[inline(always)]
fn directivity<const F: bool>(c: &[f32; SERIES], q: f32) -> f32 {
    // Even and odd terms as two Horner chains in w² (half the dependent multiply-adds).
    let w = -0.25 * q;
    let w2 = w * w;
    let chain = |first: usize| {
        let terms = c.iter().skip(first).step_by(2).rev();
        terms.fold(0.0, |acc, &cm| madd::<F>(acc, w2, cm))
    };
    madd::<F>(w, chain(1), chain(0))
}

/// a·b + c, fused when `F` (the variants whose instruction set has FMA).
#[inline(always)]
fn madd<const F: bool>(a: f32, b: f32, c: f32) -> f32 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// (sin x, cos x) for 0 ≤ x ≲ 10⁴: x = q·π/2 + r (Cody–Waite, π/2 in three parts), then the
/// Cephes minimax polynomials on |r| ≤ π/4 (error ≈ 1e-7) and the quadrant by selects.
#[inline(always)]
pub(crate) fn sin_cos<const F: bool>(x: f32) -> (f32, f32) {
    const P1: f32 = 1.570_312_5;
    const P2: f32 = 4.837_512_969_970_703e-4;
    const P3: f32 = 7.549_789_954_891_882e-8;
    let qf = (x * std::f32::consts::FRAC_2_PI).round_ties_even();
    // The quadrant q mod 4 in floats (exact for these integers): a float-to-int conversion
    // would not vectorise, its saturation being per lane.
    let quadrant = qf - 4.0 * (qf * 0.25).floor();
    let r = madd::<F>(-qf, P3, madd::<F>(-qf, P2, madd::<F>(-qf, P1, x)));
    let r2 = r * r;
    let ps = madd::<F>(
        r2,
        madd::<F>(r2, -1.951_529_6e-4, 8.332_161e-3),
        -1.666_665_5e-1,
    );
    let s = madd::<F>(r * r2, ps, r);
    let pc = madd::<F>(
        r2,
        madd::<F>(r2, 2.443_315_7e-5, -1.388_731_6e-3),
        4.166_664_6e-2,
    );
    let c = madd::<F>(r2 * r2, pc, madd::<F>(-0.5, r2, 1.0));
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

/// Σ_t a_t·conj(F[l,t]) for the `block` (≤ BLOCK) rows l0, l0+1, … of F (rows of `mp`).
#[inline(always)]
fn gram_row<const F: bool>(
    ar: &[f32],
    ai: &[f32],
    fr: &[f32],
    fi: &[f32],
    l0: usize,
    block: usize,
    mp: usize,
) -> [(f32, f32); BLOCK] {
    let mut re = [[0.0f32; LANES]; BLOCK];
    let mut im = [[0.0f32; LANES]; BLOCK];
    for c in 0..mp / LANES {
        let o = c * LANES;
        let (xr, xi) = (lanes(&ar[o..o + LANES]), lanes(&ai[o..o + LANES]));
        for b in 0..BLOCK {
            // A short last block repeats its last row rather than branch; the extra is dropped.
            let base = (l0 + b.min(block - 1)) * mp + o;
            let yr = lanes(&fr[base..base + LANES]);
            let yi = lanes(&fi[base..base + LANES]);
            for k in 0..LANES {
                re[b][k] = madd::<F>(xr[k], yr[k], madd::<F>(xi[k], yi[k], re[b][k]));
                im[b][k] = madd::<F>(xi[k], yr[k], madd::<F>(-xr[k], yi[k], im[b][k]));
            }
        }
    }
    let mut out = [(0.0, 0.0); BLOCK];
    for b in 0..BLOCK {
        out[b] = (hsum(re[b]), hsum(im[b]));
    }
    out
}

/// The sum of 16 lanes as a tree (4 dependent adds, not 15).
#[inline(always)]
fn hsum(mut a: [f32; LANES]) -> f32 {
    let mut w = LANES / 2;
    while w > 0 {
        for i in 0..w {
            a[i] += a[i + w];
        }
        w /= 2;
    }
    a[0]
}

/// y += c·x (complex) over whole vectors.
#[inline(always)]
fn axpy<const F: bool>(cr: &[f32], ci: &[f32], xr: f32, xi: f32, yr: &mut [f32], yi: &mut [f32]) {
    for t in 0..cr.len().min(yr.len()).min(yi.len()).min(ci.len()) {
        yr[t] = madd::<F>(cr[t], xr, madd::<F>(-ci[t], xi, yr[t]));
        yi[t] = madd::<F>(cr[t], xi, madd::<F>(ci[t], xr, yi[t]));
    }
}

/// |h| and arg h for every transducer.
#[inline(always)]
fn polar(hr: &[f32], hi: &[f32], amp: &mut [f32], phase: &mut [f32]) {
    for t in 0..hr.len().min(hi.len()).min(amp.len()).min(phase.len()) {
        amp[t] = (hr[t] * hr[t] + hi[t] * hi[t]).sqrt();
        phase[t] = atan2(hi[t], hr[t]);
    }
}

/// atan2(y, x) with the Cephes atanf polynomial on [0, tan π/8] (error ≈ 1e-7 rad), the octant
/// by selects.
#[inline(always)]
fn atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let steep = ay > ax;
    let (num, den) = if steep { (ax, ay) } else { (ay, ax) };
    let a = if den > 0.0 { num / den } else { 0.0 };
    let big = a > 0.414_213_56;
    let t = if big { (a - 1.0) / (a + 1.0) } else { a };
    let z = t * t;
    let p = ((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1;
    let r = p * z * t + t + if big { FRAC_PI_4 } else { 0.0 };
    let r = if steep { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// h += conj(F_j) · x'_j over every transducer.
#[inline(always)]
fn back_propagate<const F: bool>(
    fr: &[f32],
    fi: &[f32],
    xr: f32,
    xi: f32,
    hr: &mut [f32],
    hi: &mut [f32],
) {
    for t in 0..fr.len().min(fi.len()).min(hr.len()).min(hi.len()) {
        hr[t] = madd::<F>(fr[t], xr, madd::<F>(fi[t], xi, hr[t]));
        hi[t] = madd::<F>(fr[t], xi, madd::<F>(-fi[t], xr, hi[t]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_matches_libm_over_the_phases_a_board_sees() {
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            let x = k as f32 * 5e-3; // 0 … 1000 rad (d up to 1.4 m at 40 kHz)
            let (s, c) = sin_cos::<false>(x);
            let (sf, cf) = sin_cos::<true>(x);
            let xd64 = x as f64;
            worst = worst
                .max((sf as f64 - xd64.sin()).abs())
                .max((cf as f64 - xd64.cos()).abs());
            let xd = x as f64;
            worst = worst
                .max((s as f64 - xd.sin()).abs())
                .max((c as f64 - xd.cos()).abs());
        }
        assert!(worst < 5e-7, "worst error {worst}");
    }

    #[test]
    fn atan2_matches_libm_all_round_the_circle() {
        let mut worst = 0.0f64;
        for k in 0..100_000 {
            let th = k as f64 * 2.0 * std::f64::consts::PI / 100_000.0 - std::f64::consts::PI;
            for r in [1e-6, 0.3, 1.0, 40.0] {
                let (y, x) = ((r * th.sin()) as f32, (r * th.cos()) as f32);
                let want = (y as f64).atan2(x as f64);
                let mut d = (atan2(y, x) as f64 - want).abs();
                d = d.min((d - 2.0 * std::f64::consts::PI).abs()); // ±π are one angle
                worst = worst.max(d);
            }
        }
        assert!(worst < 5e-7, "worst error {worst}");
        assert_eq!(atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn the_directivity_series_matches_the_f64_one() {
        let c = {
            let mut c = [0.0f32; SERIES];
            let mut v = 1.0f64;
            for (m, s) in c.iter_mut().enumerate() {
                if m > 0 {
                    v /= (m * (m + 1)) as f64;
                }
                *s = v as f32;
            }
            c
        };
        for k in 0..=1600 {
            let q = k as f64 * 0.01;
            let want = crate::directivity::directivity_g(q);
            let got = directivity::<false>(&c, q as f32) as f64;
            assert!((got - want).abs() < 2e-6, "q {q}: {got} vs {want}");
        }
    }
}
