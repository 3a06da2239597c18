//! The policy-gradient family's config section (CEM, REINFORCE, actor-critic, A2C, PPO): the
//! `[agent]` keys each algorithm uses (raw → resolved, with checks), the TOML writer, the
//! memory estimate, the builder (A2C's extra environments) and the registry line.
//!
//! Invariant: a key that the chosen algorithm does not use is refused (never silently
//! ignored), and `policy_table` emits exactly the keys `parse` accepts for it.

use super::ppo::Schedule;
use super::{PgAgent, PgAlgorithm, PgConfig};
use crate::agent::family::{Family, from_json_as};
use crate::agent::settings::{
    AgentConfig, BuildContext, BuildError, InitWeights, LearnerSettings, VariantFacts,
};
use crate::agent::traits::Learner;
use crate::env::Space;
use crate::experiment::config::kit::{
    self, Check, Parsed, RawVariant, assemble, hidden, positive, refuse_sharing, resolve_common,
    spaces, spelled, unit, vector_observations,
};
use crate::experiment::config::types::ConfigError;
use crate::nn::{Activation, OptimizerKind};
use crate::rng::{Purpose, derive_seed};
use crate::sharing::SharingConfig;
use serde::Deserialize;
use toml::Table;

/// The registry line of the policy-gradient family.
pub(crate) const FAMILY: Family = Family {
    name: "pg",
    algorithms: &["cem", "reinforce", "actor_critic", "a2c", "ppo"],
    parse,
    from_json: from_json_as::<PgConfig>,
};

/// The `[agent]` keys each policy learner uses (besides `hidden`, `lr`, `gamma`,
/// `timeout_is_terminal`, and `log_std_init` for continuous actions).
fn pg_keys(a: PgAlgorithm) -> &'static [&'static str] {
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
            "activation",
            "ortho_init",
            "adam_eps",
            "gae_lambda",
            "optimizer",
            "rms_alpha",
            "rms_eps",
        ],
        PgAlgorithm::Ppo => &[
            "n_envs",
            "n_steps",
            "normalize",
            "ent_coef",
            "vf_coef",
            "max_grad_norm",
            "shared_trunk",
            "activation",
            "ortho_init",
            "adam_eps",
            "n_epochs",
            "batch_size",
            "gae_lambda",
            "clip_range",
            "clip_range_vf",
            "lr_schedule",
            "clip_schedule",
            "schedule_steps",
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
        ("activation", a.activation.is_some()),
        ("ortho_init", a.ortho_init.is_some()),
        ("adam_eps", a.adam_eps.is_some()),
        ("n_epochs", a.n_epochs.is_some()),
        ("batch_size", a.batch_size.is_some()),
        ("gae_lambda", a.gae_lambda.is_some()),
        ("clip_range", a.clip_range.is_some()),
        ("clip_range_vf", a.clip_range_vf.is_some()),
        ("lr_schedule", a.lr_schedule.is_some()),
        ("clip_schedule", a.clip_schedule.is_some()),
        ("schedule_steps", a.schedule_steps.is_some()),
        ("optimizer", a.optimizer.is_some()),
        ("rms_alpha", a.rms_alpha.is_some()),
        ("rms_eps", a.rms_eps.is_some()),
    ];
    flags.iter().filter(|f| f.1).map(|f| f.0).collect()
}

fn pg_algorithm(a: Option<&str>) -> PgAlgorithm {
    match a {
        Some("cem") => PgAlgorithm::Cem,
        Some("reinforce") => PgAlgorithm::Reinforce,
        Some("actor_critic") => PgAlgorithm::ActorCritic,
        Some("ppo") => PgAlgorithm::Ppo,
        _ => PgAlgorithm::A2c,
    }
}

/// Parses a variant with a policy learner.
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    let raw: RawVariant<RawPolicy> = kit::deserialize(table)?;
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let algorithm = pg_algorithm(raw.algorithm.as_deref());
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
    let sharing = match raw.sharing.as_ref() {
        Some(sh) if sh.method == crate::sharing::ShareMethod::Seac => {
            seac(&c, sh, algorithm, &cfg, &common)?
        }
        _ => {
            refuse_sharing(
                &c,
                &raw,
                "\"none\" or \"seac\" for on-policy learners (the others replay experiences; \
                 DDPG and DQN can)",
            )?;
            SharingConfig::none()
        }
    };
    Ok(assemble(
        &raw,
        index,
        common,
        sharing,
        InitWeights::Independent,
        AgentConfig::new(cfg),
    )
    .into())
}

