//! GS-PAT (Plasencia et al., ACM TOG 39(4):138, 2020) and its one-point solution in closed form.
//!
//! For N points and M transducers (physics.md §5, with the conjugation made explicit):
//! 1. F[j,t] = g_t · D(θ)/d · exp(+i k d) (this crate's convention, see `field`);
//!    B[j,t] = conj(F[j,t]) / Σ_t |F[j,t]|², so a point's back-propagated hologram alone gives
//!    exactly 1 at that point (p = P_ref · Σ_t F h).
//! 2. R = F·Bᵀ, R[j,l] = Σ_t F[j,t] B[l,t] (N×N).
//! 3. x_j = a_j (a_j = target_j / P_ref); repeat `iterations` times: y = R x, x_j = a_j y_j/|y_j|.
//!    Phases referenced to point 0.
//! 4. h_t = Σ_j B[j,t] x_j; amplitude mode: A_t = min(|h_t|, 1); phase-only: A_t = 1;
//!    φ_t = arg h_t.
//!
//! Signatures, calibration and quantisation are applied afterwards (see `trap`, `frame`).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::board::Board;
use crate::error::{AcousticsError, Result};
use crate::field::{Activation, ArrayField, C64};
use crate::medium::Acoustic;

/// How the transducer amplitudes are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum AmplitudeMode {
    /// Every transducer at full amplitude; only phases solved (targets are relative).
    #[default]
    PhaseOnly,
    /// A_t = min(|h_t|, 1): absolute targets in Pa, clipped where the board cannot reach them.
    Amplitude,
}

/// GS-PAT options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GsPatOptions {
    /// Number of R-multiplications (20 in OpenMPD).
    pub iterations: usize,
    pub mode: AmplitudeMode,
    /// Extension, off by default (not in the published algorithm): weighted GS. Each iteration
    /// propagates the *actual* activations (amplitudes clipped or set to 1 as `mode` says) and
    /// multiplies each point's weight by target/achieved, so achieved amplitudes converge on the
    /// targets (absolute in amplitude mode, relative in phase-only mode). Costs 2·N·M per
    /// iteration instead of N².
    #[serde(default)]
    pub weighted: bool,
}

impl Default for GsPatOptions {
    fn default() -> Self {
        GsPatOptions {
            iterations: 20,
            mode: AmplitudeMode::PhaseOnly,
            weighted: false,
        }
    }
}

/// A reusable GS-PAT solver for one board (buffers kept between solves).
#[derive(Debug, Clone)]
pub struct GsPat {
    field: ArrayField,
    p_ref: f64,
    gain: Vec<f64>,
    f: Vec<C64>,
    b: Vec<C64>,
    r: Vec<C64>,
    x: Vec<C64>,
    y: Vec<C64>,
}

impl GsPat {
    /// Solver for `board` under `model`.
    pub fn new(board: &Board, model: &Acoustic) -> Result<GsPat> {
        let acts = vec![Activation::on(0.0); board.len()];
        Ok(GsPat {
            field: ArrayField::new(board, model, &acts)?,
            p_ref: model.transducer.p_ref,
            gain: board.transducers.iter().map(|t| t.amplitude_gain).collect(),
            f: Vec::new(),
            b: Vec::new(),
            r: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
        })
    }

    /// Number of transducers.
    pub fn transducers(&self) -> usize {
        self.field.len()
    }

