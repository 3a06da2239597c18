//! A work queue over Redis, for sweeps over many machines without a scheduler: the
//! submitter ([`RedisQueue`], a [`TrialQueue`](crate::experiment::TrialQueue)) puts every
//! pending (variant, trial) of an experiment on one stream, any number of workers
//! ([`Worker`]) take trials through a consumer group, run them with the built-in
//! registries, and send the result lines back.
//!
//! Keys, all under `maces:q:` (an ACL user can be limited to that prefix): `tasks` (stream,
//! consumer group `workers`; an entry names a config hash `h`, a variant `v` and a trial
//! `t`), `exps` (hash: config hash → experiment name and trial count, for `maces queue
//! status`), and per config hash `{h}:` `cfg` (the resolved config as TOML), `res` (hash:
//! `{variant}/{trial}` → the trial's result lines), `done` (stream: a notice per result or
//! final failure), `fails` (hash: failures so far per trial) and `failed` (hash: trials
//! given up → their last error).
//!
//! Invariant: correctness rests on `res` alone. A result is written once (`HSETNX`) under
//! (config hash, variant, trial), so a trial run twice is recorded once, and any number of
//! workers, their deaths and the order of completion give a local run's results. The
//! consumer group only spreads the work: a trial whose worker stopped heart-beating is
//! claimed by another after the visibility timeout, and after a server restart (which may
//! lose the group's state) the submitter queues again whatever has no result.

mod status;
mod submit;
mod worker;

pub use status::{ExperimentStatus, QueueStatus, RunningTrial, WorkerSeen, queue_status};
pub use submit::RedisQueue;
pub use worker::{Worker, WorkerOptions, WorkerSummary};

use crate::sharing::redis_board::RedisBoardError;
use crate::sharing::redis_board::link::Link;
use redis::Connection;
use std::time::Duration;

/// Prefix of every key of the queue.
pub const PREFIX: &str = "maces:q:";
/// The consumer group of the workers.
const GROUP: &str = "workers";
/// How often a trial is tried before it is given up.
pub const MAX_TRIES: u64 = 3;
/// The first line of a config on the queue: the submitter's maces version.
const VERSION_LINE: &str = "# submitted by maces ";
/// Keys of an experiment expire this long after their last write.
const KEY_TTL: Duration = Duration::from_secs(7 * 24 * 3600);

/// What can go wrong with the queue.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    /// The server refused, failed or could not be reached.
    #[error(transparent)]
    Redis(#[from] RedisBoardError),
    /// The experiment cannot go on a queue.
    #[error("{0}")]
    Unfit(String),
    /// Something on the server is not what maces writes.
    #[error("the queue on the server holds {0}")]
    Corrupt(String),
}

/// The stream of trials to run.
fn tasks_key() -> String {
    format!("{PREFIX}tasks")
}

/// The hash of experiments with work on the queue.
fn exps_key() -> String {
    format!("{PREFIX}exps")
}

/// Key `what` of the experiment with config hash `h`.
fn exp_key(h: &str, what: &str) -> String {
    format!("{PREFIX}{h}:{what}")
}

/// The field that names a trial in an experiment's hashes.
fn trial_field(variant: &str, trial: usize) -> String {
    format!("{variant}/{trial}")
}

/// The (variant, trial) a field names.
fn parse_field(field: &str) -> Option<(String, usize)> {
    let (v, t) = field.rsplit_once('/')?;
    Some((v.to_string(), t.parse().ok()?))
}

/// Adds to `p` the entry that queues trial `trial` of `variant` of config `hash`.
fn add_task(p: &mut redis::Pipeline, hash: &str, variant: &str, trial: usize) {
    p.cmd("XADD")
        .arg(tasks_key())
        .arg("*")
        .arg("h")
        .arg(hash)
        .arg("v")
        .arg(variant)
        .arg("t")
        .arg(trial)
        .ignore();
}

/// Adds to `p` the acknowledgement of entry `id` and its deletion from the stream.
fn ack_and_delete(p: &mut redis::Pipeline, id: &str) {
    p.cmd("XACK")
        .arg(tasks_key())
        .arg(GROUP)
        .arg(id)
        .ignore()
        .cmd("XDEL")
        .arg(tasks_key())
        .arg(id)
        .ignore();
}

/// A reply value as text (bulk or simple string), if it is one.
fn value_text(v: &redis::Value) -> Option<String> {
    match v {
        redis::Value::BulkString(b) => String::from_utf8(b.clone()).ok(),
        redis::Value::SimpleString(s) => Some(s.clone()),
        _ => None,
    }
}

/// Creates the workers' group (and the stream) unless it exists; a new group delivers the
/// stream from its start.
fn ensure_group(con: &mut Connection) -> redis::RedisResult<()> {
    let made: redis::RedisResult<()> = redis::cmd("XGROUP")
        .arg("CREATE")
        .arg(tasks_key())
        .arg(GROUP)
        .arg("0")
        .arg("MKSTREAM")
        .query(con);
    match made {
        Err(e) if e.code() == Some("BUSYGROUP") => Ok(()),
        other => other,
    }
}

/// The server's run id (changes when it restarts).
fn server_run_id(con: &mut Connection) -> redis::RedisResult<String> {
    let info: String = redis::cmd("INFO").arg("server").query(con)?;
    Ok(info
        .lines()
        .find_map(|l| l.strip_prefix("run_id:"))
        .unwrap_or("")
        .trim()
        .to_string())
}

/// Every entry of the stream: its id, config hash, variant and trial (entries that name
/// none are left out).
fn read_tasks(link: &mut Link) -> Result<Vec<(String, String, String, usize)>, QueueError> {
    let entries: redis::streams::StreamRangeReply = link.run("read the queue", |c| {
        redis::cmd("XRANGE")
            .arg(tasks_key())
            .arg("-")
            .arg("+")
            .query(c)
    })?;
    Ok(entries
        .ids
        .into_iter()
        .filter_map(|e| {
            let (h, v, t) = task_of(&e.map)?;
            Some((e.id, h, v, t))
        })
        .collect())
}

/// A task entry's fields: config hash, variant, trial.
fn task_of(
    map: &std::collections::HashMap<String, redis::Value>,
) -> Option<(String, String, usize)> {
    let text = |k: &str| map.get(k).and_then(value_text);
    Some((text("h")?, text("v")?, text("t")?.parse().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_name_their_trial_even_with_slashes_in_the_variant() {
        assert_eq!(
            parse_field(&trial_field("lr=0.1/a", 12)),
            Some(("lr=0.1/a".into(), 12))
        );
        assert_eq!(parse_field("nope"), None);
        assert_eq!(parse_field("v/x"), None);
    }
}
