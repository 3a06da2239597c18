//! The errors of a run.

use super::observe::ObserverError;
use super::results::ResultsError;
use std::path::PathBuf;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Results could not be read or written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The thread pool could not be built.
    #[error("cannot start {threads} worker threads")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// Cause.
        #[source]
        source: rayon::ThreadPoolBuildError,
    },
    /// `--variant` named no variant of the file.
    #[error("no variant named `{0}` in this experiment (it has: {1})")]
    NoSuchVariant(String, String),
    /// More worker threads than make sense on this machine.
    #[error(
        "--threads {asked} is not allowed: at most {max} (4 × the {cores} cores); more threads only add overhead"
    )]
    TooManyThreads {
        /// Threads asked for.
        asked: usize,
        /// Cores of this machine.
        cores: usize,
        /// The cap.
        max: usize,
    },
    /// The run would need more memory than the bound.
    #[error(
        "this run needs about {estimate} of memory, more than the {bound} allowed ({source_of_bound}); {drivers}. \
         Lower those keys, use fewer --threads, or raise the bound with --max-memory"
    )]
    Memory {
        /// The estimate, for people.
        estimate: String,
        /// The bound, for people.
        bound: String,
        /// Where the bound comes from.
        source_of_bound: &'static str,
        /// The keys that drive the estimate.
        drivers: String,
    },
    /// Lines in the results folder were made with other seeds than this config's.
    #[error("{}: trial {trial} agent {agent} was run with other seeds than this config ({what}); resuming would mix results: use another --out", path.display())]
    ForeignLines {
        /// The variant file.
        path: PathBuf,
        /// Trial index of the line.
        trial: usize,
        /// Agent index of the line.
        agent: usize,
        /// What differs.
        what: String,
    },
    /// A variant names `env.id = "custom"` but the runner was given no environment factory.
    #[error("variant `{0}` has env.id = \"custom\": give the runner an env_factory")]
    NoEnvFactory(String),
    /// The learner, environment and sharing settings of a variant do not fit together.
    #[error("variant `{variant}`: {message}")]
    Unfit {
        /// Variant name.
        variant: String,
        /// What does not fit.
        message: String,
    },
    /// A learner factory failed.
    #[error("variant `{variant}`: cannot build the learner")]
    Learner {
        /// Variant name.
        variant: String,
        /// Cause.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The requests board failed.
    #[error("requests board")]
    Board(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// A mid-trial checkpoint could not be written or read.
    #[error("checkpoint {}: {what}", path.display())]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A trained agent could not be saved.
    #[error("cannot save a trained agent")]
    Save(#[source] super::agent_file::AgentFileError),
    /// Trials that failed for good where they ran (a queue's workers), one line each.
    #[error("{} trial(s) failed and are not recorded (the others are): {}", .0.len(), .0.join("; "))]
    TrialsFailed(Vec<String>),
    /// The work queue failed.
    #[error("work queue")]
    Queue(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// An observer failed (a results file could not be written, …).
    #[error("observer")]
    Observer(#[source] ObserverError),
}

/// An error and its sources on one line, `a: b: c`, as the CLI prints them.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}
