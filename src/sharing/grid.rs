//! The occupancy grid: how many experiences of a buffer fall in each joint
//! (tiling, state bins…, action) cell, and which ring slots they are.
//!
//! The cell index hashes with rustc-hash's FxHash: every received experience looks its cell
//! up, and on 2 000 cell ids a lookup took 2.2–3.0 ns against 8.6–10.9 ns with the standard
//! library's SipHash (three runs of 5 M lookups on this project's machine); cell ids are
//! not attacker-controlled, so SipHash's protection buys nothing here. Where the whole cell
//! space is small (CartPole's 10⁴ bins × 2 actions) the index is a flat table instead: one
//! load per lookup, no hashing or probing.

use super::occupancy::CellMap;
use crate::discretize::{Discretizer, block_mean};
use rustc_hash::FxHashMap;
use std::collections::VecDeque;

/// No list: an entry of a slot that was never inserted (or already evicted).
const NONE: u32 = u32::MAX;

/// Fresh or emptied cells tolerated (at least) before the sorted order is rebuilt.
const SETTLE_MIN: usize = 64;

/// The sorted order is rebuilt once fresh cells exceed 1/this of it (each iteration sorts
/// the fresh ones) or empties exceed 1/this of the live cells (each iteration skips them):
/// an O(cells) merge every cells/this changes.
const SETTLE_SHARE: usize = 16;

/// Sparse counts of a replay buffer's experiences per joint state–action cell.
///
/// Kept in step with the ring: [`OccupancyGrid::insert`] after each push and
/// [`OccupancyGrid::evict`] before a push overwrites a slot. A hash index finds a cell's
/// FIFO of ring slots in O(1); cells that empty keep their FIFO (so cells coming and going
/// neither allocate nor rebalance a tree) until empties exceed 1/16 of the live cells.
/// Iteration is in cell order: a sorted list of cells merged with the few cells created
/// since the list was last rebuilt, so results do not depend on hashing.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OccupancyGrid {
    map: CellMap,
    /// Entries over all cells (experiences × tilings).
    entries: usize,
    n_actions: usize,
    /// Cell → index of its FIFO in `lists` (live or emptied).
    index: CellIndex,
    /// Per list: its ring slots (oldest first).
    lists: Vec<VecDeque<u32>>,
    /// Per list: its length, dense (a pass over the cells reads these, not the lists).
    counts: Vec<u32>,
    /// Lists not in the index, ready for reuse.
    free: Vec<u32>,
    /// (cell, list) of the indexed lists, sorted by cell.
    order: Vec<(u64, u32)>,
    /// (cell, list) of lists indexed since `order` was last merged, unsorted.
    fresh: Vec<(u64, u32)>,
    /// The previous `order`'s buffer, reused by the next merge (no large allocation).
    spare: Vec<(u64, u32)>,
    /// Lists in the index that hold no slot.
    empty: usize,
    /// The list of each (ring slot, tiling), so eviction needs neither state nor lookup.
    slot_lists: Vec<u32>,
    /// Block-mean pooling applied to states before discretising (image stacks).
    pooling: Option<Pooling>,
    features: Vec<f32>,
}

