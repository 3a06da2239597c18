//! Figures of sharing: Focused ES rounds (and the Python peer of one), the occupancy
//! measures, a whole shared trial, and 64 agents.

use maces::agent::{DqnAgent, Learner};
use maces::env::Env;
use maces::stats::quantile;
use std::time::Instant;

pub(crate) const FOCUSED: &str = r#"
name = "bench"
seed = 1
trials = 8
agents = 2
[env]
id = "CartPole-v0"
[goal]
window = 10
bound = 199.0
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
[sharing]
method = "focused"
kappa = 128
zeta = 10
"#;

/// Agent `i` of the bench's Focused ES variant with its grid, its buffer filled by
/// learning (`fill`) or empty, and its sharing state.
pub(crate) fn focused_peer(
    v: &maces::experiment::Variant,
    i: usize,
    fill: bool,
) -> (maces::sharing::PeerState, DqnAgent) {
    use maces::agent::play_episode;
    use maces::experiment::{agent_seeds, sharing_grid};
    use maces::sharing::Sharer;
    let Some(dqn) = v.agent.get::<maces::agent::DqnConfig>() else {
        unreachable!("the embedded bench config is a DQN one");
    };
    let seeds = agent_seeds(1, v, 0, i);
    let Ok(mut env) = maces::experiment::builtin_envs()(v, seeds.environment) else {
        unreachable!("the bench configs use built-in environments");
    };
    let space = env.observation_space();
    let actions = env.action_space();
    let (Ok(mut a), Ok(grid)) = (
        DqnAgent::new(dqn.clone(), &space, &actions, seeds),
        sharing_grid(&v.sharing, &space, actions.n().unwrap_or(1)),
    ) else {
        unreachable!("the bench configs fit their environments");
    };
    a.set_id(i as u8);
    a.keep_grid(grid);
    let mut seed = Some(seeds.environment);
    while fill && a.replay().len() < dqn.buffer_size {
        play_episode(&mut env, &mut a, seed.take(), None);
    }
    (maces::sharing::PeerState::new(i as u8, 100 + i as u64), a)
}

/// Two-agent Focused ES on Acrobot-v1 (6 variables) with each occupancy measure.
pub(crate) const MEASURES: &str = r#"
name = "bench-measures"
seed = 1
trials = 1
agents = 2
[env]
id = "Acrobot-v1"
[goal]
window = 10
bound = -100.0
max_episodes = 1000
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 20000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 4000
[sharing]
method = "focused"
kappa = 128
zeta = 10
[[variants]]
name = "grid"
[[variants]]
name = "simhash8"
sharing = { method = "focused", occupancy = "simhash", hash_bits = 8 }
[[variants]]
name = "pairwise10"
sharing = { method = "focused", occupancy = "pairwise" }
"#;

/// Median µs of a Focused ES round between two Acrobot agents with full 20000-transition
/// buffers, per occupancy measure (grid, SimHash 8 bits, pairwise 10 bins).
pub fn bench_measures(rounds: usize) -> Vec<(String, f64)> {
    let Ok(exp) = maces::experiment::Experiment::parse(MEASURES) else {
        unreachable!("the embedded measures config is valid");
    };
    exp.variants
        .iter()
        .map(|v| (v.name.clone(), bench_focused_round_of(v, rounds, false)))
        .collect()
}

/// The bench's two-agent Focused ES experiment (CartPole-v0, κ = 128, ζ = 10).
pub(crate) fn focused_experiment() -> maces::experiment::Experiment {
    match maces::experiment::Experiment::parse(FOCUSED) {
        Ok(e) => e,
        Err(e) => unreachable!("the embedded bench config is valid: {e}"),
    }
}

pub(crate) fn focused_variant() -> maces::experiment::Variant {
    match maces::experiment::Experiment::parse(FOCUSED) {
        Ok(e) => e.variants[0].clone(),
        Err(e) => unreachable!("the embedded bench config is valid: {e}"),
    }
}

