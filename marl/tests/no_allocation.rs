//! "No allocation per step": a counting allocator around the system one sees 10,000 joint
//! steps and resets of the grid world, and the plain-Rust actor's forward passes, allocate
//! nothing once built.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use marl::gridworld::{EnvConfig, GridWorld};
use marl::GridMap;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_resetting_and_acting_allocate_nothing() {
    let map = Arc::new(GridMap::paper());
    let mut env = GridWorld::new(map, EnvConfig::default()).unwrap();
    env.reset(Some(1)).unwrap();
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/policy/uk-maddpg.safetensors"
    ))
    .unwrap();
    let mut actors: Vec<_> = (0..2)
        .map(|i| marl::actor::Actor::from_safetensors(&bytes, i).unwrap())
        .collect();
    let mut actions = [0u8; 2];
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut episodes = 0;
    for t in 0..10_000u32 {
        for (i, a) in actions.iter_mut().enumerate() {
            let obs = &env.observations()[i * 55..(i + 1) * 55];
            // Greedy actions loop; every third step a fixed "random" one keeps episodes ending.
            *a = if t % 3 == 0 {
                ((t * 7 + i as u32) % 9) as u8
            } else {
                actors[i].act(obs) as u8
            };
        }
        if env.step(&actions).unwrap().finished() {
            env.reset(None).unwrap();
            episodes += 1;
        }
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(episodes >= 50, "only {episodes} episodes");
    assert_eq!(
        after - before,
        0,
        "{} allocations in 10,000 steps",
        after - before
    );
}
