//! The grid world's rules, step by step, against rewards worked out by hand from the rules
//! (docs/policy.md, after ../shared/docs/marl.md) on a 9×9 map with one obstacle at (4, 4).

use std::sync::Arc;

use marl::gridworld::{EnvConfig, GridWorld};
use marl::GridMap;

const OPEN_9X9: &str = "\
.........
.........
.........
.........
....#....
.........
.........
.........
.........
";

fn env(goal: [i32; 2], starts: &[[i32; 2]]) -> GridWorld {
    let map = GridMap::from_text(OPEN_9X9, vec![]).unwrap();
    let mut env = GridWorld::new(Arc::new(map), EnvConfig::default()).unwrap();
    env.reset_to(goal, starts).unwrap();
    env
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}

#[test]
fn a_move_into_an_obstacle_stays_and_pays_proximity_step_and_idle() {
    let mut e = env([8, 4], &[[3, 4], [0, 0]]);
    let s = e.step(&[1, 8]).unwrap();
    // Agent 0 bumps into (4, 4): it stays, 1 cell from the obstacle: −0.5·(1 − 1/2) = −0.25,
    // no progress, −0.02 step, −0.05 idle.
    assert!(close(s.rewards[0], -0.25 - 0.02 - 0.05), "{:?}", s.rewards);
    // Agent 1 stays on purpose, far from the obstacle: −0.02 − 0.05.
    assert!(close(s.rewards[1], -0.07), "{:?}", s.rewards);
    assert_eq!(e.positions(), &[[3, 4], [0, 0]]);
}

#[test]
fn proximity_on_the_diagonal_uses_the_euclidean_distance() {
    let mut e = env([8, 8], &[[2, 3], [0, 8]]);
    // (2, 3) → (3, 3): √2 from the obstacle: −0.5·(1 − √2/2); progress √(36+25) − √(25+25).
    let s = e.step(&[1, 8]).unwrap();
    let want = -0.5 * (1.0 - 2f32.sqrt() / 2.0) + 2.0 * (61f32.sqrt() - 50f32.sqrt()) - 0.02;
    assert!(close(s.rewards[0], want), "{} vs {want}", s.rewards[0]);
}

#[test]
fn moves_are_clipped_at_the_edge_and_count_as_not_moving() {
    let mut e = env([8, 8], &[[0, 0], [8, 0]]);
    // Agent 0 goes up-left off the corner: clipped back to (0, 0), so idle.
    let s = e.step(&[4, 8]).unwrap();
    assert!(close(s.rewards[0], -0.07), "{:?}", s.rewards);
    assert_eq!(e.positions()[0], [0, 0]);
}

#[test]
fn two_agents_on_one_cell_both_pay_the_collision_once() {
    let mut e = env([8, 8], &[[1, 1], [3, 1]]);
    let s = e.step(&[1, 0]).unwrap();
    let r0 = 2.0 * (98f32.sqrt() - 85f32.sqrt()) - 0.02 - 2.0;
    let r1 = 2.0 * (74f32.sqrt() - 85f32.sqrt()) - 0.02 - 2.0;
    assert!(
        close(s.rewards[0], r0) && close(s.rewards[1], r1),
        "{:?}",
        s.rewards
    );
    assert_eq!(s.info.collisions, 1);
    assert!(close(s.info.total_reward, r0 + r1));
}

