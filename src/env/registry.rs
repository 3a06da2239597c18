//! The environments maces knows by id: the built-in ones, one spec per environment file,
//! and those a program registers at run time.
//!
//! Invariant: an id names at most one environment, so a config file means the same
//! environment whatever was registered after it was written.

use super::spec::{EnvId, EnvSpec};
use super::{acrobot, cartpole, continuous, find_the_goal, mountaincar, toytext};
use std::sync::RwLock;

/// Why an environment cannot be registered.
#[derive(Debug, thiserror::Error)]
pub enum EnvRegistryError {
    /// The id is taken by another environment (or is `custom`).
    #[error("cannot register environment `{0}`: the id is already taken")]
    Taken(String),
}

/// The built-in environments by name, as constants.
#[allow(non_upper_case_globals)]
impl EnvId {
    /// CartPole with a 200-step limit.
    pub const CartPoleV0: EnvId = EnvId::Spec(&cartpole::CARTPOLE_V0);
    /// CartPole with a 500-step limit.
    pub const CartPoleV1: EnvId = EnvId::Spec(&cartpole::CARTPOLE_V1);
    /// Acrobot with a 500-step limit.
    pub const AcrobotV1: EnvId = EnvId::Spec(&acrobot::ACROBOT_V1);
    /// MountainCar with a 200-step limit.
    pub const MountainCarV0: EnvId = EnvId::Spec(&mountaincar::MOUNTAIN_CAR_V0);
    /// Pendulum swing-up (continuous torque) with a 200-step limit.
    pub const PendulumV1: EnvId = EnvId::Spec(&continuous::PENDULUM_V1);
    /// MountainCar with a continuous force and a sparse goal reward; 999-step limit.
    pub const MountainCarContinuousV0: EnvId = EnvId::Spec(&continuous::MOUNTAIN_CAR_CONTINUOUS_V0);
    /// The Find the Goal room seen as a stack of four 84×84 frames; 1000 actions.
    pub const FindTheGoal: EnvId = EnvId::Spec(&find_the_goal::FIND_THE_GOAL);
    /// FrozenLake 4×4 (or the map given), slippery unless told otherwise; 100 steps.
    pub const FrozenLakeV1: EnvId = EnvId::Spec(&toytext::FROZEN_LAKE_V1);
    /// FrozenLake 8×8, slippery unless told otherwise; 200 steps.
    pub const FrozenLake8x8V1: EnvId = EnvId::Spec(&toytext::FROZEN_LAKE_8X8_V1);
    /// Taxi (500 states, 6 actions); 200 steps.
    pub const TaxiV4: EnvId = EnvId::Spec(&toytext::TAXI_V4);
    /// CliffWalking (4×12); no time limit.
    pub const CliffWalkingV1: EnvId = EnvId::Spec(&toytext::CLIFF_WALKING_V1);
    /// CliffWalking with slippery moves (intended or perpendicular, 1/3 each); no time limit.
    pub const CliffWalkingSlipperyV1: EnvId = EnvId::Spec(&toytext::CLIFF_WALKING_SLIPPERY_V1);
}

impl<'de> serde::Deserialize<'de> for EnvId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        find(&name).ok_or_else(|| {
            serde::de::Error::custom(format!("unknown environment {name:?}: one of {}", names()))
        })
    }
}

/// The built-in environments, in the order `maces check` and errors list them.
fn builtin() -> [EnvId; 12] {
    [
        EnvId::CartPoleV0,
        EnvId::CartPoleV1,
        EnvId::AcrobotV1,
        EnvId::MountainCarV0,
        EnvId::PendulumV1,
        EnvId::MountainCarContinuousV0,
        EnvId::FindTheGoal,
        EnvId::FrozenLakeV1,
        EnvId::FrozenLake8x8V1,
        EnvId::TaxiV4,
        EnvId::CliffWalkingV1,
        EnvId::CliffWalkingSlipperyV1,
    ]
}

static REGISTERED: RwLock<Vec<&'static EnvSpec>> = RwLock::new(Vec::new());

