//! The learner shell every continuous-action off-policy family sits on (DDPG, TD3, SAC):
//! uniformly random warm-up actions, the action kept in the actor's [−1, 1] scale and
//! scaled to the environment's box, the `[s | a]` replay rows (so sharing and the occupancy
//! grid see state and action), the update cadence, and the learner's sharing face. A family
//! gives only its networks and their update, as a [`BoxPolicy`].
//!
//! Invariant, per env step: act → env step → store `[s | a]` → (once the cadence says so)
//! one [`BoxPolicy::learn`] on a uniform mini-batch. The exploration generator is the
//! shell's and is lent to the policy, so one seed drives warm-up, exploration noise and any
//! noise an update draws, in that order.

use super::{Cadence, HasTrackedReplay, OffPolicyCore, TrackedReplay};
use crate::agent::tensors::{TensorError, Tensors};
use crate::agent::{AgentError, AgentSeeds, Counters, Learner, Scalars};
use crate::env::{Action, Space, Step};
use crate::replay::{Batch, Replay};
use crate::rng::Rng;
use crate::sharing::Sharer;
use crate::state::StateError;

/// One update's batch as the policies read it: `s_a` is `[s | a]` feature-major
/// (`[obs + act][stride]`), `s2` the next observations (`[obs][stride]`).
#[derive(Debug, Clone, Copy)]
pub struct BoxBatch<'a, T> {
    /// Samples.
    pub n: usize,
    /// Padded lanes.
    pub stride: usize,
    /// States and actions.
    pub s_a: &'a [T],
    /// Rewards.
    pub r: &'a [T],
    /// 1 where the next state is terminal.
    pub terminal: &'a [T],
    /// Next states.
    pub s2: &'a [T],
}

impl<'a> BoxBatch<'a, f32> {
    /// The view of a sampled replay batch.
    pub fn of(b: &'a Batch) -> Self {
        BoxBatch {
            n: b.n,
            stride: b.stride,
            s_a: &b.s,
            r: &b.r,
            terminal: &b.terminal,
            s2: &b.s2,
        }
    }
}

/// What one update reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned {
    /// The critic's loss before its step.
    pub loss: f32,
    /// The batch's mean Q of the actor's actions, when the actor was updated.
    pub value: Option<f64>,
}

/// A continuous-action family's networks and update, driven by [`BoxLearner`].
pub trait BoxPolicy: Send + 'static {
    /// The algorithm's name in messages ("DDPG").
    const NAME: &'static str;
    /// The exploring action in [−1, 1] for one observation, into `unit`.
    fn explore(&mut self, obs: &[f32], rng: &mut Rng, unit: &mut [f32]);
    /// The deterministic action in [−1, 1], into `unit`.
    fn greedy(&mut self, obs: &[f32], unit: &mut [f32]);
    /// An episode ended (a noise process resets).
    fn end_episode(&mut self) {}
    /// One update on `batch`, drawing any noise it needs from `rng`.
    fn learn(&mut self, batch: &BoxBatch<'_, f32>, rng: &mut Rng) -> Learned;
    /// Networks, optimisers and noise state as bytes.
    fn save_state(&self) -> Vec<u8>;
    /// Restores [`BoxPolicy::save_state`]'s bytes.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError>;
    /// The networks as PyTorch-named tensors.
    fn save(&self) -> Tensors;
    /// Loads [`BoxPolicy::save`]'s tensors (targets start equal to the networks).
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError>;
}

/// What the shell needs of a family's settings besides its policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellSettings {
    /// Replay capacity.
    pub buffer_size: usize,
    /// Mini-batch size (also the buffer size at which updates start).
    pub batch_size: usize,
    /// Steps of uniformly random actions before learning starts.
    pub warmup_steps: u64,
    /// Store time-limit truncations as terminal instead of bootstrapping.
    pub timeout_is_terminal: bool,
}

/// What a family needs of its spaces.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxDims {
    /// Observation width.
    pub obs: usize,
    /// Action width.
    pub act: usize,
    /// Finite (low, high) of each action variable.
    pub bounds: Vec<(f32, f32)>,
}

/// The widths and finite action bounds a family needs, or why the spaces do not fit.
pub fn box_dims(name: &str, observation: &Space, actions: &Space) -> Result<BoxDims, AgentError> {
    let obs_dim = observation.vector_dim().ok_or_else(|| {
        AgentError::Unfit(format!(
            "{name} needs vector observations, not {observation:?}"
        ))
    })?;
    let act_dim = actions.vector_dim().filter(|d| *d >= 1).ok_or_else(|| {
        AgentError::Unfit(format!(
            "{name} needs a continuous (Box) action space, not {actions:?}"
        ))
    })?;
    let bounds = actions.bounds();
    if bounds
        .iter()
        .any(|(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo < hi))
    {
        return Err(AgentError::Unfit(format!(
            "{name} needs finite action bounds, not {bounds:?}"
        )));
    }
    Ok(BoxDims {
        obs: obs_dim,
        act: act_dim,
        bounds,
    })
}

/// A continuous-action off-policy learner: a family's policy on the replay core.
pub struct BoxLearner<P> {
    policy: P,
    core: OffPolicyCore,
    explore: Rng,
    warmup_steps: u64,
    batch_size: usize,
    obs_dim: usize,
    bounds: Vec<(f32, f32)>,
    /// Last action in [−1, 1] and scaled to the env's box.
    unit: Vec<f32>,
    scaled: Vec<f32>,
    row: Vec<f32>,
    row2: Vec<f32>,
    last_q: Option<f64>,
}

