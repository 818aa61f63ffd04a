//! What the board shows and emits: every frame of a run is within the pressure limit before it
//! leaves, the summary counts time only at levels the bead really showed, and the "holdable"
//! level heights spread the display over what the board can hold.

use acoustics::{dequantise, QuantiseOptions, Quantised, RecordingLink};
use robots::Fleet;
use sim::board::Board as _;
use sim::run_loop::{run_loop, Team};
use sim::safety_supervisor::PressureCap;
use sim::scenario::Scenario;
use sim::twin::{RunOptions, Twin};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn every_frame_of_the_main_scenario_is_within_the_pressure_limit() {
    let file = root().join("scenarios/london-liverpool-edinburgh.toml");
    let (sc, map) = Scenario::load(&file).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans");
    let sc = twin.scenario();
    let lev = sc.levitation.clone().expect("levitation on");
    let frames = RecordingLink::default();
    let mut world = twin.sim_world(sc.seed).expect("world");
    let mut boards = twin
        .sim_boards(&world, sc.seed, |_| Box::new(frames.clone()))
        .expect("boards");
    let spec = twin.run_spec(RunOptions { telemetry: false });
    let mut team = Team {
        boards: boards
            .iter_mut()
            .map(|b| b.as_mut().map(|b| b as &mut dyn sim::board::Board))
            .collect(),
        fleet: &mut world as &mut dyn Fleet,
        policies: twin.policies(),
    };
    let out = run_loop(&spec, &mut team, None, |_, _| {}).expect("runs");
    assert!(out.records[0].waypoints.iter().all(|w| w.reached));
    // The controller's frames would exceed the limit on this route (581 Pa before the cap):
    // the cap must have acted, and no frame that left is above the limit.
    let capped = out
        .events
        .iter()
        .filter(|e| e.kind.name() == "safety")
        .count();
    assert!(capped >= 1, "{:?}", out.events);
    let cap = PressureCap::new(&sc.supervisor, &lev.board, &lev.model).expect("cap");
    let frames: Vec<Vec<u8>> = frames
        .recorded()
        .frames
        .into_iter()
        .map(|(_, f)| f)
        .collect();
    let n = lev.board.len();
    assert!(frames.len() > 1000, "{} frames", frames.len());
    let mut peak = 0.0f64;
    for f in frames.iter() {
        let mut phase = f[..n].to_vec();
        phase[0] -= 128; // the AcoustoBots flag on byte 0
        let q = Quantised {
            phase,
            amplitude: f[n..].to_vec(),
        };
        let acts = dequantise(&lev.board, &q, QuantiseOptions::default()).expect("decodes");
        peak = peak.max(cap.pressure(&acts));
    }
    println!("{} frames, peak {peak:.2} Pa", frames.len());
    assert!(
        peak <= sc.supervisor.pressure_limit * (1.0 + 1e-9),
        "peak {peak}"
    );
    let safety = out.records[0].safety.as_ref().expect("supervisor");
    assert!(
        (safety.peak_pressure - peak).abs() < 1e-6 * peak,
        "{}",
        safety.peak_pressure
    );
    drop(team);
    let report = boards[0].as_ref().expect("board").report();
    assert!(report.dropped.is_none());
}

#[test]
fn the_main_scenario_counts_time_only_at_levels_it_showed() {
    let file = root().join("scenarios/london-liverpool-edinburgh.toml");
    let (sc, map) = Scenario::load(&file).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans");
    let out = twin
        .run(1, RunOptions { telemetry: true }, |_, _| {})
        .expect("runs");
    let l = out.summary.robots[0].levitation.as_ref().expect("on");
    let shown: Vec<usize> = (0..l.level_heights.len())
        .filter(|&k| (l.level_heights[k] - l.level_commanded[k]).abs() < 1e-12)
        .collect();
    assert!(
        shown.len() < l.level_heights.len(),
        "some levels are substituted"
    );
    for (k, t) in l.fidelity.time_at_level.iter().enumerate() {
        if !shown.contains(&k) {
            assert_eq!(*t, 0.0, "L{} was never shown but has {t} s", k + 1);
        }
    }
    let total: f64 = l.fidelity.time_at_level.iter().sum();
    assert!((total - out.summary.sim_time).abs() < 0.02, "{total}");
    for row in &out.telemetry {
        let level = row.level.expect("level") - 1;
        assert!(shown.contains(&level), "row shows L{}", level + 1);
    }
    assert!(l.peak_pressure <= l.pressure_limit, "{}", l.peak_pressure);
}

