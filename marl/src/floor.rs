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

/// The occupancy grid as a grid world (blocked cells are obstacles), with `candidates`.
pub fn grid_map(grid: &OccupancyGrid, candidates: Vec<Cell>) -> Result<GridMap, MarlError> {
    let rows = (0..grid.rows())
        .map(|y| {
            let r = grid.rows() - 1 - y;
            (0..grid.cols()).map(|c| !grid.is_free((c, r))).collect()
        })
        .collect();
    GridMap::new(rows, candidates)
}

/// The UK floor map as a grid world: the cities' cells are the candidates, in the city
/// table's order.
pub fn uk() -> Result<(GridMap, FloorFrame), MarlError> {
    let map = FloorMap::uk().map_err(|e| MarlError::Map(e.to_string()))?;
    let frame = FloorFrame::of(&map.grid);
    let mut cands: Vec<Cell> = Vec::new();
    for city in &map.cities {
        let c = frame.to_cell(city.pos);
        if !cands.contains(&c) {
            cands.push(c);
        }
    }
    Ok((grid_map(&map.grid, cands)?, frame))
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
        assert!(gm.candidates().len() >= 3);
        // Row 0 of the grid world is the northern edge of the floor.
        let top = frame.to_floor([0, 0]);
        assert!(top[1] > floor.grid.extent()[1] - floor.grid.cell_size());
        for y in 0..gm.height() as i32 {
            for x in 0..gm.width() as i32 {
                let p = frame.to_floor([x, y]);
                let cell = floor.grid.cell_at(p).unwrap();
                assert_eq!(gm.is_free([x, y]), floor.grid.is_free(cell));
            }
        }
    }
}
