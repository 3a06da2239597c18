//! Running experiments: the [`Runner`] runs every selected (variant, trial) in parallel
//! with pluggable environments and learners and reports to observers; [`run_experiment`]
//! is the same over a results folder (resume, JSONL lines, TensorBoard).
//!
//! Invariant: results depend only on (experiment seed, variant, trial, config), never on
//! the thread count, the observers, or the order in which trials finish.

use super::checkpoint::CheckpointPlan;
use super::config::{Experiment, SaveSpec, Variant};
use super::error::RunError;
use super::factory::{
    EnvFactory, GameFactory, LearnerFactory, builtin_envs, builtin_games, builtin_learners,
    with_action_bins,
};
use super::memory::{estimate, human_bytes, memory_bound};
use super::observe::{Event, JsonlSink, Observer, TensorboardObserver};
use super::results::{ResultsDir, TrialResult};
use super::saving::SavePlan;
use super::shard::Shard;
use super::trial::{TrialSetup, agent_seeds};
use crate::env::{Env, EnvId, TimeLimit};
use crate::rng::SEED_SCHEME;
use crate::sharing::{Board, InProcessBoard};
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;

/// Runs the trials of an experiment in memory.
///
/// ```
/// use maces::experiment::{Experiment, Runner};
/// let exp = Experiment::parse(r#"
///     name = "doc"
///     seed = 1
///     trials = 2
///     env.id = "CartPole-v0"
///     goal = { window = 2, bound = 15.0, max_episodes = 5 }
///     agent = { hidden = [8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 100,
///               eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 100 }
/// "#).unwrap();
/// let results = Runner::new(&exp).threads(1).run().unwrap();
/// assert_eq!(results.len(), 2);
/// assert!(results.iter().all(|r| r.episodes <= 5));
/// ```
pub struct Runner<'a> {
    exp: &'a Experiment,
    threads: usize,
    variants: Vec<String>,
    completed: Vec<TrialResult>,
    envs: EnvFactory,
    games: GameFactory,
    learners: LearnerFactory,
    observers: Vec<&'a dyn Observer>,
    max_memory: MemoryBound,
    shard: Shard,
    trial_runner: Option<TrialRunner>,
    save: Option<SavePlan>,
    checkpoints: Option<CheckpointPlan>,
    queue: Option<Box<dyn TrialQueue>>,
}

/// What a [`TrialQueue`] hands back: one trial, finished or given up.
#[derive(Debug, Clone, PartialEq)]
pub enum QueueEvent {
    /// A trial finished.
    Done {
        /// Variant name.
        variant: String,
        /// Trial index.
        trial: usize,
        /// Its results, one per agent.
        results: Vec<TrialResult>,
    },
    /// A trial failed for good (after its retries).
    Failed {
        /// Variant name.
        variant: String,
        /// Trial index.
        trial: usize,
        /// The last error, in one line.
        error: String,
    },
}

/// Trials run by others (e.g. the workers of a Redis work queue): the runner hands over
/// every pending trial at once and takes them back in the order they finish; see
/// [`Runner::queue`]. A trial handed back twice counts once.
pub trait TrialQueue: Send {
    /// Hands over the trials to run (those not done yet).
    fn submit(&mut self, trials: &[(&Variant, usize)]) -> Result<(), RunError>;
    /// Waits for the next trial that finished or failed.
    fn next(&mut self) -> Result<QueueEvent, RunError>;
}

/// Runs one whole trial elsewhere (e.g. as agent processes sharing over a networked board)
/// and returns its results in agent order; see [`Runner::trial_runner`].
pub type TrialRunner =
    Arc<dyn Fn(&Variant, usize) -> Result<Vec<TrialResult>, RunError> + Send + Sync>;

/// The memory a run may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MemoryBound {
    /// The smallest of what the system reports as available, what the address-space limit
    /// (`ulimit -v`) leaves and what the cgroup's `memory.max` leaves, when the run starts
    /// (not checked where the system reports none of them).
    Available,
    /// At most these bytes.
    Bytes(u64),
}

