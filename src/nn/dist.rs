//! Policy distributions over network outputs: categorical (softmax of logits) and
//! diagonal Gaussian (mean from the network, a state-independent log σ), each with the
//! policy-gradient loss and its gradient.
//!
//! Invariant: outputs are feature-major (`[k][stride]`, as the MLP writes them) and
//! losses are means over the first `n` lanes, so a batch's gradient is the mean of its
//! samples' gradients, as PyTorch's `.mean()` gives.

use super::Real;

fn c<T: Real>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::zero)
}

/// Log-softmax of one sample's logits (`[k][stride]` at lane `b`) into `out` (length k).
pub(crate) fn log_softmax_lane<T: Real>(logits: &[T], stride: usize, b: usize, out: &mut [T]) {
    let k = out.len();
    let mut m = T::neg_infinity();
    for j in 0..k {
        m = m.max(logits[j * stride + b]);
    }
    let mut sum = T::zero();
    for j in 0..k {
        sum = sum + (logits[j * stride + b] - m).exp();
    }
    let lse = m + sum.ln();
    for (j, o) in out.iter_mut().enumerate() {
        *o = logits[j * stride + b] - lse;
    }
}

/// What a policy loss came to (means over the batch).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct PolicyLoss<T> {
    /// The loss minimised: −mean(w·log π(a|s)) − β·mean(H).
    pub loss: T,
    /// Mean entropy of the distributions.
    pub entropy: T,
}

/// Where a categorical loss reads each sample's log-probabilities.
#[derive(Debug, Clone, Copy)]
pub(crate) enum LogProbs<'a, T> {
    /// Logits `[k][stride]`: their log-softmax, lane by lane.
    Logits(&'a [T]),
    /// Log-probabilities as [`log_softmax_lane`] gave them (`[b·k + j]`), when the caller
    /// has them already.
    Given(&'a [T]),
}

/// Categorical policy loss `−(1/n) Σ w_b log π(a_b|s_b) − β (1/n) Σ H_b` over the
/// log-probabilities of `src` (`k` actions, lanes `stride` apart); writes dL/dlogits into
/// `dlogits` (zero in padding lanes).
pub(crate) fn categorical_loss<T: Real>(
    src: LogProbs<'_, T>,
    stride: usize,
    k: usize,
    actions: &[usize],
    weights: &[T],
    entropy_coef: T,
    dlogits: &mut [T],
) -> PolicyLoss<T> {
    match src {
        LogProbs::Logits(logits) => {
            let fill = |b, logp: &mut [T]| log_softmax_lane(logits, stride, b, logp);
            loss_of_log_probs(fill, stride, k, actions, weights, entropy_coef, dlogits)
        }
        LogProbs::Given(lp) => {
            let fill = |b: usize, logp: &mut [T]| logp.copy_from_slice(&lp[b * k..(b + 1) * k]);
            loss_of_log_probs(fill, stride, k, actions, weights, entropy_coef, dlogits)
        }
    }
}

/// The categorical loss with sample `b`'s log-probabilities written by `fill(b, _)`.
fn loss_of_log_probs<T: Real>(
    mut fill: impl FnMut(usize, &mut [T]),
    stride: usize,
    k: usize,
    actions: &[usize],
    weights: &[T],
    entropy_coef: T,
    dlogits: &mut [T],
) -> PolicyLoss<T> {
    let n = actions.len();
    let inv_n = T::one() / c::<T>(n.max(1) as f64);
    dlogits[..k * stride].fill(T::zero());
    let (mut logp, mut probs) = (vec![T::zero(); k], vec![T::zero(); k]);
    let (mut loss, mut ent_sum) = (T::zero(), T::zero());
    for b in 0..n {
        fill(b, &mut logp);
        for (p, l) in probs.iter_mut().zip(&logp) {
            *p = l.exp();
        }
        let h = -probs.iter().zip(&logp).map(|(p, l)| *p * *l).sum::<T>();
        loss = loss - weights[b] * logp[actions[b]] - entropy_coef * h;
        ent_sum = ent_sum + h;
        for j in 0..k {
            let p = probs[j];
            let one_hot = if j == actions[b] { T::one() } else { T::zero() };
            // d(−w log p_a)/dz_j = w (p_j − 1[j=a]); d(−β H)/dz_j = β p_j (log p_j + H).
            let g = weights[b] * (p - one_hot) + entropy_coef * p * (logp[j] + h);
            dlogits[j * stride + b] = g * inv_n;
        }
    }
    PolicyLoss {
        loss: loss * inv_n,
        entropy: ent_sum * inv_n,
    }
}

/// ½ log 2π.
const HALF_LOG_TAU: f64 = 0.918_938_533_204_672_7;

/// Log-density of `a` under N(μ, diag σ²) with `log_std` = log σ.
pub fn gaussian_log_prob<T: Real>(mean: &[T], log_std: &[T], a: &[T]) -> T {
    let mut lp = T::zero();
    for ((m, ls), x) in mean.iter().zip(log_std).zip(a) {
        let z = (*x - *m) / ls.exp();
        lp = lp - c::<T>(0.5) * z * z - *ls - c::<T>(HALF_LOG_TAU);
    }
    lp
}

/// Diagonal-Gaussian policy loss `−(1/n) Σ w_b log π(a_b|s_b) − β H` over means
/// `[d][stride]` and actions `[d][stride]`; writes dL/dmean into `dmean` and adds
/// dL/dlog σ into `dlog_std`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gaussian_loss<T: Real>(
    mean: &[T],
    stride: usize,
    log_std: &[T],
    actions: &[T],
    weights: &[T],
    n: usize,
    entropy_coef: T,
    dmean: &mut [T],
    dlog_std: &mut [T],
) -> PolicyLoss<T> {
    let d = log_std.len();
    let inv_n = T::one() / c::<T>(n.max(1) as f64);
    dmean[..d * stride].fill(T::zero());
    let mut loss = T::zero();
    for k in 0..d {
        let ls = log_std[k];
        let inv_var = (-(ls + ls)).exp();
        let mut dls = T::zero();
        for (b, w) in weights[..n].iter().enumerate() {
            let i = k * stride + b;
            let e = actions[i] - mean[i];
            let lp = -c::<T>(0.5) * e * e * inv_var - ls - c::<T>(HALF_LOG_TAU);
            loss = loss - *w * lp;
            dmean[i] = -*w * e * inv_var * inv_n;
            dls = dls + *w * (T::one() - e * e * inv_var);
        }
        dlog_std[k] = dlog_std[k] + dls * inv_n;
    }
    // H = Σ_k (½ + ½ log 2π + log σ_k); dH/dlog σ_k = 1.
    let entropy = log_std
        .iter()
        .map(|ls| c::<T>(0.5 + HALF_LOG_TAU) + *ls)
        .sum::<T>();
    for g in dlog_std.iter_mut() {
        *g = *g - entropy_coef;
    }
    PolicyLoss {
        loss: loss * inv_n - entropy_coef * entropy,
        entropy,
    }
}

