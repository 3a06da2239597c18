//! Tabular TD control learns what theory says it must: optimal policies on FrozenLake and
//! Taxi (checked by exact policy evaluation on the transition model), and Sutton & Barto's
//! Example 6.6 on CliffWalking (Sarsa safe, Q-learning along the cliff).

mod common;

use maces::agent::{
    Importance, Learner, StepSize, TabularAgent, TabularConfig, TdRule, play_episode,
};
use maces::env::{Env, FROZEN_LAKE_4X4, FROZEN_LAKE_8X8, TimeLimit, ToyText};

fn cfg(rule: TdRule, alpha: f64, gamma: f64, eps: (f64, f64, u64)) -> TabularConfig {
    TabularConfig {
        rule,
        alpha,
        step_size: StepSize::Constant,
        gamma,
        eps_start: eps.0,
        eps_final: eps.1,
        eps_decay_frames: eps.2,
        initial_q: 0.0,
        timeout_is_terminal: false,
        n: 1,
        first_visit: false,
        importance: Importance::None,
        buffer_size: 0,
    }
}

/// Trains on `env` for `episodes` episodes (cut at `limit` steps); returns the learner and
/// every episode's return.
fn train(
    env: &ToyText,
    c: TabularConfig,
    episodes: usize,
    limit: Option<usize>,
    seed: u64,
) -> (TabularAgent, Vec<f64>) {
    let mut agent =
        TabularAgent::new(c, &env.observation_space(), &env.action_space(), seed).expect("spaces");
    let mut e: Box<dyn Env> = match limit {
        Some(l) => Box::new(TimeLimit::new(env.clone(), l)),
        None => Box::new(env.clone()),
    };
    let returns = (0..episodes)
        .map(|k| play_episode(&mut e, &mut agent, (k == 0).then_some(seed), None).reward)
        .collect();
    (agent, returns)
}

