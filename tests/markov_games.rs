//! Markov games: the agents of a trial play one Level-Based Foraging game together, each its
//! own player, and share through the same board and methods as agents in their own
//! environments.

mod common;
use maces::experiment::{Experiment, Runner, TrialResult};

fn config(agents: &str, method: &str, id: &str) -> String {
    format!(
        r#"
name = "game"
seed = 5
trials = 2
goal = {{ window = 20, bound = 2.0, max_episodes = 40 }}
[env]
id = "{id}"
[agent]
hidden = [16]
lr = 1e-3
gamma = 0.99
batch_size = 16
buffer_size = 4000
eps_start = 1.0
eps_final = 0.1
eps_decay_frames = 1000
[[variants]]
name = "v"
{agents}
sharing.method = "{method}"
"#
    )
}

fn parse(text: &str) -> Experiment {
    match Experiment::parse(text) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    }
}

fn run(exp: &Experiment, threads: usize) -> Vec<TrialResult> {
    let mut rs: Vec<TrialResult> = Runner::new(exp)
        .threads(threads)
        .run()
        .expect("runs")
        .iter()
        .map(TrialResult::without_timing)
        .collect();
    rs.sort_by_key(|r| (r.trial, r.agent));
    rs
}

#[test]
fn a_games_players_are_the_trials_agents() {
    let exp = parse(&config("", "none", "Foraging-8x8-3p-2f-v3"));
    assert_eq!(
        exp.variants[0].agents, 3,
        "agents default to the game's players"
    );
    assert_eq!(exp.variants[0].env.max_episode_steps, Some(50));
    let rs = run(&exp, 2);
    assert_eq!(rs.len(), 2 * 3);
    for t in 0..2 {
        let trial: Vec<&TrialResult> = rs.iter().filter(|r| r.trial == t).collect();
        // One game: every player plays the same episodes of the same length.
        let ends = &trial[0].episode_steps;
        assert_eq!(ends.len(), 40);
        assert!(trial.iter().all(|r| &r.episode_steps == ends));
        // but each is paid its own reward.
        assert_ne!(trial[0].episode_rewards, trial[1].episode_rewards);
        // A game with two foods of total normalised value 1 pays at most 1 an episode.
        for ep in 0..40 {
            let sum: f64 = trial.iter().map(|r| r.episode_rewards[ep]).sum();
            assert!((0.0..=1.0 + 1e-12).contains(&sum), "episode {ep}: {sum}");
        }
    }
    // The two trials' games differ (their seeds do).
    assert_ne!(rs[0].episode_rewards, rs[3].episode_rewards);
}

#[test]
fn the_agents_count_of_a_game_must_be_its_players() {
    let e = Experiment::parse(&config("agents = 3", "none", "Foraging-8x8-2p-2f-v3"))
        .expect_err("3 agents in a 2-player game");
    let m = e.to_string();
    assert!(
        m.contains("agents") && m.contains("2 (the players of"),
        "{m}"
    );
    let e = Experiment::parse(&config("", "none", "Foraging-grid-8x8-2p-2f-v3"))
        .expect_err("grid observations");
    assert!(e.to_string().contains("grid observations"), "{e}");
    let e = Experiment::parse(&config("", "none", "Foraging-8x8-2p-9f-v3")).expect_err("9 foods");
    assert!(e.to_string().contains("f 1–4"), "{e}");
}

#[test]
fn a_game_gives_the_same_results_on_one_thread_or_two_and_shares() {
    let exp = parse(&config("", "focused", "Foraging-6x6-2p-2f-coop-v3"));
    let one = run(&exp, 1);
    assert_eq!(one, run(&exp, 2));
    assert!(
        one.iter().all(|r| r.experiences_received > 0),
        "players share"
    );
    // Sharing changes what the players learn, so what they do.
    let alone = run(&parse(&config("", "none", "Foraging-6x6-2p-2f-coop-v3")), 2);
    assert!(alone.iter().all(|r| r.experiences_received == 0));
    assert_ne!(
        one.iter().map(|r| &r.episode_rewards).collect::<Vec<_>>(),
        alone.iter().map(|r| &r.episode_rewards).collect::<Vec<_>>()
    );
}

