//! Report files: `report.md`, a self-contained `report.html` (plots inline as SVG) and
//! `plots/*.{png,svg}`.
//!
//! Invariant: every user string (experiment, variant and file names, captions) reaches the
//! HTML escaped, and the page loads nothing from outside itself.

use super::table::{self, html_escape, md_escape};
use super::{LoadedDir, ReportError, RewardCurve, Row, STEP_POINTS, StepCurve, plots};
use std::path::{Path, PathBuf};

/// Files written by [`write_report`].
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The Markdown report.
    pub markdown: PathBuf,
    /// The self-contained HTML report.
    pub html: PathBuf,
    /// Plot files (PNG and SVG).
    pub plots: Vec<PathBuf>,
}

/// Episodes shown in reward curves at most (as the thesis's figures); fewer when no variant
/// runs that long.
pub const CURVE_HORIZON: usize = 500;

fn fail(path: &Path, message: String) -> ReportError {
    ReportError::Folder {
        path: path.to_path_buf(),
        message,
    }
}

/// A plot written to disk: its file stem, caption and SVG text.
struct Figure {
    stem: String,
    caption: String,
    svg: String,
}

/// The plots of a report, as they are written.
struct Figures<'a> {
    dir: PathBuf,
    loaded: &'a LoadedDir,
    figures: Vec<Figure>,
    files: Vec<PathBuf>,
}

