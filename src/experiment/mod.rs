//! Experiments: config files, seeds, trial loops, parallel runs, observers, JSONL results.
//!
//! Invariant: a trial's result depends only on (experiment seed, variant index, trial
//! index, config), never on the thread that ran it or the order trials finished in.

mod config;
mod distributed;
pub mod memory;
mod observe;
pub(crate) mod results;
mod runner;
mod shard;
mod trial;

pub use crate::sharing::{ReceivedPriority, SharingConfig};
pub use config::{
    AgentConfig, Compat, ConfigError, EnvConfig, Experiment, Goal, InitWeights, MAX_NAME_LEN,
    MAX_TRIALS, ThesisRow, Variant, valid_name,
};
pub use distributed::{board_metadata, connect_agent_board};
pub use observe::{
    EpisodeEvent, Event, JsonlSink, Observer, ObserverError, TensorboardObserver, WriteError,
};
pub use results::{Manifest, ResultsDir, ResultsError, TrialResult};
pub use runner::{
    EnvFactory, LearnerContext, LearnerFactory, MemoryBound, RunError, RunOptions, Runner,
    TensorboardOptions, TrialRunner, builtin_envs, builtin_learners, run_experiment, run_into_dir,
    run_into_dir_with,
};
pub use shard::{MergeSummary, Shard, merge_dirs};
pub use trial::{agent_seeds, goal_reached, run_trial, sharing_grid};
