//! State discretisation for the occupancy grid: state aggregation, tile coding, and
//! block-mean pooling of image stacks (fasterrl-spec §5).
//!
//! Invariant: bin edges are float32 and bins are right-open (a value on an edge goes to the
//! upper bin; values outside the bounds fall into the end bins), exactly as the original's
//! `searchsorted(edges, x, side="right")` over float32 edges.

use crate::env::{Action, Env, Space, Step};
use std::cmp::Ordering;

/// Errors building a discretiser.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DiscretizeError {
    /// Bin counts do not match the observation.
    #[error("{given} bin counts given for a {dim}-dimensional observation")]
    BinCount {
        /// Counts given.
        given: usize,
        /// Observation width.
        dim: usize,
    },
    /// A variable has fewer than one bin, or bounds that are not increasing.
    #[error("variable {var}: {message}")]
    Variable {
        /// Variable index.
        var: usize,
        /// What is wrong.
        message: String,
    },
    /// No tilings.
    #[error("at least one tiling offset is needed")]
    NoTilings,
    /// The aggregation has more cells than an observation index can name.
    #[error("the state aggregation has more than {max} cells: use fewer bins")]
    TooManyCells {
        /// Most cells.
        max: u64,
    },
}

/// Bounds used for a variable: the observation space's, clipped to ±10 (as the original).
pub(crate) fn default_bounds(space: &Space) -> Vec<(f32, f32)> {
    space
        .bounds()
        .into_iter()
        .map(|(l, h)| (l.max(-10.0), h.min(10.0)))
        .collect()
}

/// The tile offsets (fractions of each variable's range) of the thesis's tilings:
/// 1 → {0}; 5 → −0.10…0.10 step 0.05; 11 → step 0.02; 21 → step 0.01; 41 → −0.20…0.20 step 0.01.
pub(crate) fn thesis_tile_offsets(tilings: usize) -> Option<Vec<f64>> {
    let (start, step, n) = match tilings {
        1 => return Some(vec![0.0]),
        5 => (-0.1, 0.05, 5),
        11 => (-0.1, 0.02, 11),
        21 => (-0.1, 0.01, 21),
        41 => (-0.2, 0.01, 41),
        _ => return None,
    };
    // np.arange: start + k * step (float noise of ~1e-17 included, as in the original).
    Some((0..n).map(|k| start + k as f64 * step).collect())
}

/// Maps a continuous state to one joint cell per tiling.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Discretizer {
    bins: Vec<usize>,
    /// Inner edges per tiling, per variable (float32).
    edges: Vec<Vec<Vec<f32>>>,
    /// Per tiling and variable: (first inner edge, bins per unit), to guess a bin before
    /// the exact comparisons against the edges.
    guides: Vec<Vec<(f32, f32)>>,
    cells_per_tiling: u64,
}