impl<P: BoxPolicy> BoxLearner<P> {
    /// The shell around `policy` for `obs_dim` observations and the action box `bounds`.
    pub fn with_policy(
        policy: P,
        obs_dim: usize,
        bounds: Vec<(f32, f32)>,
        s: ShellSettings,
        seeds: AgentSeeds,
    ) -> Self {
        let act_dim = bounds.len();
        let dim = obs_dim + act_dim;
        // One update per step once warm-up is over and the buffer holds a batch.
        let cadence = Cadence {
            warmup: s.warmup_steps,
            min_len: s.batch_size,
            every: 1,
        };
        BoxLearner {
            policy,
            core: OffPolicyCore::new(
                Replay::new(s.buffer_size, dim, None),
                seeds.replay_sampling,
                cadence,
                s.timeout_is_terminal,
            ),
            explore: Rng::new(seeds.exploration),
            warmup_steps: s.warmup_steps,
            batch_size: s.batch_size,
            obs_dim,
            bounds,
            unit: vec![0.0; act_dim],
            scaled: vec![0.0; act_dim],
            row: vec![0.0; dim],
            row2: vec![0.0; dim],
            last_q: None,
        }
    }

    /// The shell for `name`'s spaces around the policy `make` builds for their widths from
    /// the network-init generator (seeded with `seeds.network_init`).
    pub fn build(
        name: &str,
        (observation, actions): (&Space, &Space),
        shell: ShellSettings,
        seeds: AgentSeeds,
        make: impl FnOnce(&BoxDims, &mut Rng) -> Result<P, crate::nn::NnError>,
    ) -> Result<Self, AgentError> {
        let dims = box_dims(name, observation, actions)?;
        let policy = make(&dims, &mut Rng::new(seeds.network_init))
            .map_err(|e| AgentError::Unfit(e.to_string()))?;
        Ok(Self::with_policy(
            policy,
            dims.obs,
            dims.bounds,
            shell,
            seeds,
        ))
    }

    /// The family's networks.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    fn choose(&mut self, obs: &[f32]) {
        if self.core.steps() < self.warmup_steps {
            for u in &mut self.unit {
                *u = self.explore.uniform_range(-1.0, 1.0) as f32;
            }
        } else {
            self.policy.explore(obs, &mut self.explore, &mut self.unit);
        }
        self.scale_unit();
    }

    /// The action in [−1, 1] scaled to the env's box.
    fn scale_unit(&mut self) {
        for ((sc, u), (lo, hi)) in self.scaled.iter_mut().zip(&self.unit).zip(&self.bounds) {
            *sc = lo + (u + 1.0) * 0.5 * (hi - lo);
        }
    }

    fn learn(&mut self) {
        self.core.sample(self.batch_size, 0.0, true);
        let l = self
            .policy
            .learn(&BoxBatch::of(&self.core.batch), &mut self.explore);
        self.core.updated(l.loss);
        if l.value.is_some() {
            self.last_q = l.value;
        }
    }
}

impl<P: BoxPolicy> Learner for BoxLearner<P> {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        self.choose(obs);
        Action::Continuous(&self.scaled)
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        let od = self.obs_dim;
        self.row[..od].copy_from_slice(obs);
        self.row[od..].copy_from_slice(&self.unit);
        self.row2[..od].copy_from_slice(step.obs);
        if self.core.record(&self.row, 0, step, &self.row2).learn {
            self.learn();
        }
    }
    fn end_episode(&mut self) {
        self.policy.end_episode();
    }
    fn counters(&self) -> Counters {
        self.core.counters()
    }
    fn scalars(&self) -> Scalars {
        Scalars {
            epsilon: None,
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
        Ok(crate::state::encode(&(
            self.policy.save_state(),
            &self.core,
            &self.explore,
            (&self.unit, &self.scaled, &self.last_q),
        )))
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        type S = (
            Vec<u8>,
            OffPolicyCore,
            Rng,
            (Vec<f32>, Vec<f32>, Option<f64>),
        );
        let (policy, core, explore, last): S = crate::state::decode(bytes, P::NAME)?;
        if last.0.len() != self.unit.len() {
            return Err(StateError::Decode {
                what: P::NAME,
                message: "the saved learner has another action width".into(),
            });
        }
        self.policy.load_state(&policy)?;
        (self.core, self.explore) = (core, explore);
        (self.unit, self.scaled, self.last_q) = last;
        Ok(())
    }
    fn save(&self) -> Option<Tensors> {
        Some(self.policy.save())
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        self.policy.load(t)
    }
    /// The actor's deterministic action, scaled to the action box.
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        self.policy.greedy(obs, &mut self.unit);
        self.scale_unit();
        Action::Continuous(&self.scaled)
    }
}

impl<P: BoxPolicy> HasTrackedReplay for BoxLearner<P> {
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
    /// `[s | a]`: the observation's bounds, then [−1, 1] per action variable.
    fn row_space(&self, observation: &Space) -> Space {
        let (mut low, mut high): (Vec<f32>, Vec<f32>) = observation.bounds().into_iter().unzip();
        low.extend(std::iter::repeat_n(-1.0, self.unit.len()));
        high.extend(std::iter::repeat_n(1.0, self.unit.len()));
        Space::vector(low, high)
    }
}

/// Two equal-length parameter vectors back from checkpoint bytes, or why not.
pub fn same_len(what: &'static str, saved: usize, expected: usize) -> Result<(), StateError> {
    if saved == expected {
        Ok(())
    } else {
        Err(StateError::Decode {
            what,
            message: format!("the saved networks have {saved} parameters, not {expected}"),
        })
    }
}
