//! The Redis work queue with a real `redis-server`, `maces worker` processes and a
//! `maces run --queue` submitter: any number of workers, a worker killed mid-trial, a
//! killed and resumed submitter and a server restart that forgets everything all give the
//! local run's results, each trial once; a trial that keeps failing is given up after
//! three tries, reported, and tried afresh by the next submit.
//!
//! Without `redis-server` these tests skip with a message, except under a truthy `CI`
//! (`scripts/ensure-redis.sh` installs it).

mod common;

use common::redis_server::{Server, have_redis, tmp};
use maces::experiment::{Experiment, Runner, TrialResult};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// 60 trials of a few tens of milliseconds: 30 two-agent Focused ES, 30 single DQN.
const CFG: &str = concat!(
    r#"
name = "queued"
seed = 5
trials = 30
[goal]
window = 5
bound = 195.0
max_episodes = 150
"#,
    cartpole_env_and_agent!(),
    r#"[[variants]]
name = "focused2"
agents = 2
sharing.method = "focused"
[[variants]]
name = "dqn"
"#
);

/// Six trials of about a second each, so one is seen running.
fn long_trials() -> String {
    CFG.replace("trials = 30", "trials = 3")
        .replace("max_episodes = 150", "max_episodes = 400")
        .replace("bound = 195.0", "bound = 1000.0")
        .replace("hidden = [16, 8]", "hidden = [64, 64]")
}

fn maces() -> Command {
    Command::new(env!("CARGO_BIN_EXE_maces"))
}

/// A `maces worker` with a 1-second visibility timeout that stops after `idle` s of no work.
fn worker(url: &str, name: &str, idle: f64, log: &Path) -> Child {
    worker_with(url, name, 1.0, idle, log)
}

/// A single-thread `maces worker` with visibility timeout `vis` s that stops after `idle` s
/// of no work, its messages in `log`.
fn worker_with(url: &str, name: &str, vis: f64, idle: f64, log: &Path) -> Child {
    maces()
        .args(["worker", "--threads", "1"])
        .arg(format!("--visibility-timeout={vis}"))
        .arg(format!("--max-idle={idle}"))
        .args(["--name", name])
        .env("MACES_REDIS_URL", url)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("log file"))
        .spawn()
        .expect("start maces worker")
}

/// `maces run CFG --queue` into `out`.
fn submitter(cfg: &Path, url: &str, out: &Path, resume: bool, log: &Path) -> Child {
    let mut c = maces();
    c.arg("run")
        .arg(cfg)
        .arg("--queue")
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    if resume {
        c.arg("--resume");
    }
    c.env("MACES_REDIS_URL", url)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("log file"))
        .spawn()
        .expect("start maces run --queue")
}

/// What the experiment gives run here, in one process.
fn local(text: &str) -> Vec<TrialResult> {
    let exp = Experiment::parse(text).expect("config");
    let mut rs: Vec<TrialResult> = Runner::new(&exp)
        .threads(2)
        .run()
        .expect("local run")
        .iter()
        .map(TrialResult::without_timing)
        .collect();
    rs.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    rs
}

/// Every result line of the folder, sorted, timing left out.
fn lines_in(dir: &Path) -> Vec<TrialResult> {
    let mut rs = Vec::new();
    for v in ["focused2", "dqn"] {
        let path = dir.join(format!("{v}.jsonl"));
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        for l in text.lines().filter(|l| !l.trim().is_empty()) {
            let r: TrialResult = serde_json::from_str(l).expect("result line");
            rs.push(r.without_timing());
        }
    }
    rs.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    rs
}

