//! `maces worker` (take trials from a Redis work queue and run them), `maces queue status`,
//! and the queue's connection for `maces run --queue`.

use super::board::{URL_VAR, board_url};
use anyhow::{Context, Result, bail};
use maces::queue::{QueueStatus, RedisQueue, Worker, WorkerOptions, queue_status};
use maces::sharing::redis_board::{RedisOptions, reach, redis_target};
use std::sync::Arc;
use std::time::Duration;

/// Connection options of the queue's commands.
#[derive(clap::Args, Clone, Debug)]
pub struct QueueFlags {
    /// Allow a Redis server on another machine with neither TLS nor a password.
    #[arg(long)]
    pub insecure: bool,
    /// Seconds to try reaching the server at first before giving up (a server that goes
    /// away later is waited for 60 s).
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub connect_timeout: f64,
}

/// `s` seconds of the flag `--{what}`, checked: a number > 0 (below 10⁷).
fn seconds(what: &str, s: f64) -> Result<Duration> {
    super::board::seconds(what, s, 1e7)
}

impl QueueFlags {
    fn options(&self) -> Result<RedisOptions> {
        Ok(RedisOptions {
            insecure: self.insecure,
            connect_timeout: seconds("connect-timeout", self.connect_timeout)?,
            ..RedisOptions::default()
        })
    }
}

/// Arguments of `maces worker`.
#[derive(clap::Args)]
pub struct WorkerArgs {
    /// Redis URL, redis://[user:password@]host:port/ (rediss:// for TLS); default:
    /// MACES_REDIS_URL (keeps a password off the command line).
    pub url: Option<String>,
    /// Trials run at once, one per thread (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Seconds after which a trial whose worker stopped heart-beating (killed, machine
    /// gone) is taken by another worker. Every worker should use the same value.
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    pub visibility_timeout: f64,
    /// Stop after this many seconds without work (default: wait for work until stopped).
    #[arg(long, value_name = "SECONDS")]
    pub max_idle: Option<f64>,
    /// This worker's name in `maces queue status` (default: host name and process id).
    #[arg(long)]
    pub name: Option<String>,
    #[command(flatten)]
    pub flags: QueueFlags,
}

/// `maces queue …`.
#[derive(clap::Subcommand)]
pub enum QueueCommand {
    /// Show every experiment on the queue: trials done, running (by which worker),
    /// queued and given up (with their errors), and the workers the server has seen.
    Status {
        /// Redis URL (default: MACES_REDIS_URL).
        url: Option<String>,
        #[command(flatten)]
        flags: QueueFlags,
    },
}

/// This machine's name, for worker names.
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::env::var("HOSTNAME"))
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "worker".into())
}

/// `maces worker`: runs trials from the queue until stopped (or idle for --max-idle).
pub fn worker(args: WorkerArgs) -> Result<()> {
    let url = queue_url(args.url.as_deref())?;
    let opts = args.flags.options()?;
    let target = redis_target(&url, args.flags.insecure)?;
    reach(&target, opts.connect_timeout)?;
    let server = target.display.clone();
    let threads = super::thread_count(args.threads);
    let name = args
        .name
        .unwrap_or_else(|| format!("{}-{}", host_name(), std::process::id()));
    let worker = Arc::new(
        Worker::new(
            target,
            WorkerOptions {
                threads,
                visibility_timeout: seconds("visibility-timeout", args.visibility_timeout)?,
                max_idle: args.max_idle.map(|s| seconds("max-idle", s)).transpose()?,
                name: name.clone(),
                redis: opts,
            },
        )
        .on_log(|m| eprintln!("maces worker {m}")),
    );
    let on_stop = worker.clone();
    super::stop::on_stop(move |_| match on_stop.release_running() {
        Ok(n) => eprintln!("maces worker: gave {n} running trial(s) back to the queue"),
        Err(e) => eprintln!("maces worker: warning: could not give the running trials back: {e}"),
    })?;
    eprintln!("maces worker {name}: {threads} thread(s) taking trials from {server}");
    let s = worker
        .run()
        .with_context(|| format!("worker {name} stopped"))?;
    eprintln!(
        "maces worker {name}: {} trial(s) done, {} failed run(s); no work for the --max-idle time, stopping",
        s.done, s.failed
    );
    Ok(())
}

