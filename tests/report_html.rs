//! The report: built from a results folder (bad lines skipped and listed), rendered by
//! headless Chromium with no console errors, a screenshot kept in target/test-output.

mod common;

use maces::experiment::{Experiment, RunOptions, run_experiment};
use std::path::{Path, PathBuf};
use std::process::Command;

const CFG: &str = concat!(
    r#"
name = "rep"
seed = 3
trials = 6
[goal]
window = 5
bound = 60.0
max_episodes = 60
"#,
    cartpole_env_and_agent!(),
    r#"[[variants]]
name = "dqn"
thesis = { source = "Table 6.1", mean = 317.65, std = 176.64, failures = 0 }
[[variants]]
name = "focused"
baseline = "dqn"
agents = 2
trials = 3
sharing.method = "focused"
[[variants]]
name = "never-run"
"#
);

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("maces-report-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn make_results(out: &Path) -> PathBuf {
    let exp = Experiment::parse(CFG).expect("config");
    let o = RunOptions {
        threads: 2,
        out: out.to_path_buf(),
        resume: false,
        variants: vec!["dqn".into(), "focused".into()],
        tensorboard: None,
        ..RunOptions::default()
    };
    run_experiment(&exp, &o).expect("run");
    out.join("rep")
}

#[test]
fn report_skips_bad_input_and_says_so() {
    let out = tmp("bad");
    let dir = make_results(&out);
    // A truncated last line, a line from another experiment, and a missing variant file.
    let f = dir.join("dqn.jsonl");
    let mut text = std::fs::read_to_string(&f).expect("read");
    let first = text.lines().next().expect("a line").to_string();
    text.push_str(&first.replace("\"experiment_seed\":3", "\"experiment_seed\":4"));
    text.push('\n');
    text.push_str(&first[..first.len() / 2]);
    std::fs::write(&f, text).expect("write");
    let loaded = maces::report::load_dir(&dir).expect("load");
    assert_eq!(loaded.results.len(), 6 + 6, "the valid lines are kept");
    let notes = loaded.skipped.join("\n");
    assert!(
        notes.contains("never-run") && notes.contains("no results file"),
        "{notes}"
    );
    assert!(notes.contains("seed 4"), "{notes}");
    assert!(notes.contains("not a trial result"), "{notes}");
    let files = maces::report::write_report(
        &dir,
        &loaded,
        &maces::report::rows(&loaded.experiment, &loaded.results),
    )
    .expect("report");
    let md = std::fs::read_to_string(&files.markdown).expect("md");
    assert!(md.contains("## Skipped") && md.contains("never-run"));
    // Not a results folder: a clear error.
    let e = maces::report::load_dir(&out).expect_err("no manifest");
    assert!(e.to_string().contains("manifest"), "{e}");
    std::fs::remove_dir_all(&out).ok();
}

fn chromium() -> String {
    let found = |c: &str| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !found("chromium") {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/ensure-chromium.sh");
        let st = Command::new("bash")
            .arg(&script)
            .status()
            .expect("run ensure-chromium.sh");
        assert!(
            st.success(),
            "could not install chromium with {}",
            script.display()
        );
    }
    "chromium".to_string()
}

