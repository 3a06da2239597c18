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
mod find_the_goal;
mod mountaincar;
mod np_random;
mod toytext;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use continuous::{MountainCarContinuous, Pendulum, angle_normalize};
pub use discrete_actions::{DiscreteActions, DiscretizeActionsError};
pub use find_the_goal::{FindTheGoal, FindTheGoalConfig, FrameStack, Layout};
/// Constants of the Find the Goal room.
pub mod find_the_goal_consts {
    pub use super::find_the_goal::{ACTIONS, CEILING, FLOOR, GOAL, ROOM, SIDE};
}
pub use mountaincar::MountainCar;
pub use np_random::{GymnasiumSeeding, NpRandom, gymnasium_initial_state};
pub use toytext::{FROZEN_LAKE_4X4, FROZEN_LAKE_8X8, Outcome, ToyText, ToyTextError};

use crate::rng::Rng;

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
    /// Pendulum swing-up (continuous torque) with a 200-step limit.
    #[serde(rename = "Pendulum-v1")]
    PendulumV1,
    /// MountainCar with a continuous force and a sparse goal reward; 999-step limit.
    #[serde(rename = "MountainCarContinuous-v0")]
    MountainCarContinuousV0,
    /// The Find the Goal room seen as a stack of four 84×84 frames; 1000 actions (the
    /// original mission's command quota).
    #[serde(rename = "FindTheGoal")]
    FindTheGoal,
    /// FrozenLake 4×4 (or the map given), slippery unless told otherwise; 100 steps.
    #[serde(rename = "FrozenLake-v1")]
    FrozenLakeV1,
    /// FrozenLake 8×8, slippery unless told otherwise; 200 steps.
    #[serde(rename = "FrozenLake8x8-v1")]
    FrozenLake8x8V1,
    /// Taxi (500 states, 6 actions); 200 steps.
    #[serde(rename = "Taxi-v4")]
    TaxiV4,
    /// CliffWalking (4×12); no time limit.
    #[serde(rename = "CliffWalking-v1")]
    CliffWalkingV1,
    /// CliffWalking with slippery moves (intended or perpendicular, 1/3 each); no time limit.
    #[serde(rename = "CliffWalkingSlippery-v1")]
    CliffWalkingSlipperyV1,
    /// An environment the program supplies (`Runner::env_factory`); not buildable by id.
    #[serde(rename = "custom")]
    Custom,
}

/// Options of the environments that take them (FrozenLake's slipperiness and map).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EnvOptions {
    /// FrozenLake: slippery ice (Gymnasium's default, true).
    pub is_slippery: Option<bool>,
    /// FrozenLake: the map as rows of `S`, `F`, `H`, `G` (default: the id's standard map).
    pub map: Option<Vec<String>>,
    /// Classic control: draw initial states as Gymnasium does (NumPy's generator seeded
    /// with the reset seed) instead of from maces's generator.
    pub gymnasium_seeding: bool,
    /// Find the Goal: the room's layout.
    pub layout: Layout,
}

impl EnvId {
    /// All names accepted in configs.
    pub const NAMES: &'static str = "CartPole-v0, CartPole-v1, Acrobot-v1, MountainCar-v0, Pendulum-v1, \
         MountainCarContinuous-v0, FindTheGoal, \
         FrozenLake-v1, FrozenLake8x8-v1, Taxi-v4, CliffWalking-v1, CliffWalkingSlippery-v1, custom";

    /// True for FrozenLake, which takes `is_slippery` and `map`.
    pub fn is_frozen_lake(self) -> bool {
        matches!(self, EnvId::FrozenLakeV1 | EnvId::FrozenLake8x8V1)
    }

