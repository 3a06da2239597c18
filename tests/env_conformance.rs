//! Replays every Gymnasium trajectory in the fixtures, reset by Gymnasium's seeding, and
//! compares every recorded field to the bit: initial state and observation, then state,
//! observation, reward and flags after every step, and how each episode ended.

mod common;
use common::{f64s, load_fixture};
use maces::env::{Action, Env, StateEnv, TimeLimit, Unwrapped, registry};

/// `env_id` as Gymnasium's `make(id).unwrapped` (its seeding) under Gymnasium's time limit.
fn gymnasium_env(env_id: &str, max_steps: usize) -> TimeLimit<Box<dyn StateEnv>> {
    let id = registry::find(env_id).unwrap_or_else(|| panic!("{env_id} is a maces id"));
    let Some(Ok(Unwrapped::State(env))) = id.unwrapped(0) else {
        panic!("{env_id} has a state");
    };
    TimeLimit::new(env, max_steps)
}

/// The observation Gymnasium returns for `state`: the state as float32, or Pendulum's
/// (cos θ, sin θ, θ̇) and Acrobot's (cos θ₁, sin θ₁, cos θ₂, sin θ₂, θ̇₁, θ̇₂) as float32.
fn obs_of(env_id: &str, s: &[f64]) -> Vec<f32> {
    let v: Vec<f64> = match env_id {
        "Pendulum-v1" => vec![s[0].cos(), s[0].sin(), s[1]],
        "Acrobot-v1" => vec![s[0].cos(), s[0].sin(), s[1].cos(), s[1].sin(), s[2], s[3]],
        _ => s.to_vec(),
    };
    v.iter().map(|x| *x as f32).collect()
}

/// Asserts bit equality of a state and an observation with the fixture's (`obs`, where the
/// fixture records it, else the observation Gymnasium derives from the state).
fn assert_same(
    what: &str,
    env_id: &str,
    env: &dyn StateEnv,
    state: &[f64],
    obs: Option<&serde_json::Value>,
) {
    let got = env.state();
    assert_eq!(got.len(), state.len(), "{what}: state length");
    for (k, (g, w)) in got.iter().zip(state).enumerate() {
        assert_eq!(
            g.to_bits(),
            w.to_bits(),
            "{what} state[{k}]: got {g:e}, want {w:e}"
        );
    }
    let want: Vec<f32> = match obs {
        Some(o) => f64s(o).iter().map(|x| *x as f32).collect(),
        None => obs_of(env_id, state),
    };
    assert_eq!(env.obs().len(), want.len(), "{what}: observation length");
    for (k, (g, w)) in env.obs().iter().zip(&want).enumerate() {
        assert_eq!(
            g.to_bits(),
            w.to_bits(),
            "{what} obs[{k}]: got {g:e}, want {w:e}"
        );
    }
}

/// Replays all episodes of a fixture bit for bit: the reset by Gymnasium's seeding with the
/// episode's seed, then state, observation, reward and flags after every step.
fn replay(file: &str) -> usize {
    let fx = load_fixture(file);
    let h = &fx["header"];
    let env_id = h["env_id"].as_str().expect("env_id");
    let max_steps = h["max_episode_steps"].as_u64().expect("max_episode_steps") as usize;
    let episodes = fx["episodes"].as_array().expect("episodes");
    assert!(!episodes.is_empty());
    assert_eq!(
        episodes.len() as u64,
        h["n_episodes"].as_u64().expect("n_episodes")
    );
    let mut checked = 0;
    for (ei, ep) in episodes.iter().enumerate() {
        let mut env = gymnasium_env(env_id, max_steps);
        env.reset(Some(ep["reset_seed"].as_u64().expect("reset_seed")));
        let what = format!("{file} episode {ei} reset");
        let init = f64s(&ep["initial_state"]);
        assert_same(
            &what,
            env_id,
            env.inner().as_ref(),
            &init,
            ep.get("initial_obs"),
        );
        let steps = ep["steps"].as_array().expect("steps");
        assert_eq!(steps.len() as u64, ep["n_steps"].as_u64().expect("n_steps"));
        for (si, st) in steps.iter().enumerate() {
            let action = st["action"].as_u64().expect("action") as usize;
            let (reward, terminated, truncated) = {
                let s = env.step(Action::Discrete(action));
                (s.reward, s.terminated, s.truncated)
            };
            let what = format!("{file} episode {ei} step {si}");
            let want = f64s(&st["state"]);
            assert_same(&what, env_id, env.inner().as_ref(), &want, st.get("obs"));
            assert_eq!(
                reward,
                st["reward"].as_f64().expect("reward"),
                "{what} reward"
            );
            let t = st["terminated"].as_bool().expect("t");
            assert_eq!(terminated, t, "{what} terminated");
            let tr = st["truncated"].as_bool().expect("t");
            assert_eq!(truncated, tr, "{what} truncated");
            checked += 1;
        }
        let last = steps.last().expect("an episode has steps");
        let ended = ep["ended_by"].as_str().expect("ended_by");
        match ended {
            "terminated" | "truncated" => {
                assert_eq!(
                    last[ended].as_bool(),
                    Some(true),
                    "{file} episode {ei} ended_by"
                );
            }
            _ => assert!(
                ended.starts_with("cap_"),
                "{file} episode {ei}: ended_by {ended}"
            ),
        }
    }
    let total = h["n_steps_total"].as_u64().expect("n_steps_total") as usize;
    assert_eq!(checked, total);
    checked
}

