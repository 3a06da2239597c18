//! Experiment files (TOML, or JSON): parsing, variant merging, compat presets, validation.
//!
//! Invariant: a config that passes [`Experiment::parse`] is fully resolved (every default
//! and preset applied) and valid; every rejection names the key, the value and what is allowed.

use crate::agent::DqnConfig;
use crate::env::{EnvId, Space};
use crate::sharing::SharingConfig;
use raw::{RawDdpg, RawLinear, RawPolicy, RawTabular, RawVariant};
use resolve::resolve;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tabular::{resolve_linear, resolve_tabular};

/// Errors in an experiment file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// File path.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML / JSON.
    #[error("{} is not valid {format}", path.display())]
    Syntax {
        /// File path (`<text>` for parsed text).
        path: PathBuf,
        /// "TOML" or "JSON".
        format: &'static str,
        /// The parser's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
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
    /// Episode step limit (Gymnasium's default when absent; `None` for `custom`, whose
    /// environment ends its own episodes, and for CliffWalking, which has none).
    pub max_episode_steps: Option<usize>,
    /// FrozenLake: slippery ice (default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub is_slippery: Option<bool>,
    /// FrozenLake: a map of `S`, `F`, `H`, `G` rows instead of the id's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<Vec<String>>,
    /// Continuous actions offered as `action_bins` evenly spaced values per dimension
    /// (`env::DiscreteActions`), for DQN and the tabular learners.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_bins: Option<usize>,
    /// How a classic-control env draws its initial states.
    #[serde(default, skip_serializing_if = "Seeding::is_maces")]
    pub seeding: Seeding,
    /// A Gymnasium environment id (`env.id = "gymnasium:<id>"`, with `id` = `custom`),
    /// built through Python by the `maces` package.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gymnasium: Option<String>,
    /// Find the Goal: where the agent starts and the goal is (`None`: the random room).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<crate::env::Layout>,
}

/// Where a classic-control environment's initial states come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Seeding {
    /// maces's generator, seeded with the reset seed.
    #[default]
    Maces,
    /// NumPy's generator as Gymnasium seeds it: the same initial states as Gymnasium's env
    /// reset with the same seeds.
    Gymnasium,
}

impl Seeding {
    fn is_maces(&self) -> bool {
        *self == Seeding::Maces
    }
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
    /// Learner: Double DQN, or a tabular TD learner.
    pub agent: AgentConfig,
    /// Which agents share initial weights.
    pub init_weights: InitWeights,
    /// Experience sharing.
    pub sharing: SharingConfig,
}

/// The learner of a variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AgentConfig {
    /// Double DQN (`algorithm = "dqn"`, the default).
    Dqn(DqnConfig),
    /// Tabular control (`q_learning`, `sarsa`, `expected_sarsa`, `n_step_sarsa`,
    /// `tree_backup`, `monte_carlo`).
    Tabular(crate::agent::TabularConfig),
    /// Tile-coded linear control (`linear_sarsa`, `linear_q_learning`).
    Linear(crate::agent::LinearConfig),
    /// A policy learner (`cem`, `reinforce`, `actor_critic`, `a2c`).
    Policy(crate::agent::PgConfig),
    /// DDPG (`ddpg`).
    Ddpg(crate::agent::DdpgConfig),
}

impl Variant {
    /// The DQN settings, for a DQN variant.
    pub fn dqn(&self) -> Option<&DqnConfig> {
        match &self.agent {
            AgentConfig::Dqn(d) => Some(d),
            _ => None,
        }
    }
}

impl EnvConfig {
    /// The action space the learner sees: the id's, or `Discrete(bins^d)` with
    /// `action_bins` (`None` for `custom`).
    pub fn action_space(&self) -> Option<Space> {
        let space = self.id.action_space()?;
        match (self.action_bins, &space) {
            (Some(k), Space::Box { shape, .. }) => {
                let d: usize = shape.iter().product();
                Some(Space::Discrete(k.pow(d as u32)))
            }
            _ => Some(space),
        }
    }