fn wait_exit(c: &mut Child, secs: u64, what: &str, log: &Path) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = c.try_wait().expect("wait") {
            return s;
        }
        if Instant::now() > deadline {
            let _ = c.kill();
            panic!(
                "{what} did not finish in {secs} s: {}",
                std::fs::read_to_string(log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The trial entries consumer `who` holds now.
fn held_by(srv: &Server, who: &str) -> usize {
    let pending: Vec<(String, String, u64, u64)> = redis::cmd("XPENDING")
        .arg("maces:q:tasks")
        .arg("workers")
        .arg("-")
        .arg("+")
        .arg(1000)
        .query(&mut srv.con())
        .unwrap_or_default();
    pending.iter().filter(|p| p.1 == who).count()
}

fn keys(srv: &Server) -> Vec<String> {
    let mut k: Vec<String> = redis::cmd("KEYS")
        .arg("maces:q:*")
        .query(&mut srv.con())
        .expect("KEYS");
    k.sort();
    k
}

fn setup(tag: &str, text: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let d = tmp(tag);
    let cfg = d.join("cfg.toml");
    std::fs::write(&cfg, text).expect("write config");
    (d, cfg)
}

#[test]
fn three_workers_one_killed_mid_trial_give_the_local_results_each_trial_once() {
    if !have_redis() {
        return;
    }
    let (d, cfg) = setup("q-kill", CFG);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    let mut victim = worker(&url, "victim", 30.0, &d.join("victim.log"));
    let deadline = Instant::now() + Duration::from_secs(30);
    while held_by(&srv, "victim-0") == 0 {
        assert!(Instant::now() < deadline, "the victim never took a trial");
        std::thread::sleep(Duration::from_millis(2));
    }
    victim.kill().expect("kill -9 the victim"); // SIGKILL: no clean-up at all
    let _ = victim.wait();
    let mut others: Vec<Child> = (0..2)
        .map(|i| worker(&url, &format!("w{i}"), 3.0, &d.join(format!("w{i}.log"))))
        .collect();
    let status = wait_exit(&mut sub, 120, "the submitter", &d.join("sub.log"));
    assert!(
        status.success(),
        "submitter failed: {}",
        std::fs::read_to_string(d.join("sub.log")).unwrap_or_default()
    );
    let got = lines_in(&out.join("queued"));
    assert_eq!(got.len(), 90, "60 trials, 90 agents, each line once");
    assert_eq!(
        got,
        local(CFG),
        "the queue's results differ from the local run's"
    );
    for w in &mut others {
        let _ = wait_exit(w, 30, "a worker", &d.join("w0.log"));
    }
    let claimed = (0..2)
        .map(|i| std::fs::read_to_string(d.join(format!("w{i}.log"))).unwrap_or_default())
        .collect::<String>();
    assert!(
        claimed.contains("done in"),
        "the other workers ran trials: {claimed}"
    );
    assert_eq!(
        keys(&srv),
        vec!["maces:q:tasks".to_string()],
        "the finished experiment leaves only the shared (empty) stream"
    );
    let len: usize = redis::cmd("XLEN")
        .arg("maces:q:tasks")
        .query(&mut srv.con())
        .expect("XLEN");
    assert_eq!(len, 0, "every entry acknowledged and deleted");
}

#[test]
fn a_killed_submitter_resumes_with_what_came_back_while_it_was_gone() {
    if !have_redis() {
        return;
    }
    let (d, cfg) = setup("q-resume", CFG);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub1.log"));
    let mut ws: Vec<Child> = (0..2)
        .map(|i| worker(&url, &format!("w{i}"), 20.0, &d.join(format!("w{i}.log"))))
        .collect();
    let folder = out.join("queued");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines_in(&folder).len() < 10 {
        assert!(Instant::now() < deadline, "no results came back");
        std::thread::sleep(Duration::from_millis(5));
    }
    sub.kill().expect("kill -9 the submitter");
    let _ = sub.wait();
    let written = lines_in(&folder).len();
    assert!(
        written < 90,
        "the submitter was killed before the end ({written} lines)"
    );
    // The workers go on: results pile up on the server with nobody listening.
    let res_key = keys(&srv)
        .into_iter()
        .find(|k| k.ends_with(":res"))
        .expect("the results hash");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let on_server: usize = redis::cmd("HLEN")
            .arg(&res_key)
            .query(&mut srv.con())
            .expect("HLEN");
        if on_server >= 40 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the workers stopped ({on_server} results)"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut again = submitter(&cfg, &url, &out, true, &d.join("sub2.log"));
    let status = wait_exit(
        &mut again,
        120,
        "the resumed submitter",
        &d.join("sub2.log"),
    );
    assert!(
        status.success(),
        "resumed submitter failed: {}",
        std::fs::read_to_string(d.join("sub2.log")).unwrap_or_default()
    );
    assert_eq!(
        lines_in(&folder),
        local(CFG),
        "resumed results differ from the local run's"
    );
    for w in &mut ws {
        let _ = wait_exit(w, 60, "a worker", &d.join("w0.log"));
    }
}

#[test]
fn a_server_restart_under_a_waiting_submitter_requeues_what_has_no_result() {
    if !have_redis() {
        return;
    }
    let (d, cfg) = setup("q-restart", CFG);
    let mut srv = Server::start_volatile(&d);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    let mut w = worker(&url, "w", 20.0, &d.join("w.log"));
    let folder = out.join("queued");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines_in(&folder).len() < 10 {
        assert!(Instant::now() < deadline, "no results came back");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Restarted empty: results, queue and consumer group gone.
    srv.kill();
    std::thread::sleep(Duration::from_millis(500));
    srv.launch();
    let status = wait_exit(&mut sub, 120, "the submitter", &d.join("sub.log"));
    assert!(
        status.success(),
        "submitter failed: {}",
        std::fs::read_to_string(d.join("sub.log")).unwrap_or_default()
    );
    assert_eq!(
        lines_in(&folder),
        local(CFG),
        "results differ from the local run's"
    );
    let _ = wait_exit(&mut w, 60, "the worker", &d.join("w.log"));
}

#[test]
fn a_trial_that_keeps_failing_is_given_up_reported_and_retried_by_the_next_submit() {
    if !have_redis() {
        return;
    }
    let text = CFG.replace("trials = 30", "trials = 2");
    let (d, cfg) = setup("q-fail", &text);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub1.log"));
    // Before any worker looks, the config on the server is swapped for one of another
    // maces version: every worker refuses it.
    let deadline = Instant::now() + Duration::from_secs(30);
    let cfg_key = loop {
        let k: Vec<String> = redis::cmd("KEYS")
            .arg("maces:q:*:cfg")
            .query(&mut srv.con())
            .expect("KEYS");
        if let Some(k) = k.into_iter().next() {
            break k;
        }
        assert!(
            Instant::now() < deadline,
            "the submitter never wrote its config"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let real: String = redis::cmd("GET")
        .arg(&cfg_key)
        .query(&mut srv.con())
        .expect("GET");
    let body = real.split_once('\n').expect("version line").1;
    let _: () = redis::cmd("SET")
        .arg(&cfg_key)
        .arg(format!("# submitted by maces 0.0.0\n{body}"))
        .query(&mut srv.con())
        .expect("SET");
    let mut w = worker(&url, "w", 3.0, &d.join("w.log"));
    let status = wait_exit(&mut sub, 60, "the submitter", &d.join("sub1.log"));
    let said = std::fs::read_to_string(d.join("sub1.log")).unwrap_or_default();
    assert!(!status.success(), "the submitter must fail: {said}");
    assert!(said.contains("4 trial(s) failed"), "{said}");
    assert!(
        said.contains("submitted by maces 0.0.0"),
        "the error travels: {said}"
    );
    let _ = wait_exit(&mut w, 30, "the worker", &d.join("w.log"));
    let wlog = std::fs::read_to_string(d.join("w.log")).unwrap_or_default();
    assert_eq!(
        wlog.matches("failed, try").count(),
        12,
        "3 tries × 4 trials: {wlog}"
    );
    assert!(wlog.contains("try 3 of 3, given up"), "{wlog}");
    assert!(lines_in(&out.join("queued")).is_empty(), "nothing recorded");
    let o = maces()
        .args(["queue", "status"])
        .env("MACES_REDIS_URL", &url)
        .output()
        .expect("maces queue status");
    let shown = String::from_utf8_lossy(&o.stdout);
    let row: Vec<&str> = shown
        .lines()
        .find(|l| l.starts_with("queued "))
        .unwrap_or_else(|| panic!("the failed experiment stays listed: {shown}"))
        .split_whitespace()
        .skip(2)
        .collect();
    assert_eq!(row, ["4", "0", "0", "0", "4"], "{shown}");
    for t in [
        "focused2 trial 0",
        "focused2 trial 1",
        "dqn trial 0",
        "dqn trial 1",
    ] {
        assert!(
            shown.contains(&format!("failed: queued {t}: config")),
            "{t} listed with its error: {shown}"
        );
    }
    // The next submit writes the right config again and gives each trial fresh tries.
    let mut again = submitter(&cfg, &url, &out, true, &d.join("sub2.log"));
    let mut w2 = worker(&url, "w2", 3.0, &d.join("w2.log"));
    let status = wait_exit(&mut again, 60, "the second submitter", &d.join("sub2.log"));
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(d.join("sub2.log")).unwrap_or_default()
    );
    assert_eq!(lines_in(&out.join("queued")), local(&text));
    let _ = wait_exit(&mut w2, 30, "the worker", &d.join("w2.log"));
    assert_eq!(
        keys(&srv),
        vec!["maces:q:tasks".to_string()],
        "all cleared once all succeeded"
    );
}

#[test]
fn queue_status_shows_queued_and_running_trials_and_the_workers() {
    if !have_redis() {
        return;
    }
    let text = long_trials();
    let (d, cfg) = setup("q-status", &text);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    let status = || {
        let o = maces()
            .args(["queue", "status"])
            .env("MACES_REDIS_URL", &url)
            .output()
            .expect("maces queue status");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // experiment, config hash, trials, done, running, queued, failed
    let row = |s: &str| -> Option<Vec<String>> {
        let l = s.lines().find(|l| l.starts_with("queued "))?;
        Some(l.split_whitespace().skip(2).map(String::from).collect())
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    // The submitter names the experiment before it queues the trials: wait for all six.
    let first = loop {
        let s = status();
        if row(&s).is_some_and(|r| r.get(3).is_some_and(|q| q == "6")) {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the experiment never showed: {s}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(
        row(&first).expect("row"),
        ["6", "0", "0", "6", "0"],
        "{first}"
    );
    assert!(first.contains("0 worker thread(s)"), "{first}");
    let mut w = worker(&url, "w", 30.0, &d.join("w.log"));
    let deadline = Instant::now() + Duration::from_secs(30);
    let busy = loop {
        let s = status();
        if s.contains("running: queued") {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "no trial ever showed running: {s}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let r = row(&busy).expect("row");
    assert_eq!(r[2], "1", "one trial running: {busy}");
    let n: usize = r[1].parse::<usize>().unwrap() + r[3].parse::<usize>().unwrap();
    assert_eq!(n, 5, "the others done or queued: {busy}");
    assert!(busy.contains(" on w-0 "), "{busy}");
    assert!(busy.contains("w-0 holds 1 trial(s)"), "{busy}");
    let _ = sub.kill();
    let _ = sub.wait();
    let _ = w.kill();
    let _ = w.wait();
}

#[test]
fn a_queued_experiment_runs_as_the_readmes_least_privileged_acl_user() {
    if !have_redis() {
        return;
    }
    let text = CFG.replace("trials = 30", "trials = 2");
    let (d, cfg) = setup("q-acl", &text);
    let srv = Server::start(&d, Some("admin-secret"));
    let mut set = redis::cmd("ACL");
    for w in common::redis_server::readme_acl("maces-queue", "queue-secret") {
        set.arg(w);
    }
    let _: () = set
        .query(&mut srv.con())
        .expect("the README's ACL line is valid");
    let url = format!("redis://maces-queue:queue-secret@127.0.0.1:{}/", srv.port);
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    let mut w = worker(&url, "w", 3.0, &d.join("w.log"));
    let status = wait_exit(&mut sub, 60, "the submitter", &d.join("sub.log"));
    assert!(
        status.success(),
        "as the README's ACL user: {} / worker: {}",
        std::fs::read_to_string(d.join("sub.log")).unwrap_or_default(),
        std::fs::read_to_string(d.join("w.log")).unwrap_or_default()
    );
    assert_eq!(lines_in(&out.join("queued")), local(&text));
    let o = maces()
        .args(["queue", "status"])
        .env("MACES_REDIS_URL", &url)
        .output()
        .expect("maces queue status");
    assert!(
        o.status.success(),
        "queue status as the ACL user: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = wait_exit(&mut w, 30, "the worker", &d.join("w.log"));
    let wlog = std::fs::read_to_string(d.join("w.log")).unwrap_or_default();
    assert!(!wlog.contains("warning"), "{wlog}");
}

#[test]
fn one_worker_serves_two_experiments_at_once() {
    if !have_redis() {
        return;
    }
    let a = CFG.replace("trials = 30", "trials = 4");
    let b = a
        .replace("seed = 5", "seed = 9")
        .replace("name = \"queued\"", "name = \"other\"");
    let (d, cfg_a) = setup("q-two", &a);
    let cfg_b = d.join("other.toml");
    std::fs::write(&cfg_b, &b).expect("write config");
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sa = submitter(&cfg_a, &url, &out, false, &d.join("a.log"));
    let mut sb = submitter(&cfg_b, &url, &out, false, &d.join("b.log"));
    let mut w = worker(&url, "w", 3.0, &d.join("w.log"));
    for (s, log) in [(&mut sa, "a.log"), (&mut sb, "b.log")] {
        let status = wait_exit(s, 60, "a submitter", &d.join(log));
        assert!(
            status.success(),
            "{}",
            std::fs::read_to_string(d.join(log)).unwrap_or_default()
        );
    }
    assert_eq!(lines_in(&out.join("queued")), local(&a));
    assert_eq!(lines_in(&out.join("other")), local(&b));
    let _ = wait_exit(&mut w, 30, "the worker", &d.join("w.log"));
}

#[test]
fn a_plain_text_server_elsewhere_and_a_password_on_the_command_line_are_refused() {
    // No server needed: the URL is refused before any connection.
    let o = maces()
        .args(["worker", "redis://192.0.2.7:6379/", "--max-idle", "1"])
        .output()
        .expect("maces worker");
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{said}");
    assert!(said.contains("without TLS or a password"), "{said}");
    assert!(said.contains("--insecure"), "{said}");
    // A password on the command line is refused, for the worker and the submitter alike.
    for args in [
        vec!["worker", "redis://maces:secret@127.0.0.1:1/"],
        vec!["queue", "status", "redis://maces:secret@127.0.0.1:1/"],
    ] {
        let o = maces().args(&args).output().expect("maces");
        let said = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{said}");
        assert!(said.contains("MACES_REDIS_URL"), "{said}");
        assert!(
            !said.contains("secret"),
            "the password is never printed: {said}"
        );
    }
}

#[test]
fn a_stopped_worker_gives_its_running_trial_back_at_once() {
    if !have_redis() {
        return;
    }
    let text = long_trials();
    let (d, cfg) = setup("q-term", &text);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    let mut first = worker(&url, "first", 30.0, &d.join("first.log"));
    let deadline = Instant::now() + Duration::from_secs(30);
    while held_by(&srv, "first-0") == 0 {
        assert!(Instant::now() < deadline, "the worker never took a trial");
        std::thread::sleep(Duration::from_millis(5));
    }
    let ok = Command::new("kill")
        .arg("-TERM")
        .arg(first.id().to_string())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill -TERM failed");
    let status = wait_exit(&mut first, 30, "the stopped worker", &d.join("first.log"));
    assert_eq!(status.code(), Some(143), "128 + SIGTERM");
    let said = std::fs::read_to_string(d.join("first.log")).unwrap_or_default();
    assert!(said.contains("gave 1 running trial(s) back"), "{said}");
    assert_eq!(
        held_by(&srv, "first-0"),
        0,
        "nothing left held by the stopped worker"
    );
    // A second worker with a long visibility timeout finishes the run: the trial was given
    // back, not left to time out.
    let mut second = worker_with(&url, "second", 600.0, 3.0, &d.join("second.log"));
    let status = wait_exit(&mut sub, 90, "the submitter", &d.join("sub.log"));
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(d.join("sub.log")).unwrap_or_default()
    );
    assert_eq!(lines_in(&out.join("queued")), local(&text));
    let _ = wait_exit(&mut second, 30, "the second worker", &d.join("second.log"));
}

#[test]
fn a_silent_workers_trial_is_found_behind_many_running_ones() {
    if !have_redis() {
        return;
    }
    let text = CFG.replace("trials = 30", "trials = 2");
    let (d, cfg) = setup("q-scan", &text);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let mut con = srv.con();
    let _: () = redis::cmd("XGROUP")
        .arg(&["CREATE", "maces:q:tasks", "workers", "0", "MKSTREAM"][..])
        .query(&mut con)
        .expect("XGROUP");
    // 40 trials held by a live worker of another experiment, ahead on the stream.
    for t in 0..40 {
        let _: String = redis::cmd("XADD")
            .arg(
                &[
                    "maces:q:tasks",
                    "*",
                    "h",
                    "0000000000000000",
                    "v",
                    "other",
                    "t",
                ][..],
            )
            .arg(t)
            .query(&mut con)
            .expect("XADD");
    }
    let _: redis::Value = redis::cmd("XREADGROUP")
        .arg(
            &[
                "GROUP",
                "workers",
                "alive",
                "COUNT",
                "40",
                "STREAMS",
                "maces:q:tasks",
                ">",
            ][..],
        )
        .query(&mut con)
        .expect("XREADGROUP");
    let out = d.join("out");
    let mut sub = submitter(&cfg, &url, &out, false, &d.join("sub.log"));
    // This experiment's 4 trials, taken by a worker that died two minutes ago.
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut taken = 0;
    while taken < 4 {
        assert!(
            Instant::now() < deadline,
            "the submitter never queued its trials"
        );
        let got: Option<redis::streams::StreamReadReply> = redis::cmd("XREADGROUP")
            .arg(
                &[
                    "GROUP",
                    "workers",
                    "dead",
                    "COUNT",
                    "4",
                    "STREAMS",
                    "maces:q:tasks",
                    ">",
                ][..],
            )
            .query(&mut con)
            .expect("XREADGROUP");
        for e in got.into_iter().flat_map(|r| r.keys).flat_map(|k| k.ids) {
            let _: redis::Value = redis::cmd("XCLAIM")
                .arg(&["maces:q:tasks", "workers", "dead", "0"][..])
                .arg(&e.id)
                .arg(&["IDLE", "120000", "JUSTID"][..])
                .query(&mut con)
                .expect("XCLAIM");
            taken += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut w = worker_with(&url, "rescuer", 60.0, 5.0, &d.join("w.log"));
    let status = wait_exit(&mut sub, 30, "the submitter", &d.join("w.log"));
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(d.join("sub.log")).unwrap_or_default()
    );
    assert_eq!(lines_in(&out.join("queued")), local(&text));
    let _ = w.kill();
    let _ = w.wait();
}

#[test]
fn a_markov_game_runs_on_a_worker_as_it_runs_here() {
    if !have_redis() {
        return;
    }
    // Two DQN players of one Level-Based Foraging game per trial, sharing by Focused ES.
    let text = concat!(
        r#"
name = "queued"
seed = 5
trials = 3
goal = { window = 5, bound = 2.0, max_episodes = 20 }
[env]
id = "Foraging-6x6-2p-2f-v3"
"#,
        game_player_agent!(),
        r#"[[variants]]
name = "focused2"
sharing.method = "focused"
sharing.max_age = 200
sharing.age_unit = "steps"
"#
    );
    let (d, cfg) = setup("q-game", text);
    let srv = Server::start(&d, None);
    let url = srv.url();
    let out = d.join("out");
    let mut s = submitter(&cfg, &url, &out, false, &d.join("s.log"));
    let mut w = worker(&url, "w", 3.0, &d.join("w.log"));
    let status = wait_exit(&mut s, 60, "the submitter", &d.join("s.log"));
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(d.join("s.log")).unwrap_or_default()
    );
    let got = lines_in(&out.join("queued"));
    assert_eq!(got.len(), 3 * 2, "one line per player per trial");
    assert_eq!(got, local(text));
    let _ = wait_exit(&mut w, 30, "the worker", &d.join("w.log"));
}
