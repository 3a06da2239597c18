//! The off-policy core that DQN and DDPG sit on (and that later replay learners reuse): the
//! tracked replay buffer with its sharing face, the sampling generator and batch, the
//! learn cadence (warm-up, minimum buffer, every k steps), the target-network schedule, and
//! the counters (steps, updates, last loss, the agent's id and sequence numbers).
//!
//! Invariant: a learner's own step goes through [`OffPolicyCore::record`] once, which stamps
//! it with the next sequence number, stores it and says whether an update is due; the
//! step's index it returns is the one the cadence and schedules read, so every learner on
//! the core counts steps the same way.

pub mod box_learner;
pub mod exploration;
mod tracked;
pub mod twin_critic;

pub use tracked::{HasTrackedReplay, TrackedReplay};

use super::traits::Counters;
use crate::env::Step;
use crate::replay::{Batch, Replay, Transition};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// When an off-policy learner updates: from its `warmup`-th own step on, once the buffer
/// holds at least `min_len` transitions, on every `every`-th step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Cadence {
    /// Own steps taken before the first update may come.
    pub warmup: u64,
    /// Transitions the buffer must hold.
    pub min_len: usize,
    /// Steps between updates (≥ 1).
    pub every: u64,
}

impl Cadence {
    /// True when step `index` (0-based, own steps) with `len` transitions held updates.
    #[inline]
    pub fn due(&self, index: u64, len: usize) -> bool {
        index >= self.warmup && len >= self.min_len && index.is_multiple_of(self.every.max(1))
    }
}

/// How a target network follows the online network.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetUpdate {
    /// θ⁻ ← τθ + (1−τ)θ⁻ after every env step.
    Soft {
        /// τ.
        tau: f64,
    },
    /// θ⁻ ← θ every `every` env steps.
    Hard {
        /// Period in env steps.
        every: u64,
    },
}

/// What the target network does after step `index`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetMove {
    /// Nothing.
    Stay,
    /// A Polyak step with this τ.
    Soft(f64),
    /// A full copy of the online network.
    Copy,
}

impl TargetUpdate {
    /// The move after step `index` (0-based, own steps).
    #[inline]
    pub fn after_step(self, index: u64) -> TargetMove {
        match self {
            TargetUpdate::Soft { tau } => TargetMove::Soft(tau),
            TargetUpdate::Hard { every } if every > 0 && index.is_multiple_of(every) => {
                TargetMove::Copy
            }
            TargetUpdate::Hard { .. } => TargetMove::Stay,
        }
    }
}

/// One recorded own step: its index and whether an update is due after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// The step's index (0-based, own steps).
    pub index: u64,
    /// An update is due.
    pub learn: bool,
}

/// The state every off-policy learner keeps besides its networks.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OffPolicyCore {
    /// The buffer with its grid and provenance index.
    pub replay: TrackedReplay,
    /// The last sampled mini-batch (a workspace: not part of the saved state).
    #[serde(skip)]
    pub batch: Batch,
    sampling: Rng,
    cadence: Cadence,
    timeout_is_terminal: bool,
    steps: u64,
    updates: u64,
    last_loss: f32,
    id: u8,
    own_seq: u32,
    /// `sharing.age_decay`: received experiences weigh `decay^age` in the loss (set from
    /// the config when the trial is built, so not part of the saved state).
    #[serde(skip)]
    age_decay: Option<f64>,
}

impl OffPolicyCore {
    /// A core over `replay`, sampling from a generator seeded with `sampling_seed`; with
    /// `timeout_is_terminal` a truncated step is stored as terminal.
    pub fn new(
        replay: Replay,
        sampling_seed: u64,
        cadence: Cadence,
        timeout_is_terminal: bool,
    ) -> Self {
        OffPolicyCore {
            replay: TrackedReplay::new(replay),
            batch: Batch::default(),
            sampling: Rng::new(sampling_seed),
            cadence,
            timeout_is_terminal,
            steps: 0,
            updates: 0,
            last_loss: 0.0,
            id: 0,
            own_seq: 0,
            age_decay: None,
        }
    }

    /// Stores the own step from row `s` by action `a` to row `s2` under the next sequence
    /// number and counts it; says whether an update is due.
    #[inline]
    pub fn record(&mut self, s: &[f32], a: u8, step: &Step<'_>, s2: &[f32]) -> Tick {
        let terminal = self.is_terminal(step);
        self.store_own(s, a, step.reward as f32, terminal, s2);
        self.tick()
    }

    /// True when `step` is stored as terminal (a time limit only with `timeout_is_terminal`).
    #[inline]
    pub fn is_terminal(&self, step: &Step<'_>) -> bool {
        step.terminated || (step.truncated && self.timeout_is_terminal)
    }

