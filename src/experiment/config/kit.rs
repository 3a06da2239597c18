//! The toolkit of every learner family's config section: the checks that name key, value
//! and what is allowed, the sections all variants share (counts, goal, env, sharing), and
//! the assembly of a [`Variant`].
//!
//! Invariant: a family parser that goes through [`resolve_common`] and [`assemble`] gets the
//! same checks, in the same order, as every other family.

pub(crate) use super::raw::*;
use super::types::{ConfigError, EnvConfig, Goal, InitWeights, ThesisRow, Variant};
use crate::agent::settings::AgentConfig;
use crate::discretize::thesis_tile_offsets;
use crate::env::Space;
use crate::sharing::{Occupancy, ReceivedPriority, SharingConfig};

/// What a family parser gives back: the variant, and a key it was given but did not use
/// (refused unless some variant of the file uses it).
#[derive(Debug)]
pub struct Parsed {
    /// The resolved variant.
    pub variant: Variant,
    /// A key given to this variant that its settings leave unused (e.g. `agent.per`).
    pub unused: Option<&'static str>,
}

impl From<Variant> for Parsed {
    fn from(variant: Variant) -> Self {
        Parsed {
            variant,
            unused: None,
        }
    }
}

/// The merged variant table read as a [`RawVariant`] with the family's `[agent]` keys `A`;
/// an unknown key or a wrong type names its dotted path.
pub(crate) fn deserialize<A: serde::de::DeserializeOwned>(
    table: toml::Table,
) -> Result<RawVariant<A>, ConfigError> {
    let vname = table
        .get("name")
        .and_then(|n| n.as_str())
        .unwrap_or_default()
        .to_string();
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| ConfigError::Key {
            variant: vname,
            key: e.path().to_string(),
            message: e.into_inner().message().to_string(),
        },
    )
}

/// A value as a TOML value (for the TOML writers).
pub(crate) fn val<T: serde::Serialize + ?Sized>(x: &T) -> Result<toml::Value, toml::ser::Error> {
    toml::Value::try_from(x)
}

/// An integer as a TOML value (saturating at `i64::MAX`).
pub(crate) fn int(x: impl TryInto<i64>) -> toml::Value {
    toml::Value::Integer(x.try_into().unwrap_or(i64::MAX))
}

/// A config struct as a table, every field written.
pub(crate) fn struct_table<T: serde::Serialize>(x: &T) -> Result<toml::Table, toml::ser::Error> {
    match val(x)? {
        toml::Value::Table(t) => Ok(t),
        _ => Ok(toml::Table::new()),
    }
}

