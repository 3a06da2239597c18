//! Resolution and validation of a variant with a policy learner (CEM, REINFORCE,
//! actor-critic, A2C) or DDPG.
//!
//! Invariant: a key that the chosen algorithm does not use is refused (never silently
//! ignored), and `write` emits exactly the keys this module accepts for it.

use super::raw::{Algorithm, RawDdpg, RawPolicy, RawVariant};
use super::resolve::{Check, assemble, refuse_sharing, resolve_common, resolve_sharing, spelled};
use super::{AgentConfig, ConfigError, EnvConfig, InitWeights, Variant};
use crate::agent::{DdpgConfig, PgAlgorithm, PgConfig};
use crate::env::Space;
use crate::sharing::{ShareMethod, SharingConfig};

/// The `[agent]` keys each policy learner uses (besides `hidden`, `lr`, `gamma`,
/// `timeout_is_terminal`, and `log_std_init` for continuous actions).
pub(super) fn pg_keys(a: PgAlgorithm) -> &'static [&'static str] {
    match a {
        PgAlgorithm::Cem => &["batch_episodes", "elite_percentile"],
        PgAlgorithm::Reinforce => &[
            "batch_episodes",
            "baseline",
            "reward_to_go",
            "normalize",
            "ent_coef",
            "vf_coef",
            "shared_trunk",
        ],
        PgAlgorithm::ActorCritic => &[
            "normalize",
            "ent_coef",
            "vf_coef",
            "max_grad_norm",
            "shared_trunk",
        ],
        PgAlgorithm::A2c => &[
            "n_envs",
            "n_steps",
            "normalize",
            "ent_coef",
            "vf_coef",
            "max_grad_norm",
            "shared_trunk",
        ],
    }
}

/// The keys of `a` that are given.
fn given(a: &RawPolicy) -> Vec<&'static str> {
    let flags = [
        ("batch_episodes", a.batch_episodes.is_some()),
        ("elite_percentile", a.elite_percentile.is_some()),
        ("baseline", a.baseline.is_some()),
        ("reward_to_go", a.reward_to_go.is_some()),
        ("normalize", a.normalize.is_some()),
        ("n_envs", a.n_envs.is_some()),
        ("n_steps", a.n_steps.is_some()),
        ("ent_coef", a.ent_coef.is_some()),
        ("vf_coef", a.vf_coef.is_some()),
        ("max_grad_norm", a.max_grad_norm.is_some()),
        ("shared_trunk", a.shared_trunk.is_some()),
    ];
    flags.iter().filter(|f| f.1).map(|f| f.0).collect()
}

fn pg_algorithm(a: Algorithm) -> PgAlgorithm {
    match a {
        Algorithm::Cem => PgAlgorithm::Cem,
        Algorithm::Reinforce => PgAlgorithm::Reinforce,
        Algorithm::ActorCritic => PgAlgorithm::ActorCritic,
        _ => PgAlgorithm::A2c,
    }
}