    /// Solves for `points` (array frame, m) with `targets` (Pa). Writes one activation per
    /// transducer into `out` (cleared first).
    pub fn solve_into(
        &mut self,
        points: &[[f64; 3]],
        targets: &[f64],
        opts: &GsPatOptions,
        out: &mut Vec<Activation>,
    ) -> Result<()> {
        let n = points.len();
        let m = self.field.len();
        check_problem(Some(&self.field), points, targets)?;
        self.f.clear();
        self.b.clear();
        self.f.reserve(n * m);
        self.b.reserve(n * m);
        for p in points {
            let start = self.f.len();
            let mut s = 0.0;
            for t in 0..m {
                let v = self.field.propagator(t, *p) * self.gain[t];
                s += v.norm_sqr();
                self.f.push(v);
            }
            if s == 0.0 {
                return Err(behind_every_face(*p));
            }
            if !s.is_finite() {
                return Err(AcousticsError::NonFinite {
                    context: format!("GS-PAT propagation to point {p:?}"),
                });
            }
            let inv = 1.0 / s;
            for t in 0..m {
                self.b.push(self.f[start + t].conj() * inv);
            }
        }
        // R[j,l] = Σ_t F[j,t] B[l,t]
        self.r.clear();
        self.r.resize(n * n, C64::new(0.0, 0.0));
        for j in 0..n {
            let fj = &self.f[j * m..(j + 1) * m];
            for l in 0..n {
                let bl = &self.b[l * m..(l + 1) * m];
                let mut acc = C64::new(0.0, 0.0);
                for (a, b) in fj.iter().zip(bl) {
                    acc += a * b;
                }
                self.r[j * n + l] = acc;
            }
        }
        let a: Vec<f64> = targets.iter().map(|t| t / self.p_ref).collect();
        self.x.clear();
        self.x.extend(a.iter().map(|&v| C64::new(v, 0.0)));
        self.y.clear();
        self.y.resize(n, C64::new(0.0, 0.0));
        if opts.weighted {
            self.weighted_iterations(&a, opts, m);
        } else {
            for _ in 0..opts.iterations {
                for j in 0..n {
                    let row = &self.r[j * n..(j + 1) * n];
                    let mut acc = C64::new(0.0, 0.0);
                    for (rv, xv) in row.iter().zip(&self.x) {
                        acc += rv * xv;
                    }
                    self.y[j] = acc;
                }
                for ((x, y), &aj) in self.x.iter_mut().zip(&self.y).zip(&a) {
                    let mag = y.norm();
                    *x = if mag > 0.0 {
                        y * (aj / mag)
                    } else {
                        C64::new(aj, 0.0)
                    };
                }
            }
        }
        let x0 = self.x[0];
        let rot = if x0.norm() > 0.0 {
            x0.conj() / x0.norm()
        } else {
            C64::new(1.0, 0.0)
        };
        for v in self.x.iter_mut() {
            *v *= rot;
        }
        out.clear();
        out.reserve(m);
        for t in 0..m {
            let mut h = C64::new(0.0, 0.0);
            for j in 0..n {
                h += self.b[j * m + t] * self.x[j];
            }
            let amp = match opts.mode {
                AmplitudeMode::PhaseOnly => 1.0,
                AmplitudeMode::Amplitude => h.norm().min(1.0),
            };
            let phase = h.arg();
            if !phase.is_finite() || !amp.is_finite() {
                return Err(AcousticsError::NonFinite {
                    context: format!("GS-PAT activation of transducer {t}"),
                });
            }
            out.push(Activation {
                amplitude: amp,
                phase,
            });
        }
        Ok(())
    }