/// Median µs of a Focused ES round between two agents whose 20000-transition buffers are
/// full (filled by learning agents, so the grids hold realistic coverage), κ = 128:
/// requests, answers and inboxes stored. With `cold`, the second agent's buffer is empty,
/// so every experience of the first is a candidate (the worst case for a teacher).
pub fn bench_focused_round(rounds: usize, cold: bool) -> f64 {
    bench_focused_round_of(&focused_variant(), rounds, cold)
}

/// [`bench_focused_round`] for the agents of variant `v`.
pub fn bench_focused_round_of(v: &maces::experiment::Variant, rounds: usize, cold: bool) -> f64 {
    quantile(&focused_rounds(v, rounds, cold), 0.5)
}

/// µs of each of `rounds` consecutive Focused ES rounds between two agents of `v`.
pub fn focused_rounds(v: &maces::experiment::Variant, rounds: usize, cold: bool) -> Vec<f64> {
    use maces::sharing::{PeerState, Sharer, share_round};
    let make = |i: usize, fill: bool| focused_peer(v, i, fill);
    let mut peers: Vec<(PeerState, DqnAgent)> =
        (0..2).map(|i| make(i, !(cold && i == 1))).collect();
    let mut board = maces::sharing::InProcessBoard::default();
    let mut us = Vec::new();
    for r in 0..rounds {
        if cold {
            // Keep the requester cold: answer against an empty explored set every round.
            peers[1] = make(1, false);
        }
        let mut refs: Vec<(&mut PeerState, &mut dyn Sharer)> = peers
            .iter_mut()
            .map(|(p, a)| (p, a as &mut dyn Sharer))
            .collect();
        let t = Instant::now();
        if let Err(e) = share_round(&v.sharing, &mut refs, &mut board, r as u64) {
            unreachable!("in-process board failed: {e}");
        }
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    us
}

/// Fraction of wall time that two-agent Focused ES trials spend sharing.
pub fn bench_sharing_share(trials: usize) -> f64 {
    let v = focused_variant();
    let (mut share, mut wall) = (0.0, 0.0);
    for t in 0..trials {
        let Ok(rs) = maces::experiment::run_trial(1, &v, t) else {
            unreachable!("the embedded bench config runs in memory");
        };
        share += rs[0].sharing_wall_s;
        wall += rs[0].wall_s;
    }
    share / wall
}

/// What one multi-agent trial of [`bench_agents`] measured.
#[derive(Debug, Clone, Copy)]
pub struct TeamRun {
    /// µs of wall time per agent env step.
    pub us_per_agent_step: f64,
    /// Share of the wall time spent sharing.
    pub sharing_share: f64,
    /// Wall seconds of the trial.
    pub wall_s: f64,
    /// Experiences the agents sent one another (every teacher's total).
    pub shared: u64,
    /// Agent env steps (every agent's total).
    pub steps: u64,
}

impl TeamRun {
    /// µs per agent env step outside the sharing stages (acting and learning).
    pub fn learning_us_per_agent_step(&self) -> f64 {
        self.us_per_agent_step * (1.0 - self.sharing_share)
    }
}

/// One 64-agent Focused ES trial of the bench config (CartPole-v0, `episodes` episodes per
/// agent) in a pool of `threads` threads, or (`share` false) the same 64 agents learning
/// without sharing.
pub fn bench_agents64(threads: usize, episodes: usize, share: bool) -> TeamRun {
    bench_agents(64, threads, episodes, share)
}

/// [`bench_agents64`] with `agents` agents.
pub fn bench_agents(agents: usize, threads: usize, episodes: usize, share: bool) -> TeamRun {
    let mut v = focused_variant();
    if !share {
        v.sharing.method = maces::sharing::ShareMethod::None;
    }
    v.agents = agents;
    v.goal.max_episodes = episodes;
    v.goal.window = v.goal.window.min(episodes);
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(threads).build() else {
        unreachable!("a thread pool of 1 or 2 threads can be built");
    };
    let Ok(rs) = pool.install(|| maces::experiment::run_trial(1, &v, 0)) else {
        unreachable!("the embedded bench config runs in memory");
    };
    let steps: u64 = rs.iter().map(|r| r.steps).sum();
    let wall = rs[0].wall_s;
    TeamRun {
        us_per_agent_step: wall * 1e6 / steps as f64,
        sharing_share: rs[0].sharing_wall_s / wall,
        wall_s: wall,
        shared: rs.iter().map(|r| r.experiences_sent).sum(),
        steps,
    }
}

/// The team sizes of [`sharing_scaling`].
pub const SCALING_AGENTS: [usize; 4] = [2, 10, 32, 64];

/// Sharing's cost as a team grows: one Focused ES trial of the bench config per size in
/// [`SCALING_AGENTS`], one thread, `episodes` episodes per agent.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ScalingRow {
    /// Agents in the trial.
    pub agents: usize,
    /// µs of wall time per agent env step.
    pub us_per_agent_step: f64,
    /// µs of that spent sharing (the trial's sharing wall time over its agent env steps).
    pub sharing_us_per_agent_step: f64,
    /// Experiences sent per agent env step: how much the team shared.
    pub shared_per_agent_step: f64,
    /// ns of sharing per experience sent: what moving one costs (requests, draws, copies,
    /// stores), whatever how many are moved.
    pub sharing_ns_per_experience: f64,
}