    /// Builds a toy-text environment of this id with `opts`.
    fn toy_text(self, opts: &EnvOptions, seed: u64) -> Result<ToyText, ToyTextError> {
        let slippery = opts.is_slippery.unwrap_or(true);
        match (self, &opts.map) {
            (EnvId::FrozenLakeV1 | EnvId::FrozenLake8x8V1, Some(m)) => {
                ToyText::frozen_lake(m, slippery, seed)
            }
            (EnvId::FrozenLake8x8V1, None) => {
                ToyText::frozen_lake(&FROZEN_LAKE_8X8, slippery, seed)
            }
            (EnvId::TaxiV4, _) => Ok(ToyText::taxi(seed)),
            (EnvId::CliffWalkingV1, _) => Ok(ToyText::cliff_walking(seed)),
            (EnvId::CliffWalkingSlipperyV1, _) => Ok(ToyText::cliff_walking_slippery(seed)),
            _ => ToyText::frozen_lake(&FROZEN_LAKE_4X4, slippery, seed),
        }
    }

    /// Checks `opts` for this id: FrozenLake's map must be a valid map.
    pub fn check_options(self, opts: &EnvOptions) -> Result<(), ToyTextError> {
        if self.is_frozen_lake() {
            self.toy_text(opts, 0)?;
        }
        Ok(())
    }

    /// Gymnasium's default episode limit for this id (`None` for `custom`: the program's
    /// environment ends its own episodes).
    pub fn default_max_steps(self) -> Option<usize> {
        match self {
            EnvId::CartPoleV0 | EnvId::MountainCarV0 | EnvId::PendulumV1 => Some(200),
            EnvId::MountainCarContinuousV0 => Some(999),
            EnvId::FrozenLakeV1 => Some(100),
            EnvId::FindTheGoal => Some(1000),
            EnvId::CartPoleV1 | EnvId::AcrobotV1 => Some(500),
            EnvId::FrozenLake8x8V1 | EnvId::TaxiV4 => Some(200),
            EnvId::CliffWalkingV1 | EnvId::CliffWalkingSlipperyV1 | EnvId::Custom => None,
        }
    }

    /// The observation space of this id's environment, without building one (`None` for
    /// `custom`).
    pub fn observation_space(self) -> Option<Space> {
        Some(match self {
            EnvId::CartPoleV0 | EnvId::CartPoleV1 => CartPole::new(0).observation_space(),
            EnvId::AcrobotV1 => Acrobot::new(0).observation_space(),
            EnvId::MountainCarV0 => MountainCar::new(0).observation_space(),
            EnvId::PendulumV1 => Pendulum::new(0).observation_space(),
            EnvId::MountainCarContinuousV0 => MountainCarContinuous::new(0).observation_space(),
            EnvId::FindTheGoal => FrameStack::<FindTheGoal>::space_of(
                find_the_goal_consts::SIDE,
                find_the_goal_consts::SIDE,
                4,
            ),
            EnvId::FrozenLakeV1 => Space::Discrete(16),
            EnvId::FrozenLake8x8V1 => Space::Discrete(64),
            EnvId::TaxiV4 => Space::Discrete(500),
            EnvId::CliffWalkingV1 | EnvId::CliffWalkingSlipperyV1 => Space::Discrete(48),
            EnvId::Custom => return None,
        })
    }

    /// The observation space of this id's environment with `opts` (a custom FrozenLake map
    /// has its own number of states).
    pub fn observation_space_with(self, opts: &EnvOptions) -> Option<Space> {
        match (self.is_frozen_lake(), &opts.map) {
            (true, Some(m)) => Some(Space::Discrete(m.iter().map(|r| r.len()).sum())),
            _ => self.observation_space(),
        }
    }

    /// The action space of this id's environment (`None` for `custom`).
    pub fn action_space(self) -> Option<Space> {
        Some(Space::Discrete(match self {
            EnvId::PendulumV1 => return Some(Pendulum::new(0).action_space()),
            EnvId::MountainCarContinuousV0 => {
                return Some(MountainCarContinuous::new(0).action_space());
            }
            EnvId::CartPoleV0 | EnvId::CartPoleV1 => 2,
            EnvId::AcrobotV1 | EnvId::MountainCarV0 => 3,
            EnvId::FindTheGoal => find_the_goal_consts::ACTIONS,
            EnvId::FrozenLakeV1
            | EnvId::FrozenLake8x8V1
            | EnvId::CliffWalkingV1
            | EnvId::CliffWalkingSlipperyV1 => 4,
            EnvId::TaxiV4 => 6,
            EnvId::Custom => return None,
        }))
    }

