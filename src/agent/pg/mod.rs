//! Policy learners: the cross-entropy method, REINFORCE, one-step actor-critic and A2C,
//! with a categorical (discrete actions) or diagonal-Gaussian (continuous) policy.
//!
//! Invariant: the policy's parameters change only between the steps the learner decides
//! (a batch of episodes for CEM and REINFORCE, `n_steps` for actor-critic and A2C), so
//! every action of a rollout comes from one policy; all draws come from the learner's
//! exploration generator, so a seed gives one trajectory.
//!
//! A2C steps `n_envs − 1` extra environments of its own beside the trial's one, in
//! lock-step with it; their steps count in `Counters::steps`, their episodes do not count
//! towards the goal (only the trial's environment's do).

pub(crate) mod config;
pub mod ppo;
mod seac;
pub mod update;

use super::on_policy::{Rollout, Taken};
use super::tensors::{TensorError, Tensors, slot_names};
use super::{AgentError, Counters, Learner, Scalars};
use crate::env::{Action, Env, Space, Step};
use crate::nn::dist::sample_categorical;
use crate::nn::{
    Activation, Activations, Adam, Optimizer, OptimizerKind, RmsProp, clip_grad_norm, padded,
};
use crate::rng::Rng;
use crate::state::StateError;
use ppo::Schedule;
use serde::{Deserialize, Serialize};
use update::{Head, PgActions, PgBatch, PgCoefs, PgWork, PolicyNets, ValueNet, pg_gradient};

/// Which policy learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PgAlgorithm {
    /// Cross-entropy method: maximum likelihood on the elite episodes of each batch.
    Cem,
    /// Monte-Carlo policy gradient, optionally with a learned baseline.
    Reinforce,
    /// One-step actor-critic (TD advantage), updated every step.
    ActorCritic,
    /// Advantage actor-critic: n-step returns over `n_envs` synchronous environments.
    A2c,
    /// Proximal Policy Optimization: GAE(λ) over `n_envs` × `n_steps`, `n_epochs` passes of
    /// mini-batches on the clipped surrogate.
    Ppo,
}

/// Everything that defines a policy learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PgConfig {
    /// The learner.
    pub algorithm: PgAlgorithm,
    /// Hidden layer sizes (ReLU) of the policy and value networks.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Episodes per update (CEM, REINFORCE).
    pub batch_episodes: usize,
    /// Episodes with a reward at or above this percentile of the batch are elite (CEM).
    pub elite_percentile: f64,
    /// REINFORCE: subtract a learned V(s) from the returns.
    pub baseline: bool,
    /// REINFORCE: weight step t by the return from t on (else by the episode's return).
    pub reward_to_go: bool,
    /// Normalise the policy weights over each batch.
    pub normalize: bool,
    /// A2C: environments stepped in lock-step (the trial's one included).
    pub n_envs: usize,
    /// A2C: steps per environment per update (actor-critic: 1).
    pub n_steps: usize,
    /// Entropy bonus β.
    pub ent_coef: f64,
    /// Value-loss weight.
    pub vf_coef: f64,
    /// Gradient-norm clip.
    pub max_grad_norm: Option<f64>,
    /// Policy and value share their hidden layers.
    pub shared_trunk: bool,
    /// Initial log σ of a Gaussian policy.
    pub log_std_init: f64,
    /// Treat time-limit truncations as terminal (else bootstrap from V of the last state).
    pub timeout_is_terminal: bool,
    /// The nonlinearity of the hidden layers.
    #[serde(default)]
    pub activation: Activation,
    /// Orthogonal initialisation (SB3's `ortho_init`) instead of PyTorch's default.
    #[serde(default)]
    pub ortho_init: bool,
    /// Adam's ε.
    #[serde(default = "default_adam_eps")]
    pub adam_eps: f64,
    /// PPO: passes over each rollout.
    #[serde(default = "one")]
    pub n_epochs: usize,
    /// PPO: mini-batch size.
    #[serde(default = "one")]
    pub batch_size: usize,
    /// PPO: λ of GAE.
    #[serde(default = "one_f64")]
    pub gae_lambda: f64,
    /// PPO: ε of the clipped surrogate.
    #[serde(default = "default_clip")]
    pub clip_range: f64,
    /// PPO: clip of the value change (`None`: unclipped).
    #[serde(default)]
    pub clip_range_vf: Option<f64>,
    /// PPO: how the learning rate moves.
    #[serde(default)]
    pub lr_schedule: Schedule,
    /// PPO: how the clip range moves.
    #[serde(default)]
    pub clip_schedule: Schedule,
    /// PPO: the env steps (all environments) a linear schedule reaches 0 at.
    #[serde(default)]
    pub schedule_steps: Option<u64>,
    /// The optimiser (A2C may use RMSprop).
    #[serde(default)]
    pub optimizer: OptimizerKind,
    /// RMSprop's smoothing α.
    #[serde(default = "default_rms_alpha")]
    pub rms_alpha: f64,
    /// RMSprop's ε.
    #[serde(default = "default_rms_eps")]
    pub rms_eps: f64,
}