#[test]
fn html_report_renders_in_headless_chromium() {
    let out = tmp("html");
    let dir = make_results(&out);
    let loaded = maces::report::load_dir(&dir).expect("load");
    let files = maces::report::write_report(
        &dir,
        &loaded,
        &maces::report::rows(&loaded.experiment, &loaded.results),
    )
    .expect("report");
    let html = std::fs::read_to_string(&files.html).expect("html");
    assert!(
        html.contains("<svg") && html.contains("<table") && html.contains("thesis (Table 6.1)")
    );
    assert!(
        !html.contains("src=\"http"),
        "the page must be self-contained"
    );
    for p in &files.plots {
        assert!(
            std::fs::metadata(p).expect("plot file").len() > 1000,
            "{}",
            p.display()
        );
    }
    let chrome = chromium();
    let profile = out.join("profile");
    let shot_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-output");
    std::fs::create_dir_all(&shot_dir).expect("output dir");
    let shot = shot_dir.join("report-screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let url = format!("file://{}", files.html.display());
    let base = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--enable-logging=stderr",
        "--v=0",
    ];
    let run = Command::new(&chrome)
        .args(base)
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=800,3000")
        .arg(&url)
        .output()
        .expect("start chromium");
    let log = String::from_utf8_lossy(&run.stderr).to_string();
    assert!(run.status.success(), "chromium failed: {log}");
    let meta = std::fs::metadata(&shot).expect("screenshot written");
    assert!(
        meta.len() > 20_000,
        "screenshot too small: {} bytes",
        meta.len()
    );
    let console_errors: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("CONSOLE") || l.contains("Uncaught") || l.contains("Refused to"))
        .collect();
    assert!(
        console_errors.is_empty(),
        "console errors: {console_errors:?}"
    );
    // The DOM Chromium built holds the table and every figure.
    let dom = Command::new(&chrome)
        .args(base)
        .arg(format!(
            "--user-data-dir={}",
            out.join("profile2").display()
        ))
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .expect("dump dom");
    let dom = String::from_utf8_lossy(&dom.stdout);
    assert!(dom.contains("<table"), "no table in the rendered DOM");
    assert!(
        dom.matches("<figure").count() >= 3,
        "figures missing from the rendered DOM"
    );
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_single_variant_report_has_its_plots_and_markdown_shows_names_as_written() {
    let out = tmp("single");
    let text = CFG
        .split("[[variants]]")
        .next()
        .expect("shared keys")
        .replace("name = \"rep\"", "name = \"one_of_a_kind\"")
        .replace("trials = 6", "trials = 3");
    let exp =
        Experiment::parse(&format!("{text}[[variants]]\nname = \"dqn_plain\"\n")).expect("config");
    let o = RunOptions {
        threads: 2,
        out: out.clone(),
        ..RunOptions::default()
    };
    run_experiment(&exp, &o).expect("run");
    let dir = out.join("one_of_a_kind");
    let loaded = maces::report::load_dir(&dir).expect("load");
    let files = maces::report::write_report(
        &dir,
        &loaded,
        &maces::report::rows(&loaded.experiment, &loaded.results),
    )
    .expect("report");
    let stems: Vec<String> = files
        .plots
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    assert!(
        stems.iter().any(|s| s.starts_with("rewards-")),
        "a learning curve: {stems:?}"
    );
    assert!(
        stems.iter().any(|s| s == "etc-dqn_plain"),
        "an ETC histogram: {stems:?}"
    );
    assert!(
        stems.iter().any(|s| s == "steps-dqn_plain"),
        "reward against env steps: {stems:?}"
    );
    let svg = std::fs::read_to_string(dir.join("plots").join("steps-dqn_plain.svg")).expect("svg");
    assert!(svg.contains("env steps"), "its x axis counts env steps");
    assert!(
        stems.iter().any(|s| s == "profile-final-returns"),
        "a performance profile: {stems:?}"
    );
    let md = std::fs::read_to_string(&files.markdown).expect("md");
    assert!(
        md.starts_with("# one\\_of\\_a\\_kind\n"),
        "{}",
        &md[..60.min(md.len())]
    );
    assert!(
        md.contains("dqn\\_plain") && !md.contains(" dqn_plain "),
        "{md}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// Another library's runs beside the variants: the variant's own episode rewards given back
/// as a peer must be indistinguishable (D = 0, p = 1); runs that all end above every
/// variant run are separated completely (D = 1), with the exact p of two disjoint samples,
/// 2 / C(12, 6); the final means are the last `goal.window` = 5 episodes.
#[test]
fn peers_are_drawn_and_tested_beside_the_variants() {
    let out = tmp("peer");
    let dir = make_results(&out);
    let runs: Vec<Vec<f64>> = std::fs::read_to_string(dir.join("dqn.jsonl"))
        .expect("read")
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json");
            v["episode_rewards"]
                .as_array()
                .expect("rewards")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        })
        .collect();
    assert_eq!(runs.len(), 6);
    let by_hand: Vec<f64> = runs
        .iter()
        .map(|r| r[r.len().saturating_sub(5)..].iter().sum::<f64>() / r.len().min(5) as f64)
        .collect();
    let same = out.join("same.json");
    std::fs::write(&same, serde_json::json!({ "runs": runs.iter().map(|r| serde_json::json!({"returns": r})).collect::<Vec<_>>() }).to_string()).expect("write");
    let high = out.join("high.json");
    let above: Vec<Vec<f64>> = (0..6).map(|k| vec![1000.0 + k as f64; 7]).collect();
    std::fs::write(&high, serde_json::to_string(&above).expect("json")).expect("write");
    let mut loaded = maces::report::load_dir(&dir).expect("load");
    let mut finals = loaded.finals["dqn"].clone();
    let mut want = by_hand.clone();
    finals.sort_by(f64::total_cmp);
    want.sort_by(f64::total_cmp);
    assert_eq!(
        finals, want,
        "final means are the last 5 episodes of each run"
    );
    for (label, p) in [("twin", &same), ("high", &high)] {
        loaded.add_peer(maces::report::read_peer(label, p).expect("peer"));
    }
    let t = maces::report::peer_table(&loaded).expect("a table with peers");
    let row = |series: &str, against: &str| {
        t.rows
            .iter()
            .find(|r| r.cells[0] == series && r.cells[5] == against)
            .unwrap_or_else(|| panic!("no row {series} vs {against}"))
            .cells
            .clone()
    };
    assert_eq!(
        row("twin", "dqn")[6..],
        ["0.00".to_string(), "1.000".into()]
    );
    let c = 2.0 / 924.0;
    assert_eq!(
        row("high", "dqn")[6..],
        ["1.00".to_string(), format!("{c:.3}")]
    );
    assert_eq!(row("high", "dqn")[2], "1002.5", "mean of 1000..1005");
    // Two-agent variant: its 3 trials × 2 agents are 6 runs.
    assert_eq!(row("focused", "–")[1], "6");
    let files = maces::report::write_report(
        &dir,
        &loaded,
        &maces::report::rows(&loaded.experiment, &loaded.results),
    )
    .expect("report");
    let md = std::fs::read_to_string(&files.markdown).expect("md");
    assert!(
        md.contains("## Beside other libraries") && md.contains("rewards-peers"),
        "{md}"
    );
    assert!(files.plots.iter().any(|p| p.ends_with("rewards-peers.svg")));
    let e = maces::report::read_peer("x", &out.join("absent.json")).expect_err("missing");
    assert!(e.to_string().contains("absent.json"), "{e}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_report_of_some_variants_shows_only_them_and_an_unknown_one_is_named() {
    let out = tmp("some");
    let dir = make_results(&out);
    let part = out.join("focused-only");
    let o = Command::new(env!("CARGO_BIN_EXE_maces"))
        .arg("report")
        .arg(&dir)
        .args(["--variant", "focused", "--out"])
        .arg(&part)
        .output()
        .expect("maces report");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(part.join("report.md")).expect("the report of the set");
    assert!(md.contains("| focused |"), "{md}");
    assert!(!md.contains("| dqn |"), "dqn is not in the set: {md}");
    assert!(md.contains("## Aggregate final returns"), "{md}");
    assert!(
        !dir.join("report.md").exists(),
        "the full folder is left alone"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_maces"))
        .arg("report")
        .arg(&dir)
        .args(["--variant", "nope"])
        .output()
        .expect("maces report");
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{said}");
    assert!(
        said.contains("no variant named `nope`") && said.contains("dqn, focused"),
        "{said}"
    );
    std::fs::remove_dir_all(&out).ok();
}
