//! SAC's config section: the `[agent]` keys (defaults: Stable-Baselines3's; raw →
//! resolved, with checks), the sharing it allows, the TOML writer, the memory estimate,
//! the builder and the registry line.
//!
//! Invariant: the TOML writer emits exactly the keys `parse` accepts (`"auto"` where the
//! resolved settings hold `None`).

use super::{SacAgent, SacConfig};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{BuildContext, BuildError, LearnerSettings, VariantFacts};
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, hidden, positive, replay_sizes, soft_tau, unit,
};
use crate::experiment::config::types::ConfigError;
use serde::Deserialize;
use toml::Table;

/// The registry line of the SAC family.
pub(crate) const FAMILY: Family = Family {
    name: "sac",
    algorithms: &["sac"],
    parse,
    from_json: from_json_as::<SacConfig>,
};

/// Parses a variant with a SAC learner (Naive and Focused ES may share its replay).
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    kit::parse_box_variant(table, index, "SAC", sac_config)
}

/// `"auto"` or a number, as SB3 spells `ent_coef` and `target_entropy`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum AutoOr {
    Number(f64),
    Word(String),
}

impl AutoOr {
    /// `None` for "auto", the number otherwise; anything else is refused.
    fn resolve(&self, c: &Check, key: &str) -> Result<Option<f64>, ConfigError> {
        match self {
            AutoOr::Number(x) => Ok(Some(*x)),
            AutoOr::Word(w) if w == "auto" => Ok(None),
            AutoOr::Word(w) => {
                c.ensure(false, key, format!("{w:?}"), "\"auto\" or a number")?;
                Ok(None)
            }
        }
    }
}

/// The `[agent]` section of SAC.
fn sac_config(c: &Check, a: &RawSac) -> Result<SacConfig, ConfigError> {
    let mut cfg = SacConfig::sb3();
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
    if let Some(e) = &a.ent_coef {
        cfg.ent_coef = e.resolve(c, "agent.ent_coef")?;
    }
    if let Some(x) = cfg.ent_coef {
        positive(c, "agent.ent_coef", x)?;
    }
    if let Some(x) = a.ent_coef_init {
        c.ensure(
            cfg.ent_coef.is_none(),
            "agent.ent_coef_init",
            x,
            "only with agent.ent_coef = \"auto\" (a tuned temperature)",
        )?;
        cfg.ent_coef_init = positive(c, "agent.ent_coef_init", x)?;
    }
    if let Some(t) = &a.target_entropy {
        let t = t.resolve(c, "agent.target_entropy")?;
        if let Some(x) = t {
            c.ensure(
                cfg.ent_coef.is_none(),
                "agent.target_entropy",
                x,
                "only with agent.ent_coef = \"auto\" (a tuned temperature)",
            )?;
            c.ensure(x.is_finite(), "agent.target_entropy", x, "a finite number")?;
        }
        cfg.target_entropy = t;
    }
    cfg.timeout_is_terminal = a.timeout_is_terminal.unwrap_or(false);
    Ok(cfg)
}

/// The `[agent]` keys of SAC (defaults: Stable-Baselines3's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSac {
    hidden: Option<Vec<u64>>,
    lr: Option<f64>,
    gamma: Option<f64>,
    tau: Option<f64>,
    batch_size: Option<u64>,
    buffer_size: Option<u64>,
    warmup_steps: Option<u64>,
    ent_coef: Option<AutoOr>,
    ent_coef_init: Option<f64>,
    target_entropy: Option<AutoOr>,
    timeout_is_terminal: Option<bool>,
}

impl LearnerSettings for SacConfig {
    fn family(&self) -> &'static str {
        "sac"
    }
    fn algorithm(&self) -> Option<String> {
        Some("sac".to_string())
    }
    fn agent_table(&self, _facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        let mut t = kit::struct_table(self)?;
        let auto = || toml::Value::String("auto".into());
        if self.ent_coef.is_none() {
            t.insert("ent_coef".into(), auto());
            if self.target_entropy.is_none() {
                t.insert("target_entropy".into(), auto());
            }
        } else {
            t.remove("ent_coef_init");
            t.remove("target_entropy");
        }
        Ok(t)
    }
    /// Replay of `[s | a]` rows at capacity, the actor (μ and log σ heads) and twin critics
    /// with the critics' targets and Adam moments, the batch's activations.
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let (o, a) = kit::widths(facts);
        kit::box_memory(
            self.buffer_size,
            self.batch_size,
            &self.hidden,
            (o, a),
            (2 * a, 2),
        )
    }
    fn memory_drivers(&self) -> String {
        format!(
            "agent.buffer_size = {}, agent.batch_size = {}, agent.hidden = {:?}",
            self.buffer_size, self.batch_size, self.hidden
        )
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = SacAgent::new(self.clone(), c.observation, c.actions, c.seeds)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}
