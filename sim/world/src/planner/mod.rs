//! Grid planning and trajectory post-processing: the baseline policy of the route task and the
//! planner of the coverage task.
//!
//! * [`astar`]: A* over 8-connected free cells of an [`OccupancyGrid`], clearance-aware (a robot of
//!   footprint radius ρ only occupies cells whose clearance is at least ρ, see [`Footprint`]),
//!   with a soft cost that keeps away from the coast ([`CostModel`]).
//! * [`smoothing`]: the paper's line-of-sight smoothing (Bresenham), uniform arc-length
//!   resampling and polyline helpers.
//! * [`route`]: [`plan_route`], the legs of the route task (e.g. London → Liverpool → Edinburgh)
//!   planned in order, smoothed, in floor metres.
//! * [`coverage`]: the coverage task — a team shares targets and a path-length budget and plans
//!   who visits what, in which order, to maximise informative (gradient-weighted) coverage.
//! * [`conflict`]: the check that two robots' plans do not bring them within touching distance at
//!   about the same time.
//!
//! Everything here is deterministic: ties are broken by fixed rules (documented where they arise)
//! and no result depends on hash-map iteration order.
//!
//! Units: floor metres, x east, y north, origin at the south-west corner (the grid's frame).

pub mod astar;
pub mod conflict;
pub mod coverage;
pub mod route;
pub mod smoothing;
#[cfg(test)]
mod uk_tests;

pub use astar::{astar, octile_distance, reachable_cells, CostModel};
pub use conflict::{find_conflicts, Conflict, ConflictCheck};
pub use coverage::{
    baseline_plan, plan_coverage, Budget, CoverageConfig, CoveragePlan, CoverageProblem,
    CoverageRobot, RobotRoute,
};
pub use route::{plan_leg, plan_route, plan_route_with, PlannerConfig, RouteLeg, RoutePlan};
pub use smoothing::{
    bresenham, line_of_sight, path_length, point_at, resample, resample_spacing, segment_cells,
    smooth,
};

use crate::mapper::{Cell, OccupancyGrid};

/// Slack on clearance comparisons (m), so that a cell whose clearance equals ρ up to rounding
/// still admits a robot of radius ρ.
pub const CLEARANCE_EPS: f64 = 1e-9;

/// Which end of a leg a point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Endpoint {
    Start,
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Endpoint::Start => "start",
            Endpoint::Goal => "goal",
        })
    }
}

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("footprint radius {0} m is not a finite, non-negative number")]
    BadRadius(f64),
    #[error("{which} {point:?} is off the floor")]
    OffFloor { which: Endpoint, point: [f64; 2] },
    #[error("{which} {point:?} lies in blocked cell {cell:?} (sea)")]
    Blocked {
        which: Endpoint,
        point: [f64; 2],
        cell: Cell,
    },
    #[error("no land connection from cell {start:?} to cell {goal:?}, whatever the footprint")]
    Disconnected { start: Cell, goal: Cell },
    #[error(
        "cells {start:?} and {goal:?} are connected by land, but not for a robot of footprint \
         radius {radius} m (the land in between is too narrow)"
    )]
    TooNarrow {
        start: Cell,
        goal: Cell,
        radius: f64,
    },
    #[error("leg {leg} ({from:?} → {to:?}): {source}")]
    Leg {
        leg: usize,
        from: [f64; 2],
        to: [f64; 2],
        #[source]
        source: Box<PlanError>,
    },
    #[error("robot {robot}: {source}")]
    Robot {
        robot: usize,
        #[source]
        source: Box<PlanError>,
    },
    #[error("target {target}: {source}")]
    Target {
        target: usize,
        #[source]
        source: Box<PlanError>,
    },
    #[error("weights have {got} entries, the grid has {expected} cells")]
    WeightsShape { expected: usize, got: usize },
    #[error("weight of cell index {index} is {value}: weights must be finite and non-negative")]
    BadWeight { index: usize, value: f64 },
    #[error("{what} is {value}: {expected}")]
    BadParameter {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("the coverage task needs at least one robot")]
    NoRobots,
    #[error("robots {a} and {b} start {distance:.3} m apart, closer than their radii allow ({required:.3} m)")]
    StartsOverlap {
        a: usize,
        b: usize,
        distance: f64,
        required: f64,
    },
}