fn default_rms_alpha() -> f64 {
    0.99
}
fn default_rms_eps() -> f64 {
    1e-5
}

fn default_adam_eps() -> f64 {
    1e-8
}
fn one() -> usize {
    1
}
fn one_f64() -> f64 {
    1.0
}
fn default_clip() -> f64 {
    0.2
}

impl PgConfig {
    /// Defaults for `algorithm` on CartPole-sized problems.
    pub fn defaults(algorithm: PgAlgorithm) -> Self {
        PgConfig {
            algorithm,
            hidden: vec![64, 64],
            lr: 1e-3,
            gamma: 0.99,
            batch_episodes: 16,
            elite_percentile: 70.0,
            baseline: false,
            reward_to_go: true,
            normalize: false,
            n_envs: 1,
            n_steps: 1,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: None,
            shared_trunk: false,
            log_std_init: 0.0,
            timeout_is_terminal: false,
            activation: Activation::Relu,
            ortho_init: false,
            adam_eps: default_adam_eps(),
            n_epochs: 1,
            batch_size: 1,
            gae_lambda: 1.0,
            clip_range: default_clip(),
            clip_range_vf: None,
            lr_schedule: Schedule::Constant,
            clip_schedule: Schedule::Constant,
            schedule_steps: None,
            optimizer: OptimizerKind::Adam,
            rms_alpha: default_rms_alpha(),
            rms_eps: default_rms_eps(),
        }
    }

    /// Stable-Baselines3's PPO defaults: 64-64 tanh networks with orthogonal init, Adam
    /// 3e-4 (ε 1e-5), one environment × 2048 steps per rollout, 10 epochs of mini-batches of
    /// 64, γ 0.99, λ 0.95, clip 0.2, advantages normalised, vf_coef 0.5, no entropy bonus,
    /// gradient norm clipped at 0.5.
    pub fn ppo_sb3() -> Self {
        PgConfig {
            lr: 3e-4,
            normalize: true,
            n_envs: 1,
            n_steps: 2048,
            max_grad_norm: Some(0.5),
            activation: Activation::Tanh,
            ortho_init: true,
            adam_eps: 1e-5,
            n_epochs: 10,
            batch_size: 64,
            gae_lambda: 0.95,
            ..PgConfig::defaults(PgAlgorithm::Ppo)
        }
    }

    fn value_net(&self) -> ValueNet {
        let wants = match self.algorithm {
            PgAlgorithm::Cem => false,
            PgAlgorithm::Reinforce => self.baseline,
            PgAlgorithm::ActorCritic | PgAlgorithm::A2c | PgAlgorithm::Ppo => true,
        };
        match (wants, self.shared_trunk) {
            (false, _) => ValueNet::None,
            (true, true) => ValueNet::Shared,
            (true, false) => ValueNet::Separate,
        }
    }
}

/// An extra environment of A2C with its current observation and episode seed.
struct AuxEnv {
    env: Box<dyn Env>,
    obs: Vec<f32>,
    seed: Option<u64>,
    /// The action sampled for it (index, or raw and clipped values).
    discrete: usize,
    raw: Vec<f32>,
    clipped: Vec<f32>,
}

