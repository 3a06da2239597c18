//! Learners: the traits the trial loop drives ([`Learner`], [`Sharer`](crate::sharing::Sharer)),
//! one folder per learner family, and the [`registry`] that lists the families.
//!
//! Each family folder (`dqn/`, `tabular/`, `linear/`, `pg/`, `ddpg/`, `td3/`, `sac/`) owns its learner, its
//! config section (keys → resolved settings, checks, TOML writer, memory estimate) and its
//! tests; no family imports another (the TD targets both value families read live in
//! `td_rule.rs`). [`off_policy`] is the replay core DQN, DDPG, TD3 and SAC sit on (buffer,
//! sharing face, cadence, target schedule, counters, the continuous-action shell, twin
//! critics); [`on_policy`] the rollout core of the policy
//! learners. Invariant: a learner owns its networks, buffer and generators; the trial owns
//! the environment, so every learner sees steps in the same order.

mod aggregated;
pub mod ddpg;
pub mod dqn;
pub mod family;
pub mod linear;
pub mod off_policy;
pub mod on_policy;
mod own_rows;
mod perturbed;
pub mod pg;
pub mod registry;
pub mod sac;
pub mod schedule;
pub mod settings;
pub mod tabular;
pub mod td3;
mod td_rule;
mod teach_only;
pub mod tensors;
mod traits;

pub use aggregated::Aggregated;
pub use ddpg::{DdpgAgent, DdpgBatch, DdpgConfig, DdpgLosses, DdpgNets, Noise};
pub use dqn::{
    BatchView, DqnAgent, DqnConfig, QLearner, TargetUpdate, TdLoss, bootstrap_share, n_step_return,
};
pub use linear::{LinearAgent, LinearConfig};
pub use off_policy::TrackedReplay;
pub use off_policy::box_learner::{BoxBatch, BoxLearner, BoxPolicy};
pub use perturbed::Perturbed;
pub use pg::ppo::{PpoBatch, PpoCoefs, PpoLosses, Schedule, ppo_gradient};
pub use pg::update::{
    Head, PgActions, PgBatch, PgCoefs, PgLosses, PgWork, PolicyNets, ValueNet, pg_gradient,
};
pub use pg::{PgAgent, PgAlgorithm, PgConfig, percentile};
pub use registry::{Family, register};
pub use sac::{SacAgent, SacConfig, SacLosses, SacNets, Temperature};
pub use settings::{
    AgentConfig, BoxError, BuildContext, BuildError, InitWeights, LearnerSettings, SettingsBase,
    VariantFacts,
};
pub use tabular::{Importance, StepSize, TabularAgent, TabularConfig, TdRule};
pub use td3::{Td3Agent, Td3Config, Td3Losses, Td3Nets};
pub use teach_only::{TEACH_BUFFER, TeachOnly};
pub use tensors::{Tensor, TensorData, TensorError, Tensors};
pub use traits::{Counters, Episode, Learner, Scalars, StepTrace, play_episode};

use crate::env::Space;
use crate::nn::Network;
use serde::{Deserialize, Serialize};

/// The linear ε schedule every ε-greedy learner shares: ε at step `t` (0-based) is
/// max(ε_final, ε_start − t·(ε_start − ε_final)/frames).
pub(crate) fn linear_epsilon(start: f64, end: f64, frames: u64, t: u64) -> f64 {
    let e = start - t as f64 * (start - end) / frames.max(1) as f64;
    e.max(end)
}

/// Seeds of one agent's random streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgentSeeds {
    /// Network initialisation.
    pub network_init: u64,
    /// Environment resets.
    pub environment: u64,
    /// ε-greedy exploration.
    pub exploration: u64,
    /// Replay sampling.
    pub replay_sampling: u64,
}

/// Why a DQN learner cannot be built for an environment.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// DQN needs a discrete action space of at most 256 actions.
    #[error(
        "DQN needs a discrete action space of 1 to 256 actions (actions are stored as bytes), not {0:?}"
    )]
    ActionSpace(Space),
    /// A tabular learner cannot be built for these spaces.
    #[error("{0}")]
    Tabular(String),
    /// A policy or DDPG learner cannot be built for these spaces or settings.
    #[error("{0}")]
    Unfit(String),
    /// The network does not fit the observation space.
    #[error("network {network:?} does not fit observations of shape {shape:?}: {message}")]
    Network {
        /// Network kind.
        network: Network,
        /// Observation shape.
        shape: Vec<usize>,
        /// What is wrong.
        message: String,
    },
}
