//! `maces agent` (one agent of one trial, sharing over Redis) and the trial runner of
//! `maces run --board` (each trial's agents as local `maces agent` processes).

use anyhow::{Context, Result, bail};
use maces::experiment::{Experiment, RunError, Runner, TrialResult, TrialRunner, Variant};
use maces::sharing::redis_board::{RedisOptions, RedisTarget, clear_run, redis_target};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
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

impl BoardFlags {
    fn options(&self) -> Result<RedisOptions> {
        let secs = |what: &str, s: f64| -> Result<Duration> {
            if s.is_finite() && s > 0.0 && s < 1e6 {
                Ok(Duration::from_secs_f64(s))
            } else {
                bail!("--{what} must be a number of seconds > 0, not {s}")
            }
        };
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
    let r = Runner::new(job.exp)
        .run_agent(&job.variant, job.trial, job.agent, &mut board)
        .with_context(|| format!("{tag} failed"))?;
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
}

impl LocalAgents {
    /// Checks the URL and returns the checked target.
    pub fn target(&self) -> Result<RedisTarget> {
        Ok(redis_target(&self.url, self.flags.insecure)?)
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

    fn run_trial(&self, exe: &Path, v: &Variant, t: usize) -> Result<Vec<TrialResult>> {
        let mut children = Vec::with_capacity(v.agents);
        for i in 0..v.agents {
            let child = Command::new(exe)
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
                .with_context(|| format!("cannot start agent {i} of trial {t}"))?;
            children.push(child);
        }
        let mut results = Vec::with_capacity(v.agents);
        let mut failed = Vec::new();
        for (i, c) in children.into_iter().enumerate() {
            let out = c
                .wait_with_output()
                .with_context(|| format!("agent {i} of trial {t}"))?;
            let stderr = String::from_utf8_lossy(&out.stderr);
            for l in stderr
                .lines()
                .filter(|l| l.contains("warning") || l.contains("error"))
            {
                eprintln!("{l}");
            }
            let stdout = String::from_utf8_lossy(&out.stdout);
            let line = stdout.lines().rev().find(|l| !l.trim().is_empty());
            match (
                out.status.success(),
                line.map(serde_json::from_str::<TrialResult>),
            ) {
                (true, Some(Ok(r))) => results.push(r),
                _ => failed.push(format!(
                    "agent {i} ({}): {}",
                    out.status,
                    stderr.lines().last().unwrap_or("no message")
                )),
            }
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

    /// Deletes the run's keys from the server (best effort; they expire anyway).
    pub fn clean_up(&self, exp: &Experiment) {
        match self
            .target()
            .and_then(|t| Ok(clear_run(&t, &exp.name, &self.run_id)?))
        {
            Ok(n) => eprintln!("maces: removed the run's {n} keys from the board"),
            Err(e) => eprintln!("maces: warning: could not remove the run's keys: {e:#}"),
        }
    }
}

/// A fresh run id: this process and the time.
pub fn fresh_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    format!("run-{t}-{}", std::process::id())
}
