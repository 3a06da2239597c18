//! The worker's side: take a trial, run it here with the built-in registries, send its
//! result lines back, acknowledge; heart-beat the trials being run so nobody else claims
//! them, and claim those whose worker went silent.

use super::*;
use crate::experiment::{Experiment, Runner, TrialResult, config_hash, error_chain};
use crate::sharing::redis_board::link::Link;
use crate::sharing::redis_board::{RedisOptions, RedisTarget};
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Trials run at once (one thread each).
    pub threads: usize,
    /// A trial whose worker has not heart-beaten for this long is taken by another.
    pub visibility_timeout: Duration,
    /// Stop after this long without work (`None`: wait for work forever).
    pub max_idle: Option<Duration>,
    /// This worker's name on the server (each thread adds `-{i}`).
    pub name: String,
    /// Connecting, reconnecting, safety.
    pub redis: RedisOptions,
}

/// What a worker did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Trials run and sent back.
    pub done: usize,
    /// Trial runs that failed.
    pub failed: usize,
}

/// A trial taken from the stream.
#[derive(Debug, Clone)]
struct Task {
    id: String,
    hash: String,
    variant: String,
    trial: usize,
}

/// Reports what the worker does (the library does not print).
type LogFn = Arc<dyn Fn(&str) + Send + Sync>;