/// Where a robot of footprint radius ρ may be, cell by cell.
///
/// Rule (the hard constraint of every planner here): a cell is admissible when it is free and
///  * its clearance ([`OccupancyGrid::clearance`], the distance from its centre to the nearest
///    blocked cell or floor edge) is at least ρ (less [`CLEARANCE_EPS`]), or
///  * it is one of the *relaxed* cells: the cell holding a relaxation point, or any cell whose
///    centre lies within the relaxation radius of one.
///
/// The relaxation exists so that a coastal city can be reached: its own cell may be right at the
/// coast, where no robot body fits. Planners put relaxation points at the start and goal of a leg
/// only, so the body may overhang the coast only close to where the leg begins and ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    radius: f64,
    zones: Vec<([f64; 2], f64)>,
}

impl Footprint {
    /// A footprint of radius `radius` m with no relaxation.
    pub fn new(radius: f64) -> Result<Self, PlanError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(PlanError::BadRadius(radius));
        }
        Ok(Self {
            radius,
            zones: Vec::new(),
        })
    }

    /// Adds a relaxation zone: the cell holding `point` and every free cell whose centre is within
    /// `radius` m of `point` become admissible whatever their clearance.
    pub fn relaxed_at(mut self, point: [f64; 2], radius: f64) -> Self {
        self.zones.push((point, radius.max(0.0)));
        self
    }

    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The relaxation zones as (point, radius).
    pub fn zones(&self) -> &[([f64; 2], f64)] {
        &self.zones
    }

    /// Whether the robot may occupy `cell` (see the type's documentation).
    pub fn admits(&self, grid: &OccupancyGrid, cell: Cell) -> bool {
        if !grid.is_free(cell) {
            return false;
        }
        if grid.clearance(cell) >= self.radius - CLEARANCE_EPS {
            return true;
        }
        let q = grid.cell_center(cell);
        self.zones
            .iter()
            .any(|&(p, r)| grid.cell_at(p) == Some(cell) || (q[0] - p[0]).hypot(q[1] - p[1]) <= r)
    }

    /// [`Footprint::admits`] for signed coordinates; anything off the grid is inadmissible.
    pub fn admits_i(&self, grid: &OccupancyGrid, c: i64, r: i64) -> bool {
        grid.contains(c, r) && self.admits(grid, (c as usize, r as usize))
    }
}

/// Test fixtures shared by the planner's unit tests.
#[cfg(test)]
pub(crate) mod testutil {
    use crate::mapper::OccupancyGrid;

    /// An open grid of `cols × rows` cells of side `cell`.
    pub fn open(cols: usize, rows: usize, cell: f64) -> OccupancyGrid {
        OccupancyGrid::from_fn(cols, rows, cell, |_, _| true)
    }

    /// Whether the closed segment a–b meets the interior of blocked cell (c, r) shrunk by `eps`.
    pub fn segment_hits_box(
        a: [f64; 2],
        b: [f64; 2],
        cell: f64,
        (c, r): (usize, usize),
        eps: f64,
    ) -> bool {
        let (x0, x1) = (c as f64 * cell + eps, (c + 1) as f64 * cell - eps);
        let (y0, y1) = (r as f64 * cell + eps, (r + 1) as f64 * cell - eps);
        // Liang–Barsky clipping of the parametric segment against the box.
        let d = [b[0] - a[0], b[1] - a[1]];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-d[0], a[0] - x0),
            (d[0], x1 - a[0]),
            (-d[1], a[1] - y0),
            (d[1], y1 - a[1]),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
                if t0 > t1 {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_relaxation_admits_low_clearance_cells_only_near_its_points() {
        // 9×3 corridor of 1 m cells: every cell has clearance ≤ 1.5 m (edge distance).
        let g = OccupancyGrid::from_fn(9, 3, 1.0, |_, _| true);
        let fp = Footprint::new(1.6).unwrap();
        assert!(!fp.admits(&g, (4, 1)));
        let fp = fp.relaxed_at([0.5, 1.5], 1.2);
        assert!(fp.admits(&g, (0, 1)), "the point's own cell");
        assert!(fp.admits(&g, (1, 1)), "within 1.2 m");
        assert!(!fp.admits(&g, (2, 1)), "2 m away, clearance 1.5 m");
        assert!(!fp.admits_i(&g, -1, 1));
        assert!(Footprint::new(f64::NAN).is_err());
        assert!(Footprint::new(-0.1).is_err());
    }
}
