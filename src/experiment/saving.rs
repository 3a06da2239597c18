//! Keeping trained agents: which ones a run writes (`final`, `best`, `ep<N>`) and where,
//! `OUT/<experiment>/agents/<variant>/trial<k>-agent<i>/<tag>.safetensors`.
//!
//! Invariant: saving reads the learner and writes files; it changes nothing a trial's
//! result depends on.

use super::agent_file::{AgentFile, AgentMeta, space_text};
use super::config::{SaveSpec, Variant};
use super::error::RunError;
use crate::agent::{AgentSeeds, Learner};
use crate::env::Space;
use std::path::PathBuf;

/// Where and which trained agents a run saves.
#[derive(Debug, Clone)]
pub struct SavePlan {
    /// The `agents` folder of the experiment's results.
    pub dir: PathBuf,
    /// Which agents.
    pub spec: SaveSpec,
    /// Experiment name (recorded in each file).
    pub experiment: String,
    /// Experiment seed (recorded in each file).
    pub experiment_seed: u64,
}

/// One agent at the moment it is saved.
pub(crate) struct Snapshot<'a> {
    pub learner: &'a dyn Learner,
    pub spaces: &'a (Space, Space),
    pub seeds: AgentSeeds,
    pub rewards: &'a [f64],
    pub steps: u64,
    pub trial: usize,
    pub agent: usize,
}

/// The refusal of a variant whose learner does not save its parameters.
fn not_saved(v: &Variant) -> RunError {
    RunError::Unfit {
        variant: v.name.clone(),
        message: format!(
            "learners of family `{}` do not save their parameters: run without --save / [save]",
            v.agent.settings().family()
        ),
    }
}

/// The mean of the goal window's last rewards, once a window is full.
pub(crate) fn window_mean(rewards: &[f64], window: usize) -> Option<f64> {
    (window >= 1 && rewards.len() >= window)
        .then(|| rewards[rewards.len() - window..].iter().sum::<f64>() / window as f64)
}

impl SavePlan {
    /// The file of one agent's `tag`.
    pub fn path(&self, variant: &str, trial: usize, agent: usize, tag: &str) -> PathBuf {
        self.dir
            .join(variant)
            .join(format!("trial{trial}-agent{agent}"))
            .join(format!("{tag}.safetensors"))
    }

    /// Refuses a learner that cannot be saved before its trial starts.
    pub(crate) fn check(&self, v: &Variant, learner: &dyn Learner) -> Result<(), RunError> {
        learner.save().map(|_| ()).ok_or_else(|| not_saved(v))
    }

    /// Writes `snap` as `tag`.
    pub(crate) fn write(
        &self,
        v: &Variant,
        snap: &Snapshot<'_>,
        tag: &str,
    ) -> Result<(), RunError> {
        let tensors = snap.learner.save().ok_or_else(|| not_saved(v))?;
        let c = snap.learner.counters();
        let file = AgentFile {
            meta: AgentMeta {
                maces_version: env!("CARGO_PKG_VERSION").to_string(),
                experiment: self.experiment.clone(),
                experiment_seed: self.experiment_seed,
                variant: v.clone(),
                trial: snap.trial,
                agent: snap.agent,
                tag: tag.to_string(),
                episodes: snap.rewards.len(),
                steps: snap.steps.max(c.steps),
                updates: c.updates,
                seeds: snap.seeds,
                observation_space: space_text(&snap.spaces.0),
                action_space: space_text(&snap.spaces.1),
                window_mean: window_mean(snap.rewards, v.goal.window),
            },
            tensors,
        };
        file.write(&self.path(&v.name, snap.trial, snap.agent, tag))
            .map_err(RunError::Save)
    }

    /// After an episode: `ep<N>` on every N-th, `best` when the window mean beats `best`.
    pub(crate) fn after_episode(
        &self,
        v: &Variant,
        snap: &Snapshot<'_>,
        best: &mut f64,
    ) -> Result<(), RunError> {
        let n = snap.rewards.len();
        if let Some(k) = self.spec.every
            && n.is_multiple_of(k)
        {
            self.write(v, snap, &format!("ep{n}"))?;
        }
        if self.spec.best
            && let Some(m) = window_mean(snap.rewards, v.goal.window)
            && m > *best
        {
            *best = m;
            self.write(v, snap, "best")?;
        }
        Ok(())
    }
}
