//! The simulated backend through its public API: contacts, bumper stops, determinism, sensors.

use robots::*;

fn burger(id: &str, x: f64, y: f64, theta: f64) -> SimRobotConfig {
    SimRobotConfig {
        id: id.into(),
        profile: RobotProfile::burger(),
        start: Pose2::new(x, y, theta),
        odometry: OdometryNoise::default(),
        mocap: MocapConfig::default(),
    }
}

fn drive(world: &mut SimWorld, cmds: &[Twist], seconds: f64) {
    let steps = (seconds / world.dt()).round() as usize;
    for _ in 0..steps {
        for (i, c) in cmds.iter().enumerate() {
            world.robot(i).send_cmd(*c).unwrap();
        }
        world.step();
    }
}

#[test]
fn two_robots_driven_into_each_other_count_one_collision_each() {
    let robots = vec![
        burger("a", 1.0, 1.0, 0.0),
        burger("b", 2.0, 1.0, std::f64::consts::PI),
    ];
    let mut w = SimWorld::new(SimWorldConfig::default(), &[], robots, 7).unwrap();
    let fwd = Twist { v: 0.2, w: 0.0 };
    drive(&mut w, &[fwd, fwd], 6.0);
    let events = w.drain_events();
    assert_eq!(w.contacts(0), 1, "events: {events:?}");
    assert_eq!(w.contacts(1), 1);
    assert!(events
        .iter()
        .any(|e| e.robot == "a" && e.other == ContactKind::Robot("b".into())));
    // They pressed on, but never passed through each other.
    let gap = w.true_pose(0).distance_to(w.true_pose(1).xy());
    assert!(gap > 0.2 - 0.002, "discs overlap: centre distance {gap}");
    assert!(gap < 0.2 + 0.01, "they should be touching: {gap}");
}

#[test]
fn a_robot_driven_into_the_coast_is_stopped_and_the_contact_counted() {
    // A wall of sea: a box from x = 1.5 onwards.
    let wall = [([2.0, 1.0], [0.5, 1.0])];
    let mut w = SimWorld::new(
        SimWorldConfig::default(),
        &wall,
        vec![burger("a", 1.0, 1.0, 0.0)],
        1,
    )
    .unwrap();
    drive(&mut w, &[Twist { v: 0.22, w: 0.0 }], 5.0);
    let p = w.true_pose(0);
    assert!(
        p.x + 0.10 <= 1.5 + 0.001 + 1e-6,
        "robot edge passed the coast: x = {}",
        p.x
    );
    assert!(
        p.x + 0.10 > 1.5 - 0.01,
        "robot stopped short of the coast: x = {}",
        p.x
    );
    assert_eq!(w.contacts(0), 1);
    let ev = w.drain_events();
    assert_eq!(ev.iter().filter(|e| e.counted).count(), 1);
    assert_eq!(ev[0].other, ContactKind::Coast);
    assert!(ev[0].speed > 0.1, "it hit at speed: {:?}", ev[0]);
    assert!(w.robot(0).health().blocked || w.true_velocity(0).v.abs() < 0.05);
}

#[test]
fn same_seed_same_world_and_different_seed_different_noise() {
    let run = |seed| {
        let mut w = SimWorld::new(
            SimWorldConfig::default(),
            &[],
            vec![burger("a", 1.0, 1.0, 0.3)],
            seed,
        )
        .unwrap();
        drive(&mut w, &[Twist { v: 0.15, w: 0.4 }], 3.0);
        let r = w.robot(0);
        (r.odometry(), r.tracked_pose())
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3).0, run(4).0);
}

#[test]
fn odometry_drifts_but_tracks_and_mocap_is_millimetre_close() {
    let mut w = SimWorld::new(
        SimWorldConfig::default(),
        &[],
        vec![burger("a", 1.0, 1.0, 0.0)],
        11,
    )
    .unwrap();
    drive(&mut w, &[Twist { v: 0.2, w: 0.5 }], 4.0);
    let truth = w.true_pose(0);
    let r = w.robot(0);
    let odo = r.odometry().pose;
    let drift = odo.distance_to(truth.xy());
    assert!(
        drift > 0.0 && drift < 0.05,
        "odometry drift {drift} m after 0.8 m"
    );
    let m = r.tracked_pose().unwrap();
    // The sample is at most one mocap period old: compare with the truth at its time.
    assert!(w.time() - m.t <= 1.0 / 240.0 + 1e-9);
    assert!(m.pose.distance_to(truth.xy()) < 0.01, "{m:?} vs {truth:?}");
    assert!(m.cond > 0.8);
}

