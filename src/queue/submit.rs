//! The submitter's side: every pending trial of one experiment on the queue, and its
//! results back as the workers finish them.

use super::*;
use crate::env::EnvId;
use crate::experiment::{
    Experiment, QueueEvent, RunError, TrialQueue, TrialResult, Variant, config_hash,
};
use crate::sharing::redis_board::RedisOptions;
use crate::sharing::redis_board::RedisTarget;
use crate::sharing::redis_board::link::Link;
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::time::Instant;

/// One experiment's trials on a Redis work queue (see the [module](super) docs).
pub struct RedisQueue {
    link: Link,
    exp: Experiment,
    hash: String,
    toml: String,
    /// Trials handed over and not handed back yet.
    waiting: BTreeSet<(String, usize)>,
    /// Events read but not handed back yet.
    ready: VecDeque<QueueEvent>,
    /// The last notice of `done` read.
    last_notice: String,
    /// The server's run id when last seen (a change means it restarted).
    server: String,
    /// When the submitter last looked for a restart.
    checked: Instant,
    /// When a trial last came back (or the submitter last warned that none did).
    progress: Instant,
    warn: Option<WarnFn>,
    /// Trials handed back as failed (their keys stay for `maces queue status`).
    failures: usize,
}

impl std::fmt::Debug for RedisQueue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RedisQueue")
            .field("server", &self.link.target.display)
            .field("experiment", &self.exp.name)
            .field("hash", &self.hash)
            .finish_non_exhaustive()
    }
}

/// Told when no trial has come back for a while (the library does not print).
type WarnFn = Box<dyn Fn(&str) + Send>;

/// How long without results before the submitter says so.
const QUIET: Duration = Duration::from_secs(30);

fn queue_err(e: impl Into<QueueError>) -> RunError {
    RunError::Queue(Box::new(e.into()))
}

impl RedisQueue {
    /// A queue for `exp`'s trials on the server of `target`. Refuses experiments a worker
    /// cannot rebuild from the config alone (`env.id = "custom"`).
    pub fn new(
        target: RedisTarget,
        exp: &Experiment,
        opts: &RedisOptions,
    ) -> Result<Self, QueueError> {
        let custom = |v: &&Variant| v.env.id == EnvId::Custom && v.env.game.is_none();
        if let Some(v) = exp.variants.iter().find(custom) {
            return Err(QueueError::Unfit(format!(
                "variant `{}` has env.id = \"custom\": workers run only the built-in \
                 environments and learners, so it cannot go on a queue",
                v.name
            )));
        }
        let toml = exp
            .to_toml()
            .map_err(|e| QueueError::Unfit(format!("the config cannot be written out: {e}")))?;
        let toml = format!("{VERSION_LINE}{}\n{toml}", env!("CARGO_PKG_VERSION"));
        Ok(RedisQueue {
            link: Link::new(
                target,
                (opts.connect_timeout, opts.reconnect_for),
                PREFIX.into(),
            ),
            exp: exp.clone(),
            hash: config_hash(exp),
            toml,
            waiting: BTreeSet::new(),
            ready: VecDeque::new(),
            last_notice: "0-0".into(),
            server: String::new(),
            checked: Instant::now(),
            progress: Instant::now(),
            warn: None,
            failures: 0,
        })
    }

    /// Tells `f` when no trial has come back for a while, with how many workers are alive.
    pub fn on_warning(mut self, f: impl Fn(&str) + Send + 'static) -> Self {
        self.warn = Some(Box::new(f));
        self
    }

    /// Warns once per [`QUIET`] without results, saying how many workers are alive.
    fn warn_if_quiet(&mut self) -> Result<(), QueueError> {
        if self.progress.elapsed() < QUIET || self.warn.is_none() {
            return Ok(());
        }
        self.progress = Instant::now();
        let alive = super::status::live_workers(&mut self.link, Duration::from_secs(10))?;
        if let Some(warn) = &self.warn {
            warn(&format!(
                "no trial came back for {} s ({} waiting); {alive} worker thread(s) talked to \
                 the server in the last 10 s{}",
                QUIET.as_secs(),
                self.waiting.len(),
                if alive == 0 {
                    ": start `maces worker` on a machine that reaches it"
                } else {
                    ""
                }
            ));
        }
        Ok(())
    }

