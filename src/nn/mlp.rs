//! The multilayer perceptron: ReLU (or tanh) after every layer but the last, batched
//! forward and backward over feature-major activations (register loops for the thesis
//! sizes, register blocks without packing for 64 × 64 in f32 with AVX-512F or AVX2 and FMA,
//! gemm above and elsewhere; see `Route`),
//! PyTorch-default or orthogonal initialisation.

use super::matmul::{Mat, MatMut, matmul};
use super::small::{small_forward, small_input_grad, small_weight_grad, wide_weight_grad};
use super::{LANES, NnError, Real};
use crate::rng::Rng;

/// The nonlinearity after every hidden layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// max(0, x).
    #[default]
    Relu,
    /// tanh(x) (Stable-Baselines3's on-policy default).
    Tanh,
}

/// A multilayer perceptron with ReLU (or tanh) after every layer but the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    /// Offset of each layer's weights in the flat vector; biases follow the weights.
    offsets: Vec<usize>,
    n_params: usize,
}

/// Per-layer outputs of a batched forward pass, kept for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct Activations<T> {
    stride: usize,
    pub(super) outs: Vec<Vec<T>>,
    /// Scratch for the gradient flowing backward.
    delta: Vec<T>,
    delta_next: Vec<T>,
    /// A wide layer's input transposed to `[lane][unit]` for its weight gradient.
    transposed: Vec<T>,
}

