//! Experiment files (TOML, or JSON): parsing, variant merging, compat presets, validation.
//!
//! Invariant: a config that passes [`Experiment::parse`] is fully resolved (every default
//! and preset applied) and valid; every rejection names the key, the value and what is allowed.

use crate::agent::{DqnConfig, TargetUpdate};
use crate::discretize::thesis_tile_offsets;
use crate::env::EnvId;
use crate::nn::Network;
use crate::replay::{PerConfig, PriorityRule, WeightNorm};
use crate::sharing::{ReceivedPriority, ShareMethod, SharingConfig};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors in an experiment file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML / JSON.
    #[error("{path} is not valid {format}: {message}")]
    Syntax {
        /// File path.
        path: String,
        /// "TOML" or "JSON".
        format: &'static str,
        /// Parser message.
        message: String,
    },
    /// A key is unknown or has the wrong type.
    #[error("variant `{variant}`: key `{key}`: {message}")]
    Key {
        /// Variant name.
        variant: String,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of range.
    #[error("variant `{variant}`: `{key}` = {value} is not allowed: {allowed}")]
    Range {
        /// Variant name.
        variant: String,
        /// Dotted key path.
        key: String,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// Something about the file as a whole.
    #[error("{0}")]
    File(String),
}

/// Which quirks of the original code are reproduced by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Compat {
    /// Corrected, standard behaviour.
    #[default]
    None,
    /// Every quirk of fasterRL that shaped the thesis numbers (spec §10).
    Fasterrl,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVariant {
    name: String,
    description: Option<String>,
    trials: u64,
    #[serde(default)]
    compat: Compat,
    agents: Option<u64>,
    baseline: Option<String>,
    thesis: Option<ThesisRow>,
    env: RawEnv,
    goal: RawGoal,
    agent: RawAgent,
    sharing: Option<RawSharing>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSharing {
    method: ShareMethod,
    kappa: Option<u64>,
    zeta: Option<u64>,
    bins: Option<BinsSpec>,
    bounds: Option<Vec<(f32, f32)>>,
    tilings: Option<u64>,
    tile_offsets: Option<Vec<f64>>,
    dedup_tiles: Option<bool>,
    fasterrl_draws: Option<bool>,
    received_priority: Option<ReceivedPriority>,
    completion_lag: Option<bool>,
    finished_teach: Option<bool>,
    skip_known: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum BinsSpec {
    All(u64),
    Each(Vec<u64>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnv {
    id: EnvId,
    max_episode_steps: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGoal {
    window: u64,
    bound: f64,
    max_episodes: u64,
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
}

#[derive(Debug, Clone, Deserialize)]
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

/// The thesis's published figures for a variant, printed beside ours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThesisRow {
    /// Where the figures come from, e.g. "Table 6.1".
    pub source: String,
    /// ETC mean.
    pub mean: Option<f64>,
    /// ETC population std.
    pub std: Option<f64>,
    /// Failed trials.
    pub failures: Option<u64>,
    /// First quartile.
    pub q1: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// Third quartile.
    pub q3: Option<f64>,
}

/// Which agents start from the same initial network weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitWeights {
    /// Every agent of every trial draws its own.
    Independent,
    /// The agents of one trial start equal; trials differ.
    SameInTrial,
    /// One draw for every trial and agent of the experiment (fasterRL's fixed torch seed).
    SameEverywhere,
}

/// The "until win" goal of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Episodes in the moving window.
    pub window: usize,
    /// Solved when the window's mean reward is ≥ this.
    pub bound: f64,
    /// Trials stop unsolved after this many episodes.
    pub max_episodes: usize,
}

/// The environment of a variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvConfig {
    /// Which environment.
    pub id: EnvId,
    /// Episode step limit (Gymnasium's default when absent; `None` only for `custom`,
    /// whose environment ends its own episodes).
    pub max_episode_steps: Option<usize>,
}

/// One fully resolved variant of an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// Name (the results file is `<name>.jsonl`).
    pub name: String,
    /// Position in the file; part of every seed of this variant.
    pub index: usize,
    /// Free text.
    pub description: Option<String>,
    /// Number of trials.
    pub trials: usize,
    /// Compat preset in force.
    pub compat: Compat,
    /// Environment.
    pub env: EnvConfig,
    /// Goal.
    pub goal: Goal,
    /// Agents per trial; each agent's ETC is one sample.
    pub agents: usize,
    /// Variant this one is compared against (improvement, K-S test).
    pub baseline: Option<String>,
    /// The thesis's figures for this variant.
    pub thesis: Option<ThesisRow>,
    /// Learner.
    pub agent: DqnConfig,
    /// Which agents share initial weights.
    pub init_weights: InitWeights,
    /// Experience sharing.
    pub sharing: SharingConfig,
}

/// A parsed experiment: a name, a seed and one or more variants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Experiment {
    /// Experiment name (the results folder).
    pub name: String,
    /// Experiment seed from which every other seed derives.
    pub seed: u64,
    /// Variants in file order.
    pub variants: Vec<Variant>,
}

