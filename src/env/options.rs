//! What an `[env]` section can say besides the id: the options some environments take,
//! the Find the Goal layout, and why an environment refuses its options.

/// Where the room puts the agent and the goal at each reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// 7 × 7 floor, goal and start anywhere, any of four headings (ours).
    #[default]
    Random,
    /// The original mission: start on the near row facing the far wall, the goal on the
    /// second row from the far wall in one of the 3 middle columns.
    Classroom,
}

/// Options of the environments that take them (FrozenLake's slipperiness and map).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EnvOptions {
    /// FrozenLake: slippery ice (Gymnasium's default, true).
    pub is_slippery: Option<bool>,
    /// FrozenLake: the map as rows of `S`, `F`, `H`, `G` (default: the id's standard map).
    pub map: Option<Vec<String>>,
    /// Classic control: draw initial states as Gymnasium does (NumPy's generator seeded
    /// with the reset seed) instead of from maces's generator.
    pub gymnasium_seeding: bool,
    /// Find the Goal: the room's layout.
    pub layout: Layout,
}

/// An `[env]` key that only some environments take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvOption {
    /// `env.is_slippery`.
    IsSlippery,
    /// `env.map`.
    Map,
    /// `env.layout`.
    Layout,
}

/// Why an environment cannot be built with the options given.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// A FrozenLake map is not a valid map (the reason).
    #[error("{0}")]
    Map(String),
    /// An environment of the program's own refused its options.
    #[error("{0}")]
    Other(String),
}
