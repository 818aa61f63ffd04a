//! The bead in its trap: equilibrium holds, oscillation period matches the stiffness,
//! the integrator converges at its order, drops are detected with time and cause.
use acoustics::*;
use nalgebra::{UnitQuaternion, Vector3};

const H: f64 = 0.02;

fn setup(cfg: impl FnOnce(&mut BeadConfig)) -> (BeadSim, f64, nalgebra::Matrix3<f64>) {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default()).unwrap();
    let (trap, eq) = tm.plan(H).unwrap();
    let k = tm.stiffness(&trap, [0.0, 0.0, eq]).unwrap();
    let mut c = BeadConfig::for_model(&model);
    cfg(&mut c);
    let state = BeadState {
        t: 0.0,
        position: Vector3::new(0.0, 0.0, eq),
        velocity: Vector3::zeros(),
    };
    let mut sim = BeadSim::new(&board, &model, &bead, &trap.activations, c, state).unwrap();
    sim.capture_centre = [0.0, 0.0, eq];
    (sim, eq, k)
}

fn still() -> StaticArray {
    StaticArray(PoseState::at_rest(Vector3::zeros()))
}

#[test]
fn bead_released_at_equilibrium_stays() {
    let (mut sim, eq, _) = setup(|_| {});
    let m = still();
    assert!(sim.run_until(1.0, &m).unwrap().is_none());
    let d = (sim.state.position - Vector3::new(0.0, 0.0, eq)).norm();
    println!("drift after 1 s at equilibrium: {d:.3e} m");
    assert!(d < 1e-7, "drifted {d}");
}

/// Zero crossings of x(t) − x_eq give the period.
fn period(sim: &mut BeadSim, axis: usize, eq: f64, t_end: f64) -> f64 {
    let m = still();
    let mut crossings = Vec::new();
    let mut prev = sim.state.position[axis] - eq;
    while sim.state.t < t_end {
        assert!(sim.step(&m).unwrap().is_none(), "dropped");
        let cur = sim.state.position[axis] - eq;
        if prev < 0.0 && cur >= 0.0 {
            let frac = prev / (prev - cur);
            crossings.push(sim.state.t - sim.config.dt * (1.0 - frac));
        }
        prev = cur;
    }
    let n = crossings.len();
    assert!(n >= 3, "too few oscillations");
    (crossings[n - 1] - crossings[0]) / (n - 1) as f64
}

/// Released 1 mm off laterally (x, across the twin node) and 0.2 mm off axially: periods
/// match 2π√(m/k) from the stiffness. Measured: x within ~3 % at 1 mm (anharmonic),
/// z within ~1 %. Asserted < 8 % and < 3 %. Without drag (a pure oscillator) and with it.
#[test]
fn released_off_equilibrium_returns_with_the_stiffness_period() {
    for drag in [false, true] {
        let (mut sim, eq, k) = setup(|c| c.drag = drag);
        let mass = Particle::eps(0.001).mass();
        let tx = 2.0 * std::f64::consts::PI * (mass / -k[(0, 0)]).sqrt();
        sim.state.position.x = 0.001;
        let px = period(&mut sim, 0, 0.0, 0.3);
        let (mut sim, _, _) = setup(|c| c.drag = drag);
        let tz = 2.0 * std::f64::consts::PI * (mass / -k[(2, 2)]).sqrt();
        sim.state.position.z = eq - 0.0002;
        let pz = period(&mut sim, 2, eq, 0.6);
        println!(
            "drag {drag}: x period {px:.5} s vs stiffness {tx:.5} s ({:+.2} %), z period {pz:.5} s vs {tz:.5} s ({:+.2} %)",
            100.0 * (px / tx - 1.0),
            100.0 * (pz / tz - 1.0)
        );
        assert!((px / tx - 1.0).abs() < 0.08);
        assert!((pz / tz - 1.0).abs() < 0.03);
        // It comes back: after the run the bead is still inside the capture region.
        assert!(sim.dropped().is_none());
    }
}

