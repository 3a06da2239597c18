//! The file's shape before resolution: every key as written, optional where a default or
//! a preset may fill it.

use super::types::{Compat, ThesisRow};
use crate::env::EnvId;
use crate::sharing::{ReceivedPriority, ShareMethod};
use serde::Deserialize;

/// A variant whose `[agent]` section is `A` (DQN's or a tabular learner's keys).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawVariant<A> {
    pub(crate) name: String,
    pub(crate) description: Option<String>,
    pub(crate) trials: u64,
    #[serde(default)]
    pub(crate) compat: Compat,
    pub(crate) agents: Option<u64>,
    pub(crate) baseline: Option<String>,
    pub(crate) thesis: Option<ThesisRow>,
    pub(crate) env: RawEnv,
    pub(crate) goal: RawGoal,
    pub(crate) algorithm: Option<String>,
    pub(crate) agent: A,
    pub(crate) sharing: Option<RawSharing>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSharing {
    pub(crate) method: ShareMethod,
    pub(crate) kappa: Option<u64>,
    pub(crate) zeta: Option<u64>,
    pub(crate) zeta_relative: Option<f64>,
    pub(crate) occupancy: Option<crate::sharing::Occupancy>,
    pub(crate) hash_bits: Option<u64>,
    pub(crate) hash_tables: Option<u64>,
    pub(crate) bins: Option<BinsSpec>,
    pub(crate) bounds: Option<Vec<(f32, f32)>>,
    pub(crate) tilings: Option<u64>,
    pub(crate) tile_offsets: Option<Vec<f64>>,
    pub(crate) dedup_tiles: Option<bool>,
    pub(crate) per_cell: Option<bool>,
    pub(crate) fasterrl_draws: Option<bool>,
    pub(crate) received_priority: Option<ReceivedPriority>,
    pub(crate) completion_lag: Option<bool>,
    pub(crate) finished_teach: Option<bool>,
    pub(crate) skip_known: Option<bool>,
    pub(crate) max_age: Option<u64>,
    pub(crate) age_unit: Option<crate::sharing::AgeUnit>,
    pub(crate) age_decay: Option<f64>,
    pub(crate) super_mode: Option<crate::sharing::relay::RelayMode>,
    pub(crate) bandwidth: Option<f64>,
    pub(crate) super_window: Option<u64>,
    pub(crate) seac_coef: Option<f64>,
}

impl RawSharing {
    /// The keys given besides `method`.
    pub(crate) fn given(&self) -> Vec<&'static str> {
        [
            ("kappa", self.kappa.is_some()),
            ("zeta", self.zeta.is_some()),
            ("zeta_relative", self.zeta_relative.is_some()),
            ("occupancy", self.occupancy.is_some()),
            ("hash_bits", self.hash_bits.is_some()),
            ("hash_tables", self.hash_tables.is_some()),
            ("bins", self.bins.is_some()),
            ("bounds", self.bounds.is_some()),
            ("tilings", self.tilings.is_some()),
            ("tile_offsets", self.tile_offsets.is_some()),
            ("dedup_tiles", self.dedup_tiles.is_some()),
            ("per_cell", self.per_cell.is_some()),
            ("fasterrl_draws", self.fasterrl_draws.is_some()),
            ("received_priority", self.received_priority.is_some()),
            ("completion_lag", self.completion_lag.is_some()),
            ("finished_teach", self.finished_teach.is_some()),
            ("skip_known", self.skip_known.is_some()),
            ("max_age", self.max_age.is_some()),
            ("age_unit", self.age_unit.is_some()),
            ("age_decay", self.age_decay.is_some()),
            ("super_mode", self.super_mode.is_some()),
            ("bandwidth", self.bandwidth.is_some()),
            ("super_window", self.super_window.is_some()),
            ("seac_coef", self.seac_coef.is_some()),
        ]
        .into_iter()
        .filter_map(|(k, set)| set.then_some(k))
        .collect()
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum BinsSpec {
    All(u64),
    Each(Vec<u64>),
}

/// `env.id`: a maces id, or another string (`"gymnasium:<id>"`, checked when resolved).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum RawEnvId {
    Known(EnvId),
    Named(String),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEnv {
    pub(crate) id: RawEnvId,
    pub(crate) seeding: Option<super::Seeding>,
    pub(crate) max_episode_steps: Option<u64>,
    pub(crate) is_slippery: Option<bool>,
    pub(crate) map: Option<Vec<String>>,
    pub(crate) action_bins: Option<u64>,
    pub(crate) state_bins: Option<BinsSpec>,
    pub(crate) state_bounds: Option<Vec<[f64; 2]>>,
    pub(crate) layout: Option<crate::env::Layout>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGoal {
    pub(crate) window: u64,
    pub(crate) bound: f64,
    pub(crate) max_episodes: u64,
    pub(crate) max_steps: Option<u64>,
}
