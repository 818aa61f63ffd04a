//! A* over the 8-connected free cells of an occupancy grid, clearance-aware.
//!
//! Graph: one node per admissible cell ([`Footprint::admits`]; the start and goal cells are
//! admitted whenever they are free). Moves go to the 8 neighbours; a diagonal move is allowed only
//! when both cells it passes between (the two orthogonal neighbours) are admissible too, so a path
//! never cuts the corner of a blocked (or too-narrow) cell.
//!
//! Cost of a move from cell a to cell b: its length ℓ (cell size, or √2 × cell size on a diagonal)
//! times `1 + (κ(a) + κ(b)) / 2`, where κ is the coast penalty of [`CostModel`]. The heuristic is
//! the octile distance to the goal, which never overestimates (every multiplier is ≥ 1), so the
//! path returned has the least cost.
//!
//! Ties: the open list pops the lowest f = g + h, then the highest g (the deeper node), then the
//! lowest row-major cell index; neighbours are generated in a fixed order. The result is the
//! same on every run and platform.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::{Endpoint, Footprint, PlanError};
use crate::mapper::{Cell, OccupancyGrid};

/// The soft cost that prefers cells far from the coast.
///
/// The penalty of a cell with clearance d (m) is κ(d) = w · clamp((d₀ − d) / d₀, 0, 1): zero for a
/// cell at least d₀ from the coast, rising linearly to w for a cell touching it. A move costs its
/// length times 1 + the mean penalty of its two cells, so with w = 1 a metre driven along the coast
/// costs up to two metres of planning cost. w = 0 gives plain shortest paths.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CostModel {
    /// w: the penalty at the coast, in multiples of the distance driven.
    pub coast_weight: f64,
    /// d₀ (m): from this clearance on, a cell carries no penalty.
    pub coast_distance: f64,
}

impl Default for CostModel {
    fn default() -> Self {
        Self {
            coast_weight: 1.0,
            coast_distance: 0.3,
        }
    }
}

impl CostModel {
    /// No coast penalty: plain shortest paths.
    pub fn shortest() -> Self {
        Self {
            coast_weight: 0.0,
            ..Self::default()
        }
    }

    /// κ(d) for a cell of clearance `clearance`.
    pub fn penalty(&self, clearance: f64) -> f64 {
        if self.coast_weight <= 0.0 || self.coast_distance <= 0.0 {
            return 0.0;
        }
        self.coast_weight
            * ((self.coast_distance - clearance) / self.coast_distance).clamp(0.0, 1.0)
    }

    /// The cost of the move between neighbouring cells `a` and `b`.
    pub fn step_cost(&self, grid: &OccupancyGrid, a: Cell, b: Cell) -> f64 {
        let diagonal = a.0 != b.0 && a.1 != b.1;
        let len = grid.cell_size()
            * if diagonal {
                std::f64::consts::SQRT_2
            } else {
                1.0
            };
        let k = 0.5 * (self.penalty(grid.clearance(a)) + self.penalty(grid.clearance(b)));
        len * (1.0 + k)
    }
}

/// The octile distance between two cells in cell units: max(|Δc|, |Δr|) + (√2 − 1) min(|Δc|, |Δr|),
/// the length of the shortest 8-connected path on an open grid.
pub fn octile_distance(a: Cell, b: Cell) -> f64 {
    let dc = a.0.abs_diff(b.0) as f64;
    let dr = a.1.abs_diff(b.1) as f64;
    dc.max(dr) + (std::f64::consts::SQRT_2 - 1.0) * dc.min(dr)
}

/// Neighbour offsets, in the fixed order used everywhere: E, W, N, S, NE, NW, SE, SW.
const MOVES: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];

/// The moves out of `cell` allowed by `admit` (8-connected, no corner cutting), in [`MOVES`] order.
fn neighbours(cell: Cell, admit: &impl Fn(i64, i64) -> bool) -> Vec<Cell> {
    let (c, r) = (cell.0 as i64, cell.1 as i64);
    MOVES
        .iter()
        .filter(|&&(dc, dr)| {
            admit(c + dc, r + dr) && (dc == 0 || dr == 0 || (admit(c + dc, r) && admit(c, r + dr)))
        })
        .map(|&(dc, dr)| ((c + dc) as usize, (r + dr) as usize))
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    index: usize,
}

impl Eq for Open {}