/// Error against a 16× smaller step falls at the integrator's order. On the exact (analytic,
/// C∞) force: the cached lattice interpolant is only C0 across cells (derivative jumps
/// O((kh)³)), which caps RK4's observed order near 2.5 at errors of ~1e-9 m; Verlet keeps 2.0
/// either way (see fast_path.rs for the cached path's accuracy against the exact one).
#[test]
fn integrator_error_falls_at_its_order() {
    for integ in [Integrator::VelocityVerlet, Integrator::Rk4] {
        let run = |dt: f64| {
            let (mut sim, _, _) = setup(|c| {
                c.dt = dt;
                c.integrator = integ;
                c.force_eval = ForceEval::Exact;
            });
            sim.state.position.x = 0.0005;
            sim.run_until(0.05, &still()).unwrap();
            sim.state.position
        };
        let reference = run(1e-4 / 16.0);
        let e1 = (run(4e-4) - reference).norm();
        let e2 = (run(2e-4) - reference).norm();
        let e3 = (run(1e-4) - reference).norm();
        let order = (e2 / e3).log2();
        println!("{integ:?}: |error| at dt 0.4/0.2/0.1 ms = {e1:.2e}/{e2:.2e}/{e3:.2e} m, observed order {order:.2}");
        assert!(
            order > integ.order() as f64 - 0.4,
            "{integ:?} order {order}"
        );
        assert!(e3 < 5e-6, "error at 0.1 ms {e3}"); // 1 % of the 0.5 mm amplitude
    }
}

/// The trap split on the board's own 2 cm trap (exact force), the array driving at 0.1 m/s and
/// turning at 1.5 rad/s, the bead released 0.5 mm off across the twin node and 0.2 mm below:
/// at one step a 1300 Hz update (ω·dt = 0.48 across the node) it is more than ten times nearer
/// an RK4 reference than Verlet at a third of that step (measured 3.3e-7 m against 8.6e-6), and
/// it converges at second order. Its linear trap is the planner's stiffness, as the twin gives
/// it.
#[test]
fn the_trap_split_at_an_update_period_beats_verlet_at_a_third_of_it() {
    let motion = |t: f64| {
        let w = 1.5;
        PoseState {
            position: Vector3::new(0.1 * t, 0.0, 0.0),
            orientation: UnitQuaternion::from_euler_angles(0.0, 0.0, w * t),
            velocity: Vector3::new(0.1, 0.0, 0.0),
            angular_velocity: Vector3::new(0.0, 0.0, w),
        }
    };
    let run = |dt: f64, integ: Integrator| {
        let (mut sim, eq, k) = setup(|c| {
            c.dt = dt;
            c.integrator = integ;
            c.force_eval = ForceEval::Exact;
        });
        let m = Particle::eps(0.001).mass();
        let trap = LinearTrap {
            centre: [0.0, 0.0, eq],
            omega2: [0, 1, 2].map(|i| -k[(i, i)] / m),
        };
        sim.set_linear_trap(trap).unwrap();
        sim.state = BeadSim::release_in_array(&motion, 0.0, [0.0005, 0.0, eq - 0.0002]);
        assert!(sim.run_until(0.05, &motion).unwrap().is_none(), "dropped");
        sim.position_in_array(&motion)
    };
    let period = 1.0 / 1300.0;
    let reference = run(1e-4 / 16.0, Integrator::Rk4);
    let split = (run(period, Integrator::TrapSplit) - reference).norm();
    let split_half = (run(period / 2.0, Integrator::TrapSplit) - reference).norm();
    let verlet = (run(period / 3.0, Integrator::VelocityVerlet) - reference).norm();
    println!(
        "after 0.05 s: trap split at 0.769 ms {split:.2e} m, at 0.385 ms {split_half:.2e} m; \
         Verlet at 0.256 ms {verlet:.2e} m"
    );
    assert!(split < 0.1 * verlet, "{split:e} against {verlet:e}");
    let order = (split / split_half).log2();
    assert!((1.6..2.5).contains(&order), "2^{order:.2}");
}