/// γ and the ε schedule, shared by the tabular and tile-coded learners.
pub(crate) fn check_schedule(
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

/// `agent.schedule_steps`: required (≥ 1) when a schedule named by `schedules` is linear,
/// refused otherwise (PPO's and DQN's learning-rate schedules).
pub(crate) fn schedule_steps(
    c: &Check,
    steps: Option<u64>,
    linear: bool,
    schedules: &str,
) -> Result<Option<u64>, ConfigError> {
    match steps {
        Some(n) => c.ensure(
            linear && n >= 1,
            "agent.schedule_steps",
            n,
            &format!("an integer ≥ 1, only with a \"linear\" {schedules}"),
        )?,
        None => c.ensure(
            !linear,
            "agent.schedule_steps",
            "(absent)",
            "the env steps a linear schedule reaches 0 at (SB3's total_timesteps)",
        )?,
    }
    Ok(steps)
}

/// A required key that is missing.
pub(crate) fn missing(c: &Check, key: &str, what: &str) -> ConfigError {
    ConfigError::Key {
        variant: c.variant.to_string(),
        key: key.into(),
        message: format!("missing: {what}"),
    }
}

/// Observation and action widths a learner's memory estimate uses (1 each when unknown).
pub(crate) fn widths(facts: &crate::agent::settings::VariantFacts<'_>) -> (usize, usize) {
    let o = facts.observation.as_ref().map_or(1, |s| s.flat_dim());
    let a = facts
        .actions
        .as_ref()
        .map_or(1, |s| s.n().unwrap_or(s.flat_dim()));
    (o, a)
}

/// Parameters of an MLP with these sizes.
pub(crate) fn mlp_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

/// `agent.hidden`: 1 to 8 layers of 1 to 4096 units (`default` when absent).
pub(crate) fn hidden(
    c: &Check,
    h: &Option<Vec<u64>>,
    default: &[usize],
) -> Result<Vec<usize>, ConfigError> {
    let Some(h) = h else {
        return Ok(default.to_vec());
    };
    c.ensure(
        !h.is_empty() && h.len() <= 8 && h.iter().all(|x| (1..=4096).contains(x)),
        "agent.hidden",
        format!("{h:?}"),
        "1 to 8 layer sizes, each in 1..=4096",
    )?;
    Ok(h.iter().map(|x| *x as usize).collect())
}

/// `agent.batch_size` and `agent.buffer_size` of a replay learner (defaults given),
/// batch in 1..=65536 and buffer from the batch to 10⁸.
pub(crate) fn replay_sizes(
    c: &Check,
    batch: Option<u64>,
    buffer: Option<u64>,
    default: (usize, usize),
) -> Result<(usize, usize), ConfigError> {
    let batch = batch.unwrap_or(default.0 as u64);
    c.ensure(
        (1..=65_536).contains(&batch),
        "agent.batch_size",
        batch,
        "an integer in 1..=65536",
    )?;
    let buffer = buffer.unwrap_or(default.1 as u64);
    c.ensure(
        buffer >= batch && buffer <= 100_000_000,
        "agent.buffer_size",
        buffer,
        &format!("an integer from agent.batch_size ({batch}) to 100000000"),
    )?;
    Ok((batch as usize, buffer as usize))
}

/// A soft-update rate τ in (0, 1].
/// The exploration-noise keys of DDPG and TD3: `agent.noise` ("gaussian" or
/// "ornstein_uhlenbeck"), `agent.noise_std` (≥ 0) and `agent.ou_theta` (> 0, only with
/// OU noise); `defaults` are (kind, σ, θ).
pub(crate) fn exploration_noise(
    c: &Check,
    raw: (Option<crate::agent::Noise>, Option<f64>, Option<f64>),
    defaults: (crate::agent::Noise, f64, f64),
) -> Result<(crate::agent::Noise, f64, f64), ConfigError> {
    let kind = raw.0.unwrap_or(defaults.0);
    let sd = raw.1.unwrap_or(defaults.1);
    c.ensure(
        sd >= 0.0 && sd.is_finite(),
        "agent.noise_std",
        sd,
        "a number ≥ 0",
    )?;
    let theta = match raw.2 {
        None => defaults.2,
        Some(t) => {
            c.ensure(
                kind == crate::agent::Noise::OrnsteinUhlenbeck,
                "agent.ou_theta",
                t,
                "only with agent.noise = \"ornstein_uhlenbeck\"",
            )?;
            positive(c, "agent.ou_theta", t)?
        }
    };
    Ok((kind, sd, theta))
}

pub(crate) fn soft_tau(c: &Check, tau: f64) -> Result<f64, ConfigError> {
    c.ensure(
        tau > 0.0 && tau <= 1.0,
        "agent.tau",
        tau,
        "a number in (0, 1]",
    )?;
    Ok(tau)
}

/// Bytes of a continuous off-policy learner: `[s | a]` replay at capacity, an actor of
/// `actor_out` outputs and `critics` critics, each with a target copy and Adam's two moments,
/// and the activations of a batch.
pub(crate) fn box_memory(
    buffer: usize,
    batch: usize,
    hidden: &[usize],
    (o, a): (usize, usize),
    (actor_out, critics): (usize, usize),
) -> u64 {
    let replay = crate::replay::Replay::estimate_bytes(buffer, &[o + a], false);
    let actor = mlp_params(&[&[o][..], hidden, &[actor_out]].concat());
    let critic = mlp_params(&[&[o + a][..], hidden, &[1]].concat()) * critics;
    let acts: usize = hidden.iter().sum::<usize>() * batch * 4 * (2 + 2 * critics);
    (replay + (actor + critic) * 5 * 4 + acts) as u64
}

/// Parses a variant of a continuous-action replay learner (DDPG, TD3, SAC): vector
/// observations and Box actions required, Naive or Focused ES over `[s | a]` rows, the
/// `[agent]` section resolved by `settings`; `name` names the algorithm in messages.
pub(crate) fn parse_box_variant<A, S>(
    table: toml::Table,
    index: usize,
    name: &str,
    settings: impl FnOnce(&Check, &A) -> Result<S, ConfigError>,
) -> Result<Parsed, ConfigError>
where
    A: serde::de::DeserializeOwned,
    S: crate::agent::LearnerSettings,
{
    let raw: RawVariant<A> = deserialize(table)?;
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    vector_observations(&c, &common.env, name)?;
    let (obs, act) = spaces(&common.env);
    c.ensure(
        act.as_ref().is_none_or(|s| matches!(s, Space::Box { .. })),
        "env.id",
        spelled(&common.env.id),
        &format!("an environment with continuous (Box) actions for {name}, e.g. Pendulum-v1"),
    )?;
    let cfg = settings(&c, &raw.agent)?;
    // The grid aggregates the state and the action: one variable each.
    let dim = obs.zip(act).map(|(o, a)| o.flat_dim() + a.flat_dim());
    let sharing = naive_or_focused(&c, raw.sharing.as_ref(), dim, &format!(" for {name}"))?;
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        crate::agent::InitWeights::Independent,
        crate::agent::AgentConfig::new(cfg),
    )
    .into())
}

/// A finite number > 0.
pub(crate) fn positive(c: &Check, key: &str, x: f64) -> Result<f64, ConfigError> {
    c.ensure(x > 0.0 && x.is_finite(), key, x, "a number > 0")?;
    Ok(x)
}

/// A number in [0, 1].
pub(crate) fn unit(c: &Check, key: &str, x: f64) -> Result<f64, ConfigError> {
    c.ensure((0.0..=1.0).contains(&x), key, x, "a number in [0, 1]")?;
    Ok(x)
}

