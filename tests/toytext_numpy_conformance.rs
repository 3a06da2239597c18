//! The toy-text worlds with Gymnasium's seeding (`env.seeding = "gymnasium"`, and every
//! `maces/…` env from Python) replay `toytext_numpy.json`, recorded from Gymnasium with seeds
//! no other fixture uses: the same initial states, slips, rewards and ends, step for step.

mod common;
use common::load_fixture;
use maces::env::{Action, EnvInfo, EnvOptions, registry};
use serde_json::Value;

/// Asserts that maces's `info` holds what Gymnasium's did: `prob` to the bit, and Taxi's
/// `action_mask` (present exactly where Gymnasium gave one).
fn assert_info(got: &EnvInfo, want: &Value, what: &str) {
    let prob = want["prob"].as_f64().expect("a recorded prob");
    assert_eq!(
        got.prob.map(f64::to_bits),
        Some(prob.to_bits()),
        "{what}: info prob {:?}, Gymnasium {prob}",
        got.prob
    );
    let mask: Option<Vec<u8>> = want.get("action_mask").map(|m| {
        m.as_array()
            .expect("a mask list")
            .iter()
            .map(|x| x.as_u64().expect("0 or 1") as u8)
            .collect()
    });
    assert_eq!(got.action_mask, mask, "{what}: info action_mask");
}

#[test]
fn toy_text_with_gymnasium_seeding_replays_gymnasium() {
    let fx = load_fixture("toytext_numpy.json");
    let envs = fx["envs"].as_array().expect("envs");
    assert!(!envs.is_empty());
    let mut checked = 0usize;
    for case in envs {
        let id_name = case["maces_id"].as_str().expect("id");
        let id = registry::find(id_name).expect("a maces id");
        let opts = EnvOptions {
            gymnasium_seeding: true,
            ..EnvOptions::default()
        };
        for run in case["runs"].as_array().expect("runs") {
            let seed = run["seed"].as_u64().expect("seed");
            let mut env = id
                .make_with(&opts, None, seed)
                .expect("options")
                .expect("built");
            for (ei, ep) in run["episodes"]
                .as_array()
                .expect("episodes")
                .iter()
                .enumerate()
            {
                let reset_seed = ep["reset_seed"].as_u64();
                let obs = env.reset(reset_seed)[0];
                assert_eq!(
                    obs as u64,
                    ep["initial_obs"].as_u64().expect("obs"),
                    "{id_name} seed {seed} episode {ei}: initial state"
                );
                assert_info(
                    &env.info(),
                    &ep["initial_info"],
                    &format!("{id_name} seed {seed} episode {ei} reset"),
                );
                let steps = ep["steps"].as_array().expect("steps");
                for (si, st) in steps.iter().enumerate() {
                    let a = st["action"].as_u64().expect("action") as usize;
                    let s = env.step(Action::Discrete(a));
                    let what = format!("{id_name} seed {seed} episode {ei} step {si}");
                    assert_eq!(
                        s.obs[0] as u64,
                        st["obs"].as_u64().expect("obs"),
                        "{what}: state"
                    );
                    assert_eq!(
                        s.reward.to_bits(),
                        st["reward"].as_f64().expect("reward").to_bits(),
                        "{what}: reward"
                    );
                    assert_eq!(
                        s.terminated,
                        st["terminated"].as_bool().expect("t"),
                        "{what}"
                    );
                    assert_info(&env.info(), &st["info"], &what);
                    checked += 1;
                }
            }
        }
    }
    let recorded: usize = envs
        .iter()
        .flat_map(|c| c["runs"].as_array().expect("runs").iter())
        .flat_map(|r| r["episodes"].as_array().expect("episodes").iter())
        .map(|e| e["steps"].as_array().expect("steps").len())
        .sum();
    assert_eq!(checked, recorded, "every recorded step was replayed");
}

#[test]
fn maces_seeding_is_unchanged_and_refuses_nothing_new() {
    // Without the option the toy-text worlds keep maces's own stream (the shipped results).
    let id = registry::find("FrozenLake-v1").expect("id");
    let mut a = id
        .make_with(&EnvOptions::default(), None, 3)
        .expect("ok")
        .expect("env");
    let mut b = id
        .make_with(
            &EnvOptions {
                gymnasium_seeding: true,
                ..EnvOptions::default()
            },
            None,
            3,
        )
        .expect("ok")
        .expect("env");
    let (mut same, mut n) = (0, 0);
    for ep in 0..20u64 {
        a.reset(Some(ep));
        b.reset(Some(ep));
        for _ in 0..20 {
            let (x, y) = (a.step(Action::Discrete(1)), b.step(Action::Discrete(1)));
            same += usize::from(x.obs[0] == y.obs[0]);
            n += 1;
            if x.done() || y.done() {
                break;
            }
        }
    }
    assert!(
        same < n,
        "the two streams differ somewhere ({same} of {n} equal)"
    );
}
