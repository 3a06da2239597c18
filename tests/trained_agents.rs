//! Trained agents kept: every family's agent written to a file, read back and rebuilt acts
//! as the agent that was saved; saving changes no result; damaged or foreign files are
//! refused with one clear error; evaluation replays.

mod common;
use common::untimed_lines;
use maces::agent::settings::{BoxError, BuildContext};
use maces::agent::{Learner, play_episode};
use maces::env::{Action, EnvId};
use maces::experiment::agent_file::{AgentFile, AgentMeta, space_text};
use maces::experiment::evaluate::{EvalOptions, LoadedAgent, evaluate};
use maces::experiment::{
    Experiment, RunOptions, SaveSpec, Variant, agent_seeds, builtin_envs, run_experiment,
};
use std::path::{Path, PathBuf};

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-agents-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// One variant per family (and both DQN networks), small enough to train for a few episodes.
const FAMILIES: &str = r#"
name = "families"
seed = 11
trials = 1
goal = { window = 2, bound = 1e9, max_episodes = 3 }

[[variants]]
name = "dqn-mlp"
env.id = "CartPole-v0"
agent = { hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 500,
          eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 50 }

[[variants]]
name = "dqn-cnn"
env = { id = "FindTheGoal", max_episode_steps = 12 }
agent = { network = "small_cnn", lr = 1e-3, gamma = 0.97, batch_size = 4, buffer_size = 100,
          eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 20 }

[[variants]]
name = "q-learning"
algorithm = "q_learning"
env.id = "Taxi-v4"
agent = { alpha = 0.5, gamma = 0.99, eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 200 }

[[variants]]
name = "tile-sarsa"
algorithm = "linear_sarsa"
env = { id = "MountainCar-v0", max_episode_steps = 100 }
agent = { alpha = 0.0625, gamma = 1.0, eps_start = 0.1, eps_final = 0.1, eps_decay_frames = 1,
          tilings = 4, bins = [6, 6], bounds = [[-1.2, 0.6], [-0.07, 0.07]] }

[[variants]]
name = "cem"
algorithm = "cem"
env.id = "CartPole-v0"
agent = { hidden = [16], lr = 1e-2, batch_episodes = 2 }

[[variants]]
name = "reinforce"
algorithm = "reinforce"
env.id = "CartPole-v0"
agent = { hidden = [16], lr = 1e-2, gamma = 0.99, batch_episodes = 1 }

[[variants]]
name = "a2c"
algorithm = "a2c"
env.id = "CartPole-v0"
agent = { hidden = [16], lr = 7e-4, gamma = 0.99, n_envs = 3, n_steps = 5 }

[[variants]]
name = "reinforce-gaussian"
algorithm = "reinforce"
env.id = "Pendulum-v1"
agent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_episodes = 1 }

[[variants]]
name = "ddpg"
algorithm = "ddpg"
env.id = "Pendulum-v1"
agent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100 }

[[variants]]
name = "td3"
algorithm = "td3"
env.id = "Pendulum-v1"
agent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100 }

[[variants]]
name = "sac"
algorithm = "sac"
env.id = "MountainCarContinuous-v0"
agent = { hidden = [16, 16], batch_size = 16, buffer_size = 1000, warmup_steps = 100 }
"#;

/// Builds agent 0 of trial 0 of `v` as a run would, with its environment.
fn build(v: &Variant, exp_seed: u64) -> (Box<dyn maces::env::Env>, Box<dyn Learner>) {
    let envs = builtin_envs();
    let seeds = agent_seeds(exp_seed, v, 0, 0);
    let env = envs(v, seeds.environment).expect("env");
    let (observation, actions) = (env.observation_space(), env.action_space());
    let make_env = |seed: u64| envs(v, seed).map_err(|e| Box::new(e) as BoxError);
    let ctx = BuildContext {
        observation: &observation,
        actions: &actions,
        seeds,
        agent: 0,
        make_env: &make_env,
    };
    let learner = v.agent.settings().build(&ctx).expect("learner");
    (env, learner)
}

/// What a run would write for this learner.
fn file_of(v: &Variant, exp: &Experiment, env: &dyn maces::env::Env, l: &dyn Learner) -> AgentFile {
    let c = l.counters();
    AgentFile {
        meta: AgentMeta {
            maces_version: "test".into(),
            experiment: exp.name.clone(),
            experiment_seed: exp.seed,
            variant: v.clone(),
            trial: 0,
            agent: 0,
            tag: "final".into(),
            episodes: 3,
            steps: c.steps,
            updates: c.updates,
            seeds: agent_seeds(exp.seed, v, 0, 0),
            observation_space: space_text(&env.observation_space()),
            action_space: space_text(&env.action_space()),
            window_mean: None,
        },
        tensors: l.save().expect("every built-in family saves"),
    }
}

