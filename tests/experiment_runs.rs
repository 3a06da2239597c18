//! Whole-run properties: thread-count independence, kill-and-resume, bad-input messages,
//! and that the shipped DQN learns CartPole.

mod common;

use maces::experiment::{Experiment, RunOptions, TrialResult, run_experiment};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SMALL: &str = concat!(
    r#"
name = "small"
seed = 99
trials = 6
[goal]
window = 5
bound = 60.0
max_episodes = 120
"#,
    cartpole_env_and_agent!(),
    r#"[[variants]]
name = "uniform"
[[variants]]
name = "per-fasterrl"
compat = "fasterrl"
agent.prioritized = true
"#
);

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn strip(rs: &[TrialResult]) -> Vec<TrialResult> {
    rs.iter().map(TrialResult::without_timing).collect()
}

fn opts(out: &Path, threads: usize) -> RunOptions {
    RunOptions {
        threads,
        out: out.to_path_buf(),
        resume: false,
        variants: vec![],
        tensorboard: None,
        ..RunOptions::default()
    }
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let exp = Experiment::parse(SMALL).expect("config");
    let d1 = tmp("t1");
    let d2 = tmp("t2");
    let one = run_experiment(&exp, &opts(&d1, 1)).expect("run 1 thread");
    let two = run_experiment(&exp, &opts(&d2, 2)).expect("run 2 threads");
    assert_eq!(one.len(), 12);
    assert!(
        strip(&one) == strip(&two),
        "results differ between 1 and 2 threads"
    );
    // Different trials really differ (seeds are per trial).
    assert!(
        one.iter()
            .any(|r| r.episode_rewards != one[0].episode_rewards)
    );
    std::fs::remove_dir_all(&d1).ok();
    std::fs::remove_dir_all(&d2).ok();
}

#[test]
fn existing_results_are_not_overwritten_without_resume() {
    let exp = Experiment::parse(SMALL).expect("config");
    let d = tmp("exists");
    let mut o = opts(&d, 2);
    o.variants = vec!["uniform".into()];
    let first = run_experiment(&exp, &o).expect("first run");
    let e = run_experiment(&exp, &o).expect_err("second run must refuse");
    assert!(e.to_string().contains("--resume"), "{e}");
    // Resuming a complete run does nothing and returns the same results.
    o.resume = true;
    let again = run_experiment(&exp, &o).expect("resume");
    let untimed = |rs: &[TrialResult]| {
        let mut v: Vec<TrialResult> = rs.iter().map(TrialResult::without_timing).collect();
        v.sort_by_key(|r| (r.trial, r.agent));
        v
    };
    assert_eq!(first.len(), 6);
    assert_eq!(
        untimed(&again),
        untimed(&first),
        "resume returned other results"
    );
    // A different config cannot resume into the same folder.
    let mut other = exp.clone();
    other.seed = 5;
    let e = run_experiment(&other, &o).expect_err("mixed configs");
    assert!(e.to_string().contains("different config"), "{e}");
    std::fs::remove_dir_all(&d).ok();
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_maces")
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|s| s.lines().count())
        .unwrap_or(0)
}

fn read_sorted(dir: &Path) -> Vec<TrialResult> {
    let mut out = Vec::new();
    for v in ["uniform", "per-fasterrl"] {
        let text = std::fs::read_to_string(dir.join(format!("{v}.jsonl"))).expect("results file");
        out.extend(
            text.lines()
                .map(|l| serde_json::from_str::<TrialResult>(l).expect("line")),
        );
    }
    out.sort_by(|a, b| (&a.variant, a.trial).cmp(&(&b.variant, b.trial)));
    strip(&out)
}