/// Block-mean pooling of a `(c, h, w)` state into `(c/bc, h/bh, w/bw)` features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Pooling {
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
    pub(crate) fn with_map(map: CellMap, n_actions: usize) -> Self {
        let cells = (map.tilings() as u64)
            .saturating_mul(map.cells_per_tiling())
            .saturating_mul(n_actions as u64);
        OccupancyGrid {
            index: CellIndex::for_cells(cells),
            map,
            entries: 0,
            n_actions,
            lists: Vec::new(),
            counts: Vec::new(),
            free: Vec::new(),
            order: Vec::new(),
            fresh: Vec::new(),
            spare: Vec::new(),
            empty: 0,
            slot_lists: Vec::new(),
            pooling: None,
            features: Vec::new(),
        }
    }
    /// The same grid over block means of the state (the image grid of spec §5).
    pub(crate) fn with_pooling(mut self, pooling: Pooling) -> Self {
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
        if self.slot_lists.len() < at + t_n {
            self.slot_lists.resize(at + t_n, NONE);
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
            let id = match self.index.get(c) {
                Some(id) => {
                    if self.counts[id as usize] == 0 {
                        self.empty -= 1;
                    }
                    id
                }
                None => {
                    let id = self.free.pop().unwrap_or_else(|| {
                        self.lists.push(VecDeque::new());
                        self.counts.push(0);
                        (self.lists.len() - 1) as u32
                    });
                    self.index.insert(c, id);
                    self.fresh.push((c, id));
                    id
                }
            };
            self.lists[id as usize].push_back(slot);
            self.counts[id as usize] += 1;
            self.slot_lists[at + t] = id;
        }
        self.entries += t_n;
        if self.fresh.len() > SETTLE_MIN.max(self.order.len() / SETTLE_SHARE) {
            self.settle();
        }
    }
    /// Removes ring slot `slot` (about to be overwritten): the oldest entry of each of its cells.
    pub fn evict(&mut self, slot: u32) {
        let t_n = self.map.tilings();
        let at = slot as usize * t_n;
        for t in 0..t_n {
            let id = self
                .slot_lists
                .get_mut(at + t)
                .map_or(NONE, |e| std::mem::replace(e, NONE));
            if id == NONE {
                continue;
            }
            self.entries -= 1;
            let list = &mut self.lists[id as usize];
            let front = list.pop_front();
            debug_assert_eq!(front, Some(slot), "grid out of step with the ring");
            self.counts[id as usize] -= 1;
            if list.is_empty() {
                self.empty += 1;
            }
        }
        if self.too_many_empty() {
            self.settle();
        }
    }
    /// Whether skipping the emptied cells costs more than forgetting them.
    fn too_many_empty(&self) -> bool {
        self.empty > SETTLE_MIN.max(self.non_empty() / SETTLE_SHARE)
    }
    /// Merges the fresh cells into the sorted order and, when there are too many empty
    /// cells, forgets them (their FIFOs are kept for reuse).
    fn settle(&mut self) {
        let counts = &self.counts;
        if self.too_many_empty() {
            let (index, free) = (&mut self.index, &mut self.free);
            let mut forget = |&(c, id): &(u64, u32)| {
                let keep = counts[id as usize] > 0;
                if !keep {
                    index.remove(c);
                    free.push(id);
                }
                keep
            };
            self.order.retain(&mut forget);
            self.fresh.retain(&mut forget);
            self.empty = 0;
        }
        self.fresh.sort_unstable();
        let spare = &mut self.spare;
        spare.clear();
        spare.reserve(self.order.len() + self.fresh.len());
        merge_by_cell(&self.order, &self.fresh, |e| spare.push(*e));
        std::mem::swap(&mut self.order, &mut self.spare);
        self.fresh.clear();
    }
    /// Experiences counted in cell `c`.
    pub fn count(&self, c: u64) -> usize {
        self.index
            .get(c)
            .map_or(0, |i| self.counts[i as usize] as usize)
    }
    /// Number of non-empty cells.
    pub(crate) fn non_empty(&self) -> usize {
        self.index.len() - self.empty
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
            Some(_) if self.non_empty() == 0 => 0,
            Some(r) => (r * self.entries as f64 / self.non_empty() as f64).floor() as usize,
        }
    }
    /// The cells with count > ζ, sorted: the complement of a request's mask (count ≤ ζ,
    /// zero included), which is what a request carries.
    pub fn explored(&self, zeta: usize) -> Vec<u64> {
        let mut out = Vec::new();
        self.each_sorted(|c, id| {
            if self.counts[id as usize] as usize > zeta {
                out.push(c);
            }
        });
        out
    }
    /// The non-empty cells in cell order, with their counts: a teacher's snapshot for
    /// answering a round's requests.
    pub fn snapshot(&self) -> Snapshot<'_> {
        let mut cells = Vec::with_capacity(self.non_empty());
        self.each_sorted(|cell, list| {
            let count = self.counts[list as usize];
            if count > 0 {
                cells.push(CellRef { cell, count, list });
            }
        });
        Snapshot { grid: self, cells }
    }
    /// Non-empty cells and their ring slots (oldest first), in cell order.
    pub fn iter(&self) -> impl Iterator<Item = (u64, &VecDeque<u32>)> {
        let snap = self.snapshot();
        (0..snap.cells.len()).map(move |k| {
            let c = snap.cells[k];
            (c.cell, &self.lists[c.list as usize])
        })
    }
    /// Calls `f(cell, list)` for every indexed cell (empty ones too) in cell order: the
    /// sorted cells merged with the fresh ones, sorted here (they are few).
    fn each_sorted(&self, mut f: impl FnMut(u64, u32)) {
        let mut fresh = self.fresh.clone();
        fresh.sort_unstable();
        merge_by_cell(&self.order, &fresh, |&(c, id)| f(c, id));
    }
}

/// Cell spaces up to this size are indexed by a flat table (4 bytes per cell).
const DENSE_MAX_CELLS: u64 = 1 << 16;

/// Cell → list index: a flat table over a small cell space, else a hash map.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
enum CellIndex {
    /// `table[cell]` (or [`NONE`]), and how many cells are indexed.
    Dense { table: Vec<u32>, len: usize },
    /// The indexed cells of a large space.
    Hashed(FxHashMap<u64, u32>),
}

