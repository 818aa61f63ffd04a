//! A lazily filled lattice of the radiation force for fixed activations, interpolated
//! tricubically: the fast path of the bead's dynamics.
//!
//! The force F(r) of one board with fixed activations is a smooth function of the array-frame
//! point (it varies on the scale 1/k ≈ 1.4 mm at 40 kHz). The cache samples it, with the
//! analytic evaluation in f32 lanes ([`Gorkov::force`] of [`ArrayField::derivs_f32`]: within
//! 6e-5 of the bead's weight of the f64 one, tests/fast_path.rs), on the lattice h·(i, j, k)
//! (i, j, k integers; fixed in the array frame, independent of the bead) *only where it is
//! needed*, and interpolates inside a cell with the tensor-product cubic Lagrange polynomial on
//! the 4×4×4 nodes around it: error O((k h)⁴) — measured (tests/fast_path.rs, 1 mm EPS,
//! AcoustoBots 8×8, random points within ±2 mm of the equilibrium): at the default h = λ/48 ≈
//! 0.18 mm the worst |ΔF| is 1.8e-3 of the bead's weight (1 cm trap; 9.6e-4 at 2 cm, 1.5e-4 at
//! 4 cm); λ/32 gives 4.9e-3, λ/24 1.5e-2 (fourth order). The interpolant is
//! continuous across cells (its derivative jumps by O((k h)³)).
//!
//! Cost: one interpolation is ~250 flops (≈ 0.1 µs) against ~64× that for the direct sum; a new
//! cell costs up to 64 node evaluations (nodes are shared between neighbouring cells, so a bead
//! that stays in its trap fills a few hundred nodes). Cells whose stencil comes within
//! `min_distance` of a transducer are evaluated directly (the near field varies faster than the
//! lattice resolves).
//!
//! The drive changes often (every phase update that moves the focus), the geometry never: the
//! field is linear in the drive, p = Σ_t c_t·f_t, and the unit-drive terms f_t (with ∇f_t and
//! the Hessian) of each transducer at a node do not depend on it. Nodes can keep them (up to
//! `memo_bytes`, off by default), so that after a new drive ([`ForceCache::invalidate`]) a node
//! is brought up to date by recombining its stored terms with the new coefficients — the same
//! sums in the same order as the f64 evaluation, so its bits, and only when a cell that
//! needs it is entered. Recombining costs 0.20 µs a node against 1.07 µs for the direct sum
//! (`cargo bench -p acoustics --bench bead -- field_`), but the terms take 10 KiB a node for 64
//! transducers, and writing fresh memory (page faults, zeroing) costs more than the direct sum:
//! in the shipped scenarios a node is evaluated again under 1.3–2.3 later drives on average, so
//! the memo made them slower (whole runs 1.15–1.2× faster without it). It pays where a bead
//! revisits the same nodes under many drives.
//!
//! A new drive that changes few transducers (a feedback re-solve flipping some phase levels)
//! needs neither: by the same linearity a node of the drive before plus the changed
//! transducers' own field, driven by new − old, is the node of the new one
//! (`ForceCache::new_drive`; whole again once the added changes reach the drive's size).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use serde::{Deserialize, Serialize};

use crate::field::{ArrayField, DriveChange, FieldDerivs, C64};
use crate::gorkov::Gorkov;
use crate::isa::Isa;

/// Settings of the force cache.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceCacheConfig {
    /// Lattice spacing, m. Default λ/48 (0.179 mm at 40 kHz).
    pub spacing: f64,
    /// Cells whose 4×4×4 stencil comes closer than this to any source are evaluated directly, m.
    pub min_distance: f64,
    /// Force evaluations after a large change of drive before the cache is used again: about
    /// what entering a cell costs in direct evaluations. While the controller moves the focus,
    /// each drive lives a few steps; after a drive that lived less than four times this, the
    /// warm-up is one more than its lifetime ([`crate::bead::BeadSim::set_activations`]).
    pub warmup_evals: u32,
    /// Nodes kept at most (~250 B each); the lattice is cleared when exceeded.
    pub max_nodes: usize,
    /// Bytes of per-transducer unit terms kept (160 B per transducer and node: 10 KiB a node
    /// for an 8×8 board); nodes beyond it are evaluated directly after each new drive. Default 0
    /// (see the module's notes on when it pays).
    pub memo_bytes: usize,
    /// A change of drive in at most this many transducers (a feedback re-solve that flips a
    /// few phase levels) keeps the cache in use; a larger one restarts the warm-up.
    pub keep_warm_changes: usize,
}