/// The spaces of the variant's env (`None` for `custom`).
pub(crate) fn spaces(env: &EnvConfig) -> (Option<Space>, Option<Space>) {
    (env.observation_space(), env.action_space())
}

/// Refuses an environment whose observations are not vectors (`who` needs them).
pub(crate) fn vector_observations(
    c: &Check,
    env: &EnvConfig,
    who: &str,
) -> Result<(), ConfigError> {
    let (obs, _) = spaces(env);
    c.ensure(
        obs.as_ref().is_none_or(|s| s.vector_dim().is_some()),
        "env.id",
        spelled(&env.id),
        &format!("an environment with vector observations for {who}"),
    )
}

pub(crate) struct Check<'a> {
    pub(crate) variant: &'a str,
}

impl Check<'_> {
    pub(crate) fn ensure(
        &self,
        ok: bool,
        key: &str,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError::Range {
                variant: self.variant.to_string(),
                key: key.to_string(),
                value: value.to_string(),
                allowed: allowed.to_string(),
            })
        }
    }
}

/// A value as the config file spells it (`"nature_cnn"`, not `NatureCnn`).
pub(crate) fn spelled<T: serde::Serialize>(x: &T) -> String {
    match toml::Value::try_from(x) {
        Ok(toml::Value::String(s)) => format!("\"{s}\""),
        Ok(v) => v.to_string(),
        Err(_) => "(unprintable)".into(),
    }
}

/// The thesis's figures must be finite and ≥ 0 (they are counts and episode numbers).
pub(crate) fn check_thesis(c: &Check, t: &ThesisRow) -> Result<(), ConfigError> {
    let figures = [
        ("thesis.mean", t.mean),
        ("thesis.std", t.std),
        ("thesis.q1", t.q1),
        ("thesis.median", t.median),
        ("thesis.q3", t.q3),
    ];
    for (key, v) in figures {
        if let Some(x) = v {
            c.ensure(x.is_finite() && x >= 0.0, key, x, "a finite number ≥ 0")?;
        }
    }
    Ok(())
}

/// What every variant has, whatever its learner: counts, goal and environment.
pub(crate) struct Common {
    trials: usize,
    agents: usize,
    pub(crate) env: EnvConfig,
    goal: Goal,
}

/// `trials`, `agents`, `thesis`, `[goal]` and `[env]`.
pub(crate) fn resolve_common<A>(c: &Check, raw: &RawVariant<A>) -> Result<Common, ConfigError> {
    let (trials, mut agents) = resolve_counts(c, raw)?;
    if let Some(t) = &raw.thesis {
        check_thesis(c, t)?;
    }
    let env = resolve_env(c, &raw.env)?;
    match env.game.as_ref().map(|g| (g, g.agents())) {
        // Every player of a game is an agent of the trial.
        Some((g, Some(players))) => {
            agents = raw.agents.map_or(players, |a| a as usize);
            c.ensure(
                agents == players,
                "agents",
                agents,
                &format!("{players} (the players of {}), or absent", g.name()),
            )?;
        }
        Some((g, None)) => c.ensure(
            raw.agents.is_some(),
            "agents",
            "(absent)",
            &format!(
                "the number of {}'s agents (checked when the game is built)",
                g.name()
            ),
        )?,
        None => {}
    }
    Ok(Common {
        trials,
        agents,
        goal: resolve_goal(c, &raw.goal)?,
        env,
    })
}

/// Refuses a `[sharing]` section other than `method = "none"` for a learner that cannot
/// share (`allowed` says why).
pub(crate) fn refuse_sharing<A>(
    c: &Check,
    raw: &RawVariant<A>,
    allowed: &str,
) -> Result<(), ConfigError> {
    let method = raw.sharing.as_ref().map(|s| s.method);
    c.ensure(
        method.is_none_or(|m| m == crate::sharing::ShareMethod::None),
        "sharing.method",
        method.map_or(String::new(), |m| spelled(&m)),
        allowed,
    )
}

/// The variant from its resolved parts.
pub(crate) fn assemble<A>(
    raw: &RawVariant<A>,
    index: usize,
    common: Common,
    sharing: SharingConfig,
    init_weights: InitWeights,
    agent: AgentConfig,
) -> Variant {
    Variant {
        name: raw.name.clone(),
        agents: common.agents,
        baseline: raw.baseline.clone(),
        thesis: raw.thesis.clone(),
        sharing,
        index,
        description: raw.description.clone(),
        trials: common.trials,
        compat: raw.compat,
        env: common.env,
        goal: common.goal,
        init_weights,
        agent,
        team: Vec::new(),
    }
}

/// `trials` and `agents`.
pub(crate) fn resolve_counts<A>(
    c: &Check,
    raw: &RawVariant<A>,
) -> Result<(usize, usize), ConfigError> {
    c.ensure(raw.trials >= 1, "trials", raw.trials, "an integer ≥ 1")?;
    c.ensure(
        raw.trials <= super::types::MAX_TRIALS,
        "trials",
        raw.trials,
        "at most 1000000",
    )?;
    let agents = raw.agents.unwrap_or(1);
    c.ensure(
        (1..=64).contains(&agents),
        "agents",
        agents,
        "an integer in 1..=64",
    )?;
    Ok((raw.trials as usize, agents as usize))
}

