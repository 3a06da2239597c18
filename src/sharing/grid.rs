//! The occupancy grid: how many experiences of a buffer fall in each joint
//! (tiling, state bins…, action) cell, and which ring slots they are.

use super::occupancy::CellMap;
use crate::discretize::{Discretizer, block_mean};
use std::collections::{BTreeMap, VecDeque};

/// Sparse counts of a replay buffer's experiences per joint state–action cell.
///
/// Kept in step with the ring: [`OccupancyGrid::insert`] after each push and
/// [`OccupancyGrid::evict`] before a push overwrites a slot. Only non-empty cells are
/// stored (a `BTreeMap`, so iteration is in cell order and deterministic).
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    map: CellMap,
    /// Entries over all cells (experiences × tilings).
    entries: usize,
    n_actions: usize,
    /// Non-empty cell → index of its FIFO of ring slots in `lists`.
    cells: BTreeMap<u64, u32>,
    /// FIFOs of ring slots (oldest first); emptied ones are kept in `free` for reuse, so
    /// cells coming and going do not allocate.
    lists: Vec<VecDeque<u32>>,
    free: Vec<u32>,
    /// The cells of each ring slot (one per tiling), so eviction needs no state.
    slot_cells: Vec<u64>,
    /// Block-mean pooling applied to states before discretising (image stacks).
    pooling: Option<Pooling>,
    features: Vec<f32>,
}

/// Block-mean pooling of a `(c, h, w)` state into `(c/bc, h/bh, w/bw)` features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pooling {
    /// State shape.
    pub shape: (usize, usize, usize),
    /// Block shape.
    pub block: (usize, usize, usize),
}

