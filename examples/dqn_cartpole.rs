//! Double DQN on CartPole-v0 in one screen: the hyperparameters at the top, the loop visible.
//! Run: `cargo run --release --example dqn_cartpole`
use maces::agent::{AgentSeeds, DqnAgent, DqnConfig, Learner, TargetUpdate};
use maces::env::{Env, EnvId};

const SEED: u64 = 7;
const MAX_EPISODES: usize = 500;
const SOLVED: f64 = 195.0; // mean return over the last 10 episodes

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = DqnConfig {
        hidden: vec![16, 8],
        lr: 1e-3,
        gamma: 0.99,
        batch_size: 32,
        buffer_size: 20_000,
        eps_start: 1.0,
        eps_final: 0.0,
        eps_decay_frames: 4000,
        target_update: TargetUpdate::Soft { tau: 0.005 },
        ..DqnConfig::thesis_cartpole(false)
    };
    let mut env = EnvId::CartPoleV0
        .make(None, SEED)
        .ok_or("CartPole is built in")?;
    let seeds = AgentSeeds {
        network_init: SEED,
        environment: SEED,
        exploration: SEED + 1,
        replay_sampling: SEED + 2,
    };
    let mut agent = DqnAgent::new(cfg, &env.observation_space(), &env.action_space(), seeds)?;
    let mut returns = Vec::new();
    for episode in 1..=MAX_EPISODES {
        let mut obs = env.reset((episode == 1).then_some(SEED)).to_vec();
        let mut ret = 0.0;
        loop {
            let step = env.step(agent.act(&obs));
            agent.observe(&obs, &step);
            ret += step.reward;
            if step.done() {
                break;
            }
            obs.copy_from_slice(step.obs);
        }
        returns.push(ret);
        let last10 = &returns[returns.len().saturating_sub(10)..];
        let mean = last10.iter().sum::<f64>() / last10.len() as f64;
        if episode % 25 == 0 || (last10.len() == 10 && mean >= SOLVED) {
            println!(
                "episode {episode:4}  return {ret:5.0}  mean of last 10 {mean:6.1}  ε {:.2}",
                agent.epsilon()
            );
        }
        if last10.len() == 10 && mean >= SOLVED {
            println!("solved in {episode} episodes ({} updates)", agent.updates());
            return Ok(());
        }
    }
    println!("not solved in {MAX_EPISODES} episodes");
    Ok(())
}
