//! MADDPG (Lowe et al. 2017) for the grid world, with tch: centralised training, decentralised
//! execution. Per agent an actor (its observation → 9 logits) and a critic Q_i(every
//! observation, every one-hot action), both two hidden layers of 64 with ReLU and Xavier
//! initialisation. Discrete actions through the straight-through hard Gumbel-softmax, for
//! acting, for target actions and in the actor loss; greedy (argmax) when evaluating.
//!
//! Every random number (initial weights, Gumbel noise, replay indices) comes from the run's own
//! ChaCha generator, not libtorch's global one, so seeds trained side by side in one process are
//! each deterministic, and a resumed run continues exactly.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use marl::actor::{gumbel, Actor, Dense};
use marl::gridworld::N_ACTIONS;

/// The settings, the authors' values by default (their 5-seed configuration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaddpgConfig {
    /// Transitions per update.
    pub batch: usize,
    /// Replay capacity (transitions; the oldest go first).
    pub buffer: usize,
    /// Updates start once this many transitions are stored.
    pub learning_starts: usize,
    /// One update every this many environment steps.
    pub update_every: usize,
    pub gamma: f64,
    /// Soft target update θ' ← τθ + (1 − τ)θ'.
    pub tau: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    /// Width of both hidden layers.
    pub hidden: usize,
    /// Gradient-norm clip, per network.
    pub grad_clip: f64,
    /// Weight of mean(logits²) in the actor loss.
    pub logit_penalty: f64,
    /// Gumbel-softmax temperature.
    pub temperature: f64,
}

impl Default for MaddpgConfig {
    fn default() -> Self {
        Self {
            batch: 128,
            buffer: 50_000,
            learning_starts: 100,
            update_every: 50,
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 5e-5,
            critic_lr: 5e-4,
            hidden: 64,
            grad_clip: 0.5,
            logit_penalty: 1e-3,
            temperature: 1.0,
        }
    }
}

/// A multilayer perceptron as plain tensors: weights `[out, in]` and biases, ReLU between.
pub struct Mlp {
    pub params: Vec<Tensor>,
}

impl Mlp {
    /// Xavier-uniform weights (limit √(6 / (in + out))) and zero biases, drawn from `rng`.
    pub fn new(widths: &[usize], rng: &mut ChaCha8Rng) -> Self {
        let mut params = Vec::new();
        for w in widths.windows(2) {
            let (i, o) = (w[0], w[1]);
            let limit = (6.0 / (i + o) as f64).sqrt() as f32;
            let data: Vec<f32> = (0..i * o)
                .map(|_| rng.random_range(-limit..limit))
                .collect();
            params.push(Tensor::from_slice(&data).view([o as i64, i as i64]));
            params.push(Tensor::zeros([o as i64], (Kind::Float, tch::Device::Cpu)));
        }
        let params = params
            .into_iter()
            .map(|p| p.set_requires_grad(true))
            .collect();
        Self { params }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let layers = self.params.len() / 2;
        let mut h = x.shallow_clone();
        for k in 0..layers {
            h = h.linear(&self.params[2 * k], Some(&self.params[2 * k + 1]));
            if k + 1 < layers {
                h = h.relu();
            }
        }
        h
    }

    /// A copy that shares nothing (a target network).
    pub fn duplicate(&self) -> Self {
        let params = self
            .params
            .iter()
            .map(|p| p.detach().copy().set_requires_grad(true))
            .collect();
        Self { params }
    }

    /// θ' ← τθ + (1 − τ)θ'.
    pub fn soft_update_from(&mut self, src: &Mlp, tau: f64) {
        tch::no_grad(|| {
            for (t, s) in self.params.iter_mut().zip(&src.params) {
                let mixed = &*t * (1.0 - tau) + s * tau;
                t.copy_(&mixed);
            }
        });
    }

    fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// Scales the gradients so that their joint L2 norm is at most `max` (as PyTorch's
    /// clip_grad_norm_ does, with its 1e-6 guard).
    fn clip_grad_norm(&self, max: f64) {
        tch::no_grad(|| {
            let total: f64 = self
                .params
                .iter()
                .map(|p| p.grad().square().sum(Kind::Double).double_value(&[]))
                .sum::<f64>()
                .sqrt();
            let scale = max / (total + 1e-6);
            if scale < 1.0 {
                for p in &self.params {
                    let mut g = p.grad();
                    let scaled = &g * scale;
                    g.copy_(&scaled);
                }
            }
        });
    }

