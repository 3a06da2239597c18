//! Twin Delayed DDPG (Fujimoto et al. 2018, as Stable-Baselines3's TD3): a tanh actor,
//! twin critics with the clipped double-Q target, target policy smoothing (clipped
//! Gaussian noise on the target action), and actor and target updates every
//! `policy_delay`-th critic update; Gaussian exploration noise.
//!
//! Invariant, per update (SB3's order): count the update, critic step toward
//! r + γ(1 − d)·min Q′(s′, clip(μ′(s′) + ε, −1, 1)); then, on every `policy_delay`-th update,
//! one actor step on −mean Q₁(s, μ(s)) through the updated critic, and the Polyak moves of
//! both critics, then of the actor. The loop, replay and sharing are the shell's
//! ([`BoxLearner`]).

pub(crate) mod config;

use super::off_policy::box_learner::{
    BoxBatch, BoxLearner, BoxPolicy, Learned, ShellSettings, same_len,
};
use super::off_policy::exploration::{ActionNoise, Noise};
use super::off_policy::twin_critic::{Pick, TwinCritic};
use super::tensors::{TensorError, Tensors, slot_names};
use super::{AgentError, AgentSeeds};
use crate::env::Space;
use crate::nn::{Activations, Adam, Mlp, Real, TensorSlot, polyak_update};
use crate::rng::Rng;
use crate::state::StateError;
use serde::{Deserialize, Serialize};

/// Everything that defines a TD3 learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Td3Config {
    /// Hidden sizes (ReLU) of the actor and of each critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor and the critics.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Soft-update rate τ of the targets.
    pub tau: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// Steps of uniformly random actions before learning starts.
    pub warmup_steps: u64,
    /// Exploration noise process (Gaussian unless told).
    #[serde(default)]
    pub noise: Noise,
    /// σ of the exploration noise (in the actor's [−1, 1] scale).
    pub noise_std: f64,
    /// θ of the Ornstein–Uhlenbeck process.
    #[serde(default = "ou_theta_default")]
    pub ou_theta: f64,
    /// Critic updates per actor update.
    pub policy_delay: u64,
    /// σ of the target policy smoothing noise.
    pub target_noise: f64,
    /// The smoothing noise is clipped to ±this.
    pub target_noise_clip: f64,
    /// Store time-limit truncations as terminal instead of bootstrapping.
    pub timeout_is_terminal: bool,
}

/// Stable-Baselines3's θ of the Ornstein–Uhlenbeck noise.
fn ou_theta_default() -> f64 {
    0.15
}

impl Td3Config {
    /// Stable-Baselines3's TD3 defaults ([400, 300], lr 1e-3, γ 0.99, τ 0.005, batch 256,
    /// buffer 10⁶, 100 warm-up steps, delay 2, smoothing 0.2 clipped at 0.5) with Gaussian
    /// exploration noise σ = 0.1 (SB3 adds none unless told; the RL Zoo sets σ = 0.1).
    pub fn sb3() -> Self {
        Td3Config {
            hidden: vec![400, 300],
            lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_size: 1_000_000,
            warmup_steps: 100,
            noise: Noise::Gaussian,
            noise_std: 0.1,
            ou_theta: ou_theta_default(),
            policy_delay: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            timeout_is_terminal: false,
        }
    }
}

/// The actor, its target, the twin critics and the optimisers, generic for the fixture.
#[derive(Debug, Clone)]
pub struct Td3Nets<T> {
    /// Observation → action pre-activations (tanh follows).
    pub actor: Mlp,
    /// Actor parameters.
    pub actor_p: Vec<T>,
    /// Target actor parameters.
    pub actor_t: Vec<T>,
    /// The twin critics over `[s | a]`.
    pub critic: TwinCritic<T>,
    actor_opt: Adam<T>,
    updates: u64,
    policy_delay: u64,
    ws: Td3Work<T>,
}

#[derive(Debug, Clone, Default)]
struct Td3Work<T> {
    acts: Activations<T>,
    x: Vec<T>,
    y: Vec<T>,
    a: Vec<T>,
    ga: Vec<T>,
}

/// The losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Td3Losses<T> {
    /// Σᵢ mean((Qᵢ(s, a) − y)²) before the critic step.
    pub critic: T,
    /// −mean Q₁(s, μ(s)) before the actor step, on updates that move the actor.
    pub actor: Option<T>,
}

