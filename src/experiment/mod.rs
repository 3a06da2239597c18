//! Experiments: config files, seeds, trial loops, parallel runs, observers, JSONL results.
//!
//! Invariant: a trial's result depends only on (experiment seed, variant index, trial
//! index, config), never on the thread that ran it or the order trials finished in.

pub mod agent_file;
pub mod checkpoint;
pub(crate) mod config;
mod distributed;
mod error;
pub mod evaluate;
mod factory;
pub mod memory;
mod observe;
pub(crate) mod results;
mod runner;
mod saving;
mod shard;
mod trial;

pub use crate::agent::settings::AgentConfig;
pub use crate::sharing::{ReceivedPriority, SharingConfig};
pub use config::kit::{Parsed, resolve_variant};
pub use config::sweep::OWN_POINT;
pub use config::{
    Compat, ConfigError, EnvConfig, Experiment, Goal, InitWeights, MAX_CONFIG_BYTES, MAX_NAME_LEN,
    MAX_TRIALS, Perturbation, SaveSpec, Seeding, TeamMember, ThesisRow, Variant, valid_name,
};
pub use distributed::{board_metadata, config_hash, connect_agent_board};
pub use error::{RunError, error_chain};
pub use factory::{
    EnvFactory, GameFactory, LearnerContext, LearnerFactory, builtin_envs, builtin_games,
    builtin_learners,
};
pub use observe::{
    EpisodeEvent, Event, JsonlSink, Observer, ObserverError, TensorboardObserver, WriteError,
};
pub use results::{Manifest, ResultsDir, ResultsError, TrialResult};
pub use runner::{
    MemoryBound, QueueEvent, RunOptions, Runner, TensorboardOptions, TrialQueue, TrialRunner,
    run_experiment, run_into_dir, run_into_dir_with,
};
pub use saving::SavePlan;
pub use shard::{MergeSummary, Shard, merge_dirs};
pub use trial::{agent_seeds, goal_reached, run_trial, sharing_grid};
