//! Experiment files (TOML, or JSON): the resolved types ([`types`]), the loader
//! ([`load`]), the toolkit every learner family's config section is built with ([`kit`]),
//! the compat presets and the TOML writer.
//!
//! Invariant: a config that passes [`Experiment::parse`] is fully resolved (every default
//! and preset applied) and valid; every rejection names the key, the value and what is allowed.

pub(crate) mod kit;
mod layer;
mod load;
pub use load::MAX_CONFIG_BYTES;
pub(crate) mod raw;
pub mod sweep;
mod team;
#[cfg(test)]
mod tests;
pub(crate) mod types;
pub(crate) mod write;

pub use types::{
    Compat, ConfigError, EnvConfig, Experiment, Goal, InitWeights, MAX_NAME_LEN, MAX_TRIALS,
    Perturbation, SaveSpec, Seeding, TeamMember, ThesisRow, Variant, valid_name,
};
