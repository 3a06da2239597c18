//! The `maces` command line: thin wrappers over the library.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use maces::experiment::{Experiment, RunOptions, TensorboardOptions, run_into_dir};

mod cli {
    pub mod progress;
}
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
        /// Write TensorBoard event files under DIR/<variant>/trial<k>-agent<i>/ (per episode:
        /// reward, steps, ε, loss, experiences received).
        #[arg(long, value_name = "DIR")]
        tensorboard: Option<PathBuf>,
        /// With --tensorboard, also log every env step (reward, ε, loss).
        #[arg(long, requires = "tensorboard")]
        tensorboard_steps: bool,
    },
    /// Run one of the thesis's shipped experiments (resuming if interrupted) and write its
    /// report: table-6.1, table-6.2, table-6.3, thresholds, table-6.4 or table-6.4-small.
    ///
    /// Results and report go to OUT/<name>/ (report.md, report.html, plots/).
    Reproduce {
        /// Which experiment.
        #[arg(value_parser = ["table-6.1", "table-6.2", "table-6.3", "thresholds", "table-6.4", "table-6.4-small"])]
        name: String,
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
        #[arg(long, value_parser = ["find-the-goal"], default_value = "find-the-goal")]
        env: String,
        /// Reset seed (start, heading and goal).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Who acts: uniform random actions, or the shortest path to the goal.
        #[arg(long, value_parser = ["random", "oracle"], default_value = "random")]
        policy: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Pixel scale of the frame files.
        #[arg(long, default_value_t = 4)]
        scale: usize,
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
        #[arg(long, value_parser = ["cartpole", "dqn", "dqn-per", "focused-round", "render", "cnn-small", "cnn-nature"])]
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
            tensorboard,
            tensorboard_steps,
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
                tensorboard: tensorboard.map(|dir| TensorboardOptions {
                    dir,
                    per_step: tensorboard_steps,
                }),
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
            let progress = cli::progress::Progress::new(!quiet);
            let results = run_into_dir(&exp, &opts, &[&progress])?;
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
        Command::Reproduce {
            name,
            out,
            threads,
            quiet,
        } => {
            let text = match name.as_str() {
                "table-6.1" => include_str!("../experiments/table-6.1.toml"),
                "table-6.2" => include_str!("../experiments/table-6.2.toml"),
                "table-6.3" => include_str!("../experiments/table-6.3.toml"),
                "table-6.4" => include_str!("../experiments/table-6.4.toml"),
                "table-6.4-small" => include_str!("../experiments/table-6.4-small.toml"),
                _ => include_str!("../experiments/thresholds.toml"),
            };
            let exp = Experiment::parse(text).with_context(|| format!("embedded config {name}"))?;
            let dir = out.join(&exp.name);
            let resume = dir.join("manifest.json").exists();
            if resume {
                eprintln!("maces: resuming {} in {}", exp.name, dir.display());
            }
            let opts = RunOptions {
                threads,
                out,
                resume,
                variants: vec![],
                tensorboard: None,
            };
            let t = Instant::now();
            let progress = cli::progress::Progress::new(!quiet);
            let results = run_into_dir(&exp, &opts, &[&progress])?;
            // The run returns every result of the folder (old and new): no need to re-read it.
            let loaded = maces::report::LoadedDir {
                experiment: exp,
                results,
                skipped: vec![],
            };
            print_and_write_report(&dir, &loaded)?;
            println!("wall time {:.1} s", t.elapsed().as_secs_f64());
        }
        Command::Compare { a, b } => {
            let la = maces::report::load_dir(&a)?;
            let lb = maces::report::load_dir(&b)?;
            print!("{}", maces::report::compare_table(&la, &lb));
        }
        Command::Render {
            env: _,
            seed,
            policy,
            out,
            scale,
        } => {
            use maces::env::{Env, FindTheGoal, FindTheGoalConfig, find_the_goal_consts::SIDE};
            if scale == 0 || scale > 16 {
                bail!("--scale {scale} is not allowed: 1 to 16");
            }
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
            let mut env = FindTheGoal::new(seed, FindTheGoalConfig::default());
            env.reset(Some(seed));
            let mut rng = maces::rng::Rng::new(seed ^ 0x5EED);
            let mut frames = vec![env.frame().to_vec()];
            let (mut ret, mut done) = (0.0, false);
            while !done {
                let a = if policy == "oracle" {
                    env.oracle_plan()
                        .and_then(|p| p.first().copied())
                        .unwrap_or(0)
                } else {
                    rng.below(4) as usize
                };
                let s = env.step(maces::env::Action::Discrete(a));
                ret += s.reward;
                done = s.done();
                frames.push(env.frame().to_vec());
            }
            for (i, f) in frames.iter().enumerate() {
                maces::frames::write_gray_png(
                    &out.join(format!("frame_{i:03}.png")),
                    SIDE,
                    SIDE,
                    f,
                    scale,
                )?;
            }
            let shown: Vec<Vec<f32>> = frames.iter().take(48).cloned().collect();
            let (w, h, sheet) = maces::frames::contact_sheet(&shown, SIDE, 8);
            maces::frames::write_gray_png(&out.join("sheet.png"), w, h, &sheet, 2)?;
            println!(
                "{} frames ({} actions, return {ret:.2}) written to {}; contact sheet {}",
                frames.len(),
                frames.len() - 1,
                out.display(),
                out.join("sheet.png").display()
            );
        }
        Command::Report { dir } => {
            let loaded = maces::report::load_dir(&dir)?;
            for s in &loaded.skipped {
                eprintln!("skipped: {s}");
            }
            print_and_write_report(&dir, &loaded)?;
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
            no_peer,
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
                "render" => println!(
                    "{:.0} frames/s",
                    maces::bench::bench_render(20_000 * scale as usize, 5)
                ),
                "cnn-small" | "cnn-nature" => {
                    let nature = part == "cnn-nature";
                    if no_peer {
                        println!(
                            "{:.2} ms/update (batch 128)",
                            maces::bench::bench_cnn_update(nature, 128, 5)
                        );
                    } else {
                        let rounds = if quick { 1 } else { 5 };
                        let (ours, peer, ratios) =
                            maces::bench::compare_cnn_update(nature, rounds, 3);
                        print!("{ours:.2} ms/update (batch 128, median of {rounds} rounds)");
                        match peer {
                            Ok(p) => {
                                let r: Vec<String> =
                                    ratios.iter().map(|r| format!("{r:.2}")).collect();
                                println!(
                                    "; PyTorch CPU {p:.2} ms; ratio per round (maces / PyTorch): {}",
                                    r.join(" ")
                                );
                            }
                            Err(e) => println!("; PyTorch peer not run: {e}"),
                        }
                    }
                }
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

/// Prints the summary table of `loaded` and writes its report files into `dir`.
fn print_and_write_report(dir: &std::path::Path, loaded: &maces::report::LoadedDir) -> Result<()> {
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

fn load(file: &std::path::Path) -> Result<Experiment> {
    Experiment::load(file).with_context(|| format!("invalid experiment file {}", file.display()))
}
