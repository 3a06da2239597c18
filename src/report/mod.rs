//! Reports: the thesis-style summary table (terminal and Markdown), with improvement and
//! K-S p-value against each variant's baseline and the thesis's figures beside ours.
//!
//! Invariant: a report is computed from result lines alone (plus the config naming
//! baselines), so `maces report` on a folder gives what `maces run` printed.

pub mod aggregate;
mod load;
mod peer;
pub(crate) mod plots;
mod sweep;
pub mod table;
pub mod teams;
mod write;

use table::{pct, pval};

use crate::experiment::{Experiment, ThesisRow, TrialResult};
use crate::stats::{Alternative, Method, Summary, improvement_pct, ks_2samp};

/// One row of the summary table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    /// Variant name.
    pub variant: String,
    /// Agents per trial.
    pub agents: usize,
    /// ETC summary over all samples (one per agent per trial).
    pub etc: Summary,
    /// Samples with `solved: false`.
    pub failures: usize,
    /// Mean episode length.
    pub mean_steps: f64,
    /// Mean wall seconds per trial.
    pub wall_per_trial: f64,
    /// Mean experiences received per agent.
    pub received: f64,
    /// Baseline variant, if any.
    pub baseline: Option<String>,
    /// Improvement of mean ETC over the baseline, %.
    pub improvement: Option<f64>,
    /// Two-sided two-sample K-S p-value against the baseline (scipy's `auto` method).
    pub ks_p: Option<f64>,
    /// 95 % bootstrap interval of the mean ETC (10 000 resamples, seeded).
    pub ci_mean: (f64, f64),
    /// 95 % bootstrap interval of the median ETC.
    pub ci_median: (f64, f64),
    /// The thesis's figures.
    pub thesis: Option<ThesisRow>,
}

/// Bootstrap resamples for the confidence intervals.
pub(crate) const BOOTSTRAP: usize = 10_000;

/// What the summary table reads of a result line: a full [`TrialResult`] or a
/// [`ResultSummary`] read back from disk.
pub trait ResultLine {
    /// The summary fields.
    fn summary(&self) -> ResultSummary;
}

impl ResultLine for TrialResult {
    fn summary(&self) -> ResultSummary {
        ResultSummary::from(self)
    }
}

impl ResultLine for ResultSummary {
    fn summary(&self) -> ResultSummary {
        self.clone()
    }
}

fn etcs(rs: &[ResultSummary]) -> Vec<f64> {
    rs.iter().map(|r| r.etc as f64).collect()
}

/// Summary rows in the experiment's variant order (variants without results are left out).
pub fn rows<R: ResultLine>(exp: &Experiment, results: &[R]) -> Vec<Row> {
    // A team's members are rows of their own.
    let exp = &teams::split_teams(exp);
    let all: Vec<ResultSummary> = results.iter().map(|r| r.summary().regrouped()).collect();
    let of = |name: &str| -> Vec<ResultSummary> {
        all.iter().filter(|r| r.variant == name).cloned().collect()
    };
    let mut out = Vec::new();
    for v in &exp.variants {
        let rs = of(&v.name);
        if rs.is_empty() {
            continue;
        }
        let x = etcs(&rs);
        let etc = Summary::of(&x);
        // One fixed seed per variant name, so a report is the same every time it is built.
        let seed = v
            .name
            .bytes()
            .fold(0xB007u64, |h, b| crate::rng::splitmix64(h ^ u64::from(b)));
        let ci_mean = crate::stats::bootstrap_ci(
            &x,
            crate::stats::mean,
            0.95,
            BOOTSTRAP,
            &mut crate::rng::Rng::new(seed),
        );
        let median = |v: &[f64]| crate::stats::quantile(v, 0.5);
        let ci_median = crate::stats::bootstrap_ci(
            &x,
            median,
            0.95,
            BOOTSTRAP,
            &mut crate::rng::Rng::new(seed ^ 1),
        );
        let (improvement, ks_p) = match v.baseline.as_deref().map(of) {
            Some(b) if !b.is_empty() => {
                let y = etcs(&b);
                let base = Summary::of(&y);
                let p = ks_2samp(&y, &x, Alternative::TwoSided, Method::Auto)
                    .map(|r| r.pvalue)
                    .ok();
                (Some(improvement_pct(base.mean, etc.mean)), p)
            }
            _ => (None, None),
        };
        let trials = rs
            .iter()
            .map(|r| r.trial)
            .collect::<std::collections::BTreeSet<_>>()
            .len()
            .max(1);
        out.push(Row {
            variant: v.name.clone(),
            agents: v.agents,
            failures: rs.iter().filter(|r| !r.solved).count(),
            mean_steps: rs
                .iter()
                .map(|r| r.steps as f64 / r.episodes.max(1) as f64)
                .sum::<f64>()
                / rs.len() as f64,
            wall_per_trial: rs.iter().map(|r| r.wall_s / v.agents as f64).sum::<f64>()
                / trials as f64,
            received: rs
                .iter()
                .map(|r| r.experiences_received as f64)
                .sum::<f64>()
                / rs.len() as f64,
            baseline: v.baseline.clone(),
            improvement,
            ks_p,
            thesis: v.thesis.clone(),
            ci_mean,
            ci_median,
            etc,
        });
    }
    out
}

/// The summary table for a terminal; thesis figures on an indented line below our rows.
pub fn terminal_table(rows: &[Row]) -> String {
    table::summary(rows).terminal()
}

/// The summary table in Markdown.
pub fn markdown_table(rows: &[Row]) -> String {
    table::summary(rows).markdown()
}

/// Errors loading a results folder.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The folder, its manifest or a report file cannot be read or written.
    #[error("{}: {message}", path.display())]
    Folder {
        /// Path.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
}