    /// Copies the weights into a plain-Rust actor of the same shape.
    pub fn copy_into(&self, actor: &mut Actor) {
        for (k, layer) in actor.layers_mut().iter_mut().enumerate() {
            let (w, b) = (&self.params[2 * k], &self.params[2 * k + 1]);
            w.copy_data(&mut layer.weight, layer.inputs * layer.outputs);
            b.copy_data(&mut layer.bias, layer.outputs);
        }
    }

    /// A plain-Rust actor with these weights.
    pub fn to_actor(&self) -> Actor {
        let layers = (0..self.params.len() / 2)
            .map(|k| {
                let w = &self.params[2 * k];
                let size = w.size();
                let (o, i) = (size[0] as usize, size[1] as usize);
                Dense {
                    inputs: i,
                    outputs: o,
                    weight: vec![0.0; i * o],
                    bias: vec![0.0; o],
                }
            })
            .collect();
        let mut actor = Actor::new(layers).expect("an MLP's own shapes fit");
        self.copy_into(&mut actor);
        actor
    }
}

/// Adam (Kingma & Ba; PyTorch's defaults β = (0.9, 0.999), ε = 1e-8) with its moments as plain
/// tensors, so that a checkpoint holds them and a resumed run continues exactly (tch's own
/// optimiser keeps its state out of reach).
pub struct Adam {
    pub lr: f64,
    pub step: i64,
    pub m: Vec<Tensor>,
    pub v: Vec<Tensor>,
}

impl Adam {
    const B1: f64 = 0.9;
    const B2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    pub fn new(net: &Mlp, lr: f64) -> Self {
        let zeros = || net.params.iter().map(Tensor::zeros_like).collect();
        Self {
            lr,
            step: 0,
            m: zeros(),
            v: zeros(),
        }
    }

    fn apply(&mut self, net: &mut Mlp) {
        self.step += 1;
        let c1 = 1.0 - Self::B1.powi(self.step as i32);
        let c2 = 1.0 - Self::B2.powi(self.step as i32);
        tch::no_grad(|| {
            for ((p, m), v) in net.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                let m_new = &*m * Self::B1 + &g * (1.0 - Self::B1);
                let v_new = &*v * Self::B2 + g.square() * (1.0 - Self::B2);
                m.copy_(&m_new);
                v.copy_(&v_new);
                let denom = (&*v / c2).sqrt() + Self::EPS;
                let p_new = &*p - (&*m / c1) / denom * self.lr;
                p.copy_(&p_new);
            }
        });
    }
}

/// One agent's networks and optimisers.
pub struct AgentNets {
    pub actor: Mlp,
    pub critic: Mlp,
    pub target_actor: Mlp,
    pub target_critic: Mlp,
    pub actor_opt: Adam,
    pub critic_opt: Adam,
}

/// Replay of joint transitions. One buffer per agent sampled with shared indices is the same
/// thing as one buffer of joint rows, which is what this keeps.
pub struct ReplayBuffer {
    pub capacity: usize,
    pub len: usize,
    /// Where the next transition goes.
    pub pos: usize,
    agents: usize,
    dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<u8>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub dones: Vec<f32>,
}

impl ReplayBuffer {
    pub fn new(capacity: usize, agents: usize, dim: usize) -> Self {
        Self {
            capacity,
            len: 0,
            pos: 0,
            agents,
            dim,
            obs: vec![0.0; capacity * agents * dim],
            actions: vec![0; capacity * agents],
            rewards: vec![0.0; capacity * agents],
            next_obs: vec![0.0; capacity * agents * dim],
            dones: vec![0.0; capacity * agents],
        }
    }

    pub fn push(
        &mut self,
        obs: &[f32],
        actions: &[u8],
        rewards: &[f32],
        next: &[f32],
        done: &[bool],
    ) {
        let (n, w) = (self.agents, self.agents * self.dim);
        let k = self.pos;
        self.obs[k * w..(k + 1) * w].copy_from_slice(obs);
        self.next_obs[k * w..(k + 1) * w].copy_from_slice(next);
        self.actions[k * n..(k + 1) * n].copy_from_slice(actions);
        self.rewards[k * n..(k + 1) * n].copy_from_slice(rewards);
        for (d, &b) in self.dones[k * n..(k + 1) * n].iter_mut().zip(done) {
            *d = f32::from(u8::from(b));
        }
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }
}

