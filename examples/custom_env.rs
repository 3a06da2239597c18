//! Your own environment through maces's runner: two DQN agents learn a corridor and share
//! experiences with Focused ES. Run: `cargo run --release --example custom_env`
use maces::env::{Action, Env, Space, Step};
use maces::experiment::{Experiment, Runner};
use maces::rng::Rng;

/// A corridor of `LEN` cells: start at a random cell in the left half, reach the right end.
/// Observation: the position scaled to [0, 1]. Actions: 0 left, 1 right. −0.01 a step,
/// +1 at the end; episodes are cut at 40 steps by the config's `env.max_episode_steps`.
struct Corridor {
    rng: Rng,
    pos: usize,
    obs: [f32; 1],
}

const LEN: usize = 12;

impl Corridor {
    fn new(seed: u64) -> Self {
        Corridor {
            rng: Rng::new(seed),
            pos: 0,
            obs: [0.0],
        }
    }
    fn observe(&mut self) -> &[f32] {
        self.obs = [self.pos as f32 / (LEN - 1) as f32];
        &self.obs
    }
}

impl Env for Corridor {
    fn observation_space(&self) -> Space {
        Space::vector(vec![0.0], vec![1.0])
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        if let Some(s) = seed {
            self.rng = Rng::new(s);
        }
        self.pos = self.rng.below((LEN / 2) as u64) as usize;
        self.observe()
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        match action.index() {
            0 => self.pos = self.pos.saturating_sub(1),
            _ => self.pos = (self.pos + 1).min(LEN - 1),
        }
        let terminated = self.pos == LEN - 1;
        let reward = if terminated { 1.0 } else { -0.01 };
        Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

const EXPERIMENT: &str = r#"
name = "corridor"
seed = 11
trials = 8
env = { id = "custom", max_episode_steps = 40 }
goal = { window = 5, bound = 0.85, max_episodes = 150 }
agent = { hidden = [16], lr = 1e-3, gamma = 0.95, batch_size = 32, buffer_size = 5000,
          eps_start = 1.0, eps_final = 0.02, eps_decay_frames = 1500 }

[[variants]]
name = "alone"

[[variants]]
name = "two-focused"
agents = 2
baseline = "alone"
sharing = { method = "focused", kappa = 64, zeta = 5, bins = 12 }
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let exp = Experiment::parse(EXPERIMENT)?;
    let results = Runner::new(&exp).env_factory(Corridor::new).run()?;
    print!(
        "{}",
        maces::report::terminal_table(&maces::report::rows(&exp, &results))
    );
    for v in &exp.variants {
        let received: u64 = results
            .iter()
            .filter(|r| r.variant == v.name)
            .map(|r| r.experiences_received)
            .sum();
        println!("{}: {} experiences received in all", v.name, received);
    }
    Ok(())
}
