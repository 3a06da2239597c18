//! What a variant holds of its learner: the resolved settings of one family behind one
//! trait, so the config loader, the runner, the memory estimate and the TOML writer name
//! no family.
//!
//! Invariant: two [`AgentConfig`]s are equal exactly when their families and their JSON
//! forms are equal, and the JSON form is what the manifest records.

use super::AgentSeeds;
use super::traits::Learner;
use crate::env::{Env, Space};
use crate::sharing::SharingConfig;
use serde::{Deserialize, Serialize};
use std::any::Any;
use std::fmt::Debug;
use std::sync::Arc;

/// Any error, boxed: what learner builders and environment makers return.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Which agents start from the same initial network weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitWeights {
    /// Every agent of every trial draws its own.
    Independent,
    /// The agents of one trial start equal; trials differ.
    SameInTrial,
    /// One draw for every trial and agent of the experiment (fasterRL's fixed torch seed).
    SameEverywhere,
}

/// What a family's settings may read of the rest of their variant.
#[derive(Debug, Clone)]
pub struct VariantFacts<'a> {
    /// Observation space of the variant's environment (`None` for `custom`: unknown until built).
    pub observation: Option<Space>,
    /// Action space as the learner sees it (`env.action_bins` applied; `None` for `custom`).
    pub actions: Option<Space>,
    /// The environment's episode step limit.
    pub max_episode_steps: Option<usize>,
    /// Which agents start from equal weights.
    pub init_weights: InitWeights,
    /// The variant's experience sharing.
    pub sharing: &'a SharingConfig,
}

/// What a learner builder is told about the agent to build.
pub struct BuildContext<'a> {
    /// Observation space of the agent's environment.
    pub observation: &'a Space,
    /// Action space of the agent's environment.
    pub actions: &'a Space,
    /// The agent's seeds.
    pub seeds: AgentSeeds,
    /// Agent index within the trial.
    pub agent: usize,
    /// One more environment of the variant from a seed (for learners that step several, A2C).
    pub make_env: &'a (dyn Fn(u64) -> Result<Box<dyn Env>, BoxError> + Sync),
}

/// Why a learner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The settings do not fit the environment's spaces.
    #[error(transparent)]
    Unfit(BoxError),
    /// An extra environment could not be made.
    #[error(transparent)]
    Env(BoxError),
}

/// What every serializable settings type has without writing it: its JSON form and its
/// concrete type (blanket-implemented for `Serialize + 'static` types).
pub trait SettingsBase: Any {
    /// The settings as JSON: the manifest's `agent` entry.
    fn to_json(&self) -> serde_json::Value;
    /// The settings, for a downcast to the family's own type.
    fn as_any(&self) -> &dyn Any;
}

impl<T: serde::Serialize + Any> SettingsBase for T {
    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// The resolved settings of one learner family, as a variant holds them (their JSON form
/// and downcast come from [`SettingsBase`]).
pub trait LearnerSettings: SettingsBase + Debug + Send + Sync + 'static {
    /// The registry name of the family that parsed these settings.
    fn family(&self) -> &'static str;
    /// The `algorithm` value the TOML writer emits (`None`: the key is left out, as for DQN).
    fn algorithm(&self) -> Option<String>;
    /// The `[agent]` table with every key explicit; parsing it back gives these settings.
    fn agent_table(&self, facts: &VariantFacts<'_>) -> Result<toml::Table, toml::ser::Error>;
    /// Bytes of one agent at its largest (buffers at capacity, networks, tables, workspaces).
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64;
    /// The keys that drive [`LearnerSettings::memory_bytes`], for the over-memory message.
    fn memory_drivers(&self) -> String;
    /// Builds the learner of one agent.
    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError>;
    /// Whether these settings use `key` (a key some variant gave without using it, e.g.
    /// `agent.per` without `agent.prioritized`, is refused when no variant uses it).
    fn uses(&self, _key: &str) -> bool {
        false
    }
}

/// The learner of a variant: one family's resolved settings.
///
/// ```
/// use maces::agent::DqnConfig;
/// use maces::experiment::Experiment;
/// let exp = Experiment::parse(r#"
///     name = "doc"
///     seed = 1
///     trials = 1
///     env.id = "CartPole-v0"
///     goal = { window = 2, bound = 15.0, max_episodes = 5 }
///     agent = { hidden = [8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 100,
///               eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 100 }
/// "#).unwrap();
/// let agent = &exp.variants[0].agent;
/// assert_eq!(agent.settings().family(), "dqn");
/// assert_eq!(agent.get::<DqnConfig>().unwrap().hidden, vec![8]);
/// ```
#[derive(Clone)]
pub struct AgentConfig(Arc<dyn LearnerSettings>);

impl AgentConfig {
    /// Wraps one family's settings.
    pub fn new<S: LearnerSettings>(settings: S) -> Self {
        AgentConfig(Arc::new(settings))
    }
    /// The settings behind the trait.
    pub fn settings(&self) -> &dyn LearnerSettings {
        self.0.as_ref()
    }
    /// The settings as the family's own type, when they are of type `T`.
    pub fn get<T: 'static>(&self) -> Option<&T> {
        self.0.as_any().downcast_ref::<T>()
    }
}

impl Debug for AgentConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl PartialEq for AgentConfig {
    fn eq(&self, other: &Self) -> bool {
        self.0.family() == other.0.family() && self.0.to_json() == other.0.to_json()
    }
}

impl Serialize for AgentConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.to_json().serialize(s)
    }
}