    /// Stores an own transition under the next sequence number; returns its slot.
    #[inline]
    pub fn store_own(&mut self, s: &[f32], a: u8, r: f32, terminal: bool, s2: &[f32]) -> usize {
        let slot = self.replay.replay.ring.next_slot();
        let t = Transition {
            s,
            a,
            r,
            terminal,
            s2,
            origin: self.id,
            seq: self.own_seq,
        };
        self.replay.store(&t, None);
        self.own_seq = self.own_seq.wrapping_add(1);
        slot
    }

    /// Counts one own step; says whether an update is due after it.
    #[inline]
    pub fn tick(&mut self) -> Tick {
        let index = self.steps;
        self.steps += 1;
        Tick {
            index,
            learn: self.cadence.due(index, self.replay.replay.len()),
        }
    }

    /// Draws a mini-batch of `n` into [`OffPolicyCore::batch`] (`beta`: PER's importance
    /// exponent; `feature_major`: the states laid out `[feature][lane]`).
    pub fn sample(&mut self, n: usize, beta: f64, feature_major: bool) {
        self.replay
            .replay
            .sample(&mut self.sampling, n, beta, &mut self.batch, feature_major);
    }

    /// Counts one update with its loss.
    pub fn updated(&mut self, loss: f32) {
        self.last_loss = loss;
        self.updates += 1;
    }

    /// Own steps recorded so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Updates made so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }
    /// Loss of the most recent update.
    pub fn last_loss(&self) -> f32 {
        self.last_loss
    }
    /// Steps and updates, as the trial reads them.
    pub fn counters(&self) -> Counters {
        Counters {
            steps: self.steps,
            updates: self.updates,
        }
    }
    /// This agent's index in its trial.
    pub fn id(&self) -> u8 {
        self.id
    }
    /// Experiences this agent has made (the next own sequence number).
    pub fn made(&self) -> u32 {
        self.own_seq
    }
    /// Weighs received experiences `a` own steps old by `decay^a` in the loss from now on.
    pub fn set_age_decay(&mut self, decay: f64) {
        self.age_decay = Some(decay);
    }
    /// Multiplies the sampled batch's weights (all 1 without prioritized replay) by
    /// `age_decay^age` for each received experience, its age read in this agent's own
    /// experiences made since (its maker's in a Markov game, where all step together).
    pub fn decay_received_weights(&mut self) {
        let Some(d) = self.age_decay else {
            return;
        };
        let b = &mut self.batch;
        if b.w.is_empty() {
            b.w.resize(b.n, 1.0);
        }
        for (w, &slot) in b.w.iter_mut().zip(&b.idx) {
            let m = self.replay.replay.ring.meta(slot);
            if m.origin != self.id {
                let age = self.own_seq.wrapping_sub(m.seq).wrapping_sub(1);
                *w *= d.powf(f64::from(age)) as f32;
            }
        }
    }
    /// Sets the agent's index (the origin stamped on its experiences).
    pub fn set_id(&mut self, id: u8) {
        self.id = id;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cadence_waits_for_warmup_buffer_and_period() {
        let c = Cadence {
            warmup: 4,
            min_len: 2,
            every: 2,
        };
        // Step 4 is the first at the warm-up's end; 0 and 2 fall inside it.
        let due: Vec<u64> = (0..10).filter(|&i| c.due(i, i as usize + 1)).collect();
        assert_eq!(due, vec![4, 6, 8]);
        assert!(!c.due(4, 1), "a buffer below min_len never updates");
    }

    #[test]
    fn hard_targets_copy_on_their_period_only() {
        let moves: Vec<TargetMove> = (0..5)
            .map(|i| TargetUpdate::Hard { every: 2 }.after_step(i))
            .collect();
        use TargetMove::{Copy, Stay};
        assert_eq!(moves, vec![Copy, Stay, Copy, Stay, Copy]);
        assert_eq!(
            TargetUpdate::Hard { every: 0 }.after_step(0),
            TargetMove::Stay
        );
        assert_eq!(
            TargetUpdate::Soft { tau: 0.5 }.after_step(7),
            TargetMove::Soft(0.5)
        );
    }

    #[test]
    fn record_stamps_sequence_and_terminal() {
        let replay = Replay::new(8, 1, None);
        let cadence = Cadence {
            warmup: 0,
            min_len: 2,
            every: 1,
        };
        let mut core = OffPolicyCore::new(replay, 1, cadence, true);
        core.set_id(3);
        let step = Step {
            obs: &[1.0],
            reward: 1.0,
            terminated: false,
            truncated: true,
        };
        let t0 = core.record(&[0.0], 1, &step, &[1.0]);
        let t1 = core.record(&[1.0], 0, &step, &[2.0]);
        assert_eq!(
            (t0.index, t0.learn, t1.index, t1.learn),
            (0, false, 1, true)
        );
        let m = core.replay.replay.ring.meta(1);
        assert_eq!((m.origin, m.seq, m.terminal), (3, 1, true));
        assert_eq!(core.counters().steps, 2);
    }
}
