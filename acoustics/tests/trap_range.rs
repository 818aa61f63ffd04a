//! The trap planner's holdable range against a brute-force scan that uses the field alone: for
//! every focus on a grid (0.1 mm up to 6 mm, then 1 mm), the net axial force (radiation − weight) along the axis on a
//! 0.05 mm grid; the focus's trap sits at the stable crossing (force up below, down above)
//! nearest the focus, and a height counts when the bead is pushed back there when displaced
//! sideways. The planner's highest and
//! lowest holdable heights must match the scan's to 0.5 mm, for three sets of constants (neither
//! looks below one bead diameter above the board).

use acoustics::*;

/// The scan's (lowest, highest) laterally and axially stable equilibrium over all foci.
fn brute_force_range(tm: &mut TrapModel) -> (f64, f64) {
    let lam = tm.model.wavelength();
    let weight = tm.particle.mass() * tm.gravity;
    let r = tm.particle.radius;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for tenth in 20..=1100 {
        if tenth > 60 && tenth % 10 != 0 {
            continue; // 0.1 mm foci near the board, 1 mm above 6 mm
        }
        let zf = tenth as f64 * 1e-4;
        let trap = tm.trap([0.0, 0.0, zf]).expect("trap");
        let g = tm.gorkov().clone();
        let f = |p: [f64; 3]| g.force_at(&trap.field, p).expect("force");
        let net = |z: f64| f([0.0, 0.0, z])[2] - weight;
        // The trap's own equilibrium: of the stable crossings within its reach — from
        // (0.75 + 4)λ below its focus (further down, a crossing belongs to the board's near field:
        // `TrapModel::SAG_SEARCH_WAVELENGTHS`) to 0.4λ above — the one nearest the focus.
        let top = zf + 0.4 * lam;
        let bottom = (zf - (0.75 + TrapModel::SAG_SEARCH_WAVELENGTHS) * lam).max(1.5 * r);
        let n = ((top - bottom) / 5e-5).ceil() as usize;
        let mut above = net(top);
        let mut nearest: Option<f64> = None;
        for i in 1..=n {
            let z = top - i as f64 * 5e-5;
            let here = net(z);
            if here > 0.0 && above <= 0.0 {
                let z = z + 2.5e-5;
                if nearest.is_none_or(|q| (z - zf).abs() < (q - zf).abs()) {
                    nearest = Some(z);
                }
            }
            above = here;
        }
        let Some(z) = nearest else { continue };
        let d = 2e-4;
        if f([d, 0.0, z])[0] < 0.0 && f([0.0, d, z])[1] < 0.0 {
            lo = lo.min(z);
            hi = hi.max(z);
        }
    }
    // Neither looks below one bead diameter.
    (lo.max(2.0 * r), hi)
}

fn check(name: &str, mut tm: TrapModel) {
    let range = tm
        .holdable_range()
        .expect("range")
        .expect("something holds");
    // The planner finds the focus on continuous phases (quantisation makes the equilibrium a
    // staircase in the focus); so does the scan.
    tm.quantise = false;
    let (lo, hi) = brute_force_range(&mut tm);
    tm.quantise = true;
    let (plo, phi) = (range.lowest.height, range.highest.height);
    println!(
        "{name}: planner {:.2}–{:.2} mm, scan {:.2}–{:.2} mm",
        plo * 1e3,
        phi * 1e3,
        lo * 1e3,
        hi * 1e3
    );
    assert!((phi - hi).abs() < 5e-4, "{name}: highest {phi} vs {hi}");
    assert!((plo - lo).abs() < 5e-4, "{name}: lowest {plo} vs {lo}");
    // Every height in between holds (checked every 5 mm).
    let mut h = plo;
    while h < phi {
        assert!(
            tm.report(h).expect("report").holdable,
            "{name}: {h} in range"
        );
        h += 5e-3;
    }
}

#[test]
fn the_planners_holdable_range_matches_a_brute_force_scan_of_the_field() {
    let board = Board::acoustobots_8x8();
    let sig = Signature::default();
    // 1. The defaults: 1 mm EPS, P_ref 8.02 Pa·m.
    let m = Acoustic::default();
    check(
        "defaults",
        TrapModel::new(board.clone(), m, Particle::eps(1e-3), sig).unwrap(),
    );
    // 2. A 5 mm piston, a 25 kg/m³ bead of sound speed 2350 m/s, c0 346 m/s, ρ0 1.184 kg/m³.
    let mut m2 = Acoustic::default();
    m2.transducer.piston_radius = 5e-3;
    m2.medium.sound_speed = 346.0;
    m2.medium.density = 1.184;
    let mut p2 = Particle::eps(1e-3);
    p2.density = 25.0;
    p2.sound_speed = 2350.0;
    check(
        "constants 2",
        TrapModel::new(board.clone(), m2, p2, sig).unwrap(),
    );
    // 3. A 1.5 mm bead on a harder drive (P_ref 12 Pa·m).
    let mut m3 = Acoustic::default();
    m3.transducer.p_ref = 12.0;
    check(
        "P_ref 12, 1.5 mm",
        TrapModel::new(board, m3, Particle::eps(1.5e-3), sig).unwrap(),
    );
}