const TOP_ONLY: [&str; 2] = ["name", "seed"];

fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl Experiment {
    /// Reads and parses an experiment file; `.json` files are read as JSON, others as TOML.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: p.clone(),
            source,
        })?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let table: toml::Table = if is_json {
            serde_json::from_str(&text).map_err(|e| ConfigError::Syntax {
                path: p,
                format: "JSON",
                message: e.to_string(),
            })?
        } else {
            toml::from_str(&text).map_err(|e| ConfigError::Syntax {
                path: p,
                format: "TOML",
                message: e.to_string(),
            })?
        };
        Self::from_table(table)
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            path: "<text>".into(),
            format: "TOML",
            message: e.to_string(),
        })?;
        Self::from_table(table)
    }

    /// Resolves a parsed table: merges each `[[variants]]` entry over the shared keys.
    pub fn from_table(mut table: toml::Table) -> Result<Self, ConfigError> {
        let variants = match table.remove("variants") {
            None => vec![toml::Table::new()],
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .into_iter()
                .enumerate()
                .map(|(i, v)| match v {
                    toml::Value::Table(t) => Ok(t),
                    other => Err(ConfigError::File(format!(
                        "variants[{i}] must be a table, found {}",
                        other.type_str()
                    ))),
                })
                .collect::<Result<_, _>>()?,
            Some(other) => {
                return Err(ConfigError::File(format!(
                    "`variants` must be a non-empty array of tables ([[variants]]), found {}",
                    other.type_str()
                )));
            }
        };
        let name = match table.get("name") {
            Some(toml::Value::String(s)) if valid_name(s) => s.clone(),
            Some(v) => {
                return Err(ConfigError::File(format!(
                    "`name` = {v} is not allowed: letters, digits, '-', '_' and '.' only, not empty"
                )));
            }
            None => {
                return Err(ConfigError::File(
                    "missing key `name` (the experiment's name)".into(),
                ));
            }
        };
        let seed = match table.get("seed") {
            Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
            Some(v) => {
                return Err(ConfigError::File(format!(
                    "`seed` = {v} is not allowed: an integer ≥ 0"
                )));
            }
            None => {
                return Err(ConfigError::File(
                    "missing key `seed` (the experiment seed)".into(),
                ));
            }
        };
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for (index, vt) in variants.into_iter().enumerate() {
            for k in TOP_ONLY {
                if vt.contains_key(k) && k != "name" {
                    return Err(ConfigError::File(format!(
                        "variants[{index}]: `{k}` can only be set at the top of the file"
                    )));
                }
            }
            let vname = match vt.get("name") {
                Some(toml::Value::String(s)) if valid_name(s) => s.clone(),
                Some(v) => {
                    return Err(ConfigError::File(format!(
                        "variants[{index}]: `name` = {v} is not allowed: letters, digits, '-', '_' and '.' only"
                    )));
                }
                None if index == 0 && !table.contains_key("variants") => "default".to_string(),
                None => {
                    return Err(ConfigError::File(format!(
                        "variants[{index}] has no `name`"
                    )));
                }
            };
            if !seen.insert(vname.clone()) {
                return Err(ConfigError::File(format!(
                    "variant name `{vname}` is used twice"
                )));
            }
            let mut merged = table.clone();
            merge(&mut merged, &vt);
            merged.insert("name".into(), toml::Value::String(vname.clone()));
            merged.remove("seed");
            let raw: RawVariant = serde_path_to_error::deserialize(toml::Value::Table(merged))
                .map_err(|e| {
                    let key = e.path().to_string();
                    ConfigError::Key {
                        variant: vname.clone(),
                        key,
                        message: e.into_inner().message().to_string(),
                    }
                })?;
            out.push(resolve(raw, index)?);
        }
        for v in &out {
            if let Some(b) = &v.baseline
                && !out.iter().any(|x| &x.name == b)
            {
                return Err(ConfigError::Range {
                    variant: v.name.clone(),
                    key: "baseline".into(),
                    value: format!("\"{b}\""),
                    allowed: "the name of a variant of this file".into(),
                });
            }
        }
        Ok(Experiment {
            name,
            seed,
            variants: out,
        })
    }

    /// Total number of trials over all variants.
    pub fn total_trials(&self) -> usize {
        self.variants.iter().map(|v| v.trials).sum()
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s != "."
        && s != ".."
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

struct Check<'a> {
    variant: &'a str,
}

