//! `maces bench`: speed and memory figures, with the PyTorch peer's figure when available.
//!
//! Invariant: every figure is a median over repeated blocks measured in this process, and
//! the peer (if found) runs in the same invocation, so ratios compare like with like.
//!
//! `run` (about 115 lines) and `BenchReport::table` (about 85) stay whole: each is a flat
//! list, one measurement or one printed row per figure, in the order the report shows them.

mod cnn;
mod dqn;
mod game;
pub mod part;
mod peers;
pub mod queue;
pub mod redis;
mod render;
mod save;
mod sharing;
mod tabular;

pub use cnn::*;
pub use dqn::*;
pub use game::*;
pub use peers::*;
pub use render::*;
pub use sharing::*;
pub use tabular::*;

use maces::agent::DqnConfig;
use maces::replay::Replay;
use maces::stats::quantile;
use serde::Serialize;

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
    /// Level-Based Foraging (8×8, 2 players, 2 foods) env steps per second, one thread.
    pub lbf_steps_per_s: f64,
    /// The `lbforaging` package's steps per second on the same game, when it could be run.
    pub peer_lbf_steps_per_s: Option<f64>,
    /// Multi-robot warehouse (rware-tiny-2ag-v2) env steps per second, one thread.
    #[serde(default)]
    pub rware_steps_per_s: f64,
    /// The `rware` package's steps per second on the same warehouse, when it could be run.
    #[serde(default)]
    pub peer_rware_steps_per_s: Option<f64>,
    /// Find the Goal frames rendered per second, one thread.
    pub render_fps: f64,
    /// ms per Double-DQN update of the Nature CNN at batch 128, one thread.
    pub cnn_nature_ms: f64,
    /// PyTorch CPU's ms for the same update (scripts/peer_cnn_update.py), when it could be run.
    pub peer_cnn_nature_ms: Option<f64>,
    /// Median over the alternating rounds of maces ms / PyTorch ms on that update.
    pub cnn_nature_ratio_vs_pytorch: Option<f64>,
    /// ms per the same update with `agent.precision = "bf16"` (bf16 products, f32 sums).
    #[serde(default)]
    pub cnn_nature_bf16_ms: f64,
    /// PyTorch CPU's ms for the same update under bf16 autocast, when it could be run.
    #[serde(default)]
    pub peer_cnn_nature_bf16_ms: Option<f64>,
    /// Median over the alternating rounds of maces bf16 ms / PyTorch bf16-autocast ms.
    #[serde(default)]
    pub cnn_nature_bf16_ratio_vs_pytorch_bf16: Option<f64>,
    /// Whether this CPU has AVX512-BF16 (else the bf16 update runs its software path).
    #[serde(default)]
    pub cpu_has_bf16: bool,
    /// The MLP kernels this CPU ran (`maces::nn::mlp_kernels`), to read the figures by.
    #[serde(default)]
    pub mlp_kernels: String,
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
    /// µs per env step of TD3 on Pendulum-v1 at SB3's defaults (400-300, batch 256).
    pub td3_us_per_step: f64,
    /// The same with 64-64 networks.
    pub td3_small_us_per_step: f64,
    /// Stable-Baselines3's TD3, same settings, when it could be run.
    pub peer_sb3_td3_us_per_step: Option<f64>,
    /// Stable-Baselines3's TD3 with 64-64 networks.
    pub peer_sb3_td3_small_us_per_step: Option<f64>,
    /// SB3 µs / maces µs at SB3's defaults: the median over alternating rounds.
    pub td3_speedup_vs_sb3: Option<f64>,
    /// The same with 64-64 networks.
    pub td3_small_speedup_vs_sb3: Option<f64>,
    /// µs per env step of SAC on Pendulum-v1 at SB3's defaults (256-256, batch 256).
    pub sac_us_per_step: f64,
    /// The same with 64-64 networks.
    pub sac_small_us_per_step: f64,
    /// Stable-Baselines3's SAC, same settings, when it could be run.
    pub peer_sb3_sac_us_per_step: Option<f64>,
    /// Stable-Baselines3's SAC with 64-64 networks.
    pub peer_sb3_sac_small_us_per_step: Option<f64>,
    /// SB3 µs / maces µs at SB3's defaults: the median over alternating rounds.
    pub sac_speedup_vs_sb3: Option<f64>,
    /// The same with 64-64 networks.
    pub sac_small_speedup_vs_sb3: Option<f64>,
    /// Env steps per second of PPO (SB3's defaults, 8 CartPole-v1 envs, 64-64 tanh), one thread.
    pub ppo_env_steps_per_s: f64,
    /// The same as µs per env step.
    pub ppo_us_per_step: f64,
    /// Stable-Baselines3's PPO env steps per second, same settings, when it could be run.
    pub peer_sb3_ppo_env_steps_per_s: Option<f64>,
    /// maces / SB3 env steps per second: the median over alternating rounds.
    pub ppo_speedup_vs_sb3: Option<f64>,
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
    /// µs per agent env step of the shared trial outside its sharing stages (acting and
    /// learning on buffers that sharing keeps full).
    pub agents64_learning_us_per_agent_step: f64,
    /// One thread's wall time over two threads' on the unshared trial.
    pub agents64_unshared_two_thread_speedup: f64,
    /// The same Focused ES trial at 2, 10, 32 and 64 agents, one thread: sharing's cost.
    pub sharing_scaling: Vec<ScalingRow>,
    /// The largest growth of sharing's µs per agent step per agent from one size of
    /// `sharing_scaling` to the next (≤ 1: at most linear growth).
    pub sharing_scaling_growth: Option<f64>,
    /// The largest growth of sharing's ns per experience sent from one size of
    /// `sharing_scaling` to the next (≤ 1: moving an experience costs no more in a larger
    /// team).
    pub sharing_experience_cost_growth: Option<f64>,
    /// Median µs of a two-agent Focused ES round over loopback Redis (None: no redis-server).
    pub redis_round_us: Option<f64>,
    /// Bytes on the wire per round over Redis divided by the in-process payload bytes.
    pub redis_wire_ratio: Option<f64>,
    /// Wall time of two-agent CartPole Focused ES trials over Redis / in process.
    pub redis_trial_wall_ratio: Option<f64>,
    /// Every Redis figure (None: not measured, see `redis_note`).
    pub redis: Option<redis::RedisFigures>,
    /// Why the Redis figures were not measured (no redis-server, …).
    pub redis_note: Option<String>,
    /// The Redis work queue's figures (None: not measured, see `queue_note`).
    pub queue: Option<queue::QueueFigures>,
    /// Why the queue figures were not measured.
    pub queue_note: Option<String>,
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
    let ddpg_us_per_step = bench_box(BoxAlg::Ddpg, false, ddpg_block, ddpg_blocks);
    let ddpg_small_us_per_step = bench_box(BoxAlg::Ddpg, true, 5 * ddpg_block, ddpg_blocks);
    let sb3 = |small| {
        peer.then(|| bench_peer_sb3_box("ddpg", sb3_steps, small).ok())
            .flatten()
    };
    let (peer_sb3_ddpg_us_per_step, peer_sb3_ddpg_small_us_per_step) = (sb3(false), sb3(true));
    let box_rounds = if quick { 1 } else { 3 };
    let ppo = compare_ppo(box_rounds, if quick { 1 } else { 3 }, peer);
    let td3 = compare_box(
        BoxAlg::Td3,
        box_rounds,
        (ddpg_block, ddpg_blocks),
        sb3_steps,
        peer,
    );
    let sac = compare_box(
        BoxAlg::Sac,
        box_rounds,
        (ddpg_block, ddpg_blocks),
        sb3_steps,
        peer,
    );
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
    let shared64 = bench_agents64(1, episodes64, true);
    let shared64_two = bench_agents64(2, episodes64, true);
    let unshared64 = bench_agents64(1, episodes64, false);
    let unshared64_two = bench_agents64(2, episodes64, false);
    let sharing_scaling = sharing::sharing_scaling(episodes64, &shared64);
    let dqn_us_per_step = bench_dqn(false, warm, block, blocks);
    let dqn_per_us_per_step = bench_dqn(true, warm, block, blocks);
    let rounds = focused_rounds(&focused_variant(), 30, false);
    let focused_round_us = quantile(&rounds[..20], 0.5);
    let (focused_round_flowing_us, focused_round_steady_us) =
        (quantile(&rounds[..5], 0.5), quantile(&rounds[15..], 0.5));
    let focused_round_cold_us = bench_focused_round(20, true);
    let sharing_share_of_trial = bench_sharing_share(if quick { 2 } else { 8 });
    let redis = redis::bench_redis(20, if quick { 1 } else { 8 });
    let queue = queue::bench_queue(if quick { 40 } else { 400 }, if quick { 12 } else { 60 });
    let render_fps = bench_render(if quick { 5_000 } else { 50_000 }, 5);
    let tabular_steps_per_s = bench_tabular(if quick { 200_000 } else { 5_000_000 }, 5);
    let peer_tabular_steps_per_s = peer
        .then(|| bench_peer_tabular(if quick { 20_000 } else { 200_000 }).ok())
        .flatten();
    let lbf_steps_per_s = bench_game(LBF_ID, if quick { 200_000 } else { 2_000_000 }, 5);
    let peer_lbf_steps_per_s = peer
        .then(|| bench_peer_game(LBF_ID, if quick { 5_000 } else { 50_000 }).ok())
        .flatten();
    let rware_steps_per_s = bench_game(RWARE_ID, if quick { 50_000 } else { 500_000 }, 5);
    let peer_rware_steps_per_s = peer
        .then(|| bench_peer_game(RWARE_ID, if quick { 2_000 } else { 20_000 }).ok())
        .flatten();
    let cnn_reps = if quick { 1 } else { 3 };
    // The Nature update in f32 or bf16: maces ms, the peer's ms, the median round ratio.
    let cnn_figures = |bf16: bool| {
        if peer {
            let (ours, theirs, ratios) =
                compare_cnn_update(true, bf16, if quick { 1 } else { 3 }, cnn_reps);
            let ratio = theirs.is_ok().then(|| quantile(&ratios, 0.5));
            (ours, theirs.ok(), ratio)
        } else {
            (bench_cnn_update(true, bf16, 128, cnn_reps), None, None)
        }
    };
    let (cnn_nature_ms, peer_cnn_nature_ms, cnn_nature_ratio_vs_pytorch) = cnn_figures(false);
    let (cnn_nature_bf16_ms, peer_cnn_nature_bf16_ms, cnn_nature_bf16_ratio_vs_pytorch_bf16) =
        cnn_figures(true);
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
        lbf_steps_per_s,
        peer_lbf_steps_per_s,
        rware_steps_per_s,
        peer_rware_steps_per_s,
        cnn_nature_ms,
        peer_cnn_nature_ms,
        cnn_nature_ratio_vs_pytorch,
        cnn_nature_bf16_ms,
        peer_cnn_nature_bf16_ms,
        cnn_nature_bf16_ratio_vs_pytorch_bf16,
        cpu_has_bf16: maces::nn::bf16::cpu_has_bf16(),
        mlp_kernels: maces::nn::mlp_kernels().to_string(),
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
        ppo_env_steps_per_s: ppo.ours,
        ppo_us_per_step: 1e6 / ppo.ours,
        peer_sb3_ppo_env_steps_per_s: ppo.peer,
        ppo_speedup_vs_sb3: ppo.speedup,
        td3_us_per_step: td3.ours,
        td3_small_us_per_step: td3.ours_small,
        peer_sb3_td3_us_per_step: td3.peer,
        peer_sb3_td3_small_us_per_step: td3.peer_small,
        td3_speedup_vs_sb3: td3.speedup,
        td3_small_speedup_vs_sb3: td3.speedup_small,
        sac_us_per_step: sac.ours,
        sac_small_us_per_step: sac.ours_small,
        peer_sb3_sac_us_per_step: sac.peer,
        peer_sb3_sac_small_us_per_step: sac.peer_small,
        sac_speedup_vs_sb3: sac.speedup,
        sac_small_speedup_vs_sb3: sac.speedup_small,
        wide_speedup_vs_pytorch,
        dqn_wide_us_per_step,
        peer_pytorch_wide_us_per_step,
        agents64_us_per_agent_step: shared64.us_per_agent_step,
        agents64_sharing_share: shared64.sharing_share,
        agents64_two_thread_speedup: shared64.wall_s / shared64_two.wall_s,
        agents64_unshared_us_per_agent_step: unshared64.us_per_agent_step,
        agents64_learning_us_per_agent_step: shared64.learning_us_per_agent_step(),
        agents64_unshared_two_thread_speedup: unshared64.wall_s / unshared64_two.wall_s,
        sharing_scaling_growth: scaling_growth(&sharing_scaling),
        sharing_experience_cost_growth: experience_cost_growth(&sharing_scaling),
        sharing_scaling,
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
        queue_note: queue.as_ref().err().cloned(),
        queue: queue.ok(),
    }
}