#[test]
fn sustained_acceleration_beyond_the_hold_drops_the_bead_with_time_and_cause() {
    let (mut sim, eq, _) = setup(|_| {});
    let mut tm = TrapModel::new(
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle::eps(0.001),
        Signature::default(),
    )
    .unwrap();
    let hold = tm.report(H).unwrap().accel_lateral.unwrap()[0];
    // At rest until 0.05 s, then accelerating along x at 1.5× the planner's lateral hold.
    let a = 1.5 * hold;
    let t0 = 0.05;
    let motion = move |t: f64| {
        let s = (t - t0).max(0.0);
        PoseState {
            position: Vector3::new(0.5 * a * s * s, 0.0, 0.0),
            velocity: Vector3::new(a * s, 0.0, 0.0),
            ..PoseState::at_rest(Vector3::zeros())
        }
    };
    sim.state = BeadSim::release_in_array(&motion, 0.0, [0.0, 0.0, eq]);
    let d = sim.run_until(0.3, &motion).unwrap().expect("should drop");
    println!("lateral hold {hold:.1} m/s², accelerated at {a:.1}: {d:?}");
    assert!(d.t > t0 && d.t < t0 + 0.05, "{d:?}");
    assert!(
        matches!(
            d.cause,
            DropCause::LeftCaptureRegion { .. } | DropCause::TouchedBoard
        ),
        "{d:?}"
    );
    // Below the hold it stays. Drag off: at this acceleration the array would reach several m/s
    // and the head wind, not the inertia, would blow the bead out (that is physics, not tested here).
    // A step onset overshoots to twice the static offset in a lightly damped trap: use 0.35×.
    let (mut sim3, _, _) = setup(|c| c.drag = false);
    let a3 = 0.35 * hold;
    let gentler = move |t: f64| {
        let s = (t - t0).max(0.0);
        PoseState {
            position: Vector3::new(0.5 * a3 * s * s, 0.0, 0.0),
            velocity: Vector3::new(a3 * s, 0.0, 0.0),
            ..PoseState::at_rest(Vector3::zeros())
        }
    };
    sim3.state = BeadSim::release_in_array(&gentler, 0.0, [0.0, 0.0, eq]);
    let r = sim3.run_until(0.2, &gentler).unwrap();
    println!("at 0.35× the hold: {r:?}");
    assert!(r.is_none());
}

#[test]
fn rotating_array_frame_effects_come_from_the_world_frame() {
    // A slow steady spin about the trap axis: the bead at the axis stays (no pseudo-forces added).
    let (mut sim, eq, _) = setup(|_| {});
    let w = 1.0;
    let motion = move |t: f64| PoseState {
        position: Vector3::zeros(),
        orientation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w * t),
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::new(0.0, 0.0, w),
    };
    sim.state = BeadSim::release_in_array(&motion, 0.0, [0.0, 0.0, eq]);
    assert!(sim.run_until(0.5, &motion).unwrap().is_none());
    let r = sim.position_in_array(&motion);
    assert!((r - Vector3::new(0.0, 0.0, eq)).norm() < 1e-5, "{r}");
}

#[test]
fn non_finite_input_is_an_error() {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let c = BeadConfig::for_model(&model);
    let s = BeadState {
        t: 0.0,
        position: Vector3::new(f64::NAN, 0.0, 0.02),
        velocity: Vector3::zeros(),
    };
    let acts = vec![Activation::on(0.0); 64];
    assert!(BeadSim::new(&board, &model, &Particle::eps(0.001), &acts, c, s).is_err());
    let bad = BeadConfig { dt: -1.0, ..c };
    let ok = BeadState {
        position: Vector3::new(0.0, 0.0, 0.02),
        ..s
    };
    assert!(BeadSim::new(&board, &model, &Particle::eps(0.001), &acts, bad, ok).is_err());
}
