//! `maces bench`: speed and memory figures, with the PyTorch peer's figure when available.
//!
//! Invariant: every figure is a median over repeated blocks measured in this process, and
//! the peer (if found) runs in the same invocation, so ratios compare like with like.

use maces::agent::{AgentSeeds, DqnAgent, DqnConfig, Learner};
use maces::env::{Action, CartPole, Env, TimeLimit};
use maces::replay::Replay;
use maces::stats::quantile;
use serde::Serialize;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

/// Figures measured by one bench run.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// CartPole env steps per second, one thread (median of blocks).
    pub cartpole_steps_per_s: f64,
    /// µs per env step of a learning DQN agent (thesis config), one thread, median of blocks.
    pub dqn_us_per_step: f64,
    /// The same with prioritized replay.
    pub dqn_per_us_per_step: f64,
    /// Bytes of a 20000-transition CartPole uniform buffer.
    pub buffer_bytes_uniform: usize,
    /// Bytes of a 20000-transition CartPole prioritized buffer.
    pub buffer_bytes_prioritized: usize,
    /// µs for one Focused ES round between two agents with full 20000-transition buffers, κ = 128.
    pub focused_round_us: f64,
    /// The same when the requester's buffer is empty (every teacher experience a candidate).
    pub focused_round_cold_us: f64,
    /// Median µs of the first 5 rounds, while experiences still flow (the requester's
    /// unexplored cells are many).
    pub focused_round_flowing_us: f64,
    /// Median µs of rounds 16–30, in steady state (little left to send).
    pub focused_round_steady_us: f64,
    /// Share of a two-agent Focused ES trial's wall time spent in sharing stages.
    pub sharing_share_of_trial: f64,
    /// Tabular Q-learning agent steps per second on FrozenLake 8×8 (one thread).
    pub tabular_steps_per_s: f64,
    /// The same loop in Python with Gymnasium, when it could be run.
    pub peer_tabular_steps_per_s: Option<f64>,
    /// Find the Goal frames rendered per second, one thread.
    pub render_fps: f64,
    /// ms per Double-DQN update of the Nature CNN at batch 128, one thread.
    pub cnn_nature_ms: f64,
    /// PyTorch CPU's ms for the same update (scripts/peer_cnn_update.py), when it could be run.
    pub peer_cnn_nature_ms: Option<f64>,
    /// Median over the alternating rounds of maces ms / PyTorch ms on that update.
    pub cnn_nature_ratio_vs_pytorch: Option<f64>,
    /// One core's single-precision multiply-add peak, GFLOP/s (best of 20 runs).
    pub peak_gflops: f64,
    /// The Nature CNN update's matrix-product flops per second over the peak.
    pub cnn_nature_share_of_peak: f64,
    /// The 4-64-64-2 DQN step's matrix-product flops per second over the peak.
    pub dqn_wide_share_of_peak: f64,
    /// The PyTorch reference's µs per step, when it could be run.
    pub peer_pytorch_us_per_step: Option<f64>,
    /// Why the peer did not run, if it did not.
    pub peer_note: Option<String>,
    /// Peer µs / our µs.
    pub speedup_vs_pytorch: Option<f64>,
    /// µs per env step of DDPG on Pendulum-v1 with SB3's default networks (400-300, batch 256).
    pub ddpg_us_per_step: f64,
    /// The same with 64-64 networks at batch 64.
    pub ddpg_small_us_per_step: f64,
    /// Stable-Baselines3's DDPG, same settings, when it could be run.
    pub peer_sb3_ddpg_us_per_step: Option<f64>,
    /// Stable-Baselines3's DDPG with 64-64 networks at batch 64.
    pub peer_sb3_ddpg_small_us_per_step: Option<f64>,
    /// µs per env step of the DQN with a 4-64-64-2 network at batch 64.
    pub dqn_wide_us_per_step: f64,
    /// The PyTorch peer's µs per step with the same network and batch.
    pub peer_pytorch_wide_us_per_step: Option<f64>,
    /// Peer µs / our µs for the wide network: the median over alternating rounds.
    pub wide_speedup_vs_pytorch: Option<f64>,
    /// µs of wall time per agent env step of a 64-agent Focused ES trial, one thread.
    pub agents64_us_per_agent_step: f64,
    /// Share of that trial's wall time spent sharing.
    pub agents64_sharing_share: f64,
    /// One thread's wall time over two threads' on the same trial.
    pub agents64_two_thread_speedup: f64,
    /// µs per agent env step of the same 64 agents learning without sharing, one thread:
    /// the floor under the sharing figure.
    pub agents64_unshared_us_per_agent_step: f64,
    /// Median µs of a two-agent Focused ES round over loopback Redis (None: no redis-server).
    pub redis_round_us: Option<f64>,
    /// Bytes on the wire per round over Redis divided by the in-process payload bytes.
    pub redis_wire_ratio: Option<f64>,
    /// Wall time of two-agent CartPole Focused ES trials over Redis / in process.
    pub redis_trial_wall_ratio: Option<f64>,
    /// Every Redis figure (None: not measured, see `redis_note`).
    pub redis: Option<super::bench_redis::RedisFigures>,
    /// Why the Redis figures were not measured (no redis-server, …).
    pub redis_note: Option<String>,
}