impl ScalingRow {
    /// The row of one trial of `agents` agents.
    fn of(agents: usize, run: &TeamRun) -> Self {
        let sharing_us_per_agent_step = run.us_per_agent_step * run.sharing_share;
        let shared_per_agent_step = run.shared as f64 / run.steps as f64;
        ScalingRow {
            agents,
            us_per_agent_step: run.us_per_agent_step,
            sharing_us_per_agent_step,
            shared_per_agent_step,
            sharing_ns_per_experience: 1e3 * sharing_us_per_agent_step / shared_per_agent_step,
        }
    }
}

/// One [`ScalingRow`] per size of [`SCALING_AGENTS`]; the 64-agent row is `at_64`, the
/// one-thread [`bench_agents64`] trial the caller has already measured, so it is not run
/// twice.
pub fn sharing_scaling(episodes: usize, at_64: &TeamRun) -> Vec<ScalingRow> {
    SCALING_AGENTS
        .iter()
        .map(|&agents| match agents {
            64 => ScalingRow::of(agents, at_64),
            _ => ScalingRow::of(agents, &bench_agents(agents, 1, episodes, true)),
        })
        .collect()
}

/// The largest growth of sharing's cost per agent step per agent from one team size to
/// the next: at most 1 when the cost grows at most linearly with the number of agents
/// between every two sizes measured.
pub fn scaling_growth(rows: &[ScalingRow]) -> Option<f64> {
    largest_growth(rows, |r| r.sharing_us_per_agent_step / r.agents as f64)
}

/// The largest growth of the cost of one shared experience from one team size to the
/// next: at most 1 when moving an experience costs no more in a larger team, so that
/// sharing's cost grows with the team only through how much it shares.
pub fn experience_cost_growth(rows: &[ScalingRow]) -> Option<f64> {
    largest_growth(rows, |r| r.sharing_ns_per_experience)
}

/// The largest ratio of `f` between one row and the next (a row where `f` is not positive
/// and finite takes part in no ratio).
fn largest_growth(rows: &[ScalingRow], f: impl Fn(&ScalingRow) -> f64) -> Option<f64> {
    rows.windows(2)
        .filter(|w| f(&w[0]) > 0.0 && w.iter().all(|r| f(r).is_finite()))
        .map(|w| f(&w[1]) / f(&w[0]))
        .reduce(f64::max)
}

