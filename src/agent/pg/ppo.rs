//! Proximal Policy Optimization's update (Schulman et al. 2017, as Stable-Baselines3's
//! PPO.train): one mini-batch's gradient of the clipped surrogate, the entropy bonus and the
//! (optionally clipped) value loss, generic over f32 and f64 for the PyTorch fixture; and
//! the linear schedules of the learning rate and the clip range.
//!
//! Invariant: the policy term's gradient is the policy-gradient kernel's with per-sample
//! weights r·Â where the unclipped branch of min(r·Â, clip(r)·Â) is taken and 0 where the
//! clipped one is (its gradient is zero there), so PPO and A2C share one gradient path.

use super::update::{PgActions, PgWork, PolicyNets, value_step};
use crate::nn::Real;
use crate::nn::dist::{categorical_loss, gaussian_log_prob, gaussian_loss, log_softmax_lane};
use serde::{Deserialize, Serialize};

/// How a hyperparameter moves over training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// Fixed.
    #[default]
    Constant,
    /// From its value down to 0 at `schedule_steps` env steps (SB3's `linear_schedule`:
    /// value × (1 − steps / total)).
    Linear,
}

impl Schedule {
    /// The value after `steps` of `total` env steps.
    pub fn at(self, initial: f64, steps: u64, total: u64) -> f64 {
        match self {
            Schedule::Constant => initial,
            Schedule::Linear => {
                let left = 1.0 - steps as f64 / total.max(1) as f64;
                initial * left.max(0.0)
            }
        }
    }
}

/// One mini-batch of a PPO update, feature-major and padded to `stride` lanes.
#[derive(Debug, Clone, Copy)]
pub struct PpoBatch<'a, T> {
    /// Observations `[dim][stride]`.
    pub obs: &'a [T],
    /// Padded lane count.
    pub stride: usize,
    /// Samples.
    pub n: usize,
    /// Actions taken (a Gaussian's unclipped values).
    pub actions: PgActions<'a, T>,
    /// log π_old(a|s) at collection.
    pub old_log_prob: &'a [T],
    /// GAE advantages (normalised here when asked).
    pub advantages: &'a [T],
    /// Value targets: advantage + V_old.
    pub returns: &'a [T],
    /// V_old(s) at collection.
    pub old_values: &'a [T],
}

/// The coefficients of one PPO step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoCoefs {
    /// ε of the clipped surrogate.
    pub clip: f64,
    /// Clip of the value change (`None`: the value loss is unclipped).
    pub clip_vf: Option<f64>,
    /// β of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Normalise the advantages to mean 0, std 1 over the mini-batch.
    pub normalize: bool,
}

/// What one PPO step came to.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PpoLosses<T> {
    /// −mean(min(r·Â, clip(r, 1 ± ε)·Â)).
    pub policy: T,
    /// mean((R − V̂)²).
    pub value: T,
    /// Mean entropy.
    pub entropy: T,
    /// Share of samples with |r − 1| > ε.
    pub clip_fraction: T,
    /// mean((r − 1) − log r), SB3's KL estimate.
    pub approx_kl: T,
}

impl<T: Real> PpoLosses<T> {
    /// policy − β·entropy + vf_coef·value: what the gradient is of.
    pub fn total(&self, c: &PpoCoefs) -> T {
        let cf = |x: f64| T::from(x).unwrap_or_else(T::zero);
        self.policy - cf(c.ent_coef) * self.entropy + cf(c.vf_coef) * self.value
    }
}

/// Gradient of one PPO mini-batch's loss into `grad` (overwritten).
pub fn ppo_gradient<T: Real>(
    nets: &PolicyNets,
    p: &[T],
    b: &PpoBatch<'_, T>,
    c: &PpoCoefs,
    ws: &mut PgWork<T>,
    grad: &mut [T],
) -> PpoLosses<T> {
    let cf = |x: f64| T::from(x).unwrap_or_else(T::zero);
    let (n, stride) = (b.n, b.stride);
    grad[..nets.n].fill(T::zero());
    let mut values = std::mem::take(&mut ws.values);
    nets.values(p, b.obs, stride, n, ws, &mut values);
    ws.adv.clear();
    ws.adv.extend_from_slice(&b.advantages[..n]);
    if c.normalize && n > 1 {
        let nf = cf(n as f64);
        let mean = ws.adv.iter().copied().sum::<T>() / nf;
        let var = ws.adv.iter().map(|a| (*a - mean) * (*a - mean)).sum::<T>() / cf((n - 1) as f64);
        let sd = var.sqrt() + cf(1e-8);
        ws.adv.iter_mut().for_each(|a| *a = (*a - mean) / sd);
    }
    let k = nets.head.width();
    let width = nets.policy.output_dim();
    let out = nets
        .policy
        .forward(nets.policy_params(p), b.obs, stride, &mut ws.acts_p);
    // r = π/π_old per sample; the surrogate's weights r·Â where its unclipped branch holds.
    let (lo, hi) = (cf(1.0 - c.clip), cf(1.0 + c.clip));
    let log_std = nets.log_std(p);
    let mut lane = vec![T::zero(); k];
    let mut taken = vec![T::zero(); k];
    let (mut surrogate, mut clipped, mut kl) = (T::zero(), T::zero(), T::zero());
    ws.weights.clear();
    for s in 0..n {
        let logp = match b.actions {
            PgActions::Discrete(a) => {
                log_softmax_lane(out, stride, s, &mut lane);
                lane[a[s]]
            }
            PgActions::Continuous(a) => {
                for j in 0..k {
                    lane[j] = out[j * stride + s];
                    taken[j] = a[j * stride + s];
                }
                gaussian_log_prob(&lane, log_std, &taken)
            }
        };
        let log_ratio = logp - b.old_log_prob[s];
        let r = log_ratio.exp();
        let adv = ws.adv[s];
        let (s1, s2) = (adv * r, adv * r.max(lo).min(hi));
        surrogate = surrogate + s1.min(s2);
        ws.weights.push(if s1 <= s2 { s1 } else { T::zero() });
        if (r - T::one()).abs() > cf(c.clip) {
            clipped = clipped + T::one();
        }
        kl = kl + (r - T::one()) - log_ratio;
    }
    ws.dy_p.clear();
    ws.dy_p.resize(width * stride, T::zero());
    let entropy = match b.actions {
        PgActions::Discrete(a) => {
            categorical_loss(
                out,
                stride,
                k,
                &a[..n],
                &ws.weights,
                cf(c.ent_coef),
                &mut ws.dy_p,
            )
            .entropy
        }
        PgActions::Continuous(a) => {
            let (lo, hi) = (nets.log_std_off, nets.n);
            gaussian_loss(
                out,
                stride,
                &p[lo..hi],
                a,
                &ws.weights,
                n,
                cf(c.ent_coef),
                &mut ws.dy_p,
                &mut grad[lo..hi],
            )
            .entropy
        }
    };
    let clip_vf = c.clip_vf.map(|v| (b.old_values, cf(v)));
    let value = value_step(
        nets, p, b.obs, n, &values, b.returns, c.vf_coef, clip_vf, ws, grad,
    );
    ws.values = values;
    let inv_n = T::one() / cf(n.max(1) as f64);
    PpoLosses {
        policy: -surrogate * inv_n,
        value,
        entropy,
        clip_fraction: clipped * inv_n,
        approx_kl: kl * inv_n,
    }
}
