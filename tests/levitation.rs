//! The coupled twin's levitation: holding at rest, hard stops, the supervisor's gate, determinism
//! across thread counts and finite telemetry. Scenarios are built in memory and run through the
//! public API (`Scenario::from_str`, `Twin::run`).

use acoustics::{Acoustic, Board, DropCause, Particle, Signature, TrapModel};
use rayon::prelude::*;
use sim::events::{EventKind, Safety};
use sim::scenario::Scenario;
use sim::telemetry_logger::TelemetryRow;
use sim::twin::{RunOptions, RunOutput, Twin};
use std::path::Path;

/// Open land in the Midlands, heading east: 0.6 m of land ahead.
const START: &str = "start_pose = [1.75, 0.95, 0.0]";

fn scenario(body: &str) -> String {
    format!("name = \"lev\"\nseed = 3\n{body}")
}

fn run(text: &str) -> RunOutput {
    let (sc, map) = Scenario::from_str(text, "test.toml", Path::new(".")).expect("scenario loads");
    let seed = sc.seed;
    let twin = Twin::new(sc, &map).expect("twin builds");
    twin.run(seed, RunOptions { telemetry: true }, |_, _| {})
        .expect("run")
}

fn lev(out: &RunOutput) -> &sim::twin::LevitationSummary {
    out.summary.robots[0]
        .levitation
        .as_ref()
        .expect("levitation is on by default")
}

/// The planner's report for a height with the default board and bead.
fn report(h: f64) -> acoustics::HeightReport {
    let mut m = TrapModel::new(
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle::preset("eps-1mm").unwrap(),
        Signature::default(),
    )
    .unwrap();
    m.report(h).unwrap()
}

#[test]
fn a_robot_at_rest_keeps_its_bead_at_every_holdable_level() {
    for h in [0.01, 0.02, 0.03, 0.04] {
        // [0, 0, 0.001] quantises to a standstill but is no stop, so the run lasts until 5 s.
        let out = run(&scenario(&format!(
            "duration = 6.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.0, 0.001], [5.0, 0.0, 0.0]]\n[levitation]\nfixed_height = {h}\n"
        )));
        let l = lev(&out);
        assert!(out.summary.sim_time >= 5.0);
        assert!(l.survived, "{h} m: dropped: {:?}", l.dropped);
        // Over the last second the bead sits at its height (mean within 1 mm; the lightly damped
        // axial mode rings under the controller's noisy feedback, so single samples wander).
        let last: Vec<f64> = out
            .telemetry
            .iter()
            .filter(|r| r.t > 4.0)
            .filter_map(|r| r.bead_h)
            .collect();
        let mean = last.iter().sum::<f64>() / last.len() as f64;
        assert!((mean - h).abs() < 1e-3, "{h} m: bead at {mean} on average");
        assert!(l.fidelity.within_5mm > 0.99, "{h} m: {:?}", l.fidelity);
    }
}

#[test]
fn twenty_seconds_at_rest_at_the_top_holdable_level() {
    // A script that only ends (stops) at 20 s keeps the run going for 20 s at rest.
    let out = run(&scenario(&format!(
        "duration = 21.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.0, 0.001], [20.0, 0.0, 0.0]]\n[levitation]\nfixed_height = 0.04\n"
    )));
    let l = lev(&out);
    assert!(
        out.summary.sim_time >= 20.0,
        "ran {} s",
        out.summary.sim_time
    );
    assert!(l.survived, "dropped: {:?}", l.dropped);
    let hs: Vec<f64> = out
        .telemetry
        .iter()
        .filter(|r| r.t > 5.0)
        .filter_map(|r| r.bead_h)
        .collect();
    let (lo, hi) = hs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &h| {
            (a.min(h), b.max(h))
        });
    // The display promises ±5 mm; at rest it does far better, ±2.5 mm over 15 s.
    assert!(
        lo > 0.04 - 2.5e-3 && hi < 0.04 + 2.5e-3,
        "bead height wandered over [{lo}, {hi}]"
    );
    assert!(l.fidelity.within_5mm > 0.999, "{:?}", l.fidelity);
}

