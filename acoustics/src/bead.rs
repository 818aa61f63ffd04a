//! The bead's dynamics in the world frame.
//!
//! m·a = m·g + R(t)·F_rad(R(t)ᵀ(x − o(t))) + F_drag(v)
//!
//! x, v are world position and velocity; (o(t), R(t)) the array pose the caller supplies as a
//! function of time ([`ArrayMotion`]); F_rad the Gor'kov force of the current activations,
//! evaluated in the array frame; F_drag = −6πμR·(1 + 0.15 Re^0.687)·v (Stokes with the
//! Schiller–Naumann correction, Re = ρ0|v|2R/μ, air still in the world). Braking, turning,
//! centrifugal, Coriolis and Euler effects follow from integrating in the world frame.
//!
//! Integrators (fixed step `dt`, default 0.1 ms):
//! - [`Integrator::VelocityVerlet`] (default): kick–drift–kick, 2nd order, one force evaluation
//!   per step; the drag in the closing kick uses a predicted velocity, which keeps 2nd order.
//!   Symplectic for the conservative part: no numerical damping or energy drift of the trap
//!   oscillation; stable for ω·dt < 2 (trap frequencies ≲ 3 kHz at 0.1 ms; real traps ~10–200 Hz).
//! - [`Integrator::TrapSplit`]: velocity Verlet with the trap's linear part integrated exactly
//!   ([`crate::trap_split`]; the trap given by [`BeadSim::set_linear_trap`]): one force
//!   evaluation per step, second order, its error that of the remainder the linear part leaves
//!   (about ε² times Verlet's at the same step for a stiffness ε off), so at a step 3× longer
//!   it is as accurate as Verlet or more (tests/bead.rs: 26 times nearer an RK4 reference in
//!   the board's own trap). Velocity Verlet when no trap is given.
//! - [`Integrator::Rk4`]: classical 4th order, four force evaluations per step.
//!
//! Force evaluation ([`BeadConfig::force_eval`]):
//! - [`ForceEval::Cached`] (default): the radiation force of the board's own field comes from a
//!   lazily filled lattice, interpolated tricubically ([`crate::force_cache`]); its nodes go
//!   stale when the activations change and are evaluated again when a cell needs them
//!   (set_activations with equal activations changes nothing); after a change of many
//!   transducers it is used only once `warmup_evals` evaluations have passed without another
//!   (evaluated directly meanwhile, in f32 lanes: [`ArrayField::derivs_f32`]), and it is
//!   bypassed near the transducers.
//! - [`ForceEval::Exact`]: the analytic sum over the transducers at every evaluation.
//!
//! Neighbouring boards ([`BeadSim::set_neighbours`]): each one's field, in its own array frame,
//! placed in this bead's array frame ([`BoardFrame`]), adds coherently to the field (same
//! frequency); the Gor'kov force uses the
//! total p, ∇p and Hessian (fast path: the own field interpolated from the cache, the
//! neighbours' as local expansions, [`crate::expansion`]; see [`BeadSim::radiation_force_fast`]).
//!
//! The bead is "dropped" when it touches the board (array-frame z ≤ radius) or leaves the capture
//! region around the trap centre (defaults: λ/2 laterally and axially), with the time and cause.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::board::Board;
use crate::board_frame::{turned_derivs, BoardFrame};
use crate::error::{AcousticsError, Result};
use crate::expansion::{
    envelope_at, envelope_terms, plain_at, plain_terms, turned, AddScaled, Envelope, Plain, Shares,
};
use crate::field::{Activation, ArrayField, FieldDerivs, C64};
use crate::force_cache::{floor_small, ForceCache, ForceCacheConfig, ForceCacheStats};
use crate::gorkov::{Gorkov, Particle};
use crate::medium::Acoustic;
use crate::trap::G0;
use crate::trap_split::{self, mid_rotation, Flow, LinearTrap, StepTrap};

/// Pose of the array in the world and its rates (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseState {
    /// Array-frame origin in the world, m.
    pub position: Vector3<f64>,
    /// Rotation array → world.
    pub orientation: UnitQuaternion<f64>,
    /// Velocity of the origin, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s, world frame.
    pub angular_velocity: Vector3<f64>,
}

impl PoseState {
    /// An upright array at rest at `position`.
    pub fn at_rest(position: Vector3<f64>) -> Self {
        PoseState {
            position,
            orientation: UnitQuaternion::identity(),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
        }
    }
    /// World point of an array-frame point.
    pub fn to_world(&self, r: Vector3<f64>) -> Vector3<f64> {
        self.position + self.orientation * r
    }
    /// Array-frame point of a world point.
    pub fn to_array(&self, x: Vector3<f64>) -> Vector3<f64> {
        self.orientation.inverse() * (x - self.position)
    }
    /// World velocity of a point fixed in the array frame at `r`.
    pub fn point_velocity(&self, r: Vector3<f64>) -> Vector3<f64> {
        self.velocity + self.angular_velocity.cross(&(self.orientation * r))
    }
}

/// The array's motion: its pose as a function of time. Implemented for closures.
pub trait ArrayMotion {
    fn pose_at(&self, t: f64) -> PoseState;
}

impl<F: Fn(f64) -> PoseState> ArrayMotion for F {
    fn pose_at(&self, t: f64) -> PoseState {
        self(t)
    }
}

/// An array that never moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticArray(pub PoseState);

impl ArrayMotion for StaticArray {
    fn pose_at(&self, _t: f64) -> PoseState {
        self.0
    }
}

/// Time integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    #[default]
    VelocityVerlet,
    TrapSplit,
    Rk4,
}

impl Integrator {
    /// Order of accuracy.
    pub fn order(&self) -> u32 {
        match self {
            Integrator::VelocityVerlet | Integrator::TrapSplit => 2,
            Integrator::Rk4 => 4,
        }
    }
}

/// How the radiation force is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum ForceEval {
    /// The analytic sum over every transducer at each evaluation.
    Exact,
    /// The lazily filled, tricubically interpolated lattice ([`crate::force_cache`]).
    Cached(ForceCacheConfig),
}

impl Default for ForceEval {
    fn default() -> Self {
        ForceEval::Cached(ForceCacheConfig::default())
    }
}

