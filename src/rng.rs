//! Seeded random numbers: one portable generator type and the seed-derivation hash.
//!
//! Invariant: every random draw in maces goes through [`Rng`], created from a seed that
//! [`derive_seed`] computes from the experiment seed and the (variant, trial, agent, purpose)
//! tuple, so a run is reproduced bit for bit from its config and seed.

use rand_core::{Rng as _, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// What a derived seed is used for; part of the seed-derivation tuple.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Initial weights of the Q-network.
    NetworkInit = 1,
    /// Environment resets.
    Environment = 2,
    /// ε-greedy exploration.
    Exploration = 3,
    /// Replay-buffer sampling for learning.
    ReplaySampling = 4,
    /// Sampling of experiences to share.
    Sharing = 5,
    /// A team member's sensor noise.
    Perturbation = 6,
}

/// SplitMix64 finaliser: a bijective 64-bit mixer.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seed for one (variant, trial, agent, purpose): SplitMix64 chained over the tuple.
///
/// `h = splitmix64(seed); for x in [variant, trial, agent, purpose]: h = splitmix64(h ^ x)`.
/// `variant` is the variant's index in the file's order; this formula is version 1 and is
/// recorded in every result line as `seed_scheme`.
pub fn derive_seed(
    experiment_seed: u64,
    variant: u64,
    trial: u64,
    agent: u64,
    purpose: Purpose,
) -> u64 {
    let mut h = splitmix64(experiment_seed);
    for x in [variant, trial, agent, purpose as u64] {
        h = splitmix64(h ^ x);
    }
    h
}

/// Name of the seed-derivation scheme, stored with results.
pub(crate) const SEED_SCHEME: &str = "splitmix64-chain-v1";

/// Portable seeded generator (PCG-64 MCG) with the few draws maces needs.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Rng(Pcg64Mcg);

impl Rng {
    /// Generator seeded from a 64-bit seed.
    pub fn new(seed: u64) -> Self {
        Rng(Pcg64Mcg::seed_from_u64(seed))
    }

    /// Next raw 64-bit output.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform f64 in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform f64 in [low, high).
    #[inline]
    pub(crate) fn uniform_range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Standard normal draw (Box–Muller from two uniforms; one draw per call, the sine
    /// half discarded, so the sequence depends only on the number of calls).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // in (0, 1]: the log is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Unbiased uniform integer in [0, n) (Lemire's method); `n` must be > 0.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!(n > 0);
        let mut m = (self.next_u64() as u128) * (n as u128);
        if (m as u64) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u64) < threshold {
                m = (self.next_u64() as u128) * (n as u128);
            }
        }
        (m >> 64) as u64
    }

    /// Fills `out` with `out.len()` distinct indices uniform in [0, n), in draw order.
    ///
    /// Rejection sampling: fast when `out.len()` is small against `n`; for dense draws
    /// (more than a quarter of `n`) a partial Fisher–Yates shuffle is used instead.
    pub fn distinct_below(&mut self, n: usize, out: &mut [usize]) {
        let k = out.len();
        assert!(k <= n, "cannot draw {k} distinct values below {n}");
        if k * 4 <= n {
            if k <= LINEAR_MAX {
                self.distinct_below_linear(n, out);
            } else {
                self.distinct_below_hashed(n, out);
            }
        } else {
            let mut all: Vec<usize> = (0..n).collect();
            for (i, slot) in out.iter_mut().enumerate() {
                let j = i + self.below((n - i) as u64) as usize;
                all.swap(i, j);
                *slot = all[i];
            }
        }
    }

    /// The rejection sampling of [`Rng::distinct_below`], each candidate tested against the
    /// values drawn before it.
    fn distinct_below_linear(&mut self, n: usize, out: &mut [usize]) {
        let mut i = 0;
        while i < out.len() {
            let c = self.below(n as u64) as usize;
            if !out[..i].contains(&c) {
                out[i] = c;
                i += 1;
            }
        }
    }

    /// The rejection sampling of [`Rng::distinct_below`] with the values drawn so far in a
    /// hash set: the same draws, accepted and rejected alike, in O(1) per draw (the linear
    /// test was O(k) per draw, 4.6 % of a 64-agent Focused ES trial at κ = 128).
    fn distinct_below_hashed(&mut self, n: usize, out: &mut [usize]) {
        // Open addressing at a load of at most one half; no drawn value is `usize::MAX`.
        let bits = (2 * out.len()).next_power_of_two().trailing_zeros();
        let mask = (1usize << bits) - 1;
        let mut table = vec![usize::MAX; mask + 1];
        let mut i = 0;
        while i < out.len() {
            let c = self.below(n as u64) as usize;
            let mut h = ((c as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize;
            let fresh = loop {
                match table[h] {
                    usize::MAX => break true,
                    v if v == c => break false,
                    _ => h = (h + 1) & mask,
                }
            };
            if fresh {
                table[h] = c;
                out[i] = c;
                i += 1;
            }
        }
    }
}

/// Draws up to this many distinct values test each candidate against the earlier ones
/// directly (a few vector compares); more use a hash set.
const LINEAR_MAX: usize = 32;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_per_component() {
        let base = derive_seed(7, 0, 0, 0, Purpose::Environment);
        assert_ne!(base, derive_seed(7, 1, 0, 0, Purpose::Environment));
        assert_ne!(base, derive_seed(7, 0, 1, 0, Purpose::Environment));
        assert_ne!(base, derive_seed(7, 0, 0, 1, Purpose::Environment));
        assert_ne!(base, derive_seed(7, 0, 0, 0, Purpose::Exploration));
        assert_ne!(base, derive_seed(8, 0, 0, 0, Purpose::Environment));
        assert_eq!(base, derive_seed(7, 0, 0, 0, Purpose::Environment));
    }

    #[test]
    fn hashed_distinct_draws_equal_the_linear_test() {
        // The hash set decides exactly as the linear scan, so the draws are the same.
        for (n, k, seed) in [
            (200, 33, 1),
            (20_000, 128, 2),
            (1 << 40, 500, 3),
            (4000, 1000, 4),
        ] {
            let (mut a, mut b) = (Rng::new(seed), Rng::new(seed));
            let mut got = vec![0; k];
            a.distinct_below_hashed(n, &mut got);
            let mut want = vec![0; k];
            b.distinct_below_linear(n, &mut want);
            assert_eq!(got, want, "n {n} k {k}");
            assert_eq!(a.next_u64(), b.next_u64(), "same generator state after");
        }
    }

    #[test]
    fn splitmix_known_value() {
        // Reference value of SplitMix64 from state 0 (first output of Vigna's generator).
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut r = Rng::new(1);
        let mut counts = [0u32; 6];
        for _ in 0..60_000 {
            counts[r.below(6) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn distinct_draws_are_distinct() {
        let mut r = Rng::new(3);
        for &(n, k) in &[(20_000usize, 32usize), (40, 32), (32, 32), (5, 0)] {
            let mut out = vec![0; k];
            r.distinct_below(n, &mut out);
            let mut s = out.clone();
            s.sort_unstable();
            s.dedup();
            assert_eq!(s.len(), k);
            assert!(out.iter().all(|&x| x < n));
        }
    }
}
