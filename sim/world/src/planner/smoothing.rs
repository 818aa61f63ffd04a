//! Trajectory post-processing (the paper's "After training" step): line-of-sight smoothing with
//! Bresenham's line algorithm, uniform arc-length resampling, and polyline helpers.
//!
//! Line of sight between two floor points a and b ([`line_of_sight`]) holds when
//!  1. every cell on the Bresenham line from a's cell to b's cell is admissible for the robot's
//!     [`Footprint`] (free, clearance ≥ ρ or relaxed) — the paper's rule, with the clearance
//!     constraint of the planner added; and
//!  2. every cell the segment a–b itself touches ([`segment_cells`]: cells whose closed square
//!     meets the segment) is admissible too.
//!
//! Rule 2 is ours: Bresenham visits one cell per step along the major axis, so a segment can clip
//! the corner of a cell the line never names. With both rules a kept segment never crosses a
//! blocked cell, and touching a blocked cell's corner counts as crossing (the same rule as A*'s
//! "no corner cutting").

use super::Footprint;
use crate::mapper::{Cell, OccupancyGrid};

/// Bresenham's line from cell `a` to cell `b` (both included), in order from `a`, all octants.
/// The line has max(|Δc|, |Δr|) + 1 cells, one per step along the major axis.
pub fn bresenham(a: (i64, i64), b: (i64, i64)) -> Vec<(i64, i64)> {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let mut err = dx + dy;
    let (mut x, mut y) = a;
    let mut out = Vec::with_capacity(dx.max(-dy) as usize + 1);
    loop {
        out.push((x, y));
        if (x, y) == b {
            return out;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Tolerance (in cell units) by which [`segment_cells`] widens the segment, so that rounding never
/// lets a segment through a corner it touches.
const TOUCH_EPS: f64 = 1e-9;

/// The grid cells whose closed square meets the segment a–b (floor metres), clipped to the grid,
/// ordered by column then row. Conservative: a cell the segment only touches at an edge or corner
/// is included.
pub fn segment_cells(grid: &OccupancyGrid, a: [f64; 2], b: [f64; 2]) -> Vec<Cell> {
    let s = grid.cell_size();
    let (u, v) = ([a[0] / s, a[1] / s], [b[0] / s, b[1] / s]);
    let (cols, rows) = (grid.cols() as i64, grid.rows() as i64);
    let (xmin, xmax) = (u[0].min(v[0]) - TOUCH_EPS, u[0].max(v[0]) + TOUCH_EPS);
    let span = |lo: f64, hi: f64, n: i64| {
        let first = ((lo.ceil() as i64) - 1).max(0);
        let last = (hi.floor() as i64).min(n - 1);
        first..=last
    };
    let dx = v[0] - u[0];
    let mut out = Vec::new();
    for c in span(xmin, xmax, cols) {
        let (ylo, yhi) = if dx.abs() < 1e-12 {
            (u[1].min(v[1]), u[1].max(v[1]))
        } else {
            let x0 = (c as f64).max(xmin);
            let x1 = ((c + 1) as f64).min(xmax);
            let y0 = u[1] + (v[1] - u[1]) * ((x0 - u[0]) / dx).clamp(0.0, 1.0);
            let y1 = u[1] + (v[1] - u[1]) * ((x1 - u[0]) / dx).clamp(0.0, 1.0);
            (y0.min(y1), y0.max(y1))
        };
        for r in span(ylo - TOUCH_EPS, yhi + TOUCH_EPS, rows) {
            out.push((c as usize, r as usize));
        }
    }
    out
}

/// Whether a robot of footprint `footprint` may drive straight from `a` to `b` (floor metres): both
/// on the floor, and the Bresenham cells and the touched cells all admissible (module docs).
pub fn line_of_sight(
    grid: &OccupancyGrid,
    footprint: &Footprint,
    a: [f64; 2],
    b: [f64; 2],
) -> bool {
    let (Some(ca), Some(cb)) = (grid.cell_at(a), grid.cell_at(b)) else {
        return false;
    };
    let to_i = |c: Cell| (c.0 as i64, c.1 as i64);
    bresenham(to_i(ca), to_i(cb))
        .into_iter()
        .all(|(c, r)| footprint.admits_i(grid, c, r))
        && segment_cells(grid, a, b)
            .into_iter()
            .all(|cell| footprint.admits(grid, cell))
}

/// Line-of-sight smoothing: from the first point, keep walking while the segment from the last
/// kept point to the next point has [`line_of_sight`]; when it does not, keep the current point
/// and walk on from it. The first and last points are always kept.
///
/// Only points are dropped, so by the triangle inequality the result is never longer than the
/// input. Every new segment has line of sight; a segment of the input that lacks it (never the case
/// for a path from [`super::astar`]) is kept as it is.
pub fn smooth(grid: &OccupancyGrid, footprint: &Footprint, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut out = vec![points[0]];
    let mut anchor = points[0];
    for i in 1..points.len() - 1 {
        if !line_of_sight(grid, footprint, anchor, points[i + 1]) {
            out.push(points[i]);
            anchor = points[i];
        }
    }
    out.push(points[points.len() - 1]);
    out
}

/// Length (m) of the polyline through `points`.
pub fn path_length(points: &[[f64; 2]]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// The point at arc length `s` along the polyline (clamped to [0, length]); None if it is empty.
pub fn point_at(points: &[[f64; 2]], s: f64) -> Option<[f64; 2]> {
    let first = *points.first()?;
    let mut left = s.max(0.0);
    for w in points.windows(2) {
        let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        if left <= len && len > 0.0 {
            let t = left / len;
            return Some(lerp(w[0], w[1], t));
        }
        left -= len;
    }
    Some(*points.last().unwrap_or(&first))
}

fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

/// `n` points equally spaced in arc length along the polyline, from its first point to its last
/// (both kept exactly), linearly interpolated inside each segment: point k lies at arc length
/// k·L/(n − 1). `n = 0` or an empty polyline gives no points, `n = 1` the first point; a polyline
/// of zero length gives `n` copies of its point.
pub fn resample(points: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    let (Some(&first), Some(&last)) = (points.first(), points.last()) else {
        return Vec::new();
    };
    match n {
        0 => return Vec::new(),
        1 => return vec![first],
        _ => {}
    }
    let total = path_length(points);
    if total <= 0.0 {
        return vec![first; n];
    }
    let step = total / (n - 1) as f64;
    let mut out = Vec::with_capacity(n);
    out.push(first);
    // Walk the segments once; `done` is the arc length at the start of segment `seg`.
    let (mut seg, mut done) = (0usize, 0.0f64);
    for k in 1..n - 1 {
        let s = k as f64 * step;
        loop {
            let (a, b) = (points[seg], points[seg + 1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            if s <= done + len || seg + 2 == points.len() {
                let t = if len > 0.0 {
                    ((s - done) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                out.push(lerp(a, b, t));
                break;
            }
            done += len;
            seg += 1;
        }
    }
    out.push(last);
    out
}

/// Resampling to a spacing: the fewest points equally spaced in arc length, endpoints kept, whose
/// spacing does not exceed `spacing` (m): n = ⌈L / spacing⌉ + 1, spacing L/(n − 1). A polyline of
/// zero length gives its single point.
///
/// # Panics
/// If `spacing` is not a positive, finite number.
pub fn resample_spacing(points: &[[f64; 2]], spacing: f64) -> Vec<[f64; 2]> {
    assert!(
        spacing.is_finite() && spacing > 0.0,
        "resampling spacing must be positive, got {spacing}"
    );
    let total = path_length(points);
    if points.is_empty() || total <= 0.0 {
        return points.first().map(|&p| vec![p]).unwrap_or_default();
    }
    let n = ((total / spacing) - 1e-9).ceil().max(1.0) as usize + 1;
    resample(points, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::astar::{astar, CostModel};
    use crate::planner::testutil::{open, segment_hits_box};
    use proptest::prelude::*;

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    #[test]
    fn bresenham_covers_all_octants_with_one_cell_per_major_step() {
        for b in [
            (5, 2),
            (2, 5),
            (-5, 2),
            (-2, 5),
            (5, -2),
            (2, -5),
            (-5, -2),
            (-2, -5),
            (0, 3),
            (4, 0),
        ] {
            let line = bresenham((0, 0), b);
            assert_eq!(line[0], (0, 0));
            assert_eq!(*line.last().unwrap(), b);
            assert_eq!(line.len() as i64, b.0.abs().max(b.1.abs()) + 1);
            for w in line.windows(2) {
                assert!((w[1].0 - w[0].0).abs() <= 1 && (w[1].1 - w[0].1).abs() <= 1);
            }
        }
        // Ties (the line passes midway between two cells) step the minor axis.
        assert_eq!(
            bresenham((0, 0), (4, 2)),
            vec![(0, 0), (1, 1), (2, 1), (3, 2), (4, 2)]
        );
        assert_eq!(bresenham((3, 3), (3, 3)), vec![(3, 3)]);
    }

    #[test]
    fn segment_cells_include_corner_touches() {
        let g = open(4, 4, 1.0);
        // Straight along row 0: two cells.
        assert_eq!(
            segment_cells(&g, [0.5, 0.5], [1.5, 0.5]),
            vec![(0, 0), (1, 0)]
        );
        // A 45° diagonal through the corner (1, 1) touches all four cells around it.
        let cells = segment_cells(&g, [0.5, 0.5], [1.5, 1.5]);
        assert_eq!(cells, vec![(0, 0), (0, 1), (1, 0), (1, 1)]);
        // Passing exactly through the lattice point (2, 1) touches (2, 0) as well.
        let cells = segment_cells(&g, [0.5, 0.5], [3.5, 1.5]);
        assert_eq!(cells, vec![(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (3, 1)]);
        // Slope 0.47 from (0.5, 0.5) to (3.5, 1.9) clips (1, 0) and (1, 1) but not (2, 0).
        let cells = segment_cells(&g, [0.5, 0.5], [3.5, 1.9]);
        assert_eq!(cells, vec![(0, 0), (1, 0), (1, 1), (2, 1), (3, 1)]);
    }

    #[test]
    fn line_of_sight_refuses_a_clipped_corner_bresenham_misses() {
        // Cell (1, 1) blocked; the segment (0.5,0.5)→(3.5,1.9) crosses it while Bresenham from
        // (0,0) to (3,1) goes (0,0),(1,0),(2,1),(3,1) and never names it.
        let g = OccupancyGrid::from_fn(4, 3, 1.0, |c, r| (c, r) != (1, 1));
        assert!(!bresenham((0, 0), (3, 1)).contains(&(1, 1)));
        let fp = Footprint::new(0.0).unwrap();
        assert!(!line_of_sight(&g, &fp, [0.5, 0.5], [3.5, 1.9]));
        assert!(segment_hits_box([0.5, 0.5], [3.5, 1.9], 1.0, (1, 1), 1e-6));
        assert!(line_of_sight(&g, &fp, [0.5, 0.5], [3.5, 0.5]));
    }

    #[test]
    fn smoothing_straightens_an_open_grid_path() {
        let g = open(20, 20, 0.1);
        let fp = Footprint::new(0.0).unwrap();
        let cells = astar(&g, &fp, &CostModel::shortest(), (0, 0), (19, 7)).unwrap();
        let pts: Vec<_> = cells.iter().map(|&c| g.cell_center(c)).collect();
        let sm = smooth(&g, &fp, &pts);
        assert_eq!(sm, vec![pts[0], *pts.last().unwrap()]);
    }

    #[test]
    fn resample_l_shape_exactly() {
        let pts = [[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]];
        let r = resample(&pts, 8);
        let expect = [
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [3.0, 0.0],
            [3.0, 1.0],
            [3.0, 2.0],
            [3.0, 3.0],
            [3.0, 4.0],
        ];
        assert_eq!(r.len(), 8);
        for (a, b) in r.iter().zip(expect) {
            assert!(dist(*a, b) < 1e-12, "{a:?} vs {b:?}");
        }
        let r = resample_spacing(&pts, 0.9);
        assert_eq!(r.len(), 9, "⌈7 / 0.9⌉ + 1");
        assert_eq!(resample(&pts, 1), vec![[0.0, 0.0]]);
        assert!(resample(&pts, 0).is_empty());
        assert_eq!(resample(&[[1.0, 1.0], [1.0, 1.0]], 3), vec![[1.0, 1.0]; 3]);
        assert_eq!(path_length(&pts), 7.0);
        assert_eq!(point_at(&pts, 5.0), Some([3.0, 2.0]));
        assert_eq!(point_at(&pts, 99.0), Some([3.0, 4.0]));
    }

    fn arb_polyline() -> impl Strategy<Value = Vec<[f64; 2]>> {
        proptest::collection::vec((-5.0f64..5.0, -5.0f64..5.0).prop_map(|(x, y)| [x, y]), 2..8)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        #[test]
        fn resampling_is_uniform_in_arc_length_and_keeps_endpoints(
            pts in arb_polyline(), n in 2usize..40,
        ) {
            let r = resample(&pts, n);
            prop_assert_eq!(r.len(), n);
            prop_assert_eq!(r[0], pts[0]);
            prop_assert_eq!(r[n - 1], *pts.last().unwrap());
            let total = path_length(&pts);
            let step = total / (n - 1) as f64;
            for (k, p) in r.iter().enumerate() {
                let q = point_at(&pts, k as f64 * step).unwrap();
                prop_assert!(dist(*p, q) < 1e-9, "point {} off by {}", k, dist(*p, q));
                // Chords never exceed the arc spacing.
                if k > 0 {
                    prop_assert!(dist(r[k - 1], *p) <= step + 1e-9);
                }
            }
        }

        #[test]
        fn resample_spacing_never_exceeds_the_spacing(pts in arb_polyline(), spacing in 0.05f64..3.0) {
            let r = resample_spacing(&pts, spacing);
            let total = path_length(&pts);
            prop_assume!(total > 1e-6);
            prop_assert!(total / (r.len() - 1) as f64 <= spacing + 1e-9);
            prop_assert!(r.len() < 3 || total / (r.len() - 2) as f64 > spacing - 1e-9, "fewest points");
        }

        #[test]
        fn smoothing_never_crosses_a_blocked_cell_nor_lengthens(
            cells in proptest::collection::vec(proptest::bool::weighted(0.75), 16 * 12),
            s in (0usize..16, 0usize..12), t in (0usize..16, 0usize..12),
            off in (-0.45f64..0.45, -0.45f64..0.45, -0.45f64..0.45, -0.45f64..0.45),
            radius in prop_oneof![Just(0.0), Just(0.1)],
        ) {
            let g = OccupancyGrid::from_fn(16, 12, 0.1, |c, r| cells[r * 16 + c] || (c, r) == s || (c, r) == t);
            let fp = Footprint::new(radius).unwrap();
            let (cs, ct) = (g.cell_center(s), g.cell_center(t));
            let a = [cs[0] + off.0 * 0.1, cs[1] + off.1 * 0.1];
            let b = [ct[0] + off.2 * 0.1, ct[1] + off.3 * 0.1];
            let fp = fp.relaxed_at(a, 0.0).relaxed_at(b, 0.0);
            let Ok(path) = astar(&g, &fp, &CostModel::default(), s, t) else { return Ok(()); };
            let mut pts = vec![a];
            pts.extend(path.iter().skip(1).take(path.len().saturating_sub(2)).map(|&c| g.cell_center(c)));
            pts.push(b);
            let sm = smooth(&g, &fp, &pts);
            prop_assert_eq!(sm[0], a);
            prop_assert_eq!(*sm.last().unwrap(), b);
            prop_assert!(path_length(&sm) <= path_length(&pts) + 1e-9);
            let blocked: Vec<_> = g.blocked_cells().collect();
            for w in sm.windows(2) {
                for &bc in &blocked {
                    prop_assert!(!segment_hits_box(w[0], w[1], 0.1, bc, 1e-9),
                        "segment {:?}→{:?} crosses blocked {:?}", w[0], w[1], bc);
                }
                for cell in segment_cells(&g, w[0], w[1]) {
                    prop_assert!(fp.admits(&g, cell), "segment through inadmissible {:?}", cell);
                }
            }
        }
    }
}
