//! DQN's config section: the `[agent]` keys (raw → resolved, with checks), the TOML
//! writer, the memory estimate, the builder and the registry line.
//!
//! Invariant: `agent_table` writes exactly the keys `parse` accepts, so a written config
//! parses back to the same settings.

use super::{DqnAgent, DqnConfig, TargetUpdate, TdLoss};
use crate::agent::family::{Family, from_json_as};
use crate::agent::schedule::Schedule;
use crate::agent::settings::{
    AgentConfig, BuildContext, BuildError, InitWeights, LearnerSettings, VariantFacts,
};
use crate::agent::traits::Learner;
use crate::experiment::config::kit::{
    self, Check, Parsed, RawVariant, assemble, int, resolve_common, resolve_sharing, spelled, val,
};
use crate::experiment::config::types::ConfigError;
use crate::nn::{Cnn, Network, Precision};
use crate::replay::{PerConfig, PriorityRule, Replay, WeightNorm};
use crate::sharing::SharingConfig;
use serde::Deserialize;
use toml::{Table, Value};

/// The registry line of the DQN family.
pub(crate) const FAMILY: Family = Family {
    name: "dqn",
    algorithms: &["dqn"],
    parse,
    from_json: from_json_as::<DqnConfig>,
};

/// Parses a DQN variant (`algorithm = "dqn"`, or no `algorithm`).
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    let raw: RawVariant<RawAgent> = kit::deserialize(table)?;
    let unused = (raw.agent.per.is_some() && !raw.agent.prioritized).then_some("agent.per");
    let c = Check { variant: &raw.name };
    let common = resolve_common(&c, &raw)?;
    let agent = resolve_agent(&c, &raw.agent)?;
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
    // A shared experience is one step: an n-step buffer's rows are sums its peers would
    // read as one reward.
    c.ensure(
        agent.n_step == 1
            || raw
                .sharing
                .as_ref()
                .is_none_or(|s| s.method == crate::sharing::ShareMethod::None),
        "agent.n_step",
        agent.n_step,
        "1 with sharing: shared experiences are one-step transitions, and an n-step \
         learner's buffer holds n-step returns",
    )?;
    let sharing = match &raw.sharing {
        None => SharingConfig::none(),
        Some(sh) => resolve_sharing(&c, sh, dim, image, agent.per.is_some())?,
    };
    let init_weights = raw.agent.init_weights.unwrap_or(InitWeights::Independent);
    let variant = assemble(
        &raw,
        index,
        common,
        sharing,
        init_weights,
        AgentConfig::new(agent),
    );
    Ok(Parsed { variant, unused })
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
    let precision = a.precision.unwrap_or_default();
    c.ensure(
        precision == Precision::F32 || a.network != Network::Mlp,
        "agent.precision",
        spelled(&precision),
        "\"f32\" for network = \"mlp\" (\"bf16\" applies to the CNNs' convolution and \
         dense products: network = \"nature_cnn\" or \"small_cnn\")",
    )?;
    let n_step = a.n_step.unwrap_or(1);
    c.ensure(
        (1..=100).contains(&n_step),
        "agent.n_step",
        n_step,
        "an integer in 1..=100 (1: one-step targets)",
    )?;
    let lr_schedule = a.lr_schedule.unwrap_or_default();
    let linear = lr_schedule == Schedule::Linear;
    let schedule_steps = kit::schedule_steps(c, a.schedule_steps, linear, "agent.lr_schedule")?;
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
        loss: a.loss.unwrap_or_default(),
        dueling: a.dueling.unwrap_or(false),
        lr_schedule,
        schedule_steps,
        n_step: n_step as usize,
        precision,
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

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum RawTarget {
    Soft,
    Hard,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgent {
    #[serde(default)]
    hidden: Vec<u64>,
    lr: f64,
    gamma: f64,
    batch_size: u64,
    buffer_size: u64,
    eps_start: f64,
    eps_final: f64,
    eps_decay_frames: u64,
    #[serde(default = "default_target")]
    target_update: RawTarget,
    tau: Option<f64>,
    sync_every: Option<u64>,
    #[serde(default = "default_true")]
    double: bool,
    grad_clip: Option<f64>,
    timeout_is_terminal: Option<bool>,
    init_weights: Option<InitWeights>,
    #[serde(default)]
    network: Network,
    learn_every: Option<u64>,
    #[serde(default)]
    prioritized: bool,
    per: Option<RawPer>,
    loss: Option<TdLoss>,
    dueling: Option<bool>,
    lr_schedule: Option<Schedule>,
    schedule_steps: Option<u64>,
    n_step: Option<u64>,
    precision: Option<Precision>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPer {
    alpha: Option<f64>,
    beta_start: Option<f64>,
    beta_frames: Option<u64>,
    eps: Option<f64>,
    priority: Option<PriorityRule>,
    beta_cap: Option<bool>,
    weight_norm: Option<WeightNorm>,
}

fn default_target() -> RawTarget {
    RawTarget::Soft
}
fn default_true() -> bool {
    true
}

impl LearnerSettings for DqnConfig {
    fn family(&self) -> &'static str {
        "dqn"
    }
    fn algorithm(&self) -> Option<String> {
        None
    }
    fn agent_table(&self, facts: &VariantFacts<'_>) -> Result<Table, toml::ser::Error> {
        agent_table(self, facts.init_weights)
    }
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        memory_bytes(self, facts)
    }
    fn memory_drivers(&self) -> String {
        format!(
            "agent.buffer_size = {}, agent.batch_size = {}, network {}, prioritized {}",
            self.buffer_size,
            self.batch_size,
            serde_json::to_string(&self.network).unwrap_or_default(),
            self.per.is_some()
        )
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let agent = DqnAgent::new(self.clone(), c.observation, c.actions, c.seeds)
            .map_err(|e| BuildError::Unfit(Box::new(e)))?;
        Ok(Box::new(agent))
    }
    fn uses(&self, key: &str) -> bool {
        key == "agent.per" && self.per.is_some()
    }
}