    /// The options of the environment (FrozenLake's).
    pub fn options(&self) -> crate::env::EnvOptions {
        crate::env::EnvOptions {
            is_slippery: self.is_slippery,
            map: self.map.clone(),
            gymnasium_seeding: self.seeding == Seeding::Gymnasium,
            layout: self.layout.unwrap_or_default(),
        }
    }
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

/// Resolves one merged variant table with the keys its `algorithm` allows; also says
/// whether it gave `agent.per` without `agent.prioritized`.
fn resolve_merged(
    merged: toml::Table,
    vname: &str,
    index: usize,
) -> Result<(Variant, bool), ConfigError> {
    let key_error = |e: serde_path_to_error::Error<toml::de::Error>| ConfigError::Key {
        variant: vname.to_string(),
        key: e.path().to_string(),
        message: e.into_inner().message().to_string(),
    };
    let algorithm = merged
        .get("algorithm")
        .and_then(|a| a.as_str())
        .map(str::to_string);
    if let Some(a) = algorithm.as_deref()
        && !ALGORITHMS.contains(&a)
    {
        return Err(ConfigError::Range {
            variant: vname.to_string(),
            key: "algorithm".into(),
            value: format!("\"{a}\""),
            allowed: format!("one of {}", ALGORITHMS.join(", ")),
        });
    }
    let table = toml::Value::Table(merged);
    match algorithm.as_deref() {
        Some("cem" | "reinforce" | "actor_critic" | "a2c") => {
            let raw: RawVariant<RawPolicy> =
                serde_path_to_error::deserialize(table).map_err(key_error)?;
            Ok((policy::resolve_policy(raw, index)?, false))
        }
        Some("ddpg") => {
            let raw: RawVariant<RawDdpg> =
                serde_path_to_error::deserialize(table).map_err(key_error)?;
            Ok((policy::resolve_ddpg(raw, index)?, false))
        }
        Some(a) if a.starts_with("linear_") => {
            let raw: RawVariant<RawLinear> =
                serde_path_to_error::deserialize(table).map_err(key_error)?;
            Ok((resolve_linear(raw, index)?, false))
        }
        Some(a) if a != "dqn" => {
            let raw: RawVariant<RawTabular> =
                serde_path_to_error::deserialize(table).map_err(key_error)?;
            Ok((resolve_tabular(raw, index)?, false))
        }
        _ => {
            let raw: RawVariant = serde_path_to_error::deserialize(table).map_err(key_error)?;
            let per_given = raw.agent.per.is_some() && !raw.agent.prioritized;
            Ok((resolve(raw, index)?, per_given))
        }
    }
}

/// The `[[variants]]` tables (one empty table when the file has none).
fn variant_tables(v: Option<toml::Value>) -> Result<Vec<toml::Table>, ConfigError> {
    match v {
        None => Ok(vec![toml::Table::new()]),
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
            .collect(),
        Some(other) => Err(ConfigError::File(format!(
            "`variants` must be a non-empty array of tables ([[variants]]), found {}",
            other.type_str()
        ))),
    }
}

/// The top-level `name`.
fn top_name(table: &toml::Table) -> Result<String, ConfigError> {
    match table.get("name") {
        Some(toml::Value::String(s)) if valid_name(s) => Ok(s.clone()),
        Some(v) => Err(ConfigError::File(format!(
            "`name` = {v} is not allowed: letters, digits, '-', '_' and '.' only, 1 to 200 characters"
        ))),
        None => Err(ConfigError::File(
            "missing key `name` (the experiment's name)".into(),
        )),
    }
}

/// The top-level `seed`.
fn top_seed(table: &toml::Table) -> Result<u64, ConfigError> {
    match table.get("seed") {
        Some(toml::Value::Integer(s)) if *s >= 0 => Ok(*s as u64),
        Some(v) => Err(ConfigError::File(format!(
            "`seed` = {v} is not allowed: an integer ≥ 0"
        ))),
        None => Err(ConfigError::File(
            "missing key `seed` (the experiment seed)".into(),
        )),
    }
}

/// The name of variant `index` (`default` for the one variant of a file without any).
fn variant_name(vt: &toml::Table, index: usize, has_variants: bool) -> Result<String, ConfigError> {
    match vt.get("name") {
        Some(toml::Value::String(s)) if valid_name(s) => Ok(s.clone()),
        Some(v) => Err(ConfigError::File(format!(
            "variants[{index}]: `name` = {v} is not allowed: letters, digits, '-', '_' and '.' only, 1 to 200 characters"
        ))),
        None if index == 0 && !has_variants => Ok("default".to_string()),
        None => Err(ConfigError::File(format!(
            "variants[{index}] has no `name`"
        ))),
    }
}

/// Every `baseline` names another variant of the file.
fn check_baselines(out: &[Variant]) -> Result<(), ConfigError> {
    for v in out {
        if v.baseline.as_ref() == Some(&v.name) {
            return Err(ConfigError::Range {
                variant: v.name.clone(),
                key: "baseline".into(),
                value: format!("\"{}\"", v.name),
                allowed: "another variant: a variant is not compared with itself".into(),
            });
        }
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
    Ok(())
}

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
        let p = path.to_path_buf();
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
                source: Box::new(e),
            })?
        } else {
            toml::from_str(&text).map_err(|e| ConfigError::Syntax {
                path: p,
                format: "TOML",
                source: Box::new(e),
            })?
        };
        Self::from_table(table)
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            path: "<text>".into(),
            format: "TOML",
            source: Box::new(e),
        })?;
        Self::from_table(table)
    }

    /// Resolves a parsed table: merges each `[[variants]]` entry over the shared keys,
    /// then the compat preset under them.
    pub fn from_table(mut table: toml::Table) -> Result<Self, ConfigError> {
        let has_variants = table.contains_key("variants");
        let variants = variant_tables(table.remove("variants"))?;
        let name = top_name(&table)?;
        let seed = top_seed(&table)?;
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        let mut per_unused = None;
        for (index, vt) in variants.into_iter().enumerate() {
            if vt.contains_key("seed") {
                return Err(ConfigError::File(format!(
                    "variants[{index}]: `seed` can only be set at the top of the file"
                )));
            }
            let vname = variant_name(&vt, index, has_variants)?;
            if !seen.insert(vname.clone()) {
                return Err(ConfigError::File(format!(
                    "variant name `{vname}` is used twice"
                )));
            }
            let mut merged = table.clone();
            merge(&mut merged, &vt);
            layer::apply_preset(&mut merged);
            merged.insert("name".into(), toml::Value::String(vname.clone()));
            merged.remove("seed");
            let (variant, per_given) = resolve_merged(merged, &vname, index)?;
            if per_given {
                per_unused.get_or_insert(vname.clone());
            }
            out.push(variant);
        }
        check_baselines(&out)?;
        if let Some(v) = per_unused
            && out.iter().all(|x| x.dqn().is_none_or(|d| d.per.is_none()))
        {
            return Err(ConfigError::Range {
                variant: v,
                key: "agent.per".into(),
                value: "(a table)".into(),
                allowed: "only with agent.prioritized = true in some variant: no variant of this file uses it".into(),
            });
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

/// The `algorithm` names.
pub const ALGORITHMS: [&str; 15] = [
    "dqn",
    "q_learning",
    "sarsa",
    "expected_sarsa",
    "n_step_sarsa",
    "tree_backup",
    "n_step_q",
    "monte_carlo",
    "linear_sarsa",
    "linear_q_learning",
    "cem",
    "reinforce",
    "actor_critic",
    "a2c",
    "ddpg",
];

/// Longest experiment or variant name: `<name>.jsonl` and `<name>.tmp` must fit in the
/// 255 bytes most file systems allow for a file name.
pub const MAX_NAME_LEN: usize = 200;

/// Most trials per variant.
pub const MAX_TRIALS: u64 = 1_000_000;

/// True when `s` can be an experiment or variant name: it becomes a file or folder name,
/// so letters, digits, '-', '_' and '.' only, not `.` or `..`, at most [`MAX_NAME_LEN`].
pub fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_NAME_LEN
        && s != "."
        && s != ".."
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

impl Experiment {
    /// Sets the trials of every variant (e.g. from the command line), with the config's rule.
    pub fn set_trials(&mut self, trials: u64) -> Result<(), ConfigError> {
        if !(1..=MAX_TRIALS).contains(&trials) {
            return Err(ConfigError::Range {
                variant: "(all)".into(),
                key: "trials".into(),
                value: trials.to_string(),
                allowed: format!("an integer in 1..={MAX_TRIALS}"),
            });
        }
        self.variants
            .iter_mut()
            .for_each(|v| v.trials = trials as usize);
        Ok(())
    }
}

mod layer;
mod policy;
mod raw;
mod resolve;
mod tabular;
#[cfg(test)]
mod tests;
mod write;