/// CartPole steps per second: median over `blocks` blocks of `steps` steps.
pub fn bench_cartpole(steps: u64, blocks: usize) -> f64 {
    let mut env = TimeLimit::new(CartPole::new(1), 500);
    env.reset(Some(1));
    let mut x: u64 = 7;
    let mut rates = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..steps {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let s = env.step(Action::Discrete((x >> 63) as usize));
            if black_box(s.done()) {
                env.reset(None);
            }
        }
        rates.push(steps as f64 / t.elapsed().as_secs_f64());
    }
    quantile(&rates, 0.5)
}

/// µs per env step of a learning agent: warm-up, then the median over blocks.
pub fn bench_dqn(per: bool, warmup: u64, block: u64, blocks: usize) -> f64 {
    bench_dqn_with(DqnConfig::thesis_cartpole(per), warmup, block, blocks)
}

/// µs per env step of the thesis DQN with a 4-64-64-2 network at batch 64, one thread.
pub fn bench_dqn_wide(warmup: u64, block: u64, blocks: usize) -> f64 {
    let mut cfg = DqnConfig::thesis_cartpole(false);
    (cfg.hidden, cfg.batch_size) = (vec![64, 64], 64);
    bench_dqn_with(cfg, warmup, block, blocks)
}

fn bench_dqn_with(cfg: DqnConfig, warmup: u64, block: u64, blocks: usize) -> f64 {
    let seeds = AgentSeeds {
        network_init: 1,
        environment: 2,
        exploration: 3,
        replay_sampling: 4,
    };
    let mut env = TimeLimit::new(CartPole::new(2), 200);
    let agent = DqnAgent::new(cfg, &env.observation_space(), &env.action_space(), seeds);
    let Ok(mut agent) = agent else {
        unreachable!("the thesis learner fits CartPole");
    };
    us_per_step(
        &mut env,
        &mut agent,
        seeds.environment,
        warmup,
        block,
        blocks,
    )
}

/// µs per env step of `agent` learning on `env` (the trial loop's step: act, env step,
/// observe, reset at the end of an episode): median over `blocks` blocks after `warmup`.
fn us_per_step<E: Env, L: Learner>(
    env: &mut E,
    agent: &mut L,
    seed: u64,
    warmup: u64,
    block: u64,
    blocks: usize,
) -> f64 {
    let mut obs = env.reset(Some(seed)).to_vec();
    let mut step = |agent: &mut L| {
        let s = env.step(agent.act(&obs));
        agent.observe(&obs, &s);
        let done = s.done();
        obs.copy_from_slice(s.obs);
        if done {
            agent.end_episode();
            obs.copy_from_slice(env.reset(None));
        }
    };
    for _ in 0..warmup {
        step(agent);
    }
    let mut us = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..block {
            step(agent);
        }
        us.push(t.elapsed().as_secs_f64() * 1e6 / block as f64);
    }
    quantile(&us, 0.5)
}

/// µs per env step of DDPG learning on Pendulum-v1, one thread: SB3's default networks
/// (400-300, batch 256) or (`small`) 64-64 at batch 64; the 300 warm-up steps fill the
/// buffer past a batch.
pub fn bench_ddpg(small: bool, block: u64, blocks: usize) -> f64 {
    use maces::agent::{DdpgAgent, DdpgConfig};
    use maces::env::Pendulum;
    let mut cfg = DdpgConfig::sb3();
    cfg.warmup_steps = 100;
    if small {
        (cfg.hidden, cfg.batch_size) = (vec![64, 64], 64);
    }
    let seeds = AgentSeeds {
        network_init: 1,
        environment: 2,
        exploration: 3,
        replay_sampling: 4,
    };
    let mut env = TimeLimit::new(Pendulum::new(2), 200);
    let Ok(mut agent) = DdpgAgent::new(cfg, &env.observation_space(), &env.action_space(), seeds)
    else {
        unreachable!("DDPG fits Pendulum");
    };
    us_per_step(&mut env, &mut agent, seeds.environment, 300, block, blocks)
}

/// Runs `scripts/peer_sb3.py speed` (Stable-Baselines3's DDPG on Pendulum-v1, one thread).
pub fn bench_peer_sb3_ddpg(steps: u64, small: bool) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_sb3.py");
    let mut args = vec!["speed".to_string(), steps.to_string()];
    if small {
        args.push("small".into());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    run_peer(&script, &args, "us_per_step")
}

const FOCUSED: &str = r#"
name = "bench"
seed = 1
trials = 8
agents = 2
[env]
id = "CartPole-v0"
[goal]
window = 10
bound = 199.0
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
[sharing]
method = "focused"
kappa = 128
zeta = 10
"#;

