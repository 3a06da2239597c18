//! Golden results are **change detectors, not correctness checks**: they hold a run's result
//! lines as an earlier version of maces produced them, so that a refactoring that was meant
//! to change nothing is seen to change nothing, bit for bit. They say nothing about whether
//! those lines are right (the conformance and learning tests do); a change that is meant to
//! alter results (a new kernel, a fixed bug) re-records them, and the note says why.
//!
//! Result lines recorded before the library seam was cut (maces 0.1.0 at
//! commit 8cc02b9, `maces run … --trials N`) must come out bit-identical, timing aside.
//! Table 6.4-small's lines were re-recorded when its config moved to the original mission's
//! room, the 1000-command quota and batch 16 every step (issue 13): trial 0 of
//! `maces reproduce table-6.4-small`. Table 6.1's and 6.2's lines were re-recorded when the
//! MLP kernels took fused multiply-adds (issue 14; `maces run … --trials 2`, the variants
//! below), which changes the last bits of every result; the README's tables were re-run.
//! Table 6.4-small's lines were re-recorded again when the CNN's products moved to the
//! AVX-512 tap kernels (issue 14, `nn::shifted`; `maces run experiments/table-6.4-small.toml
//! --trials 1 --variant dqn --variant dqn-pr-prioritized-focused-es`): they hold on CPUs
//! with AVX-512F. On other CPUs the CNN runs on gemm, whose lines are in
//! `table-6.4-small.gemm.jsonl`, recorded the same way at commit 804714c on an AMD EPYC
//! without AVX-512F.
use maces::experiment::{Experiment, TrialResult};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn golden(name: &str) -> Vec<TrialResult> {
    let text = std::fs::read_to_string(root().join("tests/golden").join(format!("{name}.jsonl")))
        .expect("golden file");
    let mut v: Vec<TrialResult> = text
        .lines()
        .map(|l| serde_json::from_str::<TrialResult>(l).expect("golden line"))
        .map(|r| r.without_timing())
        .collect();
    v.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    v
}

/// Runs `variants` (all when empty) of a shipped config with `trials` trials, in memory.
fn run(name: &str, trials: usize, variants: &[&str]) -> Vec<TrialResult> {
    let text = std::fs::read_to_string(root().join("experiments").join(format!("{name}.toml")))
        .expect("shipped config");
    let mut exp = Experiment::parse(&text).expect("config");
    exp.variants.iter_mut().for_each(|v| v.trials = trials);
    let names: Vec<String> = variants.iter().map(|s| s.to_string()).collect();
    let out = maces::experiment::Runner::new(&exp)
        .variants(&names)
        .threads(2)
        .run()
        .expect("run");
    let mut v: Vec<TrialResult> = out.iter().map(TrialResult::without_timing).collect();
    v.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    v
}

fn assert_same(name: &str, got: Vec<TrialResult>) {
    let want = golden(name);
    assert_eq!(got.len(), want.len(), "{name}: number of result lines");
    for (g, w) in got.iter().zip(&want) {
        // The lines were recorded before they carried `episode_steps`: that field is
        // checked against `steps` and the episodes here, and left out of the comparison.
        assert_eq!(
            g.episode_steps.len(),
            g.episodes,
            "{name}: one step count per episode"
        );
        assert_eq!(
            g.episode_steps.last().copied(),
            Some(g.steps),
            "{name}: the last is the total"
        );
        assert!(
            g.episode_steps.windows(2).all(|p| p[0] < p[1]),
            "{name}: steps increase"
        );
        let g = &TrialResult {
            episode_steps: w.episode_steps.clone(),
            ..g.clone()
        };
        assert!(
            g == w,
            "{name}: {} trial {} agent {} differs from the recorded line",
            w.variant,
            w.trial,
            w.agent
        );
    }
}

#[test]
fn table_6_1_two_trials_per_variant_is_unchanged() {
    assert_same("table-6.1", run("table-6.1", 2, &[]));
}

#[test]
fn table_6_2_one_to_three_agents_is_unchanged() {
    let v = ["focused-1-agents", "focused-2-agents", "focused-3-agents"];
    assert_same("table-6.2", run("table-6.2", 2, &v));
}

/// The CNN's kernels depend on the CPU (`nn::shifted` on AVX-512F, gemm elsewhere, whose own
/// kernels differ between instruction sets), and so do the last bits of a CNN trial: each
/// path has its own record, made on a CPU with AVX-512F and on one with AVX2 and FMA only.
fn cnn_golden() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        return "table-6.4-small";
    }
    "table-6.4-small.gemm"
}

#[test]
#[cfg_attr(
    not(all(
        target_arch = "x86_64",
        any(
            target_feature = "avx512f",
            all(target_feature = "avx2", target_feature = "fma")
        )
    )),
    ignore = "the CNN lines were recorded with AVX-512F and with AVX2+FMA kernels only"
)]
fn table_6_4_small_one_trial_is_unchanged() {
    let v = ["dqn", "dqn-pr-prioritized-focused-es"];
    assert_same(cnn_golden(), run("table-6.4-small", 1, &v));
}
