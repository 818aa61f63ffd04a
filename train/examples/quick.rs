use std::time::Instant;
fn main() {
    let eps: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    let file = train::config::TrainFile::default();
    let out = std::path::PathBuf::from("/tmp/quick-train");
    let _ = std::fs::remove_dir_all(&out);
    let t = Instant::now();
    let rows = train::seeds::train_seeds(
        &file,
        &out,
        &train::seeds::SeedsOptions {
            seeds: vec![0],
            episodes: eps,
            resume: false,
            jobs: 1,
            progress: false,
        },
    )
    .unwrap();
    let dt = t.elapsed().as_secs_f64();
    let r = &rows[0];
    let last: Vec<_> = r.iter().rev().take(100).collect();
    let mean = last.iter().map(|x| x.total_reward).sum::<f32>() / last.len() as f32;
    let succ = last.iter().map(|x| x.success as f32).sum::<f32>() / last.len() as f32;
    let steps: u32 = r.iter().map(|x| x.steps).sum();
    println!("{eps} episodes {dt:.1}s = {:.1} ep/s, {steps} steps; last100 reward {mean:.1} success {succ:.2}", eps as f64 / dt);
}
