//! The board's stream entries (explicit round ids, reads and parsing) and the heartbeat
//! thread.

use super::link::RedisTarget;
use redis::{Connection, RedisError, Value};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Streams are trimmed (and their time to live renewed) once every this many rounds.
pub(super) const TRIM_EVERY: u64 = 32;

/// The stream id of round `round`'s entry.
pub(super) fn entry_id(round: u64) -> String {
    format!("{}-0", round + 1)
}

/// Appends round `round`'s entry of `key` to a pipeline (its reply ignored).
pub(super) fn xadd(p: &mut redis::Pipeline, key: &str, round: u64, bytes: &[u8]) {
    p.cmd("XADD")
        .arg(key)
        .arg(entry_id(round))
        .arg("d")
        .arg(bytes)
        .ignore();
}

/// `(id, data)` of the entries of one stream in an XRANGE or XREAD reply.
pub(super) fn stream_entries(v: &Value) -> Vec<(String, Vec<u8>)> {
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
pub(super) fn xread_entries(v: &Value) -> BTreeMap<String, Vec<(String, Vec<u8>)>> {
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
pub(super) struct Heartbeat {
    pub(super) stop: Arc<AtomicBool>,
    pub(super) handle: Option<JoinHandle<()>>,
}

impl Heartbeat {
    pub(super) fn start(target: RedisTarget, key: String, token: String, ttl: Duration) -> Self {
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