/// Agent `i` of the bench's Focused ES variant with its grid, its buffer filled by
/// learning (`fill`) or empty, and its sharing state.
pub(crate) fn focused_peer(
    v: &maces::experiment::Variant,
    i: usize,
    fill: bool,
) -> (maces::sharing::PeerState, DqnAgent) {
    use maces::agent::play_episode;
    use maces::experiment::{agent_seeds, sharing_grid};
    use maces::sharing::Sharer;
    let Some(dqn) = v.agent.get::<maces::agent::DqnConfig>() else {
        unreachable!("the embedded bench config is a DQN one");
    };
    let seeds = agent_seeds(1, v, 0, i);
    let Ok(mut env) = maces::experiment::builtin_envs()(v, seeds.environment) else {
        unreachable!("the bench configs use built-in environments");
    };
    let space = env.observation_space();
    let actions = env.action_space();
    let (Ok(mut a), Ok(grid)) = (
        DqnAgent::new(dqn.clone(), &space, &actions, seeds),
        sharing_grid(&v.sharing, &space, actions.n().unwrap_or(1)),
    ) else {
        unreachable!("the bench configs fit their environments");
    };
    a.set_id(i as u8);
    a.keep_grid(grid);
    let mut seed = Some(seeds.environment);
    while fill && a.replay().len() < dqn.buffer_size {
        play_episode(&mut env, &mut a, seed.take(), None);
    }
    (maces::sharing::PeerState::new(i as u8, 100 + i as u64), a)
}

/// Two-agent Focused ES on Acrobot-v1 (6 variables) with each occupancy measure.
const MEASURES: &str = r#"
name = "bench-measures"
seed = 1
trials = 1
agents = 2
[env]
id = "Acrobot-v1"
[goal]
window = 10
bound = -100.0
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
[sharing]
method = "focused"
kappa = 128
zeta = 10
[[variants]]
name = "grid"
[[variants]]
name = "simhash8"
sharing = { method = "focused", occupancy = "simhash", hash_bits = 8 }
[[variants]]
name = "pairwise10"
sharing = { method = "focused", occupancy = "pairwise" }
"#;

/// Median µs of a Focused ES round between two Acrobot agents with full 20000-transition
/// buffers, per occupancy measure (grid, SimHash 8 bits, pairwise 10 bins).
pub fn bench_measures(rounds: usize) -> Vec<(String, f64)> {
    let Ok(exp) = maces::experiment::Experiment::parse(MEASURES) else {
        unreachable!("the embedded measures config is valid");
    };
    exp.variants
        .iter()
        .map(|v| (v.name.clone(), bench_focused_round_of(v, rounds, false)))
        .collect()
}

/// The bench's two-agent Focused ES experiment (CartPole-v0, κ = 128, ζ = 10).
pub(crate) fn focused_experiment() -> maces::experiment::Experiment {
    match maces::experiment::Experiment::parse(FOCUSED) {
        Ok(e) => e,
        Err(e) => unreachable!("the embedded bench config is valid: {e}"),
    }
}

fn focused_variant() -> maces::experiment::Variant {
    match maces::experiment::Experiment::parse(FOCUSED) {
        Ok(e) => e.variants[0].clone(),
        Err(e) => unreachable!("the embedded bench config is valid: {e}"),
    }
}

/// Median µs of a Focused ES round between two agents whose 20000-transition buffers are
/// full (filled by learning agents, so the grids hold realistic coverage), κ = 128:
/// requests, answers and inboxes stored. With `cold`, the second agent's buffer is empty,
/// so every experience of the first is a candidate (the worst case for a teacher).
pub fn bench_focused_round(rounds: usize, cold: bool) -> f64 {
    bench_focused_round_of(&focused_variant(), rounds, cold)
}

/// [`bench_focused_round`] for the agents of variant `v`.
pub fn bench_focused_round_of(v: &maces::experiment::Variant, rounds: usize, cold: bool) -> f64 {
    quantile(&focused_rounds(v, rounds, cold), 0.5)
}

