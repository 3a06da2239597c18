//! Small dense networks with explicit backward, PyTorch-default init, losses and Adam.
//!
//! Invariant: parameters live in one flat vector per network (PyTorch layout: for each
//! layer `W[out][in]` then `b[out]`), and batched activations are stored feature-major
//! (`[feature][batch_stride]`, the batch padded to a multiple of [`LANES`]) so that every
//! inner loop runs over contiguous batch lanes in a fixed order: results are bit-identical
//! from run to run and vectorise without a gemm call (measured faster than a gemm call per
//! layer at these sizes: 4.8–5.0 against 7.3–7.6 µs per 4-16-8-2 update at batch 32).

mod adam;
pub mod bf16;
mod cnn;
pub mod dist;
pub mod fast_tanh;
mod matmul;
mod mlp;
mod optim;
mod shifted;
mod small;
mod state_dict;

pub use adam::Adam;
pub use bf16::Precision;
pub use cnn::{Cnn, CnnWork, ConvSpec};
pub use mlp::{Activation, Activations, GEMM_MIN_WEIGHTS, Mlp};
pub use optim::{Optimizer, OptimizerKind, RmsProp};
pub use state_dict::TensorSlot;

/// The MLP kernels this CPU runs (`"avx512f"`, `"avx2+fma"` or `"portable"`); results of
/// 64-wide f32 layers are the same on the first two, and gemm's elsewhere.
pub fn mlp_kernels() -> &'static str {
    small::kernels_name()
}

use crate::rng::Rng;
use std::fmt::Debug;

/// Batch lanes per chunk; batches are padded to a multiple of this.
pub const LANES: usize = 8;

mod sealed {
    /// Only f32 and f64 are network element types.
    pub trait Sealed: Sized {
        /// Every element replaced by its tanh (f32: the vectorised [`super::fast_tanh`]).
        fn tanh_slice(v: &mut [Self]);
        /// The slice as f32s, when the type is f32 (the AVX-512 CNN kernels' type).
        fn f32s(_: &[Self]) -> Option<&[f32]> {
            None
        }
        /// [`Sealed::f32s`], writable.
        fn f32s_mut(_: &mut [Self]) -> Option<&mut [f32]> {
            None
        }
    }
    impl Sealed for f32 {
        fn tanh_slice(v: &mut [f32]) {
            super::fast_tanh::tanh_in_place(v);
        }
        fn f32s(s: &[f32]) -> Option<&[f32]> {
            Some(s)
        }
        fn f32s_mut(s: &mut [f32]) -> Option<&mut [f32]> {
            Some(s)
        }
    }
    impl Sealed for f64 {
        fn tanh_slice(v: &mut [f64]) {
            v.iter_mut().for_each(|x| *x = x.tanh());
        }
    }
}

/// Floating-point element type of a network (f32 for training, f64 for conformance tests);
/// sealed: implemented for exactly these two.
pub trait Real:
    sealed::Sealed + num_traits::Float + Default + Debug + Send + Sync + std::iter::Sum + 'static
{
}
impl Real for f32 {}
impl Real for f64 {}

/// A Q-network the Double-DQN learner can drive: batched forward with a feature-major
/// output `[action][stride]`, and the matching backward pass.
pub trait QNet<T: Real>: Clone + Send + Sync {
    /// Reusable workspace of a batched pass.
    type Work: Default + Clone + Send;
    /// Number of parameters.
    fn n_params(&self) -> usize;
    /// Outputs (actions) per sample.
    fn output_dim(&self) -> usize;
    /// Whether batched inputs are feature-major `[dim][stride]` (else sample-major `[sample][dim]`).
    fn feature_major_input(&self) -> bool;
    /// Batched forward over `batch` samples padded to `stride` lanes.
    fn forward<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut Self::Work,
    ) -> &'a [T];
    /// Batched forward after which no backward pass follows (the workspace may keep less).
    fn forward_no_grad<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut Self::Work,
    ) -> &'a [T] {
        self.forward(params, x, batch, stride, ws)
    }
    /// Two no-grad forwards on the same input, `params.0` into `ws.0` and `params.1` into
    /// `ws.1`; the same outputs as two [`QNet::forward_no_grad`] calls.
    fn forward_no_grad_pair<'a, 'b>(
        &self,
        params: (&[T], &[T]),
        x: &[T],
        batch: usize,
        stride: usize,
        ws: (&'a mut Self::Work, &'b mut Self::Work),
    ) -> (&'a [T], &'b [T]) {
        (
            self.forward_no_grad(params.0, x, batch, stride, ws.0),
            self.forward_no_grad(params.1, x, batch, stride, ws.1),
        )
    }
    /// Backward of the last forward through `ws`: gradient written to `grad`.
    fn backward(
        &self,
        params: &[T],
        x: &[T],
        ws: &mut Self::Work,
        dy: &[T],
        stride: usize,
        grad: &mut [T],
    );
    /// Greedy action for one observation (first index on ties) and its Q-value.
    fn greedy(&self, params: &[T], obs: &[T], ws: &mut Self::Work) -> (usize, T) {
        let na = self.output_dim();
        let q = self.forward_one_lane(params, obs, ws);
        let a = argmax_strided(q, 0, LANES, na);
        (a, q[a * LANES])
    }
    /// Q-values of every action for one observation.
    fn q_values(&self, params: &[T], obs: &[T], ws: &mut Self::Work) -> Vec<T> {
        let na = self.output_dim();
        let q = self.forward_one_lane(params, obs, ws);
        (0..na).map(|a| q[a * LANES]).collect()
    }
    /// The no-grad output `[out][LANES]` for one observation in lane 0.
    fn forward_one_lane<'a>(&self, params: &[T], obs: &[T], ws: &'a mut Self::Work) -> &'a [T] {
        let mut x = Vec::new();
        if self.feature_major_input() {
            lane0_input(obs, &mut x);
        } else {
            x.extend_from_slice(obs);
        }
        self.forward_no_grad(params, &x, 1, LANES, ws)
    }
}

