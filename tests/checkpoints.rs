//! Mid-trial checkpoints: a trial stopped after a checkpoint and resumed writes the line of
//! an uninterrupted trial, bit for bit, for every learner family, a 2-agent Focused ES
//! CartPole trial and a Find the Goal trial; `kill -9` of the CLI loses nothing; a damaged
//! checkpoint stops the run with an error naming it.

mod common;
use common::untimed_lines;
use maces::experiment::{Event, Experiment, Observer, ObserverError, RunOptions, run_into_dir};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-ckpt-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Fails the run at the `at`-th episode event: a crash in the middle of a trial.
struct CrashAt {
    at: usize,
    seen: AtomicUsize,
}

impl Observer for CrashAt {
    fn on_event(&self, e: &Event<'_>) -> Result<(), ObserverError> {
        if matches!(e, Event::Episode(_)) && self.seen.fetch_add(1, Ordering::SeqCst) + 1 == self.at
        {
            return Err("the machine went away".to_string().into());
        }
        Ok(())
    }
}

/// Records which trials continued from a checkpoint, and after how many rounds.
#[derive(Default)]
struct Resumes(Mutex<Vec<(String, usize, u64)>>);

impl Observer for Resumes {
    fn on_event(&self, e: &Event<'_>) -> Result<(), ObserverError> {
        if let Event::Resumed {
            variant,
            trial,
            round,
        } = e
        {
            self.0
                .lock()
                .expect("lock")
                .push((variant.name.clone(), *trial, *round));
        }
        Ok(())
    }
}

fn opts(out: &Path, every: Option<usize>, resume: bool) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        threads: 1,
        resume,
        checkpoint_every: every,
        ..RunOptions::default()
    }
}

/// Runs `exp` whole, then crashed at its `crash`-th episode and resumed; the lines must agree
/// and the resumed run must have continued from a checkpoint.
fn crash_and_resume(exp: &Experiment, crash: usize, every: usize, tag: &str) {
    let (whole, cut) = (tmp(&format!("{tag}-whole")), tmp(&format!("{tag}-cut")));
    run_into_dir(exp, &opts(&whole, None, false), &[]).expect("uninterrupted run");
    let crash = CrashAt {
        at: crash,
        seen: AtomicUsize::new(0),
    };
    let err = run_into_dir(exp, &opts(&cut, Some(every), false), &[&crash])
        .expect_err("the crash stops the run");
    assert!(format!("{err:?}").contains("went away"), "{err:?}");
    let ckpts = cut.join(&exp.name).join("checkpoints");
    assert!(
        ckpts.exists(),
        "{tag}: a checkpoint was written before the crash"
    );
    let resumes = Resumes::default();
    run_into_dir(exp, &opts(&cut, Some(every), true), &[&resumes]).expect("resumed run");
    let seen = resumes.0.lock().expect("lock").clone();
    assert!(
        !seen.is_empty(),
        "{tag}: the resumed run continued from a checkpoint"
    );
    assert!(
        seen.iter().all(|r| r.2 > 0 && r.2 % every as u64 == 0),
        "{seen:?}"
    );
    assert_eq!(
        untimed_lines(&whole.join(&exp.name)),
        untimed_lines(&cut.join(&exp.name)),
        "{tag}: the resumed trial writes the uninterrupted trial's lines"
    );
    let left: Vec<_> = walk(&ckpts);
    assert!(
        left.is_empty(),
        "{tag}: checkpoints are deleted once the lines are written: {left:?}"
    );
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push(e.path());
        }
    }
    out
}

