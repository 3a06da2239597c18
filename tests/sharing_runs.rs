//! Multi-agent trials: determinism across thread counts, the completion-lag semantics,
//! and that Focused ES really moves experiences between agents.

mod common;

use maces::experiment::{Experiment, RunOptions, TrialResult, run_experiment, run_trial};
use std::path::PathBuf;

const BASE: &str = concat!(
    r#"
name = "share"
seed = 5
trials = 4
[goal]
window = 5
bound = 60.0
max_episodes = 60
"#,
    cartpole_env_and_agent!()
);

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-share-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn strip(rs: &[TrialResult]) -> Vec<TrialResult> {
    rs.iter().map(TrialResult::without_timing).collect()
}

#[test]
fn multi_agent_results_do_not_depend_on_thread_count() {
    let text = format!(
        "{BASE}
[[variants]]
name = \"focused\"
agents = 3
sharing.method = \"focused\"
sharing.tilings = 5
[[variants]]
name = \"naive\"
agents = 2
sharing.method = \"naive\"
[[variants]]
name = \"pf-fasterrl\"
compat = \"fasterrl\"
agents = 2
agent.prioritized = true
sharing.method = \"prioritized_focused\"
[[variants]]
name = \"prioritized\"
agents = 2
agent.prioritized = true
sharing.method = \"prioritized\"
sharing.skip_known = true
"
    );
    let exp = Experiment::parse(&text).expect("config");
    let run = |threads| {
        let d = tmp(&format!("threads{threads}"));
        let o = RunOptions {
            threads,
            out: d.clone(),
            resume: false,
            variants: vec![],
            tensorboard: None,
            ..RunOptions::default()
        };
        let r = run_experiment(&exp, &o).expect("run");
        std::fs::remove_dir_all(&d).ok();
        r
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.len(), 4 * 3 + 4 * 2 * 3);
    assert!(
        strip(&one) == strip(&two),
        "results differ between 1 and 2 threads"
    );
    for r in &one {
        assert!(
            r.experiences_received > 0,
            "{} trial {} agent {} received nothing",
            r.variant,
            r.trial,
            r.agent
        );
        assert!(
            r.bytes_received >= r.experiences_received * 32,
            "payload counted"
        );
    }
    let sent: u64 = one.iter().map(|r| r.experiences_sent).sum();
    let recv: u64 = one.iter().map(|r| r.experiences_received).sum();
    assert!(
        recv <= sent,
        "an agent cannot store more than was sent to it"
    );
}

fn quick_solver(lag: bool) -> Vec<TrialResult> {
    // A goal met by the first episode: mean reward ≥ 1 over a window of 1.
    let text = format!(
        "{BASE}
[[variants]]
name = \"v\"
agents = 2
goal.window = 1
goal.bound = 1.0
sharing.method = \"naive\"
sharing.completion_lag = {lag}
"
    );
    let exp = Experiment::parse(&text).expect("config");
    run_trial(exp.seed, &exp.variants[0], 0).expect("trial")
}

#[test]
fn completion_lag_gives_finished_agents_one_more_batch() {
    let lagged = quick_solver(true);
    let prompt = quick_solver(false);
    assert!(!lagged.is_empty());
    assert_eq!(lagged.len(), prompt.len(), "one result per agent in both");
    for (a, b) in lagged.iter().zip(&prompt) {
        assert_eq!((a.etc, b.etc), (1, 1));
        assert!(a.solved && b.solved);
        // fasterRL: the round in which an agent solves still delivers a batch to it.
        assert!(a.experiences_received > 0);
        // Corrected: a finished agent takes nothing.
        assert_eq!(b.experiences_received, 0);
    }
}

#[test]
fn single_agent_with_a_grid_learns_like_plain_dqn() {
    // Table 6.2's n = 1: a DQN with a grid buffer and nothing to share is a plain DQN.
    let text = format!(
        "{BASE}
[[variants]]
name = \"plain\"
[[variants]]
name = \"grid\"
sharing.method = \"focused\"
"
    );
    let exp = Experiment::parse(&text).expect("config");
    let mut grid_variant = exp.variants[1].clone();
    grid_variant.index = 0; // same seeds as the plain variant
    grid_variant.name = "plain".into();
    let a = run_trial(exp.seed, &exp.variants[0], 1).expect("trial");
    let b = run_trial(exp.seed, &grid_variant, 1).expect("trial");
    assert!(
        strip(&a) == strip(&b),
        "a grid without sharing changed the learning"
    );
}

#[test]
fn image_agents_with_a_cnn_share_through_the_pooled_grid() {
    // A smoke run of the Find the Goal path: small CNN, u8 frame replay, Focused ES on
    // 9 block means with 5 bins; tiny sizes so it takes seconds.
    let text = r#"
name = "img"
seed = 1
trials = 1
agents = 2
[env]
id = "FindTheGoal"
max_episode_steps = 30
[goal]
window = 2
bound = 0.40
max_episodes = 3
[agent]
network = "small_cnn"
lr = 2e-4
gamma = 0.97
batch_size = 4
buffer_size = 200
eps_start = 1.0
eps_final = 0.01
eps_decay_frames = 600
[sharing]
method = "focused"
kappa = 16
zeta = 5
"#;
    let exp = Experiment::parse(text).expect("config");
    let v = &exp.variants[0];
    assert_eq!(
        (v.sharing.bins.len(), v.sharing.bins[0]),
        (9, 5),
        "9 pooled features, 5 bins"
    );
    let a = run_trial(exp.seed, v, 0).expect("trial");
    let b = run_trial(exp.seed, v, 0).expect("trial");
    assert!(strip(&a) == strip(&b), "image trials reproduce");
    assert_eq!(a.len(), 2);
    for r in &a {
        assert!(r.updates > 0 && r.episodes >= 2);
        assert!(
            r.experiences_received > 0,
            "agent {} received nothing",
            r.agent
        );
        assert!(r.bytes_received >= r.experiences_received * 8 * 4 * 84 * 84);
    }
    // A CNN on a vector env is refused with the key named.
    let bad = text
        .replace("FindTheGoal", "CartPole-v0")
        .replace("max_episode_steps = 30\n", "");
    let e = Experiment::parse(&bad).expect_err("cnn on cartpole");
    assert!(e.to_string().contains("agent.network"), "{e}");
}
