//! What the trial loop needs from any learner, and the loop of one episode.
//!
//! Invariant: the loop owns the environment and calls, per step, `act` → `env.step` →
//! `observe`, so every learner sees steps in the same order whatever drives it.

use super::on_policy::RolloutSharer;
use super::tensors::{TensorError, Tensors};
use crate::env::{Action, Env, Step};
use crate::sharing::Sharer;
use crate::state::StateError;

/// Counters a learner reports for results.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Env steps observed.
    pub steps: u64,
    /// Gradient (or table) updates made.
    pub updates: u64,
}

/// Scalars a learner exposes for logging; `None` where it has no such thing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Scalars {
    /// Exploration rate for the next action.
    pub epsilon: Option<f64>,
    /// Loss of the most recent update.
    pub loss: Option<f32>,
    /// The learner's own value estimate: the mean max-Q of the last episode's greedy steps
    /// (DQN), the critic's Q(s, μ(s)) of the last update (DDPG), the mean V(s) of the last
    /// update's bootstrap states (actor-critic, A2C).
    pub value: Option<f64>,
}

/// A learning agent as the trial loop drives it.
///
/// A learner that keeps a replay buffer returns its [`Sharer`] face from
/// [`Learner::sharer`] and so takes part in MACES sharing; others share nothing.
///
/// ```
/// use maces::agent::{Counters, Learner, play_episode};
/// use maces::env::{Action, CartPole, Step};
///
/// /// Pushes left whatever it sees, and learns nothing.
/// struct AlwaysLeft { steps: u64 }
///
/// impl Learner for AlwaysLeft {
///     fn act(&mut self, _obs: &[f32]) -> Action<'_> { Action::Discrete(0) }
///     fn observe(&mut self, _obs: &[f32], _step: &Step<'_>) { self.steps += 1; }
///     fn counters(&self) -> Counters { Counters { steps: self.steps, updates: 0 } }
/// }
///
/// let mut env = CartPole::new(1);
/// let mut learner = AlwaysLeft { steps: 0 };
/// let ep = play_episode(&mut env, &mut learner, Some(1), None);
/// assert_eq!(ep.steps, learner.counters().steps);
/// assert!(ep.steps < 30, "the pole falls soon");
/// ```
pub trait Learner: Send {
    /// Chooses the action for `obs`; the learner remembers it for [`Learner::observe`].
    fn act(&mut self, obs: &[f32]) -> Action<'_>;
    /// Learns from the step that followed the last action taken on `obs`.
    fn observe(&mut self, obs: &[f32], step: &Step<'_>);
    /// Called after the last step of every episode.
    fn end_episode(&mut self) {}
    /// Steps and updates so far.
    fn counters(&self) -> Counters;
    /// Scalars for logging.
    fn scalars(&self) -> Scalars {
        Scalars::default()
    }
    /// The sharing face of a replay-based learner.
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        None
    }
    /// The SEAC face of an on-policy learner.
    fn rollout_sharer(&mut self) -> Option<&mut dyn RolloutSharer> {
        None
    }
    /// Sets this agent's index within its trial (stamped on the experiences it makes).
    fn set_id(&mut self, _id: u8) {}
    /// The trained parameters as named tensors (PyTorch state_dict names and shapes);
    /// `None` where the learner does not save them.
    fn save(&self) -> Option<Tensors> {
        None
    }
    /// Loads parameters [`Learner::save`] wrote, into a learner built with the same
    /// settings and spaces.
    fn load(&mut self, _tensors: &Tensors) -> Result<(), TensorError> {
        Err(TensorError::NotSaved)
    }
    /// The trained policy's action for `obs`: no exploration, nothing learned, ties to the
    /// first action (learners that save override it; the default is [`Learner::act`]).
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        self.act(obs)
    }
    /// The learner's value of each action in `obs` (Q-values), where it keeps them.
    fn action_values(&mut self, _obs: &[f32]) -> Option<Vec<f64>> {
        None
    }
    /// Everything the learner has learned and will draw (parameters, optimiser moments,
    /// targets, buffer, generators, schedules, counters), for a mid-trial checkpoint.
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        Err(StateError::Unsupported("this learner".into()))
    }
    /// Restores [`Learner::save_state`]'s bytes into a learner built with the same settings.
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), StateError> {
        Err(StateError::Unsupported("this learner".into()))
    }
}

impl<L: Learner + ?Sized> Learner for Box<L> {
    #[inline]
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        (**self).act(obs)
    }
    #[inline]
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        (**self).observe(obs, step)
    }
    fn end_episode(&mut self) {
        (**self).end_episode()
    }
    fn counters(&self) -> Counters {
        (**self).counters()
    }
    fn scalars(&self) -> Scalars {
        (**self).scalars()
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        (**self).sharer()
    }
    fn rollout_sharer(&mut self) -> Option<&mut dyn RolloutSharer> {
        (**self).rollout_sharer()
    }
    fn set_id(&mut self, id: u8) {
        (**self).set_id(id)
    }
    fn save(&self) -> Option<Tensors> {
        (**self).save()
    }
    fn load(&mut self, tensors: &Tensors) -> Result<(), TensorError> {
        (**self).load(tensors)
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        (**self).greedy(obs)
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        (**self).action_values(obs)
    }
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        (**self).save_state()
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        (**self).load_state(bytes)
    }
}

/// Outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Sum of rewards.
    pub reward: f64,
    /// Steps played.
    pub steps: u64,
}

/// What one env step looked like, for per-step logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTrace {
    /// Step index over the learner's life (0-based).
    pub frame: u64,
    /// Reward of the step.
    pub reward: f32,
    /// ε used for the action (0 for learners without one).
    pub epsilon: f32,
    /// Loss of the update made at this step (0 when none was made).
    pub loss: f32,
}

/// Plays one episode of `env` with `learner`, which learns as it goes; `seed` reseeds the
/// env at reset (the first episode of a trial). With `trace`, records every step.
pub fn play_episode<E: Env + ?Sized, L: Learner + ?Sized>(
    env: &mut E,
    learner: &mut L,
    seed: Option<u64>,
    mut trace: Option<&mut Vec<StepTrace>>,
) -> Episode {
    let mut obs = env.reset(seed).to_vec();
    let mut ep = Episode {
        reward: 0.0,
        steps: 0,
    };
    loop {
        let before = trace
            .as_ref()
            .map(|_| (learner.scalars(), learner.counters()));
        let step = env.step(learner.act(&obs));
        learner.observe(&obs, &step);
        let (reward, done) = (step.reward, step.done());
        obs.copy_from_slice(step.obs);
        if let (Some(t), Some((s, c))) = (trace.as_mut(), before) {
            let learned = learner.counters().updates > c.updates;
            t.push(StepTrace {
                frame: c.steps,
                reward: reward as f32,
                epsilon: s.epsilon.unwrap_or(0.0) as f32,
                loss: if learned {
                    learner.scalars().loss.unwrap_or(0.0)
                } else {
                    0.0
                },
            });
        }
        ep.reward += reward;
        ep.steps += 1;
        if done {
            learner.end_episode();
            return ep;
        }
    }
}