/// The `[goal]` section.
pub(crate) fn resolve_goal(c: &Check, g: &RawGoal) -> Result<Goal, ConfigError> {
    c.ensure(g.window >= 1, "goal.window", g.window, "an integer ≥ 1")?;
    c.ensure(
        g.max_episodes >= 1,
        "goal.max_episodes",
        g.max_episodes,
        "an integer ≥ 1",
    )?;
    c.ensure(
        g.window <= g.max_episodes,
        "goal.window",
        g.window,
        &format!("at most goal.max_episodes ({})", g.max_episodes),
    )?;
    c.ensure(
        g.bound.is_finite(),
        "goal.bound",
        g.bound,
        "a finite number",
    )?;
    if let Some(m) = g.max_steps {
        c.ensure(
            m >= 1,
            "goal.max_steps",
            m,
            "an integer ≥ 1 (env steps per agent)",
        )?;
    }
    Ok(Goal {
        window: g.window as usize,
        bound: g.bound,
        max_episodes: g.max_episodes as usize,
        max_steps: g.max_steps,
    })
}

/// The `[env]` section.
pub(crate) fn resolve_env(c: &Check, raw: &RawEnv) -> Result<EnvConfig, ConfigError> {
    let (id, gymnasium, game) = env_id(c, raw)?;
    let e = RawEnvResolved { id, raw };
    let default_steps = match &game {
        Some(g) => g.default_max_steps(),
        None => e.id.default_max_steps(),
    };
    let max_steps = e.raw.max_episode_steps.or(default_steps.map(|m| m as u64));
    if let Some(m) = max_steps {
        c.ensure(m >= 1, "env.max_episode_steps", m, "an integer ≥ 1")?;
    }
    check_env_options(c, &e)?;
    check_action_bins(c, &e)?;
    let (state_bins, state_bounds) = state_aggregation(c, &e, game.as_ref())?;
    let seeding = e.raw.seeding.unwrap_or_default();
    Ok(EnvConfig {
        id: e.id,
        max_episode_steps: max_steps.map(|m| m as usize),
        is_slippery: e.raw.is_slippery,
        map: e.raw.map.clone(),
        action_bins: e.raw.action_bins.map(|k| k as usize),
        state_bins,
        state_bounds,
        seeding,
        gymnasium,
        layout: e.raw.layout,
        game,
    })
}

/// `env.id`'s resolution: the id it runs as, a Gymnasium id, a Markov game.
type ResolvedId = (
    crate::env::EnvId,
    Option<String>,
    Option<crate::env::game::GameId>,
);

/// `env.id`: a registered environment, `custom`, `gymnasium:<id>` or a Markov game's id.
fn env_id(c: &Check, raw: &RawEnv) -> Result<ResolvedId, ConfigError> {
    use crate::env::game::GameId;
    Ok(match &raw.id {
        RawEnvId::Known(id) => (*id, None, None),
        RawEnvId::Named(s) if GameId::claims(s) => match GameId::parse(s) {
            Ok(g) => (crate::env::EnvId::Custom, None, Some(g)),
            Err(e) => return Err(refuse(c, "env.id", format!("\"{s}\""), &e.to_string())),
        },
        RawEnvId::Named(s) => match s.strip_prefix("gymnasium:") {
            Some(g) if !g.is_empty() && g.len() <= 200 => {
                (crate::env::EnvId::Custom, Some(g.to_string()), None)
            }
            _ => {
                return Err(ConfigError::Range {
                    variant: c.variant.to_string(),
                    key: "env.id".into(),
                    value: format!("\"{s}\""),
                    allowed: format!(
                        "one of {}, a Markov game (\"Foraging-8x8-2p-2f-v3\"), or \
                         \"gymnasium:<id>\" (from Python)",
                        crate::env::registry::names()
                    ),
                });
            }
        },
    })
}

/// The options only some environments take, Gymnasium's seeding, and the options the
/// environment itself checks (a FrozenLake map).
fn check_env_options(c: &Check, e: &RawEnvResolved) -> Result<(), ConfigError> {
    use crate::env::EnvOption;
    c.ensure(
        e.raw.is_slippery.is_none() || e.id.takes(EnvOption::IsSlippery),
        "env.is_slippery",
        "(given)",
        "only for FrozenLake",
    )?;
    c.ensure(
        e.raw.map.is_none() || e.id.takes(EnvOption::Map),
        "env.map",
        "(given)",
        "only for FrozenLake",
    )?;
    let seeding = e.raw.seeding.unwrap_or_default();
    c.ensure(
        seeding == super::types::Seeding::Maces
            || e.id.is_classic_control()
            || e.id.observation_space().is_some_and(|o| o.n().is_some()),
        "env.seeding",
        "\"gymnasium\"",
        "\"maces\" for this environment (Gymnasium's seeding is for classic control and toy text)",
    )?;
    c.ensure(
        e.raw.layout.is_none() || e.id.takes(EnvOption::Layout),
        "env.layout",
        "(given)",
        "only for FindTheGoal",
    )?;
    let opts = crate::env::EnvOptions {
        is_slippery: e.raw.is_slippery,
        map: e.raw.map.clone(),
        gymnasium_seeding: seeding == super::types::Seeding::Gymnasium,
        layout: e.raw.layout.unwrap_or_default(),
    };
    match e.id.check_options(&opts) {
        Ok(()) => {}
        Err(err @ crate::env::EnvError::Map(_)) => c.ensure(
            false,
            "env.map",
            format!("{:?}", e.raw.map.as_deref().unwrap_or(&[])),
            &err.to_string(),
        )?,
        Err(err) => c.ensure(false, "env", e.id.name(), &err.to_string())?,
    }
    Ok(())
}

