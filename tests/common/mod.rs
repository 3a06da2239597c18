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

use std::path::PathBuf;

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
