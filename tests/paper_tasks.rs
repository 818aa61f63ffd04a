//! The paper's two tasks work at every seed: each shipped scenario succeeds over several seeds
//! with no robot pressed against the coast for more than a second; a robot driven into the coast
//! on purpose backs off, replans and reaches its goal; a coverage robot that can reach nothing
//! is reported as failed; and `acoustobots evaluate` writes the table as JSON and PNG.

use rayon::prelude::*;
use robots::Fleet;
use sim::events::{EventKind, Recovery};
use sim::planner::PlannerConfig;
use sim::policy_node::{FollowerConfig, GiveWay, Policy, WaypointFollower};
use sim::recovery::{Recovering, RecoveryConfig, Replanner};
use sim::run_loop::{run_loop, Team};
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// Seeds of a scenario run in parallel; their summaries in seed order.
fn run_seeds(file: &str, seeds: std::ops::RangeInclusive<u64>) -> Vec<sim::twin::RunSummary> {
    let (sc, map) = Scenario::load(&root().join(file)).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans (and loads a policy's weights)");
    seeds
        .into_par_iter()
        .map(|seed| {
            let run = twin.run(seed, RunOptions { telemetry: false }, |_, _| {});
            run.expect("runs").summary
        })
        .collect()
}

/// A few seeds of each shipped scenario (`acoustobots evaluate` runs 20; docs/scenarios.md gives them).
#[test]
fn every_shipped_scenario_succeeds_over_several_seeds() {
    for file in sim::cli::evaluate_cmd::SHIPPED {
        for s in run_seeds(file, 1..=3) {
            assert!(s.success, "{file} seed {}: {:#?}", s.seed, s.robots);
            for r in &s.robots {
                assert_eq!(r.collisions, 0, "{file} seed {} robot {}", s.seed, r.id);
                assert!(r.longest_blocked <= 1.0, "{file} seed {}: {}", s.seed, r.id);
            }
        }
    }
}

/// The ten-robot fleet: every target city reached, no collision, every bead held through the
/// neighbours' fields, and interference on for most pairs, as the scenario says (64 of the 90
/// ordered pairs start within 1.5 m, the range's fade).
#[test]
fn the_ten_robot_fleet_covers_its_cities_and_keeps_every_bead() {
    for s in run_seeds("scenarios/fleet-ten-robots.toml", 1..=2) {
        assert!(s.success, "seed {}: {:#?}", s.seed, s.coverage);
        assert_eq!(s.robots.len(), 10);
        let mut felt = 0.0;
        for r in &s.robots {
            assert_eq!(r.collisions, 0, "seed {} robot {}", s.seed, r.id);
            let lev = r.levitation.as_ref().expect("levitation is on");
            assert!(
                lev.survived,
                "seed {} robot {}: {:?}",
                s.seed, r.id, lev.dropped
            );
            // Every bead feels some neighbour; none more than the nine there are.
            assert!(
                (1.0..=9.0).contains(&lev.neighbours_felt),
                "seed {} robot {}: {}",
                s.seed,
                r.id,
                lev.neighbours_felt
            );
            felt += lev.neighbours_felt;
        }
        assert!(felt > 45.0, "seed {}: {felt} of 90 pairs felt", s.seed);
    }
}

const INTO_THE_SEA: &str = r#"
name = "into the sea"
seed = 2
duration = 60.0
[task]
kind = "route"
[[robots]]
id = "r1"
start = "Cardiff"
heading_deg = 180.0
route = ["Bristol"]
[levitation]
enabled = false
"#;

#[test]
fn a_robot_driven_into_the_coast_backs_off_replans_and_reaches_its_goal() {
    let (sc, map) = Scenario::from_str(INTO_THE_SEA, "sea.toml", Path::new(".")).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans");
    let sc = twin.scenario();
    let r = &sc.robots[0];
    let goal = twin.routes()[0][0].approach;
    // A path west into the Bristol Channel first (x < 1.3 m is sea on this row), then to Bristol.
    let bad = vec![r.start.xy(), [1.0, r.start.y], goal];
    let cfg = FollowerConfig::for_limits(r.profile.v_max, r.profile.w_max);
    let follower = WaypointFollower::new(cfg, bad, &[2], vec![0.1]);
    let replanner = Replanner {
        grid: Arc::new(map.grid.clone()),
        config: PlannerConfig::new(r.profile.footprint_radius + sc.clearance_margin),
    };
    let policy = Recovering::new(
        follower,
        cfg,
        vec![goal],
        vec![0.1],
        replanner,
        RecoveryConfig::default(),
    );
    let mut world = twin.sim_world(2).expect("world");
    let spec = twin.run_spec(RunOptions { telemetry: true });
    let policies: Vec<Box<dyn Policy>> = vec![Box::new(GiveWay {
        inner: policy,
        index: 0,
        reach: 0.5,
    })];
    let mut team = Team {
        fleet: &mut world as &mut dyn Fleet,
        boards: vec![None],
        policies,
    };
    let out = run_loop(&spec, &mut team, None, |_, _| {}).expect("runs");
    let steps: Vec<&Recovery> = out
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Recovery { action, .. } => Some(action),
            _ => None,
        })
        .collect();
    assert!(
        out.events
            .iter()
            .any(|e| matches!(e.kind, EventKind::Contact { .. })),
        "it did hit the coast: {:?}",
        out.events
    );
    assert!(
        matches!(steps.first(), Some(Recovery::BackingOff)),
        "{steps:?}"
    );
    assert!(
        steps
            .iter()
            .any(|s| matches!(s, Recovery::Replanned { .. })),
        "{steps:?}"
    );
    assert!(
        !steps.iter().any(|s| matches!(s, Recovery::GaveUp { .. })),
        "{:#?}",
        out.events
    );
    let rec = &out.records[0];
    assert!(
        rec.waypoints[0].reached,
        "reached Bristol: {:?}",
        out.events
    );
    assert!(rec.finish.is_some());
    assert!(
        rec.longest_blocked <= 1.0,
        "pressed {} s",
        rec.longest_blocked
    );
    // Every row after the recovery is off the coast by the body radius, less rapier's contact
    // tolerance.
    let t_replan = out
        .events
        .iter()
        .find(|e| {
            matches!(
                e.kind,
                EventKind::Recovery {
                    action: Recovery::Replanned { .. },
                    ..
                }
            )
        })
        .map_or(0.0, |e| e.t);
    for row in out.telemetry.iter().filter(|r| r.t > t_replan) {
        let room = map.grid.clearance_at([row.x, row.y]);
        assert!(
            room >= r.profile.footprint_radius - 0.002,
            "{room} at t = {}",
            row.t
        );
    }
}