/// `env.state_bins` and `env.state_bounds`: a Box observation of known shape, a bin count
/// (≥ 1) per variable, bounds from the space or given where it has none, at most
/// [`crate::discretize::MAX_AGGREGATED_CELLS`] cells.
#[allow(clippy::type_complexity)]
fn state_aggregation(
    c: &Check,
    e: &RawEnvResolved,
    game: Option<&crate::env::game::GameId>,
) -> Result<(Option<Vec<usize>>, Option<Vec<(f32, f32)>>), ConfigError> {
    let Some(spec) = &e.raw.state_bins else {
        if let Some(b) = &e.raw.state_bounds {
            return Err(refuse(
                c,
                "env.state_bounds",
                format!("{b:?}"),
                "only with env.state_bins",
            ));
        }
        return Ok((None, None));
    };
    let space = match game {
        Some(g) => g.spaces().map(|s| s.0),
        None => {
            e.id.observation_space_with(&crate::env::EnvOptions::default())
        }
    }
    .filter(|s| s.n().is_none() && s.shape().len() == 1);
    let Some(space) = space else {
        return Err(refuse(
            c,
            "env.state_bins",
            spelled_bins(spec),
            "only for a built-in environment with vector (Box) observations",
        ));
    };
    let dim = space.flat_dim();
    let bins: Vec<usize> = match spec {
        BinsSpec::All(b) => vec![*b as usize; dim],
        BinsSpec::Each(v) => v.iter().map(|b| *b as usize).collect(),
    };
    if bins.len() != dim || bins.contains(&0) {
        return Err(refuse(
            c,
            "env.state_bins",
            spelled_bins(spec),
            &format!("an integer ≥ 1, or a list of {dim} of them (one per observation variable)"),
        ));
    }
    let bounds: Vec<(f32, f32)> = match &e.raw.state_bounds {
        Some(b) => {
            let ok = b.len() == dim
                && b.iter()
                    .all(|[l, h]| l.is_finite() && h.is_finite() && l < h);
            if !ok {
                return Err(refuse(
                    c,
                    "env.state_bounds",
                    format!("{b:?}"),
                    &format!("{dim} pairs [low, high] of finite numbers, low < high"),
                ));
            }
            b.iter().map(|[l, h]| (*l as f32, *h as f32)).collect()
        }
        None => {
            let b = space.bounds();
            if let Some(v) = b
                .iter()
                .position(|(l, h)| !(l.is_finite() && h.is_finite()))
            {
                return Err(refuse(
                    c,
                    "env.state_bounds",
                    "(absent)".into(),
                    &format!(
                        "{dim} pairs [low, high]: observation variable {v} of {} is unbounded",
                        e.id.name()
                    ),
                ));
            }
            b
        }
    };
    let cells = bins.iter().try_fold(1u64, |n, &b| n.checked_mul(b as u64));
    if cells.is_none_or(|n| n > crate::discretize::MAX_AGGREGATED_CELLS) {
        return Err(refuse(
            c,
            "env.state_bins",
            spelled_bins(spec),
            "at most 2^24 cells in all (the product of the bins)",
        ));
    }
    Ok((Some(bins), Some(bounds)))
}

fn refuse(c: &Check, key: &str, value: String, allowed: &str) -> ConfigError {
    ConfigError::Range {
        variant: c.variant.to_string(),
        key: key.to_string(),
        value,
        allowed: allowed.to_string(),
    }
}

fn spelled_bins(spec: &BinsSpec) -> String {
    match spec {
        BinsSpec::All(b) => b.to_string(),
        BinsSpec::Each(v) => format!("{v:?}"),
    }
}

/// `env.action_bins`: only for a continuous action box, at most 256 actions in all.
fn check_action_bins(c: &Check, e: &RawEnvResolved) -> Result<(), ConfigError> {
    if let Some(k) = e.raw.action_bins {
        let dims = match e.id.action_space() {
            Some(crate::env::Space::Box { shape, .. }) => Some(shape.iter().product::<usize>()),
            Some(_) => None,
            None => Some(1),
        };
        c.ensure(
            dims.is_some(),
            "env.action_bins",
            k,
            "only for an environment with continuous (Box) actions",
        )?;
        let n = dims
            .and_then(|d| k.checked_pow(d as u32))
            .unwrap_or(u64::MAX);
        c.ensure(
            k >= 2 && n <= 256,
            "env.action_bins",
            k,
            "an integer ≥ 2 whose power by the action dimensions is at most 256",
        )?;
    }
    Ok(())
}

