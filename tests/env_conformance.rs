//! Replays every Gymnasium trajectory in the fixtures and compares state, reward and flags.

mod common;
use common::{f64s, load_fixture};
use maces::env::{
    Acrobot, Action, CartPole, Env, MountainCar, MountainCarContinuous, Pendulum, StateEnv,
    TimeLimit,
};

/// Replays all episodes of a fixture; `tol` = 0 means bit-exact.
fn replay<E: StateEnv>(file: &str, make: impl Fn() -> E, tol: f64) -> usize {
    let fx = load_fixture(file);
    let max_steps = fx["header"]["max_episode_steps"]
        .as_u64()
        .expect("max_episode_steps") as usize;
    let episodes = fx["episodes"].as_array().expect("episodes");
    assert!(!episodes.is_empty());
    let mut checked = 0;
    for (ei, ep) in episodes.iter().enumerate() {
        let mut env = TimeLimit::new(make(), max_steps);
        env.reset(Some(0));
        env.inner_mut().set_state(&f64s(&ep["initial_state"]));
        let steps = ep["steps"].as_array().expect("steps");
        assert_eq!(steps.len() as u64, ep["n_steps"].as_u64().expect("n_steps"));
        for (si, st) in steps.iter().enumerate() {
            let action = st["action"].as_u64().expect("action") as usize;
            let (reward, terminated, truncated) = {
                let s = env.step(Action::Discrete(action));
                (s.reward, s.terminated, s.truncated)
            };
            let want = f64s(&st["state"]);
            let got = env.inner().state();
            for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                let ok = if tol == 0.0 {
                    g.to_bits() == w.to_bits()
                } else {
                    (g - w).abs() <= tol * w.abs().max(1.0)
                };
                assert!(
                    ok,
                    "{file} episode {ei} step {si} state[{k}]: got {g:e}, want {w:e}"
                );
            }
            if let Some(obs) = st.get("obs") {
                for (g, w) in env.obs().iter().zip(f64s(obs)) {
                    assert!(
                        (*g as f64 - w).abs() <= 1e-6,
                        "{file} episode {ei} step {si} obs"
                    );
                }
            }
            assert_eq!(
                reward,
                st["reward"].as_f64().expect("reward"),
                "{file} ep {ei} step {si} reward"
            );
            assert_eq!(
                terminated,
                st["terminated"].as_bool().expect("t"),
                "{file} ep {ei} step {si} terminated"
            );
            assert_eq!(
                truncated,
                st["truncated"].as_bool().expect("t"),
                "{file} ep {ei} step {si} truncated"
            );
            checked += 1;
        }
    }
    let total = fx["header"]["n_steps_total"]
        .as_u64()
        .expect("n_steps_total") as usize;
    assert_eq!(checked, total);
    checked
}

#[test]
fn cartpole_matches_gymnasium_bit_exact() {
    assert!(replay("cartpole_gymnasium.json", || CartPole::new(0), 0.0) > 0);
}

#[test]
fn mountaincar_matches_gymnasium_bit_exact() {
    assert!(replay("mountaincar_gymnasium.json", || MountainCar::new(0), 0.0) > 0);
}

#[test]
fn acrobot_matches_gymnasium_bit_exact() {
    assert!(replay("acrobot_gymnasium.json", || Acrobot::new(0), 0.0) > 0);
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
fn replay_continuous<E: StateEnv>(env_id: &str, make: impl Fn() -> E) -> usize {
    let fx = load_fixture("continuous_gymnasium.json");
    let spec = fx["envs"]
        .as_array()
        .expect("envs")
        .iter()
        .find(|e| e["env_id"] == env_id)
        .expect("env in fixture");
    let max_steps = spec["max_episode_steps"].as_u64().expect("limit") as usize;
    let mut checked = 0;
    for (ei, ep) in spec["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .enumerate()
    {
        let mut env = TimeLimit::new(make(), max_steps);
        env.reset(Some(0));
        env.inner_mut().set_state(&f64s(&ep["initial_state"]));
        for (si, st) in ep["steps"].as_array().expect("steps").iter().enumerate() {
            // Actions are float32 values, exactly representable in the file's f64.
            let action: Vec<f32> = f64s(&st["action"]).iter().map(|a| *a as f32).collect();
            let (reward, terminated, truncated) = {
                let s = env.step(Action::Continuous(&action));
                (s.reward, s.terminated, s.truncated)
            };
            let want = f64s(&st["state"]);
            for (k, (g, w)) in env.inner().state().iter().zip(&want).enumerate() {
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "{env_id} episode {ei} step {si} state[{k}]: got {g:e}, want {w:e}"
                );
            }
            let r = st["reward"].as_f64().expect("reward");
            assert_eq!(
                reward.to_bits(),
                r.to_bits(),
                "{env_id} ep {ei} step {si} reward"
            );
            assert_eq!(terminated, st["terminated"].as_bool().expect("t"));
            assert_eq!(truncated, st["truncated"].as_bool().expect("t"));
            checked += 1;
        }
    }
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
    let n = replay_continuous("Pendulum-v1", || Pendulum::new(0));
    assert_eq!(
        n,
        fixture_steps("Pendulum-v1"),
        "every recorded step replayed"
    );
}

#[test]
fn mountaincar_continuous_matches_gymnasium_bit_exact() {
    let n = replay_continuous("MountainCarContinuous-v0", || MountainCarContinuous::new(0));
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
