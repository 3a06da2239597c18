//! Running trials: the "until win" loop of one trial, and many trials in parallel.

use super::config::{Experiment, InitWeights, ReceivedPriority, SharingConfig, Variant};
use super::results::{ResultsDir, ResultsError, TrialResult, append_lines};
use crate::agent::{AgentSeeds, DqnAgent};
use crate::discretize::{Discretizer, default_bounds};
use crate::rng::{Purpose, Rng, SEED_SCHEME, derive_seed};
use crate::sharing::{
    Board, BoardError, DrawRules, InProcessBoard, OccupancyGrid, Request, ShareMethod,
    batch_from_slots, grid::Pooling, select_broadcast, select_focused,
};
use crate::tensorboard::EventWriter;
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
    /// Write TensorBoard event files.
    pub tensorboard: Option<TensorboardOptions>,
}

/// Where and how much to log for TensorBoard.
#[derive(Debug, Clone)]
pub struct TensorboardOptions {
    /// Root folder; each agent writes `<dir>/<variant>/trial<k>-agent<i>/`.
    pub dir: PathBuf,
    /// Also log every env step (reward, ε, loss), not only every episode.
    pub per_step: bool,
}

/// Seeds of one agent of one trial.
pub fn agent_seeds(exp_seed: u64, v: &Variant, trial: usize, agent: usize) -> AgentSeeds {
    let d = |p| derive_seed(exp_seed, v.index as u64, trial as u64, agent as u64, p);
    AgentSeeds {
        network_init: match v.init_weights {
            InitWeights::Independent => d(Purpose::NetworkInit),
            InitWeights::SameInTrial => derive_seed(
                exp_seed,
                v.index as u64,
                trial as u64,
                0,
                Purpose::NetworkInit,
            ),
            InitWeights::SameEverywhere => derive_seed(exp_seed, 0, 0, 0, Purpose::NetworkInit),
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

/// An agent as seen by the sharing stage: its learner, its sharing RNG, and its counters.
pub struct Peer {
    /// The learner (buffer and grid included).
    pub agent: DqnAgent,
    /// Generator for the teacher's draws.
    pub share_rng: Rng,
    /// Finished: takes no more data (and teaches only with `finished_teach`).
    pub done: bool,
    /// Experiences sent.
    pub sent: u64,
    /// Experiences received and stored.
    pub received: u64,
    /// Payload bytes sent.
    pub bytes_sent: u64,
    /// Payload bytes addressed to this agent.
    pub bytes_received: u64,
}

impl Peer {
    /// A peer around `agent`.
    pub fn new(agent: DqnAgent, share_seed: u64) -> Self {
        Peer {
            agent,
            share_rng: Rng::new(share_seed),
            done: false,
            sent: 0,
            received: 0,
            bytes_sent: 0,
            bytes_received: 0,
        }
    }
}

/// One agent of a trial with its bookkeeping.
struct Member {
    peer: Peer,
    seeds: AgentSeeds,
    rewards: Vec<f64>,
    steps: u64,
}

impl Member {
    fn finished(&self, v: &Variant) -> bool {
        goal_reached(&self.rewards, v.goal.window, v.goal.bound)
            || self.rewards.len() >= v.goal.max_episodes
    }
}

/// A learner for agent `i` of a trial of `v`, with the grid and provenance index its
/// sharing method needs.
pub fn make_agent(v: &Variant, seeds: AgentSeeds, i: usize) -> DqnAgent {
    let env = v
        .env
        .id
        .make(Some(v.env.max_episode_steps), seeds.environment);
    let space = env.observation_space();
    let shape = env.obs_shape();
    let n_actions = env.action_count();
    let mut agent = DqnAgent::new(v.agent.clone(), env, seeds).with_id(i as u8);
    let sh = &v.sharing;
    if sh.method.is_focused() {
        // Image stacks are pooled into 4×28×28 block means (9 features in [0, 1], spec §5).
        let pooling = match *shape.as_slice() {
            [c, h, w] => Some(Pooling {
                shape: (c, h, w),
                block: (c, h / 3, w / 3),
            }),
            _ => None,
        };
        let bounds = sh.bounds.clone().unwrap_or_else(|| match pooling {
            Some(_) => vec![(0.0, 1.0); 9],
            None => default_bounds(&space),
        });
        // Bins, bounds and offsets were validated with the config.
        let disc = Discretizer::new(&bounds, &sh.bins, &sh.tile_offsets)
            .unwrap_or_else(|e| panic!("discretizer of a validated config: {e}"));
        let grid = OccupancyGrid::new(disc, n_actions);
        agent = agent.with_grid(match pooling {
            Some(p) => grid.with_pooling(p),
            None => grid,
        });
    }
    if sh.skip_known {
        agent = agent.with_provenance_index();
    }
    agent
}

fn make_member(exp_seed: u64, v: &Variant, trial: usize, i: usize) -> Member {
    let seeds = agent_seeds(exp_seed, v, trial, i);
    let share_seed = derive_seed(
        exp_seed,
        v.index as u64,
        trial as u64,
        i as u64,
        Purpose::Sharing,
    );
    Member {
        peer: Peer::new(make_agent(v, seeds, i), share_seed),
        seeds,
        rewards: Vec::new(),
        steps: 0,
    }
}

/// Runs one trial of `v.agents` agents in synchronous rounds until every agent has reached
/// the goal or `max_episodes`; returns one result per agent, in agent order.
///
/// A round: every unfinished agent plays one episode (in parallel; nothing is exchanged
/// inside an episode), then, when sharing, every agent posts a request, every teacher
/// answers, and each requester adds its inbox to its buffer in teacher-index order.
pub fn run_trial(exp_seed: u64, v: &Variant, trial: usize) -> Vec<TrialResult> {
    // Without TensorBoard logging nothing can fail.
    match run_trial_logged(exp_seed, v, trial, None) {
        Ok(r) => r,
        Err(e) => unreachable!("a trial without logging has no I/O: {e}"),
    }
}

/// [`run_trial`] writing TensorBoard event files per agent when `tb` is given.
pub fn run_trial_logged(
    exp_seed: u64,
    v: &Variant,
    trial: usize,
    tb: Option<&TensorboardOptions>,
) -> std::io::Result<Vec<TrialResult>> {
    let start = Instant::now();
    let mut members: Vec<Member> = (0..v.agents)
        .map(|i| make_member(exp_seed, v, trial, i))
        .collect();
    let mut writers = Vec::new();
    if let Some(tb) = tb {
        for (i, m) in members.iter_mut().enumerate() {
            writers.push(EventWriter::create(
                &tb.dir.join(&v.name).join(format!("trial{trial}-agent{i}")),
            )?);
            if tb.per_step {
                m.peer.agent.enable_trace();
            }
        }
    }
    let sharing = v.sharing.method != ShareMethod::None && v.agents > 1;
    let mut board = InProcessBoard::default();
    let mut round = 0u64;
    let mut sharing_s = 0.0;
    loop {
        // As fasterRL: the goal is checked before each episode (the top of a round).
        for m in members.iter_mut() {
            m.peer.done |= m.finished(v);
        }
        if members.iter().all(|m| m.peer.done) {
            break;
        }
        let play = |m: &mut Member| {
            if !m.peer.done {
                let ep = m.peer.agent.play_episode();
                m.rewards.push(ep.reward);
                m.steps += ep.steps;
            }
        };
        if members.len() == 1 {
            members.iter_mut().for_each(play);
        } else {
            members.par_iter_mut().for_each(play);
        }
        for (m, w) in members.iter_mut().zip(writers.iter_mut()) {
            log_episode(m, w)?;
        }
        if sharing {
            if !v.sharing.completion_lag {
                for m in members.iter_mut() {
                    m.peer.done |= m.finished(v);
                }
            }
            let t = Instant::now();
            let mut peers: Vec<&mut Peer> = members.iter_mut().map(|m| &mut m.peer).collect();
            // The in-process board keeps everything in memory and cannot fail.
            if let Err(e) = share_round(&v.sharing, &mut peers, &mut board, round) {
                unreachable!("in-process board failed: {e}");
            }
            sharing_s += t.elapsed().as_secs_f64();
        }
        round += 1;
    }
    for w in writers.iter_mut() {
        w.flush()?;
    }
    let wall_s = start.elapsed().as_secs_f64();
    Ok(members
        .into_iter()
        .enumerate()
        .map(|(i, m)| {
            let solved = goal_reached(&m.rewards, v.goal.window, v.goal.bound);
            TrialResult {
                variant: v.name.clone(),
                trial,
                agent: i,
                experiment_seed: exp_seed,
                seed_scheme: SEED_SCHEME.to_string(),
                seeds: m.seeds,
                solved,
                etc: if solved {
                    m.rewards.len()
                } else {
                    v.goal.max_episodes
                },
                episodes: m.rewards.len(),
                steps: m.steps,
                updates: m.peer.agent.updates(),
                episode_rewards: m.rewards,
                experiences_sent: m.peer.sent,
                experiences_received: m.peer.received,
                bytes_sent: m.peer.bytes_sent,
                bytes_received: m.peer.bytes_received,
                wall_s,
                sharing_wall_s: sharing_s,
            }
        })
        .collect())
}

/// Logs the episode just played (and its steps, when traced).
fn log_episode(m: &mut Member, w: &mut EventWriter) -> std::io::Result<()> {
    for t in m.peer.agent.take_trace() {
        w.scalars(
            t.frame as i64,
            &[
                ("reward/step", t.reward),
                ("epsilon/step", t.epsilon),
                ("loss/step", t.loss),
            ],
        )?;
    }
    if let Some(r) = m.rewards.last() {
        let ep = m.rewards.len() as i64;
        let a = &m.peer.agent;
        w.scalars(
            ep,
            &[
                ("reward/episode", *r as f32),
                ("steps", m.steps as f32),
                ("epsilon", a.epsilon() as f32),
                ("loss", a.last_loss()),
                ("received", m.peer.received as f32),
            ],
        )?;
    }
    w.flush()
}

/// The sharing stage of one round through `board`: every peer posts a request, every
/// teacher answers the open ones, every unfinished peer adds its inbox in teacher order.
#[allow(clippy::needless_range_loop)] // teacher j borrows members[j] mutably inside
pub fn share_round(
    sh: &SharingConfig,
    members: &mut [&mut Peer],
    board: &mut dyn Board,
    round: u64,
) -> Result<(), BoardError> {
    let method = sh.method;
    let rules = DrawRules {
        kappa: sh.kappa,
        fasterrl_draws: sh.fasterrl_draws,
        dedup_tiles: sh.dedup_tiles,
    };
    for (i, m) in members.iter().enumerate() {
        let explored = method.is_focused().then(|| {
            m.agent
                .grid()
                .map_or_else(Vec::new, |g| g.explored(sh.zeta))
        });
        board.post(Request {
            agent: i as u8,
            round,
            open: !m.done,
            explored,
        })?;
    }
    let requests = board.requests(round)?;
    let with_priority = method.is_prioritized();
    for j in 0..members.len() {
        if members[j].done && !sh.finished_teach {
            continue;
        }
        let open: Vec<&Request> = requests
            .iter()
            .filter(|r| r.open && r.agent as usize != j)
            .collect();
        if open.is_empty() {
            continue;
        }
        let teacher = &mut members[j];
        let (replay, grid) = teacher.agent.teacher_view();
        if method.is_broadcast() {
            let slots = select_broadcast(method, &rules, replay, &mut teacher.share_rng);
            for r in &open {
                let mine: Vec<usize> = if sh.skip_known {
                    slots
                        .iter()
                        .copied()
                        .filter(|&s| replay.ring.meta(s).origin != r.agent)
                        .collect()
                } else {
                    slots.clone()
                };
                let b = batch_from_slots(replay, &mine, j as u8, r.agent, round, with_priority);
                teacher.sent += b.len() as u64;
                teacher.bytes_sent += b.payload_bytes();
                board.deliver(b)?;
            }
        } else if let Some(grid) = grid {
            for r in &open {
                let explored = r.explored.as_deref().unwrap_or(&[]);
                let exclude = sh.skip_known.then_some(r.agent);
                let slots = select_focused(
                    method,
                    &rules,
                    replay,
                    grid,
                    explored,
                    exclude,
                    &mut teacher.share_rng,
                );
                let b = batch_from_slots(replay, &slots, j as u8, r.agent, round, with_priority);
                teacher.sent += b.len() as u64;
                teacher.bytes_sent += b.payload_bytes();
                board.deliver(b)?;
            }
        }
    }
    let teacher_priority = sh.received_priority == ReceivedPriority::Teacher;
    for (i, m) in members.iter_mut().enumerate() {
        let inbox = board.inbox(round, i as u8)?;
        if m.done {
            continue;
        }
        for b in &inbox {
            m.bytes_received += b.payload_bytes();
            m.received += m.agent.receive(b, teacher_priority, sh.skip_known);
        }
    }
    Ok(())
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
        let loaded = dir.load_and_repair(&v.name, v.agents)?;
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
    let new: Result<Vec<Vec<TrialResult>>, ResultsError> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(fi, v, t)| {
                let r = run_trial_logged(exp.seed, v, t, opts.tensorboard.as_ref()).map_err(
                    |source| ResultsError::Io {
                        path: opts
                            .tensorboard
                            .as_ref()
                            .map_or_else(String::new, |tb| tb.dir.display().to_string()),
                        source,
                    },
                )?;
                let mut f = files[fi].lock().unwrap_or_else(|p| p.into_inner());
                append_lines(&mut f, &r).map_err(|source| ResultsError::Io {
                    path: dir.variant_path(&v.name).display().to_string(),
                    source,
                })?;
                drop(f);
                bar.inc(1);
                let etcs: Vec<String> = r.iter().map(|x| x.etc.to_string()).collect();
                bar.set_message(format!("{} #{t}: ETC {}", v.name, etcs.join("/")));
                Ok(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    all.extend(new?.into_iter().flatten());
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
