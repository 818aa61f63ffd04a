//! Grid paths to robot waypoints, as the paper post-processes its trajectories: line-of-sight
//! smoothing on the grid world's cells (drop intermediate cells while the Bresenham line between
//! two kept ones crosses no obstacle cell), then the planner's uniform resampling. The planner's
//! own smoothing works on floor points with a robot footprint; this one on grid-world cells,
//! whose obstacles are already inflated.

use crate::grid::{Cell, GridMap};
use world::planner::smoothing::bresenham;
/// Resampling is the planner's (the same post-processing step for A* paths).
pub use world::planner::smoothing::{resample, resample_spacing};

/// Whether the Bresenham line from `a` to `b` crosses no obstacle cell of the grid world.
pub fn line_of_sight(map: &GridMap, a: Cell, b: Cell) -> bool {
    bresenham((a[0].into(), a[1].into()), (b[0].into(), b[1].into()))
        .iter()
        .all(|&(x, y)| !map.is_obstacle([x as i32, y as i32]))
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
