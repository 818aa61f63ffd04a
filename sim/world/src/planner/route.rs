//! The route task's planner: legs between consecutive waypoints, each an A* cell path turned into
//! a floor polyline and smoothed by line of sight.

use serde::Serialize;

use super::astar::{astar, CostModel};
use super::smoothing::{path_length, smooth};
use super::{Endpoint, Footprint, PlanError};
use crate::mapper::{Cell, OccupancyGrid};

/// How legs are planned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct PlannerConfig {
    /// ρ (m): the robot's footprint radius; it may only occupy cells of clearance ≥ ρ.
    pub footprint_radius: f64,
    /// R (m): near each end of a leg, free cells whose centre lies within R of the end point are
    /// admissible whatever their clearance (see [`Footprint`]). `None` means ρ + one cell size:
    /// enough to reach a city in a coast cell from the nearest cells where the body fits, but no
    /// licence to drive along the coast elsewhere.
    pub relax_radius: Option<f64>,
    /// The soft cost preferring cells far from the coast.
    pub cost: CostModel,
}

impl PlannerConfig {
    /// Defaults for a robot of footprint radius `footprint_radius`.
    pub fn new(footprint_radius: f64) -> Self {
        Self {
            footprint_radius,
            relax_radius: None,
            cost: CostModel::default(),
        }
    }

    /// R, with the default filled in for `grid`.
    pub fn relax_radius_for(&self, grid: &OccupancyGrid) -> f64 {
        self.relax_radius
            .unwrap_or(self.footprint_radius + grid.cell_size())
            .max(0.0)
    }

    /// The footprint rule of a leg from `from` to `to`: ρ, relaxed within R of both ends.
    pub fn leg_footprint(
        &self,
        grid: &OccupancyGrid,
        from: [f64; 2],
        to: [f64; 2],
    ) -> Result<Footprint, PlanError> {
        let r = self.relax_radius_for(grid);
        Ok(Footprint::new(self.footprint_radius)?
            .relaxed_at(from, r)
            .relaxed_at(to, r))
    }
}

/// One leg of a route, from one waypoint (or the start) to the next.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RouteLeg {
    pub from: [f64; 2],
    pub to: [f64; 2],
    /// The A* cell path, from the cell holding `from` to the cell holding `to`.
    pub cells: Vec<Cell>,
    /// The smoothed polyline (m): `from`, the kept cell centres, `to`.
    pub points: Vec<[f64; 2]>,
    /// Length of `points` (m).
    pub length: f64,
}

/// A route through waypoints in order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoutePlan {
    pub legs: Vec<RouteLeg>,
    /// Total length (m), the sum of the legs'.
    pub length: f64,
}

impl RoutePlan {
    /// The whole route as one polyline: the legs joined, each joint point once.
    pub fn polyline(&self) -> Vec<[f64; 2]> {
        let mut out: Vec<[f64; 2]> = Vec::new();
        for leg in &self.legs {
            let skip = usize::from(!out.is_empty());
            out.extend(leg.points.iter().skip(skip));
        }
        out
    }

    /// For each waypoint, the index in [`RoutePlan::polyline`] of the point where its leg ends.
    pub fn waypoint_indices(&self) -> Vec<usize> {
        let mut at = 0usize;
        self.legs
            .iter()
            .map(|leg| {
                at += leg.points.len() - 1;
                at
            })
            .collect()
    }
}

fn locate(grid: &OccupancyGrid, which: Endpoint, point: [f64; 2]) -> Result<Cell, PlanError> {
    let cell = grid
        .cell_at(point)
        .ok_or(PlanError::OffFloor { which, point })?;
    if grid.is_free(cell) {
        Ok(cell)
    } else {
        Err(PlanError::Blocked { which, point, cell })
    }
}

