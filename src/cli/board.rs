//! `maces agent` (one agent of one trial, sharing over Redis) and the trial runner of
//! `maces run --board` (each trial's agents as local `maces agent` processes).

use anyhow::{Context, Result, bail};
use maces::experiment::{Experiment, RunError, Runner, TrialResult, TrialRunner, Variant};
use maces::sharing::redis_board::{RedisOptions, RedisTarget, clear_run, reach, redis_target};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// The environment variable that may hold the board URL (keeps a password off the
/// command line).
pub const URL_VAR: &str = "MACES_REDIS_URL";
/// What `--board` without a value stands for.
pub const FROM_ENV: &str = "$MACES_REDIS_URL";

/// Options shared by `maces agent` and `maces run --board`.
#[derive(clap::Args, Clone, Debug)]
pub struct BoardFlags {
    /// Allow a Redis server on another machine with neither TLS nor a password.
    #[arg(long)]
    pub insecure: bool,
    /// Seconds after a peer's heartbeat stops before the others give it up and finish the
    /// trial without it (the result lines then list it in `lost_agents`).
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    pub peer_timeout: f64,
    /// Seconds to wait for a peer that has not joined yet.
    #[arg(long, default_value_t = 120.0, value_name = "SECONDS")]
    pub join_timeout: f64,
    /// Seconds to try reaching the server at first before giving up (a wrong address or a
    /// closed port fails this fast; a server that goes away later is waited for 60 s).
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub connect_timeout: f64,
}

/// `s` seconds of the flag `--{what}`, checked: a number > 0 and below `max`.
pub(crate) fn seconds(what: &str, s: f64, max: f64) -> Result<Duration> {
    if s.is_finite() && s > 0.0 && s < max {
        Ok(Duration::from_secs_f64(s))
    } else {
        bail!("--{what} must be a number of seconds > 0, not {s}")
    }
}

impl BoardFlags {
    fn options(&self) -> Result<RedisOptions> {
        let secs = |what: &str, s: f64| seconds(what, s, 1e6);
        Ok(RedisOptions {
            insecure: self.insecure,
            peer_timeout: secs("peer-timeout", self.peer_timeout)?,
            join_timeout: secs("join-timeout", self.join_timeout)?,
            connect_timeout: secs("connect-timeout", self.connect_timeout)?,
            ..RedisOptions::default()
        })
    }

    fn args(&self) -> Vec<String> {
        let mut a = vec![
            format!("--peer-timeout={}", self.peer_timeout),
            format!("--join-timeout={}", self.join_timeout),
            format!("--connect-timeout={}", self.connect_timeout),
        ];
        if self.insecure {
            a.push("--insecure".into());
        }
        a
    }
}

/// The board URL: `--board URL`, or `$MACES_REDIS_URL` when `--board` has no value or is
/// missing.
pub fn board_url(flag: Option<&str>) -> Result<String> {
    match flag {
        Some(u) if u != FROM_ENV => Ok(u.to_string()),
        _ => std::env::var(URL_VAR).map_err(|_| {
            anyhow::anyhow!("no board: give --board redis://HOST:PORT/ or set {URL_VAR}")
        }),
    }
}

/// What `maces agent` runs.
pub struct AgentJob<'a> {
    /// The experiment (with the command line's overrides).
    pub exp: &'a Experiment,
    /// Board URL (may hold a password; never printed).
    pub url: String,
    /// Run id shared by the run's agents.
    pub run_id: String,
    /// Variant, trial, agent.
    pub variant: String,
    /// Trial index.
    pub trial: usize,
    /// Agent index.
    pub agent: usize,
    /// Also append the result line to this file.
    pub out: Option<PathBuf>,
    /// Timeouts and safety.
    pub flags: BoardFlags,
}

