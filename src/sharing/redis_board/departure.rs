//! How an agent leaves its trial's board: it says why when it failed (so its peers stop
//! waiting for it at once), and the last agent of a trial to leave deletes the trial's keys,
//! the last agent of a run the run's metadata.
//!
//! Keys: `{trial}left` (a set: the agents that left, and those a leaver gave up, so no agent
//! is counted twice), `{trial}failed:{i}` (why agent `i` stopped,
//! read by its peers' liveness check), `{run}open` (a set of the agents that joined and have
//! not left; the run's `meta` goes with its last member).

use super::link::{BoardAddress, RedisTarget};
use redis::{Connection, RedisError};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

/// What a departing agent needs, shareable with a signal handler's thread.
#[derive(Clone)]
pub struct Departure {
    target: RedisTarget,
    run_prefix: String,
    trial_prefix: String,
    /// The trial's part of its agents' `open` members (`{variant}:t{trial}`).
    trial_part: String,
    alive_key: String,
    agent: u8,
    agents: usize,
    key_ttl_s: u64,
    /// Peers this agent gave up (they will not leave by themselves).
    pub(super) lost: Arc<Mutex<BTreeSet<u8>>>,
    /// The heartbeat thread's stop flag (stopped before the heartbeat key goes).
    pub(super) heartbeat_stop: Option<Arc<AtomicBool>>,
    left: Arc<AtomicBool>,
}

impl std::fmt::Debug for Departure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Departure")
            .field("trial", &self.trial_part)
            .finish_non_exhaustive()
    }
}

/// The member of the run's `open` set that stands for one agent of one trial.
pub(super) fn open_member(variant: &str, trial: usize, agent: u8) -> String {
    member_of(&format!("{variant}:t{trial}"), agent.into())
}

/// `open_member` from the trial's part.
fn member_of(trial_part: &str, agent: u32) -> String {
    format!("{trial_part}:a{agent}")
}

/// The run's set of agents that joined and have not left.
pub(super) fn open_key(run_prefix: &str) -> String {
    format!("{run_prefix}open")
}

/// Agent `agent`'s heartbeat key.
pub(super) fn alive_key(trial_prefix: &str, agent: u8) -> String {
    format!("{trial_prefix}alive:{agent}")
}

/// The key where agent `agent` of a trial says why it stopped.
pub(super) fn failed_key(trial_prefix: &str, agent: u8) -> String {
    format!("{trial_prefix}failed:{agent}")
}

impl Departure {
    pub(super) fn new(
        target: RedisTarget,
        (run_prefix, trial_prefix): (String, String),
        addr: &BoardAddress,
        key_ttl: Duration,
    ) -> Self {
        Departure {
            target,
            trial_part: format!("{}:t{}", addr.variant, addr.trial),
            alive_key: alive_key(&trial_prefix, addr.agent),
            run_prefix,
            trial_prefix,
            agent: addr.agent,
            agents: addr.agents,
            key_ttl_s: key_ttl.as_secs().max(1),
            lost: Arc::default(),
            heartbeat_stop: None,
            left: Arc::new(AtomicBool::new(false)),
        }
    }

    /// Leaves over a new connection (from a signal handler: the board's own connection
    /// belongs to the agent's thread); tries for about a second. Returns the keys deleted.
    pub fn leave_now(&self, failure: Option<&str>) -> Result<usize, RedisError> {
        let mut con = self
            .target
            .client
            .get_connection_with_timeout(Duration::from_secs(1))?;
        con.set_read_timeout(Some(Duration::from_secs(2)))?;
        self.leave(&mut con, failure)
    }

    /// Leaves once (later calls do nothing): stops the heartbeat, deletes its key, records
    /// `failure` for the peers, counts this agent (and the peers it gave up) out; the trial's last agent deletes the
    /// trial's keys and the run's last agent the run's metadata. Returns the keys deleted.
    pub fn leave(&self, con: &mut Connection, failure: Option<&str>) -> Result<usize, RedisError> {
        if self.left.swap(true, Ordering::SeqCst) {
            return Ok(0);
        }
        if let Some(stop) = &self.heartbeat_stop {
            stop.store(true, Ordering::SeqCst);
        }
        let left_key = format!("{}left", self.trial_prefix);
        // Members as numbers (a Vec<u8> argument would go as one binary string).
        let members: Vec<u32> = std::iter::once(self.agent)
            .chain(
                self.lost
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .iter()
                    .copied(),
            )
            .map(u32::from)
            .collect();
        let mut p = redis::pipe();
        if let Some(why) = failure {
            let key = failed_key(&self.trial_prefix, self.agent);
            p.cmd("SET")
                .arg(&key)
                .arg(why)
                .arg("EX")
                .arg(self.key_ttl_s)
                .ignore();
        }
        p.cmd("DEL").arg(&self.alive_key).ignore();
        // This agent and those it gave up are out (a killed agent never says so itself).
        let out: Vec<String> = members
            .iter()
            .map(|&a| member_of(&self.trial_part, a))
            .collect();
        p.cmd("SREM")
            .arg(open_key(&self.run_prefix))
            .arg(&out)
            .ignore();
        p.cmd("SADD").arg(&left_key).arg(&members).ignore();
        p.cmd("EXPIRE").arg(&left_key).arg(self.key_ttl_s).ignore();
        p.cmd("SCARD").arg(&left_key);
        let (left,): (usize,) = p.query(con)?;
        let mut deleted = 0;
        if left >= self.agents {
            deleted += delete_matching(con, &format!("{}*", self.trial_prefix))?;
            deleted += self.close_run_if_empty(con)?;
        }
        Ok(deleted)
    }

    /// Deletes the run's metadata and `open` set when no agent is in the run any more;
    /// an agent joining meanwhile (it adds itself to `open` first) aborts the deletion.
    fn close_run_if_empty(&self, con: &mut Connection) -> Result<usize, RedisError> {
        let open = open_key(&self.run_prefix);
        let meta = format!("{}meta", self.run_prefix);
        redis::cmd("WATCH").arg(&open).query::<()>(con)?;
        let left: usize = redis::cmd("SCARD").arg(&open).query(con)?;
        if left > 0 {
            redis::cmd("UNWATCH").query::<()>(con)?;
            return Ok(0);
        }
        // EXEC answers nil (None) when an agent joined after the WATCH.
        let done: Option<(usize,)> = redis::pipe()
            .atomic()
            .cmd("DEL")
            .arg(&meta)
            .arg(&open)
            .query(con)?;
        Ok(done.map_or(0, |(n,)| n))
    }
}

/// Deletes every key matching `pattern` (SCAN, then DEL per page); returns how many.
pub(super) fn delete_matching(con: &mut Connection, pattern: &str) -> Result<usize, RedisError> {
    let mut cursor = 0u64;
    let mut deleted = 0;
    loop {
        let (next, keys): (u64, Vec<String>) = redis::cmd("SCAN")
            .arg(cursor)
            .arg("MATCH")
            .arg(pattern)
            .arg("COUNT")
            .arg(1000)
            .query(con)?;
        if !keys.is_empty() {
            deleted += redis::cmd("DEL").arg(&keys).query::<usize>(con)?;
        }
        if next == 0 {
            return Ok(deleted);
        }
        cursor = next;
    }
}
