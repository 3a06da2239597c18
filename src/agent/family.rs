//! What a learner family is to the registry: its name, its `algorithm` values, its config
//! parser and the reader of its settings' JSON form.
//!
//! Invariant: a family's parser and JSON reader give settings of that family only.

use super::settings::{AgentConfig, LearnerSettings};
use crate::experiment::config::kit::Parsed;
use crate::experiment::config::types::ConfigError;

/// Parses one merged variant table (its `name` set) at position `index` of the file.
pub type ParseFn = fn(toml::Table, usize) -> Result<Parsed, ConfigError>;

/// Reads a family's settings back from their JSON form (a manifest); `None` if not its own.
pub type FromJsonFn = fn(&serde_json::Value) -> Option<AgentConfig>;

/// One learner family, as the registry lists it.
#[derive(Debug, Clone, Copy)]
pub struct Family {
    /// Registry name (what [`LearnerSettings::family`](LearnerSettings::family) returns).
    pub name: &'static str,
    /// The `algorithm` values that select this family; the first family also takes a
    /// variant without `algorithm`.
    pub algorithms: &'static [&'static str],
    /// The config parser.
    pub parse: ParseFn,
    /// The reader of the settings' JSON form.
    pub from_json: FromJsonFn,
}

/// `from_json` for a family whose settings type is its JSON form.
pub fn from_json_as<T>(v: &serde_json::Value) -> Option<AgentConfig>
where
    T: LearnerSettings + serde::de::DeserializeOwned,
{
    serde_json::from_value::<T>(v.clone())
        .ok()
        .map(AgentConfig::new)
}
