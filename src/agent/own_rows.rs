//! The rows a learner wrapper keeps of its learner's own steps, to teach its partners from
//! ([`TeachOnly`](super::TeachOnly), [`Aggregated`](super::Aggregated)), and the forwarding
//! of the [`Learner`](super::Learner) methods such wrappers leave to their inner learner.
//!
//! Invariant: one stored transition per own step, stamped with the agent's id and the
//! next sequence number, as the off-policy core stamps its own.

use super::TrackedReplay;
use crate::env::{Action, Step};
use crate::replay::{Replay, Transition};
use crate::sharing::OccupancyGrid;
use serde::{Deserialize, Serialize};

/// A buffer of own transitions with the state and action of the step in flight.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct OwnRows {
    /// The buffer with its grid.
    pub buffer: TrackedReplay,
    s: Vec<f32>,
    a: u8,
    /// The agent's index (the origin stamped on its rows).
    pub id: u8,
    seq: u32,
}

impl OwnRows {
    /// A buffer of `capacity` rows of `dim` values.
    pub fn new(capacity: usize, dim: usize) -> Self {
        OwnRows {
            buffer: TrackedReplay::new(Replay::new(capacity.max(1), dim, None)),
            s: Vec::with_capacity(dim),
            a: 0,
            id: 0,
            seq: 0,
        }
    }

    /// Notes the state `obs` and the discrete action taken on it.
    pub fn acted(&mut self, obs: &[f32], action: &Action<'_>) {
        self.s.clear();
        self.s.extend_from_slice(obs);
        // The trial lets only discrete-action learners keep rows of their own.
        if let Action::Discrete(a) = action {
            self.a = u8::try_from(*a).unwrap_or(u8::MAX);
        }
    }

    /// Stores the step that followed the noted state and action.
    pub fn observed(&mut self, step: &Step<'_>) {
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
    }

    /// Rows made so far (the next sequence number).
    pub fn made(&self) -> u32 {
        self.seq
    }

    /// The grid kept in step with the buffer.
    pub fn grid(&self) -> Option<&OccupancyGrid> {
        self.buffer.grid.as_ref()
    }

    /// Buffer and grid, as a teacher reads them.
    pub fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        (&mut self.buffer.replay, self.buffer.grid.as_ref())
    }
}

/// [`Learner`](super::Learner) methods a wrapper with an `inner` learner hands to it as
/// they are.
macro_rules! forward_to_inner {
    ($($method:ident),+) => { $(forward_to_inner!(@ $method);)+ };
    (@ end_episode) => { fn end_episode(&mut self) { self.inner.end_episode() } };
    (@ counters) => { fn counters(&self) -> Counters { self.inner.counters() } };
    (@ scalars) => { fn scalars(&self) -> Scalars { self.inner.scalars() } };
    (@ save) => { fn save(&self) -> Option<Tensors> { self.inner.save() } };
    (@ load) => {
        fn load(&mut self, tensors: &Tensors) -> Result<(), TensorError> { self.inner.load(tensors) }
    };
    (@ sharer) => { fn sharer(&mut self) -> Option<&mut dyn Sharer> { self.inner.sharer() } };
    (@ set_id) => { fn set_id(&mut self, id: u8) { self.inner.set_id(id) } };
    (@ greedy) => { fn greedy(&mut self, obs: &[f32]) -> Action<'_> { self.inner.greedy(obs) } };
    (@ action_values) => {
        fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> { self.inner.action_values(obs) }
    };
}
pub(crate) use forward_to_inner;