impl Default for ForceCacheConfig {
    fn default() -> Self {
        ForceCacheConfig::for_wavelength(343.0 / 40_000.0)
    }
}

impl ForceCacheConfig {
    /// Defaults scaled to a wavelength: spacing λ/48, `min_distance` λ/2, warm-up 6, 100 k
    /// nodes, no unit terms kept, changes of up to 8 transducers keep the cache warm.
    pub fn for_wavelength(lambda: f64) -> Self {
        ForceCacheConfig {
            spacing: lambda / 48.0,
            min_distance: 0.5 * lambda,
            warmup_evals: 6,
            max_nodes: 100_000,
            memo_bytes: 0,
            keep_warm_changes: 8,
        }
    }
}

/// Counters of a run's force evaluations (reported in the run summary, for tuning the cache).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ForceCacheStats {
    /// Interpolated evaluations.
    pub interpolated: u64,
    /// Direct evaluations at lattice nodes (every transducer's terms computed).
    pub node_evals: u64,
    /// Nodes brought up to date from their stored unit terms after a new drive.
    pub recombined: u64,
    /// Nodes brought up to date by adding the field of a small change of drive (a few
    /// transducers' phase levels) to their field under the drive before.
    #[serde(default)]
    pub updated: u64,
    /// Cells entered (stencils gathered).
    pub cells: u64,
    /// Evaluations that fell back to the direct sum (near a source).
    pub direct: u64,
    /// New drives seen ([`ForceCache::invalidate`]).
    pub invalidations: u64,
    /// Times the lattice was cleared (geometry change or `max_nodes` reached).
    pub clears: u64,
}

/// ⌊x⌋ for |x| < 1e9 (the caller checks; NaN is not): the same value as `f64::floor` but
/// without the library call that plain x86-64 (no SSE4.1) makes for it at every evaluation.
#[inline(always)]
pub(crate) fn floor_small(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// FxHash-style hasher for lattice keys (three i32): one multiply per word.
#[derive(Default, Clone, Copy)]
pub struct NodeHasher(u64);

impl Hasher for NodeHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        // The keys' i32s arrive as their bytes (integer slices hash so): a word at a time.
        let mut words = bytes.chunks_exact(4);
        for w in &mut words {
            self.write_u64(u32::from_ne_bytes([w[0], w[1], w[2], w[3]]) as u64);
        }
        for &b in words.remainder() {
            self.write_u64(b as u64);
        }
    }
    #[inline]
    fn write_i32(&mut self, i: i32) {
        self.write_u64(i as u32 as u64);
    }
    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A node: the field (p, ∇p, Hessian) there and its force, valid for drive generation `gen`,
/// where its unit terms are kept (`NO_MEMO`: not kept), and the summed weights of the changes
/// of drive added to it since it was last evaluated whole (infinite: never evaluated whole in
/// f32, so never to be updated; a node with unit terms is recombined instead).
#[derive(Debug, Clone, Copy)]
struct Node {
    derivs: FieldDerivs,
    force: [f64; 3],
    gen: u64,
    memo: u32,
    drift: f64,
}

/// The most a node's field may be brought up to date by added changes of drive before it is
/// evaluated whole again: changes summing to the drive's own size (Σ|Δc| ≤ Σ|c|). Each change
/// is evaluated in f32 like the node itself, so a node's rounding stays within twice a whole
/// evaluation's (5e-6 of what the transducers bring to each order, tests/field.rs).
const MAX_DRIFT: f64 = 1.0;

const NO_MEMO: u32 = u32::MAX;

type NodeMap = HashMap<[i32; 3], Node, BuildHasherDefault<NodeHasher>>;

/// Cells kept with their node values gathered: a bead ringing in its trap goes back and forth
/// between a few, and gathering a cell's 64 nodes from the lattice costs about one node's
/// evaluation.
const RECENT_CELLS: usize = 8;

/// A cell of an interpolation: the 4×4×4 node values around it, N per node (the force's 3, or
/// the field's [`FLAT`]).
#[derive(Debug, Clone)]
struct Cell<const N: usize> {
    idx: [i32; 3],
    /// Valid for the current drive and lattice (the storage outlives them: 1.5 KiB for the
    /// force's cell, 10 KiB for the field's, that a new drive every few steps would allocate
    /// again).
    live: bool,
    direct: bool,
    /// Node values: the field's node by node, index (a·4 + b)·4 + c for offsets (a, b, c) − 1
    /// along x, y, z; the force's by component ([`force_slot`]).
    v: Box<CellValues<N>>,
}

