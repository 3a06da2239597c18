//! Results folders read back for reports, streamed: each line is parsed once for its
//! summary (no per-episode rewards kept) and once more, for the trials that are complete,
//! into per-episode reward sums.
//!
//! Invariant: memory grows with the number of result lines (one small summary each) and
//! the curve horizon, never with the length of the lines; the folder is never modified.

use super::peer::{PeerRuns, final_mean};
use super::teams::{group_name, split_teams};
use super::{CURVE_HORIZON, ReportError};
use crate::experiment::{Experiment, Manifest, TrialResult, valid_name};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::path::Path;

/// What a report needs of one result line: all but the per-episode rewards.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ResultSummary {
    /// Variant name (its group's, `<variant>.<member>`, once a report has read it).
    pub variant: String,
    /// Team member; `None` for identical agents (and once moved into `variant`).
    #[serde(default)]
    pub member: Option<String>,
    /// Trial index.
    pub trial: usize,
    /// Agent index.
    pub agent: usize,
    /// Experiment seed.
    pub experiment_seed: u64,
    /// Whether the goal was reached.
    pub solved: bool,
    /// Episodes to complete (the cap when unsolved).
    pub etc: usize,
    /// Episodes played.
    pub episodes: usize,
    /// Env steps played.
    pub steps: u64,
    /// Experiences received and stored.
    pub experiences_received: u64,
    /// Wall seconds of the trial.
    pub wall_s: f64,
}

impl ResultSummary {
    /// The line renamed to its report group, `<variant>.<member>` (its member moved into
    /// the name).
    pub(crate) fn regrouped(mut self) -> Self {
        if let Some(m) = self.member.take() {
            self.variant = group_name(&self.variant, Some(&m));
        }
        self
    }
}

impl From<&TrialResult> for ResultSummary {
    fn from(r: &TrialResult) -> Self {
        ResultSummary {
            variant: r.variant.clone(),
            member: r.member.clone(),
            trial: r.trial,
            agent: r.agent,
            experiment_seed: r.experiment_seed,
            solved: r.solved,
            etc: r.etc,
            episodes: r.episodes,
            steps: r.steps,
            experiences_received: r.experiences_received,
            wall_s: r.wall_s,
        }
    }
}

/// The per-episode reward of every run of a variant, as sums: each run is padded with its
/// last reward up to the horizon.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RewardCurve {
    sum: Vec<f64>,
    sumsq: Vec<f64>,
    runs: usize,
    longest: usize,
    /// Smallest and largest episode reward seen.
    pub range: (f64, f64),
}

