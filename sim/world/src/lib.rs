//! The world the robots drive on: the floor map (occupancy grid, field layers φ, coverage Ψ,
//! cities) and the planners over it. Knows nothing of scenarios, robots or the run loop.

pub mod mapper;
pub mod planner;
