//! What the registry knows of one environment ([`EnvSpec`]: id, Gymnasium's id, spaces,
//! options, episode limit, builders, NumPy's initial-state draw) and the handle configs
//! name it by ([`EnvId`]).
//!
//! Invariant: two ids are equal when they name the same spec id, so an id read back from a
//! manifest equals the constant the code names.

use super::np_random::{GymnasiumSeeding, NpRandom};
use super::options::{EnvError, EnvOption, EnvOptions};
use super::{Env, Space, StateEnv, TimeLimit};

/// Builds an environment with its options, in its episode limit (`None`: no limit), seeded.
pub type MakeFn = fn(&EnvOptions, Option<usize>, u64) -> Result<Box<dyn Env>, EnvError>;

/// An environment as Python's Gymnasium wrapper drives it: no time limit, and what the
/// wrapper reads besides observations at hand.
pub enum Unwrapped {
    /// Classic control: the f64 state can be read and set.
    State(Box<dyn StateEnv>),
    /// An image env (Find the Goal): its newest frame can be drawn.
    Frames(Box<dyn Framed>),
    /// Any other environment.
    Plain(Box<dyn Env>),
}

impl Unwrapped {
    /// The environment, whatever else it exposes.
    pub fn env(&self) -> &dyn Env {
        match self {
            Unwrapped::State(e) => e.as_ref(),
            Unwrapped::Frames(e) => e.as_ref(),
            Unwrapped::Plain(e) => e.as_ref(),
        }
    }
    /// The environment, mutably.
    pub fn env_mut(&mut self) -> &mut dyn Env {
        match self {
            Unwrapped::State(e) => e.as_mut(),
            Unwrapped::Frames(e) => e.as_mut(),
            Unwrapped::Plain(e) => e.as_mut(),
        }
    }
}

/// An environment seen as square grey frames, whose newest frame can be drawn.
pub trait Framed: Env {
    /// The newest frame, `side × side` values in [0, 1], row-major.
    fn frame(&self) -> &[f32];
    /// The frame's side in pixels.
    fn side(&self) -> usize;
}

/// One environment, as the registry lists it.
#[derive(Debug)]
pub struct EnvSpec {
    /// The `env.id` configs name it by.
    pub id: &'static str,
    /// Gymnasium's id (and version) of the same environment; `None` where Gymnasium has none.
    pub gymnasium: Option<&'static str>,
    /// Episode step limit when `env.max_episode_steps` is absent (`None`: none).
    pub max_steps: Option<usize>,
    /// The env cuts its own episodes at the limit `make` is given (no `TimeLimit` around it,
    /// none added by Python).
    pub own_limit: bool,
    /// The `[env]` options it takes besides the common ones.
    pub options: &'static [EnvOption],
    /// Its observation space under the options.
    pub observation_space: fn(&EnvOptions) -> Space,
    /// Its action space.
    pub action_space: fn() -> Space,
    /// Its builder.
    pub make: MakeFn,
    /// Its builder for Python (`None`: `make` with no limit, seen as a plain env).
    pub unwrapped: Option<fn(u64) -> Unwrapped>,
    /// The initial state Gymnasium's `reset` draws from NumPy's generator (classic control:
    /// its resets can follow Gymnasium's seeding); `None` for the others.
    pub initial_state: Option<fn(&mut NpRandom) -> Vec<f64>>,
}

impl EnvSpec {
    /// True when the env takes option `o`.
    pub fn takes(&self, o: EnvOption) -> bool {
        self.options.contains(&o)
    }
}

/// `env` in a time limit of `limit` steps (`None`: as it is).
pub fn limited<E: Env + 'static>(env: E, limit: Option<usize>) -> Box<dyn Env> {
    match limit {
        Some(l) => Box::new(TimeLimit::new(env, l)),
        None => Box::new(env),
    }
}

/// A classic-control env in its time limit, its resets drawn as Gymnasium's when the
/// options ask and `spec` has Gymnasium's draw.
pub fn classic<E: StateEnv + 'static>(
    env: E,
    spec: &EnvSpec,
    opts: &EnvOptions,
    limit: Option<usize>,
    seed: u64,
) -> Box<dyn Env> {
    match (opts.gymnasium_seeding, spec.initial_state) {
        (true, Some(draw)) => limited(GymnasiumSeeding::with_draw(env, draw, seed), limit),
        _ => limited(env, limit),
    }
}

/// The environment of a variant: one the registry lists, or the program's own
/// (`env.id = "custom"`, built by `Runner::env_factory`).
///
/// ```
/// use maces::env::{EnvId, Space, registry};
/// let id = registry::find("CartPole-v0").expect("built in");
/// assert_eq!(id, EnvId::CartPoleV0);
/// assert_eq!(id.default_max_steps(), Some(200));
/// assert_eq!(id.action_space(), Some(Space::Discrete(2)));
/// let mut env = id.make(None, 1).expect("buildable by id");
/// assert_eq!(env.reset(Some(1)).len(), 4);
/// assert_eq!(EnvId::Custom.make(None, 1).is_none(), true);
/// ```
#[derive(Clone, Copy)]
pub enum EnvId {
    /// An environment the registry lists.
    Spec(&'static EnvSpec),
    /// An environment the program supplies (`Runner::env_factory`); not buildable by id.
    Custom,
}

impl EnvId {
    /// The name configs use (`"CartPole-v0"`, `"custom"`).
    pub fn name(self) -> &'static str {
        match self {
            EnvId::Spec(s) => s.id,
            EnvId::Custom => "custom",
        }
    }