    /// The config hash that names this experiment's keys.
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// Writes the config and the experiment's entry, makes the group, and notes the
    /// server's run id.
    fn announce(&mut self) -> Result<(), QueueError> {
        let cfg = exp_key(&self.hash, "cfg");
        let about = serde_json::json!({
            "name": self.exp.name,
            "total": self.exp.total_trials(),
        })
        .to_string();
        let (hash, toml) = (self.hash.clone(), self.toml.clone());
        self.server = self.link.run("write the config", |c| {
            redis::pipe()
                .cmd("SET")
                .arg(&cfg)
                .arg(&toml)
                .arg("EX")
                .arg(KEY_TTL.as_secs())
                .ignore()
                .cmd("HSET")
                .arg(exps_key())
                .arg(&hash)
                .arg(&about)
                .ignore()
                .query::<()>(c)?;
            ensure_group(c)?;
            server_run_id(c)
        })?;
        self.checked = Instant::now();
        Ok(())
    }

    /// The results and final failures on the server for the waiting trials, as events.
    fn collect_stored(&mut self) -> Result<(), QueueError> {
        let (res, failed) = (exp_key(&self.hash, "res"), exp_key(&self.hash, "failed"));
        let (done, gone): (HashMap<String, String>, HashMap<String, String>) =
            self.link.run("read the results", |c| {
                redis::pipe()
                    .cmd("HGETALL")
                    .arg(&res)
                    .cmd("HGETALL")
                    .arg(&failed)
                    .query(c)
            })?;
        for (field, lines) in &done {
            if let Some(key) = parse_field(field).filter(|k| self.waiting.contains(k)) {
                let ev = self.done_event(key, lines)?;
                self.ready.push_back(ev);
            }
        }
        for (field, error) in gone {
            if let Some((variant, trial)) = parse_field(&field).filter(|k| self.waiting.contains(k))
            {
                self.ready.push_back(QueueEvent::Failed {
                    variant,
                    trial,
                    error,
                });
            }
        }
        Ok(())
    }

    fn done_event(
        &self,
        (variant, trial): (String, usize),
        lines: &str,
    ) -> Result<QueueEvent, QueueError> {
        let results = lines
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(serde_json::from_str::<TrialResult>)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| {
                QueueError::Corrupt(format!(
                    "a result of {variant} trial {trial} that is not a result line ({e})"
                ))
            })?;
        Ok(QueueEvent::Done {
            variant,
            trial,
            results,
        })
    }

    /// Puts on the stream the waiting trials that have no result and are not on it yet
    /// (all of them with `all`: after a restart the group may have lost what it held).
    fn enqueue_missing(&mut self, all: bool) -> Result<usize, QueueError> {
        let back: BTreeSet<(String, usize)> = self
            .ready
            .iter()
            .map(|e| match e {
                QueueEvent::Done { variant, trial, .. }
                | QueueEvent::Failed { variant, trial, .. } => (variant.clone(), *trial),
            })
            .collect();
        let on_stream: BTreeSet<(String, usize)> = if all {
            BTreeSet::new()
        } else {
            read_tasks(&mut self.link)?
                .into_iter()
                .filter(|(_, h, _, _)| *h == self.hash)
                .map(|(_, _, v, t)| (v, t))
                .collect()
        };
        let missing: Vec<(String, usize)> = self
            .waiting
            .iter()
            .filter(|k| !back.contains(*k) && !on_stream.contains(*k))
            .cloned()
            .collect();
        let fails = exp_key(&self.hash, "fails");
        let hash = self.hash.clone();
        for chunk in missing.chunks(500) {
            self.link.run("queue the trials", |c| {
                let mut p = redis::pipe();
                for (v, t) in chunk {
                    add_task(&mut p, &hash, v, *t);
                    p.cmd("HDEL").arg(&fails).arg(trial_field(v, *t)).ignore();
                }
                p.query::<()>(c)
            })?;
        }
        Ok(missing.len())
    }

    /// After a server restart: everything again (duplicates are dropped on the way back).
    fn recover_if_restarted(&mut self) -> Result<(), QueueError> {
        if self.checked.elapsed() < Duration::from_secs(1) {
            return Ok(());
        }
        self.checked = Instant::now();
        let now = self.link.run("ask the server's run id", server_run_id)?;
        if now != self.server {
            self.announce()?;
            self.collect_stored()?;
            self.enqueue_missing(true)?;
        }
        Ok(())
    }

    /// Reads the notices after the last one read (waits up to a second).
    fn read_notices(&mut self) -> Result<(), QueueError> {
        let done = exp_key(&self.hash, "done");
        let last = self.last_notice.clone();
        let reply: Option<redis::streams::StreamReadReply> =
            self.link.run("wait for results", |c| {
                redis::cmd("XREAD")
                    .arg("COUNT")
                    .arg(500)
                    .arg("BLOCK")
                    .arg(1000)
                    .arg("STREAMS")
                    .arg(&done)
                    .arg(&last)
                    .query(c)
            })?;
        let mut fields = Vec::new();
        for key in reply.map(|r| r.keys).unwrap_or_default() {
            for entry in key.ids {
                self.last_notice = entry.id.clone();
                if let Some(f) = entry.get::<String>("k") {
                    fields.push(f);
                }
            }
        }
        if fields.is_empty() {
            return Ok(());
        }
        let (res, failed) = (exp_key(&self.hash, "res"), exp_key(&self.hash, "failed"));
        let wanted: Vec<String> = fields
            .iter()
            .filter(|f| parse_field(f).is_some_and(|k| self.waiting.contains(&k)))
            .cloned()
            .collect();
        if wanted.is_empty() {
            return Ok(());
        }
        let (lines, errors): (Vec<Option<String>>, Vec<Option<String>>) =
            self.link.run("read the results", |c| {
                redis::pipe()
                    .cmd("HMGET")
                    .arg(&res)
                    .arg(&wanted)
                    .cmd("HMGET")
                    .arg(&failed)
                    .arg(&wanted)
                    .query(c)
            })?;
        for ((field, l), e) in wanted.iter().zip(lines).zip(errors) {
            let Some(key) = parse_field(field) else {
                continue;
            };
            match (l, e) {
                (Some(l), _) => {
                    let ev = self.done_event(key, &l)?;
                    self.ready.push_back(ev);
                }
                (None, Some(error)) => self.ready.push_back(QueueEvent::Failed {
                    variant: key.0,
                    trial: key.1,
                    error,
                }),
                (None, None) => {}
            }
        }
        Ok(())
    }

    /// Deletes the experiment's keys (once every trial is back and none failed; failures
    /// stay on the server for `maces queue status` until the next submit or their expiry).
    fn clear(&mut self) -> Result<(), QueueError> {
        let keys: Vec<String> = ["cfg", "res", "done", "fails", "failed"]
            .iter()
            .map(|w| exp_key(&self.hash, w))
            .collect();
        let hash = self.hash.clone();
        self.link.run("delete the experiment's keys", |c| {
            redis::pipe()
                .cmd("DEL")
                .arg(&keys)
                .ignore()
                .cmd("HDEL")
                .arg(exps_key())
                .arg(&hash)
                .ignore()
                .query::<()>(c)
        })?;
        Ok(())
    }
}

