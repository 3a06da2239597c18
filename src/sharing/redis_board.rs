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
use redis::{Client, Connection, ErrorKind, RedisError, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::net::IpAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long to wait for what, and what to allow.
#[derive(Debug, Clone)]
pub struct RedisOptions {
    /// Allow a server that is neither on this machine nor protected by TLS or a password.
    pub insecure: bool,
    /// A peer whose heartbeat has been gone this long is given up (the trial goes on,
    /// degraded).
    pub peer_timeout: Duration,
    /// A peer that never showed up is given up after this long.
    pub join_timeout: Duration,
    /// Lifetime of the heartbeat key (refreshed three times per lifetime).
    pub heartbeat_ttl: Duration,
    /// How long to keep reconnecting to an unreachable server before failing.
    pub reconnect_for: Duration,
    /// Every key expires this long after its last write (old runs clean themselves up).
    pub key_ttl: Duration,
}

impl Default for RedisOptions {
    fn default() -> Self {
        RedisOptions {
            insecure: false,
            peer_timeout: Duration::from_secs(30),
            join_timeout: Duration::from_secs(120),
            heartbeat_ttl: Duration::from_secs(3),
            reconnect_for: Duration::from_secs(60),
            key_ttl: Duration::from_secs(24 * 3600),
        }
    }
}

/// Which agent of which trial of which run a board serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BoardAddress {
    /// Experiment name.
    pub experiment: String,
    /// Run id shared by every agent of the run (letters, digits, `.`, `_`, `-`).
    pub run_id: String,
    /// Variant name.
    pub variant: String,
    /// Trial index.
    pub trial: usize,
    /// This agent.
    pub agent: u8,
    /// Agents in the trial.
    pub agents: usize,
}

/// What can go wrong on a Redis board.
#[derive(Debug, thiserror::Error)]
pub enum RedisBoardError {
    /// The URL is not a Redis URL (its text is not repeated: it may hold a password).
    #[error("invalid board URL: {0}")]
    Url(String),
    /// A plain connection to another machine without any protection.
    #[error(
        "refusing to connect to {server} without TLS or a password: use rediss:// or a password \
         (redis://user:PASSWORD@host:port/, or MACES_REDIS_URL), or pass --insecure"
    )]
    Insecure {
        /// The server, without credentials.
        server: String,
    },
    /// The TLS handshake failed (an unknown certificate authority, a wrong host name).
    #[error(
        "TLS with {server} failed: {message}; if the server's certificate is signed by your own \
         authority, point SSL_CERT_FILE at that authority's certificate"
    )]
    Tls {
        /// The server.
        server: String,
        /// What the TLS library said.
        message: String,
    },
    /// Wrong user or password.
    #[error("cannot log in to {server}: wrong user or password")]
    Auth {
        /// The server, without credentials.
        server: String,
    },
    /// The ACL user may not run a command or touch a key.
    #[error(
        "{server}: the Redis user is not allowed to {what} (check its ACL: it needs the key prefix {prefix}*)"
    )]
    NoPermission {
        /// The server.
        server: String,
        /// What was refused.
        what: String,
        /// The keys the run uses.
        prefix: String,
    },
    /// The server stayed unreachable.
    #[error("cannot reach {server} (tried for {secs} s)")]
    Unreachable {
        /// The server.
        server: String,
        /// How long it was tried.
        secs: u64,
        /// Last failure.
        #[source]
        source: RedisError,
    },
    /// Another failure reported by the server.
    #[error("{server}: {what}")]
    Server {
        /// The server.
        server: String,
        /// What was being done.
        what: String,
        /// The server's error.
        #[source]
        source: RedisError,
    },
    /// The run on the board was started with another config.
    #[error(
        "the run at {key} was started with {field} = {theirs}, this agent has {ours}: every agent \
         of a run must use the same config, seed and maces version (or use another --run-id)"
    )]
    Mismatch {
        /// The metadata hash.
        key: String,
        /// The field that differs.
        field: String,
        /// This agent's value.
        ours: String,
        /// The board's value.
        theirs: String,
    },
    /// Another live process holds this agent's slot.
    #[error(
        "agent {agent} of trial {trial} is already running somewhere (its heartbeat {key} is live); \
         if that process died, wait {ttl_s:.0} s for the key to expire"
    )]
    SlotTaken {
        /// Agent.
        agent: u8,
        /// Trial.
        trial: usize,
        /// The heartbeat key.
        key: String,
        /// Its lifetime in seconds.
        ttl_s: f64,
    },
    /// A stream holds an entry this agent did not write where it must write next.
    #[error("{key} already holds entries past round {round}: another run uses this --run-id")]
    Foreign {
        /// The stream.
        key: String,
        /// The round being written.
        round: u64,
    },
    /// The board was called out of its protocol (a bug in the caller).
    #[error("board misuse: {0}")]
    Misuse(String),
}

