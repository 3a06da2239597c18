//! Soft Actor-Critic (Haarnoja et al. 2018, as Stable-Baselines3's SAC): a tanh-squashed
//! diagonal Gaussian actor (mean and log σ from one trunk, log σ clamped to [−20, 2]), twin
//! critics with targets, and an entropy temperature α that is fixed or tuned toward a
//! target entropy (default −|A|).
//!
//! Invariant, per update (SB3's order): a reparameterised action a = tanh(μ + σε) and its
//! log-probability at s; the temperature step on −mean(log α · (log π + target)); the
//! critic step toward r + γ(1 − d)(min Q′(s′, a′) − α log π(a′|s′)); the actor step on
//! mean(α log π − min Q(s, a)) through the updated critics (α as before its step); the
//! Polyak move of the critics. The noise ε comes in from outside, so one update is a pure
//! function of its inputs (the PyTorch fixture feeds the same ε).

pub(crate) mod config;

use super::off_policy::box_learner::{
    BoxBatch, BoxLearner, BoxPolicy, Learned, ShellSettings, same_len,
};
use super::off_policy::twin_critic::{Pick, TwinCritic};
use super::tensors::{TensorError, Tensors, slot_names};
use super::{AgentError, AgentSeeds};
use crate::env::Space;
use crate::nn::{Activations, Adam, Mlp, Real, TensorSlot};
use crate::rng::Rng;
use crate::state::StateError;
use serde::{Deserialize, Serialize};

/// Bounds of log σ (SB3's `LOG_STD_MIN`, `LOG_STD_MAX`).
const LOG_STD_RANGE: (f64, f64) = (-20.0, 2.0);
/// Added inside log(1 − tanh² + ε) (SB3's squashed Gaussian).
const SQUASH_EPS: f64 = 1e-6;
/// ln √(2π), as PyTorch's `Normal.log_prob` writes it.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// Everything that defines a SAC learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacConfig {
    /// Hidden sizes (ReLU) of the actor's trunk and of each critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor, the critics and the temperature.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Soft-update rate τ of the critic targets.
    pub tau: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// Steps of uniformly random actions before learning starts.
    pub warmup_steps: u64,
    /// A fixed entropy temperature α; `None`: tuned ("auto").
    pub ent_coef: Option<f64>,
    /// α's starting value when tuned.
    pub ent_coef_init: f64,
    /// The entropy α is tuned toward; `None`: −(action dimensions) ("auto").
    pub target_entropy: Option<f64>,
    /// Store time-limit truncations as terminal instead of bootstrapping.
    pub timeout_is_terminal: bool,
}

impl SacConfig {
    /// Stable-Baselines3's SAC defaults ([256, 256], lr 3e-4, γ 0.99, τ 0.005, batch 256,
    /// buffer 10⁶, 100 warm-up steps, α tuned from 1 toward −|A|).
    pub fn sb3() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            lr: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_size: 1_000_000,
            warmup_steps: 100,
            ent_coef: None,
            ent_coef_init: 1.0,
            target_entropy: None,
            timeout_is_terminal: false,
        }
    }
}

/// How α is set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Temperature {
    /// α = this, always.
    Fixed(f64),
    /// log α is learned by Adam toward this target entropy.
    Tuned {
        /// The target entropy.
        target: f64,
    },
}

/// The actor, the twin critics, the temperature and the optimisers, generic for the fixture.
#[derive(Debug, Clone)]
pub struct SacNets<T> {
    /// Observation → `[μ | log σ]` (2·|A| outputs; ReLU after every hidden layer).
    pub actor: Mlp,
    /// Actor parameters.
    pub actor_p: Vec<T>,
    /// The twin critics over `[s | a]`.
    pub critic: TwinCritic<T>,
    /// log α (a one-element vector for its optimiser).
    pub log_alpha: Vec<T>,
    temperature: Temperature,
    actor_opt: Adam<T>,
    alpha_opt: Adam<T>,
    ws: SacWork<T>,
}

