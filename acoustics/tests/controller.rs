//! The acoustic controller: capped rate, rate-limited focus steps, noisy feedback, and the
//! bead following a height change in the closed loop.
use acoustics::*;
use nalgebra::Vector3;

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

/// Closed loop: bead sim + controller; the height command steps from 1.5 cm to 2.5 cm; the bead
/// follows without dropping and the noisy feedback brings ĥ to h*.
#[test]
fn bead_follows_a_height_change_in_the_closed_loop() {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut c = controller(ControllerConfig::default());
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
        if let Some(u) = c.update(t, Some(h)).unwrap() {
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
