//! `maces bench` over a real Redis server: one Focused ES round between two agents on
//! loopback (latency, bytes on the wire against the in-process payload) and whole
//! two-agent CartPole trials (wall time against the same trials in process).
//!
//! Invariant: the server is started by the bench (a free loopback port, no persistence)
//! and stopped when it ends; both sides use the same agents, seeds and rounds.

use super::sharing::{bench_focused_round, focused_experiment, focused_peer};
use maces::experiment::{Runner, TrialResult, connect_agent_board, run_trial};
use maces::sharing::redis_board::{RedisOptions, redis_target};
use maces::sharing::{Board, answer_requests, post_request, receive_inbox};
use maces::stats::quantile;
use serde::Serialize;
use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The Redis figures.
#[derive(Debug, Clone, Serialize)]
pub struct RedisFigures {
    /// Median µs of a two-agent Focused ES round over loopback Redis.
    pub round_us: f64,
    /// The same rounds on the in-process board.
    pub inprocess_round_us: f64,
    /// Bytes both agents wrote to Redis per round (requests, batches, empty answers).
    pub wire_bytes_per_round: f64,
    /// The in-process payload of the same rounds (batches only).
    pub payload_bytes_per_round: f64,
    /// Wall seconds of the two-agent trials over Redis (agents as threads, one board each).
    pub trial_wall_s: f64,
    /// Wall seconds of the same trials in process.
    pub inprocess_trial_wall_s: f64,
    /// Whether the trials over Redis gave the in-process results bit for bit.
    pub identical: bool,
}

/// A redis-server for the bench, killed when dropped.
pub(super) struct LocalRedis {
    child: Child,
    port: u16,
    dir: std::path::PathBuf,
}

impl LocalRedis {
    pub(super) fn start() -> Result<Self, String> {
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map_err(|e| format!("no free port: {e}"))?
            .port();
        let dir = std::env::temp_dir().join(format!("maces-bench-redis-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let child = Command::new("redis-server")
            .args(["--bind", "127.0.0.1", "--save", "", "--appendonly", "no"])
            .arg("--port")
            .arg(port.to_string())
            .arg("--dir")
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| {
                format!("redis-server not started ({e}); scripts/ensure-redis.sh installs it")
            })?;
        let r = LocalRedis { child, port, dir };
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
                return Ok(r);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err("redis-server did not come up".into())
    }

    pub(super) fn url(&self) -> String {
        format!("redis://127.0.0.1:{}/", self.port)
    }
}

impl Drop for LocalRedis {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn text<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Agent `i` of trial `trial` of the bench variant on the board at `url`.
fn agent_board(
    url: &str,
    exp: &maces::experiment::Experiment,
    run_id: &str,
    trial: usize,
    i: usize,
) -> Result<maces::sharing::RedisBoard, String> {
    let target = redis_target(url, false).map_err(text)?;
    connect_agent_board(
        target,
        exp,
        run_id,
        &exp.variants[0].name,
        trial,
        i,
        RedisOptions::default(),
    )
    .map_err(text)
}

/// Runs `agent(i)` for agents 0 and 1 on two threads; their results in agent order.
fn on_two_threads<T: Send>(
    agent: impl Fn(usize) -> Result<T, String> + Sync,
) -> Result<Vec<T>, String> {
    std::thread::scope(|sc| {
        let agent = &agent;
        let handles: Vec<_> = (0..2).map(|i| sc.spawn(move || agent(i))).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a bench thread panicked".into()))
            })
            .collect()
    })
}

/// One agent's round times (µs), bytes written to Redis, and payload bytes sent.
type RoundFigures = (Vec<f64>, u64, u64);

/// `rounds` Focused ES rounds between two agents with full buffers, each agent a thread
/// with its own connection: agent 0's round times (µs), wire bytes and payload bytes of both.
fn rounds_over_redis(url: &str, rounds: usize) -> Result<RoundFigures, String> {
    let exp = focused_experiment();
    let v = &exp.variants[0];
    let run_id = format!("bench-rounds-{}", std::process::id());
    let per_agent = on_two_threads(|i| -> Result<RoundFigures, String> {
        let (mut peer, mut agent) = focused_peer(v, i, true);
        let mut board = agent_board(url, &exp, &run_id, 0, i)?;
        board.expect_rows(4, None, 2);
        let sh = &v.sharing;
        let mut us = Vec::with_capacity(rounds);
        for r in 0..rounds as u64 {
            let t = Instant::now();
            post_request(sh, &peer, &agent, r, &mut board).map_err(text)?;
            let reqs = board.requests(r, 2).map_err(text)?;
            answer_requests(sh, &mut peer, &mut agent, &reqs, r, &mut board).map_err(text)?;
            receive_inbox(sh, &mut peer, &mut agent, r, 2, &mut board).map_err(text)?;
            board.end_round(r).map_err(text)?;
            us.push(t.elapsed().as_secs_f64() * 1e6);
        }
        Ok((us, board.stats().bytes_written, peer.bytes_sent))
    })?;
    let mut us0 = Vec::new();
    let (mut wire, mut payload) = (0, 0);
    for (i, (us, w, p)) in per_agent.into_iter().enumerate() {
        if i == 0 {
            us0 = us;
        }
        wire += w;
        payload += p;
    }
    Ok((us0, wire, payload))
}

/// Trial `t` of the bench variant with both agents as threads over Redis.
fn trial_over_redis(url: &str, t: usize) -> Result<Vec<TrialResult>, String> {
    let exp = focused_experiment();
    let v = &exp.variants[0];
    let run_id = format!("bench-trials-{}", std::process::id());
    on_two_threads(|i| {
        let mut board = agent_board(url, &exp, &run_id, t, i)?;
        Runner::new(&exp)
            .run_agent(&v.name, t, i, &mut board)
            .map_err(|e| format!("{e:?}"))
    })
}

/// Runs the Redis figures: `rounds` rounds and `trials` whole trials.
pub fn bench_redis(rounds: usize, trials: usize) -> Result<RedisFigures, String> {
    let server = LocalRedis::start()?;
    let url = server.url();
    let (us, wire, payload) = rounds_over_redis(&url, rounds)?;
    let inprocess_round_us = bench_focused_round(rounds, false);
    let exp = focused_experiment();
    let v = &exp.variants[0];
    // Alternating, so both sides see the same machine load.
    let (mut inproc, mut redis) = (Vec::new(), Vec::new());
    for t in 0..trials {
        inproc.extend(run_trial(exp.seed, v, t).map_err(|e| format!("{e:?}"))?);
        redis.extend(trial_over_redis(&url, t)?);
    }
    // Agent 0's wall time stands for its trial (both agents end on the same round).
    let wall = |rs: &[TrialResult]| rs.iter().filter(|r| r.agent == 0).map(|r| r.wall_s).sum();
    let strip = |rs: &[TrialResult]| -> Vec<TrialResult> {
        let mut v: Vec<TrialResult> = rs.iter().map(TrialResult::without_timing).collect();
        v.sort_by_key(|r| (r.trial, r.agent));
        v
    };
    Ok(RedisFigures {
        round_us: quantile(&us, 0.5),
        inprocess_round_us,
        wire_bytes_per_round: wire as f64 / rounds as f64,
        payload_bytes_per_round: payload as f64 / rounds as f64,
        trial_wall_s: wall(&redis),
        inprocess_trial_wall_s: wall(&inproc),
        identical: strip(&redis) == strip(&inproc),
    })
}