/// Expected discounted return from the initial distribution: of the learned greedy policy,
/// and the optimum.
fn start_values(env: &ToyText, agent: &TabularAgent, gamma: f64) -> (f64, f64) {
    let na = env.model()[0].len();
    let q = env.optimal_q(gamma, 1e-12);
    let v_star: Vec<f64> = q
        .chunks(na)
        .map(|r| r.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .collect();
    let v_pi = env.evaluate_policy(&agent.greedy_policy(), gamma, 1e-12);
    let isd = env.initial_distribution();
    let dot = |v: &[f64]| v.iter().zip(isd).map(|(a, b)| a * b).sum::<f64>();
    (dot(&v_pi), dot(&v_star))
}

#[test]
fn value_iteration_agrees_with_hand_computed_values() {
    // Non-slippery 4×4: the goal is 6 moves away, reward 1 on arrival: V*(start) = γ⁵.
    let env = ToyText::frozen_lake(&FROZEN_LAKE_4X4, false, 0).expect("map");
    let q = env.optimal_q(0.9, 1e-12);
    let v0 = q[0..4].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!((v0 - 0.9f64.powi(5)).abs() < 1e-9, "{v0}");
}

/// The project's value iteration and policy evaluation against an independent solver:
/// `toytext_optimal.json` holds Q* from NumPy value iteration on Gymnasium's own `P` and
/// V^π of π(s) = s mod |A| from an exact linear solve (`scripts/gen_value_iteration_fixture.py`).
#[test]
fn value_iteration_and_policy_evaluation_match_an_independent_solver() {
    let fx = common::load_fixture("toytext_optimal.json");
    let cases = fx["cases"].as_array().expect("cases");
    assert!(!cases.is_empty());
    for c in cases {
        let id = c["env_id"].as_str().expect("env_id");
        let slippery = c["kwargs"]["is_slippery"].as_bool();
        let env = match (id, slippery) {
            ("FrozenLake-v1", s) => ToyText::frozen_lake(&FROZEN_LAKE_4X4, s.unwrap_or(true), 0),
            ("FrozenLake8x8-v1", s) => ToyText::frozen_lake(&FROZEN_LAKE_8X8, s.unwrap_or(true), 0),
            ("Taxi-v4", _) => Ok(ToyText::taxi(0)),
            ("CliffWalking-v1", Some(true)) => Ok(ToyText::cliff_walking_slippery(0)),
            ("CliffWalking-v1", _) => Ok(ToyText::cliff_walking(0)),
            (other, _) => panic!("unexpected env {other}"),
        }
        .expect("map");
        let gamma = c["gamma"].as_f64().expect("gamma");
        let what = format!("{id} {} γ {gamma}", c["kwargs"]);
        let (n, m) = (env.model().len(), env.model()[0].len());
        assert_eq!(n as u64, c["n_states"].as_u64().expect("n"), "{what}");
        assert_eq!(m as u64, c["n_actions"].as_u64().expect("m"), "{what}");
        let want_q = common::f64s(&c["q_star"]);
        let q = env.optimal_q(gamma, 1e-13);
        assert_eq!(q.len(), want_q.len(), "{what}: Q* size");
        for (i, (g, w)) in q.iter().zip(&want_q).enumerate() {
            assert!(
                (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                "{what}: Q*[{}][{}] {g} vs {w}",
                i / m,
                i % m
            );
        }
        let pi: Vec<usize> = (0..n).map(|s| s % m).collect();
        let want_v = common::f64s(&c["v_pi"]);
        let v = env.evaluate_policy(&pi, gamma, 1e-13);
        assert_eq!(v.len(), want_v.len(), "{what}: V^π size");
        for (s, (g, w)) in v.iter().zip(&want_v).enumerate() {
            assert!(
                (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                "{what}: V^π[{s}] {g} vs {w}"
            );
        }
    }
}

#[test]
fn q_learning_finds_the_optimal_policy_on_deterministic_frozen_lake() {
    let env = ToyText::frozen_lake(&FROZEN_LAKE_4X4, false, 0).expect("map");
    let c = cfg(TdRule::QLearning, 0.5, 0.95, (1.0, 0.05, 5000));
    let (agent, _) = train(&env, c, 2000, Some(100), 1);
    let (pi, star) = start_values(&env, &agent, 0.95);
    assert!((pi - star).abs() < 1e-9, "greedy {pi} vs optimal {star}");
}

#[test]
fn q_learning_finds_the_optimal_policy_on_slippery_frozen_lake() {
    let env = ToyText::frozen_lake(&FROZEN_LAKE_4X4, true, 0).expect("map");
    // A small constant step size: 1/N(s, a) converges far too slowly for Q-learning here.
    let c = cfg(TdRule::QLearning, 0.03, 0.95, (1.0, 0.1, 500_000));
    let (agent, _) = train(&env, c, 200_000, Some(100), 2);
    let (pi, star) = start_values(&env, &agent, 0.95);
    assert!(pi >= star - 1e-6, "greedy {pi} vs optimal {star}");
}

#[test]
fn q_learning_finds_the_optimal_policy_on_taxi() {
    let env = ToyText::taxi(0);
    let c = cfg(TdRule::QLearning, 0.5, 0.95, (1.0, 0.1, 300_000));
    let (agent, _) = train(&env, c, 20_000, Some(200), 3);
    let (pi, star) = start_values(&env, &agent, 0.95);
    assert!((pi - star).abs() < 1e-6, "greedy {pi} vs optimal {star}");
}

/// States the greedy policy visits from the start of CliffWalking (at most 100).
fn greedy_path(env: &ToyText, agent: &TabularAgent) -> Vec<usize> {
    let policy = agent.greedy_policy();
    let mut s = 36;
    let mut path = vec![s];
    for _ in 0..100 {
        let o = env.model()[s][policy[s]][0];
        s = o.next;
        path.push(s);
        if o.terminated {
            break;
        }
    }
    path
}

#[test]
fn cliff_walking_sarsa_is_safe_and_q_learning_walks_the_edge() {
    let env = ToyText::cliff_walking(0);
    let run = |rule| train(&env, cfg(rule, 0.5, 1.0, (0.1, 0.1, 1)), 500, None, 4);
    let (sarsa, sarsa_returns) = run(TdRule::Sarsa);
    let (q, q_returns) = run(TdRule::QLearning);
    let (ps, pq) = (greedy_path(&env, &sarsa), greedy_path(&env, &q));
    assert_eq!(
        pq.last(),
        Some(&47),
        "Q-learning's greedy path reaches the goal"
    );
    assert_eq!(ps.last(), Some(&47), "Sarsa's greedy path reaches the goal");
    assert_eq!(
        pq.len() - 1,
        13,
        "Q-learning takes the 13-step path along the cliff: {pq:?}"
    );
    assert!(
        pq.iter().filter(|s| (24..36).contains(*s)).count() >= 12,
        "{pq:?}"
    );
    assert!(
        ps.len() - 1 > 13,
        "Sarsa takes a longer, safer path: {ps:?}"
    );
    assert!(
        !ps.iter().any(|s| (25..35).contains(s)),
        "Sarsa keeps off the cliff's edge: {ps:?}"
    );
    let mean = |r: &[f64]| r[100..500].iter().sum::<f64>() / 400.0;
    let (ms, mq) = (mean(&sarsa_returns), mean(&q_returns));
    assert!(
        ms > mq,
        "online return, episodes 100–500: Sarsa {ms:.1} vs Q-learning {mq:.1}"
    );
    eprintln!("CliffWalking online return 100–500: Sarsa {ms:.1}, Q-learning {mq:.1}");
}

#[test]
fn expected_sarsa_learns_and_sarsa_takes_the_action_it_bootstrapped_on() {
    let env = ToyText::frozen_lake(&FROZEN_LAKE_4X4, false, 0).expect("map");
    let c = cfg(TdRule::ExpectedSarsa, 0.5, 0.95, (1.0, 0.05, 5000));
    let (agent, returns) = train(&env, c, 2000, Some(100), 5);
    let (pi, star) = start_values(&env, &agent, 0.95);
    assert!((pi - star).abs() < 1e-9, "greedy {pi} vs optimal {star}");
    assert!(
        returns[1500..].iter().sum::<f64>() > 400.0,
        "mostly solved late on"
    );
    // The same seed gives the same learner.
    let again = train(
        &env,
        cfg(TdRule::ExpectedSarsa, 0.5, 0.95, (1.0, 0.05, 5000)),
        2000,
        Some(100),
        5,
    )
    .0;
    assert_eq!(agent.q_table(), again.q_table());
    assert_eq!(agent.counters(), again.counters());
}

const TABULAR: &str = r#"
name = "tab"
seed = 3
trials = 4
algorithm = "q_learning"
env.id = "FrozenLake-v1"
env.is_slippery = false
goal = { window = 10, bound = 0.9, max_episodes = 2000 }
agent = { alpha = 0.5, gamma = 0.95, eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 3000 }
"#;

#[test]
fn tabular_variants_run_through_the_runner_whatever_the_threads() {
    use maces::experiment::{Experiment, Runner, TrialResult};
    let exp = Experiment::parse(TABULAR).expect("config");
    let strip = |r: Vec<TrialResult>| {
        r.iter()
            .map(TrialResult::without_timing)
            .collect::<Vec<_>>()
    };
    let one = strip(Runner::new(&exp).threads(1).run().expect("run"));
    let two = strip(Runner::new(&exp).threads(2).run().expect("run"));
    assert!(one == two, "thread-count independent");
    assert!(
        one.iter().all(|r| r.solved && r.updates == r.steps),
        "{one:?}"
    );
    // The resolved config writes back and parses to itself.
    let again = Experiment::parse(&exp.to_toml().expect("toml")).expect("parses");
    assert!(again == exp);
}

#[test]
fn tabular_keys_are_checked_like_the_rest() {
    use maces::experiment::Experiment;
    let refuse = |text: String, want: &str| {
        let e = Experiment::parse(&text).expect_err(want);
        assert!(e.to_string().contains(want), "{want}: {e}");
    };
    refuse(TABULAR.replace("alpha = 0.5", "lr = 0.5"), "lr");
    refuse(TABULAR.replace("alpha = 0.5, ", ""), "agent.alpha");
    refuse(
        TABULAR.replace("alpha = 0.5", "alpha = 0.5, step_size = \"inverse_count\""),
        "agent.alpha",
    );
    refuse(TABULAR.replace("alpha = 0.5", "alpha = 1.5"), "agent.alpha");
    refuse(
        TABULAR.replace("\"q_learning\"", "\"monte_carlo_tree\""),
        "algorithm",
    );
    refuse(
        TABULAR
            .replace("FrozenLake-v1", "CartPole-v0")
            .replace("env.is_slippery = false\n", ""),
        "Discrete",
    );
    refuse(
        TABULAR.replace("FrozenLake-v1", "Taxi-v4"),
        "env.is_slippery",
    );
    refuse(
        TABULAR.replace("env.is_slippery = false", "env.map = [\"SFX\", \"FFG\"]"),
        "env.map",
    );
    refuse(
        format!("{TABULAR}sharing = {{ method = \"focused\" }}\n"),
        "agent.buffer_size",
    );
    refuse(
        TABULAR.replace("alpha = 0.5", "alpha = 0.5, n = 3"),
        "agent.n",
    );
    let tree = TABULAR.replace("\"q_learning\"", "\"tree_backup\"");
    refuse(tree.clone(), "agent.n");
    refuse(tree.replace("alpha = 0.5", "alpha = 0.5, n = 0"), "agent.n");
    assert!(Experiment::parse(&tree.replace("alpha = 0.5", "alpha = 0.5, n = 3")).is_ok());
    let mc = TABULAR.replace("\"q_learning\"", "\"monte_carlo\"");
    assert!(Experiment::parse(&mc).is_ok());
    refuse(
        TABULAR.replace("alpha = 0.5", "alpha = 0.5, first_visit = true"),
        "agent.first_visit",
    );
    refuse(
        mc.replace("alpha = 0.5", "alpha = 0.5, importance = \"weighted\""),
        "agent.alpha",
    );
    let weighted = mc.replace("alpha = 0.5", "importance = \"weighted\"");
    assert!(Experiment::parse(&weighted).is_ok());
    refuse(
        weighted.replace("importance", "first_visit = true, importance"),
        "agent.first_visit",
    );
    // A custom map is accepted and sized by its cells.
    let m = TABULAR.replace("env.is_slippery = false", "env.map = [\"SFF\", \"FHG\"]");
    assert!(Experiment::parse(&m).is_ok());
}

#[test]
fn one_step_n_step_rules_equal_their_one_step_learners_bit_for_bit() {
    let env = ToyText::frozen_lake(&FROZEN_LAKE_8X8, true, 0).expect("map");
    for (n_step, one_step) in [
        (TdRule::NStepSarsa, TdRule::Sarsa),
        (TdRule::TreeBackup, TdRule::QLearning),
        (TdRule::NStepQ, TdRule::QLearning),
    ] {
        let c = |rule| cfg(rule, 0.2, 0.97, (1.0, 0.05, 20_000));
        let (a, ra) = train(&env, c(n_step), 400, Some(200), 6);
        let (b, rb) = train(&env, c(one_step), 400, Some(200), 6);
        assert_eq!(
            ra, rb,
            "{n_step:?} n = 1: the same episodes as {one_step:?}"
        );
        assert_eq!(
            a.q_table(),
            b.q_table(),
            "{n_step:?} n = 1: the same Q table"
        );
        assert_eq!(a.counters(), b.counters());
    }
}

#[test]
fn n_step_targets_are_gamma_n_discounted_sums_on_a_chain() {
    use maces::env::{Action, Space, Step};
    // A chain 0 → 1 → 2 → 3 → 4 (terminal) with rewards 1, 2, 3, 4, one action, every Q
    // starting at 10, α = 1 (Q becomes the target), γ = 0.5, n = 2.
    for rule in [TdRule::NStepSarsa, TdRule::TreeBackup, TdRule::NStepQ] {
        let mut c = cfg(rule, 1.0, 0.5, (0.0, 0.0, 1));
        c.initial_q = 10.0;
        c.n = 2;
        let mut a =
            TabularAgent::new(c, &Space::Discrete(5), &Space::Discrete(1), 0).expect("spaces");
        let mut after = Vec::new();
        for s in 0..4usize {
            let obs = [s as f32];
            assert_eq!(a.act(&obs), Action::Discrete(0));
            let next = [(s + 1) as f32];
            a.observe(
                &obs,
                &Step {
                    obs: &next,
                    reward: (s + 1) as f64,
                    terminated: s == 3,
                    truncated: false,
                },
            );
            after.push(a.q_table()[..4].to_vec());
        }
        // t = 0: nothing yet (the window holds one step of two).
        assert_eq!(after[0], vec![10.0; 4], "{rule:?}");
        // t = 1: Q(0) = r1 + γ r2 + γ² Q(2) = 1 + 0.5·2 + 0.25·10.
        assert_eq!(after[1][0], 1.0 + 0.5 * 2.0 + 0.25 * 10.0, "{rule:?}");
        // t = 2: Q(1) = r2 + γ r3 + γ² Q(3) = 2 + 0.5·3 + 0.25·10.
        assert_eq!(after[2][1], 2.0 + 0.5 * 3.0 + 0.25 * 10.0, "{rule:?}");
        // t = 3, terminal: Q(2) = r3 + γ r4 and Q(3) = r4, nothing bootstrapped.
        assert_eq!(
            (after[3][2], after[3][3]),
            (3.0 + 0.5 * 4.0, 4.0),
            "{rule:?}"
        );
        assert_eq!(a.counters().updates, 4);
    }
}

#[test]
fn monte_carlo_control_finds_the_optimal_policy_on_deterministic_frozen_lake() {
    let env = ToyText::frozen_lake(&FROZEN_LAKE_4X4, false, 0).expect("map");
    for (first_visit, importance) in [
        (false, Importance::None),
        (true, Importance::None),
        (false, Importance::Weighted),
    ] {
        let mut c = cfg(TdRule::MonteCarlo, 0.1, 0.95, (1.0, 0.1, 20_000));
        c.first_visit = first_visit;
        c.importance = importance;
        let (agent, _) = train(&env, c, 5000, Some(100), 7);
        let (pi, star) = start_values(&env, &agent, 0.95);
        assert!(
            (pi - star).abs() < 1e-9,
            "first visit {first_visit}, {importance:?}: greedy {pi} vs optimal {star}"
        );
    }
}

#[test]
fn tabular_learners_share_through_the_same_rounds_and_learn_from_received_experiences() {
    use maces::experiment::{Experiment, Runner, TrialResult};
    let text = TABULAR
        .replace("env.is_slippery = false\n", "agents = 2\n")
        .replace("FrozenLake-v1", "FrozenLake8x8-v1")
        .replace("bound = 0.9", "bound = 0.3")
        .replace(
            "eps_decay_frames = 3000",
            "eps_decay_frames = 20000, buffer_size = 5000",
        )
        + "sharing = { method = \"focused\", kappa = 64, zeta = 5 }\n";
    let exp = Experiment::parse(&text).expect("config");
    let strip = |r: Vec<TrialResult>| {
        r.iter()
            .map(TrialResult::without_timing)
            .collect::<Vec<_>>()
    };
    let one = strip(Runner::new(&exp).threads(1).run().expect("run"));
    let two = strip(Runner::new(&exp).threads(2).run().expect("run"));
    assert!(one == two, "thread-count independent");
    assert!(
        one.iter()
            .all(|r| r.experiences_received > 0 && r.experiences_sent > 0)
    );
    // Each received experience is one more update than the agent's own steps.
    assert!(
        one.iter()
            .all(|r| r.updates == r.steps + r.experiences_received),
        "{one:?}"
    );
    let refuse = |t: String, want: &str| {
        let e = Experiment::parse(&t).expect_err(want);
        assert!(e.to_string().contains(want), "{want}: {e}");
    };
    refuse(text.replace("\"q_learning\"", "\"sarsa\""), "off-policy");
    refuse(
        text.replace(", buffer_size = 5000", ""),
        "agent.buffer_size",
    );
    refuse(text.replace("\"focused\"", "\"prioritized\""), "naive");
    refuse(
        TABULAR.replace("alpha = 0.5", "alpha = 0.5, buffer_size = 10"),
        "only with sharing",
    );
}

#[test]
fn tile_coded_sarsa_learns_mountain_car() {
    use maces::agent::{LinearAgent, LinearConfig};
    use maces::env::EnvId;
    // Sutton & Barto Example 10.1: 8 tilings of 8×8, α = 0.5/8, γ = 1, ε = 0 with q = 0
    // (optimistic under rewards of −1); here with Gymnasium's 200-step limit.
    let mut env = EnvId::MountainCarV0.make(None, 8).expect("built in");
    let cfg = LinearConfig {
        rule: TdRule::Sarsa,
        alpha: 0.5 / 8.0,
        gamma: 1.0,
        eps_start: 0.0,
        eps_final: 0.0,
        eps_decay_frames: 1,
        tilings: 8,
        bins: vec![8, 8],
        bounds: Some(vec![(-1.2, 0.6), (-0.07, 0.07)]),
        initial_w: 0.0,
    };
    let mut agent =
        LinearAgent::new(cfg, &env.observation_space(), &env.action_space(), 9).expect("spaces");
    let steps: Vec<u64> = (0..500)
        .map(|k| play_episode(&mut env, &mut agent, (k == 0).then_some(8), None).steps)
        .collect();
    let reached = steps[100..].iter().filter(|s| **s < 200).count();
    eprintln!("tile-coded Sarsa on MountainCar-v0: goal reached in {reached} of episodes 101–500");
    assert!(
        reached > 200,
        "most episodes after the first 100 reach the goal: {reached} of 400"
    );
}

#[test]
fn tile_coded_configs_are_checked() {
    use maces::experiment::Experiment;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/mountaincar-tile-sarsa.toml"
    ))
    .expect("shipped config");
    assert!(Experiment::parse(&text).is_ok());
    for (from, to, want) in [
        ("bins = [8, 8]", "bins = [8]", "agent.bins"),
        ("tilings = 8", "tilings = 0", "agent.tilings"),
        ("alpha = 0.0625", "lr = 0.0625", "lr"),
        (
            "id = \"MountainCar-v0\"",
            "id = \"Taxi-v4\"",
            "vector observations",
        ),
    ] {
        let e = Experiment::parse(&text.replace(from, to)).expect_err(want);
        assert!(e.to_string().contains(want), "{want}: {e}");
    }
}

/// Off-policy Monte Carlo prediction of the optimal policy of a 2×2 lake from uniformly
/// random behaviour (ε = 1): the estimate of q_π(start, π(start)) after `episodes`, and
/// its exact value.
fn is_estimate(slippery: bool, importance: Importance, episodes: usize, seed: u64) -> (f64, f64) {
    let env = ToyText::frozen_lake(&["SF", "FG"], slippery, 0).expect("map");
    let gamma = 0.9;
    let q = env.optimal_q(gamma, 1e-12);
    let pi: Vec<usize> = q
        .chunks(4)
        .map(|r| {
            let m = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            r.iter().position(|x| *x == m).unwrap_or(0)
        })
        .collect();
    let exact = env.evaluate_policy(&pi, gamma, 1e-14)[0];
    let mut c = cfg(TdRule::MonteCarlo, 0.0, gamma, (1.0, 1.0, 1));
    c.importance = importance;
    c.step_size = StepSize::InverseCount;
    let mut agent = TabularAgent::new(c, &env.observation_space(), &env.action_space(), seed)
        .expect("spaces")
        .with_target_policy(pi.clone());
    let mut e = TimeLimit::new(env.clone(), 50);
    for k in 0..episodes {
        play_episode(&mut e, &mut agent, (k == 0).then_some(seed), None);
    }
    (agent.q_table()[pi[0]], exact)
}

#[test]
fn weighted_importance_sampling_estimates_the_target_policys_value() {
    // Deterministic lake: every π-consistent tail from (start, π(start)) returns γ = 0.9.
    let (est, exact) = is_estimate(false, Importance::Weighted, 20_000, 11);
    assert!(
        (exact - 0.9).abs() < 1e-12 && (est - exact).abs() < 1e-3,
        "weighted IS {est} vs exact {exact}"
    );
}

/// On the slippery lake weighted IS converges slowly from above (rare long π-consistent tails
/// carry weights 4^L), so the exact value cannot judge a short run: the estimates of as many
/// seeds after the same number of episodes are judged against an independent Python +
/// Gymnasium version of the same estimator (`weighted_is_peer.json`, made by
/// `scripts/peer_weighted_is.py`, seeds of its own), two-sided, by a K-S test at the 1 % level.
#[test]
fn weighted_importance_sampling_on_the_slippery_lake_matches_an_independent_peer() {
    let fx = common::load_fixture("weighted_is_peer.json");
    let peer = common::f64s(&fx["estimates"]);
    let h = &fx["header"];
    assert!(peer.len() >= 50, "a peer sample of at least 50 seeds");
    let episodes = h["episodes"].as_u64().expect("episodes") as usize;
    // The peer's setting is this test's: γ, the time limit, the lake and the target policy.
    assert_eq!(h["gamma"].as_f64(), Some(0.9));
    assert_eq!(h["time_limit"].as_u64(), Some(50));
    assert_eq!(h["desc"], serde_json::json!(["SF", "FG"]));
    let env = ToyText::frozen_lake(&["SF", "FG"], true, 0).expect("map");
    let q = env.optimal_q(0.9, 1e-12);
    let pi: Vec<u64> = q
        .chunks(4)
        .map(|r| {
            let m = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            r.iter().position(|x| *x == m).unwrap_or(0) as u64
        })
        .collect();
    assert_eq!(
        h["target_policy"],
        serde_json::json!(pi),
        "the same target policy"
    );
    let ours: Vec<f64> = (0..peer.len() as u64)
        .map(|k| is_estimate(true, Importance::Weighted, episodes, 1000 + k).0)
        .collect();
    common::assert_not_told_apart(
        &format!("weighted IS after {episodes} episodes"),
        &ours,
        &peer,
    );
}

#[test]
fn ordinary_importance_sampling_is_unbiased_across_seeds() {
    // Each seed's estimate is noisy (ordinary IS has a large variance); their mean is not
    // biased: within three standard errors of the exact value.
    let runs: Vec<f64> = (0..40)
        .map(|s| is_estimate(true, Importance::Ordinary, 2_000, 100 + s).0)
        .collect();
    let exact = is_estimate(true, Importance::Ordinary, 1, 0).1;
    let n = runs.len() as f64;
    let mean = runs.iter().sum::<f64>() / n;
    let se = (runs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt();
    eprintln!("ordinary IS: mean {mean:.4} ± {se:.4} (s.e.) vs exact {exact:.4}");
    assert!(
        (mean - exact).abs() < 3.0 * se + 1e-3,
        "mean {mean} ± {se} vs exact {exact}"
    );
}

fn shipped(name: &str) -> maces::experiment::Experiment {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("experiments/{name}.toml"));
    maces::experiment::Experiment::load(&p).expect("shipped config")
}

/// State aggregation lets the tabular learners run on Box observations: the shipped
/// Q-learning configs solve CartPole-v0 (100-episode mean ≥ 195) and MountainCar-v0 (≥ −150)
/// in every one of 10 trials, while the same table with α = 1e-9 (values that barely move)
/// solves neither within 300 episodes.
#[test]
fn q_learning_on_aggregated_states_solves_cartpole_and_mountain_car() {
    for (name, cap) in [
        ("cartpole-qlearning", 1000.0),
        ("mountaincar-qlearning", 4500.0),
    ] {
        let mut exp = shipped(name);
        exp.set_trials(10).expect("trials");
        let out = std::env::temp_dir().join(format!("maces-agg-{name}-{}", std::process::id()));
        let opts = |o: &std::path::Path| maces::experiment::RunOptions {
            threads: 2,
            out: o.to_path_buf(),
            ..maces::experiment::RunOptions::default()
        };
        let rs = maces::experiment::run_experiment(&exp, &opts(&out)).expect(name);
        assert!(rs.iter().all(|r| r.solved), "{name}: every trial solves");
        let mean = rs.iter().map(|r| r.etc as f64).sum::<f64>() / rs.len() as f64;
        assert!(mean < cap, "{name}: ETC mean {mean}");
        let text = exp
            .to_toml()
            .expect("toml")
            .replace("alpha = 0.2", "alpha = 1e-9");
        let mut frozen = maces::experiment::Experiment::parse(&text).expect("α ≈ 0");
        frozen.set_trials(2).expect("trials");
        for v in &mut frozen.variants {
            v.goal.max_episodes = 300;
        }
        let rs =
            maces::experiment::run_experiment(&frozen, &opts(&out.join("frozen"))).expect(name);
        assert!(
            rs.iter().all(|r| !r.solved),
            "{name}: no learning, no solving"
        );
        std::fs::remove_dir_all(&out).ok();
    }
}

/// `env.state_bins` and `env.state_bounds` are checked by key.
#[test]
fn bad_state_aggregation_is_refused_by_key() {
    let base = |env: &str| {
        format!(
            "name = \"x\"\nseed = 1\ntrials = 1\nalgorithm = \"q_learning\"\nenv = {env}\ngoal = {{ window = 1, bound = 1.0, max_episodes = 2 }}\nagent = {{ alpha = 0.1, gamma = 0.9, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 10 }}\n"
        )
    };
    let cases = [
        (
            "{ id = \"CartPole-v0\", state_bins = 6 }",
            "env.state_bounds",
            "unbounded",
        ),
        (
            "{ id = \"MountainCar-v0\", state_bins = [20] }",
            "env.state_bins",
            "a list of 2",
        ),
        (
            "{ id = \"MountainCar-v0\", state_bins = 0 }",
            "env.state_bins",
            "≥ 1",
        ),
        (
            "{ id = \"MountainCar-v0\", state_bounds = [[0, 1], [0, 1]] }",
            "env.state_bounds",
            "only with env.state_bins",
        ),
        (
            "{ id = \"MountainCar-v0\", state_bins = 20, state_bounds = [[1, 0], [0, 1]] }",
            "env.state_bounds",
            "low < high",
        ),
        (
            "{ id = \"FrozenLake-v1\", state_bins = 4 }",
            "env.state_bins",
            "vector (Box) observations",
        ),
        (
            "{ id = \"MountainCar-v0\", state_bins = 5000 }",
            "env.state_bins",
            "2^24",
        ),
    ];
    for (env, key, why) in cases {
        let e = maces::experiment::Experiment::parse(&base(env))
            .expect_err(env)
            .to_string();
        assert!(e.contains(key) && e.contains(why), "{env}: {e}");
    }
    // Without state_bins a tabular learner still refuses a Box observation.
    let e = maces::experiment::Experiment::parse(&base("{ id = \"MountainCar-v0\" }"))
        .expect_err("box");
    assert!(e.to_string().contains("env"), "{e}");
}

/// Q-learning on Taxi-v4 learns as fast as an independent peer: plain Python + Gymnasium
/// Q-learning with the same settings (`taxi_qlearning_peer.json`, made by
/// `scripts/peer_taxi_qlearning_etc.py`, seeds of its own). The ETC samples of as many
/// maces trials (experiments/toytext-td.toml's `taxi-q-learning`) must not be told apart by
/// a two-sample K-S test at the 1 % level, and both must solve every trial.
#[test]
fn q_learning_on_taxi_learns_as_fast_as_an_independent_peer() {
    use maces::experiment::{Experiment, Runner};
    let fx = common::load_fixture("taxi_qlearning_peer.json");
    let peer: Vec<f64> = common::f64s(&fx["etc"]);
    assert!(peer.len() >= 50, "a peer sample of at least 50 trials");
    assert!(
        fx["solved"]
            .as_array()
            .expect("solved")
            .iter()
            .all(|s| s == true)
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/toytext-td.toml");
    let mut exp = Experiment::load(std::path::Path::new(path)).expect("config");
    let h = &fx["header"];
    let v = exp
        .variants
        .iter_mut()
        .find(|v| v.name == "taxi-q-learning")
        .expect("the Q-learning variant");
    v.trials = peer.len();
    // The peer's settings are the config's: a change to either shows here.
    let text = std::fs::read_to_string(path).expect("config text");
    let table: toml::Table = text.parse().expect("TOML");
    for key in [
        "alpha",
        "gamma",
        "eps_start",
        "eps_final",
        "eps_decay_frames",
    ] {
        let ours = &table["agent"][key];
        let ours = ours.as_float().or(ours.as_integer().map(|i| i as f64));
        assert_eq!(
            ours,
            h[key].as_f64(),
            "agent.{key}: the config and the peer differ"
        );
    }
    assert_eq!(v.goal.window as u64, h["window"].as_u64().expect("window"));
    assert_eq!(v.goal.bound, h["bound"].as_f64().expect("bound"));
    assert_eq!(
        v.goal.max_episodes as u64,
        h["max_episodes"].as_u64().expect("max")
    );
    exp.variants.retain(|v| v.name == "taxi-q-learning");
    let rs = Runner::new(&exp).threads(2).run().expect("run");
    assert!(rs.iter().all(|r| r.solved), "every maces trial solves");
    let ours: Vec<f64> = rs.iter().map(|r| r.etc as f64).collect();
    common::assert_not_told_apart("Taxi Q-learning ETC", &ours, &peer);
}