/// A sampled batch as tensors.
struct Batch {
    /// `[B, N·D]`: every agent's observation, side by side (the critic's input).
    obs: Tensor,
    next_obs: Tensor,
    /// `[B, N·9]` one-hot.
    actions: Tensor,
    rewards: Tensor,
    dones: Tensor,
}

/// The learner: every agent's networks, the replay, and the generator behind every draw.
pub struct Maddpg {
    pub cfg: MaddpgConfig,
    pub agents: Vec<AgentNets>,
    pub replay: ReplayBuffer,
    /// The plain-Rust copies of the actors, for acting between updates.
    pub actors: Vec<Actor>,
    n: usize,
    dim: usize,
}

impl Maddpg {
    pub fn new(cfg: MaddpgConfig, agents: usize, dim: usize, rng: &mut ChaCha8Rng) -> Self {
        let joint = agents * (dim + N_ACTIONS);
        let nets: Vec<AgentNets> = (0..agents)
            .map(|_| {
                let actor = Mlp::new(&[dim, cfg.hidden, cfg.hidden, N_ACTIONS], rng);
                let critic = Mlp::new(&[joint, cfg.hidden, cfg.hidden, 1], rng);
                AgentNets {
                    target_actor: actor.duplicate(),
                    target_critic: critic.duplicate(),
                    actor_opt: Adam::new(&actor, cfg.actor_lr),
                    critic_opt: Adam::new(&critic, cfg.critic_lr),
                    actor,
                    critic,
                }
            })
            .collect();
        let actors = nets.iter().map(|a| a.actor.to_actor()).collect();
        Self {
            replay: ReplayBuffer::new(cfg.buffer, agents, dim),
            cfg,
            agents: nets,
            actors,
            n: agents,
            dim,
        }
    }

    /// Training-time actions: argmax(logits + Gumbel noise), which is the hard Gumbel-softmax
    /// sample for any temperature.
    pub fn explore(&mut self, obs: &[f32], rng: &mut ChaCha8Rng, out: &mut [u8]) {
        for (i, a) in out.iter_mut().enumerate() {
            *a = self.actors[i].sample(&obs[i * self.dim..(i + 1) * self.dim], rng) as u8;
        }
    }

    /// One update of every agent from a batch drawn with shared indices, then the soft target
    /// updates; the plain-Rust actors take the new weights.
    pub fn update(&mut self, rng: &mut ChaCha8Rng) {
        let b = self.sample(rng);
        let target_actions = tch::no_grad(|| {
            let per_agent: Vec<Tensor> = (0..self.n)
                .map(|j| {
                    let logits = self.agents[j]
                        .target_actor
                        .forward(&self.agent_obs(&b.next_obs, j));
                    hard_gumbel(&logits, rng, self.cfg.temperature)
                })
                .collect();
            Tensor::cat(&per_agent, 1)
        });
        for i in 0..self.n {
            self.update_critic(i, &b, &target_actions);
            self.update_actor(i, &b, rng);
        }
        let tau = self.cfg.tau;
        for a in &mut self.agents {
            a.target_actor.soft_update_from(&a.actor, tau);
            a.target_critic.soft_update_from(&a.critic, tau);
        }
        for (a, actor) in self.agents.iter().zip(&mut self.actors) {
            a.actor.copy_into(actor);
        }
    }

    /// MSE to r_i + γ(1 − d_i)·Q'_i(x', a'_1..a'_N).
    fn update_critic(&mut self, i: usize, b: &Batch, target_actions: &Tensor) {
        let (gamma, clip) = (self.cfg.gamma, self.cfg.grad_clip);
        let net = &mut self.agents[i];
        let y = tch::no_grad(|| {
            let q_next = net
                .target_critic
                .forward(&Tensor::cat(&[&b.next_obs, target_actions], 1));
            let r = b.rewards.narrow(1, i as i64, 1);
            let d = b.dones.narrow(1, i as i64, 1);
            r + (1.0 - d) * q_next * gamma
        });
        let y: Tensor = y;
        let q = net.critic.forward(&Tensor::cat(&[&b.obs, &b.actions], 1));
        let loss = (&q - &y).square().mean(Kind::Float);
        net.critic.zero_grad();
        loss.backward();
        net.critic.clip_grad_norm(clip);
        net.critic_opt.apply(&mut net.critic);
    }