/// A policy learner (CEM, REINFORCE, actor-critic, A2C).
pub struct PgAgent {
    cfg: PgConfig,
    nets: PolicyNets,
    params: Vec<f32>,
    opt: Optimizer<f32>,
    grad: Vec<f32>,
    ws: PgWork<f32>,
    rng: Rng,
    obs_dim: usize,
    bounds: Vec<(f32, f32)>,
    scratch: [Vec<f32>; 2],
    /// Batched acting (A2C): the observations `[dim][stride]` and activations.
    x: Vec<f32>,
    acts: Activations<f32>,
    /// The raw (unclipped) Gaussian action of the last `act`, and its clipped copy.
    raw: Vec<f32>,
    clipped: Vec<f32>,
    last_discrete: usize,
    rolls: Vec<Rollout>,
    aux: Vec<AuxEnv>,
    steps: u64,
    updates: u64,
    last_loss: f32,
    /// Mean V(s) of the last update's bootstrap states (for logging).
    last_value: Option<f64>,
    /// SEAC: a full rollout waits for the trial's exchange instead of updating at once.
    hold: bool,
}

impl PgAgent {
    /// A learner for these spaces; `aux` are A2C's extra environments (`n_envs − 1` of
    /// them, with their first reset seeds).
    pub fn new(
        cfg: PgConfig,
        observation: &Space,
        actions: &Space,
        init_seed: u64,
        exploration_seed: u64,
        aux: Vec<(Box<dyn Env>, u64)>,
    ) -> Result<Self, AgentError> {
        let unfit = |m: String| AgentError::Unfit(m);
        let obs_dim = observation.vector_dim().ok_or_else(|| {
            unfit(format!(
                "a policy learner needs vector observations, not {observation:?}"
            ))
        })?;
        let head = match actions {
            Space::Discrete(k) if *k >= 1 => Head::Categorical(*k),
            Space::Box { shape, .. } if shape.len() == 1 && shape[0] >= 1 => {
                Head::Gaussian(shape[0])
            }
            other => return Err(unfit(format!("unsupported action space {other:?}"))),
        };
        let want_aux = if matches!(cfg.algorithm, PgAlgorithm::A2c | PgAlgorithm::Ppo) {
            cfg.n_envs.saturating_sub(1)
        } else {
            0
        };
        if aux.len() != want_aux {
            return Err(unfit(format!(
                "{want_aux} extra environments expected, {} given",
                aux.len()
            )));
        }
        let nets = PolicyNets::new(obs_dim, &cfg.hidden, head, cfg.value_net())
            .map_err(|e| unfit(e.to_string()))?
            .with_activation(cfg.activation);
        let mut init_rng = Rng::new(init_seed);
        let params = if cfg.ortho_init {
            nets.init_orthogonal::<f32>(&mut init_rng, cfg.log_std_init)
        } else {
            nets.init::<f32>(&mut init_rng, cfg.log_std_init)
        };
        let n = nets.n_params();
        Ok(PgAgent {
            opt: match cfg.optimizer {
                OptimizerKind::Adam => Optimizer::Adam(Adam::with_eps(n, cfg.lr, cfg.adam_eps)),
                OptimizerKind::Rmsprop => {
                    Optimizer::RmsProp(RmsProp::new(n, cfg.lr, cfg.rms_alpha, cfg.rms_eps))
                }
            },
            grad: vec![0.0; n],
            ws: PgWork::default(),
            rng: Rng::new(exploration_seed),
            obs_dim,
            bounds: actions.bounds(),
            scratch: [Vec::new(), Vec::new()],
            x: Vec::new(),
            acts: Activations::default(),
            raw: vec![0.0; head.width()],
            clipped: vec![0.0; head.width()],
            last_discrete: 0,
            rolls: vec![Rollout::default(); 1 + aux.len()],
            aux: aux
                .into_iter()
                .map(|(env, seed)| AuxEnv {
                    env,
                    obs: Vec::new(),
                    seed: Some(seed),
                    discrete: 0,
                    raw: vec![0.0; head.width()],
                    clipped: vec![0.0; head.width()],
                })
                .collect(),
            steps: 0,
            updates: 0,
            last_loss: 0.0,
            last_value: None,
            hold: false,
            cfg,
            nets,
            params,
        })
    }

    /// The current parameters (policy, value, log σ).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The gradient of the last update, after norm clipping.
    pub fn gradient(&self) -> &[f32] {
        &self.grad
    }

