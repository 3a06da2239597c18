//! Another library's runs (e.g. Stable-Baselines3's) read for a report beside maces's own:
//! their reward curve on the variants' plot, and their final returns against each variant's.
//!
//! A peer file is JSON: `{"runs": [{"returns": [r₀, r₁, …]}, …]}` (what
//! `scripts/peer_sb3.py` writes; other keys are ignored), a bare array of runs
//! `[[r₀, r₁, …], …]`, or JSON Lines with one run per line, each an object with `returns` or
//! `episode_rewards` (so a maces variant file serves too).

use super::table::{Column, Table, TableRow};
use super::{LoadedDir, ReportError, RewardCurve};
use crate::stats::{Alternative, Method, Summary, ks_2samp};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One peer's runs: its label and each run's episode returns, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerRuns {
    /// Name shown in the plot and tables (e.g. `sb3`).
    pub label: String,
    /// The file the runs came from.
    pub source: PathBuf,
    /// Each run's episode returns.
    pub runs: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct RunObject {
    #[serde(alias = "episode_rewards")]
    returns: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Run {
    Object(RunObject),
    Bare(Vec<f64>),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum PeerFile {
    Runs { runs: Vec<Run> },
    Bare(Vec<Run>),
}

impl Run {
    fn returns(self) -> Vec<f64> {
        match self {
            Run::Object(o) => o.returns,
            Run::Bare(v) => v,
        }
    }
}

/// Parses `LABEL=PATH` as given to `maces report --peer`.
pub fn parse_peer_arg(arg: &str) -> Result<(String, PathBuf), String> {
    let (label, path) = arg
        .split_once('=')
        .ok_or_else(|| format!("--peer {arg:?}: expected LABEL=PATH, e.g. sb3=sb3-sac.json"))?;
    let label = label.trim();
    if label.is_empty() || label.chars().count() > 40 || label.chars().any(char::is_control) {
        return Err(format!(
            "--peer {arg:?}: the label must be 1 to 40 printable characters"
        ));
    }
    if path.is_empty() {
        return Err(format!("--peer {arg:?}: no path after '='"));
    }
    Ok((label.to_string(), PathBuf::from(path)))
}

/// Reads one peer file (see the module doc for the formats); refuses files without runs,
/// runs without returns and non-finite returns, naming the run.
pub fn read_peer(label: &str, path: &Path) -> Result<PeerRuns, ReportError> {
    let fail = |message: String| ReportError::Folder {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let runs: Vec<Vec<f64>> = match serde_json::from_str::<PeerFile>(&text) {
        Ok(PeerFile::Runs { runs }) | Ok(PeerFile::Bare(runs)) => {
            runs.into_iter().map(Run::returns).collect()
        }
        Err(whole) => {
            let mut runs = Vec::new();
            for (n, line) in text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
            {
                let run: RunObject = serde_json::from_str(line).map_err(|e| {
                    fail(format!(
                        "neither a JSON peer file ({whole}) nor JSON Lines: line {}: {e}",
                        n + 1
                    ))
                })?;
                runs.push(run.returns);
            }
            runs
        }
    };
    if runs.is_empty() {
        return Err(fail("no runs in the file".into()));
    }
    for (i, r) in runs.iter().enumerate() {
        if r.is_empty() {
            return Err(fail(format!("run {i} has no episode returns")));
        }
        if let Some(k) = r.iter().position(|v| !v.is_finite()) {
            return Err(fail(format!(
                "run {i}, episode {k}: return {} is not finite",
                r[k]
            )));
        }
    }
    Ok(PeerRuns {
        label: label.to_string(),
        source: path.to_path_buf(),
        runs,
    })
}

/// Mean of the last `window` returns of a run (all of them when it is shorter).
pub fn final_mean(returns: &[f64], window: usize) -> f64 {
    let tail = &returns[returns.len().saturating_sub(window.max(1))..];
    tail.iter().sum::<f64>() / tail.len().max(1) as f64
}

impl PeerRuns {
    /// The runs' reward curve over `horizon` episodes.
    pub fn curve(&self, horizon: usize) -> RewardCurve {
        let mut c = RewardCurve::new(horizon);
        for r in &self.runs {
            c.add(r);
        }
        c
    }

    /// Each run's mean of its last `window` returns.
    pub fn finals(&self, window: usize) -> Vec<f64> {
        self.runs.iter().map(|r| final_mean(r, window)).collect()
    }
}

/// Columns of the table of variants beside peers.
const PEER_COLUMNS: [Column; 8] = [
    Column {
        header: "series",
        short: "series",
        wide: false,
    },
    Column {
        header: "runs",
        short: "runs",
        wide: false,
    },
    Column {
        header: "final mean",
        short: "final",
        wide: false,
    },
    Column {
        header: "std",
        short: "std",
        wide: false,
    },
    Column {
        header: "median",
        short: "median",
        wide: false,
    },
    Column {
        header: "against",
        short: "vs",
        wide: false,
    },
    Column {
        header: "K-S D",
        short: "D",
        wide: false,
    },
    Column {
        header: "K-S p",
        short: "p",
        wide: false,
    },
];

/// Each variant's and each peer's final means (one per run: the mean of its last
/// `goal.window` episodes, the variant's window), then every peer against every variant by
/// two-sided K-S (scipy's `auto` method); `None` without peers.
pub fn peer_table(loaded: &LoadedDir) -> Option<Table> {
    if loaded.peers.is_empty() {
        return None;
    }
    let f = |x: f64| format!("{x:.1}");
    let stats_row = |name: &str, x: &[f64], against: String, ks: Option<(f64, f64)>| {
        let s = Summary::of(x);
        let (d, p) = ks.map_or(("–".into(), "–".into()), |(d, p)| {
            (format!("{d:.2}"), format!("{p:.3}"))
        });
        TableRow {
            cells: vec![
                name.to_string(),
                s.n.to_string(),
                f(s.mean),
                f(s.std),
                f(s.median),
                against,
                d,
                p,
            ],
            thesis: false,
        }
    };
    let variants: Vec<(&str, usize, &Vec<f64>)> = loaded
        .experiment
        .variants
        .iter()
        .filter_map(|v| {
            let x = loaded.finals.get(&v.name)?;
            (!x.is_empty()).then_some((v.name.as_str(), v.goal.window, x))
        })
        .collect();
    let mut rows: Vec<TableRow> = variants
        .iter()
        .map(|(name, _, x)| stats_row(name, x, "–".into(), None))
        .collect();
    for p in &loaded.peers {
        if variants.is_empty() {
            rows.push(stats_row(&p.label, &p.finals(10), "–".into(), None));
        }
        for (name, window, x) in &variants {
            let y = p.finals(*window);
            let ks = ks_2samp(&y, x, Alternative::TwoSided, Method::Auto)
                .ok()
                .map(|r| (r.statistic, r.pvalue));
            rows.push(stats_row(&p.label, &y, name.to_string(), ks));
        }
    }
    Some(Table {
        columns: PEER_COLUMNS.to_vec(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("maces-peer-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join("peer.json");
        std::fs::write(&p, text).expect("write");
        p
    }

    #[test]
    fn reads_the_three_formats_alike() {
        let a = write(
            "obj",
            r#"{"mode": "sac", "runs": [{"seed": 1, "returns": [1, 2, 3]}, {"returns": [4]}]}"#,
        );
        let b = write("bare", "[[1, 2, 3], [4]]");
        let c = write(
            "lines",
            "{\"episode_rewards\": [1, 2, 3]}\n\n{\"returns\": [4]}\n",
        );
        for p in [a, b, c] {
            let r = read_peer("sb3", &p).expect("readable");
            assert_eq!(
                r.runs,
                vec![vec![1.0, 2.0, 3.0], vec![4.0]],
                "{}",
                p.display()
            );
        }
    }

    #[test]
    fn refuses_empty_and_broken_files_with_the_reason() {
        let cases = [
            ("empty", r#"{"runs": []}"#, "no runs"),
            ("norets", "[[1], []]", "run 1 has no episode returns"),
            ("garbage", "{\"runs\": 3}\nnot json", "line 1"),
        ];
        for (name, text, want) in cases {
            let e = read_peer("x", &write(name, text))
                .expect_err(name)
                .to_string();
            assert!(e.contains(want), "{name}: {e}");
        }
        let e = parse_peer_arg("sb3").expect_err("no '='");
        assert!(e.contains("LABEL=PATH"), "{e}");
        assert!(parse_peer_arg("=x.json").is_err());
        assert!(parse_peer_arg("sb3=").is_err());
        assert_eq!(
            parse_peer_arg("sb3=a=b.json").expect("ok"),
            ("sb3".to_string(), PathBuf::from("a=b.json"))
        );
    }

    #[test]
    fn final_mean_takes_the_last_window_or_all() {
        assert_eq!(final_mean(&[1.0, 2.0, 3.0, 5.0], 2), 4.0);
        assert_eq!(final_mean(&[1.0, 3.0], 10), 2.0);
    }
}
