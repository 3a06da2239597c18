//! The commands of the `maces` binary, one file each; what they share (loading a config
//! with the command line's overrides, the thread count) lives here.

pub mod bench;
pub mod board;
pub mod check;
pub mod eval;
pub mod peak;
pub mod progress;
pub mod queue;
pub mod render;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod stop;

use anyhow::{Context, Result};
use maces::experiment::Experiment;
use std::path::Path;

/// Number of worker threads `threads` stands for (0: all cores).
pub(crate) fn thread_count(threads: usize) -> usize {
    match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

/// Loads an experiment file with the command line's `--trials` and `--seed`.
pub(crate) fn load_with(
    file: &Path,
    trials: Option<u64>,
    seed: Option<u64>,
    max_variants: Option<u64>,
) -> Result<Experiment> {
    let mut exp = load_limited(file, max_variants)?;
    if let Some(t) = trials {
        exp.set_trials(t).context("--trials")?;
    }
    if let Some(s) = seed {
        exp.seed = s;
    }
    Ok(exp)
}

/// Loads an experiment file, a sweep's limit (`sweep.max_variants`) set to `--max-variants`
/// when given; an invalid file is named in the error.
pub(crate) fn load_limited(file: &Path, max_variants: Option<u64>) -> Result<Experiment> {
    let parsed = Experiment::load_table(file).and_then(|mut t| {
        if let (Some(n), Some(toml::Value::Table(sweep))) = (max_variants, t.get_mut("sweep")) {
            sweep.insert(
                "max_variants".into(),
                toml::Value::Integer(i64::try_from(n).unwrap_or(i64::MAX)),
            );
        }
        Experiment::from_table(t)
    });
    match parsed {
        Ok(e) => Ok(e),
        // The read error names the file already.
        Err(e @ maces::experiment::ConfigError::Read { .. }) => Err(e.into()),
        Err(e) => Err(e).with_context(|| format!("invalid experiment file {}", file.display())),
    }
}
