//! The acoustic controller: capped rate, rate-limited focus steps, noisy feedback, and the
//! bead following a height change in the closed loop.
use acoustics::*;
use nalgebra::Vector3;

/// The simulated height sensor's σ (m): the scenario default.
const SENSOR_NOISE: f64 = 2e-4;

fn controller(cfg: ControllerConfig) -> AcousticController {
    AcousticController::new(
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle::eps(0.001),
        cfg,
    )
    .unwrap()
}

#[test]
fn rate_is_capped_by_the_board_link_and_steps_are_rate_limited() {
    let mut c = controller(ControllerConfig {
        update_rate_hz: 5000.0,
        ..Default::default()
    });
    assert_eq!(c.update_rate(), 1300.0);
    c.command_height(0.015).unwrap();
    let mut n = 0;
    let mut last_focus = c.focus_z();
    let mut t = 0.0;
    while t < 0.1 {
        if let Some(u) = c.update(t, None).unwrap() {
            n += 1;
            assert!((u.focus[2] - last_focus).abs() <= 1e-4 + 1e-12);
            last_focus = u.focus[2];
            let f = u.frame.unwrap();
            assert_eq!(f.len(), 128);
            assert!(f[0] >= 128);
        }
        t += 1e-4;
    }
    // 0.1 s at 1300 Hz
    assert!((129..=131).contains(&n), "{n} updates");
    assert!(c.command_height(0.5).is_err());
    assert!(c.command_height(f64::NAN).is_err());
}

/// Once the focus has arrived, every update hands on the drive it last solved, shared rather than
/// copied (1300 updates a second, most of them with the focus still); a move solves anew.
#[test]
fn a_still_focus_hands_on_its_drive_shared_and_a_move_solves_anew() {
    use std::sync::Arc;
    let mut c = controller(ControllerConfig::default());
    c.command_height(0.015).unwrap();
    let mut t = 0.0;
    let mut last: Option<PhaseUpdate> = None;
    while t < 0.2 {
        if let Some(u) = c.update(t, None).unwrap() {
            last = Some(u);
        }
        t += 1e-4;
    }
    let a = last.unwrap();
    let b = c.update(t + 0.01, None).unwrap().unwrap();
    assert_eq!(a.focus, b.focus);
    assert!(Arc::ptr_eq(&a.activations, &b.activations));
    assert!(Arc::ptr_eq(&a.quantised, &b.quantised));
    assert!(Arc::ptr_eq(
        a.frame.as_ref().unwrap(),
        b.frame.as_ref().unwrap()
    ));
    c.command_height(0.02).unwrap();
    let moved = c.update(t + 0.02, None).unwrap().unwrap();
    assert!(moved.focus[2] > b.focus[2]);
    assert!(!Arc::ptr_eq(&b.activations, &moved.activations));
    assert_ne!(*b.activations, *moved.activations);
}

/// Closed loop: bead sim + controller; the height command steps from 1.5 cm to 2.5 cm; the bead
/// follows without dropping and the noisy feedback brings ĥ to h*.
#[test]
fn bead_follows_a_height_change_in_the_closed_loop() {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut c = controller(ControllerConfig::default());
    let mut sensor = HeightSensor::new(SENSOR_NOISE, 1).unwrap();
    c.command_height(0.015).unwrap();
    let first = c.update(0.0, None).unwrap().unwrap();
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default()).unwrap();
    // The controller starts with its focus at the lowest table height (1 cm).
    let (_, eq0) = tm.plan(0.01).unwrap();
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq0),
        velocity: Vector3::zeros(),
    };
    let mut sim = BeadSim::new(
        &board,
        &model,
        &bead,
        &first.activations,
        BeadConfig::for_model(&model),
        st,
    )
    .unwrap();
    sim.capture_centre = [0.0, 0.0, eq0];
    let mut t = 0.0;
    let mut switched = false;
    while t < 1.5 {
        if !switched && t >= 0.5 {
            c.command_height(0.025).unwrap();
            switched = true;
        }
        let h = sim.state.position.z;
        if let Some(u) = c.update_sensed(t, h, &mut sensor).unwrap() {
            sim.set_activations(&u.activations).unwrap();
            // follow the trap with the capture region
            sim.capture_centre = [0.0, 0.0, u.focus[2] - c.focus_offset(c.command())];
        }
        if let Some(d) = sim.step(&still).unwrap() {
            panic!("dropped {d:?}");
        }
        t = sim.state.t;
    }
    let h = sim.state.position.z;
    println!(
        "after the step: h = {:.3} mm (command 25 mm), focus {:.3} mm",
        h * 1e3,
        c.focus_z() * 1e3
    );
    assert!((h - 0.025).abs() < 1e-3, "h = {h}"); // measured 0.44 mm: residual axial oscillation (17 Hz, lightly damped)
}

