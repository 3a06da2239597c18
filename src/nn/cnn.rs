//! Convolutional Q-networks: strided Conv2d + ReLU layers, flatten (C-major), dense layers.
//!
//! Convolution is im2col + one gemm per sample and layer (ndarray's `general_mat_mul`,
//! backed by `matrixmultiply`). Invariant: parameters are one flat vector in PyTorch order
//! (per conv layer `W[out][in][kh][kw]` then `b`, then per dense layer `W[out][in]` then
//! `b`), activations are sample-major (NCHW), and the output is written feature-major
//! (`[action][stride]`) like the MLP's, so the same learner drives both.

use super::{NnError, Real};
use crate::rng::Rng;
use ndarray::linalg::general_mat_mul;
use ndarray::{ArrayView2, ArrayViewMut2};

/// One convolution: output channels, square kernel, stride (no padding).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ConvSpec {
    /// Output channels.
    pub out: usize,
    /// Kernel side.
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
}

#[derive(Debug, Clone, PartialEq)]
struct Conv {
    cin: usize,
    cout: usize,
    k: usize,
    s: usize,
    hin: usize,
    win: usize,
    hout: usize,
    wout: usize,
    w: usize,
    b: usize,
}

#[derive(Debug, Clone, PartialEq)]
struct Dense {
    nin: usize,
    nout: usize,
    w: usize,
    b: usize,
}

/// A CNN: conv layers (ReLU), flatten, dense layers (ReLU but the last).
#[derive(Debug, Clone, PartialEq)]
pub struct Cnn {
    input: (usize, usize, usize),
    convs: Vec<Conv>,
    dense: Vec<Dense>,
    n_params: usize,
}

/// Workspace of a batched pass (reused between calls).
#[derive(Debug, Clone, Default)]
pub struct CnnWork<T> {
    batch: usize,
    /// Per layer (conv then dense) outputs after ReLU, sample-major.
    outs: Vec<Vec<T>>,
    /// im2col columns per conv layer, `[sample][K][HW]`.
    cols: Vec<Vec<T>>,
    delta: Vec<T>,
    delta_prev: Vec<T>,
    dcols: Vec<T>,
    out_fm: Vec<T>,
}

fn gemm<T: Real>(a: ArrayView2<T>, b: ArrayView2<T>, beta: T, c: &mut ArrayViewMut2<T>) {
    general_mat_mul(T::one(), &a, &b, beta, c);
}

fn view<T>(s: &[T], r: usize, c: usize) -> ArrayView2<'_, T> {
    match ArrayView2::from_shape((r, c), s) {
        Ok(v) => v,
        Err(e) => unreachable!("layer shapes are checked at construction: {e}"),
    }
}

fn view_mut<T>(s: &mut [T], r: usize, c: usize) -> ArrayViewMut2<'_, T> {
    match ArrayViewMut2::from_shape((r, c), s) {
        Ok(v) => v,
        Err(e) => unreachable!("layer shapes are checked at construction: {e}"),
    }
}

impl Cnn {
    /// A CNN on `(c, h, w)` inputs with the given convolutions, hidden dense sizes and outputs.
    pub fn new(
        input: (usize, usize, usize),
        convs: &[ConvSpec],
        hidden: &[usize],
        outputs: usize,
    ) -> Result<Self, NnError> {
        let bad = || NnError::BadSizes(vec![input.0, input.1, input.2, outputs]);
        let (mut c, mut h, mut w) = input;
        if c == 0 || h == 0 || w == 0 || outputs == 0 {
            return Err(bad());
        }
        let mut n = 0;
        let mut layers = Vec::new();
        for cs in convs {
            if cs.kernel == 0 || cs.stride == 0 || cs.out == 0 || cs.kernel > h || cs.kernel > w {
                return Err(bad());
            }
            let (ho, wo) = (
                (h - cs.kernel) / cs.stride + 1,
                (w - cs.kernel) / cs.stride + 1,
            );
            let wsz = cs.out * c * cs.kernel * cs.kernel;
            layers.push(Conv {
                cin: c,
                cout: cs.out,
                k: cs.kernel,
                s: cs.stride,
                hin: h,
                win: w,
                hout: ho,
                wout: wo,
                w: n,
                b: n + wsz,
            });
            n += wsz + cs.out;
            (c, h, w) = (cs.out, ho, wo);
        }
        let mut nin = c * h * w;
        let mut dense = Vec::new();
        for &nout in hidden.iter().chain(std::iter::once(&outputs)) {
            if nout == 0 {
                return Err(bad());
            }
            dense.push(Dense {
                nin,
                nout,
                w: n,
                b: n + nin * nout,
            });
            n += nin * nout + nout;
            nin = nout;
        }
        Ok(Cnn {
            input,
            convs: layers,
            dense,
            n_params: n,
        })
    }