impl<T: Real> Activations<T> {
    /// The output of the last layer (`[out][stride]`).
    pub fn output(&self) -> &[T] {
        self.outs.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// The batch stride these activations were computed with.
    pub fn stride(&self) -> usize {
        self.stride
    }
}

impl Mlp {
    /// An MLP with the given layer sizes (input, hidden…, output).
    pub fn new(sizes: &[usize]) -> Result<Self, NnError> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(NnError::BadSizes(sizes.to_vec()));
        }
        let mut offsets = Vec::new();
        let mut n = 0;
        for w in sizes.windows(2) {
            offsets.push(n);
            n += w[0] * w[1] + w[1];
        }
        Ok(Mlp {
            sizes: sizes.to_vec(),
            activation: Activation::Relu,
            offsets,
            n_params: n,
        })
    }

    /// The same network with `activation` after its hidden layers.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }

    /// The nonlinearity after the hidden layers.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Layer sizes.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }
    /// Total number of parameters.
    pub fn n_params(&self) -> usize {
        self.n_params
    }
    /// Number of layers (weight matrices).
    pub(crate) fn n_layers(&self) -> usize {
        self.sizes.len() - 1
    }
    /// (weight offset, bias offset, fan_in, fan_out) of layer `l`.
    pub fn layer(&self, l: usize) -> (usize, usize, usize, usize) {
        let (i, o) = (self.sizes[l], self.sizes[l + 1]);
        (self.offsets[l], self.offsets[l] + i * o, i, o)
    }

    /// PyTorch-default initial parameters: weights and biases U(±1/√fan_in).
    pub fn init<T: Real>(&self, rng: &mut Rng) -> Vec<T> {
        let mut p = vec![T::zero(); self.n_params];
        for l in 0..self.n_layers() {
            let (w, b, i, o) = self.layer(l);
            let bound = 1.0 / (i as f64).sqrt();
            for x in &mut p[w..b + o] {
                *x = T::from(rng.uniform_range(-bound, bound)).unwrap_or_else(T::zero);
            }
        }
        p
    }

    /// Orthogonal weights (`torch.nn.init.orthogonal_`: the rows, or columns when there are
    /// more rows, of a Gaussian matrix made orthonormal, times the layer's gain) and zero
    /// biases, as Stable-Baselines3's `ortho_init`; `gains` has one entry per layer.
    pub fn init_orthogonal<T: Real>(&self, rng: &mut Rng, gains: &[f64]) -> Vec<T> {
        let mut p = vec![T::zero(); self.n_params];
        for l in 0..self.n_layers() {
            let (w, _, i, o) = self.layer(l);
            let q = orthogonal(o, i, rng);
            let g = gains.get(l).copied().unwrap_or(1.0);
            for (x, v) in p[w..w + o * i].iter_mut().zip(q) {
                *x = T::from(g * v).unwrap_or_else(T::zero);
            }
        }
        p
    }

    /// Batched forward pass on `x` (`[in][stride]`); fills `acts` and returns the output.
    pub fn forward<'a, T: Real>(
        &self,
        params: &[T],
        x: &[T],
        stride: usize,
        acts: &'a mut Activations<T>,
    ) -> &'a [T] {
        debug_assert_eq!(stride % LANES, 0);
        debug_assert_eq!(x.len(), self.input_dim() * stride);
        acts.stride = stride;
        acts.outs.resize_with(self.n_layers(), Vec::new);
        for l in 0..self.n_layers() {
            let (wo, bo, ni, no) = self.layer(l);
            let (before, rest) = acts.outs.split_at_mut(l);
            let input: &[T] = if l == 0 { x } else { &before[l - 1] };
            let out = &mut rest[0];
            out.resize(no * stride, T::zero());
            let hidden = l + 1 < self.n_layers();
            let relu = hidden && self.activation == Activation::Relu;
            let tanh = hidden && self.activation == Activation::Tanh;
            let w = &params[wo..wo + ni * no];
            let bias = &params[bo..bo + no];
            if route::<T>(ni, no, stride) == Route::Gemm {
                for o in 0..no {
                    out[o * stride..(o + 1) * stride].fill(bias[o]);
                }
                matmul(
                    MatMut::rows(out, no, stride),
                    true,
                    Mat::rows(w, no, ni),
                    Mat::rows(input, ni, stride),
                );
                if relu {
                    out.iter_mut().for_each(|a| *a = a.max(T::zero()));
                }
            } else {
                small_forward(w, bias, input, out, (ni, no, stride), relu);
            }
            if tanh {
                T::tanh_slice(out);
            }
        }
        acts.output()
    }

    /// Forward pass for one input vector; `scratch` is reused between calls.
    pub fn forward_one<'a, T: Real>(
        &self,
        params: &[T],
        x: &[T],
        scratch: &'a mut [Vec<T>; 2],
    ) -> &'a [T] {
        let [a, b] = scratch;
        a.clear();
        a.extend_from_slice(x);
        for l in 0..self.n_layers() {
            let (wo, bo, ni, no) = self.layer(l);
            b.clear();
            for o in 0..no {
                let row = &params[wo + o * ni..wo + (o + 1) * ni];
                let mut s = params[bo + o];
                for (w, xi) in row.iter().zip(a.iter()) {
                    s = w.mul_add(*xi, s);
                }
                if l + 1 < self.n_layers() && self.activation == Activation::Relu {
                    s = s.max(T::zero());
                }
                b.push(s);
            }
            if l + 1 < self.n_layers() && self.activation == Activation::Tanh {
                T::tanh_slice(b);
            }
            std::mem::swap(a, b);
        }
        a
    }

    /// Backward pass: given dL/d(output) in `dy` (`[out][stride]`, zero in padding lanes),
    /// writes dL/d(params) into `grad` (overwritten). `x` is the input of the forward pass.
    pub fn backward<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        acts: &mut Activations<T>,
        dy: &[T],
        grad: &mut [T],
    ) {
        self.backward_with_input(params, x, acts, dy, grad, None);
    }

    /// [`Mlp::backward`] that also writes dL/dx (`[in][stride]`) into `dx` when given,
    /// for a loss through a network's input (DDPG's actor through its critic).
    pub(crate) fn backward_with_input<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        acts: &mut Activations<T>,
        dy: &[T],
        grad: &mut [T],
        dx: Option<&mut Vec<T>>,
    ) {
        self.backward_parts(params, x, acts, dy, Some(grad), dx);
    }

    /// dL/dx (`[in][stride]`) into `dx` without the parameter gradient (an actor's loss
    /// through a critic whose own parameters stay).
    pub(crate) fn input_grad<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        acts: &mut Activations<T>,
        dy: &[T],
        dx: &mut Vec<T>,
    ) {
        self.backward_parts(params, x, acts, dy, None, Some(dx));
    }

    fn backward_parts<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        acts: &mut Activations<T>,
        dy: &[T],
        mut grad: Option<&mut [T]>,
        mut dx: Option<&mut Vec<T>>,
    ) {
        let stride = acts.stride;
        let nl = self.n_layers();
        acts.delta.clear();
        acts.delta.extend_from_slice(dy);
        for l in (0..nl).rev() {
            let (wo, bo, ni, no) = self.layer(l);
            let input: &[T] = if l == 0 { x } else { &acts.outs[l - 1] };
            let delta = &acts.delta;
            let route = route::<T>(ni, no, stride);
            if let Some(grad) = grad.as_deref_mut() {
                for o in 0..no {
                    grad[bo + o] = lane_sum(&delta[o * stride..(o + 1) * stride]);
                }
                let g = &mut grad[wo..wo + no * ni];
                match route {
                    Route::Small => small_weight_grad(delta, input, g, (ni, no, stride)),
                    Route::Wide => {
                        let xt = &mut acts.transposed;
                        wide_weight_grad(delta, input, xt, g, (ni, no, stride));
                    }
                    // dW = δ · inputᵀ.
                    Route::Gemm => matmul(
                        MatMut::rows(g, no, ni),
                        false,
                        Mat::rows(delta, no, stride),
                        Mat::rows(input, ni, stride).t(),
                    ),
                }
            }
            if l == 0 && dx.is_none() {
                break;
            }
            // delta_prev[i][b] = relu'(input[i][b]) * Σ_o W[o][i] delta[o][b]
            let next = match (l, dx.as_mut()) {
                (0, Some(d)) => &mut **d,
                _ => &mut acts.delta_next,
            };
            // Every element is written below (gemm without accumulation or the blocks).
            next.resize(ni * stride, T::zero());
            if route == Route::Gemm {
                // δ_prev = Wᵀ · δ.
                matmul(
                    MatMut::rows(next, ni, stride),
                    false,
                    Mat::rows(&params[wo..wo + no * ni], no, ni).t(),
                    Mat::rows(delta, no, stride),
                );
            } else {
                small_input_grad(&params[wo..wo + no * ni], delta, next, (ni, no, stride));
            }
            if l == 0 {
                break; // the input has no activation: dx is the sum itself
            }
            match self.activation {
                Activation::Relu => {
                    for (pb, &ab) in next.iter_mut().zip(input) {
                        if ab <= T::zero() {
                            *pb = T::zero();
                        }
                    }
                }
                // tanh′ = 1 − tanh², from the layer's output.
                Activation::Tanh => {
                    for (pb, &ab) in next.iter_mut().zip(input) {
                        *pb = *pb * (T::one() - ab * ab);
                    }
                }
            }
            std::mem::swap(&mut acts.delta, &mut acts.delta_next);
        }
    }
}