/// `obs` as sample 0 of a feature-major batch of [`LANES`] lanes (`[dim][LANES]`), into `x`.
fn lane0_input<T: Real>(obs: &[T], x: &mut Vec<T>) {
    x.clear();
    x.resize(obs.len() * LANES, T::zero());
    for (i, v) in obs.iter().enumerate() {
        x[i * LANES] = *v;
    }
}

/// Workspace of an MLP: batched activations plus the single-sample scratch.
#[derive(Debug, Clone, Default)]
pub struct MlpWork<T> {
    acts: Activations<T>,
    one: [Vec<T>; 2],
}

impl<T: Real> QNet<T> for Mlp {
    type Work = MlpWork<T>;
    fn n_params(&self) -> usize {
        Mlp::n_params(self)
    }
    fn output_dim(&self) -> usize {
        Mlp::output_dim(self)
    }
    fn feature_major_input(&self) -> bool {
        true
    }
    fn forward<'a>(
        &self,
        params: &[T],
        x: &[T],
        _batch: usize,
        stride: usize,
        ws: &'a mut MlpWork<T>,
    ) -> &'a [T] {
        Mlp::forward(self, params, x, stride, &mut ws.acts)
    }
    fn backward(
        &self,
        params: &[T],
        x: &[T],
        ws: &mut MlpWork<T>,
        dy: &[T],
        _stride: usize,
        grad: &mut [T],
    ) {
        Mlp::backward(self, params, x, &mut ws.acts, dy, grad);
    }
    fn greedy(&self, params: &[T], obs: &[T], ws: &mut MlpWork<T>) -> (usize, T) {
        // One sample in lane 0 of the batched layout: the blocked kernels run a layer's
        // outputs side by side, where `forward_one` chains each output's sum on the one
        // before it (9 % of a 4-64-64-2 DQN step in `perf`); same sums, same bits.
        let x = &mut ws.one[0];
        lane0_input(obs, x);
        let q = Mlp::forward(self, params, x, LANES, &mut ws.acts);
        let a = argmax_strided(q, 0, LANES, self.output_dim());
        (a, q[a * LANES])
    }
}

impl<T: Real> QNet<T> for Cnn {
    type Work = CnnWork<T>;
    fn n_params(&self) -> usize {
        Cnn::n_params(self)
    }
    fn output_dim(&self) -> usize {
        Cnn::output_dim(self)
    }
    fn feature_major_input(&self) -> bool {
        false
    }
    fn forward<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut CnnWork<T>,
    ) -> &'a [T] {
        Cnn::forward(self, params, x, batch, stride, ws)
    }
    fn forward_no_grad<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut CnnWork<T>,
    ) -> &'a [T] {
        Cnn::forward_no_grad(self, params, x, batch, stride, ws)
    }
    fn forward_no_grad_pair<'a, 'b>(
        &self,
        params: (&[T], &[T]),
        x: &[T],
        batch: usize,
        stride: usize,
        ws: (&'a mut CnnWork<T>, &'b mut CnnWork<T>),
    ) -> (&'a [T], &'b [T]) {
        Cnn::forward_no_grad_pair(self, params, x, batch, stride, ws)
    }
    fn backward(
        &self,
        params: &[T],
        x: &[T],
        ws: &mut CnnWork<T>,
        dy: &[T],
        stride: usize,
        grad: &mut [T],
    ) {
        Cnn::backward(self, params, x, ws, dy, stride, grad);
    }
}

