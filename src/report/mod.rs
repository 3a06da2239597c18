//! Reports: the thesis-style summary table (terminal and Markdown), with improvement and
//! K-S p-value against each variant's baseline and the thesis's figures beside ours.
//!
//! Invariant: a report is computed from result lines alone (plus the config naming
//! baselines), so `maces report` on a folder gives what `maces run` printed.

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
    /// The thesis's figures.
    pub thesis: Option<ThesisRow>,
}

fn etcs(rs: &[&TrialResult]) -> Vec<f64> {
    rs.iter().map(|r| r.etc as f64).collect()
}

/// Summary rows in the experiment's variant order (variants without results are left out).
pub fn rows(exp: &Experiment, results: &[TrialResult]) -> Vec<Row> {
    let of = |name: &str| -> Vec<&TrialResult> {
        results.iter().filter(|r| r.variant == name).collect()
    };
    let mut out = Vec::new();
    for v in &exp.variants {
        let rs = of(&v.name);
        if rs.is_empty() {
            continue;
        }
        let x = etcs(&rs);
        let etc = Summary::of(&x);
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
            mean_steps: rs.iter().map(|r| r.mean_steps()).sum::<f64>() / rs.len() as f64,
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
            etc,
        });
    }
    out
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.prec$}"))
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:+.1}%"))
}

fn pval(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.2e}"))
}

/// The table for a terminal; thesis figures on an indented line below each of our rows.
pub fn terminal_table(rows: &[Row]) -> String {
    let w = rows
        .iter()
        .map(|r| r.variant.len())
        .max()
        .unwrap_or(7)
        .max(7);
    let mut s = format!(
        "{:<w$} {:>3} {:>4} {:>4} {:>8} {:>8} {:>7} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8}\n",
        "variant",
        "ag",
        "n",
        "fail",
        "ETC mean",
        "std",
        "median",
        "q1",
        "q3",
        "improv",
        "K-S p",
        "steps/ep",
        "s/trial"
    );
    for r in rows {
        let e = &r.etc;
        s.push_str(&format!(
            "{:<w$} {:>3} {:>4} {:>4} {:>8.2} {:>8.2} {:>7.1} {:>6.1} {:>6.1} {:>8} {:>8} {:>8.1} {:>8.3}\n",
            r.variant,
            r.agents,
            e.n,
            r.failures,
            e.mean,
            e.std,
            e.median,
            e.q1,
            e.q3,
            pct(r.improvement),
            pval(r.ks_p),
            r.mean_steps,
            r.wall_per_trial
        ));
        if let Some(t) = &r.thesis {
            let imp = match (&r.baseline, t.mean) {
                (Some(b), Some(m)) => rows
                    .iter()
                    .find(|x| &x.variant == b)
                    .and_then(|x| x.thesis.as_ref())
                    .and_then(|bt| bt.mean)
                    .map(|bm| improvement_pct(bm, m)),
                _ => None,
            };
            s.push_str(&format!(
                "{:<w$} {:>3} {:>4} {:>4} {:>8} {:>8} {:>7} {:>6} {:>6} {:>8}\n",
                format!("  thesis ({})", t.source),
                "",
                "",
                t.failures.map_or("–".into(), |f| f.to_string()),
                opt(t.mean, 2),
                opt(t.std, 2),
                opt(t.median, 0),
                opt(t.q1, 0),
                opt(t.q3, 0),
                pct(imp),
            ));
        }
    }
    s
}

/// The same table in Markdown.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| variant | agents | n | failures | ETC mean | std | median | q1 | q3 | improvement | K-S p | thesis mean | thesis std | thesis failures |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let e = &r.etc;
        let t = r.thesis.as_ref();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} | {} |\n",
            r.variant,
            r.agents,
            e.n,
            r.failures,
            e.mean,
            e.std,
            e.median,
            e.q1,
            e.q3,
            pct(r.improvement),
            pval(r.ks_p),
            opt(t.and_then(|t| t.mean), 2),
            opt(t.and_then(|t| t.std), 2),
            t.and_then(|t| t.failures).map_or("–".into(), |f| f.to_string()),
        ));
    }
    s
}

/// Errors loading a results folder.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The folder or its manifest cannot be read.
    #[error("{path}: {message}")]
    Folder {
        /// Path.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// A results folder read back: its experiment, the valid results, and what was skipped.
#[derive(Debug)]
pub struct LoadedDir {
    /// The experiment from `manifest.json`.
    pub experiment: Experiment,
    /// Valid result lines of the experiment's variants, sorted.
    pub results: Vec<TrialResult>,
    /// One line per thing skipped (bad lines, missing variants, foreign results).
    pub skipped: Vec<String>,
}

/// Reads `dir/manifest.json` and every `dir/<variant>.jsonl`, without modifying anything.
pub fn load_dir(dir: &std::path::Path) -> Result<LoadedDir, ReportError> {
    let mpath = dir.join("manifest.json");
    let folder = |message: String| ReportError::Folder {
        path: mpath.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(&mpath).map_err(|e| {
        folder(format!(
            "cannot read the manifest ({e}); is this a maces results folder?"
        ))
    })?;
    let manifest: crate::experiment::results::Manifest =
        serde_json::from_str(&text).map_err(|e| folder(format!("not a maces manifest: {e}")))?;
    let exp = manifest.experiment;
    let mut results = Vec::new();
    let mut skipped = Vec::new();
    for v in &exp.variants {
        let path = dir.join(format!("{}.jsonl", v.name));
        let Ok(bytes) = std::fs::read(&path) else {
            skipped.push(format!(
                "variant `{}`: no results file {}",
                v.name,
                path.display()
            ));
            continue;
        };
        let loaded = crate::experiment::results::parse_lines(&bytes, &path);
        skipped.extend(loaded.skipped);
        let mut per_trial = std::collections::BTreeMap::<usize, usize>::new();
        for r in &loaded.results {
            *per_trial.entry(r.trial).or_default() += 1;
        }
        for r in loaded.results {
            if r.variant != v.name || r.experiment_seed != exp.seed {
                skipped.push(format!(
                    "{}: trial {} agent {} belongs to variant `{}` seed {}, not this experiment (`{}`, seed {})",
                    path.display(),
                    r.trial,
                    r.agent,
                    r.variant,
                    r.experiment_seed,
                    v.name,
                    exp.seed
                ));
            } else if per_trial[&r.trial] != v.agents {
                skipped.push(format!(
                    "{}: trial {} has {} of {} agent lines (unfinished)",
                    path.display(),
                    r.trial,
                    per_trial[&r.trial],
                    v.agents
                ));
            } else {
                results.push(r);
            }
        }
    }
    skipped.dedup();
    results.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    Ok(LoadedDir {
        experiment: exp,
        results,
        skipped,
    })
}