/// µs of each of `rounds` consecutive Focused ES rounds between two agents of `v`.
pub fn focused_rounds(v: &maces::experiment::Variant, rounds: usize, cold: bool) -> Vec<f64> {
    use maces::sharing::{PeerState, Sharer, share_round};
    let make = |i: usize, fill: bool| focused_peer(v, i, fill);
    let mut peers: Vec<(PeerState, DqnAgent)> =
        (0..2).map(|i| make(i, !(cold && i == 1))).collect();
    let mut board = maces::sharing::InProcessBoard::default();
    let mut us = Vec::new();
    for r in 0..rounds {
        if cold {
            // Keep the requester cold: answer against an empty explored set every round.
            peers[1] = make(1, false);
        }
        let mut refs: Vec<(&mut PeerState, &mut dyn Sharer)> = peers
            .iter_mut()
            .map(|(p, a)| (p, a as &mut dyn Sharer))
            .collect();
        let t = Instant::now();
        if let Err(e) = share_round(&v.sharing, &mut refs, &mut board, r as u64) {
            unreachable!("in-process board failed: {e}");
        }
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    us
}

/// Fraction of wall time that two-agent Focused ES trials spend sharing.
pub fn bench_sharing_share(trials: usize) -> f64 {
    let v = focused_variant();
    let (mut share, mut wall) = (0.0, 0.0);
    for t in 0..trials {
        let Ok(rs) = maces::experiment::run_trial(1, &v, t) else {
            unreachable!("the embedded bench config runs in memory");
        };
        share += rs[0].sharing_wall_s;
        wall += rs[0].wall_s;
    }
    share / wall
}

/// One 64-agent Focused ES trial of the bench config (CartPole-v0, `episodes` episodes per
/// agent) in a pool of `threads` threads, or (`share` false) the same 64 agents learning
/// without sharing: (µs of wall time per agent env step, share of the wall time spent
/// sharing, wall seconds).
pub fn bench_agents64(threads: usize, episodes: usize, share: bool) -> (f64, f64, f64) {
    let mut v = focused_variant();
    if !share {
        v.sharing.method = maces::sharing::ShareMethod::None;
    }
    v.agents = 64;
    v.goal.max_episodes = episodes;
    v.goal.window = v.goal.window.min(episodes);
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(threads).build() else {
        unreachable!("a thread pool of 1 or 2 threads can be built");
    };
    let Ok(rs) = pool.install(|| maces::experiment::run_trial(1, &v, 0)) else {
        unreachable!("the embedded bench config runs in memory");
    };
    let steps: u64 = rs.iter().map(|r| r.steps).sum();
    let wall = rs[0].wall_s;
    (wall * 1e6 / steps as f64, rs[0].sharing_wall_s / wall, wall)
}

/// Agent steps per second of tabular Q-learning on slippery FrozenLake 8×8 with its
/// 200-step limit, one thread, learning every step (median of blocks after a warm-up).
pub fn bench_tabular(steps: u64, blocks: usize) -> f64 {
    use maces::agent::{Importance, StepSize, TabularAgent, TabularConfig, TdRule};
    use maces::env::{FROZEN_LAKE_8X8, ToyText};
    let Ok(lake) = ToyText::frozen_lake(&FROZEN_LAKE_8X8, true, 1) else {
        unreachable!("the 8×8 map is valid");
    };
    let mut env = TimeLimit::new(lake, 200);
    let cfg = TabularConfig {
        rule: TdRule::QLearning,
        alpha: 0.1,
        step_size: StepSize::Constant,
        gamma: 0.99,
        eps_start: 1.0,
        eps_final: 0.05,
        eps_decay_frames: 100_000,
        initial_q: 0.0,
        timeout_is_terminal: false,
        n: 1,
        first_visit: false,
        importance: Importance::None,
        buffer_size: 0,
    };
    let Ok(mut agent) = TabularAgent::new(cfg, &env.observation_space(), &env.action_space(), 2)
    else {
        unreachable!("FrozenLake is discrete");
    };
    let mut obs = [0.0f32];
    obs.copy_from_slice(env.reset(Some(1)));
    let mut run = |n: u64| {
        for _ in 0..n {
            let s = env.step(agent.act(&obs));
            agent.observe(&obs, &s);
            let done = s.done();
            obs.copy_from_slice(s.obs);
            if black_box(done) {
                agent.end_episode();
                obs.copy_from_slice(env.reset(None));
            }
        }
    };
    run(steps / 10);
    let mut rates = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        run(steps);
        rates.push(steps as f64 / t.elapsed().as_secs_f64());
    }
    quantile(&rates, 0.5)
}

/// Find the Goal frames rendered per second, one thread (median of blocks).
pub fn bench_render(frames: usize, blocks: usize) -> f64 {
    use maces::env::{Env, FindTheGoal, FindTheGoalConfig};
    let mut env = FindTheGoal::new(1, FindTheGoalConfig::default());
    env.reset(Some(1));
    let mut rng = maces::rng::Rng::new(2);
    let mut rates = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..frames {
            if env.step(Action::Discrete(rng.below(4) as usize)).done() {
                env.reset(None);
            }
        }
        rates.push(frames as f64 / t.elapsed().as_secs_f64());
    }
    quantile(&rates, 0.5)
}