impl<'a> Runner<'a> {
    /// A runner of every variant of `exp` with the built-in environments and the registered
    /// learner families, on all cores.
    pub fn new(exp: &'a Experiment) -> Self {
        Runner {
            exp,
            threads: 0,
            variants: Vec::new(),
            completed: Vec::new(),
            envs: builtin_envs(),
            games: builtin_games(),
            learners: builtin_learners(),
            observers: Vec::new(),
            max_memory: MemoryBound::Available,
            shard: Shard::ALL,
            trial_runner: None,
            save: None,
            checkpoints: None,
            queue: None,
        }
    }
    /// Hands every pending trial to `queue` instead of running it here (observers still see
    /// every trial's results as they come back; the factories are not used).
    pub fn queue(mut self, queue: Box<dyn TrialQueue>) -> Self {
        self.queue = Some(queue);
        self
    }
    /// Whether trials run outside this process (a trial runner or a queue).
    fn runs_elsewhere(&self) -> bool {
        self.trial_runner.is_some() || self.queue.is_some()
    }
    /// Reads (and with `plan.every`, writes) mid-trial checkpoints as `plan` says; a
    /// trial's checkpoint is deleted once its results are handed to the observers.
    pub fn checkpoints(mut self, plan: CheckpointPlan) -> Self {
        self.checkpoints = Some(plan);
        self
    }
    /// Saves trained agents as `plan` says (nothing is saved without a plan).
    pub fn save(mut self, plan: SavePlan) -> Self {
        self.save = (!plan.spec.is_none()).then_some(plan);
        self
    }
    /// Runs only the trials of `shard` (one slice of a sweep split over machines).
    pub fn shard(mut self, shard: Shard) -> Self {
        self.shard = shard;
        self
    }
    /// Runs each trial with `run` instead of in this process (observers still see every
    /// trial's results; the environment and learner factories are not used).
    pub fn trial_runner(mut self, run: TrialRunner) -> Self {
        self.trial_runner = Some(run);
        self
    }
    /// The memory bound the run's estimate is checked against before it starts.
    pub fn max_memory(mut self, bound: MemoryBound) -> Self {
        self.max_memory = bound;
        self
    }
    /// Worker threads (0 = all cores); results do not depend on it.
    pub fn threads(mut self, n: usize) -> Self {
        self.threads = n;
        self
    }
    /// Runs only these variants (all when empty).
    pub fn variants(mut self, names: &[String]) -> Self {
        self.variants = names.to_vec();
        self
    }
    /// Trials already finished (e.g. read back for a resume): not run again, but returned.
    pub fn completed(mut self, results: Vec<TrialResult>) -> Self {
        self.completed = results;
        self
    }
    /// Environments for every variant, built from the variant and the agent's environment
    /// seed (for the bridges of other front ends, e.g. Gymnasium environments from Python);
    /// `env.max_episode_steps` and `env.action_bins` are applied as for the built-in ones.
    pub fn variant_env_factory<F>(mut self, make: F) -> Self
    where
        F: Fn(&Variant, u64) -> Result<Box<dyn Env>, RunError> + Send + Sync + 'static,
    {
        self.envs = Arc::new(move |v: &Variant, seed: u64| {
            let env = make(v, seed)?;
            let env: Box<dyn Env> = match (v.env.id, v.env.max_episode_steps) {
                (EnvId::Custom, Some(m)) => Box::new(TimeLimit::new(env, m)),
                _ => env,
            };
            with_action_bins(v, env)
        });
        self
    }
    /// Environments for variants with `env.id = "custom"`, built from the agent's
    /// environment seed; a set `env.max_episode_steps` wraps them in a time limit.
    pub fn env_factory<F, E>(mut self, make: F) -> Self
    where
        F: Fn(u64) -> E + Send + Sync + 'static,
        E: Env + 'static,
    {
        let builtin = builtin_envs();
        self.envs = Arc::new(move |v: &Variant, seed: u64| {
            if v.env.id != EnvId::Custom {
                return builtin(v, seed);
            }
            with_action_bins(
                v,
                match v.env.max_episode_steps {
                    Some(m) => Box::new(TimeLimit::new(make(seed), m)) as Box<dyn Env>,
                    None => Box::new(make(seed)),
                },
            )
        });
        self
    }
    /// Markov games for variants whose `env.id` names one maces does not build itself (a
    /// PettingZoo game, from Python), built from the first agent's environment seed.
    pub fn game_factory(mut self, make: GameFactory) -> Self {
        self.games = make;
        self
    }
    /// Learners other than the built-in ones of the `agent` section.
    pub fn learner_factory(mut self, make: LearnerFactory) -> Self {
        self.learners = make;
        self
    }
    /// Adds an observer of the run's events.
    pub fn observer(mut self, o: &'a dyn Observer) -> Self {
        self.observers.push(o);
        self
    }