/// An `rows × cols` matrix (row-major) with orthonormal rows (or columns, when there are
/// more rows than columns), from a standard Gaussian draw by modified Gram–Schmidt.
fn orthogonal(rows: usize, cols: usize, rng: &mut Rng) -> Vec<f64> {
    let (n, len) = if rows <= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let mut v: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..len).map(|_| rng.normal()).collect())
        .collect();
    for k in 0..n {
        for j in 0..k {
            let d: f64 = v[k].iter().zip(&v[j]).map(|(a, b)| a * b).sum();
            let (head, tail) = v.split_at_mut(k);
            for (a, b) in tail[0].iter_mut().zip(&head[j]) {
                *a -= d * b;
            }
        }
        let norm = v[k]
            .iter()
            .map(|a| a * a)
            .sum::<f64>()
            .sqrt()
            .max(f64::MIN_POSITIVE);
        v[k].iter_mut().for_each(|a| *a /= norm);
    }
    let mut m = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            m[r * cols + c] = if rows <= cols { v[r][c] } else { v[c][r] };
        }
    }
    m
}

/// Layers at least this large (inputs × outputs) leave the small register loops (every
/// thesis network, whose results the golden tests hold) for the wide route or `gemm`.
pub const GEMM_MIN_WEIGHTS: usize = 4_096;

/// Layers of [`GEMM_MIN_WEIGHTS`] up to this many weights take the wide route in f32 where
/// the CPU has AVX-512F or AVX2 and FMA (SB3's 64-64 networks). With AVX-512F: PPO 7–10 %
/// and the 4-64-64-2 DQN 5–9 % faster than on gemm in alternating `maces bench --only ppo` /
/// `dqn-wide` runs. With AVX2 (a Zen 3 EPYC, which lacks AVX-512), the 8-lane blocks and
/// transpose ran that DQN at 46–52 µs per step against gemm's 55–67 (three alternating
/// pairs), PPO within the noise. Each element is one chain in a fixed order on every
/// kernel, so these layers give the same bits on AVX2 and AVX-512 machines. Larger layers,
/// not measured, go through gemm.
pub const WIDE_MAX_WEIGHTS: usize = 4_096;

/// Which kernels run a layer's three products.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Route {
    /// `nn::small`'s register loops.
    Small,
    /// `nn::small`'s vector register blocks for the forward and input-gradient products
    /// and for the weight gradient over the transposed input: no packing, which costs gemm
    /// more than it saves at 64 × 64 (f32 on a CPU with AVX-512F, or AVX2 and FMA).
    Wide,
    /// The `gemm` crate.
    Gemm,
}

/// The route of a layer of `ni` inputs and `no` outputs over `stride` lanes, in `T` on
/// this CPU (the wide route needs the f32 vector blocks).
#[inline]
pub(super) fn route<T: Real>(ni: usize, no: usize, stride: usize) -> Route {
    let w = ni * no;
    let wide_blocks = || T::f32s(&[]).is_some() && super::small::vector_blocks();
    if w < GEMM_MIN_WEIGHTS || stride < 4 * LANES {
        Route::Small
    } else if w <= WIDE_MAX_WEIGHTS && ni.is_multiple_of(LANES) && wide_blocks() {
        Route::Wide
    } else {
        Route::Gemm
    }
}

/// Sum of a lane-padded slice with [`LANES`] partial sums, combined in a fixed order.
#[inline]
fn lane_sum<T: Real>(a: &[T]) -> T {
    let mut acc = [T::zero(); LANES];
    for c in a.chunks_exact(LANES) {
        for k in 0..LANES {
            acc[k] = acc[k] + c[k];
        }
    }
    fold_lanes(acc)
}

#[inline]
fn fold_lanes<T: Real>(acc: [T; LANES]) -> T {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}
