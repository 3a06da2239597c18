//! A learner on aggregated states (a tabular learner with `env.state_bins`) in a team of
//! learners that see the raw observations: it keeps and teaches its experiences as raw
//! rows, and learns from raw rows it receives by aggregating them, so a Q-table can learn
//! from a DQN and teach it.
//!
//! Invariant: the inner learner sees exactly what it would see through
//! [`AggregatedStates`](crate::discretize::AggregatedStates) (the same cell of every
//! observation); only the rows it shares are raw.

use super::own_rows::{OwnRows, forward_to_inner};
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use crate::discretize::{DiscretizeError, Discretizer};
use crate::env::{Action, Step};
use crate::replay::Replay;
use crate::sharing::{OccupancyGrid, SharedBatch, Sharer};

/// `inner`, a learner of `Discrete(cells)` observations, driven by raw observations.
pub struct Aggregated<L> {
    inner: L,
    disc: Discretizer,
    /// Raw rows of its own and received experiences, to teach from.
    rows: OwnRows,
    /// The cell of the step in flight, and of its next state.
    cell: [f32; 1],
    next: [f32; 1],
    /// A received batch in cells (reused).
    cells: SharedBatch,
}

impl<L: Learner> Aggregated<L> {
    /// Wraps `inner`; `bins[v]` bins between `bounds[v]` per raw variable, and a raw-row
    /// buffer of `capacity` experiences.
    pub fn new(
        inner: L,
        bounds: &[(f32, f32)],
        bins: &[usize],
        capacity: usize,
    ) -> Result<Self, DiscretizeError> {
        Ok(Aggregated {
            inner,
            disc: Discretizer::new(bounds, bins, &[0.0])?,
            rows: OwnRows::new(capacity, bounds.len()),
            cell: [0.0],
            next: [0.0],
            cells: SharedBatch::default(),
        })
    }

    fn cell_of(&self, obs: &[f32]) -> f32 {
        self.disc.state_index(0, obs) as f32
    }
}

impl<L: Learner> Learner for Aggregated<L> {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        self.cell = [self.cell_of(obs)];
        let action = self.inner.act(&self.cell);
        self.rows.acted(obs, &action);
        action
    }
    fn observe(&mut self, _obs: &[f32], step: &Step<'_>) {
        self.rows.observed(step);
        self.next = [self.cell_of(step.obs)];
        let seen = Step {
            obs: &self.next,
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
        };
        self.inner.observe(&self.cell, &seen);
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        Some(self)
    }
    fn set_id(&mut self, id: u8) {
        self.rows.id = id;
        self.inner.set_id(id)
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        self.cell = [self.cell_of(obs)];
        self.inner.greedy(&self.cell)
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        self.cell = [self.cell_of(obs)];
        self.inner.action_values(&self.cell)
    }
    forward_to_inner!(end_episode, counters, scalars, save, load);
    crate::state::wrapper_state!("an aggregated-state learner"; rows, cell, next);
}

impl<L: Learner> Sharer for Aggregated<L> {
    fn grid(&self) -> Option<&OccupancyGrid> {
        self.rows.grid()
    }
    fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        self.rows.teacher_view()
    }
    fn made(&self) -> u32 {
        self.rows.made()
    }
    /// Keeps the raw rows to teach from, and gives the inner learner their cells.
    fn receive(&mut self, batch: &SharedBatch, teacher_priority: bool, skip_known: bool) -> u64 {
        let own = self.rows.id;
        self.rows
            .buffer
            .receive(batch, own, teacher_priority, skip_known);
        let d = batch.dim;
        let mut c = std::mem::take(&mut self.cells);
        // Every column but the states as sent; the states as cells.
        (c.from, c.to, c.round, c.dim) = (batch.from, batch.to, batch.round, 1);
        c.a.clone_from(&batch.a);
        c.r.clone_from(&batch.r);
        c.terminal.clone_from(&batch.terminal);
        c.origin.clone_from(&batch.origin);
        c.seq.clone_from(&batch.seq);
        c.priority.clone_from(&batch.priority);
        c.s.clear();
        c.s2.clear();
        for k in 0..batch.len() {
            c.s.push(self.cell_of(&batch.s[k * d..(k + 1) * d]));
            c.s2.push(self.cell_of(&batch.s2[k * d..(k + 1) * d]));
        }
        let taken = self
            .inner
            .sharer()
            .map_or(0, |s| s.receive(&c, teacher_priority, skip_known));
        self.cells = c;
        taken
    }
    fn keep_grid(&mut self, grid: OccupancyGrid) {
        self.rows.buffer.grid = Some(grid);
    }
    fn keep_provenance(&mut self) {
        self.rows.buffer.keep_provenance();
        if let Some(s) = self.inner.sharer() {
            s.keep_provenance();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records the observations it is shown.
    #[derive(Default)]
    struct Recorder {
        seen: Vec<(f32, f32)>,
    }

    impl Learner for Recorder {
        fn act(&mut self, _obs: &[f32]) -> Action<'_> {
            Action::Discrete(1)
        }
        fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
            self.seen.push((obs[0], step.obs[0]));
        }
        fn counters(&self) -> Counters {
            Counters::default()
        }
    }

    #[test]
    fn the_learner_sees_cells_and_the_buffer_keeps_raw_rows() {
        let bounds = [(0.0, 1.0), (-1.0, 1.0)];
        let mut a = Aggregated::new(Recorder::default(), &bounds, &[2, 4], 10).expect("fits");
        let (s, s2) = ([0.7f32, -0.6], [0.2f32, 0.9]);
        let _ = a.act(&s);
        let step = Step {
            obs: &s2,
            reward: 1.0,
            terminated: false,
            truncated: false,
        };
        a.observe(&s, &step);
        // Row-major cells: 0.7 is bin 1 of 2, -0.6 bin 0 of 4 → 4; 0.2 → 0, 0.9 → 3.
        assert_eq!(a.inner.seen, vec![(4.0, 3.0)]);
        let (replay, _) = Sharer::teacher_view(&mut a);
        assert_eq!(replay.ring.dim(), 2, "raw rows");
        assert_eq!(replay.len(), 1);
    }
}