#[test]
fn every_family_resumes_bit_for_bit() {
    let families = [
        (
            "dqn-per",
            "env.id = \"CartPole-v0\"\nagent = { hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 300, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 300, prioritized = true }",
        ),
        (
            "q-learning",
            "algorithm = \"q_learning\"\nenv = { id = \"FrozenLake-v1\" }\nagent = { alpha = 0.5, gamma = 0.99, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 200 }",
        ),
        (
            "n-step",
            "algorithm = \"n_step_sarsa\"\nenv = { id = \"Taxi-v4\" }\nagent = { alpha = 0.5, gamma = 0.99, n = 3, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 500 }",
        ),
        (
            "tile-sarsa",
            "algorithm = \"linear_sarsa\"\nenv = { id = \"MountainCar-v0\", max_episode_steps = 120 }\nagent = { alpha = 0.0625, gamma = 1.0, eps_start = 0.2, eps_final = 0.0, eps_decay_frames = 500, tilings = 4, bins = [6, 6], bounds = [[-1.2, 0.6], [-0.07, 0.07]] }",
        ),
        (
            "cem",
            "algorithm = \"cem\"\nenv.id = \"CartPole-v0\"\nagent = { hidden = [16], lr = 1e-2, batch_episodes = 3 }",
        ),
        (
            "reinforce",
            "algorithm = \"reinforce\"\nenv.id = \"Acrobot-v1\"\nagent = { hidden = [16], lr = 1e-2, gamma = 0.99, batch_episodes = 2, baseline = true }",
        ),
        (
            "a2c",
            "algorithm = \"a2c\"\nenv.id = \"CartPole-v0\"\nagent = { hidden = [16], lr = 7e-4, gamma = 0.99, n_envs = 3, n_steps = 5 }",
        ),
        (
            "a2c-sb3-gae",
            "algorithm = \"a2c\"\ncompat = \"sb3\"\nenv.id = \"CartPole-v0\"\nagent = { hidden = [16], n_envs = 3, gae_lambda = 0.9 }",
        ),
        (
            "dqn-options",
            "env.id = \"CartPole-v0\"\nagent = { hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 300, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 300, loss = \"huber\", dueling = true, lr_schedule = \"linear\", schedule_steps = 2000 }",
        ),
        (
            "a2c-gaussian",
            "algorithm = \"a2c\"\nenv.id = \"Pendulum-v1\"\nagent = { hidden = [16], lr = 7e-4, gamma = 0.99, n_envs = 2, n_steps = 5 }",
        ),
        (
            "ddpg",
            "algorithm = \"ddpg\"\nenv.id = \"MountainCarContinuous-v0\"\nenv.max_episode_steps = 150\nagent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100, noise = \"ornstein_uhlenbeck\" }",
        ),
        (
            "td3",
            "algorithm = \"td3\"\nenv.id = \"Pendulum-v1\"\nenv.max_episode_steps = 150\nagent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100, noise = \"ornstein_uhlenbeck\", noise_std = 0.4 }",
        ),
        (
            "sac",
            "algorithm = \"sac\"\nenv.id = \"MountainCarContinuous-v0\"\nenv.max_episode_steps = 150\nagent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100 }",
        ),
        (
            "dqn-bins",
            "env = { id = \"Pendulum-v1\", action_bins = 5, seeding = \"gymnasium\" }\nagent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 500, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 300 }",
        ),
    ];
    for (name, body) in families {
        let text = format!(
            "name = \"{name}\"\nseed = 21\ntrials = 1\ngoal = {{ window = 2, bound = 1e9, max_episodes = 7 }}\n{body}\n"
        );
        let exp = Experiment::parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        // Checkpoints after rounds 2 and 4; the crash comes in round 5.
        crash_and_resume(&exp, 5, 2, name);
    }
}

#[test]
fn an_n_step_dqn_resumes_bit_for_bit() {
    // Greedy soon, so that the n-step window and each transition's reward count, lost in
    // a resume, would change the actions.
    let exp = Experiment::parse(
        "name = \"n-step\"\nseed = 21\ntrials = 1\ngoal = { window = 2, bound = 1e9, max_episodes = 20 }\n\
         env.id = \"CartPole-v0\"\nagent = { hidden = [16, 8], lr = 3e-3, gamma = 0.99, batch_size = 8, \
         buffer_size = 1000, eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 60, n_step = 4 }",
    )
    .expect("config");
    crash_and_resume(&exp, 12, 4, "dqn-n-step");
}

const FOCUSED: &str = r#"
name = "focused-ckpt"
seed = 9
trials = 2
goal = { window = 10, bound = 195.0, max_episodes = 60 }
[env]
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
prioritized = true
[[variants]]
name = "focused"
agents = 2
sharing = { method = "focused", kappa = 64, zeta = 5, bins = 6, skip_known = true }
[[variants]]
name = "naive"
agents = 2
sharing = { method = "naive", kappa = 64 }
"#;

#[test]
fn a_two_agent_focused_es_trial_resumes_bit_for_bit() {
    let exp = Experiment::parse(FOCUSED).expect("config");
    // 2 agents × 60 episodes per trial; the crash comes in trial 0 of `focused`, round 37.
    crash_and_resume(&exp, 73, 10, "focused");
}

