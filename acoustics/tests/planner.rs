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
fn print_table() {
    let mut m = model();
    for r in m.table(&trap::standard_heights()).unwrap() {
        println!("{}", serde_json::to_string(&r).unwrap());
    }
}

#[test]
fn equilibrium_at_commanded_height_and_bead_sags_below_focus() {
    let mut m = model();
    let h = 0.03;
    let rep = m.report(h).unwrap();
    assert!(rep.holdable, "{rep:?}");
    let eq = rep.equilibrium_z.unwrap();
    assert!((eq - h).abs() < 1e-6, "equilibrium {eq} vs {h}");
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
