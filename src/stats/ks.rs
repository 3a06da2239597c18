//! Two-sample Kolmogorov–Smirnov test with scipy's algorithms (`scipy.stats.ks_2samp`,
//! scipy 1.17): the statistic and its location, exact p-values by lattice-path counting,
//! the asymptotic p-values, and scipy's automatic choice.
//!
//! Invariant: every case of `shared/fixtures/ks_scipy.json` is reproduced (statistic
//! exactly, p-values to 1e-10 relative); operation order follows scipy where it matters.
//!
//! `ks_2samp` (about 85 lines) follows scipy's function branch for branch and is kept whole
//! so the two can be read side by side.

use super::kstwo::kstwo_sf;

/// The alternative hypothesis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Alternative {
    /// F ≠ G.
    TwoSided,
    /// F ≥ G (statistic D⁻).
    Less,
    /// F ≤ G (statistic D⁺).
    Greater,
}

/// How the p-value is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Exact lattice-path counting (falls back to asymptotic on overflow, as scipy).
    Exact,
    /// Asymptotic distribution.
    Asymp,
    /// Exact when both samples have at most 10 000 values, else asymptotic.
    Auto,
}

/// Result of a test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsResult {
    /// The statistic D.
    pub statistic: f64,
    /// The p-value.
    pub pvalue: f64,
    /// The value at which D is attained.
    pub location: f64,
    /// +1 when D = D⁺, −1 when D = D⁻.
    pub sign: i8,
    /// The method actually used.
    pub method: Method,
}

/// Errors of the test.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KsError {
    /// A sample is empty.
    #[error("both samples need at least one value")]
    Empty,
    /// A value is NaN.
    #[error("samples must not contain NaN")]
    Nan,
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// numpy's `round` (half to even).
fn round_half_even(x: f64) -> f64 {
    let r = x.round();
    if (x - x.trunc()).abs() == 0.5 {
        2.0 * (x / 2.0).round()
    } else {
        r
    }
}

/// Two-sample K-S test of `x` against `y`.
///
/// ```
/// use maces::stats::{Alternative, Method, ks_2samp};
/// // Disjoint samples of 3: D = 1; exactly 2 of the C(6, 3) = 20 orderings are as extreme.
/// let r = ks_2samp(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0], Alternative::TwoSided, Method::Exact)
///     .expect("two non-empty samples");
/// assert_eq!(r.statistic, 1.0);
/// assert!((r.pvalue - 0.1).abs() < 1e-12);
/// ```
pub fn ks_2samp(
    x: &[f64],
    y: &[f64],
    alternative: Alternative,
    method: Method,
) -> Result<KsResult, KsError> {
    if x.is_empty() || y.is_empty() {
        return Err(KsError::Empty);
    }
    if x.iter().chain(y).any(|v| v.is_nan()) {
        return Err(KsError::Nan);
    }
    let mut a = x.to_vec();
    let mut b = y.to_vec();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (n1, n2) = (a.len(), b.len());
    let all: Vec<f64> = a.iter().chain(&b).copied().collect();
    let (mut argmin, mut argmax) = (0, 0);
    let (mut dmin, mut dmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, v) in all.iter().enumerate() {
        let c1 = a.partition_point(|e| e <= v) as f64 / n1 as f64;
        let c2 = b.partition_point(|e| e <= v) as f64 / n2 as f64;
        let diff = c1 - c2;
        if diff < dmin {
            dmin = diff;
            argmin = k;
        }
        if diff > dmax {
            dmax = diff;
            argmax = k;
        }
    }
    let min_s = (-dmin).clamp(0.0, 1.0);
    let max_s = dmax;
    let (mut d, location, sign) = if alternative == Alternative::Less
        || (alternative == Alternative::TwoSided && min_s > max_s)
    {
        (min_s, all[argmin], -1)
    } else {
        (max_s, all[argmax], 1)
    };
    let g = gcd(n1 as u64, n2 as u64);
    let mut mode = match method {
        Method::Auto if n1.max(n2) <= 10_000 => Method::Exact,
        Method::Auto => Method::Asymp,
        m => m,
    };
    if mode == Method::Exact && (n1 as u64 / g) as f64 >= i32::MAX as f64 / (n2 as u64 / g) as f64 {
        mode = Method::Asymp;
    }
    let mut prob = f64::NAN;
    if mode == Method::Exact {
        match exact(n1 as u64, n2 as u64, g, d, alternative) {
            Some((dd, p)) => {
                d = dd;
                prob = p;
            }
            None => mode = Method::Asymp,
        }
    }
    if mode == Method::Asymp {
        let (m, n) = if n1 >= n2 {
            (n1 as f64, n2 as f64)
        } else {
            (n2 as f64, n1 as f64)
        };
        let en = m * n / (m + n);
        prob = match alternative {
            Alternative::TwoSided => kstwo_sf(d, round_half_even(en) as u64),
            _ => {
                let z = en.sqrt() * d;
                (-2.0 * z * z - 2.0 * z * (m + 2.0 * n) / (m * n * (m + n)).sqrt() / 3.0).exp()
            }
        };
    }
    Ok(KsResult {
        statistic: d,
        pvalue: prob.clamp(0.0, 1.0),
        location,
        sign,
        method: mode,
    })
}

