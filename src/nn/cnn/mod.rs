//! Convolutional Q-networks: strided Conv2d + ReLU layers, flatten (C-major), dense layers.
//!
//! Convolution is a shifted-window gemm (implicit im2col). Each layer keeps its input in
//! space-to-depth form: a `k×k/s` convolution on `(c, h, w)` is the same as a `kb×kb/1`
//! convolution (`kb = ⌈k/s⌉`, kernel zero-padded to `kb·s`) on `(c·s², hb, wb)`. A stride-1
//! convolution on a row-major image, computed at every column of the full width `wb`, needs
//! for kernel offset `(by, bx)` exactly the image shifted by `by·wb + bx`: a strided matrix
//! view, no copy. So a layer is `kb²` gemms `[cout][c·s²] × [c·s²][positions]` per sample
//! straight on its input (the `kb - 1` extra columns per row, and a few positions that
//! round the count up to whole 16-lane vectors, are computed and dropped), and bias + ReLU
//! are applied while the output is scattered into the next layer's space-to-depth input (or
//! the flatten). The backward pass runs the same views transposed.
//!
//! With f32 on an AVX-512F CPU the three products of a layer (forward, weight gradient,
//! input gradient) run in the `shifted` kernels instead: each sums over all `kb² · c·s²` taps
//! (kernel offset × channel) at once in registers, with no packing and one write of the
//! output, where gemm is called once per offset and sample and packs the weights each time.
//! Measured with `maces bench --only cnn-nature --no-peer`, fifteen alternating runs of the
//! binaries before and after (issue 14; medians): Nature update 324.4 → 251.3 ms (−23 %),
//! then 243.7 ms with the activation runs as element pairs (below); small net (`--only
//! cnn-small`, ten runs) 81.8 → 61.7 → 59.4 ms. Profile after the kernels (`perf`, Nature):
//! kernels 50 %, the dense layers' gemm 12 %, the activations' scatter into the next layer's
//! input 8 %. That scatter (bias and ReLU on the way) now runs in spans of up to 16 values:
//! a masked load, or for a stride-2 next layer two loads and one permute, then one masked
//! store per span (`perf` of the same bench: 7.0 % → 2.6 % of the update; same values, tested
//! bit for bit against the element pairs). f64 (the conformance and finite-difference tests)
//! and CPUs without AVX-512F keep the gemm path and the pairs; both paths are tested against
//! PyTorch's fixture and against each other.
//!
//! Why not the textbook im2col: copying every window (`k²/s²` times the input: 4× for the
//! Nature net's first two layers, 9× for the third) into a column matrix that gemm then
//! packs again cost a quarter of the update. Measured with `maces bench --only cnn-nature`
//! (batch 128, one thread, same machine): 265 ms per update with per-sample im2col +
//! `matrixmultiply`, about 150 ms with this scheme (see README for the figure against
//! PyTorch). Rounding the positions up to a multiple of 16 lets gemm skip packing the input
//! view when there are at most 48 output channels (small net: 42 → 36 ms). A
//! position-major output (`[position][channel]`) was tried: no gain on the Nature net,
//! 1.3× slower on the small one, so it was dropped. Double DQN's two next-state passes
//! (target and online) run as one paired pass that makes the input's space-to-depth copy
//! once per sample (small net 32 → 28 ms; bit-identical to two passes).
//!
//! Invariant: parameters are one flat vector in PyTorch order (per conv layer
//! `W[out][in][kh][kw]` then `b`, then per dense layer `W[out][in]` then `b`); the input is
//! sample-major NCHW; the output is feature-major (`[action][stride]`) like the MLP's, so the
//! same learner drives both.
//!
//! bf16 ([`Cnn::with_precision`], see `nn::bf16`): a pass rounds its parameters once (the
//! backward pass reuses the forward's), each sample's first-layer input and every scattered
//! activation, and each layer's output gradient; on an AVX512-BF16 CPU the three products
//! of a layer with an even channel count take their operands as bf16 pairs
//! ([`pair_channels`], [`pair_positions`]) into the `shifted` pair kernels.
//!
//! `Cnn::backward` (about 160 lines) is one numeric kernel kept whole: the layers' backward
//! passes share their scratch and the order of the sums, which the golden tests hold.

mod layout;

use super::bf16::{self, Precision};
use super::matmul::{Mat, MatMut, matmul};
use super::shifted::{
    Avx512, Avx512Bf16, accumulate_taps, accumulate_taps_bf16, correlate, correlate_bf16,
    packed_index, scatter_bias_relu,
};
use super::{NnError, Real};
use crate::rng::Rng;
use layout::{Pairs, Runs, Spans, deinterleave_rows, on_line, zeroed_on_line};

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