impl Discretizer {
    /// State aggregation with `bins[v]` bins per variable between `bounds[v]`, shifted by
    /// each tile offset (a fraction of the variable's range); `offsets = [0.0]` is plain
    /// aggregation.
    pub fn new(
        bounds: &[(f32, f32)],
        bins: &[usize],
        offsets: &[f64],
    ) -> Result<Self, DiscretizeError> {
        if bins.len() != bounds.len() {
            return Err(DiscretizeError::BinCount {
                given: bins.len(),
                dim: bounds.len(),
            });
        }
        if offsets.is_empty() {
            return Err(DiscretizeError::NoTilings);
        }
        let mut cells: u64 = 1;
        for (v, (&b, &(lo, hi))) in bins.iter().zip(bounds).enumerate() {
            if b == 0 {
                return Err(DiscretizeError::Variable {
                    var: v,
                    message: "needs at least 1 bin".into(),
                });
            }
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(DiscretizeError::Variable {
                    var: v,
                    message: format!(
                        "bounds [{lo}, {hi}] are not finite: give this variable's bounds \
                         (an unbounded variable, as CartPole's velocities, has none of its own)"
                    ),
                });
            }
            if lo.partial_cmp(&hi) != Some(Ordering::Less) {
                return Err(DiscretizeError::Variable {
                    var: v,
                    message: format!("bounds [{lo}, {hi}] are not increasing"),
                });
            }
            cells = cells.saturating_mul(b as u64);
        }
        let edges: Vec<Vec<Vec<f32>>> = offsets
            .iter()
            .map(|&o| {
                bins.iter()
                    .zip(bounds)
                    .map(|(&b, &(lo, hi))| {
                        // As numpy on float32 bounds: the shift is float32(o) · (hi − lo) in float32.
                        let shift = o as f32 * (hi - lo);
                        let (lo, hi) = (lo as f64, hi as f64);
                        let step = (hi - lo) / b as f64;
                        // linspace(lo, hi, b + 1) cast to float32; keep the inner edges.
                        (1..b)
                            .map(|k| (k as f64 * step + lo) as f32 + shift)
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let guides = edges
            .iter()
            .map(|tiling| {
                tiling
                    .iter()
                    .zip(bins.iter().zip(bounds))
                    .map(|(e, (&b, &(lo, hi)))| {
                        (e.first().copied().unwrap_or(lo), b as f32 / (hi - lo))
                    })
                    .collect()
            })
            .collect();
        Ok(Discretizer {
            bins: bins.to_vec(),
            edges,
            guides,
            cells_per_tiling: cells,
        })
    }

    /// Number of tilings.
    pub fn tilings(&self) -> usize {
        self.edges.len()
    }
    /// Bins per variable.
    pub fn bins(&self) -> &[usize] {
        &self.bins
    }
    /// Joint state cells per tiling.
    pub(crate) fn cells_per_tiling(&self) -> u64 {
        self.cells_per_tiling
    }

    /// Bin of `x` for variable `v` in tiling `t`: the number of inner edges ≤ x.
    #[inline]
    pub fn bin(&self, t: usize, v: usize, x: f32) -> usize {
        // The edges are (nearly) equally spaced: guess from the spacing, then step to the
        // exact count with the float32 comparisons themselves (usually none or one). The
        // result is `partition_point(|e| e <= x)` for any x (NaN: 0), only cheaper than
        // the binary search, which was the largest part of a grid insert.
        let e = &self.edges[t][v];
        let (first, per_unit) = self.guides[t][v];
        let f = (x - first) * per_unit + 1.0;
        // `as` saturates: a negative guess (or NaN) is 0, a huge one is clamped; no branch.
        let mut g = (f as usize).min(e.len());
        while g > 0 && matches!(e[g - 1].partial_cmp(&x), Some(Ordering::Greater) | None) {
            g -= 1;
        }
        while g < e.len() && e[g] <= x {
            g += 1;
        }
        g
    }

    /// Row-major joint state index of `state` in tiling `t` (without tiling or action).
    #[inline]
    pub(crate) fn state_index(&self, t: usize, state: &[f32]) -> u64 {
        let mut idx = 0u64;
        for (v, &x) in state.iter().enumerate() {
            idx = idx * self.bins[v] as u64 + self.bin(t, v, x) as u64;
        }
        idx
    }

    /// Flat cell index, row-major over (tiling, bins…, action).
    #[inline]
    pub fn cell(&self, t: usize, state: &[f32], action: usize, n_actions: usize) -> u64 {
        ((t as u64 * self.cells_per_tiling) + self.state_index(t, state)) * n_actions as u64
            + action as u64
    }
}

/// Most cells of an [`AggregatedStates`] observation: each is an index stored in an `f32`,
/// exact up to 2²⁴.
pub const MAX_AGGREGATED_CELLS: u64 = 1 << 24;

/// An environment whose continuous observations are seen as one cell index of a state
/// aggregation (fasterRL's "discretization with aggregation" of the state space), so the
/// tabular learners run on Box observations: the observation is `[cell]` and the space
/// `Discrete(cells)`. Values outside the bounds fall in the edge bins.
pub struct AggregatedStates<E> {
    inner: E,
    disc: Discretizer,
    cells: usize,
    obs: Vec<f32>,
}

impl<E: Env> AggregatedStates<E> {
    /// `bins[v]` bins per observation variable between `bounds[v]`.
    pub fn new(inner: E, bounds: &[(f32, f32)], bins: &[usize]) -> Result<Self, DiscretizeError> {
        let disc = Discretizer::new(bounds, bins, &[0.0])?;
        let cells = bins
            .iter()
            .try_fold(1u64, |n, &b| n.checked_mul(b as u64))
            .filter(|n| *n <= MAX_AGGREGATED_CELLS)
            .ok_or(DiscretizeError::TooManyCells {
                max: MAX_AGGREGATED_CELLS,
            })?;
        Ok(AggregatedStates {
            inner,
            disc,
            cells: cells as usize,
            obs: vec![0.0],
        })
    }

    fn aggregate(&mut self) {
        self.obs[0] = self.disc.state_index(0, self.inner.obs()) as f32;
    }
}

impl<E: Env> Env for AggregatedStates<E> {
    fn picture(&self) -> Option<crate::image::Image> {
        self.inner.picture()
    }
    fn info(&self) -> crate::env::EnvInfo {
        self.inner.info()
    }
    crate::state::wrapper_state!("AggregatedStates"; obs);

    fn observation_space(&self) -> Space {
        Space::Discrete(self.cells)
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.inner.reset(seed);
        self.aggregate();
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let s = self.inner.step(action);
        let (reward, terminated, truncated) = (s.reward, s.terminated, s.truncated);
        self.aggregate();
        Step {
            obs: &self.obs,
            reward,
            terminated,
            truncated,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

/// Mean of each `(bc, bh, bw)` block of a `(c, h, w)` tensor (skimage `block_reduce` with
/// `np.mean`, dimensions divisible by the block), flattened row-major.
pub(crate) fn block_mean(
    x: &[f32],
    (c, h, w): (usize, usize, usize),
    (bc, bh, bw): (usize, usize, usize),
) -> Vec<f32> {
    let (nc, nh, nw) = (c / bc, h / bh, w / bw);
    let mut out = vec![0.0f32; nc * nh * nw];
    let inv = 1.0 / (bc * bh * bw) as f64;
    for oc in 0..nc {
        for oh in 0..nh {
            for ow in 0..nw {
                let mut s = 0.0f64;
                for ic in oc * bc..(oc + 1) * bc {
                    for ih in oh * bh..(oh + 1) * bh {
                        let row =
                            &x[(ic * h + ih) * w + ow * bw..(ic * h + ih) * w + (ow + 1) * bw];
                        s += row.iter().map(|v| *v as f64).sum::<f64>();
                    }
                }
                out[(oc * nh + oh) * nw + ow] = (s * inv) as f32;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregated_states_observe_the_joint_cell_of_the_inner_state() {
        let inner = crate::env::MountainCar::new(3);
        let bounds = [(-1.2f32, 0.6f32), (-0.07, 0.07)];
        let mut env = AggregatedStates::new(inner, &bounds, &[20, 20]).expect("fits");
        assert_eq!(env.observation_space(), Space::Discrete(400));
        let disc = Discretizer::new(&bounds, &[20, 20], &[0.0]).expect("grid");
        env.reset(Some(5));
        for k in 0..50 {
            let cell = disc.state_index(0, env.inner.obs()) as f32;
            assert_eq!(env.obs(), &[cell], "step {k}");
            let s = env.step(Action::Discrete(k % 3));
            assert!(s.obs[0] >= 0.0 && s.obs[0] < 400.0);
        }
        let too_many =
            AggregatedStates::new(crate::env::MountainCar::new(1), &bounds, &[5000, 5000]);
        assert!(matches!(
            too_many,
            Err(DiscretizeError::TooManyCells { .. })
        ));
    }
    use crate::env::{CartPole, Env};

    fn cartpole() -> Discretizer {
        let space = CartPole::new(0).observation_space();
        Discretizer::new(&default_bounds(&space), &[10; 4], &[0.0]).unwrap()
    }

    #[test]
    fn cartpole_edges_match_the_spec_table() {
        let d = cartpole();
        let e = &d.edges[0];
        assert!((e[0][0] - -3.84).abs() < 1e-6 && (e[0][8] - 3.84).abs() < 1e-6);
        assert_eq!(e[1][0], -8.0);
        assert_eq!(e[1][8], 8.0);
        assert!((e[2][8] - 0.3351).abs() < 1e-4);
        assert_eq!(e[3].len(), 9);
    }

    #[test]
    fn bins_are_right_open_and_clip_implicitly() {
        let d = cartpole();
        assert_eq!(d.bin(0, 1, 0.0), 5, "exactly 0 falls in bin 5");
        assert_eq!(d.bin(0, 1, -0.0001), 4);
        assert_eq!(d.bin(0, 1, 2.0), 6, "a value on an edge goes up");
        assert_eq!(d.bin(0, 1, 1.999), 5);
        assert_eq!(d.bin(0, 1, -1e9), 0);
        assert_eq!(d.bin(0, 1, 1e9), 9);
    }

    #[test]
    fn cell_index_is_row_major_with_action_last() {
        let d = cartpole();
        // bins (5, 5, 5, 5), action 1 → ((((5*10+5)*10+5)*10+5)*2 + 1)
        assert_eq!(d.cell(0, &[0.0; 4], 1, 2), 5555 * 2 + 1);
        assert_eq!(d.cells_per_tiling(), 10_000);
    }

    #[test]
    fn tile_offsets_shift_edges_by_a_fraction_of_the_range() {
        let space = CartPole::new(0).observation_space();
        let offs = thesis_tile_offsets(5).unwrap();
        assert_eq!(offs.len(), 5);
        let d = Discretizer::new(&default_bounds(&space), &[10; 4], &offs).unwrap();
        // Offset 0.05 on velocity (range 20) shifts edges by 1.0, half a bin.
        assert_eq!(d.edges[3][1][0], -7.0);
        assert_eq!(d.bin(3, 1, 0.5), 4);
        assert_eq!(d.bin(2, 1, 0.5), 5);
        assert_eq!(thesis_tile_offsets(41).unwrap().len(), 41);
        assert_eq!(thesis_tile_offsets(11).unwrap().len(), 11);
        assert!(thesis_tile_offsets(7).is_none());
    }

    #[test]
    fn bad_discretizers_are_rejected() {
        assert!(Discretizer::new(&[(0.0, 1.0)], &[2, 2], &[0.0]).is_err());
        assert!(Discretizer::new(&[(1.0, 1.0)], &[2], &[0.0]).is_err());
        assert!(Discretizer::new(&[(0.0, 1.0)], &[0], &[0.0]).is_err());
        assert!(Discretizer::new(&[(0.0, 1.0)], &[2], &[]).is_err());
    }

    #[test]
    fn block_mean_of_image_stack() {
        // (4, 84, 84) → 4×28×28 blocks → (1, 3, 3): 9 features.
        let mut x = vec![0.0f32; 4 * 84 * 84];
        for c in 0..4 {
            for h in 0..84 {
                for w in 0..84 {
                    x[(c * 84 + h) * 84 + w] = if w >= 56 { 1.0 } else { 0.0 };
                }
            }
        }
        let m = block_mean(&x, (4, 84, 84), (4, 28, 28));
        assert_eq!(m, vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn the_guided_bin_is_the_binary_search() {
        let d = Discretizer::new(
            &[(-2.4, 2.4), (-10.0, 10.0), (0.0, 1.0), (-1.0, 3.0)],
            &[10, 7, 1, 3],
            &[0.0, 0.05, -0.3],
        )
        .unwrap();
        let mut rng = crate::rng::Rng::new(7);
        let mut xs: Vec<f32> = (0..20_000)
            .map(|_| (rng.uniform() * 30.0 - 15.0) as f32)
            .collect();
        xs.extend([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0]);
        for t in 0..3 {
            for v in 0..4 {
                // Every edge and its float neighbours, where the guess is most likely off.
                let mut probe = xs.clone();
                for &e in &d.edges[t][v] {
                    probe.extend([e, e.next_down(), e.next_up()]);
                }
                for &x in &probe {
                    let want = d.edges[t][v].partition_point(|e| *e <= x);
                    assert_eq!(d.bin(t, v, x), want, "tiling {t}, variable {v}, x {x}");
                }
            }
        }
    }

    #[test]
    fn unbounded_variables_need_bounds() {
        let e = Discretizer::new(
            &[(0.0, 1.0), (f32::NEG_INFINITY, f32::INFINITY)],
            &[4, 4],
            &[0.0],
        )
        .expect_err("infinite bounds");
        assert!(e.to_string().contains("not finite"), "{e}");
    }
}