/// The scaling rows as text, one line per size.
pub fn scaling_lines(rows: &[ScalingRow]) -> String {
    rows.iter()
        .map(|r| {
            format!(
                "  {:>2} agents: {:.2} µs per agent step, {:.2} of them sharing ({:.3} per \
                 agent); {:.1} experiences sent per agent step, {:.0} ns of sharing each\n",
                r.agents,
                r.us_per_agent_step,
                r.sharing_us_per_agent_step,
                r.sharing_us_per_agent_step / r.agents as f64,
                r.shared_per_agent_step,
                r.sharing_ns_per_experience
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(cost: impl Fn(f64) -> f64) -> Vec<ScalingRow> {
        SCALING_AGENTS
            .iter()
            .map(|&agents| ScalingRow {
                agents,
                us_per_agent_step: 1.0 + cost(agents as f64),
                sharing_us_per_agent_step: cost(agents as f64),
                shared_per_agent_step: 1.0,
                sharing_ns_per_experience: 1e3 * cost(agents as f64),
            })
            .collect()
    }

    #[test]
    fn a_row_splits_sharing_into_how_much_and_what_each_costs() {
        // 4 µs per agent step, a quarter of it sharing, 500 experiences over 1000 steps.
        let run = TeamRun {
            us_per_agent_step: 4.0,
            sharing_share: 0.25,
            wall_s: 0.004,
            shared: 500,
            steps: 1000,
        };
        let r = ScalingRow::of(8, &run);
        assert_eq!(r.sharing_us_per_agent_step, 1.0);
        assert_eq!(r.shared_per_agent_step, 0.5);
        assert_eq!(r.sharing_ns_per_experience, 2000.0);
        assert_eq!(run.learning_us_per_agent_step(), 3.0);
    }

    #[test]
    fn experience_cost_growth_sees_the_cost_of_one_experience_only() {
        // Sharing per agent step quadruples per doubling of the team because twice as much
        // is shared per agent each time; each experience costs the same: growth 1.
        let mut rs = rows(|n| 0.01 * n * n);
        for r in &mut rs {
            r.shared_per_agent_step = 0.1 * (r.agents * r.agents) as f64;
            r.sharing_ns_per_experience =
                1e3 * r.sharing_us_per_agent_step / r.shared_per_agent_step;
        }
        assert!(scaling_growth(&rs).expect("rows") > 1.0);
        let g = experience_cost_growth(&rs).expect("rows");
        assert!((g - 1.0).abs() < 1e-12, "{g}");
        // An experience costing 1.5× from 32 agents to 64 is reported.
        rs[3].sharing_ns_per_experience *= 1.5;
        let g = experience_cost_growth(&rs).expect("rows");
        assert!((g - 1.5).abs() < 1e-12, "{g}");
        // A team that sent nothing (∞ ns per experience) takes part in no ratio.
        rs[1].sharing_ns_per_experience = f64::INFINITY;
        assert!((experience_cost_growth(&rs).expect("rows") - 1.5).abs() < 1e-12);
    }

    #[test]
    fn growth_is_one_for_linear_cost_and_names_the_worst_step() {
        let linear = scaling_growth(&rows(|n| 0.05 * n)).expect("rows");
        assert!((linear - 1.0).abs() < 1e-12, "{linear}");
        // Quadratic per agent step: per agent it grows as n, so 10 over 2 is the worst (5).
        let quadratic = scaling_growth(&rows(|n| 0.01 * n * n)).expect("rows");
        assert!((quadratic - 5.0).abs() < 1e-12, "{quadratic}");
        // Linear up to 32, then doubling per agent: that step is the one reported.
        let jump = scaling_growth(&rows(|n| if n > 32.0 { 0.1 * n } else { 0.05 * n }));
        assert!((jump.expect("rows") - 2.0).abs() < 1e-12);
        assert_eq!(scaling_growth(&rows(|_| 0.0)), None);
    }
}
