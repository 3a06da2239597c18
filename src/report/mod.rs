//! Reports: the thesis-style summary table (terminal and Markdown), with improvement and
//! K-S p-value against each variant's baseline and the thesis's figures beside ours.
//!
//! Invariant: a report is computed from result lines alone (plus the config naming
//! baselines), so `maces report` on a folder gives what `maces run` printed.

pub mod plots;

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
pub const BOOTSTRAP: usize = 10_000;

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
            ci_mean,
            ci_median,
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
        "| variant | agents | n | failures | ETC mean | 95 % CI | std | median | 95 % CI | q1 | q3 | IQM | improvement | K-S p | thesis mean | thesis std | thesis failures |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let e = &r.etc;
        let t = r.thesis.as_ref();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2} | {:.1}–{:.1} | {:.2} | {:.1} | {:.1}–{:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} | {} |\n",
            r.variant,
            r.agents,
            e.n,
            r.failures,
            e.mean,
            r.ci_mean.0,
            r.ci_mean.1,
            e.std,
            e.median,
            r.ci_median.0,
            r.ci_median.1,
            e.q1,
            e.q3,
            e.iqm,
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
        let mut own = Vec::new();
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
            } else {
                own.push(r);
            }
        }
        let (kept, unfinished) = crate::experiment::results::keep_complete_trials(own, v.agents);
        for (trial, n) in unfinished {
            skipped.push(format!(
                "{}: trial {trial} has {n} lines for {} agents (unfinished or duplicated)",
                path.display(),
                v.agents
            ));
        }
        results.extend(kept);
    }
    skipped.dedup();
    results.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    Ok(LoadedDir {
        experiment: exp,
        results,
        skipped,
    })
}

