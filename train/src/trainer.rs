//! One training run (one seed): episodes of the grid world, transitions into the replay, an
//! update every `update_every` steps, per-episode metrics, and checkpoints that a later run
//! resumes from exactly.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use marl::gridworld::GridWorld;
use marl::metrics::{read_rows, EpisodeRow};
use marl::GridMap;

use crate::config::TrainFile;
use crate::maddpg::{episode_rng, Maddpg, Mlp};
use crate::TrainError;

/// What a checkpoint records beside its tensors.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct CheckpointState {
    /// The training file the run was started with (a resume must use the same).
    settings: String,
    seed: u64,
    episodes_done: u64,
    env_steps: u64,
    replay_len: usize,
    replay_pos: usize,
    adam_steps: Vec<[i64; 2]>,
}

/// One seed's run, in its own folder of the output.
pub struct SeedRun {
    pub seed: u64,
    pub dir: PathBuf,
    file: TrainFile,
    env: GridWorld,
    learner: Maddpg,
    pub rows: Vec<EpisodeRow>,
    env_steps: u64,
}

impl SeedRun {
    /// A fresh run, or the one checkpointed in `dir` when `resume` (and one is there).
    pub fn start(
        file: &TrainFile,
        map: Arc<GridMap>,
        seed: u64,
        dir: PathBuf,
        resume: bool,
    ) -> Result<Self, TrainError> {
        let env = GridWorld::new(map, file.env).map_err(TrainError::Marl)?;
        let mut init = ChaCha8Rng::seed_from_u64(seed);
        init.set_stream(u64::MAX);
        let learner = Maddpg::new(file.maddpg, env.agents(), env.obs_dim(), &mut init);
        let mut run = Self {
            seed,
            dir,
            file: file.clone(),
            env,
            learner,
            rows: Vec::new(),
            env_steps: 0,
        };
        if resume && run.checkpoint_path().exists() {
            run.load()?;
        }
        Ok(run)
    }

    pub fn episodes_done(&self) -> u64 {
        self.rows.len() as u64
    }

    /// Plays and learns from one episode; returns its metrics.
    pub fn episode(&mut self) -> Result<EpisodeRow, TrainError> {
        let ep = self.episodes_done();
        let mut rng = episode_rng(self.seed, ep, 0);
        let env_seed = rand::Rng::random::<u64>(&mut episode_rng(self.seed, ep, 1));
        self.env.reset(Some(env_seed)).map_err(TrainError::Marl)?;
        let (n, dim) = (self.env.agents(), self.env.obs_dim());
        let mut obs = vec![0.0; n * dim];
        let mut actions = vec![0u8; n];
        let cfg = self.file.maddpg;
        loop {
            obs.copy_from_slice(self.env.observations());
            self.learner.explore(&obs, &mut rng, &mut actions);
            let step = self.env.step(&actions).map_err(TrainError::Marl)?;
            let finished = step.finished();
            self.learner.replay.push(
                &obs,
                &actions,
                step.rewards,
                step.observations,
                step.terminated,
            );
            self.env_steps += 1;
            if self.learner.replay.len >= cfg.learning_starts
                && self.env_steps % cfg.update_every as u64 == 0
            {
                self.learner.update(&mut rng);
            }
            if finished {
                break;
            }
        }
        let row = EpisodeRow::new(self.seed, ep, self.env.metrics());
        if !row.total_reward.is_finite() {
            return Err(TrainError::Diverged(format!(
                "seed {}, episode {ep}: the total reward is {}",
                self.seed, row.total_reward
            )));
        }
        self.rows.push(row);
        Ok(row)
    }

    /// The learner's actors as plain-Rust networks.
    pub fn actors(&self) -> &[marl::actor::Actor] {
        &self.learner.actors
    }

    fn checkpoint_path(&self) -> PathBuf {
        self.dir.join("checkpoint.safetensors")
    }