#[test]
fn unholdable_levels_are_never_commanded_and_the_run_says_so() {
    let out = run(&scenario(&format!(
        "duration = 2.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.0, 0.0]]\n[levitation]\nfixed_height = 0.08\n"
    )));
    assert!(
        !report(0.08).holdable,
        "the planner should find 8 cm unholdable with the defaults"
    );
    let l = lev(&out);
    assert!(l.level_commanded[7] < 0.08 && l.level_commanded.iter().all(|&h| report(h).holdable));
    assert!(out
        .telemetry
        .iter()
        .all(|r| r.cmd_h.unwrap() <= 0.04 + 1e-12));
    assert!(
        out.summary
            .notes
            .iter()
            .any(|n| n.contains("cannot be held")),
        "{:?}",
        out.summary.notes
    );
}

/// Largest horizontal distance between the bead and the board centre (the trap's axis).
fn max_lateral_offset(rows: &[TelemetryRow]) -> f64 {
    rows.iter()
        .filter_map(|r| Some((r.bead_x? - r.x).hypot(r.bead_y? - r.y)))
        .fold(0.0, f64::max)
}

#[test]
fn hard_stops_with_and_without_a_jerk_limit_are_explained_by_the_lateral_hold() {
    let stop = |overrides: &str| {
        run(&scenario(&format!(
            "duration = 4.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.22, 0.0], [2.0, 0.0, 0.0]]\n[robots.overrides]\n{overrides}\n[levitation]\nfixed_height = 0.04\n"
        )))
    };
    let limited = stop("lin_jerk_max = 10.0");
    // "No jerk limit" and a 25 m/s² brake: the robot stops from 0.22 m/s in one 10 ms step.
    let unlimited = stop("lin_jerk_max = 1e9\nlin_acc_max = 25.0");
    let peak_acc = |o: &RunOutput| o.telemetry.iter().map(|r| r.acc.abs()).fold(0.0, f64::max);
    let (a_lim, a_hard) = (peak_acc(&limited), peak_acc(&unlimited));
    assert!(
        a_lim <= 2.5 + 1e-9 && a_hard > 20.0,
        "peak decelerations {a_lim} and {a_hard}"
    );
    let rep = report(0.04);
    let hold = rep.accel_lateral.unwrap()[0];
    // Both decelerations are far below the lateral hold, so both beads survive…
    assert!(a_hard < hold, "hold {hold} m/s²");
    assert!(lev(&limited).survived && lev(&unlimited).survived);
    // …and each is displaced about as far as its deceleration over the trap's lateral stiffness
    // predicts (m·a/k quasi-static; up to twice that for a step in acceleration).
    let m = Particle::preset("eps-1mm").unwrap().mass();
    let kx = rep.stiffness.unwrap()[0];
    let (d_lim, d_hard) = (
        max_lateral_offset(&limited.telemetry),
        max_lateral_offset(&unlimited.telemetry),
    );
    assert!(
        d_hard > d_lim,
        "a harder stop must displace the bead more: {d_hard} vs {d_lim}"
    );
    assert!(
        d_hard <= 2.0 * m * a_hard / kx + 5e-5,
        "offset {d_hard} m vs predicted ≤ {}",
        2.0 * m * a_hard / kx
    );
    assert!(
        d_hard >= 0.3 * m * a_hard / kx,
        "offset {d_hard} m too small for m·a/k = {}",
        m * a_hard / kx
    );
    // The summary's offset from the trap is taken at every bead step: at least what the 100 Hz
    // telemetry saw, and within the same bound (plus the bead's 0.1 mm height dead band).
    let at_steps = lev(&unlimited).max_trap_offset;
    assert!(
        at_steps >= d_hard - 1e-9 && at_steps <= 2.0 * m * a_hard / kx + 1.5e-4,
        "per-step offset {at_steps} m against sampled {d_hard} m"
    );
}

