//! `maces bench --only PART`: one figure, printed (for profiling one part).

use crate::cli::bench;
use clap::ValueEnum;

/// One part of `maces bench`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchPart {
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
    /// Level-Based Foraging env steps per second, with the lbforaging package's.
    Lbf,
    /// Multi-robot warehouse env steps per second, with the rware package's.
    Rware,
    /// Small CNN update, with the PyTorch peer.
    CnnSmall,
    /// Nature CNN update, with the PyTorch peer.
    CnnNature,
    /// Nature CNN update with agent.precision = "bf16", with PyTorch's bf16 autocast peer.
    CnnNatureBf16,
    /// µs per DQN env step with a 4-64-64-2 network at batch 64, with the PyTorch peer.
    DqnWide,
    /// A 64-agent Focused ES trial on one and two threads, the same agents unshared, and
    /// sharing's cost at 2, 10, 32 and 64 agents.
    Agents64,
    /// DDPG µs per Pendulum step at SB3's defaults, with the Stable-Baselines3 peer.
    Ddpg,
    /// DDPG µs per Pendulum step with 64-64 networks, with the Stable-Baselines3 peer.
    DdpgSmall,
    /// PPO env steps/s on CartPole-v1 with 8 envs at SB3's defaults, alternated with SB3's.
    Ppo,
    /// TD3 µs per Pendulum step at SB3's defaults and at 64-64, alternated with SB3's.
    Td3,
    /// SAC µs per Pendulum step at SB3's defaults and at 64-64, alternated with SB3's.
    Sac,
    /// A Focused ES round and whole trials between two agents over a local redis-server.
    Redis,
    /// The Redis work queue: overhead per trial, and three workers against one local run.
    Queue,
    /// µs per Focused ES round on Acrobot (full buffers) with each occupancy measure.
    Measures,
    /// Table 6.1 DQN trials with and without `--save every:100`, and one agent file write.
    Save,
}