/// scipy's `_attempt_exact_2kssamp`: `None` when floating point overflowed.
fn exact(n1: u64, n2: u64, g: u64, d: f64, alt: Alternative) -> Option<(f64, f64)> {
    let lcm = (n1 / g) * n2;
    let h = round_half_even(d * lcm as f64) as u64;
    let d = h as f64 / lcm as f64;
    if h == 0 {
        return Some((d, 1.0));
    }
    let prob = match alt {
        Alternative::TwoSided if n1 == n2 => prob_outside_square(n1, h),
        Alternative::TwoSided => outer_prob_inside(n1, n2, g, h),
        _ if n1 == n2 => (0..h)
            .map(|j| (n1 - j) as f64 / (n1 as f64 + j as f64 + 1.0))
            .product(),
        _ => {
            let paths = count_paths_outside(n1, n2, g, h)?;
            let bin = binom((n1 + n2) as f64, n1 as f64);
            if paths > bin || bin.is_infinite() {
                return None;
            }
            paths / bin
        }
    };
    if !prob.is_finite() {
        return None;
    }
    Some((d, prob))
}

/// P(D_{n,n} ≥ h/n), Horner-like form of the alternating binomial sum.
fn prob_outside_square(n: u64, h: u64) -> f64 {
    let mut p = 0.0;
    let mut k = (n as f64 / h as f64).floor() as i64;
    while k >= 0 {
        let kh = k as f64 * h as f64;
        let mut p1 = 1.0;
        for j in 0..h {
            p1 = (n as f64 - kh - j as f64) * p1 / (n as f64 + kh + j as f64 + 1.0);
        }
        p = p1 * (1.0 - p);
        k -= 1;
    }
    2.0 * p
}

/// Proportion of lattice paths leaving the band |x/m − y/n| < h/lcm (Viehmann's 1 − p
/// recursion of Hodges' inside method).
fn outer_prob_inside(m: u64, n: u64, g: u64, h: u64) -> f64 {
    let (m, n) = if m < n { (n, m) } else { (m, n) };
    let (mg, ng) = (m / g, n / g);
    let (h, n_i) = (h as i64, n as i64);
    let mut minj: i64 = 0;
    let mut maxj: i64 = ((h as f64 / mg as f64).ceil() as i64).min(n_i + 1);
    let mut curlen = maxj - minj;
    let len_a = (2 * maxj + 2).min(n_i + 1) as usize;
    let mut a = vec![1.0f64; len_a];
    for v in a.iter_mut().take(maxj as usize).skip(minj as usize) {
        *v = 0.0;
    }
    for i in 1..=m as i64 {
        let (lastminj, lastlen) = (minj, curlen);
        minj = (((ng as i64 * i - h) as f64 / mg as f64).floor() as i64 + 1).max(0);
        minj = minj.min(n_i);
        maxj = (((ng as i64 * i + h) as f64 / mg as f64).ceil() as i64).min(n_i + 1);
        if maxj <= minj {
            return 1.0;
        }
        let mut val = if minj == 0 { 0.0 } else { 1.0 };
        for jj in 0..(maxj - minj) {
            let j = jj + minj;
            val = (a[(jj + minj - lastminj) as usize] * i as f64 + val * j as f64) / (i + j) as f64;
            a[jj as usize] = val;
        }
        curlen = maxj - minj;
        if lastlen > curlen {
            let from = (maxj - minj) as usize;
            for v in &mut a[from..from + (lastlen - curlen) as usize] {
                *v = 1.0;
            }
        }
    }
    a[(maxj - minj - 1) as usize]
}

