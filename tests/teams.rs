//! Heterogeneous teams (`agents = [...]`): a team of one kind is the plain variant bit for
//! bit, members are resolved and written back as their own kind, a teach-only member
//! learns exactly as it would alone, a handicap acts on its member only, and reports give
//! each member its row.

use maces::experiment::{Experiment, TrialResult, run_trial};
use maces::report;

/// CartPole-v0 Double DQN with Focused ES, short trials: `team` is the variant's agents key.
fn config(team: &str, sharing: &str) -> String {
    format!(
        r#"
name = "teams"
seed = 11
trials = 2
env = {{ id = "CartPole-v0" }}
goal = {{ window = 10, bound = 199.0, max_episodes = 60 }}
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 5000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 2000
target_update = "soft"
tau = 0.005
double = true
[sharing]
method = "{sharing}"
kappa = 64
zeta = 10
bins = 10
[[variants]]
name = "v"
agents = {team}
"#
    )
}

fn parse(text: &str) -> Experiment {
    match Experiment::parse(text) {
        Ok(e) => e,
        Err(e) => panic!("config: {e}"),
    }
}

/// Every trial's results of the file's only variant, without timings or member names.
fn run(exp: &Experiment) -> Vec<TrialResult> {
    let v = &exp.variants[0];
    (0..v.trials)
        .flat_map(|t| run_trial(exp.seed, v, t).expect("trial runs"))
        .collect()
}

fn untimed(rs: &[TrialResult]) -> Vec<TrialResult> {
    rs.iter()
        .map(|r| TrialResult {
            member: None,
            ..r.without_timing()
        })
        .collect()
}

#[test]
fn a_team_of_one_kind_is_the_plain_variant() {
    let plain = parse(&config("2", "focused"));
    let team = parse(&config("[{ name = \"dqn\", count = 2 }]", "focused"));
    assert!(team.variants[0].is_team() && team.variants[0].agents == 2);
    let (a, b) = (run(&plain), run(&team));
    assert!(a.iter().all(|r| r.experiences_received > 0), "they share");
    assert_eq!(untimed(&a), untimed(&b));
    assert!(b.iter().all(|r| r.member.as_deref() == Some("dqn")));
    assert!(a.iter().all(|r| r.member.is_none()));
}

#[test]
fn members_resolve_as_their_kind_and_write_back() {
    let exp = parse(&config(
        r#"[{ name = "big", agent = { hidden = [64, 64] } }, { name = "small", agent = { lr = 5e-4 }, reward_scale = 0.5, obs_noise = { index = 2, std = 0.1 } }]"#,
        "focused",
    ));
    let v = &exp.variants[0];
    let cfg = |i: usize| {
        v.for_agent(i)
            .agent
            .get::<maces::agent::DqnConfig>()
            .cloned()
            .expect("dqn")
    };
    assert_eq!(cfg(0).hidden, vec![64, 64]);
    assert_eq!((cfg(1).hidden.clone(), cfg(1).lr), (vec![16, 8], 5e-4));
    assert_eq!(v.perturbation(1).reward_scale, 0.5);
    assert_eq!(v.perturbation(1).obs_noise, Some((2, 0.1)));
    assert!(v.perturbation(0).is_none());
    let text = exp.to_toml().expect("writes");
    assert_eq!(parse(&text), exp, "written back it parses to the same team");
}