/// A raw `[env]` section with its id resolved.
struct RawEnvResolved<'a> {
    id: crate::env::EnvId,
    raw: &'a RawEnv,
}

/// The `[sharing]` section of a learner without prioritized replay: none, or Naive or
/// Focused ES over rows of `dim` values; `for_whom` ends the error's allowed text (e.g.
/// `" for DDPG"`).
pub(crate) fn naive_or_focused(
    c: &Check,
    sharing: Option<&RawSharing>,
    dim: Option<usize>,
    for_whom: &str,
) -> Result<SharingConfig, ConfigError> {
    use crate::sharing::ShareMethod;
    match sharing.filter(|s| s.method != ShareMethod::None) {
        None => Ok(SharingConfig::none()),
        Some(sh) => {
            c.ensure(
                matches!(sh.method, ShareMethod::Naive | ShareMethod::Focused),
                "sharing.method",
                spelled(&sh.method),
                &format!(
                    "\"naive\" or \"focused\"{for_whom} (the prioritized methods need prioritized replay)"
                ),
            )?;
            resolve_sharing(c, sh, dim, false, false)
        }
    }
}

pub(crate) fn resolve_sharing(
    c: &Check,
    sh: &RawSharing,
    dim: Option<usize>,
    image: bool,
    prioritized: bool,
) -> Result<SharingConfig, ConfigError> {
    let kappa = sh.kappa.unwrap_or(128);
    c.ensure(
        (1..=1_000_000).contains(&kappa),
        "sharing.kappa",
        kappa,
        "an integer in 1..=1000000",
    )?;
    let zeta = sh.zeta.unwrap_or(10);
    if let Some(r) = sh.zeta_relative {
        c.ensure(
            (0.0..=1000.0).contains(&r),
            "sharing.zeta_relative",
            r,
            "a number in 0..=1000 (times the requester's mean count per non-empty cell)",
        )?;
    }
    if let Some(a) = sh.max_age {
        c.ensure(
            (1..=100_000_000).contains(&a),
            "sharing.max_age",
            a,
            "an integer in 1..=100000000 (the newest experiences of a teacher's buffer it draws from)",
        )?;
    }
    c.ensure(
        sh.age_unit.is_none() || sh.max_age.is_some(),
        "sharing.age_unit",
        "(given)",
        "only with sharing.max_age (what its ages count)",
    )?;
    if let Some(d) = sh.age_decay {
        c.ensure(
            d > 0.0 && d <= 1.0,
            "sharing.age_decay",
            d,
            "a number in (0, 1]: a received experience a steps old weighs age_decay^a",
        )?;
        c.ensure(
            sh.method != crate::sharing::ShareMethod::None,
            "sharing.age_decay",
            d,
            "only with a sharing method (it weighs received experiences)",
        )?;
    }
    c.ensure(
        sh.method != crate::sharing::ShareMethod::Seac,
        "sharing.method",
        "seac",
        "a method that sends experiences (SEAC shares rollouts: algorithm = \"a2c\" or \"actor_critic\" in a game)",
    )?;
    c.ensure(
        sh.seac_coef.is_none(),
        "sharing.seac_coef",
        "(given)",
        "only with sharing.method = \"seac\"",
    )?;
    let relay = relay(c, sh)?;
    let (occupancy, hash_bits, hash_tables) = occupancy(c, sh, image)?;
    let bins = sharing_bins(c, sh, dim, image)?;
    check_bounds(c, sh, dim)?;
    let tile_offsets = tile_offsets(c, sh)?;
    if sh.method.is_prioritized() {
        c.ensure(
            prioritized,
            "sharing.method",
            spelled(&sh.method),
            "prioritized methods need agent.prioritized = true",
        )?;
    }
    Ok(SharingConfig {
        method: sh.method,
        kappa: kappa as usize,
        zeta: zeta as usize,
        zeta_relative: sh.zeta_relative,
        occupancy,
        hash_bits: hash_bits as usize,
        hash_tables: hash_tables as usize,
        bins,
        bounds: sh.bounds.clone(),
        tile_offsets,
        dedup_tiles: sh.dedup_tiles.unwrap_or(false),
        per_cell: sh.per_cell.unwrap_or(false),
        fasterrl_draws: sh.fasterrl_draws.unwrap_or(false),
        received_priority: sh.received_priority.unwrap_or(ReceivedPriority::Teacher),
        completion_lag: sh.completion_lag.unwrap_or(false),
        finished_teach: sh.finished_teach.unwrap_or(true),
        skip_known: sh.skip_known.unwrap_or(false),
        max_age: sh.max_age.map(|a| a as usize),
        age_unit: sh.age_unit.unwrap_or_default(),
        age_decay: sh.age_decay,
        relay,
        seac_coef: None,
    })
}