/// A Redis URL checked for safety, printable without its password.
#[derive(Debug, Clone)]
pub struct RedisTarget {
    client: Client,
    /// `redis://[user@]host:port/db`, password left out.
    pub display: String,
}

/// Parses and checks `url`: a `redis://` or `rediss://` URL; a server on another machine
/// needs TLS or a password unless `insecure`.
pub fn redis_target(url: &str, insecure: bool) -> Result<RedisTarget, RedisBoardError> {
    if !(url.starts_with("redis://") || url.starts_with("rediss://")) {
        return Err(RedisBoardError::Url(
            "it must start with redis:// or rediss:// (TLS)".into(),
        ));
    }
    let client = Client::open(url).map_err(|e| {
        RedisBoardError::Url(format!(
            "{} (expected redis://[user:password@]host:port/[db])",
            e.kind_name()
        ))
    })?;
    let info = client.get_connection_info();
    let settings = info.redis_settings();
    let (host, port, tls) = match info.addr() {
        redis::ConnectionAddr::Tcp(h, p) => (h.clone(), *p, false),
        redis::ConnectionAddr::TcpTls { host, port, .. } => (host.clone(), *port, true),
        redis::ConnectionAddr::Unix(p) => (p.display().to_string(), 0, false),
        other => (format!("{other:?}"), 0, false),
    };
    let user = settings
        .username()
        .map(|u| format!("{u}@"))
        .unwrap_or_default();
    let scheme = if tls { "rediss" } else { "redis" };
    let display = if port == 0 {
        format!("{scheme}+unix://{user}{host}")
    } else {
        format!("{scheme}://{user}{host}:{port}/{}", settings.db())
    };
    let loopback = port == 0
        || host == "localhost"
        || host
            .trim_matches(['[', ']'])
            .parse::<IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    if !loopback && !tls && settings.password().is_none() && !insecure {
        return Err(RedisBoardError::Insecure { server: display });
    }
    Ok(RedisTarget { client, display })
}

trait KindName {
    fn kind_name(&self) -> String;
}

impl KindName for RedisError {
    /// The error's kind only: a parse error's text may quote the URL and its password.
    fn kind_name(&self) -> String {
        match self.kind() {
            ErrorKind::InvalidClientConfig => "not a valid Redis URL".into(),
            k => format!("{k:?}"),
        }
    }
}

/// A write refused because its stream already holds that id (or a later one).
fn is_duplicate(e: &RedisBoardError) -> bool {
    matches!(e, RedisBoardError::Server { source, .. }
        if source.to_string().contains("equal or smaller"))
}

/// A TLS failure (retrying cannot fix it), as rustls words it inside an I/O error.
fn is_tls_failure(e: &RedisError) -> bool {
    let m = e.to_string();
    m.contains("certificate") || m.contains("InvalidCertificate") || m.contains("handshake")
}

fn retryable(e: &RedisError) -> bool {
    !is_tls_failure(e)
        && (e.is_io_error()
            || e.is_connection_dropped()
            || e.is_connection_refusal()
            || e.is_timeout()
            || matches!(e.code(), Some("LOADING" | "TRYAGAIN" | "MASTERDOWN")))
}

/// One connection that reconnects with backoff.
struct Link {
    target: RedisTarget,
    con: Option<Connection>,
    reconnect_for: Duration,
    prefix: String,
    /// Set when a connection was re-made (the board then rewrites its round).
    reconnected: bool,
    ever_connected: bool,
}

impl Link {
    fn new(target: RedisTarget, reconnect_for: Duration, prefix: String) -> Self {
        Link {
            target,
            con: None,
            reconnect_for,
            prefix,
            reconnected: false,
            ever_connected: false,
        }
    }

