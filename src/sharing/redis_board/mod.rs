//! A requests board over Redis, for the agents of one trial running in separate processes
//! or on separate machines ([`RedisBoard`], one per agent).
//!
//! Keys, under `maces:{experiment}:{run-id}:` (an ACL user can be limited to that prefix):
//! `meta` (hash: config hash, wire version, per-variant agents, κ, ζ; each field set only
//! if absent, then compared), and per trial `{variant}:t{trial}:` `alive:{i}` (agent `i`'s
//! heartbeat, an expiring key), `req:{i}` (its requests) and `ans:{i}:{j}` (what teacher `i`
//! sent requester `j`; an empty entry means nothing). Every entry of round `r` has the
//! explicit stream id `{r+1}-0`, so a retried write cannot duplicate: Redis refuses an id
//! not above the stream's last.
//!
//! Invariant: a round's reads wait until the entry of every live peer is there and return
//! them in agent order, so a run over Redis gives the in-process results bit for bit.
//! Correctness rests on these ids and round barriers only — no consumer groups, nothing
//! that a server restart from its append-only file could lose. After a reconnect an agent
//! writes its current round's entries again (refused as duplicates where they survived).

use super::board::{Board, Request, SharedBatch};
use super::wire;
use redis::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

mod departure;
pub(crate) mod link;
mod streams;

pub use departure::Departure;
use departure::{alive_key, delete_matching, failed_key, open_key, open_member};

use link::*;
pub use link::{BoardAddress, RedisBoardError, RedisOptions, RedisTarget, redis_target};
use streams::*;

/// What crossed the wire, for benchmarks and logs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireStats {
    /// Bytes of entries this agent wrote.
    pub bytes_written: u64,
    /// Bytes of entries this agent read.
    pub bytes_read: u64,
    /// Entries read that failed validation and were dropped.
    pub rejected: u64,
}

/// Reports a rejected entry or a given-up peer (the library does not print).
pub(crate) type WarnFn = Box<dyn Fn(&str) + Send>;

/// One agent's side of a trial's board on a Redis server.
pub struct RedisBoard {
    link: Link,
    opts: RedisOptions,
    addr: BoardAddress,
    trial_prefix: String,
    /// Frame length of image states (they travel as u8 frames), if any.
    frame: Option<usize>,
    /// Expected state width and action count of received batches, once known.
    shape: Option<(usize, usize)>,
    lost: BTreeSet<u8>,
    last_seen: Vec<Option<Instant>>,
    started: Instant,
    /// This round's writes, rewritten after a reconnect: (key, round, bytes).
    pending: Vec<(String, u64, Vec<u8>)>,
    /// Writes not sent yet (they go with the next read, in one round trip).
    queued: Vec<(String, u64, Vec<u8>)>,
    /// Keys this board has given a time to live.
    ttl_set: std::collections::HashSet<String>,
    delivered: BTreeSet<u8>,
    own_request: Option<Request>,
    stats: WireStats,
    warn: WarnFn,
    heartbeat: Option<Heartbeat>,
    departure: Departure,
}

impl std::fmt::Debug for RedisBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RedisBoard")
            .field("server", &self.link.target.display)
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

/// Checks a name that becomes part of a key.
fn key_part(what: &str, s: &str) -> Result<(), RedisBoardError> {
    let ok = !s.is_empty()
        && s.len() <= 128
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(RedisBoardError::Misuse(format!(
            "{what} `{s}` cannot be part of a Redis key: use 1 to 128 letters, digits, `.`, `_` or `-`"
        )))
    }
}

/// The key prefix of a run: `maces:{experiment}:{run-id}:`.
pub(crate) fn run_prefix(experiment: &str, run_id: &str) -> String {
    format!("maces:{experiment}:{run_id}:")
}