/// One continuous-action learner against Stable-Baselines3, at SB3's defaults and at 64-64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxComparison {
    /// maces µs per step at SB3's defaults (median of the rounds).
    pub ours: f64,
    /// maces µs per step at 64-64.
    pub ours_small: f64,
    /// SB3 µs per step at its defaults, when it ran.
    pub peer: Option<f64>,
    /// SB3 µs per step at 64-64, when it ran.
    pub peer_small: Option<f64>,
    /// Median over the rounds of SB3 µs / maces µs.
    pub speedup: Option<f64>,
    /// The same at 64-64.
    pub speedup_small: Option<f64>,
}

/// `alg` against Stable-Baselines3 (when `peer`) in `rounds` alternating rounds of maces
/// (`blocks` × `block` steps) and SB3 (`sb3_steps`), at SB3's defaults and at 64-64.
pub fn compare_box(
    alg: BoxAlg,
    rounds: usize,
    (block, blocks): (u64, usize),
    sb3_steps: u64,
    peer: bool,
) -> BoxComparison {
    let side = |small: bool| {
        let ours = || bench_box(alg, small, if small { 5 * block } else { block }, blocks);
        if !peer {
            return (ours(), None, None);
        }
        let (o, p, ratios) = alternate(rounds, ours, || {
            bench_peer_sb3_box(alg.name(), sb3_steps, small)
        });
        let speedup = p
            .is_ok()
            .then(|| quantile(&ratios.iter().map(|r| 1.0 / r).collect::<Vec<_>>(), 0.5));
        (o, p.ok(), speedup)
    };
    let (ours, peer_us, speedup) = side(false);
    let (ours_small, peer_small, speedup_small) = side(true);
    BoxComparison {
        ours,
        ours_small,
        peer: peer_us,
        peer_small,
        speedup,
        speedup_small,
    }
}