/// A cell's 4×4×4 node values, N per node (laid out by [`put_force`] or [`put_field`]).
type CellValues<const N: usize> = [[f64; N]; 64];

/// f64 in a node's field as the interpolation sums it.
const FLAT: usize = 2 * crate::field::UNIT_TERMS;

// The interpolation compiled for the widest vector unit (it is most of a step's arithmetic: the
// field's 20 values a node are 2½ AVX-512 vectors, or 10 of the baseline's two-lane ones); the
// same operations in the same order, so the same bits on every instruction set.
crate::isa::variants!(tricubic_force(v: &CellValues<3>, f: [f64; 3]) -> [f64; 3] => tricubic_by_component, tricubic_by_component);
crate::isa::variants!(tricubic_field(v: &[[f64; FLAT]; 64], f: [f64; 3]) -> [f64; FLAT] => tricubic::<FLAT>, tricubic::<FLAT>);

/// The tensor-product cubic through a cell's 4×4×4 node values at lattice fractions `f`
/// (weights [`weights`]), component by component: z, then y, then x.
#[inline(always)]
fn tricubic<const N: usize>(v: &[[f64; N]; 64], f: [f64; 3]) -> [f64; N] {
    let (wx, wy, wz) = (weights(f[0]), weights(f[1]), weights(f[2]));
    let mut out = [0.0; N];
    for (a, &wa) in wx.iter().enumerate() {
        let mut ya = [0.0; N];
        for (b, &wb) in wy.iter().enumerate() {
            let base = (a * 4 + b) * 4;
            let mut zb = [0.0; N];
            for (c, &wc) in wz.iter().enumerate() {
                for (z, x) in zb.iter_mut().zip(&v[base + c]) {
                    *z += wc * x;
                }
            }
            for (y, z) in ya.iter_mut().zip(&zb) {
                *y += wb * z;
            }
        }
        for (o, y) in out.iter_mut().zip(&ya) {
            *o += wa * y;
        }
    }
    out
}

/// Where a force cell keeps component `j` of node `k` (index (a·4 + b)·4 + c, as in [`Cell`]),
/// its 192 values read flat: component by component, each in the order c, b, a, so that the
/// interpolation's first pass runs over 16 contiguous values for each weight (4 AVX2 vectors,
/// where the nodes' three components side by side filled three lanes of four).
#[inline(always)]
fn force_slot(k: usize, j: usize) -> usize {
    let (a, b, c) = (k / 16, k / 4 % 4, k % 4);
    j * 64 + (c * 4 + b) * 4 + a
}

/// [`tricubic`]`::<3>` of a force cell laid out by [`force_slot`]: the same products summed in
/// the same order for each component (z, then y, then x, each from zero), so the same bits.
#[inline(always)]
fn tricubic_by_component(v: &CellValues<3>, f: [f64; 3]) -> [f64; 3] {
    let w = [weights(f[0]), weights(f[1]), weights(f[2])];
    let flat = v.as_flattened();
    // Written out, not `from_fn`, whose closure was left out of line without the vector unit.
    [
        component(&flat[..64], &w),
        component(&flat[64..128], &w),
        component(&flat[128..], &w),
    ]
}

/// One component of [`tricubic_by_component`] from its 64 values (order c, b, a) and the
/// weights along x, y, z.
#[inline(always)]
fn component(comp: &[f64], [wx, wy, wz]: &[[f64; 4]; 3]) -> f64 {
    // Four lanes a at a time: acc[a] += w·x[a] (one vector multiply and add).
    #[inline(always)]
    fn axpy(acc: &mut [f64; 4], w: f64, x: &[f64]) {
        for (s, x) in acc.iter_mut().zip(x) {
            *s += w * x;
        }
    }
    // zb[b][a] = Σ_c w_c·v(a, b, c)
    let mut zb = [[0.0; 4]; 4];
    for (c, &wc) in wz.iter().enumerate() {
        for (b, z) in zb.iter_mut().enumerate() {
            axpy(z, wc, &comp[(c * 4 + b) * 4..(c * 4 + b) * 4 + 4]);
        }
    }
    // ya[a] = Σ_b w_b·zb[b][a]
    let mut ya = [0.0; 4];
    for (&wb, z) in wy.iter().zip(&zb) {
        axpy(&mut ya, wb, z);
    }
    let mut o = 0.0;
    for (&wa, y) in wx.iter().zip(&ya) {
        o += wa * y;
    }
    o
}

