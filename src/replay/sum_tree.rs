//! Segment trees over the replay slots: sums (for proportional sampling) and min/max.

/// A complete binary tree over `leaves` slots (a power of two) holding sums of priorities.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// A tree with room for `capacity` slots, all zero.
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        SumTree {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }
    /// A tree holding `values` (built bottom-up in O(n)).
    pub(crate) fn from_values(values: &[f64]) -> Self {
        let mut t = SumTree::new(values.len());
        t.nodes[t.leaves..t.leaves + values.len()].copy_from_slice(values);
        for n in (1..t.leaves).rev() {
            t.nodes[n] = t.nodes[2 * n] + t.nodes[2 * n + 1];
        }
        t
    }
    /// Draws up to `k` distinct slots among the first `len`, each with probability
    /// proportional to its value among those not yet drawn; the tree is left unchanged.
    pub(crate) fn draw_distinct(
        &mut self,
        rng: &mut crate::rng::Rng,
        len: usize,
        k: usize,
        out: &mut Vec<usize>,
    ) {
        out.clear();
        let mut saved = Vec::with_capacity(k);
        while out.len() < k && self.total() > 0.0 {
            let i = self.find(rng.uniform() * self.total(), len);
            if self.get(i) <= 0.0 {
                break; // only rounding-level mass is left
            }
            saved.push((i, self.get(i)));
            out.push(i);
            self.set(i, 0.0);
        }
        for (i, v) in saved.into_iter().rev() {
            self.set(i, v);
        }
    }
    /// Sum over all slots.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }
    /// Value of slot `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[self.leaves + i]
    }
    /// Sets slot `i` to `value` and updates the sums above it.
    pub fn set(&mut self, i: usize, value: f64) {
        let mut n = self.leaves + i;
        self.nodes[n] = value;
        while n > 1 {
            n /= 2;
            self.nodes[n] = self.nodes[2 * n] + self.nodes[2 * n + 1];
        }
    }
    /// The slot whose prefix-sum interval contains `mass` (0 ≤ mass < total), never a
    /// zero-valued slot when `len` valid slots have positive values.
    pub fn find(&self, mut mass: f64, len: usize) -> usize {
        let mut n = 1;
        // Branch-free descent (a data-dependent branch per level mispredicts half the time).
        while n < self.leaves {
            let left = self.nodes[2 * n];
            let right = mass >= left;
            mass -= if right { left } else { 0.0 };
            n = 2 * n + usize::from(right);
        }
        self.settle(n - self.leaves, len)
    }
    /// [`SumTree::find`] of every mass in `masses`, into `out` (cleared first). The descents
    /// go level by level side by side, so their cache misses overlap: one descent is a
    /// chain of dependent loads, and in a 20000-slot tree its lower levels miss (`find` was
    /// the largest part of a prioritized DQN step in `perf`). Same arithmetic, same slots.
    pub(crate) fn find_all(&self, masses: &mut [f64], len: usize, out: &mut Vec<usize>) {
        out.clear();
        out.resize(masses.len(), 1);
        // `leaves` is a power of two: every descent takes log₂(leaves) levels.
        for _ in 0..self.leaves.trailing_zeros() {
            for (n, mass) in out.iter_mut().zip(masses.iter_mut()) {
                let left = self.nodes[2 * *n];
                let right = *mass >= left;
                *mass -= if right { left } else { 0.0 };
                *n = 2 * *n + usize::from(right);
            }
        }
        for n in out.iter_mut() {
            *n = self.settle(*n - self.leaves, len);
        }
    }
    /// The leaf a descent reached, moved to a valid positive slot.
    fn settle(&self, leaf: usize, len: usize) -> usize {
        let mut i = leaf.min(len - 1);
        // Rounding can land past the last valid slot or on a zero slot: take the nearest
        // positive slot, searching left first, then right.
        if self.get(i) <= 0.0 {
            if let Some(j) = (0..i).rev().find(|&j| self.get(j) > 0.0) {
                i = j;
            } else if let Some(j) = (i + 1..len).find(|&j| self.get(j) > 0.0) {
                i = j;
            }
        }
        i
    }
    /// Bytes of heap memory held.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<f64>()
    }
}

/// A tree of minima or maxima (f32) over the replay slots.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ExtremumTree {
    leaves: usize,
    nodes: Vec<f32>,
    is_max: bool,
}

