//! Experiments: config files, seeds, trial loops, parallel runs, results on disk.
//!
//! Invariant: a trial's result depends only on (experiment seed, variant index, trial
//! index, config), never on the thread that ran it or the order trials finished in.

pub mod config;
pub mod results;
mod runner;

pub use config::{
    Compat, ConfigError, Experiment, Goal, InitWeights, ReceivedPriority, SharingConfig, ThesisRow,
    Variant,
};
pub use results::{ResultsDir, ResultsError, TrialResult};
pub use runner::{
    Peer, RunError, RunOptions, TensorboardOptions, agent_seeds, make_agent, run_experiment,
    run_trial, run_trial_logged, share_round,
};