/// SEAC's `[sharing]`: `method = "seac"` and its λ `seac_coef` (default 1, the authors'),
/// for actor-critic or A2C on one environment each, in a game of two or more players.
fn seac(
    c: &Check,
    sh: &crate::experiment::config::raw::RawSharing,
    algorithm: PgAlgorithm,
    cfg: &PgConfig,
    common: &kit::Common,
) -> Result<SharingConfig, ConfigError> {
    c.ensure(
        matches!(algorithm, PgAlgorithm::A2c | PgAlgorithm::ActorCritic),
        "sharing.method",
        "seac",
        "SEAC with algorithm = \"a2c\" or \"actor_critic\" (it learns from the peers' rollouts of \
         the same step)",
    )?;
    c.ensure(
        common.env.game.is_some(),
        "sharing.method",
        "seac",
        "SEAC in a game (env.id a Markov game's id), where the players' rollouts are of the \
         same steps",
    )?;
    c.ensure(
        cfg.n_envs == 1,
        "agent.n_envs",
        cfg.n_envs,
        "1 with SEAC (a game's players step one game together)",
    )?;
    if let Some(k) = sh.given().into_iter().find(|k| *k != "seac_coef") {
        c.ensure(
            false,
            &format!("sharing.{k}"),
            "(given)",
            "absent: SEAC takes only sharing.seac_coef (it sends no experiences)",
        )?;
    }
    let coef = sh.seac_coef.unwrap_or(1.0);
    c.ensure(
        coef > 0.0 && coef.is_finite(),
        "sharing.seac_coef",
        coef,
        "a number > 0: the weight λ of the peers' rollouts",
    )?;
    let mut out = SharingConfig::none();
    out.method = crate::sharing::ShareMethod::Seac;
    out.seac_coef = Some(coef);
    Ok(out)
}