impl Ord for Open {
    /// "Greater" pops first from the max-heap: lowest f, then highest g, then lowest index.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.total_cmp(&other.g))
            .then(other.index.cmp(&self.index))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The least-cost cell path from `start` to `goal` (both included) for a robot of footprint
/// `footprint` under `cost` (see the module documentation for the graph, costs and ties).
///
/// The start and goal cells must be free; they are admitted even where the footprint's clearance
/// rule would refuse them. Errors: [`PlanError::Blocked`] for a blocked (or off-grid) start or
/// goal, [`PlanError::Disconnected`] when no land path joins them at all, and
/// [`PlanError::TooNarrow`] when land joins them but not for this footprint.
pub fn astar(
    grid: &OccupancyGrid,
    footprint: &Footprint,
    cost: &CostModel,
    start: Cell,
    goal: Cell,
) -> Result<Vec<Cell>, PlanError> {
    for (which, cell) in [(Endpoint::Start, start), (Endpoint::Goal, goal)] {
        if !grid.is_free(cell) {
            return Err(PlanError::Blocked {
                which,
                point: grid.cell_center(cell),
                cell,
            });
        }
    }
    let admit = |c: i64, r: i64| {
        grid.contains(c, r) && {
            let cell = (c as usize, r as usize);
            cell == start || cell == goal || footprint.admits(grid, cell)
        }
    };
    let n = grid.cols() * grid.rows();
    let h = |cell: Cell| octile_distance(cell, goal) * grid.cell_size();
    let mut g_best = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    let si = grid.index(start);
    g_best[si] = 0.0;
    open.push(Open {
        f: h(start),
        g: 0.0,
        index: si,
    });
    let cell_of = |index: usize| (index % grid.cols(), index / grid.cols());
    while let Some(Open { g, index, .. }) = open.pop() {
        if closed[index] {
            continue;
        }
        closed[index] = true;
        let cell = cell_of(index);
        if cell == goal {
            let mut path = vec![cell];
            let mut i = index;
            while parent[i] != usize::MAX {
                i = parent[i];
                path.push(cell_of(i));
            }
            path.reverse();
            return Ok(path);
        }
        for next in neighbours(cell, &admit) {
            let ni = grid.index(next);
            if closed[ni] {
                continue;
            }
            let ng = g + cost.step_cost(grid, cell, next);
            if ng < g_best[ni] {
                g_best[ni] = ng;
                parent[ni] = index;
                open.push(Open {
                    f: ng + h(next),
                    g: ng,
                    index: ni,
                });
            }
        }
    }
    let land = Footprint::new(0.0).expect("zero radius is valid");
    if reachable_cells(grid, &land, start)[grid.index(goal)] {
        Err(PlanError::TooNarrow {
            start,
            goal,
            radius: footprint.radius(),
        })
    } else {
        Err(PlanError::Disconnected { start, goal })
    }
}

/// The cells reachable from `start` under the same move rule as [`astar`] (8-connected, no corner
/// cutting, admissible cells; the start cell counts when free), as a row-major mask.
pub fn reachable_cells(grid: &OccupancyGrid, footprint: &Footprint, start: Cell) -> Vec<bool> {
    let n = grid.cols() * grid.rows();
    let mut seen = vec![false; n];
    if !grid.is_free(start) {
        return seen;
    }
    let admit = |c: i64, r: i64| {
        grid.contains(c, r) && {
            let cell = (c as usize, r as usize);
            cell == start || footprint.admits(grid, cell)
        }
    };
    let mut stack = vec![start];
    seen[grid.index(start)] = true;
    while let Some(cell) = stack.pop() {
        for next in neighbours(cell, &admit) {
            let ni = grid.index(next);
            if !seen[ni] {
                seen[ni] = true;
                stack.push(next);
            }
        }
    }
    seen
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testutil::open;
    use proptest::prelude::*;

    fn cell_path_length(grid: &OccupancyGrid, path: &[Cell]) -> f64 {
        path.windows(2)
            .map(|w| CostModel::shortest().step_cost(grid, w[0], w[1]))
            .sum()
    }

    fn assert_valid_moves(grid: &OccupancyGrid, fp: &Footprint, path: &[Cell]) {
        let (s, g) = (path[0], *path.last().unwrap());
        let ok = |c: i64, r: i64| {
            grid.contains(c, r) && {
                let cell = (c as usize, r as usize);
                cell == s || cell == g || fp.admits(grid, cell)
            }
        };
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (dc, dr) = (b.0 as i64 - a.0 as i64, b.1 as i64 - a.1 as i64);
            assert!(
                dc.abs() <= 1 && dr.abs() <= 1 && (dc, dr) != (0, 0),
                "{a:?}→{b:?}"
            );
            assert!(ok(b.0 as i64, b.1 as i64), "{b:?} inadmissible");
            if dc != 0 && dr != 0 {
                assert!(ok(a.0 as i64 + dc, a.1 as i64), "corner cut at {a:?}→{b:?}");
                assert!(ok(a.0 as i64, a.1 as i64 + dr), "corner cut at {a:?}→{b:?}");
            }
        }
    }

