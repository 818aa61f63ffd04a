//! How far holding a passing neighbour's field (its board frozen, for 2 ms at a time, where it
//! will be at the window's end: the twin's releases before the spans) puts the force on a bead
//! from the force with the board where it really is; and the field interpolated in time between
//! exact ends after demodulating by e^{ik·R} (R from the bead to the neighbour's board centre),
//! as `BeadSim::set_neighbours_over` does, over spans of 2 to 20 ms (the twin's step: 10 ms).
//!
//! `cargo run --release -p acoustics --example neighbour_hold_error -- [OFFSET_M] [V_REL] [TURN]`
//! (defaults 0.25 m abreast, 0.44 m/s relative, no turn): a bead in its 2 cm trap on a board at
//! rest, the same board with the same drive passing along x at OFFSET_M along y, turning at TURN
//! rad/s. Errors are the worst over the pass, in units of the bead's weight.
use acoustics::*;

fn arg(k: usize, default: f64) -> f64 {
    match std::env::args().nth(k).map(|s| s.parse::<f64>()) {
        None => default,
        Some(Ok(v)) if v.is_finite() => v,
        Some(_) => {
            eprintln!("usage: neighbour_hold_error [OFFSET_M] [V_REL_M_PER_S] [TURN_RAD_PER_S]");
            std::process::exit(2)
        }
    }
}

fn main() -> Result<()> {
    let (offset, vrel, turn) = (arg(1, 0.25), arg(2, 0.44).max(0.01), arg(3, 0.0));
    let (board, model, bead) = (
        Board::acoustobots_8x8(),
        Acoustic::default(),
        Particle::eps(0.001),
    );
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default())?;
    let (trap, eq) = tm.plan(0.02)?;
    let gorkov = Gorkov::new(&bead, &model)?;
    let weight = bead.mass() * 9.80665;
    let c = board.centre();
    let r = [c[0], c[1], eq];
    let own = trap.field.derivs(r);
    let k = model.wavenumber();
    // The neighbour's field at the bead at time t, and the bead's distance to its centre.
    let neighbour = |t: f64| -> Result<(FieldDerivs, f64)> {
        let (s, co) = (turn * t).sin_cos();
        let o = [c[0] + vrel * t, c[1] + offset, c[2]];
        let pos: Vec<[f64; 3]> = board
            .transducers
            .iter()
            .map(|tr| {
                let d = [tr.position[0] - c[0], tr.position[1] - c[1]];
                [
                    o[0] + co * d[0] - s * d[1],
                    o[1] + s * d[0] + co * d[1],
                    tr.position[2],
                ]
            })
            .collect();
        let nor: Vec<[f64; 3]> = board.transducers.iter().map(|tr| tr.normal).collect();
        let f = ArrayField::from_sources(&model, &pos, &nor, None, &trap.activations)?;
        let dist = ((r[0] - o[0]).powi(2) + (r[1] - o[1]).powi(2) + (r[2] - o[2]).powi(2)).sqrt();
        Ok((f.derivs(r), dist))
    };
    let force = |d: FieldDerivs| {
        let mut total = own;
        total += d;
        gorkov.force(&total)
    };
    let gap = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() / weight
    };
    let periods = [2e-3, 5e-3, 10e-3, 20e-3];
    let (mut hold, mut effect, mut interp) = (0.0f64, 0.0f64, [0.0f64; 4]);
    let (t0, fine) = (-0.5 / vrel, 1e-4);
    for i in 0..(1.0 / vrel / fine) as usize {
        let t = t0 + i as f64 * fine;
        let (exact, dist) = neighbour(t)?;
        let fe = force(exact);
        effect = effect.max(gap(fe, gorkov.force(&own)));
        let window = t0 + ((t - t0) / 2e-3).floor() * 2e-3;
        hold = hold.max(gap(force(neighbour(window + 2e-3)?.0), fe));
        for (q, &p) in periods.iter().enumerate() {
            let ta = t0 + ((t - t0) / p).floor() * p;
            let s = (t - ta) / p;
            let ((da, ra), (db, rb)) = (neighbour(ta)?, neighbour(ta + p)?);
            let mut d = da * C64::from_polar(1.0 - s, k * (dist - ra));
            d += db * C64::from_polar(s, k * (dist - rb));
            interp[q] = interp[q].max(gap(force(d), fe));
        }
    }
    println!("board {offset} m abreast, {vrel} m/s relative, turning {turn} rad/s:");
    println!("  the neighbour changes the force by up to {effect:.2e} of the weight");
    println!("  held 2 ms at the window's end (the releases before): worst error {hold:.2e}");
    for (q, &p) in periods.iter().enumerate() {
        println!(
            "  interpolated over {:>2.0} ms, demodulated: worst error {:.2e}",
            p * 1e3,
            interp[q]
        );
    }
    Ok(())
}