    fn weighted_iterations(&mut self, a: &[f64], opts: &GsPatOptions, m: usize) {
        let n = a.len();
        let mut w = vec![1.0; n];
        let mut h = vec![C64::new(0.0, 0.0); m];
        for _ in 0..opts.iterations {
            for (t, ht) in h.iter_mut().enumerate() {
                let mut acc = C64::new(0.0, 0.0);
                for j in 0..n {
                    acc += self.b[j * m + t] * self.x[j];
                }
                let mag = acc.norm();
                *ht = match opts.mode {
                    AmplitudeMode::PhaseOnly if mag > 0.0 => acc / mag,
                    AmplitudeMode::PhaseOnly => C64::new(1.0, 0.0),
                    AmplitudeMode::Amplitude if mag > 1.0 => acc / mag,
                    AmplitudeMode::Amplitude => acc,
                };
            }
            for j in 0..n {
                let row = &self.f[j * m..(j + 1) * m];
                self.y[j] = row.iter().zip(&h).map(|(f, h)| f * h).sum();
            }
            // achieved/target, normalised by its mean in phase-only mode (relative targets)
            let norm = match opts.mode {
                AmplitudeMode::Amplitude => 1.0,
                AmplitudeMode::PhaseOnly => {
                    (0..n).map(|j| self.y[j].norm() / a[j]).sum::<f64>() / n as f64
                }
            };
            for j in 0..n {
                let mag = self.y[j].norm();
                if mag > 0.0 {
                    w[j] = (w[j] * a[j] * norm / mag).clamp(1e-3, 1e3);
                    self.x[j] = self.y[j] * (w[j] * a[j] / mag);
                }
            }
        }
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

    /// GS-PAT's solution for one point, phase-only, in closed form: with one point R = 1, the
    /// iterations leave x = a, and h_t = a·conj(F_t)/Σ|F|², so φ_t = −arg F_t (−k·d_t, π more
    /// where the directivity is negative, 0 where F_t = 0; a validated board's gains are
    /// positive and turn no phase), full amplitude. The same phases as [`GsPat::solve`] to
    /// rounding (2e-14 rad, tests/gspat.rs), without the propagators' sin/cos, the arg's atan2
    /// or the iterations: what a robot's own trap asks for at every focus move.
    pub fn single_focus(&self, focus: [f64; 3]) -> Result<Vec<Activation>> {
        self.field.check_point(focus)?;
        let phases: Vec<Option<f64>> = (0..self.field.len())
            .map(|t| self.field.propagator_arg(t, focus))
            .collect();
        if phases.iter().all(Option::is_none) {
            return Err(behind_every_face(focus));
        }
        Ok(phases
            .into_iter()
            .map(|arg| Activation::on(arg.map_or(0.0, |a| 0.0 - a)))
            .collect())
    }
}

/// No transducer reaches `p`.
fn behind_every_face(p: [f64; 3]) -> AcousticsError {
    AcousticsError::NoSolution(format!(
        "point {p:?} is behind every transducer's face: a board in a baffle radiates only in \
         front of it"
    ))
}

/// Checks a problem as both solvers take it: at least one point, one positive finite target
/// per point, every point finite and (with `field`) not on a transducer; the f32 solver finds
/// that as it propagates.
pub(crate) fn check_problem(
    field: Option<&ArrayField>,
    points: &[[f64; 3]],
    targets: &[f64],
) -> Result<()> {
    if points.is_empty() {
        return Err(AcousticsError::InvalidParameter {
            name: "points",
            value: 0.0,
            reason: "need at least one point",
        });
    }
    if targets.len() != points.len() {
        return Err(AcousticsError::LengthMismatch {
            context: "targets vs points",
            expected: points.len(),
            got: targets.len(),
        });
    }
    for (&p, &a) in points.iter().zip(targets) {
        match field {
            Some(f) => f.check_point(p)?,
            None if !p.iter().all(|v| v.is_finite()) => {
                return Err(AcousticsError::NonFinite {
                    context: format!("field point {p:?}"),
                })
            }
            None => {}
        }
        if !(a.is_finite() && a > 0.0) {
            return Err(AcousticsError::InvalidParameter {
                name: "target amplitude",
                value: a,
                reason: "must be > 0 (Pa)",
            });
        }
    }
    Ok(())
}

/// One GS-PAT problem of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub points: Vec<[f64; 3]>,
    pub targets: Vec<f64>,
}

/// A GS-PAT solver of either precision, for batches.
pub trait Solve: Clone + Send + Sync {
    fn solve_problem(&mut self, p: &Problem, opts: &GsPatOptions) -> Result<Vec<Activation>>;
}

impl Solve for GsPat {
    fn solve_problem(&mut self, p: &Problem, opts: &GsPatOptions) -> Result<Vec<Activation>> {
        self.solve(&p.points, &p.targets, opts)
    }
}

impl Solve for crate::gspat_f32::GsPatF32 {
    fn solve_problem(&mut self, p: &Problem, opts: &GsPatOptions) -> Result<Vec<Activation>> {
        self.solve(&p.points, &p.targets, opts)
    }
}

/// Solves independent problems on all cores (rayon), one clone of `proto` per worker.
pub fn solve_batch_with<S: Solve>(
    proto: &S,
    problems: &[Problem],
    opts: &GsPatOptions,
) -> Result<Vec<Vec<Activation>>> {
    problems
        .par_iter()
        .map_init(|| proto.clone(), |s, pr| s.solve_problem(pr, opts))
        .collect()
}

/// Solves independent problems on all cores (rayon) with the f64 solver.
pub fn solve_batch(
    board: &Board,
    model: &Acoustic,
    problems: &[Problem],
    opts: &GsPatOptions,
) -> Result<Vec<Vec<Activation>>> {
    solve_batch_with(&GsPat::new(board, model)?, problems, opts)
}
