//! Field layers φ (population, noise, traffic…) and the coverage map Ψ.
//!
//! A [`FieldLayer`] holds one value per cell, `cols × rows`, row-major from the south-west exactly
//! like [`OccupancyGrid::index`]. The value of a cell sits at the cell's centre; between centres
//! the layer is the bilinear interpolation of the four surrounding values, and beyond the outer
//! centres (the half-cell rim of the floor) it is clamped to the edge values.

use std::path::Path;

use super::grid::{Cell, OccupancyGrid};
use super::{City, MapError};

/// Default width of the population kernel on the floor, metres (1.5 cells; ≈ 48 km of ground on
/// the UK map).
pub const DEFAULT_POPULATION_SIGMA: f64 = 0.15;

/// Largest layer CSV read (bytes): 40 rows of 30 numbers take a few kB.
pub const MAX_LAYER_BYTES: u64 = 1 << 20;

/// Largest magnitude of a layer value: any data a layer shows (people, dB, vehicles) fits,
/// and the span of two of them is still finite.
pub const MAX_LAYER_VALUE: f64 = 1e100;

/// A scalar layer over the grid's cells.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldLayer {
    name: String,
    cols: usize,
    rows: usize,
    cell: f64,
    values: Vec<f64>,
}

impl FieldLayer {
    /// A layer from row-major values (south-west first). Errors on a wrong length or a value
    /// that is not finite.
    pub fn new(
        name: impl Into<String>,
        cols: usize,
        rows: usize,
        cell: f64,
        values: Vec<f64>,
    ) -> Result<Self, MapError> {
        let name = name.into();
        if cols == 0 || rows == 0 || !(cell.is_finite() && cell > 0.0) {
            return Err(MapError::Layer {
                layer: name,
                message: format!("a layer needs cells: got {cols} × {rows} of side {cell} m"),
            });
        }
        if values.len() != cols * rows {
            return Err(MapError::Layer {
                layer: name,
                message: format!(
                    "expected {cols} × {rows} = {} values, got {}",
                    cols * rows,
                    values.len()
                ),
            });
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(MapError::Layer {
                layer: name,
                message: format!(
                    "value {} at cell ({}, {}) is not finite",
                    values[i],
                    i % cols,
                    i / cols
                ),
            });
        }
        Ok(Self {
            name,
            cols,
            rows,
            cell,
            values,
        })
    }

    /// A layer with the shape of `grid` whose cell (c, r) holds `f(c, r)`.
    ///
    /// Panics if `f` returns a value that is not finite.
    pub fn from_fn(
        name: impl Into<String>,
        grid: &OccupancyGrid,
        f: impl Fn(usize, usize) -> f64,
    ) -> Self {
        let (cols, rows) = (grid.cols(), grid.rows());
        let values = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .map(|(c, r)| f(c, r))
            .collect();
        Self::new(name, cols, rows, grid.cell_size(), values).expect("finite layer values")
    }

    /// The population layer φ: the sum over cities of a Gaussian kernel scaled by population,
    /// `Σ_i P_i · exp(−d_i² / (2σ²))`, with `d_i` the floor distance (m) from the cell centre to
    /// city i's floor position (after any move off the sea) and `sigma` in floor metres
    /// (default [`DEFAULT_POPULATION_SIGMA`]). Sea (blocked) cells get 0: nobody lives there.
    /// Then the layer is divided by its maximum so that φ ∈ [0, 1] with 1 at the densest land
    /// cell (all zeros if there are no cities).
    pub fn population(cities: &[City], grid: &OccupancyGrid, sigma: f64) -> Self {
        assert!(sigma > 0.0, "population kernel width must be positive");
        let raw = Self::from_fn("population", grid, |c, r| {
            if !grid.is_free((c, r)) {
                return 0.0;
            }
            let p = grid.cell_center((c, r));
            cities
                .iter()
                .map(|city| {
                    let d2 = (p[0] - city.pos[0]).powi(2) + (p[1] - city.pos[1]).powi(2);
                    city.population as f64 * (-d2 / (2.0 * sigma * sigma)).exp()
                })
                .sum()
        });
        let max = raw.values.iter().cloned().fold(0.0, f64::max);
        let mut out = raw;
        if max > 0.0 {
            out.values.iter_mut().for_each(|v| *v /= max);
        }
        out
    }

