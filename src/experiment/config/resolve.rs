//! Resolution and validation of one variant, section by section.

use super::raw::*;
use super::{AgentConfig, ConfigError, EnvConfig, Goal, InitWeights, ThesisRow, Variant};
use crate::agent::{DqnConfig, TargetUpdate};
use crate::discretize::thesis_tile_offsets;
use crate::nn::Network;
use crate::replay::{PerConfig, PriorityRule, WeightNorm};
use crate::sharing::{Occupancy, ReceivedPriority, SharingConfig};

pub(super) struct Check<'a> {
    pub(super) variant: &'a str,
}

impl Check<'_> {
    pub(super) fn ensure(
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
pub(super) fn spelled<T: serde::Serialize>(x: &T) -> String {
    match toml::Value::try_from(x) {
        Ok(toml::Value::String(s)) => format!("\"{s}\""),
        Ok(v) => v.to_string(),
        Err(_) => "(unprintable)".into(),
    }
}

/// The thesis's figures must be finite and ≥ 0 (they are counts and episode numbers).
pub(super) fn check_thesis(c: &Check, t: &ThesisRow) -> Result<(), ConfigError> {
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

pub(super) fn resolve(raw: RawVariant, index: usize) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let agent = resolve_agent(&c, &raw.agent)?;
    c.ensure(
        raw.algorithm == Algorithm::Dqn,
        "algorithm",
        "(not dqn)",
        "dqn with these agent keys",
    )?;
    c.ensure(
        !matches!(
            common.env.action_space(),
            Some(crate::env::Space::Box { .. })
        ),
        "env.id",
        spelled(&common.env.id),
        "an environment with Discrete actions for DQN (give env.action_bins to offer a \
         continuous action box as evenly spaced values, or use algorithm = \"ddpg\")",
    )?;
    let (dim, image) = grid_shape(&c, common.env.id, &agent)?;
    let sharing = match &raw.sharing {
        None => SharingConfig::none(),
        Some(sh) => resolve_sharing(&c, sh, dim, image, agent.per.is_some())?,
    };
    let init_weights = raw.agent.init_weights.unwrap_or(InitWeights::Independent);
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        init_weights,
        AgentConfig::Dqn(agent),
    ))
}

/// What every variant has, whatever its learner: counts, goal and environment.
pub(super) struct Common {
    trials: usize,
    agents: usize,
    pub(super) env: EnvConfig,
    goal: Goal,
}

/// `trials`, `agents`, `thesis`, `[goal]` and `[env]`.
pub(super) fn resolve_common<A>(c: &Check, raw: &RawVariant<A>) -> Result<Common, ConfigError> {
    let (trials, agents) = resolve_counts(c, raw)?;
    if let Some(t) = &raw.thesis {
        check_thesis(c, t)?;
    }
    Ok(Common {
        trials,
        agents,
        goal: resolve_goal(c, &raw.goal)?,
        env: resolve_env(c, &raw.env)?,
    })
}

/// Refuses a `[sharing]` section other than `method = "none"` for a learner that cannot
/// share (`allowed` says why).
pub(super) fn refuse_sharing<A>(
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
pub(super) fn assemble<A>(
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
    }
}

