//! Occupancy grid over the floor. Floor frame: x east, y north, metres, origin at the
//! south-west corner. Cell (c, r): column c along x, row r along y (row 0 is the southern edge).

/// A grid cell as (column, row).
pub type Cell = (usize, usize);

#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    cols: usize,
    rows: usize,
    cell: f64,
    free: Vec<bool>,
    /// Distance (m) from each cell centre to the nearest blocked cell or the floor's edge.
    clearance: Vec<f64>,
}

impl OccupancyGrid {
    /// Builds a grid of `cols × rows` cells of side `cell` metres; `is_free(c, r)` says which are free.
    pub fn from_fn(
        cols: usize,
        rows: usize,
        cell: f64,
        is_free: impl Fn(usize, usize) -> bool,
    ) -> Self {
        assert!(
            cols > 0 && rows > 0 && cell > 0.0,
            "grid must have cells of positive size"
        );
        let free: Vec<bool> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .map(|(c, r)| is_free(c, r))
            .collect();
        let mut g = Self {
            cols,
            rows,
            cell,
            free,
            clearance: Vec::new(),
        };
        g.clearance = g.compute_clearance();
        g
    }

    /// Parses a text map, one row a line, `#` blocked and anything else free. The first line is
    /// the northern row (as printed), so line i is row `rows - 1 - i`.
    pub fn from_text(text: &str, cell: f64) -> Self {
        let lines: Vec<&str> = text.lines().filter(|l| !l.is_empty()).collect();
        let rows = lines.len();
        let cols = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let blocked: Vec<Vec<bool>> = lines
            .iter()
            .map(|l| l.chars().map(|ch| ch == '#').collect())
            .collect();
        Self::from_fn(cols, rows, cell, |c, r| {
            !blocked[rows - 1 - r].get(c).copied().unwrap_or(true)
        })
    }

    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Cell side in metres.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }
    /// Floor extent (width along x, height along y) in metres.
    pub fn extent(&self) -> [f64; 2] {
        [self.cols as f64 * self.cell, self.rows as f64 * self.cell]
    }
    pub fn index(&self, (c, r): Cell) -> usize {
        r * self.cols + c
    }
    pub fn contains(&self, c: i64, r: i64) -> bool {
        c >= 0 && r >= 0 && (c as usize) < self.cols && (r as usize) < self.rows
    }
    pub fn is_free(&self, cell: Cell) -> bool {
        cell.0 < self.cols && cell.1 < self.rows && self.free[self.index(cell)]
    }
    /// Free test for signed coordinates: anything off the grid is blocked.
    pub fn is_free_i(&self, c: i64, r: i64) -> bool {
        self.contains(c, r) && self.free[self.index((c as usize, r as usize))]
    }
    /// The cell holding floor point `p`, or None off the floor.
    pub fn cell_at(&self, p: [f64; 2]) -> Option<Cell> {
        if !(p[0].is_finite() && p[1].is_finite()) || p[0] < 0.0 || p[1] < 0.0 {
            return None;
        }
        let (c, r) = ((p[0] / self.cell) as usize, (p[1] / self.cell) as usize);
        (c < self.cols && r < self.rows).then_some((c, r))
    }
    pub fn cell_center(&self, (c, r): Cell) -> [f64; 2] {
        [(c as f64 + 0.5) * self.cell, (r as f64 + 0.5) * self.cell]
    }
    /// Distance from the cell centre to the nearest blocked cell or the floor's edge (m).
    pub fn clearance(&self, cell: Cell) -> f64 {
        if cell.0 < self.cols && cell.1 < self.rows {
            self.clearance[self.index(cell)]
        } else {
            0.0
        }
    }
    /// Free cells, row-major from the south-west.
    pub fn free_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.rows)
            .flat_map(move |r| (0..self.cols).map(move |c| (c, r)))
            .filter(move |&cell| self.is_free(cell))
    }
    /// The free cell nearest (by centre distance) to `p` among those with at least `min_clearance`;
    /// ties go to the lowest row-major index, so the answer is deterministic.
    pub fn nearest_free(&self, p: [f64; 2], min_clearance: f64) -> Option<Cell> {
        self.free_cells()
            .filter(|&cell| self.clearance(cell) >= min_clearance)
            .map(|cell| {
                let q = self.cell_center(cell);
                (cell, (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(cell, _)| cell)
    }
    /// Blocked cells, row-major.
    pub fn blocked_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.rows)
            .flat_map(move |r| (0..self.cols).map(move |c| (c, r)))
            .filter(move |&cell| !self.is_free(cell))
    }

    /// Distance from floor point `p` to the nearest blocked cell or the floor's edge (m): the
    /// room a body centred at `p` has before it touches the coast.
    ///
    /// The grid is its own spatial index: cells are searched in square rings around `p`'s, and
    /// the search stops once a ring lies farther than the nearest found (a ring k cells out is
    /// at least (k − 1) cells away), so the cost grows with the clearance, not the coastline.
    pub fn clearance_at(&self, p: [f64; 2]) -> f64 {
        let [w, h] = self.extent();
        let edge = p[0].min(w - p[0]).min(p[1]).min(h - p[1]);
        if !(edge > 0.0) {
            return edge;
        }
        let (pc, pr) = ((p[0] / self.cell) as i64, (p[1] / self.cell) as i64);
        let mut best = edge;
        let rings = self.cols.max(self.rows) as i64;
        for k in 0..=rings {
            if (k - 1) as f64 * self.cell >= best {
                break;
            }
            for (c, r) in ring(pc, pr, k) {
                let inside =
                    (0..self.cols as i64).contains(&c) && (0..self.rows as i64).contains(&r);
                if inside && !self.is_free((c as usize, r as usize)) {
                    best = best.min(self.box_distance(p, (c as usize, r as usize)));
                }
            }
        }
        best
    }

    /// Distance from `p` to cell `(c, r)`'s square (0 inside it).
    fn box_distance(&self, p: [f64; 2], (c, r): Cell) -> f64 {
        let (x0, y0) = (c as f64 * self.cell, r as f64 * self.cell);
        let dx = (x0 - p[0]).max(0.0).max(p[0] - (x0 + self.cell));
        let dy = (y0 - p[1]).max(0.0).max(p[1] - (y0 + self.cell));
        dx.hypot(dy)
    }

    fn compute_clearance(&self) -> Vec<f64> {
        // Exact point-to-box distances; the grid is small (1200 cells), so brute force is fine.
        (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (c, r)))
            .map(|cell| {
                if self.is_free(cell) {
                    self.clearance_at(self.cell_center(cell))
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The cells at Chebyshev distance `k` from `(c, r)` (the cell itself for k = 0).
fn ring(c: i64, r: i64, k: i64) -> impl Iterator<Item = (i64, i64)> {
    let side = (-k..=k).flat_map(move |d| [(c + d, r - k), (c + d, r + k)]);
    let ends = (1 - k..k).flat_map(move |d| [(c - k, r + d), (c + k, r + d)]);
    side.chain(ends)
        .filter(move |_| k > 0)
        .chain((k == 0).then_some((c, r)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ring search against the brute force it replaced (every blocked cell), at points on
    /// a fine lattice over a grid with a coast, islands and the floor's edges.
    #[test]
    fn clearance_by_rings_equals_the_brute_force_everywhere() {
        let g = OccupancyGrid::from_text(
            "##########\n#........#\n#..##....#\n#..##..#.#\n#........#\n#.....####\n#.........\n..........\n",
            0.1,
        );
        let brute = |p: [f64; 2]| {
            let [w, h] = g.extent();
            let edge = p[0].min(w - p[0]).min(p[1]).min(h - p[1]);
            g.blocked_cells()
                .fold(edge, |best, cell| best.min(g.box_distance(p, cell)))
        };
        for i in 0..=200 {
            for j in 0..=160 {
                let p = [f64::from(i) * 0.005, f64::from(j) * 0.005];
                assert_eq!(g.clearance_at(p), brute(p), "at {p:?}");
            }
        }
        let k: Vec<_> = ring(5, 5, 2).collect();
        assert_eq!(k.len(), 16);
        assert_eq!(ring(5, 5, 0).collect::<Vec<_>>(), vec![(5, 5)]);
    }

    #[test]
    fn text_rows_run_north_to_south() {
        let g = OccupancyGrid::from_text("#..\n...\n", 0.1);
        assert_eq!((g.cols(), g.rows()), (3, 2));
        assert!(!g.is_free((0, 1)), "first line is the northern row");
        assert!(g.is_free((0, 0)));
        assert_eq!(g.cell_at([0.05, 0.15]), Some((0, 1)));
        assert_eq!(g.cell_at([0.31, 0.0]), None);
    }

    #[test]
    fn clearance_is_distance_to_nearest_blocked_box_or_edge() {
        // 7×7 open grid with one blocked cell in the middle.
        let g = OccupancyGrid::from_fn(7, 7, 1.0, |c, r| (c, r) != (3, 3));
        // Edge distance of a corner cell centre.
        assert!((g.clearance((0, 0)) - 0.5).abs() < 1e-12);
        // Two cells right of the block: centre at x=5.5, block spans 3..4 → 1.5, edge 1.5.
        assert!((g.clearance((5, 3)) - 1.5).abs() < 1e-12);
        // Diagonal neighbour: centre (4.5, 4.5) to corner (4, 4).
        assert!((g.clearance((4, 4)) - 0.5f64.hypot(0.5)).abs() < 1e-12);
        assert_eq!(g.clearance((3, 3)), 0.0);
    }

    #[test]
    fn nearest_free_respects_clearance() {
        let g = OccupancyGrid::from_fn(9, 9, 1.0, |c, r| c > 0 || r > 0);
        assert_eq!(g.nearest_free([0.5, 0.5], 0.0), Some((1, 0)));
        let cell = g.nearest_free([0.5, 0.5], 1.5).unwrap();
        assert!(g.clearance(cell) >= 1.5);
    }
}