impl ConvSpec {
    /// `out` channels, a `kernel × kernel` window, `stride`.
    pub const fn new(out: usize, kernel: usize, stride: usize) -> Self {
        ConvSpec {
            out,
            kernel,
            stride,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Conv {
    cin: usize,
    cout: usize,
    k: usize,
    s: usize,
    hout: usize,
    wout: usize,
    /// Space-to-depth kernel side ⌈k/s⌉, channels c·s², grid rows and columns.
    kb: usize,
    cb: usize,
    hb: usize,
    wb: usize,
    /// Output positions computed per channel (≥ `hout·wb`; the extra ones are dropped).
    p: usize,
    /// Per-sample length of the space-to-depth input: the grid plus room for every shifted
    /// view of `p` positions.
    s_len: usize,
    w: usize,
    b: usize,
    /// For each PyTorch weight index, its place in the repacked `[kb²][cout][cb]` weights.
    wmap: Vec<u32>,
    /// Where this layer's output lands in the next layer's input, element by element, read
    /// from the forward output `[cout][p]`, from the position-major gradient `[p][cout]` and
    /// from the input-gradient kernel's `[cout][dy_row]` (after its margin).
    fwd_pairs: Pairs,
    back_pairs: Pairs,
    dyc_pairs: Pairs,
    /// The forward output's runs as spans of at most 16, for the AVX-512 scatter.
    fwd_spans: Spans,
    /// The AVX-512 kernels' forms (see `shifted`): each weight's place in the forward
    /// weights (rows `cout`, taps `(offset, channel)`) and in the input-gradient weights
    /// (rows `cb`, taps `(offset, output channel)`), and the taps' input offsets.
    fmap: Vec<u32>,
    bmap: Vec<u32>,
    fwd_taps: Vec<usize>,
    back_taps: Vec<usize>,
    /// The forward and input-gradient kernels on bf16 pairs of channels (`cb`, resp.
    /// `cout`, even; see [`pair_channels`]): each weight's place (in 16-bit halves) in the
    /// packed pair weights, and the pair taps' offsets.
    f2map: Vec<u32>,
    fwd_taps2: Vec<usize>,
    b2map: Vec<u32>,
    back_taps2: Vec<usize>,
}

impl Conv {
    fn geometry(cin: usize, h: usize, w: usize, cs: &ConvSpec, at: usize) -> Conv {
        let (k, s) = (cs.kernel, cs.stride);
        let (hout, wout) = ((h - k) / s + 1, (w - k) / s + 1);
        let kb = k.div_ceil(s);
        let (hb, wb) = (hout + kb - 1, wout + kb - 1);
        let cb = cin * s * s;
        // Positions computed per channel: the full width, rounded up to whole 16-lane vectors
        // where the grid leaves room, so gemm can read the input view unpacked.
        let p = match (hout * wb).next_multiple_of(16) {
            r if r <= hb * wb => r,
            _ => hout * wb,
        };
        Conv {
            cin,
            cout: cs.out,
            k,
            s,
            hout,
            wout,
            kb,
            cb,
            hb,
            wb,
            p,
            s_len: cb * hb * wb + kb - 1 + (p - hout * wb),
            w: at,
            b: at + cs.out * cin * k * k,
            wmap: Vec::new(),
            fwd_pairs: Pairs::default(),
            back_pairs: Pairs::default(),
            dyc_pairs: Pairs::default(),
            fwd_spans: Spans::default(),
            fmap: Vec::new(),
            bmap: Vec::new(),
            fwd_taps: Vec::new(),
            back_taps: Vec::new(),
            f2map: Vec::new(),
            fwd_taps2: Vec::new(),
            b2map: Vec::new(),
            back_taps2: Vec::new(),
        }
    }
    /// Whether the forward product can run on bf16 pairs of input channels.
    fn bf16_fwd(&self) -> bool {
        self.cb.is_multiple_of(2)
    }
    /// Whether the input gradient can run on bf16 pairs of output channels.
    fn bf16_back(&self) -> bool {
        self.cout.is_multiple_of(2)
    }
    /// Length of one sample's input as channel pairs: the same grid and room as `s_len`.
    fn s2_len(&self) -> usize {
        self.s_len - self.cb / 2 * self.plane()
    }
    /// Output channels, rows and (valid) columns.
    fn out_shape(&self) -> (usize, usize, usize) {
        (self.cout, self.hout, self.wout)
    }
    /// Output positions computed per channel (full width).
    fn positions(&self) -> usize {
        self.p
    }
    /// Elements per space-to-depth channel.
    fn plane(&self) -> usize {
        self.hb * self.wb
    }
    /// Shift of kernel offset `o = by·kb + bx` in the space-to-depth grid.
    fn shift(&self, o: usize) -> usize {
        (o / self.kb) * self.wb + o % self.kb
    }
    /// Row length of the input-gradient kernel's output gradient: a margin of the largest
    /// shift before each channel's positions, so that every tap reads backwards in bounds.
    fn dy_row(&self) -> usize {
        self.dy_margin() + self.plane()
    }
    fn dy_margin(&self) -> usize {
        self.shift(self.kb * self.kb - 1)
    }
    fn fill_wmap(&mut self) {
        let (k, s, kb, nk) = (self.k, self.s, self.kb, self.kb * self.kb);
        let (cout, cb) = (self.cout, self.cb);
        self.wmap = Vec::with_capacity(cout * self.cin * k * k);
        self.fmap = Vec::with_capacity(self.wmap.capacity());
        self.bmap = Vec::with_capacity(self.wmap.capacity());
        for co in 0..cout {
            for ci in 0..self.cin {
                for ky in 0..k {
                    for kx in 0..k {
                        let o = (ky / s) * kb + kx / s;
                        let ch = (ci * s + ky % s) * s + kx % s;
                        self.wmap.push(((o * cout + co) * cb + ch) as u32);
                        let f = packed_index(co, o * cb + ch, cout, nk * cb);
                        self.fmap.push(f as u32);
                        let b = packed_index(ch, o * cout + co, cb, nk * cout);
                        self.bmap.push(b as u32);
                        if cb.is_multiple_of(2) {
                            let t2 = (o * cb + ch) / 2;
                            let f2 = packed_index(co, t2, cout, nk * cb / 2);
                            self.f2map.push((2 * f2 + ch % 2) as u32);
                        }
                        if cout.is_multiple_of(2) {
                            let t2 = (o * cout + co) / 2;
                            let b2 = packed_index(ch, t2, cb, nk * cout / 2);
                            self.b2map.push((2 * b2 + co % 2) as u32);
                        }
                    }
                }
            }
        }
        let (plane, margin, row) = (self.plane(), self.dy_margin(), self.dy_row());
        self.fwd_taps = (0..nk)
            .flat_map(|o| (0..cb).map(move |ch| (o, ch)))
            .map(|(o, ch)| self.shift(o) + ch * plane)
            .collect();
        if self.bf16_fwd() {
            self.fwd_taps2 = (0..nk)
                .flat_map(|o| (0..cb / 2).map(move |cp| (o, cp)))
                .map(|(o, cp)| self.shift(o) + cp * plane)
                .collect();
        }
        if self.bf16_back() {
            self.back_taps2 = (0..nk)
                .flat_map(|o| (0..cout / 2).map(move |cp| (o, cp)))
                .map(|(o, cp)| cp * row + margin - self.shift(o))
                .collect();
        }
        self.back_taps = (0..nk)
            .flat_map(|o| (0..cout).map(move |co| (o, co)))
            .map(|(o, co)| co * row + margin - self.shift(o))
            .collect();
    }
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
    /// Where the input lands in the first conv's space-to-depth input, element by element.
    input_pairs: Pairs,
    convs: Vec<Conv>,
    dense: Vec<Dense>,
    n_params: usize,
    /// The products' precision (see [`super::bf16`]).
    precision: Precision,
}

/// Workspace of a batched pass (reused between calls).
#[derive(Debug, Clone, Default)]
pub struct CnnWork<T> {
    batch: usize,
    /// Whether the last forward kept every sample's conv inputs (needed by backward).
    kept: bool,
    /// Per conv layer its input in space-to-depth form, `[sample][s_len]`. Places no
    /// activation maps to are never written, so they stay zero.
    s2d: Vec<Vec<T>>,
    /// Per conv layer its repacked weights `[kb²][cout][cb]` (the gemm path).
    wk: Vec<Vec<T>>,
    /// The CPU proof when the AVX-512 kernels run this pass (f32 on an AVX-512F CPU).
    cpu: Option<Avx512>,
    /// Keep to the gemm path (tests compare the two).
    gemm_only: bool,
    /// Per conv layer its weights packed for the forward and the input-gradient kernels.
    fk: Vec<Vec<T>>,
    bk: Vec<Vec<T>>,
    /// One sample's output gradient `[cout][dy_row]` for the input-gradient kernel.
    dyc: Vec<T>,
    /// The flattened output of the last conv (the first dense layer's input).
    flat: Vec<T>,
    /// Per dense layer its output (after ReLU but the last), sample-major.
    outs: Vec<Vec<T>>,
    /// One sample's full-width conv output or its gradient, `[cout][hout·wb]`.
    y: Vec<T>,
    /// In bf16, the pass's parameters rounded (the backward pass reads the forward's).
    rounded: Vec<T>,
    /// The CPU proof when the bf16 pair kernels run this pass (bf16, f32, AVX512-BF16).
    bf16_cpu: Option<Avx512Bf16>,
    /// Per conv layer its forward and input-gradient weights as packed bf16 pairs (see
    /// [`pair_channels`]).
    fk2: Vec<Vec<u32>>,
    bk2: Vec<Vec<u32>>,
    /// One sample's conv input, or output gradient, as bf16 channel pairs.
    x2: Vec<u32>,
    /// The weight gradient's inputs in bf16: one sample's conv input, and its output
    /// gradient as pairs of positions.
    xh: Vec<u16>,
    g2: Vec<u32>,
    dwk: Vec<T>,
    delta: Vec<T>,
    delta_prev: Vec<T>,
    out_fm: Vec<T>,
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
        let mut layers: Vec<Conv> = Vec::new();
        for cs in convs {
            if cs.kernel == 0 || cs.stride == 0 || cs.out == 0 || cs.kernel > h || cs.kernel > w {
                return Err(bad());
            }
            let conv = Conv::geometry(c, h, w, cs, n);
            // Every index the layer's maps store as u32: its input, weights, output map and
            // the input-gradient kernel's output gradient.
            let biggest = [
                conv.s_len,
                conv.kb * conv.kb * conv.cout * conv.cb,
                conv.cout * conv.p,
                conv.cout * conv.dy_row(),
            ];
            if biggest.iter().any(|&n| n > u32::MAX as usize) {
                return Err(bad());
            }
            n = conv.b + conv.cout;
            (c, h, w) = (conv.cout, conv.hout, conv.wout);
            layers.push(conv);
        }
        for l in 0..layers.len() {
            layers[l].fill_wmap();
            let runs = Runs::new(layers.get(l + 1), layers[l].out_shape());
            let c = &mut layers[l];
            c.fwd_pairs = runs.pairs((c.p, c.wb, 1), c.cout);
            c.fwd_spans = runs.spans((c.p, c.wb, 1));
            c.back_pairs = runs.pairs((1, c.wb * c.cout, c.cout), c.cout);
            c.dyc_pairs = runs.pairs((c.dy_row(), c.wb, 1), c.cout);
        }
        let (chans, rows, cols) = input;
        let input_pairs = layers
            .first()
            .map(|c0| Runs::new(Some(c0), input).pairs((rows * cols, cols, 1), chans));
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
            input_pairs: input_pairs.unwrap_or_default(),
            convs: layers,
            dense,
            n_params: n,
            precision: Precision::F32,
        })
    }

