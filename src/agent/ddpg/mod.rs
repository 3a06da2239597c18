//! Deep Deterministic Policy Gradient (Lillicrap et al. 2016, as Stable-Baselines3's DDPG):
//! a tanh actor μ(s) in [−1, 1] scaled to the action box, a critic Q(s, a), target copies
//! of both moved by soft updates, uniform replay, Gaussian or Ornstein–Uhlenbeck noise
//! and uniformly random warm-up actions.
//!
//! Invariant, per env step: act → env step → store → (after warm-up) one critic step, one
//! actor step, soft update of both targets. Actions are stored in the actor's [−1, 1]
//! scale, appended to the state row (`[s | a]`, the critic's input), so the replay
//! buffer, MACES sharing and the occupancy grid over (state, action) work unchanged.
//!
//! `DdpgNets::update` (about 90 lines) is one numeric kernel kept whole: critic step, actor
//! step and both Polyak moves in SB3's order.

pub(crate) mod config;

use super::off_policy::box_learner::{
    BoxBatch, BoxLearner, BoxPolicy, Learned, ShellSettings, same_len,
};
use super::off_policy::exploration::ActionNoise;
use super::tensors::{TensorError, Tensors, slot_names};
use super::{AgentError, AgentSeeds};
use crate::env::Space;
use crate::nn::{Activations, Adam, Mlp, Real, polyak_update};
use crate::rng::Rng;
use crate::state::StateError;
use serde::{Deserialize, Serialize};

pub use crate::agent::off_policy::exploration::Noise;

/// Everything that defines a DDPG learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DdpgConfig {
    /// Hidden sizes (ReLU) of the actor and of the critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Adam learning rate of the critic.
    pub critic_lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Soft-update rate τ of both targets.
    pub tau: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// Steps of uniformly random actions before learning starts.
    pub warmup_steps: u64,
    /// Noise process.
    pub noise: Noise,
    /// σ of the noise.
    pub noise_std: f64,
    /// θ of the Ornstein–Uhlenbeck process.
    pub ou_theta: f64,
    /// Store time-limit truncations as terminal instead of bootstrapping.
    pub timeout_is_terminal: bool,
}

impl DdpgConfig {
    /// Stable-Baselines3's DDPG defaults ([400, 300], lr 1e-3, γ 0.99, τ 0.005, batch
    /// 256, buffer 10⁶, 100 warm-up steps) with Gaussian noise σ = 0.1 (SB3 adds none unless
    /// told; the RL Zoo's Pendulum setting is σ = 0.1).
    pub fn sb3() -> Self {
        DdpgConfig {
            hidden: vec![400, 300],
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_size: 1_000_000,
            warmup_steps: 100,
            noise: Noise::Gaussian,
            noise_std: 0.1,
            ou_theta: 0.15,
            timeout_is_terminal: false,
        }
    }
}

/// The four networks of DDPG and their optimisers, generic for the PyTorch fixture.
#[derive(Debug, Clone)]
pub struct DdpgNets<T> {
    /// Observation → action pre-activations (tanh follows).
    pub actor: Mlp,
    /// `[s | a]` → Q.
    pub critic: Mlp,
    /// Actor parameters.
    pub actor_p: Vec<T>,
    /// Critic parameters.
    pub critic_p: Vec<T>,
    /// Target actor parameters.
    pub actor_t: Vec<T>,
    /// Target critic parameters.
    pub critic_t: Vec<T>,
    actor_opt: Adam<T>,
    critic_opt: Adam<T>,
    ws: DdpgWork<T>,
}

#[derive(Debug, Clone, Default)]
struct DdpgWork<T> {
    acts_a: Activations<T>,
    acts_c: Activations<T>,
    x: Vec<T>,
    y: Vec<T>,
    dq: Vec<T>,
    dx: Vec<T>,
    da: Vec<T>,
    ga: Vec<T>,
    gc: Vec<T>,
}

/// One update's batch (the shell's view of a replay batch).
pub type DdpgBatch<'a, T> = BoxBatch<'a, T>;

/// The losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdpgLosses<T> {
    /// mean((Q(s, a) − y)²) before the critic step.
    pub critic: T,
    /// −mean Q(s, μ(s)) after the critic step, before the actor step.
    pub actor: T,
}