/// Which Q-network a learner uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Network {
    /// An MLP with the configured hidden sizes (vector observations).
    #[default]
    Mlp,
    /// The Nature DQN CNN (image stacks).
    NatureCnn,
    /// The small CNN: conv 8×8/4 → 8, 4×4/2 → 16, FC 64 (image stacks).
    SmallCnn,
}

/// Either network, behind one type.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyNet {
    /// An MLP.
    Mlp(Mlp),
    /// A CNN.
    Cnn(Cnn),
}

/// Workspace of [`AnyNet`] (only the matching half is used).
#[derive(Debug, Clone, Default)]
pub struct AnyWork<T> {
    mlp: MlpWork<T>,
    cnn: CnnWork<T>,
}

impl<T: Real> QNet<T> for AnyNet {
    type Work = AnyWork<T>;
    fn n_params(&self) -> usize {
        match self {
            AnyNet::Mlp(n) => QNet::<T>::n_params(n),
            AnyNet::Cnn(n) => QNet::<T>::n_params(n),
        }
    }
    fn output_dim(&self) -> usize {
        match self {
            AnyNet::Mlp(n) => Mlp::output_dim(n),
            AnyNet::Cnn(n) => Cnn::output_dim(n),
        }
    }
    fn feature_major_input(&self) -> bool {
        matches!(self, AnyNet::Mlp(_))
    }
    fn forward<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut AnyWork<T>,
    ) -> &'a [T] {
        match self {
            AnyNet::Mlp(n) => QNet::forward(n, params, x, batch, stride, &mut ws.mlp),
            AnyNet::Cnn(n) => QNet::forward(n, params, x, batch, stride, &mut ws.cnn),
        }
    }
    fn forward_no_grad<'a>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut AnyWork<T>,
    ) -> &'a [T] {
        match self {
            AnyNet::Mlp(n) => QNet::forward_no_grad(n, params, x, batch, stride, &mut ws.mlp),
            AnyNet::Cnn(n) => QNet::forward_no_grad(n, params, x, batch, stride, &mut ws.cnn),
        }
    }
    fn forward_no_grad_pair<'a, 'b>(
        &self,
        params: (&[T], &[T]),
        x: &[T],
        batch: usize,
        stride: usize,
        ws: (&'a mut AnyWork<T>, &'b mut AnyWork<T>),
    ) -> (&'a [T], &'b [T]) {
        match self {
            AnyNet::Mlp(n) => QNet::forward_no_grad_pair(
                n,
                params,
                x,
                batch,
                stride,
                (&mut ws.0.mlp, &mut ws.1.mlp),
            ),
            AnyNet::Cnn(n) => QNet::forward_no_grad_pair(
                n,
                params,
                x,
                batch,
                stride,
                (&mut ws.0.cnn, &mut ws.1.cnn),
            ),
        }
    }
    fn backward(
        &self,
        params: &[T],
        x: &[T],
        ws: &mut AnyWork<T>,
        dy: &[T],
        stride: usize,
        grad: &mut [T],
    ) {
        match self {
            AnyNet::Mlp(n) => QNet::backward(n, params, x, &mut ws.mlp, dy, stride, grad),
            AnyNet::Cnn(n) => QNet::backward(n, params, x, &mut ws.cnn, dy, stride, grad),
        }
    }
    fn greedy(&self, params: &[T], obs: &[T], ws: &mut AnyWork<T>) -> (usize, T) {
        match self {
            AnyNet::Mlp(n) => QNet::greedy(n, params, obs, &mut ws.mlp),
            AnyNet::Cnn(n) => QNet::greedy(n, params, obs, &mut ws.cnn),
        }
    }
}

impl AnyNet {
    /// The PyTorch state_dict layout of the network (see [`TensorSlot`]).
    pub fn state_dict(&self, prefix: &str) -> Vec<TensorSlot> {
        match self {
            AnyNet::Mlp(n) => n.state_dict(prefix),
            AnyNet::Cnn(n) => n.state_dict(prefix),
        }
    }
    /// PyTorch-default initial parameters.
    pub fn init<T: Real>(&self, rng: &mut Rng) -> Vec<T> {
        match self {
            AnyNet::Mlp(n) => n.init(rng),
            AnyNet::Cnn(n) => n.init(rng),
        }
    }
}