/// A batch of reparameterised actions: a = tanh(μ + σε) with what the backward pass needs.
#[derive(Debug, Clone, Default)]
struct Squashed<T> {
    acts: Activations<T>,
    /// a, `[act][stride]` (zero in padding lanes).
    a: Vec<T>,
    /// σε, `[act][stride]`.
    sigma_eps: Vec<T>,
    /// Whether the raw log σ lay inside its clamp range (its gradient flows).
    in_range: Vec<bool>,
    /// log π(a|s) per sample.
    logp: Vec<T>,
}

#[derive(Debug, Clone, Default)]
struct SacWork<T> {
    pi: Squashed<T>,
    next: Squashed<T>,
    x: Vec<T>,
    y: Vec<T>,
    dout: Vec<T>,
    ga: Vec<T>,
}

/// The losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SacLosses<T> {
    /// ½ Σᵢ mean((Qᵢ(s, a) − y)²) before the critic step.
    pub critic: T,
    /// mean(α log π(a|s) − min Q(s, a)) before the actor step.
    pub actor: T,
    /// α as this update used it (before its own step).
    pub alpha: T,
    /// −mean(log α · (log π + target)) (zero with a fixed α).
    pub alpha_loss: T,
    /// mean min Q(s, a) of the actor's actions.
    pub q: T,
}

fn c<T: Real>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::zero)
}

