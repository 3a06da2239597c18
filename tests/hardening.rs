//! Results that cannot be lost or mixed, bounded memory, and reports that a hostile
//! results folder cannot attack.

mod common;

use maces::experiment::{
    Experiment, MemoryBound, RunError, RunOptions, Runner, TrialResult, run_experiment,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SMALL: &str = concat!(
    r#"
name = "hard"
seed = 21
trials = 4
[goal]
window = 5
bound = 60.0
max_episodes = 80
"#,
    cartpole_env_and_agent!()
);

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-hard-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn opts(out: &Path) -> RunOptions {
    RunOptions {
        threads: 2,
        out: out.to_path_buf(),
        ..RunOptions::default()
    }
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_maces")
}

#[test]
fn a_second_run_into_a_busy_folder_is_refused_with_the_holders_pid() {
    let d = tmp("busy");
    let cfg = d.join("slow.toml");
    // Long enough (300 trials on one thread, seconds) to be caught while running.
    std::fs::write(&cfg, SMALL.replace("trials = 4", "trials = 300")).expect("config");
    let out = d.join("out");
    let run = |resume: bool| {
        let mut c = Command::new(bin());
        c.arg("run").arg(&cfg).arg("--out").arg(&out);
        c.args(["--threads", "1", "--quiet"]);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let mut first = run(false)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("first run");
    let lock = out.join("hard").join(".lock");
    let t = Instant::now();
    while std::fs::read_to_string(&lock).map_or(true, |s| s.trim().is_empty()) {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the first run never locked"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for resume in [false, true] {
        let second = run(resume).output().expect("second run");
        let err = String::from_utf8_lossy(&second.stderr);
        assert!(
            !second.status.success(),
            "a second run was let in (resume {resume})"
        );
        assert!(
            err.contains("in use") && err.contains(&first.id().to_string()),
            "the refusal names the holder: {err}"
        );
    }
    assert!(first.wait().expect("first run").success());
    let text = std::fs::read_to_string(out.join("hard").join("default.jsonl")).expect("lines");
    let mut trials: Vec<usize> = text
        .lines()
        .map(|l| serde_json::from_str::<TrialResult>(l).expect("line").trial)
        .collect();
    trials.sort_unstable();
    assert_eq!(trials, (0..300).collect::<Vec<_>>(), "every trial once");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn resume_needs_the_manifest_and_lines_with_this_configs_seeds() {
    let d = tmp("manifest");
    let exp = Experiment::parse(SMALL).expect("config");
    run_experiment(&exp, &opts(&d)).expect("first run");
    let folder = d.join("hard");
    std::fs::remove_file(folder.join("manifest.json")).expect("remove manifest");
    let mut other = Experiment::parse(&SMALL.replace("lr = 1e-3", "lr = 5e-4")).expect("config");
    let mut o = opts(&d);
    o.resume = true;
    let e = run_experiment(&other, &o).expect_err("resume without a manifest");
    assert!(e.to_string().contains("no manifest.json"), "{e}");
    let lines = std::fs::read_to_string(folder.join("default.jsonl")).expect("lines");
    assert_eq!(lines.lines().count(), 4, "nothing was adopted or deleted");
    // Lines carrying another experiment seed than the manifest's config are refused too.
    other.seed = 99;
    let d2 = tmp("seeds");
    run_experiment(&other, &opts(&d2)).expect("run seed 99");
    std::fs::write(d2.join("hard").join("default.jsonl"), &lines).expect("swap lines");
    let e = run_experiment(
        &other,
        &RunOptions {
            resume: true,
            ..opts(&d2)
        },
    )
    .expect_err("foreign lines");
    assert!(matches!(e, RunError::ForeignLines { .. }), "{e}");
    assert!(
        e.to_string().contains("experiment seed 21 instead of 99"),
        "{e}"
    );
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

#[test]
fn leftover_temporary_files_are_removed_and_a_folder_for_a_file_is_named() {
    let d = tmp("leftovers");
    let exp = Experiment::parse(SMALL).expect("config");
    let folder = d.join("hard");
    std::fs::create_dir_all(&folder).expect("folder");
    std::fs::write(folder.join("manifest.tmp"), "{ half a manif").expect("leftover");
    run_experiment(&exp, &opts(&d)).expect("run");
    assert!(
        !folder.join("manifest.tmp").exists(),
        "the leftover is gone"
    );
    let d2 = tmp("dirfile");
    run_experiment(&exp, &opts(&d2)).expect("run");
    let file = d2.join("hard").join("default.jsonl");
    std::fs::remove_file(&file).expect("remove the results file");
    std::fs::create_dir_all(&file).expect("a folder in its place");
    let e = run_experiment(
        &exp,
        &RunOptions {
            resume: true,
            ..opts(&d2)
        },
    )
    .expect_err("a folder where the results file goes");
    assert!(e.to_string().contains("is a folder"), "{e}");
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

#[test]
fn a_run_that_would_exhaust_memory_is_refused_before_allocating() {
    // 64 agents × 1e8 prioritized transitions: tens of GB if allocated.
    let big = "agents = 64\n".to_string()
        + &SMALL.replace(
            "buffer_size = 5000",
            "buffer_size = 100000000\nprioritized = true",
        );
    let exp = Experiment::parse(&big).expect("config");
    let t = Instant::now();
    let e = Runner::new(&exp).run().expect_err("too big");
    assert!(t.elapsed() < Duration::from_secs(5), "refused at once");
    let m = e.to_string();
    assert!(
        m.contains("memory")
            && m.contains("agent.buffer_size = 100000000")
            && m.contains("64 agent"),
        "{m}"
    );
    // An explicit bound is honoured, for a small run too.
    let exp = Experiment::parse(SMALL).expect("config");
    let e = Runner::new(&exp)
        .max_memory(MemoryBound::Bytes(100_000))
        .run()
        .expect_err("100 kB is too little for a 5000-transition buffer");
    assert!(e.to_string().contains("--max-memory"), "{e}");
    assert!(
        Runner::new(&exp)
            .max_memory(MemoryBound::Bytes(1 << 32))
            .run()
            .is_ok()
    );
}

#[test]
fn command_line_values_follow_the_config_rules() {
    let d = tmp("cli");
    let cfg = d.join("small.toml");
    std::fs::write(&cfg, SMALL).expect("config");
    let run = |args: &[&str]| {
        Command::new(bin())
            .arg("run")
            .arg(&cfg)
            .arg("--out")
            .arg(d.join("out"))
            .args(args)
            .env("RUST_BACKTRACE", "1")
            .output()
            .expect("maces")
    };
    for (args, want) in [
        (&["--trials", "1000000000"][..], "1..=1000000"),
        (&["--threads", "100000"][..], "at most"),
        (&["--max-memory", "lots"][..], "not a size"),
    ] {
        let o = run(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} accepted");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(
            !err.contains("stack backtrace") && !err.contains("Backtrace"),
            "{err}"
        );
    }
    // `--json` with `--only` would print a line where JSON was asked for: refused.
    let o = Command::new(bin())
        .args(["bench", "--only", "cartpole", "--json"])
        .output()
        .expect("maces");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "--json with --only accepted");
    assert!(err.contains("--json") && err.contains("--only"), "{err}");
    assert!(
        o.stdout.is_empty(),
        "it ran: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn config_rules_added_by_hardening() {
    let refuse = |text: String, want: &str| {
        let e = Experiment::parse(&text).expect_err("refused");
        assert!(e.to_string().contains(want), "{want}: {e}");
    };
    refuse(
        format!("{SMALL}\n[[variants]]\nname = \"a\"\nbaseline = \"a\"\n"),
        "not compared with itself",
    );
    refuse(
        format!("{SMALL}[agent.per]\nalpha = 0.5\n"),
        "agent.prioritized = true",
    );
    refuse(
        format!("thesis = {{ source = \"T\", mean = nan }}\n{SMALL}"),
        "thesis.mean",
    );
    refuse(
        format!("thesis = {{ source = \"T\", std = -1.0 }}\n{SMALL}"),
        "thesis.std",
    );
    refuse(
        SMALL.replace(
            "name = \"hard\"",
            &format!("name = \"{}\"", "x".repeat(201)),
        ),
        "1 to 200",
    );
    refuse(
        SMALL.replace("hidden = [16, 8]", "network = \"nature_cnn\""),
        "\"nature_cnn\"",
    );
}

/// A results folder made by a real run, then edited by hand.
fn hostile_folder(tag: &str, edit: impl Fn(&mut serde_json::Value)) -> PathBuf {
    let d = tmp(tag);
    let exp = Experiment::parse(
        &(SMALL.to_string()
            + "[[variants]]\nname = \"base\"\n[[variants]]\nname = \"other\"\nbaseline = \"base\"\n"),
    )
    .expect("config");
    run_experiment(&exp, &opts(&d)).expect("run");
    let folder = d.join("hard");
    let mpath = folder.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&mpath).expect("manifest")).expect("json");
    edit(&mut m);
    std::fs::write(&mpath, serde_json::to_string(&m).expect("json")).expect("write");
    folder
}

#[test]
fn a_manifest_cannot_lead_the_report_outside_its_folder() {
    let folder = hostile_folder("escape", |m| {
        m["experiment"]["variants"][1]["name"] = "x/../../../ESCAPED".into();
    });
    // What the hostile name would read and write, were it used as a path.
    let outside = folder.join("x/../../../ESCAPED.jsonl");
    std::fs::write(&outside, "").ok();
    let loaded = maces::report::load_dir(&folder).expect("load");
    assert_eq!(
        loaded.experiment.variants.len(),
        1,
        "the bad variant is left out"
    );
    assert!(
        loaded
            .skipped
            .iter()
            .any(|s| s.contains("not a valid name")),
        "{:?}",
        loaded.skipped
    );
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    let files = maces::report::write_report(&folder, &loaded, &rows).expect("report");
    for f in files.plots.iter().chain([&files.markdown, &files.html]) {
        assert!(
            f.starts_with(&folder) && !f.to_string_lossy().contains(".."),
            "{}",
            f.display()
        );
    }
    let escaped_plots = folder
        .parent()
        .and_then(|p| p.parent())
        .map(|p| p.join("plots"));
    assert!(escaped_plots.is_none_or(|p| !p.join("compare-x").exists()));
    std::fs::remove_file(&outside).ok();
}

#[test]
fn user_strings_are_escaped_in_the_html_report() {
    let attack = "<script>alert(1)</script>\" onmouseover=\"alert(3)\" x=\"";
    let folder = hostile_folder("markup", |m| {
        m["experiment"]["variants"][1]["name"] = "q\" onmouseover=\"alert(3)\" x=\"".into();
        m["experiment"]["variants"][0]["thesis"] =
            serde_json::json!({ "source": attack, "mean": 1.0 });
    });
    let loaded = maces::report::load_dir(&folder).expect("load");
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    let files = maces::report::write_report(&folder, &loaded, &rows).expect("report");
    let html = std::fs::read_to_string(&files.html).expect("html");
    assert!(!html.contains("<script>alert"), "a script tag got through");
    assert!(
        !html.contains("onmouseover=\"alert"),
        "an attribute got through"
    );
    assert!(
        html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
        "the source is shown, escaped"
    );
    for svg in files
        .plots
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
    {
        let text = std::fs::read_to_string(svg).expect("svg");
        assert!(
            !text.contains("<script") && !text.contains("onmouseover"),
            "{}",
            svg.display()
        );
    }
}

#[test]
fn binary_garbage_in_a_results_file_is_skipped_line_by_line() {
    let folder = hostile_folder("garbage", |_| {});
    let file = folder.join("base.jsonl");
    let mut bytes = std::fs::read(&file).expect("lines");
    bytes.extend([0xff, 0xfe, b'\n', b'{', 0x80, b'\n', b'x', b'\n']);
    std::fs::write(&file, bytes).expect("write");
    let loaded = maces::report::load_dir(&folder).expect("load");
    assert_eq!(loaded.results.len(), 8, "every valid line is kept");
    let notes = loaded.skipped.join("\n");
    assert!(
        notes.contains("unreadable") && notes.contains("not a trial result"),
        "{notes}"
    );
}

#[test]
fn a_finished_run_leaves_no_lock_and_more_trials_extend_it() {
    let d = tmp("extend");
    let exp = Experiment::parse(SMALL).expect("config");
    run_experiment(&exp, &opts(&d)).expect("4 trials");
    let folder = d.join("hard");
    assert!(!folder.join(".lock").exists(), "the lock goes with the run");
    let four = common::untimed_lines(&folder);
    let mut more = exp.clone();
    more.set_trials(7).expect("7 trials");
    let mut o = opts(&d);
    o.resume = true;
    let seven = run_experiment(&more, &o).expect("adding trials to a finished run");
    assert_eq!(seven.len(), 7);
    let extended = common::untimed_lines(&folder);
    assert_eq!(
        &extended[..4],
        &four[..],
        "the first four trials are kept as they were"
    );
    let fresh = tmp("seven");
    run_experiment(&more, &opts(&fresh)).expect("7 trials at once");
    assert_eq!(
        extended,
        common::untimed_lines(&fresh.join("hard")),
        "the same as one run of 7"
    );
    // A real change is still refused.
    let mut other = more.clone();
    other.seed = 4;
    let e = run_experiment(&other, &o).expect_err("another seed");
    assert!(e.to_string().contains("different config"), "{e}");
}

#[test]
fn lines_that_are_not_results_are_kept_aside_not_deleted() {
    let d = tmp("rejected");
    let exp = Experiment::parse(SMALL).expect("config");
    run_experiment(&exp, &opts(&d)).expect("run");
    let path = d.join("hard/default.jsonl");
    let mut text = std::fs::read_to_string(&path).expect("lines");
    text.push_str("{\"this is\": \"not a result\"}\n{\"cut by a crash");
    std::fs::write(&path, &text).expect("write");
    let mut o = opts(&d);
    o.resume = true;
    let back = run_experiment(&exp, &o).expect("resume");
    assert_eq!(back.len(), 4);
    let kept = std::fs::read_to_string(d.join("hard/default.rejected.jsonl")).expect("kept lines");
    assert_eq!(kept, "{\"this is\": \"not a result\"}\n{\"cut by a crash\n");
    assert_eq!(
        std::fs::read_to_string(&path)
            .expect("lines")
            .lines()
            .count(),
        4
    );
}

#[test]
fn a_run_refused_before_it_starts_leaves_nothing() {
    let d = tmp("refused");
    let text = SMALL.replace("id = \"CartPole-v0\"", "id = \"gymnasium:CartPole-v1\"");
    let exp = Experiment::parse(&text).expect("config");
    let e = run_experiment(&exp, &opts(&d)).expect_err("needs Python");
    assert!(
        format!("{e}").contains("Python") || format!("{e:?}").contains("Python"),
        "{e:?}"
    );
    assert!(
        !d.join("hard").exists(),
        "no folder, manifest, lock or empty lines left"
    );
}

#[test]
fn the_address_space_limit_bounds_the_memory_estimate() {
    let d = tmp("ulimit");
    let cfg = d.join("big.toml");
    std::fs::write(
        &cfg,
        SMALL
            .replace("buffer_size = 5000", "buffer_size = 100000000")
            .replace("trials = 4", "trials = 2"),
    )
    .expect("config");
    // 3 GB of address space; the run's own estimate is about 8.8 GB.
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 3000000 && exec {} run {} --out {} --quiet --threads 2",
            bin(),
            cfg.display(),
            d.join("out").display()
        ))
        .output()
        .expect("sh");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "refused: {err}");
    assert_eq!(out.status.code(), Some(1), "an error, not an abort: {err}");
    assert!(err.contains("address-space limit"), "{err}");
    assert!(!d.join("out/hard").exists(), "nothing left behind");
}