/// Index of the largest value, first on ties.
pub fn argmax<T: Real>(q: &[T]) -> usize {
    let mut best = 0;
    for (i, v) in q.iter().enumerate().skip(1) {
        if *v > q[best] {
            best = i;
        }
    }
    best
}

/// [`argmax`] over the `na` outputs of sample `k` of a feature-major `[out][stride]` block.
pub(crate) fn argmax_strided<T: Real>(q: &[T], k: usize, stride: usize, na: usize) -> usize {
    let mut best = 0;
    for a in 1..na {
        if q[a * stride + k] > q[best * stride + k] {
            best = a;
        }
    }
    best
}

/// Rounds a batch size up to the padded stride.
pub fn padded(batch: usize) -> usize {
    batch.div_ceil(LANES) * LANES
}

/// Errors of the network module.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NnError {
    /// Fewer than two layer sizes, or a zero size.
    #[error("network sizes {0:?} must have at least an input and an output, all > 0")]
    BadSizes(Vec<usize>),
}

/// Mean squared error over the first `n` lanes of `pred` against `target`, optionally
/// importance-weighted; writes dL/dpred into `dpred` (zero elsewhere) and returns the loss.
pub(crate) fn mse<T: Real>(
    pred: &[T],
    target: &[T],
    weights: Option<&[T]>,
    n: usize,
    dpred: &mut [T],
) -> T {
    let two = T::one() + T::one();
    mean_loss(pred, target, weights, n, dpred, |e, w| {
        (w * e * e, two * w * e)
    })
}

/// Mean (optionally weighted) Huber loss with δ = 1 (PyTorch `smooth_l1_loss`, β = 1): ½e²
/// where |e| < 1, else |e| − ½; its gradient with respect to `pred` goes into `dpred`.
pub(crate) fn huber<T: Real>(
    pred: &[T],
    target: &[T],
    weights: Option<&[T]>,
    n: usize,
    dpred: &mut [T],
) -> T {
    let half = T::from(0.5).unwrap_or_else(T::one);
    mean_loss(pred, target, weights, n, dpred, |e, w| {
        if e.abs() < T::one() {
            (w * (half * e * e), w * e)
        } else {
            (w * (e.abs() - half), w * e.signum())
        }
    })
}

/// The mean over `n` samples of w·ℓ(pred − target), with `loss(e, w)` = (w·ℓ(e), w·ℓ′(e));
/// the gradient with respect to `pred` goes into `dpred` (zero past `n`).
fn mean_loss<T: Real>(
    pred: &[T],
    target: &[T],
    weights: Option<&[T]>,
    n: usize,
    dpred: &mut [T],
    loss: impl Fn(T, T) -> (T, T),
) -> T {
    let inv_n = T::one() / T::from(n).unwrap_or_else(T::one);
    dpred.fill(T::zero());
    let mut total = T::zero();
    for b in 0..n {
        let w = weights.map_or(T::one(), |w| w[b]);
        let (l, d) = loss(pred[b] - target[b], w);
        total = total + l;
        dpred[b] = d * inv_n;
    }
    total * inv_n
}

/// Scales `grad` so its L2 norm is at most `max_norm` (PyTorch `clip_grad_norm_`); returns the norm before.
pub fn clip_grad_norm<T: Real>(grad: &mut [T], max_norm: T) -> T {
    let norm = sum_squares(grad).sqrt();
    let coef = max_norm / (norm + T::from(1e-6).unwrap_or_else(T::zero));
    if coef < T::one() {
        for g in grad.iter_mut() {
            *g = *g * coef;
        }
    }
    norm
}

/// Σ x² over `v` in a fixed order: 16 running sums (element k into sum k mod 16), folded
/// pairwise, then the tail in order. One running sum made every add wait on the one before
/// it: 12 % of a PPO CartPole step on its 9 000 gradients per mini-batch (`perf record` of
/// `maces bench --only ppo`); 16 independent sums fill the vector units. The order is the
/// same on every machine and thread count.
pub fn sum_squares<T: Real>(v: &[T]) -> T {
    const P: usize = 16;
    let mut acc = [T::zero(); P];
    let chunks = v.chunks_exact(P);
    let tail = chunks.remainder();
    for c in chunks {
        for k in 0..P {
            acc[k] = acc[k] + c[k] * c[k];
        }
    }
    let mut width = P;
    while width > 1 {
        width /= 2;
        for k in 0..width {
            acc[k] = acc[k] + acc[k + width];
        }
    }
    tail.iter().fold(acc[0], |s, x| s + *x * *x)
}

