//! The tabular family's config section: the `[agent]` keys of the TD and Monte Carlo
//! rules (raw → resolved, with checks), the sharing they allow, the TOML writer, the
//! memory estimate, the builder and the registry line.
//!
//! Invariant: `tabular_table` writes exactly the keys `parse` accepts for the rule.

use super::{Importance, StepSize, TabularAgent, TabularConfig, TdRule};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{
    AgentConfig, BuildContext, BuildError, InitWeights, LearnerSettings, VariantFacts,
};
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, RawVariant, assemble, check_schedule, int, missing, resolve_common,
    resolve_sharing, spelled, val,
};
use crate::experiment::config::types::ConfigError;
use crate::replay::Replay;
use crate::sharing::{ShareMethod, SharingConfig};
use serde::Deserialize;
use toml::{Table, Value};

/// The registry line of the tabular family.
pub(crate) const FAMILY: Family = Family {
    name: "tabular",
    algorithms: &[
        "q_learning",
        "sarsa",
        "expected_sarsa",
        "n_step_sarsa",
        "tree_backup",
        "n_step_q",
        "monte_carlo",
    ],
    parse,
    from_json: from_json_as::<TabularConfig>,
};

/// Parses a tabular variant.
/// A variant with a tabular TD learner.
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    let raw: RawVariant<RawTabular> = kit::deserialize(table)?;
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let env = &common.env;
    let rule = match raw.algorithm.as_deref() {
        Some("q_learning") => TdRule::QLearning,
        Some("sarsa") => TdRule::Sarsa,
        Some("n_step_sarsa") => TdRule::NStepSarsa,
        Some("tree_backup") => TdRule::TreeBackup,
        Some("n_step_q") => TdRule::NStepQ,
        Some("monte_carlo") => TdRule::MonteCarlo,
        _ => TdRule::ExpectedSarsa,
    };
    let agent = resolve_tabular_agent(&c, &raw.agent, rule)?;
    for space in [env.observation_space(), env.action_space()]
        .into_iter()
        .flatten()
    {
        c.ensure(
            space.n().is_some(),
            "env.id",
            spelled(&env.id),
            "an environment with Discrete observations and actions for a tabular learner \
             (FrozenLake, Taxi, CliffWalking, or custom)",
        )?;
    }
    let sharing = tabular_sharing(&c, &raw, rule, agent.buffer_size)?;
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        InitWeights::Independent,
        AgentConfig::new(agent),
    )
    .into())
}

/// The `[sharing]` section of a tabular variant: Naive or Focused ES for the off-policy
/// rules, whose received experiences are replayed as updates; Focused ES aggregates the
/// discrete states one cell each.
fn tabular_sharing(
    c: &Check,
    raw: &RawVariant<RawTabular>,
    rule: TdRule,
    buffer_size: usize,
) -> Result<SharingConfig, ConfigError> {
    let Some(sh) = raw
        .sharing
        .as_ref()
        .filter(|s| s.method != ShareMethod::None)
    else {
        c.ensure(
            buffer_size == 0,
            "agent.buffer_size",
            buffer_size,
            "only with sharing (it keeps transitions to teach from)",
        )?;
        return Ok(SharingConfig::none());
    };
    c.ensure(
        matches!(
            rule,
            TdRule::QLearning | TdRule::ExpectedSarsa | TdRule::TreeBackup | TdRule::NStepQ
        ),
        "sharing.method",
        spelled(&sh.method),
        "\"none\" for on-policy tabular learners: sharing replays others' experiences, which \
         only the off-policy q_learning, expected_sarsa, tree_backup and n_step_q can learn from",
    )?;
    c.ensure(
        matches!(sh.method, ShareMethod::Naive | ShareMethod::Focused),
        "sharing.method",
        spelled(&sh.method),
        "\"naive\" or \"focused\" for tabular learners (the prioritized ones need prioritized replay)",
    )?;
    c.ensure(
        sh.skip_known != Some(true),
        "sharing.skip_known",
        true,
        "false for tabular learners",
    )?;
    if buffer_size == 0 {
        return Err(missing(
            c,
            "agent.buffer_size",
            "the transitions a sharing tabular learner keeps to teach from",
        ));
    }
    resolve_sharing(c, sh, Some(1), false, false)
}

