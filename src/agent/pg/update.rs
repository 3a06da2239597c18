//! The networks of a policy learner (policy, optional value) in one flat parameter vector,
//! and the gradient of one policy-gradient update, generic over f32 and f64 so that the
//! PyTorch fixture can check it in both.
//!
//! Layout: `[policy MLP | value MLP (separate trunk) | log σ (Gaussian head)]`; with a
//! shared trunk the policy MLP has one more output, the value. Clipping the gradient's
//! norm over the whole vector is what `clip_grad_norm_(policy.parameters())` does.
//!
//! `pg_gradient` (about 100 lines) is one numeric kernel kept whole: the policy, entropy
//! and value terms are summed in one fixed order per lane.

use crate::nn::dist::{
    LogProbs, PolicyLoss, categorical_loss, gaussian_log_prob, gaussian_loss, log_softmax_lane,
};
use crate::nn::{Activation, Activations, Mlp, NnError, Real, TensorSlot, padded};
use crate::rng::Rng;

/// The distribution family of a policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Head {
    /// Softmax over this many discrete actions.
    Categorical(usize),
    /// Diagonal Gaussian over this many continuous action variables.
    Gaussian(usize),
}

impl Head {
    /// Outputs of the policy network for this head (logits or means).
    pub fn width(self) -> usize {
        match self {
            Head::Categorical(k) | Head::Gaussian(k) => k,
        }
    }
}

/// Whether and how a learner estimates V(s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueNet {
    /// No value estimate (CEM, REINFORCE without baseline).
    None,
    /// Its own MLP with the policy's hidden sizes.
    Separate,
    /// One more output of the policy MLP (shared hidden layers).
    Shared,
}

/// The networks of a policy learner and where their parameters lie.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyNets {
    /// Observation → logits or means (and V(s) last with a shared trunk).
    pub policy: Mlp,
    /// Observation → V(s), with a separate trunk.
    pub value: Option<Mlp>,
    /// The distribution family.
    pub head: Head,
    /// How V(s) is estimated.
    pub value_net: ValueNet,
    pub(super) value_off: usize,
    pub(super) log_std_off: usize,
    pub(super) n: usize,
}

impl PolicyNets {
    /// Networks for `obs_dim` inputs with `hidden` sizes.
    pub fn new(
        obs_dim: usize,
        hidden: &[usize],
        head: Head,
        value_net: ValueNet,
    ) -> Result<Self, NnError> {
        let sizes = |out: usize| {
            let mut s = vec![obs_dim];
            s.extend_from_slice(hidden);
            s.push(out);
            s
        };
        let extra = usize::from(value_net == ValueNet::Shared);
        let policy = Mlp::new(&sizes(head.width() + extra))?;
        let value = match value_net {
            ValueNet::Separate => Some(Mlp::new(&sizes(1))?),
            _ => None,
        };
        let value_off = policy.n_params();
        let log_std_off = value_off + value.as_ref().map_or(0, Mlp::n_params);
        let n = log_std_off
            + match head {
                Head::Gaussian(d) => d,
                Head::Categorical(_) => 0,
            };
        Ok(PolicyNets {
            policy,
            value,
            head,
            value_net,
            value_off,
            log_std_off,
            n,
        })
    }

    /// Total number of parameters.
    pub fn n_params(&self) -> usize {
        self.n
    }

