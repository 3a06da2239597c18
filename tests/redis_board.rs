//! Agents of a trial as separate processes sharing through a real `redis-server` (started
//! by each test on a free loopback port, with an append-only file in a temp folder):
//! results equal the in-process run bit for bit, survive a server restart, degrade (not
//! hang) when an agent dies, and refuse wrong passwords, unsafe URLs, foreign configs
//! and corrupt entries.
//!
//! Without `redis-server` these tests skip with a message, except under a truthy `CI` (`true`, `1`, `yes`)
//! (`scripts/ensure-redis.sh` installs it).

mod common;

use common::redis_server::{Server, free_port, have_redis, tmp};

use maces::experiment::{Experiment, Runner, TrialResult};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A 2-agent and a 4-agent Focused ES variant and a 1-agent baseline on CartPole.
const CFG: &str = concat!(
    r#"
name = "dist"
seed = 3
trials = 2
[goal]
window = 5
bound = 60.0
max_episodes = 60
"#,
    cartpole_env_and_agent!(),
    r#"[[variants]]
name = "focused2"
agents = 2
sharing.method = "focused"
[[variants]]
name = "focused4"
agents = 4
sharing.method = "focused"
sharing.tilings = 5
[[variants]]
name = "dqn"
[[variants]]
name = "team"
sharing.method = "focused"
agents = [
  { name = "q", algorithm = "q_learning", agent = { alpha = 0.2, gamma = 1.0, eps_start = 1.0, eps_final = 0.01, eps_decay_frames = 1000, buffer_size = 2000 }, env = { state_bins = [1, 1, 6, 12], state_bounds = [[-4.8, 4.8], [-0.5, 0.5], [-0.2095, 0.2095], [-0.8727, 0.8727]] } },
  { name = "noisy", obs_noise = { index = 3, std = 0.5 } },
  { name = "ppo", algorithm = "ppo", agent = { n_envs = 1, n_steps = 64, batch_size = 32, n_epochs = 2, gamma = 0.98, gae_lambda = 0.8, lr = 1e-3 } },
]
"#
);

/// One trial of three agents long enough (seconds) to be disturbed mid-way.
const LONG: &str = r#"
name = "long"
seed = 8
trials = 1
[goal]
window = 5
bound = 1000.0
max_episodes = 300
[env]
id = "CartPole-v0"
[agent]
hidden = [64, 64]
lr = 1e-3
gamma = 0.99
batch_size = 32
buffer_size = 5000
eps_start = 1.0
eps_final = 0.0
eps_decay_frames = 2000
[[variants]]
name = "focused"
agents = 3
sharing.method = "focused"
"#;

/// One stream entry as XRANGE returns it: id, then field-value pairs.
type StreamEntry = (String, Vec<(String, Vec<u8>)>);

fn maces() -> Command {
    Command::new(env!("CARGO_BIN_EXE_maces"))
}

