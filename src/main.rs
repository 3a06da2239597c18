//! The `maces` command line: thin wrappers over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use maces::experiment::{Experiment, RunOptions, run_experiment};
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
    /// Print the summary table of a results folder and write its report.md.
    ///
    /// Reads OUT/<experiment>/manifest.json and the variant files; invalid lines, missing
    /// variants and results of other configs are skipped and listed.
    Report {
        /// Results folder of one experiment (the one holding manifest.json).
        dir: PathBuf,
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
        /// Run one part only (for profiling); prints its figure.
        #[arg(long, value_parser = ["cartpole", "dqn", "dqn-per", "focused-round"])]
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
            print!(
                "{}",
                maces::report::terminal_table(&maces::report::rows(&exp, &results))
            );
            println!(
                "wall time {:.1} s on {} thread(s)",
                t.elapsed().as_secs_f64(),
                n_threads
            );
        }
        Command::Report { dir } => {
            let loaded = maces::report::load_dir(&dir)?;
            for s in &loaded.skipped {
                eprintln!("skipped: {s}");
            }
            let rows = maces::report::rows(&loaded.experiment, &loaded.results);
            print!("{}", maces::report::terminal_table(&rows));
            let md = dir.join("report.md");
            let mut text = format!("# {}\n\n", loaded.experiment.name);
            text.push_str(&maces::report::markdown_table(&rows));
            if !loaded.skipped.is_empty() {
                text.push_str("\n## Skipped\n\n");
                for s in &loaded.skipped {
                    text.push_str(&format!("- {s}\n"));
                }
            }
            std::fs::write(&md, text).with_context(|| format!("cannot write {}", md.display()))?;
            eprintln!("wrote {}", md.display());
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
                "focused-round" => println!(
                    "{:.1} µs/round",
                    maces::bench::bench_focused_round(20 * scale as usize, false)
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
