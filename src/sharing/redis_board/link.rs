//! Options, addresses and errors of the Redis board, and its one connection that reconnects
//! with backoff.

use redis::{Client, Connection, ErrorKind, RedisError};
use std::net::IpAddr;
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
    /// How long to keep reconnecting to an unreachable server before failing, once it was
    /// reached (a server restart).
    pub reconnect_for: Duration,
    /// How long to try the first connection before failing (a wrong address, a closed port).
    pub connect_timeout: Duration,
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
            connect_timeout: Duration::from_secs(5),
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
    /// The server needs a password and the URL gives none.
    #[error(
        "{server} needs a password and none was given: put it in the URL \
         (redis://[user]:PASSWORD@host:port/) or in MACES_REDIS_URL"
    )]
    NeedsPassword {
        /// The server.
        server: String,
    },
    /// The ACL user may not run a command or touch a key.
    #[error(
        "{server}: the Redis user is not allowed to {what}: {said} (check its ACL: it needs the key prefix {prefix}* and the commands the README lists)"
    )]
    NoPermission {
        /// The server.
        server: String,
        /// What was refused.
        what: String,
        /// The server's reason (which command or key).
        said: String,
        /// The keys the run uses.
        prefix: String,
    },
    /// The server stayed unreachable.
    #[error(
        "cannot reach {server} (tried for {secs} s; --connect-timeout sets how long): {}",
        describe(cause)
    )]
    Unreachable {
        /// The server.
        server: String,
        /// How long it was tried.
        secs: f64,
        /// Last failure (in the message, not as a source: its own source repeats its text).
        cause: RedisError,
    },
    /// Another failure reported by the server.
    #[error("{server}: {what}: {}", describe(cause))]
    Server {
        /// The server.
        server: String,
        /// What was being done.
        what: String,
        /// The server's error (described in one line: a pipeline's repeats are counted).
        cause: RedisError,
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
    pub(crate) client: Client,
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

/// The server's error codes in `e`: one for a command, one per failed command of a
/// pipeline.
fn server_codes(e: &RedisError) -> Vec<String> {
    let mut codes: Vec<String> = e
        .clone()
        .into_server_errors()
        .map(|items| items.iter().map(|(_, s)| s.code().to_string()).collect())
        .unwrap_or_default();
    codes.extend(e.code().map(String::from));
    codes
}

/// The server's words for a NOPERM refusal (the first one of a pipeline).
fn noperm_detail(e: &RedisError) -> String {
    let first = e.clone().into_server_errors().and_then(|items| {
        items
            .iter()
            .find(|(_, s)| s.code() == "NOPERM")
            .map(|(_, s)| s.details().unwrap_or("").to_string())
    });
    first
        .or_else(|| e.detail().map(String::from))
        .unwrap_or_else(|| e.to_string())
}

/// `e` in one line: a pipeline's failures as the first one's code and detail and how many
/// commands failed.
pub(crate) fn describe(e: &RedisError) -> String {
    match e.clone().into_server_errors() {
        Some(items) if items.len() > 1 => {
            let (_, first) = &items[0];
            format!(
                "{} {} ({} commands failed)",
                first.code(),
                first.details().unwrap_or(""),
                items.len()
            )
        }
        _ => e.to_string(),
    }
}

/// A write refused because its stream already holds that id (or a later one).
pub(crate) fn is_duplicate(e: &RedisBoardError) -> bool {
    matches!(e, RedisBoardError::Server { cause, .. }
        if cause.to_string().contains("equal or smaller"))
}

/// A TLS failure (retrying cannot fix it), as rustls words it inside an I/O error.
pub(crate) fn is_tls_failure(e: &RedisError) -> bool {
    let m = e.to_string();
    m.contains("certificate") || m.contains("InvalidCertificate") || m.contains("handshake")
}

pub(crate) fn retryable(e: &RedisError) -> bool {
    !is_tls_failure(e)
        && (e.is_io_error()
            || e.is_connection_dropped()
            || e.is_connection_refusal()
            || e.is_timeout()
            || matches!(e.code(), Some("LOADING" | "TRYAGAIN" | "MASTERDOWN")))
}

/// One connection that reconnects with backoff.
pub(crate) struct Link {
    pub(crate) target: RedisTarget,
    pub(crate) con: Option<Connection>,
    pub(crate) reconnect_for: Duration,
    /// How long the first connection is tried.
    pub(crate) connect_timeout: Duration,
    pub(crate) prefix: String,
    /// Set when a connection was re-made (the board then rewrites its round).
    pub(crate) reconnected: bool,
    pub(crate) ever_connected: bool,
}

impl Link {
    pub(crate) fn new(
        target: RedisTarget,
        (connect_timeout, reconnect_for): (Duration, Duration),
        prefix: String,
    ) -> Self {
        Link {
            target,
            con: None,
            reconnect_for,
            connect_timeout,
            prefix,
            reconnected: false,
            ever_connected: false,
        }
    }

    pub(crate) fn classify(&self, e: RedisError, what: &str) -> RedisBoardError {
        let server = self.target.display.clone();
        let codes = server_codes(&e);
        let has = |c: &str| codes.iter().any(|x| x == c);
        if has("NOAUTH") {
            return RedisBoardError::NeedsPassword { server };
        }
        if e.kind() == ErrorKind::AuthenticationFailed || has("WRONGPASS") {
            return RedisBoardError::Auth { server };
        }
        if is_tls_failure(&e) {
            return RedisBoardError::Tls {
                server,
                message: e.to_string(),
            };
        }
        if has("NOPERM") {
            return RedisBoardError::NoPermission {
                server,
                what: what.to_string(),
                said: noperm_detail(&e),
                prefix: self.prefix.clone(),
            };
        }
        RedisBoardError::Server {
            server,
            what: what.to_string(),
            cause: e,
        }
    }

    /// Runs `f` on a live connection, reconnecting with backoff on transport failures.
    pub(crate) fn run<T>(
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
            // A server never reached is given up soon; one that went away is waited for.
            let window = if self.ever_connected {
                self.reconnect_for
            } else {
                self.connect_timeout
            };
            if start.elapsed() > window {
                return Err(RedisBoardError::Unreachable {
                    server: self.target.display.clone(),
                    secs: window.as_secs_f64(),
                    cause: err,
                });
            }
            std::thread::sleep(backoff);
            backoff = (backoff * 2).min(Duration::from_secs(1));
        }
    }
}