impl RedisBoard {
    /// Connects agent `addr.agent` to the board of its trial: checks (or sets) the run's
    /// metadata `meta` (field, value pairs that must agree between agents), claims the
    /// agent's heartbeat slot and starts the heartbeat.
    pub fn connect(
        target: RedisTarget,
        addr: BoardAddress,
        meta: &[(String, String)],
        opts: RedisOptions,
    ) -> Result<Self, RedisBoardError> {
        key_part("run id", &addr.run_id)?;
        key_part("experiment name", &addr.experiment)?;
        key_part("variant name", &addr.variant)?;
        if usize::from(addr.agent) >= addr.agents || addr.agents > 255 {
            return Err(RedisBoardError::Misuse(format!(
                "agent {} of a trial of {} agents",
                addr.agent, addr.agents
            )));
        }
        let prefix = run_prefix(&addr.experiment, &addr.run_id);
        let trial_prefix = format!("{prefix}{}:t{}:", addr.variant, addr.trial);
        let mut link = Link::new(
            target.clone(),
            (opts.connect_timeout, opts.reconnect_for),
            prefix.clone(),
        );
        let member = open_member(&addr.variant, addr.trial, addr.agent);
        agree_on_meta(&mut link, &prefix, (meta, &member), &opts)?;
        let alive_key = alive_key(&trial_prefix, addr.agent);
        let token = claim_slot(&mut link, &alive_key, &addr, &opts)?;
        let mut departure = Departure::new(
            target.clone(),
            (prefix, trial_prefix.clone()),
            &addr,
            opts.key_ttl,
        );
        let heartbeat = Heartbeat::start(target, alive_key, token, opts.heartbeat_ttl);
        departure.heartbeat_stop = Some(heartbeat.stop.clone());
        link.reconnected = false;
        Ok(RedisBoard {
            link,
            last_seen: vec![None; addr.agents],
            addr,
            opts,
            trial_prefix,
            frame: None,
            shape: None,
            lost: BTreeSet::new(),
            started: Instant::now(),
            pending: Vec::new(),
            queued: Vec::new(),
            ttl_set: std::collections::HashSet::new(),
            delivered: BTreeSet::new(),
            own_request: None,
            stats: WireStats::default(),
            warn: Box::new(|_| {}),
            heartbeat: Some(heartbeat),
            departure,
        })
    }

    /// Where rejected entries and given-up peers are reported.
    pub fn on_warning(mut self, warn: WarnFn) -> Self {
        self.warn = warn;
        self
    }

    /// What crossed the wire so far.
    pub fn stats(&self) -> WireStats {
        self.stats
    }

    /// How this agent leaves the board, for a signal handler (its own connection).
    pub fn departure(&self) -> Departure {
        self.departure.clone()
    }

    /// Leaves the board now, telling the peers why this agent stopped (they give it up at
    /// once instead of after a timeout). Best effort: the server may be gone.
    pub fn leave_failed(&mut self, why: &str) {
        self.heartbeat.take();
        if let Some(c) = self.link.con.as_mut() {
            let _ = self.departure.leave(c, Some(why));
        } else {
            let _ = self.departure.leave_now(Some(why));
        }
    }

    fn req_key(&self, agent: u8) -> String {
        format!("{}req:{agent}", self.trial_prefix)
    }

    fn ans_key(&self, from: u8, to: u8) -> String {
        format!("{}ans:{from}:{to}", self.trial_prefix)
    }

    /// Appends `bytes` as round `round`'s entry of `key` now; an entry already there (a
    /// retry after a reconnect) counts as written.
    fn write(&mut self, key: &str, round: u64, bytes: &[u8]) -> Result<(), RedisBoardError> {
        let id = entry_id(round);
        let ttl_s = self.opts.key_ttl.as_secs().max(1);
        let mut p = redis::pipe();
        xadd(&mut p, key, round, bytes);
        p.cmd("EXPIRE").arg(key).arg(ttl_s).ignore();
        let added: Result<(), RedisBoardError> = self.link.run("write an entry", |c| p.query(c));
        match added {
            Ok(()) => {}
            Err(e) if is_duplicate(&e) => {
                let there: Value = self.link.run("read an entry back", |c| {
                    redis::cmd("XRANGE").arg(key).arg(&id).arg(&id).query(c)
                })?;
                match stream_entries(&there).first() {
                    Some((_, d)) if d == bytes => {}
                    Some(_) => (self.warn)(&format!(
                        "{key} {id}: the entry there differs from what this agent wrote (kept)"
                    )),
                    None => {
                        return Err(RedisBoardError::Foreign {
                            key: key.to_string(),
                            round,
                        });
                    }
                }
            }
            Err(e) => return Err(e),
        }
        self.stats.bytes_written += bytes.len() as u64;
        self.ttl_set.insert(key.to_string());
        self.after_io()
    }