impl RewardCurve {
    /// An empty curve of `horizon` episodes.
    pub fn new(horizon: usize) -> Self {
        RewardCurve {
            sum: vec![0.0; horizon],
            sumsq: vec![0.0; horizon],
            runs: 0,
            longest: 0,
            range: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    /// Adds one run's episode rewards.
    pub fn add(&mut self, rewards: &[f64]) {
        let Some(&last) = rewards.last() else {
            return;
        };
        for (k, (s, q)) in self.sum.iter_mut().zip(&mut self.sumsq).enumerate() {
            let r = rewards.get(k).copied().unwrap_or(last);
            *s += r;
            *q += r * r;
        }
        for r in rewards {
            self.range = (self.range.0.min(*r), self.range.1.max(*r));
        }
        self.runs += 1;
        self.longest = self.longest.max(rewards.len().min(self.sum.len()));
    }
    /// Runs added.
    pub fn runs(&self) -> usize {
        self.runs
    }
    /// Mean and population std per episode, up to the longest run (at most the horizon).
    pub(crate) fn mean_std(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.runs.max(1) as f64;
        let len = self.longest.max(1).min(self.sum.len());
        (0..len)
            .map(|k| {
                let m = self.sum[k] / n;
                (m, (self.sumsq[k] / n - m * m).max(0.0).sqrt())
            })
            .unzip()
    }
}

/// Points of a reward-against-env-steps curve.
pub const STEP_POINTS: usize = 200;

/// The reward of every run of a variant against env steps, as sums at [`STEP_POINTS`]
/// evenly spaced step counts up to the variant's longest run: a run's value at step `s` is
/// the reward of its last episode that ended by `s` (none before its first episode ends;
/// its last reward after its end, as episode curves pad).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepCurve {
    /// The step counts.
    pub at: Vec<f64>,
    sum: Vec<f64>,
    sumsq: Vec<f64>,
    count: Vec<usize>,
    runs: usize,
    /// Smallest and largest episode reward seen.
    pub range: (f64, f64),
}

impl StepCurve {
    /// An empty curve up to `max_steps` env steps.
    pub fn new(max_steps: u64) -> Self {
        let at = (1..=STEP_POINTS)
            .map(|k| max_steps as f64 * k as f64 / STEP_POINTS as f64)
            .collect();
        StepCurve {
            at,
            sum: vec![0.0; STEP_POINTS],
            sumsq: vec![0.0; STEP_POINTS],
            count: vec![0; STEP_POINTS],
            runs: 0,
            range: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    /// Adds one run: its episode rewards and the env steps when each ended (a run without
    /// step counts, from a maces before them, is left out).
    pub fn add(&mut self, rewards: &[f64], ends: &[u64]) {
        if ends.len() != rewards.len() || rewards.is_empty() {
            return;
        }
        let mut k = 0; // episodes ended by the current point
        for (i, &x) in self.at.iter().enumerate() {
            while k < ends.len() && ends[k] as f64 <= x {
                k += 1;
            }
            if k == 0 {
                continue;
            }
            let r = rewards[k - 1];
            self.sum[i] += r;
            self.sumsq[i] += r * r;
            self.count[i] += 1;
        }
        for r in rewards {
            self.range = (self.range.0.min(*r), self.range.1.max(*r));
        }
        self.runs += 1;
    }
    /// Runs added.
    pub fn runs(&self) -> usize {
        self.runs
    }
    /// Per point with at least one run: (steps, mean, population std).
    pub(crate) fn points(&self) -> Vec<(f64, f64, f64)> {
        (0..self.at.len())
            .filter(|&i| self.count[i] > 0)
            .map(|i| {
                let n = self.count[i] as f64;
                let m = self.sum[i] / n;
                (self.at[i], m, (self.sumsq[i] / n - m * m).max(0.0).sqrt())
            })
            .collect()
    }
}

/// A results folder read back: its experiment, the valid results, and what was skipped.
#[derive(Debug)]
pub struct LoadedDir {
    /// The experiment from `manifest.json`.
    pub experiment: Experiment,
    /// Valid result lines of the experiment's variants, sorted.
    pub results: Vec<ResultSummary>,
    /// Reward curves per variant name.
    pub curves: BTreeMap<String, RewardCurve>,
    /// Reward against env steps per variant name (runs with step counts only).
    pub step_curves: BTreeMap<String, StepCurve>,
    /// Per variant name, each complete run's mean return over its last `goal.window`
    /// episodes.
    pub finals: BTreeMap<String, Vec<f64>>,
    /// Other libraries' runs shown beside the variants ([`LoadedDir::add_peer`]).
    pub peers: Vec<PeerRuns>,
    /// One line per thing skipped (bad lines, missing variants, foreign results).
    pub skipped: Vec<String>,
}

/// Episodes the reward curves of `exp` span: its longest cap, at most [`CURVE_HORIZON`].
fn horizon(exp: &Experiment) -> usize {
    exp.variants
        .iter()
        .map(|v| v.goal.max_episodes)
        .max()
        .map_or(CURVE_HORIZON, |m| m.min(CURVE_HORIZON))
}

impl LoadedDir {
    /// A folder's worth of results already in memory (e.g. those a run just returned).
    pub fn from_results(experiment: Experiment, results: &[TrialResult]) -> Self {
        let h = horizon(&experiment);
        let mut curves: BTreeMap<String, RewardCurve> = BTreeMap::new();
        let mut finals: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut longest: BTreeMap<String, u64> = BTreeMap::new();
        let group = |r: &TrialResult| group_name(&r.variant, r.member.as_deref());
        for r in results {
            let l = longest.entry(group(r)).or_default();
            *l = (*l).max(r.steps);
        }
        let mut step_curves: BTreeMap<String, StepCurve> = BTreeMap::new();
        for r in results {
            let g = group(r);
            step_curves
                .entry(g.clone())
                .or_insert_with(|| StepCurve::new(longest[&g]))
                .add(&r.episode_rewards, &r.episode_steps);
            curves
                .entry(g.clone())
                .or_insert_with(|| RewardCurve::new(h))
                .add(&r.episode_rewards);
            if let Some(v) = experiment.variants.iter().find(|v| v.name == r.variant)
                && !r.episode_rewards.is_empty()
            {
                finals
                    .entry(g)
                    .or_default()
                    .push(final_mean(&r.episode_rewards, v.goal.window));
            }
        }
        LoadedDir {
            experiment: split_teams(&experiment),
            results: results
                .iter()
                .map(|r| ResultSummary::from(r).regrouped())
                .collect(),
            curves,
            step_curves,
            finals,
            peers: Vec::new(),
            skipped: Vec::new(),
        }
    }

    /// Keeps only the variants named in `names` (a report of a set of variants); a baseline
    /// outside the set is dropped. Names the first unknown variant and the folder's.
    pub fn only(mut self, names: &[String]) -> Result<Self, String> {
        let have: Vec<String> = self
            .experiment
            .variants
            .iter()
            .map(|v| v.name.clone())
            .collect();
        if let Some(bad) = names.iter().find(|n| !have.contains(n)) {
            return Err(format!(
                "no variant named `{bad}` in this results folder (it has: {})",
                have.join(", ")
            ));
        }
        let keep = |n: &String| names.contains(n);
        self.experiment.variants.retain(|v| keep(&v.name));
        for v in &mut self.experiment.variants {
            if v.baseline.as_ref().is_some_and(|b| !keep(b)) {
                v.baseline = None;
            }
        }
        self.results.retain(|r| keep(&r.variant));
        self.curves.retain(|k, _| keep(k));
        self.step_curves.retain(|k, _| keep(k));
        self.finals.retain(|k, _| keep(k));
        Ok(self)
    }

    /// Adds another library's runs, shown beside the variants in the report.
    pub fn add_peer(&mut self, peer: PeerRuns) {
        self.peers.push(peer);
    }
}

/// Calls `each(line number, line)` for every non-empty line of `path`, one at a time; a
/// line that is not UTF-8 comes as `Err`.
fn for_lines(
    path: &Path,
    mut each: impl FnMut(usize, Result<&str, std::str::Utf8Error>),
) -> Result<(), std::io::Error> {
    let mut r = BufReader::new(std::fs::File::open(path)?);
    let mut buf = Vec::new();
    for n in 1.. {
        buf.clear();
        if r.read_until(b'\n', &mut buf)? == 0 {
            break;
        }
        match std::str::from_utf8(&buf) {
            Ok(line) if line.trim().is_empty() => {}
            Ok(line) => each(n, Ok(line)),
            Err(e) => each(n, Err(e)),
        }
    }
    Ok(())
}

#[derive(Deserialize)]
struct RewardLine {
    trial: usize,
    #[serde(default)]
    member: Option<String>,
    episode_rewards: Vec<f64>,
    #[serde(default)]
    episode_steps: Vec<u64>,
}

/// The manifest's experiment, with names checked before they become paths.
fn read_manifest(dir: &Path, skipped: &mut Vec<String>) -> Result<Experiment, ReportError> {
    let mpath = dir.join("manifest.json");
    let folder = |message: String| ReportError::Folder {
        path: mpath.clone(),
        message,
    };
    let text = std::fs::read_to_string(&mpath).map_err(|e| {
        folder(format!(
            "cannot read the manifest ({e}); is this a maces results folder?"
        ))
    })?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| folder(format!("not a maces manifest: {e}")))?;
    let mut exp = manifest.experiment;
    if !valid_name(&exp.name) {
        return Err(folder(format!(
            "the manifest names the experiment {:?}, which is not a valid name (letters, digits and -_.=,@)",
            exp.name
        )));
    }
    // Names become file names: a manifest edited by hand must not lead outside the folder.
    exp.variants.retain(|v| {
        let ok = valid_name(&v.name);
        if !ok {
            skipped.push(format!(
                "variant {:?} of the manifest: not a valid name, left out",
                v.name
            ));
        }
        ok
    });
    let names: Vec<String> = exp.variants.iter().map(|v| v.name.clone()).collect();
    for v in &mut exp.variants {
        if v.baseline.as_ref().is_some_and(|b| !names.contains(b)) {
            v.baseline = None;
        }
    }
    Ok(exp)
}

/// Reads `dir/manifest.json` and every `dir/<variant>.jsonl`, streaming the lines and
/// without modifying anything.
pub fn load_dir(dir: &Path) -> Result<LoadedDir, ReportError> {
    let mut skipped = Vec::new();
    let exp = read_manifest(dir, &mut skipped)?;
    let h = horizon(&exp);
    let mut results = Vec::new();
    let mut curves = BTreeMap::new();
    let mut finals = BTreeMap::new();
    let mut step_curves = BTreeMap::new();
    for v in &exp.variants {
        let path = dir.join(format!("{}.jsonl", v.name));
        if !path.is_file() {
            skipped.push(format!(
                "variant `{}`: no results file {}",
                v.name,
                path.display()
            ));
            continue;
        }
        let read_err = |e: std::io::Error| ReportError::Folder {
            path: path.clone(),
            message: format!("cannot read: {e}"),
        };
        let mut own = Vec::new();
        for_lines(&path, |n, line| match line.map(serde_json::from_str::<ResultSummary>) {
            Err(e) => skipped.push(format!("{}:{n}: unreadable ({e})", path.display())),
            Ok(Err(e)) => skipped.push(format!("{}:{n}: not a trial result ({e})", path.display())),
            Ok(Ok(r)) if r.variant != v.name || r.experiment_seed != exp.seed => skipped.push(format!(
                "{}: trial {} agent {} belongs to variant `{}` seed {}, not this experiment (`{}`, seed {})",
                path.display(),
                r.trial,
                r.agent,
                r.variant,
                r.experiment_seed,
                v.name,
                exp.seed
            )),
            Ok(Ok(r)) => own.push(r),
        })
        .map_err(read_err)?;
        let complete = complete_trials(&own, v.agents, &path, &mut skipped);
        own.retain(|r| complete.contains(&r.trial));
        // One curve per group: the variant's, or each team member's.
        let mut longest: BTreeMap<String, u64> = BTreeMap::new();
        for r in &own {
            let l = longest
                .entry(group_name(&v.name, r.member.as_deref()))
                .or_default();
            *l = (*l).max(r.steps);
        }
        for g in longest.keys() {
            curves.insert(g.clone(), RewardCurve::new(h));
            step_curves.insert(g.clone(), StepCurve::new(longest[g]));
            finals.insert(g.clone(), Vec::new());
        }
        for_lines(&path, |_, line| {
            if let Ok(Ok(r)) = line.map(serde_json::from_str::<RewardLine>)
                && complete.contains(&r.trial)
                && !r.episode_rewards.is_empty()
            {
                let g = group_name(&v.name, r.member.as_deref());
                if let (Some(c), Some(s), Some(f)) = (
                    curves.get_mut(&g),
                    step_curves.get_mut(&g),
                    finals.get_mut(&g),
                ) {
                    c.add(&r.episode_rewards);
                    s.add(&r.episode_rewards, &r.episode_steps);
                    f.push(final_mean(&r.episode_rewards, v.goal.window));
                }
            }
        })
        .map_err(read_err)?;
        results.extend(own.into_iter().map(ResultSummary::regrouped));
    }
    skipped.dedup();
    results.sort_by(|a, b| (&a.variant, a.trial, a.agent).cmp(&(&b.variant, b.trial, b.agent)));
    Ok(LoadedDir {
        experiment: split_teams(&exp),
        results,
        curves,
        step_curves,
        finals,
        peers: Vec::new(),
        skipped,
    })
}

/// The trials with exactly `agents` lines; notes the others.
fn complete_trials(
    rs: &[ResultSummary],
    agents: usize,
    path: &Path,
    skipped: &mut Vec<String>,
) -> BTreeSet<usize> {
    let mut per: BTreeMap<usize, usize> = BTreeMap::new();
    for r in rs {
        *per.entry(r.trial).or_default() += 1;
    }
    let mut ok = BTreeSet::new();
    for (trial, n) in per {
        if n == agents {
            ok.insert(trial);
        } else {
            skipped.push(format!(
                "{}: trial {trial} has {n} lines for {agents} agents (unfinished or duplicated)",
                path.display()
            ));
        }
    }
    ok
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_curve_pads_with_the_last_reward_and_matches_two_pass_statistics() {
        let mut c = RewardCurve::new(500);
        c.add(&[10.0, 50.0, 200.0]);
        c.add(&[20.0, 200.0]);
        let (m, s) = c.mean_std();
        assert_eq!(m.len(), 3);
        assert_eq!(m, vec![15.0, 125.0, 200.0]);
        assert_eq!(s, vec![5.0, 75.0, 0.0]);
        assert_eq!(c.range, (10.0, 200.0));
        assert_eq!(c.runs(), 2);
    }

    #[test]
    fn step_curve_takes_each_runs_last_finished_episode_by_each_step_count() {
        let mut c = StepCurve::new(400);
        // Run A ends episodes at 100, 300 and 400 steps; run B at 200 and 250.
        c.add(&[1.0, 2.0, 3.0], &[100, 300, 400]);
        c.add(&[10.0, 20.0], &[200, 250]);
        c.add(&[5.0], &[]); // no step counts: left out
        assert_eq!(c.runs(), 2);
        let pts = c.points();
        let at = |x: f64| *pts.iter().find(|p| p.0 == x).expect("point");
        // Before 100 steps nobody has finished an episode.
        assert!(pts.iter().all(|p| p.0 >= 100.0));
        assert_eq!(at(100.0), (100.0, 1.0, 0.0));
        assert_eq!(at(200.0), (200.0, 5.5, 4.5)); // A: 1, B: 10
        assert_eq!(at(300.0), (300.0, 11.0, 9.0)); // A: 2, B: 20 (padded)
        assert_eq!(at(400.0), (400.0, 11.5, 8.5)); // A: 3, B: 20
        assert_eq!(pts.len(), STEP_POINTS - STEP_POINTS / 4 + 1);
    }
}
