//! Sweeps split over machines: a [`Shard`] is one of N disjoint slices of an experiment's
//! (variant, trial) list, and [`merge_dirs`] joins the results folders of the slices into
//! one.
//!
//! Invariant: every seed derives from (experiment seed, variant, trial, agent), so the union
//! of the shards' results equals the unsplit run's, line for line (wall times aside).

use super::config::Experiment;
use super::results::{
    Manifest, ResultsDir, ResultsError, TrialResult, append_lines, keep_complete_trials,
    parse_lines,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `index`-th (1-based) of `count` disjoint slices of an experiment's trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which slice, 1 ..= `count`.
    pub index: usize,
    /// How many slices.
    pub count: usize,
}

impl Shard {
    /// The whole experiment (1/1).
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// A shard, checked: `1 ≤ index ≤ count`.
    pub fn new(index: usize, count: usize) -> Result<Self, String> {
        if count == 0 || index == 0 || index > count {
            return Err(format!(
                "shard {index}/{count}: need 1 ≤ K ≤ N in K/N (e.g. 1/3, 2/3, 3/3)"
            ));
        }
        Ok(Shard { index, count })
    }

    /// Whether trial `trial` of the variant at position `variant` belongs to this shard.
    /// Trials are dealt round-robin over the experiment's list (variants in file order,
    /// trials in order), so every shard gets a mix of variants.
    pub fn holds(&self, exp: &Experiment, variant: usize, trial: usize) -> bool {
        let before: usize = exp.variants[..variant].iter().map(|v| v.trials).sum();
        (before + trial) % self.count == self.index - 1
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}` is not a shard: write K/N, e.g. 2/3");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        Shard::new(k, n)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What [`merge_dirs`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MergeSummary {
    /// Per variant: finished trials in the merged folder.
    pub trials: BTreeMap<String, usize>,
    /// Lines of unfinished trials (fewer lines than agents) left out, per input folder.
    pub dropped: Vec<String>,
}

fn conflict(msg: String) -> ResultsError {
    ResultsError::Conflict(msg)
}

fn read_manifest(dir: &Path) -> Result<Manifest, ResultsError> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(|source| ResultsError::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| {
        conflict(format!(
            "{} is not a maces manifest ({e}); each input must be the results folder of one experiment",
            path.display()
        ))
    })
}

/// The experiment every folder's manifest holds (they must agree).
fn same_experiment(inputs: &[PathBuf]) -> Result<Experiment, ResultsError> {
    let Some(first) = inputs.first() else {
        return Err(conflict("merge needs at least one results folder".into()));
    };
    let exp: Experiment = read_manifest(first)?.experiment;
    for dir in &inputs[1..] {
        if read_manifest(dir)?.experiment != exp {
            return Err(conflict(format!(
                "{} was made with a different config (or --trials/--seed) than {}; refusing to mix them",
                dir.display(),
                first.display()
            )));
        }
    }
    Ok(exp)
}

/// Joins the results folders `inputs` (each holding one experiment's `manifest.json` and
/// variant files, e.g. the shards of a sweep) into `out`, which must hold no results yet.
/// Refuses folders of different configs and trials present in two folders; the lines of
/// unfinished trials are left out and listed. Inputs are only read.
pub fn merge_dirs(inputs: &[PathBuf], out: &Path) -> Result<MergeSummary, ResultsError> {
    let exp = same_experiment(inputs)?;
    let mut merged: BTreeMap<String, Vec<TrialResult>> = BTreeMap::new();
    let mut owner: BTreeMap<(String, usize), &Path> = BTreeMap::new();
    let mut dropped = Vec::new();
    for dir in inputs {
        for v in &exp.variants {
            let path = dir.join(format!("{}.jsonl", v.name));
            if !path.is_file() {
                continue;
            }
            let bytes = std::fs::read(&path).map_err(|source| ResultsError::Io {
                path: path.clone(),
                source,
            })?;
            let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |p| p + 1);
            let loaded = parse_lines(&bytes[..complete], &path);
            if let Some(s) = loaded.skipped.first() {
                return Err(conflict(format!(
                    "{s}; repair the folder (maces run --resume does) before merging"
                )));
            }
            let (kept, unfinished) = keep_complete_trials(loaded.results, v.agents);
            for (trial, lines) in unfinished {
                dropped.push(format!(
                    "{}: trial {trial} has {lines} of {} lines (unfinished), left out",
                    path.display(),
                    v.agents
                ));
            }
            for r in &kept {
                if r.variant != v.name || r.experiment_seed != exp.seed || r.trial >= v.trials {
                    return Err(conflict(format!(
                        "{}: trial {} agent {} is not a result of this experiment's variant `{}`",
                        path.display(),
                        r.trial,
                        r.agent,
                        v.name
                    )));
                }
                if let Some(other) = owner.insert((v.name.clone(), r.trial), dir)
                    && other != dir.as_path()
                {
                    return Err(conflict(format!(
                        "variant `{}` trial {} is in both {} and {}; the folders overlap",
                        v.name,
                        r.trial,
                        other.display(),
                        dir.display()
                    )));
                }
            }
            merged.entry(v.name.clone()).or_default().extend(kept);
        }
    }
    let dir = ResultsDir::open(out, &exp, false)?;
    let mut trials = BTreeMap::new();
    for v in &exp.variants {
        let mut lines = merged.remove(&v.name).unwrap_or_default();
        lines.sort_by_key(|r| (r.trial, r.agent));
        trials.insert(v.name.clone(), lines.len() / v.agents.max(1));
        if lines.is_empty() {
            continue;
        }
        let mut f = dir.appender(&v.name)?;
        let path = dir.variant_path(&v.name);
        append_lines(&mut f, &lines).map_err(|source| ResultsError::Io { path, source })?;
    }
    Ok(MergeSummary { trials, dropped })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition() {
        let exp = Experiment::parse(
            r#"
            name = "s"
            seed = 1
            goal = { window = 2, bound = 15.0, max_episodes = 5 }
            agent = { hidden = [8], lr = 1e-3, gamma = 0.99, batch_size = 8, buffer_size = 100,
                      eps_start = 1.0, eps_final = 0.1, eps_decay_frames = 100 }
            [[variants]]
            name = "a"
            trials = 5
            env.id = "CartPole-v0"
            [[variants]]
            name = "b"
            trials = 4
            env.id = "CartPole-v0"
            "#,
        )
        .unwrap();
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
        let shards: Vec<Shard> = (1..=3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for (vi, v) in exp.variants.iter().enumerate() {
            for t in 0..v.trials {
                let n = shards.iter().filter(|s| s.holds(&exp, vi, t)).count();
                assert_eq!(n, 1, "variant {vi} trial {t} is in exactly one shard");
            }
        }
        // 9 trials over 3 shards: 3 each.
        for s in &shards {
            let n: usize = (0..2)
                .map(|vi| {
                    (0..exp.variants[vi].trials)
                        .filter(|&t| s.holds(&exp, vi, t))
                        .count()
                })
                .sum();
            assert_eq!(n, 3);
        }
    }
}
