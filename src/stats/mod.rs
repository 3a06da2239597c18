//! Summary statistics of episodes-to-complete samples (numpy conventions).
//!
//! Invariant: quantiles use numpy's default linear interpolation and std is the population
//! std (ddof = 0) unless a function says otherwise, as in the thesis notebooks.

mod ks;
mod kstwo;

pub use ks::{Alternative, KsError, KsResult, Method, ks_2samp};
pub use kstwo::{kstwo_sf, smirnov_sf};

/// Arithmetic mean (NaN for an empty sample).
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Population standard deviation (ddof = 0).
pub fn std_pop(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
}

/// Sample standard deviation (ddof = 1).
pub fn std_sample(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() as f64 - 1.0)).sqrt()
}

/// Quantile `q` in [0, 1] with numpy's default (linear) method; NaN for an empty sample.
pub fn quantile(x: &[f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    quantile_sorted(&s, q)
}

/// [`quantile`] on an already sorted sample.
pub fn quantile_sorted(s: &[f64], q: f64) -> f64 {
    let pos = q * (s.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    let frac = pos - lo as f64;
    // numpy's _lerp: a + (b - a) * t, with the symmetric form for t >= 0.5.
    let (a, b) = (s[lo], s[hi]);
    if frac >= 0.5 {
        b - (b - a) * (1.0 - frac)
    } else {
        a + (b - a) * frac
    }
}

/// Improvement of `x` over `base` in percent: 100·(base − x)/base (lower ETC is better).
pub fn improvement_pct(base: f64, x: f64) -> f64 {
    100.0 * (base - x) / base
}

/// Interquartile mean: the mean after cutting ⌊n/4⌋ values from each end
/// (`scipy.stats.trim_mean(x, 0.25)`, as rliable recommends).
pub fn iqm(x: &[f64]) -> f64 {
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    let cut = s.len() / 4;
    mean(&s[cut..s.len() - cut])
}

/// Percentile bootstrap confidence interval of `stat` at level `level` (e.g. 0.95) from
/// `resamples` resamples drawn with `rng`.
pub fn bootstrap_ci(
    x: &[f64],
    stat: impl Fn(&[f64]) -> f64,
    level: f64,
    resamples: usize,
    rng: &mut crate::rng::Rng,
) -> (f64, f64) {
    let (lo, hi) = bootstrap_band(x, |s| vec![stat(s)], level, resamples, rng);
    (lo[0], hi[0])
}

/// Pointwise percentile bootstrap interval of a vector statistic (e.g. a performance
/// profile) at level `level` from `resamples` resamples of `x` drawn with `rng`: the lower
/// and upper bounds, one per component (NaN for an empty sample).
pub fn bootstrap_band(
    x: &[f64],
    stat: impl Fn(&[f64]) -> Vec<f64>,
    level: f64,
    resamples: usize,
    rng: &mut crate::rng::Rng,
) -> (Vec<f64>, Vec<f64>) {
    let width = stat(x).len();
    if x.is_empty() {
        return (vec![f64::NAN; width], vec![f64::NAN; width]);
    }
    let mut buf = vec![0.0; x.len()];
    let mut values: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); width];
    for _ in 0..resamples {
        for b in buf.iter_mut() {
            *b = x[rng.below(x.len() as u64) as usize];
        }
        for (v, s) in values.iter_mut().zip(stat(&buf)) {
            v.push(s);
        }
    }
    let a = (1.0 - level) / 2.0;
    values
        .iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            (quantile_sorted(v, a), quantile_sorted(v, 1.0 - a))
        })
        .unzip()
}

/// A performance profile: the fraction of `x` above each threshold of `taus` (rliable's
/// `mean(scores > τ)`).
pub fn performance_profile(x: &[f64], taus: &[f64]) -> Vec<f64> {
    taus.iter()
        .map(|t| x.iter().filter(|v| **v > *t).count() as f64 / x.len().max(1) as f64)
        .collect()
}

/// The usual row of the thesis tables.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Number of samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Population std.
    pub std: f64,
    /// Median.
    pub median: f64,
    /// First quartile.
    pub q1: f64,
    /// Third quartile.
    pub q3: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
    /// Sample std (ddof = 1).
    pub std_sample: f64,
    /// Interquartile mean.
    pub iqm: f64,
}

impl Summary {
    /// Summary of a sample.
    pub fn of(x: &[f64]) -> Self {
        let mut s = x.to_vec();
        s.sort_by(f64::total_cmp);
        let (min, max) = if s.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            (s[0], s[s.len() - 1])
        };
        let q = |p| {
            if s.is_empty() {
                f64::NAN
            } else {
                quantile_sorted(&s, p)
            }
        };
        Summary {
            n: x.len(),
            mean: mean(x),
            std: std_pop(x),
            median: q(0.5),
            q1: q(0.25),
            q3: q(0.75),
            min,
            max,
            std_sample: if x.len() > 1 { std_sample(x) } else { f64::NAN },
            iqm: if x.is_empty() { f64::NAN } else { iqm(x) },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_follow_numpy_linear() {
        // numpy.quantile([1, 2, 3, 4], [0.25, 0.5, 0.75]) = [1.75, 2.5, 3.25]
        let x = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&x, 0.25), 1.75);
        assert_eq!(quantile(&x, 0.5), 2.5);
        assert_eq!(quantile(&x, 0.75), 3.25);
        assert_eq!(quantile(&[7.0], 0.3), 7.0);
    }

    #[test]
    fn std_population_and_sample() {
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(std_pop(&x), 2.0);
        assert!((std_sample(&x) - 2.138089935299395).abs() < 1e-12);
    }

    #[test]
    fn iqm_cuts_a_quarter_each_side() {
        // scipy.stats.trim_mean([1..8], 0.25) = mean(3..6) = 4.5; n = 10 cuts 2 each side.
        let x: Vec<f64> = (1..=8).map(f64::from).collect();
        assert_eq!(iqm(&x), 4.5);
        let y: Vec<f64> = (1..=10).map(f64::from).chain([1000.0]).collect();
        assert_eq!(iqm(&y), mean(&[3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]));
    }

    #[test]
    fn bootstrap_interval_covers_and_reproduces() {
        let mut rng = crate::rng::Rng::new(1);
        let x: Vec<f64> = (0..200).map(|_| rng.uniform() * 10.0).collect();
        let m = mean(&x);
        let ci = bootstrap_ci(&x, mean, 0.95, 2000, &mut crate::rng::Rng::new(7));
        assert!(ci.0 < m && m < ci.1, "{ci:?} around {m}");
        // Standard error of the mean of U(0, 10) with n = 200 is 0.204: width ≈ 0.8.
        assert!((0.6..1.0).contains(&(ci.1 - ci.0)), "{ci:?}");
        assert_eq!(
            ci,
            bootstrap_ci(&x, mean, 0.95, 2000, &mut crate::rng::Rng::new(7))
        );
    }

    #[test]
    fn improvement_sign() {
        assert_eq!(improvement_pct(200.0, 150.0), 25.0);
        assert_eq!(improvement_pct(200.0, 250.0), -25.0);
    }
}