/// Whether `url` holds a password (`scheme://[user]:password@host…`).
fn has_password(url: &str) -> bool {
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or("");
    authority
        .rsplit_once('@')
        .is_some_and(|(userinfo, _)| userinfo.contains(':'))
}

/// The queue's URL: the argument, or MACES_REDIS_URL. A password on the command line (which
/// other users of the machine can read) is refused.
pub fn queue_url(arg: Option<&str>) -> Result<String> {
    match arg {
        Some(u) if u != super::board::FROM_ENV && has_password(u) => bail!(
            "the queue's URL holds a password, and command lines are visible to other users: \
             put the URL in {URL_VAR} instead"
        ),
        Some(u) => board_url(Some(u)),
        None => std::env::var(URL_VAR).map_err(|_| {
            anyhow::anyhow!("no queue: give the Redis URL (redis://HOST:PORT/) or set {URL_VAR}")
        }),
    }
}

/// The submitter's queue for `exp` at `url`, checked to answer.
pub fn submitter(
    url: &str,
    flags: &QueueFlags,
    exp: &maces::experiment::Experiment,
) -> Result<(RedisQueue, String)> {
    let opts = flags.options()?;
    let target = redis_target(url, flags.insecure)?;
    reach(&target, opts.connect_timeout)?;
    let server = target.display.clone();
    let queue =
        RedisQueue::new(target, exp, &opts)?.on_warning(|m| eprintln!("maces: warning: {m}"));
    Ok((queue, server))
}

/// `maces queue …`.
pub fn queue_command(cmd: QueueCommand) -> Result<()> {
    match cmd {
        QueueCommand::Status { url, flags } => {
            let url = queue_url(url.as_deref())?;
            let opts = flags.options()?;
            let target = redis_target(&url, flags.insecure)?;
            let status = queue_status(&target, &opts)?;
            print!("{}", status_table(&status, &target.display));
            Ok(())
        }
    }
}

/// The status as text.
fn status_table(s: &QueueStatus, server: &str) -> String {
    use std::fmt::Write;
    let mut out = format!("queue on {server}\n");
    if s.experiments.is_empty() {
        out.push_str("no experiments on the queue\n");
    } else {
        let _ = writeln!(
            out,
            "{:<24} {:<16} {:>7} {:>7} {:>7} {:>7} {:>7}",
            "experiment", "config", "trials", "done", "running", "queued", "failed"
        );
        for e in &s.experiments {
            let _ = writeln!(
                out,
                "{:<24} {:<16} {:>7} {:>7} {:>7} {:>7} {:>7}",
                e.name,
                e.hash,
                e.total,
                e.done,
                e.running.len(),
                e.queued,
                e.failed.len()
            );
        }
        for e in &s.experiments {
            for r in &e.running {
                let _ = writeln!(
                    out,
                    "running: {} {} trial {} on {} (heart-beat {:.1} s ago)",
                    e.name,
                    r.variant,
                    r.trial,
                    r.worker,
                    r.idle_ms as f64 / 1000.0
                );
            }
            for (v, t, err) in &e.failed {
                let _ = writeln!(out, "failed: {} {v} trial {t}: {err}", e.name);
            }
        }
    }
    let _ = writeln!(
        out,
        "{} worker thread(s) known to the server",
        s.workers.len()
    );
    for w in &s.workers {
        let _ = writeln!(
            out,
            "  {} holds {} trial(s), last seen {:.1} s ago",
            w.name,
            w.holds,
            w.idle_ms as f64 / 1000.0
        );
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_password_in_the_url_is_seen() {
        assert!(super::has_password("redis://:pw@host:6379/"));
        assert!(super::has_password("rediss://user:pw@host:6379/0"));
        assert!(!super::has_password("redis://user@host:6379/"));
        assert!(!super::has_password("redis://127.0.0.1:6379/"));
        assert!(super::queue_url(Some("redis://u:secret@h:1/")).is_err());
    }
}