/// Plans one leg: A* from the cell holding `from` to the cell holding `to` under `config`
/// (footprint relaxed within R of both ends), then the polyline `from`, centres of the
/// intermediate cells, `to`, smoothed by line of sight under the same footprint rule.
pub fn plan_leg(
    grid: &OccupancyGrid,
    config: &PlannerConfig,
    from: [f64; 2],
    to: [f64; 2],
) -> Result<RouteLeg, PlanError> {
    let footprint = config.leg_footprint(grid, from, to)?;
    let start = locate(grid, Endpoint::Start, from)?;
    let goal = locate(grid, Endpoint::Goal, to)?;
    let cells = astar(grid, &footprint, &config.cost, start, goal)?;
    let mut raw = Vec::with_capacity(cells.len() + 1);
    raw.push(from);
    raw.extend(
        cells
            .iter()
            .skip(1)
            .take(cells.len().saturating_sub(2))
            .map(|&c| grid.cell_center(c)),
    );
    raw.push(to);
    let points = smooth(grid, &footprint, &raw);
    let length = path_length(&points);
    Ok(RouteLeg {
        from,
        to,
        cells,
        points,
        length,
    })
}

/// The route task with default planning ([`PlannerConfig::new`]): legs from `start` through
/// `waypoints` in order, each planned by [`plan_leg`].
pub fn plan_route(
    grid: &OccupancyGrid,
    footprint_radius: f64,
    start: [f64; 2],
    waypoints: &[[f64; 2]],
) -> Result<RoutePlan, PlanError> {
    plan_route_with(
        grid,
        &PlannerConfig::new(footprint_radius),
        start,
        waypoints,
    )
}