impl<T: Real> DdpgNets<T> {
    /// Networks for `obs_dim` observations and `act_dim` actions, initialised from `rng`
    /// (actor first, then critic); targets start equal.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        actor_lr: f64,
        critic_lr: f64,
        rng: &mut Rng,
    ) -> Result<Self, crate::nn::NnError> {
        let sizes = |i: usize, o: usize| {
            let mut s = vec![i];
            s.extend_from_slice(hidden);
            s.push(o);
            s
        };
        let actor = Mlp::new(&sizes(obs_dim, act_dim))?;
        let critic = Mlp::new(&sizes(obs_dim + act_dim, 1))?;
        let actor_p = actor.init::<T>(rng);
        let critic_p = critic.init::<T>(rng);
        Ok(Self::from_params(
            actor, critic, actor_p, critic_p, actor_lr, critic_lr,
        ))
    }

    /// Networks with given parameters (targets equal to them).
    pub fn from_params(
        actor: Mlp,
        critic: Mlp,
        actor_p: Vec<T>,
        critic_p: Vec<T>,
        actor_lr: f64,
        critic_lr: f64,
    ) -> Self {
        DdpgNets {
            actor_opt: Adam::new(actor.n_params(), actor_lr),
            critic_opt: Adam::new(critic.n_params(), critic_lr),
            actor_t: actor_p.clone(),
            critic_t: critic_p.clone(),
            actor,
            critic,
            actor_p,
            critic_p,
            ws: DdpgWork::default(),
        }
    }

    /// μ(s) in [−1, 1] for one observation.
    pub(crate) fn act_one(&self, obs: &[T], scratch: &mut [Vec<T>; 2], out: &mut [T]) {
        let y = self.actor.forward_one(&self.actor_p, obs, scratch);
        for (o, v) in out.iter_mut().zip(y) {
            *o = v.tanh();
        }
    }

    /// The gradients of the last update, (actor, critic), as the optimisers were given them.
    pub fn gradients(&self) -> (&[T], &[T]) {
        (&self.ws.ga, &self.ws.gc)
    }

    /// One critic step, one actor step and the soft update of both targets by `tau`.
    pub fn update(&mut self, b: &DdpgBatch<'_, T>, gamma: T, tau: T) -> DdpgLosses<T> {
        let (n, stride) = (b.n, b.stride);
        let od = self.actor.input_dim();
        let ad = self.actor.output_dim();
        let ws = &mut self.ws;
        // Target: y = r + γ (1 − d) Q'(s', μ'(s')).
        let mu_t = self
            .actor
            .forward(&self.actor_t, &b.s2[..od * stride], stride, &mut ws.acts_a);
        ws.x.clear();
        ws.x.extend_from_slice(&b.s2[..od * stride]);
        ws.x.extend(mu_t.iter().map(|v| v.tanh()));
        let q_t = self
            .critic
            .forward(&self.critic_t, &ws.x, stride, &mut ws.acts_c);
        ws.y.clear();
        for ((r, d), q) in b.r[..n].iter().zip(&b.terminal[..n]).zip(&q_t[..n]) {
            ws.y.push(*r + gamma * (T::one() - *d) * *q);
        }
        // Critic: mean((Q(s, a) − y)²).
        let q = self
            .critic
            .forward(&self.critic_p, b.s_a, stride, &mut ws.acts_c);
        ws.dq.clear();
        ws.dq.resize(stride, T::zero());
        let mut critic_loss = T::zero();
        let inv_n = T::one() / T::from(n).unwrap_or_else(T::one);
        for ((dq, q), y) in ws.dq.iter_mut().zip(&q[..n]).zip(&ws.y) {
            let e = *q - *y;
            critic_loss = critic_loss + e * e;
            *dq = (e + e) * inv_n;
        }
        ws.gc.clear();
        ws.gc.resize(self.critic.n_params(), T::zero());
        self.critic
            .backward(&self.critic_p, b.s_a, &mut ws.acts_c, &ws.dq, &mut ws.gc);
        self.critic_opt.step(&mut self.critic_p, &ws.gc);
        // Actor: −mean Q(s, μ(s)) through the updated critic.
        let pre = self
            .actor
            .forward(&self.actor_p, &b.s_a[..od * stride], stride, &mut ws.acts_a);
        ws.da.clear();
        ws.da.extend(pre.iter().map(|v| v.tanh()));
        for j in 0..ad {
            ws.da[j * stride + n..(j + 1) * stride].fill(T::zero());
        }
        ws.x.clear();
        ws.x.extend_from_slice(&b.s_a[..od * stride]);
        ws.x.extend_from_slice(&ws.da);
        let q = self
            .critic
            .forward(&self.critic_p, &ws.x, stride, &mut ws.acts_c);
        let actor_loss = -(0..n).map(|k| q[k]).sum::<T>() * inv_n;
        ws.dq.fill(T::zero());
        ws.dq[..n].fill(-inv_n);
        self.critic
            .input_grad(&self.critic_p, &ws.x, &mut ws.acts_c, &ws.dq, &mut ws.dx);
        // dL/dpre = dL/da · (1 − a²), from the action rows of dL/dx.
        for j in 0..ad {
            for k in 0..stride {
                let a = ws.da[j * stride + k];
                let g = ws.dx[(od + j) * stride + k];
                ws.da[j * stride + k] = if k < n {
                    g * (T::one() - a * a)
                } else {
                    T::zero()
                };
            }
        }
        ws.ga.clear();
        ws.ga.resize(self.actor.n_params(), T::zero());
        self.actor.backward(
            &self.actor_p,
            &b.s_a[..od * stride],
            &mut ws.acts_a,
            &ws.da,
            &mut ws.ga,
        );
        self.actor_opt.step(&mut self.actor_p, &ws.ga);
        polyak_update(&mut self.critic_t, &self.critic_p, tau);
        polyak_update(&mut self.actor_t, &self.actor_p, tau);
        DdpgLosses {
            critic: critic_loss * inv_n,
            actor: actor_loss,
        }
    }
}

