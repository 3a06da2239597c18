//! Proximal Policy Optimization's update (Schulman et al. 2017, as Stable-Baselines3's
//! PPO.train): one mini-batch's gradient of the clipped surrogate, the entropy bonus and the
//! (optionally clipped) value loss, generic over f32 and f64 for the PyTorch fixture; the
//! linear schedules of the learning rate and the clip range; and the learner's update over
//! a rollout (GAE, epochs, shuffled mini-batches). Collection is A2C's lock-step rollout.
//!
//! Invariant: the policy term's gradient is the policy-gradient kernel's with per-sample
//! weights r·Â where the unclipped branch of min(r·Â, clip(r)·Â) is taken and 0 where the
//! clipped one is (its gradient is zero there), so PPO and A2C share one gradient path.

use super::update::{Head, PgActions, PgWork, PolicyNets, lane_log_prob, normalize, value_step};
use super::{PgAgent, Rollout};
use crate::nn::dist::{LogProbs, categorical_loss, gaussian_loss};
use crate::nn::{Real, clip_grad_norm, padded};
use crate::rng::Rng;

pub use crate::agent::schedule::Schedule;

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
    nets.zero_summed_grad(grad);
    let mut values = std::mem::take(&mut ws.values);
    nets.values(p, b.obs, stride, n, ws, &mut values);
    ws.adv.clear();
    ws.adv.extend_from_slice(&b.advantages[..n]);
    if c.normalize {
        normalize(&mut ws.adv);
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
    ws.log_probs.clear();
    let discrete = matches!(b.actions, PgActions::Discrete(_));
    for s in 0..n {
        let logp = lane_log_prob(out, stride, s, &b.actions, log_std, &mut lane, &mut taken);
        if discrete {
            ws.log_probs.extend_from_slice(&lane); // the categorical loss's, computed once
        }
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
                LogProbs::Given(&ws.log_probs),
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
        nets, p, b.obs, n, &values, b.returns, c.vf_coef, clip_vf, None, ws, grad,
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

impl PgAgent {
    /// PPO: after `n_steps` in every environment, GAE(λ) from V_old, then `n_epochs`
    /// passes over the shuffled rollout in mini-batches of `batch_size`, one clipped Adam
    /// step each; the learning rate and clip range follow their schedules.
    pub(super) fn ppo_update(&mut self) {
        if self.rolls[0].len() < self.cfg.n_steps {
            return;
        }
        let (g, lambda) = (self.cfg.gamma as f32, self.cfg.gae_lambda as f32);
        let sel: Vec<(usize, usize)> = (0..self.rolls.len())
            .flat_map(|e| (0..self.rolls[e].len()).map(move |t| (e, t)))
            .collect();
        let (obs, stride, disc, cont) = self.gather(&sel);
        let all = sel.len();
        // V_old and log π_old of every step, from the parameters that collected them.
        let mut old_values = Vec::new();
        self.nets.values(
            &self.params,
            &obs,
            stride,
            all,
            &mut self.ws,
            &mut old_values,
        );
        let old_log_prob = self.log_probs(&obs, stride, all, &disc, &cont);
        let (mut adv, mut ret) = (Vec::with_capacity(all), Vec::with_capacity(all));
        let (mut v_sum, mut v_n, mut at) = (0.0f64, 0usize, 0usize);
        for e in 0..self.rolls.len() {
            let boot = self.values_of(&self.rolls[e].bootstrap_observations());
            v_sum += boot.iter().map(|x| f64::from(*x)).sum::<f64>();
            v_n += boot.len();
            let len = self.rolls[e].len();
            let (a, r) = self.rolls[e].gae(g, lambda, &old_values[at..at + len], &boot);
            adv.extend(a);
            ret.extend(r);
            at += len;
        }
        self.last_value = (v_n > 0).then(|| v_sum / v_n as f64);
        let total = self.cfg.schedule_steps.unwrap_or(self.steps);
        self.opt
            .set_lr(self.cfg.lr_schedule.at(self.cfg.lr, self.steps, total));
        let coefs = PpoCoefs {
            clip: self
                .cfg
                .clip_schedule
                .at(self.cfg.clip_range, self.steps, total),
            clip_vf: self.cfg.clip_range_vf,
            ent_coef: self.cfg.ent_coef,
            vf_coef: self.cfg.vf_coef,
            normalize: self.cfg.normalize,
        };
        let full = Samples::new(
            &obs,
            stride,
            &disc,
            &cont,
            [&old_log_prob, &adv, &ret, &old_values],
            self.obs_dim,
            self.nets.head.width(),
        );
        let mut order: Vec<usize> = (0..all).collect();
        let mut mb = MinibatchBuf::default();
        for _ in 0..self.cfg.n_epochs {
            shuffle(&mut order, &mut self.rng);
            for chunk in order.chunks(self.cfg.batch_size) {
                mb.fill(&full, chunk);
                let actions = match self.nets.head {
                    Head::Categorical(_) => PgActions::Discrete(&mb.disc),
                    Head::Gaussian(_) => PgActions::Continuous(&mb.cont),
                };
                let b = PpoBatch {
                    obs: &mb.obs,
                    stride: mb.stride,
                    n: chunk.len(),
                    actions,
                    old_log_prob: &mb.old_log_prob,
                    advantages: &mb.adv,
                    returns: &mb.ret,
                    old_values: &mb.old_values,
                };
                let l = ppo_gradient(
                    &self.nets,
                    &self.params,
                    &b,
                    &coefs,
                    &mut self.ws,
                    &mut self.grad,
                );
                if let Some(m) = self.cfg.max_grad_norm {
                    clip_grad_norm(&mut self.grad, m as f32);
                }
                self.opt.step(&mut self.params, &self.grad);
                self.updates += 1;
                self.last_loss = l.total(&coefs);
            }
        }
        self.rolls.iter_mut().for_each(Rollout::clear);
    }

    /// log π(a|s) of a gathered batch under the current parameters.
    pub(super) fn log_probs(
        &mut self,
        obs: &[f32],
        stride: usize,
        n: usize,
        disc: &[usize],
        cont: &[f32],
    ) -> Vec<f32> {
        let pp = self.nets.policy_params(&self.params);
        let out = self.nets.policy.forward(pp, obs, stride, &mut self.acts);
        let k = self.nets.head.width();
        let log_std = self.nets.log_std(&self.params);
        let (mut lane, mut taken) = (vec![0.0f32; k], vec![0.0f32; k]);
        let actions = match self.nets.head {
            Head::Categorical(_) => PgActions::Discrete(disc),
            Head::Gaussian(_) => PgActions::Continuous(cont),
        };
        (0..n)
            .map(|s| lane_log_prob(out, stride, s, &actions, log_std, &mut lane, &mut taken))
            .collect()
    }
}

/// A whole PPO rollout, one row per sample: `[obs (d) | action | log π_old | Â | R | V_old]`,
/// the action as `k` floats (Gaussian) or one index's bits (categorical). A mini-batch's
/// random picks then each read one row instead of one scattered element per field (the
/// feature-major gather was 8 % of a PPO step on CartPole).
struct Samples {
    rows: Vec<f32>,
    width: usize,
    d: usize,
    k: usize,
    discrete: bool,
    /// Floats the action takes in a row: `k`, or 1 for a categorical index.
    action_width: usize,
}

impl Samples {
    /// The table of the rollout's samples (as many as `per_sample[0]` holds): `obs` and
    /// `cont` feature-major over `stride`, `disc` empty for a Gaussian head, `per_sample` the
    /// four per-sample scalars in row order.
    fn new(
        obs: &[f32],
        stride: usize,
        disc: &[usize],
        cont: &[f32],
        per_sample: [&[f32]; 4],
        d: usize,
        k: usize,
    ) -> Self {
        let discrete = !disc.is_empty();
        let n = per_sample[0].len();
        let a = if discrete { 1 } else { k };
        let width = d + a + 4;
        let mut rows = vec![0.0; n * width];
        for (i, row) in rows.chunks_exact_mut(width).enumerate() {
            for (r, v) in row[..d].iter_mut().enumerate() {
                *v = obs[r * stride + i];
            }
            if discrete {
                // Action indices are far below 2³², so their bits travel whole.
                row[d] = f32::from_bits(disc[i] as u32);
            } else {
                for (j, v) in row[d..d + k].iter_mut().enumerate() {
                    *v = cont[j * stride + i];
                }
            }
            for (f, src) in per_sample.iter().enumerate() {
                row[d + a + f] = src[i];
            }
        }
        Self {
            rows,
            width,
            d,
            k,
            discrete,
            action_width: a,
        }
    }
}

/// One mini-batch copied out of [`Samples`] (reused between mini-batches).
#[derive(Default)]
struct MinibatchBuf {
    obs: Vec<f32>,
    stride: usize,
    disc: Vec<usize>,
    cont: Vec<f32>,
    old_log_prob: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    old_values: Vec<f32>,
}

impl MinibatchBuf {
    /// The samples `pick` of `full`, feature-major.
    fn fill(&mut self, full: &Samples, pick: &[usize]) {
        let (d, k) = (full.d, full.k);
        let n = pick.len();
        self.stride = padded(n);
        let s = self.stride;
        self.obs.clear();
        self.obs.resize(d * s, 0.0);
        self.cont.clear();
        self.cont.resize(k * s, 0.0);
        self.disc.clear();
        for v in [
            &mut self.old_log_prob,
            &mut self.adv,
            &mut self.ret,
            &mut self.old_values,
        ] {
            v.clear();
        }
        for (b, &i) in pick.iter().enumerate() {
            let row = &full.rows[i * full.width..(i + 1) * full.width];
            for (r, &v) in row[..d].iter().enumerate() {
                self.obs[r * s + b] = v;
            }
            if full.discrete {
                self.disc.push(row[d].to_bits() as usize);
            } else {
                for (j, &v) in row[d..d + k].iter().enumerate() {
                    self.cont[j * s + b] = v;
                }
            }
            let tail = &row[d + full.action_width..];
            self.old_log_prob.push(tail[0]);
            self.adv.push(tail[1]);
            self.ret.push(tail[2]);
            self.old_values.push(tail[3]);
        }
    }
}

/// Fisher–Yates shuffle of `v` with `rng`.
fn shuffle(v: &mut [usize], rng: &mut Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        v.swap(i, j);
    }
}