    /// Plain Dijkstra over the same graph, as an independent reference for the optimal cost.
    fn dijkstra_cost(
        grid: &OccupancyGrid,
        fp: &Footprint,
        cost: &CostModel,
        s: Cell,
        g: Cell,
    ) -> Option<f64> {
        let n = grid.cols() * grid.rows();
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[grid.index(s)] = 0.0;
        let ok = |c: i64, r: i64| {
            grid.contains(c, r) && {
                let cell = (c as usize, r as usize);
                cell == s || cell == g || fp.admits(grid, cell)
            }
        };
        loop {
            let (i, d) = (0..n)
                .filter(|&i| !done[i] && dist[i].is_finite())
                .map(|i| (i, dist[i]))
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            let cell = (i % grid.cols(), i / grid.cols());
            if cell == g {
                return Some(d);
            }
            done[i] = true;
            for (dc, dr) in MOVES {
                let (c, r) = (cell.0 as i64 + dc, cell.1 as i64 + dr);
                if !ok(c, r)
                    || (dc != 0 && dr != 0 && !(ok(c, cell.1 as i64) && ok(cell.0 as i64, r)))
                {
                    continue;
                }
                let next = (c as usize, r as usize);
                let ni = grid.index(next);
                dist[ni] = dist[ni].min(d + cost.step_cost(grid, cell, next));
            }
        }
    }

    #[test]
    fn open_grid_path_has_the_octile_length() {
        let g = open(20, 15, 0.1);
        let fp = Footprint::new(0.0).unwrap();
        for (s, t) in [
            ((0, 0), (19, 14)),
            ((3, 2), (17, 5)),
            ((5, 14), (5, 0)),
            ((2, 2), (2, 2)),
        ] {
            let path = astar(&g, &fp, &CostModel::shortest(), s, t).unwrap();
            assert_eq!((path[0], *path.last().unwrap()), (s, t));
            let expect = octile_distance(s, t) * 0.1;
            assert!(
                (cell_path_length(&g, &path) - expect).abs() < 1e-9,
                "{s:?}→{t:?}: {} vs {expect}",
                cell_path_length(&g, &path)
            );
            assert_valid_moves(&g, &fp, &path);
        }
    }

    /// A wall across a 21 × 11 grid of 0.1 m cells at column 10 with a gap of `gap` cells
    /// centred on row 5.
    fn wall_with_gap(gap: usize) -> OccupancyGrid {
        let lo = 5 - (gap as i64 - 1) / 2;
        let hi = lo + gap as i64 - 1;
        OccupancyGrid::from_fn(21, 11, 0.1, |c, r| {
            c != 10 || (r as i64 >= lo && r as i64 <= hi)
        })
    }

    #[test]
    fn one_cell_gap_passes_only_a_footprint_that_fits() {
        let g = wall_with_gap(1);
        // The gap cell's centre is 0.05 m from the wall on either side.
        assert!((g.clearance((10, 5)) - 0.05).abs() < 1e-12);
        let (s, t) = ((3, 5), (17, 5));
        let fits = Footprint::new(0.04).unwrap();
        let path = astar(&g, &fits, &CostModel::default(), s, t).unwrap();
        assert!(path.contains(&(10, 5)));
        assert_valid_moves(&g, &fits, &path);
        assert!(path.iter().all(|&c| g.clearance(c) >= 0.04));

        let wide = Footprint::new(0.10).unwrap();
        assert_eq!(
            astar(&g, &wide, &CostModel::default(), s, t),
            Err(PlanError::TooNarrow {
                start: s,
                goal: t,
                radius: 0.10
            })
        );
        // A 3-cell gap: its middle cell has clearance 0.15 m, enough for 0.10 m.
        let g3 = wall_with_gap(3);
        let path = astar(&g3, &wide, &CostModel::default(), s, t).unwrap();
        assert!(path.contains(&(10, 5)));
        assert!(path.iter().all(|&c| g3.clearance(c) >= 0.10 - 1e-9));
        assert_valid_moves(&g3, &wide, &path);
    }

