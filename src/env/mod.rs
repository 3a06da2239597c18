//! Environments with Gymnasium semantics: `reset(seed)`, `step(action)` giving
//! (obs, reward, terminated, truncated), observation and action spaces.
//!
//! Invariant: the classic-control dynamics are computed in f64 with Gymnasium's exact
//! operation order, so trajectories match Gymnasium 1.x bit for bit (checked against
//! the Gymnasium fixtures in `tests/fixtures`). Observations are the f64 state cast to f32, as in Gymnasium.

mod acrobot;
mod cartpole;
mod continuous;
mod discrete_actions;
mod draw;
mod find_the_goal;
pub mod game;
mod mountaincar;
mod np_random;
mod options;
pub mod registry;
mod spec;
mod toytext;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use continuous::{MountainCarContinuous, Pendulum, angle_normalize};
pub use discrete_actions::{DiscreteActions, DiscretizeActionsError};
pub use find_the_goal::{FindTheGoal, FindTheGoalConfig, FrameStack};
/// Constants of the Find the Goal room.
pub mod find_the_goal_consts {
    pub use super::find_the_goal::{ACTIONS, CEILING, FLOOR, GOAL, ROOM, SIDE};
}
pub use mountaincar::MountainCar;
pub use np_random::{GymnasiumSeeding, NpGenerator, NpRandom};
pub use options::{EnvError, EnvOption, EnvOptions, Layout};
pub use spec::{
    EnvId, EnvSpec, Framed, MakeFn, Unwrapped, classic, gymnasium_initial_state, limited,
};
pub use toytext::{FROZEN_LAKE_4X4, FROZEN_LAKE_8X8, Outcome, ToyText, ToyTextError};

use crate::rng::Rng;
use crate::state::StateError;

/// An observation or action space, as Gymnasium's `Discrete` and `Box`.
///
/// Observations are always f32 slices: a `Discrete(n)` observation is one value, its index
/// (`[3.0]` for state 3); wrap the env in [`OneHot`] where a network needs a one-hot
/// vector. A `Box` observation is its values in row-major order of `shape`.
#[derive(Debug, Clone, PartialEq)]
pub enum Space {
    /// The integers `0..n`.
    Discrete(usize),
    /// Real vectors or tensors with per-element bounds (float32, as Gymnasium).
    Box {
        /// Lower bounds, one per element.
        low: Vec<f32>,
        /// Upper bounds, one per element.
        high: Vec<f32>,
        /// Shape: `[dim]` for vectors, `[c, h, w]` for image stacks.
        shape: Vec<usize>,
    },
}

impl Space {
    /// A vector box with these bounds (shape `[low.len()]`).
    pub fn vector(low: Vec<f32>, high: Vec<f32>) -> Self {
        let shape = vec![low.len()];
        Space::Box { low, high, shape }
    }
    /// The length of a one-dimensional `Box` (a vector space), `None` for anything else.
    pub fn vector_dim(&self) -> Option<usize> {
        match self {
            Space::Box { shape, .. } if shape.len() == 1 => Some(shape[0]),
            _ => None,
        }
    }
    /// The number of values, `n`, of a discrete space.
    pub fn n(&self) -> Option<usize> {
        match self {
            Space::Discrete(n) => Some(*n),
            Space::Box { .. } => None,
        }
    }
    /// Length of the f32 slice that carries one element: 1 for `Discrete`, the product of
    /// the shape for `Box`.
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Discrete(_) => 1,
            Space::Box { shape, .. } => shape.iter().product(),
        }
    }
    /// The shape: `[1]` for `Discrete`, the box's shape otherwise.
    pub fn shape(&self) -> Vec<usize> {
        match self {
            Space::Discrete(_) => vec![1],
            Space::Box { shape, .. } => shape.clone(),
        }
    }
    /// Per-element (low, high) bounds: `[(0, n − 1)]` for `Discrete`.
    pub fn bounds(&self) -> Vec<(f32, f32)> {
        match self {
            Space::Discrete(n) => vec![(0.0, n.saturating_sub(1) as f32)],
            Space::Box { low, high, .. } => low.iter().copied().zip(high.iter().copied()).collect(),
        }
    }
}

/// An action: an index into a `Discrete` action space, or a vector of a `Box` one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action<'a> {
    /// Index `0..n`.
    Discrete(usize),
    /// Continuous values, one per element of the action box.
    Continuous(&'a [f32]),
}

impl Action<'_> {
    /// The index of a discrete action.
    ///
    /// Panics on a continuous action: an env with a `Discrete` action space was given a
    /// vector (a programming error, as Gymnasium's assertion).
    #[inline]
    pub fn index(self) -> usize {
        match self {
            Action::Discrete(a) => a,
            Action::Continuous(v) => {
                panic!("a discrete-action environment was given a continuous action {v:?}")
            }
        }
    }
}