    /// Loads a layer named `name` from a CSV grid file with the shape of `grid`; see
    /// [`FieldLayer::from_csv_str`] for the format.
    pub fn from_csv(
        name: impl Into<String>,
        path: impl AsRef<Path>,
        grid: &OccupancyGrid,
    ) -> Result<Self, MapError> {
        let path = path.as_ref();
        let text = userfile::read_text(path, MAX_LAYER_BYTES).map_err(|source| MapError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_csv_str(name, &text, &path.display().to_string(), grid)
    }

    /// Parses a CSV grid: one line per row of cells, **the first line the northern row** (as the
    /// map is printed; the last line is row 0), `cols` comma-separated finite numbers a line.
    /// Blank lines and lines starting with `#` are skipped. `file` names the source in errors,
    /// which give its line and column (both 1-based) and what was expected.
    pub fn from_csv_str(
        name: impl Into<String>,
        text: &str,
        file: &str,
        grid: &OccupancyGrid,
    ) -> Result<Self, MapError> {
        let (cols, rows) = (grid.cols(), grid.rows());
        let err = |line: usize, column: Option<usize>, message: String| MapError::LayerCsv {
            file: file.to_string(),
            line,
            column,
            message,
        };
        let mut lines_read: Vec<(usize, Vec<f64>)> = Vec::with_capacity(rows);
        let mut last_line = 0;
        for (i, line) in text.lines().enumerate() {
            let lineno = i + 1;
            last_line = lineno;
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            if lines_read.len() == rows {
                return Err(err(
                    lineno,
                    None,
                    format!("expected {rows} rows of values, found more"),
                ));
            }
            let fields: Vec<&str> = t.split(',').map(str::trim).collect();
            if fields.len() != cols {
                return Err(err(
                    lineno,
                    None,
                    format!("expected {cols} values on the line, found {}", fields.len()),
                ));
            }
            let mut row = Vec::with_capacity(cols);
            for (j, f) in fields.iter().enumerate() {
                let v: f64 = f.parse().map_err(|_| {
                    err(
                        lineno,
                        Some(j + 1),
                        format!("expected a number, found `{f}`"),
                    )
                })?;
                // φ is normalised by the layer's span, which must itself be finite.
                if !(v.is_finite() && v.abs() <= MAX_LAYER_VALUE) {
                    return Err(err(
                        lineno,
                        Some(j + 1),
                        format!("expected a number within ±{MAX_LAYER_VALUE:e}, found `{f}`"),
                    ));
                }
                row.push(v);
            }
            lines_read.push((lineno, row));
        }
        if lines_read.len() != rows {
            return Err(err(
                last_line.max(1),
                None,
                format!(
                    "expected {rows} rows of {cols} values (the grid's shape), found {} rows",
                    lines_read.len()
                ),
            ));
        }
        // First line read is the northern row.
        let values: Vec<f64> = lines_read
            .into_iter()
            .rev()
            .flat_map(|(_, row)| row)
            .collect();
        Self::new(name, cols, rows, grid.cell_size(), values)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cell_size(&self) -> f64 {
        self.cell
    }
    /// All values, row-major from the south-west.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
    /// The value of a cell (0 off the grid).
    pub fn value(&self, (c, r): Cell) -> f64 {
        if c < self.cols && r < self.rows {
            self.values[r * self.cols + c]
        } else {
            0.0
        }
    }
    /// Whether this layer has the shape of `grid`.
    pub fn fits(&self, grid: &OccupancyGrid) -> bool {
        self.cols == grid.cols() && self.rows == grid.rows() && self.cell == grid.cell_size()
    }

    /// Continuous coordinates in "cell-centre units" of `p`, clamped to the outer centres, split
    /// into the lower-left centre index and the fractions towards the next one, per axis; the
    /// bool says whether the axis was inside (not clamped), for the gradient.
    fn locate(&self, p: [f64; 2]) -> [(usize, f64, bool); 2] {
        let n = [self.cols, self.rows];
        let mut out = [(0, 0.0, false); 2];
        for k in 0..2 {
            let u = p[k] / self.cell - 0.5;
            let max = (n[k] - 1) as f64;
            let inside = (0.0..=max).contains(&u);
            let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, max) };
            let i = (u.floor() as usize).min(n[k].saturating_sub(2));
            out[k] = (i, u - i as f64, inside && n[k] > 1);
        }
        out
    }