    /// The registry's spec (`None` for `custom`).
    pub fn spec(self) -> Option<&'static EnvSpec> {
        match self {
            EnvId::Spec(s) => Some(s),
            EnvId::Custom => None,
        }
    }

    /// True when the env takes option `o`.
    pub fn takes(self, o: EnvOption) -> bool {
        self.spec().is_some_and(|s| s.takes(o))
    }

    /// True for FrozenLake, which takes `is_slippery` and `map`.
    pub fn is_frozen_lake(self) -> bool {
        self.takes(EnvOption::Map)
    }

    /// True for the classic-control ids (whose resets can follow Gymnasium's seeding).
    pub fn is_classic_control(self) -> bool {
        self.spec().is_some_and(|s| s.initial_state.is_some())
    }

    /// Checks `opts` for this id (e.g. FrozenLake's map must be a valid map) by building
    /// one env with them.
    pub fn check_options(self, opts: &EnvOptions) -> Result<(), EnvError> {
        match self.spec() {
            Some(s) => (s.make)(opts, s.max_steps, 0).map(drop),
            None => Ok(()),
        }
    }

    /// Gymnasium's default episode limit for this id (`None` for `custom`: the program's
    /// environment ends its own episodes).
    pub fn default_max_steps(self) -> Option<usize> {
        self.spec().and_then(|s| s.max_steps)
    }

    /// The observation space of this id's environment, without building one (`None` for
    /// `custom`).
    pub fn observation_space(self) -> Option<Space> {
        self.observation_space_with(&EnvOptions::default())
    }

    /// The observation space of this id's environment with `opts` (a custom FrozenLake map
    /// has its own number of states).
    pub fn observation_space_with(self, opts: &EnvOptions) -> Option<Space> {
        self.spec().map(|s| (s.observation_space)(opts))
    }

    /// The action space of this id's environment (`None` for `custom`).
    pub fn action_space(self) -> Option<Space> {
        self.spec().map(|s| (s.action_space)())
    }

    /// Builds the environment wrapped in its time limit, with a seeded generator (`None`
    /// for `custom`, which only the program can build).
    pub fn make(self, max_steps: Option<usize>, seed: u64) -> Option<Box<dyn Env>> {
        self.make_with(&EnvOptions::default(), max_steps, seed)
            .ok()
            .flatten()
    }

    /// [`EnvId::make`] with options; options the env refuses (an invalid FrozenLake map)
    /// are an error.
    pub fn make_with(
        self,
        opts: &EnvOptions,
        max_steps: Option<usize>,
        seed: u64,
    ) -> Result<Option<Box<dyn Env>>, EnvError> {
        match self.spec() {
            Some(s) => (s.make)(opts, max_steps.or(s.max_steps), seed).map(Some),
            None => Ok(None),
        }
    }

    /// The environment as Gymnasium's `make(id).unwrapped` is: no time limit, classic
    /// control resets and toy-text draws with Gymnasium's seeding (`None` for `custom`).
    pub fn unwrapped(self, seed: u64) -> Option<Result<Unwrapped, EnvError>> {
        let s = self.spec()?;
        Some(match (s.unwrapped, s.initial_state) {
            (Some(build), draw) => Ok(match (build(seed), draw) {
                (Unwrapped::State(e), Some(d)) => {
                    Unwrapped::State(Box::new(GymnasiumSeeding::with_draw(e, d, seed)))
                }
                (u, _) => u,
            }),
            (None, _) => {
                // Gymnasium's env draws as Gymnasium does (the toy-text worlds' NumPy stream).
                let opts = EnvOptions {
                    gymnasium_seeding: true,
                    ..EnvOptions::default()
                };
                (s.make)(&opts, None, seed).map(Unwrapped::Plain)
            }
        })
    }
}

impl PartialEq for EnvId {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for EnvId {}

impl std::hash::Hash for EnvId {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.name().hash(h)
    }
}

impl std::fmt::Debug for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::fmt::Display for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for EnvId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// The internal state Gymnasium 1.4's `reset` draws for a classic-control `id` from its
/// `np_random` (`None` for the others).
pub fn gymnasium_initial_state(id: EnvId, rng: &mut NpRandom) -> Option<Vec<f64>> {
    id.spec()
        .and_then(|s| s.initial_state)
        .map(|draw| draw(rng))
}

impl<E: StateEnv> GymnasiumSeeding<E> {
    /// Wraps `inner`, a classic-control env of kind `id`; resets before any seed draw from
    /// `NpRandom::new(seed)`. `None` when `id` is not classic control.
    pub fn new(inner: E, id: EnvId, seed: u64) -> Option<Self> {
        let draw = id.spec()?.initial_state?;
        Some(Self::with_draw(inner, draw, seed))
    }
}
