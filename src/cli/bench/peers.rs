//! The peers: the Python interpreter with torch, the peer scripts, and rounds that
//! alternate ours and theirs.

use maces::stats::quantile;
use std::path::PathBuf;

/// Runs `scripts/peer_sb3.py speed` (Stable-Baselines3's DDPG, TD3 or SAC, by its
/// `peer_sb3.py` name, on Pendulum-v1, one thread).
pub fn bench_peer_sb3_box(algorithm: &str, steps: u64, small: bool) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_sb3.py");
    let mut args = vec![
        "speed".to_string(),
        steps.to_string(),
        algorithm.to_string(),
    ];
    if small {
        args.push("small".into());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    run_peer(&script, &args, "us_per_step")
}

/// Runs `scripts/peer_sb3.py ppo-speed ROLLOUTS`: Stable-Baselines3's PPO env steps per
/// second on 8 CartPole-v1 envs, one thread.
pub fn bench_peer_sb3_ppo(rollouts: u64) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_sb3.py");
    run_peer(
        &script,
        &["ppo-speed", &rollouts.to_string()],
        "steps_per_s",
    )
}

/// The Python that runs the peers: `$MACES_PEER_PYTHON`, or this repository's
/// `.venv-peers/bin/python` (found from any working folder).
pub(crate) fn peer_python() -> Result<PathBuf, String> {
    let python = std::env::var_os("MACES_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv-peers/bin/python")
        });
    if python.exists() {
        Ok(python)
    } else {
        Err(format!(
            "{} not found (set MACES_PEER_PYTHON to a Python with torch and gymnasium)",
            python.display()
        ))
    }
}

/// Runs a peer script on one thread and returns the number `key` of the JSON line it prints last.
pub(crate) fn run_peer(script: &std::path::Path, args: &[&str], key: &str) -> Result<f64, String> {
    if !script.exists() {
        return Err(format!("{} not found", script.display()));
    }
    let python = peer_python()?;
    let out = std::process::Command::new(&python)
        .arg(script)
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "peer failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| format!("peer printed no JSON: {text}"))?;
    v[key]
        .as_f64()
        .ok_or_else(|| format!("peer JSON has no {key}"))
}

/// Runs `scripts/peer_cnn_update.py` (PyTorch CPU, one thread) on the Nature (`nature`) or
/// the small network at batch 128 (under bf16 autocast with `bf16`), if possible.
pub fn bench_peer_cnn(nature: bool, bf16: bool) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_cnn_update.py");
    let net = if nature { "nature" } else { "small" };
    let mut args = vec!["--net", net, "--batch", "128", "--reps", "3"];
    if bf16 {
        args.push("--bf16");
    }
    run_peer(&script, &args, "ms_per_update")
}

/// `rounds` rounds of `ours` then `theirs` (the peer left out after its first failure): the
/// median of ours, the median of theirs or its error, and each round's ours / theirs.
pub(crate) fn alternate(
    rounds: usize,
    mut ours: impl FnMut() -> f64,
    mut theirs: impl FnMut() -> Result<f64, String>,
) -> (f64, Result<f64, String>, Vec<f64>) {
    let (mut mine, mut peer, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut failure = None;
    for _ in 0..rounds.max(1) {
        let m = ours();
        mine.push(m);
        if failure.is_none() {
            match theirs() {
                Ok(p) => {
                    peer.push(p);
                    ratios.push(m / p);
                }
                Err(e) => failure = Some(e),
            }
        }
    }
    let peer = match failure {
        Some(e) => Err(e),
        None => Ok(quantile(&peer, 0.5)),
    };
    (quantile(&mine, 0.5), peer, ratios)
}

/// Runs the PyTorch peer's speed mode for `steps` steps, if a Python with torch is found
/// (`scripts/peer_dqn_cartpole.py` of this repository, or `$MACES_ANCHORS/dqn_cartpole.py`).
pub fn bench_peer(steps: u64) -> Result<f64, String> {
    let script = match std::env::var_os("MACES_ANCHORS") {
        Some(dir) => PathBuf::from(dir).join("dqn_cartpole.py"),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_dqn_cartpole.py"),
    };
    run_peer(
        &script,
        &["speed", "--steps", &steps.to_string()],
        "us_per_step",
    )
}

/// The PyTorch peer's µs per step with the 4-64-64-2 network at batch 64.
pub fn bench_peer_wide(steps: u64) -> Result<f64, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_dqn_cartpole.py");
    let steps = steps.to_string();
    run_peer(
        &script,
        &[
            "speed", "--steps", &steps, "--hidden", "64,64", "--batch", "64",
        ],
        "us_per_step",
    )
}

/// Runs `scripts/peer_tabular_qlearning.py` (Python + Gymnasium Q-learning on FrozenLake
/// 8×8), if a Python with gymnasium is found: its agent steps per second.
pub fn bench_peer_tabular(steps: u64) -> Result<f64, String> {
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_tabular_qlearning.py");
    run_peer(&script, &["--steps", &steps.to_string()], "steps_per_s")
}

#[cfg(test)]
mod alternate_tests {
    use super::alternate;

    #[test]
    fn alternating_rounds_pair_each_figure_with_its_peer() {
        let mut ours = [3.0, 1.0, 2.0].into_iter();
        let mut theirs = [30.0, 20.0, 4.0].into_iter();
        let (m, p, r) = alternate(
            3,
            || ours.next().unwrap_or(0.0),
            || Ok(theirs.next().unwrap_or(0.0)),
        );
        assert_eq!((m, p), (2.0, Ok(20.0)));
        assert_eq!(r, vec![0.1, 0.05, 0.5]);
    }

    #[test]
    fn a_failing_peer_is_asked_once_and_reported() {
        let mut asked = 0;
        let (m, p, r) = alternate(
            3,
            || 5.0,
            || {
                asked += 1;
                Err("no torch".to_string())
            },
        );
        assert_eq!(
            (m, p, r.len(), asked),
            (5.0, Err("no torch".to_string()), 0, 1)
        );
    }
}
