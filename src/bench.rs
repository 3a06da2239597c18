//! `maces bench`: speed and memory figures, with the PyTorch peer's figure when available.
//!
//! Invariant: every figure is a median over repeated blocks measured in this process, and
//! the peer (if found) runs in the same invocation, so ratios compare like with like.

use crate::agent::{AgentSeeds, DqnAgent, DqnConfig, TargetUpdate};
use crate::env::{CartPole, Env, EnvId, TimeLimit};
use crate::replay::{PerConfig, PriorityRule, Replay, WeightNorm};
use crate::stats::quantile;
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
    /// The PyTorch reference's µs per step, when it could be run.
    pub peer_pytorch_us_per_step: Option<f64>,
    /// Why the peer did not run, if it did not.
    pub peer_note: Option<String>,
    /// Peer µs / our µs.
    pub speedup_vs_pytorch: Option<f64>,
}

/// The thesis DQN config for CartPole (spec §8).
pub fn thesis_dqn(per: bool) -> DqnConfig {
    DqnConfig {
        hidden: vec![16, 8],
        lr: 1e-3,
        gamma: 0.99,
        batch_size: 32,
        buffer_size: 20_000,
        eps_start: 1.0,
        eps_final: 0.0,
        eps_decay_frames: 4000,
        target_update: TargetUpdate::Soft { tau: 0.005 },
        double: true,
        grad_clip: None,
        timeout_is_terminal: false,
        per: per.then_some(PerConfig {
            alpha: 0.6,
            beta_start: 0.4,
            beta_frames: 10_000,
            eps: 1e-6,
            priority: PriorityRule::AbsTd,
            beta_cap: true,
            weight_norm: WeightNorm::GlobalMin,
        }),
    }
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
            let s = env.step((x >> 63) as usize);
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
    let seeds = AgentSeeds {
        network_init: 1,
        environment: 2,
        exploration: 3,
        replay_sampling: 4,
    };
    let mut agent = DqnAgent::new(thesis_dqn(per), EnvId::CartPoleV0.make(None, 2), seeds);
    agent.begin_episode();
    let step = |agent: &mut DqnAgent| {
        if agent.play_step().1 {
            agent.begin_episode();
        }
    };
    for _ in 0..warmup {
        step(&mut agent);
    }
    let mut us = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..block {
            step(&mut agent);
        }
        us.push(t.elapsed().as_secs_f64() * 1e6 / block as f64);
    }
    quantile(&us, 0.5)
}

/// Runs the PyTorch peer's speed mode for `steps` steps, if a Python with torch is found.
pub fn bench_peer(steps: u64) -> Result<f64, String> {
    let anchors = std::env::var_os("MACES_ANCHORS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/anchors"));
    let script = anchors.join("dqn_cartpole.py");
    if !script.exists() {
        return Err(format!(
            "{} not found (set MACES_ANCHORS)",
            script.display()
        ));
    }
    let python = std::env::var_os("MACES_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".venv-peers/bin/python"));
    if !python.exists() {
        return Err(format!(
            "{} not found (set MACES_PEER_PYTHON to a Python with torch and gymnasium)",
            python.display()
        ));
    }
    let out = std::process::Command::new(&python)
        .arg(&script)
        .args(["speed", "--steps", &steps.to_string()])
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
    v["us_per_step"]
        .as_f64()
        .ok_or_else(|| "peer JSON has no us_per_step".to_string())
}

/// Runs every benchmark; `quick` shortens them (for smoke tests), `peer` runs PyTorch too.
pub fn run(quick: bool, peer: bool) -> BenchReport {
    let (cp_steps, cp_blocks, warm, block, blocks, peer_steps) = if quick {
        (200_000, 3, 500, 500, 3, 2000)
    } else {
        (10_000_000, 7, 5_000, 2_000, 25, 20_000)
    };
    let cartpole_steps_per_s = bench_cartpole(cp_steps, cp_blocks);
    let dqn_us_per_step = bench_dqn(false, warm, block, blocks);
    let dqn_per_us_per_step = bench_dqn(true, warm, block, blocks);
    let buffer_bytes_uniform = Replay::new(20_000, 4, None).memory_bytes();
    let buffer_bytes_prioritized = Replay::new(20_000, 4, thesis_dqn(true).per).memory_bytes();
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
        speedup_vs_pytorch: peer_pytorch_us_per_step.map(|p| p / dqn_us_per_step),
        peer_pytorch_us_per_step,
        peer_note,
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
            "20000-transition buffer, uniform",
            format!("{:.2} MB", self.buffer_bytes_uniform as f64 / 1e6),
            "goal ≤ 2 MB",
        );
        row(
            "20000-transition buffer, prioritized",
            format!("{:.2} MB", self.buffer_bytes_prioritized as f64 / 1e6),
            "",
        );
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