/// Polyak averaging `target ← target·(1 − τ) + τ·online`, in Stable-Baselines3's order
/// of operations (`polyak_update`).
pub fn polyak_update<T: Real>(target: &mut [T], online: &[T], tau: T) {
    let keep = T::one() - tau;
    for (t, o) in target.iter_mut().zip(online) {
        *t = *t * keep + tau * *o;
    }
}

/// Soft target update `target ← target + τ (online − target)`.
pub fn soft_update<T: Real>(target: &mut [T], online: &[T], tau: T) {
    for (t, o) in target.iter_mut().zip(online) {
        *t = *t + tau * (*o - *t);
    }
}

#[cfg(test)]
mod tests {
    use super::mlp::{Route, route};
    use super::*;

    fn loss_of(
        net: &Mlp,
        p: &[f64],
        x: &[f64],
        stride: usize,
        n: usize,
        a: &[usize],
        y: &[f64],
    ) -> f64 {
        let mut acts = Activations::default();
        let out = net.forward(p, x, stride, &mut acts);
        (0..n)
            .map(|b| (out[a[b] * stride + b] - y[b]).powi(2))
            .sum::<f64>()
            / n as f64
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let net = Mlp::new(&[4, 16, 8, 2]).unwrap();
        let mut rng = Rng::new(11);
        let p: Vec<f64> = net.init(&mut rng);
        let n = 13;
        let stride = padded(n);
        let mut x = vec![0.0; 4 * stride];
        for i in 0..4 {
            for b in 0..n {
                x[i * stride + b] = rng.uniform_range(-2.0, 2.0);
            }
        }
        let a: Vec<usize> = (0..n).map(|b| b % 2).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
        let mut acts = Activations::default();
        let out = net.forward(&p, &x, stride, &mut acts).to_vec();
        let mut dy = vec![0.0; 2 * stride];
        for b in 0..n {
            dy[a[b] * stride + b] = 2.0 * (out[a[b] * stride + b] - y[b]) / n as f64;
        }
        let mut g = vec![0.0; net.n_params()];
        net.backward(&p, &x, &mut acts, &dy, &mut g);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for k in 0..net.n_params() {
            let mut pp = p.clone();
            pp[k] += h;
            let lp = loss_of(&net, &pp, &x, stride, n, &a, &y);
            pp[k] -= 2.0 * h;
            let lm = loss_of(&net, &pp, &x, stride, n, &a, &y);
            let fd = (lp - lm) / (2.0 * h);
            worst = worst.max((fd - g[k]).abs() / (1e-6 + fd.abs().max(g[k].abs())));
        }
        assert!(worst < 1e-5, "worst relative gradient error {worst}");
    }

    #[test]
    fn input_gradient_matches_finite_differences() {
        let net = Mlp::new(&[3, 6, 5, 1]).unwrap();
        let mut rng = Rng::new(5);
        let p: Vec<f64> = net.init(&mut rng);
        let (n, stride) = (5, padded(5));
        let mut x = vec![0.0; 3 * stride];
        for b in 0..n {
            for i in 0..3 {
                x[i * stride + b] = rng.uniform_range(-2.0, 2.0);
            }
        }
        // L = Σ_b out_b²/2, so dL/dout = out.
        let loss = |x: &[f64]| {
            let mut acts = Activations::default();
            let out = net.forward(&p, x, stride, &mut acts);
            (0..n).map(|b| 0.5 * out[b] * out[b]).sum::<f64>()
        };
        let mut acts = Activations::default();
        let mut dy = net.forward(&p, &x, stride, &mut acts).to_vec();
        dy[n..].fill(0.0);
        let (mut g, mut dx) = (vec![0.0; net.n_params()], Vec::new());
        net.backward_with_input(&p, &x, &mut acts, &dy, &mut g, Some(&mut dx));
        for b in 0..n {
            for i in 0..3 {
                let k = i * stride + b;
                let (mut a, mut c) = (x.clone(), x.clone());
                a[k] += 1e-6;
                c[k] -= 1e-6;
                let fd = (loss(&a) - loss(&c)) / 2e-6;
                assert!((fd - dx[k]).abs() < 1e-6, "dx[{i}][{b}]: {} vs {fd}", dx[k]);
            }
        }
    }