/// A worker of the queue on one server (see the [module](super) docs).
pub struct Worker {
    target: RedisTarget,
    opts: WorkerOptions,
    stop: AtomicBool,
    /// The trial each consumer (thread) runs now.
    running: Mutex<BTreeMap<String, Task>>,
    log: LogFn,
    done: AtomicUsize,
    failed: AtomicUsize,
}

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker")
            .field("server", &self.target.display)
            .field("opts", &self.opts)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Worker {
    /// A worker of the queue on `target`.
    pub fn new(target: RedisTarget, opts: WorkerOptions) -> Self {
        Worker {
            target,
            opts,
            stop: AtomicBool::new(false),
            running: Mutex::new(BTreeMap::new()),
            log: Arc::new(|_| {}),
            done: AtomicUsize::new(0),
            failed: AtomicUsize::new(0),
        }
    }

    /// Reports each trial taken, finished or failed to `f`.
    pub fn on_log(mut self, f: impl Fn(&str) + Send + Sync + 'static) -> Self {
        self.log = Arc::new(f);
        self
    }

    /// Asks the worker to take no more trials ([`Worker::run`] returns once the running
    /// ones end).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    fn link(&self) -> Link {
        Link::new(
            self.target.clone(),
            (
                self.opts.redis.connect_timeout,
                self.opts.redis.reconnect_for,
            ),
            PREFIX.into(),
        )
    }

    /// Takes and runs trials on `opts.threads` threads until stopped or idle for
    /// `opts.max_idle`.
    pub fn run(&self) -> Result<WorkerSummary, QueueError> {
        if self.opts.threads == 0 {
            return Err(QueueError::Unfit("a worker needs at least 1 thread".into()));
        }
        let mut link = self.link();
        link.run("create the workers' group", ensure_group)?;
        let serving = AtomicUsize::new(self.opts.threads);
        let outcome = std::thread::scope(|s| {
            let beat = s.spawn(|| self.heartbeat(&serving));
            let threads: Vec<_> = (0..self.opts.threads)
                .map(|i| {
                    let serving = &serving;
                    s.spawn(move || {
                        let me = format!("{}-{i}", self.opts.name);
                        let r = self.serve(&me);
                        if r.is_ok() {
                            self.leave_group(&me);
                        }
                        serving.fetch_sub(1, Ordering::SeqCst);
                        if r.is_err() {
                            // One thread's lost server is everyone's.
                            self.stop();
                        }
                        r
                    })
                })
                .collect();
            let mut first_err = None;
            for t in threads {
                match t.join() {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => {
                        first_err.get_or_insert(e);
                    }
                    Err(_) => {
                        first_err
                            .get_or_insert(QueueError::Unfit("a worker thread panicked".into()));
                    }
                }
            }
            let _ = beat.join();
            first_err.map_or(Ok(()), Err)
        });
        outcome?;
        Ok(WorkerSummary {
            done: self.done.load(Ordering::SeqCst),
            failed: self.failed.load(Ordering::SeqCst),
        })
    }

    /// Removes consumer `me` from the group (it holds nothing once its loop ended).
    fn leave_group(&self, me: &str) {
        let mut link = self.link();
        let _ = link.run("leave the group", |c| {
            redis::cmd("XGROUP")
                .arg("DELCONSUMER")
                .arg(tasks_key())
                .arg(GROUP)
                .arg(me)
                .query::<i64>(c)
        });
    }

    /// Puts the trials running now back on the queue for others (before this process
    /// stops mid-trial); returns how many.
    pub fn release_running(&self) -> Result<usize, QueueError> {
        let tasks: Vec<Task> = lock(&self.running).values().cloned().collect();
        let mut link = self.link();
        for t in &tasks {
            link.run("give back a trial", |c| {
                let mut p = redis::pipe();
                add_task(&mut p, &t.hash, &t.variant, t.trial);
                ack_and_delete(&mut p, &t.id);
                p.query::<()>(c)
            })?;
        }
        Ok(tasks.len())
    }

    /// Resets the idle time of every running trial, a few times per visibility timeout.
    fn heartbeat(&self, serving: &AtomicUsize) {
        let every = self.opts.visibility_timeout / 4;
        let mut link = self.link();
        let mut last = Instant::now();
        while serving.load(Ordering::SeqCst) > 0 {
            std::thread::sleep(Duration::from_millis(50).min(every));
            if last.elapsed() < every {
                continue;
            }
            last = Instant::now();
            let running: Vec<(String, String)> = lock(&self.running)
                .iter()
                .map(|(me, t)| (me.clone(), t.id.clone()))
                .collect();
            for (me, id) in running {
                let beat = link.run("heart-beat a trial", |c| {
                    redis::cmd("XCLAIM")
                        .arg(tasks_key())
                        .arg(GROUP)
                        .arg(&me)
                        .arg(0)
                        .arg(&id)
                        .arg("JUSTID")
                        .query::<Vec<String>>(c)
                });
                if let Err(e) = beat {
                    (self.log)(&format!("warning: heartbeat failed: {e}"));
                }
            }
        }
    }

    /// One thread's loop.
    fn serve(&self, me: &str) -> Result<(), QueueError> {
        let mut link = self.link();
        let mut configs: HashMap<String, Arc<Experiment>> = HashMap::new();
        let mut idle_since = Instant::now();
        // Where the scan for silent workers' trials goes on (each call looks at a few
        // pending entries from here, then wraps around).
        let mut cursor = "0-0".to_string();
        while !self.stop.load(Ordering::SeqCst) {
            let Some(task) = self.take(&mut link, me, &mut cursor)? else {
                if self
                    .opts
                    .max_idle
                    .is_some_and(|m| idle_since.elapsed() >= m)
                {
                    return Ok(());
                }
                continue;
            };
            let field = trial_field(&task.variant, task.trial);
            let (res, failed) = (exp_key(&task.hash, "res"), exp_key(&task.hash, "failed"));
            let settled: (bool, bool) = link.run("look for a result", |c| {
                redis::pipe()
                    .cmd("HEXISTS")
                    .arg(&res)
                    .arg(&field)
                    .cmd("HEXISTS")
                    .arg(&failed)
                    .arg(&field)
                    .query(c)
            })?;
            if settled.0 || settled.1 {
                self.acknowledge(&mut link, &task.id)?;
                continue;
            }
            lock(&self.running).insert(me.to_string(), task.clone());
            let started = Instant::now();
            let outcome = self.run_task(&mut link, &mut configs, &task);
            lock(&self.running).remove(me);
            match outcome {
                Ok((name, results)) => {
                    self.send_results(&mut link, &task, &results)?;
                    self.done.fetch_add(1, Ordering::SeqCst);
                    (self.log)(&format!(
                        "{me}: {name} {} trial {}: done in {:.1} s",
                        task.variant,
                        task.trial,
                        started.elapsed().as_secs_f64()
                    ));
                }
                Err(why) => {
                    let tries = self.record_failure(&mut link, &task, &why)?;
                    self.failed.fetch_add(1, Ordering::SeqCst);
                    let next = if tries >= MAX_TRIES {
                        "given up".to_string()
                    } else {
                        "queued again".to_string()
                    };
                    (self.log)(&format!(
                        "{me}: {} trial {} (config {}) failed, try {tries} of {MAX_TRIES}, {next}: {why}",
                        task.variant, task.trial, task.hash
                    ));
                }
            }
            self.acknowledge(&mut link, &task.id)?;
            idle_since = Instant::now();
        }
        Ok(())
    }

    /// A trial whose worker went silent, else a new one (waiting up to a second).
    fn take(
        &self,
        link: &mut Link,
        me: &str,
        cursor: &mut String,
    ) -> Result<Option<Task>, QueueError> {
        let vis_ms = self.opts.visibility_timeout.as_millis().max(1);
        let entry = link.run("take a trial", |c| {
            let claimed: redis::RedisResult<redis::streams::StreamAutoClaimReply> =
                redis::cmd("XAUTOCLAIM")
                    .arg(tasks_key())
                    .arg(GROUP)
                    .arg(me)
                    .arg(vis_ms as u64)
                    .arg(cursor.as_str())
                    .arg("COUNT")
                    .arg(1)
                    .query(c);
            let claimed = match claimed {
                Err(e) if e.code() == Some("NOGROUP") => {
                    // The server lost the group (a restart): make it again.
                    ensure_group(c)?;
                    return Ok(None);
                }
                other => other?,
            };
            *cursor = claimed.next_stream_id;
            if let Some(e) = claimed.claimed.into_iter().next() {
                return Ok(Some(e));
            }
            let read: Option<redis::streams::StreamReadReply> = redis::cmd("XREADGROUP")
                .arg("GROUP")
                .arg(GROUP)
                .arg(me)
                .arg("COUNT")
                .arg(1)
                .arg("BLOCK")
                .arg(1000)
                .arg("STREAMS")
                .arg(tasks_key())
                .arg(">")
                .query(c)?;
            Ok(read.and_then(|r| r.keys.into_iter().next()?.ids.into_iter().next()))
        })?;
        let Some(entry) = entry else {
            return Ok(None);
        };
        match task_of(&entry.map) {
            Some((hash, variant, trial)) => Ok(Some(Task {
                id: entry.id,
                hash,
                variant,
                trial,
            })),
            None => {
                (self.log)(&format!(
                    "warning: dropped entry {} of the queue: it names no config, variant and trial",
                    entry.id
                ));
                self.acknowledge(link, &entry.id)?;
                Ok(None)
            }
        }
    }

    /// Runs `task` here; the experiment's name and the results, or why not.
    fn run_task(
        &self,
        link: &mut Link,
        configs: &mut HashMap<String, Arc<Experiment>>,
        task: &Task,
    ) -> Result<(String, Vec<TrialResult>), String> {
        let exp = match configs.get(&task.hash) {
            Some(e) => e.clone(),
            None => {
                let e = Arc::new(load_config(link, &task.hash)?);
                configs.insert(task.hash.clone(), e.clone());
                e
            }
        };
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Runner::new(&exp).run_trial(&task.variant, task.trial)
        }));
        match ran {
            Ok(Ok(r)) => Ok((exp.name.clone(), r)),
            Ok(Err(e)) => Err(error_chain(&e)),
            Err(p) => Err(format!(
                "the trial panicked: {}",
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_default()
            )),
        }
    }

    /// Writes the result lines (the first writer wins) and tells the submitter.
    fn send_results(
        &self,
        link: &mut Link,
        task: &Task,
        results: &[TrialResult],
    ) -> Result<(), QueueError> {
        let mut lines = String::new();
        for r in results {
            let l = serde_json::to_string(r)
                .map_err(|e| QueueError::Unfit(format!("cannot write a result line: {e}")))?;
            lines.push_str(&l);
            lines.push('\n');
        }
        let field = trial_field(&task.variant, task.trial);
        let (res, done) = (exp_key(&task.hash, "res"), exp_key(&task.hash, "done"));
        link.run("send the results", |c| {
            let (first,): (i64,) = redis::pipe()
                .cmd("HSETNX")
                .arg(&res)
                .arg(&field)
                .arg(&lines)
                .cmd("EXPIRE")
                .arg(&res)
                .arg(KEY_TTL.as_secs())
                .ignore()
                .query(c)?;
            if first == 1 {
                notice(c, &done, &field, "ok")?;
            }
            Ok(())
        })
        .map_err(QueueError::from)
    }

    /// Counts a failure; queues the trial again or, at the last try, gives it up. Returns
    /// the tries so far.
    fn record_failure(&self, link: &mut Link, task: &Task, why: &str) -> Result<u64, QueueError> {
        let field = trial_field(&task.variant, task.trial);
        let (fails, failed, done) = (
            exp_key(&task.hash, "fails"),
            exp_key(&task.hash, "failed"),
            exp_key(&task.hash, "done"),
        );
        let why: String = why.lines().next().unwrap_or("").chars().take(500).collect();
        link.run("record a failure", |c| {
            let (tries,): (u64,) = redis::pipe()
                .cmd("HINCRBY")
                .arg(&fails)
                .arg(&field)
                .arg(1)
                .cmd("EXPIRE")
                .arg(&fails)
                .arg(KEY_TTL.as_secs())
                .ignore()
                .query(c)?;
            if tries >= MAX_TRIES {
                redis::pipe()
                    .cmd("HSET")
                    .arg(&failed)
                    .arg(&field)
                    .arg(&why)
                    .ignore()
                    .cmd("EXPIRE")
                    .arg(&failed)
                    .arg(KEY_TTL.as_secs())
                    .ignore()
                    .query::<()>(c)?;
                notice(c, &done, &field, "failed")?;
            } else {
                let mut p = redis::pipe();
                add_task(&mut p, &task.hash, &task.variant, task.trial);
                p.query::<()>(c)?;
            }
            Ok(tries)
        })
        .map_err(QueueError::from)
    }

    /// Acknowledges entry `id` and deletes it from the stream.
    fn acknowledge(&self, link: &mut Link, id: &str) -> Result<(), QueueError> {
        link.run("acknowledge a trial", |c| {
            let mut p = redis::pipe();
            ack_and_delete(&mut p, id);
            p.query::<()>(c)
        })
        .map_err(QueueError::from)
    }
}