fn agent(cfg: &Path, url: &str, run: &str, variant: &str, trial: usize, i: usize) -> Command {
    let mut c = maces();
    c.arg("agent")
        .arg(cfg)
        .args(["--run-id", run, "--variant", variant])
        .arg(format!("--trial={trial}"))
        .arg(format!("--agent={i}"))
        .env("MACES_REDIS_URL", url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn result_of(o: &Output) -> TrialResult {
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "agent failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(out.lines().last().expect("a result line")).expect("result line")
}

fn in_process(text: &str, variant: &str) -> Vec<TrialResult> {
    let exp = Experiment::parse(text).expect("config");
    Runner::new(&exp)
        .threads(1)
        .variants(&[variant.to_string()])
        .run()
        .expect("in-process run")
        .iter()
        .map(TrialResult::without_timing)
        .collect()
}

fn read_lines(path: &Path) -> Vec<TrialResult> {
    let mut rs: Vec<TrialResult> = std::fs::read_to_string(path)
        .expect("results file")
        .lines()
        .map(|l| serde_json::from_str::<TrialResult>(l).expect("line"))
        .map(|r| r.without_timing())
        .collect();
    rs.sort_by_key(|r| (r.trial, r.agent));
    rs
}

#[test]
fn two_and_four_agent_trials_over_redis_equal_the_in_process_run() {
    if !have_redis() {
        return;
    }
    let d = tmp("equal");
    let srv = Server::start(&d, None);
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let out = d.join("res");
    let o = maces()
        .arg("run")
        .arg(&cfg)
        .args(["--quiet", "--threads", "2", "--board"])
        .arg(srv.url())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A heterogeneous team (a Q-table on aggregated states, a handicapped DQN, a PPO that
    // only teaches) crosses the board unchanged too.
    for v in ["focused2", "focused4", "dqn", "team"] {
        let got = read_lines(&out.join("dist").join(format!("{v}.jsonl")));
        let want = in_process(CFG, v);
        assert_eq!(got.len(), want.len());
        assert_eq!(got, want, "variant {v}: the Redis run differs");
        if v != "dqn" {
            let learners = got.iter().filter(|r| r.member.as_deref() != Some("ppo"));
            assert!(learners.clone().all(|r| r.experiences_received > 0));
            assert!(got.iter().all(|r| r.experiences_sent > 0));
        }
    }
    // The run removed its keys.
    let keys: Vec<String> = redis::cmd("KEYS")
        .arg("maces:*")
        .query(&mut srv.con())
        .unwrap();
    assert!(keys.is_empty(), "left behind: {keys:?}");
}

#[test]
fn a_server_restart_mid_trial_changes_nothing() {
    if !have_redis() {
        return;
    }
    let d = tmp("restart");
    let mut srv = Server::start(&d, None);
    let cfg = d.join("long.toml");
    std::fs::write(&cfg, LONG).unwrap();
    let url = srv.url();
    let kids: Vec<Child> = (0..3)
        .map(|i| agent(&cfg, &url, "r1", "focused", 0, i).spawn().unwrap())
        .collect();
    // Wait until the trial is well under way (round 20's requests are on the board).
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let top: Vec<StreamEntry> = redis::cmd("XREVRANGE")
            .arg("maces:long:r1:focused:t0:req:0")
            .arg("+")
            .arg("-")
            .arg("COUNT")
            .arg(1)
            .query(&mut srv.con())
            .unwrap_or_default();
        let round = top
            .first()
            .and_then(|(id, _)| id.split('-').next()?.parse::<u64>().ok())
            .unwrap_or(0);
        if round >= 20 {
            break;
        }
        assert!(Instant::now() < deadline, "the trial did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    srv.kill();
    std::thread::sleep(Duration::from_millis(1500));
    srv.launch();
    let mut results = Vec::new();
    let mut reconnected = 0;
    for k in kids {
        let o = k.wait_with_output().unwrap();
        reconnected += usize::from(String::from_utf8_lossy(&o.stderr).contains("reconnected to"));
        results.push(result_of(&o).without_timing());
    }
    assert!(reconnected > 0, "no agent noticed the restart");
    let want = in_process(LONG, "focused");
    assert_eq!(
        results, want,
        "the restarted run differs from the undisturbed one"
    );
    assert!(results.iter().all(|r| r.lost_agents.is_empty()));
}

#[test]
fn a_dead_agent_degrades_the_trial_without_hanging() {
    if !have_redis() {
        return;
    }
    let d = tmp("dead");
    let srv = Server::start(&d, None);
    let cfg = d.join("long.toml");
    std::fs::write(&cfg, LONG).unwrap();
    let url = srv.url();
    let start = Instant::now();
    let mut kids: Vec<Child> = (0..3)
        .map(|i| {
            agent(&cfg, &url, "d1", "focused", 0, i)
                .arg("--peer-timeout=2")
                .spawn()
                .unwrap()
        })
        .collect();
    std::thread::sleep(Duration::from_millis(800));
    let mut victim = kids.pop().unwrap();
    victim.kill().unwrap();
    let _ = victim.wait();
    for k in kids {
        let o = k.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let r = result_of(&o);
        assert_eq!(r.lost_agents, vec![2], "{err}");
        assert!(err.contains("giving up on agent 2"), "{err}");
        assert_eq!(r.episodes, 300, "the survivors finished their trial");
    }
    // The survivors counted the dead agent out: the trial's keys are gone.
    let keys = maces_keys(&srv);
    assert!(keys.is_empty(), "left behind: {keys:?}");
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "took {:?}",
        start.elapsed()
    );
}

#[test]
fn wrong_password_unsafe_urls_and_foreign_configs_are_clear_errors() {
    if !have_redis() {
        return;
    }
    let d = tmp("refuse");
    let srv = Server::start(&d, Some("s3cret-pw"));
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let bad = format!("redis://:wrong-pw-123@127.0.0.1:{}/", srv.port);
    let o = agent(&cfg, &bad, "p1", "focused2", 0, 0).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("wrong user or password"), "{err}");
    assert!(
        !err.contains("wrong-pw-123"),
        "the password was echoed: {err}"
    );
    // No password at all: one line that says so (not the server's raw NOAUTH replies).
    let none = format!("redis://127.0.0.1:{}/", srv.port);
    let o = agent(&cfg, &none, "p1", "focused2", 0, 0).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("needs a password and none was given") && !err.contains("Pipeline"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    // A plain, password-less server on another machine is refused before connecting.
    let o = agent(&cfg, "redis://10.255.255.1:6379/", "p1", "focused2", 0, 0)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--insecure"), "{err}");
    let o = agent(&cfg, "http://127.0.0.1:1/", "p1", "focused2", 0, 0)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("redis://"), "{err}");

    // Agent 0 joins with seed 3; agent 1 with seed 4 is refused: the configs differ.
    let mut first = agent(&cfg, &srv.url(), "p2", "focused2", 0, 0)
        .arg("--join-timeout=3")
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let o = agent(&cfg, &srv.url(), "p2", "focused2", 0, 1)
        .arg("--seed=4")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("config_hash"), "{err}");
    // The first agent gives its missing peer up after the join timeout and finishes.
    let o = first.wait().unwrap();
    assert!(o.success());
    let _ = first.kill();
}

#[test]
fn a_corrupt_entry_is_rejected_and_logged_not_fatal() {
    if !have_redis() {
        return;
    }
    let d = tmp("corrupt");
    let srv = Server::start(&d, None);
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let url = srv.url();
    // Garbage where agent 1's round-0 request goes, and a well-checksummed batch with a
    // lying size header where its round-0 answer to agent 0 goes.
    let mut con = srv.con();
    let _: String = redis::cmd("XADD")
        .arg("maces:dist:c1:focused2:t0:req:1")
        .arg("1-0")
        .arg("d")
        .arg(&b"MACE\x01\x01garbage-garbage"[..])
        .query(&mut con)
        .unwrap();
    let mut lying = b"MACE\x01\x02\x01\x00".to_vec();
    lying.extend_from_slice(&1u64.to_le_bytes());
    lying.extend_from_slice(&4u32.to_le_bytes());
    lying.extend_from_slice(&u32::MAX.to_le_bytes());
    lying.push(0);
    let crc = crc32fast::hash(&lying);
    lying.extend_from_slice(&crc.to_le_bytes());
    let _: String = redis::cmd("XADD")
        .arg("maces:dist:c1:focused2:t0:ans:1:0")
        .arg("1-0")
        .arg("d")
        .arg(&lying[..])
        .query(&mut con)
        .unwrap();
    let kids: Vec<Child> = (0..2)
        .map(|i| agent(&cfg, &url, "c1", "focused2", 0, i).spawn().unwrap())
        .collect();
    let outs: Vec<Output> = kids
        .into_iter()
        .map(|k| k.wait_with_output().unwrap())
        .collect();
    let err0 = String::from_utf8_lossy(&outs[0].stderr);
    assert!(
        err0.contains("rejected agent 1's request of round 0"),
        "{err0}"
    );
    assert!(
        err0.contains("rejected agent 1's batch of round 0"),
        "{err0}"
    );
    assert!(err0.contains("2 rejected"), "{err0}");
    let err1 = String::from_utf8_lossy(&outs[1].stderr);
    assert!(
        err1.contains("differs from what this agent wrote"),
        "{err1}"
    );
    for o in &outs {
        let r = result_of(o);
        assert!(r.lost_agents.is_empty() && r.episodes > 0);
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    }
}

/// A CA and a server certificate for `localhost` / 127.0.0.1 made with openssl, or None.
fn tls_certs(dir: &Path) -> Option<()> {
    let run = |args: &[&str]| {
        Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n",
    )
    .ok()?;
    let ok = run(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.crt",
        "-days",
        "2",
        "-subj",
        "/CN=maces test CA",
    ]) && run(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "srv.key",
        "-out",
        "srv.csr",
        "-subj",
        "/CN=localhost",
    ]) && run(&[
        "x509",
        "-req",
        "-in",
        "srv.csr",
        "-CA",
        "ca.crt",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "srv.crt",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    ]);
    ok.then_some(())
}

