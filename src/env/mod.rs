//! Environments with Gymnasium semantics: `reset(seed)`, `step(action)` giving
//! (obs, reward, terminated, truncated), observation and action spaces.
//!
//! Invariant: the classic-control dynamics are computed in f64 with Gymnasium's exact
//! operation order, so trajectories match Gymnasium 1.x bit for bit (checked against
//! `shared/fixtures`). Observations are the f64 state cast to f32, as in Gymnasium.

mod acrobot;
mod cartpole;
mod find_the_goal;
mod mountaincar;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use find_the_goal::{FindTheGoal, FindTheGoalConfig, FrameStack};
/// Constants of the Find the Goal room.
pub mod find_the_goal_consts {
    pub use super::find_the_goal::{ACTIONS, CEILING, FLOOR, GOAL, ROOM, SIDE};
}
pub use mountaincar::MountainCar;

use crate::rng::Rng;

/// A box observation space: per-dimension lower and upper bounds (float32, as Gymnasium).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    /// Lower bounds.
    pub low: Vec<f32>,
    /// Upper bounds.
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }
}

/// The result of one environment step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<'a> {
    /// Observation after the step.
    pub obs: &'a [f32],
    /// Reward for the step.
    pub reward: f64,
    /// The episode ended in a terminal state of the MDP.
    pub terminated: bool,
    /// The episode was cut by a time limit.
    pub truncated: bool,
}

impl Step<'_> {
    /// True when the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A discrete-action environment with Gymnasium semantics.
pub trait Env: Send {
    /// The observation space.
    fn observation_space(&self) -> BoxSpace;
    /// Number of discrete actions.
    fn action_count(&self) -> usize;
    /// Starts an episode; `Some(seed)` reseeds the env's generator first. Returns the observation.
    fn reset(&mut self, seed: Option<u64>) -> &[f32];
    /// Applies `action` (must be < `action_count()`).
    fn step(&mut self, action: usize) -> Step<'_>;
    /// Current observation.
    fn obs(&self) -> &[f32];
    /// Shape of an observation: `[dim]` for vectors, `[c, h, w]` for image stacks.
    fn obs_shape(&self) -> Vec<usize> {
        vec![self.observation_space().dim()]
    }
}

/// Classic-control environments whose internal f64 state can be read and set directly.
pub trait StateEnv: Env {
    /// The internal f64 state (`env.unwrapped.state` in Gymnasium).
    fn state(&self) -> &[f64];
    /// Sets the internal state (and the observation derived from it).
    fn set_state(&mut self, state: &[f64]);
}

/// Ends episodes after `max_steps` steps with `truncated = true`, as Gymnasium's `TimeLimit`.
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    inner: E,
    max_steps: usize,
    elapsed: usize,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner` with a limit of `max_steps` steps per episode.
    pub fn new(inner: E, max_steps: usize) -> Self {
        TimeLimit {
            inner,
            max_steps,
            elapsed: 0,
        }
    }
    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }
    /// The wrapped environment, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }
    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.elapsed
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn observation_space(&self) -> BoxSpace {
        self.inner.observation_space()
    }
    fn action_count(&self) -> usize {
        self.inner.action_count()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.elapsed = 0;
        self.inner.reset(seed)
    }
    #[inline]
    fn step(&mut self, action: usize) -> Step<'_> {
        self.elapsed += 1;
        let limit_hit = self.elapsed >= self.max_steps;
        let mut s = self.inner.step(action);
        s.truncated |= limit_hit;
        s
    }
    fn obs(&self) -> &[f32] {
        self.inner.obs()
    }
    fn obs_shape(&self) -> Vec<usize> {
        self.inner.obs_shape()
    }
}

/// The environments maces knows by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EnvId {
    /// CartPole with a 200-step limit.
    #[serde(rename = "CartPole-v0")]
    CartPoleV0,
    /// CartPole with a 500-step limit.
    #[serde(rename = "CartPole-v1")]
    CartPoleV1,
    /// Acrobot with a 500-step limit.
    #[serde(rename = "Acrobot-v1")]
    AcrobotV1,
    /// MountainCar with a 200-step limit.
    #[serde(rename = "MountainCar-v0")]
    MountainCarV0,
    /// The Find the Goal room seen as a stack of four 84×84 frames; 100 actions.
    #[serde(rename = "FindTheGoal")]
    FindTheGoal,
}

impl EnvId {
    /// All names accepted in configs.
    pub const NAMES: &'static str =
        "CartPole-v0, CartPole-v1, Acrobot-v1, MountainCar-v0, FindTheGoal";

    /// Gymnasium's default episode limit for this id.
    pub fn default_max_steps(self) -> usize {
        match self {
            EnvId::CartPoleV0 | EnvId::MountainCarV0 => 200,
            EnvId::FindTheGoal => 100,
            EnvId::CartPoleV1 | EnvId::AcrobotV1 => 500,
        }
    }

    /// Builds the environment wrapped in its time limit, with a seeded generator.
    pub fn make(self, max_steps: Option<usize>, seed: u64) -> Box<dyn Env> {
        let limit = max_steps.unwrap_or(self.default_max_steps());
        match self {
            EnvId::CartPoleV0 | EnvId::CartPoleV1 => {
                Box::new(TimeLimit::new(CartPole::new(seed), limit))
            }
            EnvId::AcrobotV1 => Box::new(TimeLimit::new(Acrobot::new(seed), limit)),
            EnvId::MountainCarV0 => Box::new(TimeLimit::new(MountainCar::new(seed), limit)),
            EnvId::FindTheGoal => {
                // The room ends its own episodes at the limit, with Marlo's −0.1 penalty.
                let cfg = FindTheGoalConfig {
                    max_steps: limit,
                    ..FindTheGoalConfig::default()
                };
                Box::new(FrameStack::new(FindTheGoal::new(seed, cfg), 4))
            }
        }
    }
}

/// Copies an f64 state into an f32 observation (round to nearest, as numpy's cast).
#[inline]
pub(crate) fn cast_obs(state: &[f64], obs: &mut [f32]) {
    for (o, s) in obs.iter_mut().zip(state) {
        *o = *s as f32;
    }
}

/// A fresh generator for an env, from an optional reset seed.
pub(crate) fn reseed(rng: &mut Rng, seed: Option<u64>) {
    if let Some(s) = seed {
        *rng = Rng::new(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limit_truncates_at_limit() {
        let mut env = TimeLimit::new(MountainCar::new(0), 5);
        env.reset(Some(1));
        for i in 1..=5 {
            let s = env.step(1);
            assert_eq!(s.truncated, i == 5, "step {i}");
        }
        env.reset(None);
        assert!(!env.step(1).truncated);
    }

    #[test]
    fn make_gives_default_limits() {
        let mut e = EnvId::CartPoleV0.make(None, 3);
        e.reset(Some(3));
        let mut n = 0;
        loop {
            n += 1;
            // A balancing policy: push toward the pole's lean.
            let o = e.obs().to_vec();
            let a = usize::from(o[2] + 0.5 * o[3] > 0.0);
            let s = e.step(a);
            if s.done() {
                assert!(s.truncated && !s.terminated);
                break;
            }
        }
        assert_eq!(n, 200);
    }
}