/// Every environment the registry can build: the built-in ones, then those registered, in
/// registration order (`custom` is not among them).
pub fn all() -> Vec<EnvId> {
    let mut ids = builtin().to_vec();
    let reg = match REGISTERED.read() {
        Ok(r) => r,
        Err(p) => p.into_inner(),
    };
    ids.extend(reg.iter().map(|s| EnvId::Spec(s)));
    ids
}

/// Registers an environment defined outside the crate; config files can then name its id.
/// Registering the same spec again is a no-op.
///
/// ```
/// use maces::env::{EnvId, EnvSpec, Space, ToyText, limited, registry};
/// static TINY_TAXI: EnvSpec = EnvSpec {
///     id: "TinyTaxi-v0",
///     gymnasium: None,
///     max_steps: Some(50),
///     own_limit: false,
///     options: &[],
///     observation_space: |_| Space::Discrete(500),
///     action_space: || Space::Discrete(6),
///     make: |_, limit, seed| Ok(limited(ToyText::taxi(seed), limit)),
///     unwrapped: None,
///     initial_state: None,
/// };
/// let id = registry::register(&TINY_TAXI).expect("a new id");
/// assert_eq!(registry::find("TinyTaxi-v0"), Some(id));
/// assert!(id.make(None, 1).is_some());
/// assert!(registry::register(&TINY_TAXI).is_ok());
/// ```
pub fn register(spec: &'static EnvSpec) -> Result<EnvId, EnvRegistryError> {
    let mut reg = match REGISTERED.write() {
        Ok(r) => r,
        Err(p) => p.into_inner(),
    };
    if reg.iter().any(|s| std::ptr::eq(*s, spec)) {
        return Ok(EnvId::Spec(spec));
    }
    let taken = spec.id == EnvId::Custom.name()
        || builtin().iter().any(|b| b.name() == spec.id)
        || reg.iter().any(|s| s.id == spec.id);
    if taken {
        return Err(EnvRegistryError::Taken(spec.id.to_string()));
    }
    reg.push(spec);
    Ok(EnvId::Spec(spec))
}

/// The environment a config's `env.id` names (`"custom"` included).
pub fn find(name: &str) -> Option<EnvId> {
    if name == EnvId::Custom.name() {
        return Some(EnvId::Custom);
    }
    all().into_iter().find(|id| id.name() == name)
}

impl std::str::FromStr for EnvId {
    type Err = String;
    /// A registered id by name (`custom` is not an environment one can play).
    fn from_str(s: &str) -> Result<Self, String> {
        match find(s) {
            Some(id) if id != EnvId::Custom => Ok(id),
            _ => Err(format!(
                "`{s}` is not a maces environment; the ids are: {}",
                all()
                    .iter()
                    .map(|id| id.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }
}

/// Every id configs accept, as errors list them: the registry's, then `custom`.
pub fn names() -> String {
    let mut n: Vec<&str> = all().iter().map(|id| id.name()).collect();
    n.push(EnvId::Custom.name());
    n.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_id_reads_back_as_itself() {
        for id in builtin() {
            let json = serde_json::to_value(id).expect("serializes");
            assert_eq!(json, serde_json::json!(id.name()));
            let back: EnvId = serde_json::from_value(json).expect("reads back");
            assert_eq!(back, id);
            let spec = id.spec().expect("built in");
            // The spaces the spec states are those of the env it builds.
            let env = id.make(None, 3).expect("buildable");
            assert_eq!(
                env.observation_space(),
                (spec.observation_space)(&Default::default())
            );
            assert_eq!(env.action_space(), (spec.action_space)());
        }
        assert!(serde_json::from_value::<EnvId>(serde_json::json!("Nope-v0")).is_err());
    }

    #[test]
    fn taken_ids_are_refused() {
        static TWIN: EnvSpec = EnvSpec {
            id: "CartPole-v0",
            ..cartpole::CARTPOLE_V0
        };
        assert!(matches!(register(&TWIN), Err(EnvRegistryError::Taken(_))));
        static CUSTOM: EnvSpec = EnvSpec {
            id: "custom",
            ..cartpole::CARTPOLE_V0
        };
        assert!(register(&CUSTOM).is_err());
    }
}
