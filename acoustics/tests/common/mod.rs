//! Set-ups shared by the fast-path tests.
#![allow(dead_code)] // each test file uses its own subset

use acoustics::*;

/// The default board, medium and 1 mm EPS bead, with the planner's trap for height `h` and its
/// equilibrium.
pub fn trap_at(h: f64) -> (Board, Acoustic, Particle, Trap, f64) {
    let board = Board::acoustobots_8x8();
    let model = Acoustic::default();
    let bead = Particle::eps(0.001);
    let mut tm = TrapModel::new(board.clone(), model, bead, Signature::default()).unwrap();
    let (trap, eq) = tm.plan(h).unwrap();
    (board, model, bead, trap, eq)
}

/// The bead's weight, N.
pub fn weight(p: &Particle) -> f64 {
    p.mass() * 9.80665
}

/// Transducers of `board` rotated by `angle` about x, then shifted: (positions, normals).
pub fn placed(board: &Board, angle: f64, shift: [f64; 3]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let (s, c) = angle.sin_cos();
    let rot = |v: [f64; 3]| [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]];
    board
        .transducers
        .iter()
        .map(|t| {
            let p = rot(t.position);
            (
                [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]],
                rot(t.normal),
            )
        })
        .unzip()
}

/// `board`'s field in its own frame emitting `acts`, and the frame that places it as [`placed`]
/// places its transducers (rotated by `angle` about x, then shifted).
pub fn framed(
    board: &Board,
    model: &Acoustic,
    (angle, shift): (f64, [f64; 3]),
    acts: &[Activation],
) -> (std::sync::Arc<ArrayField>, BoardFrame) {
    let (pos, nor) = placed(board, 0.0, [0.0; 3]);
    let field = ArrayField::from_sources(model, &pos, &nor, None, acts).unwrap();
    let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), angle);
    (field.into(), BoardFrame::new(turn, shift))
}