    /// After a reconnect: writes this round's entries again (refused where they survived).
    fn after_io(&mut self) -> Result<(), RedisBoardError> {
        if !self.link.reconnected {
            return Ok(());
        }
        self.link.reconnected = false;
        let mut all = std::mem::take(&mut self.pending);
        all.append(&mut self.queued);
        (self.warn)(&format!(
            "reconnected to {}; writing this round's {} entries again",
            self.link.target.display,
            all.len()
        ));
        for (key, round, bytes) in &all {
            self.write(key, *round, bytes)?;
        }
        self.pending = all;
        Ok(())
    }

    /// Queues round `round`'s entry of `key`; it goes out with the next read or flush.
    fn write_logged(&mut self, key: String, round: u64, bytes: Vec<u8>) {
        self.queued.push((key, round, bytes));
    }

    /// The queued writes as pipeline commands (a TTL for keys that have none yet).
    fn queued_commands(&self, p: &mut redis::Pipeline) {
        let ttl_s = self.opts.key_ttl.as_secs().max(1);
        for (key, round, bytes) in &self.queued {
            xadd(p, key, *round, bytes);
            if !self.ttl_set.contains(key) {
                p.cmd("EXPIRE").arg(key).arg(ttl_s).ignore();
            }
        }
    }

    /// The queued writes went through: count them, remember them for a rewrite.
    fn queued_done(&mut self) {
        for (key, round, bytes) in std::mem::take(&mut self.queued) {
            self.stats.bytes_written += bytes.len() as u64;
            self.ttl_set.insert(key.clone());
            self.pending.push((key, round, bytes));
        }
    }

    /// Writes what is queued, one by one (after a pipeline met an entry already there).
    fn write_queued_singly(&mut self) -> Result<(), RedisBoardError> {
        for (key, round, bytes) in std::mem::take(&mut self.queued) {
            self.write(&key, round, &bytes)?;
            self.pending.push((key, round, bytes));
        }
        Ok(())
    }

    /// Writes what is queued in one round trip.
    fn flush(&mut self) -> Result<(), RedisBoardError> {
        if self.queued.is_empty() {
            return Ok(());
        }
        let mut p = redis::pipe();
        self.queued_commands(&mut p);
        match self.link.run("write entries", |c| p.query::<()>(c)) {
            Ok(()) => self.queued_done(),
            Err(e) if is_duplicate(&e) => self.write_queued_singly()?,
            Err(e) => return Err(e),
        }
        self.after_io()
    }

    /// Peers still waited for, other than this agent.
    fn live_peers(&self) -> Vec<u8> {
        (0..self.addr.agents as u8)
            .filter(|j| *j != self.addr.agent && !self.lost.contains(j))
            .collect()
    }

    /// Waits for round `round`'s entry of each `(peer, key)`; returns what came, by peer.
    /// A peer whose heartbeat is gone past the timeout is given up (added to `lost`).
    fn wait(
        &mut self,
        keys: Vec<(u8, String)>,
        round: u64,
    ) -> Result<BTreeMap<u8, Vec<u8>>, RedisBoardError> {
        let want = entry_id(round);
        let after = format!("{round}-18446744073709551615");
        let mut got = BTreeMap::new();
        let mut missing = keys;
        if missing.is_empty() {
            self.flush()?;
        }
        let mut last_check = Instant::now();
        while !missing.is_empty() {
            let mut read = redis::cmd("XREAD");
            read.arg("COUNT")
                .arg(1)
                .arg("BLOCK")
                .arg(100)
                .arg("STREAMS");
            for (_, k) in &missing {
                read.arg(k);
            }
            for _ in &missing {
                read.arg(&after);
            }
            // The queued writes travel in the same round trip as the first read.
            let mut p = redis::pipe();
            self.queued_commands(&mut p);
            p.add_command(read.clone());
            let reply: Value = match self
                .link
                .run("wait for peers", |c| p.query::<(Value,)>(c).map(|(v,)| v))
            {
                Ok(v) => {
                    self.queued_done();
                    v
                }
                Err(e) if is_duplicate(&e) => {
                    self.write_queued_singly()?;
                    self.link.run("wait for peers", |c| read.query(c))?
                }
                Err(e) => return Err(e),
            };
            self.after_io()?;
            let mut by_key = xread_entries(&reply);
            missing.retain(|(peer, key)| {
                let Some(entries) = by_key.remove(key) else {
                    return true;
                };
                match entries.into_iter().find(|(id, _)| *id == want) {
                    Some((_, d)) => {
                        got.insert(*peer, d);
                        false
                    }
                    None => true,
                }
            });
            if missing.is_empty() {
                break;
            }
            if reply == Value::Nil || last_check.elapsed() > Duration::from_millis(500) {
                last_check = Instant::now();
                self.check_liveness(&mut missing)?;
            }
        }
        Ok(got)
    }