/// SUPER's keys: `sharing.super_mode`, `sharing.bandwidth` and `sharing.super_window`, only
/// with `sharing.method = "super"` (which relays new experiences, so it takes no max_age).
fn relay(
    c: &Check,
    sh: &RawSharing,
) -> Result<Option<crate::sharing::relay::RelayConfig>, ConfigError> {
    use crate::sharing::ShareMethod;
    use crate::sharing::relay::RelayConfig;
    let given = [
        ("sharing.super_mode", sh.super_mode.is_some()),
        ("sharing.bandwidth", sh.bandwidth.is_some()),
        ("sharing.super_window", sh.super_window.is_some()),
    ];
    if sh.method != ShareMethod::Super {
        for (key, set) in given {
            c.ensure(!set, key, "(given)", "only with sharing.method = \"super\"")?;
        }
        return Ok(None);
    }
    c.ensure(
        sh.max_age.is_none(),
        "sharing.max_age",
        "(given)",
        "not with sharing.method = \"super\", which relays only each round's new experiences",
    )?;
    let d = RelayConfig::default();
    let bandwidth = sh.bandwidth.unwrap_or(d.bandwidth);
    c.ensure(
        bandwidth > 0.0 && bandwidth <= 1.0,
        "sharing.bandwidth",
        bandwidth,
        "a number in (0, 1]: the fraction of new experiences relayed",
    )?;
    let window = sh.super_window.unwrap_or(d.window as u64);
    c.ensure(
        (1..=10_000_000).contains(&window),
        "sharing.super_window",
        window,
        "an integer in 1..=10000000 (recent TD errors that set the threshold)",
    )?;
    Ok(Some(RelayConfig {
        mode: sh.super_mode.unwrap_or_default(),
        bandwidth,
        window: window as usize,
    }))
}

/// `sharing.occupancy` and its keys: the hash's bits and tables (SimHash only), tile
/// coding (the grid only), no pairwise distances over images.
fn occupancy(
    c: &Check,
    sh: &RawSharing,
    image: bool,
) -> Result<(Occupancy, u64, u64), ConfigError> {
    let occupancy = sh.occupancy.unwrap_or_default();
    let simhash = occupancy == Occupancy::Simhash;
    for (key, given) in [("hash_bits", sh.hash_bits), ("hash_tables", sh.hash_tables)] {
        c.ensure(
            simhash || given.is_none(),
            &format!("sharing.{key}"),
            given.unwrap_or(0),
            "only with sharing.occupancy = \"simhash\"",
        )?;
    }
    let hash_bits = sh.hash_bits.unwrap_or(8);
    c.ensure(
        (1..=24).contains(&hash_bits),
        "sharing.hash_bits",
        hash_bits,
        "an integer in 1..=24",
    )?;
    let hash_tables = sh.hash_tables.unwrap_or(1);
    c.ensure(
        (1..=64).contains(&hash_tables),
        "sharing.hash_tables",
        hash_tables,
        "an integer in 1..=64",
    )?;
    c.ensure(
        occupancy == Occupancy::Grid
            || (sh.tilings.is_none_or(|t| t == 1)
                && sh.tile_offsets.as_ref().is_none_or(|o| o[..] == [0.0])),
        "sharing.occupancy",
        spelled(&occupancy),
        "\"grid\" with sharing.tilings or sharing.tile_offsets (tile coding is the grid's)",
    )?;
    c.ensure(
        occupancy != Occupancy::Pairwise || !image,
        "sharing.occupancy",
        spelled(&occupancy),
        "\"grid\" or \"simhash\" for image observations",
    )?;
    Ok((occupancy, hash_bits, hash_tables))
}

/// `sharing.bins`: one count per variable (one for all of a custom env's).
fn sharing_bins(
    c: &Check,
    sh: &RawSharing,
    dim: Option<usize>,
    image: bool,
) -> Result<Vec<usize>, ConfigError> {
    let bins: Vec<usize> = match &sh.bins {
        None => vec![if image { 5 } else { 10 }; dim.unwrap_or(1)],
        Some(BinsSpec::All(b)) => vec![*b as usize; dim.unwrap_or(1)],
        Some(BinsSpec::Each(v)) => {
            c.ensure(
                dim.is_none_or(|d| v.len() == d),
                "sharing.bins",
                format!("{v:?}"),
                &format!("one count per observation variable ({})", dim.unwrap_or(0)),
            )?;
            v.iter().map(|b| *b as usize).collect()
        }
    };
    for (i, b) in bins.iter().enumerate() {
        c.ensure(
            (1..=1000).contains(b),
            &format!("sharing.bins[{i}]"),
            b,
            "an integer in 1..=1000",
        )?;
    }
    let cells: f64 = bins.iter().map(|b| *b as f64).product();
    c.ensure(
        cells < 1e15,
        "sharing.bins",
        format!("{bins:?}"),
        "fewer than 1e15 joint cells",
    )?;
    Ok(bins)
}

/// `sharing.bounds`: one finite [low, high] per variable.
fn check_bounds(c: &Check, sh: &RawSharing, dim: Option<usize>) -> Result<(), ConfigError> {
    if let Some(bounds) = &sh.bounds {
        c.ensure(
            dim.is_none_or(|d| bounds.len() == d),
            "sharing.bounds",
            format!("{bounds:?}"),
            &format!(
                "one [low, high] per observation variable ({})",
                dim.unwrap_or(0)
            ),
        )?;
        for (i, (lo, hi)) in bounds.iter().enumerate() {
            c.ensure(
                lo < hi && lo.is_finite() && hi.is_finite(),
                &format!("sharing.bounds[{i}]"),
                format!("[{lo}, {hi}]"),
                "finite low < high",
            )?;
        }
    }
    Ok(())
}