impl<T: Real> Td3Nets<T> {
    /// Networks for `obs_dim` observations and `act_dim` actions, initialised from `rng`
    /// (actor, then Q₁, then Q₂); targets start equal.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        lr: f64,
        policy_delay: u64,
        rng: &mut Rng,
    ) -> Result<Self, crate::nn::NnError> {
        let sizes = |i: usize, o: usize| [&[i][..], hidden, &[o]].concat();
        let actor = Mlp::new(&sizes(obs_dim, act_dim))?;
        let critic = Mlp::new(&sizes(obs_dim + act_dim, 1))?;
        let actor_p = actor.init::<T>(rng);
        let mut critic_p = critic.init::<T>(rng);
        critic_p.extend(critic.init::<T>(rng));
        Ok(Self::from_params(
            actor,
            critic,
            actor_p,
            critic_p,
            lr,
            policy_delay,
        ))
    }

    /// Networks with given parameters (`critic_p` is `[Q₁ | Q₂]`; targets equal to them).
    pub fn from_params(
        actor: Mlp,
        critic: Mlp,
        actor_p: Vec<T>,
        critic_p: Vec<T>,
        lr: f64,
        policy_delay: u64,
    ) -> Self {
        Td3Nets {
            actor_opt: Adam::new(actor.n_params(), lr),
            actor_t: actor_p.clone(),
            critic: TwinCritic::new(critic, critic_p, lr),
            actor,
            actor_p,
            updates: 0,
            policy_delay: policy_delay.max(1),
            ws: Td3Work::default(),
        }
    }

    /// μ(s) in [−1, 1] for one observation.
    fn act_one(&self, obs: &[T], scratch: &mut [Vec<T>; 2], out: &mut [T]) {
        let y = self.actor.forward_one(&self.actor_p, obs, scratch);
        for (o, v) in out.iter_mut().zip(y) {
            *o = v.tanh();
        }
    }

    /// One TD3 update; `noise` is the smoothing noise already clipped (`[act][stride]`).
    pub fn update(&mut self, b: &BoxBatch<'_, T>, noise: &[T], gamma: T, tau: T) -> Td3Losses<T> {
        self.updates += 1;
        let (n, stride) = (b.n, b.stride);
        let od = self.actor.input_dim();
        let ad = self.actor.output_dim();
        let ws = &mut self.ws;
        // Target: y = r + γ(1 − d)·min Q′(s′, clip(μ′(s′) + ε, −1, 1)).
        let s2 = &b.s2[..od * stride];
        let mu_t = self.actor.forward(&self.actor_t, s2, stride, &mut ws.acts);
        ws.x.clear();
        ws.x.extend_from_slice(s2);
        ws.x.extend(
            mu_t.iter()
                .zip(noise)
                .map(|(m, e)| (m.tanh() + *e).max(-T::one()).min(T::one())),
        );
        let q_t = self.critic.target_min(&ws.x, n, stride);
        ws.y.clear();
        for ((r, d), q) in b.r[..n].iter().zip(&b.terminal[..n]).zip(q_t) {
            ws.y.push(*r + (T::one() - *d) * gamma * *q);
        }
        let critic = self.critic.regress(b.s_a, &ws.y, n, stride, T::one());
        if !self.updates.is_multiple_of(self.policy_delay) {
            return Td3Losses {
                critic,
                actor: None,
            };
        }
        // Actor: −mean Q₁(s, μ(s)) through the updated critics.
        let s = &b.s_a[..od * stride];
        let pre = self.actor.forward(&self.actor_p, s, stride, &mut ws.acts);
        ws.a.clear();
        ws.a.extend(pre.iter().map(|v| v.tanh()));
        for j in 0..ad {
            ws.a[j * stride + n..(j + 1) * stride].fill(T::zero());
        }
        ws.x.clear();
        ws.x.extend_from_slice(s);
        ws.x.extend_from_slice(&ws.a);
        let inv_n = T::one() / T::from(n).unwrap_or_else(T::one);
        let (q, dx) = self
            .critic
            .input_grad(&ws.x, n, stride, Pick::First, -inv_n);
        let actor_loss = -q.iter().copied().sum::<T>() * inv_n;
        // dL/dpre = dL/da · (1 − a²), from the action rows of dL/dx.
        for j in 0..ad {
            for k in 0..stride {
                let a = ws.a[j * stride + k];
                let g = dx[(od + j) * stride + k];
                ws.a[j * stride + k] = if k < n {
                    g * (T::one() - a * a)
                } else {
                    T::zero()
                };
            }
        }
        ws.ga.clear();
        ws.ga.resize(self.actor.n_params(), T::zero());
        self.actor
            .backward(&self.actor_p, s, &mut ws.acts, &ws.a, &mut ws.ga);
        self.actor_opt.step(&mut self.actor_p, &ws.ga);
        self.critic.polyak(tau);
        polyak_update(&mut self.actor_t, &self.actor_p, tau);
        Td3Losses {
            critic,
            actor: Some(actor_loss),
        }
    }
}