    /// The same network with its products in `precision`.
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }
    /// The products' precision.
    pub fn precision(&self) -> Precision {
        self.precision
    }
    fn bf16(&self) -> bool {
        self.precision == Precision::Bf16
    }
    /// In bf16, `params` rounded into `store` (returned); else `params` itself.
    fn operands<'p, T: Real>(&self, params: &'p [T], store: &'p mut Vec<T>) -> &'p [T] {
        if !self.bf16() {
            return params;
        }
        store.clear();
        store.extend_from_slice(params);
        bf16::round_slice(store);
        store
    }

    /// The Nature DQN network: conv 8×8/4 → 32, 4×4/2 → 64, 3×3/1 → 64, FC 512, out.
    pub fn nature(input: (usize, usize, usize), outputs: usize) -> Result<Self, NnError> {
        let c = ConvSpec::new;
        Cnn::new(
            input,
            &[c(32, 8, 4), c(64, 4, 2), c(64, 3, 1)],
            &[512],
            outputs,
        )
    }

    /// The small network of `table-6.4-small`: conv 8×8/4 → 8, 4×4/2 → 16, FC 64, out.
    pub fn small(input: (usize, usize, usize), outputs: usize) -> Result<Self, NnError> {
        let c = ConvSpec::new;
        Cnn::new(input, &[c(8, 8, 4), c(16, 4, 2)], &[64], outputs)
    }

    /// Total parameters.
    pub fn n_params(&self) -> usize {
        self.n_params
    }
    /// Multiply-adds of one sample's forward pass per layer (convolutions, then dense).
    pub fn layer_macs(&self) -> Vec<u64> {
        let convs = self
            .convs
            .iter()
            .map(|c| (c.cout * c.hout * c.wout * c.cin * c.k * c.k) as u64);
        let dense = self.dense.iter().map(|d| (d.nin * d.nout) as u64);
        convs.chain(dense).collect()
    }
    /// Per conv layer (in channels, out channels, kernel side, weight offset).
    pub(crate) fn conv_weights(&self) -> impl Iterator<Item = (usize, usize, usize, usize)> + '_ {
        self.convs.iter().map(|c| (c.cin, c.cout, c.k, c.w))
    }
    /// Per dense layer (inputs, outputs, weight offset).
    pub(crate) fn dense_weights(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        self.dense.iter().map(|d| (d.nin, d.nout, d.w))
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

    /// Length of one sample's input to the layer after conv `l`.
    fn next_len(&self, l: usize) -> usize {
        self.convs
            .get(l + 1)
            .map_or_else(|| self.dense[0].nin, |n| n.s_len)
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
        self.forward_inner(params, x, batch, stride, ws, true)
    }

    /// [`Cnn::forward`] that keeps only one sample's conv inputs (no backward may follow):
    /// the workspace stays in cache.
    pub fn forward_no_grad<'a, T: Real>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut CnnWork<T>,
    ) -> &'a [T] {
        self.forward_inner(params, x, batch, stride, ws, false)
    }

    fn forward_inner<'a, T: Real>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &'a mut CnnWork<T>,
        keep: bool,
    ) -> &'a [T] {
        let mut store = std::mem::take(&mut ws.rounded);
        let params = self.operands(params, &mut store);
        self.prepare(params, batch, ws, keep);
        if let Some(c0) = self.convs.first() {
            // Sample by sample through all conv layers, so that each layer reads the input
            // the previous one has just written while it is still in cache.
            let mut x0 = std::mem::take(&mut ws.s2d[0]);
            for n in 0..batch {
                self.first_input(c0, x, n, &mut x0);
                self.conv_sample(params, n, &x0, ws);
            }
            ws.s2d[0] = x0;
        }
        self.dense_forward(params, x, batch, stride, ws);
        ws.rounded = store;
        &ws.out_fm
    }

    /// [`Cnn::forward_no_grad`] with two parameter vectors on the same input: the input's
    /// space-to-depth copy is made once per sample and read by both (the target and online
    /// next-state passes of Double DQN). Outputs as the two separate calls, bit for bit.
    pub(crate) fn forward_no_grad_pair<'a, 'b, T: Real>(
        &self,
        (params_a, params_b): (&[T], &[T]),
        x: &[T],
        batch: usize,
        stride: usize,
        (ws_a, ws_b): (&'a mut CnnWork<T>, &'b mut CnnWork<T>),
    ) -> (&'a [T], &'b [T]) {
        let (mut store_a, mut store_b) = (
            std::mem::take(&mut ws_a.rounded),
            std::mem::take(&mut ws_b.rounded),
        );
        let params_a = self.operands(params_a, &mut store_a);
        let params_b = self.operands(params_b, &mut store_b);
        self.prepare(params_a, batch, ws_a, false);
        self.prepare(params_b, batch, ws_b, false);
        if let Some(c0) = self.convs.first() {
            let mut x0 = std::mem::take(&mut ws_a.s2d[0]);
            for n in 0..batch {
                self.first_input(c0, x, n, &mut x0);
                self.conv_sample(params_a, n, &x0, ws_a);
                self.conv_sample(params_b, n, &x0, ws_b);
            }
            ws_a.s2d[0] = x0;
        }
        self.dense_forward(params_a, x, batch, stride, ws_a);
        self.dense_forward(params_b, x, batch, stride, ws_b);
        (ws_a.rounded, ws_b.rounded) = (store_a, store_b);
        (&ws_a.out_fm, &ws_b.out_fm)
    }

    /// Sizes the workspace for a pass and repacks the conv weights.
    fn prepare<T: Real>(&self, params: &[T], batch: usize, ws: &mut CnnWork<T>, keep: bool) {
        ws.batch = batch;
        ws.kept = keep;
        let slots = if keep { batch } else { 1 };
        let nc = self.convs.len();
        ws.s2d.resize_with(nc, Vec::new);
        ws.wk.resize_with(nc, Vec::new);
        ws.fk.resize_with(nc, Vec::new);
        ws.bk.resize_with(nc, Vec::new);
        ws.outs.resize_with(self.dense.len(), Vec::new);
        ws.cpu = match T::f32s(&[]) {
            Some(_) if !ws.gemm_only => Avx512::detect(),
            _ => None,
        };
        ws.bf16_cpu = match ws.cpu {
            Some(_) if self.bf16() => Avx512Bf16::detect(),
            _ => None,
        };
        ws.fk2.resize_with(nc, Vec::new);
        ws.bk2.resize_with(nc, Vec::new);
        // The rounded weights' upper halves are their bf16 bits.
        let repack2 = |to: &mut Vec<u32>, map: &[u32], w: &[f32], c: &Conv| {
            let at = zeroed_on_line(to, c.kb * c.kb * c.cout * c.cb / 2);
            for (v, &m) in w.iter().zip(map) {
                to[at + m as usize / 2] |= (v.to_bits() >> 16) << (16 * (m % 2));
            }
        };
        // The weights start on a cache line (read through [`on_line`]): the channel-wide
        // tiles load 64 weights per tap, which straddle lines when they do not.
        let repack = |to: &mut Vec<T>, map: &[u32], c: &Conv| {
            let at = zeroed_on_line(to, c.kb * c.kb * c.cout * c.cb);
            for (v, &m) in params[c.w..c.b].iter().zip(map) {
                to[at + m as usize] = *v;
            }
        };
        for (l, c) in self.convs.iter().enumerate() {
            // Each product's weights in the one form its kernel reads: bf16 pairs where the
            // pair kernels run it, else f32.
            let paired = (ws.bf16_cpu, T::f32s(&params[c.w..c.b]));
            let (fwd2, back2) = match paired {
                (Some(_), Some(_)) => (c.bf16_fwd(), c.bf16_back()),
                _ => (false, false),
            };
            if let (Some(_), Some(w)) = paired {
                if fwd2 {
                    repack2(&mut ws.fk2[l], &c.f2map, w, c);
                }
                if keep && l > 0 && back2 {
                    repack2(&mut ws.bk2[l], &c.b2map, w, c);
                }
            }
            if ws.cpu.is_some() {
                if !fwd2 {
                    repack(&mut ws.fk[l], &c.fmap, c);
                }
                if keep && l > 0 && !back2 {
                    repack(&mut ws.bk[l], &c.bmap, c);
                }
            } else {
                repack(&mut ws.wk[l], &c.wmap, c);
            }
            // The first layer's input is rebuilt from `x` by the backward pass.
            let slots = if l > 0 { slots } else { 1 };
            ws.s2d[l].resize(slots * c.s_len, T::zero());
        }
        if nc > 0 {
            ws.flat.resize(batch * self.dense[0].nin, T::zero());
        }
    }

    /// Sample `n` of `x` in the first conv's space-to-depth form, into `x0`.
    fn first_input<T: Real>(&self, c0: &Conv, x: &[T], n: usize, x0: &mut [T]) {
        let (ci, h, w) = self.input;
        let d = self.input_dim();
        let xs = &x[n * d..(n + 1) * d];
        if c0.s == 4 && h == c0.hb * 4 && w == c0.wb * 4 {
            // Both shipped nets (8×8/4 on 84 × 84): one pass per input row.
            deinterleave_rows::<T, 4>(xs, x0, (ci, h), c0.wb, c0.plane());
        } else {
            self.input_pairs.scatter(xs, x0, |_, v| v);
        }
        if self.bf16() {
            bf16::round_slice(x0);
        }
    }

    /// Sample `n` through every conv layer; the first reads `x0`, each writes the next
    /// layer's input (kept per sample when the pass keeps, else in one slot) or the flatten.
    fn conv_sample<T: Real>(&self, params: &[T], n: usize, x0: &[T], ws: &mut CnnWork<T>) {
        for (l, c) in self.convs.iter().enumerate() {
            let next_len = self.next_len(l);
            let slot = if ws.kept { n } else { 0 };
            let (cur, rest) = ws.s2d.split_at_mut(l + 1);
            let xin: &[T] = if l == 0 {
                x0
            } else {
                &cur[l][slot * c.s_len..(slot + 1) * c.s_len]
            };
            let dst = match rest.first_mut() {
                Some(s) => &mut s[slot * next_len..(slot + 1) * next_len],
                None => &mut ws.flat[n * next_len..(n + 1) * next_len],
            };
            let p = c.positions();
            ws.y.resize(c.cout * p, T::zero());
            let pairs = ws.bf16_cpu.filter(|_| c.bf16_fwd());
            let paired = (pairs, T::f32s(xin), T::f32s_mut(&mut ws.y));
            let kernel = (ws.cpu, T::f32s(on_line(&ws.fk[l])), T::f32s(xin));
            if let (Some(cpu2), Some(x), Some(y)) = paired {
                pair_channels(x, (c.cb / 2, c.plane()), c.s2_len(), &mut ws.x2);
                let w = on_line(&ws.fk2[l]);
                correlate_bf16(cpu2, w, &ws.x2, &c.fwd_taps2, y, (c.cout, p, p));
            } else if let ((Some(cpu), Some(w), Some(x)), Some(y)) =
                (kernel, T::f32s_mut(&mut ws.y))
            {
                correlate(cpu, w, x, &c.fwd_taps, y, (c.cout, p, p));
            } else {
                for o in 0..c.kb * c.kb {
                    matmul(
                        MatMut::rows(&mut ws.y, c.cout, p),
                        o > 0,
                        Mat::new(on_line(&ws.wk[l]), o * c.cout * c.cb, c.cout, c.cb, c.cb, 1),
                        Mat::new(xin, c.shift(o), c.cb, p, c.plane(), 1),
                    );
                }
            }
            let bias = &params[c.b..c.b + c.cout];
            let fast = (ws.cpu, T::f32s(&ws.y), T::f32s(bias));
            if let (Some(cpu), Some(y), Some(b)) = fast
                && let Some(d) = T::f32s_mut(dst)
            {
                scatter_bias_relu(cpu, y, d, (&c.fwd_spans.at, c.fwd_spans.step), b);
            } else {
                c.fwd_pairs
                    .scatter(&ws.y, dst, |ch, v| (v + bias[ch]).max(T::zero()));
            }
            if self.bf16() {
                bf16::round_slice(dst);
            }
        }
    }

    /// The dense layers on the flatten (or on `x` without convs); the output feature-major
    /// into `ws.out_fm`.
    fn dense_forward<T: Real>(
        &self,
        params: &[T],
        x: &[T],
        batch: usize,
        stride: usize,
        ws: &mut CnnWork<T>,
    ) {
        let (nc, nd) = (self.convs.len(), self.dense.len());
        for (j, d) in self.dense.iter().enumerate() {
            let (before, rest) = ws.outs.split_at_mut(j);
            let input: &[T] = match before.last() {
                Some(o) => o,
                None if nc > 0 => &ws.flat,
                None => x,
            };
            let out = &mut rest[0];
            out.resize(batch * d.nout, T::zero());
            // y = x Wᵀ + b: [batch][in] × [in][out].
            matmul(
                MatMut::rows(out, batch, d.nout),
                false,
                Mat::rows(input, batch, d.nin),
                Mat::rows(&params[d.w..d.b], d.nout, d.nin).t(),
            );
            let bias = &params[d.b..d.b + d.nout];
            for row in out.chunks_exact_mut(d.nout) {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v = *v + *b;
                    if j + 1 < nd {
                        *v = v.max(T::zero());
                    }
                }
            }
            // The last layer's sums stay f32 (see `bf16`).
            if self.bf16() && j + 1 < nd {
                bf16::round_slice(out);
            }
        }
        let na = self.output_dim();
        let last = &ws.outs[nd - 1];
        ws.out_fm.clear();
        ws.out_fm.resize(na * stride, T::zero());
        for n in 0..batch {
            for a in 0..na {
                ws.out_fm[a * stride + n] = last[n * na + a];
            }
        }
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
        assert!(
            ws.kept,
            "Cnn::backward needs a forward pass that kept its inputs"
        );
        // In bf16 the products take the forward pass's rounded parameters.
        let store = std::mem::take(&mut ws.rounded);
        let params = if self.bf16() { &store[..] } else { params };
        self.backward_inner(params, x, ws, dy, stride, grad);
        ws.rounded = store;
    }

    fn backward_inner<T: Real>(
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
            if self.bf16() {
                bf16::round_slice(&mut ws.delta);
            }
            let input: &[T] = match j.checked_sub(1) {
                Some(i) => &ws.outs[i],
                None if nc > 0 => &ws.flat,
                None => x,
            };
            let input = &input[..batch * d.nin];
            // dW = deltaᵀ x: [out][batch] × [batch][in]; db = Σ_n delta.
            {
                let (gw, gb) = grad[d.w..d.b + d.nout].split_at_mut(d.nout * d.nin);
                matmul(
                    MatMut::rows(gw, d.nout, d.nin),
                    false,
                    Mat::rows(&ws.delta, batch, d.nout).t(),
                    Mat::rows(input, batch, d.nin),
                );
                for row in ws.delta.chunks_exact(d.nout) {
                    for (g, v) in gb.iter_mut().zip(row) {
                        *g = *g + *v;
                    }
                }
            }
            if j == 0 && nc == 0 {
                return;
            }
            // dx = delta W: [batch][out] × [out][in], then ReLU' of the input.
            ws.delta_prev.clear();
            ws.delta_prev.resize(batch * d.nin, T::zero());
            matmul(
                MatMut::rows(&mut ws.delta_prev, batch, d.nin),
                false,
                Mat::rows(&ws.delta, batch, d.nout),
                Mat::rows(&params[d.w..d.b], d.nout, d.nin),
            );
            relu_grad(&mut ws.delta_prev, input);
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
        // Now delta is dL/d(next layer's input) of the last conv, masked by its ReLU.
        for l in (0..nc).rev() {
            let c = &self.convs[l];
            if self.bf16() {
                bf16::round_slice(&mut ws.delta);
            }
            let (p, next_len, nk) = (c.positions(), self.next_len(l), c.kb * c.kb);
            ws.dwk.clear();
            ws.dwk.resize(nk * c.cout * c.cb, T::zero());
            // dY starts on a cache line: the weight-gradient kernel loads its rows in vectors
            // (4–13 % faster aligned on the Nature layers, in one process, interleaved).
            let dlen = c.cout * p;
            let at = zeroed_on_line(&mut ws.y, dlen);
            if l > 0 {
                ws.delta_prev.clear();
                ws.delta_prev.resize(batch * c.s_len, T::zero());
            }
            let wk = on_line(&ws.wk[l]);
            for n in 0..batch {
                // dY position-major `[p][cout]`: then gemm packs neither X_o nor dY below.
                let dn = &ws.delta[n * next_len..(n + 1) * next_len];
                let dyn_ = &mut ws.y[at..at + dlen];
                dyn_.fill(T::zero());
                c.back_pairs.gather_back(dn, dyn_);
                for row in ws.y[at..at + dlen].chunks_exact(c.cout) {
                    for (g, v) in grad[c.b..c.b + c.cout].iter_mut().zip(row) {
                        *g = *g + *v;
                    }
                }
                let slot = if l == 0 {
                    self.first_input(c, x, n, &mut ws.s2d[0][..c.s_len]);
                    0
                } else {
                    n
                };
                let xin = &ws.s2d[l][slot * c.s_len..(slot + 1) * c.s_len];
                let kernel = (
                    ws.cpu,
                    T::f32s(xin),
                    T::f32s(&ws.y[at..at + dlen]),
                    T::f32s_mut(&mut ws.dwk),
                );
                match (ws.bf16_cpu, kernel) {
                    (Some(cpu2), (_, Some(x), Some(dy), Some(dw))) => {
                        // The same sums on bf16 pairs of positions.
                        upper_halves(x, &mut ws.xh);
                        pair_positions(dy, c.cout, &mut ws.g2);
                        let dims = (p.div_ceil(2), c.cout);
                        accumulate_taps_bf16(cpu2, &ws.xh, &c.fwd_taps, &ws.g2, dw, dims);
                    }
                    (None, (Some(cpu), Some(x), Some(dy), Some(dw))) => {
                        // dW'ᵀ[(o, ch)][co] += Σ_j X[ch][shift(o) + j] · dY[j][co].
                        accumulate_taps(cpu, x, &c.fwd_taps, dy, dw, (p, c.cout));
                    }
                    _ => {
                        for o in 0..nk {
                            // dW'[o]ᵀ += X_o · dY: [cb][p] × [p][cout].
                            matmul(
                                MatMut::new(&mut ws.dwk, o * c.cout * c.cb, c.cb, c.cout, c.cout),
                                true,
                                Mat::new(xin, c.shift(o), c.cb, p, c.plane(), 1),
                                Mat::rows(&ws.y[at..at + dlen], p, c.cout),
                            );
                        }
                    }
                }
                if l > 0 {
                    let dx = &mut ws.delta_prev[n * c.s_len..(n + 1) * c.s_len];
                    let xin = &ws.s2d[l][n * c.s_len..(n + 1) * c.s_len];
                    if ws.cpu.is_some() {
                        // dY channel-major behind a margin, each offset's taps reading back.
                        ws.dyc.clear();
                        ws.dyc.resize(c.cout * c.dy_row(), T::zero());
                        c.dyc_pairs.gather_back(dn, &mut ws.dyc[c.dy_margin()..]);
                    }
                    let pairs = ws.bf16_cpu.filter(|_| c.bf16_back());
                    let kernel = (
                        ws.cpu,
                        T::f32s(on_line(&ws.bk[l])),
                        T::f32s(&ws.dyc),
                        T::f32s_mut(dx),
                    );
                    match (pairs, kernel) {
                        (Some(cpu2), (_, _, Some(dy), Some(dx))) => {
                            // The same sum on pairs of output channels.
                            let row = c.dy_row();
                            pair_channels(dy, (c.cout / 2, row), c.cout / 2 * row, &mut ws.x2);
                            let w = on_line(&ws.bk2[l]);
                            let dims = (c.cb, c.plane(), c.plane());
                            correlate_bf16(cpu2, w, &ws.x2, &c.back_taps2, dx, dims);
                        }
                        (None, (Some(cpu), Some(w), Some(dy), Some(dx))) => {
                            // dX[ch][i] = Σ_o Σ_co W'[o][co][ch] · dY[co][i − shift(o)].
                            let dims = (c.cb, c.plane(), c.plane());
                            correlate(cpu, w, dy, &c.back_taps, dx, dims);
                        }
                        _ => {
                            for o in 0..nk {
                                // dX_o += W'[o]ᵀ · dY: [cb][cout] × [cout][p].
                                matmul(
                                    MatMut::new(dx, c.shift(o), c.cb, p, c.plane()),
                                    true,
                                    Mat::new(wk, o * c.cout * c.cb, c.cout, c.cb, c.cb, 1).t(),
                                    Mat::rows(&ws.y[at..at + dlen], p, c.cout).t(),
                                );
                            }
                        }
                    }
                    // ReLU' of this layer's input, while the sample is in cache.
                    relu_grad(dx, xin);
                }
            }
            // dwk holds each offset's dW'ᵀ, `[kb²][cb][cout]`; wmap indexes `[kb²][cout][cb]`.
            let (co_n, cb_n) = (c.cout, c.cb);
            for (g, &m) in grad[c.w..c.b].iter_mut().zip(&c.wmap) {
                let m = m as usize;
                let (o, co, ch) = (m / (co_n * cb_n), m / cb_n % co_n, m % cb_n);
                *g = ws.dwk[(o * cb_n + ch) * co_n + co];
            }
            if l == 0 {
                return;
            }
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
    }
}