    #[test]
    fn errors_say_why() {
        let g = OccupancyGrid::from_text(
            "\
.....#....
.....#....
.....#....
",
            1.0,
        );
        let fp = Footprint::new(0.0).unwrap();
        let c = CostModel::default();
        assert!(matches!(
            astar(&g, &fp, &c, (5, 0), (0, 0)),
            Err(PlanError::Blocked {
                which: Endpoint::Start,
                cell: (5, 0),
                ..
            })
        ));
        assert!(matches!(
            astar(&g, &fp, &c, (0, 0), (5, 2)),
            Err(PlanError::Blocked {
                which: Endpoint::Goal,
                ..
            })
        ));
        assert_eq!(
            astar(&g, &fp, &c, (0, 0), (9, 0)),
            Err(PlanError::Disconnected {
                start: (0, 0),
                goal: (9, 0)
            })
        );
    }

    #[test]
    fn no_corner_cutting_between_diagonal_blocks() {
        // Two blocked cells touching at a corner: the diagonal through that corner is closed.
        // Cells (0,0) and (1,1) are blocked; the diagonal (0,1) → (1,0) passes between them.
        let g = OccupancyGrid::from_text("...\n.#.\n#..\n", 1.0);
        let fp = Footprint::new(0.0).unwrap();
        let path = astar(&g, &fp, &CostModel::shortest(), (0, 1), (1, 0));
        // The only ways round go through the top row and down the right side.
        let path = path.unwrap();
        assert_valid_moves(&g, &fp, &path);
        assert!(path.len() > 2);
    }

    #[test]
    fn coast_cost_keeps_the_path_off_the_coast() {
        // Open 30 × 9 field with 0.1 m cells; start and goal one cell off the southern edge.
        let g = open(30, 9, 0.1);
        let fp = Footprint::new(0.0).unwrap();
        let plain = astar(&g, &fp, &CostModel::shortest(), (1, 1), (28, 1)).unwrap();
        let soft = astar(&g, &fp, &CostModel::default(), (1, 1), (28, 1)).unwrap();
        let mean_clear =
            |p: &[Cell]| p.iter().map(|&c| g.clearance(c)).sum::<f64>() / p.len() as f64;
        assert!(mean_clear(&soft) > mean_clear(&plain) + 0.05);
        assert!(cell_path_length(&g, &soft) >= cell_path_length(&g, &plain));
    }

    #[test]
    fn deterministic() {
        let g = open(25, 25, 0.1);
        let fp = Footprint::new(0.0).unwrap();
        let a = astar(&g, &fp, &CostModel::default(), (0, 0), (24, 13)).unwrap();
        for _ in 0..3 {
            assert_eq!(
                astar(&g, &fp, &CostModel::default(), (0, 0), (24, 13)).unwrap(),
                a
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn astar_cost_matches_dijkstra(
            cells in proptest::collection::vec(proptest::bool::weighted(0.72), 14 * 12),
            s in (0usize..14, 0usize..12),
            t in (0usize..14, 0usize..12),
            radius in prop_oneof![Just(0.0), Just(0.1), Just(0.14)],
            weight in prop_oneof![Just(0.0), Just(1.0), Just(3.0)],
        ) {
            let g = OccupancyGrid::from_fn(14, 12, 0.1, |c, r| cells[r * 14 + c] || (c, r) == s || (c, r) == t);
            let fp = Footprint::new(radius).unwrap();
            let cost = CostModel { coast_weight: weight, coast_distance: 0.3 };
            let reference = dijkstra_cost(&g, &fp, &cost, s, t);
            match astar(&g, &fp, &cost, s, t) {
                Ok(path) => {
                    assert_valid_moves(&g, &fp, &path);
                    let c: f64 = path.windows(2).map(|w| cost.step_cost(&g, w[0], w[1])).sum();
                    let r = reference.expect("dijkstra finds a path too");
                    prop_assert!((c - r).abs() < 1e-9, "A* {c} vs Dijkstra {r}");
                }
                Err(PlanError::TooNarrow { .. } | PlanError::Disconnected { .. }) => {
                    prop_assert!(reference.is_none());
                }
                Err(e) => prop_assert!(false, "unexpected {e}"),
            }
        }
    }
}
