//! DDPG's config section: the `[agent]` keys (defaults: Stable-Baselines3's; raw →
//! resolved, with checks), the sharing it allows, the TOML writer, the memory estimate,
//! the builder and the registry line.
//!
//! Invariant: `ddpg_table` writes exactly the keys `parse` accepts.

use super::{DdpgAgent, DdpgConfig, Noise};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{BuildContext, BuildError, LearnerSettings, VariantFacts};
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, hidden, positive, replay_sizes, soft_tau, unit,
};
use crate::experiment::config::types::ConfigError;

use serde::Deserialize;
use toml::Table;

/// The registry line of the DDPG family.
pub(crate) const FAMILY: Family = Family {
    name: "ddpg",
    algorithms: &["ddpg"],
    parse,
    from_json: from_json_as::<DdpgConfig>,
};

/// Parses a variant with a DDPG learner (Naive and Focused ES may share its replay).
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    kit::parse_box_variant(table, index, "DDPG", ddpg_config)
}

/// The `[agent]` section of DDPG.
fn ddpg_config(c: &Check, a: &RawDdpg) -> Result<DdpgConfig, ConfigError> {
    let mut cfg = DdpgConfig::sb3();
    cfg.hidden = hidden(c, &a.hidden, &cfg.hidden)?;
    cfg.actor_lr = positive(c, "agent.actor_lr", a.actor_lr.unwrap_or(cfg.actor_lr))?;
    cfg.critic_lr = positive(c, "agent.critic_lr", a.critic_lr.unwrap_or(cfg.critic_lr))?;
    cfg.gamma = unit(c, "agent.gamma", a.gamma.unwrap_or(cfg.gamma))?;
    cfg.tau = soft_tau(c, a.tau.unwrap_or(cfg.tau))?;
    (cfg.batch_size, cfg.buffer_size) = replay_sizes(
        c,
        a.batch_size,
        a.buffer_size,
        (cfg.batch_size, cfg.buffer_size),
    )?;
    cfg.warmup_steps = a.warmup_steps.unwrap_or(cfg.warmup_steps);
    (cfg.noise, cfg.noise_std, cfg.ou_theta) = kit::exploration_noise(
        c,
        (a.noise, a.noise_std, a.ou_theta),
        (cfg.noise, cfg.noise_std, cfg.ou_theta),
    )?;
    cfg.timeout_is_terminal = a.timeout_is_terminal.unwrap_or(false);
    Ok(cfg)
}

/// The `[agent]` keys of DDPG (defaults: Stable-Baselines3's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDdpg {
    hidden: Option<Vec<u64>>,
    actor_lr: Option<f64>,
    critic_lr: Option<f64>,
    gamma: Option<f64>,
    tau: Option<f64>,
    batch_size: Option<u64>,
    buffer_size: Option<u64>,
    warmup_steps: Option<u64>,
    noise: Option<super::Noise>,
    noise_std: Option<f64>,
    ou_theta: Option<f64>,
    timeout_is_terminal: Option<bool>,
}

impl LearnerSettings for DdpgConfig {
    fn family(&self) -> &'static str {
        "ddpg"
    }
    fn algorithm(&self) -> Option<String> {
        Some("ddpg".to_string())
    }
    fn agent_table(&self, _facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        ddpg_table(self)
    }
    /// Replay of `[s | a]` rows at capacity, four networks and two Adams, the batch.
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let (o, a) = kit::widths(facts);
        kit::box_memory(
            self.buffer_size,
            self.batch_size,
            &self.hidden,
            (o, a),
            (a, 1),
        )
    }
    fn memory_drivers(&self) -> String {
        format!(
            "agent.buffer_size = {}, agent.batch_size = {}, agent.hidden = {:?}",
            self.buffer_size, self.batch_size, self.hidden
        )
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = DdpgAgent::new(self.clone(), c.observation, c.actions, c.seeds)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}

fn ddpg_table(d: &DdpgConfig) -> Result<Table, toml::ser::Error> {
    let mut t = kit::struct_table(d)?;
    if d.noise != Noise::OrnsteinUhlenbeck {
        t.remove("ou_theta");
    }
    Ok(t)
}
