//! TD3's config section: the `[agent]` keys (defaults: Stable-Baselines3's; raw →
//! resolved, with checks), the sharing it allows, the TOML writer, the memory estimate,
//! the builder and the registry line.
//!
//! Invariant: the TOML writer emits exactly the keys `parse` accepts.

use super::{Td3Agent, Td3Config};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{BuildContext, BuildError, LearnerSettings, VariantFacts};
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, hidden, positive, replay_sizes, soft_tau, unit,
};
use crate::experiment::config::types::ConfigError;
use serde::Deserialize;
use toml::Table;

/// The registry line of the TD3 family.
pub(crate) const FAMILY: Family = Family {
    name: "td3",
    algorithms: &["td3"],
    parse,
    from_json: from_json_as::<Td3Config>,
};

/// Parses a variant with a TD3 learner (Naive and Focused ES may share its replay).
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    kit::parse_box_variant(table, index, "TD3", td3_config)
}

/// The `[agent]` section of TD3.
fn td3_config(c: &Check, a: &RawTd3) -> Result<Td3Config, ConfigError> {
    let mut cfg = Td3Config::sb3();
    cfg.hidden = hidden(c, &a.hidden, &cfg.hidden)?;
    cfg.lr = positive(c, "agent.lr", a.lr.unwrap_or(cfg.lr))?;
    cfg.gamma = unit(c, "agent.gamma", a.gamma.unwrap_or(cfg.gamma))?;
    cfg.tau = soft_tau(c, a.tau.unwrap_or(cfg.tau))?;
    (cfg.batch_size, cfg.buffer_size) = replay_sizes(
        c,
        a.batch_size,
        a.buffer_size,
        (cfg.batch_size, cfg.buffer_size),
    )?;
    cfg.warmup_steps = a.warmup_steps.unwrap_or(cfg.warmup_steps);
    let nonneg = |key: &str, x: f64| {
        c.ensure(x >= 0.0 && x.is_finite(), key, x, "a number ≥ 0")
            .map(|_| x)
    };
    (cfg.noise, cfg.noise_std, cfg.ou_theta) = kit::exploration_noise(
        c,
        (a.noise, a.noise_std, a.ou_theta),
        (cfg.noise, cfg.noise_std, cfg.ou_theta),
    )?;
    cfg.target_noise = nonneg(
        "agent.target_noise",
        a.target_noise.unwrap_or(cfg.target_noise),
    )?;
    cfg.target_noise_clip = nonneg(
        "agent.target_noise_clip",
        a.target_noise_clip.unwrap_or(cfg.target_noise_clip),
    )?;
    let delay = a.policy_delay.unwrap_or(cfg.policy_delay);
    c.ensure(
        (1..=1_000_000).contains(&delay),
        "agent.policy_delay",
        delay,
        "an integer in 1..=1000000 (critic updates per actor update)",
    )?;
    cfg.policy_delay = delay;
    cfg.timeout_is_terminal = a.timeout_is_terminal.unwrap_or(false);
    Ok(cfg)
}

/// The `[agent]` keys of TD3 (defaults: Stable-Baselines3's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTd3 {
    hidden: Option<Vec<u64>>,
    lr: Option<f64>,
    gamma: Option<f64>,
    tau: Option<f64>,
    batch_size: Option<u64>,
    buffer_size: Option<u64>,
    warmup_steps: Option<u64>,
    noise: Option<crate::agent::Noise>,
    noise_std: Option<f64>,
    ou_theta: Option<f64>,
    policy_delay: Option<u64>,
    target_noise: Option<f64>,
    target_noise_clip: Option<f64>,
    timeout_is_terminal: Option<bool>,
}

impl LearnerSettings for Td3Config {
    fn family(&self) -> &'static str {
        "td3"
    }
    fn algorithm(&self) -> Option<String> {
        Some("td3".to_string())
    }
    fn agent_table(&self, _facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        let mut t = kit::struct_table(self)?;
        if self.noise != crate::agent::Noise::OrnsteinUhlenbeck {
            t.remove("ou_theta");
        }
        Ok(t)
    }
    /// Replay of `[s | a]` rows at capacity, actor and twin critics with their targets and
    /// Adam moments, the batch's activations.
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let (o, a) = kit::widths(facts);
        kit::box_memory(
            self.buffer_size,
            self.batch_size,
            &self.hidden,
            (o, a),
            (a, 2),
        )
    }
    fn memory_drivers(&self) -> String {
        format!(
            "agent.buffer_size = {}, agent.batch_size = {}, agent.hidden = {:?}",
            self.buffer_size, self.batch_size, self.hidden
        )
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = Td3Agent::new(self.clone(), c.observation, c.actions, c.seeds)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}
