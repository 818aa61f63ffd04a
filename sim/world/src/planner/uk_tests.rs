//! The planners on the real UK floor map (the committed assets, embedded in the binary).

use super::testutil::segment_hits_box;
use super::*;
use crate::mapper::FloorMap;

const BURGER: f64 = 0.10;
const WAFFLE: f64 = 0.22;

fn uk() -> FloorMap {
    FloorMap::uk().expect("the committed UK map loads")
}

fn at(map: &FloorMap, name: &str) -> [f64; 2] {
    map.city(name)
        .unwrap_or_else(|| panic!("{name} in the city table"))
        .pos
}

#[test]
fn london_liverpool_edinburgh_on_land_for_a_burger() {
    let map = uk();
    let g = &map.grid;
    let stops = [at(&map, "Liverpool"), at(&map, "Edinburgh")];
    let plan = plan_route(g, BURGER, at(&map, "London"), &stops).unwrap();
    assert_eq!(plan.legs.len(), 2);
    let poly = plan.polyline();
    assert_eq!(poly[plan.waypoint_indices()[0]], stops[0]);
    assert_eq!(*poly.last().unwrap(), stops[1]);
    let blocked: Vec<_> = g.blocked_cells().collect();
    for w in poly.windows(2) {
        for &b in &blocked {
            assert!(
                !segment_hits_box(w[0], w[1], g.cell_size(), b, 1e-9),
                "{w:?} crosses sea cell {b:?}"
            );
        }
    }
    // The body fits everywhere except within R = ρ + one cell of a leg's ends.
    let r = PlannerConfig::new(BURGER).relax_radius_for(g);
    for leg in &plan.legs {
        for &cell in &leg.cells {
            let q = g.cell_center(cell);
            let near = |p: [f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]) <= r + 1e-9;
            assert!(g.clearance(cell) >= BURGER - 1e-9 || near(leg.from) || near(leg.to));
        }
        let crow = (leg.to[0] - leg.from[0]).hypot(leg.to[1] - leg.from[1]);
        assert!(leg.length >= crow - 1e-9 && leg.length < 1.5 * crow);
    }
}

#[test]
fn errors_on_the_uk_map_say_why() {
    let map = uk();
    let london = at(&map, "London");
    // Northern Ireland is another island.
    let err = plan_route(&map.grid, BURGER, london, &[at(&map, "Belfast")]).unwrap_err();
    assert!(matches!(
        err,
        PlanError::Leg { ref source, .. } if matches!(**source, PlanError::Disconnected { .. })
    ));
    // A Waffle Pi (0.22 m) does not fit through the Scottish lowlands on a 10 cm grid.
    let err = plan_route(&map.grid, WAFFLE, london, &[at(&map, "Edinburgh")]).unwrap_err();
    assert!(matches!(
        err,
        PlanError::Leg { ref source, .. } if matches!(**source, PlanError::TooNarrow { .. })
    ));
}

#[test]
fn two_burgers_cover_eight_cities_within_the_budget() {
    let map = uk();
    let g = &map.grid;
    let w = map.population().gradient_magnitudes();
    let names = [
        "Birmingham",
        "Manchester",
        "Leeds",
        "Glasgow",
        "Cardiff",
        "Newcastle upon Tyne",
        "Bristol",
        "Edinburgh",
    ];
    let targets: Vec<[f64; 2]> = names.iter().map(|n| at(&map, n)).collect();
    let robots = [
        CoverageRobot {
            start: at(&map, "London"),
            footprint_radius: BURGER,
        },
        CoverageRobot {
            start: at(&map, "Liverpool"),
            footprint_radius: BURGER,
        },
    ];
    let p = CoverageProblem {
        grid: g,
        robots: &robots,
        targets: &targets,
        weights: w.values(),
        budget: Budget::total(3.0),
    };
    let cfg = CoverageConfig::default();
    let plan = plan_coverage(&p, &cfg).unwrap();
    let base = baseline_plan(&p, &cfg).unwrap();
    assert!(plan.success, "{plan:?}");
    assert!(plan.budget_used <= 3.0 + 1e-9);
    assert!(plan.conflicts.is_empty());
    assert!(plan.coverage_fraction > 0.0 && plan.coverage_fraction <= 1.0);
    assert!(
        plan.reached.len() > base.reached.len()
            || (plan.reached.len() == base.reached.len() && plan.coverage >= base.coverage)
    );
}
