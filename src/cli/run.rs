//! `maces run`: an experiment file with the command line's overrides, into a results
//! folder, with a progress bar, then the table.

use super::{load_with, thread_count};
use anyhow::Result;
use maces::experiment::{
    Experiment, MemoryBound, RunOptions, Runner, Shard, TensorboardOptions, run_into_dir_with,
};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `maces run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Experiment file (TOML; .json files are read as JSON).
    pub file: PathBuf,
    /// Set every variant's number of trials to N (a file whose variants have different
    /// counts, e.g. fewer trials for its two-agent variants, gets N for each).
    #[arg(long)]
    pub trials: Option<u64>,
    /// Override the experiment seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Let a `[sweep]` expand to at most N variants (default 10 000, or the file's
    /// `sweep.max_variants`); a larger sweep is refused before anything is built.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_variants: Option<u64>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Results root folder.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Continue an earlier run of the same config, skipping finished trials.
    #[arg(long)]
    pub resume: bool,
    /// Run only this variant (repeatable).
    #[arg(long = "variant", value_name = "NAME")]
    pub variants: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Write TensorBoard event files under DIR/<variant>/trial<k>-agent<i>/ (per episode:
    /// reward, steps, ε, loss, experiences received, the learner's value estimate, env
    /// steps per second).
    #[arg(long, value_name = "DIR")]
    pub tensorboard: Option<PathBuf>,
    /// With --tensorboard, also log every env step (reward, ε, loss).
    #[arg(long, requires = "tensorboard")]
    pub tensorboard_steps: bool,
    /// Refuse to start when the run's estimated memory exceeds SIZE (e.g. 8G, 512M, or
    /// bytes; default: the memory the machine has available).
    #[arg(long, value_name = "SIZE", value_parser = parse_size)]
    pub max_memory: Option<u64>,
    /// Run only the K-th of N disjoint slices of the (variant, trial) list (e.g. 2/3), for
    /// a sweep split over machines; join the slices' folders with `maces merge`. Any split
    /// gives the results of the unsplit run.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Run each trial's agents as separate `maces agent` processes that share through the
    /// Redis server at URL (redis://[user:password@]host:port/ or rediss:// for TLS);
    /// without a value, the URL is read from MACES_REDIS_URL. Same results as without.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = super::board::FROM_ENV)]
    pub board: Option<String>,
    /// Put every trial not done yet on the Redis work queue at URL and wait for `maces
    /// worker`s (on any machines, started before or after) to run them; results, progress
    /// and --resume as for a local run. Without a value, the URL is read from
    /// MACES_REDIS_URL.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = super::board::FROM_ENV, conflicts_with_all = ["board", "tensorboard"])]
    pub queue: Option<String>,
    /// With --board: the run id that names the run's keys (default: a fresh one).
    #[arg(long, requires = "board")]
    pub run_id: Option<String>,
    /// Keep trained agents: `final` (each agent when its trial ends), `best` (whenever its
    /// goal-window mean is the highest so far), `every:N` (every N episodes), or a
    /// comma-separated list; written as
    /// OUT/<experiment>/agents/<variant>/trial<k>-agent<i>/<tag>.safetensors. Replaces the
    /// file's [save] table.
    #[arg(long, value_name = "TAGS", value_parser = maces::experiment::SaveSpec::parse)]
    pub save: Option<maces::experiment::SaveSpec>,
    /// Write each running trial's whole state every N episodes to
    /// OUT/<experiment>/checkpoints/<variant>/trial<k>.ckpt (atomically; deleted once the
    /// trial's line is written). After a crash, `--resume` continues each trial from its
    /// checkpoint and writes the line an uninterrupted run writes.
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<usize>,
    #[command(flatten)]
    pub board_flags: super::board::BoardFlags,
}

/// Parses `8G`, `512M`, `64K` or a number of bytes.
pub(crate) fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let (num, mult) = match t.char_indices().last() {
        Some((i, 'G' | 'g')) => (&t[..i], 1u64 << 30),
        Some((i, 'M' | 'm')) => (&t[..i], 1 << 20),
        Some((i, 'K' | 'k')) => (&t[..i], 1 << 10),
        _ => (t, 1),
    };
    let n: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a size: a number with an optional K, M or G"))?;
    if !(n.is_finite() && n > 0.0) {
        return Err(format!("`{s}` is not a size: it must be > 0"));
    }
    Ok((n * mult as f64) as u64)
}