/// `trials` and `agents`.
pub(super) fn resolve_counts<A>(
    c: &Check,
    raw: &RawVariant<A>,
) -> Result<(usize, usize), ConfigError> {
    c.ensure(raw.trials >= 1, "trials", raw.trials, "an integer ≥ 1")?;
    c.ensure(
        raw.trials <= super::MAX_TRIALS,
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
pub(super) fn resolve_goal(c: &Check, g: &RawGoal) -> Result<Goal, ConfigError> {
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
    Ok(Goal {
        window: g.window as usize,
        bound: g.bound,
        max_episodes: g.max_episodes as usize,
    })
}

/// The `[env]` section.
pub(super) fn resolve_env(c: &Check, raw: &RawEnv) -> Result<EnvConfig, ConfigError> {
    let (id, gymnasium) = match &raw.id {
        RawEnvId::Known(id) => (*id, None),
        RawEnvId::Named(s) => match s.strip_prefix("gymnasium:") {
            Some(g) if !g.is_empty() && g.len() <= 200 => {
                (crate::env::EnvId::Custom, Some(g.to_string()))
            }
            _ => {
                return Err(ConfigError::Range {
                    variant: c.variant.to_string(),
                    key: "env.id".into(),
                    value: format!("\"{s}\""),
                    allowed: format!(
                        "one of {}, or \"gymnasium:<id>\" (from Python)",
                        crate::env::EnvId::NAMES
                    ),
                });
            }
        },
    };
    let e = RawEnvResolved { id, raw };
    let max_steps = e
        .raw
        .max_episode_steps
        .or(e.id.default_max_steps().map(|m| m as u64));
    if let Some(m) = max_steps {
        c.ensure(m >= 1, "env.max_episode_steps", m, "an integer ≥ 1")?;
    }
    if !e.id.is_frozen_lake() {
        c.ensure(
            e.raw.is_slippery.is_none(),
            "env.is_slippery",
            "(given)",
            "only for FrozenLake",
        )?;
        c.ensure(
            e.raw.map.is_none(),
            "env.map",
            "(given)",
            "only for FrozenLake",
        )?;
    }
    let seeding = e.raw.seeding.unwrap_or_default();
    c.ensure(
        seeding == super::Seeding::Maces || e.id.is_classic_control(),
        "env.seeding",
        "\"gymnasium\"",
        "\"maces\" for this environment (Gymnasium's reset seeding is for classic control)",
    )?;
    c.ensure(
        e.raw.layout.is_none() || e.id == crate::env::EnvId::FindTheGoal,
        "env.layout",
        "(given)",
        "only for FindTheGoal",
    )?;
    let opts = crate::env::EnvOptions {
        is_slippery: e.raw.is_slippery,
        map: e.raw.map.clone(),
        gymnasium_seeding: seeding == super::Seeding::Gymnasium,
        layout: e.raw.layout.unwrap_or_default(),
    };
    if let Err(err) = e.id.check_options(&opts) {
        c.ensure(
            false,
            "env.map",
            format!("{:?}", e.raw.map.as_deref().unwrap_or(&[])),
            &err.to_string(),
        )?;
    }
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
    Ok(EnvConfig {
        id: e.id,
        max_episode_steps: max_steps.map(|m| m as usize),
        is_slippery: e.raw.is_slippery,
        map: e.raw.map.clone(),
        action_bins: e.raw.action_bins.map(|k| k as usize),
        seeding,
        gymnasium,
        layout: e.raw.layout,
    })
}

/// A raw `[env]` section with its id resolved.
struct RawEnvResolved<'a> {
    id: crate::env::EnvId,
    raw: &'a RawEnv,
}

/// The `[agent]` section.
fn resolve_agent(c: &Check, a: &RawAgent) -> Result<DqnConfig, ConfigError> {
    check_agent_numbers(c, a)?;
    let target_update = resolve_target(c, a)?;
    if let Some(gc) = a.grad_clip {
        c.ensure(
            gc > 0.0 && gc.is_finite(),
            "agent.grad_clip",
            gc,
            "a number > 0 (omit the key for no clipping)",
        )?;
    }
    if let Some(le) = a.learn_every {
        c.ensure(
            (1..=1000).contains(&le),
            "agent.learn_every",
            le,
            "an integer in 1..=1000",
        )?;
    }
    let per = if a.prioritized {
        Some(resolve_per(c, a.per.as_ref())?)
    } else {
        // `agent.per` may sit in the shared keys of a file whose variants differ in
        // `agent.prioritized`; it is used only by the prioritized ones.
        None
    };
    Ok(DqnConfig {
        hidden: a.hidden.iter().map(|h| *h as usize).collect(),
        lr: a.lr,
        gamma: a.gamma,
        batch_size: a.batch_size as usize,
        buffer_size: a.buffer_size as usize,
        eps_start: a.eps_start,
        eps_final: a.eps_final,
        eps_decay_frames: a.eps_decay_frames,
        target_update,
        double: a.double,
        grad_clip: a.grad_clip,
        timeout_is_terminal: a.timeout_is_terminal.unwrap_or(false),
        per,
        network: a.network,
        learn_every: a.learn_every.unwrap_or(1),
    })
}

/// Layer sizes, learning rate, discount, batch and buffer sizes, ε schedule.
fn check_agent_numbers(c: &Check, a: &RawAgent) -> Result<(), ConfigError> {
    if a.network == Network::Mlp {
        c.ensure(
            !a.hidden.is_empty(),
            "agent.hidden",
            format!("{:?}", a.hidden),
            "one or more layer sizes, e.g. [16, 8] (required by network = \"mlp\")",
        )?;
    } else {
        c.ensure(
            a.hidden.is_empty(),
            "agent.hidden",
            format!("{:?}", a.hidden),
            "absent: the CNNs have fixed layers (it applies to network = \"mlp\" only)",
        )?;
    }
    for (i, h) in a.hidden.iter().enumerate() {
        c.ensure(
            (1..=4096).contains(h),
            &format!("agent.hidden[{i}]"),
            h,
            "an integer in 1..=4096",
        )?;
    }
    c.ensure(
        a.lr > 0.0 && a.lr.is_finite(),
        "agent.lr",
        a.lr,
        "a number > 0",
    )?;
    c.ensure(
        (0.0..=1.0).contains(&a.gamma),
        "agent.gamma",
        a.gamma,
        "a number in [0, 1]",
    )?;
    c.ensure(
        a.batch_size >= 1,
        "agent.batch_size",
        a.batch_size,
        "an integer ≥ 1",
    )?;
    c.ensure(
        a.buffer_size >= a.batch_size,
        "agent.buffer_size",
        a.buffer_size,
        &format!("at least agent.batch_size ({})", a.batch_size),
    )?;
    c.ensure(
        a.buffer_size <= 100_000_000,
        "agent.buffer_size",
        a.buffer_size,
        "at most 100000000",
    )?;
    c.ensure(
        (0.0..=1.0).contains(&a.eps_start),
        "agent.eps_start",
        a.eps_start,
        "a number in [0, 1]",
    )?;
    c.ensure(
        (0.0..=1.0).contains(&a.eps_final),
        "agent.eps_final",
        a.eps_final,
        "a number in [0, 1]",
    )?;
    c.ensure(
        a.eps_final <= a.eps_start,
        "agent.eps_final",
        a.eps_final,
        &format!("at most agent.eps_start ({})", a.eps_start),
    )?;
    c.ensure(
        a.eps_decay_frames >= 1,
        "agent.eps_decay_frames",
        a.eps_decay_frames,
        "an integer ≥ 1",
    )?;
    Ok(())
}

/// `agent.target_update` with `tau` or `sync_every`.
fn resolve_target(c: &Check, a: &RawAgent) -> Result<TargetUpdate, ConfigError> {
    Ok(match a.target_update {
        RawTarget::Soft => {
            c.ensure(
                a.sync_every.is_none(),
                "agent.sync_every",
                a.sync_every.unwrap_or(0),
                "only with target_update = \"hard\"",
            )?;
            let tau = a.tau.unwrap_or(0.005);
            c.ensure(
                tau > 0.0 && tau <= 1.0,
                "agent.tau",
                tau,
                "a number in (0, 1]",
            )?;
            TargetUpdate::Soft { tau }
        }
        RawTarget::Hard => {
            c.ensure(
                a.tau.is_none(),
                "agent.tau",
                a.tau.unwrap_or(0.0),
                "only with target_update = \"soft\"",
            )?;
            let every = a.sync_every.unwrap_or(2000);
            c.ensure(every >= 1, "agent.sync_every", every, "an integer ≥ 1")?;
            TargetUpdate::Hard { every }
        }
    })
}

/// `[agent.per]` of a prioritized agent.
fn resolve_per(c: &Check, p: Option<&RawPer>) -> Result<PerConfig, ConfigError> {
    let p = p.cloned().unwrap_or_default();
    let cfg = PerConfig {
        alpha: p.alpha.unwrap_or(0.6),
        beta_start: p.beta_start.unwrap_or(0.4),
        beta_frames: p.beta_frames.unwrap_or(10_000),
        eps: p.eps.unwrap_or(1e-6),
        priority: p.priority.unwrap_or(PriorityRule::AbsTd),
        beta_cap: p.beta_cap.unwrap_or(true),
        weight_norm: p.weight_norm.unwrap_or(WeightNorm::GlobalMin),
    };
    c.ensure(
        cfg.alpha >= 0.0 && cfg.alpha <= 1.0,
        "agent.per.alpha",
        cfg.alpha,
        "a number in [0, 1]",
    )?;
    c.ensure(
        (0.0..=1.0).contains(&cfg.beta_start),
        "agent.per.beta_start",
        cfg.beta_start,
        "a number in [0, 1]",
    )?;
    c.ensure(
        cfg.beta_frames >= 1,
        "agent.per.beta_frames",
        cfg.beta_frames,
        "an integer ≥ 1",
    )?;
    c.ensure(
        cfg.eps > 0.0 && cfg.eps.is_finite(),
        "agent.per.eps",
        cfg.eps,
        "a number > 0",
    )?;
    Ok(cfg)
}

/// The variables the occupancy grid aggregates (`None` for a custom env, checked by the
/// runner) and whether observations are image stacks; CNNs need image stacks.
fn grid_shape(
    c: &Check,
    id: crate::env::EnvId,
    agent: &DqnConfig,
) -> Result<(Option<usize>, bool), ConfigError> {
    // A custom environment's shapes are known only when the program builds it: the runner
    // checks them then.
    let shape = id.observation_space().map(|s| s.shape());
    let image = shape.as_ref().is_some_and(|s| s.len() == 3);
    // The grid of an image stack pools 4×28×28 blocks of the (4, 84, 84) stack: 9 features.
    let dim = match &shape {
        _ if image => Some(9),
        Some(s) => Some(s.iter().product()),
        None => None,
    };
    c.ensure(
        image || shape.is_none() || agent.network == Network::Mlp,
        "agent.network",
        spelled(&agent.network),
        "\"mlp\" for vector observations (CNNs need an image environment such as FindTheGoal)",
    )?;
    Ok((dim, image))
}

pub(super) fn resolve_sharing(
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
    })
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