    /// The same networks with `activation` after their hidden layers.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.policy = self.policy.with_activation(activation);
        self.value = self.value.map(|v| v.with_activation(activation));
        self
    }

    /// Stable-Baselines3's orthogonal initial parameters (`ortho_init`): hidden layers with
    /// gain √2, the policy's output layer 0.01 (a shared trunk's V row: 1), the value's
    /// output layer 1, zero biases, log σ set to `log_std_init`.
    pub fn init_orthogonal<T: Real>(&self, rng: &mut Rng, log_std_init: f64) -> Vec<T> {
        let gains = |layers: usize, last: f64| {
            let mut g = vec![std::f64::consts::SQRT_2; layers];
            g[layers - 1] = last;
            g
        };
        let layers = self.policy.sizes().len() - 1;
        let mut p = self.policy.init_orthogonal::<T>(rng, &gains(layers, 0.01));
        if self.value_net == ValueNet::Shared {
            // The V row of the shared output layer has gain 1, not 0.01.
            let (w, _, i, o) = self.policy.layer(layers - 1);
            for x in &mut p[w + (o - 1) * i..w + o * i] {
                *x = *x * T::from(100.0).unwrap_or_else(T::one);
            }
        }
        if let Some(v) = &self.value {
            p.extend(v.init_orthogonal::<T>(rng, &gains(layers, 1.0)));
        }
        let ls = T::from(log_std_init).unwrap_or_else(T::zero);
        p.resize(self.n, ls);
        p
    }

    /// PyTorch-default initial parameters, log σ set to `log_std_init`.
    pub fn init<T: Real>(&self, rng: &mut Rng, log_std_init: f64) -> Vec<T> {
        let mut p = self.policy.init::<T>(rng);
        if let Some(v) = &self.value {
            p.extend(v.init::<T>(rng));
        }
        let ls = T::from(log_std_init).unwrap_or_else(T::zero);
        p.resize(self.n, ls);
        p
    }

    /// Zeroes the part of a gradient that [`value_step`]'s backward passes do not
    /// overwrite: the log-std (summed into) and a value net that is not backpropagated.
    pub(super) fn zero_summed_grad<T: Real>(&self, grad: &mut [T]) {
        let from = match (self.value_net, &self.value) {
            (ValueNet::Separate, Some(_)) => self.log_std_off,
            _ => self.value_off,
        };
        grad[from..self.n].fill(T::zero());
    }

    /// The policy MLP's parameters.
    pub(crate) fn policy_params<'a, T>(&self, p: &'a [T]) -> &'a [T] {
        &p[..self.value_off]
    }

    /// log σ of a Gaussian head (empty for a categorical one).
    pub fn log_std<'a, T>(&self, p: &'a [T]) -> &'a [T] {
        &p[self.log_std_off..self.n]
    }

    /// Where each saved tensor lies in the flat parameters: `policy.*` (with V(s) as its
    /// last output under a shared trunk), `value.*`, and `log_std` for a Gaussian head.
    pub fn state_dict(&self) -> Vec<TensorSlot> {
        let mut slots = self.policy.state_dict("policy.");
        if let Some(v) = &self.value {
            slots.extend(v.state_dict("value.").into_iter().map(|mut s| {
                s.offset += self.value_off;
                s
            }));
        }
        if self.n > self.log_std_off {
            slots.push(TensorSlot {
                name: "log_std".into(),
                shape: vec![self.n - self.log_std_off],
                offset: self.log_std_off,
            });
        }
        slots
    }

    /// V(s) of a batch (`[dim][stride]`) into `out` (first `n` lanes); empty without a value.
    pub fn values<T: Real>(
        &self,
        p: &[T],
        obs: &[T],
        stride: usize,
        n: usize,
        ws: &mut PgWork<T>,
        out: &mut Vec<T>,
    ) {
        out.clear();
        match (self.value_net, &self.value) {
            (ValueNet::Separate, Some(v)) => {
                let y = v.forward(
                    &p[self.value_off..self.log_std_off],
                    obs,
                    stride,
                    &mut ws.acts_v,
                );
                out.extend_from_slice(&y[..n]);
            }
            (ValueNet::Shared, _) => {
                let k = self.head.width();
                let y = self
                    .policy
                    .forward(self.policy_params(p), obs, stride, &mut ws.acts_p);
                out.extend_from_slice(&y[k * stride..k * stride + n]);
            }
            _ => {}
        }
    }
}

/// The actions of an update batch.
#[derive(Debug, Clone, Copy)]
pub enum PgActions<'a, T> {
    /// One index per sample.
    Discrete(&'a [usize]),
    /// `[dim][stride]` values.
    Continuous(&'a [T]),
}

/// One policy-gradient update's data, feature-major and padded to `stride` lanes.
#[derive(Debug, Clone, Copy)]
pub struct PgBatch<'a, T> {
    /// Observations `[dim][stride]`.
    pub obs: &'a [T],
    /// Padded lane count.
    pub stride: usize,
    /// Samples.
    pub n: usize,
    /// Actions taken.
    pub actions: PgActions<'a, T>,
    /// Returns: the value target, and the policy weight (less V(s) with a value net).
    pub returns: &'a [T],
    /// Per-sample weights of the policy and value terms (SEAC's λ·π/π_behaviour of a
    /// peer's steps); `None`: 1 each.
    pub sample_weights: Option<&'a [T]>,
}