/// The `[agent]` section of a policy learner.
fn pg_config(c: &Check, a: &RawPolicy, algorithm: PgAlgorithm) -> Result<PgConfig, ConfigError> {
    let mut cfg = if algorithm == PgAlgorithm::Ppo {
        PgConfig::ppo_sb3()
    } else {
        PgConfig::defaults(algorithm)
    };
    cfg.hidden = hidden(c, &a.hidden, &cfg.hidden)?;
    let lr = match a.lr {
        Some(lr) => lr,
        None if algorithm == PgAlgorithm::Ppo => cfg.lr,
        None => {
            return Err(kit::missing(
                c,
                "agent.lr",
                "the learning rate (a number > 0)",
            ));
        }
    };
    cfg.lr = positive(c, "agent.lr", lr)?;
    cfg.gamma = unit(c, "agent.gamma", a.gamma.unwrap_or(cfg.gamma))?;
    episode_keys(c, a, algorithm, &mut cfg)?;
    rollout_keys(c, a, algorithm, &mut cfg)?;
    network_keys(c, a, &mut cfg)?;
    if algorithm == PgAlgorithm::Ppo {
        ppo_keys(c, a, &mut cfg)?;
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

/// The keys of the episode learners (CEM, REINFORCE): the batch, the elite share, the
/// baseline and the returns' form.
fn episode_keys(
    c: &Check,
    a: &RawPolicy,
    algorithm: PgAlgorithm,
    cfg: &mut PgConfig,
) -> Result<(), ConfigError> {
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
    cfg.normalize = a.normalize.unwrap_or(cfg.normalize);
    Ok(())
}

/// The network keys of A2C and PPO: activation, initialisation, the optimiser and its ε
/// (and RMSprop's α); a key of the optimiser not chosen is refused.
fn network_keys(c: &Check, a: &RawPolicy, cfg: &mut PgConfig) -> Result<(), ConfigError> {
    cfg.activation = a.activation.unwrap_or(cfg.activation);
    cfg.ortho_init = a.ortho_init.unwrap_or(cfg.ortho_init);
    cfg.optimizer = a.optimizer.unwrap_or(cfg.optimizer);
    let rms = cfg.optimizer == OptimizerKind::Rmsprop;
    for (k, given, used) in [
        ("adam_eps", a.adam_eps.is_some(), !rms),
        ("rms_alpha", a.rms_alpha.is_some(), rms),
        ("rms_eps", a.rms_eps.is_some(), rms),
    ] {
        let other = if rms { "adam" } else { "rmsprop" };
        c.ensure(
            !given || used,
            &format!("agent.{k}"),
            "(given)",
            &format!("only with agent.optimizer = \"{other}\""),
        )?;
    }
    if let Some(e) = a.adam_eps {
        cfg.adam_eps = positive(c, "agent.adam_eps", e)?;
    }
    if let Some(e) = a.rms_eps {
        cfg.rms_eps = positive(c, "agent.rms_eps", e)?;
    }
    if let Some(al) = a.rms_alpha {
        c.ensure(
            (0.0..1.0).contains(&al),
            "agent.rms_alpha",
            al,
            "a number in [0, 1)",
        )?;
        cfg.rms_alpha = al;
    }
    Ok(())
}

/// PPO's keys: epochs, mini-batches, GAE, clipping and schedules.
fn ppo_keys(c: &Check, a: &RawPolicy, cfg: &mut PgConfig) -> Result<(), ConfigError> {
    if let Some(e) = a.n_epochs {
        c.ensure(
            (1..=1000).contains(&e),
            "agent.n_epochs",
            e,
            "an integer in 1..=1000",
        )?;
        cfg.n_epochs = e as usize;
    }
    let rollout = cfg.n_envs * cfg.n_steps;
    let batch = a.batch_size.unwrap_or(cfg.batch_size as u64);
    c.ensure(
        batch >= 1 && batch as usize <= rollout && rollout.is_multiple_of(batch as usize),
        "agent.batch_size",
        batch,
        &format!(
            "a divisor of agent.n_steps × agent.n_envs ({} × {} = {rollout})",
            cfg.n_steps, cfg.n_envs
        ),
    )?;
    c.ensure(
        batch >= 2 || !cfg.normalize,
        "agent.batch_size",
        batch,
        "at least 2 with agent.normalize = true (advantages are normalised per mini-batch)",
    )?;
    cfg.batch_size = batch as usize;
    cfg.gae_lambda = unit(
        c,
        "agent.gae_lambda",
        a.gae_lambda.unwrap_or(cfg.gae_lambda),
    )?;
    cfg.clip_range = positive(
        c,
        "agent.clip_range",
        a.clip_range.unwrap_or(cfg.clip_range),
    )?;
    if let Some(v) = a.clip_range_vf {
        cfg.clip_range_vf = Some(positive(c, "agent.clip_range_vf", v)?);
    }
    cfg.lr_schedule = a.lr_schedule.unwrap_or(cfg.lr_schedule);
    cfg.clip_schedule = a.clip_schedule.unwrap_or(cfg.clip_schedule);
    let linear = cfg.lr_schedule == Schedule::Linear || cfg.clip_schedule == Schedule::Linear;
    let schedules = "agent.lr_schedule or agent.clip_schedule";
    cfg.schedule_steps = kit::schedule_steps(c, a.schedule_steps, linear, schedules)?;
    Ok(())
}

/// The keys of the rollout learners (actor-critic, A2C): environments and steps per update.
fn rollout_keys(
    c: &Check,
    a: &RawPolicy,
    algorithm: PgAlgorithm,
    cfg: &mut PgConfig,
) -> Result<(), ConfigError> {
    if algorithm == PgAlgorithm::A2c {
        cfg.n_envs = 8;
        cfg.n_steps = 5;
        cfg.max_grad_norm = Some(0.5);
        cfg.gae_lambda = unit(
            c,
            "agent.gae_lambda",
            a.gae_lambda.unwrap_or(cfg.gae_lambda),
        )?;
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
    Ok(())
}

/// The `[agent]` keys of a policy learner (CEM, REINFORCE, actor-critic, A2C); which
/// apply depends on the algorithm (`pg_keys`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPolicy {
    hidden: Option<Vec<u64>>,
    lr: Option<f64>,
    gamma: Option<f64>,
    batch_episodes: Option<u64>,
    elite_percentile: Option<f64>,
    baseline: Option<bool>,
    reward_to_go: Option<bool>,
    normalize: Option<bool>,
    n_envs: Option<u64>,
    n_steps: Option<u64>,
    ent_coef: Option<f64>,
    vf_coef: Option<f64>,
    max_grad_norm: Option<f64>,
    shared_trunk: Option<bool>,
    log_std_init: Option<f64>,
    timeout_is_terminal: Option<bool>,
    activation: Option<Activation>,
    ortho_init: Option<bool>,
    adam_eps: Option<f64>,
    n_epochs: Option<u64>,
    batch_size: Option<u64>,
    gae_lambda: Option<f64>,
    clip_range: Option<f64>,
    clip_range_vf: Option<f64>,
    lr_schedule: Option<Schedule>,
    clip_schedule: Option<Schedule>,
    schedule_steps: Option<u64>,
    optimizer: Option<OptimizerKind>,
    rms_alpha: Option<f64>,
    rms_eps: Option<f64>,
}

impl LearnerSettings for PgConfig {
    fn family(&self) -> &'static str {
        "pg"
    }
    fn algorithm(&self) -> Option<String> {
        kit::val(&self.algorithm)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
    }
    fn agent_table(&self, facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        policy_table(self, facts)
    }
    /// Its networks with Adam (×4) and one rollout or batch of episodes (bounded by
    /// `goal.max_episodes` × the time limit for CEM and REINFORCE).
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let (o, a) = kit::widths(facts);
        let sizes = |out: usize| [&[o][..], &self.hidden, &[out]].concat();
        let params = kit::mlp_params(&sizes(a + 1)) + kit::mlp_params(&sizes(1)) + a;
        let widest = self.hidden.iter().copied().max().unwrap_or(1);
        let steps = match self.algorithm {
            PgAlgorithm::Cem | PgAlgorithm::Reinforce => {
                self.batch_episodes * facts.max_episode_steps.unwrap_or(10_000)
            }
            _ => self.n_envs * self.n_steps,
        };
        (params * 4 * 4 + steps * (o + a + 4) * 4 * (2 + widest / 8)) as u64
    }
    fn memory_drivers(&self) -> String {
        format!(
            "agent.hidden = {:?}, agent.n_envs = {}",
            self.hidden, self.n_envs
        )
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        // A2C's extra environments: seeds derived from the agent's environment seed.
        let extra = if matches!(self.algorithm, PgAlgorithm::A2c | PgAlgorithm::Ppo) {
            self.n_envs - 1
        } else {
            0
        };
        let aux = (1..=extra as u64)
            .map(|k| {
                let seed = derive_seed(c.seeds.environment, 0, 0, k, Purpose::Environment);
                (c.make_env)(seed).map(|e| (e, seed))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(BuildError::Env)?;
        let agent = PgAgent::new(
            self.clone(),
            c.observation,
            c.actions,
            c.seeds.network_init,
            c.seeds.exploration,
            aux,
        )
        .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
}

fn policy_table(p: &PgConfig, facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
    let mut t = kit::struct_table(p)?;
    t.remove("algorithm");
    let keep = pg_keys(p.algorithm);
    let continuous = matches!(facts.actions, None | Some(Space::Box { .. }));
    t.retain(|k, _| {
        keep.contains(&k)
            || ["hidden", "lr", "gamma", "timeout_is_terminal"].contains(&k)
            || (k == "log_std_init" && continuous)
    });
    if p.algorithm == PgAlgorithm::Reinforce && !p.baseline {
        t.remove("vf_coef");
        t.remove("shared_trunk");
    }
    // Only the chosen optimiser's keys.
    if p.optimizer == OptimizerKind::Rmsprop {
        t.remove("adam_eps");
    } else {
        t.remove("rms_alpha");
        t.remove("rms_eps");
    }
    Ok(t)
}