    /// Writes metrics.csv, actors.safetensors and the checkpoint, each to a temporary name then
    /// renamed, so an interruption leaves the previous set whole.
    pub fn save(&self) -> Result<(), TrainError> {
        fs::create_dir_all(&self.dir).map_err(|e| io(&self.dir, e))?;
        self.write_metrics()?;
        let actors = marl::actor::to_safetensors(&self.learner.actors);
        write_atomic(&self.dir.join("actors.safetensors"), &actors)?;
        let named = self.named_tensors();
        let tmp = self.dir.join("checkpoint.safetensors.tmp");
        Tensor::write_safetensors(&named, &tmp)
            .map_err(|e| TrainError::Io(format!("{}: {e}", tmp.display())))?;
        fs::rename(&tmp, self.checkpoint_path()).map_err(|e| io(&tmp, e))?;
        let state = serde_json::to_vec_pretty(&self.state()).expect("state serialises");
        write_atomic(&self.dir.join("checkpoint.json"), &state)
    }

    fn write_metrics(&self) -> Result<(), TrainError> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in &self.rows {
            w.serialize(r).map_err(|e| TrainError::Io(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| TrainError::Io(e.to_string()))?;
        write_atomic(&self.dir.join("metrics.csv"), &bytes)
    }

    fn state(&self) -> CheckpointState {
        CheckpointState {
            settings: self.file.fingerprint(),
            seed: self.seed,
            episodes_done: self.episodes_done(),
            env_steps: self.env_steps,
            replay_len: self.learner.replay.len,
            replay_pos: self.learner.replay.pos,
            adam_steps: self
                .learner
                .agents
                .iter()
                .map(|a| [a.actor_opt.step, a.critic_opt.step])
                .collect(),
        }
    }

    fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, a) in self.learner.agents.iter().enumerate() {
            let nets: [(&str, &Mlp); 4] = [
                ("actor", &a.actor),
                ("critic", &a.critic),
                ("target_actor", &a.target_actor),
                ("target_critic", &a.target_critic),
            ];
            for (name, net) in nets {
                push_net(&mut out, &format!("{name}.{i}"), &net.params);
            }
            push_net(&mut out, &format!("adam.actor.{i}.m"), &a.actor_opt.m);
            push_net(&mut out, &format!("adam.actor.{i}.v"), &a.actor_opt.v);
            push_net(&mut out, &format!("adam.critic.{i}.m"), &a.critic_opt.m);
            push_net(&mut out, &format!("adam.critic.{i}.v"), &a.critic_opt.v);
        }
        let r = &self.learner.replay;
        out.push(("replay.obs".into(), Tensor::from_slice(&r.obs)));
        out.push(("replay.next_obs".into(), Tensor::from_slice(&r.next_obs)));
        out.push(("replay.rewards".into(), Tensor::from_slice(&r.rewards)));
        out.push(("replay.dones".into(), Tensor::from_slice(&r.dones)));
        out.push(("replay.actions".into(), Tensor::from_slice(&r.actions)));
        out
    }

    fn load(&mut self) -> Result<(), TrainError> {
        let json_path = self.dir.join("checkpoint.json");
        let text = userfile::read_text(&json_path, 1 << 20).map_err(|e| io(&json_path, e))?;
        let state: CheckpointState = serde_json::from_str(&text)
            .map_err(|e| TrainError::Io(format!("{}: {e}", json_path.display())))?;
        if state.settings != self.file.fingerprint() || state.seed != self.seed {
            return Err(TrainError::Resume(format!(
                "{} was written by a run with other settings or another seed: resume with the same training file, or use another --out",
                json_path.display()
            )));
        }
        let path = self.checkpoint_path();
        let named = Tensor::read_safetensors(&path)
            .map_err(|e| TrainError::Io(format!("{}: {e}", path.display())))?;
        let find = |name: &str| find(&named, &path, name);
        for (i, a) in self.learner.agents.iter_mut().enumerate() {
            let nets: [(String, &mut Vec<Tensor>); 8] = [
                (format!("actor.{i}"), &mut a.actor.params),
                (format!("critic.{i}"), &mut a.critic.params),
                (format!("target_actor.{i}"), &mut a.target_actor.params),
                (format!("target_critic.{i}"), &mut a.target_critic.params),
                (format!("adam.actor.{i}.m"), &mut a.actor_opt.m),
                (format!("adam.actor.{i}.v"), &mut a.actor_opt.v),
                (format!("adam.critic.{i}.m"), &mut a.critic_opt.m),
                (format!("adam.critic.{i}.v"), &mut a.critic_opt.v),
            ];
            for (prefix, params) in nets {
                load_net(params, &prefix, &named, &path)?;
            }
            let [sa, sc] = *state.adam_steps.get(i).ok_or_else(|| {
                TrainError::Resume(format!(
                    "{}: no optimiser step for agent {i}",
                    json_path.display()
                ))
            })?;
            a.actor_opt.step = sa;
            a.critic_opt.step = sc;
        }
        let r = &mut self.learner.replay;
        copy_f32(find("replay.obs")?, &mut r.obs)?;
        copy_f32(find("replay.next_obs")?, &mut r.next_obs)?;
        copy_f32(find("replay.rewards")?, &mut r.rewards)?;
        copy_f32(find("replay.dones")?, &mut r.dones)?;
        let acts = find("replay.actions")?;
        if acts.numel() != r.actions.len() {
            return Err(TrainError::Resume(
                "replay.actions has the wrong size".into(),
            ));
        }
        let n = r.actions.len();
        acts.copy_data(&mut r.actions, n);
        r.len = state.replay_len;
        r.pos = state.replay_pos;
        self.env_steps = state.env_steps;
        self.rows = read_rows(&self.dir.join("metrics.csv"))?;
        self.rows.truncate(state.episodes_done as usize);
        if self.rows.len() as u64 != state.episodes_done {
            return Err(TrainError::Resume(format!(
                "{}: {} episodes recorded, the checkpoint has {}",
                self.dir.display(),
                self.rows.len(),
                state.episodes_done
            )));
        }
        for (a, actor) in self.learner.agents.iter().zip(&mut self.learner.actors) {
            a.actor.copy_into(actor);
        }
        Ok(())
    }
}

