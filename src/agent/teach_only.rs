//! A learner that cannot take others' experiences (on-policy, tile-coded) made a teacher in
//! a sharing team: its own transitions are kept in a buffer its partners draw from, and
//! what they send it is dropped.
//!
//! Invariant: the inner learner sees exactly the steps it would see alone; teaching only
//! reads the buffer, so a teach-only member learns as it would without partners.

use super::own_rows::{OwnRows, forward_to_inner};
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use crate::env::{Action, Step};
use crate::replay::Replay;
use crate::sharing::{OccupancyGrid, SharedBatch, Sharer};

/// Transitions a teach-only member keeps for its partners (the newest, first in first out).
pub const TEACH_BUFFER: usize = 50_000;

/// `inner` with a buffer of its own transitions to teach from.
pub struct TeachOnly<L> {
    inner: L,
    rows: OwnRows,
}

impl<L: Learner> TeachOnly<L> {
    /// Wraps `inner`, whose observations have `dim` values.
    pub fn new(inner: L, dim: usize) -> Self {
        TeachOnly {
            inner,
            rows: OwnRows::new(TEACH_BUFFER, dim),
        }
    }
}

impl<L: Learner> Learner for TeachOnly<L> {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        let action = self.inner.act(obs);
        self.rows.acted(obs, &action);
        action
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        self.rows.observed(step);
        self.inner.observe(obs, step);
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        Some(self)
    }
    fn set_id(&mut self, id: u8) {
        self.rows.id = id;
        self.inner.set_id(id)
    }
    forward_to_inner!(
        end_episode,
        counters,
        scalars,
        save,
        load,
        greedy,
        action_values
    );
    crate::state::wrapper_state!("a teach-only learner"; rows);
}

impl<L: Learner> Sharer for TeachOnly<L> {
    fn grid(&self) -> Option<&OccupancyGrid> {
        self.rows.grid()
    }
    fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        self.rows.teacher_view()
    }
    fn made(&self) -> u32 {
        self.rows.made()
    }
    /// Drops the batch: the inner learner cannot learn from others' experiences.
    fn receive(&mut self, _batch: &SharedBatch, _priority: bool, _skip_known: bool) -> u64 {
        0
    }
    fn keep_grid(&mut self, grid: OccupancyGrid) {
        self.rows.buffer.grid = Some(grid);
    }
    fn keep_provenance(&mut self) {}
}