/// A heterogeneous team: a Q-table on aggregated states, a DQN with a broken sensor, a PPO
/// that only teaches; every wrapper's state (raw-row buffer, noise generator, teaching
/// buffer) must come back.
const TEAM: &str = r#"
name = "team-ckpt"
seed = 12
trials = 1
goal = { window = 10, bound = 195.0, max_episodes = 40 }
[env]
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
[sharing]
method = "focused"
kappa = 64
[[variants]]
name = "team"
agents = [
  { name = "q", algorithm = "q_learning", agent = { alpha = 0.2, gamma = 1.0, eps_start = 1.0, eps_final = 0.01, eps_decay_frames = 1000, buffer_size = 2000 }, env = { state_bins = [1, 1, 6, 12], state_bounds = [[-4.8, 4.8], [-0.5, 0.5], [-0.2095, 0.2095], [-0.8727, 0.8727]] } },
  { name = "noisy", obs_noise = { index = 3, std = 0.5 }, reward_scale = 0.5 },
  { name = "ppo", algorithm = "ppo", agent = { n_envs = 1, n_steps = 64, batch_size = 32, n_epochs = 2, gamma = 0.98, gae_lambda = 0.8, lr = 1e-3 } },
]
"#;

#[test]
fn a_heterogeneous_team_resumes_bit_for_bit() {
    let exp = Experiment::parse(TEAM).expect("config");
    // 3 agents × 40 episodes; the crash comes in round 25.
    crash_and_resume(&exp, 75, 4, "team");
}

#[test]
fn a_find_the_goal_trial_resumes_bit_for_bit() {
    let text = r#"
name = "ftg-ckpt"
seed = 3
trials = 1
goal = { window = 2, bound = 1e9, max_episodes = 6 }
env = { id = "FindTheGoal", max_episode_steps = 25 }
agent = { network = "small_cnn", lr = 2e-4, gamma = 0.97, batch_size = 8, buffer_size = 120,
          eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 60, prioritized = true }
[[variants]]
name = "dqn"
[[variants]]
name = "dqn-focused"
agents = 2
sharing = { method = "focused", kappa = 16, zeta = 3, bins = 5 }
"#;
    let exp = Experiment::parse(text).expect("config");
    crash_and_resume(&exp, 5, 2, "ftg");
}

#[test]
fn a_damaged_checkpoint_stops_the_run_naming_it() {
    let exp = Experiment::parse(FOCUSED).expect("config");
    let cut = tmp("damaged");
    let crash = CrashAt {
        at: 45,
        seen: AtomicUsize::new(0),
    };
    assert!(run_into_dir(&exp, &opts(&cut, Some(10), false), &[&crash]).is_err());
    let files = walk(&cut.join("focused-ckpt/checkpoints"));
    assert_eq!(files.len(), 1, "{files:?}");
    let mut bytes = std::fs::read(&files[0]).expect("checkpoint");
    let n = bytes.len();
    bytes[n / 2] ^= 0x04;
    std::fs::write(&files[0], &bytes).expect("write");
    let e = run_into_dir(&exp, &opts(&cut, Some(10), true), &[]).expect_err("refused");
    let msg = format!("{e}");
    assert!(
        msg.contains("damaged") && msg.contains(&files[0].display().to_string()),
        "{msg}"
    );
    std::fs::write(&files[0], b"MACESCKP\x07\0\0\0\0\0\0\0").expect("write");
    let msg = format!(
        "{}",
        run_into_dir(&exp, &opts(&cut, Some(10), true), &[]).expect_err("refused")
    );
    assert!(msg.contains("layout version 7"), "{msg}");
    // A fresh run (no --resume) into an emptied folder ignores what is left there.
    std::fs::remove_file(cut.join("focused-ckpt/focused.jsonl")).ok();
    std::fs::remove_file(cut.join("focused-ckpt/naive.jsonl")).ok();
    run_into_dir(&exp, &opts(&cut, None, false), &[]).expect("a fresh run");
    assert!(walk(&cut.join("focused-ckpt/checkpoints")).is_empty());
}