/// `agent.hidden`: 1 to 8 layers of 1 to 4096 units.
fn hidden(c: &Check, h: &Option<Vec<u64>>, default: &[usize]) -> Result<Vec<usize>, ConfigError> {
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

fn positive(c: &Check, key: &str, x: f64) -> Result<f64, ConfigError> {
    c.ensure(x > 0.0 && x.is_finite(), key, x, "a number > 0")?;
    Ok(x)
}

fn unit(c: &Check, key: &str, x: f64) -> Result<f64, ConfigError> {
    c.ensure((0.0..=1.0).contains(&x), key, x, "a number in [0, 1]")?;
    Ok(x)
}

/// The spaces of the variant's env (`None` for `custom`).
fn spaces(env: &EnvConfig) -> (Option<Space>, Option<Space>) {
    (
        env.id.observation_space_with(&env.options()),
        env.action_space(),
    )
}

fn vector_observations(c: &Check, env: &EnvConfig, who: &str) -> Result<(), ConfigError> {
    let (obs, _) = spaces(env);
    c.ensure(
        obs.as_ref().is_none_or(|s| s.vector_dim().is_some()),
        "env.id",
        spelled(&env.id),
        &format!("an environment with vector observations for {who}"),
    )
}

/// A variant with a policy learner.
pub(super) fn resolve_policy(
    raw: RawVariant<RawPolicy>,
    index: usize,
) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let algorithm = pg_algorithm(raw.algorithm);
    let a = &raw.agent;
    let allowed = pg_keys(algorithm);
    for k in given(a) {
        c.ensure(
            allowed.contains(&k),
            &format!("agent.{k}"),
            "(given)",
            &format!(
                "absent: {} uses {}",
                spelled(&algorithm),
                allowed.join(", ")
            ),
        )?;
    }
    vector_observations(&c, &common.env, "a policy learner")?;
    let continuous = matches!(spaces(&common.env).1, Some(Space::Box { .. }));
    if !continuous && common.env.id != crate::env::EnvId::Custom {
        c.ensure(
            a.log_std_init.is_none(),
            "agent.log_std_init",
            "(given)",
            "absent: it sets a Gaussian policy's σ, and this environment's actions are discrete",
        )?;
    }
    let cfg = pg_config(&c, a, algorithm)?;
    refuse_sharing(
        &c,
        &raw,
        "\"none\" for on-policy learners (sharing replays experiences; DDPG and DQN can)",
    )?;
    Ok(assemble(
        &raw,
        index,
        common,
        SharingConfig::none(),
        InitWeights::Independent,
        AgentConfig::Policy(cfg),
    ))
}

/// The `[agent]` section of a policy learner.
fn pg_config(c: &Check, a: &RawPolicy, algorithm: PgAlgorithm) -> Result<PgConfig, ConfigError> {
    let mut cfg = PgConfig::defaults(algorithm);
    cfg.hidden = hidden(c, &a.hidden, &cfg.hidden)?;
    cfg.lr = positive(c, "agent.lr", a.lr)?;
    cfg.gamma = unit(c, "agent.gamma", a.gamma.unwrap_or(cfg.gamma))?;
    if algorithm == PgAlgorithm::Reinforce {
        cfg.batch_episodes = 4;
    }
    if let Some(b) = a.batch_episodes {
        c.ensure(
            (1..=10_000).contains(&b),
            "agent.batch_episodes",
            b,
            "an integer in 1..=10000",
        )?;
        cfg.batch_episodes = b as usize;
    }
    if let Some(p) = a.elite_percentile {
        c.ensure(
            (0.0..100.0).contains(&p),
            "agent.elite_percentile",
            p,
            "a number in [0, 100)",
        )?;
        cfg.elite_percentile = p;
    }
    cfg.baseline = a.baseline.unwrap_or(false);
    cfg.reward_to_go = a.reward_to_go.unwrap_or(true);
    cfg.normalize = a.normalize.unwrap_or(false);
    if algorithm == PgAlgorithm::A2c {
        cfg.n_envs = 8;
        cfg.n_steps = 5;
        cfg.max_grad_norm = Some(0.5);
    }
    if let Some(n) = a.n_envs {
        c.ensure(
            (1..=1024).contains(&n),
            "agent.n_envs",
            n,
            "an integer in 1..=1024",
        )?;
        cfg.n_envs = n as usize;
    }
    if let Some(n) = a.n_steps {
        c.ensure(
            (1..=10_000).contains(&n),
            "agent.n_steps",
            n,
            "an integer in 1..=10000",
        )?;
        cfg.n_steps = n as usize;
    }
    if let Some(e) = a.ent_coef {
        c.ensure(
            e >= 0.0 && e.is_finite(),
            "agent.ent_coef",
            e,
            "a number ≥ 0",
        )?;
        cfg.ent_coef = e;
    }
    if let Some(v) = a.vf_coef {
        cfg.vf_coef = positive(c, "agent.vf_coef", v)?;
    }
    if let Some(m) = a.max_grad_norm {
        cfg.max_grad_norm = Some(positive(c, "agent.max_grad_norm", m)?);
    }
    cfg.shared_trunk = a.shared_trunk.unwrap_or(false);
    if algorithm == PgAlgorithm::Reinforce && !cfg.baseline {
        for (k, set) in [
            ("vf_coef", a.vf_coef.is_some()),
            ("shared_trunk", a.shared_trunk.is_some()),
        ] {
            c.ensure(
                !set,
                &format!("agent.{k}"),
                "(given)",
                "only with agent.baseline = true",
            )?;
        }
    }
    if let Some(l) = a.log_std_init {
        c.ensure(
            l.is_finite() && l.abs() <= 10.0,
            "agent.log_std_init",
            l,
            "a number in [-10, 10]",
        )?;
        cfg.log_std_init = l;
    }
    cfg.timeout_is_terminal = a.timeout_is_terminal.unwrap_or(false);
    Ok(cfg)
}