/// A neighbouring board: its field in its own array frame (its transducers where its board has
/// them, emitting its drive; in the same medium as this bead's) and where that frame sits in this
/// bead's array frame. Its field is taken in its own frame and turned, so a board that moves is
/// never placed transducer by transducer; one handed on with the same field (the same `Arc`, or
/// equal sources) and the same frame, to the bit, keeps what was made of it.
#[derive(Debug, Clone, Copy)]
pub struct NeighbourBoard<'a> {
    pub field: &'a Arc<ArrayField>,
    pub frame: BoardFrame,
}

/// A neighbouring board over a span of time (a robot step, [`BeadSim::set_neighbours_over`]):
/// where it is at the span's start and end (its drive as it emits it, the same at both), and
/// the complex factor its field carries at each end (a fade with distance, its clock's phase).
#[derive(Debug, Clone, Copy)]
pub struct NeighbourSpan<'a> {
    pub start: NeighbourBoard<'a>,
    pub end: NeighbourBoard<'a>,
    pub scale: [C64; 2],
}

/// The neighbours' span in force: its times, and per neighbour the factors and board centres
/// (the mean of its transducers' positions) at both ends, and whether the ends are the same.
#[derive(Debug, Clone, Default)]
struct SpanState {
    t: [f64; 2],
    scale: Vec<[C64; 2]>,
    centre: Vec<[[f64; 3]; 2]>,
    still: Vec<bool>,
}

impl SpanState {
    /// Where `t` falls in the span, 0 at its start and 1 at its end (clamped).
    fn fraction(&self, t: f64) -> f64 {
        let [t0, t1] = self.t;
        if t1 > t0 {
            ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
}

/// Spacing of the expansion centres' lattice for radius ρ = `rho` wavelengths: 2ρ/√3, so that
/// no point is farther than ρ from its nearest node.
fn lattice_spacing(rho: f64, model: &Acoustic) -> f64 {
    2.0 / 3f64.sqrt() * rho * model.wavelength()
}

/// The radius ρ (m) of a lattice of spacing `h`: the farthest any point is from its nearest node.
fn lattice_radius(h: f64) -> f64 {
    0.5 * 3f64.sqrt() * h
}

/// ρ, in wavelengths, of the envelope expansion of a moving board `d` m away (centre to
/// centre): its band's ([`MOVING_NEIGHBOUR_BANDS`]).
pub fn moving_recentre_wavelengths(d: f64) -> f64 {
    MOVING_NEIGHBOUR_BANDS
        .iter()
        .find(|&&(from, _)| d >= from)
        .map_or(MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS, |&(_, rho)| rho)
}

/// The mean of `positions`.
fn centroid(positions: &[[f64; 3]]) -> [f64; 3] {
    let n = positions.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in positions {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    c.map(|v| v / n)
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Bead simulation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeadConfig {
    /// Fixed step, s.
    pub dt: f64,
    pub integrator: Integrator,
    /// Gravity in the world frame, m/s².
    pub gravity: [f64; 3],
    /// Capture region half-widths around the trap centre (array frame), m: lateral, axial.
    pub capture_lateral: f64,
    pub capture_axial: f64,
    /// Include drag.
    pub drag: bool,
    /// Radiation-force evaluation: cached lattice (default) or exact.
    #[serde(default)]
    pub force_eval: ForceEval,
}

impl BeadConfig {
    /// Defaults for a model: dt 0.1 ms, Verlet, g = 9.80665 down, capture λ/2, cached force
    /// (lattice λ/48).
    pub fn for_model(model: &Acoustic) -> Self {
        let l = model.wavelength();
        BeadConfig {
            dt: 1e-4,
            integrator: Integrator::VelocityVerlet,
            gravity: [0.0, 0.0, -G0],
            capture_lateral: 0.5 * l,
            capture_axial: 0.5 * l,
            drag: true,
            force_eval: ForceEval::Cached(ForceCacheConfig::for_wavelength(l)),
        }
    }

    /// The same settings with the exact force path.
    pub fn exact(self) -> Self {
        BeadConfig {
            force_eval: ForceEval::Exact,
            ..self
        }
    }
}

/// Bead state in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeadState {
    pub t: f64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
}

/// Why the bead was lost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum DropCause {
    /// It touched the board surface.
    TouchedBoard,
    /// It left the capture region; offsets from the trap centre (array frame), m.
    LeftCaptureRegion { lateral: f64, axial: f64 },
    /// The state became NaN/∞; where.
    NonFinite { context: String },
}

/// The drop event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dropped {
    pub t: f64,
    pub cause: DropCause,
    /// Array-frame position at the drop, m.
    pub position_array: [f64; 3],
}

/// Radius ρ, in wavelengths, of the neighbours' expansions (fast path, [`crate::expansion`]):
/// they are taken about the nodes of a lattice of spacing 2ρ/√3, each point about its nearest
/// node, so no point is farther than ρ from its centre
/// ([`BeadSim::neighbour_expansion_centre`]). This one serves boards that stand still, summed
/// into one expansion of p.
pub const NEIGHBOUR_RECENTRE_WAVELENGTHS: f64 = 1.0 / 80.0;

/// ρ, in wavelengths, when every neighbouring board's centre is at least [`FAR_NEIGHBOUR_M`]
/// from this board's: the field of a board that far is locally near a plane wave, and the
/// expansion's error stays that of the λ/80 one (2.7e-4 of the bead's weight beside a board
/// 0.25 m away, tests/neighbour_fast.rs) while a ringing bead recentres half as often.
pub const FAR_NEIGHBOUR_RECENTRE_WAVELENGTHS: f64 = 1.0 / 40.0;

/// ρ, in wavelengths, of a moving board's envelope expansion ([`crate::expansion`]) while some
/// neighbour is nearer than [`FAR_NEIGHBOUR_M`]: a board that near subtends a wide angle, and
/// its envelope varies nearly as fast as p (at λ/100 it is as accurate as p at λ/80).
pub const MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS: f64 = 1.0 / 100.0;

/// ρ, in wavelengths, of a moving board's envelope expansion while every neighbour is far: as
/// accurate as p expanded itself at λ/40, in p, ∇p and the Hessian alike.
pub const FAR_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS: f64 = 1.0 / 20.0;

/// ρ, in wavelengths, of a moving board's envelope expansion while every neighbour is at least
/// [`DISTANT_NEIGHBOUR_M`] away: as accurate there as p itself at λ/40.
pub const DISTANT_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS: f64 = 1.0 / 12.0;

/// The distance (m) between board centres beyond which neighbours count as far.
pub const FAR_NEIGHBOUR_M: f64 = 0.15;
/// The distance (m) between board centres beyond which neighbours count as distant.
pub const DISTANT_NEIGHBOUR_M: f64 = 0.25;

/// ρ, in wavelengths, of a moving board's envelope expansion by its own distance: (from, ρ),
/// farthest band first. Its envelope varies on a scale that grows with its distance
/// (1/(k·sin α), α the half-angle it subtends), so a farther board takes a wider lattice, and a
/// ringing bead moves on to another node, which costs a new share of every transducer's terms,
/// less often. Every band is as accurate at its near edge, in p, ∇p and the Hessian alike, as
/// p expanded itself at λ/40 (λ/80 for the nearest: the unit tests of [`crate::expansion`]).
pub const MOVING_NEIGHBOUR_BANDS: [(f64, f64); 7] = [
    (1.0, 1.0 / 4.0),
    (0.75, 1.0 / 5.0),
    (0.5, 1.0 / 6.0),
    (0.4, 1.0 / 8.0),
    (
        DISTANT_NEIGHBOUR_M,
        DISTANT_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS,
    ),
    (FAR_NEIGHBOUR_M, FAR_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS),
    (0.0, MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS),
];

/// One board's shares of the neighbours' expansions, by lattice node: of p (while it stands
/// still) and of its envelope (while it moves).
#[derive(Debug, Clone, Default)]
struct BoardShares {
    still: Shares<Plain>,
    moving: Shares<Envelope>,
}

impl BoardShares {
    fn clear(&mut self) {
        self.still.clear();
        self.moving.clear();
    }
}

/// The lattice node of spacing `s` nearest `r`, with its index; None for a point no lattice
/// reaches (non-finite or absurdly far).
fn lattice_node(r: [f64; 3], s: f64) -> Option<([i32; 3], [f64; 3])> {
    let u = r.map(|x| x / s);
    u.iter().all(|v| v.abs() < 1e9).then(|| {
        let key = u.map(|v| floor_small(v + 0.5) as i32);
        (key, key.map(|i| i as f64 * s))
    })
}

/// A bead in the field of one board.
#[derive(Debug, Clone)]
pub struct BeadSim {
    field: ArrayField,
    gorkov: Gorkov,
    particle: Particle,
    mass: f64,
    drag_coef: f64,
    re_coef: f64,
    gravity: Vector3<f64>,
    pub config: BeadConfig,
    /// Trap centre for the capture test (array frame).
    pub capture_centre: [f64; 3],
    /// The trap's linear part for [`Integrator::TrapSplit`], and its flow over the last step.
    trap: LinearTrap,
    flow: Option<Flow>,
    pub state: BeadState,
    acc: Option<Vector3<f64>>,
    /// The last step's end (t, world position) and its array-frame position there.
    end: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    /// The field's coefficients before the last new drive (kept storage).
    old_coefs: Vec<C64>,
    dropped: Option<Dropped>,
    model: Acoustic,
    activations: Vec<Activation>,
    cache: ForceCache,
    /// Force evaluations since the last large change of activations (saturating), and the
    /// number of them after which the cache is used (see [`ForceCacheConfig::warmup_evals`]).
    steady_evals: u32,
    warmup: u32,
    /// Neighbour fields; the first `n_neighbours` are active (storage is reused).
    neighbours: Vec<Held>,
    n_neighbours: usize,
    /// Each active neighbour's shares, by lattice node.
    shares: Vec<BoardShares>,
    /// With a span of neighbours ([`BeadSim::set_neighbours_over`]): `neighbours` and `shares`
    /// hold them at its start, these at its end.
    far: Vec<Held>,
    far_shares: Vec<BoardShares>,
    /// The still neighbours' shares summed about one node, weighted for the span's start and
    /// end.
    still_sums: Option<([i32; 3], [Plain; 2])>,
    span: Option<SpanState>,
    /// The time of the force evaluation in progress (the step sets it), within the span.
    now: f64,
    /// The lattices' spacings, m: the still boards' one (by how near the nearest neighbour
    /// is), and each moving board's own (by how near it is itself).
    expansion_spacing: f64,
    moving_spacing: Vec<f64>,
    /// The node serving each moving board's envelope (see [`BeadSim::moving_node`]).
    moving_node: Vec<Option<[i32; 3]>>,
    /// This board's centre (the mean of its transducers' positions), array frame.
    own_centre: [f64; 3],
}

/// A neighbour: its field in its own frame, where that frame is, the frame's turn as a matrix,
/// and its sources' centroid in its own frame and in this bead's (taken once a board and once a
/// placing: a board that did not move is handed on for many steps).
#[derive(Debug, Clone)]
struct Held {
    source: Arc<ArrayField>,
    frame: BoardFrame,
    turn: [[f64; 3]; 3],
    own_centre: [f64; 3],
    centre: [f64; 3],
}

impl Held {
    fn new(b: &NeighbourBoard<'_>) -> Held {
        let own_centre = centroid(b.field.positions());
        Held {
            source: b.field.clone(),
            frame: b.frame,
            turn: b.frame.matrix(),
            own_centre,
            centre: b.frame.place(own_centre),
        }
    }