/// `maces bench --only PART`: one figure.
pub fn bench_part(part: BenchPart, quick: bool, no_peer: bool) {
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
        BenchPart::Lbf | BenchPart::Rware => {
            let (id, package, steps, peer_steps) = match part {
                BenchPart::Lbf => (bench::LBF_ID, "lbforaging", 200_000, 5_000),
                _ => (bench::RWARE_ID, "rware", 50_000, 2_000),
            };
            let ours = bench::bench_game(id, steps * scale, 5);
            print!("{id}: {ours:.0} env steps/s");
            match (no_peer, bench::bench_peer_game(id, peer_steps * scale)) {
                (true, _) => println!(),
                (false, Ok(p)) => println!("; {package} {p:.0} steps/s; ratio {:.0}×", ours / p),
                (false, Err(e)) => println!("; {package} peer not run: {e}"),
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
            let shared = bench::bench_agents64(1, episodes, true);
            let shared_two = bench::bench_agents64(2, episodes, true);
            let alone = bench::bench_agents64(1, episodes, false);
            let alone_two = bench::bench_agents64(2, episodes, false);
            println!(
                "64-agent Focused ES: {:.1} µs per agent step, sharing {:.0} % of the time \
                 ({:.1} µs outside it), 2 threads {:.2}× one; the same agents without \
                 sharing: {:.1} µs per agent step, 2 threads {:.2}× one",
                shared.us_per_agent_step,
                100.0 * shared.sharing_share,
                shared.learning_us_per_agent_step(),
                shared.wall_s / shared_two.wall_s,
                alone.us_per_agent_step,
                alone.wall_s / alone_two.wall_s
            );
            let rows = bench::sharing_scaling(episodes, &shared);
            if let Some(g) = bench::scaling_growth(&rows) {
                println!(
                    "sharing per agent step per agent, largest growth between sizes: {g:.2} (goal ≤ 1)"
                );
            }
            if let Some(g) = bench::experience_cost_growth(&rows) {
                println!("ns per experience sent, largest growth between sizes: {g:.2}");
            }
            print!("{}", bench::scaling_lines(&rows));
        }
        BenchPart::DqnWide => part_dqn_wide(scale, quick, no_peer),
        BenchPart::Measures => {
            for (name, us) in bench::bench_measures(20 * scale as usize / 10 + 20) {
                println!(
                    "Focused ES round, Acrobot-v1, 2 agents, full buffers, {name}: {us:.1} µs"
                );
            }
        }
        BenchPart::Redis => match super::redis::bench_redis(20, if quick { 1 } else { 8 }) {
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
        BenchPart::Queue => {
            let q = super::queue::bench_queue(
                if quick { 40 } else { 400 },
                if quick { 12 } else { 60 },
            );
            print!(
                "{}",
                super::queue::queue_rows(q.as_ref().ok(), q.as_ref().err().map(String::as_str))
            );
        }
        BenchPart::Ddpg | BenchPart::DdpgSmall => part_ddpg(part, scale, no_peer),
        BenchPart::Td3 | BenchPart::Sac => part_box(part, quick, no_peer),
        BenchPart::Ppo => {
            let rounds = if quick { 1 } else { 3 };
            let c = bench::compare_ppo(rounds, if quick { 1 } else { 3 }, !no_peer);
            print!("maces PPO: {:.0} env steps/s", c.ours);
            match (c.peer, c.speedup) {
                (Some(p), Some(x)) => println!(
                    "; Stable-Baselines3 {p:.0} env steps/s; maces / SB3 {x:.1}× (median of \
                     {rounds} alternating rounds)"
                ),
                _ if no_peer => println!(),
                _ => println!("; Stable-Baselines3 peer not run (see MACES_PEER_PYTHON)"),
            }
        }
        BenchPart::CnnSmall | BenchPart::CnnNature | BenchPart::CnnNatureBf16 => {
            part_cnn(part, quick, no_peer)
        }
        BenchPart::Save => {
            let (trials, rounds) = if quick { (5, 3) } else { (20, 5) };
            let c = super::save::bench_save(trials, rounds);
            let per_trial_us = c.files as f64 * c.write_us / c.trials as f64;
            println!(
                "Table 6.1 DQN, {} trials on one thread (median of {rounds} runs each, alternated): \
                 {:.2} s plain, {:.2} s with --save every:100 ({:+.2} %); {} files, {:.0} µs per \
                 file write: {:.3} % of a trial's {:.3} s",
                c.trials,
                c.plain_s,
                c.saving_s,
                100.0 * (c.saving_s / c.plain_s - 1.0),
                c.files,
                c.write_us,
                100.0 * per_trial_us * 1e-6 / (c.plain_s / c.trials as f64),
                c.plain_s / c.trials as f64
            );
            match super::save::bench_checkpoint_ftg() {
                Ok(k) => println!(
                    "mid-trial checkpoint of a table-6.4-small agent ({} transitions of (4, 84, 84) \
                     u8 frame stacks, PER): {:.1} MB, written and synced in {:.3} s, restored in {:.3} s",
                    k.transitions,
                    k.bytes as f64 / 1e6,
                    k.write_s,
                    k.restore_s
                ),
                Err(e) => println!("checkpoint bench not run: {e}"),
            }
        }
    }
}

/// The wide DQN against PyTorch, with the share of the CPU's peak.
fn part_dqn_wide(scale: u64, quick: bool, no_peer: bool) {
    let steps = (5_000, 200 * scale, 25);
    let peak = crate::cli::peak::peak_gflops(20);
    let flops = crate::cli::peak::wide_dqn_step_flops();
    let of_peak =
        |us| crate::cli::peak::describe(crate::cli::peak::share_of_peak(flops, us, peak), peak);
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

/// DDPG against Stable-Baselines3.
fn part_ddpg(part: BenchPart, scale: u64, no_peer: bool) {
    let small = part == BenchPart::DdpgSmall;
    let ours = bench::bench_box(bench::BoxAlg::Ddpg, small, 100 * scale, 5);
    println!("maces DDPG: {ours:.1} µs per step");
    if !no_peer {
        match bench::bench_peer_sb3_box("ddpg", 500 * scale, small) {
            Ok(p) => println!(
                "Stable-Baselines3 DDPG: {p:.1} µs per step ({:.1}× maces)",
                p / ours
            ),
            Err(e) => println!("Stable-Baselines3 peer: {e}"),
        }
    }
}

/// TD3 or SAC against Stable-Baselines3, alternated, at SB3's defaults and at 64-64.
fn part_box(part: BenchPart, quick: bool, no_peer: bool) {
    let (alg, name, net) = match part {
        BenchPart::Td3 => (bench::BoxAlg::Td3, "TD3", "400-300"),
        _ => (bench::BoxAlg::Sac, "SAC", "256-256"),
    };
    let (rounds, block, sb3_steps) = if quick { (1, 20, 100) } else { (3, 100, 500) };
    let c = bench::compare_box(alg, rounds, (block, 5), sb3_steps, !no_peer);
    for (net, ours, peer, speedup) in [
        (net, c.ours, c.peer, c.speedup),
        ("64-64", c.ours_small, c.peer_small, c.speedup_small),
    ] {
        print!("maces {name} {net}: {ours:.1} µs per step");
        match (peer, speedup) {
            (Some(p), Some(x)) => println!(
                "; Stable-Baselines3 {p:.1} µs per step; SB3 / maces {x:.1}× (median of {rounds} \
                 alternating rounds)"
            ),
            _ if no_peer => println!(),
            _ => println!("; Stable-Baselines3 peer not run (see MACES_PEER_PYTHON)"),
        }
    }
}

/// A CNN update against PyTorch, with the Nature net's share of the peak.
fn part_cnn(part: BenchPart, quick: bool, no_peer: bool) {
    let nature = part != BenchPart::CnnSmall;
    let bf16 = part == BenchPart::CnnNatureBf16;
    // The peak is measured only for the Nature net, whose flops are counted.
    let of_peak = |ms: f64| {
        if !nature {
            return String::new();
        }
        let peak = crate::cli::peak::peak_gflops(20);
        let flops = crate::cli::peak::nature_update_flops();
        let share = crate::cli::peak::share_of_peak(flops, ms * 1e3, peak);
        format!(", {}", crate::cli::peak::describe(share, peak))
    };
    if no_peer {
        let ms = bench::bench_cnn_update(nature, bf16, 128, 5);
        println!("{ms:.2} ms/update (batch 128){}", of_peak(ms));
        return;
    }
    let rounds = if quick { 1 } else { 5 };
    let (ours, peer, ratios) = bench::compare_cnn_update(nature, bf16, rounds, 3);
    print!(
        "{ours:.2} ms/update (batch 128, {}){}",
        rounds_text(rounds),
        of_peak(ours)
    );
    match peer {
        Ok(p) => {
            let r: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
            let peer = if bf16 {
                "PyTorch CPU, bf16 autocast,"
            } else {
                "PyTorch CPU"
            };
            println!(
                "; {peer} {p:.2} ms; ratio per round (maces / PyTorch): {}",
                r.join(" ")
            );
        }
        Err(e) => println!("; PyTorch peer not run: {e}"),
    }
}

/// "one round" or "median of n rounds", for a figure measured in alternating rounds.
fn rounds_text(rounds: usize) -> String {
    match rounds {
        1 => "one round".to_string(),
        n => format!("median of {n} rounds"),
    }
}