#[test]
fn killed_run_resumes_to_the_same_results() {
    let d = tmp("kill");
    let cfg = d.join("small.toml");
    std::fs::write(&cfg, SMALL.replace("trials = 6", "trials = 10")).expect("write config");
    let run = |out: &Path, resume: bool| {
        let mut c = Command::new(bin());
        c.arg("run")
            .arg(&cfg)
            .arg("--out")
            .arg(out)
            .args(["--threads", "2", "--quiet"]);
        if resume {
            c.arg("--resume");
        }
        c.stdout(Stdio::null()).stderr(Stdio::null());
        c
    };
    // Uninterrupted reference.
    let full = d.join("full");
    assert!(run(&full, false).status().expect("run").success());
    // Interrupted: kill once a few trials are on disk.
    let part = d.join("part");
    let mut child = run(&part, false).spawn().expect("spawn");
    let f = part.join("small").join("uniform.jsonl");
    let t = Instant::now();
    while lines(&f) < 3 && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("kill");
    child.wait().expect("wait");
    let before = lines(&f) + lines(&part.join("small").join("per-fasterrl.jsonl"));
    assert!((3..20).contains(&before), "killed after {before} trials");
    assert!(run(&part, true).status().expect("resume").success());
    let a = read_sorted(&full.join("small"));
    let b = read_sorted(&part.join("small"));
    assert_eq!(a.len(), 20);
    assert!(a == b, "resumed run differs from the uninterrupted one");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn partial_last_line_is_repaired_on_resume() {
    let d = tmp("partial");
    let exp = Experiment::parse(SMALL).expect("config");
    let mut o = opts(&d, 2);
    o.variants = vec!["uniform".into()];
    let full = run_experiment(&exp, &o).expect("run");
    let f = d.join("small").join("uniform.jsonl");
    let text = std::fs::read_to_string(&f).expect("read");
    // Drop the last two lines and leave half of one, as a crash mid-write would.
    let ls: Vec<&str> = text.lines().collect();
    let mut cut = ls[..ls.len() - 2].join("\n");
    cut.push('\n');
    cut.push_str(&ls[ls.len() - 2][..40]);
    std::fs::write(&f, cut).expect("write");
    o.resume = true;
    let resumed = run_experiment(&exp, &o).expect("resume");
    assert!(strip(&resumed) == strip(&full), "repaired resume differs");
    assert_eq!(lines(&f), 6);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_config_gets_a_clear_message_not_a_panic() {
    let d = tmp("bad");
    let cfg = d.join("bad.toml");
    std::fs::write(&cfg, SMALL.replace("lr = 1e-3", "lr = -0.5")).expect("write");
    let out = Command::new(bin())
        .arg("run")
        .arg(&cfg)
        .arg("--out")
        .arg(&d)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("agent.lr") && err.contains("-0.5") && err.contains("> 0"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let out = Command::new(bin())
        .arg("run")
        .arg(d.join("missing.toml"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn shipped_configs_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("experiments folder") {
        let p = entry.expect("entry").path();
        if p.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let e = Experiment::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        // A team's every member is checked as its own kind.
        let views: Vec<_> = e.variants.iter().flat_map(|v| v.agent_views()).collect();
        for v in views.iter().map(|v| &**v) {
            if v.env.id == maces::env::EnvId::FindTheGoal {
                // Table 6.4's code values (spec §8) in the original mission's room, at the
                // thesis's bound 0.35 and the script's 0.40 (the "-0.40" variants).
                let bound = if v.name.ends_with("-0.40") {
                    0.40
                } else {
                    0.35
                };
                assert_eq!(
                    (v.goal.window, v.goal.bound, v.goal.max_episodes),
                    (5, bound, 100),
                    "{}",
                    v.name
                );
                assert_eq!(
                    (v.env.layout, v.env.max_episode_steps),
                    (Some(maces::env::Layout::Classroom), Some(1000))
                );
                assert_eq!(
                    (
                        v.agent.get::<maces::agent::DqnConfig>().expect("dqn").lr,
                        v.agent.get::<maces::agent::DqnConfig>().expect("dqn").gamma,
                        v.agent
                            .get::<maces::agent::DqnConfig>()
                            .expect("dqn")
                            .buffer_size,
                        v.agent
                            .get::<maces::agent::DqnConfig>()
                            .expect("dqn")
                            .eps_decay_frames
                    ),
                    (2e-4, 0.97, 10_000, 600)
                );
                assert_eq!(
                    (v.sharing.kappa, v.sharing.zeta, v.sharing.bins.clone()),
                    (128, 5, vec![5; 9])
                );
                assert_eq!(v.trials * v.agents, 20);
                continue;
            }
            let cartpole =
                [maces::env::EnvId::CartPoleV0, maces::env::EnvId::CartPoleV1].contains(&v.env.id);
            if v.agent.get::<maces::agent::DqnConfig>().is_none() || !cartpole {
                // The tabular, policy-gradient and DDPG configs and DQN on other envs
                // (LunarLander through the Python bridge) are not thesis tables.
                continue;
            }
            // A sweep's points vary them on purpose; its own point must hold them.
            if v.description.as_deref() == Some("sweep point") {
                continue;
            }
            // Every shipped CartPole config uses the thesis hyperparameters (spec §8); the
            // tabular-and-DQN team has the Q-learner's goal for both (said in the file).
            let goal = if e.name == "team-tabular-dqn" {
                (100, 195.0, 5000)
            } else {
                (10, 199.0, 1000)
            };
            assert_eq!((v.goal.window, v.goal.bound, v.goal.max_episodes), goal);
            // The fast-and-slow team's slow learner learns at a quarter of the rate on purpose.
            let dqn = v.agent.get::<maces::agent::DqnConfig>().expect("dqn");
            let slow = e.name == "team-fast-slow" && dqn.lr == 2.5e-4;
            assert_eq!(
                (
                    if slow { 1e-3 } else { dqn.lr },
                    v.agent.get::<maces::agent::DqnConfig>().expect("dqn").gamma,
                    v.agent
                        .get::<maces::agent::DqnConfig>()
                        .expect("dqn")
                        .batch_size,
                    v.agent
                        .get::<maces::agent::DqnConfig>()
                        .expect("dqn")
                        .buffer_size
                ),
                (1e-3, 0.99, 32, 20_000)
            );
            assert_eq!(
                v.agent
                    .get::<maces::agent::DqnConfig>()
                    .expect("dqn")
                    .eps_decay_frames,
                4000
            );
            assert_eq!(v.env.max_episode_steps, Some(200));
            // About 100 samples per variant, as the thesis design (a sweep's own point
            // has the sweep's trials).
            let samples = v.trials * v.agents;
            let own_point = v.description.as_deref() == Some(maces::experiment::OWN_POINT);
            assert!(
                own_point || (100..=110).contains(&samples),
                "{}: {} has {samples} samples",
                p.display(),
                v.name
            );
            if v.sharing.method.is_focused() {
                assert_eq!((v.sharing.kappa, v.sharing.bins.len()), (128, 4));
            }
        }
        n += 1;
    }
    assert!(n >= 7, "only {n} shipped configs found");
}

#[test]
fn dqn_learns_cartpole_as_fast_as_a_pytorch_peer() {
    // The thesis learner (cartpole-dqn.toml's `dqn`) against an independent single-file
    // PyTorch Double DQN with the same settings (`dqn_cartpole_peer.json`, made by
    // `scripts/peer_dqn_cartpole.py`, seeds of its own): 100 maces trials and the peer's
    // ETC sample must not be told apart by a two-sided K-S test at the 1 % level, every
    // trial solves, and each ends on a window that meets the goal.
    let fx = common::load_fixture("dqn_cartpole_peer.json");
    let peer = common::f64s(&fx["etc"]);
    assert!(peer.len() >= 50, "a peer sample of at least 50 trials");
    assert!(
        fx["failed"]
            .as_array()
            .expect("failed")
            .iter()
            .all(|f| f == false)
    );
    let hp = &fx["header"]["hyperparameters"];
    assert_eq!(
        fx["header"]["done_mode"].as_str(),
        Some("terminal"),
        "truncation bootstraps"
    );
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("experiments")
        .join("cartpole-dqn.toml");
    let mut exp = Experiment::load(&p).expect("config");
    exp.variants.truncate(1);
    exp.variants[0].trials = 100;
    // The peer's settings are the config's.
    let a = exp.variants[0]
        .agent
        .get::<maces::agent::DqnConfig>()
        .expect("a DQN variant")
        .clone();
    let hidden: Vec<usize> = hp["hidden"]
        .as_array()
        .expect("hidden")
        .iter()
        .map(|h| h.as_u64().expect("size") as usize)
        .collect();
    assert_eq!(a.hidden, hidden);
    let f = |k: &str| hp[k].as_f64().unwrap_or_else(|| panic!("{k}"));
    assert_eq!((a.lr, a.gamma), (f("lr"), f("gamma")));
    assert_eq!((a.eps_start, a.eps_final), (f("eps_start"), f("eps_final")));
    assert_eq!(a.eps_decay_frames as f64, f("eps_decay_frames"));
    assert_eq!(
        (a.batch_size as f64, a.buffer_size as f64),
        (f("batch_size"), f("buffer_size"))
    );
    assert_eq!(
        a.target_update,
        maces::agent::TargetUpdate::Soft { tau: f("tau") }
    );
    assert!(a.double && a.per.is_none() && !a.timeout_is_terminal);
    let g = &exp.variants[0].goal;
    assert_eq!(
        (g.window as f64, g.bound),
        (f("goal_window"), f("goal_mean"))
    );
    assert_eq!(g.max_episodes as f64, f("max_episodes"));
    let d = tmp("learn");
    let rs = run_experiment(&exp, &opts(&d, 2)).expect("run");
    assert!(
        rs.iter().all(|r| r.solved),
        "{:?}",
        rs.iter().map(|r| r.etc).collect::<Vec<_>>()
    );
    for r in &rs {
        let last: f64 = r.episode_rewards[r.episodes - 10..].iter().sum::<f64>() / 10.0;
        assert!(last >= 199.0);
    }
    let ours: Vec<f64> = rs.iter().map(|r| r.etc as f64).collect();
    common::assert_not_told_apart("DQN ETC on CartPole", &ours, &peer);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn tensorboard_event_files_are_valid() {
    use maces::experiment::TensorboardOptions;
    let exp = Experiment::parse(SMALL).expect("config");
    let d = tmp("tb");
    let mut o = opts(&d, 2);
    o.variants = vec!["uniform".into()];
    o.tensorboard = Some(TensorboardOptions {
        dir: d.join("tb"),
        per_step: true,
    });
    let rs = run_experiment(&exp, &o).expect("run");
    let run_dir = d.join("tb").join("uniform").join("trial0-agent0");
    let file = std::fs::read_dir(&run_dir)
        .expect("event dir")
        .next()
        .expect("one file")
        .expect("entry")
        .path();
    let bytes = std::fs::read(&file).expect("read");
    let records = maces::tensorboard::read_records(&bytes).expect("every record's CRCs check out");
    let steps = rs
        .iter()
        .find(|r| r.trial == 0)
        .map(|r| (r.episodes, r.steps))
        .expect("trial 0");
    // Version header + one event per episode + one per env step.
    assert_eq!(records.len() as u64, 1 + steps.0 as u64 + steps.1);
    assert!(records[0].windows(13).any(|w| w == b"brain.Event:2"));
    for tag in [&b"reward/episode"[..], b"value", b"steps_per_s"] {
        assert!(
            records
                .iter()
                .any(|r| r.windows(tag.len()).any(|w| w == tag)),
            "a {} scalar",
            String::from_utf8_lossy(tag)
        );
    }
    std::fs::remove_dir_all(&d).ok();
}

/// TensorBoard itself reads the event files back: the episode count, the first step and the
/// first episode's reward. Ignored in a plain `cargo test` (it needs a Python with
/// tensorboard); `.ci/run` installs it and runs this with `--ignored`.
#[test]
#[ignore = "needs a Python with tensorboard (MACES_PEER_PYTHON); .ci/run runs it"]
fn tensorboard_reads_the_event_files_back() {
    use maces::experiment::TensorboardOptions;
    let exp = Experiment::parse(SMALL).expect("config");
    let d = tmp("tb-read");
    let mut o = opts(&d, 2);
    o.variants = vec!["uniform".into()];
    o.tensorboard = Some(TensorboardOptions {
        dir: d.join("tb"),
        per_step: false,
    });
    let rs = run_experiment(&exp, &o).expect("run");
    let run_dir = d.join("tb").join("uniform").join("trial0-agent0");
    let trial0 = rs.iter().find(|r| r.trial == 0).expect("trial 0");
    let python =
        std::env::var("MACES_PEER_PYTHON").unwrap_or_else(|_| ".venv-peers/bin/python".into());
    let probe = Command::new(&python)
        .args(["-c", "import tensorboard"])
        .output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "{python} cannot import tensorboard (set MACES_PEER_PYTHON to a Python that can)"
    );
    let script = "import sys\n\
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator\n\
ea = EventAccumulator(sys.argv[1]); ea.Reload()\n\
ev = ea.Scalars('reward/episode')\n\
print(len(ev), ev[0].step, ev[0].value)";
    let out = Command::new(&python)
        .args(["-c", script])
        .arg(&run_dir)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let fields: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(fields.len(), 3, "{text}");
    assert_eq!(fields[0].parse::<usize>().expect("count"), trial0.episodes);
    assert_eq!(fields[1], "1");
    // TensorBoard keeps scalars as float32.
    let value: f64 = fields[2].parse().expect("value");
    assert_eq!(value, f64::from(trial0.episode_rewards[0] as f32));
    std::fs::remove_dir_all(&d).ok();
}

/// `goal.max_steps` ends a trial at the end of the episode that reaches the budget: for a
/// DQN agent (its own env's steps) and for PPO (all of its environments' steps), unsolved
/// with ETC at the episode cap; without the key the same trial runs on. Zero is refused.
#[test]
fn a_step_budget_ends_trials_after_the_episode_that_reaches_it() {
    let budget = |body: &str, max_steps: &str| {
        format!(
            "name = \"budget\"\nseed = 4\ntrials = 2\ngoal = {{ window = 5, bound = 1e9, max_episodes = 400{max_steps} }}\n{body}\n[[variants]]\nname = \"v\"\n"
        )
    };
    let dqn = "env.id = \"CartPole-v0\"\nagent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 16, buffer_size = 1000, eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 500 }";
    let ppo = "algorithm = \"ppo\"\nenv.id = \"CartPole-v1\"\nagent = { n_envs = 4, n_steps = 64, batch_size = 64, n_epochs = 2 }";
    for (name, body, per_episode_cap) in [("dqn", dqn, 200u64), ("ppo", ppo, 4 * 500)] {
        let exp = Experiment::parse(&budget(body, ", max_steps = 3000")).expect(name);
        let d = tmp(&format!("budget-{name}"));
        let rs = run_experiment(&exp, &opts(&d, 2)).expect(name);
        assert_eq!(rs.len(), 2);
        for r in &rs {
            assert!(!r.solved && r.etc == 400, "{name}: unsolved at the cap");
            assert!(
                r.episodes < 400,
                "{name}: stopped by the budget, not the cap"
            );
            assert!(r.steps >= 3000, "{name}: {} steps", r.steps);
            // The last episode crossed the budget: before it the agent was short of it.
            let last = *r.episode_rewards.last().expect("episodes") as u64;
            let before = r.steps - if name == "dqn" { last } else { 0 };
            assert!(
                before < 3000 || name == "ppo",
                "{name}: {before} steps before the last"
            );
            assert!(
                r.steps < 3000 + per_episode_cap,
                "{name}: {} steps",
                r.steps
            );
        }
        let unbounded = Experiment::parse(&budget(body, "")).expect(name);
        let mut one = unbounded.clone();
        one.variants[0].trials = 1;
        one.variants[0].goal.max_episodes = rs[0].episodes + 1;
        let long = run_experiment(&one, &opts(&tmp(&format!("nobudget-{name}")), 1)).expect(name);
        assert_eq!(
            long[0].episodes,
            rs[0].episodes + 1,
            "{name}: no budget, no early stop"
        );
        assert_eq!(
            long[0].episode_rewards[..rs[0].episodes],
            rs[0].episode_rewards[..],
            "{name}: the budget changes when the trial stops, nothing before"
        );
        std::fs::remove_dir_all(&d).ok();
    }
    let e = Experiment::parse(&budget(dqn, ", max_steps = 0")).expect_err("zero");
    assert!(e.to_string().contains("goal.max_steps"), "{e}");
}

const SWEEP: &str = r#"
name = "sweep"
seed = 5
trials = 3
env = { id = "CartPole-v0" }
goal = { window = 5, bound = 60.0, max_episodes = 60 }
agent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 16, buffer_size = 2000, eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 500 }
[sweep]
grid = { "agent.lr" = [1e-3, 3e-3], "agent.batch_size" = [16, 32] }
"#;

/// A `[sweep]` grid expands into one variant per point, each with the point's values (and
/// only those changed), named by it; it writes itself out and parses back the same, runs
/// as variants do, and the report ranks the points by ETC mean, marking the file's own.
#[test]
fn a_sweep_grid_runs_as_variants_and_is_ranked() {
    let exp = Experiment::parse(SWEEP).expect("sweep");
    let names: Vec<&str> = exp.variants.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "batch_size=16,lr=0.001",
            "batch_size=16,lr=0.003",
            "batch_size=32,lr=0.001",
            "batch_size=32,lr=0.003"
        ]
    );
    let plain = Experiment::parse(
        &SWEEP
            .replace("[sweep]", "[nosweep]")
            .replace("grid =", "# grid =")
            .replace("[nosweep]", ""),
    )
    .expect("the file without its sweep");
    for v in &exp.variants {
        let mut t = v.agent.settings().to_json();
        let mut base = plain.variants[0].agent.settings().to_json();
        let (lr, bs) = (t["lr"].clone(), t["batch_size"].clone());
        assert_eq!(v.name, format!("batch_size={bs},lr={lr}"));
        for k in ["lr", "batch_size"] {
            t.as_object_mut().expect("object").remove(k);
            base.as_object_mut().expect("object").remove(k);
        }
        assert_eq!(t, base, "{}: only the swept keys differ", v.name);
    }
    let again = Experiment::parse(&exp.to_toml().expect("toml")).expect("its own output parses");
    assert_eq!(again, exp);
    let d = tmp("sweep");
    let rs = run_experiment(&exp, &opts(&d, 2)).expect("run");
    assert_eq!(rs.len(), 4 * 3);
    let loaded = maces::report::load_dir(&d.join("sweep")).expect("load");
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    let t = maces::report::sweep_table(&loaded.experiment, &rows).expect("a ranking");
    assert_eq!(t.rows.len(), 4);
    let means: Vec<f64> = t
        .rows
        .iter()
        .map(|r| r.cells[4].parse().expect("mean"))
        .collect();
    assert!(
        means.windows(2).all(|w| w[0] <= w[1]),
        "best first: {means:?}"
    );
    for r in &t.rows {
        let by_hand: Vec<f64> = rs
            .iter()
            .filter(|x| x.variant == r.cells[1])
            .map(|x| x.etc as f64)
            .collect();
        let m = by_hand.iter().sum::<f64>() / by_hand.len() as f64;
        assert_eq!(r.cells[4], format!("{m:.2}"), "{}", r.cells[1]);
    }
    let own: Vec<&str> = t
        .rows
        .iter()
        .filter(|r| !r.cells[6].is_empty())
        .map(|r| r.cells[1].as_str())
        .collect();
    assert_eq!(
        own,
        ["batch_size=16,lr=0.001"],
        "the file's own point is marked"
    );
    let files = maces::report::write_report(&d.join("sweep"), &loaded, &rows).expect("report");
    assert!(files.plots.iter().any(|p| p.ends_with("sweep-lr.svg")));
    assert!(
        files
            .plots
            .iter()
            .any(|p| p.ends_with("sweep-batch_size.svg"))
    );
    // A sweep past its limit is refused before anything is built.
    let big = SWEEP.replace("[16, 32] }", "[16, 32] }\nmax_variants = 3");
    let e = Experiment::parse(&big).expect_err("4 > 3").to_string();
    assert!(
        e.contains("4 variants") && e.contains("max_variants"),
        "{e}"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn max_variants_on_the_command_line_sets_the_sweeps_limit() {
    let d = std::env::temp_dir().join(format!("maces-max-variants-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("dir");
    let cfg = d.join("sweep.toml");
    std::fs::write(
        &cfg,
        "name = \"mv\"\nseed = 1\ntrials = 1\nalgorithm = \"q_learning\"\nenv = { id = \"FrozenLake-v1\" }\n\
         goal = { window = 10, bound = 0.5, max_episodes = 20 }\n\
         agent = { alpha = 0.3, gamma = 0.99, eps_start = 1.0, eps_final = 0.02, eps_decay_frames = 100 }\n\
         [sweep]\nmax_variants = 4\ngrid = { \"agent.alpha\" = [0.1, 0.2, 0.3], \"agent.gamma\" = [0.9, 0.99] }\n",
    )
    .expect("config");
    let check = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_maces"))
            .arg("check")
            .arg(&cfg)
            .args(extra)
            .output()
            .expect("maces check")
    };
    let refused = check(&[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("max_variants = 4"), "{err}");
    let raised = check(&["--max-variants", "6"]);
    assert!(
        raised.status.success(),
        "{}",
        String::from_utf8_lossy(&raised.stderr)
    );
    let text = String::from_utf8_lossy(&raised.stdout);
    assert_eq!(text.matches("[[variants]]").count(), 6, "all six points");
    let zero = check(&["--max-variants", "0"]);
    assert!(!zero.status.success());
    std::fs::remove_dir_all(&d).ok();
}
