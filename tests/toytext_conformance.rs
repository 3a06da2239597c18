//! FrozenLake, Taxi and CliffWalking against Gymnasium 1.4: the transition model `P` entry
//! for entry, the initial-state distribution, the time limits, and the recorded
//! trajectories of the deterministic variants replayed step by step.

mod common;

use maces::env::{Action, Env, EnvId, EnvOptions, TimeLimit, ToyText};

fn build(fx: &serde_json::Value) -> (ToyText, EnvId) {
    let kwargs = &fx["kwargs"];
    let slippery = kwargs["is_slippery"].as_bool();
    let id: EnvId = serde_json::from_value(fx["env_id"].clone()).expect("known env id");
    let map = kwargs["map_name"].as_str().map(|m| {
        let rows: &[&str] = if m == "8x8" {
            &maces::env::FROZEN_LAKE_8X8
        } else {
            &maces::env::FROZEN_LAKE_4X4
        };
        rows.iter().map(|r| r.to_string()).collect::<Vec<_>>()
    });
    let env = match fx["env_id"].as_str().expect("id") {
        "FrozenLake-v1" | "FrozenLake8x8-v1" => {
            let rows: Vec<String> = match map {
                Some(m) => m,
                None => fx["desc"]
                    .as_array()
                    .expect("desc")
                    .iter()
                    .map(|r| r.as_str().expect("row").to_string())
                    .collect(),
            };
            ToyText::frozen_lake(&rows, slippery.unwrap_or(true), 0).expect("map")
        }
        "Taxi-v4" => ToyText::taxi(0),
        "CliffWalking-v1" => ToyText::cliff_walking(0),
        other => panic!("unexpected env {other}"),
    };
    (env, id)
}

/// Asserts that `env`'s transition model is Gymnasium's `P` (state → action → [prob, next,
/// reward, terminated]) entry for entry, with `m` actions per state, and that its
/// initial-state distribution is `isd`.
fn assert_same_model(
    name: &str,
    env: &ToyText,
    p: &serde_json::Value,
    m: usize,
    isd: &serde_json::Value,
) {
    let n = p.as_object().expect("P").len();
    assert_eq!(env.model().len(), n, "{name}: states");
    for s in 0..n {
        assert_eq!(env.model()[s].len(), m, "{name}: P[{s}] actions");
        for a in 0..m {
            let want = p[s.to_string()][a.to_string()]
                .as_array()
                .unwrap_or_else(|| panic!("{name}: P[{s}][{a}] in the fixture"));
            let got = &env.model()[s][a];
            assert_eq!(got.len(), want.len(), "{name}: P[{s}][{a}] length");
            for (g, w) in got.iter().zip(want) {
                let w = w.as_array().expect("outcome");
                let at = format!("{name}: P[{s}][{a}]");
                assert_eq!(g.prob, w[0].as_f64().expect("p"), "{at} prob");
                assert_eq!(g.next as u64, w[1].as_u64().expect("s'"), "{at} next");
                assert_eq!(g.reward, w[2].as_f64().expect("r"), "{at} reward");
                assert_eq!(g.terminated, w[3].as_bool().expect("t"), "{at} done");
            }
        }
    }
    let isd: Vec<f64> = common::f64s(isd);
    assert_eq!(
        env.initial_distribution(),
        isd.as_slice(),
        "{name}: initial states"
    );
}

#[test]
fn transition_models_equal_gymnasiums_entry_for_entry() {
    let fx = common::load_fixture("toytext_gymnasium.json");
    let envs = fx["envs"].as_array().expect("envs");
    assert!(!envs.is_empty());
    for e in envs {
        let (env, id) = build(e);
        let name = format!("{} {}", e["env_id"], e["kwargs"]);
        let n = e["n_states"].as_u64().expect("n") as usize;
        let m = e["n_actions"].as_u64().expect("m") as usize;
        assert_eq!(e["P"].as_object().expect("P").len(), n, "{name}: n_states");
        assert_same_model(&name, &env, &e["P"], m, &e["initial_state_distrib"]);
        let limit = e["max_episode_steps"].as_u64().map(|x| x as usize);
        assert_eq!(id.default_max_steps(), limit, "{name}: time limit");
        let opts = EnvOptions {
            is_slippery: e["kwargs"]["is_slippery"].as_bool(),
            ..EnvOptions::default()
        };
        assert!(id.make_with(&opts, None, 0).expect("builds").is_some());
    }
}

#[test]
fn recorded_trajectories_replay_identically() {
    let fx = common::load_fixture("toytext_gymnasium.json");
    let mut replayed = 0;
    let envs = fx["envs"].as_array().expect("envs");
    for e in envs {
        let (env, id) = build(e);
        for t in e["trajectories"].as_array().expect("trajectories") {
            let mut inner = env.clone();
            inner.set_state(t["initial_obs"].as_u64().expect("s0") as usize);
            let mut env: Box<dyn Env> = match id.default_max_steps() {
                Some(l) => Box::new(TimeLimit::new(inner, l)),
                None => Box::new(inner),
            };
            for (k, step) in t["steps"].as_array().expect("steps").iter().enumerate() {
                let st = step.as_array().expect("step");
                let a = st[0].as_u64().expect("action") as usize;
                let s = env.step(Action::Discrete(a));
                let what = format!("{} trajectory step {k}", e["env_id"]);
                assert_eq!(s.obs[0] as u64, st[1].as_u64().expect("obs"), "{what}: obs");
                assert_eq!(s.reward, st[2].as_f64().expect("r"), "{what}: reward");
                assert_eq!(
                    s.terminated,
                    st[3].as_bool().expect("t"),
                    "{what}: terminated"
                );
                assert_eq!(
                    s.truncated,
                    st[4].as_bool().expect("tr"),
                    "{what}: truncated"
                );
            }
            replayed += 1;
        }
    }
    let recorded: usize = envs
        .iter()
        .map(|e| e["trajectories"].as_array().expect("trajectories").len())
        .sum();
    assert!(recorded > 0);
    assert_eq!(replayed, recorded, "every recorded trajectory");
}

#[test]
fn resets_draw_from_the_initial_distribution_with_the_envs_seed() {
    let mut taxi = ToyText::taxi(0);
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..2000 {
        let s = taxi.reset(Some(seed))[0] as usize;
        assert!(
            taxi.initial_distribution()[s] > 0.0,
            "state {s} cannot start"
        );
        seen.insert(s);
    }
    assert!(
        seen.len() > 250,
        "resets cover the 300 start states: {}",
        seen.len()
    );
    let a = ToyText::taxi(0).reset(Some(9))[0];
    let b = ToyText::taxi(0).reset(Some(9))[0];
    assert_eq!(a, b);
}

#[test]
fn slippery_cliff_walking_equals_gymnasiums_model() {
    // Generated by scripts/gen_cliff_slippery_fixture.py with Gymnasium 1.4.
    let fx = common::load_fixture("cliffwalking_slippery_gymnasium.json");
    let env = ToyText::cliff_walking_slippery(0);
    let m = fx["P"]["0"].as_object().expect("P[0]").len();
    assert_same_model(
        "CliffWalkingSlippery-v1",
        &env,
        &fx["P"],
        m,
        &fx["initial_state_distrib"],
    );
}
