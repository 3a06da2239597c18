//! `maces bench` of the Redis work queue: the queue's cost per trial (trials of a few
//! hundred µs through one worker, against the same trials run here) and the throughput of
//! three `maces worker` processes against one local run on all cores.
//!
//! Invariant: both sides run the same config; the server is started by the bench (a free
//! loopback port, no persistence) and the results are compared line for line.

use super::redis::LocalRedis;
use maces::experiment::{Experiment, Runner, TrialResult};
use maces::queue::RedisQueue;
use maces::sharing::redis_board::{RedisOptions, redis_target};
use serde::Serialize;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

/// The queue's figures.
#[derive(Debug, Clone, Serialize)]
pub struct QueueFigures {
    /// Trials of the overhead run.
    pub tiny_trials: usize,
    /// Milliseconds per trial added by the queue (one worker, loopback), over a local run
    /// on one thread.
    pub overhead_ms_per_trial: f64,
    /// Trials of the throughput run.
    pub trials: usize,
    /// Wall seconds of the throughput config through three single-thread workers.
    pub three_workers_wall_s: f64,
    /// Wall seconds of the same config run here on all cores.
    pub local_wall_s: f64,
    /// Cores of the local run.
    pub local_threads: usize,
    /// Whether both throughput runs gave the same results, line for line.
    pub identical: bool,
}

/// A CartPole DQN config of `trials` × 2 variants, `episodes` episodes each.
fn config(name: &str, trials: usize, episodes: usize) -> Result<Experiment, String> {
    let window = episodes.min(5);
    Experiment::parse(&format!(
        r#"
name = "{name}"
seed = 11
trials = {trials}
goal = {{ window = {window}, bound = 195.0, max_episodes = {episodes} }}
env.id = "CartPole-v0"
agent = {{ hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 32, buffer_size = 5000,
          eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 2000 }}
[[variants]]
name = "focused2"
agents = 2
sharing.method = "focused"
[[variants]]
name = "dqn"
"#
    ))
    .map_err(|e| e.to_string())
}

/// `n` `maces worker` processes on `url`, one thread each, that stop when idle.
fn workers(url: &str, n: usize) -> Result<Vec<Child>, String> {
    let exe = std::env::current_exe().map_err(|e| format!("no maces executable: {e}"))?;
    // A binary rebuilt while the bench runs reads as "… (deleted)": start the new one.
    let exe = match exe.to_str().and_then(|s| s.strip_suffix(" (deleted)")) {
        Some(s) => std::path::PathBuf::from(s),
        None => exe,
    };
    (0..n)
        .map(|i| {
            Command::new(&exe)
                .args(["worker", "--threads", "1", "--max-idle", "2"])
                .arg(format!("--name=bench-{i}"))
                .env("MACES_REDIS_URL", url)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|e| format!("cannot start a worker: {e}"))
        })
        .collect()
}

/// Runs `exp` through the queue at `url`; wall seconds and the results.
fn through_queue(url: &str, exp: &Experiment) -> Result<(f64, Vec<TrialResult>), String> {
    let target = redis_target(url, false).map_err(|e| e.to_string())?;
    let queue =
        RedisQueue::new(target, exp, &RedisOptions::default()).map_err(|e| e.to_string())?;
    let t = Instant::now();
    let r = Runner::new(exp)
        .queue(Box::new(queue))
        .run()
        .map_err(|e| e.to_string())?;
    Ok((t.elapsed().as_secs_f64(), r))
}

fn local(exp: &Experiment, threads: usize) -> Result<(f64, Vec<TrialResult>), String> {
    let t = Instant::now();
    let r = Runner::new(exp)
        .threads(threads)
        .run()
        .map_err(|e| e.to_string())?;
    Ok((t.elapsed().as_secs_f64(), r))
}

fn stop(mut ws: Vec<Child>) {
    for w in &mut ws {
        let _ = w.kill();
        let _ = w.wait();
    }
}

/// Runs the queue figures: `tiny` trials of one episode, and `trials` × 2 trials of 150.
pub fn bench_queue(tiny: usize, trials: usize) -> Result<QueueFigures, String> {
    let server = LocalRedis::start()?;
    let url = server.url();
    let small = config("bench-queue-tiny", tiny / 2, 1)?;
    let one = workers(&url, 1)?;
    let queued = through_queue(&url, &small);
    stop(one);
    let (q_wall, _) = queued?;
    let (l_wall, _) = local(&small, 1)?;
    let exp = config("bench-queue", trials / 2, 150)?;
    let three = workers(&url, 3)?;
    let queued = through_queue(&url, &exp);
    stop(three);
    let (q3_wall, q3) = queued?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (l2_wall, l2) = local(&exp, cores)?;
    let strip = |rs: &[TrialResult]| -> Vec<TrialResult> {
        rs.iter().map(TrialResult::without_timing).collect()
    };
    Ok(QueueFigures {
        tiny_trials: small.total_trials(),
        overhead_ms_per_trial: 1e3 * (q_wall - l_wall) / small.total_trials() as f64,
        trials: exp.total_trials(),
        three_workers_wall_s: q3_wall,
        local_wall_s: l2_wall,
        local_threads: cores,
        identical: strip(&q3) == strip(&l2),
    })
}

/// The work queue's overhead and throughput rows.
pub(crate) fn queue_rows(q: Option<&QueueFigures>, note: Option<&str>) -> String {
    let Some(q) = q else {
        return format!(
            "{:<44} {:>16}   {}\n",
            "Work queue over Redis",
            "not run",
            note.unwrap_or("not measured")
        );
    };
    let ratio = q.three_workers_wall_s / q.local_wall_s;
    format!(
        "{:<44} {:>16.2}   {} ({} trials, one worker)\n\
         {:<44} {:>16.3}   {} ({:.2} s vs {:.2} s on {} thread(s), {} trials); identical: {}\n",
        "Work queue: overhead per trial, ms",
        q.overhead_ms_per_trial,
        super::at_most(q.overhead_ms_per_trial, 5.0, "goal ≤ 5"),
        q.tiny_trials,
        "  3 workers' wall / one local run's",
        ratio,
        super::at_most(ratio, 1.1, "goal ≤ 1.10"),
        q.three_workers_wall_s,
        q.local_wall_s,
        q.local_threads,
        q.trials,
        q.identical
    )
}
