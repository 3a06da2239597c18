//! Trial results on disk: one JSON line per (trial, agent) in `<variant>.jsonl`, plus
//! `manifest.json`.
//!
//! Invariant: a line is written whole and flushed before the next trial's line; a partial
//! last line (a crash mid-write) is cut off when the file is reopened for `--resume`.

use super::config::Experiment;
use crate::agent::AgentSeeds;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// The outcome of one agent in one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Variant name.
    pub variant: String,
    /// The agent's team member (`agents = [...]`); absent when the agents are alike.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub member: Option<String>,
    /// Trial index within the variant.
    pub trial: usize,
    /// Agent index within the trial.
    pub agent: usize,
    /// Experiment seed.
    pub experiment_seed: u64,
    /// Seed-derivation scheme.
    pub seed_scheme: String,
    /// The seeds this agent used.
    pub seeds: AgentSeeds,
    /// Whether the goal was reached.
    pub solved: bool,
    /// Episodes to complete: the 1-based episode at which the goal first held, or
    /// `max_episodes` when unsolved (see `solved`).
    pub etc: usize,
    /// Episodes played.
    pub episodes: usize,
    /// Env steps played.
    pub steps: u64,
    /// Gradient updates.
    pub updates: u64,
    /// Reward of every episode.
    pub episode_rewards: Vec<f64>,
    /// Env steps played (every environment of the agent) when each episode ended: the x
    /// axis of reward against env steps. Empty in lines of maces before it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub episode_steps: Vec<u64>,
    /// Experiences this agent sent to others.
    pub experiences_sent: u64,
    /// Experiences this agent received (and stored).
    pub experiences_received: u64,
    /// Payload bytes this agent sent.
    #[serde(default)]
    pub bytes_sent: u64,
    /// Payload bytes addressed to this agent.
    #[serde(default)]
    pub bytes_received: u64,
    /// Wall time of this trial in seconds.
    pub wall_s: f64,
    /// Seconds of that spent in sharing stages (requests, answers, inboxes).
    #[serde(default)]
    pub sharing_wall_s: f64,
    /// Peers this agent stopped waiting for (they died or went silent past the timeout of
    /// a networked board): when not empty the trial is degraded and not comparable.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lost_agents: Vec<usize>,
}

impl TrialResult {
    /// Mean episode length.
    pub fn mean_steps(&self) -> f64 {
        self.steps as f64 / self.episodes.max(1) as f64
    }
    /// The same result with the wall time zeroed (for comparing runs).
    pub fn without_timing(&self) -> Self {
        TrialResult {
            wall_s: 0.0,
            sharing_wall_s: 0.0,
            ..self.clone()
        }
    }
}