fn same_action(a: &Action<'_>, b: &Action<'_>) -> bool {
    match (a, b) {
        (Action::Discrete(x), Action::Discrete(y)) => x == y,
        (Action::Continuous(x), Action::Continuous(y)) => x == y,
        _ => false,
    }
}

#[test]
fn every_family_round_trips_through_a_file() {
    let exp = Experiment::parse(FAMILIES).expect("config");
    let dir = tmp("families");
    for v in &exp.variants {
        let (mut env, mut learner) = build(v, exp.seed);
        let mut observations = Vec::new();
        for e in 0..3 {
            play_episode(&mut env, &mut learner, Some(e), None);
            // States the trained agent is asked about: its own greedy walk from a new reset.
            let mut obs = env.reset(Some(100 + e)).to_vec();
            for _ in 0..20 {
                observations.push(obs.clone());
                let step = env.step(learner.greedy(&obs));
                let done = step.done();
                obs = step.obs.to_vec();
                if done {
                    break;
                }
            }
        }
        let file = file_of(v, &exp, &*env, &*learner);
        let path = dir.join(format!("{}.safetensors", v.name));
        file.write(&path).expect("write");
        let back = AgentFile::read(&path).expect("read");
        assert_eq!(back.meta, file.meta, "{}: metadata", v.name);
        let mut names = back.tensors.names();
        let mut want = file.tensors.names();
        names.sort_unstable();
        want.sort_unstable();
        assert_eq!(names, want, "{}: tensor names", v.name);
        let mut loaded = LoadedAgent::new(&back, &path, None).expect("rebuilt");
        assert_eq!(
            loaded.learner.save(),
            learner.save(),
            "{}: the rebuilt agent holds the saved parameters",
            v.name
        );
        assert!(!observations.is_empty());
        for obs in &observations {
            let a = learner.greedy(obs);
            let a = match a {
                Action::Discrete(k) => Action::Discrete(k),
                Action::Continuous(x) => Action::Continuous(x.to_vec().leak()),
            };
            assert!(
                same_action(&a, &loaded.learner.greedy(obs)),
                "{}: same greedy action on {obs:?}",
                v.name
            );
            assert_eq!(
                learner.action_values(obs),
                loaded.learner.action_values(obs),
                "{}: same action values",
                v.name
            );
        }
    }
}

#[test]
fn the_saved_dqn_is_named_as_a_torch_sequential() {
    let exp = Experiment::parse(FAMILIES).expect("config");
    let mlp = &exp.variants[0];
    let (env, learner) = build(mlp, exp.seed);
    let t = file_of(mlp, &exp, &*env, &*learner).tensors;
    let shapes: Vec<(&str, Vec<usize>)> =
        t.0.iter()
            .map(|t| (t.name.as_str(), t.shape.clone()))
            .collect();
    assert_eq!(
        shapes,
        [
            ("0.weight", vec![16, 4]),
            ("0.bias", vec![16]),
            ("2.weight", vec![8, 16]),
            ("2.bias", vec![8]),
            ("4.weight", vec![2, 8]),
            ("4.bias", vec![2]),
        ]
    );
    let cnn = &exp.variants[1];
    let (env, learner) = build(cnn, exp.seed);
    let t = file_of(cnn, &exp, &*env, &*learner).tensors;
    let names = t.names();
    // Conv2d at 0 and 2, Flatten at 4, Linear at 5 and 7.
    assert_eq!(
        names,
        [
            "0.weight", "0.bias", "2.weight", "2.bias", "5.weight", "5.bias", "7.weight", "7.bias"
        ]
    );
    assert_eq!(t.0[0].shape, [8, 4, 8, 8]);
}

const CARTPOLE: &str = concat!(
    "name = \"keep\"\nseed = 5\ntrials = 2\n",
    "goal = { window = 10, bound = 195.0, max_episodes = 400 }\n",
    "[env]\nid = \"CartPole-v0\"\n",
    "[agent]\nhidden = [16, 8]\nlr = 1e-3\ngamma = 0.99\nbatch_size = 32\nbuffer_size = 5000\n",
    "eps_start = 1.0\neps_final = 0.0\neps_decay_frames = 2000\n",
    "[[variants]]\nname = \"alone\"\n",
    "[[variants]]\nname = \"focused\"\nagents = 2\n",
    "sharing = { method = \"focused\", kappa = 64, zeta = 5, bins = 6 }\n",
);

