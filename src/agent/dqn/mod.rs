//! Double DQN (optionally with prioritized replay): the learner, its config section and its
//! memory estimate. The learner owns its networks, replay buffer and generators; the trial
//! owns the environment.
//!
//! Invariant, per env step: act (ε-greedy) → env step → store → learn if |D| > B → target
//! update (soft every step, or hard every `sync_every` steps) → ε and β advance (spec §6).

pub(crate) mod config;
mod learner;
mod n_step;

pub use super::off_policy::TargetUpdate;
pub use learner::{BatchView, QLearner, TdLoss};
use n_step::NStep;
pub use n_step::{bootstrap_share, n_step_return};

use super::off_policy::{Cadence, OffPolicyCore, TargetMove, TrackedReplay};
use super::schedule::Schedule;
use super::tensors::{TensorError, Tensors, slot_names};
use super::traits::{Counters, Learner, Scalars};
use super::{AgentError, AgentSeeds, linear_epsilon};
use crate::env::{Action, Space, Step};
use crate::nn::{AnyNet, Cnn, Mlp, Network, Precision};
use crate::replay::{PerConfig, Replay, Transition};
use crate::rng::Rng;
use crate::sharing::{SharedBatch, Sharer};
use crate::state::StateError;
use serde::{Deserialize, Serialize};

/// Everything that defines a DQN learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DqnConfig {
    /// Hidden layer sizes of the Q-network.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Mini-batch size B; learning starts when |D| > B.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// ε at step 0.
    pub eps_start: f64,
    /// Final ε.
    pub eps_final: f64,
    /// Steps over which ε falls linearly to its final value.
    pub eps_decay_frames: u64,
    /// Target-network update rule.
    pub target_update: TargetUpdate,
    /// Double DQN targets (else plain DQN).
    pub double: bool,
    /// Gradient-norm clip.
    pub grad_clip: Option<f64>,
    /// Store time-limit truncations as terminal (fasterRL) instead of bootstrapping.
    pub timeout_is_terminal: bool,
    /// Prioritized replay settings, or `None` for uniform replay.
    pub per: Option<PerConfig>,
    /// Q-network kind (`hidden` applies to the MLP).
    #[serde(default)]
    pub network: Network,
    /// One gradient step every this many env steps (1 = every step, as the original).
    #[serde(default = "one")]
    pub learn_every: u64,
    /// The loss on the TD error.
    #[serde(default)]
    pub loss: TdLoss,
    /// A dueling head (V and A streams on the last hidden layer).
    #[serde(default)]
    pub dueling: bool,
    /// How the learning rate moves over training.
    #[serde(default)]
    pub lr_schedule: Schedule,
    /// Env steps at which a linear learning-rate schedule reaches 0.
    #[serde(default)]
    pub schedule_steps: Option<u64>,
    /// Steps of reward in each target: r_t + γ r_{t+1} + … + γ^(n−1) r_{t+n−1} +
    /// γ^n max Q(s_{t+n}) (1: one-step DQN).
    #[serde(default = "one_step", skip_serializing_if = "is_one_step")]
    pub n_step: usize,
    /// The CNN's products in f32 or bf16 (see [`crate::nn::bf16`]).
    #[serde(default, skip_serializing_if = "is_f32")]
    pub precision: Precision,
}

fn is_f32(p: &Precision) -> bool {
    *p == Precision::F32
}

fn one_step() -> usize {
    1
}

fn is_one_step(n: &usize) -> bool {
    *n == 1
}

fn one() -> u64 {
    1
}

impl DqnConfig {
    /// The thesis's CartPole learner (spec §8): 4-16-8-2, lr 1e-3, γ 0.99, B 32, 20 000
    /// transitions, ε 1 → 0 over 4000 frames, soft τ 0.005, Double DQN; standard PER if `per`.
    pub fn thesis_cartpole(per: bool) -> Self {
        DqnConfig {
            hidden: vec![16, 8],
            lr: 1e-3,
            gamma: 0.99,
            batch_size: 32,
            buffer_size: 20_000,
            eps_start: 1.0,
            eps_final: 0.0,
            eps_decay_frames: 4000,
            target_update: TargetUpdate::Soft { tau: 0.005 },
            double: true,
            grad_clip: None,
            timeout_is_terminal: false,
            per: per.then(PerConfig::standard),
            network: Network::Mlp,
            learn_every: 1,
            loss: TdLoss::Mse,
            dueling: false,
            lr_schedule: Schedule::Constant,
            schedule_steps: None,
            n_step: 1,
            precision: Precision::F32,
        }
    }