/// Errors reading or writing results.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// File-system failure.
    #[error("cannot read or write {}", path.display())]
    Io {
        /// Path involved.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Results already exist and would be mixed with a different config.
    #[error("{0}")]
    Conflict(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ResultsError + '_ {
    move |source| ResultsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What `manifest.json` records.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    /// maces version.
    pub maces_version: String,
    /// Git revision the binary was built from.
    pub git_revision: String,
    /// The resolved experiment.
    pub experiment: Experiment,
}

/// The results folder of one experiment, locked for this process while the value lives;
/// the lock file is removed when it is dropped.
#[derive(Debug)]
pub struct ResultsDir {
    dir: PathBuf,
    /// `.lock`, holding an exclusive advisory lock and this process's PID.
    _lock: File,
}

impl Drop for ResultsDir {
    fn drop(&mut self) {
        // Still holding the lock: no other run can be between its open and its lock of
        // this file (a run that opened it earlier failed its try_lock and left).
        let _ = std::fs::remove_file(self.dir.join(LOCK_FILE));
    }
}

/// Name of the lock file in a results folder.
pub(crate) const LOCK_FILE: &str = ".lock";

/// Takes the folder's exclusive lock, or says which process holds it.
fn lock(dir: &Path) -> Result<File, ResultsError> {
    let path = dir.join(LOCK_FILE);
    let mut f = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io(&path))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(&path).unwrap_or_default();
            let holder = holder.trim();
            let who = if holder.is_empty() {
                "another process".to_string()
            } else {
                format!("process {holder}")
            };
            return Err(ResultsError::Conflict(format!(
                "{} is in use by another maces run ({who}); wait for it to finish, or use another --out",
                dir.display()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
    }
    f.set_len(0).map_err(io(&path))?;
    f.write_all(std::process::id().to_string().as_bytes())
        .and_then(|()| f.flush())
        .map_err(io(&path))?;
    Ok(f)
}

/// Removes `*.tmp` files left by a write that a crash interrupted (the lock is held).
fn remove_leftovers(dir: &Path) -> Result<(), ResultsError> {
    for e in std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(Result::ok)
    {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "tmp") && p.is_file() {
            std::fs::remove_file(&p).map_err(io(&p))?;
        }
    }
    Ok(())
}

/// Lines read back from one variant file.
#[derive(Debug, Default)]
pub(crate) struct Loaded {
    /// Results that parsed.
    pub results: Vec<TrialResult>,
    /// Human-readable notes on what was skipped.
    pub skipped: Vec<String>,
    /// The raw text of the lines that were not results.
    pub rejected: Vec<String>,
}

impl ResultsDir {
    /// Opens (creating) `dir`; checks or writes its manifest. With `resume` false the folder
    /// must hold no results yet; with `resume` true the manifest must match `exp`.
    pub fn open(dir: &Path, exp: &Experiment, resume: bool) -> Result<Self, ResultsError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let lock = lock(dir)?;
        remove_leftovers(dir)?;
        let mpath = dir.join("manifest.json");
        let has_results = std::fs::read_dir(dir)
            .map_err(io(dir))?
            .filter_map(Result::ok)
            .any(|e| {
                e.path().extension().is_some_and(|x| x == "jsonl")
                    && e.metadata().is_ok_and(|m| m.len() > 0)
            });
        if mpath.exists() && resume {
            let text = std::fs::read_to_string(&mpath).map_err(io(&mpath))?;
            let old: Manifest = serde_json::from_str(&text).map_err(|e| {
                ResultsError::Conflict(format!(
                    "{} is not a maces manifest ({e}); use another --out",
                    mpath.display()
                ))
            })?;
            if !old.experiment.same_trials(exp) {
                return Err(ResultsError::Conflict(format!(
                    "{} was made with a different config (or --seed); resuming would mix results. \
                     Use the same config (the number of trials may change), or another --out",
                    dir.display()
                )));
            }
        } else if has_results && resume {
            return Err(ResultsError::Conflict(format!(
                "{} holds results but no manifest.json, so nothing says which config made them; \
                 refusing to resume: use another --out",
                dir.display()
            )));
        } else if has_results && !resume {
            return Err(ResultsError::Conflict(format!(
                "{} already holds results; pass --resume to continue them, or choose another --out",
                dir.display()
            )));
        }
        let m = Manifest {
            maces_version: env!("CARGO_PKG_VERSION").to_string(),
            git_revision: option_env!("MACES_GIT_REV")
                .unwrap_or("unknown")
                .to_string(),
            experiment: exp.clone(),
        };
        let text =
            serde_json::to_string_pretty(&m).map_err(|e| ResultsError::Conflict(e.to_string()))?;
        write_atomic(&mpath, text.as_bytes())?;
        Ok(ResultsDir {
            dir: dir.to_path_buf(),
            _lock: lock,
        })
    }

    /// Path of a variant's results file.
    pub(crate) fn variant_path(&self, variant: &str) -> PathBuf {
        self.dir.join(format!("{variant}.jsonl"))
    }

    /// Reads a variant's finished results: cuts off a partial last line and drops trials
    /// with fewer than `agents` lines (a crash between the lines of one trial), rewriting
    /// the file when something was dropped.
    pub(crate) fn load_and_repair(
        &self,
        variant: &str,
        agents: usize,
    ) -> Result<Loaded, ResultsError> {
        let path = self.variant_path(variant);
        if path.is_dir() {
            return Err(ResultsError::Conflict(format!(
                "{} is a folder, not a results file; move it away or use another --out",
                path.display()
            )));
        }
        if !path.exists() {
            return Ok(Loaded::default());
        }
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |p| p + 1);
        let mut loaded = parse_lines(&bytes[..complete], &path);
        if complete < bytes.len() {
            // A line cut by a crash: kept with the rejected ones, not lost.
            loaded
                .rejected
                .push(String::from_utf8_lossy(&bytes[complete..]).into_owned());
        }
        if !loaded.rejected.is_empty() {
            let kept = self.dir.join(format!("{variant}.rejected.jsonl"));
            let mut f = OpenOptions::new()
                .create(true)
                .append(true)
                .open(&kept)
                .map_err(io(&kept))?;
            let mut text = loaded.rejected.join("\n");
            text.push('\n');
            f.write_all(text.as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(io(&kept))?;
            loaded.skipped.push(format!(
                "{}: {} line(s) that are not results moved to {}",
                path.display(),
                loaded.rejected.len(),
                kept.display()
            ));
        }
        let (kept, unfinished) = keep_complete_trials(std::mem::take(&mut loaded.results), agents);
        loaded.results = kept;
        let dropped: usize = unfinished.iter().map(|(_, n)| n).sum();
        if dropped > 0 || complete < bytes.len() || !loaded.skipped.is_empty() {
            if dropped > 0 {
                loaded.skipped.push(format!(
                    "{}: {dropped} line(s) of unfinished trials dropped",
                    path.display()
                ));
            }
            let mut text = String::new();
            for r in &loaded.results {
                text.push_str(
                    &serde_json::to_string(r).map_err(|e| ResultsError::Conflict(e.to_string()))?,
                );
                text.push('\n');
            }
            write_atomic(&path, text.as_bytes())?;
        }
        Ok(loaded)
    }

    /// Opens a variant's file for appending.
    pub(crate) fn appender(&self, variant: &str) -> Result<File, ResultsError> {
        let path = self.variant_path(variant);
        OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io(&path))
    }
}

