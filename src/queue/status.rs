//! What is on the queue: per experiment its trials done, running (by which worker),
//! queued and given up, and the workers the server has seen.

use super::*;
use crate::sharing::redis_board::link::Link;
use crate::sharing::redis_board::{RedisOptions, RedisTarget};
use std::collections::{BTreeMap, HashMap};

/// A trial a worker holds now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunningTrial {
    /// Variant name.
    pub variant: String,
    /// Trial index.
    pub trial: usize,
    /// The worker (thread) that holds it.
    pub worker: String,
    /// Milliseconds since its worker last heart-beat it.
    pub idle_ms: u64,
}

/// One experiment on the queue.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExperimentStatus {
    /// Config hash.
    pub hash: String,
    /// Experiment name.
    pub name: String,
    /// Trials of the experiment.
    pub total: usize,
    /// Trials with a result on the server.
    pub done: usize,
    /// Trials waiting for a worker.
    pub queued: usize,
    /// Trials being run.
    pub running: Vec<RunningTrial>,
    /// Trials given up, with their last error.
    pub failed: Vec<(String, usize, String)>,
}

/// A worker thread the server knows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerSeen {
    /// Its name.
    pub name: String,
    /// Trials it holds.
    pub holds: usize,
    /// Milliseconds since it last talked to the server.
    pub idle_ms: u64,
}

/// The whole queue.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct QueueStatus {
    /// Experiments with keys on the server.
    pub experiments: Vec<ExperimentStatus>,
    /// Worker threads of the group.
    pub workers: Vec<WorkerSeen>,
}

/// The group's consumers that talked to the server within `within`.
pub(super) fn live_workers(link: &mut Link, within: Duration) -> Result<usize, QueueError> {
    Ok(consumers(link)?
        .iter()
        .filter(|w| u128::from(w.idle_ms) < within.as_millis())
        .count())
}

/// The group's consumers.
fn consumers(link: &mut Link) -> Result<Vec<WorkerSeen>, QueueError> {
    let raw: Vec<HashMap<String, redis::Value>> = link.run("list the workers", |c| {
        match redis::cmd("XINFO")
            .arg("CONSUMERS")
            .arg(tasks_key())
            .arg(GROUP)
            .query(c)
        {
            Err(e) if matches!(e.code(), Some("NOGROUP" | "ERR")) => Ok(Vec::new()),
            other => other,
        }
    })?;
    Ok(raw
        .iter()
        .map(|c| {
            let text = |k: &str| c.get(k).and_then(value_text).unwrap_or_default();
            let int = |k: &str| match c.get(k) {
                Some(redis::Value::Int(i)) => (*i).max(0) as u64,
                _ => 0,
            };
            WorkerSeen {
                name: text("name"),
                holds: int("pending") as usize,
                idle_ms: int("idle"),
            }
        })
        .collect())
}

/// Reads the queue's state from the server.
pub fn queue_status(target: &RedisTarget, opts: &RedisOptions) -> Result<QueueStatus, QueueError> {
    let mut link = Link::new(
        target.clone(),
        (opts.connect_timeout, opts.reconnect_for),
        PREFIX.into(),
    );
    let exps: HashMap<String, String> = link.run("list the experiments", |c| {
        redis::cmd("HGETALL").arg(exps_key()).query(c)
    })?;
    let entries = read_tasks(&mut link)?;
    let pending: Vec<(String, String, u64, u64)> = link.run("read the running trials", |c| {
        match redis::cmd("XPENDING")
            .arg(tasks_key())
            .arg(GROUP)
            .arg("-")
            .arg("+")
            .arg(100_000)
            .query(c)
        {
            Err(e) if e.code() == Some("NOGROUP") => Ok(Vec::new()),
            other => other,
        }
    })?;
    let workers = consumers(&mut link)?;
    let held: HashMap<&str, (&str, u64)> = pending
        .iter()
        .map(|(id, who, idle, _)| (id.as_str(), (who.as_str(), *idle)))
        .collect();
    let mut per: BTreeMap<String, ExperimentStatus> = BTreeMap::new();
    for (hash, about) in &exps {
        let about: serde_json::Value = serde_json::from_str(about).map_err(|_| {
            QueueError::Corrupt(format!("an experiment entry that is not JSON ({hash})"))
        })?;
        per.insert(
            hash.clone(),
            ExperimentStatus {
                hash: hash.clone(),
                name: about["name"].as_str().unwrap_or("?").to_string(),
                total: about["total"].as_u64().unwrap_or(0) as usize,
                done: 0,
                queued: 0,
                running: Vec::new(),
                failed: Vec::new(),
            },
        );
    }
    for (id, hash, variant, trial) in entries {
        let Some(s) = per.get_mut(&hash) else {
            continue;
        };
        match held.get(id.as_str()) {
            Some((who, idle)) => s.running.push(RunningTrial {
                variant,
                trial,
                worker: who.to_string(),
                idle_ms: *idle,
            }),
            None => s.queued += 1,
        }
    }
    for s in per.values_mut() {
        let (res, failed) = (exp_key(&s.hash, "res"), exp_key(&s.hash, "failed"));
        let (done, gone): (usize, HashMap<String, String>) =
            link.run("count the results", |c| {
                redis::pipe()
                    .cmd("HLEN")
                    .arg(&res)
                    .cmd("HGETALL")
                    .arg(&failed)
                    .query(c)
            })?;
        s.done = done;
        s.failed = gone
            .into_iter()
            .filter_map(|(f, e)| parse_field(&f).map(|(v, t)| (v, t, e)))
            .collect();
        s.failed.sort();
        s.running
            .sort_by(|a, b| (&a.variant, a.trial).cmp(&(&b.variant, b.trial)));
    }
    Ok(QueueStatus {
        experiments: per.into_values().collect(),
        workers,
    })
}
