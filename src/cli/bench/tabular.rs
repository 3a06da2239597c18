//! The tabular figure: Q-learning agent steps on FrozenLake 8×8.

use maces::agent::Learner;
use maces::env::{Env, TimeLimit};
use std::hint::black_box;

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
    let run = |n: u64| {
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
    super::median_rate(run, steps, blocks)
}