/// TD3's networks and noise draws as the off-policy shell drives them.
pub struct Td3Policy {
    cfg: Td3Config,
    nets: Td3Nets<f32>,
    scratch: [Vec<f32>; 2],
    noise: Vec<f32>,
    exploration: ActionNoise,
}

/// A TD3 learner: its policy on the continuous off-policy shell.
pub type Td3Agent = BoxLearner<Td3Policy>;

impl BoxLearner<Td3Policy> {
    /// A learner for vector observations and a `Box` action space.
    pub fn new(
        cfg: Td3Config,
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
        BoxLearner::build("TD3", (observation, actions), shell, seeds, |d, rng| {
            let nets = Td3Nets::new(d.obs, d.act, &cfg.hidden, cfg.lr, cfg.policy_delay, rng)?;
            let exploration = ActionNoise::new(cfg.noise, cfg.noise_std, cfg.ou_theta, d.act);
            Ok(Td3Policy {
                exploration,
                cfg,
                nets,
                scratch: [Vec::new(), Vec::new()],
                noise: Vec::new(),
            })
        })
    }
}

impl Td3Policy {
    /// The networks.
    pub fn nets(&self) -> &Td3Nets<f32> {
        &self.nets
    }
    /// SB3's names: `actor.mu.{0,2,…}` (tanh after the last), `critic.qf0.*`, `critic.qf1.*`.
    fn slots(&self) -> (Vec<TensorSlot>, Vec<TensorSlot>) {
        (
            self.nets.actor.state_dict("actor.mu."),
            self.nets.critic.state_dict("critic."),
        )
    }
}

impl BoxPolicy for Td3Policy {
    const NAME: &'static str = "a TD3 learner";
    fn explore(&mut self, obs: &[f32], rng: &mut Rng, unit: &mut [f32]) {
        self.nets.act_one(obs, &mut self.scratch, unit);
        self.exploration.perturb(unit, rng);
    }
    fn end_episode(&mut self) {
        self.exploration.reset();
    }
    fn greedy(&mut self, obs: &[f32], unit: &mut [f32]) {
        self.nets.act_one(obs, &mut self.scratch, unit);
    }
    fn learn(&mut self, batch: &BoxBatch<'_, f32>, rng: &mut Rng) -> Learned {
        let (sd, clip) = (self.cfg.target_noise, self.cfg.target_noise_clip);
        let ad = self.nets.actor.output_dim();
        self.noise.clear();
        self.noise.resize(ad * batch.stride, 0.0);
        for j in 0..ad {
            for e in &mut self.noise[j * batch.stride..j * batch.stride + batch.n] {
                *e = (sd * rng.normal()).clamp(-clip, clip) as f32;
            }
        }
        let l = self.nets.update(
            batch,
            &self.noise,
            self.cfg.gamma as f32,
            self.cfg.tau as f32,
        );
        Learned {
            loss: l.critic,
            value: l.actor.map(|a| -f64::from(a)),
        }
    }
    fn save_state(&self) -> Vec<u8> {
        let n = &self.nets;
        crate::state::encode(&(
            (&n.actor_p, &n.actor_t, &n.critic.params, &n.critic.target),
            (&n.actor_opt, n.critic.optimiser()),
            n.updates,
            self.exploration.state(),
        ))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        type Params = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
        type S = (Params, (Adam<f32>, Adam<f32>), u64, Vec<f64>);
        let ((ap, at, cp, ct), (aopt, copt), updates, ou): S =
            crate::state::decode(bytes, Self::NAME)?;
        let n = &mut self.nets;
        same_len(Self::NAME, ap.len(), n.actor_p.len())?;
        same_len(Self::NAME, cp.len(), n.critic.params.len())?;
        same_len(Self::NAME, ct.len(), n.critic.params.len())?;
        self.exploration.restore(ou, Self::NAME)?;
        n.critic.restore(cp, ct, copt);
        (n.actor_p, n.actor_t, n.actor_opt, n.updates) = (ap, at, aopt, updates);
        Ok(())
    }
    fn save(&self) -> Tensors {
        let (sa, sc) = self.slots();
        let mut t = Tensors::default();
        t.push_slots(&sa, &self.nets.actor_p);
        t.push_slots(&sc, &self.nets.critic.params);
        t
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        let (sa, sc) = self.slots();
        let names: Vec<&str> = slot_names(&sa).into_iter().chain(slot_names(&sc)).collect();
        t.only(&names)?;
        let (mut a, mut c) = (self.nets.actor_p.clone(), self.nets.critic.params.clone());
        t.load_slots(&sa, &mut a)?;
        t.load_slots(&sc, &mut c)?;
        let n = &mut self.nets;
        n.actor_t.copy_from_slice(&a);
        n.actor_p = a;
        n.critic.target.copy_from_slice(&c);
        n.critic.params = c;
        Ok(())
    }
}