#[test]
fn trials_over_tls_equal_the_in_process_run_and_an_unknown_ca_is_refused() {
    if !have_redis() {
        return;
    }
    let d = tmp("tls");
    if tls_certs(&d).is_none() {
        assert!(
            !common::in_ci(),
            "CI is set but openssl cannot make test certificates"
        );
        eprintln!("skipping: openssl not found");
        return;
    }
    let port = free_port();
    let mut server = Command::new("redis-server")
        .args([
            "--port",
            "0",
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--tls-port",
        ])
        .arg(port.to_string())
        .args([
            "--tls-cert-file",
            "srv.crt",
            "--tls-key-file",
            "srv.key",
            "--tls-ca-cert-file",
            "ca.crt",
            "--tls-auth-clients",
            "no",
        ])
        .current_dir(&d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "the TLS server did not come up");
        std::thread::sleep(Duration::from_millis(50));
    }
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let url = format!("rediss://localhost:{port}/");
    let out = d.join("res");
    let o = maces()
        .arg("run")
        .arg(&cfg)
        .args(["--quiet", "--variant", "focused2", "--board", &url, "--out"])
        .arg(&out)
        .env("SSL_CERT_FILE", d.join("ca.crt"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = read_lines(&out.join("dist").join("focused2.jsonl"));
    assert_eq!(got, in_process(CFG, "focused2"));
    // Without the test CA the certificate is unknown: a clear error at once, no retrying.
    let t = Instant::now();
    let o = agent(&cfg, &url, "t2", "focused2", 0, 0)
        .env_remove("SSL_CERT_FILE")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("TLS with"), "{err}");
    assert!(t.elapsed() < Duration::from_secs(20), "{:?}", t.elapsed());
    let _ = server.kill();
    let _ = server.wait();
}