impl<T: Real> SacNets<T> {
    /// Networks for `obs_dim` observations and `act_dim` actions, initialised from `rng`
    /// (actor, then Q₁, then Q₂).
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        lr: f64,
        temperature: Temperature,
        alpha_init: f64,
        rng: &mut Rng,
    ) -> Result<Self, crate::nn::NnError> {
        let sizes = |i: usize, o: usize| [&[i][..], hidden, &[o]].concat();
        let actor = Mlp::new(&sizes(obs_dim, 2 * act_dim))?;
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
            temperature,
            alpha_init,
        ))
    }

    /// Networks with given parameters (`critic_p` is `[Q₁ | Q₂]`; targets equal to them);
    /// a tuned α starts at `alpha_init`.
    pub fn from_params(
        actor: Mlp,
        critic: Mlp,
        actor_p: Vec<T>,
        critic_p: Vec<T>,
        lr: f64,
        temperature: Temperature,
        alpha_init: f64,
    ) -> Self {
        let log_alpha = match temperature {
            Temperature::Fixed(a) => c::<T>(a).ln(),
            Temperature::Tuned { .. } => c::<T>(alpha_init.ln()),
        };
        SacNets {
            actor_opt: Adam::new(actor.n_params(), lr),
            alpha_opt: Adam::new(1, lr),
            critic: TwinCritic::new(critic, critic_p, lr),
            actor,
            actor_p,
            log_alpha: vec![log_alpha],
            temperature,
            ws: SacWork::default(),
        }
    }

    /// Action dimensions.
    fn act_dim(&self) -> usize {
        self.actor.output_dim() / 2
    }

    /// α now.
    pub fn alpha(&self) -> T {
        match self.temperature {
            Temperature::Fixed(a) => c(a),
            Temperature::Tuned { .. } => self.log_alpha[0].exp(),
        }
    }

    /// tanh(μ(s)) for one observation (the deterministic action).
    fn mean_action(&self, obs: &[T], scratch: &mut [Vec<T>; 2], out: &mut [T]) {
        let y = self.actor.forward_one(&self.actor_p, obs, scratch);
        for (o, m) in out.iter_mut().zip(y) {
            *o = m.tanh();
        }
    }

    /// tanh(μ + σε) for one observation with ε from `rng` (the exploring action).
    fn sample_action(&self, obs: &[T], rng: &mut Rng, scratch: &mut [Vec<T>; 2], out: &mut [T]) {
        let ad = out.len();
        let y = self.actor.forward_one(&self.actor_p, obs, scratch);
        let (lo, hi) = (c::<T>(LOG_STD_RANGE.0), c::<T>(LOG_STD_RANGE.1));
        for (j, o) in out.iter_mut().enumerate() {
            let sigma = y[ad + j].max(lo).min(hi).exp();
            *o = (y[j] + sigma * c::<T>(rng.normal())).tanh();
        }
    }

    /// The last update's actor gradient and log π(a|s) of its actions at s (one per sample).
    pub fn last_actor_step(&self) -> (&[T], &[T]) {
        (&self.ws.ga, &self.ws.pi.logp)
    }

    /// One SAC update; `eps_pi` and `eps_next` (`[act][stride]`) are the standard normal
    /// draws of the actions at s and at s′.
    pub fn update(
        &mut self,
        b: &BoxBatch<'_, T>,
        eps_pi: &[T],
        eps_next: &[T],
        gamma: T,
        tau: T,
    ) -> SacLosses<T> {
        let (n, stride) = (b.n, b.stride);
        let od = self.actor.input_dim();
        let ad = self.act_dim();
        let inv_n = T::one() / c::<T>(n as f64);
        let s = &b.s_a[..od * stride];
        squash(
            &self.actor,
            &self.actor_p,
            s,
            eps_pi,
            n,
            stride,
            &mut self.ws.pi,
        );
        // Temperature: its loss and step use log π at s, detached.
        let alpha = self.alpha();
        let mut alpha_loss = T::zero();
        if let Temperature::Tuned { target } = self.temperature {
            let mean = self.ws.pi.logp.iter().map(|l| *l + c(target)).sum::<T>() * inv_n;
            alpha_loss = -self.log_alpha[0] * mean;
            self.alpha_opt.step(&mut self.log_alpha, &[-mean]);
        }
        // Target: y = r + γ(1 − d)(min Q′(s′, a′) − α log π(a′|s′)).
        let s2 = &b.s2[..od * stride];
        squash(
            &self.actor,
            &self.actor_p,
            s2,
            eps_next,
            n,
            stride,
            &mut self.ws.next,
        );
        let ws = &mut self.ws;
        ws.x.clear();
        ws.x.extend_from_slice(s2);
        ws.x.extend_from_slice(&ws.next.a);
        let q_t = self.critic.target_min(&ws.x, n, stride);
        ws.y.clear();
        for (((q, l), r), d) in q_t.iter().zip(&ws.next.logp).zip(b.r).zip(b.terminal) {
            let next_q = *q - alpha * *l;
            ws.y.push(*r + (T::one() - *d) * gamma * next_q);
        }
        let critic = self.critic.regress(b.s_a, &ws.y, n, stride, c(0.5));
        // Actor: mean(α log π − min Q(s, a)) through the updated critics.
        ws.x.clear();
        ws.x.extend_from_slice(s);
        ws.x.extend_from_slice(&ws.pi.a);
        let (q, dx) = self.critic.input_grad(&ws.x, n, stride, Pick::Min, -inv_n);
        let pi = &ws.pi;
        let q_mean = q.iter().copied().sum::<T>() * inv_n;
        let actor = pi
            .logp
            .iter()
            .zip(q)
            .map(|(l, q)| alpha * *l - *q)
            .sum::<T>()
            * inv_n;
        // dL/du = dL/da·(1 − a²) + (α/n)·2a(1 − a²)/(1 − a² + ε); dL/dμ = dL/du;
        // dL/dlog σ = dL/du·σε − α/n where log σ was not clamped.
        ws.dout.clear();
        ws.dout.resize(2 * ad * stride, T::zero());
        let a_over_n = alpha * inv_n;
        for j in 0..ad {
            for k in 0..n {
                let i = j * stride + k;
                let a = pi.a[i];
                let one_m = T::one() - a * a;
                let gsq = (a + a) * one_m / (one_m + c(SQUASH_EPS));
                let du = dx[(od + j) * stride + k] * one_m + a_over_n * gsq;
                ws.dout[i] = du;
                ws.dout[(ad + j) * stride + k] = if pi.in_range[i] {
                    du * pi.sigma_eps[i] - a_over_n
                } else {
                    T::zero()
                };
            }
        }
        ws.ga.clear();
        ws.ga.resize(self.actor.n_params(), T::zero());
        self.actor
            .backward(&self.actor_p, s, &mut ws.pi.acts, &ws.dout, &mut ws.ga);
        self.actor_opt.step(&mut self.actor_p, &ws.ga);
        self.critic.polyak(tau);
        SacLosses {
            critic,
            actor,
            alpha,
            alpha_loss,
            q: q_mean,
        }
    }
}

