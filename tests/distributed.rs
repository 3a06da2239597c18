//! Sweeps split over machines: `--shard K/N` slices joined by `maces merge` equal the
//! unsplit run; `maces merge` refuses mixed configs and overlapping trials.

mod common;

use maces::experiment::TrialResult;
use std::path::{Path, PathBuf};
use std::process::Command;

const CFG: &str = concat!(
    r#"
name = "sweep"
seed = 17
trials = 4
[goal]
window = 5
bound = 60.0
max_episodes = 40
"#,
    cartpole_env_and_agent!(),
    r#"[[variants]]
name = "dqn"
[[variants]]
name = "focused"
agents = 2
sharing.method = "focused"
"#
);

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-dist-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn maces(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_maces"))
        .args(args)
        .output()
        .expect("run maces")
}

fn lines(dir: &Path, variant: &str) -> Vec<TrialResult> {
    let text = std::fs::read_to_string(dir.join(format!("{variant}.jsonl"))).unwrap_or_default();
    let mut rs: Vec<TrialResult> = text
        .lines()
        .map(|l| serde_json::from_str::<TrialResult>(l).expect("result line"))
        .map(|r| r.without_timing())
        .collect();
    rs.sort_by_key(|r| (r.trial, r.agent));
    rs
}

#[test]
fn three_shards_merged_equal_the_unsplit_run() {
    let d = tmp("shards");
    let cfg = d.join("sweep.toml");
    std::fs::write(&cfg, CFG).unwrap();
    let cfg = cfg.to_str().unwrap();
    let whole = d.join("whole");
    let o = maces(&["run", cfg, "--quiet", "--out", whole.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut shard_dirs = Vec::new();
    for k in 1..=3 {
        let out = d.join(format!("shard{k}"));
        let shard = format!("{k}/3");
        let o = maces(&[
            "run",
            cfg,
            "--quiet",
            "--shard",
            &shard,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        shard_dirs.push(out.join("sweep"));
    }
    // 8 trials dealt round-robin: 3, 3 and 2 per shard, none twice.
    let per_shard: Vec<usize> = shard_dirs
        .iter()
        .map(|s| lines(s, "dqn").len() + lines(s, "focused").len() / 2)
        .collect();
    assert_eq!(per_shard, vec![3, 3, 2]);
    let merged = d.join("merged");
    let mut args = vec!["merge"];
    let names: Vec<String> = shard_dirs
        .iter()
        .map(|p| p.to_str().unwrap().to_string())
        .collect();
    args.extend(names.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = maces(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for v in ["dqn", "focused"] {
        let want = lines(&whole.join("sweep"), v);
        assert_eq!(want.len(), if v == "dqn" { 4 } else { 8 });
        assert_eq!(lines(&merged, v), want, "variant {v}");
    }
    // The merged folder is a results folder: the report reads it.
    let o = maces(&["report", merged.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Overlap: the whole run and a shard hold the same trials.
    let o = maces(&[
        "merge",
        whole.join("sweep").to_str().unwrap(),
        &names[0],
        "--out",
        d.join("bad1").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("overlap"), "{err}");

    // Another config (another seed) refused.
    let other = d.join("other");
    let o = maces(&[
        "run",
        cfg,
        "--quiet",
        "--seed",
        "18",
        "--shard",
        "1/3",
        "--out",
        other.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let o = maces(&[
        "merge",
        &names[1],
        other.join("sweep").to_str().unwrap(),
        "--out",
        d.join("bad2").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("different config"),
        "{err}"
    );
    // `maces agent` names what does not exist before it connects anywhere.
    for (variant, agent, want) in [
        ("nope", "0", "no variant named `nope`"),
        ("focused", "2", "there is no trial 0 agent 2"),
    ] {
        let o = maces(&[
            "agent",
            cfg,
            "--board",
            "redis://127.0.0.1:1/",
            "--run-id",
            "x",
            "--variant",
            variant,
            "--trial",
            "0",
            "--agent",
            agent,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{err}");
    }
    // A closed port fails within the connect timeout, naming the address and the cause
    // (it took the 60 s reconnect window before).
    let t = std::time::Instant::now();
    let o = maces(&[
        "agent",
        cfg,
        "--board",
        "redis://127.0.0.1:1/",
        "--run-id",
        "x",
        "--variant",
        "focused",
        "--trial",
        "0",
        "--agent",
        "0",
        "--connect-timeout",
        "1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("cannot reach") && err.contains("127.0.0.1:1"),
        "{err}"
    );
    assert!(err.contains("refused"), "the cause is named: {err}");
    assert_eq!(
        err.matches("refused").count(),
        1,
        "the cause is said once: {err}"
    );
    // `run --board` checks the server before starting agents: one message, no clean-up of
    // keys on a server it never reached.
    let o = maces(&[
        "run",
        cfg,
        "--board",
        "redis://127.0.0.1:1/",
        "--connect-timeout",
        "1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("cannot reach"), "{err}");
    assert!(
        !err.contains("agent 0") && !err.contains("keys"),
        "no agent started, no keys to clean: {err}"
    );
    assert!(
        t.elapsed().as_secs() < 30,
        "failed in {:?}, not after a minute",
        t.elapsed()
    );
    // A bad shard is a clear error.
    let o = maces(&["run", cfg, "--shard", "4/3"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("1 ≤ K ≤ N"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