    /// ε at global step `t` (0-based): max(ε_f, ε_s − t·(ε_s − ε_f)/frames).
    pub(crate) fn epsilon_at(&self, t: u64) -> f64 {
        linear_epsilon(self.eps_start, self.eps_final, self.eps_decay_frames, t)
    }
}

/// A Double DQN learner: Q-networks, replay buffer and its generators.
///
/// ```
/// use maces::agent::{AgentSeeds, DqnAgent, DqnConfig, play_episode};
/// use maces::env::{Env, EnvId};
/// let mut env = EnvId::CartPoleV0.make(None, 1).unwrap();
/// let seeds = AgentSeeds { network_init: 1, environment: 1, exploration: 2, replay_sampling: 3 };
/// let mut agent = DqnAgent::new(
///     DqnConfig::thesis_cartpole(false),
///     &env.observation_space(),
///     &env.action_space(),
///     seeds,
/// ).unwrap();
/// let ep = play_episode(&mut env, &mut agent, Some(seeds.environment), None);
/// assert!(ep.steps >= 1 && ep.reward == ep.steps as f64);
/// ```
pub struct DqnAgent {
    cfg: DqnConfig,
    learner: QLearner<f32, AnyNet>,
    core: OffPolicyCore,
    explore: Rng,
    n_actions: usize,
    action: usize,
    /// Sum and count of the current episode's greedy max-Q (for logging).
    episode_q: (f64, u64),
    /// Mean greedy max-Q of the last episode.
    last_q: Option<f64>,
    /// The n-step window (`agent.n_step` > 1).
    n_step: Option<NStep>,
}

impl DqnAgent {
    /// A learner for these spaces with seeded streams; both networks start equal.
    pub fn new(
        cfg: DqnConfig,
        observation: &Space,
        actions: &Space,
        seeds: AgentSeeds,
    ) -> Result<Self, AgentError> {
        let na = match actions.n() {
            Some(n @ 1..=256) => n,
            _ => return Err(AgentError::ActionSpace(actions.clone())),
        };
        let shape = observation.shape();
        let dim = observation.flat_dim();
        // A dueling head has one output more: V(s) first, then A(s, ·).
        let outputs = na + usize::from(cfg.dueling);
        let built: Result<AnyNet, String> = match (cfg.network, shape.as_slice()) {
            (Network::Mlp, _) if cfg.precision != Precision::F32 => {
                Err("bf16 precision applies to the CNNs' products; an MLP runs in f32".into())
            }
            (Network::Mlp, _) => {
                let mut sizes = vec![dim];
                sizes.extend(&cfg.hidden);
                sizes.push(outputs);
                Mlp::new(&sizes).map(AnyNet::Mlp).map_err(|e| e.to_string())
            }
            (Network::NatureCnn, &[c, h, w]) => Cnn::nature((c, h, w), outputs)
                .map(|n| AnyNet::Cnn(n.with_precision(cfg.precision)))
                .map_err(|e| e.to_string()),
            (Network::SmallCnn, &[c, h, w]) => Cnn::small((c, h, w), outputs)
                .map(|n| AnyNet::Cnn(n.with_precision(cfg.precision)))
                .map_err(|e| e.to_string()),
            (_, _) => Err("a CNN needs (c, h, w) observations".into()),
        };
        let net = built.map_err(|message| AgentError::Network {
            network: cfg.network,
            shape: shape.clone(),
            message,
        })?;
        let online: Vec<f32> = net.init(&mut Rng::new(seeds.network_init));
        let target = online.clone();
        let learner = QLearner::new(
            net,
            online,
            target,
            cfg.lr,
            cfg.gamma,
            cfg.double,
            cfg.grad_clip,
        )
        .with_loss(cfg.loss)
        .with_dueling(cfg.dueling);
        let replay = match *shape.as_slice() {
            [k, h, w] => Replay::with_frames(cfg.buffer_size, h * w, k, cfg.per.clone()),
            _ => Replay::new(cfg.buffer_size, dim, cfg.per.clone()),
        };
        // Learn once the buffer holds more than a batch (spec §6), every `learn_every` steps.
        let cadence = Cadence {
            warmup: 0,
            min_len: cfg.batch_size + 1,
            every: cfg.learn_every,
        };
        Ok(DqnAgent {
            learner,
            core: OffPolicyCore::new(
                replay,
                seeds.replay_sampling,
                cadence,
                cfg.timeout_is_terminal,
            ),
            explore: Rng::new(seeds.exploration),
            n_actions: na,
            action: 0,
            episode_q: (0.0, 0),
            last_q: None,
            n_step: (cfg.n_step > 1).then(|| NStep::new(cfg.n_step, cfg.gamma, cfg.buffer_size)),
            cfg,
        })
    }

