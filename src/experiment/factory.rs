//! The factories a run builds its agents with: environments from a variant and a seed,
//! learners from a variant's settings and the agent's spaces and seeds.
//!
//! Invariant: a factory builds from (variant, seeds) only, so a trial's agents are the same
//! whichever thread builds them.

use super::config::Variant;
use super::error::RunError;
use crate::agent::settings::{BoxError, BuildContext, BuildError};
use crate::agent::{AgentSeeds, Learner};
use crate::discretize::AggregatedStates;
use crate::env::game::Game;
use crate::env::{DiscreteActions, Env, Space};
use std::sync::Arc;

/// Builds the Markov game of a variant's trial from its first agent's environment seed.
pub type GameFactory = Arc<dyn Fn(&Variant, u64) -> Result<Box<dyn Game>, RunError> + Send + Sync>;

/// The games maces builds itself; a PettingZoo one is built through Python.
pub fn builtin_games() -> GameFactory {
    Arc::new(|v: &Variant, seed: u64| {
        let unfit = |message: String| RunError::Unfit {
            variant: v.name.clone(),
            message,
        };
        let Some(id) = &v.env.game else {
            return Err(unfit("env.id names no Markov game".into()));
        };
        id.make(v.env.max_episode_steps, seed).ok_or_else(|| {
            unfit(format!(
                "env.id = \"{}\" is built through Python: run it with maces.run() from the \
                 maces Python package",
                id.name()
            ))
        })
    })
}

/// Builds the environment of a variant's agent from its environment seed.
pub type EnvFactory = Arc<dyn Fn(&Variant, u64) -> Result<Box<dyn Env>, RunError> + Send + Sync>;

/// What a learner factory is told about the agent to build.
pub struct LearnerContext<'a> {
    /// The variant (its `agent` section holds the learner's settings).
    pub variant: &'a Variant,
    /// Observation space of the agent's environment.
    pub observation: &'a Space,
    /// Action space of the agent's environment.
    pub actions: &'a Space,
    /// The agent's seeds.
    pub seeds: AgentSeeds,
    /// Agent index within the trial.
    pub agent: usize,
    /// The run's environments, for learners that step more than the trial's one (A2C).
    pub(crate) envs: &'a EnvFactory,
}

impl LearnerContext<'_> {
    /// One more environment of the variant, seeded with `seed` (A2C's extra ones).
    pub(crate) fn make_env(&self, seed: u64) -> Result<Box<dyn Env>, RunError> {
        (self.envs)(self.variant, seed)
    }
}

/// Builds a learner for one agent.
pub type LearnerFactory =
    Arc<dyn Fn(&LearnerContext<'_>) -> Result<Box<dyn Learner>, RunError> + Send + Sync>;

/// The built-in environments, by `env.id`, in their time limits.
pub fn builtin_envs() -> EnvFactory {
    Arc::new(|v: &Variant, seed: u64| {
        if let Some(g) = &v.env.game {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: format!(
                    "the agents of {} play one game together: a learner cannot step a copy \
                     of its own (set agent.n_envs = 1)",
                    g.name()
                ),
            });
        }
        if let Some(g) = &v.env.gymnasium {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: format!(
                    "env.id = \"gymnasium:{g}\" is built through Python: run it with maces.run() \
                     from the maces Python package"
                ),
            });
        }
        let made = v
            .env
            .id
            .make_with(&v.env.options(), v.env.max_episode_steps, seed);
        match made {
            Ok(Some(env)) => with_action_bins(v, env),
            Ok(None) => Err(RunError::NoEnvFactory(v.name.clone())),
            Err(e) => Err(RunError::Unfit {
                variant: v.name.clone(),
                message: e.to_string(),
            }),
        }
    })
}

/// `env` with its continuous actions offered as `env.action_bins` values per dimension
/// and its observations aggregated into `env.state_bins` cells.
pub(crate) fn with_action_bins(v: &Variant, env: Box<dyn Env>) -> Result<Box<dyn Env>, RunError> {
    let unfit = |message: String| RunError::Unfit {
        variant: v.name.clone(),
        message,
    };
    let env = match v.env.action_bins {
        None => env,
        Some(k) => DiscreteActions::new(env, k)
            .map(|d| Box::new(d) as Box<dyn Env>)
            .map_err(|e| unfit(e.to_string()))?,
    };
    match (&v.env.state_bins, &v.env.state_bounds) {
        (Some(bins), Some(bounds)) => AggregatedStates::new(env, bounds, bins)
            .map(|d| Box::new(d) as Box<dyn Env>)
            .map_err(|e| unfit(e.to_string())),
        _ => Ok(env),
    }
}

/// The learners of each variant's `agent` section, built by the family that parsed it
/// (see [`crate::agent::registry`]).
pub fn builtin_learners() -> LearnerFactory {
    Arc::new(|c: &LearnerContext<'_>| {
        let make_env = |seed: u64| c.make_env(seed).map_err(|e| Box::new(e) as BoxError);
        let ctx = BuildContext {
            observation: c.observation,
            actions: c.actions,
            seeds: c.seeds,
            agent: c.agent,
            make_env: &make_env,
        };
        c.variant.agent.settings().build(&ctx).map_err(|e| match e {
            BuildError::Env(e) => match e.downcast::<RunError>() {
                Ok(run) => *run,
                Err(other) => RunError::Learner {
                    variant: c.variant.name.clone(),
                    source: other,
                },
            },
            BuildError::Unfit(source) => RunError::Learner {
                variant: c.variant.name.clone(),
                source,
            },
        })
    })
}