/// Splits results into the lines of trials that have exactly `agents` lines (kept, in
/// order) and the trials that do not, as (trial, lines found).
pub(crate) fn keep_complete_trials(
    results: Vec<TrialResult>,
    agents: usize,
) -> (Vec<TrialResult>, Vec<(usize, usize)>) {
    let mut per_trial: BTreeMap<usize, usize> = BTreeMap::new();
    for r in &results {
        *per_trial.entry(r.trial).or_default() += 1;
    }
    let bad: Vec<(usize, usize)> = per_trial
        .iter()
        .filter(|(_, n)| **n != agents)
        .map(|(t, n)| (*t, *n))
        .collect();
    let kept = results
        .into_iter()
        .filter(|r| per_trial[&r.trial] == agents)
        .collect();
    (kept, bad)
}

/// Parses JSON lines; unparsable lines are reported in `skipped`.
pub(crate) fn parse_lines(bytes: &[u8], path: &Path) -> Loaded {
    let mut out = Loaded::default();
    for (i, line) in BufReader::new(bytes).lines().enumerate() {
        match line {
            Ok(l) if l.trim().is_empty() => {}
            Ok(l) => match serde_json::from_str::<TrialResult>(&l) {
                Ok(r) => out.results.push(r),
                Err(e) => {
                    out.skipped.push(format!(
                        "{}:{}: not a trial result ({e})",
                        path.display(),
                        i + 1
                    ));
                    out.rejected.push(l);
                }
            },
            Err(e) => out
                .skipped
                .push(format!("{}:{}: unreadable ({e})", path.display(), i + 1)),
        }
    }
    out
}

/// Appends the lines of one trial in a single write and flushes them to disk.
pub(crate) fn append_lines(file: &mut File, rs: &[TrialResult]) -> std::io::Result<()> {
    let mut line = String::new();
    for r in rs {
        line.push_str(&serde_json::to_string(r).map_err(std::io::Error::other)?);
        line.push('\n');
    }
    file.write_all(line.as_bytes())?;
    file.flush()?;
    file.sync_data()
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a crash or a full
/// disk leaves either the old file or the new one, never half of one.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ResultsError> {
    replace_file(path, bytes).map_err(|(p, e)| io(&p)(e))
}

/// Writes `bytes` to `path` through a `.tmp` file beside it, synced and renamed into place,
/// so `path` holds the old or the new contents, never part of them; an error names the
/// file that failed.
pub(crate) fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), (PathBuf, std::io::Error)> {
    let tmp = path.with_extension("tmp");
    let written =
        File::create(&tmp).and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err((tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| (path.to_path_buf(), e))
}
