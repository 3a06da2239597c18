//! Trained agents brought back: a saved agent rebuilt from its file ([`LoadedAgent`]) and
//! played greedily ([`evaluate`]).
//!
//! Invariant: episode k of an evaluation resets its environment with seed `seed + k`, and
//! the ε draws come from a generator seeded with `seed`, so anyone can replay it.

use super::agent_file::{AgentFile, AgentFileError, space_text};
use super::config::Variant;
use super::error::error_chain;
use super::factory::{LearnerContext, builtin_envs, builtin_learners};
use crate::agent::Learner;
use crate::env::{Action, Env, EnvId, EnvOption, Space};
use crate::rng::Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Why a saved agent cannot be loaded or evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The file is not a readable agent file.
    #[error(transparent)]
    File(#[from] AgentFileError),
    /// The agent does not fit the environment, or its learner cannot be rebuilt.
    #[error("{}: {what}", path.display())]
    Unfit {
        /// The file.
        path: PathBuf,
        /// What does not fit.
        what: String,
    },
    /// Bad evaluation options.
    #[error("{0}")]
    Options(String),
}

/// A trained agent rebuilt from its file, with the environment it plays in.
pub struct LoadedAgent {
    /// The variant it was trained in (its env replaced when another was asked for).
    pub variant: Variant,
    /// The learner, with the file's parameters.
    pub learner: Box<dyn Learner>,
    /// The environment's observation space.
    pub observation: Space,
    /// The action space as the learner sees it.
    pub actions: Space,
    /// The environment (seed 0 until an episode resets it).
    pub env: Box<dyn Env>,
}

/// The variant with its environment replaced by `id` at the id's own limit, keeping only the
/// options the new id takes.
fn with_env(mut v: Variant, id: EnvId) -> Variant {
    if v.env.id == id {
        return v;
    }
    v.env.id = id;
    v.env.gymnasium = None;
    v.env.game = None;
    v.env.max_episode_steps = id.default_max_steps();
    if !id.takes(EnvOption::IsSlippery) {
        v.env.is_slippery = None;
    }
    if !id.takes(EnvOption::Map) {
        v.env.map = None;
    }
    if !id.takes(EnvOption::Layout) {
        v.env.layout = None;
    }
    v
}

impl LoadedAgent {
    /// Rebuilds the agent of `file` (read from `path`), in its own environment or in `env`.
    pub fn new(file: &AgentFile, path: &Path, env: Option<EnvId>) -> Result<Self, EvalError> {
        let unfit = |what: String| EvalError::Unfit {
            path: path.to_path_buf(),
            what,
        };
        let meta = &file.meta;
        let v = match env {
            Some(id) => with_env(meta.variant.clone(), id),
            None => meta.variant.clone(),
        };
        if v.env.id == EnvId::Custom {
            let what = match (&v.env.gymnasium, &v.env.game) {
                (Some(g), _) => format!("gymnasium:{g}"),
                (None, Some(g)) => format!(
                    "the Markov game {}, where it plays beside partners that are not in the file",
                    g.name()
                ),
                (None, None) => "a custom environment".into(),
            };
            return Err(unfit(format!(
                "the agent was trained on {what}; name a maces environment with --env, or load it \
                 from Python (maces.load) and play it there"
            )));
        }
        let envs = builtin_envs();
        let env = envs(&v, 0).map_err(|e| unfit(e.to_string()))?;
        let (observation, actions) = (env.observation_space(), env.action_space());
        let (o, a) = (space_text(&observation), space_text(&actions));
        if o != meta.observation_space || a != meta.action_space {
            return Err(unfit(format!(
                "the agent was trained on {} observations and {} actions; {} gives {o} and {a}",
                meta.observation_space, meta.action_space, v.env.id
            )));
        }
        let ctx = LearnerContext {
            variant: &v,
            observation: &observation,
            actions: &actions,
            seeds: meta.seeds,
            agent: meta.agent,
            envs: &envs,
        };
        let mut learner = builtin_learners()(&ctx).map_err(|e| unfit(error_chain(&e)))?;
        learner.load(&file.tensors).map_err(|e| {
            unfit(format!(
                "its tensors do not fit the agent it describes: {e}"
            ))
        })?;
        Ok(LoadedAgent {
            variant: v,
            learner,
            observation,
            actions,
            env,
        })
    }