impl ExtremumTree {
    /// A min tree (`is_max` false, empty slots +∞) or max tree (empty slots 0).
    pub fn new(capacity: usize, is_max: bool) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        let empty = if is_max { 0.0 } else { f32::INFINITY };
        ExtremumTree {
            leaves,
            nodes: vec![empty; 2 * leaves],
            is_max,
        }
    }
    /// Extremum over all slots.
    pub fn root(&self) -> f32 {
        self.nodes[1]
    }
    /// Value of slot `i`.
    pub fn get(&self, i: usize) -> f32 {
        self.nodes[self.leaves + i]
    }
    /// Sets slot `i`.
    pub fn set(&mut self, i: usize, value: f32) {
        let mut n = self.leaves + i;
        self.nodes[n] = value;
        while n > 1 {
            n /= 2;
            let (a, b) = (self.nodes[2 * n], self.nodes[2 * n + 1]);
            let e = if self.is_max { a.max(b) } else { a.min(b) };
            if self.nodes[n] == e {
                break; // unchanged here, so unchanged above
            }
            self.nodes[n] = e;
        }
    }
    /// Bytes of heap memory held.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<f32>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The side-by-side descents land on the slots single descents do, zero slots and the
    /// ends of the mass range included.
    #[test]
    fn find_all_equals_find() {
        let mut rng = Rng::new(3);
        for (cap, len) in [(1, 1), (9, 9), (20_000, 20_000), (20_000, 777)] {
            let mut t = SumTree::new(cap);
            for i in 0..len {
                let v = if i % 5 == 1 { 0.0 } else { rng.uniform() * 3.0 };
                t.set(i, v);
            }
            let total = t.total();
            let mut masses: Vec<f64> = (0..500).map(|_| rng.uniform() * total).collect();
            masses.extend([0.0, total * (1.0 - 1e-16), total]);
            let want: Vec<usize> = masses.iter().map(|&m| t.find(m, len)).collect();
            let mut got = Vec::new();
            t.find_all(&mut masses.clone(), len, &mut got);
            assert_eq!(got, want, "capacity {cap}, {len} slots");
        }
    }

    #[test]
    fn sampling_follows_priorities() {
        // Chi-square goodness of fit of 200k draws against p_i / Σp, fixed seed.
        let pri = [1.0, 0.0, 3.0, 0.5, 2.0, 7.5, 0.25, 1.75, 4.0];
        let mut t = SumTree::new(pri.len());
        for (i, p) in pri.iter().enumerate() {
            t.set(i, *p);
        }
        let total: f64 = pri.iter().sum();
        assert!((t.total() - total).abs() < 1e-12);
        let mut rng = Rng::new(42);
        let n = 200_000;
        let mut counts = vec![0usize; pri.len()];
        for _ in 0..n {
            counts[t.find(rng.uniform() * t.total(), pri.len())] += 1;
        }
        assert_eq!(counts[1], 0, "a zero-priority slot was drawn");
        let mut chi2 = 0.0;
        for (c, p) in counts.iter().zip(pri) {
            if p > 0.0 {
                let e = n as f64 * p / total;
                chi2 += (*c as f64 - e).powi(2) / e;
            }
        }
        // 7 degrees of freedom: the 99.9 % quantile is 24.3.
        assert!(chi2 < 24.3, "chi2 = {chi2}, counts {counts:?}");
    }

    #[test]
    fn min_and_max_track_updates() {
        let mut mn = ExtremumTree::new(5, false);
        let mut mx = ExtremumTree::new(5, true);
        for (i, v) in [3.0, 1.0, 4.0, 1.5, 9.0].iter().enumerate() {
            mn.set(i, *v);
            mx.set(i, *v);
        }
        assert_eq!((mn.root(), mx.root()), (1.0, 9.0));
        mn.set(1, 5.0);
        mx.set(4, 2.0);
        assert_eq!((mn.root(), mx.root()), (1.5, 4.0));
    }

    #[test]
    fn distinct_draws_follow_weights_and_restore_the_tree() {
        let w = [5.0, 1.0, 0.0, 1.0, 1.0];
        let mut t = SumTree::from_values(&w);
        let before = t.nodes.clone();
        let mut rng = Rng::new(9);
        let mut out = Vec::new();
        let mut first = [0usize; 5];
        for _ in 0..20_000 {
            t.draw_distinct(&mut rng, 5, 3, &mut out);
            assert_eq!(out.len(), 3);
            let mut s = out.clone();
            s.sort_unstable();
            s.dedup();
            assert_eq!(s.len(), 3);
            assert!(!out.contains(&2));
            first[out[0]] += 1;
        }
        assert_eq!(t.nodes, before);
        // P(first = 0) = 5/8.
        assert!(
            (first[0] as f64 / 20_000.0 - 0.625).abs() < 0.015,
            "{first:?}"
        );
        t.draw_distinct(&mut rng, 5, 10, &mut out);
        assert_eq!(out.len(), 4, "only the positive slots can be drawn");
    }

    #[test]
    fn find_clamps_to_valid_slots() {
        let mut t = SumTree::new(3);
        t.set(0, 1.0);
        t.set(1, 1.0);
        assert_eq!(t.find(t.total() * (1.0 + 1e-12), 2), 1);
    }
}