    /// Samples the action for `obs` (the trial's env) and, for A2C, the actions of every
    /// extra environment, from one batched forward pass (lane 0 the trial's env, lane e the
    /// e-th extra one), drawing in lane order.
    fn sample(&mut self, obs: &[f32]) {
        let pp = self.nets.policy_params(&self.params);
        if self.aux.is_empty() {
            let out = self.nets.policy.forward_one(pp, obs, &mut self.scratch);
            let ls = self.nets.log_std(&self.params);
            self.last_discrete = draw(
                self.nets.head,
                out,
                1,
                0,
                ls,
                &self.bounds,
                &mut self.rng,
                (&mut self.raw, &mut self.clipped),
            );
            return;
        }
        for a in &mut self.aux {
            if a.obs.is_empty() {
                let seed = a.seed.take();
                a.obs = a.env.reset(seed).to_vec();
            }
        }
        let (d, n) = (self.obs_dim, 1 + self.aux.len());
        let stride = padded(n);
        self.x.clear();
        self.x.resize(d * stride, 0.0);
        for (i, o) in obs.iter().enumerate().take(d) {
            self.x[i * stride] = *o;
            for (e, a) in self.aux.iter().enumerate() {
                self.x[i * stride + e + 1] = a.obs[i];
            }
        }
        let out = self
            .nets
            .policy
            .forward(pp, &self.x, stride, &mut self.acts);
        let ls = self.nets.log_std(&self.params);
        let (head, bounds, rng) = (self.nets.head, &self.bounds, &mut self.rng);
        self.last_discrete = draw(
            head,
            out,
            stride,
            0,
            ls,
            bounds,
            rng,
            (&mut self.raw, &mut self.clipped),
        );
        for (e, a) in self.aux.iter_mut().enumerate() {
            a.discrete = draw(
                head,
                out,
                stride,
                e + 1,
                ls,
                bounds,
                rng,
                (&mut a.raw, &mut a.clipped),
            );
        }
    }