/// Puts node `k`'s force into a force cell ([`force_slot`]).
fn put_force(v: &mut CellValues<3>, k: usize, node: &Node) {
    let flat = v.as_flattened_mut();
    for (j, &x) in node.force.iter().enumerate() {
        flat[force_slot(k, j)] = x;
    }
}

/// Puts node `k`'s field into a field cell (node by node).
fn put_field(v: &mut CellValues<FLAT>, k: usize, node: &Node) {
    v[k] = node.derivs.to_flat();
}

/// The lattice and the cells last entered.
#[derive(Debug, Clone)]
pub struct ForceCache {
    config: ForceCacheConfig,
    inv_h: f64,
    nodes: NodeMap,
    /// Unit terms of memoised nodes, `n_sources` f64 (the field's `unit_terms_len`) per node, in
    /// memo order.
    units: Vec<f64>,
    n_sources: usize,
    /// Drive generation: nodes of another generation are stale.
    gen: u64,
    /// The change of drive into generation `gen` when it was small (a node of `gen − 1` plus
    /// its field is the node of `gen`), and whether it is known.
    change: DriveChange,
    change_known: bool,
    cell: Vec<Cell<3>>,
    dcell: Vec<Cell<FLAT>>,
    stats: ForceCacheStats,
    isa: Isa,
}

/// Lagrange cubic weights on the nodes −1, 0, 1, 2 at f ∈ [0, 1).
#[inline(always)]
fn weights(f: f64) -> [f64; 4] {
    let fm1 = f - 1.0;
    let fm2 = f - 2.0;
    let fp1 = f + 1.0;
    let a = f * fm1;
    [
        -a * fm2 * (1.0 / 6.0),
        fp1 * fm1 * fm2 * 0.5,
        -fp1 * f * fm2 * 0.5,
        fp1 * a * (1.0 / 6.0),
    ]
}

impl ForceCache {
    /// An empty cache.
    pub fn new(config: ForceCacheConfig) -> Self {
        ForceCache {
            config,
            inv_h: 1.0 / config.spacing,
            nodes: NodeMap::default(),
            units: Vec::new(),
            n_sources: 0,
            gen: 0,
            change: DriveChange::default(),
            change_known: false,
            cell: Vec::new(),
            dcell: Vec::new(),
            stats: ForceCacheStats::default(),
            isa: Isa::current(),
        }
    }

    /// Settings.
    pub fn config(&self) -> &ForceCacheConfig {
        &self.config
    }

    /// Counters since construction.
    pub fn stats(&self) -> ForceCacheStats {
        self.stats
    }

    /// Nodes stored.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// True when no node is stored.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Forgets every node and its unit terms (keeps the memory). Call when the geometry changes
    /// (another board, or transducers moved); for a new drive call [`ForceCache::invalidate`].
    pub fn clear(&mut self) {
        let live = self.cell.iter().any(|c| c.live) || self.dcell.iter().any(|c| c.live);
        if !self.nodes.is_empty() || live {
            self.stats.clears += 1;
        }
        self.nodes.clear();
        self.units.clear();
        self.retire_cells();
    }

    /// The current cells are stale; their storage is kept for the next ones.
    fn retire_cells(&mut self) {
        self.cell.iter_mut().for_each(|c| c.live = false);
        self.dcell.iter_mut().for_each(|c| c.live = false);
    }

    /// The drive changed (same geometry): every node's field is stale and is evaluated again
    /// (or recombined from its kept unit terms) when a cell needs it.
    pub fn invalidate(&mut self) {
        self.gen += 1;
        self.change_known = false;
        self.stats.invalidations += 1;
        self.retire_cells();
    }

    /// [`ForceCache::invalidate`] for a new drive of `field`, whose coefficients were `old`:
    /// when few transducers changed, a node of the drive before is brought up to date by adding
    /// the change's field (their chunks only), not evaluated whole.
    pub(crate) fn new_drive(&mut self, field: &ArrayField, old: &[C64]) {
        self.invalidate();
        self.change_known = field.change_since(old, &mut self.change);
    }

    /// Force at the array-frame point `r` (N): interpolated, or direct near a source.
    #[inline]
    pub fn force(&mut self, field: &ArrayField, gorkov: &Gorkov, r: [f64; 3]) -> [f64; 3] {
        match self.interpolate(field, gorkov, r, |c| &mut c.cell, put_force, tricubic_force) {
            Some(f) => f,
            None => gorkov.force(&field.derivs(r)),
        }
    }

