//! The file's shape before resolution: every key as written, optional where a default or
//! a preset may fill it.

use super::{Compat, InitWeights, ThesisRow};
use crate::env::EnvId;
use crate::nn::Network;
use crate::replay::{PriorityRule, WeightNorm};
use crate::sharing::{ReceivedPriority, ShareMethod};
use serde::Deserialize;

/// The learner a variant uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub(super) enum Algorithm {
    #[default]
    Dqn,
    QLearning,
    Sarsa,
    ExpectedSarsa,
    NStepSarsa,
    TreeBackup,
    NStepQ,
    MonteCarlo,
    LinearSarsa,
    LinearQLearning,
    Cem,
    Reinforce,
    ActorCritic,
    A2c,
    Ddpg,
}

/// The `[agent]` keys of a policy learner (CEM, REINFORCE, actor-critic, A2C); which
/// apply depends on the algorithm (`config::policy::PG_KEYS`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPolicy {
    pub(super) hidden: Option<Vec<u64>>,
    pub(super) lr: f64,
    pub(super) gamma: Option<f64>,
    pub(super) batch_episodes: Option<u64>,
    pub(super) elite_percentile: Option<f64>,
    pub(super) baseline: Option<bool>,
    pub(super) reward_to_go: Option<bool>,
    pub(super) normalize: Option<bool>,
    pub(super) n_envs: Option<u64>,
    pub(super) n_steps: Option<u64>,
    pub(super) ent_coef: Option<f64>,
    pub(super) vf_coef: Option<f64>,
    pub(super) max_grad_norm: Option<f64>,
    pub(super) shared_trunk: Option<bool>,
    pub(super) log_std_init: Option<f64>,
    pub(super) timeout_is_terminal: Option<bool>,
}

/// The `[agent]` keys of DDPG (defaults: Stable-Baselines3's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDdpg {
    pub(super) hidden: Option<Vec<u64>>,
    pub(super) actor_lr: Option<f64>,
    pub(super) critic_lr: Option<f64>,
    pub(super) gamma: Option<f64>,
    pub(super) tau: Option<f64>,
    pub(super) batch_size: Option<u64>,
    pub(super) buffer_size: Option<u64>,
    pub(super) warmup_steps: Option<u64>,
    pub(super) noise: Option<crate::agent::Noise>,
    pub(super) noise_std: Option<f64>,
    pub(super) ou_theta: Option<f64>,
    pub(super) timeout_is_terminal: Option<bool>,
}

/// The `[agent]` keys of a tile-coded linear learner.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLinear {
    pub(super) alpha: f64,
    pub(super) gamma: f64,
    pub(super) eps_start: f64,
    pub(super) eps_final: f64,
    pub(super) eps_decay_frames: u64,
    pub(super) tilings: u64,
    pub(super) bins: Vec<u64>,
    pub(super) bounds: Option<Vec<(f32, f32)>>,
    pub(super) initial_w: Option<f64>,
}

/// A variant whose `[agent]` section is `A` (DQN's or a tabular learner's keys).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawVariant<A = RawAgent> {
    pub(super) name: String,
    pub(super) description: Option<String>,
    pub(super) trials: u64,
    #[serde(default)]
    pub(super) compat: Compat,
    pub(super) agents: Option<u64>,
    pub(super) baseline: Option<String>,
    pub(super) thesis: Option<ThesisRow>,
    pub(super) env: RawEnv,
    pub(super) goal: RawGoal,
    #[serde(default)]
    pub(super) algorithm: Algorithm,
    pub(super) agent: A,
    pub(super) sharing: Option<RawSharing>,
}

/// The `[agent]` keys of a tabular TD learner.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTabular {
    pub(super) alpha: Option<f64>,
    pub(super) step_size: Option<crate::agent::StepSize>,
    pub(super) gamma: f64,
    pub(super) eps_start: f64,
    pub(super) eps_final: f64,
    pub(super) eps_decay_frames: u64,
    pub(super) initial_q: Option<f64>,
    pub(super) timeout_is_terminal: Option<bool>,
    pub(super) n: Option<u64>,
    pub(super) first_visit: Option<bool>,
    pub(super) importance: Option<crate::agent::Importance>,
    pub(super) buffer_size: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSharing {
    pub(super) method: ShareMethod,
    pub(super) kappa: Option<u64>,
    pub(super) zeta: Option<u64>,
    pub(super) zeta_relative: Option<f64>,
    pub(super) occupancy: Option<crate::sharing::Occupancy>,
    pub(super) hash_bits: Option<u64>,
    pub(super) hash_tables: Option<u64>,
    pub(super) bins: Option<BinsSpec>,
    pub(super) bounds: Option<Vec<(f32, f32)>>,
    pub(super) tilings: Option<u64>,
    pub(super) tile_offsets: Option<Vec<f64>>,
    pub(super) dedup_tiles: Option<bool>,
    pub(super) per_cell: Option<bool>,
    pub(super) fasterrl_draws: Option<bool>,
    pub(super) received_priority: Option<ReceivedPriority>,
    pub(super) completion_lag: Option<bool>,
    pub(super) finished_teach: Option<bool>,
    pub(super) skip_known: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(super) enum BinsSpec {
    All(u64),
    Each(Vec<u64>),
}

/// `env.id`: a maces id, or another string (`"gymnasium:<id>"`, checked when resolved).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(super) enum RawEnvId {
    Known(EnvId),
    Named(String),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEnv {
    pub(super) id: RawEnvId,
    pub(super) seeding: Option<super::Seeding>,
    pub(super) max_episode_steps: Option<u64>,
    pub(super) is_slippery: Option<bool>,
    pub(super) map: Option<Vec<String>>,
    pub(super) action_bins: Option<u64>,
    pub(super) layout: Option<crate::env::Layout>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGoal {
    pub(super) window: u64,
    pub(super) bound: f64,
    pub(super) max_episodes: u64,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(super) enum RawTarget {
    Soft,
    Hard,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAgent {
    #[serde(default)]
    pub(super) hidden: Vec<u64>,
    pub(super) lr: f64,
    pub(super) gamma: f64,
    pub(super) batch_size: u64,
    pub(super) buffer_size: u64,
    pub(super) eps_start: f64,
    pub(super) eps_final: f64,
    pub(super) eps_decay_frames: u64,
    #[serde(default = "default_target")]
    pub(super) target_update: RawTarget,
    pub(super) tau: Option<f64>,
    pub(super) sync_every: Option<u64>,
    #[serde(default = "default_true")]
    pub(super) double: bool,
    pub(super) grad_clip: Option<f64>,
    pub(super) timeout_is_terminal: Option<bool>,
    pub(super) init_weights: Option<InitWeights>,
    #[serde(default)]
    pub(super) network: Network,
    pub(super) learn_every: Option<u64>,
    #[serde(default)]
    pub(super) prioritized: bool,
    pub(super) per: Option<RawPer>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPer {
    pub(super) alpha: Option<f64>,
    pub(super) beta_start: Option<f64>,
    pub(super) beta_frames: Option<u64>,
    pub(super) eps: Option<f64>,
    pub(super) priority: Option<PriorityRule>,
    pub(super) beta_cap: Option<bool>,
    pub(super) weight_norm: Option<WeightNorm>,
}

pub(super) fn default_target() -> RawTarget {
    RawTarget::Soft
}
pub(super) fn default_true() -> bool {
    true
}