    fn action(&self) -> Action<'_> {
        match self.nets.head {
            Head::Categorical(_) => Action::Discrete(self.last_discrete),
            Head::Gaussian(_) => Action::Continuous(&self.clipped),
        }
    }

    /// Steps every extra environment once with the action sampled for it.
    fn step_aux(&mut self) {
        for e in 0..self.aux.len() {
            let aux = &mut self.aux[e];
            let obs = std::mem::take(&mut aux.obs);
            let action = match self.nets.head {
                Head::Categorical(_) => Action::Discrete(aux.discrete),
                Head::Gaussian(_) => Action::Continuous(&aux.clipped),
            };
            let step = aux.env.step(action);
            let (reward, terminated, truncated) = (step.reward, step.terminated, step.truncated);
            let next = step.obs.to_vec();
            let s = Step {
                obs: &next,
                reward,
                terminated,
                truncated,
            };
            let tit = self.cfg.timeout_is_terminal;
            let taken = taken(self.nets.head, aux.discrete, &aux.raw);
            self.rolls[e + 1].push(&obs, taken, &s, tit);
            self.steps += 1;
            aux.obs = if s.done() {
                aux.env.reset(None).to_vec()
            } else {
                next
            };
        }
    }

    /// Feature-major batch of the rollouts' steps `sel` (indices into the concatenation).
    fn gather(&self, sel: &[(usize, usize)]) -> (Vec<f32>, usize, Vec<usize>, Vec<f32>) {
        let n = sel.len();
        let stride = padded(n);
        let d = self.obs_dim;
        let w = self.nets.head.width();
        let mut obs = vec![0.0; d * stride];
        let mut disc = Vec::with_capacity(n);
        let mut cont = vec![0.0; w * stride];
        for (b, &(e, t)) in sel.iter().enumerate() {
            let r = &self.rolls[e];
            for i in 0..d {
                obs[i * stride + b] = r.obs[t * d + i];
            }
            match self.nets.head {
                Head::Categorical(_) => disc.push(r.discrete[t]),
                Head::Gaussian(_) => {
                    for j in 0..w {
                        cont[j * stride + b] = r.continuous[t * w + j];
                    }
                }
            }
        }
        (obs, stride, disc, cont)
    }

    /// One Adam step on the selected steps with these returns.
    fn update(&mut self, sel: &[(usize, usize)], returns: &[f32], coefs: PgCoefs) {
        if sel.is_empty() {
            return;
        }
        let (obs, stride, disc, cont) = self.gather(sel);
        let actions = match self.nets.head {
            Head::Categorical(_) => PgActions::Discrete(&disc),
            Head::Gaussian(_) => PgActions::Continuous(&cont),
        };
        let b = PgBatch {
            obs: &obs,
            stride,
            n: sel.len(),
            actions,
            returns,
            sample_weights: None,
        };
        let l = pg_gradient(
            &self.nets,
            &self.params,
            &b,
            &coefs,
            &mut self.ws,
            &mut self.grad,
        );
        if let Some(m) = self.cfg.max_grad_norm {
            clip_grad_norm(&mut self.grad, m as f32);
        }
        self.opt.step(&mut self.params, &self.grad);
        self.updates += 1;
        self.last_loss = l.total(&coefs);
    }

    fn coefs(&self) -> PgCoefs {
        PgCoefs {
            ent_coef: self.cfg.ent_coef,
            vf_coef: self.cfg.vf_coef,
            normalize: self.cfg.normalize,
        }
    }

    /// CEM: at a full batch, maximum likelihood on the elite episodes.
    fn cem_update(&mut self) {
        let r = &self.rolls[0];
        if r.episodes.len() < self.cfg.batch_episodes {
            return;
        }
        let rewards: Vec<f64> = r.episodes.iter().map(|e| e.1).collect();
        let bound = percentile(&rewards, self.cfg.elite_percentile);
        let mut sel = Vec::new();
        for (i, &(start, reward)) in r.episodes.iter().enumerate() {
            let end = r.episodes.get(i + 1).map_or(r.len(), |e| e.0);
            if reward >= bound {
                sel.extend((start..end).map(|t| (0, t)));
            }
        }
        let ones = vec![1.0; sel.len()];
        let coefs = PgCoefs {
            ent_coef: 0.0,
            vf_coef: 0.0,
            normalize: false,
        };
        self.update(&sel, &ones, coefs);
        self.rolls[0].clear();
    }

    /// REINFORCE: at a full batch, the policy gradient with Monte-Carlo returns.
    fn reinforce_update(&mut self) {
        let r = &self.rolls[0];
        if r.episodes.len() < self.cfg.batch_episodes {
            return;
        }
        let returns = r.episode_returns(self.cfg.gamma as f32, self.cfg.reward_to_go);
        let sel: Vec<(usize, usize)> = (0..r.len()).map(|t| (0, t)).collect();
        let coefs = self.coefs();
        self.update(&sel, &returns, coefs);
        self.rolls[0].clear();
    }

    /// Actor-critic and A2C: after `n_steps` in every environment, one step on the
    /// rollout's [`PgAgent::a2c_targets`].
    fn a2c_update(&mut self) {
        if self.rolls[0].len() < self.cfg.n_steps {
            return;
        }
        let (sel, returns) = self.a2c_targets();
        let coefs = self.coefs();
        self.update(&sel, &returns, coefs);
        self.rolls.iter_mut().for_each(Rollout::clear);
    }

    /// Every held step of every environment and its return: n-step, bootstrapped from V of
    /// the last observation (and of a truncated episode's last), or GAE(λ) for λ < 1.
    fn a2c_targets(&mut self) -> (Vec<(usize, usize)>, Vec<f32>) {
        let g = self.cfg.gamma as f32;
        let mut sel = Vec::new();
        let mut returns = Vec::new();
        let (mut v_sum, mut v_n) = (0.0f64, 0usize);
        for e in 0..self.rolls.len() {
            let v = self.values_of(&self.rolls[e].bootstrap_observations());
            v_sum += v.iter().map(|x| f64::from(*x)).sum::<f64>();
            v_n += v.len();
            let lambda = self.cfg.gae_lambda as f32;
            if lambda == 1.0 {
                let r = &self.rolls[e];
                returns.extend(r.n_step_returns(g, &v));
            } else {
                // GAE(λ): the returns are advantage + V, and the update's advantage is
                // return − V(s) with the same parameters.
                let obs: Vec<Vec<f32>> = self.rolls[e]
                    .obs
                    .chunks(self.obs_dim)
                    .map(<[f32]>::to_vec)
                    .collect();
                let values = self.values_of(&obs);
                returns.extend(self.rolls[e].gae(g, lambda, &values, &v).1);
            }
            sel.extend((0..self.rolls[e].len()).map(|t| (e, t)));
        }
        self.last_value = (v_n > 0).then(|| v_sum / v_n as f64);
        (sel, returns)
    }

    /// The learner's state with optimiser state `opt` (see `save_state`).
    fn encode_state<O: serde::Serialize>(&self, opt: &O) -> Result<Vec<u8>, StateError> {
        let aux = self
            .aux
            .iter()
            .map(|a| {
                let env = a.env.save_state()?;
                Ok((env, &a.obs, a.seed, a.discrete, &a.raw, &a.clipped))
            })
            .collect::<Result<Vec<_>, StateError>>()?;
        Ok(crate::state::encode(&(
            (&self.params, opt, &self.grad, &self.rng),
            (&self.raw, &self.clipped, self.last_discrete),
            (&self.rolls, aux),
            (self.steps, self.updates, self.last_loss),
        )))
    }

    /// Restores what `encode_state` wrote and returns the optimiser's state.
    fn decode_state<O: serde::de::DeserializeOwned>(
        &mut self,
        bytes: &[u8],
    ) -> Result<O, StateError> {
        type Aux = (Vec<u8>, Vec<f32>, Option<u64>, usize, Vec<f32>, Vec<f32>);
        type S<O> = (
            (Vec<f32>, O, Vec<f32>, Rng),
            (Vec<f32>, Vec<f32>, usize),
            (Vec<Rollout>, Vec<Aux>),
            (u64, u64, f32),
        );
        let (learned, last, (rolls, aux), counts): S<O> =
            crate::state::decode(bytes, "a policy learner")?;
        if learned.0.len() != self.params.len() || aux.len() != self.aux.len() {
            return Err(StateError::Decode {
                what: "a policy learner",
                message: "the saved networks or environments have other sizes".into(),
            });
        }
        for (a, (env, obs, seed, discrete, raw, clipped)) in self.aux.iter_mut().zip(aux) {
            a.env.load_state(&env)?;
            (a.obs, a.seed, a.discrete, a.raw, a.clipped) = (obs, seed, discrete, raw, clipped);
        }
        let opt;
        (self.params, opt, self.grad, self.rng) = learned;
        (self.raw, self.clipped, self.last_discrete) = last;
        self.rolls = rolls;
        (self.steps, self.updates, self.last_loss) = counts;
        Ok(opt)
    }

    /// V(s) of a few observations.
    fn values_of(&mut self, obs: &[Vec<f32>]) -> Vec<f32> {
        if obs.is_empty() {
            return Vec::new();
        }
        let (n, d) = (obs.len(), self.obs_dim);
        let stride = padded(n);
        let mut x = vec![0.0; d * stride];
        for (b, o) in obs.iter().enumerate() {
            for i in 0..d {
                x[i * stride + b] = o[i];
            }
        }
        let mut out = Vec::new();
        self.nets
            .values(&self.params, &x, stride, n, &mut self.ws, &mut out);
        out
    }
}

