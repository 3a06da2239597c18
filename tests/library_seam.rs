//! The library seam: user environments and learners through the runner, observers, and the
//! errors a user gets when the pieces do not fit.

use maces::agent::{Counters, Learner};
use maces::env::{Action, Env, Space, Step};
use maces::experiment::{
    Event, Experiment, LearnerContext, Observer, ObserverError, RunError, Runner, TrialResult,
};
use maces::rng::Rng;
use std::sync::{Arc, Mutex};

/// A line of cells; the goal is the right end. Observation: the position in [0, 1].
struct Line {
    rng: Rng,
    pos: usize,
    obs: [f32; 1],
}

const CELLS: usize = 8;

impl Line {
    fn new(seed: u64) -> Self {
        Line {
            rng: Rng::new(seed),
            pos: 0,
            obs: [0.0],
        }
    }
    fn look(&mut self) -> &[f32] {
        self.obs = [self.pos as f32 / (CELLS - 1) as f32];
        &self.obs
    }
}

impl Env for Line {
    fn observation_space(&self) -> Space {
        Space::vector(vec![0.0], vec![1.0])
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        if let Some(s) = seed {
            self.rng = Rng::new(s);
        }
        self.pos = self.rng.below(3) as usize;
        self.look()
    }
    fn step(&mut self, a: Action<'_>) -> Step<'_> {
        self.pos = match a.index() {
            0 => self.pos.saturating_sub(1),
            _ => (self.pos + 1).min(CELLS - 1),
        };
        let terminated = self.pos == CELLS - 1;
        Step {
            obs: self.look(),
            reward: if terminated { 1.0 } else { -0.05 },
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

const EXP: &str = r#"
name = "line"
seed = 5
trials = 4
env = { id = "custom", max_episode_steps = 30 }
goal = { window = 3, bound = 0.6, max_episodes = 60 }
agent = { hidden = [8], lr = 2e-3, gamma = 0.9, batch_size = 16, buffer_size = 2000,
          eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 500 }

[[variants]]
name = "one"

[[variants]]
name = "focused"
agents = 2
baseline = "one"
sharing = { method = "focused", kappa = 32, zeta = 3, bins = 8 }
"#;

fn strip(rs: &[TrialResult]) -> Vec<TrialResult> {
    rs.iter().map(TrialResult::without_timing).collect()
}

#[test]
fn a_custom_env_runs_through_the_runner_with_focused_sharing() {
    let exp = Experiment::parse(EXP).expect("config");
    let run = |threads| {
        Runner::new(&exp)
            .env_factory(Line::new)
            .threads(threads)
            .run()
            .expect("run")
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.len(), 4 + 8, "one sample per agent per trial");
    assert!(strip(&a) == strip(&b), "results do not depend on threads");
    let received: u64 = a
        .iter()
        .filter(|r| r.variant == "focused")
        .map(|r| r.experiences_received)
        .sum();
    assert!(received > 0, "focused agents received experiences");
    assert!(a.iter().all(|r| r.episodes <= 60 && r.steps > 0));
    assert!(
        a.iter().any(|r| r.solved),
        "DQN learns an 8-cell line within 60 episodes in some trial"
    );
}

#[test]
fn a_custom_env_without_a_factory_is_a_clear_error() {
    let exp = Experiment::parse(EXP).expect("config");
    let e = Runner::new(&exp).run().expect_err("no factory");
    assert!(
        matches!(e, RunError::NoEnvFactory(ref v) if v == "one"),
        "{e}"
    );
    assert!(e.to_string().contains("env_factory"), "{e}");
}

/// A learner that always moves right and learns nothing: not replay-based.
struct AlwaysRight {
    steps: u64,
}

impl Learner for AlwaysRight {
    fn act(&mut self, _obs: &[f32]) -> Action<'_> {
        Action::Discrete(1)
    }
    fn observe(&mut self, _obs: &[f32], _step: &Step<'_>) {
        self.steps += 1;
    }
    fn counters(&self) -> Counters {
        Counters {
            steps: self.steps,
            updates: 0,
        }
    }
}

fn always_right() -> maces::experiment::LearnerFactory {
    Arc::new(|_c: &LearnerContext<'_>| Ok(Box::new(AlwaysRight { steps: 0 }) as Box<dyn Learner>))
}

#[test]
fn a_user_learner_plugs_in_and_sharing_needs_a_replay_learner() {
    let exp = Experiment::parse(EXP).expect("config");
    let only_one = vec!["one".to_string()];
    let r = Runner::new(&exp)
        .env_factory(Line::new)
        .learner_factory(always_right())
        .variants(&only_one)
        .run()
        .expect("run");
    // From cells 0..3 the right end is 5 to 7 steps away: returns 0.65 to 0.75 ≥ 0.6.
    assert!(
        r.iter().all(|x| x.solved && x.etc == 3 && x.updates == 0),
        "{r:?}"
    );
    let both = vec!["focused".to_string()];
    let e = Runner::new(&exp)
        .env_factory(Line::new)
        .learner_factory(always_right())
        .variants(&both)
        .run()
        .expect_err("a learner without replay cannot share");
    assert!(e.to_string().contains("replay buffer"), "{e}");
}

/// Counts what it sees; fails on demand.
#[derive(Default)]
struct Recorder {
    log: Mutex<Vec<String>>,
    fail_on_trial: Option<usize>,
}

impl Observer for Recorder {
    fn on_event(&self, e: &Event<'_>) -> Result<(), ObserverError> {
        let line = match e {
            Event::Started { total, done } => format!("start {total} {done}"),
            Event::Episode(ep) => format!("episode {} {} {}", ep.variant, ep.trial, ep.agent),
            Event::TrialDone { variant, trial, .. } => {
                if self.fail_on_trial == Some(*trial) {
                    return Err(format!("observer refuses trial {trial}").into());
                }
                format!("trial {} {trial}", variant.name)
            }
            Event::Finished => "finish".into(),
            Event::Skipped(s) => format!("skipped {s}"),
            Event::Resumed {
                variant,
                trial,
                round,
            } => {
                format!("resumed {} {trial} {round}", variant.name)
            }
            _ => "other".into(),
        };
        self.log.lock().expect("log").push(line);
        Ok(())
    }
}

#[test]
fn observers_see_every_episode_and_trial_and_can_stop_a_run() {
    let exp = Experiment::parse(EXP).expect("config");
    let rec = Recorder::default();
    let results = Runner::new(&exp)
        .env_factory(Line::new)
        .observer(&rec)
        .run()
        .expect("run");
    let log = rec.log.lock().expect("log").clone();
    assert_eq!(log.first().map(String::as_str), Some("start 8 0"));
    assert_eq!(log.last().map(String::as_str), Some("finish"));
    let trials = log.iter().filter(|l| l.starts_with("trial ")).count();
    assert_eq!(trials, 8);
    let episodes = log.iter().filter(|l| l.starts_with("episode ")).count();
    let played: usize = results.iter().map(|r| r.episodes).sum();
    assert_eq!(episodes, played, "one event per episode played");
    let failing = Recorder {
        fail_on_trial: Some(2),
        ..Recorder::default()
    };
    let e = Runner::new(&exp)
        .env_factory(Line::new)
        .observer(&failing)
        .run()
        .expect_err("the observer stops the run");
    let chain = format!(
        "{e}: {}",
        std::error::Error::source(&e).map_or(String::new(), |s| s.to_string())
    );
    assert!(chain.contains("refuses trial 2"), "{chain}");
}

#[test]
fn completed_trials_are_returned_not_rerun() {
    let exp = Experiment::parse(EXP).expect("config");
    let first = Runner::new(&exp).env_factory(Line::new).run().expect("run");
    let rec = Recorder::default();
    let keep: Vec<TrialResult> = first.iter().filter(|r| r.trial < 2).cloned().collect();
    let again = Runner::new(&exp)
        .env_factory(Line::new)
        .completed(keep)
        .observer(&rec)
        .run()
        .expect("run");
    assert!(strip(&again) == strip(&first));
    let log = rec.log.lock().expect("log").clone();
    assert_eq!(log[0], "start 8 4", "4 of 8 trials were done");
    assert_eq!(log.iter().filter(|l| l.starts_with("trial ")).count(), 4);
}