#[test]
fn saving_changes_no_result_and_writes_every_tag() {
    let exp = Experiment::parse(CARTPOLE).expect("config");
    let (plain, saved) = (tmp("plain"), tmp("saved"));
    let opts = |out: &Path, save: Option<SaveSpec>| RunOptions {
        out: out.to_path_buf(),
        threads: 2,
        save,
        ..RunOptions::default()
    };
    run_experiment(&exp, &opts(&plain, None)).expect("run");
    let spec = SaveSpec::parse("final,best,every:25").expect("tags");
    let results = run_experiment(&exp, &opts(&saved, Some(spec))).expect("run with saving");
    assert_eq!(
        untimed_lines(&plain.join("keep")),
        untimed_lines(&saved.join("keep"))
    );
    assert!(
        !plain.join("keep/agents").exists(),
        "nothing saved without --save"
    );
    for r in &results {
        let at = saved
            .join("keep/agents")
            .join(&r.variant)
            .join(format!("trial{}-agent{}", r.trial, r.agent));
        let fin = AgentFile::read(&at.join("final.safetensors")).expect("final");
        assert_eq!(
            fin.meta.episodes, r.episodes,
            "final is the agent at its trial's end"
        );
        assert_eq!(fin.meta.steps, r.steps);
        for k in (25..=r.episodes).step_by(25) {
            let f = AgentFile::read(&at.join(format!("ep{k}.safetensors"))).expect("ep<N>");
            assert_eq!(f.meta.episodes, k);
        }
        assert!(
            !at.join(format!("ep{}.safetensors", r.episodes / 25 * 25 + 25))
                .exists()
        );
        let best = AgentFile::read(&at.join("best.safetensors")).expect("best");
        let windows = r
            .episode_rewards
            .windows(10)
            .map(|w| w.iter().sum::<f64>() / 10.0);
        let top = windows.fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(
            best.meta.window_mean,
            Some(top),
            "best holds the highest window mean"
        );
        let at_first_top = r
            .episode_rewards
            .windows(10)
            .position(|w| w.iter().sum::<f64>() / 10.0 == top)
            .expect("a top window")
            + 10;
        assert_eq!(
            best.meta.episodes, at_first_top,
            "best is the first time the top was reached"
        );
    }
    // A solved agent plays well greedily; a random CartPole policy averages about 22.
    let solved = results
        .iter()
        .find(|r| r.solved)
        .expect("some trial solves CartPole-v0");
    let path = saved
        .join("keep/agents")
        .join(&solved.variant)
        .join(format!(
            "trial{}-agent{}/best.safetensors",
            solved.trial, solved.agent
        ));
    let mut agent = LoadedAgent::open(&path, None).expect("load");
    let opts = EvalOptions {
        episodes: 20,
        seed: 3,
        epsilon: 0.0,
    };
    let a = evaluate(&mut agent, &opts).expect("eval");
    assert!(a.mean_return > 100.0, "greedy return {}", a.mean_return);
    let mut again = LoadedAgent::open(&path, None).expect("load");
    assert_eq!(
        evaluate(&mut again, &opts).expect("eval"),
        a,
        "evaluation replays"
    );
    assert_eq!(a.returns.len(), 20);
    let mean = a.returns.iter().sum::<f64>() / 20.0;
    assert_eq!(a.mean_return, mean);
    let v1 = evaluate(
        &mut LoadedAgent::open(&path, Some(EnvId::CartPoleV1)).expect("v1 fits"),
        &opts,
    )
    .expect("eval v1");
    assert!(v1.lengths.iter().all(|l| *l <= 500));
    assert_eq!(v1.env, "CartPole-v1");
}

/// The error of reading `bytes` as an agent file.
fn refusal(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write");
    let e = LoadedAgent::open(&p, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains(&p.display().to_string()), "names the file: {e}");
    e
}

