//! Where one board's array frame sits in another's: the rigid map that takes a neighbour's
//! field, computed in its own frame where its transducers never move, into a bead's frame.
//! A moving neighbour then costs no placing of its transducers: its field is evaluated in its own
//! frame and its derivatives turned ([`turned_derivs`]; the expansions' terms in
//! `src/expansion.rs`).

use nalgebra::{Rotation3, Vector3};

use crate::bead::PoseState;

/// The map x ↦ R·x + s from a board's own array frame into another frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardFrame {
    pub rotation: Rotation3<f64>,
    pub shift: Vector3<f64>,
}

impl BoardFrame {
    /// The board is where the frame is.
    pub fn identity() -> Self {
        BoardFrame {
            rotation: Rotation3::identity(),
            shift: Vector3::zeros(),
        }
    }

    /// Turned by `rotation`, then shifted by `shift`.
    pub fn new(rotation: Rotation3<f64>, shift: [f64; 3]) -> Self {
        BoardFrame {
            rotation,
            shift: Vector3::from(shift),
        }
    }

    /// The frame of the array at `theirs` seen from the array at `mine` (both in the world).
    pub fn between(theirs: &PoseState, mine: &PoseState) -> Self {
        let inv = mine.orientation.inverse();
        BoardFrame {
            rotation: (inv * theirs.orientation).to_rotation_matrix(),
            shift: inv * (theirs.position - mine.position),
        }
    }

    /// A point of the board's own frame, in this frame.
    pub fn place(&self, r: [f64; 3]) -> [f64; 3] {
        (self.rotation * Vector3::from(r) + self.shift).into()
    }

    /// A direction of the board's own frame, in this frame.
    pub fn turn(&self, v: [f64; 3]) -> [f64; 3] {
        (self.rotation * Vector3::from(v)).into()
    }

    /// A point of this frame, in the board's own frame.
    pub fn to_own(&self, r: [f64; 3]) -> [f64; 3] {
        self.rotation
            .inverse_transform_vector(&(Vector3::from(r) - self.shift))
            .into()
    }

    /// The rotation's rows: `m[a][i]` turns own axis i into this frame's axis a.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let m = self.rotation.matrix();
        std::array::from_fn(|a| std::array::from_fn(|i| m[(a, i)]))
    }

    /// Every bit of the map: two frames with the same bits place every point alike.
    pub fn bits(&self) -> [u64; 12] {
        let m = self.rotation.matrix();
        std::array::from_fn(|k| if k < 9 { m[k] } else { self.shift[k - 9] }.to_bits())
    }

    /// Whether every number of the map is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation
            .matrix()
            .iter()
            .chain(self.shift.iter())
            .all(|v| v.is_finite())
    }
}

/// p, ∇p and the Hessian taken in a board's own frame, turned into the frame it is placed in
/// (the expansions' own turning, on these terms alone).
pub use crate::expansion::turned_derivs;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{FieldDerivs, C64};
    use nalgebra::UnitQuaternion;

    #[test]
    fn a_point_placed_and_taken_back_is_where_it_was() {
        let f = BoardFrame::new(
            Rotation3::from_euler_angles(0.3, -0.2, 1.1),
            [0.2, -0.1, 0.03],
        );
        let r = [0.01, -0.02, 0.05];
        let back = f.to_own(f.place(r));
        for k in 0..3 {
            // To rounding of the 0.2 m shift.
            assert!((back[k] - r[k]).abs() < 1e-16, "{back:?}");
        }
        // The turn is the placing less the shift.
        let (p, o) = (f.place(r), f.place([0.0; 3]));
        let t = f.turn(r);
        for k in 0..3 {
            assert!((p[k] - o[k] - t[k]).abs() < 1e-16);
        }
    }

    #[test]
    fn between_two_poses_is_the_world_map_of_one_into_the_other() {
        let pose = |x: f64, y: f64, yaw: f64| PoseState {
            orientation: UnitQuaternion::from_euler_angles(0.01, -0.02, yaw),
            ..PoseState::at_rest(Vector3::new(x, y, 0.1))
        };
        let (theirs, mine) = (pose(1.0, 0.5, 0.7), pose(0.2, 0.3, -1.2));
        let f = BoardFrame::between(&theirs, &mine);
        let r = Vector3::new(0.03, -0.01, 0.02);
        let want = mine.to_array(theirs.to_world(r));
        let got = Vector3::from(f.place(r.into()));
        assert!((got - want).norm() < 1e-15, "{got} against {want}");
    }

    /// A linear field plus a quadratic form, p = g·x + ½xᵀHx: its derivatives at a point of the
    /// own frame, turned, are the derivatives of the placed field at the placed point.
    #[test]
    fn turned_derivatives_are_those_of_the_placed_field() {
        let f = BoardFrame::new(Rotation3::from_euler_angles(0.5, 0.4, -0.9), [0.0; 3]);
        let c = |re: f64, im: f64| C64::new(re, im);
        let g = [c(1.0, 0.5), c(-2.0, 0.1), c(0.3, -0.7)];
        let h = [
            [c(2.0, 0.0), c(0.5, 1.0), c(-1.0, 0.2)],
            [c(0.5, 1.0), c(-3.0, 0.4), c(0.7, 0.0)],
            [c(-1.0, 0.2), c(0.7, 0.0), c(1.5, -0.6)],
        ];
        let d = FieldDerivs {
            p: c(0.0, 0.0),
            grad: g,
            hess: h,
        };
        let t = turned_derivs(&d, &f.matrix());
        // The placed field is p′(y) = p(Rᵀy): its gradient by central differences at y = 0
        // (exact for the linear part) and its Hessian by differences of that gradient.
        let p_own = |x: [f64; 3]| {
            let mut s = C64::new(0.0, 0.0);
            for i in 0..3 {
                s += g[i] * x[i];
                for j in 0..3 {
                    s += h[i][j] * (0.5 * x[i] * x[j]);
                }
            }
            s
        };
        let placed = |y: [f64; 3]| p_own(f.to_own(y));
        let e = 1e-4;
        for a in 0..3 {
            let mut up = [0.0; 3];
            up[a] = e;
            let dn = up.map(|v| -v);
            let ga = (placed(up) - placed(dn)) / (2.0 * e);
            assert!(
                (ga - t.grad[a]).norm() < 1e-9,
                "∂{a}: {ga} against {}",
                t.grad[a]
            );
            for b in 0..3 {
                let mut ub = up;
                ub[b] += e;
                let mut ubd = up;
                ubd[b] -= e;
                let mut db = dn;
                db[b] += e;
                let mut dbd = dn;
                dbd[b] -= e;
                let hab = (placed(ub) - placed(ubd) - placed(db) + placed(dbd)) / (4.0 * e * e);
                assert!(
                    (hab - t.hess[a][b]).norm() < 1e-6,
                    "∂{a}{b}: {hab} against {}",
                    t.hess[a][b]
                );
            }
        }
    }
}