/// `maces run`: the file with the command line's overrides.
pub(crate) fn run_command(args: RunArgs) -> Result<()> {
    let exp = load_with(&args.file, args.trials, args.seed, args.max_variants)?;
    let board = match &args.board {
        None => None,
        Some(flag) => {
            if args.tensorboard.is_some() {
                anyhow::bail!(
                    "--tensorboard is not available with --board (the agents run in other processes)"
                );
            }
            let mut overrides = Vec::new();
            if let Some(t) = args.trials {
                overrides.push(format!("--trials={t}"));
            }
            if let Some(s) = args.seed {
                overrides.push(format!("--seed={s}"));
            }
            if let Some(n) = args.max_variants {
                overrides.push(format!("--max-variants={n}"));
            }
            let agents = super::board::LocalAgents::new(
                args.file.clone(),
                overrides,
                super::board::board_url(Some(flag))?,
                args.run_id
                    .clone()
                    .unwrap_or_else(super::board::fresh_run_id),
                args.board_flags.clone(),
            );
            let server = agents.target()?.display;
            agents.reach()?;
            eprintln!(
                "maces: agents share through {server} (run {})",
                agents.run_id
            );
            agents.clean_up_on_stop(&exp)?;
            Some(agents)
        }
    };
    let opts = RunOptions {
        threads: args.threads,
        out: args.out,
        resume: args.resume,
        variants: args.variants,
        tensorboard: args.tensorboard.map(|dir| TensorboardOptions {
            dir,
            per_step: args.tensorboard_steps,
        }),
        max_memory: args
            .max_memory
            .map_or(MemoryBound::Available, MemoryBound::Bytes),
        shard: args.shard.unwrap_or(Shard::ALL),
        save: args.save,
        checkpoint_every: args.checkpoint_every,
    };
    if let Some(flag) = &args.queue {
        let flags = super::queue::QueueFlags {
            insecure: args.board_flags.insecure,
            connect_timeout: args.board_flags.connect_timeout,
        };
        let (queue, server) =
            super::queue::submitter(&super::queue::queue_url(Some(flag))?, &flags, &exp)?;
        eprintln!(
            "maces: trials go on the queue at {server} (config {}); start `maces worker` anywhere to run them",
            queue.hash()
        );
        let runner = Runner::new(&exp).queue(Box::new(queue));
        return run_where(&exp, &opts, args.quiet, runner, "the queue's workers");
    }
    match board {
        None => run(&exp, &opts, args.quiet, Runner::new(&exp)),
        Some(agents) => {
            let runner = Runner::new(&exp).trial_runner(agents.clone().trial_runner()?);
            let done = run(&exp, &opts, args.quiet, runner);
            agents.clean_up(&exp);
            done
        }
    }
}

/// Runs into the results folder with a progress bar, prints the table.
pub(crate) fn run<'a>(
    exp: &'a Experiment,
    opts: &RunOptions,
    quiet: bool,
    runner: Runner<'a>,
) -> Result<()> {
    let on = format!("{} thread(s)", thread_count(opts.threads));
    run_where(exp, opts, quiet, runner, &on)
}

/// [`run`], saying the trials run on `on`.
fn run_where<'a>(
    exp: &'a Experiment,
    opts: &RunOptions,
    quiet: bool,
    runner: Runner<'a>,
    on: &str,
) -> Result<()> {
    let shard = if opts.shard == Shard::ALL {
        String::new()
    } else {
        format!(" (shard {} of them)", opts.shard)
    };
    let runner = runner.variants(&opts.variants);
    let chosen = runner.selected()?;
    eprintln!(
        "maces: {} — {} variant(s), {} trials{shard}, on {on}, results in {}",
        exp.name,
        chosen.len(),
        chosen.iter().map(|v| v.trials).sum::<usize>(),
        opts.out.join(&exp.name).display()
    );
    let t = Instant::now();
    let progress = super::progress::Progress::new(!quiet);
    let results = run_into_dir_with(runner, exp, opts, &[&progress])?;
    print!(
        "{}",
        maces::report::terminal_table(&maces::report::rows(exp, &results))
    );
    println!("wall time {:.1} s on {on}", t.elapsed().as_secs_f64());
    Ok(())
}