impl OccupancyGrid {
    /// An empty grid over `disc` × `n_actions` (the thesis's joint grid).
    pub fn new(disc: Discretizer, n_actions: usize) -> Self {
        Self::with_map(CellMap::Grid(disc), n_actions)
    }
    /// An empty grid over the cells of `map` × `n_actions`.
    pub fn with_map(map: CellMap, n_actions: usize) -> Self {
        OccupancyGrid {
            map,
            entries: 0,
            n_actions,
            cells: BTreeMap::new(),
            lists: Vec::new(),
            free: Vec::new(),
            slot_cells: Vec::new(),
            pooling: None,
            features: Vec::new(),
        }
    }
    /// The same grid over block means of the state (the image grid of spec §5).
    pub fn with_pooling(mut self, pooling: Pooling) -> Self {
        self.pooling = Some(pooling);
        self
    }
    /// The occupancy measure.
    pub fn map(&self) -> &CellMap {
        &self.map
    }
    /// Adds ring slot `slot` holding (s, a) to its cell in every tiling.
    pub fn insert(&mut self, slot: u32, s: &[f32], a: usize) {
        let t_n = self.map.tilings();
        let at = slot as usize * t_n;
        if self.slot_cells.len() < at + t_n {
            self.slot_cells.resize(at + t_n, 0);
        }
        let state: &[f32] = match self.pooling {
            Some(p) => {
                self.features = block_mean(s, p.shape, p.block);
                &self.features
            }
            None => s,
        };
        for t in 0..t_n {
            let c = self.map.cell(t, state, a, self.n_actions);
            self.slot_cells[at + t] = c;
            let (lists, free) = (&mut self.lists, &mut self.free);
            let i = *self.cells.entry(c).or_insert_with(|| match free.pop() {
                Some(i) => i,
                None => {
                    lists.push(VecDeque::new());
                    (lists.len() - 1) as u32
                }
            });
            self.lists[i as usize].push_back(slot);
        }
        self.entries += t_n;
    }
    /// Removes ring slot `slot` (about to be overwritten): the oldest entry of each of its cells.
    pub fn evict(&mut self, slot: u32) {
        let t_n = self.map.tilings();
        let at = slot as usize * t_n;
        for t in 0..t_n {
            let c = self.slot_cells[at + t];
            if let Some(&i) = self.cells.get(&c) {
                self.entries -= 1;
                let list = &mut self.lists[i as usize];
                let front = list.pop_front();
                debug_assert_eq!(front, Some(slot), "grid out of step with the ring");
                if list.is_empty() {
                    self.cells.remove(&c);
                    self.free.push(i);
                }
            }
        }
    }
    /// Experiences counted in cell `c`.
    pub fn count(&self, c: u64) -> usize {
        self.cells
            .get(&c)
            .map_or(0, |&i| self.lists[i as usize].len())
    }
    /// Number of non-empty cells.
    pub fn non_empty(&self) -> usize {
        self.cells.len()
    }
    /// Total entries (experiences × tilings).
    pub fn entries(&self) -> usize {
        self.entries
    }
    /// The count above which a cell is explored: `zeta`, or with `relative = Some(r)`,
    /// ⌊r × the mean count of the non-empty cells⌋ — a threshold that means the same for
    /// measures with few or many cells.
    pub fn threshold(&self, zeta: usize, relative: Option<f64>) -> usize {
        match relative {
            None => zeta,
            Some(_) if self.cells.is_empty() => 0,
            Some(r) => (r * self.entries as f64 / self.cells.len() as f64).floor() as usize,
        }
    }
    /// The cells with count > ζ, sorted: the complement of a request's mask (count ≤ ζ,
    /// zero included), which is what a request carries.
    pub fn explored(&self, zeta: usize) -> Vec<u64> {
        self.cells
            .iter()
            .filter(|(_, i)| self.lists[**i as usize].len() > zeta)
            .map(|(c, _)| *c)
            .collect()
    }
    /// Non-empty cells and their ring slots (oldest first), in cell order.
    pub fn iter(&self) -> impl Iterator<Item = (u64, &VecDeque<u32>)> {
        self.cells
            .iter()
            .map(|(c, i)| (*c, &self.lists[*i as usize]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(offsets: &[f64]) -> OccupancyGrid {
        OccupancyGrid::new(Discretizer::new(&[(0.0, 1.0)], &[4], offsets).unwrap(), 2)
    }

    #[test]
    fn counts_follow_insert_and_evict() {
        let mut g = grid(&[0.0]);
        g.insert(0, &[0.1], 0);
        g.insert(1, &[0.1], 0);
        g.insert(2, &[0.9], 1);
        assert_eq!(g.count(0), 2);
        assert_eq!(g.count(3 * 2 + 1), 1);
        assert_eq!(g.explored(1), vec![0]);
        g.evict(0);
        assert_eq!(g.count(0), 1);
        g.evict(1);
        assert_eq!(g.non_empty(), 1);
    }

    #[test]
    fn a_relative_threshold_scales_with_the_mean_count() {
        let mut g = grid(&[0.0]);
        assert_eq!(g.threshold(10, Some(1.0)), 0, "empty grid");
        for (slot, x) in [0.1f32, 0.1, 0.1, 0.1, 0.9, 0.9].iter().enumerate() {
            g.insert(slot as u32, &[*x], 0);
        }
        // Two non-empty cells holding 4 and 2: mean 3.
        assert_eq!(g.threshold(10, None), 10);
        assert_eq!(g.threshold(10, Some(1.0)), 3);
        assert_eq!(g.explored(g.threshold(10, Some(1.0))), vec![0]);
        assert_eq!(g.threshold(10, Some(0.5)), 1);
        g.evict(0);
        assert_eq!(g.entries(), 5);
    }

    #[test]
    fn tilings_count_each_experience_once_per_tiling() {
        let mut g = grid(&[0.0, 0.1]);
        g.insert(0, &[0.2], 1);
        assert_eq!(g.entries(), 2);
        assert_eq!(g.non_empty(), 2);
        // Tiling 1 shifts edges up by 0.1 (range 1): 0.2 is in bin 0 there, bin 0 in tiling 0.
        assert_eq!(g.count(1), 1);
        assert_eq!(g.count(4 * 2 + 1), 1, "tiling 1, bin 0, action 1");
    }
}