    /// The field itself (p, ∇p, Hessian) at the array-frame point `r`, interpolated
    /// tricubically from the same lattice nodes as the force (each node keeps its field), or
    /// direct near a source. Used when another field adds to this one before the (quadratic)
    /// Gor'kov force is taken, e.g. a neighbouring board's.
    #[inline]
    pub fn derivs(&mut self, field: &ArrayField, gorkov: &Gorkov, r: [f64; 3]) -> FieldDerivs {
        match self.interpolate(
            field,
            gorkov,
            r,
            |c| &mut c.dcell,
            put_field,
            tricubic_field,
        ) {
            Some(v) => FieldDerivs::from_flat(&v),
            None => field.derivs(r),
        }
    }

    /// The tricubic interpolant at `r` of the node values `put` lays out, in the cell `slot`
    /// holds (entered, computing the nodes it lacks, when `r` is in another); None (counted as
    /// direct) near a source or far outside any sensible lattice (or NaN), where the caller
    /// evaluates directly.
    #[inline(always)]
    fn interpolate<const N: usize>(
        &mut self,
        field: &ArrayField,
        gorkov: &Gorkov,
        r: [f64; 3],
        slot: fn(&mut ForceCache) -> &mut Vec<Cell<N>>,
        put: fn(&mut CellValues<N>, usize, &Node),
        interp: fn(Isa, &CellValues<N>, [f64; 3]) -> [f64; N],
    ) -> Option<[f64; N]> {
        let s = [r[0] * self.inv_h, r[1] * self.inv_h, r[2] * self.inv_h];
        if !s.iter().all(|v| v.abs() < 1e9) {
            self.stats.direct += 1;
            return None;
        }
        let fl = s.map(floor_small);
        let idx = [fl[0] as i32, fl[1] as i32, fl[2] as i32];
        let cells = slot(self);
        let at = match cells.iter().position(|c| c.live && c.idx == idx) {
            Some(at) => at,
            None => {
                // The storage of a stale cell, else of the one entered longest ago.
                let mut v = match cells.iter().position(|c| !c.live) {
                    Some(at) => cells.swap_remove(at).v,
                    None if cells.len() >= RECENT_CELLS => cells.remove(0).v,
                    None => Box::new([[0.0; N]; 64]),
                };
                let direct = self.fill_nodes(field, gorkov, idx, |k, node| put(&mut v, k, node));
                let cells = slot(self);
                cells.push(Cell {
                    idx,
                    live: true,
                    direct,
                    v,
                });
                cells.len() - 1
            }
        };
        let isa = self.isa;
        let cell = &slot(self)[at];
        if cell.direct {
            self.stats.direct += 1;
            return None;
        }
        let out = interp(isa, &cell.v, [s[0] - fl[0], s[1] - fl[1], s[2] - fl[2]]);
        self.stats.interpolated += 1;
        Some(out)
    }

    /// True when the 4×4×4 stencil of cell `idx` comes within `min_distance` of a source.
    fn is_near(&self, field: &ArrayField, idx: [i32; 3]) -> bool {
        let h = self.config.spacing;
        let centre = [
            (idx[0] as f64 + 0.5) * h,
            (idx[1] as f64 + 0.5) * h,
            (idx[2] as f64 + 0.5) * h,
        ];
        // The stencil spans ±2h about the centre: half-diagonal 2√3·h.
        let reach = self.config.min_distance + 2.0 * 3f64.sqrt() * h;
        field.positions().iter().any(|p| {
            let d2 = (centre[0] - p[0]).powi(2)
                + (centre[1] - p[1]).powi(2)
                + (centre[2] - p[2]).powi(2);
            d2 < reach * reach
        })
    }