    fn corner(&self, c: usize, r: usize) -> f64 {
        self.values[r.min(self.rows - 1) * self.cols + c.min(self.cols - 1)]
    }

    /// φ at floor point `p`: bilinear interpolation between the cell centres, clamped at the
    /// edges (a point in the outer half-cell rim or off the floor takes the nearest edge value).
    pub fn at(&self, p: [f64; 2]) -> f64 {
        let [(i, tx, _), (j, ty, _)] = self.locate(p);
        let (v00, v10) = (self.corner(i, j), self.corner(i + 1, j));
        let (v01, v11) = (self.corner(i, j + 1), self.corner(i + 1, j + 1));
        let lo = v00 + (v10 - v00) * tx;
        let hi = v01 + (v11 - v01) * tx;
        lo + (hi - lo) * ty
    }

    /// The gradient `[∂φ/∂x, ∂φ/∂y]` (per floor metre) of the bilinear interpolant at `p`; along
    /// an axis where `p` is clamped (strictly outside the outer centres) that component is 0.
    pub fn gradient_at(&self, p: [f64; 2]) -> [f64; 2] {
        let [(i, tx, in_x), (j, ty, in_y)] = self.locate(p);
        let (v00, v10) = (self.corner(i, j), self.corner(i + 1, j));
        let (v01, v11) = (self.corner(i, j + 1), self.corner(i + 1, j + 1));
        let gx = ((v10 - v00) * (1.0 - ty) + (v11 - v01) * ty) / self.cell;
        let gy = ((v01 - v00) * (1.0 - tx) + (v11 - v10) * tx) / self.cell;
        [if in_x { gx } else { 0.0 }, if in_y { gy } else { 0.0 }]
    }

    /// The magnitude of the gradient at a cell, per floor metre, from central differences of
    /// the neighbouring cell values (one-sided at the floor's edges; 0 along an axis with a single
    /// cell).
    pub fn gradient_magnitude(&self, (c, r): Cell) -> f64 {
        let diff = |a: (usize, usize), b: (usize, usize), steps: usize| {
            if steps == 0 {
                0.0
            } else {
                (self.value(b) - self.value(a)) / (steps as f64 * self.cell)
            }
        };
        let (c0, c1) = (c.saturating_sub(1), (c + 1).min(self.cols - 1));
        let (r0, r1) = (r.saturating_sub(1), (r + 1).min(self.rows - 1));
        let gx = diff((c0, r), (c1, r), c1 - c0);
        let gy = diff((c, r0), (c, r1), r1 - r0);
        gx.hypot(gy)
    }

    /// A layer of [`FieldLayer::gradient_magnitude`] per cell, named `"<name>_gradient"`.
    pub fn gradient_magnitudes(&self) -> FieldLayer {
        let values = (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (c, r)))
            .map(|cell| self.gradient_magnitude(cell))
            .collect();
        Self {
            name: format!("{}_gradient", self.name),
            cols: self.cols,
            rows: self.rows,
            cell: self.cell,
            values,
        }
    }

    /// The largest value and its cell (the first such cell row-major).
    pub fn argmax(&self) -> (Cell, f64) {
        let (i, v) =
            self.values
                .iter()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |best, (i, &v)| {
                    if v > best.1 {
                        (i, v)
                    } else {
                        best
                    }
                });
        ((i % self.cols, i / self.cols), v)
    }
}

