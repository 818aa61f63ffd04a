//! Grid paths to robot waypoints, as the paper post-processes its trajectories: line-of-sight
//! smoothing (drop intermediate cells while the straight segment between two kept ones crosses
//! no obstacle cell, cells enumerated with Bresenham's algorithm), then uniform resampling (N
//! points equally spaced in arc length, linear inside each segment).

use crate::grid::{Cell, GridMap};

/// The cells of Bresenham's line from `a` to `b`, both ends included.
pub fn bresenham(a: Cell, b: Cell, mut visit: impl FnMut(Cell) -> bool) -> bool {
    let (dx, dy) = ((b[0] - a[0]).abs(), -(b[1] - a[1]).abs());
    let (sx, sy) = ((b[0] - a[0]).signum(), (b[1] - a[1]).signum());
    let (mut x, mut y, mut err) = (a[0], a[1], dx + dy);
    loop {
        if !visit([x, y]) {
            return false;
        }
        if [x, y] == b {
            return true;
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

/// Whether the segment from `a` to `b` crosses no obstacle cell.
pub fn line_of_sight(map: &GridMap, a: Cell, b: Cell) -> bool {
    bresenham(a, b, |c| !map.is_obstacle(c))
}

/// Line-of-sight smoothing: from each kept cell, the farthest later cell still in sight is kept
/// next (the path's first and last cells are always kept; repeated cells are dropped first).
pub fn smooth(map: &GridMap, path: &[Cell]) -> Vec<Cell> {
    let mut cells: Vec<Cell> = Vec::with_capacity(path.len());
    for &c in path {
        if cells.last() != Some(&c) {
            cells.push(c);
        }
    }
    if cells.len() <= 2 {
        return cells;
    }
    let mut out = vec![cells[0]];
    let mut i = 0;
    while i + 1 < cells.len() {
        let mut j = cells.len() - 1;
        while j > i + 1 && !line_of_sight(map, cells[i], cells[j]) {
            j -= 1;
        }
        out.push(cells[j]);
        i = j;
    }
    out
}

/// `n` points equally spaced in arc length along the polyline (its ends included).
pub fn resample(poly: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    if poly.is_empty() || n == 0 {
        return Vec::new();
    }
    let mut cum = vec![0.0; poly.len()];
    for k in 1..poly.len() {
        let (a, b) = (poly[k - 1], poly[k]);
        cum[k] = cum[k - 1] + (b[0] - a[0]).hypot(b[1] - a[1]);
    }
    let total = cum[poly.len() - 1];
    if n == 1 || total == 0.0 {
        return vec![poly[0]]; // a point has no length to space along
    }
    (0..n)
        .map(|i| {
            let s = total * i as f64 / (n - 1) as f64;
            let k = cum.partition_point(|&c| c < s).clamp(1, poly.len() - 1);
            let len = cum[k] - cum[k - 1];
            let u = if len > 0.0 {
                (s - cum[k - 1]) / len
            } else {
                0.0
            };
            let (a, b) = (poly[k - 1], poly[k]);
            [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: Cell, b: Cell) -> Vec<Cell> {
        let mut v = Vec::new();
        bresenham(a, b, |c| {
            v.push(c);
            true
        });
        v
    }

    #[test]
    fn bresenham_matches_the_textbook_lines() {
        assert_eq!(cells([0, 0], [3, 0]), vec![[0, 0], [1, 0], [2, 0], [3, 0]]);
        assert_eq!(cells([0, 0], [2, 2]), vec![[0, 0], [1, 1], [2, 2]]);
        // The classic octant-one example: (0,0) → (5,2).
        assert_eq!(
            cells([0, 0], [5, 2]),
            vec![[0, 0], [1, 0], [2, 1], [3, 1], [4, 2], [5, 2]]
        );
        // Reversed and steep lines visit one cell per step of the long axis.
        let steep = cells([2, 5], [0, 0]);
        assert_eq!(steep.len(), 6);
        assert_eq!((steep[0], steep[5]), ([2, 5], [0, 0]));
    }

    #[test]
    fn smoothing_keeps_corners_around_an_obstacle_and_drops_the_rest() {
        let text = ".....\n.....\n..#..\n.....\n.....\n";
        let map = GridMap::from_text(text, vec![]).unwrap();
        // Along the top row and down the right side: (0,0) → (4,4) passes through the obstacle
        // at (2,2), so one corner must stay.
        let path: Vec<Cell> = (0..5)
            .map(|x| [x, 0])
            .chain((1..5).map(|y| [4, y]))
            .collect();
        let s = smooth(&map, &path);
        assert_eq!(s.first(), Some(&[0, 0]));
        assert_eq!(s.last(), Some(&[4, 4]));
        assert!(s.len() == 3, "{s:?}");
        for w in s.windows(2) {
            assert!(line_of_sight(&map, w[0], w[1]));
        }
        // In open space a zig-zag collapses to its ends.
        let open = GridMap::from_text(".....\n.....\n.....\n.....\n.....\n", vec![]).unwrap();
        let zig = [[0, 0], [1, 1], [2, 1], [3, 2], [4, 2]];
        assert_eq!(smooth(&open, &zig), vec![[0, 0], [4, 2]]);
    }

    #[test]
    fn resampling_spaces_points_equally_along_the_arc() {
        let poly = [[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]];
        let r = resample(&poly, 5);
        assert_eq!(r.len(), 5);
        assert_eq!(r[0], [0.0, 0.0]);
        assert_eq!(r[4], [3.0, 1.0]);
        // Total 4: points every 1.0 of arc: (1,0), (2,0), (3,0).
        for (p, q) in r[1..4].iter().zip([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]) {
            assert!(
                (p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12,
                "{p:?}"
            );
        }
        assert!(resample(&[], 4).is_empty());
        assert_eq!(resample(&[[1.0, 2.0]], 3), vec![[1.0, 2.0]]);
    }
}