impl Check<'_> {
    fn ensure(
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

fn resolve(raw: RawVariant, index: usize) -> Result<Variant, ConfigError> {
    let c = Check { variant: &raw.name };
    let fr = raw.compat == Compat::Fasterrl;
    let a = &raw.agent;
    c.ensure(raw.trials >= 1, "trials", raw.trials, "an integer ≥ 1")?;
    c.ensure(
        raw.trials <= 1_000_000,
        "trials",
        raw.trials,
        "at most 1000000",
    )?;
    let g = &raw.goal;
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
    let max_steps = raw
        .env
        .max_episode_steps
        .or(raw.env.id.default_max_steps().map(|m| m as u64));
    if let Some(m) = max_steps {
        c.ensure(m >= 1, "env.max_episode_steps", m, "an integer ≥ 1")?;
    }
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
    let target_update = match a.target_update {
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
    };
    if let Some(gc) = a.grad_clip {
        c.ensure(
            gc > 0.0 && gc.is_finite(),
            "agent.grad_clip",
            gc,
            "a number > 0 (omit the key for no clipping)",
        )?;
    }
    let per = if a.prioritized {
        let p = a.per.clone().unwrap_or(RawPer {
            alpha: None,
            beta_start: None,
            beta_frames: None,
            eps: None,
            priority: None,
            beta_cap: None,
            weight_norm: None,
        });
        let cfg = PerConfig {
            alpha: p.alpha.unwrap_or(0.6),
            beta_start: p.beta_start.unwrap_or(0.4),
            beta_frames: p.beta_frames.unwrap_or(10_000),
            eps: p.eps.unwrap_or(1e-6),
            priority: p.priority.unwrap_or(if fr {
                PriorityRule::WeightedSquaredTd
            } else {
                PriorityRule::AbsTd
            }),
            beta_cap: p.beta_cap.unwrap_or(!fr),
            weight_norm: p.weight_norm.unwrap_or(if fr {
                WeightNorm::BatchMax
            } else {
                WeightNorm::GlobalMin
            }),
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
        Some(cfg)
    } else {
        // `agent.per` may sit in the shared keys of a file whose variants differ in
        // `agent.prioritized`; it is used only by the prioritized ones.
        None
    };
    let agent = DqnConfig {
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
        timeout_is_terminal: a.timeout_is_terminal.unwrap_or(fr),
        per,
        network: a.network,
        learn_every: a.learn_every.unwrap_or(1),
    };
    let agents = raw.agents.unwrap_or(1);
    c.ensure(
        (1..=64).contains(&agents),
        "agents",
        agents,
        "an integer in 1..=64",
    )?;
    if let Some(le) = a.learn_every {
        c.ensure(
            (1..=1000).contains(&le),
            "agent.learn_every",
            le,
            "an integer in 1..=1000",
        )?;
    }
    // A custom environment's shapes are known only when the program builds it: the runner
    // checks them then.
    let shape = raw.env.id.observation_space().map(|s| s.shape());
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
        format!("{:?}", agent.network),
        "\"mlp\" for vector observations (CNNs need an image environment such as FindTheGoal)",
    )?;
    let sharing = match &raw.sharing {
        None => SharingConfig::none(),
        Some(sh) => resolve_sharing(&c, sh, fr, dim, image, agent.per.is_some())?,
    };
    Ok(Variant {
        name: raw.name.clone(),
        agents: agents as usize,
        baseline: raw.baseline.clone(),
        thesis: raw.thesis.clone(),
        sharing,
        index,
        description: raw.description.clone(),
        trials: raw.trials as usize,
        compat: raw.compat,
        env: EnvConfig {
            id: raw.env.id,
            max_episode_steps: max_steps.map(|m| m as usize),
        },
        goal: Goal {
            window: g.window as usize,
            bound: g.bound,
            max_episodes: g.max_episodes as usize,
        },
        init_weights: a.init_weights.unwrap_or(if fr {
            InitWeights::SameEverywhere
        } else {
            InitWeights::Independent
        }),
        agent,
    })
}

fn resolve_sharing(
    c: &Check,
    sh: &RawSharing,
    fr: bool,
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
    let tile_offsets = match (&sh.tile_offsets, sh.tilings) {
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
    };
    if sh.method.is_prioritized() {
        c.ensure(
            prioritized,
            "sharing.method",
            format!("{:?}", sh.method),
            "prioritized methods need agent.prioritized = true",
        )?;
    }
    Ok(SharingConfig {
        method: sh.method,
        kappa: kappa as usize,
        zeta: zeta as usize,
        bins,
        bounds: sh.bounds.clone(),
        tile_offsets,
        dedup_tiles: sh.dedup_tiles.unwrap_or(false),
        fasterrl_draws: sh.fasterrl_draws.unwrap_or(fr),
        received_priority: sh.received_priority.unwrap_or(if fr {
            ReceivedPriority::Max
        } else {
            ReceivedPriority::Teacher
        }),
        completion_lag: sh.completion_lag.unwrap_or(fr),
        finished_teach: sh.finished_teach.unwrap_or(true),
        skip_known: sh.skip_known.unwrap_or(false),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
name = "t"
seed = 1
trials = 3
[env]
id = "CartPole-v0"
[goal]
window = 10
bound = 199
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
"#;

    fn err(extra: &str) -> String {
        match Experiment::parse(&format!("{BASE}{extra}")) {
            Ok(_) => panic!("accepted: {extra}"),
            Err(e) => e.to_string(),
        }
    }

    fn with(key_line: &str, section: &str) -> String {
        // Replaces a line in BASE to build a bad config.
        let key = key_line.split('=').next().unwrap_or("").trim();
        let mut out = String::new();
        let mut in_section = section.is_empty();
        for line in BASE.lines() {
            if line.starts_with('[') {
                in_section = line == format!("[{section}]");
            }
            if in_section && line.split('=').next().map(str::trim) == Some(key) {
                out.push_str(key_line);
            } else {
                out.push_str(line);
            }
            out.push('\n');
        }
        match Experiment::parse(&out) {
            Ok(_) => panic!("accepted: {key_line}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn base_resolves_with_defaults() {
        let e = Experiment::parse(BASE).unwrap();
        assert_eq!(e.variants.len(), 1);
        let v = &e.variants[0];
        assert_eq!(v.name, "default");
        assert_eq!(v.env.max_episode_steps, Some(200));
        assert_eq!(v.agent.target_update, TargetUpdate::Soft { tau: 0.005 });
        assert!(
            !v.agent.timeout_is_terminal
                && v.init_weights == InitWeights::Independent
                && v.agent.double
        );
        assert_eq!((v.agents, v.sharing.method), (1, ShareMethod::None));
    }

    #[test]
    fn compat_preset_sets_quirks_and_explicit_keys_win() {
        let e = Experiment::parse(&format!(
            "{BASE}\n[[variants]]\nname = \"a\"\ncompat = \"fasterrl\"\nagent.prioritized = true\n\
             [[variants]]\nname = \"b\"\ncompat = \"fasterrl\"\nagent.timeout_is_terminal = false\n"
        ))
        .unwrap();
        let a = &e.variants[0];
        assert!(a.agent.timeout_is_terminal && a.init_weights == InitWeights::SameEverywhere);
        let per = a.agent.per.as_ref().unwrap();
        assert_eq!(per.priority, PriorityRule::WeightedSquaredTd);
        assert!(!per.beta_cap);
        assert_eq!(per.weight_norm, WeightNorm::BatchMax);
        assert!(!e.variants[1].agent.timeout_is_terminal);
        assert_eq!(e.variants[1].index, 1);
    }

    #[test]
    fn unknown_keys_are_rejected_with_their_path() {
        let m = err("\n[[variants]]\nname = \"x\"\nagent.lrr = 3\n");
        assert!(m.contains("agent") && m.contains("lrr"), "{m}");
        let m = err("\nfoo = 1\n");
        assert!(m.contains("foo"), "{m}");
    }

    #[test]
    fn wrong_types_are_rejected_with_their_path() {
        let m = with("lr = \"fast\"", "agent");
        assert!(m.contains("agent.lr"), "{m}");
        let m = with("id = \"Pong\"", "env");
        assert!(m.contains("env.id") && m.contains("Pong"), "{m}");
    }

    #[test]
    fn out_of_range_values_name_key_value_and_rule() {
        for (line, section, key) in [
            ("lr = -0.1", "agent", "agent.lr"),
            ("lr = 0.0", "agent", "agent.lr"),
            ("gamma = 1.5", "agent", "agent.gamma"),
            ("batch_size = 0", "agent", "agent.batch_size"),
            ("buffer_size = 16", "agent", "agent.buffer_size"),
            ("window = 2000", "goal", "goal.window"),
            ("eps_final = 2.0", "agent", "agent.eps_final"),
            ("hidden = []", "agent", "agent.hidden"),
        ] {
            let m = with(line, section);
            let value = line.split('=').nth(1).unwrap().trim();
            assert!(m.contains(key), "{line}: {m}");
            assert!(m.contains(value.trim_end_matches(".0")), "{line}: {m}");
            assert!(m.contains("allowed"), "{line}: {m}");
        }
        let m = with("trials = 0", "");
        assert!(m.contains("trials") && m.contains('0'), "{m}");
    }

    #[test]
    fn hidden_sizes_belong_to_the_mlp_only() {
        let cnn = BASE
            .replace("CartPole-v0", "FindTheGoal")
            .replace("hidden = [16, 8]", "network = \"small_cnn\"");
        let e = Experiment::parse(&cnn).unwrap();
        assert_eq!(e.variants[0].agent.network, Network::SmallCnn);
        let m = match Experiment::parse(&cnn.replace("[agent]", "[agent]\nhidden = [512]")) {
            Ok(_) => panic!("hidden sizes accepted for a CNN"),
            Err(e) => e.to_string(),
        };
        assert!(m.contains("agent.hidden") && m.contains("mlp"), "{m}");
        let m = match Experiment::parse(&BASE.replace("hidden = [16, 8]\n", "")) {
            Ok(_) => panic!("an MLP without hidden sizes accepted"),
            Err(e) => e.to_string(),
        };
        assert!(m.contains("agent.hidden"), "{m}");
    }

    #[test]
    fn sharing_section_resolves_and_validates() {
        let e = Experiment::parse(&format!(
            "{BASE}\n[[variants]]\nname = \"f\"\nagents = 2\ncompat = \"fasterrl\"\nbaseline = \"f\"\n\
             sharing.method = \"focused\"\nsharing.tilings = 5\n"
        ))
        .unwrap();
        let s = &e.variants[0].sharing;
        assert_eq!(
            (s.method, s.kappa, s.zeta, s.tile_offsets.len()),
            (ShareMethod::Focused, 128, 10, 5)
        );
        assert_eq!(s.bins, vec![10; 4]);
        assert!(
            s.completion_lag && s.fasterrl_draws && s.received_priority == ReceivedPriority::Max
        );
        let m = err("\n[[variants]]\nname = \"p\"\nsharing.method = \"prioritized\"\n");
        assert!(
            m.contains("sharing.method") && m.contains("agent.prioritized"),
            "{m}"
        );
        let m = err(
            "\n[[variants]]\nname = \"p\"\nsharing.method = \"focused\"\nsharing.tilings = 7\n",
        );
        assert!(m.contains("sharing.tilings") && m.contains('7'), "{m}");
        let m = err(
            "\n[[variants]]\nname = \"p\"\nsharing.method = \"focused\"\nsharing.bins = [3, 3]\n",
        );
        assert!(m.contains("sharing.bins"), "{m}");
        let m = err("\n[[variants]]\nname = \"p\"\nagents = 65\n");
        assert!(m.contains("agents") && m.contains("65"), "{m}");
        let m = err("\n[[variants]]\nname = \"p\"\nbaseline = \"nope\"\n");
        assert!(m.contains("baseline") && m.contains("nope"), "{m}");
        let m = err("\n[[variants]]\nname = \"p\"\nsharing.method = \"telepathy\"\n");
        assert!(m.contains("sharing.method"), "{m}");
    }

    #[test]
    fn duplicate_variant_names_are_rejected() {
        let m = err("\n[[variants]]\nname = \"x\"\n[[variants]]\nname = \"x\"\n");
        assert!(m.contains("twice"), "{m}");
    }

    #[test]
    fn json_is_accepted() {
        let e = Experiment::parse(BASE).unwrap();
        let dir = std::env::temp_dir().join(format!("maces-json-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("e.json");
        let json = r#"{"name":"t","seed":1,"trials":3,"env":{"id":"CartPole-v0"},
            "goal":{"window":10,"bound":199,"max_episodes":1000},
            "agent":{"hidden":[16,8],"lr":0.001,"gamma":0.99,"batch_size":32,"buffer_size":20000,
                     "eps_start":1.0,"eps_final":0.0,"eps_decay_frames":4000}}"#;
        std::fs::write(&p, json).unwrap();
        let j = Experiment::load(&p).unwrap();
        assert_eq!(j, e);
        std::fs::remove_dir_all(&dir).ok();
    }
}