    /// Gives up the `missing` peers whose heartbeat is gone past the timeouts.
    fn check_liveness(&mut self, missing: &mut Vec<(u8, String)>) -> Result<(), RedisBoardError> {
        let peers: Vec<u8> = missing.iter().map(|(p, _)| *p).collect();
        let replies: Vec<Value> = self.link.run("check heartbeats", |c| {
            let mut p = redis::pipe();
            for &j in &peers {
                p.cmd("EXISTS").arg(alive_key(&self.trial_prefix, j));
                p.cmd("GET").arg(failed_key(&self.trial_prefix, j));
            }
            p.query(c)
        })?;
        let now = Instant::now();
        let mut gave_up = Vec::new();
        for (peer, pair) in peers.iter().zip(replies.chunks(2)) {
            let (alive, failed) = match pair {
                [Value::Int(a), f] => (*a > 0, value_text(f)),
                _ => (false, None),
            };
            if let Some(why) = failed {
                gave_up.push((*peer, format!("it stopped: {why}")));
                continue;
            }
            let seen = &mut self.last_seen[usize::from(*peer)];
            if alive {
                *seen = Some(now);
                continue;
            }
            let (since, limit, what) = match *seen {
                Some(t) => (t, self.opts.peer_timeout, "its heartbeat stopped"),
                None => (self.started, self.opts.join_timeout, "it never joined"),
            };
            if now.duration_since(since) > limit {
                gave_up.push((*peer, format!("{what} {:.0} s ago", limit.as_secs_f64())));
            }
        }
        for (peer, why) in gave_up {
            self.lost.insert(peer);
            self.departure
                .lost
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .insert(peer);
            missing.retain(|(p, _)| *p != peer);
            (self.warn)(&format!(
                "agent {}: giving up on agent {peer} of trial {} ({why}); the trial goes on degraded",
                self.addr.agent, self.addr.trial,
            ));
        }
        Ok(())
    }

    fn reject(&mut self, what: String) {
        self.stats.rejected += 1;
        (self.warn)(&format!("agent {}: rejected {what}", self.addr.agent));
    }
}

/// Writes the run's metadata fields where absent and checks that the run's holds ours:
/// agents of one run agree on the config hash, wire version, agents, κ and ζ.
fn agree_on_meta(
    link: &mut Link,
    prefix: &str,
    (meta, member): (&[(String, String)], &str),
    opts: &RedisOptions,
) -> Result<(), RedisBoardError> {
    let meta_key = format!("{prefix}meta");
    let open = open_key(prefix);
    let fields: Vec<(String, String)> =
        std::iter::once(("wire_version".to_string(), wire::WIRE_VERSION.to_string()))
            .chain(meta.iter().cloned())
            .collect();
    let ttl_s = opts.key_ttl.as_secs().max(1);
    let theirs: Vec<Option<String>> = link.run("write the run's metadata", |c| {
        let mut p = redis::pipe();
        // Joined first: the run's last leaver keeps the metadata while this agent is in.
        p.cmd("SADD").arg(&open).arg(member).ignore();
        p.cmd("EXPIRE").arg(&open).arg(ttl_s).ignore();
        for (k, v) in &fields {
            p.cmd("HSETNX").arg(&meta_key).arg(k).arg(v).ignore();
        }
        p.cmd("EXPIRE").arg(&meta_key).arg(ttl_s).ignore();
        p.cmd("HMGET").arg(&meta_key);
        for (k, _) in &fields {
            p.arg(k);
        }
        let (got,): (Vec<Option<String>>,) = p.query(c)?;
        Ok(got)
    })?;
    for ((field, ours), theirs) in fields.iter().zip(theirs) {
        let theirs = theirs.unwrap_or_default();
        if &theirs != ours {
            return Err(RedisBoardError::Mismatch {
                key: meta_key,
                field: field.clone(),
                ours: ours.clone(),
                theirs,
            });
        }
    }
    Ok(())
}