    fn classify(&self, e: RedisError, what: &str) -> RedisBoardError {
        let server = self.target.display.clone();
        if e.kind() == ErrorKind::AuthenticationFailed
            || matches!(e.code(), Some("WRONGPASS" | "NOAUTH"))
        {
            return RedisBoardError::Auth { server };
        }
        if is_tls_failure(&e) {
            return RedisBoardError::Tls {
                server,
                message: e.to_string(),
            };
        }
        if e.code() == Some("NOPERM") {
            return RedisBoardError::NoPermission {
                server,
                what: what.to_string(),
                prefix: self.prefix.clone(),
            };
        }
        RedisBoardError::Server {
            server,
            what: what.to_string(),
            source: e,
        }
    }

    /// Runs `f` on a live connection, reconnecting with backoff on transport failures.
    fn run<T>(
        &mut self,
        what: &str,
        mut f: impl FnMut(&mut Connection) -> Result<T, RedisError>,
    ) -> Result<T, RedisBoardError> {
        let start = Instant::now();
        let mut backoff = Duration::from_millis(20);
        loop {
            let err = match self.con.as_mut() {
                Some(con) => match f(con) {
                    Ok(v) => return Ok(v),
                    Err(e) => e,
                },
                None => match self
                    .target
                    .client
                    .get_connection_with_timeout(Duration::from_secs(5))
                {
                    Ok(con) => {
                        con.set_read_timeout(Some(Duration::from_secs(10)))
                            .map_err(|e| self.classify(e, "set a read timeout"))?;
                        self.reconnected |= self.ever_connected;
                        self.ever_connected = true;
                        self.con = Some(con);
                        continue;
                    }
                    Err(e) => e,
                },
            };
            if !retryable(&err) {
                return Err(self.classify(err, what));
            }
            self.con = None;
            if start.elapsed() > self.reconnect_for {
                return Err(RedisBoardError::Unreachable {
                    server: self.target.display.clone(),
                    secs: self.reconnect_for.as_secs(),
                    source: err,
                });
            }
            std::thread::sleep(backoff);
            backoff = (backoff * 2).min(Duration::from_secs(1));
        }
    }
}

/// Streams are trimmed (and their time to live renewed) once every this many rounds.
const TRIM_EVERY: u64 = 32;

/// The stream id of round `round`'s entry.
fn entry_id(round: u64) -> String {
    format!("{}-0", round + 1)
}

/// Appends round `round`'s entry of `key` to a pipeline (its reply ignored).
fn xadd(p: &mut redis::Pipeline, key: &str, round: u64, bytes: &[u8]) {
    p.cmd("XADD")
        .arg(key)
        .arg(entry_id(round))
        .arg("d")
        .arg(bytes)
        .ignore();
}

/// `(id, data)` of the entries of one stream in an XRANGE or XREAD reply.
fn stream_entries(v: &Value) -> Vec<(String, Vec<u8>)> {
    let Value::Array(entries) = v else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries {
        let Value::Array(parts) = e else { continue };
        let (Some(Value::BulkString(id)), Some(fields)) = (parts.first(), parts.get(1)) else {
            continue;
        };
        let pairs: Vec<(&Value, &Value)> = match fields {
            Value::Array(f) => f.chunks_exact(2).map(|c| (&c[0], &c[1])).collect(),
            Value::Map(m) => m.iter().map(|(k, v)| (k, v)).collect(),
            _ => continue,
        };
        for (k, val) in pairs {
            if let (Value::BulkString(k), Value::BulkString(d)) = (k, val)
                && k == b"d"
            {
                out.push((String::from_utf8_lossy(id).into_owned(), d.clone()));
            }
        }
    }
    out
}

/// `key → entries` of an XREAD reply.
fn xread_entries(v: &Value) -> BTreeMap<String, Vec<(String, Vec<u8>)>> {
    let mut out = BTreeMap::new();
    let pairs: Vec<(&Value, &Value)> = match v {
        Value::Array(a) => a
            .iter()
            .filter_map(|x| match x {
                Value::Array(kv) if kv.len() == 2 => Some((&kv[0], &kv[1])),
                _ => None,
            })
            .collect(),
        Value::Map(m) => m.iter().map(|(k, v)| (k, v)).collect(),
        _ => Vec::new(),
    };
    for (k, entries) in pairs {
        if let Value::BulkString(k) = k {
            out.insert(
                String::from_utf8_lossy(k).into_owned(),
                stream_entries(entries),
            );
        }
    }
    out
}