    /// Whether this is board `b`: the same frame to the bit, and the same field (shared, or with
    /// the same sources and drive).
    fn is(&self, b: &NeighbourBoard<'_>) -> bool {
        let f = &b.field;
        self.frame.bits() == b.frame.bits()
            && (Arc::ptr_eq(&self.source, f)
                || self.source.has_sources(
                    f.positions(),
                    f.given_normals(),
                    Some(f.gains()),
                    f.drive(),
                ))
    }

    /// p, ∇p and the Hessian at `r` (this bead's frame).
    fn derivs(&self, r: [f64; 3]) -> FieldDerivs {
        turned_derivs(&self.source.derivs(self.frame.to_own(r)), &self.turn)
    }

    /// Its share of the still boards' expansion about `centre` (this bead's frame).
    fn plain_share(&self, centre: [f64; 3]) -> Plain {
        let c = self.frame.to_own(centre);
        turned(&plain_terms(self.source.expansion_terms(c)), &self.turn)
    }

    /// Its share of a moving board's expansion about `centre`: its envelope's terms there,
    /// demodulated from its centre. Its field and derivatives in f32 lanes (each order within
    /// 2e-5 of what the transducers bring to it): a moving board's force error is the span's
    /// interpolation's, 1.9e-2 of the weight, and stays so (tests/neighbour_fast.rs).
    fn envelope_share(&self, centre: [f64; 3], k: f64) -> Envelope {
        let c = self.frame.to_own(centre);
        let (d, s3) = self.source.third_terms_f32(c);
        turned(
            &envelope_terms((&d, &s3), c, self.own_centre, k),
            &self.turn,
        )
    }