/// `x2[cp·plane + q]` = channels `2cp` and `2cp + 1` of `x` at place `q` as one pair of
/// bf16 values (the even channel in the low half), for `pairs` pairs; `x2` gets `len`
/// elements, the rest (the room past the last plane) zero. `x` must hold bf16 values
/// already (rounded), so taking each one's upper 16 bits is exact.
fn pair_channels(x: &[f32], (pairs, plane): (usize, usize), len: usize, x2: &mut Vec<u32>) {
    x2.clear();
    x2.resize(len, 0);
    for (cp, out) in x2.chunks_exact_mut(plane).take(pairs).enumerate() {
        let even = &x[2 * cp * plane..(2 * cp + 1) * plane];
        let odd = &x[(2 * cp + 1) * plane..(2 * cp + 2) * plane];
        for ((o, e), d) in out.iter_mut().zip(even).zip(odd) {
            *o = (e.to_bits() >> 16) | (d.to_bits() & 0xFFFF_0000);
        }
    }
}

/// The upper 16 bits of each of `x` (bf16 values already, so exact), and one 0 more: the
/// pair kernels read a position past an odd count.
fn upper_halves(x: &[f32], xh: &mut Vec<u16>) {
    xh.clear();
    xh.extend(x.iter().map(|v| (v.to_bits() >> 16) as u16));
    xh.push(0);
}

/// A position-major `[p][cols]` gradient of bf16 values as pairs of positions:
/// `g2[i·cols + c]` holds positions `2i` (low half) and `2i + 1` (0 past the end).
fn pair_positions(g: &[f32], cols: usize, g2: &mut Vec<u32>) {
    let p = g.len() / cols;
    g2.clear();
    g2.resize(p.div_ceil(2) * cols, 0);
    for (j, row) in g.chunks_exact(cols).enumerate() {
        let (out, shift) = (&mut g2[j / 2 * cols..(j / 2 + 1) * cols], 16 * (j % 2));
        for (o, v) in out.iter_mut().zip(row) {
            *o |= (v.to_bits() >> 16) << shift;
        }
    }
}

fn relu_grad<T: Real>(d: &mut [T], activation: &[T]) {
    for (g, a) in d.iter_mut().zip(activation) {
        if *a <= T::zero() {
            *g = T::zero();
        }
    }
}

#[cfg(test)]
mod tests;