impl Figures<'_> {
    fn add(
        &mut self,
        stem: String,
        caption: String,
        svg: Result<String, String>,
    ) -> Result<(), ReportError> {
        let svg = svg.map_err(|m| fail(&self.dir.join(&stem), m))?;
        self.files.push(self.dir.join(format!("{stem}.png")));
        self.files.push(self.dir.join(format!("{stem}.svg")));
        self.figures.push(Figure { stem, caption, svg });
        Ok(())
    }

    fn etc_of(&self, name: &str) -> Vec<f64> {
        self.loaded
            .results
            .iter()
            .filter(|r| r.variant == name)
            .map(|r| r.etc as f64)
            .collect()
    }

    /// The solved runs' ETCs and the failures of a variant.
    fn sample(&self, name: &str) -> plots::EtcSample {
        let rs = self.loaded.results.iter().filter(|r| r.variant == name);
        let (solved, failed): (Vec<_>, Vec<_>) = rs.partition(|r| r.solved);
        plots::EtcSample {
            name: name.to_string(),
            solved: solved.iter().map(|r| r.etc as f64).collect(),
            failed: failed.len(),
        }
    }

    /// The support of the ETCs of `names`: the smallest goal window (no run solves in
    /// fewer episodes) to the largest cap.
    fn support(&self, names: &[&str]) -> (f64, f64) {
        let vs = self
            .loaded
            .experiment
            .variants
            .iter()
            .filter(|v| names.contains(&v.name.as_str()));
        vs.fold((f64::INFINITY, 1.0f64), |(lo, hi), v| {
            (
                lo.min(v.goal.window as f64),
                hi.max(v.goal.max_episodes as f64),
            )
        })
    }

    /// ETC histograms and densities of each variant against its baseline.
    fn comparisons(&mut self, rows: &[Row]) -> Result<(), ReportError> {
        for r in rows {
            let Some(b) = &r.baseline else { continue };
            let series = vec![self.sample(b), self.sample(&r.variant)];
            let support = self.support(&[b.as_str(), r.variant.as_str()]);
            let stem = format!("compare-{}", r.variant);
            let title = format!("ETC: {} vs {}", r.variant, b);
            let svg = plots::densities(
                &self.dir.join(&stem),
                &title,
                "episodes to complete",
                &series,
                support,
                true,
            );
            let caption = format!(
                "Normalised histogram and boundary-corrected kernel density of the solved runs' ETC, {} against its \
                 baseline {}; runs that failed are the solid bars right of the cap (grey line). Areas are fractions of all runs.",
                r.variant, b
            );
            self.add(stem, caption, svg)?;
        }
        Ok(())
    }

    /// Reward curves of each baseline with the variants compared against it.
    fn reward_curves(&mut self, rows: &[Row]) -> Result<(), ReportError> {
        let mut groups: Vec<(String, Vec<String>)> = Vec::new();
        for r in rows {
            let key = r.baseline.clone().unwrap_or_else(|| r.variant.clone());
            match groups.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push(r.variant.clone()),
                None => groups.push((key, vec![r.variant.clone()])),
            }
        }
        let loaded = self.loaded;
        let horizon = loaded
            .experiment
            .variants
            .iter()
            .map(|v| v.goal.max_episodes)
            .max()
            .map_or(CURVE_HORIZON, |m| m.min(CURVE_HORIZON));
        // A variant compared with nothing gets its curve only when it is the report's one.
        let alone = rows.len() == 1;
        for (key, members) in groups.iter().filter(|(_, m)| m.len() >= 2 || alone) {
            let series: Vec<(String, &RewardCurve)> = members
                .iter()
                .filter_map(|m| loaded.curves.get(m).map(|c| (m.clone(), c)))
                .collect();
            let stem = format!("rewards-{key}");
            let title = format!("Episode reward: {key} and its comparisons");
            let svg = plots::reward_curves(&self.dir.join(&stem), &title, &series);
            let caption = format!(
                "Mean episode reward per episode (±1 std), first {horizon} episodes, every run of each variant; \
                 runs that finished earlier are padded with their last episode's reward."
            );
            self.add(stem, caption, svg)?;
            let by_steps: Vec<(String, &StepCurve)> = members
                .iter()
                .filter_map(|m| loaded.step_curves.get(m).map(|c| (m.clone(), c)))
                .filter(|(_, c)| c.runs() > 0)
                .collect();
            if by_steps.len() == series.len() && !by_steps.is_empty() {
                let stem = format!("steps-{key}");
                let title = format!("Episode reward against env steps: {key} and its comparisons");
                let svg = plots::step_curves(&self.dir.join(&stem), &title, &by_steps);
                let caption = format!(
                    "Mean reward (±1 std) of the last episode each run finished by that many env steps, at {STEP_POINTS} \
                     points up to each variant's longest run (every environment of an agent counted); runs that \
                     finished earlier keep their last episode's reward. For learners whose episodes differ in length."
                );
                self.add(stem, caption, svg)?;
            }
        }
        Ok(())
    }

    /// The performance profiles of every variant's final returns (with two or more runs).
    fn profiles(&mut self) -> Result<(), ReportError> {
        let ps = super::aggregate::profiles(self.loaded);
        if ps.is_empty() || ps.iter().all(|p| p.fraction.len() < 2) {
            return Ok(());
        }
        let svg = plots::profiles(
            &self.dir.join("profile-final-returns"),
            "Performance profiles of the final returns",
            &ps,
        );
        self.add(
            "profile-final-returns".into(),
            "Fraction of each variant's runs whose final return is above τ, with a 95 % bootstrap band \
             (rliable's performance profile; one task)."
                .into(),
            svg,
        )
    }

    /// One marginal plot per swept key: every point's ETC mean against the key's value.
    fn sweep(&mut self, rows: &[Row]) -> Result<(), ReportError> {
        let Some(pts) = super::sweep::ranked(&self.loaded.experiment, rows) else {
            return Ok(());
        };
        for (key, values) in super::sweep::keys_and_values(&pts) {
            let dots: Vec<plots::SweepDot> = pts
                .iter()
                .filter_map(|(r, coords, own)| {
                    let v = coords.iter().find(|(k, _)| *k == key)?;
                    Some(plots::SweepDot {
                        cat: values.iter().position(|x| *x == v.1)?,
                        mean: r.etc.mean,
                        ci: r.ci_mean,
                        marked: *own,
                    })
                })
                .collect();
            // Keys become file names: keep only the characters a variant name may have.
            let safe: String = key
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let stem = format!("sweep-{safe}");
            let title = format!("ETC by {key}");
            let svg = plots::sweep_marginal(&self.dir.join(&stem), &title, &key, &values, &dots);
            let caption = format!(
                "ETC mean of every sweep point (95 % bootstrap interval) by its value of {key}; the grey line is the \
                 mean over the points with that value; red: the point of the file's own values."
            );
            self.add(stem, caption, svg)?;
        }
        Ok(())
    }

    /// Every variant's reward curve beside each peer's (other libraries' runs).
    fn peer_curves(&mut self) -> Result<(), ReportError> {
        let loaded = self.loaded;
        if loaded.peers.is_empty() {
            return Ok(());
        }
        let longest = loaded
            .peers
            .iter()
            .flat_map(|p| p.runs.iter().map(Vec::len))
            .chain(
                loaded
                    .experiment
                    .variants
                    .iter()
                    .map(|v| v.goal.max_episodes),
            )
            .max()
            .unwrap_or(1);
        let horizon = longest.min(CURVE_HORIZON);
        let peer_curves: Vec<(String, RewardCurve)> = loaded
            .peers
            .iter()
            .map(|p| (p.label.clone(), p.curve(horizon)))
            .collect();
        let series: Vec<(String, &RewardCurve)> = loaded
            .experiment
            .variants
            .iter()
            .filter_map(|v| loaded.curves.get(&v.name).map(|c| (v.name.clone(), c)))
            .chain(peer_curves.iter().map(|(n, c)| (n.clone(), c)))
            .collect();
        let stem = "rewards-peers".to_string();
        let svg = plots::reward_curves(
            &self.dir.join(&stem),
            "Episode reward beside other libraries",
            &series,
        );
        let sources: Vec<String> = loaded
            .peers
            .iter()
            .map(|p| format!("{} from {}", p.label, p.source.display()))
            .collect();
        let caption = format!(
            "Mean episode reward per episode (±1 std), first {horizon} episodes, every run of each variant and of \
             each peer ({}); runs that finished earlier are padded with their last episode's reward.",
            sources.join(", ")
        );
        self.add(stem, caption, svg)
    }

    /// Box plots and densities of every variant; a single variant's ETC histogram.
    fn overview(&mut self, rows: &[Row]) -> Result<(), ReportError> {
        if let [only] = rows {
            let stem = format!("etc-{}", only.variant);
            let svg = plots::densities(
                &self.dir.join(&stem),
                &format!("ETC: {}", only.variant),
                "episodes to complete",
                &[self.sample(&only.variant)],
                self.support(&[only.variant.as_str()]),
                true,
            );
            let caption = format!(
                "Normalised histogram and boundary-corrected kernel density of the solved runs' ETC of {}; runs \
                 that failed are the solid bar right of the cap.",
                only.variant
            );
            return self.add(stem, caption, svg);
        }
        if rows.len() < 2 {
            return Ok(());
        }
        let series: Vec<(String, Vec<f64>)> = rows
            .iter()
            .map(|r| (r.variant.clone(), self.etc_of(&r.variant)))
            .collect();
        let svg = plots::box_plots(&self.dir.join("etc-box"), "ETC by variant", &series);
        self.add(
            "etc-box".into(),
            "Box plots of ETC per variant (whiskers 1.5 IQR, outliers as circles).".into(),
            svg,
        )?;
        let samples: Vec<plots::EtcSample> = rows.iter().map(|r| self.sample(&r.variant)).collect();
        let names: Vec<&str> = rows.iter().map(|r| r.variant.as_str()).collect();
        let svg = plots::densities(
            &self.dir.join("etc-densities"),
            "ETC densities",
            "episodes to complete",
            &samples,
            self.support(&names),
            false,
        );
        self.add(
            "etc-densities".into(),
            "Boundary-corrected kernel densities of the solved runs' ETC, all variants; failed runs as solid bars \
             right of the cap."
                .into(),
            svg,
        )
    }
}