    /// The variants this runner will run (all, or those named with [`Runner::variants`]).
    pub fn selected(&self) -> Result<Vec<&'a Variant>, RunError> {
        if self.variants.is_empty() {
            return Ok(self.exp.variants.iter().collect());
        }
        self.variants
            .iter()
            .map(|name| {
                self.exp
                    .variants
                    .iter()
                    .find(|v| &v.name == name)
                    .ok_or_else(|| {
                        let names: Vec<&str> =
                            self.exp.variants.iter().map(|v| v.name.as_str()).collect();
                        RunError::NoSuchVariant(name.clone(), names.join(", "))
                    })
            })
            .collect()
    }

    fn thread_count(&self) -> Result<usize, RunError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        match self.threads {
            0 => Ok(cores),
            n if n > 4 * cores => Err(RunError::TooManyThreads {
                asked: n,
                cores,
                max: 4 * cores,
            }),
            n => Ok(n),
        }
    }

    fn check_memory(&self, selected: &[&Variant], concurrent: usize) -> Result<(), RunError> {
        let (bound, source_of_bound) = match self.max_memory {
            MemoryBound::Bytes(b) => (b, "--max-memory"),
            MemoryBound::Available => match memory_bound() {
                Some(b) => b,
                None => return Ok(()),
            },
        };
        let e = estimate(selected, concurrent.max(1));
        if e.bytes > bound {
            return Err(RunError::Memory {
                estimate: human_bytes(e.bytes),
                bound: human_bytes(bound),
                source_of_bound,
                drivers: e.drivers,
            });
        }
        Ok(())
    }

    fn emit(&self, e: &Event<'_>) -> Result<(), RunError> {
        for o in &self.observers {
            o.on_event(e).map_err(RunError::Observer)?;
        }
        Ok(())
    }

    /// Runs agent `agent` of trial `trial` of variant `variant` alone, sharing through
    /// `board` with the trial's other agents wherever they run (e.g. a
    /// [`RedisBoard`](crate::sharing::RedisBoard)); observers see its episodes. With every
    /// agent of the trial run this way, the results equal [`Runner::run`]'s bit for bit.
    pub fn run_agent<B: Board>(
        &self,
        variant: &str,
        trial: usize,
        agent: usize,
        board: &mut B,
    ) -> Result<TrialResult, RunError> {
        let v = self.variant(variant)?;
        if trial >= v.trials || agent >= v.agents {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: format!(
                    "trial {trial} agent {agent} does not exist: the variant has {} trials of {} agents",
                    v.trials, v.agents
                ),
            });
        }
        let setup = self.setup();
        setup.run_agent(v, trial, agent, board)
    }

    /// Runs every selected (variant, trial) not among the completed ones, in parallel;
    /// returns the results of the selected variants (completed and new), sorted by
    /// (variant, trial, agent).
    pub fn run(mut self) -> Result<Vec<TrialResult>, RunError> {
        let selected = self.selected()?;
        let mut all = Vec::new();
        let mut tasks = Vec::new();
        let mut total = 0;
        for v in &selected {
            let held = |t: usize| self.shard.holds(self.exp, v.index, t);
            let done: BTreeSet<usize> = self
                .completed
                .iter()
                .filter(|r| r.variant == v.name)
                .map(|r| r.trial)
                .collect();
            all.extend(
                self.completed
                    .iter()
                    .filter(|r| r.variant == v.name && r.trial < v.trials && held(r.trial))
                    .cloned(),
            );
            total += (0..v.trials).filter(|&t| held(t)).count();
            tasks.extend(
                (0..v.trials)
                    .filter(|&t| held(t) && !done.contains(&t))
                    .map(|t| (*v, t)),
            );
        }
        let threads = self.thread_count()?;
        self.check_memory(&selected, threads.min(tasks.len()))?;
        self.emit(&Event::Started {
            total,
            done: total - tasks.len(),
        })?;
        if let Some(mut queue) = self.queue.take() {
            all.extend(self.run_queued(queue.as_mut(), &tasks)?);
            all.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
            self.emit(&Event::Finished)?;
            return Ok(all);
        }
        let setup = self.setup();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|source| RunError::Threads { threads, source })?;
        let new: Result<Vec<Vec<TrialResult>>, RunError> = pool.install(|| {
            tasks
                .par_iter()
                .map(|&(v, t)| {
                    let r = match &self.trial_runner {
                        Some(run) => run(v, t)?,
                        None => setup.run(v, t, &mut InProcessBoard::default())?,
                    };
                    setup_emit(
                        &self.observers,
                        &Event::TrialDone {
                            variant: v,
                            trial: t,
                            results: &r,
                        },
                    )?;
                    if let Some(plan) = &self.checkpoints {
                        plan.remove(v, t)?;
                    }
                    Ok(r)
                })
                .collect()
        });
        all.extend(new?.into_iter().flatten());
        all.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
        self.emit(&Event::Finished)?;
        Ok(all)
    }
}