/// The action a policy with this head took: its index, or its unclipped values.
fn taken(head: Head, index: usize, raw: &[f32]) -> Taken<'_> {
    match head {
        Head::Categorical(_) => Taken::Index(index),
        Head::Gaussian(_) => Taken::Values(raw),
    }
}

/// Draws one action from lane `b` of the policy's outputs (`[k][stride]`): an index for a
/// categorical head (returned), or μ + σ·N(0, 1) per variable into `raw` and its copy
/// clipped to `bounds` into `clipped` for a Gaussian one.
#[allow(clippy::too_many_arguments)]
fn draw(
    head: Head,
    out: &[f32],
    stride: usize,
    b: usize,
    log_std: &[f32],
    bounds: &[(f32, f32)],
    rng: &mut Rng,
    (raw, clipped): (&mut [f32], &mut [f32]),
) -> usize {
    match head {
        Head::Categorical(k) => sample_categorical(out, stride, b, k, rng.uniform()),
        Head::Gaussian(d) => {
            for j in 0..d {
                let a = out[j * stride + b] + log_std[j].exp() * rng.normal() as f32;
                raw[j] = a;
                clipped[j] = a.clamp(bounds[j].0, bounds[j].1);
            }
            0
        }
    }
}

/// NumPy's default (linear) percentile of `xs`.
pub fn percentile(xs: &[f64], q: f64) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q / 100.0 * (v.len() - 1) as f64;
    let (lo, frac) = (pos.floor() as usize, pos - pos.floor());
    let hi = (lo + 1).min(v.len() - 1);
    v[lo] + (v[hi] - v[lo]) * frac
}

