//! Reading an experiment file: TOML or JSON, `[[variants]]` merged over the shared keys,
//! the compat preset under them, each variant resolved by the learner family its
//! `algorithm` selects (the [registry](crate::agent::registry)).
//!
//! Invariant: a config that passes [`Experiment::parse`] is fully resolved (every default
//! and preset applied) and valid; every rejection names the key, the value and what is allowed.

use super::kit::Parsed;
use super::layer;
use super::types::{ConfigError, Experiment, MAX_TRIALS, SaveSpec, Variant, valid_name};
use crate::agent::registry;
use std::path::Path;

/// Resolves one merged variant table through the family its `algorithm` selects.
fn resolve_merged(merged: toml::Table, vname: &str, index: usize) -> Result<Parsed, ConfigError> {
    let algorithm = merged
        .get("algorithm")
        .and_then(|a| a.as_str())
        .map(str::to_string);
    let Some(family) = registry::find(algorithm.as_deref()) else {
        return Err(ConfigError::Range {
            variant: vname.to_string(),
            key: "algorithm".into(),
            value: format!("\"{}\"", algorithm.unwrap_or_default()),
            allowed: format!("one of {}", registry::algorithm_names().join(", ")),
        });
    };
    (family.parse)(merged, index)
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
            "`name` = {v} is not allowed: letters, digits and -_.=,@ only, not starting with '.', 1 to 200 characters"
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
/// The `[save]` table, taken out of the shared keys.
fn top_save(table: &mut toml::Table) -> Result<SaveSpec, ConfigError> {
    let Some(v) = table.remove("save") else {
        return Ok(SaveSpec::default());
    };
    let save: SaveSpec = v.try_into().map_err(|e: toml::de::Error| {
        ConfigError::File(format!(
            "[save]: {}; it takes `final` and `best` (true/false) and `every` (episodes)",
            e.message().trim()
        ))
    })?;
    if save.every == Some(0) {
        return Err(ConfigError::File(
            "[save]: `every` = 0 is not allowed: a number of episodes ≥ 1".into(),
        ));
    }
    Ok(save)
}

fn variant_name(vt: &toml::Table, index: usize, has_variants: bool) -> Result<String, ConfigError> {
    match vt.get("name") {
        Some(toml::Value::String(s)) if valid_name(s) => Ok(s.clone()),
        Some(v) => Err(ConfigError::File(format!(
            "variants[{index}]: `name` = {v} is not allowed: letters, digits and -_.=,@ only, not starting with '.', 1 to 200 characters"
        ))),
        None if index == 0 && !has_variants => Ok("default".to_string()),
        None => Err(ConfigError::File(format!(
            "variants[{index}] has no `name`"
        ))),
    }
}

/// Every `baseline` names another variant of the file, or a team's member
/// (`<variant>.<member>`).
fn check_baselines(out: &[Variant]) -> Result<(), ConfigError> {
    let groups: Vec<String> = out
        .iter()
        .flat_map(|v| v.team.iter().map(|m| format!("{}.{}", v.name, m.name)))
        .collect();
    if let Some(g) = groups.iter().find(|g| out.iter().any(|v| &v.name == *g)) {
        return Err(ConfigError::File(format!(
            "variant name `{g}` is also a team member's report name (<variant>.<member>): rename one"
        )));
    }
    for v in out {
        for m in &v.team {
            let own = format!("{}.{}", v.name, m.name);
            if let Some(b) = &m.baseline
                && (b == &own || !(groups.contains(b) || out.iter().any(|x| &x.name == b)))
            {
                return Err(ConfigError::Range {
                    variant: v.name.clone(),
                    key: format!("agents (`{}`).baseline", m.name),
                    value: format!("\"{b}\""),
                    allowed:
                        "another variant of this file, or another team member as <variant>.<member>"
                            .into(),
                });
            }
        }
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
            && !groups.contains(b)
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

/// A parser's message with every line cut to [`Shortened::WIDTH`] characters: the TOML
/// parser quotes the offending line whole, which for one long line is megabytes.
#[derive(Debug)]
struct Shortened(String);

impl Shortened {
    const WIDTH: usize = 200;
    fn of(e: &dyn std::fmt::Display) -> Self {
        let lines: Vec<String> = e
            .to_string()
            .lines()
            .map(|l| match l.char_indices().nth(Self::WIDTH) {
                Some((at, _)) => format!(
                    "{}… ({} more characters)",
                    &l[..at],
                    l[at..].chars().count()
                ),
                None => l.to_string(),
            })
            .collect();
        Shortened(lines.join("\n"))
    }
}

impl std::fmt::Display for Shortened {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Shortened {}

/// Largest experiment file read (16 MiB).
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// A JSON object as the table of an experiment file; `path` names it in errors.
fn json_table(text: &str, path: std::path::PathBuf) -> Result<toml::Table, ConfigError> {
    serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
        path,
        format: "JSON",
        source: Box::new(Shortened::of(&e)),
    })
}

impl Experiment {
    /// Reads and parses an experiment file; `.json` files are read as JSON, others as TOML.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_table(Self::load_table(path)?)
    }

    /// Reads an experiment file as its table of keys, unresolved (for a caller that sets
    /// keys before [`Experiment::from_table`] resolves it).
    pub fn load_table(path: &Path) -> Result<toml::Table, ConfigError> {
        let p = path.to_path_buf();
        let read_err = |source| ConfigError::Read {
            path: p.clone(),
            source,
        };
        // Look before reading: a device or a pipe (/dev/zero) would never end.
        let md = std::fs::metadata(path).map_err(read_err)?;
        if !md.is_file() {
            return Err(ConfigError::File(format!(
                "{} is not a regular file: an experiment file is a TOML or JSON file",
                path.display()
            )));
        }
        if md.len() > MAX_CONFIG_BYTES {
            return Err(ConfigError::File(format!(
                "{} is {} bytes: experiment files are at most {MAX_CONFIG_BYTES} bytes (16 MiB)",
                path.display(),
                md.len()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(read_err)?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        if is_json {
            json_table(&text, p)
        } else {
            toml::from_str(&text).map_err(|e| ConfigError::Syntax {
                path: p,
                format: "TOML",
                source: Box::new(Shortened::of(&e)),
            })
        }
    }

    /// Parses JSON text with the keys of an experiment file (what Python's `maces.run`
    /// sends for a dict).
    pub fn parse_json(text: &str) -> Result<Self, ConfigError> {
        Self::from_table(json_table(text, "<dict>".into())?)
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            path: "<text>".into(),
            format: "TOML",
            source: Box::new(Shortened::of(&e)),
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
        let sweep = table.remove("sweep");
        let swept = sweep.is_some();
        let variants = if swept {
            let names = variants
                .iter()
                .enumerate()
                .map(|(i, vt)| variant_name(vt, i, has_variants))
                .collect::<Result<Vec<_>, _>>()?;
            super::sweep::expand(&table, variants, names, sweep, seed, has_variants)?
        } else {
            variants
        };
        let has_variants = has_variants || swept;
        let save = top_save(&mut table)?;
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        let mut unused: Vec<(String, &str)> = Vec::new();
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
            merged.insert("name".into(), toml::Value::String(vname.clone()));
            merged.remove("seed");
            let parsed = super::team::resolve(merged, &vname, |mut t| {
                layer::apply_preset(&mut t)
                    .map_err(|m| ConfigError::File(format!("variant `{vname}`: {m}")))?;
                resolve_merged(t, &vname, index)
            })?;
            if let Some(key) = parsed.unused {
                unused.push((vname.clone(), key));
            }
            out.push(parsed.variant);
        }
        check_baselines(&out)?;
        // A key given where it is not used (`agent.per` without `agent.prioritized`) may sit
        // in the shared keys for the variants that use it, but some variant must.
        if let Some((v, key)) = unused
            .iter()
            .find(|(_, key)| !out.iter().any(|x| x.agent.settings().uses(key)))
        {
            return Err(ConfigError::Range {
                variant: v.clone(),
                key: key.to_string(),
                value: "(a table)".into(),
                allowed: "only with agent.prioritized = true in some variant: no variant of this file uses it".into(),
            });
        }
        Ok(Experiment {
            name,
            seed,
            variants: out,
            save,
        })
    }

    /// Total number of trials over all variants.
    pub fn total_trials(&self) -> usize {
        self.variants.iter().map(|v| v.trials).sum()
    }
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
