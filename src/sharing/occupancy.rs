//! Occupancy measures: how a state–action pair maps to the cells an occupancy grid counts.
//!
//! The thesis's measure is the joint grid (`Grid`: one cell per joint bin of every
//! variable, per tiling). Its cell count grows as bins^dims, so in six dimensions almost
//! every cell stays empty and Focused ES degenerates into Naive ES. The other measures keep
//! the number of cells small whatever the dimension:
//! - `SimHash` (Tang et al. 2017): the sign pattern of `bits` random projections of the
//!   state, scaled to [−1, 1] by the sharing bounds; `tables` independent projections act
//!   like tilings. 2^bits cells per table and action.
//! - `Pairwise`: the joint bins of every pair of variables; each pair is one "tiling", so
//!   an experience is novel when it is novel in any two-variable view.
//!
//! Invariant: a measure is a pure function of (state, action) fixed by its settings — the
//! projections come from a constant seed — so every agent's cells mean the same.

use crate::discretize::Discretizer;
use crate::rng::Rng;

/// Seed of the SimHash projections: the same for every agent of every experiment.
const SIMHASH_SEED: u64 = 0x5157_4841_5348_0001;

/// Maps (state, action) to one cell per tiling.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub enum CellMap {
    /// The thesis's joint grid (with tile coding).
    Grid(Discretizer),
    /// Signs of random projections.
    SimHash(SimHash),
    /// Joint bins of every pair of variables.
    Pairwise(Pairwise),
}

impl CellMap {
    /// Cells per experience (tilings, tables or pairs).
    pub fn tilings(&self) -> usize {
        match self {
            CellMap::Grid(d) => d.tilings(),
            CellMap::SimHash(h) => h.tables,
            CellMap::Pairwise(p) => p.pairs.len(),
        }
    }

    /// Cells per tiling and action.
    pub(crate) fn cells_per_tiling(&self) -> u64 {
        match self {
            CellMap::Grid(d) => d.cells_per_tiling(),
            CellMap::SimHash(h) => 1 << h.bits,
            CellMap::Pairwise(p) => (p.bins * p.bins) as u64,
        }
    }

    /// The cell of (`state`, `action`) in tiling `t`.
    #[inline]
    pub fn cell(&self, t: usize, state: &[f32], action: usize, n_actions: usize) -> u64 {
        let index = match self {
            CellMap::Grid(d) => return d.cell(t, state, action, n_actions),
            CellMap::SimHash(h) => h.code(t, state),
            CellMap::Pairwise(p) => p.index(t, state),
        };
        (t as u64 * self.cells_per_tiling() + index) * n_actions as u64 + action as u64
    }
}

/// SimHash over states scaled to [−1, 1].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SimHash {
    bits: usize,
    tables: usize,
    /// Per variable: (centre, half range).
    scale: Vec<(f32, f32)>,
    /// `[table][bit][variable]` Gaussian projections.
    planes: Vec<f32>,
}

impl SimHash {
    /// `tables` tables of `bits` projections over variables with `bounds`.
    pub fn new(bounds: &[(f32, f32)], bits: usize, tables: usize) -> Result<Self, String> {
        if !(1..=24).contains(&bits) {
            return Err(format!("sharing.hash_bits = {bits}: use 1 to 24"));
        }
        if !(1..=64).contains(&tables) {
            return Err(format!("sharing.hash_tables = {tables}: use 1 to 64"));
        }
        let scale = bounds
            .iter()
            .map(|&(lo, hi)| ((lo + hi) / 2.0, ((hi - lo) / 2.0).max(f32::MIN_POSITIVE)))
            .collect::<Vec<_>>();
        let mut rng = Rng::new(SIMHASH_SEED);
        let planes = (0..tables * bits * bounds.len())
            .map(|_| rng.normal() as f32)
            .collect();
        Ok(SimHash {
            bits,
            tables,
            scale,
            planes,
        })
    }

    fn code(&self, t: usize, state: &[f32]) -> u64 {
        let d = self.scale.len();
        let mut code = 0u64;
        for b in 0..self.bits {
            let row = &self.planes[(t * self.bits + b) * d..(t * self.bits + b + 1) * d];
            let dot: f32 = row
                .iter()
                .zip(state.iter().zip(&self.scale))
                .map(|(w, (x, (c, h)))| w * ((x - c) / h).clamp(-1.0, 1.0))
                .sum();
            code |= u64::from(dot > 0.0) << b;
        }
        code
    }
}

/// Joint bins of every pair of variables.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Pairwise {
    bins: usize,
    pairs: Vec<(usize, usize)>,
    disc: Discretizer,
}

impl Pairwise {
    /// `bins` equal bins per variable over `bounds`, one tiling per pair of variables.
    pub fn new(bounds: &[(f32, f32)], bins: usize) -> Result<Self, String> {
        if bounds.len() < 2 {
            return Err("sharing.occupancy = \"pairwise\" needs at least two variables".into());
        }
        let disc = Discretizer::new(bounds, &vec![bins; bounds.len()], &[0.0])
            .map_err(|e| e.to_string())?;
        let n = bounds.len();
        let pairs = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect();
        Ok(Pairwise { bins, pairs, disc })
    }

    fn index(&self, t: usize, state: &[f32]) -> u64 {
        let (i, j) = self.pairs[t];
        (self.disc.bin(0, i, state[i]) * self.bins + self.disc.bin(0, j, state[j])) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simhash_is_deterministic_and_local() {
        let b = vec![(-1.0, 1.0); 6];
        let h = CellMap::SimHash(SimHash::new(&b, 8, 2).unwrap());
        let h2 = CellMap::SimHash(SimHash::new(&b, 8, 2).unwrap());
        let s = [0.3, -0.2, 0.5, 0.1, -0.7, 0.9];
        assert_eq!(h.cell(0, &s, 1, 3), h2.cell(0, &s, 1, 3));
        assert_ne!(
            h.cell(0, &s, 1, 3),
            h.cell(1, &s, 1, 3),
            "tables are disjoint"
        );
        // Nearby states mostly share a code; the opposite state flips every bit.
        let near = s.map(|x| x + 1e-4);
        assert_eq!(h.cell(0, &s, 0, 3), h.cell(0, &near, 0, 3));
        let opp = s.map(|x| -x);
        let (c, o) = (h.cell(0, &s, 0, 1), h.cell(0, &opp, 0, 1));
        assert_eq!(c ^ o, 0xff);
        assert!(h.cell(1, &s, 2, 3) < 2 * 256 * 3);
    }

    #[test]
    fn pairwise_cells_are_joint_bins_of_each_pair() {
        let p = CellMap::Pairwise(Pairwise::new(&[(0.0, 1.0); 3], 4).unwrap());
        assert_eq!(p.tilings(), 3);
        let s = [0.1, 0.6, 0.9];
        // Pair (0, 2): bins 0 and 3 → 3; tiling 1; action 1 of 2.
        assert_eq!(p.cell(1, &s, 1, 2), (16 + 3) * 2 + 1);
        assert!(Pairwise::new(&[(0.0, 1.0)], 4).is_err());
    }
}