    /// Its transducers' positions in this bead's frame.
    fn placed_positions(&self) -> Vec<[f64; 3]> {
        self.source
            .positions()
            .iter()
            .map(|&p| self.frame.place(p))
            .collect()
    }
}

/// Refuses neighbour `i`'s board `b` when its frame is not finite or its field is at another
/// wavenumber than `model`'s.
fn check_board(model: &Acoustic, i: usize, b: &NeighbourBoard<'_>) -> Result<()> {
    if !b.frame.is_finite() {
        return Err(AcousticsError::NonFinite {
            context: format!("neighbour {i}'s frame {:?}", b.frame),
        });
    }
    let theirs = b.field.wavenumber();
    if theirs != model.wavenumber() {
        return Err(AcousticsError::InvalidParameter {
            name: "neighbour wavenumber",
            value: theirs,
            reason: "a neighbour's field must be in this bead's medium, at its frequency",
        });
    }
    Ok(())
}

/// Sets `fields[i]` to board `b`, pushing it when `i` is new. Returns whether it changed: a
/// board that neither moved nor changed its drive is kept when `keep` allows.
fn set_board(fields: &mut Vec<Held>, i: usize, b: &NeighbourBoard<'_>, keep: bool) -> bool {
    match fields.get_mut(i) {
        Some(h) if keep && h.is(b) => return false,
        Some(h) if Arc::ptr_eq(&h.source, b.field) => {
            // The same board moved: its centroid in its own frame is as it was.
            (h.frame, h.turn) = (b.frame, b.frame.matrix());
            h.centre = b.frame.place(h.own_centre);
        }
        Some(h) => *h = Held::new(b),
        None => fields.push(Held::new(b)),
    }
    true
}

impl BeadSim {
    /// A bead of `particle` in the field of `board` driven with `activations`.
    pub fn new(
        board: &Board,
        model: &Acoustic,
        particle: &Particle,
        activations: &[Activation],
        config: BeadConfig,
        state: BeadState,
    ) -> Result<BeadSim> {
        crate::error::positive("dt", config.dt)?;
        let field = ArrayField::new(board, model, activations)?;
        let gorkov = Gorkov::new(particle, model)?;
        let mu = model.medium.viscosity;
        let r = particle.radius;
        if !state
            .position
            .iter()
            .chain(state.velocity.iter())
            .all(|v| v.is_finite())
        {
            return Err(AcousticsError::NonFinite {
                context: "initial bead state".into(),
            });
        }
        let own_centre = centroid(field.positions());
        Ok(BeadSim {
            field,
            gorkov,
            particle: *particle,
            mass: particle.mass(),
            drag_coef: 6.0 * std::f64::consts::PI * mu * r,
            re_coef: model.medium.density * 2.0 * r / mu,
            gravity: Vector3::from(config.gravity),
            config,
            capture_centre: [0.0, 0.0, 0.0],
            trap: LinearTrap::default(),
            flow: None,
            state,
            acc: None,
            end: None,
            old_coefs: Vec::new(),
            dropped: None,
            model: *model,
            activations: activations.to_vec(),
            cache: ForceCache::new(match config.force_eval {
                ForceEval::Cached(c) => c,
                ForceEval::Exact => ForceCacheConfig::for_wavelength(model.wavelength()),
            }),
            steady_evals: 0,
            warmup: match config.force_eval {
                ForceEval::Cached(c) => c.warmup_evals,
                ForceEval::Exact => 0,
            },
            neighbours: Vec::new(),
            n_neighbours: 0,
            shares: Vec::new(),
            far: Vec::new(),
            far_shares: Vec::new(),
            span: None,
            now: state.t,
            still_sums: None,
            expansion_spacing: lattice_spacing(NEIGHBOUR_RECENTRE_WAVELENGTHS, model),
            moving_spacing: Vec::new(),
            moving_node: Vec::new(),
            own_centre,
        })
    }

    /// New activations (e.g. from the controller). No allocation after the first call.
    /// Activations equal to the current ones change nothing (the force cache and the kept
    /// acceleration stay valid). Otherwise the cache's nodes go stale (evaluated again,
    /// recombined from kept unit terms, or, after a change of at most half the transducers,
    /// brought up to date by adding the change, when needed), and a change of more than
    /// `keep_warm_changes` transducers — the focus moving — restarts the warm-up.
    pub fn set_activations(&mut self, activations: &[Activation]) -> Result<()> {
        if activations == self.activations.as_slice() {
            return Ok(());
        }
        let cached = matches!(self.config.force_eval, ForceEval::Cached(_));
        if cached {
            self.old_coefs.clear();
            self.old_coefs.extend_from_slice(self.field.coefficients());
        }
        self.field.set_activations(activations)?;
        let changed = self
            .activations
            .iter()
            .zip(activations)
            .filter(|(a, b)| a != b)
            .count();
        self.activations.clear();
        self.activations.extend_from_slice(activations);
        if cached {
            self.cache.new_drive(&self.field, &self.old_coefs);
        } else {
            self.cache.invalidate();
        }
        if let ForceEval::Cached(c) = self.config.force_eval {
            if changed > c.keep_warm_changes {
                // Rent, then buy: a new drive is evaluated directly for about what entering a
                // cell costs, then cached. A focus move is a run of drives that each live a few
                // steps: after a short-lived drive, stay direct a little longer than it lived.
                let prev = self.steady_evals;
                let cell = c.warmup_evals;
                self.warmup = if prev < cell.saturating_mul(4) {
                    cell.max(prev + 1)
                } else {
                    cell
                };
                self.steady_evals = 0;
            }
        }
        self.acc = None;
        Ok(())
    }

