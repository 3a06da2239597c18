//! Observers of a run: what happens (trials started and finished, episodes played, lines
//! skipped) reaches every observer as an [`Event`]; the library itself prints nothing.
//! The results sink and the TensorBoard writer are observers; the CLI adds a progress bar.
//!
//! Invariant: an observer's error stops the run and is returned from it; events of one
//! trial arrive in order (episodes in agent order within a round, then the trial's end).

use super::config::Variant;
use super::results::{TrialResult, append_lines};
use crate::agent::{Scalars, StepTrace};
use crate::tensorboard::EventWriter;
use std::collections::HashMap;
use std::fs::File;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

/// What an observer may fail with.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// One agent's episode, just played.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeEvent<'a> {
    /// Variant name.
    pub variant: &'a str,
    /// Trial index.
    pub trial: usize,
    /// Agent index.
    pub agent: usize,
    /// Episodes played so far (1-based index of this one).
    pub episode: usize,
    /// Return of the episode.
    pub reward: f64,
    /// Env steps of this agent so far.
    pub steps: u64,
    /// The learner's scalars after the episode.
    pub scalars: Scalars,
    /// Experiences this agent has received so far.
    pub received: u64,
    /// Every step of the episode, when an observer [`wants_steps`](Observer::wants_steps).
    pub trace: &'a [StepTrace],
}

/// Something that happened in a run.
#[derive(Debug, Clone, Copy)]
#[non_exhaustive]
pub enum Event<'a> {
    /// The run starts: `total` trials selected, `done` of them already finished.
    Started {
        /// Trials selected.
        total: usize,
        /// Trials already finished (resumed).
        done: usize,
    },
    /// A line of an earlier run could not be used and was left out.
    Skipped(&'a str),
    /// An agent finished an episode.
    Episode(&'a EpisodeEvent<'a>),
    /// A trial finished: one result per agent.
    TrialDone {
        /// The variant.
        variant: &'a Variant,
        /// Trial index.
        trial: usize,
        /// Results in agent order.
        results: &'a [TrialResult],
    },
    /// A trial continues from its mid-trial checkpoint.
    Resumed {
        /// The variant.
        variant: &'a Variant,
        /// Trial index.
        trial: usize,
        /// Rounds (episodes per agent) the checkpoint had played.
        round: u64,
    },
    /// Every trial finished.
    Finished,
}

/// Receives the events of a run; called from worker threads.
pub trait Observer: Sync {
    /// Handles one event; an error stops the run.
    fn on_event(&self, event: &Event<'_>) -> Result<(), ObserverError>;
    /// True when [`EpisodeEvent::trace`] should hold every step (costs a record per step).
    fn wants_steps(&self) -> bool {
        false
    }
}

/// Appends each finished trial's lines to `<variant>.jsonl` files, flushed at once.
pub struct JsonlSink {
    files: HashMap<String, (PathBuf, Mutex<File>)>,
}

impl JsonlSink {
    /// A sink writing to the given (variant, path, open file) triples.
    pub fn new(files: Vec<(String, PathBuf, File)>) -> Self {
        JsonlSink {
            files: files
                .into_iter()
                .map(|(v, p, f)| (v, (p, Mutex::new(f))))
                .collect(),
        }
    }
}

/// A failure to write a file, with its path.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// The cause.
    #[source]
    pub source: std::io::Error,
}

impl Observer for JsonlSink {
    fn on_event(&self, event: &Event<'_>) -> Result<(), ObserverError> {
        let Event::TrialDone {
            variant, results, ..
        } = event
        else {
            return Ok(());
        };
        let Some((path, file)) = self.files.get(&variant.name) else {
            return Err(format!("no results file for variant `{}`", variant.name).into());
        };
        let mut f = file.lock().unwrap_or_else(|p| p.into_inner());
        append_lines(&mut f, results).map_err(|source| {
            Box::new(WriteError {
                path: path.clone(),
                source,
            }) as ObserverError
        })
    }
}

/// Writes TensorBoard event files per agent: `<dir>/<variant>/trial<k>-agent<i>/`.
pub struct TensorboardObserver {
    dir: PathBuf,
    per_step: bool,
    /// Per agent: its writer, and the time and step count of its last episode.
    writers: Mutex<HashMap<AgentKey, AgentLog>>,
}

/// (variant, trial, agent).
type AgentKey = (String, usize, usize);

/// An agent's event writer, and the time and step count of its last episode.
type AgentLog = (EventWriter, Option<(Instant, u64)>);

impl TensorboardObserver {
    /// Logs per episode (reward, steps, ε, loss, experiences received), and with
    /// `per_step` also every env step (reward, ε, loss).
    pub fn new(dir: PathBuf, per_step: bool) -> Self {
        TensorboardObserver {
            dir,
            per_step,
            writers: Mutex::new(HashMap::new()),
        }
    }

    fn log(&self, e: &EpisodeEvent<'_>) -> std::io::Result<()> {
        let key = (e.variant.to_string(), e.trial, e.agent);
        let mut ws = self.writers.lock().unwrap_or_else(|p| p.into_inner());
        let w = match ws.entry(key) {
            std::collections::hash_map::Entry::Occupied(o) => o.into_mut(),
            std::collections::hash_map::Entry::Vacant(slot) => {
                let path = self
                    .dir
                    .join(e.variant)
                    .join(format!("trial{}-agent{}", e.trial, e.agent));
                slot.insert((EventWriter::create(&path)?, None))
            }
        };
        let now = Instant::now();
        let rate = w.1.map(|(t, steps)| {
            let dt = now.duration_since(t).as_secs_f64().max(1e-9);
            e.steps.saturating_sub(steps) as f64 / dt
        });
        w.1 = Some((now, e.steps));
        let w = &mut w.0;
        for t in e.trace {
            w.scalars(
                t.frame as i64,
                &[
                    ("reward/step", t.reward),
                    ("epsilon/step", t.epsilon),
                    ("loss/step", t.loss),
                ],
            )?;
        }
        let mut values = vec![
            ("reward/episode", e.reward as f32),
            ("steps", e.steps as f32),
            ("epsilon", e.scalars.epsilon.unwrap_or(0.0) as f32),
            ("loss", e.scalars.loss.unwrap_or(0.0)),
            ("received", e.received as f32),
        ];
        values.extend(
            [("value", e.scalars.value), ("steps_per_s", rate)]
                .into_iter()
                .filter_map(|(k, v)| v.map(|v| (k, v as f32))),
        );
        w.scalars(e.episode as i64, &values)?;
        w.flush()
    }
}

impl Observer for TensorboardObserver {
    fn on_event(&self, event: &Event<'_>) -> Result<(), ObserverError> {
        match event {
            Event::Episode(e) => self.log(e).map_err(|source| {
                Box::new(WriteError {
                    path: self.dir.clone(),
                    source,
                }) as ObserverError
            }),
            Event::TrialDone { variant, trial, .. } => {
                let mut ws = self.writers.lock().unwrap_or_else(|p| p.into_inner());
                ws.retain(|k, _| !(k.0 == variant.name && k.1 == *trial));
                Ok(())
            }
            _ => Ok(()),
        }
    }
    fn wants_steps(&self) -> bool {
        self.per_step
    }
}