/// Forward of the actor on `s` (`[obs][stride]`) and the squashed reparameterised actions
/// with their log-probabilities, as SB3's `SquashedDiagGaussianDistribution` computes them.
fn squash<T: Real>(
    actor: &Mlp,
    p: &[T],
    s: &[T],
    eps: &[T],
    n: usize,
    stride: usize,
    out: &mut Squashed<T>,
) {
    let ad = actor.output_dim() / 2;
    let y = actor.forward(p, s, stride, &mut out.acts);
    out.a.clear();
    out.a.resize(ad * stride, T::zero());
    out.sigma_eps.clear();
    out.sigma_eps.resize(ad * stride, T::zero());
    out.in_range.clear();
    out.in_range.resize(ad * stride, false);
    out.logp.clear();
    out.logp.resize(n, T::zero());
    let (lo, hi) = (c::<T>(LOG_STD_RANGE.0), c::<T>(LOG_STD_RANGE.1));
    let two = T::one() + T::one();
    for j in 0..ad {
        for k in 0..n {
            let i = j * stride + k;
            let (mu, raw) = (y[i], y[(ad + j) * stride + k]);
            let ls = raw.max(lo).min(hi);
            let sigma = ls.exp();
            let u = mu + sigma * eps[i];
            let a = u.tanh();
            let d = u - mu;
            let gauss = -(d * d) / (two * sigma * sigma) - sigma.ln() - c(LN_SQRT_2PI);
            out.logp[k] = out.logp[k] + gauss;
            out.a[i] = a;
            out.sigma_eps[i] = sigma * eps[i];
            out.in_range[i] = raw >= lo && raw <= hi;
        }
    }
    for j in 0..ad {
        for k in 0..n {
            let a = out.a[j * stride + k];
            out.logp[k] = out.logp[k] - (T::one() - a * a + c(SQUASH_EPS)).ln();
        }
    }
}

/// SAC's networks and noise draws as the off-policy shell drives them.
pub struct SacPolicy {
    cfg: SacConfig,
    nets: SacNets<f32>,
    scratch: [Vec<f32>; 2],
    eps: [Vec<f32>; 2],
}

/// A SAC learner: its policy on the continuous off-policy shell.
pub type SacAgent = BoxLearner<SacPolicy>;

impl BoxLearner<SacPolicy> {
    /// A learner for vector observations and a `Box` action space.
    pub fn new(
        cfg: SacConfig,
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
        BoxLearner::build("SAC", (observation, actions), shell, seeds, |d, rng| {
            let temperature = match cfg.ent_coef {
                Some(a) => Temperature::Fixed(a),
                None => Temperature::Tuned {
                    target: cfg.target_entropy.unwrap_or(-(d.act as f64)),
                },
            };
            let (h, lr, init) = (&cfg.hidden, cfg.lr, cfg.ent_coef_init);
            let nets = SacNets::new(d.obs, d.act, h, lr, temperature, init, rng)?;
            Ok(SacPolicy {
                cfg,
                nets,
                scratch: [Vec::new(), Vec::new()],
                eps: [Vec::new(), Vec::new()],
            })
        })
    }
}