#[test]
fn damaged_and_foreign_files_are_refused() {
    let exp = Experiment::parse(FAMILIES).expect("config");
    let v = &exp.variants[0];
    let (env, learner) = build(v, exp.seed);
    let file = file_of(v, &exp, &*env, &*learner);
    let good = file.to_bytes().expect("bytes");
    let dir = tmp("bad");
    let e = refusal(&dir, "cut.safetensors", &good[..good.len() / 2]);
    assert!(e.contains("truncated"), "{e}");
    let mut flipped = good.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x10;
    let e = refusal(&dir, "flip.safetensors", &flipped);
    assert!(e.contains("damaged") && e.contains("checksum"), "{e}");
    let e = refusal(&dir, "text.safetensors", b"name = \"not an agent\"\n");
    assert!(e.contains("not a safetensors file"), "{e}");
    let e = refusal(&dir, "empty.safetensors", b"");
    assert!(e.contains("not a safetensors file"), "{e}");
    let plain = safetensors::serialize(
        Vec::<(String, safetensors::tensor::TensorView<'_>)>::new(),
        None,
    )
    .expect("bytes");
    let e = refusal(&dir, "plain.safetensors", &plain);
    assert!(e.contains("not a maces agent file"), "{e}");
    // Another layout version: the same file with its header entry changed.
    let key = b"\"maces_layout\":\"1\"";
    let at = good
        .windows(key.len())
        .position(|w| w == key)
        .expect("the header holds the layout version");
    let mut v9 = good.clone();
    v9[at + key.len() - 2] = b'9';
    let e = refusal(&dir, "v9.safetensors", &v9);
    assert!(e.contains("layout version 9"), "{e}");
    // Tensors of another agent under this agent's header.
    let mut other = file.clone();
    other.tensors.0[0].shape = vec![8, 8];
    other.tensors.0[0].data = maces::agent::TensorData::F32(vec![0.0; 64]);
    let e = refusal(&dir, "shape.safetensors", &other.to_bytes().expect("bytes"));
    assert!(
        e.contains("0.weight") && e.contains("[8, 8]") && e.contains("[16, 4]"),
        "{e}"
    );
    // An environment of other spaces.
    let p = dir.join("good.safetensors");
    std::fs::write(&p, &good).expect("write");
    let e = LoadedAgent::open(&p, Some(EnvId::AcrobotV1))
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("Box([4])") && e.contains("Box([6])") && e.contains("Acrobot-v1"),
        "{e}"
    );
    let e = LoadedAgent::open(&dir, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("not a regular file"), "{e}");
    assert!(
        LoadedAgent::open(&p, None).is_ok(),
        "the undamaged file loads"
    );
}

#[test]
fn the_cli_evaluates_and_renders_a_saved_agent() {
    let bin = env!("CARGO_BIN_EXE_maces");
    let dir = tmp("cli");
    let exp = Experiment::parse(CARTPOLE).expect("config");
    let o = RunOptions {
        out: dir.clone(),
        threads: 2,
        variants: vec!["alone".into()],
        save: Some(SaveSpec::parse("final").expect("tags")),
        ..RunOptions::default()
    };
    run_experiment(&exp, &o).expect("run");
    let path = dir.join("keep/agents/alone/trial0-agent0/final.safetensors");
    let out = std::process::Command::new(bin)
        .args(["eval", "--episodes", "3", "--seed", "7", "--json"])
        .arg(&path)
        .output()
        .expect("maces eval");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for k in [
        "env",
        "episodes",
        "returns",
        "lengths",
        "mean_return",
        "std_return",
        "success_rate",
    ] {
        assert!(j.get(k).is_some(), "--json has {k}: {j}");
    }
    let mut agent = LoadedAgent::open(&path, None).expect("load");
    let lib = evaluate(
        &mut agent,
        &EvalOptions {
            episodes: 3,
            seed: 7,
            epsilon: 0.0,
        },
    )
    .expect("eval");
    assert_eq!(
        j["returns"],
        serde_json::json!(lib.returns),
        "the CLI plays the library's episodes"
    );
    let frames = dir.join("frames");
    let out = std::process::Command::new(bin)
        .args(["render", "--seed", "7", "--policy"])
        .arg(&path)
        .arg("--out")
        .arg(&frames)
        .output()
        .expect("maces render");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let steps = lib.lengths[0] as usize;
    let pngs = std::fs::read_dir(&frames)
        .expect("frames")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("frame_"))
        .count();
    assert_eq!(pngs, steps + 1, "one picture per step and the start");
    let gif = std::fs::File::open(frames.join("episode.gif")).expect("gif");
    let mut decoder = gif::DecodeOptions::new().read_info(gif).expect("a GIF");
    let mut n = 0;
    while let Some(f) = decoder.read_next_frame().expect("frame") {
        assert_eq!((f.width, f.height), (600, 400));
        n += 1;
    }
    assert_eq!(n, steps + 1);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains(&format!("return {:.2}", lib.returns[0]))
    );
    assert!(frames.join("sheet.png").exists());
}