/// Sends `sig` (e.g. "TERM") to process `pid`.
fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill -{sig} {pid} failed");
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let mut kids = Vec::new();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: the command may hold spaces, so read after ')'.
        let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
        let ppid = after.split_whitespace().nth(1).and_then(|p| p.parse().ok());
        if ppid == Some(pid) {
            kids.extend(e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()));
        }
    }
    kids
}

/// Whether process `pid` is still running (a zombie does not count).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        !s.rsplit_once(')')
            .is_some_and(|(_, r)| r.trim_start().starts_with('Z'))
    })
}

/// The server's keys of maces runs.
fn maces_keys(srv: &Server) -> Vec<String> {
    redis::cmd("KEYS")
        .arg("maces:*")
        .query(&mut srv.con())
        .unwrap_or_default()
}

/// Waits until `n` heartbeat keys are on the server (the agents have joined).
fn wait_joined(srv: &Server, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while maces_keys(srv)
        .iter()
        .filter(|k| k.contains(":alive:"))
        .count()
        < n
    {
        assert!(Instant::now() < deadline, "the agents did not join");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_stopped_run_board_kills_its_agents_and_deletes_the_runs_keys() {
    if !have_redis() {
        return;
    }
    for sig in ["TERM", "INT"] {
        let d = tmp(&format!("stop-{sig}"));
        let srv = Server::start(&d, None);
        let cfg = d.join("long.toml");
        std::fs::write(&cfg, LONG).unwrap();
        let parent = maces()
            .arg("run")
            .arg(&cfg)
            .args(["--quiet", "--board"])
            .arg(srv.url())
            .arg("--out")
            .arg(d.join("res"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_joined(&srv, 3);
        let agents = children_of(parent.id());
        assert_eq!(agents.len(), 3, "the run's agent processes: {agents:?}");
        let t = Instant::now();
        signal(parent.id(), sig);
        let o = parent.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let want = if sig == "TERM" { 143 } else { 130 };
        assert_eq!(o.status.code(), Some(want), "{err}");
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "stopping took {:?}",
            t.elapsed()
        );
        assert!(err.contains(&format!("SIG{sig}")), "{err}");
        assert!(
            agents.iter().all(|&p| !running(p)),
            "agents left running: {err}"
        );
        let keys = maces_keys(&srv);
        assert!(keys.is_empty(), "left behind after SIG{sig}: {keys:?}");
    }
}

#[test]
fn agents_that_finish_on_their_own_leave_no_keys() {
    if !have_redis() {
        return;
    }
    let d = tmp("tidy");
    let srv = Server::start(&d, None);
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let url = srv.url();
    // Two trials of two agents, each agent its own process, no `run` to clean up after them.
    for t in 0..2 {
        let kids: Vec<Child> = (0..2)
            .map(|i| agent(&cfg, &url, "tidy", "focused2", t, i).spawn().unwrap())
            .collect();
        for k in kids {
            result_of(&k.wait_with_output().unwrap());
        }
    }
    let keys = maces_keys(&srv);
    assert!(keys.is_empty(), "left behind: {keys:?}");
}

#[test]
fn a_partner_that_stops_or_fails_is_given_up_at_once() {
    if !have_redis() {
        return;
    }
    let d = tmp("partner");
    let srv = Server::start(&d, None);
    let cfg = d.join("long.toml");
    std::fs::write(&cfg, LONG).unwrap();
    let url = srv.url();
    // A standalone agent stopped by SIGTERM: its partners learn why at once, not after the
    // 30 s heartbeat timeout, and finish degraded.
    let mut kids: Vec<Child> = (0..3)
        .map(|i| agent(&cfg, &url, "p1", "focused", 0, i).spawn().unwrap())
        .collect();
    wait_joined(&srv, 3);
    let victim = kids.pop().unwrap();
    let t = Instant::now();
    signal(victim.id(), "TERM");
    let o = victim.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143));
    for k in kids {
        let o = k.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let r = result_of(&o);
        assert_eq!(r.lost_agents, vec![2], "{err}");
        assert!(
            err.contains("giving up on agent 2") && err.contains("stopped by SIGTERM"),
            "{err}"
        );
    }
    assert!(
        t.elapsed() < Duration::from_secs(25),
        "the partners took {:?}",
        t.elapsed()
    );
    let keys = maces_keys(&srv);
    assert!(keys.is_empty(), "left behind: {keys:?}");

    // Under `run --board`, an agent that fails (its slot is held by someone else) stops its
    // partners at once instead of letting them wait 120 s for it to join.
    let mut con = srv.con();
    let _: () = redis::cmd("SET")
        .arg("maces:long:p2:focused:t0:alive:1")
        .arg("someone else")
        .arg("EX")
        .arg(600)
        .query(&mut con)
        .unwrap();
    let t = Instant::now();
    let o = maces()
        .arg("run")
        .arg(&cfg)
        .args(["--quiet", "--run-id", "p2", "--board"])
        .arg(srv.url())
        .arg("--out")
        .arg(d.join("res"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("already running") && err.contains("were stopped"),
        "{err}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(30),
        "failed after {:?}",
        t.elapsed()
    );
}

/// The README's `ACL SETUSER` line, its continuation lines joined, for experiment `name`.
fn readme_acl(name: &str, password: &str) -> Vec<String> {
    common::redis_server::readme_acl("maces", password)
        .into_iter()
        .map(|w| w.replace("maces:table-6.1:", &format!("maces:{name}:")))
        .collect()
}

#[test]
fn a_trial_runs_as_the_readmes_least_privileged_acl_user() {
    if !have_redis() {
        return;
    }
    let d = tmp("acl");
    let srv = Server::start(&d, Some("admin-secret"));
    let acl = readme_acl("dist", "agent-secret");
    let mut set = redis::cmd("ACL");
    for w in &acl {
        set.arg(w);
    }
    let _: () = set
        .query(&mut srv.con())
        .expect("the README's ACL line is valid");
    let cfg = d.join("dist.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let out = d.join("res");
    let url = format!("redis://maces:agent-secret@127.0.0.1:{}/", srv.port);
    let o = maces()
        .arg("run")
        .arg(&cfg)
        .args(["--quiet", "--variant", "focused2", "--board", &url, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "as the README's ACL user: {err}");
    let got = read_lines(&out.join("dist").join("focused2.jsonl"));
    assert!(
        got.iter().all(|r| r.experiences_received > 0),
        "nothing shared"
    );
    assert_eq!(got, in_process(CFG, "focused2"));
    let keys = maces_keys(&srv);
    assert!(keys.is_empty(), "left behind: {keys:?}");
}
