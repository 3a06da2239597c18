//! Why does DQN learn Find the Goal slowly? Trains one agent of a Table 6.4 variant on its
//! room, exactly as a trial does (same config, seeds from `maces::experiment::agent_seeds`),
//! and after every episode measures, without touching the agent's streams:
//! - the greedy policy (ε = 0) from 15 fixed evaluation starts: how often it reaches the goal
//!   within 15 actions (the 0.35 bound's budget) and its mean length when it does;
//! - on every state of the optimal (oracle) path from those starts: how often the greedy
//!   action is an optimal one, and the Q-value error |Q(s, a*) − Q*(s, a*)| against the exact
//!   optimum (−0.01 per action, +0.5 at the goal, discounted by γ);
//! - the share of goal transitions among the stored ones.
//!
//! Run: `cargo run --release --example find_goal_probe -- [CONFIG] [VARIANT] [EPISODES] [TRIAL]`
//! (defaults: experiments/table-6.4-small.toml, dqn-pr, 100, 0).
use maces::agent::{DqnAgent, Learner};
use maces::env::{Env, FindTheGoal, FindTheGoalConfig, FrameStack};
use maces::experiment::{Experiment, agent_seeds};
use maces::nn::{LANES, QNet};

const EVAL_STARTS: u64 = 15;
const BUDGET: usize = 15;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map_or("experiments/table-6.4-small.toml", |s| s);
    let name = args.get(1).map_or("dqn-pr", |s| s);
    let episodes: usize = args.get(2).map_or(Ok(100), |s| s.parse())?;
    let trial: usize = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let exp = Experiment::parse(&std::fs::read_to_string(path)?)?;
    let v = exp
        .variants
        .iter()
        .find(|v| v.name == name)
        .ok_or_else(|| format!("no variant {name} in {path}"))?;
    let cfg = v
        .agent
        .get::<maces::agent::DqnConfig>()
        .ok_or("the probe needs a DQN variant")?
        .clone();
    let limit = v.env.max_episode_steps;
    let default = FindTheGoalConfig::default();
    let room = FindTheGoalConfig {
        layout: v.env.layout.unwrap_or_default(),
        max_steps: limit.unwrap_or(default.max_steps),
        ..default
    };
    let seeds = agent_seeds(exp.seed, v, trial, 0);
    let mut env = v
        .env
        .id
        .make_with(&v.env.options(), limit, seeds.environment)?
        .ok_or("a built-in environment")?;
    let mut agent = DqnAgent::new(
        cfg.clone(),
        &env.observation_space(),
        &env.action_space(),
        seeds,
    )?;
    let probes = oracle_probes(room, cfg.gamma);
    println!(
        "{} / {name}, trial {trial}: {} evaluation starts, {} oracle-path states",
        exp.name,
        EVAL_STARTS,
        probes.len()
    );
    println!(
        "episode  steps  return      ε  updates  goal-share  greedy≤{BUDGET}  greedy-len  agrees  |Q−Q*|  Q(start)  Q*(start)"
    );
    let (mut stored, mut goals) = (0usize, 0usize);
    for episode in 1..=episodes {
        let mut obs = env
            .reset((episode == 1).then_some(seeds.environment))
            .to_vec();
        let (mut ret, mut steps) = (0.0, 0);
        loop {
            let step = env.step(agent.act(&obs));
            agent.observe(&obs, &step);
            ret += step.reward;
            steps += 1;
            stored += 1;
            goals += usize::from(step.terminated);
            if step.done() {
                break;
            }
            obs.copy_from_slice(step.obs);
        }
        agent.end_episode();
        let ev = evaluate(&agent, room, &probes);
        let share = goals as f64 / stored.min(cfg.buffer_size) as f64;
        println!(
            "{episode:7} {steps:6} {ret:7.2} {:6.3} {:8} {share:11.4} {:10.0}% {:11.1} {:6.0}% {:7.3} {:9.3} {:10.3}",
            agent.epsilon(),
            agent.updates(),
            100.0 * ev.success,
            ev.mean_len,
            100.0 * ev.agree,
            ev.q_err,
            ev.q_start,
            ev.q_star_start,
        );
    }
    Ok(())
}

/// One state on an oracle path: its observation, the optimal actions' index and Q*.
struct Probe {
    obs: Vec<f32>,
    action: usize,
    q_star: f64,
    start: bool,
}

fn stacked(room: FindTheGoalConfig, seed: u64) -> FrameStack<FindTheGoal> {
    let mut e = FrameStack::new(FindTheGoal::new(seed, room), 4);
    e.reset(Some(seed));
    e
}

/// The states along the oracle's path from each evaluation start, with Q*(s, a*).
fn oracle_probes(room: FindTheGoalConfig, gamma: f64) -> Vec<Probe> {
    let mut out = Vec::new();
    for seed in 0..EVAL_STARTS {
        let mut e = stacked(room, 1_000 + seed);
        let plan = e.inner().oracle_plan().unwrap_or_default();
        for (i, &a) in plan.iter().enumerate() {
            let left = plan.len() - i;
            let q_star = (0..left).map(|k| -0.01 * gamma.powi(k as i32)).sum::<f64>()
                + 0.5 * gamma.powi(left as i32 - 1);
            out.push(Probe {
                obs: e.obs().to_vec(),
                action: a,
                q_star,
                start: i == 0,
            });
            e.step(maces::env::Action::Discrete(a));
        }
    }
    out
}

struct Eval {
    success: f64,
    mean_len: f64,
    agree: f64,
    q_err: f64,
    q_start: f64,
    q_star_start: f64,
}

/// Greedy rollouts from the evaluation starts and Q-values on the oracle-path states.
fn evaluate(agent: &DqnAgent, room: FindTheGoalConfig, probes: &[Probe]) -> Eval {
    let mut learner = agent.learner().clone();
    let (mut wins, mut len) = (0usize, 0usize);
    for seed in 0..EVAL_STARTS {
        let mut e = stacked(room, 1_000 + seed);
        let mut obs = e.obs().to_vec();
        for t in 1..=BUDGET {
            let step = e.step(maces::env::Action::Discrete(learner.greedy(&obs)));
            if step.terminated {
                wins += 1;
                len += t;
                break;
            }
            obs.copy_from_slice(step.obs);
        }
    }
    let na = QNet::<f32>::output_dim(&learner.net);
    let mut ws = <maces::nn::AnyNet as QNet<f32>>::Work::default();
    let (mut agree, mut err, mut q0, mut q0s, mut n0) = (0usize, 0.0, 0.0, 0.0, 0usize);
    for p in probes {
        let out = learner
            .net
            .forward_no_grad(&learner.online, &p.obs, 1, LANES, &mut ws);
        let q: Vec<f64> = (0..na).map(|a| f64::from(out[a * LANES])).collect();
        let best = q.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        // The oracle's action is one optimal action; a tie in Q* (two equal turns) is rare.
        agree += usize::from(q[p.action] >= best);
        err += (q[p.action] - p.q_star).abs();
        if p.start {
            q0 += best;
            q0s += p.q_star;
            n0 += 1;
        }
    }
    Eval {
        success: wins as f64 / EVAL_STARTS as f64,
        mean_len: if wins > 0 {
            len as f64 / wins as f64
        } else {
            f64::NAN
        },
        agree: agree as f64 / probes.len().max(1) as f64,
        q_err: err / probes.len().max(1) as f64,
        q_start: q0 / n0.max(1) as f64,
        q_star_start: q0s / n0.max(1) as f64,
    }
}