/// The `[agent]` section of a tabular learner.
fn resolve_tabular_agent(
    c: &Check,
    a: &RawTabular,
    rule: TdRule,
) -> Result<TabularConfig, ConfigError> {
    let (first_visit, importance) = monte_carlo_keys(c, a, rule)?;
    let (step_size, alpha) = step_size(c, a, importance)?;
    check_numbers(c, a)?;
    Ok(TabularConfig {
        n: steps(c, a, rule)?,
        rule,
        alpha,
        step_size,
        gamma: a.gamma,
        eps_start: a.eps_start,
        eps_final: a.eps_final,
        eps_decay_frames: a.eps_decay_frames,
        initial_q: a.initial_q.unwrap_or(0.0),
        timeout_is_terminal: a.timeout_is_terminal.unwrap_or(false),
        first_visit,
        importance,
        buffer_size: match a.buffer_size {
            Some(b) => {
                c.ensure(
                    (1..=100_000_000).contains(&b),
                    "agent.buffer_size",
                    b,
                    "an integer in 1..=100000000",
                )?;
                b as usize
            }
            None => 0,
        },
    })
}

/// `agent.first_visit` and `agent.importance`, for Monte Carlo only.
fn monte_carlo_keys(
    c: &Check,
    a: &RawTabular,
    rule: TdRule,
) -> Result<(bool, Importance), ConfigError> {
    if rule != TdRule::MonteCarlo {
        let only = "only with algorithm = \"monte_carlo\"";
        c.ensure(
            a.first_visit.is_none(),
            "agent.first_visit",
            "(given)",
            only,
        )?;
        c.ensure(a.importance.is_none(), "agent.importance", "(given)", only)?;
        return Ok((false, Importance::None));
    }
    let importance = a.importance.unwrap_or(Importance::None);
    let first_visit = a.first_visit.unwrap_or(false);
    c.ensure(
        !first_visit || importance == Importance::None,
        "agent.first_visit",
        first_visit,
        "true only on-policy (importance = \"none\"): off-policy updates run backward until the first non-greedy action",
    )?;
    Ok((first_visit, importance))
}

/// `agent.step_size` and `agent.alpha` (weighted importance sampling has its own).
fn step_size(
    c: &Check,
    a: &RawTabular,
    importance: Importance,
) -> Result<(StepSize, f64), ConfigError> {
    if importance == Importance::Weighted {
        let own = "absent: weighted importance sampling steps by W/C";
        c.ensure(a.alpha.is_none(), "agent.alpha", "(given)", own)?;
        c.ensure(a.step_size.is_none(), "agent.step_size", "(given)", own)?;
        return Ok((StepSize::Constant, 0.0));
    }
    let step_size = a.step_size.unwrap_or(StepSize::Constant);
    let alpha = match (step_size, a.alpha) {
        (StepSize::Constant, Some(x)) => {
            c.ensure(x > 0.0 && x <= 1.0, "agent.alpha", x, "a number in (0, 1]")?;
            x
        }
        (StepSize::Constant, None) => {
            return Err(missing(
                c,
                "agent.alpha",
                "the step size, required with step_size = \"constant\"",
            ));
        }
        (StepSize::InverseCount, Some(x)) => {
            c.ensure(
                false,
                "agent.alpha",
                x,
                "absent with step_size = \"inverse_count\" (α is 1/N)",
            )?;
            x
        }
        (StepSize::InverseCount, None) => 0.0,
    };
    Ok((step_size, alpha))
}

