//! `maces reproduce`: a shipped thesis experiment, run or resumed, and its report.

use super::report::print_and_write_report;
use anyhow::{Context, Result};
use clap::ValueEnum;
use maces::experiment::{Experiment, RunOptions, run_into_dir};
use std::path::PathBuf;
use std::time::Instant;

/// The thesis's shipped experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Shipped {
    /// Table 6.1: DQN and DQN-PR with the four sharing methods, CartPole-v0.
    #[value(name = "table-6.1")]
    Table61,
    /// Table 6.2: Focused ES with 1 to 10 agents.
    #[value(name = "table-6.2")]
    Table62,
    /// Table 6.3: tile coding with 1 to 41 tilings.
    #[value(name = "table-6.3")]
    Table63,
    /// The threshold sweep over ζ.
    Thresholds,
    /// Table 6.4: Find the Goal with the Nature CNN (the code's values; hours).
    #[value(name = "table-6.4")]
    Table64,
    /// Table 6.4 with the small CNN (about an hour on 2 cores).
    #[value(name = "table-6.4-small")]
    Table64Small,
}

impl Shipped {
    pub(crate) fn config(self) -> &'static str {
        match self {
            Shipped::Table61 => include_str!("../../experiments/table-6.1.toml"),
            Shipped::Table62 => include_str!("../../experiments/table-6.2.toml"),
            Shipped::Table63 => include_str!("../../experiments/table-6.3.toml"),
            Shipped::Thresholds => include_str!("../../experiments/thresholds.toml"),
            Shipped::Table64 => include_str!("../../experiments/table-6.4.toml"),
            Shipped::Table64Small => include_str!("../../experiments/table-6.4-small.toml"),
        }
    }
}

/// `maces reproduce`: runs (or resumes) a shipped experiment and writes its report.
pub(crate) fn reproduce(name: Shipped, out: PathBuf, threads: usize, quiet: bool) -> Result<()> {
    let exp =
        Experiment::parse(name.config()).with_context(|| format!("embedded config {name:?}"))?;
    let dir = out.join(&exp.name);
    let resume = dir.join("manifest.json").exists();
    if resume {
        eprintln!("maces: resuming {} in {}", exp.name, dir.display());
    }
    let opts = RunOptions {
        threads,
        out,
        resume,
        ..RunOptions::default()
    };
    let t = Instant::now();
    let progress = super::progress::Progress::new(!quiet);
    let results = run_into_dir(&exp, &opts, &[&progress])?;
    // The run returns every result of the folder (old and new): no need to re-read it.
    let loaded = maces::report::LoadedDir::from_results(exp, &results);
    print_and_write_report(&dir, &loaded)?;
    println!("wall time {:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}