/// The coverage map Ψ: how many times each cell has been visited.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    cols: usize,
    rows: usize,
    cell: f64,
    counts: Vec<u32>,
}

impl Coverage {
    /// An empty coverage map with the shape of `grid`.
    pub fn new(grid: &OccupancyGrid) -> Self {
        Self {
            cols: grid.cols(),
            rows: grid.rows(),
            cell: grid.cell_size(),
            counts: vec![0; grid.cols() * grid.rows()],
        }
    }

    /// Counts one visit to the cell holding floor point `p`; returns that cell, or None (and
    /// counts nothing) off the floor.
    pub fn visit(&mut self, p: [f64; 2]) -> Option<Cell> {
        if !(p[0].is_finite() && p[1].is_finite()) || p[0] < 0.0 || p[1] < 0.0 {
            return None;
        }
        let (c, r) = ((p[0] / self.cell) as usize, (p[1] / self.cell) as usize);
        if c >= self.cols || r >= self.rows {
            return None;
        }
        let i = r * self.cols + c;
        self.counts[i] = self.counts[i].saturating_add(1);
        Some((c, r))
    }

    /// Visits to `cell` (0 off the grid).
    pub fn count(&self, (c, r): Cell) -> u32 {
        if c < self.cols && r < self.rows {
            self.counts[r * self.cols + c]
        } else {
            0
        }
    }