#[test]
fn bad_inputs_are_refused_not_panicked() {
    let dup = vec![burger("a", 1.0, 1.0, 0.0), burger("a", 2.0, 1.0, 0.0)];
    assert!(matches!(
        SimWorld::new(SimWorldConfig::default(), &[], dup, 0),
        Err(WorldError::DuplicateId(_))
    ));
    let overlap = vec![burger("a", 1.0, 1.0, 0.0), burger("b", 1.05, 1.0, 0.0)];
    assert!(matches!(
        SimWorld::new(SimWorldConfig::default(), &[], overlap, 0),
        Err(WorldError::StartsInContact { .. })
    ));
    let mut w = SimWorld::new(
        SimWorldConfig::default(),
        &[],
        vec![burger("a", 1.0, 1.0, 0.0)],
        0,
    )
    .unwrap();
    assert!(w
        .robot(0)
        .send_cmd(Twist {
            v: f64::NAN,
            w: 0.0
        })
        .is_err());
}

#[test]
fn a_robot_stopped_at_the_coast_can_back_away_and_turn() {
    let wall = [([2.0, 1.0], [0.5, 1.0])];
    let mut w = SimWorld::new(
        SimWorldConfig::default(),
        &wall,
        vec![burger("a", 1.0, 1.0, 0.0)],
        1,
    )
    .unwrap();
    drive(&mut w, &[Twist { v: 0.22, w: 0.0 }], 5.0);
    let at_wall = w.true_pose(0);
    drive(&mut w, &[Twist { v: 0.0, w: 1.0 }], 1.0);
    assert!(
        (w.true_pose(0).theta - at_wall.theta).abs() > 0.5,
        "could not turn in place at the coast"
    );
    drive(&mut w, &[Twist { v: -0.1, w: 0.0 }], 2.0);
    assert!(
        w.true_pose(0).distance_to(at_wall.xy()) > 0.1,
        "could not back away"
    );
    assert!(!w.robot(0).health().blocked);
}

#[test]
fn motion_is_continuous_across_steps_and_ends_at_the_world_pose() {
    let mut w = SimWorld::new(
        SimWorldConfig::default(),
        &[],
        vec![burger("a", 1.0, 1.0, 0.0)],
        5,
    )
    .unwrap();
    let mut prev: Option<StepMotion> = None;
    for k in 0..300 {
        let cmd = if k < 150 {
            Twist { v: 0.22, w: 1.5 }
        } else {
            Twist { v: -0.1, w: -2.0 }
        };
        w.robot(0).send_cmd(cmd).unwrap();
        w.step();
        let m = *w.last_motion(0);
        let end = m.pose_at(m.t0 + m.dt);
        assert!(
            end.distance_to(w.true_pose(0).xy()) < 1e-12
                && (end.theta - w.true_pose(0).theta).abs() < 1e-12
        );
        // Asked for at the world's clock (as the run loop asks, its step's ends t − dt and t,
        // which are not t0 and t0 + dt to the bit), the step ends at the world's pose exactly.
        let (t, dt) = (w.time(), m.dt);
        assert_eq!(m.pose_at(t), w.true_pose(0), "step {k}");
        if let Some(p) = prev {
            // Pose and velocity join up at the step boundary, to the bit.
            assert_eq!(p.pose_at(t - dt), m.pose_at(t - dt), "step {k}");
            assert_eq!(p.pose_at(p.t0 + p.dt), m.pose_at(m.t0), "step {k}");
            let (va, vb) = (p.velocity_at(t - dt), m.velocity_at(t - dt));
            assert_eq!((va.v, va.w), (vb.v, vb.w), "step {k}");
            // Position is the integral of velocity: compare with fine quadrature of the mid-step pose.
            let mid = m.pose_at(m.t0 + 0.5 * m.dt);
            let q = m
                .start
                .advanced(m.velocity_at(m.t0 + 0.125 * m.dt), 0.25 * m.dt);
            let q = q.advanced(m.velocity_at(m.t0 + 0.375 * m.dt), 0.25 * m.dt);
            assert!(mid.distance_to(q.xy()) < 1e-7, "{mid:?} vs {q:?}");
        }
        prev = Some(m);
    }
}