/// Peak |z − mean| of the bead's height over [t0, t1] of a closed-loop hold.
fn ring_amplitude(trace: &[(f64, f64)], t0: f64, t1: f64) -> f64 {
    let w: Vec<f64> = trace
        .iter()
        .filter(|(t, _)| (t0..t1).contains(t))
        .map(|&(_, z)| z)
        .collect();
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    w.iter().map(|z| (z - mean).abs()).fold(0.0, f64::max)
}

/// A 1 mm bead held at `h` by the closed loop, released at rest at its equilibrium, its height
/// sensor reading `bias` high, with the controller's defaults changed by `tune`, integrated at
/// `steps` bead steps per phase update, the command moved to `then.1` at `then.0`: (t, height)
/// every step for `secs`, and the number of re-solved drives.
fn hold(
    h: f64,
    bias: f64,
    tune: impl Fn(&mut ControllerConfig),
    steps: usize,
    then: Option<(f64, f64)>,
    secs: f64,
) -> (Vec<(f64, f64)>, usize) {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut cfg = ControllerConfig::default();
    tune(&mut cfg);
    let mut c = AcousticController::new(board.clone(), model, bead, cfg).unwrap();
    let mut sensor = HeightSensor::new(SENSOR_NOISE, 1).unwrap();
    c.start_at(h).unwrap();
    let first = c.update(0.0, None).unwrap().unwrap();
    let eq = c.equilibrium_for_focus(c.focus_z());
    let still = StaticArray(PoseState::at_rest(Vector3::zeros()));
    let mut bc = BeadConfig::for_model(&model);
    bc.dt = 1.0 / c.update_rate() / steps as f64;
    let st = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq),
        velocity: Vector3::zeros(),
    };
    let mut sim = BeadSim::new(&board, &model, &bead, &first.activations, bc, st).unwrap();
    sim.capture_centre = [0.0, 0.0, eq];
    let mut trace = Vec::new();
    let mut last = first.activations.clone();
    let mut changes = 0;
    while sim.state.t + 0.5 * bc.dt < secs {
        let t = sim.state.t;
        if let Some((at, h1)) = then.filter(|&(at, _)| (t - at).abs() < 0.5 * bc.dt) {
            let _ = at;
            c.command_height(h1).unwrap();
        }
        let measured = sim.state.position.z + bias;
        if let Some(u) = c
            .update_sensed(t + 0.5 * bc.dt, measured, &mut sensor)
            .unwrap()
        {
            if u.activations != last {
                changes += 1;
                last.clone_from(&u.activations);
            }
            sim.capture_centre[2] = c.equilibrium_for_focus(c.focus_z());
            sim.set_activations(&u.activations).unwrap();
        }
        assert!(sim.step(&still).unwrap().is_none(), "dropped at {t}");
        trace.push((sim.state.t, sim.state.position.z));
    }
    (trace, changes)
}

