//! `agent.precision = "bf16"` learns Find the Goal as f32 does: the ETC distributions of
//! 20 trials each cannot be told apart (issue 34), and the option is refused where it does
//! not apply.

mod common;
use maces::experiment::{Experiment, Runner};

/// table-6.4-small's DQN-PR learner (small CNN, batch 16), with a goal and a learning
/// cadence cut so that 40 trials take about a minute on 2 cores: the goal is a window mean
/// ≥ 0 (at most 50 actions per episode), one update every 4 steps; f32 and bf16 variants.
const FIND_THE_GOAL: &str = r#"
name = "findthegoal-bf16-test"
seed = 2026
trials = 20
compat = "fasterrl"

[env]
id = "FindTheGoal"
layout = "classroom"
max_episode_steps = 1000

[goal]
window = 5
bound = 0.0
max_episodes = 60

[agent]
network = "small_cnn"
lr = 2e-4
gamma = 0.97
batch_size = 16
learn_every = 4
buffer_size = 10000
eps_start = 1.0
eps_final = 0.01
eps_decay_frames = 600
target_update = "soft"
tau = 0.005
double = true
prioritized = true

[[variants]]
name = "f32"

[[variants]]
name = "bf16"
agent.precision = "bf16"
"#;

#[test]
fn bf16_find_the_goal_learns_as_f32_does() {
    let exp = Experiment::parse(FIND_THE_GOAL).expect("config");
    assert_eq!(
        exp.variants.iter().map(|v| v.trials).collect::<Vec<_>>(),
        [20, 20]
    );
    let rs = Runner::new(&exp).threads(2).run().expect("run");
    let etc = |name: &str| -> Vec<f64> {
        rs.iter()
            .filter(|r| r.variant == name)
            .map(|r| r.etc as f64)
            .collect()
    };
    let (f32s, bf16s) = (etc("f32"), etc("bf16"));
    assert_eq!((f32s.len(), bf16s.len()), (20, 20));
    // Both learn: most trials of each reach the goal well before the cap.
    for (name, v) in [("f32", &f32s), ("bf16", &bf16s)] {
        let reached = v.iter().filter(|&&e| e < 60.0).count();
        assert!(
            reached >= 14,
            "{name}: only {reached} of 20 trials reached the goal"
        );
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!(
        "ETC mean over 20 trials: f32 {:.2}, bf16 {:.2}",
        mean(&f32s),
        mean(&bf16s)
    );
    common::assert_not_told_apart("bf16 ETC against f32's", &bf16s, &f32s);
}

#[test]
fn bf16_is_refused_for_an_mlp_by_key() {
    let text = r#"
        name = "bad-precision"
        seed = 1
        trials = 1
        env.id = "CartPole-v0"
        goal = { window = 10, bound = 195.0, max_episodes = 10 }
        agent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 32, buffer_size = 1000, eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 100, precision = "bf16" }
    "#;
    let err = Experiment::parse(text)
        .expect_err("bf16 on an MLP")
        .to_string();
    assert!(
        err.contains("agent.precision") && err.contains("\"f32\" for network = \"mlp\""),
        "{err}"
    );
    let typo = text.replace("\"bf16\"", "\"bf17\"");
    let err = Experiment::parse(&typo)
        .expect_err("unknown precision")
        .to_string();
    assert!(err.contains("bf17") || err.contains("precision"), "{err}");
}

#[test]
fn bf16_trials_reproduce_bit_for_bit_on_any_thread_count() {
    // One short trial (learning from the first batch on) of one variant, once with f32 and
    // once with bf16 under the same seeds, on one thread and on two: each precision
    // reproduces, and bf16 differs from f32, or the option did nothing.
    let head = FIND_THE_GOAL
        .split("[[variants]]")
        .next()
        .expect("the shared keys")
        .replace("trials = 20", "trials = 1")
        .replace("max_episodes = 60", "max_episodes = 12")
        .replace("max_episode_steps = 1000", "max_episode_steps = 120")
        .replace("learn_every = 4", "learn_every = 1")
        .replace("eps_decay_frames = 600", "eps_decay_frames = 50");
    let run = |precision: &str, threads| -> Vec<_> {
        let text = head.replace(
            "double = true",
            &format!("double = true\nprecision = \"{precision}\""),
        );
        let exp = Experiment::parse(&text).expect("config");
        let rs = Runner::new(&exp).threads(threads).run().expect("run");
        let mut v: Vec<_> = rs.iter().map(|r| r.without_timing()).collect();
        v.sort_by_key(|r| r.trial);
        v
    };
    let bf16 = run("bf16", 1);
    assert!(
        bf16 == run("bf16", 2),
        "bf16 results depend on the thread count"
    );
    let f32s = run("f32", 2);
    assert!(
        f32s == run("f32", 1),
        "f32 results depend on the thread count"
    );
    assert!(bf16 != f32s, "bf16 trials equal f32's under the same seeds");
}