    /// Sets the neighbouring boards whose fields this bead also feels (replacing the previous
    /// set; `&[]` removes them), each placed by its frame in this bead's array frame; call
    /// it each step with the neighbours as they are at the *end* of the coming step (t + dt).
    /// They stand still: a span of [`BeadSim::set_neighbours_over`] that starts and ends there.
    /// A board that neither moved nor changed its drive keeps its shares of the expansion.
    pub fn set_neighbours(&mut self, boards: &[NeighbourBoard<'_>]) -> Result<()> {
        // Boards that stand still: a span that starts and ends where they are, now.
        let spans: Vec<NeighbourSpan<'_>> = boards
            .iter()
            .map(|&b| NeighbourSpan {
                start: b,
                end: b,
                scale: [C64::new(1.0, 0.0); 2],
            })
            .collect();
        let t = self.state.t;
        self.set_neighbours_over([t, t], &spans)
    }

    /// The expansions' lattices for neighbours whose board centres are at `centres` (each
    /// neighbour's at the span's two ends): the still boards' the wider the farther the
    /// nearest is ([`FAR_NEIGHBOUR_M`]), each moving board's the wider the farther it is itself
    /// ([`moving_recentre_wavelengths`]). A change of lattice drops the shares made on it.
    fn choose_lattice(&mut self, centres: &[[[f64; 3]; 2]]) {
        let mut nearest = f64::INFINITY;
        self.moving_spacing.resize(centres.len(), 0.0);
        self.moving_node.resize(centres.len(), None);
        for (i, c) in centres.iter().enumerate() {
            let away = distance(c[0], self.own_centre).min(distance(c[1], self.own_centre));
            nearest = nearest.min(away);
            let spacing = lattice_spacing(moving_recentre_wavelengths(away), &self.model);
            if spacing != self.moving_spacing[i] {
                self.moving_spacing[i] = spacing;
                self.moving_node[i] = None;
                self.shares[i].moving.clear();
                self.far_shares[i].moving.clear();
            }
        }
        let still = if nearest >= FAR_NEIGHBOUR_M {
            FAR_NEIGHBOUR_RECENTRE_WAVELENGTHS
        } else {
            NEIGHBOUR_RECENTRE_WAVELENGTHS
        };
        let spacing = lattice_spacing(still, &self.model);
        if spacing != self.expansion_spacing {
            self.expansion_spacing = spacing;
            self.still_sums = None;
            self.shares.iter_mut().for_each(|s| s.still.clear());
            self.far_shares.iter_mut().for_each(|s| s.still.clear());
        }
    }

    /// The radius (m) within which the still neighbours' expansion serves a bead: no point is
    /// farther from the centre that serves it.
    pub fn neighbour_expansion_radius(&self) -> f64 {
        lattice_radius(self.expansion_spacing)
    }

    /// The same for moving neighbour `i`'s envelope (None before it is set).
    pub fn moving_neighbour_expansion_radius(&self, i: usize) -> Option<f64> {
        self.moving_spacing.get(i).copied().map(lattice_radius)
    }

    /// The centre of moving neighbour `i`'s envelope that served the last force evaluation
    /// (None before one): the node it served before while the bead stays within the radius.
    pub fn moving_neighbour_expansion_centre(&self, i: usize) -> Option<[f64; 3]> {
        let (key, h) = (self.moving_node.get(i).copied()??, self.moving_spacing[i]);
        Some(key.map(|k| k as f64 * h))
    }

    /// Sets the neighbouring boards over the span of time `t` (a robot step; each placed in this
    /// bead's array frame at both ends). A force evaluated at a time within it
    /// feels each moving neighbour's field interpolated between the two ends: its envelopes
    /// there (the phase k|r − o| from its board's centre o taken out,
    /// [`crate::expansion`]), linearly interpolated, and the phase put back from where the centre
    /// is at that time. A board passing at 0.44 m/s 0.25 m away changes the field's phase at the
    /// bead by up to 3 rad in a 10 ms step; its envelope varies slowly enough that the
    /// interpolation is within 2e-2 of the bead's weight of the field at the board's true
    /// position (tests/neighbour_fast.rs). Boards that stand still over the span are summed into
    /// one expansion. The start of a span that continues the last one (the same boards where it
    /// ended) keeps its shares.
    pub fn set_neighbours_over(&mut self, t: [f64; 2], spans: &[NeighbourSpan<'_>]) -> Result<()> {
        if !(t[0].is_finite() && t[1].is_finite() && t[1] >= t[0]) {
            return Err(AcousticsError::InvalidParameter {
                name: "neighbour span",
                value: t[1] - t[0],
                reason: "its times must be finite and in order",
            });
        }
        // Every board checked before anything is set: a refused set leaves the last one in force.
        for (i, sp) in spans.iter().enumerate() {
            check_board(&self.model, i, &sp.start)?;
            check_board(&self.model, i, &sp.end)?;
        }
        let same_count = spans.len() == self.n_neighbours && self.span.is_some();
        if !same_count {
            self.shares.clear();
            self.far_shares.clear();
        }
        self.shares.resize_with(spans.len(), BoardShares::default);
        self.far_shares
            .resize_with(spans.len(), BoardShares::default);
        let mut state = self.span.take().unwrap_or_default();
        state.t = t;
        state.scale.clear();
        state.centre.clear();
        let was_still = std::mem::take(&mut state.still);
        for (i, sp) in spans.iter().enumerate() {
            let kept = self.set_span_ends(i, sp, same_count);
            state.scale.push(sp.scale);
            // The two ends' fields hold this span's sources now (set or kept as they were).
            state
                .centre
                .push([self.neighbours[i].centre, self.far[i].centre]);
            // Still where it was still and where the last span ended: no compare needed.
            let still = (kept && was_still.get(i) == Some(&true)) || self.neighbours[i].is(&sp.end);
            state.still.push(still);
        }
        self.choose_lattice(&state.centre);
        self.span = Some(state);
        self.still_sums = None;
        self.n_neighbours = spans.len();
        Ok(())
    }

    /// Neighbour `i`'s two ends: the last span's end becomes this one's start when it is where
    /// this one starts (a board driving on), with its shares. True when both ends are as they
    /// were: the start where the last span ended, the end where it started.
    fn set_span_ends(&mut self, i: usize, sp: &NeighbourSpan<'_>, same_count: bool) -> bool {
        let a = &sp.start;
        let continues = same_count && self.far[i].is(a);
        if continues {
            // Already compared: the start is where the last span ended.
            std::mem::swap(&mut self.neighbours[i], &mut self.far[i]);
            std::mem::swap(&mut self.shares[i], &mut self.far_shares[i]);
        } else if set_board(&mut self.neighbours, i, a, same_count) {
            self.shares[i].clear();
        }
        let far_changed = set_board(&mut self.far, i, &sp.end, same_count);
        if far_changed {
            self.far_shares[i].clear();
        }
        continues && !far_changed
    }

    /// The centre of the still neighbours' expansion that serves a bead at `r` (array frame):
    /// the nearest node of the lattice (within ρ = [`NEIGHBOUR_RECENTRE_WAVELENGTHS`]·λ of `r`).
    pub fn neighbour_expansion_centre(&self, r: [f64; 3]) -> Option<[f64; 3]> {
        lattice_node(r, self.expansion_spacing).map(|(_, c)| c)
    }

    /// How many neighbouring boards this bead feels.
    pub fn neighbour_count(&self) -> usize {
        self.n_neighbours
    }

    /// Force-cache counters (interpolations, node evaluations, …).
    pub fn cache_stats(&self) -> ForceCacheStats {
        self.cache.stats()
    }

    /// p, ∇p and Hessian of the total field (own board + neighbours) at an array-frame point.
    pub fn total_derivs(&self, r: [f64; 3]) -> FieldDerivs {
        let mut d = self.field.derivs(r);
        if let Some(span) = &self.span {
            let s = span.fraction(self.now);
            for i in 0..self.n_neighbours {
                d += if span.still[i] {
                    let [ca, cb] = span.scale[i];
                    self.neighbours[i].derivs(r) * (ca * (1.0 - s) + cb * s)
                } else {
                    self.exact_span_derivs(span, i, s, r)
                };
            }
        }
        d
    }

    /// Neighbour `i`'s field at `r` with its board where it is at fraction `s` of the span
    /// (positions linear between the ends, as the robots' motion within a step is taken) and
    /// its factor interpolated: the direct sum that the span's interpolation stands in for.
    fn exact_span_derivs(&self, span: &SpanState, i: usize, s: f64, r: [f64; 3]) -> FieldDerivs {
        let (a, b) = (&self.neighbours[i], &self.far[i]);
        let pos: Vec<[f64; 3]> = a
            .placed_positions()
            .iter()
            .zip(b.placed_positions())
            .map(|(p, q)| std::array::from_fn(|k| p[k] + s * (q[k] - p[k])))
            .collect();
        let f = &b.source;
        let normals: Vec<[f64; 3]> = f.given_normals().iter().map(|&n| b.frame.turn(n)).collect();
        let [ca, cb] = span.scale[i];
        match ArrayField::from_sources(&self.model, &pos, &normals, Some(f.gains()), f.drive()) {
            Ok(g) => g.derivs(r) * (ca * (1.0 - s) + cb * s),
            // Only a non-finite position gets here: let the NaN reach the step's guard.
            Err(_) => FieldDerivs {
                p: C64::new(f64::NAN, f64::NAN),
                ..FieldDerivs::default()
            },
        }
    }

    /// The time at which forces evaluated outside [`BeadSim::step`] are taken, within the span
    /// of [`BeadSim::set_neighbours_over`] (the step sets it for its own evaluations).
    pub fn set_evaluation_time(&mut self, t: f64) {
        self.now = t;
    }

    /// The neighbours' field at `r` at the time of the evaluation in progress: the still ones
    /// summed in one expansion of p, each moving one by its envelope; None for a point no
    /// lattice reaches.
    fn neighbours_expanded(&mut self, r: [f64; 3]) -> Option<FieldDerivs> {
        let span = self.span.as_ref().expect("a span is set");
        let s = span.fraction(self.now);
        let still = &span.still[..self.n_neighbours];
        let (any_still, any_moving) = (still.contains(&true), still.contains(&false));
        let mut total = FieldDerivs::default();
        if any_still {
            let (key, centre) = lattice_node(r, self.expansion_spacing)?;
            let [a, b] = self.still_sums_about(key, centre);
            let e = Plain::mix((a, C64::new(1.0 - s, 0.0)), (b, C64::new(s, 0.0)));
            total += plain_at(&e, centre, r);
        }
        if any_moving {
            for i in 0..self.n_neighbours {
                if !self.span.as_ref().is_some_and(|sp| sp.still[i]) {
                    let node = self.moving_node(i, r)?;
                    total += self.moving_expanded(i, node, s, r);
                }
            }
        }
        Some(total)
    }

    /// The node whose envelope of moving neighbour `i` serves a bead at `r`: the one that served
    /// it last while `r` is within ρ of it (the farthest the nearest node can be), else the
    /// nearest. A bead ringing across a cell's face keeps its node, and the shares made there,
    /// instead of one more share each time it crosses; no bead is farther from its node than
    /// before, so the expansion's error bound holds.
    fn moving_node(&mut self, i: usize, r: [f64; 3]) -> Option<([i32; 3], [f64; 3])> {
        let h = self.moving_spacing[i];
        if let Some(key) = self.moving_node[i] {
            let c = key.map(|k| k as f64 * h);
            if distance(c, r) <= lattice_radius(h) {
                return Some((key, c));
            }
        }
        let node = lattice_node(r, h)?;
        self.moving_node[i] = Some(node.0);
        Some(node)
    }

    /// The still neighbours' shares about the node `key` (at `centre`), summed with the factors
    /// of the span's start and end: made once per node and span.
    fn still_sums_about(&mut self, key: [i32; 3], centre: [f64; 3]) -> &[Plain; 2] {
        if !matches!(&self.still_sums, Some((k, _)) if *k == key) {
            let span = self.span.as_ref().expect("a span is set");
            let mut sums = [Plain::zero(), Plain::zero()];
            for i in (0..self.n_neighbours).filter(|&i| span.still[i]) {
                let h = &self.neighbours[i];
                let part = self.shares[i].still.about(key, || h.plain_share(centre));
                for (sum, c) in sums.iter_mut().zip(span.scale[i]) {
                    sum.add_scaled(part, c);
                }
            }
            self.still_sums = Some((key, sums));
        }
        &self.still_sums.as_ref().expect("just summed").1
    }

    /// Moving neighbour `i`'s field at `r`, at fraction `s` of the span, from its envelopes
    /// about the node (`key`, `centre`) at the span's two ends (each demodulated from its board's
    /// centre then), interpolated linearly with the ends' factors and modulated from its board's
    /// centre now.
    fn moving_expanded(
        &mut self,
        i: usize,
        (key, centre): ([i32; 3], [f64; 3]),
        s: f64,
        r: [f64; 3],
    ) -> FieldDerivs {
        let span = self.span.as_ref().expect("a span is set");
        let k = self.model.wavenumber();
        let [ca, cb] = span.scale[i];
        let [oa, ob] = span.centre[i];
        let (near, far) = (&self.neighbours[i], &self.far[i]);
        // Each end's share only where it has weight (s = 0 or 1 at the span's ends).
        let start = if s < 1.0 {
            let part = self.shares[i]
                .moving
                .about(key, || near.envelope_share(centre, k));
            Some((part, ca * (1.0 - s)))
        } else {
            None
        };
        let end = if s > 0.0 {
            let part = self.far_shares[i]
                .moving
                .about(key, || far.envelope_share(centre, k));
            Some((part, cb * s))
        } else {
            None
        };
        let a = match (start, end) {
            (Some(a), Some(b)) => Envelope::mix(a, b),
            (Some((part, w)), None) | (None, Some((part, w))) => {
                let mut a = Envelope::zero();
                a.add_scaled(part, w);
                a
            }
            // Only a NaN time gets here: no field, and the step's guard reports the NaN.
            (None, None) => Envelope::zero(),
        };
        let o = std::array::from_fn(|m| oa[m] + s * (ob[m] - oa[m]));
        envelope_at(&a, centre, o, k, r)
    }

    /// Radiation force (array frame) at `r` as the step uses it (cache when enabled and warm).
    pub fn radiation_force_fast(&mut self, r: [f64; 3]) -> [f64; 3] {
        if self.n_neighbours > 0 {
            return match self.config.force_eval {
                ForceEval::Exact => self.gorkov.force(&self.total_derivs(r)),
                ForceEval::Cached(cfg) => self.force_with_neighbours_fast(cfg, r),
            };
        }
        match self.config.force_eval {
            ForceEval::Exact => self.gorkov.force(&self.field.derivs(r)),
            ForceEval::Cached(cfg) => {
                if *self.cache.config() != cfg {
                    self.cache = ForceCache::new(cfg);
                }
                if self.warming_up() {
                    self.gorkov.force(&self.field.derivs_f32(r))
                } else {
                    self.cache.force(&self.field, &self.gorkov, r)
                }
            }
        }
    }

    /// Counts a force evaluation; true while the cache should not be used yet.
    #[inline]
    fn warming_up(&mut self) -> bool {
        let warm = self.steady_evals < self.warmup;
        self.steady_evals = self.steady_evals.saturating_add(1);
        warm
    }

    /// Fast path with neighbours: the own field from the cache (interpolated p, ∇p, Hessian; exact
    /// during the warm-up), plus the neighbours' expansions, then the Gor'kov force of the sum.
    fn force_with_neighbours_fast(&mut self, cfg: ForceCacheConfig, r: [f64; 3]) -> [f64; 3] {
        if *self.cache.config() != cfg {
            self.cache = ForceCache::new(cfg);
        }
        let Some(near) = self.neighbours_expanded(r) else {
            // Far outside any lattice (or NaN): the direct sum says what is there.
            return self.gorkov.force(&self.total_derivs(r));
        };
        let mut d = if self.warming_up() {
            self.field.derivs_f32(r)
        } else {
            self.cache.derivs(&self.field, &self.gorkov, r)
        };
        d += near;
        self.gorkov.force(&d)
    }

    /// World acceleration as the step uses it.
    #[inline]
    fn accel(&mut self, pose: &PoseState, x: Vector3<f64>, v: Vector3<f64>) -> Vector3<f64> {
        self.accel_at(pose, x, v).0
    }

    /// [`BeadSim::accel`] and the array-frame point it was taken at.
    #[inline]
    fn accel_at(
        &mut self,
        pose: &PoseState,
        x: Vector3<f64>,
        v: Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let ra = pose.to_array(x);
        let fa = Vector3::from(self.radiation_force_fast([ra.x, ra.y, ra.z]));
        let fw = pose.orientation * fa;
        (self.gravity + (fw + self.drag(v)) / self.mass, ra)
    }

    /// Restarts from `state`: clears the drop event and the cached acceleration.
    pub fn reset(&mut self, state: BeadState) {
        self.state = state;
        self.acc = None;
        self.dropped = None;
    }

    /// The current field.
    pub fn field(&self) -> &ArrayField {
        &self.field
    }

    /// The drop event, if any.
    pub fn dropped(&self) -> Option<&Dropped> {
        self.dropped.as_ref()
    }

    /// Drag force on a bead moving at `v` through still air.
    #[inline]
    pub fn drag(&self, v: Vector3<f64>) -> Vector3<f64> {
        if !self.config.drag {
            return Vector3::zeros();
        }
        let s = v.norm();
        let re = self.re_coef * s;
        -self.drag_coef * (1.0 + 0.15 * re.powf(0.687)) * v
    }

    /// World acceleration at (t, x, v), exact force (own board + neighbours).
    #[inline]
    pub fn acceleration(&self, pose: &PoseState, x: Vector3<f64>, v: Vector3<f64>) -> Vector3<f64> {
        let ra = pose.to_array(x);
        let fa = Vector3::from(self.gorkov.force(&self.total_derivs([ra.x, ra.y, ra.z])));
        let fw = pose.orientation * fa;
        self.gravity + (fw + self.drag(v)) / self.mass
    }

    /// Radiation force (array frame) at an array-frame point, exact (own board + neighbours).
    pub fn radiation_force(&self, r: [f64; 3]) -> Result<[f64; 3]> {
        if self.n_neighbours == 0 {
            return self.gorkov.force_at(&self.field, r);
        }
        let f = self.gorkov.force(&self.total_derivs(r));
        if f.iter().all(|v| v.is_finite()) {
            Ok(f)
        } else {
            Err(AcousticsError::NonFinite {
                context: format!("radiation force at {r:?}"),
            })
        }
    }

    /// One step of `config.dt`. Returns the drop event when the bead is (or already was) lost.
    pub fn step(&mut self, motion: &impl ArrayMotion) -> Result<Option<Dropped>> {
        if let Some(d) = &self.dropped {
            return Ok(Some(d.clone()));
        }
        let dt = self.config.dt;
        let BeadState {
            t,
            position: x,
            velocity: v,
        } = self.state;
        let mut ra1 = None;
        let (x1, v1) = match self.config.integrator {
            Integrator::VelocityVerlet => {
                self.now = t;
                let a0 = match self.acc {
                    Some(a) => a,
                    None => self.accel(&motion.pose_at(t), x, v),
                };
                self.now = t + dt;
                let vh = v + 0.5 * dt * a0;
                let x1 = x + dt * vh;
                let v_pred = v + dt * a0;
                let (a1, ra) = self.accel_at(&motion.pose_at(t + dt), x1, v_pred);
                ra1 = Some(ra);
                let v1 = vh + 0.5 * dt * a1;
                self.acc = Some(a1);
                (x1, v1)
            }
            Integrator::TrapSplit => {
                let (x1, v1, ra) = self.split_step(motion, t, dt, x, v);
                ra1 = Some(ra);
                (x1, v1)
            }
            Integrator::Rk4 => {
                let p0 = motion.pose_at(t);
                let ph = motion.pose_at(t + 0.5 * dt);
                let p1 = motion.pose_at(t + dt);
                self.now = t;
                let k1v = self.accel(&p0, x, v);
                let k1x = v;
                self.now = t + 0.5 * dt;
                let k2v = self.accel(&ph, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v);
                let k2x = v + 0.5 * dt * k1v;
                let k3v = self.accel(&ph, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v);
                let k3x = v + 0.5 * dt * k2v;
                self.now = t + dt;
                let k4v = self.accel(&p1, x + dt * k3x, v + dt * k3v);
                let k4x = v + dt * k3v;
                (
                    x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
                    v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
                )
            }
        };
        let t1 = t + dt;
        self.state = BeadState {
            t: t1,
            position: x1,
            velocity: v1,
        };
        // Verlet's last force evaluation was at this very point (same pose, same position).
        let ra = ra1.unwrap_or_else(|| motion.pose_at(t1).to_array(x1));
        self.end = Some((t1, x1, ra));
        let finite = x1.iter().chain(v1.iter()).all(|c| c.is_finite());
        let cause = if !finite {
            Some(DropCause::NonFinite {
                context: format!(
                    "bead state after the step at t = {t:.6} s (array-frame position before it {:?})",
                    motion.pose_at(t1).to_array(x).as_slice()
                ),
            })
        } else if ra.z <= self.particle.radius {
            Some(DropCause::TouchedBoard)
        } else {
            let c = self.capture_centre;
            let lateral = ((ra.x - c[0]).powi(2) + (ra.y - c[1]).powi(2)).sqrt();
            let axial = ra.z - c[2];
            if lateral > self.config.capture_lateral || axial.abs() > self.config.capture_axial {
                Some(DropCause::LeftCaptureRegion { lateral, axial })
            } else {
                None
            }
        };
        if let Some(cause) = cause {
            let d = Dropped {
                t: t1,
                cause,
                position_array: [ra.x, ra.y, ra.z],
            };
            self.dropped = Some(d.clone());
            return Ok(Some(d));
        }
        Ok(None)
    }

    /// The trap's linear part that [`Integrator::TrapSplit`] integrates exactly: its array-frame
    /// centre and ω² along the array's axes (the bead's acceleration per metre off the
    /// centre). Only how small the remainder is depends on it, not what the bead feels; set it
    /// when the trap moves. Not finite: an error, and the trap is unchanged.
    pub fn set_linear_trap(&mut self, trap: LinearTrap) -> Result<()> {
        if !trap
            .centre
            .iter()
            .chain(&trap.omega2)
            .all(|v| v.is_finite())
        {
            return Err(AcousticsError::NonFinite {
                context: format!("linear trap {trap:?}"),
            });
        }
        self.trap = trap;
        Ok(())
    }

    /// The amplitude of the bead's oscillation about the linear trap ([`LinearTrap::amplitude`])
    /// with the array at `pose`: how far the bead swings from the trap's centre.
    pub fn trap_amplitude(&self, pose: &PoseState) -> f64 {
        self.trap_amplitude_at(pose, pose.to_array(self.state.position))
    }

    /// [`BeadSim::trap_amplitude`] for the bead at array-frame point `r` (where it is at `pose`).
    pub fn trap_amplitude_at(&self, pose: &PoseState, r: Vector3<f64>) -> f64 {
        let velocity = self.state.velocity;
        let w = pose
            .orientation
            .inverse_transform_vector(&(velocity - pose.point_velocity(r)));
        self.trap.amplitude(r, w)
    }

    /// One [`Integrator::TrapSplit`] step: the new position and velocity, and the array-frame
    /// point of the force evaluation at its end.
    fn split_step(
        &mut self,
        motion: &impl ArrayMotion,
        t: f64,
        dt: f64,
        x: Vector3<f64>,
        v: Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let (p0, p1) = (motion.pose_at(t), motion.pose_at(t + dt));
        self.now = t;
        let a0 = match self.acc {
            Some(a) => a,
            None => self.accel(&p0, x, v),
        };
        self.now = t + dt;
        let flow = match self.flow {
            Some(f) if f.is(self.trap.omega2, dt) => f,
            _ => *self.flow.insert(Flow::new(self.trap.omega2, dt)),
        };
        let centre = Vector3::from(self.trap.centre);
        let trap = StepTrap {
            c0: p0.to_world(centre),
            c1: p1.to_world(centre),
            axes: mid_rotation(&p0.orientation, &p1.orientation),
        };
        let mut ra = Vector3::zeros();
        let (x1, v1, a1) = trap_split::step(&flow, &trap, x, v, a0, |x1, vp| {
            let (a, r) = self.accel_at(&p1, x1, vp);
            ra = r;
            a
        });
        self.acc = Some(a1);
        (x1, v1, ra)
    }

    /// Steps until `t_end` (or a drop). Returns the drop event, if any.
    pub fn run_until(&mut self, t_end: f64, motion: &impl ArrayMotion) -> Result<Option<Dropped>> {
        while self.state.t + 0.5 * self.config.dt < t_end {
            if let Some(d) = self.step(motion)? {
                return Ok(Some(d));
            }
        }
        Ok(None)
    }

    /// State for a bead at rest relative to the array at array-frame point `r` at time `t`.
    pub fn release_in_array(motion: &impl ArrayMotion, t: f64, r: [f64; 3]) -> BeadState {
        let pose = motion.pose_at(t);
        let ra = Vector3::from(r);
        BeadState {
            t,
            position: pose.to_world(ra),
            velocity: pose.point_velocity(ra),
        }
    }

    /// Array-frame position of the bead now.
    pub fn position_in_array(&self, motion: &impl ArrayMotion) -> Vector3<f64> {
        motion.pose_at(self.state.t).to_array(self.state.position)
    }

    /// [`BeadSim::position_in_array`] for the motion the last step was given, as that step
    /// found it (no turn into the array frame again): None when the state is no longer where
    /// that step left it. The caller vouches that the motion is the same.
    pub fn position_in_array_after_step(&self) -> Option<Vector3<f64>> {
        let BeadState { t, position, .. } = self.state;
        self.end
            .filter(|(t1, x1, _)| t1.to_bits() == t.to_bits() && *x1 == position)
            .map(|(.., ra)| ra)
    }
}