    /// −Q_i(x, a_1..a_N with a_i from the actor) + penalty · mean(logits²); the others' actions
    /// are the replayed ones.
    fn update_actor(&mut self, i: usize, b: &Batch, rng: &mut ChaCha8Rng) {
        let (clip, penalty, temp) = (
            self.cfg.grad_clip,
            self.cfg.logit_penalty,
            self.cfg.temperature,
        );
        let obs_i = self.agent_obs(&b.obs, i);
        let net = &mut self.agents[i];
        let logits = net.actor.forward(&obs_i);
        let a_i = straight_through_gumbel(&logits, rng, temp);
        let k = N_ACTIONS as i64;
        let mut parts: Vec<Tensor> = (0..self.n as i64)
            .map(|j| b.actions.narrow(1, j * k, k))
            .collect();
        parts[i] = a_i;
        let q = net
            .critic
            .forward(&Tensor::cat(&[&b.obs, &Tensor::cat(&parts, 1)], 1));
        let loss = -q.mean(Kind::Float) + logits.square().mean(Kind::Float) * penalty;
        net.actor.zero_grad();
        loss.backward();
        net.actor.clip_grad_norm(clip);
        net.actor_opt.apply(&mut net.actor);
    }

    fn agent_obs(&self, joint: &Tensor, j: usize) -> Tensor {
        joint.narrow(1, (j * self.dim) as i64, self.dim as i64)
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Batch {
        let r = &self.replay;
        let (bsz, n, w) = (self.cfg.batch, self.n, self.n * self.dim);
        let mut obs = Vec::with_capacity(bsz * w);
        let mut next = Vec::with_capacity(bsz * w);
        let mut onehot = vec![0f32; bsz * n * N_ACTIONS];
        let mut rewards = Vec::with_capacity(bsz * n);
        let mut dones = Vec::with_capacity(bsz * n);
        for row in 0..bsz {
            let k = rng.random_range(0..r.len);
            obs.extend_from_slice(&r.obs[k * w..(k + 1) * w]);
            next.extend_from_slice(&r.next_obs[k * w..(k + 1) * w]);
            rewards.extend_from_slice(&r.rewards[k * n..(k + 1) * n]);
            dones.extend_from_slice(&r.dones[k * n..(k + 1) * n]);
            for j in 0..n {
                let a = r.actions[k * n + j] as usize;
                onehot[(row * n + j) * N_ACTIONS + a] = 1.0;
            }
        }
        let t = |v: &[f32], cols: usize| Tensor::from_slice(v).view([bsz as i64, cols as i64]);
        Batch {
            obs: t(&obs, w),
            next_obs: t(&next, w),
            actions: t(&onehot, n * N_ACTIONS),
            rewards: t(&rewards, n),
            dones: t(&dones, n),
        }
    }
}

fn gumbel_tensor(shape: &[i64], rng: &mut ChaCha8Rng) -> Tensor {
    let count: i64 = shape.iter().product();
    let g: Vec<f32> = (0..count).map(|_| gumbel(rng)).collect();
    Tensor::from_slice(&g).view(shape)
}

/// The straight-through hard Gumbel-softmax: one-hot forward, the soft sample's gradient back.
fn straight_through_gumbel(logits: &Tensor, rng: &mut ChaCha8Rng, temperature: f64) -> Tensor {
    let g = gumbel_tensor(&logits.size(), rng);
    let soft = ((logits + g) / temperature).softmax(-1, Kind::Float);
    let hard = soft
        .argmax(-1, false)
        .one_hot(N_ACTIONS as i64)
        .to_kind(Kind::Float);
    hard - soft.detach() + soft
}

/// The hard Gumbel-softmax sample with no gradient (target actions).
fn hard_gumbel(logits: &Tensor, rng: &mut ChaCha8Rng, temperature: f64) -> Tensor {
    straight_through_gumbel(logits, rng, temperature).detach()
}

/// The generator of episode `episode` of run `seed`: each episode starts from its own, so a run
/// resumed at an episode boundary draws what the uninterrupted run would have.
pub fn episode_rng(seed: u64, episode: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(episode.wrapping_mul(4).wrapping_add(stream));
    rng
}
