//! The resolved experiment: what a config file means once every default and preset is
//! applied ([`Experiment`], [`Variant`] and their sections), and its errors.
//!
//! Invariant: every value here has passed its checks; nothing here parses.

pub use crate::agent::settings::InitWeights;
use crate::agent::settings::{AgentConfig, VariantFacts};
use crate::env::{EnvId, Space};
use crate::sharing::SharingConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    /// Stable-Baselines3's defaults for the algorithm (A2C: RMSprop, tanh, orthogonal init).
    Sb3,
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

/// The "until win" goal of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Episodes in the moving window.
    pub window: usize,
    /// Solved when the window's mean reward is ≥ this.
    pub bound: f64,
    /// Trials stop unsolved after this many episodes.
    pub max_episodes: usize,
    /// Trials also stop unsolved once an agent has taken this many env steps (all of its
    /// environments' for A2C/PPO), at the end of the episode that reaches it
    /// (Stable-Baselines3's `total_timesteps` as a budget).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u64>,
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
    /// Box observations seen as one cell of a state aggregation with these bins per
    /// variable (`discretize::AggregatedStates`), for the tabular learners.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_bins: Option<Vec<usize>>,
    /// The aggregation's bounds per variable (the space's, or `env.state_bounds`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_bounds: Option<Vec<(f32, f32)>>,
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
    /// A Markov game every agent of a trial plays together (`env.id` names it, with `id` =
    /// `custom`): agent `k` of the trial is the game's agent `k`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub game: Option<crate::env::game::GameId>,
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
    /// The learner: one registered family's resolved settings.
    pub agent: AgentConfig,
    /// Which agents share initial weights.
    pub init_weights: InitWeights,
    /// Experience sharing.
    pub sharing: SharingConfig,
    /// A heterogeneous team: one entry per agent, in agent order (`agents = [...]` in the
    /// file); empty when every agent is `agent`, `env` and `init_weights` above.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub team: Vec<TeamMember>,
}

/// One agent of a heterogeneous team, resolved: its own learner and view of the shared
/// environment, and what is wrong with it on purpose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeamMember {
    /// The member's name (result lines and report rows say it).
    pub name: String,
    /// Its learner.
    pub agent: AgentConfig,
    /// Its environment: the variant's, with its own `state_bins`, `state_bounds` and
    /// `action_bins`.
    pub env: EnvConfig,
    /// Which agents share its initial weights.
    pub init_weights: InitWeights,
    /// What it sees and is paid differently from its partners.
    #[serde(default, skip_serializing_if = "Perturbation::is_none")]
    pub perturb: Perturbation,
    /// The variant (or `<variant>.<member>`) its report row is compared against.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    /// Its learner cannot take experiences (it refuses `[sharing]`): it only teaches, from
    /// a buffer of its own transitions.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub teach_only: bool,
}

/// A member's deliberate handicap: its rewards scaled, one observation variable noisy.
/// The trial's episode rewards (and so the goal) stay the environment's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    /// The learner is paid `reward × reward_scale`.
    pub reward_scale: f64,
    /// Gaussian noise on one observation variable: (index, standard deviation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_noise: Option<(usize, f64)>,
}

impl Default for Perturbation {
    fn default() -> Self {
        Perturbation {
            reward_scale: 1.0,
            obs_noise: None,
        }
    }
}

impl Perturbation {
    /// True when the member sees and is paid what its environment gives.
    pub fn is_none(&self) -> bool {
        *self == Perturbation::default()
    }
}

impl EnvConfig {
    /// The action space the learner sees: the id's, or `Discrete(bins^d)` with
    /// `action_bins` (`None` for `custom`).
    pub fn action_space(&self) -> Option<Space> {
        if let Some(g) = &self.game {
            return g.spaces().map(|s| s.1);
        }
        let space = self.id.action_space()?;
        match (self.action_bins, &space) {
            (Some(k), Space::Box { shape, .. }) => {
                let d: usize = shape.iter().product();
                Some(Space::Discrete(k.pow(d as u32)))
            }
            _ => Some(space),
        }
    }