#[test]
fn kill_9_of_the_cli_loses_nothing() {
    let bin = env!("CARGO_BIN_EXE_maces");
    let dir = tmp("kill");
    let cfg = dir.join("kill.toml");
    std::fs::write(
        &cfg,
        FOCUSED
            .replace("name = \"focused-ckpt\"", "name = \"kill\"")
            .replace("trials = 2", "trials = 1")
            .replace(
                "bound = 195.0, max_episodes = 60",
                "bound = 1e9, max_episodes = 1500",
            )
            .replace("id = \"CartPole-v0\"", "id = \"CartPole-v1\""),
    )
    .expect("config");
    let run = |out: &str, extra: &[&str]| {
        let mut c = Command::new(bin);
        c.arg("run")
            .arg(&cfg)
            .arg("--out")
            .arg(dir.join(out))
            .arg("--quiet");
        c.args(extra);
        c
    };
    let whole = run("whole", &[]).output().expect("uninterrupted run");
    assert!(
        whole.status.success(),
        "{}",
        String::from_utf8_lossy(&whole.stderr)
    );
    let mut child = run("cut", &["--checkpoint-every", "25", "--variant", "focused"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let ckpt = dir.join("cut/kill/checkpoints/focused/trial0.ckpt");
    let t = std::time::Instant::now();
    while !ckpt.exists() && t.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // SIGKILL: no handler runs, nothing is flushed.
    child.kill().expect("kill -9");
    let status = child.wait().expect("wait");
    assert!(!status.success(), "the run was killed before it finished");
    assert!(
        ckpt.exists(),
        "a checkpoint was on disk when the run was killed"
    );
    let resumed = run("cut", &["--checkpoint-every", "25", "--resume"])
        .output()
        .expect("resume");
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{err}");
    assert!(err.contains("continues from its checkpoint after"), "{err}");
    assert_eq!(
        untimed_lines(&dir.join("whole/kill")),
        untimed_lines(&dir.join("cut/kill"))
    );
    assert!(
        !ckpt.exists(),
        "the checkpoint is deleted once the line is written"
    );
}

/// A Markov game (Level-Based Foraging): the game's generator and field come back with the
/// players' learners: two DQNs sharing by Focused ES.
const GAME: &str = concat!(
    r#"
name = "game-ckpt"
seed = 21
trials = 1
goal = { window = 10, bound = 2.0, max_episodes = 30 }
[env]
id = "Foraging-6x6-2p-2f-coop-pen-v3"
"#,
    game_player_agent!(),
    r#"[sharing]
method = "focused"
kappa = 32
[[variants]]
name = "lbf"
"#
);

#[test]
fn a_markov_game_trial_resumes_bit_for_bit() {
    let exp = Experiment::parse(GAME).expect("config");
    // 2 players × 30 episodes; the crash comes in round 13.
    crash_and_resume(&exp, 27, 5, "game");
}

#[test]
fn a_warehouse_trial_relaying_by_super_resumes_bit_for_bit() {
    // SUPER's window of TD errors and its relay mark come back with each robot's sharing
    // state, the warehouse's shelves and requests with the game.
    let text = GAME
        .replace("Foraging-6x6-2p-2f-coop-pen-v3", "rware-tiny-2ag-easy-v2")
        .replace("max_episodes = 30", "max_episodes = 8")
        .replace("window = 10", "window = 4")
        .replace(
            "method = \"focused\"",
            "method = \"super\"\nsuper_window = 300",
        )
        .replace(
            "name = \"lbf\"",
            "name = \"wh\"\nenv.max_episode_steps = 100",
        );
    let exp = Experiment::parse(&text).expect("config");
    // 2 robots × 8 episodes; the crash comes in round 4.
    crash_and_resume(&exp, 7, 3, "warehouse");
}

#[test]
fn a_game_of_seac_players_resumes_bit_for_bit() {
    // Each A2C player's half-filled rollout comes back with it, so the exchange after the
    // resume sees the same steps.
    let text = r#"
name = "seac-ckpt"
seed = 23
trials = 1
algorithm = "a2c"
goal = { window = 10, bound = 2.0, max_episodes = 30 }
[env]
id = "Foraging-6x6-2p-2f-coop-pen-v3"
[agent]
hidden = [16]
lr = 3e-4
n_envs = 1
n_steps = 7
ent_coef = 0.01
[[variants]]
name = "seac"
sharing.method = "seac"
"#;
    let exp = Experiment::parse(text).expect("config");
    // 2 players × 30 episodes; the crash comes in round 13.
    crash_and_resume(&exp, 27, 5, "seac");
}