#[test]
fn bad_teams_are_refused_with_the_entry_named() {
    let err = |team: &str| match Experiment::parse(&config(team, "focused")) {
        Ok(_) => panic!("{team} was accepted"),
        Err(e) => e.to_string(),
    };
    let e = err(r#"[{ name = "a" }, { name = "b", agent = { lr = -1.0 } }]"#);
    assert!(e.contains("agents[1] (`b`).agent.lr"), "{e}");
    let e = err(r#"[{ name = "a" }, { name = "a" }]"#);
    assert!(e.contains("used by an earlier entry"), "{e}");
    let e = err(r#"[{ name = "a", env = { max_episode_steps = 50 } }]"#);
    assert!(e.contains("env.max_episode_steps` cannot differ"), "{e}");
    let e = err(r#"[{ name = "a", colour = "red" }]"#);
    assert!(e.contains("unknown key `colour`"), "{e}");
    let e = err(r#"[{ name = "a", count = 40 }, { name = "b", count = 40 }]"#);
    assert!(e.contains("80 agents"), "{e}");
    // A learner that takes experiences is not made a teacher only for a method it lacks.
    let e = match Experiment::parse(&config(
        r#"[{ name = "a" }, { name = "b" }]"#,
        "prioritized",
    )) {
        Ok(_) => panic!("prioritized sharing without prioritized replay was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("agents[0] (`a`).sharing.method") && e.contains("agent.prioritized"),
        "{e}"
    );
    // Two DQNs on Pendulum with 5 and 3 torques store actions of different spaces.
    let pendulum = config(
        r#"[{ name = "five", env = { action_bins = 5 } }, { name = "three", env = { action_bins = 3 } }]"#,
        "naive",
    )
    .replace("CartPole-v0", "Pendulum-v1");
    let e = match Experiment::parse(&pendulum) {
        Ok(_) => panic!("actions of different spaces were accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("`five` sees Box[3] and acts in Discrete(5)")
            && e.contains("`three` sees Box[3] and acts in Discrete(3)"),
        "{e}"
    );
}

#[test]
fn a_teach_only_member_learns_as_alone_and_teaches() {
    let ppo = r#"algorithm = "ppo", agent = { n_envs = 1, n_steps = 128, batch_size = 64, n_epochs = 4, gamma = 0.98, gae_lambda = 0.8, lr = 1e-3 }"#;
    let team = parse(&config(
        &format!(r#"[{{ name = "ppo", {ppo} }}, {{ name = "dqn" }}]"#),
        "naive",
    ));
    assert!(team.variants[0].teaches_only(0) && !team.variants[0].teaches_only(1));
    let alone = parse(&config(&format!(r#"[{{ name = "ppo", {ppo} }}]"#), "none"));
    let (t, a) = (run(&team), run(&alone));
    let ppo_in_team: Vec<_> = t.iter().filter(|r| r.agent == 0).collect();
    for (x, y) in ppo_in_team.iter().zip(&a) {
        assert_eq!(x.episode_rewards, y.episode_rewards, "learns as alone");
        assert_eq!(x.experiences_received, 0, "takes nothing");
        assert!(x.experiences_sent > 0, "teaches");
    }
    assert_eq!(ppo_in_team.len(), a.len());
    let dqn: Vec<_> = t.iter().filter(|r| r.agent == 1).collect();
    assert!(
        dqn.iter().all(|r| r.experiences_received > 0),
        "the DQN learns from it"
    );
}

#[test]
fn a_handicap_acts_on_its_member_only() {
    let plain = parse(&config(r#"[{ name = "a" }, { name = "b" }]"#, "none"));
    let silent = parse(&config(
        r#"[{ name = "a" }, { name = "b", obs_noise = { index = 1, std = 0.0 } }]"#,
        "none",
    ));
    let paid = parse(&config(
        r#"[{ name = "a" }, { name = "b", reward_scale = 3.0 }]"#,
        "none",
    ));
    let (p, s, q) = (run(&plain), run(&silent), run(&paid));
    assert_eq!(untimed(&p), untimed(&s), "a noise of 0 changes nothing");
    for (x, y) in p.iter().zip(&q) {
        if x.agent == 0 {
            assert_eq!(
                x.episode_rewards, y.episode_rewards,
                "its partner is untouched"
            );
        }
    }
    let b = |rs: &[TrialResult]| -> Vec<Vec<f64>> {
        rs.iter()
            .filter(|r| r.agent == 1)
            .map(|r| r.episode_rewards.clone())
            .collect()
    };
    assert_ne!(b(&p), b(&q), "a member paid 3× learns otherwise");
    // Episode rewards stay the environment's: CartPole pays 1 a step.
    assert!(
        q.iter()
            .all(|r| r.episode_rewards.iter().sum::<f64>() == r.steps as f64)
    );
}

#[test]
fn a_report_gives_each_member_its_row() {
    let exp = parse(&config(
        r#"[{ name = "one" }, { name = "two", count = 2, baseline = "v.one" }]"#,
        "naive",
    ));
    let rs = run(&exp);
    let rows = report::rows(&exp, &rs);
    let names: Vec<(&str, usize, usize)> = rows
        .iter()
        .map(|r| (r.variant.as_str(), r.agents, r.etc.n))
        .collect();
    assert_eq!(names, vec![("v.one", 1, 2), ("v.two", 2, 4)]);
    assert_eq!(rows[1].baseline.as_deref(), Some("v.one"));
    assert!(rows[1].ks_p.is_some(), "compared with its baseline");
}

#[test]
fn a_q_table_on_aggregated_states_and_a_dqn_teach_each_other() {
    let tab = r#"{ name = "q", algorithm = "q_learning", agent = { alpha = 0.2, gamma = 1.0, eps_start = 1.0, eps_final = 0.01, eps_decay_frames = 1000, buffer_size = 2000 }, env = { state_bins = [1, 1, 6, 12], state_bounds = [[-4.8, 4.8], [-0.5, 0.5], [-0.2095, 0.2095], [-0.8727, 0.8727]] } }"#;
    let exp = parse(&config(
        &format!(r#"[{tab}, {{ name = "dqn" }}]"#),
        "focused",
    ));
    let v = &exp.variants[0];
    assert!(v.shares_raw_states());
    assert_eq!(v.sharing.bins, vec![10; 4], "the grid is the raw rows'");
    assert_eq!(parse(&exp.to_toml().expect("writes")), exp);
    let rs = run(&exp);
    for r in &rs {
        assert!(
            r.experiences_received > 0 && r.experiences_sent > 0,
            "{:?} teaches and learns",
            r.member
        );
    }
    // Alike, two Q-tables share their cells as before.
    let twins = parse(&config(
        &format!("[{}]", tab.replace("\"q\"", "\"q\", count = 2")),
        "naive",
    ));
    assert!(!twins.variants[0].shares_raw_states());
}

#[test]
fn a_team_from_json_is_the_team_from_toml() {
    let toml = parse(&config(
        r#"[{ name = "a", count = 2 }, { name = "b", reward_scale = 0.5 }]"#,
        "naive",
    ));
    let table: toml::Table = toml::from_str(&config(
        r#"[{ name = "a", count = 2 }, { name = "b", reward_scale = 0.5 }]"#,
        "naive",
    ))
    .expect("toml");
    let json = serde_json::to_string(&table).expect("json");
    let from_json = Experiment::parse_json(&json).expect("a dict config");
    assert_eq!(from_json, toml);
    assert_eq!(from_json.variants[0].agents, 3);
}

#[test]
fn a_team_gives_the_same_results_on_one_thread_or_two() {
    let exp = parse(&config(
        r#"[{ name = "a" }, { name = "b", agent = { hidden = [32] }, obs_noise = { index = 0, std = 0.2 } }]"#,
        "focused",
    ));
    let on = |threads: usize| -> Vec<TrialResult> {
        let mut rs: Vec<TrialResult> = maces::experiment::Runner::new(&exp)
            .threads(threads)
            .run()
            .expect("runs")
            .iter()
            .map(TrialResult::without_timing)
            .collect();
        rs.sort_by_key(|r| (r.trial, r.agent));
        rs
    };
    assert_eq!(on(1), on(2));
}