impl TrialQueue for RedisQueue {
    fn submit(&mut self, trials: &[(&Variant, usize)]) -> Result<(), RunError> {
        self.waiting = trials.iter().map(|(v, t)| (v.name.clone(), *t)).collect();
        if self.waiting.is_empty() {
            return Ok(());
        }
        self.announce().map_err(queue_err)?;
        // Notices from here on are read; what came before is in the hashes.
        let done = exp_key(&self.hash, "done");
        let last: redis::streams::StreamRangeReply = self
            .link
            .run("read the last notice", |c| {
                redis::cmd("XREVRANGE")
                    .arg(&done)
                    .arg("+")
                    .arg("-")
                    .arg("COUNT")
                    .arg(1)
                    .query(c)
            })
            .map_err(queue_err)?;
        self.last_notice = last
            .ids
            .first()
            .map_or_else(|| "0-0".into(), |e| e.id.clone());
        self.collect_stored().map_err(queue_err)?;
        // A new submit gives trials that failed for good a fresh set of tries.
        let failed = exp_key(&self.hash, "failed");
        let retried: Vec<String> = self
            .ready
            .iter()
            .filter_map(|e| match e {
                QueueEvent::Failed { variant, trial, .. } => Some(trial_field(variant, *trial)),
                QueueEvent::Done { .. } => None,
            })
            .collect();
        self.ready.retain(|e| matches!(e, QueueEvent::Done { .. }));
        if !retried.is_empty() {
            self.link
                .run("retry the failed trials", |c| {
                    redis::cmd("HDEL").arg(&failed).arg(&retried).query::<()>(c)
                })
                .map_err(queue_err)?;
        }
        self.enqueue_missing(false).map_err(queue_err)?;
        Ok(())
    }

    fn next(&mut self) -> Result<QueueEvent, RunError> {
        loop {
            if let Some(ev) = self.ready.pop_front() {
                self.progress = Instant::now();
                let (QueueEvent::Done { variant, trial, .. }
                | QueueEvent::Failed { variant, trial, .. }) = &ev;
                if self.waiting.remove(&(variant.clone(), *trial))
                    && matches!(ev, QueueEvent::Failed { .. })
                {
                    self.failures += 1;
                }
                if self.waiting.is_empty() && self.failures == 0 {
                    self.clear().map_err(queue_err)?;
                }
                return Ok(ev);
            }
            self.recover_if_restarted().map_err(queue_err)?;
            self.read_notices().map_err(queue_err)?;
            self.warn_if_quiet().map_err(queue_err)?;
        }
    }
}