impl From<usize> for Action<'static> {
    fn from(a: usize) -> Self {
        Action::Discrete(a)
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

/// An environment with Gymnasium semantics.
///
/// ```
/// use maces::env::{Action, CartPole, Env, Space};
/// let mut env = CartPole::new(7);
/// assert_eq!(env.action_space(), Space::Discrete(2));
/// let obs = env.reset(Some(7)).to_vec();
/// let step = env.step(Action::Discrete(1));
/// assert_eq!(step.obs.len(), obs.len());
/// assert_eq!(step.reward, 1.0);
/// ```
pub trait Env: Send {
    /// The observation space.
    fn observation_space(&self) -> Space;
    /// The action space.
    fn action_space(&self) -> Space;
    /// Starts an episode; `Some(seed)` reseeds the env's generator first. Returns the observation.
    fn reset(&mut self, seed: Option<u64>) -> &[f32];
    /// Applies `action`, which must lie in the action space.
    fn step(&mut self, action: Action<'_>) -> Step<'_>;
    /// Current observation.
    fn obs(&self) -> &[f32];
    /// The environment's mutable state (generators, position, step counters), for a
    /// mid-trial checkpoint; environments that keep none they can save say so.
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        Err(StateError::Unsupported("this environment".into()))
    }
    /// Restores [`Env::save_state`]'s bytes into an env built with the same config.
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), StateError> {
        Err(StateError::Unsupported("this environment".into()))
    }
    /// A picture of the current state, as Gymnasium's `rgb_array` renderer draws it
    /// (`None` where the environment has none).
    fn picture(&self) -> Option<crate::image::Image> {
        None
    }
    /// What Gymnasium's `info` dict holds after the last reset or step (empty where the
    /// environment gives none).
    fn info(&self) -> EnvInfo {
        EnvInfo::default()
    }
}

/// `x**2` of a NumPy float64 as Gymnasium computes it: C's `pow(x, 2)`, which differs from
/// `x * x` by one ulp for about 0.08 % of values (measured on 10^6 uniform draws). LLVM
/// rewrites `powf(x, 2.0)` into `x * x`, so the exponent is hidden from it (Acrobot's twelve
/// calls make its step 470 ns instead of 265 on an AMD EPYC Zen 3).
pub(crate) fn numpy_square(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// The entries of Gymnasium's `info` dict that maces's environments give.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EnvInfo {
    /// Toy text: the probability of the transition just taken (1 after a reset).
    pub prob: Option<f64>,
    /// Taxi: 1 for each action that changes the state, as Gymnasium's `action_mask`.
    pub action_mask: Option<Vec<u8>>,
}

/// Turns a `Discrete(n)` observation (its index) into a one-hot vector of length `n`, for
/// networks; other spaces pass through unchanged.
pub struct OneHot<E> {
    inner: E,
    n: usize,
    obs: Vec<f32>,
}

impl<E: Env> OneHot<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        let n = inner.observation_space().n().unwrap_or(0);
        OneHot {
            inner,
            n,
            obs: vec![0.0; n],
        }
    }
    fn encode(&mut self, o: &[f32]) {
        self.obs.fill(0.0);
        if let Some(&i) = o.first() {
            // A discrete observation is its index, exactly representable in f32.
            self.obs[(i as usize).min(self.n - 1)] = 1.0;
        }
    }
}

impl<E: Env> Env for OneHot<E> {
    fn picture(&self) -> Option<crate::image::Image> {
        self.inner.picture()
    }
    crate::state::wrapper_state!("OneHot"; obs);

    fn observation_space(&self) -> Space {
        match self.n {
            0 => self.inner.observation_space(),
            n => Space::vector(vec![0.0; n], vec![1.0; n]),
        }
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        if self.n == 0 {
            return self.inner.reset(seed);
        }
        let o = self.inner.reset(seed).to_vec();
        self.encode(&o);
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        if self.n == 0 {
            return self.inner.step(action);
        }
        let s = self.inner.step(action);
        let (reward, terminated, truncated) = (s.reward, s.terminated, s.truncated);
        let o = s.obs.first().copied();
        self.encode(o.as_slice());
        Step {
            obs: &self.obs,
            reward,
            terminated,
            truncated,
        }
    }
    fn obs(&self) -> &[f32] {
        if self.n == 0 {
            self.inner.obs()
        } else {
            &self.obs
        }
    }
    fn info(&self) -> EnvInfo {
        self.inner.info()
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
    fn picture(&self) -> Option<crate::image::Image> {
        self.inner.picture()
    }
    crate::state::wrapper_state!("TimeLimit"; elapsed);

    fn observation_space(&self) -> Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.elapsed = 0;
        self.inner.reset(seed)
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        self.elapsed += 1;
        let limit_hit = self.elapsed >= self.max_steps;
        let mut s = self.inner.step(action);
        s.truncated |= limit_hit;
        s
    }
    fn obs(&self) -> &[f32] {
        self.inner.obs()
    }
    fn info(&self) -> EnvInfo {
        self.inner.info()
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn observation_space(&self) -> Space {
        (**self).observation_space()
    }
    fn action_space(&self) -> Space {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        (**self).reset(seed)
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        (**self).step(action)
    }
    fn obs(&self) -> &[f32] {
        (**self).obs()
    }
    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        (**self).save_state()
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        (**self).load_state(bytes)
    }
    fn picture(&self) -> Option<crate::image::Image> {
        (**self).picture()
    }
    fn info(&self) -> EnvInfo {
        (**self).info()
    }
}

impl<E: StateEnv + ?Sized> StateEnv for Box<E> {
    fn state(&self) -> &[f64] {
        (**self).state()
    }
    fn set_state(&mut self, state: &[f64]) {
        (**self).set_state(state)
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
            let s = env.step(Action::Discrete(1));
            assert_eq!(s.truncated, i == 5, "step {i}");
        }
        env.reset(None);
        assert!(!env.step(Action::Discrete(1)).truncated);
    }

    #[test]
    fn make_gives_default_limits() {
        let mut e = EnvId::CartPoleV0.make(None, 3).expect("built-in");
        e.reset(Some(3));
        let mut n = 0;
        loop {
            n += 1;
            // A balancing policy: push toward the pole's lean.
            let o = e.obs().to_vec();
            let a = usize::from(o[2] + 0.5 * o[3] > 0.0);
            let s = e.step(Action::Discrete(a));
            if s.done() {
                assert!(s.truncated && !s.terminated);
                break;
            }
        }
        assert_eq!(n, 200);
    }
}