/// The thread that keeps an agent's heartbeat key alive until dropped.
struct Heartbeat {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Heartbeat {
    fn start(target: RedisTarget, key: String, token: String, ttl: Duration) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut con: Option<Connection> = None;
            let ttl_ms = ttl.as_millis().max(1) as u64;
            while !flag.load(Ordering::Relaxed) {
                if con.is_none() {
                    con = target
                        .client
                        .get_connection_with_timeout(Duration::from_secs(2))
                        .ok();
                }
                if let Some(c) = con.as_mut() {
                    let set: Result<(), RedisError> = redis::cmd("SET")
                        .arg(&key)
                        .arg(&token)
                        .arg("PX")
                        .arg(ttl_ms)
                        .query(c);
                    if set.is_err() {
                        con = None;
                    }
                }
                // A third of the lifetime, in steps that notice the stop flag.
                let until = Instant::now() + ttl / 3;
                while Instant::now() < until && !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        });
        Heartbeat {
            stop,
            handle: Some(handle),
        }
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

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
pub type WarnFn = Box<dyn Fn(&str) + Send>;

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
    alive_key: String,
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
pub fn run_prefix(experiment: &str, run_id: &str) -> String {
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
        let mut link = Link::new(target.clone(), opts.reconnect_for, prefix.clone());
        let meta_key = format!("{prefix}meta");
        let fields: Vec<(String, String)> =
            std::iter::once(("wire_version".to_string(), wire::WIRE_VERSION.to_string()))
                .chain(meta.iter().cloned())
                .collect();
        let ttl_s = opts.key_ttl.as_secs().max(1);
        let theirs: Vec<Option<String>> = link.run("write the run's metadata", |c| {
            let mut p = redis::pipe();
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
        let alive_key = format!("{trial_prefix}alive:{}", addr.agent);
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
                .arg(&alive_key)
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
                key: alive_key,
                ttl_s: opts.heartbeat_ttl.as_secs_f64(),
            });
        }
        let heartbeat = Heartbeat::start(target, alive_key.clone(), token, opts.heartbeat_ttl);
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
            alive_key,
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
        let keys: Vec<String> = missing
            .iter()
            .map(|(p, _)| format!("{}alive:{p}", self.trial_prefix))
            .collect();
        let alive: Vec<bool> = self.link.run("check heartbeats", |c| {
            let mut p = redis::pipe();
            for k in &keys {
                p.cmd("EXISTS").arg(k);
            }
            p.query(c)
        })?;
        let now = Instant::now();
        let mut gave_up = Vec::new();
        for ((peer, _), alive) in missing.iter().zip(alive) {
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
                gave_up.push((*peer, what, limit));
            }
        }
        for (peer, what, limit) in gave_up {
            self.lost.insert(peer);
            missing.retain(|(p, _)| *p != peer);
            (self.warn)(&format!(
                "agent {}: giving up on agent {peer} of trial {} ({what} {:.0} s ago); the trial goes on degraded",
                self.addr.agent,
                self.addr.trial,
                limit.as_secs_f64()
            ));
        }
        Ok(())
    }

    fn reject(&mut self, what: String) {
        self.stats.rejected += 1;
        (self.warn)(&format!("agent {}: rejected {what}", self.addr.agent));
    }
}

impl Drop for RedisBoard {
    fn drop(&mut self) {
        self.heartbeat.take();
        let key = self.alive_key.clone();
        if let Some(c) = self.link.con.as_mut() {
            let _: Result<(), RedisError> = redis::cmd("DEL").arg(&key).query(c);
        }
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
    let mut link = Link::new(target.clone(), Duration::from_secs(10), pattern.clone());
    let mut cursor = 0u64;
    let mut deleted = 0;
    loop {
        let (next, keys): (u64, Vec<String>) = link.run("list the run's keys", |c| {
            redis::cmd("SCAN")
                .arg(cursor)
                .arg("MATCH")
                .arg(&pattern)
                .arg("COUNT")
                .arg(1000)
                .query(c)
        })?;
        if !keys.is_empty() {
            deleted += link.run("delete the run's keys", |c| {
                redis::cmd("DEL").arg(&keys).query::<usize>(c)
            })?;
        }
        if next == 0 {
            return Ok(deleted);
        }
        cursor = next;
    }
}
