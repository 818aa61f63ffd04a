//! The twin's floor map as a grid world: its occupancy grid (10 cm cells, 30 × 40 for the UK)
//! with the cities' cells as spawn candidates, and the conversion between grid-world cells
//! (row 0 at the top) and floor metres (y north, row 0 at the south).

use world::mapper::{FloorMap, OccupancyGrid};

use crate::grid::{Cell, GridMap};
use crate::MarlError;

/// How grid-world cells sit on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFrame {
    rows: usize,
    cols: usize,
    cell: f64,
}

impl FloorFrame {
    pub fn of(grid: &OccupancyGrid) -> Self {
        Self {
            rows: grid.rows(),
            cols: grid.cols(),
            cell: grid.cell_size(),
        }
    }
    /// The floor point at the centre of grid-world cell `c` (m).
    pub fn to_floor(&self, [x, y]: Cell) -> [f64; 2] {
        let r = self.rows as f64 - 1.0 - y as f64;
        [(x as f64 + 0.5) * self.cell, (r + 0.5) * self.cell]
    }
    /// The grid-world cell holding floor point `p`, clipped onto the grid (a robot a hair past
    /// the edge is still in the edge cell).
    pub fn to_cell(&self, p: [f64; 2]) -> Cell {
        let c = (p[0] / self.cell).floor();
        let r = (p[1] / self.cell).floor();
        let c = if c.is_finite() {
            c.clamp(0.0, self.cols as f64 - 1.0)
        } else {
            0.0
        };
        let r = if r.is_finite() {
            r.clamp(0.0, self.rows as f64 - 1.0)
        } else {
            0.0
        };
        [c as i32, (self.rows as f64 - 1.0 - r) as i32]
    }
    pub fn cell_size(&self) -> f64 {
        self.cell
    }
}

/// Room (m) a grid-world cell of the UK map must have to the coast: the TurtleBot3 burger's
/// footprint radius, so that a robot on any free cell's centre clears the coast (the obstacles
/// are inflated, as Nav2 inflates its costmap).
pub const UK_CLEARANCE: f64 = 0.105;

/// The occupancy grid as a grid world: blocked cells, and free cells with less than
/// `clearance` (m) to the coast, are obstacles.
pub fn grid_map(
    grid: &OccupancyGrid,
    clearance: f64,
    candidates: Vec<Cell>,
) -> Result<GridMap, MarlError> {
    let rows = (0..grid.rows())
        .map(|y| {
            let r = grid.rows() - 1 - y;
            (0..grid.cols())
                .map(|c| !grid.is_free((c, r)) || grid.clearance((c, r)) < clearance)
                .collect()
        })
        .collect();
    GridMap::new(rows, candidates)
}

/// The UK floor map as a grid world (obstacles inflated by [`UK_CLEARANCE`]): the candidates
/// are the cities' cells, or the nearest free cell where inflation took a city's, in the city
/// table's order.
pub fn uk() -> Result<(GridMap, FloorFrame), MarlError> {
    let map = FloorMap::uk().map_err(|e| MarlError::Map(e.to_string()))?;
    let frame = FloorFrame::of(&map.grid);
    let bare = grid_map(&map.grid, UK_CLEARANCE, Vec::new())?;
    let mut cands: Vec<Cell> = Vec::new();
    for city in &map.cities {
        if let Some(c) = nearest_free(&bare, frame.to_cell(city.pos)) {
            if !cands.contains(&c) {
                cands.push(c);
            }
        }
    }
    // Only cities the others can be reached from (Belfast is across the sea): an episode
    // between unconnected cells could never succeed.
    let main = largest_group(&bare, &cands);
    cands.retain(|c| main.contains(c));
    Ok((bare.with_candidates(cands)?, frame))
}

/// The cells of `cands` in the connected region (the grid world's 8 moves) holding most of them.
fn largest_group(map: &GridMap, cands: &[Cell]) -> Vec<Cell> {
    let mut best: Vec<Cell> = Vec::new();
    for &start in cands {
        if best.contains(&start) {
            continue;
        }
        let mut seen = vec![false; map.width() * map.height()];
        let idx = |c: Cell| c[1] as usize * map.width() + c[0] as usize;
        let mut stack = vec![start];
        seen[idx(start)] = true;
        while let Some(c) = stack.pop() {
            for m in crate::gridworld::MOVES {
                let n = [c[0] + m[0], c[1] + m[1]];
                if map.is_free(n) && !seen[idx(n)] {
                    seen[idx(n)] = true;
                    stack.push(n);
                }
            }
        }
        let group: Vec<Cell> = cands.iter().copied().filter(|&c| seen[idx(c)]).collect();
        if group.len() > best.len() {
            best = group;
        }
    }
    best
}

/// The free cell nearest to `c` (by centre distance; the first in row-major order on ties).
pub fn nearest_free(map: &GridMap, c: Cell) -> Option<Cell> {
    (0..map.height() as i32)
        .flat_map(|y| (0..map.width() as i32).map(move |x| [x, y]))
        .filter(|&q| map.is_free(q))
        .min_by_key(|q| (q[0] - c[0]).pow(2) + (q[1] - c[1]).pow(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uk_grid_world_matches_the_occupancy_grid_and_round_trips_cells() {
        let floor = FloorMap::uk().unwrap();
        let (gm, frame) = uk().unwrap();
        assert_eq!(
            (gm.width(), gm.height()),
            (floor.grid.cols(), floor.grid.rows())
        );
        for &c in gm.candidates() {
            assert!(gm.is_free(c));
            assert_eq!(frame.to_cell(frame.to_floor(c)), c);
        }
        assert!(gm.candidates().len() >= 10, "{:?}", gm.candidates());
        // Row 0 of the grid world is the northern edge of the floor.
        let top = frame.to_floor([0, 0]);
        assert!(top[1] > floor.grid.extent()[1] - floor.grid.cell_size());
        // Free grid-world cells are the occupancy grid's free cells with room for the robot.
        let mut free = 0;
        for y in 0..gm.height() as i32 {
            for x in 0..gm.width() as i32 {
                let p = frame.to_floor([x, y]);
                let cell = floor.grid.cell_at(p).unwrap();
                let roomy = floor.grid.is_free(cell) && floor.grid.clearance(cell) >= UK_CLEARANCE;
                assert_eq!(gm.is_free([x, y]), roomy);
                free += usize::from(roomy);
            }
        }
        assert!(free > 80, "{free} free cells");
    }
}