/// Milliseconds of one Double-DQN update of a CNN on (4, 84, 84) inputs at `batch`, one
/// thread: (median over `reps`). `nature` picks the Nature network, else the small one.
pub fn bench_cnn_update(nature: bool, batch: usize, reps: usize) -> f64 {
    use maces::agent::{BatchView, QLearner};
    use maces::nn::{Cnn, padded};
    let net = if nature {
        Cnn::nature((4, 84, 84), 4)
    } else {
        Cnn::small((4, 84, 84), 4)
    };
    let net = match net {
        Ok(n) => n,
        Err(e) => unreachable!("fixed bench network shapes are valid: {e}"),
    };
    let mut rng = maces::rng::Rng::new(3);
    let online: Vec<f32> = net.init(&mut rng);
    let mut learner = QLearner::new(net.clone(), online.clone(), online, 2e-4, 0.97, true, None);
    let d = net.input_dim();
    let s: Vec<f32> = (0..batch * d)
        .map(|_| (rng.below(256) as f32) / 255.0)
        .collect();
    let s2: Vec<f32> = (0..batch * d)
        .map(|_| (rng.below(256) as f32) / 255.0)
        .collect();
    let a: Vec<usize> = (0..batch).map(|_| rng.below(4) as usize).collect();
    let r = vec![-0.01f32; batch];
    let term = vec![0.0f32; batch];
    let view = BatchView {
        n: batch,
        stride: padded(batch),
        s: &s,
        a: &a,
        r: &r,
        terminal: &term,
        s2: &s2,
        w: None,
    };
    let mut ms = Vec::new();
    learner.update(&view); // warm-up: workspace allocation
    for _ in 0..reps {
        let t = Instant::now();
        black_box(learner.update(&view));
        learner.soft_update(0.005);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    quantile(&ms, 0.5)
}

/// The Python that runs the peers: `$MACES_PEER_PYTHON`, or this repository's
/// `.venv-peers/bin/python` (found from any working folder).
fn peer_python() -> Result<PathBuf, String> {
    let python = std::env::var_os("MACES_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv-peers/bin/python")
        });
    if python.exists() {
        Ok(python)
    } else {
        Err(format!(
            "{} not found (set MACES_PEER_PYTHON to a Python with torch and gymnasium)",
            python.display()
        ))
    }
}

/// Runs a peer script on one thread and returns the number `key` of the JSON line it prints last.
fn run_peer(script: &std::path::Path, args: &[&str], key: &str) -> Result<f64, String> {
    if !script.exists() {
        return Err(format!("{} not found", script.display()));
    }
    let python = peer_python()?;
    let out = std::process::Command::new(&python)
        .arg(script)
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "peer failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| format!("peer printed no JSON: {text}"))?;
    v[key]
        .as_f64()
        .ok_or_else(|| format!("peer JSON has no {key}"))
}

/// Runs `scripts/peer_cnn_update.py` (PyTorch CPU, one thread) on the Nature (`nature`) or
/// the small network at batch 128, if possible.
pub fn bench_peer_cnn(nature: bool) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_cnn_update.py");
    let net = if nature { "nature" } else { "small" };
    run_peer(
        &script,
        &["--net", net, "--batch", "128", "--reps", "3"],
        "ms_per_update",
    )
}

/// maces vs PyTorch CPU on one CNN update, measured in `rounds` alternating rounds so that
/// both see the same machine load (maces's figure per round the median of `reps` updates):
/// the medians of (maces ms, peer ms) and each round's ratio.
pub fn compare_cnn_update(
    nature: bool,
    rounds: usize,
    reps: usize,
) -> (f64, Result<f64, String>, Vec<f64>) {
    alternate(
        rounds,
        || bench_cnn_update(nature, 128, reps),
        || bench_peer_cnn(nature),
    )
}

/// maces vs PyTorch CPU on the 4-64-64-2 DQN step at batch 64, in `rounds` alternating
/// rounds (maces `warmup` + `blocks` × `block` steps, the peer `peer_steps`): the medians of
/// (maces µs, peer µs) and each round's speed-up (PyTorch µs / maces µs).
pub fn compare_dqn_wide(
    rounds: usize,
    (warmup, block, blocks): (u64, u64, usize),
    peer_steps: u64,
) -> (f64, Result<f64, String>, Vec<f64>) {
    let (ours, peer, ratios) = alternate(
        rounds,
        || bench_dqn_wide(warmup, block, blocks),
        || bench_peer_wide(peer_steps),
    );
    (ours, peer, ratios.iter().map(|r| 1.0 / r).collect())
}

/// `rounds` rounds of `ours` then `theirs` (the peer left out after its first failure): the
/// median of ours, the median of theirs or its error, and each round's ours / theirs.
fn alternate(
    rounds: usize,
    mut ours: impl FnMut() -> f64,
    mut theirs: impl FnMut() -> Result<f64, String>,
) -> (f64, Result<f64, String>, Vec<f64>) {
    let (mut mine, mut peer, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut failure = None;
    for _ in 0..rounds.max(1) {
        let m = ours();
        mine.push(m);
        if failure.is_none() {
            match theirs() {
                Ok(p) => {
                    peer.push(p);
                    ratios.push(m / p);
                }
                Err(e) => failure = Some(e),
            }
        }
    }
    let peer = match failure {
        Some(e) => Err(e),
        None => Ok(quantile(&peer, 0.5)),
    };
    (quantile(&mine, 0.5), peer, ratios)
}

/// Runs the PyTorch peer's speed mode for `steps` steps, if a Python with torch is found
/// (`scripts/peer_dqn_cartpole.py` of this repository, or `$MACES_ANCHORS/dqn_cartpole.py`).
pub fn bench_peer(steps: u64) -> Result<f64, String> {
    let script = match std::env::var_os("MACES_ANCHORS") {
        Some(dir) => PathBuf::from(dir).join("dqn_cartpole.py"),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_dqn_cartpole.py"),
    };
    run_peer(
        &script,
        &["speed", "--steps", &steps.to_string()],
        "us_per_step",
    )
}

/// The PyTorch peer's µs per step with the 4-64-64-2 network at batch 64.
pub fn bench_peer_wide(steps: u64) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_dqn_cartpole.py");
    let steps = steps.to_string();
    run_peer(
        &script,
        &[
            "speed", "--steps", &steps, "--hidden", "64,64", "--batch", "64",
        ],
        "us_per_step",
    )
}