impl<'a> Runner<'a> {
    /// Hands `tasks` to `queue` and takes their results back as they finish; trials that
    /// failed for good are reported together once every other trial is back.
    fn run_queued(
        &self,
        queue: &mut dyn TrialQueue,
        tasks: &[(&Variant, usize)],
    ) -> Result<Vec<TrialResult>, RunError> {
        queue.submit(tasks)?;
        let mut waiting: std::collections::BTreeMap<(String, usize), &Variant> = tasks
            .iter()
            .map(|&(v, t)| ((v.name.clone(), t), v))
            .collect();
        let mut out = Vec::new();
        let mut failed = Vec::new();
        while !waiting.is_empty() {
            match queue.next()? {
                QueueEvent::Done {
                    variant,
                    trial,
                    results,
                } => {
                    let Some(v) = waiting.remove(&(variant.clone(), trial)) else {
                        continue; // not ours, or back twice
                    };
                    if let Err(why) = self.check_returned(v, trial, &results) {
                        failed.push(format!("{variant} trial {trial}: {why}"));
                        continue;
                    }
                    self.emit(&Event::TrialDone {
                        variant: v,
                        trial,
                        results: &results,
                    })?;
                    out.extend(results);
                }
                QueueEvent::Failed {
                    variant,
                    trial,
                    error,
                } => {
                    if waiting.remove(&(variant.clone(), trial)).is_some() {
                        failed.push(format!("{variant} trial {trial}: {error}"));
                    }
                }
            }
        }
        if failed.is_empty() {
            Ok(out)
        } else {
            Err(RunError::TrialsFailed(failed))
        }
    }

    /// Checks a trial's results from elsewhere: one line per agent, in order, with this
    /// config's seeds.
    fn check_returned(&self, v: &Variant, t: usize, results: &[TrialResult]) -> Result<(), String> {
        if results.len() != v.agents {
            return Err(format!(
                "{} result lines came back for {} agents",
                results.len(),
                v.agents
            ));
        }
        for (i, r) in results.iter().enumerate() {
            if r.variant != v.name || r.trial != t || r.agent != i {
                return Err(format!(
                    "line {i} is for {} trial {} agent {}",
                    r.variant, r.trial, r.agent
                ));
            }
            if r.experiment_seed != self.exp.seed || r.seeds != agent_seeds(self.exp.seed, v, t, i)
            {
                return Err(format!("agent {i} ran with other seeds than this config's"));
            }
        }
        Ok(())
    }