/// What the table of variants beside peers shows.
const PEER_NOTE: &str = "Final mean: per run, the mean return of its last episodes, as many as the variant's \
     goal window (each agent of a variant is a run; a peer's runs are measured with the window of the variant \
     they are set against, 10 when there is none); each peer against each variant by the two-sided two-sample \
     Kolmogorov–Smirnov test.";

fn markdown(loaded: &LoadedDir, rows: &[Row], figures: &[Figure]) -> String {
    let exp = &loaded.experiment;
    let mut md = format!("# {}\n\n", md_escape(&exp.name));
    md.push_str(&format!(
        "{} result lines, seed {}. ETC = episodes to complete; std is the population std; K-S p is the \
         two-sided two-sample Kolmogorov–Smirnov p-value against the baseline (scipy's `auto` method).\n\n",
        loaded.results.len(),
        exp.seed
    ));
    md.push_str(&table::summary(rows).markdown());
    md.push('\n');
    if let Some(t) = super::sweep_table(&loaded.experiment, rows) {
        md.push_str("## Sweep points, best first\n\n");
        md.push_str(&t.markdown());
        md.push('\n');
    }
    if let Some(t) = super::peer_table(loaded) {
        md.push_str(&format!(
            "## Beside other libraries\n\n{}\n\n",
            md_escape(PEER_NOTE)
        ));
        md.push_str(&t.markdown());
        md.push('\n');
    }
    if let Some(t) = super::aggregate::aggregate_table(loaded) {
        md.push_str(&format!(
            "## Aggregate final returns\n\n{}\n\n",
            md_escape(super::aggregate::AGGREGATE_NOTE)
        ));
        md.push_str(&t.markdown());
        md.push('\n');
    }
    for f in figures {
        md.push_str(&format!(
            "![{}](plots/{}.png)\n\n{}\n\n",
            md_escape(&f.stem),
            f.stem,
            md_escape(&f.caption)
        ));
    }
    if !loaded.skipped.is_empty() {
        md.push_str("## Skipped\n\n");
        for s in &loaded.skipped {
            md.push_str(&format!("- {}\n", md_escape(s)));
        }
    }
    md
}