const STRANDED: &str = r#"
name = "one robot across the sea"
seed = 1
duration = 60.0
[task]
kind = "coverage"
targets = ["Birmingham", "Leicester"]
budget = 4.0
[[robots]]
id = "gb"
start = "London"
[[robots]]
id = "ni"
start_pose = [0.75, 1.75, 0.0]   # Northern Ireland: the body fits, but no target is there
[levitation]
enabled = false
"#;

#[test]
fn a_coverage_robot_that_can_reach_no_target_is_reported_as_failed() {
    let (sc, map) = Scenario::from_str(STRANDED, "stranded.toml", Path::new(".")).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans");
    let s = twin
        .run(1, RunOptions { telemetry: false }, |_, _| {})
        .expect("runs")
        .summary;
    let ni = s.robots.iter().find(|r| r.id == "ni").expect("ni");
    let gb = s.robots.iter().find(|r| r.id == "gb").expect("gb");
    assert!(!ni.success, "stranded in Northern Ireland");
    assert!(gb.success && gb.waypoints.iter().all(|w| w.reached));
    assert!(
        s.notes.iter().any(|n| n.contains("`ni` can reach none")),
        "{:?}",
        s.notes
    );
}

#[test]
fn evaluate_writes_the_table_as_json_and_png() {
    let out = std::env::temp_dir().join(format!("acoustobots-eval-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_acoustobots"))
        .current_dir(root())
        .args([
            "evaluate",
            "scenarios/london-liverpool-edinburgh.toml",
            "--seeds",
            "2",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains("London → Liverpool → Edinburgh") && text.contains("100 %"),
        "{text}"
    );
    let json = std::fs::read_to_string(out.join("evaluation.json")).expect("json");
    let e: sim::cli::evaluate_cmd::Evaluation = serde_json::from_str(&json).expect("reads back");
    let row = &e.rows[0];
    assert_eq!((row.trials, row.seeds, row.robots), (2, [1, 2], 1));
    assert_eq!(row.success_rate, 1.0);
    assert!(row.path_length > 1.5 && row.time > 5.0, "{row:?}");
    let png = std::fs::read(out.join("evaluation.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&out);
}