/// [`plan_route`] with an explicit configuration. A failing leg is reported as
/// [`PlanError::Leg`] with its index (0 for start → first waypoint) and the underlying reason.
pub fn plan_route_with(
    grid: &OccupancyGrid,
    config: &PlannerConfig,
    start: [f64; 2],
    waypoints: &[[f64; 2]],
) -> Result<RoutePlan, PlanError> {
    Footprint::new(config.footprint_radius)?;
    let mut legs = Vec::with_capacity(waypoints.len());
    let mut from = start;
    for (leg, &to) in waypoints.iter().enumerate() {
        let planned = plan_leg(grid, config, from, to).map_err(|e| PlanError::Leg {
            leg,
            from,
            to,
            source: Box::new(e),
        })?;
        legs.push(planned);
        from = to;
    }
    let length = legs.iter().map(|l| l.length).sum();
    Ok(RoutePlan { legs, length })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::smoothing::{line_of_sight, resample_spacing};
    use crate::planner::testutil::segment_hits_box;

    /// A blocky island: land inside, sea on the border and a bay biting in from the east.
    fn island() -> OccupancyGrid {
        OccupancyGrid::from_text(
            "\
####################
#..................#
#..................#
#.......############
#.......############
#..................#
#..................#
#..................#
####################
",
            0.1,
        )
    }

    #[test]
    fn route_goes_round_the_bay_in_order_and_is_smoothed() {
        let g = island();
        // North-east corner → south-east corner → north-west: the bay lies in between.
        let a = g.cell_center((18, 7));
        let b = g.cell_center((18, 1));
        let c = g.cell_center((1, 7));
        let plan = plan_route(&g, 0.0, a, &[b, c]).unwrap();
        assert_eq!(plan.legs.len(), 2);
        assert_eq!(plan.legs[0].points[0], a);
        assert_eq!(*plan.legs[0].points.last().unwrap(), b);
        assert_eq!(*plan.legs[1].points.last().unwrap(), c);
        let poly = plan.polyline();
        assert_eq!(poly[0], a);
        assert_eq!(*poly.last().unwrap(), c);
        assert_eq!(
            plan.waypoint_indices().last().copied(),
            Some(poly.len() - 1)
        );
        assert_eq!(poly[plan.waypoint_indices()[0]], b);
        // The straight line a → b crosses the bay, so leg 0 bends round it.
        assert!(plan.legs[0].points.len() >= 3);
        assert!(plan.legs[0].length > 0.6);
        // Smoothing removed most of the cells' corners.
        assert!(plan.legs[0].points.len() < plan.legs[0].cells.len());
        let blocked: Vec<_> = g.blocked_cells().collect();
        for w in poly.windows(2) {
            for &bc in &blocked {
                assert!(!segment_hits_box(w[0], w[1], 0.1, bc, 1e-9));
            }
        }
        assert!((plan.length - crate::planner::path_length(&poly)).abs() < 1e-9);
        let dense = resample_spacing(&poly, 0.05);
        assert_eq!(dense[0], a);
    }

    #[test]
    fn coastal_goal_is_reached_only_through_the_relaxation() {
        // A 0.1 m corridor 5 cells tall; the goal sits in a cell next to the sea (clearance
        // 0.05 m), the start in the middle row (clearance 0.25 m).
        let g = OccupancyGrid::from_fn(30, 5, 0.1, |_, _| true);
        let start = g.cell_center((2, 2));
        let goal = g.cell_center((27, 0));
        let mut cfg = PlannerConfig::new(0.2);
        cfg.relax_radius = Some(0.0);
        // Without relaxation only the goal cell itself is allowed, and its neighbours are too
        // close to the edge for 0.2 m, except the middle row. Row 0 → row 2 needs row 1 (0.15 m).
        let err = plan_route_with(&g, &cfg, start, &[goal]).unwrap_err();
        assert!(
            matches!(
                err,
                PlanError::Leg { leg: 0, ref source, .. } if matches!(**source, PlanError::TooNarrow { .. })
            ),
            "{err}"
        );
        // With the default R = ρ + cell = 0.3 m it works, and only cells near the goal (or the
        // start) have clearance below ρ.
        let plan = plan_route(&g, 0.2, start, &[goal]).unwrap();
        let leg = &plan.legs[0];
        for &cell in &leg.cells {
            let q = g.cell_center(cell);
            let near = |p: [f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]) <= 0.3 + 1e-9;
            assert!(
                g.clearance(cell) >= 0.2 - 1e-9 || near(goal) || near(start),
                "{cell:?}"
            );
        }
        let fp = cfg_default_fp(&g, start, goal);
        for w in leg.points.windows(2) {
            assert!(line_of_sight(&g, &fp, w[0], w[1]));
        }
    }

    fn cfg_default_fp(g: &OccupancyGrid, a: [f64; 2], b: [f64; 2]) -> Footprint {
        PlannerConfig::new(0.2).leg_footprint(g, a, b).unwrap()
    }

    #[test]
    fn bad_endpoints_are_named() {
        let g = island();
        let land = g.cell_center((2, 2));
        let sea = g.cell_center((15, 4));
        let err = plan_route(&g, 0.0, land, &[land, sea]).unwrap_err();
        assert!(
            matches!(
                err,
                PlanError::Leg { leg: 1, ref source, .. }
                    if matches!(**source, PlanError::Blocked { which: Endpoint::Goal, cell: (15, 4), .. })
            ),
            "{err}"
        );
        let err = plan_route(&g, 0.0, [-1.0, 0.5], &[land]).unwrap_err();
        assert!(err.to_string().contains("off the floor"), "{err}");
        assert!(matches!(
            plan_route(&g, -1.0, land, &[land]),
            Err(PlanError::BadRadius(_))
        ));
        let empty = plan_route(&g, 0.1, land, &[]).unwrap();
        assert!(empty.legs.is_empty() && empty.length == 0.0 && empty.polyline().is_empty());
    }

    #[test]
    fn same_cell_leg_is_a_straight_segment() {
        let g = island();
        let plan = plan_route(&g, 0.0, [0.52, 0.52], &[[0.58, 0.55]]).unwrap();
        assert_eq!(plan.legs[0].points, vec![[0.52, 0.52], [0.58, 0.55]]);
    }
}