const BUMP: &str = "[floor]\nbumps = [{ at = [2.05, 0.95], height = 0.008, radius = 0.01 }]\n";

fn bump_run(gate: bool) -> RunOutput {
    run(&scenario(&format!(
        "duration = 4.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.22, 0.0], [3.0, 0.0, 0.0]]\n[levitation]\nfixed_height = 0.04\n{BUMP}[supervisor]\ngate = {gate}\n"
    )))
}

#[test]
fn the_supervisors_gate_prevents_a_drop_that_happens_without_it() {
    let free = bump_run(false);
    let gated = bump_run(true);
    let l = lev(&free);
    let d = l
        .dropped
        .as_ref()
        .expect("an 8 mm cable cover at full speed drops a 4 cm bead");
    // It fell where the bump is.
    assert!((d.at[0] - 2.05).abs() < 0.02, "dropped at {:?}", d.at);
    assert!(
        l.min_margin < 0.0,
        "the supervisor predicted the overload: margin {}",
        l.min_margin
    );
    let g = lev(&gated);
    assert!(g.survived, "gated run dropped: {:?}", g.dropped);
    assert!(g.interventions >= 1);
    // It crossed the bump (and so slowly enough), not stopped short of it.
    let crossed = gated.telemetry.iter().any(|r| r.x > 2.06);
    let v_at_bump = gated
        .telemetry
        .iter()
        .filter(|r| (r.x - 2.05).abs() < 0.01)
        .map(|r| r.v)
        .fold(0.0, f64::max);
    assert!(
        crossed && v_at_bump < 0.2,
        "crossed {crossed}, speed on the bump {v_at_bump}"
    );
    assert!(gated.events.iter().any(|e| matches!(
        e.kind,
        EventKind::Safety {
            action: Safety::Slowed { .. }
        }
    )));
}

#[test]
fn same_scenario_and_seed_give_identical_telemetry_whatever_the_thread_count() {
    let text = scenario(&format!(
        "duration = 3.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.2, 0.5], [2.0, 0.0, 0.0]]\n[floor]\nvibration = {{ rms = 0.0002 }}\n"
    ));
    let (sc, map) = Scenario::from_str(&text, "t.toml", Path::new(".")).unwrap();
    let twin = Twin::new(sc, &map).unwrap();
    let trials = |threads: usize| -> Vec<Vec<TelemetryRow>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            (0..4u64)
                .into_par_iter()
                .map(|s| {
                    twin.run(s, RunOptions::default(), |_, _| {})
                        .unwrap()
                        .telemetry
                })
                .collect()
        })
    };
    let (one, two) = (trials(1), trials(2));
    assert_eq!(one, two);
    assert_ne!(one[0], one[1], "different seeds must differ (noise)");
}

#[test]
fn no_nan_reaches_the_telemetry() {
    let out = run(&std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/london-liverpool-edinburgh.toml"),
    )
    .unwrap());
    assert!(!out.telemetry.is_empty());
    for r in &out.telemetry {
        let mut vals = vec![
            r.t,
            r.x,
            r.y,
            r.theta,
            r.cmd_v,
            r.cmd_w,
            r.v,
            r.w,
            r.acc,
            r.ang_acc,
            r.wheel_left,
            r.wheel_right,
            r.odom_x,
            r.odom_y,
            r.odom_theta,
            r.est_x,
            r.est_y,
            r.phi,
        ];
        vals.extend(
            [
                r.bead_x, r.bead_y, r.bead_z, r.bead_h, r.target_h, r.cmd_h, r.focus_z, r.margin,
                r.pressure,
            ]
            .into_iter()
            .flatten(),
        );
        assert!(
            vals.iter().all(|v| v.is_finite()),
            "non-finite value at t = {}: {r:?}",
            r.t
        );
        assert!(r.bead_x.is_some() && r.flags.is_some());
    }
}

