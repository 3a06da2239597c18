//! Shared helpers for integration tests: locating and loading fixtures, and the small
//! CartPole learner the run tests share.
#![allow(dead_code)]

/// The `[env]` and `[agent]` sections of the small CartPole-v0 DQN (16-8 MLP, 5000-transition
/// buffer, ε to 0 over 2000 frames) the run tests share, as a literal for `concat!`.
#[macro_export]
macro_rules! cartpole_env_and_agent {
    () => {
        r#"[env]
id = "CartPole-v0"
[agent]
hidden = [16, 8]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 5000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 2000
"#
    };
}

/// The `[agent]` section of the small DQN player (one 16-unit layer, 2000-transition buffer,
/// ε to 0.1 over 500 frames) the Markov-game tests share, as a literal for `concat!`.
#[macro_export]
macro_rules! game_player_agent {
    () => {
        r#"[agent]
hidden = [16]
lr = 1e-3
gamma = 0.99
batch_size = 16
buffer_size = 2000
eps_start = 1.0
eps_final = 0.1
eps_decay_frames = 500
"#
    };
}

use std::path::PathBuf;

pub mod redis_server;

/// Whether `CI` is set to a truthy value (`true`, `1`, `yes`, any case): then a test must
/// run, not skip, when a part it needs is missing.
pub fn in_ci() -> bool {
    std::env::var("CI")
        .is_ok_and(|v| matches!(v.to_ascii_lowercase().as_str(), "true" | "1" | "yes"))
}

/// The fixtures folder: `$MACES_FIXTURES`, or the repository's own `tests/fixtures`.
pub fn fixtures_dir() -> PathBuf {
    match std::env::var_os("MACES_FIXTURES") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"),
    }
}

/// Parses one fixture file as JSON, with a message naming the path when it fails.
pub fn load_fixture(name: &str) -> serde_json::Value {
    let path = fixtures_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read fixture {} (set MACES_FIXTURES): {e}",
            path.display()
        )
    });
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("fixture {} is not JSON: {e}", path.display()))
}

/// A JSON array of numbers as f64.
pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// Relative difference, safe at zero.
pub fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300).max(a.abs()).max(1e-12)
}

/// Every result line of a results folder's `*.jsonl` files without their wall times,
/// sorted by (variant, trial, agent): what two runs of one config must agree on.
pub fn untimed_lines(dir: &std::path::Path) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).expect("results folder").flatten() {
        if e.path().extension().is_some_and(|x| x == "jsonl") {
            let text = std::fs::read_to_string(e.path()).expect("results");
            for l in text.lines() {
                let mut j: serde_json::Value = serde_json::from_str(l).expect("json line");
                let o = j.as_object_mut().expect("object");
                o.remove("wall_s");
                o.remove("sharing_wall_s");
                out.push(j);
            }
        }
    }
    out.sort_by_key(|j| {
        (
            j["variant"].to_string(),
            j["trial"].as_u64(),
            j["agent"].as_u64(),
        )
    });
    out
}

/// Asserts |got − want| ≤ tol · max(|want|, floor) elementwise: relative, with `floor` the
/// scale below which values are judged absolutely (values near zero come from cancelling
/// sums, whose error follows their terms, not their result).
pub fn close_rel<T: maces::nn::Real>(what: &str, got: &[T], want: &[f64], tol: f64, floor: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let g = g.to_f64().expect("finite");
        let err = (g - w).abs() / w.abs().max(floor);
        assert!(
            err <= tol,
            "{what}[{i}]: got {g:e}, want {w:e}, rel err {err:e} > {tol:e}"
        );
    }
}

/// Asserts that parameters moved as the fixture's did: `got_after − before` against
/// `want_after − before`, relative with a floor (`close_rel`), so that a step far smaller
/// than the parameters (a Polyak target's τ·Δ) is checked, not lost in their size.
pub fn moved_as<T: maces::nn::Real>(
    what: &str,
    before: &[f64],
    got_after: &[T],
    want_after: &[f64],
    tol: f64,
    floor: f64,
) {
    assert_eq!(before.len(), want_after.len(), "{what}: length");
    let got: Vec<f64> = got_after
        .iter()
        .zip(before)
        .map(|(g, b)| g.to_f64().expect("finite") - b)
        .collect();
    let want: Vec<f64> = want_after.iter().zip(before).map(|(w, b)| w - b).collect();
    assert!(
        want.iter().any(|d| *d != 0.0),
        "{what}: the fixture's parameters did not move"
    );
    close_rel(&format!("{what} (change)"), &got, &want, tol, floor);
}

/// `v` in the float type `T`.
pub fn cast<T: maces::nn::Real>(v: &[f64]) -> Vec<T> {
    v.iter().map(|x| T::from(*x).expect("cast")).collect()
}

/// Rows of a JSON matrix, transposed to feature-major `[dim][stride]`.
pub fn feature_major<T: maces::nn::Real>(
    rows: &serde_json::Value,
    stride: usize,
) -> (Vec<T>, usize, usize) {
    let rows: Vec<Vec<f64>> = rows.as_array().expect("rows").iter().map(f64s).collect();
    let (n, d) = (rows.len(), rows[0].len());
    let mut out = vec![T::zero(); d * stride];
    for (b, r) in rows.iter().enumerate() {
        for (i, x) in r.iter().enumerate() {
            out[i * stride + b] = T::from(*x).expect("cast");
        }
    }
    (out, n, d)
}