/// The focus is re-solved only once it has moved by `FOCUS_REUSE` (20 µm), and the quantised
/// trap's equilibrium is a staircase in the focus height: the integral correction reaches the
/// bead through a relay. Fed the raw height (no low-pass, no dead band: the first design), the
/// correction swings with the bead's axial oscillation (±gain·A/ω), the relay switches at a
/// fixed phase of it and kicks the lightly damped ≈ 10 Hz mode: a bead released at rest at its
/// equilibrium rings up to the millimetre. With the defaults (low-pass τ = 0.25 s, errors
/// within 0.1 mm not integrated) nothing drives it: it stays put, with the sensor's noise on.
#[test]
fn the_height_feedback_does_not_ring_the_bead_at_rest() {
    let secs = 5.0;
    let raw = |c: &mut ControllerConfig| {
        c.feedback_filter_s = 0.0;
        c.feedback_deadband = 0.0;
    };
    let (tr, n) = hold(0.04, 0.0, raw, 4, None, secs);
    let ring = ring_amplitude(&tr, secs - 2.0, secs);
    println!(
        "4 cm, raw feedback: ring {:.3} mm over the last 2 s, {n} re-solves",
        ring * 1e3
    );
    assert!(ring > 0.3e-3, "the first design should ring: {ring}");
    for h in [0.01, 0.02, 0.03, 0.04] {
        let (tr, n) = hold(h, 0.0, |_| {}, 4, None, secs);
        let ring = ring_amplitude(&tr, secs - 2.0, secs);
        println!(
            "{h} m, defaults: ring {:.4} mm over the last 2 s, {n} re-solves",
            ring * 1e3
        );
        assert!(ring < 0.02e-3, "{h} m: {ring}");
    }
}

/// What the feedback is for: a sensor (or model) error. A sensor reading 1 mm high makes the
/// loop lower the bead by 1 mm, to within the 0.1 mm dead band, in a few seconds (gain 2 /s).
#[test]
fn the_height_feedback_corrects_a_sensor_bias_to_within_its_dead_band() {
    let h = 0.03;
    let (tr, _) = hold(h, 1e-3, |_| {}, 4, None, 6.0);
    let late: Vec<f64> = tr
        .iter()
        .filter(|(t, _)| *t > 5.0)
        .map(|&(_, z)| z)
        .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    println!(
        "sensor +1 mm: bead at {:.3} mm after 5 s (asked {:.1})",
        mean * 1e3,
        h * 1e3
    );
    assert!((mean - (h - 1e-3)).abs() < 0.15e-3, "{mean}");
}

/// With the bead's steps dividing the update period (every drive switch on a step boundary),
/// the bead under the controller's quantised drives — a 1 cm → 2 cm move, the focus stepping
/// 0.1 mm per update — converges at velocity Verlet's second order: against 64 steps per
/// update, halving the step quarters the largest height difference at the update instants.
#[test]
fn the_bead_under_phase_updates_converges_at_second_order_in_its_step() {
    // Open loop: the drives then depend on time alone, not on thresholds the bead crosses.
    let open = |c: &mut ControllerConfig| c.feedback_gain = 0.0;
    let at_updates = |steps: usize| -> Vec<f64> {
        let (tr, _) = hold(0.01, 0.0, open, steps, Some((0.5, 0.02)), 2.0);
        tr.iter()
            .skip(steps - 1)
            .step_by(steps)
            .map(|&(_, z)| z)
            .collect()
    };
    let reference = at_updates(64);
    let gap = |steps: usize| {
        at_updates(steps)
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (g4, g8, g16) = (gap(4), gap(8), gap(16));
    println!(
        "largest height gap to 64 steps/update: {:.3} / {:.3} / {:.4} µm at 4 / 8 / 16 (ratios {:.2}, {:.2})",
        g4 * 1e6,
        g8 * 1e6,
        g16 * 1e6,
        g4 / g8,
        g8 / g16
    );
    assert!(g4 < 2e-6, "{g4}");
    for r in [g4 / g8, g8 / g16] {
        assert!((3.0..5.5).contains(&r), "ratio {r}: not second order");
    }
}
