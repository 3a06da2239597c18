//! Mid-trial checkpoints: a trial's whole state between two rounds (every agent's learner
//! and environment, its sharing state, rewards and counters) in
//! `OUT/<experiment>/checkpoints/<variant>/trial<k>.ckpt`, so a killed run resumes the trial
//! where it stopped and writes the same result line, bit for bit.
//!
//! File: `MACESCKP`, the layout version (u32 LE), the CRC-32 of the payload (u32 LE), the
//! payload (postcard: maces version, experiment seed, the variant's JSON, trial, state).
//!
//! Invariant: a checkpoint is written atomically (a `.tmp` beside it, renamed), and it is
//! only loaded into the trial it was written by: same experiment seed, same variant JSON,
//! same trial, else the run stops with an error naming the file.

use super::config::Variant;
use super::error::RunError;
use crate::sharing::PeerState;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"MACESCKP";

/// The checkpoint layout this maces writes and reads.
pub const CHECKPOINT_VERSION: u32 = 1;

/// Where a run keeps its trials' checkpoints, and how often it writes them.
#[derive(Debug, Clone)]
pub struct CheckpointPlan {
    /// The experiment's `checkpoints` folder.
    pub dir: PathBuf,
    /// Write after every this many rounds (episodes per agent); `None`: only read.
    pub every: Option<usize>,
    /// Experiment seed (a checkpoint of another seed is refused).
    pub experiment_seed: u64,
}

/// One agent's state between rounds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct MemberState {
    pub env: Vec<u8>,
    pub learner: Vec<u8>,
    pub peer: PeerState,
    pub env_seed: Option<u64>,
    pub rewards: Vec<f64>,
    /// Env steps when each episode ended.
    pub ends: Vec<u64>,
    pub steps: u64,
    pub best: f64,
}

/// A trial's state between rounds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct TrialState {
    /// Rounds played.
    pub round: u64,
    /// Seconds spent sharing so far.
    pub sharing_s: f64,
    pub members: Vec<MemberState>,
}

#[derive(Serialize, Deserialize)]
struct Payload {
    maces_version: String,
    experiment_seed: u64,
    variant: String,
    trial: usize,
    state: TrialState,
}

fn ckpt_err(path: &Path, what: impl Into<String>) -> RunError {
    RunError::Checkpoint {
        path: path.to_path_buf(),
        what: what.into(),
    }
}

impl CheckpointPlan {
    /// The file of trial `trial` of `variant`.
    pub fn path(&self, variant: &str, trial: usize) -> PathBuf {
        self.dir.join(variant).join(format!("trial{trial}.ckpt"))
    }

    /// True when a state is due after `round` rounds.
    pub(crate) fn due(&self, round: u64) -> bool {
        self.every
            .is_some_and(|k| round > 0 && round.is_multiple_of(k as u64))
    }

    /// Writes the state of trial `trial` of `v`.
    pub(crate) fn write(
        &self,
        v: &Variant,
        trial: usize,
        state: TrialState,
    ) -> Result<(), RunError> {
        let path = self.path(&v.name, trial);
        let payload = Payload {
            maces_version: env!("CARGO_PKG_VERSION").to_string(),
            experiment_seed: self.experiment_seed,
            variant: serde_json::to_string(v).map_err(|e| ckpt_err(&path, e.to_string()))?,
            trial,
            state,
        };
        let body = crate::state::encode(&payload);
        let mut bytes = Vec::with_capacity(16 + body.len());
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        bytes.extend_from_slice(&body);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| ckpt_err(dir, e.to_string()))?;
        }
        super::results::replace_file(&path, &bytes).map_err(|(p, e)| ckpt_err(&p, e.to_string()))
    }

    /// The saved state of trial `trial` of `v`, if it has one.
    pub(crate) fn read(&self, v: &Variant, trial: usize) -> Result<Option<TrialState>, RunError> {
        let path = self.path(&v.name, trial);
        if !path.exists() {
            return Ok(None);
        }
        if !path.is_file() {
            return Err(ckpt_err(&path, "not a regular file: move it away"));
        }
        let bytes = std::fs::read(&path).map_err(|e| ckpt_err(&path, e.to_string()))?;
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(ckpt_err(&path, "not a maces checkpoint"));
        }
        let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if version != CHECKPOINT_VERSION {
            return Err(ckpt_err(
                &path,
                format!(
                    "checkpoint layout version {version}; this maces reads {CHECKPOINT_VERSION}: \
                     delete it to run the trial from its start"
                ),
            ));
        }
        let crc = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]);
        let body = &bytes[16..];
        if crc32fast::hash(body) != crc {
            return Err(ckpt_err(
                &path,
                "damaged (checksum mismatch): delete it to run the trial from its start",
            ));
        }
        let p: Payload = crate::state::decode(body, "a trial checkpoint")
            .map_err(|e| ckpt_err(&path, e.to_string()))?;
        let mine = serde_json::to_string(v).map_err(|e| ckpt_err(&path, e.to_string()))?;
        if p.experiment_seed != self.experiment_seed || p.variant != mine || p.trial != trial {
            return Err(ckpt_err(
                &path,
                "written by another config, seed or trial: delete it to run the trial from its start",
            ));
        }
        Ok(Some(p.state))
    }

    /// Deletes the checkpoint of a trial whose result is written.
    pub(crate) fn remove(&self, v: &Variant, trial: usize) -> Result<(), RunError> {
        let path = self.path(&v.name, trial);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(ckpt_err(&path, e.to_string())),
        }
    }
}