/// PPO against Stable-Baselines3, env steps per second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoComparison {
    /// maces env steps/s (median of the rounds).
    pub ours: f64,
    /// SB3 env steps/s, when it ran.
    pub peer: Option<f64>,
    /// Median over the rounds of maces / SB3.
    pub speedup: Option<f64>,
}

/// PPO (SB3's defaults, 8 CartPole-v1 envs) against SB3 in `rounds` alternating rounds of
/// `rollouts` timed rollouts each (SB3: one rollout after a first).
pub fn compare_ppo(rounds: usize, rollouts: u64, peer: bool) -> PpoComparison {
    if !peer {
        return PpoComparison {
            ours: bench_ppo(rollouts),
            peer: None,
            speedup: None,
        };
    }
    let (ours, p, ratios) = alternate(rounds, || bench_ppo(rollouts), || bench_peer_sb3_ppo(1));
    PpoComparison {
        ours,
        speedup: p.is_ok().then(|| quantile(&ratios, 0.5)),
        peer: p.ok(),
    }
}

/// `goal`, marked MISSED when `value` is above `bound`.
pub(crate) fn at_most(value: f64, bound: f64, goal: &str) -> String {
    if value <= bound {
        goal.to_string()
    } else {
        format!("{goal}: MISSED")
    }
}