    /// This agent's index.
    pub fn id(&self) -> u8 {
        self.core.id()
    }

    /// Stores one transition in the buffer (at `priority`, or the maximum when `None`),
    /// keeping the grid and provenance index in step.
    pub fn store(&mut self, t: &Transition, priority: Option<f32>) {
        self.core.replay.store(t, priority);
    }

    /// True when the buffer holds experience (origin, seq) (needs the provenance index).
    pub fn holds(&self, origin: u8, seq: u32) -> bool {
        self.core.replay.holds(origin, seq)
    }

    /// Adds a received batch to the buffer, in order. With `teacher_priority` the teacher's
    /// priorities are kept (else received data enters at the maximum priority); with
    /// `skip_known` experiences this agent produced or already holds are dropped.
    /// Returns how many were stored.
    pub fn receive(&mut self, b: &SharedBatch, teacher_priority: bool, skip_known: bool) -> u64 {
        let id = self.core.id();
        self.core
            .replay
            .receive(b, id, teacher_priority, skip_known)
    }

    /// Env steps taken so far.
    pub fn frames(&self) -> u64 {
        self.core.steps()
    }
    /// Gradient updates made so far.
    pub fn updates(&self) -> u64 {
        self.core.updates()
    }
    /// Current ε.
    pub fn epsilon(&self) -> f64 {
        self.cfg.epsilon_at(self.core.steps())
    }
    /// Loss of the most recent update.
    pub fn last_loss(&self) -> f32 {
        self.core.last_loss()
    }
    /// The replay buffer.
    pub fn replay(&self) -> &Replay {
        &self.core.replay.replay
    }
    /// The replay buffer, mutably (for received experiences).
    pub fn replay_mut(&mut self) -> &mut Replay {
        &mut self.core.replay.replay
    }
    /// The learner (networks and optimiser).
    pub fn learner(&self) -> &QLearner<f32, AnyNet> {
        &self.learner
    }

    /// Stores the step that followed the last action, learns when due, and moves the
    /// target network on.
    #[inline]
    fn observe_step(&mut self, obs: &[f32], step: &Step<'_>) {
        let tick = match self.n_step.as_mut() {
            None => self.core.record(obs, self.action as u8, step, step.obs),
            Some(w) => {
                let terminal = self.core.is_terminal(step);
                w.push(obs, self.action as u8, step.reward, step.done());
                for i in 0..w.ready.len() {
                    let x = &w.ready[i];
                    // A transition short of n steps before the end bootstraps unless terminal.
                    let slot = self
                        .core
                        .store_own(&x.s, x.a, x.r as f32, terminal, step.obs);
                    let k = x.k;
                    w.stored(slot, k);
                }
                self.core.tick()
            }
        };
        if tick.learn {
            self.learn(tick.index);
        }
        match self.cfg.target_update.after_step(tick.index) {
            TargetMove::Soft(tau) => self.learner.soft_update(tau as f32),
            TargetMove::Copy => self.learner.sync_target(),
            TargetMove::Stay => {}
        }
    }

    /// One update on a fresh mini-batch, after own step `index` (PER's β reads it).
    fn learn(&mut self, index: u64) {
        let beta = self.cfg.per.as_ref().map_or(0.0, |p| p.beta_at(index));
        if self.cfg.lr_schedule != Schedule::Constant {
            let total = self.cfg.schedule_steps.unwrap_or(1);
            let lr = self
                .cfg
                .lr_schedule
                .at(self.cfg.lr, self.core.steps(), total);
            self.learner.adam.set_lr(lr);
        }
        let feature_major = crate::nn::QNet::<f32>::feature_major_input(&self.learner.net);
        self.core.sample(self.cfg.batch_size, beta, feature_major);
        self.core.decay_received_weights();
        if let Some(w) = &self.n_step {
            let b = &mut self.core.batch;
            w.discount_column(&b.idx, &mut b.terminal);
        }
        let loss = self.learner.update(&batch_view(&self.core.batch));
        let b = &self.core.batch;
        if let Some(pr) = self.core.replay.replay.prio.as_mut() {
            pr.update(&b.idx, &self.learner.td, &b.w);
        }
        self.core.updated(loss);
    }
}