    /// The variant named `name`.
    fn variant(&self, name: &str) -> Result<&'a Variant, RunError> {
        self.exp
            .variants
            .iter()
            .find(|v| v.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = self.exp.variants.iter().map(|v| v.name.as_str()).collect();
                RunError::NoSuchVariant(name.to_string(), names.join(", "))
            })
    }

    /// What every trial run here needs.
    fn setup(&self) -> TrialSetup<'_> {
        TrialSetup {
            exp_seed: self.exp.seed,
            envs: &self.envs,
            games: &self.games,
            learners: &self.learners,
            observers: &self.observers,
            save: self.save.as_ref(),
            checkpoints: self.checkpoints.as_ref(),
        }
    }

    /// Runs trial `trial` of variant `variant` here, all its agents sharing in this
    /// process, as [`Runner::run`] would (for a worker of a queue).
    pub fn run_trial(&self, variant: &str, trial: usize) -> Result<Vec<TrialResult>, RunError> {
        let v = self.variant(variant)?;
        if trial >= v.trials {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: format!(
                    "there is no trial {trial}: the variant has {} trials",
                    v.trials
                ),
            });
        }
        let setup = self.setup();
        setup.run(v, trial, &mut InProcessBoard::default())
    }
}

fn setup_emit(observers: &[&dyn Observer], e: &Event<'_>) -> Result<(), RunError> {
    for o in observers {
        o.on_event(e).map_err(RunError::Observer)?;
    }
    Ok(())
}

/// How to run an experiment into a results folder.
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
    /// Write TensorBoard event files.
    pub tensorboard: Option<TensorboardOptions>,
    /// The memory bound checked before the run starts.
    pub max_memory: MemoryBound,
    /// The slice of the experiment's trials to run.
    pub shard: Shard,
    /// Which trained agents to save (replaces the file's `[save]`; `None`: the file's).
    pub save: Option<SaveSpec>,
    /// Write each trial's checkpoint every this many rounds (a resumed run continues from
    /// the checkpoints it finds either way).
    pub checkpoint_every: Option<usize>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            threads: 0,
            out: PathBuf::from("results"),
            resume: false,
            variants: Vec::new(),
            tensorboard: None,
            max_memory: MemoryBound::Available,
            shard: Shard::ALL,
            save: None,
            checkpoint_every: None,
        }
    }
}

/// Where and how much to log for TensorBoard.
#[derive(Debug, Clone)]
pub struct TensorboardOptions {
    /// Root folder; each agent writes `<dir>/<variant>/trial<k>-agent<i>/`.
    pub dir: PathBuf,
    /// Also log every env step (reward, ε, loss), not only every episode.
    pub per_step: bool,
}

/// Runs every (variant, trial) not yet in `<out>/<name>/`, appending each result line as
/// it finishes; returns all results of the selected variants (old and new), sorted.
pub fn run_experiment(exp: &Experiment, opts: &RunOptions) -> Result<Vec<TrialResult>, RunError> {
    run_into_dir(exp, opts, &[])
}

/// Every line on disk must carry this config's seeds: the experiment seed, the seed
/// scheme, and the seeds of its (variant, trial, agent).
fn check_seeds(
    exp_seed: u64,
    v: &Variant,
    results: &[TrialResult],
    path: &std::path::Path,
) -> Result<(), RunError> {
    for r in results {
        let what = if r.experiment_seed != exp_seed {
            format!(
                "experiment seed {} instead of {exp_seed}",
                r.experiment_seed
            )
        } else if r.seed_scheme != SEED_SCHEME {
            format!("seed scheme {} instead of {SEED_SCHEME}", r.seed_scheme)
        } else if r.agent >= v.agents {
            format!("agent {} of a trial of {} agents", r.agent, v.agents)
        } else if r.seeds != agent_seeds(exp_seed, v, r.trial, r.agent) {
            "its agent seeds differ".to_string()
        } else {
            continue;
        };
        return Err(RunError::ForeignLines {
            path: path.to_path_buf(),
            trial: r.trial,
            agent: r.agent,
            what,
        });
    }
    Ok(())
}

/// [`run_experiment`] with more observers (e.g. a progress bar).
pub fn run_into_dir(
    exp: &Experiment,
    opts: &RunOptions,
    observers: &[&dyn Observer],
) -> Result<Vec<TrialResult>, RunError> {
    run_into_dir_with(Runner::new(exp), exp, opts, observers)
}