/// `sharing.tilings` (the thesis's sets) or explicit `sharing.tile_offsets`.
fn tile_offsets(c: &Check, sh: &RawSharing) -> Result<Vec<f64>, ConfigError> {
    Ok(match (&sh.tile_offsets, sh.tilings) {
        (Some(_), Some(_)) => {
            return Err(ConfigError::Range {
                variant: c.variant.to_string(),
                key: "sharing.tilings".into(),
                value: "(with sharing.tile_offsets)".into(),
                allowed: "give either tilings or tile_offsets, not both".into(),
            });
        }
        (Some(o), None) => {
            c.ensure(
                !o.is_empty() && o.len() <= 256,
                "sharing.tile_offsets",
                format!("{o:?}"),
                "1 to 256 offsets",
            )?;
            for (i, x) in o.iter().enumerate() {
                c.ensure(
                    x.abs() <= 1.0,
                    &format!("sharing.tile_offsets[{i}]"),
                    x,
                    "a fraction of the range in [-1, 1]",
                )?;
            }
            o.clone()
        }
        (None, t) => {
            let t = t.unwrap_or(1);
            match thesis_tile_offsets(t as usize) {
                Some(o) => o,
                None => {
                    return Err(ConfigError::Range {
                        variant: c.variant.to_string(),
                        key: "sharing.tilings".into(),
                        value: t.to_string(),
                        allowed: "1, 5, 11, 21 or 41 (the thesis's offset sets), or give sharing.tile_offsets".into(),
                    });
                }
            }
        }
    })
}

/// Resolves a variant for a learner family defined outside the crate, whose `[agent]` keys
/// are those of `A`: counts, goal, environment and sharing get every family's checks
/// (Naive and Focused ES over the observation variables; the prioritized methods need
/// prioritized replay and are refused), then `settings` makes the learner's settings from
/// the keys (its `Err` is reported against the `agent` key).
///
/// ```
/// use maces::agent::{AgentConfig, Family, registry::from_json_as};
/// use maces::experiment::{ConfigError, Experiment, Parsed, resolve_variant};
/// # use maces::agent::{BuildContext, BuildError, Learner, LearnerSettings, VariantFacts};
/// #[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
/// struct Keys { greed: f64 }
/// # impl LearnerSettings for Keys {
/// #     fn family(&self) -> &'static str { "greedy-doc" }
/// #     fn algorithm(&self) -> Option<String> { Some("greedy_doc".into()) }
/// #     fn agent_table(&self, _: &VariantFacts<'_>) -> Result<toml::Table, toml::ser::Error> {
/// #         toml::Table::try_from(self) }
/// #     fn memory_bytes(&self, _: &VariantFacts<'_>) -> u64 { 0 }
/// #     fn memory_drivers(&self) -> String { String::new() }
/// #     fn build(&self, _: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
/// #         Err(BuildError::Unfit("a doc example".into())) }
/// # }
/// fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
///     resolve_variant(table, index, |k: &Keys| {
///         if (0.0..=1.0).contains(&k.greed) { Ok(AgentConfig::new(k.clone())) }
///         else { Err(format!("greed = {} is not in [0, 1]", k.greed)) }
///     })
/// }
/// maces::agent::register(Family {
///     name: "greedy-doc",
///     algorithms: &["greedy_doc"],
///     parse,
///     from_json: from_json_as::<Keys>,
/// }).unwrap();
/// let text = r#"
///     name = "doc"
///     seed = 1
///     trials = 1
///     algorithm = "greedy_doc"
///     env.id = "CartPole-v0"
///     goal = { window = 2, bound = 15.0, max_episodes = 5 }
///     agent = { greed = 0.5 }
/// "#;
/// let exp = Experiment::parse(text).unwrap();
/// assert_eq!(exp.variants[0].agent.get::<Keys>().unwrap().greed, 0.5);
/// let bad = Experiment::parse(&text.replace("0.5", "2.0")).unwrap_err();
/// assert!(bad.to_string().contains("not in [0, 1]"), "{bad}");
/// ```
pub fn resolve_variant<A: serde::de::DeserializeOwned>(
    table: toml::Table,
    index: usize,
    settings: impl FnOnce(&A) -> Result<AgentConfig, String>,
) -> Result<Parsed, ConfigError> {
    let raw: RawVariant<A> = deserialize(table)?;
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let agent = settings(&raw.agent).map_err(|message| ConfigError::Key {
        variant: raw.name.clone(),
        key: "agent".into(),
        message,
    })?;
    let dim = spaces(&common.env).0.map(|s| s.flat_dim());
    let sharing = naive_or_focused(&c, raw.sharing.as_ref(), dim, "")?;
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        InitWeights::Independent,
        agent,
    )
    .into())
}
