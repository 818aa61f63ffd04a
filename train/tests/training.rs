//! Training with libtorch: the plain-Rust actor against tch on the same weights, a resumed run
//! against an uninterrupted one, and a short run that must learn.

use std::path::PathBuf;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use marl::metrics::read_rows;
use marl::metrics::EpisodeRow;
use train::config::TrainFile;
use train::maddpg::Mlp;
use train::seeds::SeedsOptions;

/// Training with nothing watching the episodes.
fn train_seeds(
    file: &TrainFile,
    out: &std::path::Path,
    opts: &SeedsOptions,
) -> Result<Vec<Vec<EpisodeRow>>, train::TrainError> {
    train::seeds::train_seeds(file, out, opts, &|_| {})
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("acoustobots-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(seeds: Vec<u64>, episodes: u64, resume: bool) -> SeedsOptions {
    SeedsOptions {
        seeds,
        episodes,
        resume,
        jobs: 2,
        progress: false,
    }
}

#[test]
fn the_plain_rust_actor_matches_tch_on_the_same_weights() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let net = Mlp::new(&[55, 64, 64, 9], &mut rng);
    let mut actor = net.to_actor();
    for k in 0..50 {
        let obs: Vec<f32> = (0..55)
            .map(|i| ((i * 31 + k * 7) as f32 * 0.173).sin())
            .collect();
        let want = tch::no_grad(|| net.forward(&Tensor::from_slice(&obs).view([1, 55])));
        let mut want_v = vec![0f32; 9];
        want.copy_data(&mut want_v, 9);
        let got = actor.logits(&obs);
        for (g, w) in got.iter().zip(&want_v) {
            // Float precision: the sums run in another order.
            assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "{g} vs {w}");
        }
        assert_eq!(
            actor.act(&obs) as i64,
            want.argmax(-1, false).int64_value(&[0])
        );
    }
}

#[test]
fn a_resumed_run_continues_exactly_where_it_stopped() {
    let mut file = TrainFile::default();
    file.checkpoint_every = 5;
    file.maddpg.learning_starts = 50;
    file.maddpg.update_every = 10;
    let (whole, split) = (temp("whole"), temp("split"));
    let a = train_seeds(&file, &whole, &opts(vec![4], 20, false)).unwrap();
    train_seeds(&file, &split, &opts(vec![4], 10, false)).unwrap();
    let b = train_seeds(&file, &split, &opts(vec![4], 20, true)).unwrap();
    assert_eq!(
        a, b,
        "a run resumed at episode 10 must equal the uninterrupted one"
    );
    assert_eq!(read_rows(&split.join("seed-4/metrics.csv")).unwrap(), a[0]);
    let wa = std::fs::read(whole.join("seed-4/actors.safetensors")).unwrap();
    let wb = std::fs::read(split.join("seed-4/actors.safetensors")).unwrap();
    assert_eq!(wa, wb, "the same weights, bit for bit");
    // Another training file cannot resume this run.
    let mut other = file.clone();
    other.maddpg.gamma = 0.9;
    let e = train_seeds(&other, &split, &opts(vec![4], 30, true)).unwrap_err();
    assert!(e.to_string().contains("other settings"), "{e}");
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&split);
}

#[test]
fn seeds_are_deterministic_whatever_runs_beside_them() {
    let file = TrainFile {
        checkpoint_every: 100,
        ..TrainFile::default()
    };
    let (one, two) = (temp("one"), temp("two"));
    let alone = train_seeds(
        &file,
        &one,
        &SeedsOptions {
            jobs: 1,
            ..opts(vec![1], 15, false)
        },
    )
    .unwrap();
    // Watched as they come, every row of every seed, in order within a seed.
    let seen = std::sync::Mutex::new(Vec::<EpisodeRow>::new());
    let watch = |r: &EpisodeRow| seen.lock().unwrap().push(*r);
    let together =
        train::seeds::train_seeds(&file, &two, &opts(vec![0, 1], 15, false), &watch).unwrap();
    assert_eq!(alone[0], together[1]);
    let seen = seen.into_inner().unwrap();
    for (s, rows) in together.iter().enumerate() {
        let of_seed: Vec<EpisodeRow> = seen
            .iter()
            .filter(|r| r.seed == s as u64)
            .copied()
            .collect();
        assert_eq!(&of_seed, rows);
    }
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&two);
}

/// A short run on the paper's map must learn: from the first 100 episodes to the last 100 of
/// 1500, the mean total reward rises by more than 40 (the paper's curve rises ~80 in 2000).
#[test]
fn a_short_training_run_learns_to_reach_the_goal() {
    let file = TrainFile {
        checkpoint_every: 500,
        ..TrainFile::default()
    };
    let out = temp("learn");
    let rows = train_seeds(&file, &out, &opts(vec![0], 1500, false))
        .unwrap()
        .remove(0);
    let mean = |r: &[marl::metrics::EpisodeRow]| {
        r.iter().map(|x| x.total_reward as f64).sum::<f64>() / r.len() as f64
    };
    let (first, last) = (mean(&rows[..100]), mean(&rows[1400..]));
    assert!(
        last > first + 40.0,
        "first 100: {first:.1}, last 100: {last:.1}"
    );
    // The trained actors read back for the robots.
    let actor = marl::actor::Actor::load(&out.join("seed-0/actors.safetensors"), 1).unwrap();
    assert_eq!((actor.inputs(), actor.outputs()), (55, 9));
    let _ = std::fs::remove_dir_all(&out);
}