/// γ, the ε schedule and the initial Q value.
fn check_numbers(c: &Check, a: &RawTabular) -> Result<(), ConfigError> {
    check_schedule(c, a.gamma, a.eps_start, a.eps_final, a.eps_decay_frames)?;
    let q0 = a.initial_q.unwrap_or(0.0);
    c.ensure(q0.is_finite(), "agent.initial_q", q0, "a finite number")
}

/// `agent.n`, for the n-step rules only.
fn steps(c: &Check, a: &RawTabular, rule: TdRule) -> Result<usize, ConfigError> {
    let n_step = matches!(
        rule,
        TdRule::NStepSarsa | TdRule::TreeBackup | TdRule::NStepQ
    );
    match (n_step, a.n) {
        (true, Some(n)) => {
            c.ensure(
                (1..=1000).contains(&n),
                "agent.n",
                n,
                "an integer in 1..=1000",
            )?;
            Ok(n as usize)
        }
        (true, None) => Err(missing(
            c,
            "agent.n",
            "the number of steps of n_step_sarsa, tree_backup and n_step_q",
        )),
        (false, Some(n)) => {
            c.ensure(
                false,
                "agent.n",
                n,
                "only with algorithm = \"n_step_sarsa\", \"tree_backup\" or \"n_step_q\"",
            )?;
            Ok(1)
        }
        (false, None) => Ok(1),
    }
}

/// The `[agent]` keys of a tabular TD learner.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTabular {
    alpha: Option<f64>,
    step_size: Option<crate::agent::StepSize>,
    gamma: f64,
    eps_start: f64,
    eps_final: f64,
    eps_decay_frames: u64,
    initial_q: Option<f64>,
    timeout_is_terminal: Option<bool>,
    n: Option<u64>,
    first_visit: Option<bool>,
    importance: Option<crate::agent::Importance>,
    buffer_size: Option<u64>,
}

impl LearnerSettings for TabularConfig {
    fn family(&self) -> &'static str {
        "tabular"
    }
    fn algorithm(&self) -> Option<String> {
        kit::val(&self.rule)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
    }
    fn agent_table(&self, _facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        tabular_table(self)
    }
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        // A Q table of f64, a visit count of u32 and a weight of f64 per (state, action),
        // and the transitions kept for sharing.
        let ns = facts.observation.as_ref().and_then(|s| s.n()).unwrap_or(1);
        let na = facts.actions.as_ref().and_then(|s| s.n()).unwrap_or(1);
        let kept = Replay::estimate_bytes(self.buffer_size, &[1], false);
        (ns * na * 20 + kept) as u64
    }
    fn memory_drivers(&self) -> String {
        "a Q table".to_string()
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = TabularAgent::new(self.clone(), c.observation, c.actions, c.seeds.exploration)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}

fn tabular_table(c: &TabularConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("step_size".into(), val(&c.step_size)?);
    if c.step_size == StepSize::Constant {
        t.insert("alpha".into(), Value::Float(c.alpha));
    }
    t.insert("gamma".into(), Value::Float(c.gamma));
    t.insert("eps_start".into(), Value::Float(c.eps_start));
    t.insert("eps_final".into(), Value::Float(c.eps_final));
    t.insert("eps_decay_frames".into(), int(c.eps_decay_frames));
    t.insert("initial_q".into(), Value::Float(c.initial_q));
    t.insert(
        "timeout_is_terminal".into(),
        Value::Boolean(c.timeout_is_terminal),
    );
    if matches!(
        c.rule,
        TdRule::NStepSarsa | TdRule::TreeBackup | TdRule::NStepQ
    ) {
        t.insert("n".into(), int(c.n));
    }
    if c.buffer_size > 0 {
        t.insert("buffer_size".into(), int(c.buffer_size));
    }
    if c.rule == TdRule::MonteCarlo {
        t.insert("first_visit".into(), Value::Boolean(c.first_visit));
        t.insert("importance".into(), val(&c.importance)?);
        if c.importance == Importance::Weighted {
            t.remove("step_size");
            t.remove("alpha");
        }
    }
    Ok(t)
}
