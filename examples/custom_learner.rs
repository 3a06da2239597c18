//! A learner and an environment of your own through maces's runner, config file and
//! sharing path: a Q-table learner that also learns from the experiences other agents
//! send it ("replay_q"), registered at run time, on a corridor defined here; two agents,
//! without and with Naive ES. Run: `cargo run --release --example custom_learner`
//!
//! What it takes: one settings type (the `[agent]` keys, `LearnerSettings`), one learner
//! (`Learner`, and `Sharer` to share), one parser (`resolve_variant` does the common
//! sections), one `register` call; for the environment, the `Env` and one `EnvSpec`
//! registered. Nothing in the crate changes.
use maces::agent::registry::from_json_as;
use maces::agent::{
    AgentConfig, BuildContext, BuildError, Counters, Family, Learner, LearnerSettings, Scalars,
    TrackedReplay, VariantFacts,
};
use maces::env::{Action, Env, EnvSpec, Space, Step, limited};
use maces::experiment::{ConfigError, Experiment, Parsed, Runner, resolve_variant};
use maces::replay::{Replay, Transition};
use maces::rng::Rng;
use maces::sharing::{OccupancyGrid, SharedBatch, Sharer};
use serde::{Deserialize, Serialize};

/// A corridor of `LEN` cells, start at cell 0, reward 1 at the right end; the observation
/// is the cell's index (a `Discrete` space), actions 0 left and 1 right.
struct Corridor {
    pos: usize,
    obs: [f32; 1],
}

const LEN: usize = 10;

impl Env for Corridor {
    fn observation_space(&self) -> Space {
        Space::Discrete(LEN)
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, _seed: Option<u64>) -> &[f32] {
        self.pos = 0;
        self.obs = [0.0];
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        self.pos = match action.index() {
            0 => self.pos.saturating_sub(1),
            _ => (self.pos + 1).min(LEN - 1),
        };
        self.obs = [self.pos as f32];
        let terminated = self.pos == LEN - 1;
        Step {
            obs: &self.obs,
            reward: if terminated { 1.0 } else { 0.0 },
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

/// The `[agent]` keys of `algorithm = "replay_q"`, and its resolved settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReplayQ {
    alpha: f64,
    gamma: f64,
    epsilon: f64,
    buffer_size: usize,
}

impl LearnerSettings for ReplayQ {
    fn family(&self) -> &'static str {
        "replay-q"
    }
    fn algorithm(&self) -> Option<String> {
        Some("replay_q".into())
    }
    fn agent_table(&self, _: &VariantFacts<'_>) -> Result<toml::Table, toml::ser::Error> {
        toml::Table::try_from(self)
    }
    fn memory_bytes(&self, facts: &VariantFacts<'_>) -> u64 {
        let n = |s: &Option<Space>| s.as_ref().and_then(Space::n).unwrap_or(1);
        (n(&facts.observation) * n(&facts.actions) * 8 + self.buffer_size * 32) as u64
    }
    fn memory_drivers(&self) -> String {
        format!("agent.buffer_size = {}", self.buffer_size)
    }
    fn build(&self, c: &BuildContext<'_>) -> Result<Box<dyn Learner>, BuildError> {
        let (Some(ns), Some(na)) = (c.observation.n(), c.actions.n()) else {
            return Err(BuildError::Unfit(
                "replay_q needs Discrete observations and actions".into(),
            ));
        };
        Ok(Box::new(ReplayQAgent {
            cfg: self.clone(),
            q: vec![0.0; ns * na],
            na,
            rng: Rng::new(c.seeds.exploration),
            replay: TrackedReplay::new(Replay::new(self.buffer_size, 1, None)),
            action: 0,
            id: 0,
            seq: 0,
            counters: Counters::default(),
        }))
    }
}

/// The config parser of the family: the common sections by `resolve_variant`, then the
/// learner's own checks.
fn parse(table: toml::Table, index: usize) -> Result<Parsed, ConfigError> {
    resolve_variant(table, index, |k: &ReplayQ| {
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        if !(k.alpha > 0.0 && unit(k.alpha) && unit(k.gamma) && unit(k.epsilon)) {
            return Err("alpha in (0, 1], gamma and epsilon in [0, 1]".into());
        }
        if !(1..=1_000_000).contains(&k.buffer_size) {
            return Err("buffer_size in 1..=1000000".into());
        }
        Ok(AgentConfig::new(k.clone()))
    })
}

/// The learner: ε-greedy Q-learning on a table; its experiences go to a [`TrackedReplay`]
/// to teach from, and what it receives is learned at once.
struct ReplayQAgent {
    cfg: ReplayQ,
    q: Vec<f64>,
    na: usize,
    rng: Rng,
    replay: TrackedReplay,
    action: usize,
    id: u8,
    seq: u32,
    counters: Counters,
}

impl ReplayQAgent {
    fn learn(&mut self, s: usize, a: usize, r: f64, terminal: bool, s2: usize) {
        let next = (0..self.na)
            .map(|b| self.q[s2 * self.na + b])
            .fold(f64::MIN, f64::max);
        let y = r + if terminal { 0.0 } else { self.cfg.gamma * next };
        let q = &mut self.q[s * self.na + a];
        *q += self.cfg.alpha * (y - *q);
        self.counters.updates += 1;
    }
}

impl Learner for ReplayQAgent {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        let s = obs[0] as usize;
        let row = &self.q[s * self.na..(s + 1) * self.na];
        let best = (0..self.na).fold(0, |b, a| if row[a] > row[b] { a } else { b });
        // Ties (an unvisited state) are broken at random, as is ε of the actions.
        let tied = row.iter().all(|&v| v == row[0]);
        self.action = if tied || self.rng.uniform() < self.cfg.epsilon {
            self.rng.below(self.na as u64) as usize
        } else {
            best
        };
        Action::Discrete(self.action)
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        let (s, s2) = (obs[0] as usize, step.obs[0] as usize);
        self.learn(s, self.action, step.reward, step.terminated, s2);
        let t = Transition {
            s: obs,
            a: self.action as u8,
            r: step.reward as f32,
            terminal: step.terminated,
            s2: step.obs,
            origin: self.id,
            seq: self.seq,
        };
        self.replay.store(&t, None);
        self.seq += 1;
        self.counters.steps += 1;
    }
    fn counters(&self) -> Counters {
        self.counters
    }
    fn scalars(&self) -> Scalars {
        Scalars {
            epsilon: Some(self.cfg.epsilon),
            ..Scalars::default()
        }
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        Some(self)
    }
    fn set_id(&mut self, id: u8) {
        self.id = id;
    }
}