    /// The Nature DQN network: conv 8×8/4 → 32, 4×4/2 → 64, 3×3/1 → 64, FC 512, out.
    pub fn nature(input: (usize, usize, usize), outputs: usize) -> Result<Self, NnError> {
        let c = |out, kernel, stride| ConvSpec {
            out,
            kernel,
            stride,
        };
        Cnn::new(
            input,
            &[c(32, 8, 4), c(64, 4, 2), c(64, 3, 1)],
            &[512],
            outputs,
        )
    }

    /// The small network of `table-6.4-small`: conv 8×8/4 → 8, 4×4/2 → 16, FC 64, out.
    pub fn small(input: (usize, usize, usize), outputs: usize) -> Result<Self, NnError> {
        let c = |out, kernel, stride| ConvSpec {
            out,
            kernel,
            stride,
        };
        Cnn::new(input, &[c(8, 8, 4), c(16, 4, 2)], &[64], outputs)
    }

    /// Total parameters.
    pub fn n_params(&self) -> usize {
        self.n_params
    }
    /// Input size per sample (c·h·w).
    pub fn input_dim(&self) -> usize {
        self.input.0 * self.input.1 * self.input.2
    }
    /// Outputs per sample.
    pub fn output_dim(&self) -> usize {
        self.dense.last().map_or(0, |d| d.nout)
    }

    /// PyTorch-default parameters: U(±1/√fan_in) for weights and biases.
    pub fn init<T: Real>(&self, rng: &mut Rng) -> Vec<T> {
        let mut p = vec![T::zero(); self.n_params];
        let mut fill = |range: std::ops::Range<usize>, fan_in: usize| {
            let bound = 1.0 / (fan_in as f64).sqrt();
            for x in &mut p[range] {
                *x = T::from(rng.uniform_range(-bound, bound)).unwrap_or_else(T::zero);
            }
        };
        for c in &self.convs {
            fill(c.w..c.b + c.cout, c.cin * c.k * c.k);
        }
        for d in &self.dense {
            fill(d.w..d.b + d.nout, d.nin);
        }
        p
    }