impl CellIndex {
    /// An empty index over `cells` possible cell ids.
    fn for_cells(cells: u64) -> Self {
        if cells <= DENSE_MAX_CELLS {
            CellIndex::Dense {
                table: vec![NONE; cells as usize],
                len: 0,
            }
        } else {
            CellIndex::Hashed(FxHashMap::default())
        }
    }
    /// The list of cell `c`, if indexed.
    #[inline]
    fn get(&self, c: u64) -> Option<u32> {
        match self {
            CellIndex::Dense { table, .. } => {
                table.get(c as usize).copied().filter(|&id| id != NONE)
            }
            CellIndex::Hashed(m) => m.get(&c).copied(),
        }
    }
    /// Indexes cell `c` (not indexed yet) as list `id`.
    fn insert(&mut self, c: u64, id: u32) {
        match self {
            CellIndex::Dense { table, len } => {
                table[c as usize] = id;
                *len += 1;
            }
            CellIndex::Hashed(m) => {
                m.insert(c, id);
            }
        }
    }
    /// Forgets cell `c` (indexed).
    fn remove(&mut self, c: u64) {
        match self {
            CellIndex::Dense { table, len } => {
                table[c as usize] = NONE;
                *len -= 1;
            }
            CellIndex::Hashed(m) => {
                m.remove(&c);
            }
        }
    }
    /// Cells indexed.
    fn len(&self) -> usize {
        match self {
            CellIndex::Dense { len, .. } => *len,
            CellIndex::Hashed(m) => m.len(),
        }
    }
}

/// A grid's non-empty cells in cell order with their counts, taken once per round by a
/// teacher and reused for every request (the counts sit in one flat list; only the picked
/// cells' slot lists are read).
#[derive(Debug, Clone)]
pub struct Snapshot<'a> {
    grid: &'a OccupancyGrid,
    /// The non-empty cells, in cell order.
    pub cells: Vec<CellRef>,
}

impl Snapshot<'_> {
    /// The ring slots (oldest first) of one of the snapshot's cells.
    pub fn slots(&self, c: &CellRef) -> &VecDeque<u32> {
        &self.grid.lists[c.list as usize]
    }
}

/// A non-empty cell of a [`Snapshot`]: its id, its count and its slot list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRef {
    /// Cell id.
    pub cell: u64,
    /// Experiences in it.
    pub count: u32,
    list: u32,
}

/// Calls `f` on the entries of two cell-sorted (cell, list) lists in cell order (the
/// cells are distinct).
fn merge_by_cell(a: &[(u64, u32)], b: &[(u64, u32)], mut f: impl FnMut(&(u64, u32))) {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].0 < b[j].0 {
            f(&a[i]);
            i += 1;
        } else {
            f(&b[j]);
            j += 1;
        }
    }
    a[i..].iter().chain(&b[j..]).for_each(f);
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

    #[test]
    fn many_cells_come_and_go_in_cell_order() {
        // 1 000 cells of one variable; a ring of 300 slots sweeps over them three times, so
        // cells are created, emptied, forgotten and reused while the counts must stay those
        // of the last 300 experiences, iterated in cell order. Once with a flat index and
        // once with a hashed one (an unused second variable makes the cell space large).
        for (bins, dense) in [(vec![1000], true), (vec![1000, 100], false)] {
            let bounds = vec![(0.0, 1000.0); bins.len()];
            let disc = Discretizer::new(&bounds, &bins, &[0.0]).unwrap();
            let mut g = OccupancyGrid::new(disc, 1);
            assert_eq!(matches!(g.index, CellIndex::Dense { .. }), dense);
            let cap = 300u32;
            let tail = bins.len() - 1;
            let x = |k: u32| {
                let mut s = vec![0.5; bins.len()];
                s[0] = ((k * 7919) % 1000) as f32 + 0.5;
                s
            };
            let cell = |k: u32| (x(k)[0] as u64) * 100u64.pow(tail as u32);
            for k in 0..3000u32 {
                if k >= cap {
                    g.evict(k % cap);
                }
                g.insert(k % cap, &x(k), 0);
                if k % 97 == 0 || k == 2999 {
                    let mut want = std::collections::BTreeMap::new();
                    for j in k.saturating_sub(cap - 1)..=k {
                        *want.entry(cell(j)).or_insert(0usize) += 1;
                    }
                    let got: Vec<(u64, usize)> = g.iter().map(|(c, l)| (c, l.len())).collect();
                    assert_eq!(got, want.into_iter().collect::<Vec<_>>(), "after {k}");
                    assert_eq!(g.non_empty(), got.len());
                    assert_eq!(g.entries(), (k + 1).min(cap) as usize);
                    assert_eq!(
                        g.count(cell(k)),
                        got.iter().find(|e| e.0 == cell(k)).unwrap().1
                    );
                }
            }
            assert!(
                g.index.len() <= 2 * g.non_empty() + 2 * SETTLE_MIN,
                "empties are forgotten"
            );
        }
    }
}
