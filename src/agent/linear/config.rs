//! The tile-coded linear family's config section: the `[agent]` keys (raw → resolved,
//! with checks), the TOML writer, the memory estimate, the builder and the registry line.
//!
//! Invariant: `linear_table` writes exactly the keys `parse` accepts.

use super::{LinearAgent, LinearConfig};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{
    AgentConfig, BuildContext, BuildError, InitWeights, LearnerSettings, VariantFacts,
};
use crate::agent::td_rule::TdRule;
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, RawVariant, assemble, check_schedule, int, refuse_sharing, resolve_common,
    spelled,
};
use crate::experiment::config::types::{ConfigError, EnvConfig};
use crate::sharing::SharingConfig;
use serde::Deserialize;
use toml::{Table, Value};

/// The registry line of the tile-coded linear family.
pub(crate) const FAMILY: Family = Family {
    name: "linear",
    algorithms: &["linear_sarsa", "linear_q_learning"],
    parse,
    from_json: from_json_as::<LinearConfig>,
};

/// Parses a tile-coded linear variant.
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    let raw: RawVariant<RawLinear> = kit::deserialize(table)?;
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let rule = match raw.algorithm.as_deref() {
        Some("linear_q_learning") => TdRule::QLearning,
        _ => TdRule::Sarsa,
    };
    let agent = linear_agent(&c, &raw.agent, &common.env, rule)?;
    refuse_sharing(&c, &raw, "\"none\" for tile-coded learners")?;
    Ok(assemble(
        &raw,
        index,
        common,
        SharingConfig::none(),
        InitWeights::Independent,
        AgentConfig::new(agent),
    )
    .into())
}

/// The `[agent]` section of a tile-coded learner.
fn linear_agent(
    c: &Check,
    a: &RawLinear,
    env: &EnvConfig,
    rule: TdRule,
) -> Result<LinearConfig, ConfigError> {
    c.ensure(
        a.alpha > 0.0 && a.alpha <= 1.0,
        "agent.alpha",
        a.alpha,
        "a number in (0, 1]",
    )?;
    check_schedule(c, a.gamma, a.eps_start, a.eps_final, a.eps_decay_frames)?;
    c.ensure(
        (1..=64).contains(&a.tilings),
        "agent.tilings",
        a.tilings,
        "an integer in 1..=64",
    )?;
    check_tiles(c, a, env)?;
    let initial_w = a.initial_w.unwrap_or(0.0);
    c.ensure(
        initial_w.is_finite(),
        "agent.initial_w",
        initial_w,
        "a finite number",
    )?;
    Ok(LinearConfig {
        rule,
        alpha: a.alpha,
        gamma: a.gamma,
        eps_start: a.eps_start,
        eps_final: a.eps_final,
        eps_decay_frames: a.eps_decay_frames,
        tilings: a.tilings as usize,
        bins: a.bins.iter().map(|b| *b as usize).collect(),
        bounds: a.bounds.clone(),
        initial_w,
    })
}

/// `agent.bins` and `agent.bounds` against the observation variables.
fn check_tiles(c: &Check, a: &RawLinear, env: &EnvConfig) -> Result<(), ConfigError> {
    let dim = env
        .observation_space()
        .filter(|s| s.n().is_none())
        .map(|s| s.flat_dim());
    c.ensure(
        env.id == crate::env::EnvId::Custom || dim.is_some(),
        "env.id",
        spelled(&env.id),
        "an environment with vector observations for a tile-coded learner",
    )?;
    c.ensure(
        dim.is_none_or(|d| a.bins.len() == d) && a.bins.iter().all(|b| (1..=1000).contains(b)),
        "agent.bins",
        format!("{:?}", a.bins),
        "1 to 1000 tiles per observation variable, one count per variable",
    )?;
    if let Some(b) = &a.bounds {
        c.ensure(
            b.len() == a.bins.len()
                && b.iter()
                    .all(|(lo, hi)| lo < hi && lo.is_finite() && hi.is_finite()),
            "agent.bounds",
            format!("{b:?}"),
            "one finite [low, high] per variable, low < high",
        )?;
    }
    Ok(())
}

/// The `[agent]` keys of a tile-coded linear learner.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLinear {
    alpha: f64,
    gamma: f64,
    eps_start: f64,
    eps_final: f64,
    eps_decay_frames: u64,
    tilings: u64,
    bins: Vec<u64>,
    bounds: Option<Vec<(f32, f32)>>,
    initial_w: Option<f64>,
}

impl LearnerSettings for LinearConfig {
    fn family(&self) -> &'static str {
        "linear"
    }
    fn algorithm(&self) -> Option<String> {
        Some(
            match self.rule {
                TdRule::QLearning => "linear_q_learning",
                _ => "linear_sarsa",
            }
            .to_string(),
        )
    }
    fn agent_table(&self, _facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        linear_table(self)
    }
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let na = facts.actions.as_ref().and_then(|s| s.n()).unwrap_or(1);
        let tiles: usize = self.bins.iter().product();
        (tiles * self.tilings * na * 8) as u64
    }
    fn memory_drivers(&self) -> String {
        "tile weights".to_string()
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = LinearAgent::new(self.clone(), c.observation, c.actions, c.seeds.exploration)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}

fn linear_table(l: &LinearConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("alpha".into(), Value::Float(l.alpha));
    t.insert("gamma".into(), Value::Float(l.gamma));
    t.insert("eps_start".into(), Value::Float(l.eps_start));
    t.insert("eps_final".into(), Value::Float(l.eps_final));
    t.insert("eps_decay_frames".into(), int(l.eps_decay_frames));
    t.insert("tilings".into(), int(l.tilings));
    t.insert(
        "bins".into(),
        Value::Array(l.bins.iter().map(|b| int(*b)).collect()),
    );
    if let Some(b) = &l.bounds {
        let pairs = b
            .iter()
            .map(|(lo, hi)| Value::Array(vec![Value::Float(*lo as f64), Value::Float(*hi as f64)]))
            .collect();
        t.insert("bounds".into(), Value::Array(pairs));
    }
    t.insert("initial_w".into(), Value::Float(l.initial_w));
    Ok(t)
}