/// Samples an index from the softmax of one lane's logits with the uniform `u` in [0, 1).
pub(crate) fn sample_categorical<T: Real>(
    logits: &[T],
    stride: usize,
    b: usize,
    k: usize,
    u: f64,
) -> usize {
    let mut logp = vec![T::zero(); k];
    log_softmax_lane(logits, stride, b, &mut logp);
    let mut acc = 0.0;
    for (j, l) in logp.iter().enumerate() {
        acc += l.exp().to_f64().unwrap_or(0.0);
        if u < acc {
            return j;
        }
    }
    k - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central finite difference of `f` at `x[i]`.
    fn fd(f: &dyn Fn(&[f64]) -> f64, x: &[f64], i: usize) -> f64 {
        let h = 1e-6;
        let (mut a, mut b) = (x.to_vec(), x.to_vec());
        a[i] += h;
        b[i] -= h;
        (f(&a) - f(&b)) / (2.0 * h)
    }

    #[test]
    fn log_softmax_normalises() {
        let logits = [1.0f64, 2.0, 3.0];
        let mut out = [0.0; 3];
        log_softmax_lane(&logits, 1, 0, &mut out);
        let s: f64 = out.iter().map(|l| l.exp()).sum();
        assert!((s - 1.0).abs() < 1e-12);
        assert!((out[2] - (3.0 - (1f64.exp() + 2f64.exp() + 3f64.exp()).ln())).abs() < 1e-12);
    }

    #[test]
    fn given_log_probs_give_the_logits_loss_bit_for_bit() {
        let (k, stride) = (3, 8);
        let logits: Vec<f32> = (0..k * stride)
            .map(|i| ((i * 7) % 11) as f32 * 0.3 - 1.0)
            .collect();
        let actions = [0, 2, 1, 1, 2];
        let w = [0.5, -1.0, 2.0, 0.3, 1.1];
        let mut lp = vec![0.0f32; actions.len() * k];
        for (b, row) in lp.chunks_exact_mut(k).enumerate() {
            log_softmax_lane(&logits, stride, b, row);
        }
        let (mut g1, mut g2) = (vec![1.0f32; k * stride], vec![2.0f32; k * stride]);
        let a = categorical_loss(
            LogProbs::Logits(&logits),
            stride,
            k,
            &actions,
            &w,
            0.07,
            &mut g1,
        );
        let b = categorical_loss(LogProbs::Given(&lp), stride, k, &actions, &w, 0.07, &mut g2);
        assert_eq!(a.loss.to_bits(), b.loss.to_bits());
        assert_eq!(a.entropy.to_bits(), b.entropy.to_bits());
        let bits = |g: &[f32]| g.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&g1), bits(&g2));
    }

    #[test]
    fn categorical_gradient_matches_finite_differences() {
        let (k, stride) = (3, 8);
        let logits: Vec<f64> = (0..k * stride)
            .map(|i| ((i * 7) % 11) as f64 * 0.3 - 1.0)
            .collect();
        let actions = [0, 2, 1, 1, 2];
        let w = [0.5, -1.0, 2.0, 0.3, 1.1];
        let beta = 0.07;
        let f = |z: &[f64]| {
            let mut g = vec![0.0; k * stride];
            categorical_loss(LogProbs::Logits(z), stride, k, &actions, &w, beta, &mut g).loss
        };
        let mut g = vec![0.0; k * stride];
        categorical_loss(
            LogProbs::Logits(&logits),
            stride,
            k,
            &actions,
            &w,
            beta,
            &mut g,
        );
        for (i, gi) in g.iter().enumerate() {
            let want = fd(&f, &logits, i);
            assert!((gi - want).abs() < 1e-7, "logit {i}: {gi} vs {want}");
        }
    }

    #[test]
    fn gaussian_gradient_matches_finite_differences() {
        let (d, stride, n) = (2, 8, 6);
        let mean: Vec<f64> = (0..d * stride).map(|i| (i as f64 * 0.37).sin()).collect();
        let acts: Vec<f64> = (0..d * stride)
            .map(|i| (i as f64 * 0.91).cos() * 1.5)
            .collect();
        let log_std = vec![-0.3, 0.2];
        let w: Vec<f64> = (0..n).map(|b| b as f64 * 0.4 - 1.0).collect();
        let beta = 0.05;
        let loss = |m: &[f64], ls: &[f64]| {
            let (mut dm, mut dl) = (vec![0.0; d * stride], vec![0.0; d]);
            gaussian_loss(m, stride, ls, &acts, &w, n, beta, &mut dm, &mut dl).loss
        };
        let (mut dm, mut dl) = (vec![0.0; d * stride], vec![0.0; d]);
        gaussian_loss(
            &mean, stride, &log_std, &acts, &w, n, beta, &mut dm, &mut dl,
        );
        for (i, g) in dm.iter().enumerate() {
            let want = fd(&|m: &[f64]| loss(m, &log_std), &mean, i);
            assert!((g - want).abs() < 1e-7, "mean {i}: {g} vs {want}");
        }
        for (k, g) in dl.iter().enumerate() {
            let want = fd(&|ls: &[f64]| loss(&mean, ls), &log_std, k);
            assert!((g - want).abs() < 1e-7, "log_std {k}: {g} vs {want}");
        }
        // The log-density agrees with the loss's per-sample term.
        let lp = gaussian_log_prob(&[0.0], &[0.0], &[0.0]);
        assert!((lp + HALF_LOG_TAU).abs() < 1e-15);
    }

    #[test]
    fn sampling_follows_the_softmax() {
        let logits = [0.0f64, (3.0f64).ln()]; // p = (0.25, 0.75)
        assert_eq!(sample_categorical(&logits, 1, 0, 2, 0.2), 0);
        assert_eq!(sample_categorical(&logits, 1, 0, 2, 0.3), 1);
    }
}