/// The layers of a PyTorch MLP state dict in order (`l0`, `l1`, …), as many as it holds.
pub fn state_dict_layers(params: &serde_json::Value) -> Vec<String> {
    let obj = params.as_object().expect("a state dict");
    let layers: Vec<String> = (0..)
        .map(|i| format!("l{i}"))
        .take_while(|l| obj.contains_key(&format!("{l}.weight")))
        .collect();
    assert_eq!(
        obj.len(),
        2 * layers.len(),
        "only l<i>.weight and l<i>.bias"
    );
    layers
}

/// The MLP's layer sizes read from a state dict's weight shapes (W[out][in] per layer).
pub fn mlp_sizes(params: &serde_json::Value) -> Vec<usize> {
    let mut sizes = Vec::new();
    for l in state_dict_layers(params) {
        let w = params[format!("{l}.weight")].as_array().expect("weight");
        let cols = w[0].as_array().expect("row").len();
        if sizes.is_empty() {
            sizes.push(cols);
        }
        assert_eq!(
            sizes.last(),
            Some(&cols),
            "{l}: input matches the layer before"
        );
        sizes.push(w.len());
    }
    sizes
}

/// A PyTorch MLP state dict flattened into maces's layout (per layer: W[out][in], then b).
pub fn flat_state_dict(params: &serde_json::Value) -> Vec<f64> {
    let mut out = Vec::new();
    for l in state_dict_layers(params) {
        for row in params[format!("{l}.weight")].as_array().expect("weight") {
            out.extend(f64s(row));
        }
        out.extend(f64s(&params[format!("{l}.bias")]));
    }
    out
}

/// A peer's ETC sample fixture (`etc` and `header`), at least 20 trials: (ETCs, header).
pub fn peer_sample(fixture: &str) -> (Vec<f64>, serde_json::Value) {
    let mut fx = load_fixture(fixture);
    let peer = f64s(&fx["etc"]);
    assert!(peer.len() >= 20, "a peer sample of at least 20 trials");
    (peer, fx["header"].take())
}

/// The number `key` of a fixture header, with a message naming the key when it is missing.
pub fn header_num(h: &serde_json::Value, key: &str) -> f64 {
    h[key].as_f64().unwrap_or_else(|| panic!("header.{key}"))
}

/// The layer sizes `key` of a fixture header (e.g. `hidden`).
pub fn header_sizes(h: &serde_json::Value, key: &str) -> Vec<usize> {
    f64s(&h[key]).iter().map(|x| *x as usize).collect()
}

/// Runs `exp` on 2 threads and asserts its trials' ETCs are not told apart from `peer`
/// (see [`assert_not_told_apart`]).
pub fn assert_etc_like_peer(what: &str, exp: &maces::experiment::Experiment, peer: &[f64]) {
    let rs = maces::experiment::Runner::new(exp)
        .threads(2)
        .run()
        .expect("run");
    let ours: Vec<f64> = rs.iter().map(|r| r.etc as f64).collect();
    assert_not_told_apart(what, &ours, peer);
}

/// Asserts that a two-sided two-sample K-S test at the 1 % level does not tell `ours` from
/// the peer's sample; the message gives both means and medians, D and p.
pub fn assert_not_told_apart(what: &str, ours: &[f64], peer: &[f64]) {
    use maces::stats::{Alternative, Method, ks_2samp};
    let ks = ks_2samp(ours, peer, Alternative::TwoSided, Method::Auto).expect("K-S");
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let median = |x: &[f64]| {
        let mut v = x.to_vec();
        v.sort_by(f64::total_cmp);
        (v[(v.len() - 1) / 2] + v[v.len() / 2]) / 2.0
    };
    assert!(
        ks.pvalue >= 0.01,
        "{what}: maces mean {:.4} (median {}) vs the peer's {:.4} (median {}): K-S D {:.3}, p {:.2e}",
        mean(ours),
        median(ours),
        mean(peer),
        median(peer),
        ks.statistic,
        ks.pvalue
    );
}

/// Plays `game` (episodes of `max_steps`) 70 steps on LCG actions, saves it, loads the
/// state into a copy built with another seed, and checks that both then give the same
/// observations, rewards and ends for 200 steps (resets included).
pub fn assert_game_resumes(game: &maces::env::game::GameId, max_steps: usize) {
    use maces::env::game::Game;
    use maces::env::{Action, Space};
    let mut a = game.make(Some(max_steps), 5).expect("a native game");
    let Space::Discrete(actions) = a.action_space(0) else {
        panic!("a discrete game");
    };
    let act = |g: &mut dyn Game, lcg: &mut u64| {
        let acts: Vec<Action<'_>> = (0..g.agents())
            .map(|_| {
                *lcg = lcg.wrapping_mul(6364136223846793005).wrapping_add(1);
                Action::Discrete((*lcg >> 33) as usize % actions)
            })
            .collect();
        g.step(&acts);
        if g.last(0).done() {
            g.reset(None);
        }
    };
    a.reset(Some(5));
    let mut lcg = 99u64;
    for _ in 0..70 {
        act(&mut *a, &mut lcg);
    }
    let saved = a.save_state().expect("saved");
    let mut b = game.make(Some(max_steps), 12345).expect("a native game");
    b.load_state(&saved).expect("loaded");
    let mut lcg2 = lcg;
    for _ in 0..200 {
        act(&mut *a, &mut lcg);
        act(&mut *b, &mut lcg2);
        for i in 0..a.agents() {
            assert_eq!(a.last(i), b.last(i));
        }
    }
}

/// The discrete actions of one recorded game step (`step["actions"]`, one per agent).
pub fn fixture_actions(step: &serde_json::Value) -> Vec<maces::env::Action<'static>> {
    step["actions"]
        .as_array()
        .expect("actions")
        .iter()
        .map(|a| maces::env::Action::Discrete(a.as_u64().expect("an action") as usize))
        .collect()
}
