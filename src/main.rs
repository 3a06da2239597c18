//! The `maces` command line: thin wrappers over the library.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use maces::experiment::{
    Experiment, MemoryBound, RunOptions, Runner, Shard, TensorboardOptions, merge_dirs,
    run_into_dir, run_into_dir_with,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

mod cli {
    pub mod bench;
    pub mod bench_redis;
    pub mod board;
    pub mod peak;
    pub mod progress;
    pub mod render;
}

/// Multi-agent deep RL with cooperative experience sharing (MACES).
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The thesis's shipped experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Shipped {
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
    fn config(self) -> &'static str {
        match self {
            Shipped::Table61 => include_str!("../experiments/table-6.1.toml"),
            Shipped::Table62 => include_str!("../experiments/table-6.2.toml"),
            Shipped::Table63 => include_str!("../experiments/table-6.3.toml"),
            Shipped::Thresholds => include_str!("../experiments/thresholds.toml"),
            Shipped::Table64 => include_str!("../experiments/table-6.4.toml"),
            Shipped::Table64Small => include_str!("../experiments/table-6.4-small.toml"),
        }
    }
}

/// Environments `maces render` can draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RenderEnv {
    /// The Find the Goal room.
    FindTheGoal,
}

/// The Find the Goal layouts `maces render` can draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RoomLayout {
    /// 7 × 7 floor, start, heading and goal at random (ours).
    Random,
    /// The original mission: 7 × 7 floor, start on the near row facing the far wall, the
    /// goal on the second row from the far wall, in one of its 3 middle cells.
    Classroom,
}

impl RoomLayout {
    fn layout(self) -> maces::env::Layout {
        match self {
            RoomLayout::Random => maces::env::Layout::Random,
            RoomLayout::Classroom => maces::env::Layout::Classroom,
        }
    }
}

/// Who acts in `maces render`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Policy {
    /// Uniform random actions.
    Random,
    /// The shortest path to the goal.
    Oracle,
}

/// One part of `maces bench`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BenchPart {
    /// CartPole env steps per second.
    Cartpole,
    /// µs per DQN env step with learning.
    Dqn,
    /// µs per DQN + PER env step.
    DqnPer,
    /// µs per Focused ES round of two agents.
    FocusedRound,
    /// Find the Goal frames per second.
    Render,
    /// Tabular Q-learning agent steps per second on FrozenLake 8×8.
    Tabular,
    /// Small CNN update, with the PyTorch peer.
    CnnSmall,
    /// Nature CNN update, with the PyTorch peer.
    CnnNature,
    /// µs per DQN env step with a 4-64-64-2 network at batch 64, with the PyTorch peer.
    DqnWide,
    /// A 64-agent Focused ES trial on one and two threads, and the same agents unshared.
    Agents64,
    /// DDPG µs per Pendulum step at SB3's defaults, with the Stable-Baselines3 peer.
    Ddpg,
    /// DDPG µs per Pendulum step with 64-64 networks, with the Stable-Baselines3 peer.
    DdpgSmall,
    /// A Focused ES round and whole trials between two agents over a local redis-server.
    Redis,
    /// µs per Focused ES round on Acrobot (full buffers) with each occupancy measure.
    Measures,
}

/// Arguments of `maces run`.
#[derive(clap::Args)]
struct RunArgs {
    /// Experiment file (TOML; .json files are read as JSON).
    file: PathBuf,
    /// Override the number of trials of every variant.
    #[arg(long)]
    trials: Option<u64>,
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
    /// Write TensorBoard event files under DIR/<variant>/trial<k>-agent<i>/ (per episode:
    /// reward, steps, ε, loss, experiences received).
    #[arg(long, value_name = "DIR")]
    tensorboard: Option<PathBuf>,
    /// With --tensorboard, also log every env step (reward, ε, loss).
    #[arg(long, requires = "tensorboard")]
    tensorboard_steps: bool,
    /// Refuse to start when the run's estimated memory exceeds SIZE (e.g. 8G, 512M, or
    /// bytes; default: the memory the machine has available).
    #[arg(long, value_name = "SIZE", value_parser = parse_size)]
    max_memory: Option<u64>,
    /// Run only the K-th of N disjoint slices of the (variant, trial) list (e.g. 2/3), for
    /// a sweep split over machines; join the slices' folders with `maces merge`. Any split
    /// gives the results of the unsplit run.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Run each trial's agents as separate `maces agent` processes that share through the
    /// Redis server at URL (redis://[user:password@]host:port/ or rediss:// for TLS);
    /// without a value, the URL is read from MACES_REDIS_URL. Same results as without.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = cli::board::FROM_ENV)]
    board: Option<String>,
    /// With --board: the run id that names the run's keys (default: a fresh one).
    #[arg(long, requires = "board")]
    run_id: Option<String>,
    #[command(flatten)]
    board_flags: cli::board::BoardFlags,
}