/// Files written by [`write_report`].
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The Markdown report.
    pub markdown: std::path::PathBuf,
    /// The self-contained HTML report.
    pub html: std::path::PathBuf,
    /// Plot files (PNG and SVG).
    pub plots: Vec<std::path::PathBuf>,
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Episodes shown in reward curves at most (as the thesis's figures); fewer when no variant
/// runs that long.
pub const CURVE_HORIZON: usize = 500;

/// Writes `report.md`, `report.html` (plots embedded as SVG) and `plots/*.{png,svg}` into `dir`.
/// `rows` are `rows(&loaded.experiment, &loaded.results)`, computed once by the caller.
pub fn write_report(
    dir: &std::path::Path,
    loaded: &LoadedDir,
    rows: &[Row],
) -> Result<ReportFiles, ReportError> {
    let fail = |path: &std::path::Path, message: String| ReportError::Folder {
        path: path.display().to_string(),
        message,
    };
    let plots_dir = dir.join("plots");
    std::fs::create_dir_all(&plots_dir).map_err(|e| fail(&plots_dir, e.to_string()))?;
    let exp = &loaded.experiment;
    let etc_of = |name: &str| -> Vec<f64> {
        loaded
            .results
            .iter()
            .filter(|r| r.variant == name)
            .map(|r| r.etc as f64)
            .collect()
    };
    let mut figures: Vec<(String, String, String)> = Vec::new(); // (stem, caption, svg)
    let mut plots = Vec::new();
    let mut add =
        |stem: String, caption: String, svg: Result<String, String>| -> Result<(), ReportError> {
            let svg = svg.map_err(|m| fail(&plots_dir.join(&stem), m))?;
            plots.push(plots_dir.join(format!("{stem}.png")));
            plots.push(plots_dir.join(format!("{stem}.svg")));
            figures.push((stem, caption, svg));
            Ok(())
        };
    for r in rows {
        if let Some(b) = &r.baseline {
            let series = vec![
                (b.clone(), etc_of(b)),
                (r.variant.clone(), etc_of(&r.variant)),
            ];
            let stem = format!("compare-{}", r.variant);
            let title = format!("ETC: {} vs {}", r.variant, b);
            let svg = plots::densities(
                &plots_dir.join(&stem),
                &title,
                "episodes to complete",
                &series,
                true,
            );
            add(
                stem,
                format!(
                    "Normalised histogram and kernel density of ETC, {} against its baseline {}.",
                    r.variant, b
                ),
                svg,
            )?;
        }
    }
    let mut groups: Vec<(String, Vec<String>)> = Vec::new();
    for r in rows {
        let key = r.baseline.clone().unwrap_or_else(|| r.variant.clone());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r.variant.clone()),
            None => groups.push((key, vec![r.variant.clone()])),
        }
    }
    let horizon = loaded
        .experiment
        .variants
        .iter()
        .map(|v| v.goal.max_episodes)
        .max()
        .map_or(CURVE_HORIZON, |m| m.min(CURVE_HORIZON));
    for (key, members) in &groups {
        if members.len() < 2 {
            continue;
        }
        let series: Vec<(String, Vec<Vec<f64>>)> = members
            .iter()
            .map(|m| {
                let runs = loaded
                    .results
                    .iter()
                    .filter(|r| &r.variant == m)
                    .map(|r| r.episode_rewards.clone())
                    .collect();
                (m.clone(), runs)
            })
            .collect();
        let stem = format!("rewards-{key}");
        let svg = plots::reward_curves(
            &plots_dir.join(&stem),
            &format!("Episode reward: {key} and its comparisons"),
            &series,
            horizon,
        );
        add(
            stem,
            format!(
                "Mean episode reward per episode (±1 std), first {horizon} episodes, every run of each variant; \
                 runs that finished earlier are padded with their last episode's reward."
            ),
            svg,
        )?;
    }
    if rows.len() > 1 {
        let series: Vec<(String, Vec<f64>)> = rows
            .iter()
            .map(|r| (r.variant.clone(), etc_of(&r.variant)))
            .collect();
        let svg = plots::box_plots(&plots_dir.join("etc-box"), "ETC by variant", &series);
        add(
            "etc-box".into(),
            "Box plots of ETC per variant (whiskers 1.5 IQR).".into(),
            svg,
        )?;
        let svg = plots::densities(
            &plots_dir.join("etc-densities"),
            "ETC densities",
            "episodes to complete",
            &series,
            false,
        );
        add(
            "etc-densities".into(),
            "Kernel densities of ETC, all variants.".into(),
            svg,
        )?;
    }
    // Markdown.
    let mut md = format!("# {}\n\n", exp.name);
    md.push_str(&format!(
        "{} result lines, seed {}. ETC = episodes to complete; std is the population std; K-S p is the \
         two-sided two-sample Kolmogorov–Smirnov p-value against the baseline (scipy's `auto` method).\n\n",
        loaded.results.len(),
        exp.seed
    ));
    md.push_str(&markdown_table(rows));
    md.push('\n');
    for (stem, caption, _) in &figures {
        md.push_str(&format!("![{stem}](plots/{stem}.png)\n\n{caption}\n\n"));
    }
    if !loaded.skipped.is_empty() {
        md.push_str("## Skipped\n\n");
        for s in &loaded.skipped {
            md.push_str(&format!("- {s}\n"));
        }
    }
    let md_path = dir.join("report.md");
    std::fs::write(&md_path, md).map_err(|e| fail(&md_path, e.to_string()))?;
    // HTML.
    let mut h = String::from("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n");
    h.push_str(&format!(
        "<title>maces report: {}</title>\n",
        html_escape(&exp.name)
    ));
    h.push_str(
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<style>\n\
         body{font-family:'DejaVu Sans',Verdana,sans-serif;margin:1.5em auto;max-width:1100px;padding:0 1em;color:#222}\n\
         table{border-collapse:collapse;font-size:13px;margin:1em 0;display:block;overflow-x:auto}\n\
         th,td{border:1px solid #bbb;padding:3px 7px;text-align:right}th{background:#eee}\n\
         td:first-child,th:first-child{text-align:left}tr.thesis td{color:#666;font-style:italic}\n\
         figure{margin:1.5em 0}figure svg{max-width:100%;height:auto;border:1px solid #ddd}\n\
         figcaption{font-size:13px;color:#444}\n</style></head><body>\n",
    );
    h.push_str(&format!("<h1>{}</h1>\n", html_escape(&exp.name)));
    h.push_str(&format!(
        "<p>{} result lines, experiment seed {}. ETC = episodes to complete; std is the population std; K-S p is \
         the two-sided two-sample Kolmogorov–Smirnov p-value against the baseline. Rows in italics are the \
         thesis's published figures.</p>\n",
        loaded.results.len(),
        exp.seed
    ));
    h.push_str(
        "<table><tr><th>variant</th><th>agents</th><th>n</th><th>failures</th><th>ETC mean</th><th>95 % CI</th><th>std</th>\
         <th>median</th><th>q1</th><th>q3</th><th>IQM</th><th>improvement</th><th>K-S p</th><th>received / agent</th></tr>\n",
    );
    for r in rows {
        let e = &r.etc;
        h.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{:.1}–{:.1}</td><td>{:.2}</td><td>{:.1}</td>\
             <td>{:.1}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{:.0}</td></tr>\n",
            html_escape(&r.variant),
            r.agents,
            e.n,
            r.failures,
            e.mean,
            r.ci_mean.0,
            r.ci_mean.1,
            e.std,
            e.median,
            e.q1,
            e.q3,
            e.iqm,
            pct(r.improvement),
            pval(r.ks_p),
            r.received
        ));
        if let Some(t) = &r.thesis {
            h.push_str(&format!(
                "<tr class=\"thesis\"><td>thesis ({})</td><td></td><td></td><td>{}</td><td>{}</td><td></td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td></td><td></td><td></td><td></td></tr>\n",
                html_escape(&t.source),
                t.failures.map_or("–".into(), |f| f.to_string()),
                opt(t.mean, 2),
                opt(t.std, 2),
                opt(t.median, 0),
                opt(t.q1, 0),
                opt(t.q3, 0)
            ));
        }
    }
    h.push_str("</table>\n");
    for (stem, caption, svg) in &figures {
        let body = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
        h.push_str(&format!(
            "<figure id=\"{stem}\">\n{body}\n<figcaption>{}</figcaption></figure>\n",
            html_escape(caption)
        ));
    }
    if !loaded.skipped.is_empty() {
        h.push_str("<h2>Skipped</h2><ul>\n");
        for s in &loaded.skipped {
            h.push_str(&format!("<li>{}</li>\n", html_escape(s)));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</body></html>\n");
    let html_path = dir.join("report.html");
    std::fs::write(&html_path, h).map_err(|e| fail(&html_path, e.to_string()))?;
    Ok(ReportFiles {
        markdown: md_path,
        html: html_path,
        plots,
    })
}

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