    /// The observation space the learner sees: the id's, or `Discrete(cells)` with
    /// `state_bins` (`None` for `custom`).
    pub fn observation_space(&self) -> Option<Space> {
        let space = match &self.game {
            Some(g) => g.spaces()?.0,
            None => self.id.observation_space_with(&self.options())?,
        };
        match &self.state_bins {
            Some(b) => Some(Space::Discrete(b.iter().product())),
            None => Some(space),
        }
    }

    /// The environment without its state aggregation (the raw observations).
    pub fn raw(&self) -> EnvConfig {
        EnvConfig {
            state_bins: None,
            state_bounds: None,
            ..self.clone()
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

/// Which trained agents a run keeps (`[save]` in the file, or `maces run --save`); saving
/// changes no result, so it is not part of what a resumed run must match.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaveSpec {
    /// Each agent when its trial ends (`final.safetensors`).
    #[serde(rename = "final", default)]
    pub at_end: bool,
    /// Each agent whenever its goal-window mean is the highest so far (`best.safetensors`).
    #[serde(default)]
    pub best: bool,
    /// Each agent every this many episodes (`ep<N>.safetensors`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<usize>,
}

impl SaveSpec {
    /// True when nothing is saved.
    pub fn is_none(&self) -> bool {
        *self == SaveSpec::default()
    }
    /// Parses `final`, `best`, `every:N` or a comma-separated list of them.
    pub fn parse(s: &str) -> Result<SaveSpec, String> {
        let mut out = SaveSpec::default();
        for part in s.split(',').map(str::trim) {
            match part {
                "final" => out.at_end = true,
                "best" => out.best = true,
                p if p.starts_with("every:") => {
                    let n = p["every:".len()..]
                        .parse::<usize>()
                        .ok()
                        .filter(|n| *n >= 1);
                    out.every = Some(n.ok_or_else(|| {
                        format!("`{p}`: every:N needs a whole number of episodes N ≥ 1")
                    })?);
                }
                p => {
                    return Err(format!(
                        "`{p}` is not a save tag: use final, best, every:N or a comma-separated list"
                    ));
                }
            }
        }
        Ok(out)
    }
}

/// A parsed experiment: a name, a seed and one or more variants.
///
/// ```
/// use maces::experiment::Experiment;
/// let exp = Experiment::parse(r#"
///     name = "lake"
///     seed = 7
///     trials = 2
///     algorithm = "q_learning"
///     env = { id = "FrozenLake-v1" }
///     goal = { window = 100, bound = 0.7, max_episodes = 2000 }
///     agent = { alpha = 0.3, gamma = 0.99, eps_start = 1.0, eps_final = 0.02, eps_decay_frames = 1000 }
/// "#).expect("a valid config");
/// assert_eq!((exp.seed, exp.variants.len()), (7, 1));
/// assert_eq!(exp.variants[0].env.max_episode_steps, Some(100));
/// // The config written back parses to the same experiment.
/// assert_eq!(Experiment::parse(&exp.to_toml().unwrap()).unwrap(), exp);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Experiment {
    /// Experiment name (the results folder).
    pub name: String,
    /// Experiment seed from which every other seed derives.
    pub seed: u64,
    /// Variants in file order.
    pub variants: Vec<Variant>,
    /// Which trained agents to keep.
    #[serde(default, skip_serializing_if = "SaveSpec::is_none")]
    pub save: SaveSpec,
}

impl Experiment {
    /// True when `other` can continue this experiment's results: equal but for
    /// [`Experiment::save`] and the number of trials per variant (a trial's seeds do not
    /// depend on how many trials there are, so more trials extend a finished run).
    pub fn same_trials(&self, other: &Experiment) -> bool {
        let counted_out = |e: &Experiment| -> Vec<Variant> {
            e.variants
                .iter()
                .map(|v| Variant {
                    trials: 0,
                    ..v.clone()
                })
                .collect()
        };
        (&self.name, self.seed) == (&other.name, other.seed)
            && counted_out(self) == counted_out(other)
    }
}

/// Longest experiment or variant name: `<name>.jsonl` and `<name>.tmp` must fit in the
/// 255 bytes most file systems allow for a file name.
pub const MAX_NAME_LEN: usize = 200;

/// Most trials per variant.
pub const MAX_TRIALS: u64 = 1_000_000;

/// True when `s` can be an experiment or variant name: it becomes a file or folder name,
/// so letters, digits, '-', '_', '.', and a sweep point's '=', ',' and '@' only, not starting with '.' (no `..`, `.git`,
/// hidden folders), at most [`MAX_NAME_LEN`].
pub fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_NAME_LEN
        && !s.starts_with('.')
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.=,@".contains(c))
}