/// `goal`, marked MISSED when `value` is below `bound`.
/// Steps per second of `run(steps)`: the median of `blocks` blocks after a warm-up of a
/// tenth of a block.
fn median_rate(mut run: impl FnMut(u64), steps: u64, blocks: usize) -> f64 {
    run(steps / 10);
    let mut rates = Vec::new();
    for _ in 0..blocks {
        let t = std::time::Instant::now();
        run(steps);
        rates.push(steps as f64 / t.elapsed().as_secs_f64());
    }
    quantile(&rates, 0.5)
}

fn at_least(value: f64, bound: f64, goal: &str) -> String {
    if value >= bound {
        goal.to_string()
    } else {
        format!("{goal}: MISSED")
    }
}

impl BenchReport {
    /// The report as a table for the terminal.
    pub fn table(&self) -> String {
        let mut s = format!(
            "CPU: MLP kernels {}, one core's FMA peak {:.0} GFLOP/s\n",
            self.mlp_kernels, self.peak_gflops
        );
        let mut row = |name: &str, value: String, goal: &str| {
            s.push_str(&format!("{name:<44} {value:>16}   {goal}\n"));
        };
        row(
            "CartPole env steps/s (1 thread)",
            format!("{:.1} M", self.cartpole_steps_per_s / 1e6),
            &at_least(self.cartpole_steps_per_s, 20e6, "goal ≥ 20 M"),
        );
        row(
            "DQN µs per env step with learning",
            format!("{:.2}", self.dqn_us_per_step),
            &at_most(self.dqn_us_per_step, 10.0, "goal ≤ 10"),
        );
        row(
            "DQN + PER µs per env step with learning",
            format!("{:.2}", self.dqn_per_us_per_step),
            &at_most(self.dqn_per_us_per_step, 15.0, "goal ≤ 15"),
        );
        row(
            "DQN 4-64-64-2, batch 64, µs per env step",
            format!("{:.1}", self.dqn_wide_us_per_step),
            &super::peak::describe(self.dqn_wide_share_of_peak, self.peak_gflops),
        );
        if let Some(p) = self.peer_pytorch_wide_us_per_step {
            let x = self
                .wide_speedup_vs_pytorch
                .unwrap_or(p / self.dqn_wide_us_per_step);
            row(
                "  PyTorch, same network and batch, µs",
                format!("{p:.1}"),
                &format!("speed-up {x:.1}× ({})", at_least(x, 40.0, "goal ≥ 40×")),
            );
        }
        row(
            "20000-transition buffer, uniform",
            format!("{:.2} MB", self.buffer_bytes_uniform as f64 / 1e6),
            &at_most(self.buffer_bytes_uniform as f64, 2e6, "goal ≤ 2 MB"),
        );
        row(
            "20000-transition buffer, prioritized",
            format!("{:.2} MB", self.buffer_bytes_prioritized as f64 / 1e6),
            "",
        );
        row(
            "Focused ES round, 2 full buffers, κ=128, µs",
            format!("{:.1}", self.focused_round_us),
            &at_most(self.focused_round_us, 100.0, "goal ≤ 100"),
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
            &at_most(self.sharing_share_of_trial, 0.05, "goal ≤ 5 %"),
        );
        row(
            "Find the Goal frames rendered per second",
            format!("{:.0}", self.render_fps),
            &at_least(self.render_fps, 20_000.0, "goal ≥ 20000"),
        );
        row(
            "tabular Q-learning steps/s, FrozenLake 8×8",
            format!("{:.1} M", self.tabular_steps_per_s / 1e6),
            &at_least(self.tabular_steps_per_s, 20e6, "goal ≥ 20 M"),
        );
        row(
            "Level-Based Foraging steps/s, 8×8 2p 2f",
            format!("{:.2} M", self.lbf_steps_per_s / 1e6),
            &match self.peer_lbf_steps_per_s {
                Some(p) => at_least(self.lbf_steps_per_s / p, 100.0, "goal ≥ 100× lbforaging"),
                None => "lbforaging peer not run".into(),
            },
        );
        row(
            "multi-robot warehouse steps/s, tiny 2 robots",
            format!("{:.2} M", self.rware_steps_per_s / 1e6),
            &match self.peer_rware_steps_per_s {
                Some(p) => format!("{:.0}× rware", self.rware_steps_per_s / p),
                None => "rware peer not run".into(),
            },
        );
        s.push_str(&self.peer_rows());
        s.push_str(&self.ddpg_rows());
        let shared_over_unshared =
            self.agents64_us_per_agent_step / self.agents64_unshared_us_per_agent_step;
        s.push_str(&format!(
            "{:<44} {:>16.1}   sharing {:.0} % of the time; unshared {:.1}\n\
             {:<44} {:>16.2}   {}\n\
             {:<44} {:>16.2}   the same agents unshared: {:.2}\n\
             {:<44} {:>16.2}   {}; unshared: {:.2}\n",
            "64-agent Focused ES µs per agent step",
            self.agents64_us_per_agent_step,
            100.0 * self.agents64_sharing_share,
            self.agents64_unshared_us_per_agent_step,
            "  shared / the same agents unshared",
            shared_over_unshared,
            at_most(shared_over_unshared, 2.0, "goal ≤ 2"),
            "  µs per agent step outside sharing",
            self.agents64_learning_us_per_agent_step,
            self.agents64_unshared_us_per_agent_step,
            "  2 threads' speed-up over 1",
            self.agents64_two_thread_speedup,
            at_least(self.agents64_two_thread_speedup, 1.6, "goal ≥ 1.6"),
            self.agents64_unshared_two_thread_speedup
        ));
        if let Some(g) = self.sharing_scaling_growth {
            s.push_str(&format!(
                "{:<44} {:>16.2}   {}\n",
                "  sharing per agent step per agent, growth",
                g,
                at_most(g, 1.0, "goal ≤ 1 (at most linear)")
            ));
        }
        if let Some(g) = self.sharing_experience_cost_growth {
            s.push_str(&format!(
                "{:<44} {:>16.2}   ns per experience sent, largest growth between sizes\n",
                "  cost of one shared experience, growth", g
            ));
        }
        s.push_str(&scaling_lines(&self.sharing_scaling));
        s.push_str(&self.redis_rows());
        s.push_str(&queue::queue_rows(
            self.queue.as_ref(),
            self.queue_note.as_deref(),
        ));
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
            (Some(r), _) => {
                let bytes = r.wire_bytes_per_round / r.payload_bytes_per_round;
                let wall = r.trial_wall_s / r.inprocess_trial_wall_s;
                format!(
                    "{:<44} {:>16.0}   {}; in process {:.0}\n\
                     {:<44} {:>16.3}   {} ({:.0} of {:.0} B per round)\n\
                     {:<44} {:>16.2}   {}; identical results: {}\n",
                    "Focused ES round over loopback Redis, µs",
                    r.round_us,
                    at_most(r.round_us, 2000.0, "goal ≤ 2000"),
                    r.inprocess_round_us,
                    "  bytes on the wire / in-process payload",
                    bytes,
                    at_most(bytes, 1.2, "goal ≤ 1.2"),
                    r.wire_bytes_per_round,
                    r.payload_bytes_per_round,
                    "2-agent trial wall, Redis / in process",
                    wall,
                    at_most(wall, 1.5, "goal ≤ 1.5"),
                    r.identical
                )
            }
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
        let rows = [
            (
                "TD3",
                "400-300",
                self.td3_us_per_step,
                self.peer_sb3_td3_us_per_step,
                self.td3_speedup_vs_sb3,
                None,
            ),
            (
                "TD3",
                "64-64",
                self.td3_small_us_per_step,
                self.peer_sb3_td3_small_us_per_step,
                self.td3_small_speedup_vs_sb3,
                None,
            ),
            (
                "SAC",
                "256-256",
                self.sac_us_per_step,
                self.peer_sb3_sac_us_per_step,
                self.sac_speedup_vs_sb3,
                Some(3.0),
            ),
            (
                "SAC",
                "64-64",
                self.sac_small_us_per_step,
                self.peer_sb3_sac_small_us_per_step,
                self.sac_small_speedup_vs_sb3,
                Some(15.0),
            ),
        ];
        s.push_str(&format!(
            "{:<44} {:>16.0}   {}\n",
            "PPO env steps/s, CartPole-v1, 8 envs, 64-64",
            self.ppo_env_steps_per_s,
            at_least(self.ppo_env_steps_per_s, 5e5, "goal ≥ 500000")
        ));
        if let (Some(p), Some(x)) = (self.peer_sb3_ppo_env_steps_per_s, self.ppo_speedup_vs_sb3) {
            s.push_str(&format!(
                "{:<44} {p:>16.0}   maces / SB3 {x:.1}× (median of rounds); {}\n",
                "  Stable-Baselines3 PPO, same settings",
                at_least(x, 50.0, "goal ≥ 50×")
            ));
        }
        for (alg, net, ours, peer, speedup, goal) in rows {
            let name = format!("{alg} µs/step, Pendulum, {net} batch 256");
            s.push_str(&format!("{name:<44} {ours:>16.1}   \n"));
            if let (Some(p), Some(x)) = (peer, speedup) {
                let mark = goal.map_or(String::new(), |g| {
                    format!("; {}", at_least(x, g, &format!("goal ≥ {g}×")))
                });
                s.push_str(&format!(
                    "{:<44} {p:>16.1}   SB3 / maces {x:.1}× (median of rounds){mark}\n",
                    format!("  Stable-Baselines3 {alg}, same settings")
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
        if let Some(p) = self.peer_lbf_steps_per_s {
            row(
                "  lbforaging 2.0 (Python), same game, steps/s",
                format!("{:.0}", p),
                &format!("ratio {:.0}×", self.lbf_steps_per_s / p),
            );
        }
        if let Some(p) = self.peer_rware_steps_per_s {
            row(
                "  rware 2.0 (Python), same warehouse, steps/s",
                format!("{:.0}", p),
                &format!("ratio {:.0}×", self.rware_steps_per_s / p),
            );
        }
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
                "goal ≤ PyTorch (next row); {}",
                super::peak::describe(self.cnn_nature_share_of_peak, self.peak_gflops)
            ),
        );
        if let Some(p) = self.peer_cnn_nature_ms {
            row(
                "  PyTorch CPU, same network, 1 thread, ms",
                format!("{p:.1}"),
                &match self.cnn_nature_ratio_vs_pytorch {
                    Some(r) => format!(
                        "median round ratio {r:.2} ({})",
                        at_most(r, 0.7, "goal ≤ 0.7")
                    ),
                    None => format!(
                        "ratio {:.2} ({})",
                        self.cnn_nature_ms / p,
                        at_most(self.cnn_nature_ms / p, 1.0, "goal ≤ PyTorch")
                    ),
                },
            );
        }
        row(
            "  the same update, agent.precision = \"bf16\", ms",
            format!("{:.1}", self.cnn_nature_bf16_ms),
            if self.cpu_has_bf16 {
                "AVX512-BF16 kernels (vdpbf16ps)"
            } else {
                "no AVX512-BF16 here: the software path (rounded operands, f32 kernels)"
            },
        );
        if let Some(p) = self.peer_cnn_nature_bf16_ms {
            let r = self
                .cnn_nature_bf16_ratio_vs_pytorch_bf16
                .unwrap_or(self.cnn_nature_bf16_ms / p);
            row(
                "  PyTorch CPU, bf16 autocast, 1 thread, ms",
                format!("{p:.1}"),
                &format!(
                    "median round ratio {r:.2} ({})",
                    at_most(r, 1.0, "goal ≤ 1")
                ),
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
mod tests {
    use super::*;

    #[test]
    fn a_missed_goal_says_so() {
        assert_eq!(at_most(9.0, 10.0, "goal ≤ 10"), "goal ≤ 10");
        assert_eq!(at_most(11.0, 10.0, "goal ≤ 10"), "goal ≤ 10: MISSED");
        assert_eq!(at_least(19e6, 20e6, "goal ≥ 20 M"), "goal ≥ 20 M: MISSED");
        assert_eq!(at_least(21e6, 20e6, "goal ≥ 20 M"), "goal ≥ 20 M");
    }
}