/// Coefficients of the combined loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PgCoefs {
    /// β of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Normalise the policy weights to mean 0, std 1 over the batch.
    pub normalize: bool,
}

/// Reusable buffers of an update.
#[derive(Debug, Clone, Default)]
pub struct PgWork<T> {
    pub(super) acts_p: Activations<T>,
    pub(super) acts_v: Activations<T>,
    pub(super) dy_p: Vec<T>,
    pub(super) dy_v: Vec<T>,
    pub(super) weights: Vec<T>,
    pub(super) values: Vec<T>,
    pub(super) adv: Vec<T>,
    /// A categorical head's log-probabilities per sample (`[n][k]`), PPO's ratio pass.
    pub(super) log_probs: Vec<T>,
}

/// The parts of a policy-gradient loss.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PgLosses<T> {
    /// −mean(w log π) − β H.
    pub policy: T,
    /// mean((R − V)²), 0 without a value.
    pub value: T,
    /// Mean entropy.
    pub entropy: T,
}

impl<T: Real> PgLosses<T> {
    /// policy + vf_coef·value: what the gradient is of.
    pub fn total(&self, c: &PgCoefs) -> T {
        self.policy + T::from(c.vf_coef).unwrap_or_else(T::zero) * self.value
    }
}

/// `v` shifted and scaled to mean 0, std 1 (unbiased std + 1e-8, as PyTorch's
/// `(x - x.mean()) / (x.std() + 1e-8)`); fewer than two values are left as they are.
pub(super) fn normalize<T: Real>(v: &mut [T]) {
    let n = v.len();
    if n < 2 {
        return;
    }
    let cf = |x: f64| T::from(x).unwrap_or_else(T::zero);
    let mean = v.iter().copied().sum::<T>() / cf(n as f64);
    let var = v.iter().map(|w| (*w - mean) * (*w - mean)).sum::<T>() / cf((n - 1) as f64);
    let sd = var.sqrt() + cf(1e-8);
    v.iter_mut().for_each(|w| *w = (*w - mean) / sd);
}

/// log π(a|s) of lane `s` of a policy's outputs `[k][stride]`: the taken index's
/// log-softmax, or the diagonal Gaussian's log-density of the lane's action values
/// (`lane`, `taken`: scratch of the head's width).
#[allow(clippy::too_many_arguments)]
pub(super) fn lane_log_prob<T: Real>(
    out: &[T],
    stride: usize,
    s: usize,
    actions: &PgActions<'_, T>,
    log_std: &[T],
    lane: &mut [T],
    taken: &mut [T],
) -> T {
    match actions {
        PgActions::Discrete(a) => {
            log_softmax_lane(out, stride, s, lane);
            lane[a[s]]
        }
        PgActions::Continuous(a) => {
            for j in 0..lane.len() {
                lane[j] = out[j * stride + s];
                taken[j] = a[j * stride + s];
            }
            gaussian_log_prob(lane, log_std, taken)
        }
    }
}

