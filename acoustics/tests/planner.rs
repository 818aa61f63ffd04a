//! Trap planner: the equilibrium lands on the commanded height, found by the physics.
use acoustics::*;

fn model() -> TrapModel {
    TrapModel::new(
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle::eps(0.001),
        Signature::default(),
    )
    .unwrap()
}

#[test]
fn table_reports_every_height_and_reasons_for_the_unholdable() {
    let mut m = model();
    let t = m.table(&trap::standard_heights()).unwrap();
    assert_eq!(t.len(), 10);
    for r in &t {
        println!("{}", serde_json::to_string(r).unwrap());
        assert_eq!(r.holdable, r.reason.is_none());
        if r.holdable {
            let a = r.accel_lateral.unwrap();
            assert!(
                r.accel_up.unwrap() > 0.0
                    && r.accel_down.unwrap() > 0.0
                    && a[0] > 0.0
                    && a[1] > 0.0
            );
        }
    }
    // The trap weakens with height: stiffness falls monotonically over the holdable heights.
    let kz: Vec<f64> = t.iter().filter_map(|r| r.stiffness.map(|k| k[2])).collect();
    assert!(kz.len() >= 2);
    assert!(kz.windows(2).all(|w| w[1] < w[0]), "{kz:?}");
}

#[test]
fn planner_uses_physics_not_an_offset() {
    // Doubling the bead density (twice the weight, same acoustic contrast to first order) must
    // make the bead sag further below the focus.
    let mut light = model();
    let mut heavy = TrapModel::new(
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle {
            density: 2.0 * 29.36,
            ..Particle::eps(0.001)
        },
        Signature::default(),
    )
    .unwrap();
    let a = light.report(0.02).unwrap().sag.unwrap();
    let b = heavy.report(0.02).unwrap().sag.unwrap();
    assert!(b > a, "sag light {a}, heavy {b}");
}

#[test]
fn equilibrium_at_commanded_height_and_bead_sags_below_focus() {
    let mut m = model();
    let h = 0.03;
    let rep = m.report(h).unwrap();
    assert!(rep.holdable, "{rep:?}");
    let eq = rep.equilibrium_z.unwrap();
    // Continuous phases put it within 10 nm; 128-level quantisation moves it by ≲ 50 µm.
    assert!((eq - h).abs() < 5e-5, "equilibrium {eq} vs {h}");
    assert!(
        rep.sag.unwrap() > 0.0,
        "the bead should hang below the focus"
    );
    // At the equilibrium the net force vanishes: radiation balances weight.
    let (trap, _) = m.plan(h).unwrap();
    let f = m.gorkov().force_at(&trap.field, [0.0, 0.0, eq]).unwrap();
    let w = Particle::eps(0.001).mass() * trap::G0;
    assert!((f[2] - w).abs() < 1e-3 * w, "F_z {} vs weight {}", f[2], w);
    assert!(f[0].abs() < 1e-6 * w && f[1].abs() < 1e-6 * w);
    // All three stiffnesses restoring.
    for k in rep.stiffness.unwrap() {
        assert!(k > 0.0);
    }
}