/// Claims the agent's heartbeat key (set only if absent, expiring); returns the token that
/// the heartbeat keeps writing.
fn claim_slot(
    link: &mut Link,
    alive_key: &str,
    addr: &BoardAddress,
    opts: &RedisOptions,
) -> Result<String, RedisBoardError> {
    let token = format!(
        "pid {} started {}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    );
    let ttl_ms = opts.heartbeat_ttl.as_millis().max(1) as u64;
    let claimed: Value = link.run("claim the agent's slot", |c| {
        redis::cmd("SET")
            .arg(alive_key)
            .arg(&token)
            .arg("NX")
            .arg("PX")
            .arg(ttl_ms)
            .query(c)
    })?;
    if claimed == Value::Nil {
        return Err(RedisBoardError::SlotTaken {
            agent: addr.agent,
            trial: addr.trial,
            key: alive_key.to_string(),
            ttl_s: opts.heartbeat_ttl.as_secs_f64(),
        });
    }
    Ok(token)
}

impl Drop for RedisBoard {
    fn drop(&mut self) {
        self.heartbeat.take();
        if let Some(c) = self.link.con.as_mut() {
            let _ = self.departure.leave(c, None);
        }
    }
}

/// A reply's text, if it is one (nil is none).
fn value_text(v: &Value) -> Option<String> {
    match v {
        Value::BulkString(b) => Some(String::from_utf8_lossy(b).into_owned()),
        Value::SimpleString(s) => Some(s.clone()),
        _ => None,
    }
}

impl Board for RedisBoard {
    type Error = RedisBoardError;

    fn post(&mut self, req: Request) -> Result<(), RedisBoardError> {
        if req.agent != self.addr.agent {
            return Err(RedisBoardError::Misuse(format!(
                "agent {}'s board posting agent {}'s request",
                self.addr.agent, req.agent
            )));
        }
        // A new round: last round's rewrite log is obsolete.
        self.pending.clear();
        let bytes = wire::encode_request(&req);
        self.write_logged(self.req_key(req.agent), req.round, bytes);
        self.own_request = Some(req);
        Ok(())
    }

    fn requests(&mut self, round: u64, expected: usize) -> Result<Vec<Request>, RedisBoardError> {
        if expected != self.addr.agents {
            return Err(RedisBoardError::Misuse(format!(
                "waiting for {expected} requests in a trial of {} agents",
                self.addr.agents
            )));
        }
        let own = match self.own_request.clone() {
            Some(r) if r.round == round => r,
            _ => {
                return Err(RedisBoardError::Misuse(format!(
                    "reading round {round}'s requests before posting one"
                )));
            }
        };
        let keys = self
            .live_peers()
            .into_iter()
            .map(|j| (j, self.req_key(j)))
            .collect();
        let got = self.wait(keys, round)?;
        let mut out = vec![own];
        for (peer, bytes) in got {
            self.stats.bytes_read += bytes.len() as u64;
            match wire::decode_request(&bytes) {
                Ok(r) if r.agent == peer && r.round == round => out.push(r),
                Ok(r) => self.reject(format!(
                    "a request in agent {peer}'s stream claiming agent {} round {} (round {round} expected)",
                    r.agent, r.round
                )),
                Err(e) => self.reject(format!("agent {peer}'s request of round {round}: {e}")),
            }
        }
        out.sort_by_key(|r| r.agent);
        Ok(out)
    }

    fn deliver(&mut self, batch: SharedBatch) -> Result<(), RedisBoardError> {
        if batch.from != self.addr.agent || usize::from(batch.to) >= self.addr.agents {
            return Err(RedisBoardError::Misuse(format!(
                "agent {}'s board delivering a batch from {} to {}",
                self.addr.agent, batch.from, batch.to
            )));
        }
        let bytes = wire::encode_batch(&batch, self.frame);
        self.write_logged(self.ans_key(batch.from, batch.to), batch.round, bytes);
        self.delivered.insert(batch.to);
        Ok(())
    }

    fn answered(&mut self, round: u64, teacher: u8) -> Result<(), RedisBoardError> {
        if teacher != self.addr.agent {
            return Err(RedisBoardError::Misuse(format!(
                "agent {}'s board marking agent {teacher} as answered",
                self.addr.agent
            )));
        }
        // Every peer waits for an entry from every teacher: empty ones say "nothing".
        let delivered = std::mem::take(&mut self.delivered);
        for j in 0..self.addr.agents as u8 {
            if j != teacher && !delivered.contains(&j) {
                self.write_logged(self.ans_key(teacher, j), round, Vec::new());
            }
        }
        Ok(())
    }

    fn inbox(
        &mut self,
        round: u64,
        agent: u8,
        _teachers: usize,
    ) -> Result<Vec<SharedBatch>, RedisBoardError> {
        if agent != self.addr.agent {
            return Err(RedisBoardError::Misuse(format!(
                "agent {}'s board reading agent {agent}'s inbox",
                self.addr.agent
            )));
        }
        let keys = self
            .live_peers()
            .into_iter()
            .map(|j| (j, self.ans_key(j, agent)))
            .collect();
        let got = self.wait(keys, round)?;
        let mut out = Vec::new();
        for (peer, bytes) in got {
            if bytes.is_empty() {
                continue;
            }
            self.stats.bytes_read += bytes.len() as u64;
            let b = match wire::decode_batch(&bytes) {
                Ok(b) => b,
                Err(e) => {
                    self.reject(format!("agent {peer}'s batch of round {round}: {e}"));
                    continue;
                }
            };
            if let Some(why) = self.unfit(&b, peer, round) {
                self.reject(format!("agent {peer}'s batch of round {round}: {why}"));
                continue;
            }
            out.push(b);
        }
        Ok(out)
    }

    fn end_round(&mut self, round: u64) -> Result<(), RedisBoardError> {
        self.flush()?;
        if round % TRIM_EVERY != TRIM_EVERY - 1 {
            return Ok(());
        }
        // Everyone has read rounds before `round` (they posted `round`'s requests after
        // taking their inboxes): trim this agent's streams to the last two rounds, and
        // renew their time to live.
        let me = self.addr.agent;
        let ttl_s = self.opts.key_ttl.as_secs().max(1);
        let mut keys = vec![self.req_key(me)];
        keys.extend(
            (0..self.addr.agents as u8)
                .filter(|j| *j != me)
                .map(|j| self.ans_key(me, j)),
        );
        let min = format!("{round}-0");
        self.link.run("trim old rounds", |c| {
            let mut p = redis::pipe();
            for k in &keys {
                p.cmd("XTRIM").arg(k).arg("MINID").arg(&min).ignore();
                p.cmd("EXPIRE").arg(k).arg(ttl_s).ignore();
            }
            p.query::<()>(c)
        })?;
        self.after_io()
    }

    fn lost(&self) -> Vec<u8> {
        self.lost.iter().copied().collect()
    }

    fn expect_rows(&mut self, dim: usize, frame: Option<usize>, actions: usize) {
        self.shape = Some((dim, actions));
        self.frame = frame;
    }
}

impl RedisBoard {
    /// Why a decoded batch does not fit this trial, if it does not.
    fn unfit(&self, b: &SharedBatch, peer: u8, round: u64) -> Option<String> {
        if b.from != peer || b.to != self.addr.agent || b.round != round {
            return Some(format!(
                "it claims to be from {} to {} in round {}",
                b.from, b.to, b.round
            ));
        }
        if let Some((dim, actions)) = self.shape {
            if b.dim != dim {
                return Some(format!("states of width {}, this trial's are {dim}", b.dim));
            }
            if let Some(a) = b.a.iter().find(|&&a| usize::from(a) >= actions) {
                return Some(format!("action {a} of {actions}"));
            }
        }
        if b.origin.iter().any(|&o| usize::from(o) >= self.addr.agents) {
            return Some("an origin outside the trial".into());
        }
        None
    }
}

/// Checks that the server answers (and takes our credentials) within `timeout`.
pub fn reach(target: &RedisTarget, timeout: Duration) -> Result<(), RedisBoardError> {
    let mut link = Link::new(target.clone(), (timeout, timeout), String::new());
    match link.run("answer PING", |c| redis::cmd("PING").query::<String>(c)) {
        // An ACL user without PING still reached the server.
        Ok(_) | Err(RedisBoardError::NoPermission { .. }) => Ok(()),
        Err(e) => Err(e),
    }
}

/// Deletes every key of run `run_id` of `experiment` (after the run, when no agent reads
/// them any more); returns how many were deleted.
pub fn clear_run(
    target: &RedisTarget,
    experiment: &str,
    run_id: &str,
) -> Result<usize, RedisBoardError> {
    key_part("run id", run_id)?;
    key_part("experiment name", experiment)?;
    let pattern = format!("{}*", run_prefix(experiment, run_id));
    let mut link = Link::new(
        target.clone(),
        (Duration::from_secs(5), Duration::from_secs(10)),
        pattern.clone(),
    );
    link.run("delete the run's keys", |c| delete_matching(c, &pattern))
}