/// The value half of an update and both backward passes: `vf·mean(w (V̂ − R)²)` with
/// V̂ = V, or with `clip = (V_old, c)` V̂ = V_old + clamp(V − V_old, −c, c) (PPO's, as
/// Stable-Baselines3's `clip_range_vf`), `w` the sample weights (1 when `None`); dL/dV
/// into the value output, then the policy network's backward from `ws.dy_p` and the
/// separate value network's. Returns the weighted mean squared error.
#[allow(clippy::too_many_arguments)]
pub(super) fn value_step<T: Real>(
    nets: &PolicyNets,
    p: &[T],
    obs: &[T],
    n: usize,
    values: &[T],
    returns: &[T],
    vf_coef: f64,
    clip: Option<(&[T], T)>,
    sample_weights: Option<&[T]>,
    ws: &mut PgWork<T>,
    grad: &mut [T],
) -> T {
    let cf = |x: f64| T::from(x).unwrap_or_else(T::zero);
    let stride = ws.acts_p.stride();
    let k = nets.head.width();
    // Value loss vf·mean((V̂ − R)²): dL/dV_b = 2 vf (V̂_b − R_b) / n where V̂ follows V.
    let mut value_loss = T::zero();
    ws.dy_v.clear();
    ws.dy_v.resize(stride, T::zero());
    if !values.is_empty() {
        let scale = cf(2.0 * vf_coef / n.max(1) as f64);
        for (b, (dv, v)) in ws.dy_v.iter_mut().zip(&values[..n]).enumerate() {
            let (pred, flows) = match clip {
                None => (*v, true),
                Some((old, c)) => {
                    let d = *v - old[b];
                    (old[b] + d.max(-c).min(c), d >= -c && d <= c)
                }
            };
            let e = pred - returns[b];
            let w = sample_weights.map_or_else(T::one, |w| w[b]);
            value_loss = value_loss + w * e * e;
            *dv = if flows { scale * w * e } else { T::zero() };
        }
        value_loss = value_loss / cf(n.max(1) as f64);
    }
    if nets.value_net == ValueNet::Shared {
        ws.dy_p[k * stride..(k + 1) * stride].copy_from_slice(&ws.dy_v);
    }
    let pp = nets.policy_params(p);
    nets.policy
        .backward(pp, obs, &mut ws.acts_p, &ws.dy_p, &mut grad[..pp.len()]);
    if let (ValueNet::Separate, Some(v)) = (nets.value_net, &nets.value) {
        let (lo, hi) = (nets.value_off, nets.log_std_off);
        // acts_v still holds the forward pass `values` made with these parameters.
        v.backward(&p[lo..hi], obs, &mut ws.acts_v, &ws.dy_v, &mut grad[lo..hi]);
    }
    value_loss
}