/// Robot `a`'s bead heights over a short rest, with robot `b` parked `gap` m to its north.
fn heights_beside(gap: Option<f64>) -> Vec<f64> {
    let other = gap.map_or(String::new(), |g| {
        format!("[[robots]]\nid = \"b\"\nstart_pose = [1.75, {}, 0.0]\nscript = [[0.0, 0.0, 0.001], [1.0, 0.0, 0.0]]\n", 0.95 + g)
    });
    let out = run(&scenario(&format!(
        "duration = 1.5\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.0, 0.001], [1.0, 0.0, 0.0]]\n{other}[levitation]\nfixed_height = 0.03\nneighbour_range = 0.3\n"
    )));
    out.telemetry
        .iter()
        .filter(|r| r.robot == "a")
        .filter_map(|r| r.bead_h)
        .collect()
}

#[test]
fn a_bead_feels_the_boards_of_robots_within_range_and_only_those() {
    // With `neighbour_range = 0.3`: boards add in full within 0.3 m, fade out by 0.45 m.
    let alone = heights_beside(None);
    // 0.25 m apart (bodies 5 cm apart): b's board adds to a's field.
    let near = heights_beside(Some(0.25));
    // 0.5 m apart: beyond 1.5 × the range, a's bead is exactly as if alone.
    let far = heights_beside(Some(0.5));
    assert_eq!(alone.len(), near.len());
    assert_eq!(alone, far, "a board out of range must change nothing");
    let diff = alone
        .iter()
        .zip(&near)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(diff > 0.0, "a board 25 cm away must add its field");
    // …but at 25 cm its far field is small against the trap's own: sub-millimetre effect.
    assert!(diff < 1e-3, "neighbour moved the bead by {diff} m");
}

fn route_with(levitation: &str) -> RunOutput {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/london-liverpool-edinburgh.toml"),
    )
    .unwrap();
    run(&text.replace("[rates]", &format!("[levitation]\n{levitation}\n\n[rates]")))
}

/// The bead's height at every telemetry row.
fn heights(out: &RunOutput) -> Vec<f64> {
    out.telemetry
        .iter()
        .map(|r| r.bead_h.expect("the bead is held"))
        .collect()
}

/// The largest and the mean gap between two runs' bead heights, m.
fn height_gap(a: &RunOutput, b: &RunOutput) -> (f64, f64) {
    let (ha, hb) = (heights(a), heights(b));
    assert_eq!(ha.len(), hb.len());
    let gaps: Vec<f64> = ha.iter().zip(&hb).map(|(x, y)| (x - y).abs()).collect();
    let max = gaps.iter().copied().fold(0.0, f64::max);
    (max, gaps.iter().sum::<f64>() / gaps.len() as f64)
}

/// Velocity Verlet at a fine step: the reference the integrators are measured against.
const FINE_VERLET: &str = "integrator = \"velocity-verlet\"\nbead_dt = 1.61e-5";

