//! The observation builder, one for the grid world and for the actor on a robot:
//! own position / G, (other − own) / G for each other agent, (goal − own) / G, then the
//! (2r + 1)² obstacle patch around the agent, row-major (dy outer, dx inner), 1 = obstacle,
//! cells off the grid 0. With two agents and r = 3 that is marl.md's 55 values.

use crate::grid::{Cell, GridMap};

/// Values in one agent's observation.
pub const fn observation_dim(agents: usize, view_radius: usize) -> usize {
    let side = 2 * view_radius + 1;
    2 + 2 * (agents.saturating_sub(1)) + 2 + side * side
}

/// Writes the observation of the agent at `own` into `out` (which must be
/// `observation_dim(1 + others, view_radius)` long).
pub fn observe(
    map: &GridMap,
    own: Cell,
    others: impl Iterator<Item = Cell>,
    goal: Cell,
    view_radius: usize,
    out: &mut [f32],
) {
    let g = map.side();
    let mut k = 0;
    let mut put = |v: f32, out: &mut [f32]| {
        out[k] = v;
        k += 1;
    };
    put(own[0] as f32 / g, out);
    put(own[1] as f32 / g, out);
    for o in others {
        put((o[0] - own[0]) as f32 / g, out);
        put((o[1] - own[1]) as f32 / g, out);
    }
    put((goal[0] - own[0]) as f32 / g, out);
    put((goal[1] - own[1]) as f32 / g, out);
    let r = view_radius as i32;
    for dy in -r..=r {
        for dx in -r..=r {
            let blocked = map.is_obstacle([own[0] + dx, own[1] + dy]);
            put(if blocked { 1.0 } else { 0.0 }, out);
        }
    }
    debug_assert_eq!(k, out.len(), "observation buffer of the wrong size");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_observation_has_55_values_laid_out_as_marl_md_says() {
        assert_eq!(observation_dim(2, 3), 55);
        let map = GridMap::paper();
        let mut out = vec![0.0; 55];
        // (9, 0): the top row, nine obstacles to its left.
        observe(&map, [9, 0], [[12, 4]].into_iter(), [20, 19], 3, &mut out);
        assert_eq!(
            &out[..6],
            &[
                9.0 / 40.0,
                0.0,
                3.0 / 40.0,
                4.0 / 40.0,
                11.0 / 40.0,
                19.0 / 40.0
            ]
        );
        let patch = &out[6..];
        // Rows above the grid (dy < 0) are off the grid: 0.
        assert!(patch[..21].iter().all(|&v| v == 0.0));
        // Row dy = 0: x = 6..=12; x 6, 7, 8 are '#', 9.. are free.
        assert_eq!(&patch[21..28], &[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