/// Gradient of `policy + vf_coef·value` (the entropy bonus inside `policy`) into `grad`
/// (overwritten). With a value net the policy weight is `R − V(s)` (V held constant), as
/// A2C and REINFORCE with a baseline; without, the weight is `R`.
pub fn pg_gradient<T: Real>(
    nets: &PolicyNets,
    p: &[T],
    b: &PgBatch<'_, T>,
    coefs: &PgCoefs,
    ws: &mut PgWork<T>,
    grad: &mut [T],
) -> PgLosses<T> {
    let cf = |x: f64| T::from(x).unwrap_or_else(T::zero);
    let (n, stride) = (b.n, b.stride);
    debug_assert_eq!(stride, padded(n).max(stride));
    nets.zero_summed_grad(grad);
    let mut values = std::mem::take(&mut ws.values);
    nets.values(p, b.obs, stride, n, ws, &mut values);
    ws.weights.clear();
    for k in 0..n {
        let v = values.get(k).copied().unwrap_or_else(T::zero);
        ws.weights.push(b.returns[k] - v);
    }
    if coefs.normalize {
        normalize(&mut ws.weights);
    }
    if let Some(sw) = b.sample_weights {
        ws.weights
            .iter_mut()
            .zip(sw)
            .for_each(|(w, s)| *w = *w * *s);
    }
    let k = nets.head.width();
    let width = nets.policy.output_dim();
    let out = nets
        .policy
        .forward(nets.policy_params(p), b.obs, stride, &mut ws.acts_p);
    ws.dy_p.clear();
    ws.dy_p.resize(width * stride, T::zero());
    let pl: PolicyLoss<T> = match b.actions {
        PgActions::Discrete(a) => categorical_loss(
            LogProbs::Logits(out),
            stride,
            k,
            &a[..n],
            &ws.weights,
            cf(coefs.ent_coef),
            &mut ws.dy_p,
        ),
        PgActions::Continuous(a) => {
            let (lo, hi) = (nets.log_std_off, nets.n);
            gaussian_loss(
                out,
                stride,
                &p[lo..hi],
                a,
                &ws.weights,
                n,
                cf(coefs.ent_coef),
                &mut ws.dy_p,
                &mut grad[lo..hi],
            )
        }
    };
    let value_loss = value_step(
        nets,
        p,
        b.obs,
        n,
        &values,
        b.returns,
        coefs.vf_coef,
        None,
        b.sample_weights,
        ws,
        grad,
    );
    ws.values = values;
    PgLosses {
        policy: pl.loss,
        value: value_loss,
        entropy: pl.entropy,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch_data(n: usize, dim: usize) -> (Vec<f64>, usize, Vec<usize>, Vec<f64>, Vec<f64>) {
        let stride = padded(n);
        let mut rng = Rng::new(3);
        let mut obs = vec![0.0; dim * stride];
        for i in 0..dim {
            for b in 0..n {
                obs[i * stride + b] = rng.uniform_range(-1.0, 1.0);
            }
        }
        let a: Vec<usize> = (0..n).map(|b| b % 3).collect();
        let mut ca = vec![0.0; 2 * stride];
        for x in ca.iter_mut() {
            *x = rng.uniform_range(-1.0, 1.0);
        }
        let r: Vec<f64> = (0..n).map(|_| rng.uniform_range(-2.0, 2.0)).collect();
        (obs, stride, a, ca, r)
    }

    /// The full gradient of every head and value kind matches finite differences of the
    /// loss, with V(s) held constant in the policy weight as the update does.
    #[test]
    fn gradient_matches_finite_differences() {
        let (n, dim) = (7, 4);
        let (obs, stride, a, ca, r) = batch_data(n, dim);
        let coefs = PgCoefs {
            ent_coef: 0.03,
            vf_coef: 0.5,
            normalize: false,
        };
        for head in [Head::Categorical(3), Head::Gaussian(2)] {
            for vn in [ValueNet::None, ValueNet::Separate, ValueNet::Shared] {
                let nets = PolicyNets::new(dim, &[5], head, vn).unwrap();
                let p: Vec<f64> = nets.init(&mut Rng::new(9), -0.2);
                let actions = match head {
                    Head::Categorical(_) => PgActions::Discrete(&a),
                    Head::Gaussian(_) => PgActions::Continuous(&ca),
                };
                let b = PgBatch {
                    obs: &obs,
                    stride,
                    n,
                    actions,
                    returns: &r,
                    sample_weights: None,
                };
                let mut ws = PgWork::default();
                let mut g = vec![0.0; nets.n_params()];
                pg_gradient(&nets, &p, &b, &coefs, &mut ws, &mut g);
                // Freeze the policy weights R − V at p, as the update detaches V.
                let mut v0 = Vec::new();
                nets.values(&p, &obs, stride, n, &mut ws, &mut v0);
                let frozen: Vec<f64> = (0..n)
                    .map(|k| r[k] - v0.get(k).copied().unwrap_or(0.0))
                    .collect();
                let loss = |q: &[f64]| {
                    let mut ws = PgWork::default();
                    let mut gg = vec![0.0; nets.n_params()];
                    let l = pg_gradient(&nets, q, &b, &coefs, &mut ws, &mut gg);
                    // Replace the policy term computed with live V by the frozen one.
                    let mut live = Vec::new();
                    nets.values(q, &obs, stride, n, &mut ws, &mut live);
                    let out = nets
                        .policy
                        .forward(
                            nets.policy_params(q),
                            &obs,
                            stride,
                            &mut Activations::default(),
                        )
                        .to_vec();
                    let mut d = vec![0.0; nets.policy.output_dim() * stride];
                    let pl = match actions {
                        PgActions::Discrete(a) => {
                            categorical_loss(
                                LogProbs::Logits(&out),
                                stride,
                                3,
                                a,
                                &frozen,
                                0.03,
                                &mut d,
                            )
                            .loss
                        }
                        PgActions::Continuous(ac) => {
                            let mut dl = vec![0.0; 2];
                            gaussian_loss(
                                &out,
                                stride,
                                nets.log_std(q),
                                ac,
                                &frozen,
                                n,
                                0.03,
                                &mut d,
                                &mut dl,
                            )
                            .loss
                        }
                    };
                    pl + 0.5 * l.value
                };
                for i in 0..nets.n_params() {
                    let (mut up, mut dn) = (p.clone(), p.clone());
                    up[i] += 1e-6;
                    dn[i] -= 1e-6;
                    let fd = (loss(&up) - loss(&dn)) / 2e-6;
                    assert!(
                        (fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "{head:?} {vn:?} param {i}: {} vs {fd}",
                        g[i]
                    );
                }
            }
        }
    }
}
