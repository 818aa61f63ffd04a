use acoustics::*;
#[test]
fn scratch() {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let p = Particle::eps(0.001);
    let g = Gorkov::new(&p, &model).unwrap();
    println!("K1 {:e} K2 {:e} mass {:e} weight {:e}", g.k1, g.k2, p.mass(), p.mass()*9.80665);
    for sig in [Signature::None, Signature::Twin{angle:0.0}, Signature::Vortex{charge:1}] {
        let mut tm = TrapModel::new(board.clone(), model, p, sig).unwrap();
        tm.quantise = false;
        let trap = tm.trap([0.0,0.0,0.05]).unwrap();
        println!("{sig:?} |p| focus {}", trap.field.pressure([0.0,0.0,0.05]).norm());
        for i in 0..25 {
            let z = 0.040 + i as f64 * 0.0005;
            let f = g.force_at(&trap.field, [0.0,0.0,z]).unwrap();
            let fx = g.force_at(&trap.field, [0.001,0.0,z]).unwrap();
            let fy = g.force_at(&trap.field, [0.0,0.001,z]).unwrap();
            println!("z {:.4} Fz/W {:.3} |p| {:.1}  Fx(1mm)/W {:.3} Fy(1mm)/W {:.3}", z, f[2]/(p.mass()*9.80665), trap.field.pressure([0.0,0.0,z]).norm(), fx[0]/(p.mass()*9.80665), fy[1]/(p.mass()*9.80665));
        }
    }
}
