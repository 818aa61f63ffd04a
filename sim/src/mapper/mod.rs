//! The floor map of the UK: projection, occupancy grid, cities, field layers φ and coverage Ψ.

mod grid;

pub use grid::{Cell, OccupancyGrid};
