//! Running trials: the "until win" loop of one trial, and many trials in parallel.

use super::config::{Experiment, Variant};
use super::results::{ResultsDir, ResultsError, TrialResult, append_line};
use crate::agent::{AgentSeeds, DqnAgent};
use crate::rng::{Purpose, SEED_SCHEME, derive_seed};
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Results could not be read or written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The thread pool could not be built.
    #[error("cannot start {threads} worker threads: {message}")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// Cause.
        message: String,
    },
    /// `--variant` named no variant of the file.
    #[error("no variant named `{0}` in this experiment (it has: {1})")]
    NoSuchVariant(String, String),
}

/// How to run an experiment.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Results root; results go to `<out>/<experiment name>/`.
    pub out: PathBuf,
    /// Continue a previous run, skipping trials already on disk.
    pub resume: bool,
    /// Run only these variants (all when empty).
    pub variants: Vec<String>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// Seeds of one agent of one trial.
pub fn agent_seeds(exp_seed: u64, v: &Variant, trial: usize, agent: usize) -> AgentSeeds {
    let d = |p| derive_seed(exp_seed, v.index as u64, trial as u64, agent as u64, p);
    AgentSeeds {
        network_init: if v.same_init_weights {
            derive_seed(exp_seed, 0, 0, 0, Purpose::NetworkInit)
        } else {
            d(Purpose::NetworkInit)
        },
        environment: d(Purpose::Environment),
        exploration: d(Purpose::Exploration),
        replay_sampling: d(Purpose::ReplaySampling),
    }
}

/// True when the mean of the last `window` rewards is ≥ `bound`.
pub fn goal_reached(rewards: &[f64], window: usize, bound: f64) -> bool {
    rewards.len() >= window
        && rewards[rewards.len() - window..].iter().sum::<f64>() / window as f64 >= bound
}

/// Runs one single-agent trial until the goal holds or `max_episodes` are played.
pub fn run_trial(exp_seed: u64, v: &Variant, trial: usize) -> TrialResult {
    let start = Instant::now();
    let seeds = agent_seeds(exp_seed, v, trial, 0);
    let env = v
        .env
        .id
        .make(Some(v.env.max_episode_steps), seeds.environment);
    let mut agent = DqnAgent::new(v.agent.clone(), env, seeds);
    let g = &v.goal;
    let mut rewards = Vec::new();
    let mut steps = 0;
    // As fasterRL: the goal is checked before each episode.
    while !goal_reached(&rewards, g.window, g.bound) && rewards.len() < g.max_episodes {
        let ep = agent.play_episode();
        rewards.push(ep.reward);
        steps += ep.steps;
    }
    let solved = goal_reached(&rewards, g.window, g.bound);
    TrialResult {
        variant: v.name.clone(),
        trial,
        agent: 0,
        experiment_seed: exp_seed,
        seed_scheme: SEED_SCHEME.to_string(),
        seeds,
        solved,
        etc: if solved {
            rewards.len()
        } else {
            g.max_episodes
        },
        episodes: rewards.len(),
        steps,
        updates: agent.updates(),
        episode_rewards: rewards,
        experiences_sent: 0,
        experiences_received: 0,
        wall_s: start.elapsed().as_secs_f64(),
    }
}

/// Runs every (variant, trial) not yet on disk, in parallel, appending each result as it
/// finishes; returns all results of the selected variants (old and new), sorted.
pub fn run_experiment(exp: &Experiment, opts: &RunOptions) -> Result<Vec<TrialResult>, RunError> {
    let selected: Vec<&Variant> = if opts.variants.is_empty() {
        exp.variants.iter().collect()
    } else {
        let mut out = Vec::new();
        for name in &opts.variants {
            match exp.variants.iter().find(|v| &v.name == name) {
                Some(v) => out.push(v),
                None => {
                    let names: Vec<&str> = exp.variants.iter().map(|v| v.name.as_str()).collect();
                    return Err(RunError::NoSuchVariant(name.clone(), names.join(", ")));
                }
            }
        }
        out
    };
    let dir = ResultsDir::open(&opts.out.join(&exp.name), exp, opts.resume)?;
    let mut all = Vec::new();
    let mut tasks = Vec::new();
    let mut files = Vec::new();
    for v in &selected {
        let loaded = dir.load_and_repair(&v.name)?;
        for s in &loaded.skipped {
            eprintln!("warning: skipped {s}");
        }
        let done: BTreeSet<usize> = loaded
            .results
            .iter()
            .filter(|r| r.variant == v.name)
            .map(|r| r.trial)
            .collect();
        all.extend(loaded.results.into_iter().filter(|r| r.trial < v.trials));
        tasks.extend(
            (0..v.trials)
                .filter(|t| !done.contains(t))
                .map(|t| (files.len(), *v, t)),
        );
        files.push(Mutex::new(dir.appender(&v.name)?));
    }
    let total: usize = selected.iter().map(|v| v.trials).sum();
    let bar = progress_bar(opts.progress, total as u64, (total - tasks.len()) as u64);
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RunError::Threads {
            threads,
            message: e.to_string(),
        })?;
    let new: Result<Vec<TrialResult>, ResultsError> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(fi, v, t)| {
                let r = run_trial(exp.seed, v, t);
                let mut f = files[fi].lock().unwrap_or_else(|p| p.into_inner());
                append_line(&mut f, &r).map_err(|source| ResultsError::Io {
                    path: dir.variant_path(&v.name).display().to_string(),
                    source,
                })?;
                drop(f);
                bar.inc(1);
                bar.set_message(format!("{} #{t}: ETC {}", v.name, r.etc));
                Ok(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    all.extend(new?);
    all.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    Ok(all)
}

fn progress_bar(show: bool, total: u64, done: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    let style = indicatif::ProgressStyle::with_template(
        "{bar:40} {pos}/{len} trials  {elapsed} (ETA {eta})  {msg}",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_position(done);
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_window_semantics() {
        assert!(!goal_reached(&[200.0; 9], 10, 199.0));
        assert!(goal_reached(&[200.0; 10], 10, 199.0));
        let mut r = vec![200.0; 9];
        r.push(190.0);
        assert!(
            goal_reached(&r, 10, 199.0),
            "nine 200s and one 190 make 1990"
        );
        r[9] = 189.0;
        assert!(!goal_reached(&r, 10, 199.0));
    }
}