#[test]
fn a_game_config_written_out_parses_back_the_same() {
    let exp = parse(&config(
        "",
        "focused",
        "Foraging-2s-10x10-3p-3f-coop-pen-v3",
    ));
    let text = exp.to_toml().expect("written");
    assert!(
        text.contains("Foraging-2s-10x10-3p-3f-coop-pen-v3"),
        "{text}"
    );
    assert_eq!(parse(&text), exp);
}

#[test]
fn a_team_plays_a_game_each_member_its_own_learner() {
    let team = r#"agents = [
  { name = "dqn" },
  { name = "q", algorithm = "q_learning", agent = { alpha = 0.1, gamma = 0.99, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 1000 }, env = { state_bins = [5, 5, 3, 5, 5, 3, 5, 5, 3] } },
]"#;
    let exp = parse(&config(team, "none", "Foraging-5x5-2p-1f-v3"));
    let rs = run(&exp, 2);
    assert_eq!(rs.len(), 4);
    assert_eq!(rs[0].member.as_deref(), Some("dqn"));
    assert_eq!(rs[1].member.as_deref(), Some("q"));
}

#[test]
fn ageing_by_the_makers_steps_and_age_decay_change_what_players_learn_and_reproduce() {
    let base = config("", "focused", "Foraging-6x6-2p-2f-coop-v3");
    let with = |extra: &str| parse(&base.replace("sharing.method = \"focused\"", extra));
    let plain = run(&with("sharing.method = \"focused\""), 2);
    let aged =
        with("sharing.method = \"focused\"\nsharing.max_age = 40\nsharing.age_unit = \"steps\"");
    let decayed = with("sharing.method = \"focused\"\nsharing.age_decay = 0.99");
    let (a, d) = (run(&aged, 1), run(&decayed, 1));
    assert_eq!(a, run(&aged, 2), "step ageing reproduces on two threads");
    assert_eq!(d, run(&decayed, 2), "age decay reproduces on two threads");
    let sent = |rs: &[TrialResult]| rs.iter().map(|r| r.experiences_sent).sum::<u64>();
    // Only experiences made in the last 40 steps may go: fewer than without ageing.
    assert!(sent(&a) < sent(&plain), "{} vs {}", sent(&a), sent(&plain));
    assert!(sent(&a) > 0);
    // Decay changes no draw, only the loss: the same experiences move, the learning differs.
    let rewards = |rs: &[TrialResult]| {
        rs.iter()
            .map(|r| r.episode_rewards.clone())
            .collect::<Vec<_>>()
    };
    assert_ne!(rewards(&d), rewards(&plain));
    // Written out, both settings come back.
    for exp in [&aged, &decayed] {
        assert_eq!(&parse(&exp.to_toml().expect("written")), exp);
    }
}

#[test]
fn age_settings_without_their_partners_are_refused() {
    let base = config("", "focused", "Foraging-6x6-2p-2f-v3");
    let e = Experiment::parse(&base.replace(
        "sharing.method = \"focused\"",
        "sharing.method = \"focused\"\nsharing.age_unit = \"steps\"",
    ))
    .expect_err("age_unit alone");
    assert!(e.to_string().contains("only with sharing.max_age"), "{e}");
    let e = Experiment::parse(&base.replace(
        "sharing.method = \"focused\"",
        "sharing.method = \"focused\"\nsharing.age_decay = 1.5",
    ))
    .expect_err("decay above 1");
    assert!(e.to_string().contains("(0, 1]"), "{e}");
    // A learner whose loss takes no weights says so when the trial is built.
    let tab = r#"algorithm = "q_learning"
agent = { alpha = 0.1, gamma = 0.99, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 1000, buffer_size = 1000 }
env.state_bins = [5, 5, 3, 5, 5, 3, 5, 5, 3]"#;
    let exp = parse(
        &config(tab, "naive", "Foraging-5x5-2p-1f-v3")
            .replace("sharing.method = \"naive\"", "sharing.method = \"naive\"\nsharing.age_decay = 0.9")
            .replace("[agent]\nhidden = [16]\nlr = 1e-3\ngamma = 0.99\nbatch_size = 16\nbuffer_size = 4000\neps_start = 1.0\neps_final = 0.1\neps_decay_frames = 1000\n", ""),
    );
    let e = Runner::new(&exp)
        .run()
        .expect_err("no weights in a Q-table");
    assert!(e.to_string().contains("age_decay"), "{e}");
}

