//! The `maces` command line: the clap types and the dispatch; each command is a file of
//! `cli/`, a thin wrapper over the library.

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

mod cli;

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
    Run(cli::run::RunArgs),
    /// Run one of the thesis's shipped experiments (resuming if interrupted) and write its
    /// report.
    ///
    /// Results and report go to OUT/<name>/ (report.md, report.html, plots/).
    Reproduce {
        /// Which experiment.
        name: cli::reproduce::Shipped,
        /// Results root folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Run one agent of one trial, sharing with the trial's other agents (run the same way,
    /// here or on other machines) through a Redis server; prints the agent's result line.
    ///
    /// Every agent of the trial must use the same experiment file, overrides and --run-id.
    /// Prefer MACES_REDIS_URL for a URL with a password (command lines are visible to
    /// other users).
    Agent {
        /// Experiment file.
        file: PathBuf,
        /// Redis URL, redis://[user:password@]host:port/ (rediss:// for TLS); default:
        /// MACES_REDIS_URL.
        #[arg(long, value_name = "URL")]
        board: Option<String>,
        /// Names the run's keys on the server; the same for every agent of the run.
        #[arg(long)]
        run_id: String,
        /// Variant name.
        #[arg(long)]
        variant: String,
        /// Trial index (from 0).
        #[arg(long)]
        trial: usize,
        /// Agent index within the trial (from 0).
        #[arg(long)]
        agent: usize,
        /// Override the number of trials of every variant (as for `maces run`).
        #[arg(long)]
        trials: Option<u64>,
        /// The sweep's limit (as for `maces run`).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        max_variants: Option<u64>,
        /// Override the experiment seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Also append the result line to this JSONL file.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        flags: cli::board::BoardFlags,
    },
    /// Take trials from a Redis work queue (put there by `maces run CONFIG --queue URL`)
    /// and run them, any number of experiments, until stopped.
    ///
    /// Start any number of workers on any machines. A trial whose worker dies is run again
    /// by another after --visibility-timeout; a trial that fails three times is given up
    /// and reported to its submitter. Workers run only the built-in environments and
    /// learners: no code comes from the queue. SIGINT or SIGTERM gives the running trials
    /// back to the queue at once.
    Worker(cli::queue::WorkerArgs),
    /// The Redis work queue: `maces queue status URL`.
    Queue {
        #[command(subcommand)]
        command: cli::queue::QueueCommand,
    },
    /// Join results folders of one experiment (e.g. the shards of a sweep, each run with
    /// --shard K/N) into one folder, as if the experiment had run unsplit.
    ///
    /// Refuses folders made with different configs and trials present in two folders;
    /// unfinished trials are left out and listed. The inputs are only read.
    Merge {
        /// Results folders (each holding manifest.json), e.g. results-1/NAME results-2/NAME.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The merged folder (must hold no results yet).
        #[arg(long)]
        out: PathBuf,
    },
    /// Compare two results folders side by side (same variant names are paired).
    Compare {
        /// First results folder.
        a: PathBuf,
        /// Second results folder.
        b: PathBuf,
    },
    /// Play a saved agent greedily for some episodes and print its returns (mean ± std,
    /// min, max, lengths, success rate against the experiment's goal).
    ///
    /// Save agents with `maces run --save final` (or best, every:N). Episode k resets with
    /// seed S + k, so the same command replays the same episodes.
    Eval(cli::eval::EvalArgs),
    /// Play one episode and write it as PNG frames (frame_000.png, …), an animated GIF
    /// (episode.gif, for a saved agent or random actions) and a contact sheet (sheet.png):
    /// a saved agent (--policy AGENT.safetensors), random actions in any environment, or
    /// the Find the Goal room with the oracle.
    Render(cli::render::RenderArgs),
    /// Print the summary table of a results folder and write its report (report.md, report.html
    /// with embedded plots, plots/*.png and *.svg).
    ///
    /// Reads OUT/<experiment>/manifest.json and the variant files; invalid lines, missing
    /// variants and results of other configs are skipped and listed. With --peer, another
    /// library's runs of the same task (e.g. `scripts/peer_sb3.py sac … OUT.json`) are drawn
    /// beside the variants' reward curves and their final returns set against each variant's
    /// by K-S.
    Report {
        /// Results folder of one experiment (the one holding manifest.json).
        dir: PathBuf,
        /// Another library's runs, as LABEL=PATH (repeatable). PATH is JSON
        /// `{"runs": [{"returns": [...]}, ...]}`, an array of runs `[[...], ...]`, or JSON Lines
        /// with `returns` or `episode_rewards` per line.
        #[arg(long = "peer", value_name = "LABEL=PATH")]
        peers: Vec<String>,
        /// Report only this variant (repeatable): the tables, aggregates and plots of a set
        /// of variants; a baseline outside the set is left out.
        #[arg(long = "variant", value_name = "NAME")]
        variants: Vec<String>,
        /// Write report.md, report.html and plots/ here instead of into DIR (e.g. for a
        /// report of some variants beside the full one).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Parse and validate an experiment file, and print it fully resolved (every default
    /// and preset written out); the output is itself a valid experiment file.
    Check {
        /// Experiment file.
        file: PathBuf,
        /// Let a `[sweep]` expand to at most N variants (default 10 000, or the file's
        /// `sweep.max_variants`); a larger sweep is refused before anything is built.
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        max_variants: Option<u64>,
    },
    /// Measure speed and memory (env steps/s, µs per learning step, buffer size), with the
    /// PyTorch reference's figure when a Python with torch is found.
    Bench {
        /// Print one JSON object instead of a table (the whole bench only: `--only` prints
        /// its one figure as a line).
        #[arg(long, conflicts_with = "only")]
        json: bool,
        /// Short runs (seconds), for smoke tests; figures are noisier.
        #[arg(long)]
        quick: bool,
        /// Do not run the PyTorch peer.
        #[arg(long)]
        no_peer: bool,
        /// Run one part only (for profiling); prints its figure.
        #[arg(long, value_enum)]
        only: Option<cli::bench::part::BenchPart>,
    },
}

/// Runs the command; an error is printed as one line with its causes, whatever
/// `RUST_BACKTRACE` says, and the exit status is 1.
fn main() -> std::process::ExitCode {
    match dispatch(Cli::parse().command) {
        Ok(()) => {
            cli::stop::defer_to_stop();
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            cli::stop::defer_to_stop();
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Run(args) => cli::run::run_command(args),
        Command::Reproduce {
            name,
            out,
            threads,
            quiet,
        } => cli::reproduce::reproduce(name, out, threads, quiet),
        Command::Agent {
            file,
            board,
            run_id,
            variant,
            trial,
            agent,
            trials,
            seed,
            max_variants,
            out,
            flags,
        } => {
            let exp = cli::load_with(&file, trials, seed, max_variants)?;
            cli::board::agent(cli::board::AgentJob {
                exp: &exp,
                url: cli::board::board_url(board.as_deref())?,
                run_id,
                variant,
                trial,
                agent,
                out,
                flags,
            })
        }
        Command::Worker(args) => cli::queue::worker(args),
        Command::Queue { command } => cli::queue::queue_command(command),
        Command::Merge { dirs, out } => cli::report::merge(dirs, out),
        Command::Compare { a, b } => cli::report::compare(a, b),
        Command::Eval(args) => cli::eval::eval_command(args),
        Command::Render(args) => cli::render::render_command(args),
        Command::Report {
            dir,
            peers,
            variants,
            out,
        } => cli::report::report(dir, &peers, &variants, out),
        Command::Check { file, max_variants } => cli::check::check(file, max_variants),
        Command::Bench {
            only: Some(part),
            quick,
            no_peer,
            ..
        } => {
            cli::bench::part::bench_part(part, quick, no_peer);
            Ok(())
        }
        Command::Bench {
            json,
            quick,
            no_peer,
            only: None,
        } => {
            let r = cli::bench::run(quick, !no_peer);
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!("{}", r.table());
            }
            Ok(())
        }
    }
}
