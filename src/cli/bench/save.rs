//! The saving figure: what `--save every:100` costs a Table 6.1 trial, measured as whole
//! runs with and without it (alternated) and as the time of one agent file write.

use maces::experiment::{Experiment, RunOptions, SaveSpec, run_experiment};
use maces::stats::quantile;
use std::path::Path;
use std::time::Instant;

/// What saving cost.
#[derive(Debug, Clone, Copy)]
pub struct SaveCost {
    /// Trials per run.
    pub trials: usize,
    /// Median seconds of a run without saving.
    pub plain_s: f64,
    /// Median seconds of the same run with `--save every:100`.
    pub saving_s: f64,
    /// Agent files one saving run writes.
    pub files: usize,
    /// Median µs of one file write (the thesis DQN agent).
    pub write_us: f64,
}

fn table_61_dqn(trials: u64) -> Experiment {
    let text = include_str!("../../../experiments/table-6.1.toml");
    let mut exp = match Experiment::parse(text) {
        Ok(e) => e,
        Err(e) => unreachable!("the shipped Table 6.1 config is valid: {e}"),
    };
    exp.variants.retain(|v| v.name == "dqn");
    if let Err(e) = exp.set_trials(trials) {
        unreachable!("{trials} trials are allowed: {e}");
    }
    exp
}

fn timed_run(exp: &Experiment, out: &Path, save: Option<SaveSpec>) -> f64 {
    let _ = std::fs::remove_dir_all(out);
    let opts = RunOptions {
        out: out.to_path_buf(),
        threads: 1,
        save,
        ..RunOptions::default()
    };
    let t = Instant::now();
    if let Err(e) = run_experiment(exp, &opts) {
        eprintln!("save bench run failed: {e}");
    }
    t.elapsed().as_secs_f64()
}

fn files_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "safetensors") {
                out.push(p);
            }
        }
    }
    out
}

/// `trials` Table 6.1 DQN trials on one thread, `rounds` times each way, alternated.
pub fn bench_save(trials: u64, rounds: usize) -> SaveCost {
    let exp = table_61_dqn(trials);
    let root = std::env::temp_dir().join(format!("maces-bench-save-{}", std::process::id()));
    let every = SaveSpec {
        every: Some(100),
        ..SaveSpec::default()
    };
    let (mut plain, mut saving) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        plain.push(timed_run(&exp, &root.join("plain"), None));
        saving.push(timed_run(&exp, &root.join("saving"), Some(every)));
    }
    let files = files_under(&root.join("saving"));
    let mut write_us = Vec::new();
    if let Some(p) = files.first()
        && let Ok(f) = maces::experiment::agent_file::AgentFile::read(p)
    {
        let to = root.join("one.safetensors");
        for _ in 0..50 {
            let t = Instant::now();
            if f.write(&to).is_err() {
                break;
            }
            write_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    SaveCost {
        trials: trials as usize,
        plain_s: quantile(&plain, 0.5),
        saving_s: quantile(&saving, 0.5),
        files: files.len(),
        write_us: if write_us.is_empty() {
            f64::NAN
        } else {
            quantile(&write_us, 0.5)
        },
    }
}

/// What a mid-trial checkpoint of one Find the Goal agent costs.
#[derive(Debug, Clone, Copy)]
pub struct CheckpointCost {
    /// Transitions in the agent's buffer.
    pub transitions: usize,
    /// Bytes of the agent's state (learner and environment).
    pub bytes: usize,
    /// Seconds to capture the state, checksum it and write it synced.
    pub write_s: f64,
    /// Seconds to read it back into a fresh agent.
    pub restore_s: f64,
}

/// The `table-6.4-small` agent (small CNN, 10 000 transitions of (4, 84, 84) frame stacks,
/// PER) with a full buffer of random-walk transitions: one checkpoint written and restored.
pub fn bench_checkpoint_ftg() -> Result<CheckpointCost, String> {
    use maces::agent::{DqnAgent, DqnConfig, Learner};
    use maces::env::{Action, Env};
    use maces::replay::Transition;
    let text = include_str!("../../../experiments/table-6.4-small.toml");
    let exp = Experiment::parse(text).map_err(|e| e.to_string())?;
    let v = &exp.variants[0];
    let envs = maces::experiment::builtin_envs();
    let seeds = maces::experiment::agent_seeds(exp.seed, v, 0, 0);
    let mut env = envs(v, seeds.environment).map_err(|e| e.to_string())?;
    let (observation, actions) = (env.observation_space(), env.action_space());
    let Some(cfg) = v.agent.get::<DqnConfig>() else {
        return Err("the table-6.4-small learner is not a DQN".into());
    };
    let build =
        || DqnAgent::new(cfg.clone(), &observation, &actions, seeds).map_err(|e| e.to_string());
    let mut learner = build()?;
    let capacity = cfg.buffer_size;
    let mut rng = maces::rng::Rng::new(5);
    let mut obs = env.reset(Some(1)).to_vec();
    for seq in 0..capacity as u32 {
        let step = env.step(Action::Discrete(rng.below(3) as usize));
        let next = step.obs.to_vec();
        let t = Transition {
            s: &obs,
            a: 0,
            r: step.reward as f32,
            terminal: step.terminated,
            s2: &next,
            origin: 0,
            seq,
        };
        learner.store(&t, None);
        obs = if step.done() {
            env.reset(None).to_vec()
        } else {
            next
        };
    }
    let path = std::env::temp_dir().join(format!("maces-bench-ckpt-{}.ckpt", std::process::id()));
    let t = Instant::now();
    let state = learner.save_state().map_err(|e| e.to_string())?;
    let env_state = env.save_state().map_err(|e| e.to_string())?;
    let mut bytes = state.clone();
    bytes.extend_from_slice(&env_state);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    std::fs::write(&path, &bytes)
        .and_then(|()| std::fs::File::open(&path)?.sync_all())
        .map_err(|e| e.to_string())?;
    let write_s = t.elapsed().as_secs_f64();
    let mut fresh = build()?;
    let t = Instant::now();
    let read = std::fs::read(&path).map_err(|e| e.to_string())?;
    fresh
        .load_state(&read[..state.len()])
        .map_err(|e| e.to_string())?;
    let restore_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    Ok(CheckpointCost {
        transitions: capacity,
        bytes: bytes.len(),
        write_s,
        restore_s,
    })
}