#[test]
fn super_relays_about_a_bandwidth_of_new_experiences_and_reproduces() {
    let base = config("", "super", "Foraging-6x6-2p-2f-coop-v3");
    let with = |extra: &str| {
        parse(&base.replace(
            "sharing.method = \"super\"",
            &format!("sharing.method = \"super\"\n{extra}"),
        ))
    };
    // Each of two players relays to the other: its sent count is what it relayed.
    let fraction = |rs: &[TrialResult]| {
        let sent: u64 = rs.iter().map(|r| r.experiences_sent).sum();
        let made: u64 = rs.iter().map(|r| r.steps).sum();
        sent as f64 / made as f64
    };
    for (mode, lo, hi) in [
        ("quantile", 0.05, 0.15),
        ("stochastic", 0.05, 0.11),
        ("gaussian", 0.0, 1.0),
    ] {
        let exp = with(&format!(
            "sharing.super_mode = \"{mode}\"\nsharing.bandwidth = 0.1\nsharing.super_window = 500"
        ));
        let one = run(&exp, 1);
        assert_eq!(one, run(&exp, 2), "{mode}: one thread or two");
        let f = fraction(&one);
        assert!(f > lo && f < hi, "{mode}: relayed {f} of the experiences");
        assert!(one.iter().all(|r| r.experiences_received > 0), "{mode}");
        assert_eq!(&parse(&exp.to_toml().expect("written")), &exp, "{mode}");
    }
    let narrow = run(&with("sharing.bandwidth = 0.02"), 2);
    assert!(
        fraction(&narrow) < 0.04,
        "bandwidth 0.02: {}",
        fraction(&narrow)
    );
}

#[test]
fn super_settings_are_checked() {
    let base = config("", "focused", "Foraging-6x6-2p-2f-v3");
    let e = Experiment::parse(&base.replace(
        "sharing.method = \"focused\"",
        "sharing.method = \"focused\"\nsharing.bandwidth = 0.1",
    ))
    .expect_err("bandwidth without super");
    assert!(
        e.to_string()
            .contains("only with sharing.method = \"super\""),
        "{e}"
    );
    let e = Experiment::parse(&base.replace(
        "sharing.method = \"focused\"",
        "sharing.method = \"super\"\nsharing.bandwidth = 1.5",
    ))
    .expect_err("bandwidth above 1");
    assert!(e.to_string().contains("(0, 1]"), "{e}");
    let e = Experiment::parse(&base.replace(
        "sharing.method = \"focused\"",
        "sharing.method = \"super\"\nsharing.max_age = 10",
    ))
    .expect_err("max_age with super");
    assert!(e.to_string().contains("new experiences"), "{e}");
}

#[test]
fn a_warehouse_is_a_game_its_robots_play_and_share_in() {
    let exp = parse(&config("", "super", "rware-tiny-2ag-v2").replace(
        "window = 20, bound = 2.0, max_episodes = 40",
        "window = 3, bound = 100.0, max_episodes = 3",
    ));
    assert_eq!(exp.variants[0].agents, 2);
    assert_eq!(exp.variants[0].env.max_episode_steps, Some(500));
    let one = run(&exp, 1);
    assert_eq!(one, run(&exp, 2));
    assert!(
        one.iter()
            .all(|r| r.steps == 1500 && r.experiences_received > 0)
    );
    assert_eq!(&parse(&exp.to_toml().expect("written")), &exp);
}