#[test]
fn holdable_level_heights_spread_the_display_over_what_the_board_holds() {
    let text = std::fs::read_to_string(root().join("scenarios/london-liverpool-edinburgh.toml"))
        .expect("reads")
        .replace(
            "[rates]",
            "[levitation]\nlevel_heights = \"holdable\"\n\n[rates]",
        );
    let (sc, map) = Scenario::from_str(&text, "holdable.toml", root()).expect("loads");
    let lev = sc.levitation.clone().expect("on");
    let mut tm =
        acoustics::TrapModel::new(lev.board, lev.model, lev.particle, lev.controller.signature)
            .expect("model");
    let range = tm.holdable_range().expect("range").expect("holds");
    let twin = Twin::new(sc, &map).expect("plans");
    let out = twin
        .run(1, RunOptions { telemetry: false }, |_, _| {})
        .expect("runs");
    assert!(out.summary.success);
    let l = out.summary.robots[0].levitation.as_ref().expect("on");
    assert!(l.survived);
    let h = &l.level_heights;
    assert_eq!(
        h, &l.level_commanded,
        "every level holdable, none substituted"
    );
    assert!(h.windows(2).all(|w| w[1] > w[0] + 1e-3), "{h:?}");
    assert!((h[0] - 0.01).abs() < 1e-12);
    assert!(
        (h[h.len() - 1] - range.highest.height).abs() < 1e-12,
        "{h:?} vs {range:?}"
    );
    assert!(
        h[h.len() - 1] > 0.045,
        "reaches past the old 40 mm ceiling: {h:?}"
    );
    let shown = l
        .fidelity
        .time_at_level
        .iter()
        .filter(|&&t| t > 0.0)
        .count();
    assert!(
        shown >= 6,
        "the route shows many levels: {:?}",
        l.fidelity.time_at_level
    );
}

/// Two boards 0.3 m apart for 2 s, their clocks `ppm` apart in the pair given.
fn pair_offset(ppm: (f64, f64)) -> f64 {
    let text = format!(
        r#"
name = "two boards"
seed = 1
duration = 2.0
[task]
kind = "script"
[[robots]]
id = "a"
start_pose = [1.75, 0.95, 0.0]
script = [[0.0, 0.0, 0.0], [1.9, 0.0, 0.0]]
board_clock_ppm = {}
[[robots]]
id = "b"
start_pose = [1.75, 1.25, 0.0]
script = [[0.0, 0.0, 0.0], [1.9, 0.0, 0.0]]
board_clock_ppm = {}
[levitation]
fixed_height = 0.04
"#,
        ppm.0, ppm.1
    );
    let (sc, map) = Scenario::from_str(&text, "pair.toml", root()).expect("loads");
    let twin = Twin::new(sc, &map).expect("plans");
    let out = twin
        .run(1, RunOptions { telemetry: false }, |_, _| {})
        .expect("runs");
    let l = out.summary.robots[0].levitation.as_ref().expect("on");
    assert!(l.survived);
    l.max_trap_offset
}

#[test]
fn only_the_difference_of_two_boards_clocks_changes_what_a_bead_feels() {
    let same = pair_offset((0.0, 0.0));
    let both_off = pair_offset((30.0, 30.0));
    let apart = pair_offset((0.0, 30.0));
    println!("offsets: same {same:.6e}, both 30 ppm {both_off:.6e}, 30 ppm apart {apart:.6e}");
    assert_eq!(same, both_off, "a common offset changes nothing");
    assert_ne!(same, apart, "a difference makes the fields beat");
}
