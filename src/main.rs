//! The `maces` command line: thin wrappers over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use maces::experiment::{Experiment, RunOptions, TrialResult, results::by_variant, run_experiment};
use maces::stats::Summary;
use std::path::PathBuf;
use std::time::Instant;

/// Multi-agent deep RL with cooperative experience sharing (MACES).
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every variant × trial of an experiment file in parallel and print the table.
    ///
    /// Results go to OUT/<experiment name>/<variant>.jsonl (one line per finished trial,
    /// flushed at once) with a manifest.json. An interrupted run loses no finished trial:
    /// run again with --resume to do only what is missing.
    Run {
        /// Experiment file (TOML; .json files are read as JSON).
        file: PathBuf,
        /// Override the number of trials of every variant.
        #[arg(long)]
        trials: Option<usize>,
        /// Override the experiment seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: all cores). Results do not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Results root folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Continue an earlier run of the same config, skipping finished trials.
        #[arg(long)]
        resume: bool,
        /// Run only this variant (repeatable).
        #[arg(long = "variant", value_name = "NAME")]
        variants: Vec<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Parse and validate an experiment file, and print it fully resolved.
    Check {
        /// Experiment file.
        file: PathBuf,
    },
    /// Measure speed and memory (env steps/s, µs per learning step, buffer size), with the
    /// PyTorch reference's figure when a Python with torch is found.
    Bench {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Short runs (seconds), for smoke tests; figures are noisier.
        #[arg(long)]
        quick: bool,
        /// Do not run the PyTorch peer.
        #[arg(long)]
        no_peer: bool,
        /// Run one part only: cartpole, dqn or dqn-per (for profiling); prints µs or steps/s.
        #[arg(long, value_parser = ["cartpole", "dqn", "dqn-per"])]
        only: Option<String>,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            file,
            trials,
            seed,
            threads,
            out,
            resume,
            variants,
            quiet,
        } => {
            let mut exp = load(&file)?;
            if let Some(t) = trials {
                if t == 0 {
                    bail!("--trials 0 is not allowed: at least 1");
                }
                exp.variants.iter_mut().for_each(|v| v.trials = t);
            }
            if let Some(s) = seed {
                exp.seed = s;
            }
            let opts = RunOptions {
                threads,
                out: out.clone(),
                resume,
                variants,
                progress: !quiet,
            };
            let n_threads = if threads == 0 {
                std::thread::available_parallelism().map_or(1, |n| n.get())
            } else {
                threads
            };
            eprintln!(
                "maces: {} — {} variant(s), {} trials, {} thread(s), results in {}",
                exp.name,
                exp.variants.len(),
                exp.total_trials(),
                n_threads,
                out.join(&exp.name).display()
            );
            let t = Instant::now();
            let results = run_experiment(&exp, &opts)?;
            print!("{}", table(&results));
            println!(
                "wall time {:.1} s on {} thread(s)",
                t.elapsed().as_secs_f64(),
                n_threads
            );
        }
        Command::Check { file } => {
            let exp = load(&file)?;
            println!(
                "{}",
                toml::to_string_pretty(&exp).context("cannot print the resolved config")?
            );
        }
        Command::Bench {
            only: Some(part),
            quick,
            ..
        } => {
            let scale = if quick { 1 } else { 10 };
            match part.as_str() {
                "cartpole" => println!(
                    "{:.0} steps/s",
                    maces::bench::bench_cartpole(1_000_000 * scale, 7)
                ),
                "dqn" => println!(
                    "{:.3} µs/step",
                    maces::bench::bench_dqn(false, 5_000, 2_000 * scale, 25)
                ),
                _ => println!(
                    "{:.3} µs/step",
                    maces::bench::bench_dqn(true, 5_000, 2_000 * scale, 25)
                ),
            }
        }
        Command::Bench {
            json,
            quick,
            no_peer,
            only: None,
        } => {
            let r = maces::bench::run(quick, !no_peer);
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
    }
    Ok(())
}

fn load(file: &std::path::Path) -> Result<Experiment> {
    Experiment::load(file).with_context(|| format!("invalid experiment file {}", file.display()))
}

/// The thesis-style summary table, one row per variant.
fn table(results: &[TrialResult]) -> String {
    let mut s = format!(
        "{:<28} {:>5} {:>5} {:>9} {:>9} {:>8} {:>7} {:>7} {:>10} {:>11}\n",
        "variant", "n", "fail", "ETC mean", "std", "median", "q1", "q3", "steps/ep", "s/trial"
    );
    for (name, rs) in by_variant(results) {
        let etc: Vec<f64> = rs.iter().map(|r| r.etc as f64).collect();
        let sm = Summary::of(&etc);
        let fails = rs.iter().filter(|r| !r.solved).count();
        let steps = rs.iter().map(|r| r.mean_steps()).sum::<f64>() / rs.len() as f64;
        let wall = rs.iter().map(|r| r.wall_s).sum::<f64>() / rs.len() as f64;
        s.push_str(&format!(
            "{:<28} {:>5} {:>5} {:>9.2} {:>9.2} {:>8.1} {:>7.1} {:>7.1} {:>10.1} {:>11.3}\n",
            name, sm.n, fails, sm.mean, sm.std, sm.median, sm.q1, sm.q3, steps, wall
        ));
    }
    s
}