/// [`run_into_dir`] with a runner the caller configured (its environment and learner
/// factories); `opts` sets its threads, variants and memory bound.
pub fn run_into_dir_with<'a>(
    runner: Runner<'a>,
    exp: &Experiment,
    opts: &RunOptions,
    observers: &[&'a dyn Observer],
) -> Result<Vec<TrialResult>, RunError> {
    let mut runner = runner
        .threads(opts.threads)
        .variants(&opts.variants)
        .max_memory(opts.max_memory)
        .shard(opts.shard);
    let selected = runner.selected()?;
    let folder = opts.out.join(&exp.name);
    let existed = folder.exists();
    let dir = ResultsDir::open(&folder, exp, opts.resume)?;
    let mut completed = Vec::new();
    let mut skipped = Vec::new();
    let mut files = Vec::new();
    for v in &selected {
        let loaded = dir.load_and_repair(&v.name, v.agents)?;
        check_seeds(exp.seed, v, &loaded.results, &dir.variant_path(&v.name))?;
        skipped.extend(loaded.skipped);
        completed.extend(loaded.results);
        files.push((
            v.name.clone(),
            dir.variant_path(&v.name),
            dir.appender(&v.name)?,
        ));
    }
    for s in &skipped {
        for o in observers {
            o.on_event(&Event::Skipped(s)).map_err(RunError::Observer)?;
        }
    }
    let sink = JsonlSink::new(files);
    let tb = opts
        .tensorboard
        .as_ref()
        .map(|t| TensorboardObserver::new(t.dir.clone(), t.per_step));
    let spec = opts.save.unwrap_or(exp.save);
    if !spec.is_none() {
        if runner.runs_elsewhere() {
            return Err(RunError::Unfit {
                variant: selected
                    .first()
                    .map_or_else(String::new, |v| v.name.clone()),
                message: "saving trained agents is not available when the agents run in other \
                          processes (--board, --queue); run without --save / [save]"
                    .into(),
            });
        }
        runner = runner.save(SavePlan {
            dir: opts.out.join(&exp.name).join("agents"),
            spec,
            experiment: exp.name.clone(),
            experiment_seed: exp.seed,
        });
    }
    let ckpt_dir = opts.out.join(&exp.name).join("checkpoints");
    if opts.checkpoint_every == Some(0) {
        return Err(RunError::Unfit {
            variant: selected
                .first()
                .map_or_else(String::new, |v| v.name.clone()),
            message: "--checkpoint-every 0 is not allowed: a number of episodes ≥ 1".into(),
        });
    }
    if runner.runs_elsewhere() {
        if opts.checkpoint_every.is_some() {
            return Err(RunError::Unfit {
                variant: selected
                    .first()
                    .map_or_else(String::new, |v| v.name.clone()),
                message: "mid-trial checkpoints are not available when the agents run in other \
                          processes (--board, --queue)"
                    .into(),
            });
        }
    } else {
        if !opts.resume && ckpt_dir.exists() {
            // A fresh run: checkpoints left in the folder belong to no trial of it.
            std::fs::remove_dir_all(&ckpt_dir).map_err(|e| RunError::Checkpoint {
                path: ckpt_dir.clone(),
                what: e.to_string(),
            })?;
        }
        runner = runner.checkpoints(CheckpointPlan {
            dir: ckpt_dir,
            every: opts.checkpoint_every,
            experiment_seed: exp.seed,
        });
    }
    runner = runner.completed(completed).observer(&sink);
    if let Some(tb) = &tb {
        runner = runner.observer(tb);
    }
    for o in observers {
        runner = runner.observer(*o);
    }
    let done = runner.run();
    if done.is_err() && !existed {
        // A run that stopped before it wrote anything leaves no folder behind.
        drop(dir);
        remove_if_untouched(&folder);
    }
    done
}

/// Removes `folder` when it holds only what opening it made (manifest, lock, empty result
/// files): no result line, checkpoint or saved agent.
fn remove_if_untouched(folder: &std::path::Path) {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    let untouched = entries.flatten().all(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        let empty = e.metadata().is_ok_and(|m| m.is_file() && m.len() == 0);
        name == "manifest.json" || name == ".lock" || (name.ends_with(".jsonl") && empty)
    });
    if untouched {
        let _ = std::fs::remove_dir_all(folder);
    }
}