fn push_net(out: &mut Vec<(String, Tensor)>, prefix: &str, params: &[Tensor]) {
    for (k, p) in params.chunks(2).enumerate() {
        out.push((format!("{prefix}.{k}.weight"), p[0].detach().copy()));
        if let Some(b) = p.get(1) {
            out.push((format!("{prefix}.{k}.bias"), b.detach().copy()));
        }
    }
}

fn find<'a>(
    named: &'a [(String, Tensor)],
    path: &Path,
    name: &str,
) -> Result<&'a Tensor, TrainError> {
    named
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, t)| t)
        .ok_or_else(|| TrainError::Resume(format!("{}: no tensor {name}", path.display())))
}

fn load_net(
    params: &mut [Tensor],
    prefix: &str,
    named: &[(String, Tensor)],
    path: &Path,
) -> Result<(), TrainError> {
    for (idx, p) in params.iter_mut().enumerate() {
        let kind = if idx % 2 == 0 { "weight" } else { "bias" };
        let src = find(named, path, &format!("{prefix}.{}.{kind}", idx / 2))?;
        if src.size() != p.size() {
            return Err(TrainError::Resume(format!(
                "{prefix}: a tensor of shape {:?}, the network has {:?}",
                src.size(),
                p.size()
            )));
        }
        tch::no_grad(|| p.copy_(src));
    }
    Ok(())
}

fn copy_f32(src: &Tensor, dst: &mut [f32]) -> Result<(), TrainError> {
    if src.numel() != dst.len() || src.kind() != Kind::Float {
        return Err(TrainError::Resume(
            "a replay tensor has the wrong size or type".into(),
        ));
    }
    src.copy_data(dst, dst.len());
    Ok(())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, bytes).map_err(|e| io(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| io(path, e))
}

fn io(path: &Path, e: std::io::Error) -> TrainError {
    TrainError::Io(format!("{}: {e}", path.display()))
}
