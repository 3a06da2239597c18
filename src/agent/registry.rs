//! The learner families: one line each (name, `algorithm` values, config parser, reader of
//! the manifest's JSON), and the families users register at run time.
//!
//! Invariant: an `algorithm` value names at most one family, so a config file means the
//! same learner whatever was registered after it was written.

pub use super::family::{Family, FromJsonFn, ParseFn, from_json_as};
use super::settings::AgentConfig;
use serde::Deserialize;
use std::sync::RwLock;

/// Why a family cannot be registered.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// An `algorithm` value or family name is taken.
    #[error(
        "cannot register learner family `{family}`: `{name}` is already taken by family `{holder}`"
    )]
    Taken {
        /// The family being registered.
        family: String,
        /// The name already in use.
        name: String,
        /// The family that holds it.
        holder: String,
    },
}

/// The built-in families, in the order their JSON forms are tried.
fn builtin() -> [Family; 7] {
    [
        super::dqn::config::FAMILY,
        super::tabular::config::FAMILY,
        super::linear::config::FAMILY,
        super::pg::config::FAMILY,
        super::ddpg::config::FAMILY,
        super::td3::config::FAMILY,
        super::sac::config::FAMILY,
    ]
}

static REGISTERED: RwLock<Vec<Family>> = RwLock::new(Vec::new());

/// Every family: the built-in ones, then those registered, in registration order.
pub fn families() -> Vec<Family> {
    let mut all = builtin().to_vec();
    match REGISTERED.read() {
        Ok(r) => all.extend(r.iter().copied()),
        Err(p) => all.extend(p.into_inner().iter().copied()),
    }
    all
}

/// Registers a learner family defined outside the crate; config files can then name its
/// `algorithm` values. Registering the same family (same name and parser) again is a no-op.
pub fn register(family: Family) -> Result<(), RegistryError> {
    let mut reg = match REGISTERED.write() {
        Ok(r) => r,
        Err(p) => p.into_inner(),
    };
    let mut all = builtin().to_vec();
    all.extend(reg.iter().copied());
    if all
        .iter()
        .any(|f| f.name == family.name && std::ptr::fn_addr_eq(f.parse, family.parse))
    {
        return Ok(());
    }
    for f in &all {
        let clash = std::iter::once(&family.name)
            .chain(family.algorithms)
            .find(|n| **n == f.name || f.algorithms.contains(n));
        if let Some(n) = clash {
            return Err(RegistryError::Taken {
                family: family.name.to_string(),
                name: n.to_string(),
                holder: f.name.to_string(),
            });
        }
    }
    reg.push(family);
    Ok(())
}

/// The family an `algorithm` value selects (`None`: the default family, DQN).
pub fn find(algorithm: Option<&str>) -> Option<Family> {
    let all = families();
    match algorithm {
        None => all.first().copied(),
        Some(a) => all.into_iter().find(|f| f.algorithms.contains(&a)),
    }
}

/// Every `algorithm` value, family by family.
pub fn algorithm_names() -> Vec<&'static str> {
    families()
        .iter()
        .flat_map(|f| f.algorithms.iter().copied())
        .collect()
}

impl<'de> Deserialize<'de> for AgentConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = serde_json::Value::deserialize(d)?;
        families()
            .iter()
            .find_map(|f| (f.from_json)(&v))
            .ok_or_else(|| {
                serde::de::Error::custom(
                    "agent settings of no registered learner family (is the family that wrote \
                     them registered?)",
                )
            })
    }
}