const STYLE: &str = "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<style>\n\
     body{font-family:'DejaVu Sans',Verdana,sans-serif;margin:1.5em auto;max-width:1100px;padding:0 1em;color:#222}\n\
     table{border-collapse:collapse;font-size:13px;margin:1em 0;display:block;overflow-x:auto}\n\
     th,td{border:1px solid #bbb;padding:3px 7px;text-align:right;white-space:nowrap}th{background:#eee}\n\
     td:first-child,th:first-child{text-align:left}tr.thesis td{color:#666;font-style:italic}\n\
     figure{margin:1.5em 0}figure svg{max-width:100%;height:auto;border:1px solid #ddd}\n\
     figcaption{font-size:13px;color:#444}\n</style></head><body>\n";

fn html(loaded: &LoadedDir, rows: &[Row], figures: &[Figure]) -> String {
    let exp = &loaded.experiment;
    let name = html_escape(&exp.name);
    let mut h = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>maces report: {name}</title>\n{STYLE}"
    );
    h.push_str(&format!("<h1>{name}</h1>\n"));
    h.push_str(&format!(
        "<p>{} result lines, experiment seed {}. ETC = episodes to complete; std is the population std; K-S p is \
         the two-sided two-sample Kolmogorov–Smirnov p-value against the baseline. Rows in italics are the \
         thesis's published figures.</p>\n",
        loaded.results.len(),
        exp.seed
    ));
    h.push_str(&table::summary(rows).html());
    if let Some(t) = super::sweep_table(&loaded.experiment, rows) {
        h.push_str("<h2>Sweep points, best first</h2>\n");
        h.push_str(&t.html());
    }
    if let Some(t) = super::peer_table(loaded) {
        h.push_str(&format!(
            "<h2>Beside other libraries</h2>\n<p>{}</p>\n",
            html_escape(PEER_NOTE)
        ));
        h.push_str(&t.html());
    }
    if let Some(t) = super::aggregate::aggregate_table(loaded) {
        h.push_str(&format!(
            "<h2>Aggregate final returns</h2>\n<p>{}</p>\n",
            html_escape(super::aggregate::AGGREGATE_NOTE)
        ));
        h.push_str(&t.html());
    }
    for (i, f) in figures.iter().enumerate() {
        let body = f.svg.find("<svg").map_or(f.svg.as_str(), |i| &f.svg[i..]);
        h.push_str(&format!(
            "<figure id=\"figure-{i}\">\n{body}\n<figcaption>{}</figcaption></figure>\n",
            html_escape(&f.caption)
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
    h
}

/// Writes `report.md`, `report.html` (plots embedded as SVG) and `plots/*.{png,svg}` into `dir`.
/// `rows` are `rows(&loaded.experiment, &loaded.results)`, computed once by the caller.
pub fn write_report(
    dir: &Path,
    loaded: &LoadedDir,
    rows: &[Row],
) -> Result<ReportFiles, ReportError> {
    let plots_dir = dir.join("plots");
    std::fs::create_dir_all(&plots_dir).map_err(|e| fail(&plots_dir, e.to_string()))?;
    let mut figs = Figures {
        dir: plots_dir,
        loaded,
        figures: Vec::new(),
        files: Vec::new(),
    };
    figs.comparisons(rows)?;
    figs.reward_curves(rows)?;
    figs.peer_curves()?;
    figs.sweep(rows)?;
    figs.overview(rows)?;
    figs.profiles()?;
    let md_path = dir.join("report.md");
    std::fs::write(&md_path, markdown(loaded, rows, &figs.figures))
        .map_err(|e| fail(&md_path, e.to_string()))?;
    let html_path = dir.join("report.html");
    std::fs::write(&html_path, html(loaded, rows, &figs.figures))
        .map_err(|e| fail(&html_path, e.to_string()))?;
    Ok(ReportFiles {
        markdown: md_path,
        html: html_path,
        plots: figs.files,
    })
}
