//! How much memory a run will take, estimated from the config before anything is
//! allocated, and how much the machine has.
//!
//! Invariant: the estimate is an upper bound for the replay buffers (their full capacity)
//! and the results kept in memory (every episode at the cap), so a run it admits does not
//! run out for those reasons.

use super::config::{AgentConfig, Variant};
use crate::nn::{Cnn, Network};
use crate::replay::Replay;

/// A run's estimated peak memory, and what drives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// Total bytes.
    pub bytes: u64,
    /// Bytes of the largest agent (replay buffer, grid, networks, workspaces).
    pub per_agent: u64,
    /// Agents alive at once (concurrent trials × agents per trial).
    pub concurrent_agents: u64,
    /// Bytes of results and the task list held until the run ends.
    pub results: u64,
    /// The keys that drive the estimate, for the message.
    pub drivers: String,
}

/// Observation and action widths of `v`'s env (1 each for a custom env).
fn widths(v: &Variant) -> (usize, usize) {
    let o = v.env.id.observation_space().map_or(1, |s| s.flat_dim());
    let a = v
        .env
        .id
        .action_space()
        .map_or(1, |s| s.n().unwrap_or(s.flat_dim()));
    (o, a)
}

/// Parameters of an MLP with these sizes.
fn mlp_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

/// A policy learner: its networks with Adam (×4) and one rollout or batch of episodes
/// (bounded by `goal.max_episodes` × the time limit for CEM and REINFORCE).
fn policy_bytes(v: &Variant, p: &crate::agent::PgConfig) -> u64 {
    let (o, a) = widths(v);
    let sizes = |out: usize| [&[o][..], &p.hidden, &[out]].concat();
    let params = mlp_params(&sizes(a + 1)) + mlp_params(&sizes(1)) + a;
    let widest = p.hidden.iter().copied().max().unwrap_or(1);
    let steps = match p.algorithm {
        crate::agent::PgAlgorithm::Cem | crate::agent::PgAlgorithm::Reinforce => {
            p.batch_episodes * v.env.max_episode_steps.unwrap_or(10_000)
        }
        _ => p.n_envs * p.n_steps,
    };
    (params * 4 * 4 + steps * (o + a + 4) * 4 * (2 + widest / 8)) as u64
}

/// DDPG: replay of `[s | a]` rows at capacity, four networks and two Adams, the batch.
fn ddpg_bytes(v: &Variant, d: &crate::agent::DdpgConfig) -> u64 {
    let (o, a) = widths(v);
    let replay = Replay::estimate_bytes(d.buffer_size, &[o + a], false);
    let actor = mlp_params(&[&[o][..], &d.hidden, &[a]].concat());
    let critic = mlp_params(&[&[o + a][..], &d.hidden, &[1]].concat());
    let acts: usize = d.hidden.iter().sum::<usize>() * d.batch_size * 4 * 4;
    (replay + (actor + critic) * 5 * 4 + acts) as u64
}

/// Bytes of one agent of `v`: replay at capacity, the occupancy grid, networks and Adam
/// state (online, target, two moments, gradient), and the batch workspaces.
fn agent_bytes(v: &Variant) -> u64 {
    let a = match &v.agent {
        AgentConfig::Dqn(a) => a,
        AgentConfig::Tabular(t) => {
            // A Q table of f64, a visit count of u32 and a weight of f64 per (state, action),
            // and the transitions kept for sharing.
            let opts = v.env.options();
            let ns = v
                .env
                .id
                .observation_space_with(&opts)
                .and_then(|s| s.n())
                .unwrap_or(1);
            let na = v.env.action_space().and_then(|s| s.n()).unwrap_or(1);
            let kept = Replay::estimate_bytes(t.buffer_size, &[1], false);
            return (ns * na * 20 + kept) as u64;
        }
        AgentConfig::Linear(l) => {
            let na = v.env.action_space().and_then(|s| s.n()).unwrap_or(1);
            let tiles: usize = l.bins.iter().product();
            return (tiles * l.tilings * na * 8) as u64;
        }
        AgentConfig::Policy(p) => return policy_bytes(v, p),
        AgentConfig::Ddpg(d) => return ddpg_bytes(v, d),
    };
    let shape = v
        .env
        .id
        .observation_space()
        .map_or_else(|| vec![1], |s| s.shape());
    let n_actions = v.env.action_space().and_then(|s| s.n()).unwrap_or(2);
    let replay = Replay::estimate_bytes(a.buffer_size, &shape, a.per.is_some());
    let input: usize = shape.iter().product();
    let params = match (a.network, shape.as_slice()) {
        (Network::Mlp, _) => {
            let mut sizes = vec![input];
            sizes.extend(&a.hidden);
            sizes.push(n_actions);
            sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum::<usize>()
        }
        (Network::NatureCnn, &[c, h, w]) => {
            Cnn::nature((c, h, w), n_actions).map_or(0, |n| n.n_params())
        }
        (Network::SmallCnn, &[c, h, w]) => {
            Cnn::small((c, h, w), n_actions).map_or(0, |n| n.n_params())
        }
        _ => 0,
    };
    // Batches of s and s' as f32, and activations of the same order as the input.
    let workspace = 4 * a.batch_size * input * 4;
    // Each stored transition sits in one cell list per tiling (its slot and list id, 8 B),
    // and each cell costs about 120 B (FIFO header and smallest allocation, count, hash
    // index entry, two sorted-order entries): bounded by one cell per entry, as in six
    // dimensions.
    let variables = v.sharing.bins.len().max(widths(v).0);
    let tilings = v.sharing.cells_per_experience(variables);
    let grid = if v.sharing.method.is_focused() {
        a.buffer_size * tilings.max(1) * 128
    } else {
        0
    };
    (replay + 5 * 4 * params + workspace + grid) as u64
}

