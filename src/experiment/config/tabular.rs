//! Resolution and validation of a variant with a tabular TD learner.

use super::raw::{Algorithm, RawLinear, RawTabular, RawVariant};
use super::resolve::{Check, assemble, refuse_sharing, resolve_common, resolve_sharing, spelled};
use super::{AgentConfig, ConfigError, InitWeights, Variant};
use crate::agent::{Importance, LinearConfig, StepSize, TabularConfig, TdRule};
use crate::sharing::{ShareMethod, SharingConfig};

/// A variant with a tabular TD learner.
pub(super) fn resolve_tabular(
    raw: RawVariant<RawTabular>,
    index: usize,
) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let env = &common.env;
    let rule = match raw.algorithm {
        Algorithm::QLearning => TdRule::QLearning,
        Algorithm::Sarsa => TdRule::Sarsa,
        Algorithm::NStepSarsa => TdRule::NStepSarsa,
        Algorithm::TreeBackup => TdRule::TreeBackup,
        Algorithm::NStepQ => TdRule::NStepQ,
        Algorithm::MonteCarlo => TdRule::MonteCarlo,
        _ => TdRule::ExpectedSarsa,
    };
    let agent = resolve_tabular_agent(&c, &raw.agent, rule)?;
    for space in [
        env.id.observation_space_with(&env.options()),
        env.action_space(),
    ]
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
        AgentConfig::Tabular(agent),
    ))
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

fn missing(c: &Check, key: &str, what: &str) -> ConfigError {
    ConfigError::Key {
        variant: c.variant.to_string(),
        key: key.into(),
        message: format!("missing: {what}"),
    }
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

/// γ and the ε schedule, shared by the tabular and tile-coded learners.
fn check_schedule(
    c: &Check,
    gamma: f64,
    eps_start: f64,
    eps_final: f64,
    eps_decay_frames: u64,
) -> Result<(), ConfigError> {
    c.ensure(
        (0.0..=1.0).contains(&gamma),
        "agent.gamma",
        gamma,
        "a number in [0, 1]",
    )?;
    c.ensure(
        (0.0..=1.0).contains(&eps_start),
        "agent.eps_start",
        eps_start,
        "a number in [0, 1]",
    )?;
    c.ensure(
        (0.0..=eps_start).contains(&eps_final),
        "agent.eps_final",
        eps_final,
        &format!("a number in [0, agent.eps_start ({eps_start})]"),
    )?;
    c.ensure(
        eps_decay_frames >= 1,
        "agent.eps_decay_frames",
        eps_decay_frames,
        "an integer ≥ 1",
    )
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

/// A variant with a tile-coded linear learner (vector observations, discrete actions).
pub(super) fn resolve_linear(
    raw: RawVariant<RawLinear>,
    index: usize,
) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let rule = match raw.algorithm {
        Algorithm::LinearQLearning => TdRule::QLearning,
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
        AgentConfig::Linear(agent),
    ))
}

/// The `[agent]` section of a tile-coded learner.
fn linear_agent(
    c: &Check,
    a: &RawLinear,
    env: &super::EnvConfig,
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
fn check_tiles(c: &Check, a: &RawLinear, env: &super::EnvConfig) -> Result<(), ConfigError> {
    let dim = env
        .id
        .observation_space_with(&env.options())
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