    /// Computes the 4×4×4 nodes around cell `idx` that the lattice lacks and hands each, with its
    /// index in the cell, to `put`. Returns true (computing nothing) when the cell is too near a
    /// transducer for the lattice, where the caller evaluates directly.
    fn fill_nodes(
        &mut self,
        field: &ArrayField,
        gorkov: &Gorkov,
        idx: [i32; 3],
        mut put: impl FnMut(usize, &Node),
    ) -> bool {
        self.stats.cells += 1;
        if self.is_near(field, idx) {
            return true;
        }
        if self.nodes.len() + 64 > self.config.max_nodes || self.n_sources != field.unit_terms_len()
        {
            self.clear();
            self.n_sources = field.unit_terms_len();
        }
        let h = self.config.spacing;
        let n = self.n_sources;
        let memo_cap = self.config.memo_bytes / std::mem::size_of::<f64>();
        let gen = self.gen;
        let ForceCache {
            nodes,
            units,
            stats,
            change,
            change_known,
            ..
        } = self;
        let change = change_known.then_some(&*change);
        for a in 0..4 {
            for b in 0..4 {
                for c in 0..4 {
                    let key = [idx[0] + a - 1, idx[1] + b - 1, idx[2] + c - 1];
                    let node = nodes.entry(key).or_insert(Node {
                        derivs: FieldDerivs::default(),
                        force: [0.0; 3],
                        gen: gen.wrapping_sub(1),
                        memo: NO_MEMO,
                        drift: f64::INFINITY,
                    });
                    if node.gen != gen {
                        let r = [key[0] as f64 * h, key[1] as f64 * h, key[2] as f64 * h];
                        let small = change.filter(|c| {
                            node.gen == gen.wrapping_sub(1) && node.drift + c.weight <= MAX_DRIFT
                        });
                        node.derivs = if node.memo != NO_MEMO {
                            stats.recombined += 1;
                            let m = node.memo as usize * n;
                            field.combine(&units[m..m + n])
                        } else if let Some(c) = small {
                            stats.updated += 1;
                            node.drift += c.weight;
                            node.derivs + c.derivs_f32(r)
                        } else if units.len() + n <= memo_cap {
                            stats.node_evals += 1;
                            let m = units.len();
                            node.memo = (m / n) as u32;
                            units.resize(m + n, 0.0);
                            field.unit_terms_into(r, &mut units[m..])
                        } else {
                            stats.node_evals += 1;
                            node.drift = 0.0;
                            field.derivs_f32(r)
                        };
                        node.force = gorkov.force(&node.derivs);
                        node.gen = gen;
                    }
                    put(((a * 4 + b) * 4 + c) as usize, node);
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every key of a 24³ block of the lattice about the origin hashes apart (the map never
    /// degenerates into a list), and the key's words are all read: a key hashed by its bytes is
    /// hashed as by its three words.
    #[test]
    fn lattice_keys_hash_apart_word_by_word() {
        use std::hash::{BuildHasher, Hash};
        let build = BuildHasherDefault::<NodeHasher>::default();
        let mut seen = std::collections::HashSet::new();
        for i in -12..12 {
            for j in -12..12 {
                for k in -12..12 {
                    assert!(seen.insert(build.hash_one([i, j, k])), "{i} {j} {k}");
                }
            }
        }
        let key = [3i32, -7, 1 << 20];
        let mut by_words = NodeHasher::default();
        key.len().hash(&mut by_words);
        key.iter().for_each(|&w| by_words.write_i32(w));
        assert_eq!(build.hash_one(key), by_words.finish());
    }

    /// A cell entered again is served from the kept ones as a cache filled afresh serves it,
    /// and after a new drive none of them is: to the bit.
    #[test]
    fn kept_cells_give_what_a_fresh_cache_gives_and_go_stale_with_the_drive() {
        use crate::{Acoustic, Activation, ArrayField, Board, Gorkov, Particle};
        let model = Acoustic::default();
        let board = Board::acoustobots_8x8();
        let drive = |phase: f64| -> Vec<Activation> {
            (0..board.len())
                .map(|t| Activation {
                    amplitude: 1.0,
                    phase: phase * t as f64,
                })
                .collect()
        };
        let mut field = ArrayField::new(&board, &model, &drive(0.3)).unwrap();
        let gorkov = Gorkov::new(&Particle::eps(0.001), &model).unwrap();
        let cfg = ForceCacheConfig::for_wavelength(model.wavelength());
        let h = cfg.spacing;
        // Cells 0..10 along x and back: every one entered twice, the second time kept.
        let points: Vec<[f64; 3]> = (0..10)
            .chain((0..10).rev())
            .map(|i| [(i as f64 + 0.3) * h, 0.4 * h, 0.02])
            .collect();
        let mut kept = ForceCache::new(cfg);
        for drive_phase in [0.3, 0.7] {
            field.set_activations(&drive(drive_phase)).unwrap();
            kept.invalidate();
            for &r in &points {
                let mut fresh = ForceCache::new(cfg);
                assert_eq!(
                    kept.force(&field, &gorkov, r),
                    fresh.force(&field, &gorkov, r)
                );
                assert_eq!(
                    kept.derivs(&field, &gorkov, r),
                    fresh.derivs(&field, &gorkov, r)
                );
            }
        }
        assert!(
            kept.stats().cells < 2 * 2 * points.len() as u64,
            "{:?}",
            kept.stats()
        );
    }

    /// A new drive that changes a few transducers brings the nodes of the drive before up to
    /// date by adding the change's field: within f32 rounding of a fresh cache's whole
    /// evaluations (p, ∇p and the Hessian; the same nodes, the same lattice), counted as
    /// `updated`. Whole again, to a fresh cache's bits: nodes a generation further back, a drive
    /// set by plain `invalidate`, changes adding up past the drive's own size, a change of more
    /// than half the board; nodes with kept unit terms are recombined, never updated.
    #[test]
    fn a_small_change_of_drive_is_added_to_the_nodes_and_a_large_one_is_not() {
        use crate::{Acoustic, Activation, ArrayField, Board, Gorkov, Particle};
        use std::f64::consts::{PI, TAU};
        let model = Acoustic::default();
        let board = Board::acoustobots_8x8();
        let gorkov = Gorkov::new(&Particle::eps(0.001), &model).unwrap();
        let cfg = ForceCacheConfig::for_wavelength(model.wavelength());
        let h = cfg.spacing;
        let points: Vec<[f64; 3]> = (0..6)
            .map(|i| [(i as f64 + 0.3) * h, -0.6 * h, 0.02 + 0.2 * h * i as f64])
            .collect();
        let mut acts: Vec<Activation> = (0..board.len())
            .map(|t| Activation::on(0.37 * t as f64))
            .collect();
        let mut field = ArrayField::new(&board, &model, &acts).unwrap();
        // Visits every point's cell, so that each of its nodes is of the current drive.
        let visit = |kept: &mut ForceCache, field: &ArrayField| -> Vec<FieldDerivs> {
            points
                .iter()
                .map(|&r| kept.derivs(field, &gorkov, r))
                .collect()
        };
        let fresh = |field: &ArrayField, cfg| visit(&mut ForceCache::new(cfg), field);
        // Transducers 0, 3, 6, … (mod 64): `n` of them, their phase by `dphi`; the cache told
        // of the change (`new_drive`), or only that the drive changed (`invalidate`).
        let mut change = |field: &mut ArrayField, kept: &mut ForceCache, n, dphi, told: bool| {
            let old = field.coefficients().to_vec();
            for i in 0..n {
                let t = 3 * i % acts.len();
                acts[t].phase += dphi;
            }
            field.set_activations(&acts).unwrap();
            if told {
                kept.new_drive(field, &old);
            } else {
                kept.invalidate();
            }
        };
        // The largest gap of p, ∇p and the Hessian, each against its largest size.
        let gap = |a: &[FieldDerivs], b: &[FieldDerivs]| -> f64 {
            let parts = |d: &FieldDerivs| {
                let mut v = vec![d.p];
                v.extend(d.grad);
                v.extend(d.hess.iter().flatten());
                v
            };
            let (pa, pb): (Vec<_>, Vec<_>) =
                (a.iter().map(parts).collect(), b.iter().map(parts).collect());
            let order = |k: std::ops::Range<usize>| {
                let size = pb
                    .iter()
                    .flat_map(|v| &v[k.clone()])
                    .map(|c| c.norm())
                    .fold(0.0, f64::max);
                let d = pa
                    .iter()
                    .zip(&pb)
                    .flat_map(|(x, y)| k.clone().map(|i| (x[i] - y[i]).norm()));
                d.fold(0.0, f64::max) / size
            };
            order(0..1).max(order(1..4)).max(order(4..13))
        };
        let mut kept = ForceCache::new(cfg);
        visit(&mut kept, &field);
        // One phase level (2π/128) on 12 transducers, three times: a few percent of the drive.
        for _ in 0..3 {
            change(&mut field, &mut kept, 12, TAU / 128.0, true);
            let before = kept.stats();
            let got = visit(&mut kept, &field);
            let s = kept.stats();
            assert_eq!(s.node_evals, before.node_evals, "{s:?}");
            assert!(s.updated > before.updated, "{s:?}");
            let e = gap(&got, &fresh(&field, cfg));
            println!("nodes with the change added: p, ∇p, Hessian within {e:.1e} of their largest");
            assert!(e < 2e-6, "{e:e}");
        }
        let whole = |kept: &mut ForceCache, field: &ArrayField| {
            let before = kept.stats();
            assert_eq!(visit(kept, field), fresh(field, cfg));
            assert_eq!(kept.stats().updated, before.updated);
        };
        // Two small changes, the nodes visited after the second only: a generation too far back.
        change(&mut field, &mut kept, 12, TAU / 128.0, true);
        change(&mut field, &mut kept, 12, TAU / 128.0, true);
        whole(&mut kept, &field);
        // A small change the cache is not told of.
        change(&mut field, &mut kept, 12, TAU / 128.0, false);
        whole(&mut kept, &field);
        // Half a turn on 21 transducers weighs 0.66 of the drive: added once, then whole again.
        change(&mut field, &mut kept, 21, PI, true);
        let before = kept.stats();
        visit(&mut kept, &field);
        assert!(kept.stats().updated > before.updated);
        change(&mut field, &mut kept, 21, PI, true);
        whole(&mut kept, &field);
        // 33 of 64 changed: more than half the board.
        change(&mut field, &mut kept, 33, 0.1, true);
        whole(&mut kept, &field);
        // Kept unit terms: recombined (the f64 evaluation's bits), never updated.
        let memo = ForceCacheConfig {
            memo_bytes: 1 << 24,
            ..cfg
        };
        let mut kept = ForceCache::new(memo);
        visit(&mut kept, &field);
        change(&mut field, &mut kept, 12, TAU / 128.0, true);
        assert_eq!(visit(&mut kept, &field), fresh(&field, memo));
        let s = kept.stats();
        assert!(s.updated == 0 && s.recombined > 0, "{s:?}");
    }

    /// The cast floor equals the library's, at integers, just beside them and on both sides of 0.
    #[test]
    fn floor_small_is_floor() {
        let mut x = -3.0;
        while x < 3.0 {
            for v in [x, x + 1e-12, x - 1e-12, -x, 1e9 - 0.5, -1e9 + 0.5] {
                assert_eq!(floor_small(v), v.floor(), "{v}");
            }
            x += 0.125;
        }
        assert_eq!(floor_small(0.49999999999999994), 0.0);
        assert_eq!(floor_small(-0.49999999999999994), -1.0);
    }

    /// Every instruction set interpolates to the same bits, and the interpolant reproduces a
    /// cubic exactly (the weights are Lagrange's on the nodes −1, 0, 1, 2).
    #[test]
    fn tricubic_is_exact_for_cubics_and_the_same_on_every_instruction_set() {
        let cubic = |x: f64, y: f64, z: f64, m: usize| {
            let m = m as f64;
            0.3 * m + x * x * x - 2.0 * x * y * z + m * y * y * z - 0.7 * z * z * z + x * y
        };
        let mut field = Box::new([[0.0; FLAT]; 64]);
        let mut force = Box::new([[0.0; 3]; 64]);
        let mut nodewise = Box::new([[0.0; 3]; 64]);
        for a in 0..4 {
            for b in 0..4 {
                for c in 0..4 {
                    let (x, y, z) = ((a - 1) as f64, (b - 1) as f64, (c - 1) as f64);
                    let k = ((a * 4 + b) * 4 + c) as usize;
                    field[k] = std::array::from_fn(|m| cubic(x, y, z, m));
                    nodewise[k] = std::array::from_fn(|m| cubic(x, y, z, m));
                    for m in 0..3 {
                        force.as_flattened_mut()[force_slot(k, m)] = cubic(x, y, z, m);
                    }
                }
            }
        }
        for i in 0..50 {
            let f = [
                0.02 * i as f64,
                0.5 - 0.01 * i as f64,
                (i as f64 * 0.37) % 1.0,
            ];
            let got = tricubic_field(Isa::current(), &field, f);
            assert_eq!(got, tricubic_field(Isa::portable(), &field, f));
            let g3 = tricubic_force(Isa::current(), &force, f);
            assert_eq!(g3, tricubic_force(Isa::portable(), &force, f));
            for (m, v) in got.iter().enumerate() {
                let want = cubic(f[0], f[1], f[2], m);
                assert!(
                    (v - want).abs() < 1e-13,
                    "component {m} at {f:?}: {v} against {want}"
                );
            }
            assert_eq!(g3[..], got[..3]);
            // Laid out by component, the same sums as node by node.
            assert_eq!(g3, tricubic::<3>(&nodewise, f));
        }
    }
}