/// Adds a notice for `field` to the `done` stream.
fn notice(c: &mut Connection, done: &str, field: &str, state: &str) -> redis::RedisResult<()> {
    redis::pipe()
        .cmd("XADD")
        .arg(done)
        .arg("*")
        .arg("k")
        .arg(field)
        .arg("s")
        .arg(state)
        .ignore()
        .cmd("EXPIRE")
        .arg(done)
        .arg(KEY_TTL.as_secs())
        .ignore()
        .query(c)
}

/// The experiment of config hash `hash`, parsed and validated as a config file is, and
/// checked to be the one the hash names.
fn load_config(link: &mut Link, hash: &str) -> Result<Experiment, String> {
    let key = exp_key(hash, "cfg");
    let toml: Option<String> = link
        .run("read a config", |c| redis::cmd("GET").arg(&key).query(c))
        .map_err(|e| e.to_string())?;
    let Some(toml) = toml else {
        return Err(format!(
            "config {hash} is not on the server (its submitter's keys expired or were deleted)"
        ));
    };
    let version = toml
        .lines()
        .next()
        .and_then(|l| l.strip_prefix(VERSION_LINE))
        .unwrap_or("unknown");
    if version != env!("CARGO_PKG_VERSION") {
        return Err(format!(
            "config {hash} was submitted by maces {version}; this worker is maces {} (results could differ between versions)",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let exp = Experiment::parse(&toml)
        .map_err(|e| format!("config {hash} is invalid: {}", error_chain(&e)))?;
    if config_hash(&exp) != hash {
        return Err(format!(
            "config {hash} parses to another config here (hash {})",
            config_hash(&exp)
        ));
    }
    Ok(exp)
}