/// Estimates the peak memory of running `variants` with `threads` trials at once.
pub fn estimate(variants: &[&Variant], threads: usize) -> MemoryEstimate {
    let trials: u64 = variants.iter().map(|v| v.trials as u64).sum();
    let concurrent_trials = (threads as u64).min(trials).max(1);
    let agents = variants.iter().map(|v| v.agents as u64).max().unwrap_or(1);
    let per_agent = variants.iter().map(|v| agent_bytes(v)).max().unwrap_or(0);
    // A result line holds its episode rewards (8 bytes each) and about 300 bytes besides.
    let results: u64 = variants
        .iter()
        .map(|v| v.trials as u64 * v.agents as u64 * (8 * v.goal.max_episodes as u64 + 300))
        .sum::<u64>()
        + trials * 32;
    let concurrent_agents = concurrent_trials * agents;
    let drivers = variants
        .iter()
        .max_by_key(|v| agent_bytes(v))
        .map_or_else(String::new, |v| {
            let keys = match &v.agent {
                AgentConfig::Dqn(a) => format!(
                    "agent.buffer_size = {}, agent.batch_size = {}, network {}, prioritized {}",
                    a.buffer_size,
                    a.batch_size,
                    serde_json::to_string(&a.network).unwrap_or_default(),
                    a.per.is_some()
                ),
                AgentConfig::Tabular(_) => "a Q table".to_string(),
                AgentConfig::Linear(_) => "tile weights".to_string(),
                AgentConfig::Policy(p) => format!(
                    "agent.hidden = {:?}, agent.n_envs = {}",
                    p.hidden, p.n_envs
                ),
                AgentConfig::Ddpg(d) => format!(
                    "agent.buffer_size = {}, agent.batch_size = {}, agent.hidden = {:?}",
                    d.buffer_size, d.batch_size, d.hidden
                ),
            };
            format!(
                "largest agent: variant `{}` ({keys}); {} trial(s) at once × {} agent(s); {} trials × \
                 goal.max_episodes kept as results",
                v.name, concurrent_trials, agents, trials
            )
        });
    MemoryEstimate {
        bytes: concurrent_agents * per_agent + results,
        per_agent,
        concurrent_agents,
        results,
        drivers,
    }
}

/// Memory the system says is available for new work (`MemAvailable` of `/proc/meminfo`).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Bytes written for people: `1.5 GB`, `320.0 MB`.
pub fn human_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else {
        format!("{:.1} MB", b / 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Experiment;

    fn exp(extra: &str) -> Experiment {
        Experiment::parse(&format!(
            "name = \"m\"\nseed = 1\ntrials = 10\nenv.id = \"CartPole-v0\"\n\
             goal = {{ window = 5, bound = 1.0, max_episodes = 100 }}\n\
             agent = {{ hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 32, eps_start = 1.0, \
             eps_final = 0.0, eps_decay_frames = 100, {extra} }}\n"
        ))
        .expect("config")
    }

    #[test]
    fn estimate_covers_the_real_buffer_and_grows_with_capacity_and_agents() {
        let small = exp("buffer_size = 20000");
        let v: Vec<&Variant> = small.variants.iter().collect();
        let e = estimate(&v, 2);
        let real = Replay::new(20_000, 4, None).memory_bytes() as u64;
        assert!(e.per_agent >= real, "{} < {real}", e.per_agent);
        assert!(e.per_agent < 2 * real + 1_000_000, "close to the real size");
        let big = exp("buffer_size = 100000000, prioritized = true");
        let vb: Vec<&Variant> = big.variants.iter().collect();
        let eb = estimate(&vb, 2);
        assert!(
            eb.bytes > 5_000_000_000,
            "1e8 PER transitions × 2 agents: {}",
            eb.bytes
        );
        assert!(
            eb.drivers.contains("agent.buffer_size = 100000000"),
            "{}",
            eb.drivers
        );
    }

    #[test]
    fn focused_grids_count_each_tiling_and_pair() {
        let with = |sharing: &str| {
            let e = Experiment::parse(&format!(
                "name = \"m\"\nseed = 1\ntrials = 1\nagents = 2\nenv.id = \"CartPole-v0\"\n\
                 goal = {{ window = 5, bound = 1.0, max_episodes = 100 }}\n\
                 agent = {{ hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 32, \
                 eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 100, buffer_size = 20000 }}\n\
                 sharing = {sharing}\n"
            ))
            .expect("config");
            let v: Vec<&Variant> = e.variants.iter().collect();
            estimate(&v, 1).per_agent
        };
        let naive = with("{ method = \"naive\" }");
        let grid = with("{ method = \"focused\" }");
        let pairwise = with("{ method = \"focused\", occupancy = \"pairwise\" }");
        // One tiling; CartPole's 4 variables make 6 pairs.
        assert_eq!(grid - naive, 20_000 * 128);
        assert_eq!(pairwise - naive, 6 * 20_000 * 128);
    }
}