/// Parses `8G`, `512M`, `64K` or a number of bytes.
fn parse_size(s: &str) -> std::result::Result<u64, String> {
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

#[derive(Subcommand)]
enum Command {
    /// Run every variant × trial of an experiment file in parallel and print the table.
    ///
    /// Results go to OUT/<experiment name>/<variant>.jsonl (one line per finished trial,
    /// flushed at once) with a manifest.json. An interrupted run loses no finished trial:
    /// run again with --resume to do only what is missing.
    Run(RunArgs),
    /// Run one of the thesis's shipped experiments (resuming if interrupted) and write its
    /// report.
    ///
    /// Results and report go to OUT/<name>/ (report.md, report.html, plots/).
    Reproduce {
        /// Which experiment.
        name: Shipped,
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
        /// Override the experiment seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Also append the result line to this JSONL file.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        flags: cli::board::BoardFlags,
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
    /// Play one episode of an environment and write what the agent sees as PNG frames
    /// (frame_000.png, …, scaled up) plus a contact sheet (sheet.png).
    Render {
        /// Environment (only find-the-goal has pictures).
        #[arg(long, value_enum, default_value_t = RenderEnv::FindTheGoal)]
        env: RenderEnv,
        /// Reset seed (start, heading and goal).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Who acts.
        #[arg(long, value_enum, default_value_t = Policy::Random)]
        policy: Policy,
        /// The room's layout.
        #[arg(long, value_enum, default_value_t = RoomLayout::Random)]
        layout: RoomLayout,
        /// Output folder (not needed with --stats).
        #[arg(long, required_unless_present = "stats")]
        out: Option<PathBuf>,
        /// Pixel scale of the frame files (1 to 16).
        #[arg(long, default_value_t = 4)]
        scale: usize,
        /// Instead of frames: over N resets, the random policy's success rate and episode
        /// length (1000-action episodes), how often the goal is in view at the start, and
        /// the oracle's mean shortest path.
        #[arg(long, value_name = "N")]
        stats: Option<u64>,
    },
    /// Print the summary table of a results folder and write its report (report.md, report.html
    /// with embedded plots, plots/*.png and *.svg).
    ///
    /// Reads OUT/<experiment>/manifest.json and the variant files; invalid lines, missing
    /// variants and results of other configs are skipped and listed.
    Report {
        /// Results folder of one experiment (the one holding manifest.json).
        dir: PathBuf,
    },
    /// Parse and validate an experiment file, and print it fully resolved (every default
    /// and preset written out); the output is itself a valid experiment file.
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
        #[arg(long, value_enum)]
        only: Option<BenchPart>,
    },
}

/// Runs the command; an error is printed as one line with its causes, whatever
/// `RUST_BACKTRACE` says, and the exit status is 1.
fn main() -> std::process::ExitCode {
    match dispatch(Cli::parse().command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Run(args) => run_command(args),
        Command::Reproduce {
            name,
            out,
            threads,
            quiet,
        } => reproduce(name, out, threads, quiet),
        Command::Agent {
            file,
            board,
            run_id,
            variant,
            trial,
            agent,
            trials,
            seed,
            out,
            flags,
        } => {
            let exp = load_with(&file, trials, seed)?;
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
        Command::Merge { dirs, out } => {
            let m = merge_dirs(&dirs, &out)?;
            for d in &m.dropped {
                eprintln!("left out: {d}");
            }
            for (v, n) in &m.trials {
                println!("{v}: {n} trial(s)");
            }
            println!("merged {} folder(s) into {}", dirs.len(), out.display());
            Ok(())
        }
        Command::Compare { a, b } => {
            let la = maces::report::load_dir(&a)?;
            let lb = maces::report::load_dir(&b)?;
            for (tag, l) in [("A", &la), ("B", &lb)] {
                for s in &l.skipped {
                    eprintln!("skipped in {tag}: {s}");
                }
            }
            for d in maces::report::config_differences(&la.experiment, &lb.experiment) {
                eprintln!("warning: the configs differ: {d}");
            }
            print!("{}", maces::report::compare_table(&la, &lb));
            Ok(())
        }
        Command::Render {
            env: RenderEnv::FindTheGoal,
            seed,
            policy,
            layout,
            out,
            scale,
            stats,
        } => match (stats, out) {
            (Some(n), _) => {
                if n == 0 || n > 1_000_000 {
                    anyhow::bail!("--stats {n} is not allowed: 1 to 1000000 resets");
                }
                let quota = maces::env::FindTheGoalConfig::default().max_steps;
                let s = cli::render::room_stats(layout.layout(), n, quota);
                println!(
                    "{layout:?} room, {n} resets: random policy reaches the goal in {:.1} % of \
                     {quota}-action episodes, mean length {:.1}; goal in view at the start \
                     {:.1} %; oracle path mean {:.2}, longest {}",
                    100.0 * s.random_success,
                    s.random_length,
                    100.0 * s.goal_in_view,
                    s.oracle_mean,
                    s.oracle_max
                );
                Ok(())
            }
            (None, Some(out)) => cli::render::render(seed, policy, layout.layout(), &out, scale),
            (None, None) => anyhow::bail!("give --out DIR (or --stats N)"),
        },
        Command::Report { dir } => {
            let loaded = maces::report::load_dir(&dir)?;
            for s in &loaded.skipped {
                eprintln!("skipped: {s}");
            }
            print_and_write_report(&dir, &loaded)
        }
        Command::Check { file } => {
            let exp = load(&file)?;
            print!(
                "{}",
                exp.to_toml().context("cannot print the resolved config")?
            );
            Ok(())
        }
        Command::Bench {
            only: Some(part),
            quick,
            no_peer,
            ..
        } => {
            bench_part(part, quick, no_peer);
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

/// Number of worker threads `threads` stands for (0: all cores).
fn thread_count(threads: usize) -> usize {
    match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

/// `maces run`: the file with the command line's overrides.
fn run_command(args: RunArgs) -> Result<()> {
    let exp = load_with(&args.file, args.trials, args.seed)?;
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
            let agents = cli::board::LocalAgents {
                file: args.file.clone(),
                overrides,
                url: cli::board::board_url(Some(flag))?,
                run_id: args.run_id.clone().unwrap_or_else(cli::board::fresh_run_id),
                flags: args.board_flags.clone(),
            };
            let server = agents.target()?.display;
            eprintln!(
                "maces: agents share through {server} (run {})",
                agents.run_id
            );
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
    };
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

/// Loads an experiment file with the command line's `--trials` and `--seed`.
fn load_with(file: &Path, trials: Option<u64>, seed: Option<u64>) -> Result<Experiment> {
    let mut exp = load(file)?;
    if let Some(t) = trials {
        exp.set_trials(t).context("--trials")?;
    }
    if let Some(s) = seed {
        exp.seed = s;
    }
    Ok(exp)
}

/// Runs into the results folder with a progress bar, prints the table.
fn run<'a>(exp: &'a Experiment, opts: &RunOptions, quiet: bool, runner: Runner<'a>) -> Result<()> {
    let n_threads = thread_count(opts.threads);
    let shard = if opts.shard == Shard::ALL {
        String::new()
    } else {
        format!(" (shard {} of them)", opts.shard)
    };
    let runner = runner.variants(&opts.variants);
    let chosen = runner.selected()?;
    eprintln!(
        "maces: {} — {} variant(s), {} trials{shard}, {} thread(s), results in {}",
        exp.name,
        chosen.len(),
        chosen.iter().map(|v| v.trials).sum::<usize>(),
        n_threads,
        opts.out.join(&exp.name).display()
    );
    let t = Instant::now();
    let progress = cli::progress::Progress::new(!quiet);
    let results = run_into_dir_with(runner, exp, opts, &[&progress])?;
    print!(
        "{}",
        maces::report::terminal_table(&maces::report::rows(exp, &results))
    );
    println!(
        "wall time {:.1} s on {} thread(s)",
        t.elapsed().as_secs_f64(),
        n_threads
    );
    Ok(())
}

/// `maces reproduce`: runs (or resumes) a shipped experiment and writes its report.
fn reproduce(name: Shipped, out: PathBuf, threads: usize, quiet: bool) -> Result<()> {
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
    let progress = cli::progress::Progress::new(!quiet);
    let results = run_into_dir(&exp, &opts, &[&progress])?;
    // The run returns every result of the folder (old and new): no need to re-read it.
    let loaded = maces::report::LoadedDir::from_results(exp, &results);
    print_and_write_report(&dir, &loaded)?;
    println!("wall time {:.1} s", t.elapsed().as_secs_f64());
    Ok(())
}

/// `maces bench --only PART`: one figure.
fn bench_part(part: BenchPart, quick: bool, no_peer: bool) {
    use cli::bench;
    let scale = if quick { 1 } else { 10 };
    match part {
        BenchPart::Cartpole => {
            println!("{:.0} steps/s", bench::bench_cartpole(1_000_000 * scale, 7))
        }
        BenchPart::Dqn | BenchPart::DqnPer => println!(
            "{:.3} µs/step",
            bench::bench_dqn(part == BenchPart::DqnPer, 5_000, 2_000 * scale, 25)
        ),
        BenchPart::Tabular => {
            let ours = bench::bench_tabular(1_000_000 * scale, 5);
            print!("{ours:.0} agent steps/s");
            match (no_peer, bench::bench_peer_tabular(20_000 * scale)) {
                (true, _) => println!(),
                (false, Ok(p)) => println!(
                    "; Python + Gymnasium {p:.0} steps/s; ratio {:.0}×",
                    ours / p
                ),
                (false, Err(e)) => println!("; Python peer not run: {e}"),
            }
        }
        BenchPart::Render => println!(
            "{:.0} frames/s",
            bench::bench_render(20_000 * scale as usize, 5)
        ),
        BenchPart::FocusedRound => println!(
            "{:.1} µs/round",
            bench::bench_focused_round(20 * scale as usize, false)
        ),
        BenchPart::Agents64 => {
            let episodes = if quick { 5 } else { 100 };
            let (us, share, w1) = bench::bench_agents64(1, episodes, true);
            let (_, _, w2) = bench::bench_agents64(2, episodes, true);
            let (alone, _, _) = bench::bench_agents64(1, episodes, false);
            println!(
                "64-agent Focused ES: {us:.1} µs per agent step, sharing {:.0} % of the time, \
                 2 threads {:.2}× one; the same agents without sharing: {alone:.1} µs per \
                 agent step",
                100.0 * share,
                w1 / w2
            );
        }
        BenchPart::DqnWide => {
            let steps = (5_000, 200 * scale, 25);
            let peak = cli::peak::peak_gflops(20);
            let flops = cli::peak::wide_dqn_step_flops();
            let of_peak = |us| cli::peak::describe(cli::peak::share_of_peak(flops, us, peak), peak);
            if no_peer {
                let ours = bench::bench_dqn_wide(steps.0, steps.1, steps.2);
                println!(
                    "maces DQN 4-64-64-2, batch 64: {ours:.1} µs per step, {}",
                    of_peak(ours)
                );
                return;
            }
            let rounds = if quick { 1 } else { 3 };
            let (ours, peer, speedups) = bench::compare_dqn_wide(rounds, steps, 500 * scale);
            println!(
                "maces DQN 4-64-64-2, batch 64: {ours:.1} µs per step ({}), {}",
                rounds_text(rounds),
                of_peak(ours)
            );
            match peer {
                Ok(p) => {
                    let r: Vec<String> = speedups.iter().map(|x| format!("{x:.1}")).collect();
                    let median = maces::stats::quantile(&speedups, 0.5);
                    println!(
                        "PyTorch, same network: {p:.1} µs per step; speed-up per round: {} (median {median:.1}×)",
                        r.join(" ")
                    );
                }
                Err(e) => println!("PyTorch peer: {e}"),
            }
        }
        BenchPart::Measures => {
            for (name, us) in bench::bench_measures(20 * scale as usize / 10 + 20) {
                println!(
                    "Focused ES round, Acrobot-v1, 2 agents, full buffers, {name}: {us:.1} µs"
                );
            }
        }
        BenchPart::Redis => match cli::bench_redis::bench_redis(20, if quick { 1 } else { 8 }) {
            Ok(r) => println!(
                "Focused ES round over loopback Redis: {:.0} µs (in process {:.0} µs); \
                 {:.0} bytes on the wire per round for {:.0} payload bytes ({:.3}×); \
                 2-agent CartPole trials {:.2} s over Redis vs {:.2} s in process ({:.2}×), \
                 results identical: {}",
                r.round_us,
                r.inprocess_round_us,
                r.wire_bytes_per_round,
                r.payload_bytes_per_round,
                r.wire_bytes_per_round / r.payload_bytes_per_round,
                r.trial_wall_s,
                r.inprocess_trial_wall_s,
                r.trial_wall_s / r.inprocess_trial_wall_s,
                r.identical
            ),
            Err(e) => println!("Redis bench not run: {e}"),
        },
        BenchPart::Ddpg | BenchPart::DdpgSmall => {
            let small = part == BenchPart::DdpgSmall;
            let ours = bench::bench_ddpg(small, 100 * scale, 5);
            println!("maces DDPG: {ours:.1} µs per step");
            if !no_peer {
                match bench::bench_peer_sb3_ddpg(500 * scale, small) {
                    Ok(p) => println!(
                        "Stable-Baselines3 DDPG: {p:.1} µs per step ({:.1}× maces)",
                        p / ours
                    ),
                    Err(e) => println!("Stable-Baselines3 peer: {e}"),
                }
            }
        }
        BenchPart::CnnSmall | BenchPart::CnnNature => {
            let nature = part == BenchPart::CnnNature;
            // The peak is measured only for the Nature net, whose flops are counted.
            let of_peak = |ms: f64| {
                if !nature {
                    return String::new();
                }
                let peak = cli::peak::peak_gflops(20);
                let flops = cli::peak::nature_update_flops();
                let share = cli::peak::share_of_peak(flops, ms * 1e3, peak);
                format!(", {}", cli::peak::describe(share, peak))
            };
            if no_peer {
                let ms = bench::bench_cnn_update(nature, 128, 5);
                println!("{ms:.2} ms/update (batch 128){}", of_peak(ms));
                return;
            }
            let rounds = if quick { 1 } else { 5 };
            let (ours, peer, ratios) = bench::compare_cnn_update(nature, rounds, 3);
            print!(
                "{ours:.2} ms/update (batch 128, {}){}",
                rounds_text(rounds),
                of_peak(ours)
            );
            match peer {
                Ok(p) => {
                    let r: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
                    println!(
                        "; PyTorch CPU {p:.2} ms; ratio per round (maces / PyTorch): {}",
                        r.join(" ")
                    );
                }
                Err(e) => println!("; PyTorch peer not run: {e}"),
            }
        }
    }
}

/// "one round" or "median of n rounds", for a figure measured in alternating rounds.
fn rounds_text(rounds: usize) -> String {
    match rounds {
        1 => "one round".to_string(),
        n => format!("median of {n} rounds"),
    }
}

/// Prints the summary table of `loaded` and writes its report files into `dir`.
fn print_and_write_report(dir: &Path, loaded: &maces::report::LoadedDir) -> Result<()> {
    let t = Instant::now();
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    print!("{}", maces::report::terminal_table(&rows));
    let files = maces::report::write_report(dir, loaded, &rows)?;
    eprintln!(
        "wrote {} and {} ({} plot files) in {:.2} s",
        files.markdown.display(),
        files.html.display(),
        files.plots.len(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

fn load(file: &Path) -> Result<Experiment> {
    match Experiment::load(file) {
        Ok(e) => Ok(e),
        // The read error names the file already.
        Err(e @ maces::experiment::ConfigError::Read { .. }) => Err(e.into()),
        Err(e) => Err(e).with_context(|| format!("invalid experiment file {}", file.display())),
    }
}