/// The bead step chosen when the scenario gives none, with the trap-split integrator: one step
/// a phase update (0.769 ms at 1300 Hz, ω·dt = 0.56 for the stiffest trap, 116 Hz at 1 cm) while
/// the bead swings within λ/4 of its trap, Verlet's step (0.2/ω, a third of the update
/// period) beyond. Over the paper's route, every level change included, run open loop (no
/// height feedback, no sensor noise) so that only the integration differs: within 2 µm of
/// Verlet at a step 48 times smaller (measured 1.23 µm, mean 0.13; 1.04 µm, mean 0.08, when the
/// long step ended at λ/16; Verlet at its own automatic step, three times as many, 0.97 µm, mean
/// 0.15), and with every step long, halving the step divides the error by about four: second
/// order. A drive switched in mid-step, or a force taken at the wrong instant, would show first
/// order.
#[test]
fn the_automatic_bead_step_is_within_micrometres_and_second_order() {
    let open = "feedback_gain = 0.0\nheight_noise = 0.0";
    let auto = route_with(open);
    let long = route_with(&format!("{open}\nbead_dt = 7.7e-4"));
    let half = route_with(&format!("{open}\nbead_dt = 3.85e-4"));
    let verlet = route_with(&format!("{open}\nintegrator = \"velocity-verlet\""));
    let fine = route_with(&format!("{open}\n{FINE_VERLET}"));
    let period = 1.0 / 1300.0;
    for (out, n, far) in [
        (&auto, 1.0, 3.0),
        (&long, 1.0, 1.0),
        (&half, 2.0, 2.0),
        (&verlet, 3.0, 3.0),
        (&fine, 48.0, 48.0),
    ] {
        let l = lev(out);
        assert!((l.bead_dt - period / n).abs() < 1e-12, "{}", l.bead_dt);
        assert!(
            (l.bead_dt_far - period / far).abs() < 1e-12,
            "{}",
            l.bead_dt_far
        );
        assert!(l.survived);
    }
    let (e_auto, mean_auto) = height_gap(&auto, &fine);
    let (e_long, mean_long) = height_gap(&long, &fine);
    let (e_half, mean_half) = height_gap(&half, &fine);
    let (e_verlet, mean_verlet) = height_gap(&verlet, &fine);
    println!(
        "open loop, against Verlet at 0.016 ms: automatic {:.2} µm (mean {:.3}) in {} steps, \
         every step 0.769 ms {:.2} µm (mean {:.3}), 0.385 ms {:.2} µm (mean {:.3}); Verlet at \
         0.256 ms {:.2} µm (mean {:.3}) in {} steps",
        e_auto * 1e6,
        mean_auto * 1e6,
        lev(&auto).bead_steps,
        e_long * 1e6,
        mean_long * 1e6,
        e_half * 1e6,
        mean_half * 1e6,
        e_verlet * 1e6,
        mean_verlet * 1e6,
        lev(&verlet).bead_steps
    );
    assert!(e_auto < 2e-6, "{e_auto}");
    assert!(
        mean_auto < mean_verlet,
        "{mean_auto} against Verlet's {mean_verlet}"
    );
    assert!(lev(&auto).bead_steps * 2 < lev(&verlet).bead_steps);
    let order = (e_long / e_half).log2();
    assert!((1.6..2.5).contains(&order), "error ratio 2^{order:.2}");
    assert!((1.6..2.5).contains(&(mean_long / mean_half).log2()));
}

/// A bead shaken loose by a trap moved too fast (0.39 m/s between levels,
/// scenarios/stress/trap-move-rate.toml): it swings wide before it leaves, and the automatic
/// step, Verlet's while it swings beyond λ/4, lets it go at the swing a fine step shows
/// (measured 1.8 ms after it, a step of the update period, the same step as with the threshold
/// anywhere from λ/16 to λ/2; every step long, it leaves 28 ms later, at the opposite swing).
#[test]
fn a_bead_shaken_loose_leaves_at_the_swing_a_fine_step_shows() {
    let shaken = |levitation: &str| {
        run(&scenario(&format!(
            "duration = 5.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"tb3_0\"\n\
             start_pose = [2.14, 0.61, 180.0]\nscript = [[0.0, 0.1, 0.0], [4.5, 0.0, 0.0]]\n\
             [supervisor]\ngate = false\n[levitation]\nmax_focus_step = 3e-4\n{levitation}\n"
        )))
    };
    let drop = |out: &RunOutput| {
        let d = lev(out).dropped.clone().expect("the bead is shaken loose");
        match d.cause {
            DropCause::LeftCaptureRegion { axial, .. } => (d.t, axial),
            other => panic!("{other:?}"),
        }
    };
    let (t_fine, axial_fine) = drop(&shaken(FINE_VERLET));
    let (t_auto, axial_auto) = drop(&shaken(""));
    println!(
        "dropped at {t_auto:.4} s ({:+.2} mm), fine {t_fine:.4} s ({:+.2} mm)",
        axial_auto * 1e3,
        axial_fine * 1e3
    );
    assert!(
        (t_auto - t_fine).abs() < 1.0 / 1300.0 * 3.0,
        "{t_auto} against {t_fine}"
    );
    assert_eq!(axial_auto.signum(), axial_fine.signum());
}