    /// Batched forward on `x` (`[batch][c][h][w]`, `batch ≤ stride`); returns the output
    /// feature-major `[out][stride]` (padding lanes zero).
    pub fn forward<'a, T: Real>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut CnnWork<T>,
    ) -> &'a [T] {
        ws.batch = batch;
        let nl = self.convs.len() + self.dense.len();
        ws.outs.resize_with(nl, Vec::new);
        ws.cols.resize_with(self.convs.len(), Vec::new);
        for (l, c) in self.convs.iter().enumerate() {
            let (kk, hw) = (c.cin * c.k * c.k, c.hout * c.wout);
            let (before, rest) = ws.outs.split_at_mut(l);
            let input: &[T] = if l == 0 { x } else { &before[l - 1] };
            let out = &mut rest[0];
            out.resize(batch * c.cout * hw, T::zero());
            let cols = &mut ws.cols[l];
            cols.resize(batch * kk * hw, T::zero());
            let wv = view(&params[c.w..c.b], c.cout, kk);
            for n in 0..batch {
                let xin = &input[n * c.cin * c.hin * c.win..(n + 1) * c.cin * c.hin * c.win];
                let col = &mut cols[n * kk * hw..(n + 1) * kk * hw];
                im2col(c, xin, col);
                let o = &mut out[n * c.cout * hw..(n + 1) * c.cout * hw];
                for (oc, row) in o.chunks_exact_mut(hw).enumerate() {
                    row.fill(params[c.b + oc]);
                }
                gemm(
                    wv,
                    view(col, kk, hw),
                    T::one(),
                    &mut view_mut(o, c.cout, hw),
                );
                relu(o);
            }
        }
        let nc = self.convs.len();
        for (j, d) in self.dense.iter().enumerate() {
            let l = nc + j;
            let (before, rest) = ws.outs.split_at_mut(l);
            let input: &[T] = if l == 0 { x } else { &before[l - 1] };
            let out = &mut rest[0];
            out.resize(batch * d.nout, T::zero());
            for row in out.chunks_exact_mut(d.nout) {
                row.copy_from_slice(&params[d.b..d.b + d.nout]);
            }
            // y = x Wᵀ + b: [batch][in] × [in][out].
            let wt = view(&params[d.w..d.b], d.nout, d.nin).reversed_axes();
            gemm(
                view(&input[..batch * d.nin], batch, d.nin),
                wt,
                T::one(),
                &mut view_mut(out, batch, d.nout),
            );
            if j + 1 < self.dense.len() {
                relu(out);
            }
        }
        let na = self.output_dim();
        let last = &ws.outs[nl - 1];
        ws.out_fm.clear();
        ws.out_fm.resize(na * stride, T::zero());
        for n in 0..batch {
            for a in 0..na {
                ws.out_fm[a * stride + n] = last[n * na + a];
            }
        }
        &ws.out_fm
    }

    /// Backward pass: `dy` is dL/d(output) feature-major `[out][stride]`; writes the
    /// gradient into `grad` (overwritten). `x` is the forward pass's input.
    pub fn backward<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        ws: &mut CnnWork<T>,
        dy: &[T],
        stride: usize,
        grad: &mut [T],
    ) {
        let batch = ws.batch;
        let nc = self.convs.len();
        let na = self.output_dim();
        grad.fill(T::zero());
        // delta: sample-major gradient w.r.t. the current layer's output (pre-ReLU).
        ws.delta.clear();
        ws.delta.resize(batch * na, T::zero());
        for n in 0..batch {
            for a in 0..na {
                ws.delta[n * na + a] = dy[a * stride + n];
            }
        }
        for j in (0..self.dense.len()).rev() {
            let d = &self.dense[j];
            let l = nc + j;
            let input: &[T] = if l == 0 { x } else { &ws.outs[l - 1] };
            let input = &input[..batch * d.nin];
            // dW = deltaᵀ x: [out][batch] × [batch][in]; db = Σ_n delta.
            {
                let (gw, gb) = grad[d.w..d.b + d.nout].split_at_mut(d.nout * d.nin);
                gemm(
                    view(&ws.delta, batch, d.nout).reversed_axes(),
                    view(input, batch, d.nin),
                    T::zero(),
                    &mut view_mut(gw, d.nout, d.nin),
                );
                for row in ws.delta.chunks_exact(d.nout) {
                    for (g, v) in gb.iter_mut().zip(row) {
                        *g = *g + *v;
                    }
                }
            }
            if l == 0 {
                return;
            }
            // dx = delta W: [batch][out] × [out][in], then ReLU' of the input.
            ws.delta_prev.clear();
            ws.delta_prev.resize(batch * d.nin, T::zero());
            gemm(
                view(&ws.delta, batch, d.nout),
                view(&params[d.w..d.b], d.nout, d.nin),
                T::zero(),
                &mut view_mut(&mut ws.delta_prev, batch, d.nin),
            );
            relu_grad(&mut ws.delta_prev, input);
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
        for l in (0..nc).rev() {
            let c = &self.convs[l];
            let (kk, hw) = (c.cin * c.k * c.k, c.hout * c.wout);
            let insz = c.cin * c.hin * c.win;
            {
                let (gw, gb) = grad[c.w..c.b + c.cout].split_at_mut(c.cout * kk);
                for n in 0..batch {
                    let dl = &ws.delta[n * c.cout * hw..(n + 1) * c.cout * hw];
                    let col = &ws.cols[l][n * kk * hw..(n + 1) * kk * hw];
                    // dW += dOut colsᵀ: [cout][hw] × [hw][kk].
                    gemm(
                        view(dl, c.cout, hw),
                        view(col, kk, hw).reversed_axes(),
                        T::one(),
                        &mut view_mut(gw, c.cout, kk),
                    );
                    for (oc, row) in dl.chunks_exact(hw).enumerate() {
                        gb[oc] = gb[oc] + row.iter().copied().fold(T::zero(), |a, b| a + b);
                    }
                }
            }
            if l == 0 {
                return;
            }
            let input = &ws.outs[l - 1];
            ws.delta_prev.clear();
            ws.delta_prev.resize(batch * insz, T::zero());
            ws.dcols.resize(kk * hw, T::zero());
            let wv = view(&params[c.w..c.b], c.cout, kk);
            for n in 0..batch {
                let dl = &ws.delta[n * c.cout * hw..(n + 1) * c.cout * hw];
                // dcols = Wᵀ dOut: [kk][cout] × [cout][hw]; then col2im.
                gemm(
                    wv.reversed_axes(),
                    view(dl, c.cout, hw),
                    T::zero(),
                    &mut view_mut(&mut ws.dcols, kk, hw),
                );
                col2im(c, &ws.dcols, &mut ws.delta_prev[n * insz..(n + 1) * insz]);
            }
            relu_grad(&mut ws.delta_prev, &input[..batch * insz]);
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
    }
}

fn relu<T: Real>(v: &mut [T]) {
    for x in v {
        *x = x.max(T::zero());
    }
}

fn relu_grad<T: Real>(d: &mut [T], activation: &[T]) {
    for (g, a) in d.iter_mut().zip(activation) {
        if *a <= T::zero() {
            *g = T::zero();
        }
    }
}

/// `x` (`[cin][hin][win]`) to columns `[cin·k·k][hout·wout]`.
fn im2col<T: Real>(c: &Conv, x: &[T], col: &mut [T]) {
    let hw = c.hout * c.wout;
    for ci in 0..c.cin {
        for ky in 0..c.k {
            for kx in 0..c.k {
                let row = ((ci * c.k + ky) * c.k + kx) * hw;
                for oy in 0..c.hout {
                    let src = (ci * c.hin + oy * c.s + ky) * c.win + kx;
                    let dst = row + oy * c.wout;
                    for ox in 0..c.wout {
                        col[dst + ox] = x[src + ox * c.s];
                    }
                }
            }
        }
    }
}

/// Adds columns back onto the input gradient (the adjoint of [`im2col`]).
fn col2im<T: Real>(c: &Conv, col: &[T], dx: &mut [T]) {
    let hw = c.hout * c.wout;
    for ci in 0..c.cin {
        for ky in 0..c.k {
            for kx in 0..c.k {
                let row = ((ci * c.k + ky) * c.k + kx) * hw;
                for oy in 0..c.hout {
                    let dst = (ci * c.hin + oy * c.s + ky) * c.win + kx;
                    let src = row + oy * c.wout;
                    for ox in 0..c.wout {
                        dx[dst + ox * c.s] = dx[dst + ox * c.s] + col[src + ox];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nature_shapes() {
        let n = Cnn::nature((4, 84, 84), 4).unwrap();
        let c = &n.convs;
        assert_eq!((c[0].hout, c[1].hout, c[2].hout), (20, 9, 7));
        assert_eq!(n.dense[0].nin, 3136);
        assert!(
            Cnn::new(
                (1, 4, 4),
                &[ConvSpec {
                    out: 1,
                    kernel: 5,
                    stride: 1
                }],
                &[],
                2
            )
            .is_err()
        );
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let c = |out, kernel, stride| ConvSpec {
            out,
            kernel,
            stride,
        };
        let net = Cnn::new((2, 9, 9), &[c(3, 3, 2), c(4, 2, 1)], &[5], 3).unwrap();
        let mut rng = Rng::new(3);
        let p: Vec<f64> = net.init(&mut rng);
        let batch = 3;
        let stride = 8;
        let x: Vec<f64> = (0..batch * net.input_dim())
            .map(|_| rng.uniform_range(0.0, 1.0))
            .collect();
        let a = [0usize, 2, 1];
        let y = [0.3, -0.2, 0.5];
        let loss = |p: &[f64]| {
            let mut ws = CnnWork::default();
            let q = net.forward(p, &x, batch, stride, &mut ws);
            (0..batch)
                .map(|n| (q[a[n] * stride + n] - y[n]).powi(2))
                .sum::<f64>()
                / batch as f64
        };
        let mut ws = CnnWork::default();
        let q = net.forward(&p, &x, batch, stride, &mut ws).to_vec();
        let mut dy = vec![0.0; 3 * stride];
        for n in 0..batch {
            dy[a[n] * stride + n] = 2.0 * (q[a[n] * stride + n] - y[n]) / batch as f64;
        }
        let mut g = vec![0.0; net.n_params()];
        net.backward(&p, &x, &mut ws, &dy, stride, &mut g);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for k in 0..net.n_params() {
            let mut pp = p.clone();
            pp[k] += h;
            let lp = loss(&pp);
            pp[k] -= 2.0 * h;
            let lm = loss(&pp);
            let fd = (lp - lm) / (2.0 * h);
            worst = worst.max((fd - g[k]).abs() / (1e-7 + fd.abs().max(g[k].abs())));
        }
        assert!(worst < 1e-4, "worst relative gradient error {worst}");
    }
}