    /// The cells visited at least once, row-major from the south-west.
    pub fn visited_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.counts
            .iter()
            .enumerate()
            .filter(|(_, &n)| n > 0)
            .map(move |(i, _)| (i % self.cols, i / self.cols))
    }

    /// How many distinct cells have been visited.
    pub fn visited_count(&self) -> usize {
        self.counts.iter().filter(|&&n| n > 0).count()
    }

    /// Visit counts, row-major from the south-west.
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// Forgets all visits.
    pub fn clear(&mut self) {
        self.counts.iter_mut().for_each(|n| *n = 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open(cols: usize, rows: usize) -> OccupancyGrid {
        OccupancyGrid::from_fn(cols, rows, 0.1, |_, _| true)
    }

    #[test]
    fn bilinear_is_exact_on_a_linear_field() {
        let g = open(6, 5);
        // φ = 2 + 3x − 1.5y evaluated at the cell centres.
        let f = |p: [f64; 2]| 2.0 + 3.0 * p[0] - 1.5 * p[1];
        let layer = FieldLayer::from_fn("lin", &g, |c, r| f(g.cell_center((c, r))));
        for &p in &[
            [0.05, 0.05],
            [0.123, 0.377],
            [0.31, 0.2],
            [0.549, 0.449],
            [0.3, 0.45],
        ] {
            assert!((layer.at(p) - f(p)).abs() < 1e-12, "at {p:?}");
            let gr = layer.gradient_at(p);
            assert!(
                (gr[0] - 3.0).abs() < 1e-9 && (gr[1] + 1.5).abs() < 1e-9,
                "{gr:?}"
            );
        }
        // Central differences are exact on a linear field too, one-sided ones at the edges.
        for cell in [(0, 0), (2, 3), (5, 4)] {
            assert!((layer.gradient_magnitude(cell) - 3.0f64.hypot(1.5)).abs() < 1e-9);
        }
    }

    #[test]
    fn interpolation_clamps_at_the_edges() {
        let g = open(3, 2);
        let layer = FieldLayer::from_fn("x", &g, |c, r| (c + 10 * r) as f64);
        // Corner rim and beyond the floor take the corner value.
        assert_eq!(layer.at([0.0, 0.0]), 0.0);
        assert_eq!(layer.at([-5.0, -5.0]), 0.0);
        assert_eq!(layer.at([9.0, 9.0]), 12.0);
        // Half way between the two rows' centres on column 1.
        assert!((layer.at([0.15, 0.1]) - 6.0).abs() < 1e-12);
        // Clamped along y (below the first centre): y-gradient is 0, x-gradient not.
        let gr = layer.gradient_at([0.1, 0.01]);
        assert_eq!(gr[1], 0.0);
        assert!((gr[0] - 10.0).abs() < 1e-9);
        // NaN does not panic.
        let _ = layer.at([f64::NAN, 0.1]);
    }

    #[test]
    fn new_rejects_wrong_shape_and_nan() {
        assert!(FieldLayer::new("a", 2, 2, 0.1, vec![0.0; 3]).is_err());
        let e = FieldLayer::new("a", 2, 1, 0.1, vec![0.0, f64::NAN]).unwrap_err();
        assert!(e.to_string().contains("(1, 0)"), "{e}");
    }

    #[test]
    fn csv_layer_first_line_is_north() {
        let g = open(3, 2);
        let l = FieldLayer::from_csv_str(
            "noise",
            "# north row first\n1,2,3\n\n4, 5 ,6\n",
            "n.csv",
            &g,
        )
        .unwrap();
        assert_eq!(l.value((0, 0)), 4.0);
        assert_eq!(l.value((2, 1)), 3.0);
        assert_eq!(l.name(), "noise");
    }

    #[test]
    fn csv_layer_errors_name_file_line_column_and_expectation() {
        let g = open(3, 2);
        let e = FieldLayer::from_csv_str("n", "1,2,3\n4,x,6\n", "n.csv", &g).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("n.csv:2") && s.contains("column 2") && s.contains("`x`"),
            "{s}"
        );

        let s = FieldLayer::from_csv_str("n", "1,2,3\n4,NaN,6\n", "n.csv", &g)
            .unwrap_err()
            .to_string();
        assert!(s.contains("n.csv:2") && s.contains("within ±1e100"), "{s}");

        let s = FieldLayer::from_csv_str("n", "1,2,3\n4,5\n", "n.csv", &g)
            .unwrap_err()
            .to_string();
        assert!(
            s.contains("n.csv:2") && s.contains("expected 3 values"),
            "{s}"
        );

        let s = FieldLayer::from_csv_str("n", "1,2,3\n", "n.csv", &g)
            .unwrap_err()
            .to_string();
        assert!(
            s.contains("expected 2 rows") && s.contains("found 1"),
            "{s}"
        );

        let s = FieldLayer::from_csv_str("n", "1,2,3\n1,2,3\n1,2,3\n", "n.csv", &g)
            .unwrap_err()
            .to_string();
        assert!(s.contains("n.csv:3") && s.contains("found more"), "{s}");

        let s = FieldLayer::from_csv("n", "/nonexistent/layer.csv", &g)
            .unwrap_err()
            .to_string();
        assert!(s.contains("/nonexistent/layer.csv"), "{s}");
    }

    #[test]
    fn coverage_counts_visits() {
        let g = open(3, 2);
        let mut cov = Coverage::new(&g);
        assert_eq!(cov.visit([0.05, 0.15]), Some((0, 1)));
        cov.visit([0.06, 0.16]);
        cov.visit([0.25, 0.05]);
        assert_eq!(cov.visit([0.35, 0.05]), None);
        assert_eq!(cov.visit([f64::NAN, 0.05]), None);
        assert_eq!(cov.count((0, 1)), 2);
        assert_eq!(cov.count((2, 0)), 1);
        assert_eq!(cov.count((9, 9)), 0);
        assert_eq!(
            cov.visited_cells().collect::<Vec<_>>(),
            vec![(2, 0), (0, 1)]
        );
        assert_eq!(cov.visited_count(), 2);
        cov.clear();
        assert_eq!(cov.visited_count(), 0);
    }
}
