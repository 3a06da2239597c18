//! rliable-style aggregates of the runs' final returns (Agarwal et al., NeurIPS 2021):
//! the interquartile mean and the mean with 95 % bootstrap intervals, the two-sided K-S
//! test of the final returns against the variant's baseline's, and performance profiles
//! (the fraction of runs above each threshold) with 95 % bootstrap bands.
//!
//! Invariant: one results folder is one task, so rliable's stratified bootstrap (runs
//! resampled within each task) is the plain bootstrap over a variant's runs; every
//! resample is seeded from the variant's name, so a report is the same every time.

use super::table::{Column, Table, TableRow};
use super::{BOOTSTRAP, LoadedDir};
use crate::rng::{Rng, splitmix64};
use crate::stats::{
    Alternative, Method, bootstrap_band, bootstrap_ci, iqm, ks_2samp, mean, performance_profile,
    quantile,
};

/// Thresholds of a performance profile.
pub const PROFILE_POINTS: usize = 101;

/// Resamples of a profile's band (a profile is a vector: fewer than a scalar's).
const PROFILE_BOOTSTRAP: usize = 2_000;

/// One seed per variant name and purpose.
fn seed_of(name: &str, purpose: u64) -> u64 {
    name.bytes()
        .fold(0xA66u64 ^ purpose, |h, b| splitmix64(h ^ u64::from(b)))
}

/// The variants with final returns, in the experiment's order.
fn with_finals(loaded: &LoadedDir) -> Vec<(&str, &[f64])> {
    loaded
        .experiment
        .variants
        .iter()
        .filter_map(|v| {
            let x = loaded.finals.get(&v.name)?;
            (!x.is_empty()).then_some((v.name.as_str(), x.as_slice()))
        })
        .collect()
}

/// The final returns of `name`'s baseline, where it names one with runs.
fn baseline_finals<'a>(loaded: &'a LoadedDir, name: &str) -> Option<&'a [f64]> {
    let v = loaded.experiment.variants.iter().find(|v| v.name == name)?;
    let x = loaded.finals.get(v.baseline.as_deref()?)?;
    (!x.is_empty()).then_some(x.as_slice())
}

const fn col(header: &'static str, short: &'static str) -> Column {
    Column {
        header,
        short,
        wide: false,
    }
}

/// Columns of the aggregate table.
const COLUMNS: [Column; 7] = [
    col("variant", "variant"),
    col("runs", "runs"),
    col("IQM", "IQM"),
    col("95 % CI of IQM", "IQM CI"),
    col("mean", "mean"),
    col("95 % CI of mean", "mean CI"),
    col("K-S p vs baseline", "K-S p"),
];

/// The table of IQM and mean final returns with their intervals (`None` without runs).
pub fn aggregate_table(loaded: &LoadedDir) -> Option<Table> {
    let variants = with_finals(loaded);
    if variants.is_empty() {
        return None;
    }
    // Returns of order 1 (Level-Based Foraging's) need more places than CartPole's.
    let big = variants
        .iter()
        .flat_map(|(_, x)| x.iter())
        .any(|v| v.abs() >= 10.0);
    let places = if big { 1 } else { 3 };
    let f = |x: f64| format!("{x:.places$}");
    let ci = |(a, b): (f64, f64)| format!("[{a:.places$}, {b:.places$}]");
    let rows = variants
        .iter()
        .map(|(name, x)| {
            let iqm_ci = bootstrap_ci(x, iqm, 0.95, BOOTSTRAP, &mut Rng::new(seed_of(name, 1)));
            let mean_ci = bootstrap_ci(x, mean, 0.95, BOOTSTRAP, &mut Rng::new(seed_of(name, 2)));
            TableRow {
                cells: vec![
                    name.to_string(),
                    x.len().to_string(),
                    f(iqm(x)),
                    ci(iqm_ci),
                    f(mean(x)),
                    ci(mean_ci),
                    baseline_finals(loaded, name)
                        .and_then(|y| ks_2samp(y, x, Alternative::TwoSided, Method::Auto).ok())
                        .map_or_else(|| "–".to_string(), |r| format!("{:.2e}", r.pvalue)),
                ],
                thesis: false,
            }
        })
        .collect();
    Some(Table {
        columns: COLUMNS.to_vec(),
        rows,
    })
}

/// One variant's performance profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Variant name.
    pub name: String,
    /// The thresholds τ.
    pub taus: Vec<f64>,
    /// Fraction of runs with final return > τ.
    pub fraction: Vec<f64>,
    /// Lower bound of its 95 % bootstrap band.
    pub lower: Vec<f64>,
    /// Upper bound of the band.
    pub upper: Vec<f64>,
}

/// Every variant's performance profile over [`PROFILE_POINTS`] thresholds spanning all
/// final returns, with 95 % bootstrap bands.
pub fn profiles(loaded: &LoadedDir) -> Vec<Profile> {
    let variants = with_finals(loaded);
    let all: Vec<f64> = variants
        .iter()
        .flat_map(|(_, x)| x.iter().copied())
        .collect();
    if all.is_empty() {
        return Vec::new();
    }
    let (lo, hi) = (quantile(&all, 0.0), quantile(&all, 1.0));
    let span = (hi - lo).max(1e-9);
    // From just below the lowest return (every run above) to the highest (none above).
    let taus: Vec<f64> = (0..PROFILE_POINTS)
        .map(|k| lo - 0.01 * span + 1.01 * span * k as f64 / (PROFILE_POINTS - 1) as f64)
        .collect();
    variants
        .iter()
        .map(|(name, x)| {
            let (l, u) = bootstrap_band(
                x,
                |s| performance_profile(s, &taus),
                0.95,
                PROFILE_BOOTSTRAP,
                &mut Rng::new(seed_of(name, 3)),
            );
            Profile {
                name: name.to_string(),
                taus: taus.clone(),
                fraction: performance_profile(x, &taus),
                lower: l,
                upper: u,
            }
        })
        .collect()
}

/// What the aggregate section says.
pub const AGGREGATE_NOTE: &str = "Final return: per run (each agent of a variant), the mean return of its \
     last episodes, as many as the variant's goal window. IQM: the mean of the middle 50 % of runs (25 % \
     trimmed each side, scipy's `trim_mean(x, 0.25)`), as rliable recommends; 95 % percentile bootstrap \
     intervals over runs (10 000 resamples; one task, so rliable's stratified bootstrap is this one). The \
     performance profile shows the fraction of runs whose final return is above each threshold, with a \
     95 % bootstrap band (2 000 resamples).";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_profile_falls_from_every_run_to_none_across_the_returns() {
        let x = [195.01, 195.5, 196.0, 196.74];
        let all = x.to_vec();
        let (lo, hi) = (quantile(&all, 0.0), quantile(&all, 1.0));
        let span = (hi - lo).max(1e-9);
        let taus: Vec<f64> = (0..PROFILE_POINTS)
            .map(|k| lo - 0.01 * span + 1.01 * span * k as f64 / (PROFILE_POINTS - 1) as f64)
            .collect();
        let p = performance_profile(&x, &taus);
        assert_eq!(p[0], 1.0);
        assert_eq!(*p.last().expect("a point"), 0.0);
    }
}