    /// Reads `path` and rebuilds its agent.
    pub fn open(path: &Path, env: Option<EnvId>) -> Result<Self, EvalError> {
        let file = AgentFile::read(path)?;
        Self::new(&file, path, env)
    }
}

/// How to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Episodes to play.
    pub episodes: usize,
    /// Episode k resets with `seed + k`.
    pub seed: u64,
    /// Probability of a uniformly random action (discrete actions only).
    pub epsilon: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            episodes: 10,
            seed: 0,
            epsilon: 0.0,
        }
    }
}

/// What an evaluation found (the `--json` form).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Environment id.
    pub env: String,
    /// Episodes played.
    pub episodes: usize,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Steps of each episode.
    pub lengths: Vec<u64>,
    /// Mean return.
    pub mean_return: f64,
    /// Population standard deviation of the returns.
    pub std_return: f64,
    /// Fraction of episodes whose return reaches the experiment's goal bound.
    pub success_rate: f64,
    /// The goal bound an episode's return is held against.
    pub goal_bound: f64,
}

/// Steps after which an evaluation episode of an environment without a limit is cut.
pub const UNLIMITED_EPISODE_CAP: u64 = 100_000;

/// Most episodes one evaluation plays.
pub const MAX_EVAL_EPISODES: usize = 1_000_000;

/// Plays `opts.episodes` greedy episodes of `agent` (ε-greedy with `opts.epsilon`).
pub fn evaluate(agent: &mut LoadedAgent, opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    if opts.episodes == 0 || opts.episodes > MAX_EVAL_EPISODES {
        return Err(EvalError::Options(format!(
            "--episodes {} is not allowed: 1 to {MAX_EVAL_EPISODES}",
            opts.episodes
        )));
    }
    if !(0.0..=1.0).contains(&opts.epsilon) {
        return Err(EvalError::Options(format!(
            "--epsilon {} is not allowed: a probability in [0, 1]",
            opts.epsilon
        )));
    }
    let n_actions = agent.actions.n();
    if opts.epsilon > 0.0 && n_actions.is_none() {
        return Err(EvalError::Options(
            "--epsilon needs a discrete action space; this agent's actions are continuous".into(),
        ));
    }
    let mut rng = Rng::new(opts.seed);
    let (mut returns, mut lengths) = (Vec::new(), Vec::new());
    for k in 0..opts.episodes {
        let mut obs = agent
            .env
            .reset(Some(opts.seed.wrapping_add(k as u64)))
            .to_vec();
        let (mut ret, mut len) = (0.0, 0u64);
        loop {
            let random = match n_actions {
                Some(n) if opts.epsilon > 0.0 && rng.uniform() < opts.epsilon => {
                    Some(rng.below(n as u64) as usize)
                }
                _ => None,
            };
            let action = match random {
                Some(a) => Action::Discrete(a),
                None => agent.learner.greedy(&obs),
            };
            let step = agent.env.step(action);
            ret += step.reward;
            len += 1;
            // An environment without a step limit (CliffWalking) may never end greedily.
            let done = step.done() || len >= UNLIMITED_EPISODE_CAP;
            obs.copy_from_slice(step.obs);
            if done {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
    let bound = agent.variant.goal.bound;
    Ok(EvalReport {
        env: agent.variant.env.id.to_string(),
        episodes: returns.len(),
        success_rate: returns.iter().filter(|r| **r >= bound).count() as f64 / n,
        mean_return: mean,
        std_return: var.sqrt(),
        goal_bound: bound,
        returns,
        lengths,
    })
}