impl SacPolicy {
    /// The networks.
    pub fn nets(&self) -> &SacNets<f32> {
        &self.nets
    }
    /// SB3's names: `actor.latent_pi.{0,2,…}`, `actor.mu.*`, `actor.log_std.*` (the two heads
    /// are the halves of the last layer), `critic.qf0.*`, `critic.qf1.*`; then `log_ent_coef`.
    fn slots(&self) -> (Vec<TensorSlot>, Vec<TensorSlot>) {
        let actor = &self.nets.actor;
        let mut sa = actor.state_dict("actor.latent_pi.");
        sa.truncate(sa.len() - 2);
        let last = actor.sizes().len() - 2;
        let (w, b, i, o) = actor.layer(last);
        let half = o / 2;
        for (k, head) in ["mu", "log_std"].iter().enumerate() {
            sa.push(TensorSlot {
                name: format!("actor.{head}.weight"),
                shape: vec![half, i],
                offset: w + k * half * i,
            });
            sa.push(TensorSlot {
                name: format!("actor.{head}.bias"),
                shape: vec![half],
                offset: b + k * half,
            });
        }
        (sa, self.nets.critic.state_dict("critic."))
    }
}

impl BoxPolicy for SacPolicy {
    const NAME: &'static str = "a SAC learner";
    fn explore(&mut self, obs: &[f32], rng: &mut Rng, unit: &mut [f32]) {
        self.nets.sample_action(obs, rng, &mut self.scratch, unit);
    }
    fn greedy(&mut self, obs: &[f32], unit: &mut [f32]) {
        self.nets.mean_action(obs, &mut self.scratch, unit);
    }
    fn learn(&mut self, batch: &BoxBatch<'_, f32>, rng: &mut Rng) -> Learned {
        let ad = self.nets.act_dim();
        for e in &mut self.eps {
            e.clear();
            e.resize(ad * batch.stride, 0.0);
            for j in 0..ad {
                for x in &mut e[j * batch.stride..j * batch.stride + batch.n] {
                    *x = rng.normal() as f32;
                }
            }
        }
        let l = self.nets.update(
            batch,
            &self.eps[0],
            &self.eps[1],
            self.cfg.gamma as f32,
            self.cfg.tau as f32,
        );
        Learned {
            loss: l.critic,
            value: Some(f64::from(l.q)),
        }
    }
    fn save_state(&self) -> Vec<u8> {
        let n = &self.nets;
        crate::state::encode(&(
            (&n.actor_p, &n.critic.params, &n.critic.target, &n.log_alpha),
            (&n.actor_opt, n.critic.optimiser(), &n.alpha_opt),
        ))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        type Params = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
        type S = (Params, (Adam<f32>, Adam<f32>, Adam<f32>));
        let ((ap, cp, ct, la), (aopt, copt, lopt)): S = crate::state::decode(bytes, Self::NAME)?;
        let n = &mut self.nets;
        same_len(Self::NAME, ap.len(), n.actor_p.len())?;
        same_len(Self::NAME, la.len(), 1)?;
        same_len(Self::NAME, cp.len(), n.critic.params.len())?;
        same_len(Self::NAME, ct.len(), n.critic.params.len())?;
        n.critic.restore(cp, ct, copt);
        (n.actor_p, n.actor_opt, n.log_alpha, n.alpha_opt) = (ap, aopt, la, lopt);
        Ok(())
    }
    fn save(&self) -> Tensors {
        let (sa, sc) = self.slots();
        let mut t = Tensors::default();
        t.push_slots(&sa, &self.nets.actor_p);
        t.push_slots(&sc, &self.nets.critic.params);
        t.push_f32("log_ent_coef", vec![1], &self.nets.log_alpha);
        t
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        let (sa, sc) = self.slots();
        let mut names: Vec<&str> = slot_names(&sa).into_iter().chain(slot_names(&sc)).collect();
        names.push("log_ent_coef");
        t.only(&names)?;
        let (mut a, mut c) = (self.nets.actor_p.clone(), self.nets.critic.params.clone());
        t.load_slots(&sa, &mut a)?;
        t.load_slots(&sc, &mut c)?;
        let mut la = self.nets.log_alpha.clone();
        if t.get("log_ent_coef").is_some() {
            t.load_f32("log_ent_coef", &[1], &mut la)?;
        }
        let n = &mut self.nets;
        n.actor_p = a;
        n.critic.target.copy_from_slice(&c);
        n.critic.params = c;
        n.log_alpha = la;
        Ok(())
    }
}