/// The `[agent]` table of a DQN variant, every key explicit.
fn agent_table(a: &DqnConfig, init_weights: InitWeights) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("network".into(), val(&a.network)?);
    if a.network != Network::Mlp {
        t.insert("precision".into(), val(&a.precision)?);
    }
    if a.network == Network::Mlp {
        t.insert(
            "hidden".into(),
            Value::Array(a.hidden.iter().map(|h| int(*h)).collect()),
        );
    }
    t.insert("lr".into(), Value::Float(a.lr));
    t.insert("gamma".into(), Value::Float(a.gamma));
    t.insert("batch_size".into(), int(a.batch_size));
    t.insert("buffer_size".into(), int(a.buffer_size));
    t.insert("eps_start".into(), Value::Float(a.eps_start));
    t.insert("eps_final".into(), Value::Float(a.eps_final));
    t.insert("eps_decay_frames".into(), int(a.eps_decay_frames));
    match a.target_update {
        TargetUpdate::Soft { tau } => {
            t.insert("target_update".into(), Value::String("soft".into()));
            t.insert("tau".into(), Value::Float(tau));
        }
        TargetUpdate::Hard { every } => {
            t.insert("target_update".into(), Value::String("hard".into()));
            t.insert("sync_every".into(), int(every));
        }
    }
    t.insert("double".into(), Value::Boolean(a.double));
    if let Some(g) = a.grad_clip {
        t.insert("grad_clip".into(), Value::Float(g));
    }
    t.insert(
        "timeout_is_terminal".into(),
        Value::Boolean(a.timeout_is_terminal),
    );
    t.insert("init_weights".into(), val(&init_weights)?);
    t.insert("learn_every".into(), int(a.learn_every));
    t.insert("loss".into(), val(&a.loss)?);
    t.insert("dueling".into(), Value::Boolean(a.dueling));
    t.insert("lr_schedule".into(), val(&a.lr_schedule)?);
    if let Some(n) = a.schedule_steps {
        t.insert("schedule_steps".into(), int(n));
    }
    if a.n_step > 1 {
        t.insert("n_step".into(), int(a.n_step));
    }
    t.insert("prioritized".into(), Value::Boolean(a.per.is_some()));
    if let Some(p) = &a.per {
        let mut per = Table::new();
        per.insert("alpha".into(), Value::Float(p.alpha));
        per.insert("beta_start".into(), Value::Float(p.beta_start));
        per.insert("beta_frames".into(), int(p.beta_frames));
        per.insert("eps".into(), Value::Float(p.eps));
        per.insert("priority".into(), val(&p.priority)?);
        per.insert("beta_cap".into(), Value::Boolean(p.beta_cap));
        per.insert("weight_norm".into(), val(&p.weight_norm)?);
        t.insert("per".into(), Value::Table(per));
    }
    Ok(t)
}

/// Bytes of one DQN agent: replay at capacity, the occupancy grid, networks and Adam state
/// (online, target, two moments, gradient), and the batch workspaces.
fn memory_bytes(a: &DqnConfig, facts: &VariantFacts<'_>) -> u64 {
    let shape = facts
        .observation
        .as_ref()
        .map_or_else(|| vec![1], |s| s.shape());
    let n_actions =
        facts.actions.as_ref().and_then(|s| s.n()).unwrap_or(2) + usize::from(a.dueling);
    let replay = Replay::estimate_bytes(a.buffer_size, &shape, a.per.is_some());
    let input: usize = shape.iter().product();
    let params = match (a.network, shape.as_slice()) {
        (Network::Mlp, _) => {
            let mut sizes = vec![input];
            sizes.extend(&a.hidden);
            sizes.push(n_actions);
            sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum::<usize>()
        }
        (Network::NatureCnn, &[c, h, w]) => {
            Cnn::nature((c, h, w), n_actions).map_or(0, |n| n.n_params())
        }
        (Network::SmallCnn, &[c, h, w]) => {
            Cnn::small((c, h, w), n_actions).map_or(0, |n| n.n_params())
        }
        _ => 0,
    };
    // Batches of s and s' as f32, and activations of the same order as the input.
    let workspace = 4 * a.batch_size * input * 4;
    let grid = facts.sharing.grid_bytes(a.buffer_size, input);
    // bf16: each of the three workspaces keeps its pass's rounded parameters.
    let rounded = if a.precision == Precision::Bf16 {
        3 * 4 * params
    } else {
        0
    };
    (replay + 5 * 4 * params + workspace + grid + rounded) as u64
}