/// DDPG's networks and noise process as the off-policy shell drives them.
pub struct DdpgPolicy {
    cfg: DdpgConfig,
    nets: DdpgNets<f32>,
    scratch: [Vec<f32>; 2],
    noise: ActionNoise,
}

/// A DDPG learner: its policy on the continuous off-policy shell.
pub type DdpgAgent = BoxLearner<DdpgPolicy>;

impl BoxLearner<DdpgPolicy> {
    /// A learner for vector observations and a `Box` action space.
    pub fn new(
        cfg: DdpgConfig,
        observation: &Space,
        actions: &Space,
        seeds: AgentSeeds,
    ) -> Result<Self, AgentError> {
        let shell = ShellSettings {
            buffer_size: cfg.buffer_size,
            batch_size: cfg.batch_size,
            warmup_steps: cfg.warmup_steps,
            timeout_is_terminal: cfg.timeout_is_terminal,
        };
        BoxLearner::build("DDPG", (observation, actions), shell, seeds, |d, rng| {
            let (a_lr, c_lr) = (cfg.actor_lr, cfg.critic_lr);
            let nets = DdpgNets::new(d.obs, d.act, &cfg.hidden, a_lr, c_lr, rng)?;
            let noise = ActionNoise::new(cfg.noise, cfg.noise_std, cfg.ou_theta, d.act);
            Ok(DdpgPolicy {
                cfg,
                nets,
                scratch: [Vec::new(), Vec::new()],
                noise,
            })
        })
    }
}

impl DdpgPolicy {
    /// The networks.
    pub fn nets(&self) -> &DdpgNets<f32> {
        &self.nets
    }
}

impl BoxPolicy for DdpgPolicy {
    const NAME: &'static str = "a DDPG learner";
    fn explore(&mut self, obs: &[f32], rng: &mut Rng, unit: &mut [f32]) {
        self.nets.act_one(obs, &mut self.scratch, unit);
        self.noise.perturb(unit, rng);
    }
    fn greedy(&mut self, obs: &[f32], unit: &mut [f32]) {
        self.nets.act_one(obs, &mut self.scratch, unit);
    }
    fn end_episode(&mut self) {
        self.noise.reset();
    }
    fn learn(&mut self, batch: &BoxBatch<'_, f32>, _rng: &mut Rng) -> Learned {
        let l = self
            .nets
            .update(batch, self.cfg.gamma as f32, self.cfg.tau as f32);
        Learned {
            loss: l.critic,
            value: Some(-f64::from(l.actor)),
        }
    }
    fn save_state(&self) -> Vec<u8> {
        let n = &self.nets;
        crate::state::encode(&(
            (&n.actor_p, &n.critic_p, &n.actor_t, &n.critic_t),
            (&n.actor_opt, &n.critic_opt),
            self.noise.state(),
        ))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        type Params = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
        type S = (Params, (Adam<f32>, Adam<f32>), Vec<f64>);
        let (p, opt, ou): S = crate::state::decode(bytes, Self::NAME)?;
        let n = &mut self.nets;
        same_len(Self::NAME, p.0.len(), n.actor_p.len())?;
        same_len(Self::NAME, p.1.len(), n.critic_p.len())?;
        self.noise.restore(ou, Self::NAME)?;
        (n.actor_p, n.critic_p, n.actor_t, n.critic_t) = p;
        (n.actor_opt, n.critic_opt) = opt;
        Ok(())
    }
    /// The actor (`actor.*`, tanh after its last layer) and the critic (`critic.*`, input
    /// `[s | a]` with a in [−1, 1]).
    fn save(&self) -> Tensors {
        let mut t = Tensors::default();
        t.push_slots(&self.nets.actor.state_dict("actor."), &self.nets.actor_p);
        t.push_slots(&self.nets.critic.state_dict("critic."), &self.nets.critic_p);
        t
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        let (sa, sc) = (
            self.nets.actor.state_dict("actor."),
            self.nets.critic.state_dict("critic."),
        );
        let names: Vec<&str> = slot_names(&sa).into_iter().chain(slot_names(&sc)).collect();
        t.only(&names)?;
        let (mut a, mut c) = (self.nets.actor_p.clone(), self.nets.critic_p.clone());
        t.load_slots(&sa, &mut a)?;
        t.load_slots(&sc, &mut c)?;
        self.nets.actor_t.copy_from_slice(&a);
        self.nets.critic_t.copy_from_slice(&c);
        (self.nets.actor_p, self.nets.critic_p) = (a, c);
        Ok(())
    }
}