#[test]
fn cartpole_matches_gymnasium_bit_exact() {
    assert!(replay("cartpole_gymnasium.json") > 0);
}

#[test]
fn mountaincar_matches_gymnasium_bit_exact() {
    assert!(replay("mountaincar_gymnasium.json") > 0);
}

#[test]
fn acrobot_matches_gymnasium_bit_exact() {
    assert!(replay("acrobot_gymnasium.json") > 0);
}

#[test]
fn lcg_check_values_from_header() {
    // The fixtures' action generator, to be sure our replay reads the same actions.
    let fx = load_fixture("cartpole_gymnasium.json");
    let chk = &fx["header"]["lcg_check"];
    let mut x: u64 = chk["lcg_seed"].as_u64().expect("seed");
    let mut actions = Vec::new();
    for _ in 0..16 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        actions.push((x >> 33) % 2);
    }
    let want: Vec<u64> = chk["first_16_actions_n2"]
        .as_array()
        .expect("a")
        .iter()
        .map(|v| v.as_u64().expect("u"))
        .collect();
    assert_eq!(actions, want);
}

/// Replays the continuous-action trajectories of `continuous_gymnasium.json` bit for bit:
/// float32 actions from the file, f64 state, reward and flags after every step.
fn replay_continuous(env_id: &str) -> usize {
    let fx = load_fixture("continuous_gymnasium.json");
    let spec = fx["envs"]
        .as_array()
        .expect("envs")
        .iter()
        .find(|e| e["env_id"] == env_id)
        .expect("env in fixture");
    let max_steps = spec["max_episode_steps"].as_u64().expect("limit") as usize;
    let (low, high) = (f64s(&spec["action_low"]), f64s(&spec["action_high"]));
    let mut checked = 0;
    for (ei, ep) in spec["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .enumerate()
    {
        let mut env = gymnasium_env(env_id, max_steps);
        env.reset(Some(ep["reset_seed"].as_u64().expect("reset_seed")));
        let init = f64s(&ep["initial_state"]);
        let what = format!("{env_id} episode {ei} reset");
        assert_same(&what, env_id, env.inner().as_ref(), &init, None);
        for (si, st) in ep["steps"].as_array().expect("steps").iter().enumerate() {
            // Actions are float32 values, exactly representable in the file's f64.
            let a64 = f64s(&st["action"]);
            assert_eq!(a64.len(), low.len(), "action width");
            let action: Vec<f32> = a64.iter().map(|a| *a as f32).collect();
            let (reward, terminated, truncated) = {
                let s = env.step(Action::Continuous(&action));
                (s.reward, s.terminated, s.truncated)
            };
            let what = format!("{env_id} episode {ei} step {si}");
            let want = f64s(&st["state"]);
            assert_same(&what, env_id, env.inner().as_ref(), &want, None);
            let r = st["reward"].as_f64().expect("reward");
            assert_eq!(reward.to_bits(), r.to_bits(), "{what} reward");
            assert_eq!(terminated, st["terminated"].as_bool().expect("t"), "{what}");
            assert_eq!(truncated, st["truncated"].as_bool().expect("t"), "{what}");
            checked += 1;
        }
    }
    assert!(
        low.iter().zip(&high).all(|(l, h)| l < h),
        "{env_id}: action bounds"
    );
    checked
}

/// Steps the fixture records for `env_id`, counted from the file (any valid fixture of this
/// format, whatever its seeds and lengths); every episode must end on its last step.
fn fixture_steps(env_id: &str) -> usize {
    let fx = load_fixture("continuous_gymnasium.json");
    let spec = fx["envs"]
        .as_array()
        .expect("envs")
        .iter()
        .find(|e| e["env_id"] == env_id)
        .expect("env in fixture");
    let episodes = spec["episodes"].as_array().expect("episodes");
    assert!(!episodes.is_empty(), "{env_id}: the fixture holds episodes");
    episodes
        .iter()
        .map(|ep| {
            let steps = ep["steps"].as_array().expect("steps");
            let last = steps.last().expect("an episode has steps");
            let ended = last["terminated"].as_bool() == Some(true)
                || last["truncated"].as_bool() == Some(true);
            assert!(ended, "{env_id}: each recorded episode runs to its end");
            steps.len()
        })
        .sum()
}

#[test]
fn pendulum_matches_gymnasium_bit_exact() {
    let n = replay_continuous("Pendulum-v1");
    assert_eq!(
        n,
        fixture_steps("Pendulum-v1"),
        "every recorded step replayed"
    );
}

#[test]
fn mountaincar_continuous_matches_gymnasium_bit_exact() {
    let n = replay_continuous("MountainCarContinuous-v0");
    assert_eq!(
        n,
        fixture_steps("MountainCarContinuous-v0"),
        "every recorded step replayed"
    );
}

/// NumPy's seeding as Gymnasium uses it, and the initial states Gymnasium draws at reset
/// (first with the seed, then the next reset without one), bit for bit.
#[test]
fn gymnasium_seeding_and_initial_states_match_numpy() {
    use maces::env::{EnvId, NpRandom, gymnasium_initial_state};
    let fx = load_fixture("numpy_random.json");
    for case in fx["seeds"].as_array().expect("seeds") {
        let seed = case["seed"].as_u64().expect("seed");
        let mut g = NpRandom::new(seed);
        for r in case["raw"].as_array().expect("raw") {
            let want: u64 = r.as_str().expect("decimal string").parse().expect("u64");
            assert_eq!(g.next_u64(), want, "seed {seed}");
        }
        let mut g = NpRandom::new(seed);
        for w in f64s(&case["uniform_m005_005"]) {
            assert_eq!(g.uniform(-0.05, 0.05).to_bits(), w.to_bits(), "seed {seed}");
        }
        for (name, states) in case["resets"].as_object().expect("resets") {
            let id: EnvId = serde_json::from_value(serde_json::json!(name)).expect("env id");
            let mut g = NpRandom::new(seed);
            for (k, want) in states.as_array().expect("two").iter().enumerate() {
                let got = gymnasium_initial_state(id, &mut g).expect("classic control");
                let want = f64s(want);
                assert_eq!(got.len(), want.len());
                for (a, b) in got.iter().zip(&want) {
                    assert_eq!(a.to_bits(), b.to_bits(), "{name} seed {seed} reset {k}");
                }
            }
        }
    }
}

/// Acrobot over 3000 steps without a time limit (`acrobot_long.json`, seeds no other fixture
/// uses): reset by Gymnasium's seeding, then the f64 state and the float32 observation equal
/// Gymnasium's to the bit at every recorded step.
#[test]
fn acrobot_stays_bit_exact_over_long_episodes() {
    let fx = load_fixture("acrobot_long.json");
    let steps = fx["header"]["steps"].as_u64().expect("steps") as usize;
    let episodes = fx["episodes"].as_array().expect("episodes");
    assert!(!episodes.is_empty());
    let mut compared = 0;
    for ep in episodes {
        let seed = ep["seed"].as_u64().expect("seed");
        let id = maces::env::registry::find("Acrobot-v1").expect("Acrobot-v1");
        let Some(Ok(maces::env::Unwrapped::State(mut env))) = id.unwrapped(0) else {
            panic!("Acrobot-v1 unwrapped has a state");
        };
        env.reset(Some(seed));
        let points = ep["points"].as_array().expect("points");
        let mut x = seed;
        let mut next = points.iter().peekable();
        let mut terminations = 0;
        for t in 0..=steps {
            if t > 0 {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let a = ((x >> 33) % 3) as usize;
                terminations += usize::from(env.step(Action::Discrete(a)).terminated);
            }
            let Some(p) = next.next_if(|p| p["step"].as_u64() == Some(t as u64)) else {
                continue;
            };
            let (want_s, want_o) = (f64s(&p["state"]), f64s(&p["obs"]));
            assert_eq!(env.state().len(), want_s.len());
            assert_eq!(env.obs().len(), want_o.len());
            for (k, (g, w)) in env.state().iter().zip(&want_s).enumerate() {
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "seed {seed} step {t} state[{k}]: got {g:e}, want {w:e}"
                );
            }
            for (k, (g, w)) in env.obs().iter().zip(&want_o).enumerate() {
                assert_eq!(
                    f64::from(*g).to_bits(),
                    w.to_bits(),
                    "seed {seed} step {t} obs[{k}]"
                );
            }
            compared += 1;
        }
        assert!(
            next.next().is_none(),
            "seed {seed}: a recorded step was not reached"
        );
        assert_eq!(
            terminations as u64,
            ep["terminations"].as_u64().expect("terminations"),
            "seed {seed}: terminations"
        );
    }
    let recorded: usize = episodes
        .iter()
        .map(|e| e["points"].as_array().expect("points").len())
        .sum();
    assert_eq!(compared, recorded);
}
