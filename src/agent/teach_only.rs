//! A learner that cannot take others' experiences (on-policy, tile-coded) made a teacher in
//! a sharing team: its own transitions are kept in a buffer its partners draw from, and
//! what they send it is dropped.
//!
//! Invariant: the inner learner sees exactly the steps it would see alone; teaching only
//! reads the buffer, so a teach-only member learns as it would without partners.

use super::TrackedReplay;
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use crate::env::{Action, Step};
use crate::replay::{Replay, Transition};
use crate::sharing::{OccupancyGrid, SharedBatch, Sharer};

/// Transitions a teach-only member keeps for its partners (the newest, first in first out).
pub const TEACH_BUFFER: usize = 50_000;

/// `inner` with a buffer of its own transitions to teach from.
pub struct TeachOnly<L> {
    inner: L,
    buffer: TrackedReplay,
    /// The state and action of the step in flight.
    s: Vec<f32>,
    a: u8,
    id: u8,
    seq: u32,
}

impl<L: Learner> TeachOnly<L> {
    /// Wraps `inner`, whose observations have `dim` values.
    pub fn new(inner: L, dim: usize) -> Self {
        TeachOnly {
            inner,
            buffer: TrackedReplay::new(Replay::new(TEACH_BUFFER, dim, None)),
            s: Vec::with_capacity(dim),
            a: 0,
            id: 0,
            seq: 0,
        }
    }
}

impl<L: Learner> Learner for TeachOnly<L> {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        self.s.clear();
        self.s.extend_from_slice(obs);
        let action = self.inner.act(obs);
        // The trial refuses a teach-only member with continuous actions.
        if let Action::Discrete(a) = action {
            self.a = u8::try_from(a).unwrap_or(u8::MAX);
        }
        action
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        self.buffer.store(
            &Transition {
                s: &self.s,
                a: self.a,
                r: step.reward as f32,
                terminal: step.terminated,
                s2: step.obs,
                origin: self.id,
                seq: self.seq,
            },
            None,
        );
        self.seq = self.seq.wrapping_add(1);
        self.inner.observe(obs, step);
    }
    fn end_episode(&mut self) {
        self.inner.end_episode()
    }
    fn counters(&self) -> Counters {
        self.inner.counters()
    }
    fn scalars(&self) -> Scalars {
        self.inner.scalars()
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        Some(self)
    }
    fn set_id(&mut self, id: u8) {
        self.id = id;
        self.inner.set_id(id)
    }
    fn save(&self) -> Option<Tensors> {
        self.inner.save()
    }
    fn load(&mut self, tensors: &Tensors) -> Result<(), TensorError> {
        self.inner.load(tensors)
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        self.inner.greedy(obs)
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        self.inner.action_values(obs)
    }
    crate::state::wrapper_state!("a teach-only learner"; buffer, s, a, seq);
}

impl<L: Learner> Sharer for TeachOnly<L> {
    fn grid(&self) -> Option<&OccupancyGrid> {
        self.buffer.grid.as_ref()
    }
    fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        (&mut self.buffer.replay, self.buffer.grid.as_ref())
    }
    /// Drops the batch: the inner learner cannot learn from others' experiences.
    fn receive(&mut self, _batch: &SharedBatch, _priority: bool, _skip_known: bool) -> u64 {
        0
    }
    fn keep_grid(&mut self, grid: OccupancyGrid) {
        self.buffer.grid = Some(grid);
    }
    fn keep_provenance(&mut self) {}
}