impl Learner for DqnAgent {
    #[inline]
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        let eps = self.cfg.epsilon_at(self.core.steps());
        self.action = if self.explore.uniform() < eps {
            self.explore.below(self.n_actions as u64) as usize
        } else {
            let (a, q) = self.learner.greedy_value(obs);
            self.episode_q.0 += f64::from(q);
            self.episode_q.1 += 1;
            a
        };
        Action::Discrete(self.action)
    }
    fn end_episode(&mut self) {
        let (sum, n) = std::mem::take(&mut self.episode_q);
        self.last_q = (n > 0).then(|| sum / n as f64);
    }
    #[inline]
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        self.observe_step(obs, step);
    }
    fn counters(&self) -> Counters {
        self.core.counters()
    }
    fn scalars(&self) -> Scalars {
        Scalars {
            epsilon: Some(self.epsilon()),
            loss: Some(self.core.last_loss()),
            value: self.last_q,
        }
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        Some(self)
    }
    fn set_id(&mut self, id: u8) {
        self.core.set_id(id);
    }
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        let l = &self.learner;
        Ok(crate::state::encode(&(
            &l.online,
            &l.target,
            &l.adam,
            &self.core,
            &self.explore,
            self.action,
        ))
        .into_iter()
        // The n-step window after the rest, only where there is one (so the state of a
        // one-step learner is what it was before n-step returns).
        .chain(
            self.n_step
                .as_ref()
                .map(crate::state::encode)
                .unwrap_or_default(),
        )
        .collect())
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        type S = (
            Vec<f32>,
            Vec<f32>,
            crate::nn::Adam<f32>,
            OffPolicyCore,
            Rng,
            usize,
        );
        let ((online, target, adam, core, explore, action), rest): (S, &[u8]) =
            crate::state::decode_prefix(bytes, "a DQN learner")?;
        if let Some(w) = self.n_step.as_mut() {
            *w = crate::state::decode(rest, "a DQN learner's n-step window")?;
        }
        let n = self.learner.online.len();
        if online.len() != n || target.len() != n {
            return Err(StateError::Decode {
                what: "a DQN learner",
                message: format!("{} parameters saved, the network has {n}", online.len()),
            });
        }
        let l = &mut self.learner;
        (l.online, l.target, l.adam) = (online, target, adam);
        (self.core, self.explore, self.action) = (core, explore, action);
        Ok(())
    }
    /// The online Q-network, named as `torch.nn.Sequential` names it.
    fn save(&self) -> Option<Tensors> {
        let mut t = Tensors::default();
        t.push_slots(&self.learner.net.state_dict(""), &self.learner.online);
        Some(t)
    }
    /// Loads the online network; the target network starts equal to it.
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        let slots = self.learner.net.state_dict("");
        t.only(&slot_names(&slots))?;
        let mut online = self.learner.online.clone();
        t.load_slots(&slots, &mut online)?;
        self.learner.target.copy_from_slice(&online);
        self.learner.online = online;
        Ok(())
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        Action::Discrete(self.learner.greedy(obs))
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(
            self.learner
                .q_values(obs)
                .into_iter()
                .map(f64::from)
                .collect(),
        )
    }
}

/// The learner's view of a gathered batch (with its importance weights, if any).
fn batch_view(b: &crate::replay::Batch) -> BatchView<'_, f32> {
    BatchView {
        n: b.n,
        stride: b.stride,
        s: &b.s,
        a: &b.a,
        r: &b.r,
        terminal: &b.terminal,
        s2: &b.s2,
        w: if b.w.is_empty() { None } else { Some(&b.w) },
    }
}