    /// Builds the environment wrapped in its time limit, with a seeded generator (`None`
    /// for `custom`, which only the program can build).
    pub fn make(self, max_steps: Option<usize>, seed: u64) -> Option<Box<dyn Env>> {
        self.make_with(&EnvOptions::default(), max_steps, seed)
            .ok()
            .flatten()
    }

    /// [`EnvId::make`] with options; an invalid FrozenLake map is an error.
    pub fn make_with(
        self,
        opts: &EnvOptions,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<Option<Box<dyn Env>>, ToyTextError> {
        let limit = max_steps.or(self.default_max_steps());
        if matches!(
            self,
            EnvId::FrozenLakeV1
                | EnvId::FrozenLake8x8V1
                | EnvId::TaxiV4
                | EnvId::CliffWalkingV1
                | EnvId::CliffWalkingSlipperyV1
        ) {
            let env = self.toy_text(opts, seed)?;
            return Ok(Some(match limit {
                Some(l) => Box::new(TimeLimit::new(env, l)),
                None => Box::new(env),
            }));
        }
        let Some(limit) = limit else {
            return Ok(None);
        };
        if opts.gymnasium_seeding {
            return Ok(self.make_gymnasium_seeded(limit, seed));
        }
        Ok(Some(match self {
            EnvId::CartPoleV0 | EnvId::CartPoleV1 => {
                Box::new(TimeLimit::new(CartPole::new(seed), limit))
            }
            EnvId::AcrobotV1 => Box::new(TimeLimit::new(Acrobot::new(seed), limit)),
            EnvId::MountainCarV0 => Box::new(TimeLimit::new(MountainCar::new(seed), limit)),
            EnvId::PendulumV1 => Box::new(TimeLimit::new(Pendulum::new(seed), limit)),
            EnvId::MountainCarContinuousV0 => {
                Box::new(TimeLimit::new(MountainCarContinuous::new(seed), limit))
            }
            EnvId::FindTheGoal => {
                // The room ends its own episodes at the limit, with Marlo's −0.1 penalty.
                let cfg = FindTheGoalConfig {
                    max_steps: limit,
                    layout: opts.layout,
                    ..FindTheGoalConfig::default()
                };
                Box::new(FrameStack::new(FindTheGoal::new(seed, cfg), 4))
            }
            _ => return Ok(None),
        }))
    }
}

impl EnvId {
    /// A classic-control env of this id with Gymnasium's reset seeding, in its time limit.
    fn make_gymnasium_seeded(self, limit: usize, seed: u64) -> Option<Box<dyn Env>> {
        fn wrap<E: StateEnv + 'static>(
            e: E,
            id: EnvId,
            limit: usize,
            seed: u64,
        ) -> Option<Box<dyn Env>> {
            let g = GymnasiumSeeding::new(e, id, seed)?;
            Some(Box::new(TimeLimit::new(g, limit)))
        }
        match self {
            EnvId::CartPoleV0 | EnvId::CartPoleV1 => wrap(CartPole::new(seed), self, limit, seed),
            EnvId::AcrobotV1 => wrap(Acrobot::new(seed), self, limit, seed),
            EnvId::MountainCarV0 => wrap(MountainCar::new(seed), self, limit, seed),
            EnvId::PendulumV1 => wrap(Pendulum::new(seed), self, limit, seed),
            EnvId::MountainCarContinuousV0 => {
                wrap(MountainCarContinuous::new(seed), self, limit, seed)
            }
            _ => None,
        }
    }

    /// True for the classic-control ids (whose resets can follow Gymnasium's seeding).
    pub fn is_classic_control(self) -> bool {
        gymnasium_initial_state(self, &mut NpRandom::new(0)).is_some()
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