    /// tanh hidden layers, on the register and the gemm paths: parameter gradients match
    /// finite differences and the batched forward matches the per-sample one.
    #[test]
    fn tanh_layers_match_finite_differences() {
        for sizes in [&[3, 6, 5, 2][..], &[3, 70, 70, 1][..]] {
            let net = Mlp::new(sizes).unwrap().with_activation(Activation::Tanh);
            let mut rng = Rng::new(6);
            let p: Vec<f64> = net.init(&mut rng);
            let (n, stride) = (20, padded(20));
            let mut x = vec![0.0; 3 * stride];
            for b in 0..n {
                for i in 0..3 {
                    x[i * stride + b] = rng.uniform_range(-2.0, 2.0);
                }
            }
            let out_dim = net.output_dim();
            let loss = |q: &[f64]| {
                let mut a = Activations::default();
                let y = net.forward(q, &x, stride, &mut a);
                (0..out_dim * stride)
                    .filter(|i| i % stride < n)
                    .map(|i| 0.5 * y[i] * y[i])
                    .sum::<f64>()
            };
            let mut acts = Activations::default();
            let mut dy = net.forward(&p, &x, stride, &mut acts).to_vec();
            for (i, d) in dy.iter_mut().enumerate() {
                if i % stride >= n {
                    *d = 0.0;
                }
            }
            let xb: Vec<f64> = (0..3).map(|i| x[i * stride + 4]).collect();
            let one = net.forward_one(&p, &xb, &mut [Vec::new(), Vec::new()])[0];
            assert!((one - dy[4]).abs() < 1e-12, "{sizes:?}: forward_one");
            let mut g = vec![0.0; net.n_params()];
            net.backward(&p, &x, &mut acts, &dy, &mut g);
            for k in (0..net.n_params()).step_by(7) {
                let (mut a, mut c) = (p.clone(), p.clone());
                a[k] += 1e-6;
                c[k] -= 1e-6;
                let fd = (loss(&a) - loss(&c)) / 2e-6;
                assert!(
                    (fd - g[k]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{sizes:?} param {k}: {} vs {fd}",
                    g[k]
                );
            }
        }
    }

    /// Orthogonal init: rows (or columns) orthonormal times the gain, biases zero.
    #[test]
    fn orthogonal_init_gives_orthonormal_rows_or_columns() {
        let net = Mlp::new(&[3, 5, 2]).unwrap();
        let p: Vec<f64> = net.init_orthogonal(&mut Rng::new(3), &[2.0, 0.5]);
        // Layer 0 is 5 × 3 (more rows): its 3 columns are orthonormal, times 2.
        for (a, b) in [(0, 0), (0, 1), (1, 2), (2, 2)] {
            let d: f64 = (0..5).map(|r| p[r * 3 + a] * p[r * 3 + b]).sum();
            let want = if a == b { 4.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-12, "columns {a}, {b}: {d}");
        }
        assert!(p[15..20].iter().all(|b| *b == 0.0), "layer 0 biases");
        // Layer 1 is 2 × 5: its rows are orthonormal, times 0.5.
        let (w, b, _, _) = net.layer(1);
        let d: f64 = (0..5).map(|c| p[w + c] * p[w + 5 + c]).sum();
        let n0: f64 = (0..5).map(|c| p[w + c] * p[w + c]).sum();
        assert!(d.abs() < 1e-12 && (n0 - 0.25).abs() < 1e-12, "{d} {n0}");
        assert!(p[b..b + 2].iter().all(|x| *x == 0.0));
    }

    /// Layers big enough for the gemm path: the batched forward matches the per-sample one,
    /// and parameter and input gradients match finite differences.
    #[test]
    fn gemm_layers_match_forward_one_and_finite_differences() {
        assert!(route::<f64>(130, 130, 32) == Route::Gemm);
        assert!(route::<f32>(130, 130, 32) == Route::Gemm);
        assert!(route::<f64>(3, 130, 32) == Route::Small);
        batched_layers_match_forward_one_and_finite_differences(130);
    }

    /// Whether the CPU has what the vector register blocks need (AVX-512F, or AVX2 and
    /// FMA), read from the CPU here rather than from `nn::small`.
    fn cpu_has_vector_blocks() -> bool {
        #[cfg(target_arch = "x86_64")]
        return std::arch::is_x86_feature_detected!("avx512f")
            || (std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma"));
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// The kernels `maces bench` reports are the ones the CPU has, and the ones 64-wide f32
    /// layers take.
    #[test]
    fn the_reported_kernels_are_the_ones_that_run() {
        assert!(["avx512f", "avx2+fma", "portable"].contains(&mlp_kernels()));
        assert_eq!(mlp_kernels() != "portable", cpu_has_vector_blocks());
        let want = if cpu_has_vector_blocks() {
            Route::Wide
        } else {
            Route::Gemm
        };
        assert!(route::<f32>(64, 64, 32) == want, "{}", mlp_kernels());
        #[cfg(target_arch = "x86_64")]
        assert_eq!(
            mlp_kernels() == "avx512f",
            std::arch::is_x86_feature_detected!("avx512f")
        );
    }

    /// The same for 64 × 64 layers (SB3's networks) in f64 (gemm), and in f32 (the wide
    /// route's AVX-512 or AVX2 blocks where the CPU has them, gemm elsewhere) against the f64
    /// gradient.
    #[test]
    fn wide_layers_match_forward_one_and_finite_differences() {
        let wide = if cpu_has_vector_blocks() {
            Route::Wide
        } else {
            Route::Gemm
        };
        assert!(route::<f32>(64, 64, 32) == wide && route::<f32>(64, 64, 16) == Route::Small);
        assert!(
            route::<f64>(64, 64, 32) == Route::Gemm,
            "no f64 wide blocks"
        );
        assert!(route::<f32>(64, 72, 64) == Route::Gemm);
        assert!(route::<f32>(1, 4096, 64) == Route::Gemm);
        let (net, p, x, g) = batched_layers_match_forward_one_and_finite_differences(64);
        let cast = |v: &[f64]| v.iter().map(|&a| a as f32).collect::<Vec<f32>>();
        let (p32, x32) = (cast(&p), cast(&x));
        let mut acts = Activations::default();
        let out = net.forward(&p32, &x32, 32, &mut acts).to_vec();
        let mut dy = out.clone();
        dy[30..].fill(0.0);
        let mut g32 = vec![0.0f32; net.n_params()];
        net.backward(&p32, &x32, &mut acts, &dy, &mut g32);
        let scale = g.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        for (k, (a, b)) in g32.iter().zip(&g).enumerate() {
            assert!(
                (f64::from(*a) - b).abs() <= 1e-5 * scale,
                "param {k}: {a} vs {b}"
            );
        }
    }

    /// A 3-w-w-1 network at 30 samples: the batched forward against `forward_one`, the
    /// gradients against finite differences; returns the net, parameters, input and gradient.
    fn batched_layers_match_forward_one_and_finite_differences(
        w: usize,
    ) -> (Mlp, Vec<f64>, Vec<f64>, Vec<f64>) {
        let net = Mlp::new(&[3, w, w, 1]).unwrap();
        let mut rng = Rng::new(8);
        let p: Vec<f64> = net.init(&mut rng);
        let (n, stride) = (30, padded(30));
        let mut x = vec![0.0; 3 * stride];
        for b in 0..n {
            for i in 0..3 {
                x[i * stride + b] = rng.uniform_range(-2.0, 2.0);
            }
        }
        let mut acts = Activations::default();
        let out = net.forward(&p, &x, stride, &mut acts).to_vec();
        let mut scratch = [Vec::new(), Vec::new()];
        for b in 0..n {
            let xb: Vec<f64> = (0..3).map(|i| x[i * stride + b]).collect();
            let o = net.forward_one(&p, &xb, &mut scratch)[0];
            assert!((o - out[b]).abs() < 1e-12, "sample {b}");
        }
        let loss = |q: &[f64], xx: &[f64]| {
            let mut a = Activations::default();
            let y = net.forward(q, xx, stride, &mut a);
            (0..n).map(|b| 0.5 * y[b] * y[b]).sum::<f64>()
        };
        let mut dy = out.clone();
        dy[n..].fill(0.0);
        let (mut g, mut dx) = (vec![0.0; net.n_params()], Vec::new());
        net.backward_with_input(&p, &x, &mut acts, &dy, &mut g, Some(&mut dx));
        for k in (0..net.n_params()).step_by(97) {
            let (mut a, mut c) = (p.clone(), p.clone());
            a[k] += 1e-6;
            c[k] -= 1e-6;
            let fd = (loss(&a, &x) - loss(&c, &x)) / 2e-6;
            assert!(
                (fd - g[k]).abs() < 1e-5 * (1.0 + fd.abs()),
                "param {k}: {} vs {fd}",
                g[k]
            );
        }
        for k in [0, 5, stride + 3, 2 * stride + 29] {
            let (mut a, mut c) = (x.clone(), x.clone());
            a[k] += 1e-6;
            c[k] -= 1e-6;
            let fd = (loss(&p, &a) - loss(&p, &c)) / 2e-6;
            assert!((fd - dx[k]).abs() < 1e-5 * (1.0 + fd.abs()), "dx {k}");
        }
        (net, p, x, g)
    }

    #[test]
    fn forward_one_matches_batched_forward() {
        let net = Mlp::new(&[3, 5, 2]).unwrap();
        let p: Vec<f32> = net.init(&mut Rng::new(2));
        let x1 = [0.3f32, -1.0, 2.0];
        let mut x = vec![0.0f32; 3 * LANES];
        for i in 0..3 {
            x[i * LANES] = x1[i];
        }
        let mut acts = Activations::default();
        let batched = net.forward(&p, &x, LANES, &mut acts);
        let mut scratch = [Vec::new(), Vec::new()];
        let one = net.forward_one(&p, &x1, &mut scratch);
        assert_eq!(one[0], batched[0]);
        assert_eq!(one[1], batched[LANES]);
    }

    /// The batched greedy pick sees the same Q-values, bit for bit, as `forward_one`.
    #[test]
    fn greedy_matches_forward_one_bit_for_bit() {
        let net = Mlp::new(&[4, 64, 64, 3]).unwrap();
        let mut rng = Rng::new(9);
        let p: Vec<f32> = net.init(&mut rng);
        let mut ws = MlpWork::default();
        let mut scratch = [Vec::new(), Vec::new()];
        for _ in 0..50 {
            let obs: Vec<f32> = (0..4)
                .map(|_| rng.uniform_range(-3.0, 3.0) as f32)
                .collect();
            let one = net.forward_one(&p, &obs, &mut scratch).to_vec();
            let (pick, value) = QNet::greedy(&net, &p, &obs, &mut ws);
            let q = &ws.acts.outs[net.n_layers() - 1];
            for (a, v) in one.iter().enumerate() {
                assert_eq!(q[a * LANES].to_bits(), v.to_bits());
            }
            assert_eq!(pick, argmax(&one));
            assert_eq!(value.to_bits(), one[pick].to_bits());
        }
    }

    #[test]
    fn init_within_pytorch_bounds() {
        // PyTorch's nn.Linear default: weights and biases of a layer uniform in ±1/√fan_in,
        // per layer (fan-ins 4, 64 and 32 here), laid out W[out][in] then b.
        let sizes = [4, 64, 32, 3];
        let net = Mlp::new(&sizes).unwrap();
        let p: Vec<f64> = net.init(&mut Rng::new(5));
        assert_eq!(p.len(), net.n_params());
        let mut at = 0;
        for l in sizes.windows(2) {
            let (fan_in, out) = (l[0], l[1]);
            let bound = 1.0 / (fan_in as f64).sqrt();
            for (what, n) in [("weights", fan_in * out), ("biases", out)] {
                let v = &p[at..at + n];
                at += n;
                let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let mean = v.iter().sum::<f64>() / n as f64;
                assert!(max <= bound, "{fan_in}→{out} {what}: {max} > {bound}");
                if n >= 32 {
                    assert!(
                        max > 0.9 * bound,
                        "{fan_in}→{out} {what}: max {max} of {bound}"
                    );
                    assert!(
                        mean.abs() < 0.25 * bound,
                        "{fan_in}→{out} {what}: mean {mean}"
                    );
                }
            }
        }
        assert_eq!(at, p.len());
    }

    #[test]
    fn bad_sizes_are_rejected() {
        assert!(Mlp::new(&[4]).is_err());
        assert!(Mlp::new(&[4, 0, 2]).is_err());
    }

    #[test]
    fn sum_squares_matches_an_f64_sum_at_every_length() {
        let mut rng = Rng::new(7);
        for n in [0usize, 1, 15, 16, 17, 33, 100, 9000] {
            let v: Vec<f32> = (0..n)
                .map(|_| rng.uniform_range(-2.0, 2.0) as f32)
                .collect();
            let exact: f64 = v.iter().map(|x| f64::from(*x) * f64::from(*x)).sum();
            let got = f64::from(sum_squares(&v));
            assert!(
                (got - exact).abs() <= 1e-6 * exact.max(1.0),
                "n {n}: {got} vs {exact}"
            );
        }
        // Every element counts once: a one-hot vector at each position gives its square.
        for at in 0..40 {
            let mut v = vec![0.0f64; 40];
            v[at] = 3.0;
            assert_eq!(sum_squares(&v), 9.0, "position {at}");
        }
    }

    #[test]
    fn clipping_bounds_the_norm() {
        let mut g = vec![3.0f64, 4.0];
        let before = clip_grad_norm(&mut g, 1.0);
        assert_eq!(before, 5.0);
        let after = (g[0] * g[0] + g[1] * g[1]).sqrt();
        assert!((after - 1.0).abs() < 1e-6);
    }
}