impl Variant {
    /// True when the agents differ (`agents = [...]`).
    pub fn is_team(&self) -> bool {
        !self.team.is_empty()
    }

    /// The team's runs of agents with one name, as (first agent, count), in agent order:
    /// one per entry of `agents = [...]`.
    pub fn member_groups(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut i = 0;
        while let Some(m) = self.team.get(i) {
            let count = self.team[i..]
                .iter()
                .take_while(|x| x.name == m.name)
                .count();
            out.push((i, count));
            i += count;
        }
        out
    }

    /// The name of agent `i`'s team member (`None` for identical agents).
    pub fn member_name(&self, i: usize) -> Option<&str> {
        self.team.get(i).map(|m| m.name.as_str())
    }

    /// True when the members of a sharing team see the states through different
    /// aggregations: those with `env.state_bins` then keep and share raw rows
    /// ([`crate::agent::Aggregated`]).
    pub fn shares_raw_states(&self) -> bool {
        let view = |m: &TeamMember| (m.env.state_bins.clone(), m.env.state_bounds.clone());
        self.sharing.method != crate::sharing::ShareMethod::None
            && self.team.iter().any(|m| view(m) != view(&self.team[0]))
    }

    /// True when agent `i` only teaches (see [`TeamMember::teach_only`]).
    pub fn teaches_only(&self, i: usize) -> bool {
        self.team.get(i).is_some_and(|m| m.teach_only)
    }

    /// The handicap of agent `i` (none for identical agents).
    pub fn perturbation(&self, i: usize) -> Perturbation {
        self.team.get(i).map(|m| m.perturb).unwrap_or_default()
    }

    /// Agent `i` as a variant of identical agents: its learner, environment view and
    /// initial weights in place of the variant's (the variant itself when it has no team).
    pub fn for_agent(&self, i: usize) -> std::borrow::Cow<'_, Variant> {
        match self.team.get(i) {
            None => std::borrow::Cow::Borrowed(self),
            Some(m) => std::borrow::Cow::Owned(Variant {
                agent: m.agent.clone(),
                env: m.env.clone(),
                init_weights: m.init_weights,
                team: Vec::new(),
                ..self.clone()
            }),
        }
    }

    /// Every agent as [`Variant::for_agent`] gives it, the variant once when it has no team.
    pub fn agent_views(&self) -> Vec<std::borrow::Cow<'_, Variant>> {
        match self.is_team() {
            false => vec![std::borrow::Cow::Borrowed(self)],
            true => (0..self.team.len()).map(|i| self.for_agent(i)).collect(),
        }
    }

    /// What the learner's settings may read of this variant (spaces, limit, sharing).
    pub fn facts(&self) -> VariantFacts<'_> {
        VariantFacts {
            observation: self.env.observation_space(),
            actions: self.env.action_space(),
            max_episode_steps: self.env.max_episode_steps,
            init_weights: self.init_weights,
            sharing: &self.sharing,
        }
    }
}