/// Binomial coefficient as a float (product form, relative error ~k·ε).
fn binom(n: f64, k: f64) -> f64 {
    let k = k.min(n - k);
    if k < 0.0 {
        return 0.0;
    }
    let mut r = 1.0;
    let mut i = 1.0;
    while i <= k {
        r = r * (n - k + i) / i;
        i += 1.0;
    }
    r
}

/// Number of lattice paths from (0,0) to (m,n) that go below the diagonal (Hodges);
/// `None` on overflow.
fn count_paths_outside(m: u64, n: u64, g: u64, h: u64) -> Option<f64> {
    let (m, n) = if m < n { (n, m) } else { (m, n) };
    let (mg, ng) = (m / g, n / g);
    // Python's floor division: (mg − h) // mg may be negative.
    let lxj = (n as i64 + (mg as i64 - h as i64).div_euclid(mg as i64)).max(0) as usize;
    let xj: Vec<u64> = (0..lxj as u64).map(|j| (h + mg * j).div_ceil(ng)).collect();
    if lxj == 0 {
        return Some(binom((m + n) as f64, n as f64));
    }
    let mut bv = vec![0.0f64; lxj];
    bv[0] = 1.0;
    for j in 1..lxj {
        let mut bj = binom((xj[j] + j as u64) as f64, j as f64);
        for i in 0..j {
            let c = binom((xj[j] - xj[i] + (j - i) as u64) as f64, (j - i) as f64);
            bj -= c * bv[i];
        }
        if !bj.is_finite() {
            return None;
        }
        bv[j] = bj;
    }
    let mut num = 0.0;
    for j in 0..lxj {
        let c = binom(((m - xj[j]) + (n - j as u64)) as f64, (n - j as u64) as f64);
        num += bv[j] * c;
    }
    num.is_finite().then_some(num)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_case_by_hand() {
        // x = [1, 2, 3], y = [4, 5, 6, 7]: D = 1, all 35 orderings; P(D ≥ 1) = 2/35 for
        // two sides when sizes differ only if both extremes are possible: here 1/35 + 1/35.
        let r = ks_2samp(
            &[1.0, 2.0, 3.0],
            &[4.0, 5.0, 6.0, 7.0],
            Alternative::TwoSided,
            Method::Exact,
        )
        .unwrap();
        assert_eq!(r.statistic, 1.0);
        assert!((r.pvalue - 2.0 / 35.0).abs() < 1e-15, "{}", r.pvalue);
        assert_eq!(r.location, 3.0);
    }

    #[test]
    fn identical_samples_have_p_one() {
        let x = [1.0, 2.0, 2.0, 5.0];
        let r = ks_2samp(&x, &x, Alternative::TwoSided, Method::Auto).unwrap();
        assert_eq!((r.statistic, r.pvalue), (0.0, 1.0));
    }

    #[test]
    fn empty_and_nan_are_errors() {
        assert_eq!(
            ks_2samp(&[], &[1.0], Alternative::TwoSided, Method::Auto),
            Err(KsError::Empty)
        );
        assert_eq!(
            ks_2samp(&[f64::NAN], &[1.0], Alternative::TwoSided, Method::Auto),
            Err(KsError::Nan)
        );
    }
}