/// Closed loop the height feedback reaches the bead through the quantised trap, a relay, and
/// a relay can turn any difference (the step, the last bit of a sum) into another switching
/// sequence: in a pressure-limited turn at 9.2 s single samples of runs at 0.256 and 0.025 ms
/// steps were seen 0.22 mm apart (with the trap split's automatic step against Verlet at
/// 0.016 ms, 33 µm, mean 1.3 µm). The run's outcome and statistics must not depend on the step.
#[test]
fn closed_loop_the_automatic_step_keeps_the_routes_statistics() {
    let auto = route_with("");
    let fine = route_with(FINE_VERLET);
    let (la, lf) = (lev(&auto), lev(&fine));
    assert!(la.survived && lf.survived);
    assert_eq!(auto.telemetry.len(), fine.telemetry.len());
    let (max, mean) = height_gap(&auto, &fine);
    println!(
        "closed loop, automatic against 0.016 ms: largest gap {:.1} µm, mean {:.2} µm; mean error \
         {:.4} against {:.4} mm",
        max * 1e6,
        mean * 1e6,
        la.fidelity.mean_error * 1e3,
        lf.fidelity.mean_error * 1e3
    );
    assert!(mean < 2e-5, "{mean}");
    assert!(max < 1e-3, "{max}");
    assert!((la.fidelity.mean_error - lf.fidelity.mean_error).abs() < 5e-6);
    assert!((la.fidelity.within_5mm - lf.fidelity.within_5mm).abs() < 1e-3);
}

#[test]
fn a_bead_step_too_long_for_the_stiffest_trap_is_refused() {
    let text = scenario(&format!(
        "duration = 1.0\n[task]\nkind = \"script\"\n[[robots]]\nid = \"a\"\n{START}\nscript = [[0.0, 0.0, 0.0]]\n[levitation]\nbead_dt = 2e-3\n"
    ));
    let (sc, map) = Scenario::from_str(&text, "t.toml", Path::new(".")).expect("loads");
    let err = Twin::new(sc, &map).err().expect("refused").to_string();
    assert!(
        err.contains("bead_dt") && err.contains("too long for the stiffest trap"),
        "{err}"
    );
}

#[test]
fn bead_steps_divide_the_update_period() {
    use sim::levitation::steps_per_period;
    let period = 1.0 / 1300.0;
    for (dt, n) in [
        (2.5e-4, 4),
        (1e-4, 8),
        (period, 1),
        (period / 3.0, 3),
        (1.0, 1),
    ] {
        let got = steps_per_period(dt, period);
        assert_eq!(got, n, "{dt}");
        assert!(period / got as f64 <= dt * (1.0 + 1e-9) || dt > period);
    }
}

/// The summary counts how the bead's force was evaluated: every step of a steady hold
/// interpolated from the cache, its nodes evaluated (none recombined: the unit terms are kept
/// only when `memo_bytes` asks for them).
#[test]
fn the_summary_reports_the_force_caches_counters() {
    let out = bump_run(true);
    let l = lev(&out);
    assert!(l.survived, "the gated run keeps its bead");
    let c = l.force_cache.expect("a simulated board reports its cache");
    let steps = l.bead_steps;
    let t = out.summary.sim_time;
    assert!(
        (t / l.bead_dt).floor() as u64 <= steps && steps <= (t / l.bead_dt_far).ceil() as u64,
        "{steps} steps of {} to {} s in {t} s",
        l.bead_dt,
        l.bead_dt_far
    );
    assert!(
        c.interpolated as f64 > 0.9 * steps as f64 && c.interpolated <= steps + 1,
        "{c:?} over {steps} bead steps"
    );
    assert!(c.node_evals >= 64 && c.cells >= 1, "{c:?}");
    assert_eq!((c.recombined, c.clears), (0, 0), "{c:?}");
    let json = serde_json::to_value(l).expect("the summary serialises");
    assert_eq!(json["force_cache"]["interpolated"], c.interpolated);
}