#[test]
fn an_agent_done_first_stops_scores_nothing_then_shares_the_team_bonus() {
    let mut e = env([8, 8], &[[6, 8], [2, 8]]);
    // Step 1: agent 0 reaches (7, 8), 1 cell from the goal (< 1.5): +20 and done.
    let s = e.step(&[1, 1]).unwrap();
    assert_eq!(s.rewards, &[20.0, 1.98]);
    assert_eq!(s.terminated, &[true, false]);
    assert!(!s.finished());
    // Steps 2–4: agent 0 neither moves nor scores; agent 1 gains a cell a step.
    for _ in 0..3 {
        let s = e.step(&[1, 1]).unwrap();
        assert_eq!(s.rewards[0], 0.0);
        assert!(close(s.rewards[1], 1.98));
    }
    assert_eq!(e.positions()[0], [7, 8]);
    // Step 5: agent 1 reaches (7, 8) too: +20, and the team bonus +10 to each. Standing on the
    // done agent's cell is no collision: agent 1 took the goal branch, not the moving one.
    let s = e.step(&[1, 1]).unwrap();
    assert_eq!(s.rewards, &[10.0, 30.0]);
    assert_eq!(s.terminated, &[true, true]);
    assert_eq!(s.truncated, &[false, false]);
    assert!(s.finished() && s.info.success);
    assert_eq!((s.info.steps, s.info.collisions), (5, 0));
    assert!(close(s.info.total_reward, 20.0 + 1.98 * 4.0 + 10.0 + 30.0));
    assert!(
        e.step(&[8, 8]).is_err(),
        "a step after the end must be refused"
    );
}

#[test]
fn the_episode_is_truncated_at_100_steps() {
    let mut e = env([8, 8], &[[0, 0], [0, 8]]);
    for t in 1..=100 {
        let s = e.step(&[8, 8]).unwrap();
        assert!(close(s.rewards[0], -0.07) && close(s.rewards[1], -0.07));
        assert_eq!(s.truncated, &[t == 100, t == 100], "step {t}");
        assert_eq!(s.terminated, &[false, false]);
    }
    let m = *e.metrics();
    assert!(!m.success && m.steps == 100);
    assert!((m.total_reward + 14.0).abs() < 1e-4, "{}", m.total_reward);
    // Mean distance to the goal: (√128 + 8) / 2.
    assert!(close(m.mean_distance, (128f32.sqrt() + 8.0) / 2.0));
    assert!(e.step(&[8, 8]).is_err());
}

#[test]
fn observations_follow_the_moves() {
    let mut e = env([8, 8], &[[1, 1], [5, 2]]);
    let s = e.step(&[7, 8]).unwrap(); // agent 0 to (2, 2)
    let o = &s.observations[..55];
    let g = 9.0;
    assert_eq!(&o[..6], &[2.0 / g, 2.0 / g, 3.0 / g, 0.0, 6.0 / g, 6.0 / g]);
    // The obstacle (4, 4) is at (+2, +2) in agent 0's patch: row 5, column 5 of 7.
    let patch = &o[6..];
    assert_eq!(patch.iter().sum::<f32>(), 1.0);
    assert_eq!(patch[5 * 7 + 5], 1.0);
    // Agent 1 sees agent 0 at (−3, 0).
    assert_eq!(&s.observations[55 + 2..55 + 4], &[-3.0 / g, 0.0]);
}

#[test]
fn bad_actions_are_errors() {
    let mut e = env([8, 8], &[[0, 0], [0, 8]]);
    assert!(e.step(&[9, 0]).unwrap_err().to_string().contains("agent 0"));
    assert!(e.step(&[1]).is_err());
    assert!(e.step(&[1, 1, 1]).is_err());
}

#[test]
fn seeded_resets_draw_a_goal_and_distinct_starts_uniformly_from_the_candidates() {
    let map = Arc::new(GridMap::paper());
    let mut env = GridWorld::new(map.clone(), EnvConfig::default()).unwrap();
    let mut goal_counts = [0u32; 5];
    for seed in 0..5000 {
        env.reset(Some(seed)).unwrap();
        let (g, p) = (env.goal(), env.positions().to_vec());
        assert!(g != p[0] && g != p[1] && p[0] != p[1]);
        let k = map.candidates().iter().position(|&c| c == g).unwrap();
        goal_counts[k] += 1;
    }
    // Each candidate is the goal a fifth of the time: 1000 ± 4σ (σ = √(5000·0.2·0.8) ≈ 28).
    assert!(
        goal_counts.iter().all(|&c| (887..=1113).contains(&c)),
        "{goal_counts:?}"
    );
    env.reset(Some(7)).unwrap();
    let a = (env.goal(), env.positions().to_vec());
    env.reset(Some(7)).unwrap();
    assert_eq!(a, (env.goal(), env.positions().to_vec()));
}
