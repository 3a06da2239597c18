//! How much memory a run will take, estimated from the config before anything is
//! allocated, and how much the machine has.
//!
//! Invariant: the estimate is an upper bound for the replay buffers (their full capacity)
//! and the results kept in memory (every episode at the cap), so a run it admits does not
//! run out for those reasons.

use super::config::Variant;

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

/// Bytes of one agent of `v`, as its learner family estimates them.
fn agent_bytes(v: &Variant) -> u64 {
    // A team's largest member.
    v.agent_views()
        .iter()
        .map(|a| a.agent.settings().memory_bytes(&a.facts()))
        .max()
        .unwrap_or(0)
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
            let keys = v.agent.settings().memory_drivers();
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
pub(crate) fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// What is left under this process's address-space limit (`ulimit -v`, RLIMIT_AS): the
/// limit of `/proc/self/limits` less the `VmSize` of `/proc/self/status`.
fn address_space_left() -> Option<u64> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft = line.split_whitespace().nth(3)?;
    let limit: u64 = soft.parse().ok()?; // "unlimited" does not parse: no bound
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let vm_kib: u64 = status
        .lines()
        .find(|l| l.starts_with("VmSize:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(limit.saturating_sub(vm_kib * 1024))
}

/// What is left under the cgroup's memory limit (v2 `memory.max` less `memory.current`,
/// or v1 `memory.limit_in_bytes` less `memory.usage_in_bytes`).
fn cgroup_left() -> Option<u64> {
    let read = |p: &str| -> Option<u64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
    let (max, used) = match read("/sys/fs/cgroup/memory.max") {
        Some(m) => (m, read("/sys/fs/cgroup/memory.current").unwrap_or(0)),
        None => (
            read("/sys/fs/cgroup/memory/memory.limit_in_bytes")?,
            read("/sys/fs/cgroup/memory/memory.usage_in_bytes").unwrap_or(0),
        ),
    };
    // v1 writes "no limit" as a number near 2^63.
    (max < 1 << 60).then(|| max.saturating_sub(used))
}

/// The memory a run may still take: the smallest of what the system has available, what
/// the address-space limit leaves and what the cgroup's limit leaves, with where it comes
/// from (`None` where the system reports none of them).
pub fn memory_bound() -> Option<(u64, &'static str)> {
    [
        available_memory().map(|b| (b, "the memory this machine has available")),
        address_space_left().map(|b| {
            (
                b,
                "what this process's address-space limit (ulimit -v) leaves",
            )
        }),
        cgroup_left().map(|b| (b, "what the cgroup's memory limit (memory.max) leaves")),
    ]
    .into_iter()
    .flatten()
    .min_by_key(|(b, _)| *b)
}

/// Bytes written for people: `1.5 GB`, `320.0 MB`.
pub(crate) fn human_bytes(b: u64) -> String {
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
    use crate::replay::Replay;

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