/// Runs `scripts/peer_tabular_qlearning.py` (Python + Gymnasium Q-learning on FrozenLake
/// 8×8), if a Python with gymnasium is found: its agent steps per second.
pub fn bench_peer_tabular(steps: u64) -> Result<f64, String> {
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_tabular_qlearning.py");
    run_peer(&script, &["--steps", &steps.to_string()], "steps_per_s")
}

/// Runs every benchmark; `quick` shortens them (for smoke tests), `peer` runs PyTorch too.
pub fn run(quick: bool, peer: bool) -> BenchReport {
    let (cp_steps, cp_blocks, warm, block, blocks, peer_steps) = if quick {
        (200_000, 3, 500, 500, 3, 2000)
    } else {
        (10_000_000, 7, 5_000, 2_000, 25, 20_000)
    };
    let cartpole_steps_per_s = bench_cartpole(cp_steps, cp_blocks);
    let (ddpg_block, ddpg_blocks, sb3_steps) = if quick { (20, 3, 200) } else { (200, 5, 1000) };
    let ddpg_us_per_step = bench_ddpg(false, ddpg_block, ddpg_blocks);
    let ddpg_small_us_per_step = bench_ddpg(true, 5 * ddpg_block, ddpg_blocks);
    let sb3 = |small| {
        peer.then(|| bench_peer_sb3_ddpg(sb3_steps, small).ok())
            .flatten()
    };
    let (peer_sb3_ddpg_us_per_step, peer_sb3_ddpg_small_us_per_step) = (sb3(false), sb3(true));
    let wide_rounds = if quick { 1 } else { 3 };
    let (dqn_wide_us_per_step, peer_pytorch_wide_us_per_step, wide_speedup_vs_pytorch) = if peer {
        let (ours, theirs, speedups) =
            compare_dqn_wide(wide_rounds, (warm, block, blocks), peer_steps / 4);
        let speedup = theirs.is_ok().then(|| quantile(&speedups, 0.5));
        (ours, theirs.ok(), speedup)
    } else {
        (bench_dqn_wide(warm, block, blocks), None, None)
    };
    let episodes64 = if quick { 5 } else { 100 };
    let (agents64_us_per_agent_step, agents64_sharing_share, wall1) =
        bench_agents64(1, episodes64, true);
    let (_, _, wall2) = bench_agents64(2, episodes64, true);
    let (agents64_unshared_us_per_agent_step, _, _) = bench_agents64(1, episodes64, false);
    let dqn_us_per_step = bench_dqn(false, warm, block, blocks);
    let dqn_per_us_per_step = bench_dqn(true, warm, block, blocks);
    let rounds = focused_rounds(&focused_variant(), 30, false);
    let focused_round_us = quantile(&rounds[..20], 0.5);
    let (focused_round_flowing_us, focused_round_steady_us) =
        (quantile(&rounds[..5], 0.5), quantile(&rounds[15..], 0.5));
    let focused_round_cold_us = bench_focused_round(20, true);
    let sharing_share_of_trial = bench_sharing_share(if quick { 2 } else { 8 });
    let redis = super::bench_redis::bench_redis(20, if quick { 1 } else { 8 });
    let render_fps = bench_render(if quick { 5_000 } else { 50_000 }, 5);
    let tabular_steps_per_s = bench_tabular(if quick { 200_000 } else { 5_000_000 }, 5);
    let peer_tabular_steps_per_s = peer
        .then(|| bench_peer_tabular(if quick { 20_000 } else { 200_000 }).ok())
        .flatten();
    let cnn_reps = if quick { 1 } else { 3 };
    let (cnn_nature_ms, peer_cnn_nature_ms, cnn_nature_ratio_vs_pytorch) = if peer {
        let (ours, theirs, ratios) = compare_cnn_update(true, if quick { 1 } else { 3 }, cnn_reps);
        let ratio = theirs.is_ok().then(|| quantile(&ratios, 0.5));
        (ours, theirs.ok(), ratio)
    } else {
        (bench_cnn_update(true, 128, cnn_reps), None, None)
    };
    use super::peak::{nature_update_flops, share_of_peak, wide_dqn_step_flops};
    let peak_gflops = super::peak::peak_gflops(20);
    let cnn_nature_share_of_peak =
        share_of_peak(nature_update_flops(), cnn_nature_ms * 1e3, peak_gflops);
    let dqn_wide_share_of_peak =
        share_of_peak(wide_dqn_step_flops(), dqn_wide_us_per_step, peak_gflops);
    let buffer_bytes_uniform = Replay::new(20_000, 4, None).memory_bytes();
    let buffer_bytes_prioritized =
        Replay::new(20_000, 4, DqnConfig::thesis_cartpole(true).per).memory_bytes();
    let (peer_pytorch_us_per_step, peer_note) = if peer {
        match bench_peer(peer_steps) {
            Ok(us) => (Some(us), None),
            Err(e) => (None, Some(e)),
        }
    } else {
        (None, Some("not run (--no-peer)".to_string()))
    };
    BenchReport {
        cartpole_steps_per_s,
        dqn_us_per_step,
        dqn_per_us_per_step,
        buffer_bytes_uniform,
        buffer_bytes_prioritized,
        focused_round_us,
        focused_round_cold_us,
        focused_round_flowing_us,
        focused_round_steady_us,
        render_fps,
        tabular_steps_per_s,
        peer_tabular_steps_per_s,
        cnn_nature_ms,
        peer_cnn_nature_ms,
        cnn_nature_ratio_vs_pytorch,
        peak_gflops,
        cnn_nature_share_of_peak,
        dqn_wide_share_of_peak,
        sharing_share_of_trial,
        speedup_vs_pytorch: peer_pytorch_us_per_step.map(|p| p / dqn_us_per_step),
        peer_pytorch_us_per_step,
        peer_note,
        ddpg_us_per_step,
        ddpg_small_us_per_step,
        peer_sb3_ddpg_us_per_step,
        peer_sb3_ddpg_small_us_per_step,
        wide_speedup_vs_pytorch,
        dqn_wide_us_per_step,
        peer_pytorch_wide_us_per_step,
        agents64_us_per_agent_step,
        agents64_sharing_share,
        agents64_two_thread_speedup: wall1 / wall2,
        agents64_unshared_us_per_agent_step,
        redis_round_us: redis.as_ref().ok().map(|r| r.round_us),
        redis_wire_ratio: redis
            .as_ref()
            .ok()
            .map(|r| r.wire_bytes_per_round / r.payload_bytes_per_round),
        redis_trial_wall_ratio: redis
            .as_ref()
            .ok()
            .map(|r| r.trial_wall_s / r.inprocess_trial_wall_s),
        redis_note: redis.as_ref().err().cloned(),
        redis: redis.ok(),
    }
}