/// A variant with a DDPG learner (Naive and Focused ES may share its replay).
pub(super) fn resolve_ddpg(raw: RawVariant<RawDdpg>, index: usize) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    vector_observations(&c, &common.env, "DDPG")?;
    let (obs, act) = spaces(&common.env);
    c.ensure(
        act.as_ref().is_none_or(|s| matches!(s, Space::Box { .. })),
        "env.id",
        spelled(&common.env.id),
        "an environment with continuous (Box) actions for DDPG, e.g. Pendulum-v1",
    )?;
    let cfg = ddpg_config(&c, &raw.agent)?;
    let sharing = match raw
        .sharing
        .as_ref()
        .filter(|s| s.method != ShareMethod::None)
    {
        None => SharingConfig::none(),
        Some(sh) => {
            c.ensure(
                matches!(sh.method, ShareMethod::Naive | ShareMethod::Focused),
                "sharing.method",
                spelled(&sh.method),
                "\"naive\" or \"focused\" for DDPG (the prioritized methods need prioritized replay)",
            )?;
            // The grid aggregates the state and the action: one variable each.
            let dim = obs.zip(act).map(|(o, a)| o.flat_dim() + a.flat_dim());
            resolve_sharing(&c, sh, dim, false, false)?
        }
    };
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        InitWeights::Independent,
        AgentConfig::Ddpg(cfg),
    ))
}

/// The `[agent]` section of DDPG.
fn ddpg_config(c: &Check, a: &RawDdpg) -> Result<DdpgConfig, ConfigError> {
    let mut cfg = DdpgConfig::sb3();
    cfg.hidden = hidden(c, &a.hidden, &cfg.hidden)?;
    cfg.actor_lr = positive(c, "agent.actor_lr", a.actor_lr.unwrap_or(cfg.actor_lr))?;
    cfg.critic_lr = positive(c, "agent.critic_lr", a.critic_lr.unwrap_or(cfg.critic_lr))?;
    cfg.gamma = unit(c, "agent.gamma", a.gamma.unwrap_or(cfg.gamma))?;
    let tau = a.tau.unwrap_or(cfg.tau);
    c.ensure(
        tau > 0.0 && tau <= 1.0,
        "agent.tau",
        tau,
        "a number in (0, 1]",
    )?;
    cfg.tau = tau;
    let batch = a.batch_size.unwrap_or(cfg.batch_size as u64);
    c.ensure(
        (1..=65_536).contains(&batch),
        "agent.batch_size",
        batch,
        "an integer in 1..=65536",
    )?;
    let buffer = a.buffer_size.unwrap_or(cfg.buffer_size as u64);
    c.ensure(
        buffer >= batch && buffer <= 100_000_000,
        "agent.buffer_size",
        buffer,
        &format!("an integer from agent.batch_size ({batch}) to 100000000"),
    )?;
    (cfg.batch_size, cfg.buffer_size) = (batch as usize, buffer as usize);
    cfg.warmup_steps = a.warmup_steps.unwrap_or(cfg.warmup_steps);
    cfg.noise = a.noise.unwrap_or(cfg.noise);
    let sd = a.noise_std.unwrap_or(cfg.noise_std);
    c.ensure(
        sd >= 0.0 && sd.is_finite(),
        "agent.noise_std",
        sd,
        "a number ≥ 0",
    )?;
    cfg.noise_std = sd;
    if let Some(t) = a.ou_theta {
        c.ensure(
            cfg.noise == crate::agent::Noise::OrnsteinUhlenbeck,
            "agent.ou_theta",
            t,
            "only with agent.noise = \"ornstein_uhlenbeck\"",
        )?;
        cfg.ou_theta = positive(c, "agent.ou_theta", t)?;
    }
    cfg.timeout_is_terminal = a.timeout_is_terminal.unwrap_or(false);
    Ok(cfg)
}