pub use load::{LoadedDir, ResultSummary, RewardCurve, STEP_POINTS, StepCurve, load_dir};
pub use peer::{PeerRuns, parse_peer_arg, peer_table, read_peer};
pub use sweep::sweep_table;
pub use write::{CURVE_HORIZON, ReportFiles, write_report};

/// Two result sets side by side: for each variant name present in both, both summaries
/// and the K-S p-value between them.
pub fn compare_table(a: &LoadedDir, b: &LoadedDir) -> String {
    let ra = rows(&a.experiment, &a.results);
    let rb = rows(&b.experiment, &b.results);
    let w = ra.iter().map(|r| r.variant.len()).max().unwrap_or(7).max(7);
    let mut s = format!(
        "A = {} (seed {}), B = {} (seed {})\n{:<w$} {:>5} {:>9} {:>8} {:>5}   {:>5} {:>9} {:>8} {:>5}   {:>8} {:>9}\n",
        a.experiment.name,
        a.experiment.seed,
        b.experiment.name,
        b.experiment.seed,
        "variant",
        "A n",
        "A mean",
        "A std",
        "fail",
        "B n",
        "B mean",
        "B std",
        "fail",
        "B vs A",
        "K-S p"
    );
    let mut unmatched = Vec::new();
    for x in &ra {
        let Some(y) = rb.iter().find(|y| y.variant == x.variant) else {
            unmatched.push(format!("{} (only in A)", x.variant));
            continue;
        };
        let ex: Vec<f64> = a
            .results
            .iter()
            .filter(|r| r.variant == x.variant)
            .map(|r| r.etc as f64)
            .collect();
        let ey: Vec<f64> = b
            .results
            .iter()
            .filter(|r| r.variant == y.variant)
            .map(|r| r.etc as f64)
            .collect();
        let p = ks_2samp(&ex, &ey, Alternative::TwoSided, Method::Auto)
            .map(|r| r.pvalue)
            .ok();
        s.push_str(&format!(
            "{:<w$} {:>5} {:>9.2} {:>8.2} {:>5}   {:>5} {:>9.2} {:>8.2} {:>5}   {:>8} {:>9}\n",
            x.variant,
            x.etc.n,
            x.etc.mean,
            x.etc.std,
            x.failures,
            y.etc.n,
            y.etc.mean,
            y.etc.std,
            y.failures,
            pct(Some(improvement_pct(x.etc.mean, y.etc.mean))),
            pval(p)
        ));
    }
    unmatched.extend(
        rb.iter()
            .filter(|y| !ra.iter().any(|x| x.variant == y.variant))
            .map(|y| format!("{} (only in B)", y.variant)),
    );
    if !unmatched.is_empty() {
        s.push_str(&format!("not paired: {}\n", unmatched.join(", ")));
    }
    s
}

/// Flattens a TOML table into dotted keys and values.
fn flatten(prefix: &str, t: &toml::Table, out: &mut std::collections::BTreeMap<String, String>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) => flatten(&key, sub, out),
            other => {
                out.insert(key, other.to_string());
            }
        }
    }
}

/// Each variant's keys as `maces check` writes them, by variant name.
fn variant_keys(
    exp: &Experiment,
) -> std::collections::BTreeMap<String, std::collections::BTreeMap<String, String>> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(text) = exp.to_toml() else {
        return out;
    };
    let Ok(table) = text.parse::<toml::Table>() else {
        return out;
    };
    let Some(toml::Value::Array(vs)) = table.get("variants") else {
        return out;
    };
    for v in vs {
        if let toml::Value::Table(t) = v {
            let mut keys = std::collections::BTreeMap::new();
            flatten("", t, &mut keys);
            let name = keys.get("name").cloned().unwrap_or_default();
            keys.remove("name");
            out.insert(name.trim_matches('"').to_string(), keys);
        }
    }
    out
}

/// How the configs of two experiments differ, one line per variant present in both whose
/// keys differ (trial counts aside), plus a line when the experiment seeds differ.
pub fn config_differences(a: &Experiment, b: &Experiment) -> Vec<String> {
    let mut out = Vec::new();
    if a.seed != b.seed {
        out.push(format!(
            "experiment seeds differ: A {}, B {}",
            a.seed, b.seed
        ));
    }
    let (ka, kb) = (variant_keys(a), variant_keys(b));
    for (name, x) in &ka {
        let Some(y) = kb.get(name) else { continue };
        let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
        let diffs: Vec<String> = keys
            .into_iter()
            .filter(|k| k.as_str() != "trials" && x.get(*k) != y.get(*k))
            .map(|k| {
                let show = |m: &std::collections::BTreeMap<String, String>| {
                    m.get(k).cloned().unwrap_or_else(|| "(unset)".into())
                };
                format!("{k} = {} vs {}", show(x), show(y))
            })
            .collect();
        if !diffs.is_empty() {
            out.push(format!("variant `{name}` differs: {}", diffs.join(", ")));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_differences_name_the_keys() {
        let text = "name = \"c\"\nseed = 1\ntrials = 3\nenv.id = \"CartPole-v0\"\n\
                    goal = { window = 2, bound = 10.0, max_episodes = 5 }\n\
                    agent = { hidden = [8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 100, \
                    eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 100 }\n";
        let a = Experiment::parse(text).expect("a");
        let b = Experiment::parse(
            &text
                .replace("lr = 1e-3", "lr = 5e-4")
                .replace("trials = 3", "trials = 9"),
        )
        .expect("b");
        assert!(config_differences(&a, &a).is_empty());
        let d = config_differences(&a, &b);
        assert_eq!(d.len(), 1, "{d:?}");
        assert!(
            d[0].contains("agent.lr = 0.001 vs 0.0005") && !d[0].contains("trials"),
            "{d:?}"
        );
    }
}