impl super::off_policy::HasTrackedReplay for DqnAgent {
    fn tracked(&self) -> &TrackedReplay {
        &self.core.replay
    }
    fn tracked_mut(&mut self) -> &mut TrackedReplay {
        &mut self.core.replay
    }
    fn own_id(&self) -> u8 {
        self.core.id()
    }
    fn made(&self) -> u32 {
        self.core.made()
    }
    fn decay_received(&mut self, decay: f64) -> bool {
        self.core.set_age_decay(decay);
        true
    }
    fn td_errors(&mut self, slots: &[usize]) -> Option<Vec<f32>> {
        if slots.is_empty() {
            return Some(Vec::new());
        }
        let feature_major = crate::nn::QNet::<f32>::feature_major_input(&self.learner.net);
        let b = &mut self.core.batch;
        b.idx.clear();
        b.idx.extend_from_slice(slots);
        b.w.clear();
        self.core.replay.replay.ring.gather(b, feature_major);
        if let Some(w) = &self.n_step {
            w.discount_column(&b.idx, &mut b.terminal);
        }
        Some(self.learner.td_errors(&batch_view(b)).to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::{Episode, play_episode};
    use crate::env::EnvId;

    fn cfg() -> DqnConfig {
        DqnConfig::thesis_cartpole(false)
    }

    /// bf16 is kept in agent files and config JSON; f32 files stay as they were.
    #[test]
    fn precision_round_trips_through_json_and_defaults_to_f32() {
        let c = DqnConfig {
            precision: Precision::Bf16,
            network: Network::SmallCnn,
            hidden: vec![],
            ..cfg()
        };
        let j = serde_json::to_string(&c).expect("json");
        assert!(j.contains("\"precision\":\"bf16\""), "{j}");
        assert_eq!(serde_json::from_str::<DqnConfig>(&j).expect("back"), c);
        let plain = serde_json::to_string(&cfg()).expect("json");
        assert!(!plain.contains("precision"), "{plain}");
        let back: DqnConfig = serde_json::from_str(&plain).expect("back");
        assert_eq!(back.precision, Precision::F32);
    }

    /// An MLP learner built by hand with bf16 is refused, as the config check refuses it.
    #[test]
    fn an_mlp_with_bf16_is_refused() {
        let c = DqnConfig {
            precision: Precision::Bf16,
            ..cfg()
        };
        let env = EnvId::CartPoleV0.make(None, 1).expect("env");
        let err = DqnAgent::new(c, &env.observation_space(), &env.action_space(), seeds())
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains("bf16"), "{err}");
    }

    /// The logged value is the mean of max_a Q(s, a) over the episode's greedy steps.
    #[test]
    fn value_is_the_mean_greedy_max_q_of_the_episode() {
        let c = DqnConfig {
            eps_start: 0.0,
            eps_final: 0.0,
            batch_size: 500, // no update in one episode: the network stays put
            ..cfg()
        };
        let mut env = EnvId::CartPoleV0.make(None, 3).expect("env");
        let mut a = DqnAgent::new(c, &env.observation_space(), &env.action_space(), seeds())
            .expect("agent");
        assert_eq!(a.scalars().value, None, "no episode yet");
        let mut obs = env.reset(Some(3)).to_vec();
        let mut maxima = Vec::new();
        loop {
            let q = a.action_values(&obs).expect("Q-values");
            maxima.push(q.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            let step = env.step(a.act(&obs));
            let done = step.done();
            let next = step.obs.to_vec();
            a.observe(&obs, &env_step(&next, done));
            obs = next;
            if done {
                a.end_episode();
                break;
            }
        }
        assert_eq!(a.counters().updates, 0);
        let mean = maxima.iter().sum::<f64>() / maxima.len() as f64;
        let got = a.scalars().value.expect("a value after an episode");
        assert!(
            (got - mean).abs() <= 1e-12 * mean.abs().max(1.0),
            "{got} vs {mean}"
        );
    }

    fn env_step(obs: &[f32], done: bool) -> Step<'_> {
        Step {
            obs,
            reward: 1.0,
            terminated: done,
            truncated: false,
        }
    }

    /// A DQN agent with its environment, driven step by step as the trial loop does.
    struct Driven {
        env: Box<dyn crate::env::Env>,
        a: DqnAgent,
        obs: Vec<f32>,
        seed: Option<u64>,
    }

    impl Driven {
        fn new(c: DqnConfig, env: Option<Box<dyn crate::env::Env>>) -> Self {
            let env = env.expect("built-in env");
            let a = DqnAgent::new(c, &env.observation_space(), &env.action_space(), seeds())
                .expect("agent fits env");
            Driven {
                env,
                a,
                obs: vec![],
                seed: Some(seeds().environment),
            }
        }
        fn begin(&mut self) {
            self.obs = self.env.reset(self.seed.take()).to_vec();
        }
        /// One step; true when the episode ended.
        fn step(&mut self) -> bool {
            let s = self.env.step(self.a.act(&self.obs));
            self.a.observe(&self.obs, &s);
            self.obs.copy_from_slice(s.obs);
            s.done()
        }
        fn episode(&mut self) -> Episode {
            play_episode(&mut self.env, &mut self.a, self.seed.take(), None)
        }
    }

    fn seeds() -> AgentSeeds {
        AgentSeeds {
            network_init: 1,
            environment: 2,
            exploration: 3,
            replay_sampling: 4,
        }
    }

    /// An n-step learner restored from its state learns on exactly as the original: the
    /// window and every stored transition's reward count come back.
    #[test]
    fn an_n_step_learner_continues_bit_for_bit_from_its_state() {
        let c = DqnConfig {
            n_step: 3,
            batch_size: 8,
            eps_decay_frames: 50,
            ..cfg()
        };
        let env = || EnvId::CartPoleV0.make(None, 5).expect("env");
        let e = env();
        let (obs, act) = (e.observation_space(), e.action_space());
        let mut a = DqnAgent::new(c.clone(), &obs, &act, seeds()).expect("agent");
        for ep in 0..4 {
            play_episode(&mut env(), &mut a, Some(ep), None);
        }
        let mut b = DqnAgent::new(c, &obs, &act, seeds()).expect("agent");
        b.load_state(&a.save_state().expect("saves"))
            .expect("loads");
        // Cut mid-episode: the window holds steps.
        let (mut ea, mut eb) = (env(), env());
        let (mut oa, mut ob) = (ea.reset(Some(9)).to_vec(), eb.reset(Some(9)).to_vec());
        for _ in 0..2 {
            let s = ea.step(a.act(&oa));
            a.observe(&oa, &s);
            oa.copy_from_slice(s.obs);
            let s = eb.step(b.act(&ob));
            b.observe(&ob, &s);
            ob.copy_from_slice(s.obs);
        }
        let mut c2 = DqnAgent::new(b.cfg.clone(), &obs, &act, seeds()).expect("agent");
        c2.load_state(&b.save_state().expect("saves"))
            .expect("loads");
        for ep in 10..13 {
            play_episode(&mut env(), &mut a, Some(ep), None);
            play_episode(&mut env(), &mut c2, Some(ep), None);
        }
        assert!(a.updates() > 0);
        assert_eq!(a.learner.online, c2.learner.online);
    }

    #[test]
    fn epsilon_schedule_is_linear_then_flat() {
        let c = cfg();
        assert_eq!(c.epsilon_at(0), 1.0);
        assert_eq!(c.epsilon_at(2000), 0.5);
        assert_eq!(c.epsilon_at(4000), 0.0);
        assert_eq!(c.epsilon_at(9000), 0.0);
    }

    #[test]
    fn learning_starts_strictly_after_batch_size() {
        let mut a = Driven::new(cfg(), EnvId::CartPoleV0.make(None, 0));
        a.begin();
        let mut n = 0;
        while n < 32 {
            if a.step() {
                a.begin();
            }
            n += 1;
        }
        assert_eq!((a.a.replay().len(), a.a.updates()), (32, 0));
        if a.step() {
            a.begin();
        }
        assert_eq!((a.a.replay().len(), a.a.updates()), (33, 1));
    }

    /// Plays until the first time-limit truncation and returns the stored terminal flag
    /// of that last transition.
    fn terminal_flag_at_timeout(timeout_is_terminal: bool) -> bool {
        let mut c = cfg();
        c.timeout_is_terminal = timeout_is_terminal;
        c.batch_size = 1_000_000; // never learn: only storage matters here
        let mut a = Driven::new(c, EnvId::MountainCarV0.make(Some(7), 0));
        a.begin();
        let mut steps = 0;
        while !a.step() {
            steps += 1;
        }
        assert_eq!(steps + 1, 7, "MountainCar cannot reach the goal in 7 steps");
        let ring = &a.a.replay().ring;
        let last = (ring.next_slot() + ring.capacity() - 1) % ring.capacity();
        assert_eq!(ring.len(), 7);
        (0..6).for_each(|i| assert!(!ring.meta(i).terminal));
        ring.meta(last).terminal
    }

    #[test]
    fn truncation_bootstraps_by_default_and_is_terminal_in_compat() {
        assert!(!terminal_flag_at_timeout(false));
        assert!(terminal_flag_at_timeout(true));
    }

    #[test]
    fn real_termination_is_always_terminal() {
        let mut c = cfg();
        c.batch_size = 1_000_000;
        let mut a = Driven::new(c, EnvId::CartPoleV0.make(None, 0));
        let ep = a.episode();
        assert!(ep.steps < 200, "random play should fall before the limit");
        let ring = &a.a.replay().ring;
        assert!(ring.meta(ring.len() - 1).terminal);
        assert!((0..ring.len() - 1).all(|i| !ring.meta(i).terminal));
    }

    #[test]
    fn hard_target_sync_copies_every_period() {
        let mut c = cfg();
        c.target_update = TargetUpdate::Hard { every: 50 };
        let mut a = Driven::new(c, EnvId::CartPoleV0.make(None, 0));
        a.begin();
        let step = |a: &mut Driven| {
            if a.step() {
                a.begin();
            }
        };
        for _ in 0..50 {
            step(&mut a);
        }
        // Learning started at step 33: the online net moved, the target has not yet.
        assert_ne!(a.a.learner().online, a.a.learner().target);
        step(&mut a); // frame 50: copy after this step's update
        assert_eq!(a.a.learner().online, a.a.learner().target);
        step(&mut a);
        assert_ne!(a.a.learner().online, a.a.learner().target);
    }

    #[test]
    fn a_linear_learning_rate_falls_to_zero_at_schedule_steps() {
        let mut c = cfg();
        c.lr_schedule = Schedule::Linear;
        c.schedule_steps = Some(200);
        let mut a = Driven::new(c.clone(), EnvId::CartPoleV0.make(None, 0));
        a.begin();
        let step = |a: &mut Driven| {
            if a.step() {
                a.begin();
            }
        };
        for _ in 0..120 {
            step(&mut a);
        }
        // The last update ran after step 120: lr·(1 − 120/200), as Adam holds it (f32).
        assert_eq!(a.a.frames(), 120);
        let want = f64::from((c.lr * (1.0 - 120.0 / 200.0)) as f32);
        assert_eq!(a.a.learner().adam.lr(), want);
        for _ in 0..100 {
            step(&mut a);
        }
        assert_eq!(a.a.learner().adam.lr(), 0.0, "0 from schedule_steps on");
    }

    #[test]
    fn a_dueling_head_adds_the_value_output_and_acts_on_the_actions() {
        let mut c = cfg();
        c.dueling = true;
        let mut a = Driven::new(c, EnvId::CartPoleV0.make(None, 0));
        let net = &a.a.learner().net;
        assert_eq!(
            crate::nn::QNet::<f32>::output_dim(net),
            3,
            "V and two advantages"
        );
        assert_eq!(a.a.learner().n_actions(), 2);
        for _ in 0..5 {
            a.episode();
        }
        assert!(a.a.updates() > 0, "it learned");
        let q = a.a.action_values(&[0.0, 0.0, 0.0, 0.0]).expect("values");
        assert_eq!(q.len(), 2);
        // The acting path's greedy action is the argmax of the Q-values it reports.
        for k in 0..20 {
            let x = k as f32 / 10.0 - 1.0;
            let obs = [x, -x, 0.5 * x, 0.1];
            let q = a.a.action_values(&obs).expect("values");
            let Action::Discrete(g) = a.a.greedy(&obs) else {
                panic!("discrete")
            };
            assert_eq!(g, crate::nn::argmax(&q), "{q:?}");
        }
    }

    #[test]
    fn same_seeds_same_trajectory() {
        let run = || {
            let mut a = Driven::new(cfg(), EnvId::CartPoleV0.make(None, 0));
            let eps: Vec<u64> = (0..20).map(|_| a.episode().steps).collect();
            (eps, a.a.learner().online.clone())
        };
        assert_eq!(run(), run());
    }
}
