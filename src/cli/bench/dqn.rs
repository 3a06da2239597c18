//! Figures of the learners on CartPole and Pendulum: env steps, DQN (thesis, PER, wide) and
//! DDPG steps with learning.

use super::peers::{alternate, bench_peer_wide};
use maces::agent::{AgentSeeds, DqnAgent, DqnConfig, Learner};
use maces::env::{Action, CartPole, Env, TimeLimit};
use maces::stats::quantile;
use std::hint::black_box;
use std::time::Instant;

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

pub(crate) fn bench_dqn_with(cfg: DqnConfig, warmup: u64, block: u64, blocks: usize) -> f64 {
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
pub(crate) fn us_per_step<E: Env, L: Learner>(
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

/// A continuous-action off-policy learner `maces bench` times against Stable-Baselines3.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxAlg {
    /// DDPG.
    Ddpg,
    /// TD3.
    Td3,
    /// SAC.
    Sac,
}

impl BoxAlg {
    /// The name `scripts/peer_sb3.py speed` takes.
    pub fn name(self) -> &'static str {
        match self {
            BoxAlg::Ddpg => "ddpg",
            BoxAlg::Td3 => "td3",
            BoxAlg::Sac => "sac",
        }
    }
}

/// µs per env step of DDPG, TD3 or SAC learning on Pendulum-v1, one thread, at SB3's
/// defaults (DDPG and TD3 400-300, SAC 256-256, batch 256) or (`small`) 64-64 networks
/// (DDPG also batch 64); the 300 warm-up steps fill the buffer past a batch.
pub fn bench_box(alg: BoxAlg, small: bool, block: u64, blocks: usize) -> f64 {
    use maces::agent::{DdpgAgent, DdpgConfig, SacAgent, SacConfig, Td3Agent, Td3Config};
    use maces::env::Pendulum;
    let seeds = AgentSeeds {
        network_init: 1,
        environment: 2,
        exploration: 3,
        replay_sampling: 4,
    };
    let mut env = TimeLimit::new(Pendulum::new(2), 200);
    let (obs, act) = (env.observation_space(), env.action_space());
    let small_net = || vec![64, 64];
    let built: Result<Box<dyn Learner>, _> = match alg {
        BoxAlg::Ddpg => {
            let mut cfg = DdpgConfig::sb3();
            if small {
                (cfg.hidden, cfg.batch_size) = (small_net(), 64);
            }
            DdpgAgent::new(cfg, &obs, &act, seeds).map(|a| Box::new(a) as Box<dyn Learner>)
        }
        BoxAlg::Td3 => {
            let mut cfg = Td3Config::sb3();
            if small {
                cfg.hidden = small_net();
            }
            Td3Agent::new(cfg, &obs, &act, seeds).map(|a| Box::new(a) as Box<dyn Learner>)
        }
        BoxAlg::Sac => {
            let mut cfg = SacConfig::sb3();
            if small {
                cfg.hidden = small_net();
            }
            SacAgent::new(cfg, &obs, &act, seeds).map(|a| Box::new(a) as Box<dyn Learner>)
        }
    };
    let Ok(mut agent) = built else {
        unreachable!("DDPG, TD3 and SAC fit Pendulum");
    };
    us_per_step(&mut env, &mut agent, seeds.environment, 300, block, blocks)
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

/// Env steps per second (all 8 environments) of PPO learning CartPole-v1, one thread: SB3's
/// PPO defaults (64-64 tanh networks, orthogonal init, 2048 steps per environment per
/// rollout, 10 epochs of mini-batches of 64) over 8 environments; timed over `rollouts`
/// rollouts after a first one.
pub fn bench_ppo(rollouts: u64) -> f64 {
    use maces::agent::{PgAgent, PgConfig};
    let cfg = PgConfig {
        n_envs: 8,
        ..PgConfig::ppo_sb3()
    };
    let per_rollout = (cfg.n_envs * cfg.n_steps) as u64;
    let mut env = TimeLimit::new(CartPole::new(1), 500);
    let aux = (0..cfg.n_envs as u64 - 1)
        .map(|k| {
            let e: Box<dyn Env> = Box::new(TimeLimit::new(CartPole::new(10 + k), 500));
            (e, 10 + k)
        })
        .collect();
    let (obs_space, act_space) = (env.observation_space(), env.action_space());
    let Ok(mut agent) = PgAgent::new(cfg, &obs_space, &act_space, 1, 3, aux) else {
        unreachable!("PPO fits CartPole");
    };
    let mut obs = env.reset(Some(2)).to_vec();
    let mut run_until = |agent: &mut PgAgent, steps: u64| {
        while agent.counters().steps < steps {
            let s = env.step(agent.act(&obs));
            agent.observe(&obs, &s);
            if s.done() {
                agent.end_episode();
                obs = env.reset(None).to_vec();
            } else {
                obs.copy_from_slice(s.obs);
            }
        }
    };
    run_until(&mut agent, per_rollout);
    let t = Instant::now();
    let start = agent.counters().steps;
    run_until(&mut agent, per_rollout * (1 + rollouts));
    (agent.counters().steps - start) as f64 / t.elapsed().as_secs_f64()
}