impl Sharer for ReplayQAgent {
    fn grid(&self) -> Option<&OccupancyGrid> {
        self.replay.grid.as_ref()
    }
    fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        (&mut self.replay.replay, self.replay.grid.as_ref())
    }
    fn receive(&mut self, b: &SharedBatch, teacher_priority: bool, skip_known: bool) -> u64 {
        for k in 0..b.len() {
            let (s, s2) = (b.s[k] as usize, b.s2[k] as usize);
            self.learn(s, b.a[k] as usize, b.r[k] as f64, b.terminal[k], s2);
        }
        self.replay
            .receive(b, self.id, teacher_priority, skip_known)
    }
    fn keep_grid(&mut self, grid: OccupancyGrid) {
        self.replay.grid = Some(grid);
    }
    fn keep_provenance(&mut self) {
        self.replay.keep_provenance();
    }
    fn made(&self) -> u32 {
        self.seq
    }
}

const CONFIG: &str = r#"
name = "custom-learner"
seed = 1
trials = 40
agents = 2
algorithm = "replay_q"
env = { id = "Corridor-v0" }
goal = { window = 5, bound = 1.0, max_episodes = 300 }
agent = { alpha = 0.5, gamma = 0.9, epsilon = 0.05, buffer_size = 2000 }

[[variants]]
name = "alone"

[[variants]]
name = "naive-es"
baseline = "alone"
sharing = { method = "naive", kappa = 32, zeta = 5 }
"#;

/// The corridor as the environment registry lists it: id, spaces, episode limit, builder.
static CORRIDOR: EnvSpec = EnvSpec {
    id: "Corridor-v0",
    gymnasium: None,
    max_steps: Some(60),
    own_limit: false,
    options: &[],
    observation_space: |_| Space::Discrete(LEN),
    action_space: || Space::Discrete(2),
    make: |_, limit, _seed| Ok(limited(Corridor { pos: 0, obs: [0.0] }, limit)),
    unwrapped: None,
    initial_state: None,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    maces::env::registry::register(&CORRIDOR)?;
    maces::agent::register(Family {
        name: "replay-q",
        algorithms: &["replay_q"],
        parse,
        from_json: from_json_as::<ReplayQ>,
    })?;
    let exp = Experiment::parse(CONFIG)?;
    let results = Runner::new(&exp).run()?;
    let mean_etc = |variant: &str| {
        let etc: Vec<f64> = results
            .iter()
            .filter(|r| r.variant == variant)
            .map(|r| r.etc as f64)
            .collect();
        etc.iter().sum::<f64>() / etc.len() as f64
    };
    let received: u64 = results
        .iter()
        .filter(|r| r.variant == "naive-es")
        .map(|r| r.experiences_received)
        .sum();
    let (alone, shared) = (mean_etc("alone"), mean_etc("naive-es"));
    println!(
        "replay_q on a {LEN}-cell corridor, 40 trials × 2 agents: ETC mean {alone:.1} alone, \
         {shared:.1} with Naive ES ({received} experiences received)"
    );
    // The written config names the registered algorithm and parses back to the same thing.
    assert_eq!(Experiment::parse(&exp.to_toml()?)?, exp);
    assert!(received > 0, "the agents shared nothing");
    Ok(())
}