impl Learner for PgAgent {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        self.sample(obs);
        self.action()
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        let tit = self.cfg.timeout_is_terminal;
        let taken = taken(self.nets.head, self.last_discrete, &self.raw);
        self.rolls[0].push(obs, taken, step, tit);
        self.steps += 1;
        match self.cfg.algorithm {
            PgAlgorithm::Cem | PgAlgorithm::Reinforce => {}
            PgAlgorithm::ActorCritic | PgAlgorithm::A2c => {
                self.step_aux();
                if !self.hold {
                    self.a2c_update();
                }
            }
            PgAlgorithm::Ppo => {
                self.step_aux();
                self.ppo_update();
            }
        }
    }
    fn end_episode(&mut self) {
        match self.cfg.algorithm {
            PgAlgorithm::Cem => self.cem_update(),
            PgAlgorithm::Reinforce => self.reinforce_update(),
            PgAlgorithm::ActorCritic | PgAlgorithm::A2c | PgAlgorithm::Ppo => {}
        }
    }
    fn counters(&self) -> Counters {
        Counters {
            steps: self.steps,
            updates: self.updates,
        }
    }
    fn rollout_sharer(&mut self) -> Option<&mut dyn super::on_policy::RolloutSharer> {
        Some(self)
    }
    fn scalars(&self) -> Scalars {
        Scalars {
            epsilon: None,
            loss: Some(self.last_loss),
            value: self.last_value,
        }
    }
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        // The optimiser's state sits in the first group as its own type, so an Adam
        // learner's state is encoded as before RMSprop existed.
        match &self.opt {
            Optimizer::Adam(a) => self.encode_state(a),
            Optimizer::RmsProp(r) => self.encode_state(r),
        }
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        match self.cfg.optimizer {
            OptimizerKind::Adam => {
                let a: Adam<f32> = self.decode_state(bytes)?;
                self.opt = Optimizer::Adam(a);
            }
            OptimizerKind::Rmsprop => {
                let r: RmsProp<f32> = self.decode_state(bytes)?;
                self.opt = Optimizer::RmsProp(r);
            }
        }
        Ok(())
    }
    /// The policy (`policy.*`), the separate value net (`value.*`) and a Gaussian's `log_std`.
    fn save(&self) -> Option<Tensors> {
        let mut t = Tensors::default();
        t.push_slots(&self.nets.state_dict(), &self.params);
        Some(t)
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        let slots = self.nets.state_dict();
        t.only(&slot_names(&slots))?;
        let mut params = self.params.clone();
        t.load_slots(&slots, &mut params)?;
        self.params = params;
        Ok(())
    }
    /// The most probable action, or the Gaussian's mean clipped to the bounds.
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        let pp = self.nets.policy_params(&self.params);
        let out = self.nets.policy.forward_one(pp, obs, &mut self.scratch);
        match self.nets.head {
            Head::Categorical(k) => Action::Discrete(crate::nn::argmax(&out[..k])),
            Head::Gaussian(d) => {
                for ((c, m), (lo, hi)) in self.clipped.iter_mut().zip(&out[..d]).zip(&self.bounds) {
                    *c = m.clamp(*lo, *hi);
                }
                Action::Continuous(&self.clipped)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_is_numpy_linear() {
        let xs = [10.0, 20.0, 30.0, 40.0, 50.0];
        assert_eq!(percentile(&xs, 70.0), 38.0);
        assert_eq!(percentile(&xs, 0.0), 10.0);
        assert_eq!(percentile(&xs, 100.0), 50.0);
    }
}