/// `maces agent`: runs one agent, prints its result line on stdout.
pub fn agent(job: AgentJob<'_>) -> Result<()> {
    let Some(v) = job.exp.variants.iter().find(|v| v.name == job.variant) else {
        let names: Vec<&str> = job.exp.variants.iter().map(|v| v.name.as_str()).collect();
        bail!(
            "no variant named `{}` in this experiment (it has: {})",
            job.variant,
            names.join(", ")
        );
    };
    if job.trial >= v.trials || job.agent >= v.agents {
        bail!(
            "variant `{}` has {} trials of {} agents: there is no trial {} agent {}",
            v.name,
            v.trials,
            v.agents,
            job.trial,
            job.agent
        );
    }
    let target = redis_target(&job.url, job.flags.insecure)?;
    let opts = job.flags.options()?;
    let server = target.display.clone();
    let tag = format!("agent {} of {} trial {}", job.agent, job.variant, job.trial);
    let board = maces::experiment::connect_agent_board(
        target,
        job.exp,
        &job.run_id,
        &job.variant,
        job.trial,
        job.agent,
        opts,
    )
    .with_context(|| format!("{tag}: cannot join the board at {server}"))?;
    let warn_tag = tag.clone();
    let mut board = board.on_warning(Box::new(move |m| {
        eprintln!("maces {warn_tag}: warning: {m}")
    }));
    eprintln!("maces {tag}: joined {server} (run {})", job.run_id);
    let departure = board.departure();
    super::stop::on_stop(move |sig| {
        if let Err(e) = departure.leave_now(Some(&format!("stopped by {sig}"))) {
            eprintln!("maces: warning: could not tell the board this agent stopped: {e}");
        }
    })?;
    let r = match Runner::new(job.exp).run_agent(&job.variant, job.trial, job.agent, &mut board) {
        Ok(r) => r,
        Err(e) => {
            let why = anyhow::Error::from(e).context(format!("{tag} failed"));
            board.leave_failed(&one_line(&format!("{why:#}")));
            return Err(why);
        }
    };
    let stats = board.stats();
    let mut line = serde_json::to_string(&r)?;
    line.push('\n');
    if let Some(path) = &job.out {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        f.write_all(line.as_bytes())
            .and_then(|()| f.sync_data())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{line}");
    std::io::stdout().flush()?;
    eprintln!(
        "maces {tag}: {} episodes, {}, {:.1} s; wire {} B written, {} B read, {} rejected{}",
        r.episodes,
        if r.solved { "solved" } else { "not solved" },
        r.wall_s,
        stats.bytes_written,
        stats.bytes_read,
        stats.rejected,
        if r.lost_agents.is_empty() {
            String::new()
        } else {
            format!("; DEGRADED: lost agents {:?}", r.lost_agents)
        }
    );
    Ok(())
}

/// The agent processes running now, by a number of their own (a stop signal kills them).
type Children = Arc<Mutex<BTreeMap<u64, Child>>>;

/// How `maces run --board` starts each trial's agents.
#[derive(Clone)]
pub struct LocalAgents {
    /// The experiment file the agents read.
    pub file: PathBuf,
    /// `--trials` and `--seed` overrides to pass on.
    pub overrides: Vec<String>,
    /// Board URL (passed to the agents in `MACES_REDIS_URL`, not on their command line).
    pub url: String,
    /// Run id.
    pub run_id: String,
    /// Timeouts and safety.
    pub flags: BoardFlags,
    children: Children,
    next_child: Arc<AtomicU64>,
}

/// How one agent process ended.
enum Ended {
    Exited(ExitStatus),
    /// Killed by this process (a partner failed, or a stop signal).
    Stopped,
}

impl LocalAgents {
    /// Agents of `file` sharing through `url` under run id `run_id`.
    pub fn new(
        file: PathBuf,
        overrides: Vec<String>,
        url: String,
        run_id: String,
        flags: BoardFlags,
    ) -> Self {
        LocalAgents {
            file,
            overrides,
            url,
            run_id,
            flags,
            children: Children::default(),
            next_child: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Checks the URL and returns the checked target.
    pub fn target(&self) -> Result<RedisTarget> {
        Ok(redis_target(&self.url, self.flags.insecure)?)
    }

    /// Checks that the server answers and takes the credentials, within --connect-timeout,
    /// before any agent starts.
    pub fn reach(&self) -> Result<()> {
        let target = self.target()?;
        reach(&target, self.flags.options()?.connect_timeout)?;
        Ok(())
    }

    /// On a stop signal: kill the running agents, then delete the run's keys.
    pub fn clean_up_on_stop(&self, exp: &Experiment) -> Result<()> {
        let me = self.clone();
        let name = exp.name.clone();
        super::stop::on_stop(move |_| {
            let n = me.kill_all();
            eprintln!("maces: stopped {n} agent process(es)");
            me.clear_keys(&name);
        })
    }

    /// Kills every running agent process; returns how many.
    fn kill_all(&self) -> usize {
        let mut kids = self.children.lock().unwrap_or_else(PoisonError::into_inner);
        let n = kids.len();
        for (_, mut c) in std::mem::take(&mut *kids) {
            let _ = c.kill();
            let _ = c.wait();
        }
        n
    }

    /// A trial runner that starts the trial's agents as `maces agent` processes and
    /// collects their result lines.
    pub fn trial_runner(self) -> Result<TrialRunner> {
        let exe = std::env::current_exe().context("cannot find the maces executable")?;
        let me = Arc::new(self);
        Ok(Arc::new(move |v: &Variant, t: usize| {
            me.run_trial(&exe, v, t)
                .map_err(|e| RunError::Board(Box::new(std::io::Error::other(format!("{e:#}")))))
        }))
    }

    fn spawn(&self, exe: &Path, v: &Variant, t: usize, i: usize) -> Result<Child> {
        Command::new(exe)
            .arg("agent")
            .arg(&self.file)
            .args(["--run-id", &self.run_id, "--variant", &v.name])
            .arg(format!("--trial={t}"))
            .arg(format!("--agent={i}"))
            .args(&self.overrides)
            .args(self.flags.args())
            .env(URL_VAR, &self.url)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start agent {i} of trial {t}"))
    }

    fn run_trial(&self, exe: &Path, v: &Variant, t: usize) -> Result<Vec<TrialResult>> {
        let mut ids = Vec::with_capacity(v.agents);
        let mut pipes = Vec::with_capacity(v.agents);
        for i in 0..v.agents {
            let mut child = match self.spawn(exe, v, t, i) {
                Ok(c) => c,
                Err(e) => {
                    self.stop_children(&ids);
                    return Err(e);
                }
            };
            pipes.push((read_all(child.stdout.take()), read_all(child.stderr.take())));
            let id = self.next_child.fetch_add(1, Ordering::Relaxed);
            self.children
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .insert(id, child);
            ids.push(id);
        }
        let ends = self.wait_children(&ids);
        let mut results = Vec::with_capacity(v.agents);
        let mut failed = Vec::new();
        let mut stopped = 0;
        for (i, (end, (out, err))) in ends.into_iter().zip(pipes).enumerate() {
            let stdout = out.join().unwrap_or_default();
            let stderr = err.join().unwrap_or_default();
            let stderr = String::from_utf8_lossy(&stderr);
            for l in stderr
                .lines()
                .filter(|l| l.contains("warning") || l.contains("error"))
            {
                eprintln!("{l}");
            }
            let stdout = String::from_utf8_lossy(&stdout);
            let line = stdout.lines().rev().find(|l| !l.trim().is_empty());
            match (end, line.map(serde_json::from_str::<TrialResult>)) {
                (Ended::Exited(s), Some(Ok(r))) if s.success() => results.push(r),
                (Ended::Stopped, _) => stopped += 1,
                (Ended::Exited(s), _) => failed.push(format!(
                    "agent {i} ({s}): {}",
                    stderr.lines().last().unwrap_or("no message")
                )),
            }
        }
        if failed.is_empty() && stopped > 0 {
            failed.push(format!("{stopped} agent(s) were stopped"));
        } else if stopped > 0 {
            failed.push(format!("its {stopped} other agent(s) were stopped"));
        }
        if !failed.is_empty() {
            bail!(
                "trial {t} of `{}` is not recorded: {}; run again with --resume to redo it",
                v.name,
                failed.join("; ")
            );
        }
        Ok(results)
    }

    /// Waits for the agents `ids`; once one fails, kills the rest (they would wait for it
    /// until their timeouts).
    fn wait_children(&self, ids: &[u64]) -> Vec<Ended> {
        let mut ends: Vec<Option<Ended>> = ids.iter().map(|_| None).collect();
        loop {
            let mut any_failed = false;
            {
                let mut kids = self.children.lock().unwrap_or_else(PoisonError::into_inner);
                for (id, end) in ids.iter().zip(ends.iter_mut()) {
                    if end.is_none() {
                        *end = match kids.get_mut(id).map(Child::try_wait) {
                            None | Some(Err(_)) => Some(Ended::Stopped),
                            Some(Ok(Some(s))) => Some(Ended::Exited(s)),
                            Some(Ok(None)) => None,
                        };
                        if end.is_some() {
                            kids.remove(id);
                        }
                    }
                    any_failed |= matches!(end, Some(Ended::Exited(s)) if !s.success());
                }
            }
            if ends.iter().all(Option::is_some) {
                return ends.into_iter().flatten().collect();
            }
            if any_failed {
                self.stop_children(ids);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Kills those of `ids` still running.
    fn stop_children(&self, ids: &[u64]) {
        let mut kids = self.children.lock().unwrap_or_else(PoisonError::into_inner);
        for id in ids {
            if let Some(mut c) = kids.remove(id) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }

    /// Deletes the run's keys from the server (best effort; they expire anyway).
    pub fn clean_up(&self, exp: &Experiment) {
        self.clear_keys(&exp.name);
    }

    fn clear_keys(&self, experiment: &str) {
        match self
            .target()
            .and_then(|t| Ok(clear_run(&t, experiment, &self.run_id)?))
        {
            Ok(n) => eprintln!("maces: removed the run's {n} keys from the board"),
            Err(e) => eprintln!("maces: warning: could not remove the run's keys: {e:#}"),
        }
    }
}

/// Reads a child's pipe to its end on a thread of its own (so no pipe fills up).
fn read_all<R: Read + Send + 'static>(pipe: Option<R>) -> JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut buf = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut buf);
        }
        buf
    })
}

/// `text` as one line of at most 300 characters (what peers print of a failure).
fn one_line(text: &str) -> String {
    let line = text.lines().next().unwrap_or("");
    match line.char_indices().nth(300) {
        Some((i, _)) => format!("{}…", &line[..i]),
        None => line.to_string(),
    }
}

/// A fresh run id: this process and the time.
pub fn fresh_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    format!("run-{t}-{}", std::process::id())
}