/// A2C players of one game (`sharing` the extra `[[variants]]` lines).
fn a2c_config(id: &str, sharing: &str) -> String {
    format!(
        r#"
name = "seac"
seed = 9
trials = 2
algorithm = "a2c"
goal = {{ window = 20, bound = 2.0, max_episodes = 60 }}
[env]
id = "{id}"
[agent]
hidden = [16]
lr = 3e-4
adam_eps = 0.001
n_envs = 1
n_steps = 5
ent_coef = 0.01
max_grad_norm = 0.5
[[variants]]
name = "v"
{sharing}
"#
    )
}

#[test]
fn seac_players_learn_from_each_others_rollouts_and_reproduce() {
    let id = "Foraging-6x6-2p-2f-coop-v3";
    let seac = parse(&a2c_config(id, "sharing.method = \"seac\""));
    assert_eq!(seac.variants[0].sharing.seac_coef, Some(1.0), "λ = 1");
    let one = run(&seac, 1);
    assert_eq!(one, run(&seac, 2), "one thread or two");
    let alone = run(&parse(&a2c_config(id, "")), 2);
    assert_eq!(one.len(), alone.len());
    for (s, a) in one.iter().zip(&alone) {
        // Same seeds, same first rollout: the players part once they learn from each other.
        assert_ne!(
            s.episode_rewards, a.episode_rewards,
            "SEAC changes what they learn"
        );
        // One update per 5 joint steps either way: SEAC adds no update, only data to each.
        assert_eq!(s.updates, s.steps / 5);
        assert_eq!(a.updates, a.steps / 5);
        assert_eq!((s.experiences_sent, s.experiences_received), (0, 0));
    }
    let half = parse(&a2c_config(
        id,
        "sharing.method = \"seac\"\nsharing.seac_coef = 0.5",
    ));
    assert_ne!(run(&half, 2), one, "λ weighs the peers' rollouts");
    assert_eq!(&parse(&half.to_toml().expect("written")), &half);
}

#[test]
fn seac_settings_are_checked() {
    let id = "Foraging-6x6-2p-2f-v3";
    let refused = |text: String, key: &str, says: &str| {
        let e = Experiment::parse(&text).expect_err(key);
        let m = e.to_string();
        assert!(m.contains(key) && m.contains(says), "{key}: {m}");
    };
    let seac = "sharing.method = \"seac\"";
    refused(
        a2c_config(id, &format!("{seac}\nsharing.seac_coef = 0.0")),
        "sharing.seac_coef",
        "> 0",
    );
    refused(
        a2c_config(id, &format!("{seac}\nsharing.kappa = 8")),
        "sharing.kappa",
        "only sharing.seac_coef",
    );
    refused(
        a2c_config(id, &format!("{seac}\nagent.n_envs = 4")),
        "agent.n_envs",
        "1 with SEAC",
    );
    refused(
        a2c_config("CartPole-v1", seac),
        "sharing.method",
        "in a game",
    );
    refused(
        a2c_config(id, seac)
            .replace("algorithm = \"a2c\"", "algorithm = \"ppo\"")
            .replace("n_steps = 5", "n_steps = 5\nbatch_size = 5"),
        "sharing.method",
        "\"a2c\" or \"actor_critic\"",
    );
    refused(
        config("", "seac", id),
        "sharing.method",
        "SEAC shares rollouts",
    );
    refused(
        config("", "focused", id).replace(
            "sharing.method = \"focused\"",
            "sharing.method = \"focused\"\nsharing.seac_coef = 1.0",
        ),
        "sharing.seac_coef",
        "only with sharing.method = \"seac\"",
    );
}