impl BenchReport {
    /// The report as a table for the terminal.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let mut row = |name: &str, value: String, goal: &str| {
            s.push_str(&format!("{name:<44} {value:>16}   {goal}\n"));
        };
        row(
            "CartPole env steps/s (1 thread)",
            format!("{:.1} M", self.cartpole_steps_per_s / 1e6),
            "goal ≥ 20 M",
        );
        row(
            "DQN µs per env step with learning",
            format!("{:.2}", self.dqn_us_per_step),
            "goal ≤ 10",
        );
        row(
            "DQN + PER µs per env step with learning",
            format!("{:.2}", self.dqn_per_us_per_step),
            "goal ≤ 15",
        );
        row(
            "DQN 4-64-64-2, batch 64, µs per env step",
            format!("{:.1}", self.dqn_wide_us_per_step),
            &super::peak::describe(self.dqn_wide_share_of_peak, self.peak_gflops),
        );
        row(
            "20000-transition buffer, uniform",
            format!("{:.2} MB", self.buffer_bytes_uniform as f64 / 1e6),
            "goal ≤ 2 MB",
        );
        row(
            "20000-transition buffer, prioritized",
            format!("{:.2} MB", self.buffer_bytes_prioritized as f64 / 1e6),
            "",
        );
        row(
            "Focused ES round, 2 full buffers, κ=128, µs",
            format!("{:.1}", self.focused_round_us),
            "goal ≤ 100",
        );
        row(
            "  same, requester's buffer empty, µs",
            format!("{:.1}", self.focused_round_cold_us),
            "",
        );
        row(
            "  rounds 1–5 (experiences flowing), µs",
            format!("{:.1}", self.focused_round_flowing_us),
            "",
        );
        row(
            "  rounds 16–30 (steady state), µs",
            format!("{:.1}", self.focused_round_steady_us),
            "",
        );
        row(
            "share of a Focused ES trial spent sharing",
            format!("{:.1} %", 100.0 * self.sharing_share_of_trial),
            "goal ≤ 5 %",
        );
        row(
            "Find the Goal frames rendered per second",
            format!("{:.0}", self.render_fps),
            "goal ≥ 20000",
        );
        row(
            "tabular Q-learning steps/s, FrozenLake 8×8",
            format!("{:.1} M", self.tabular_steps_per_s / 1e6),
            "goal ≥ 20 M",
        );
        s.push_str(&self.peer_rows());
        s.push_str(&self.ddpg_rows());
        s.push_str(&format!(
            "{:<44} {:>16.1}   sharing {:.0} %, 2 threads {:.2}×, unshared {:.1}\n",
            "64-agent Focused ES µs per agent step",
            self.agents64_us_per_agent_step,
            100.0 * self.agents64_sharing_share,
            self.agents64_two_thread_speedup,
            self.agents64_unshared_us_per_agent_step
        ));
        s.push_str(&self.redis_rows());
        s
    }

    /// The Redis board's round, bytes and trial figures.
    fn redis_rows(&self) -> String {
        match (&self.redis, &self.redis_note) {
            (None, note) => {
                let e = note.as_deref().unwrap_or("not measured");
                format!(
                    "{:<44} {:>16}   {e}\n",
                    "Focused ES round over Redis", "not run"
                )
            }
            (Some(r), _) => format!(
                "{:<44} {:>16.0}   goal ≤ 2000; in process {:.0}\n\
                 {:<44} {:>16.3}   goal ≤ 1.2 ({:.0} of {:.0} B per round)\n\
                 {:<44} {:>16.2}   goal ≤ 1.5; identical results: {}\n",
                "Focused ES round over loopback Redis, µs",
                r.round_us,
                r.inprocess_round_us,
                "  bytes on the wire / in-process payload",
                r.wire_bytes_per_round / r.payload_bytes_per_round,
                r.wire_bytes_per_round,
                r.payload_bytes_per_round,
                "2-agent trial wall, Redis / in process",
                r.trial_wall_s / r.inprocess_trial_wall_s,
                r.identical
            ),
        }
    }

    /// DDPG on Pendulum, with Stable-Baselines3 beside it when it ran.
    fn ddpg_rows(&self) -> String {
        let mut s = String::new();
        let pairs = [
            (
                "DDPG µs/step, Pendulum, 400-300 batch 256",
                self.ddpg_us_per_step,
                self.peer_sb3_ddpg_us_per_step,
            ),
            (
                "DDPG µs/step, Pendulum, 64-64 batch 64",
                self.ddpg_small_us_per_step,
                self.peer_sb3_ddpg_small_us_per_step,
            ),
        ];
        for (name, ours, peer) in pairs {
            s.push_str(&format!("{name:<44} {ours:>16.1}   \n"));
            if let Some(p) = peer {
                s.push_str(&format!(
                    "{:<44} {p:>16.1}   ratio {:.1}×\n",
                    "  Stable-Baselines3 DDPG, same settings",
                    p / ours
                ));
            }
        }
        s
    }

    /// The rows of the tabular and CNN peers and the PyTorch reference.
    fn peer_rows(&self) -> String {
        let mut s = String::new();
        let mut row = |name: &str, value: String, goal: &str| {
            s.push_str(&format!("{name:<44} {value:>16}   {goal}\n"));
        };
        if let Some(p) = self.peer_tabular_steps_per_s {
            row(
                "  Python + Gymnasium, same loop, steps/s",
                format!("{:.0}", p),
                &format!("ratio {:.0}×", self.tabular_steps_per_s / p),
            );
        }
        row(
            "Nature CNN DDQN update, batch 128, ms",
            format!("{:.1}", self.cnn_nature_ms),
            &format!(
                "goal ≤ PyTorch; {}",
                super::peak::describe(self.cnn_nature_share_of_peak, self.peak_gflops)
            ),
        );
        if let Some(p) = self.peer_cnn_nature_ms {
            row(
                "  PyTorch CPU, same network, 1 thread, ms",
                format!("{p:.1}"),
                &match self.cnn_nature_ratio_vs_pytorch {
                    Some(r) => format!("median round ratio {r:.2} (goal ≤ 0.7)"),
                    None => format!("ratio {:.2}", self.cnn_nature_ms / p),
                },
            );
        }
        match (self.peer_pytorch_us_per_step, &self.peer_note) {
            (Some(p), _) => {
                row(
                    "PyTorch reference µs per env step",
                    format!("{p:.1}"),
                    "same run",
                );
                row(
                    "speed-up over PyTorch",
                    format!("{:.0}×", p / self.dqn_us_per_step),
                    "",
                );
            }
            (None, Some(n)) => s.push_str(&format!("PyTorch reference: {n}\n")),
            (None, None) => {}
        }
        s
    }
}

#[cfg(test)]
mod alternate_tests {
    use super::alternate;

    #[test]
    fn alternating_rounds_pair_each_figure_with_its_peer() {
        let mut ours = [3.0, 1.0, 2.0].into_iter();
        let mut theirs = [30.0, 20.0, 4.0].into_iter();
        let (m, p, r) = alternate(
            3,
            || ours.next().unwrap_or(0.0),
            || Ok(theirs.next().unwrap_or(0.0)),
        );
        assert_eq!((m, p), (2.0, Ok(20.0)));
        assert_eq!(r, vec![0.1, 0.05, 0.5]);
    }

    #[test]
    fn a_failing_peer_is_asked_once_and_reported() {
        let mut asked = 0;
        let (m, p, r) = alternate(
            3,
            || 5.0,
            || {
                asked += 1;
                Err("no torch".to_string())
            },
        );
        assert_eq!(
            (m, p, r.len(), asked),
            (5.0, Err("no torch".to_string()), 0, 1)
        );
    }
}
