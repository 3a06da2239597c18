//! Register-blocked kernels for the MLP layers too small for gemm (every thesis network:
//! 4-16-8-2 at batch 32). Activations are feature-major `[unit][stride]`.
//!
//! The previous loops kept one running sum per output and walked the inputs, so every add
//! waited on the one before it (latency-bound, ~8 % of a core's peak). These compute a block
//! of outputs × a block of lanes at once, each element in its own register lane, so the
//! chains run side by side. Every element is summed in a fixed order (bias, then input 0,
//! 1, …; the weight gradient with 8 partial sums per dot, folded in `fold_lanes`'s tree),
//! whatever the thread count, with one fused multiply-add per product (`mul_add`: one
//! instruction where the CPU has FMA, the same correctly rounded value everywhere else).
//! FMA made the thesis DQN step 11 % faster (medians of twelve alternating `maces bench
//! --only dqn` pairs, 14.83 → 13.22 µs on a busy machine) and changed the last bits of every
//! result, so the golden lines of Tables 6.1 and 6.2 were re-recorded with it (issue 14).
//!
//! In f32 on x86-64 the same sums run on `std::arch` kernels behind runtime detection: the
//! weight gradient on AVX2/FMA (the portable fold's transposition compiled to one insert per
//! element) and the forward and input-gradient blocks on AVX-512F (16-lane vectors, each input
//! vector loaded once per tile). They compute every element with the same operations in the
//! same order, so results are bit-identical to the portable loops (unit tests below; the
//! golden tests pass unchanged). Thesis DQN step, alternating `maces bench --only dqn` runs:
//! 17.0–18.8 → 11.8–13.7 µs with the weight gradient, then 9.3–13.2 → 6.4–10.6 µs with the
//! blocks (a loaded machine). Portable code for both ran at the speeds above: LLVM neither
//! keeps the folds in registers nor reuses a loaded input vector across rows. CPUs without
//! AVX-512F (a Zen 3 EPYC) run the blocks on AVX2 and FMA in 8-lane tiles instead of the
//! portable loops: thesis DQN step 3.86–4.10 → 3.47–3.64 µs there (three alternating
//! `--only dqn --no-peer` pairs), the same bits.

use super::shifted::Avx512;
use super::{LANES, Real};

/// Outputs per block.
const OB: usize = 4;

/// The `L` values of `v` from `at` as an array (one bounds check).
#[inline(always)]
fn block<T, const L: usize>(v: &[T], at: usize) -> &[T; L] {
    match v[at..at + L].try_into() {
        Ok(a) => a,
        Err(_) => unreachable!("a slice of L elements converts to an array"),
    }
}

/// `out[o][b] = act(bias[o] + Σ_i w[o][i]·x[i][b])` for a layer of `ni` inputs and `no`
/// outputs over `stride` lanes; summed in the order bias, i = 0, 1, ….
pub(super) fn small_forward<T: Real>(
    w: &[T],
    bias: &[T],
    x: &[T],
    out: &mut [T],
    (ni, no, stride): (usize, usize, usize),
    relu: bool,
) {
    let m = Weights { w, row: ni, col: 1 };
    blocked(m, Some(bias), x, out, (no, ni, stride), relu);
}

/// `next[i][b] = Σ_o w[o][i]·delta[o][b]`, summed from zero in the order o = 0, 1, ….
pub(super) fn small_input_grad<T: Real>(
    w: &[T],
    delta: &[T],
    next: &mut [T],
    (ni, no, stride): (usize, usize, usize),
) {
    let m = Weights { w, row: 1, col: ni };
    blocked(m, None, delta, next, (ni, no, stride), false);
}

/// A weight matrix read as `m(r, c) = w[r·row + c·col]` (a layer's `W` or its transpose).
#[derive(Clone, Copy)]
struct Weights<'a, T> {
    w: &'a [T],
    row: usize,
    col: usize,
}

/// `out[r][b] = act(init[r] + Σ_c m(r, c)·x[c][b])` over `rows` outputs, `k` inputs and
/// `stride` lanes (init 0 when `None`), summed in the order c = 0, 1, …, in blocks of
/// [`OB`] rows × up to 4·[`LANES`] lanes.
fn blocked<T: Real>(
    m: Weights<'_, T>,
    init: Option<&[T]>,
    x: &[T],
    out: &mut [T],
    (rows, k, stride): (usize, usize, usize),
    relu: bool,
) {
    if let (Some(cpu), Some(w), Some(xs)) = (BlockCpu::detect(), T::f32s(m.w), T::f32s(x))
        && let Some(o) = T::f32s_mut(out)
    {
        let init = init.map(|i| T::f32s(i).unwrap_or(&[]));
        let m = Weights {
            w,
            row: m.row,
            col: m.col,
        };
        return blocked_f32(cpu, m, init, xs, o, (rows, k, stride), relu);
    }
    portable_blocked(m, init, x, out, (rows, k, stride), relu);
}

/// Whether this CPU runs [`blocked`] on vector kernels (AVX-512F, or AVX2 and FMA).
pub(super) fn vector_blocks() -> bool {
    BlockCpu::detect().is_some()
}

/// The MLP's register-block kernels on this CPU: `"avx512f"`, `"avx2+fma"` or `"portable"`.
pub(super) fn kernels_name() -> &'static str {
    match BlockCpu::detect() {
        Some(BlockCpu::Avx512(_)) => "avx512f",
        Some(BlockCpu::Avx2(_)) => "avx2+fma",
        None => "portable",
    }
}

/// The vector kernels [`blocked`] can run on this CPU: AVX-512F's, else AVX2 and FMA's.
#[derive(Debug, Clone, Copy)]
enum BlockCpu {
    /// 16-lane tiles (`x86::blocked`).
    Avx512(Avx512),
    /// 8-lane tiles (`x86::blocked_avx2`).
    Avx2(Avx2Fma),
}

impl BlockCpu {
    /// The widest kernels this CPU runs, if any.
    fn detect() -> Option<Self> {
        Avx512::detect()
            .map(BlockCpu::Avx512)
            .or_else(|| Avx2Fma::detect().map(BlockCpu::Avx2))
    }
}

/// [`blocked`] in plain Rust: any `Real`, any CPU.
fn portable_blocked<T: Real>(
    m: Weights<'_, T>,
    init: Option<&[T]>,
    x: &[T],
    out: &mut [T],
    (rows, k, stride): (usize, usize, usize),
    relu: bool,
) {
    let mut lane0 = 0;
    while lane0 < stride {
        let lanes = match stride - lane0 {
            l if l >= 4 * LANES => 4 * LANES,
            l if l >= 2 * LANES => 2 * LANES,
            _ => LANES,
        };
        let mut r0 = 0;
        while r0 < rows {
            let full = rows - r0 >= OB;
            let a = Block {
                m,
                init,
                x,
                r0,
                lane0,
                k,
                stride,
                relu,
            };
            match (lanes, full) {
                (l, true) if l == 4 * LANES => a.run::<OB, { 4 * LANES }>(out),
                (l, false) if l == 4 * LANES => a.run::<1, { 4 * LANES }>(out),
                (l, true) if l == 2 * LANES => a.run::<OB, { 2 * LANES }>(out),
                (l, false) if l == 2 * LANES => a.run::<1, { 2 * LANES }>(out),
                (_, true) => a.run::<OB, LANES>(out),
                (_, false) => a.run::<1, LANES>(out),
            }
            r0 += if full { OB } else { 1 };
        }
        lane0 += lanes;
    }
}

/// One block of [`blocked`]: rows from `r0`, lanes from `lane0`.
struct Block<'a, T> {
    m: Weights<'a, T>,
    init: Option<&'a [T]>,
    x: &'a [T],
    r0: usize,
    lane0: usize,
    k: usize,
    stride: usize,
    relu: bool,
}

impl<T: Real> Block<'_, T> {
    #[inline(always)]
    fn run<const B: usize, const L: usize>(&self, out: &mut [T]) {
        let (m, r0, lane0, stride) = (self.m, self.r0, self.lane0, self.stride);
        let mut acc = [[T::zero(); L]; B];
        if let Some(init) = self.init {
            for (j, a) in acc.iter_mut().enumerate() {
                *a = [init[r0 + j]; L];
            }
        }
        for c in 0..self.k {
            let xc: &[T; L] = block(self.x, c * stride + lane0);
            for (j, a) in acc.iter_mut().enumerate() {
                let wv = m.w[(r0 + j) * m.row + c * m.col];
                for l in 0..L {
                    a[l] = wv.mul_add(xc[l], a[l]);
                }
            }
        }
        for (j, a) in acc.iter_mut().enumerate() {
            if self.relu {
                for v in a.iter_mut() {
                    *v = v.max(T::zero());
                }
            }
            let at = (r0 + j) * stride + lane0;
            out[at..at + L].copy_from_slice(a);
        }
    }
}

/// `grad[o][i] = Σ_b delta[o][b]·x[i][b]` with [`LANES`] partial sums per dot (lane
/// `b mod LANES`), folded in `fold_lanes`'s tree (the old per-dot loop's order); several
/// inputs at once, their folds as vertical adds over the transposed accumulators (3.82–3.93
/// against 3.91–4.25 µs per DQN step in alternating `maces bench --only dqn` rounds).
/// Transposing the input instead was slower (6.6–7.9 against 5.6–6.1 µs, a loaded machine).
pub(super) fn small_weight_grad<T: Real>(
    delta: &[T],
    x: &[T],
    grad: &mut [T],
    (ni, no, stride): (usize, usize, usize),
) {
    if let (Some(cpu), Some(d), Some(xs)) = (Avx2Fma::detect(), T::f32s(delta), T::f32s(x))
        && let Some(g) = T::f32s_mut(grad)
    {
        return weight_grad_f32(cpu, d, xs, g, (ni, no, stride));
    }
    portable_weight_grad(delta, x, grad, (ni, no, stride));
}

/// `grad[o][i] = Σ_b delta[o][b]·x[i][b]` for a wide layer (`ni` a multiple of
/// [`LANES`]): the input transposed to `[b][i]` in `xt`, then [`blocked`] with δ as its
/// weights, so each element is one chain from zero in the order b = 0, 1, … (the padding
/// lanes add δ = 0 times a finite activation). The small layers' 8 partial sums and folds
/// run at AVX2 width and cost more than the transposition at 64 × 64.
pub(super) fn wide_weight_grad<T: Real>(
    delta: &[T],
    x: &[T],
    xt: &mut Vec<T>,
    grad: &mut [T],
    (ni, no, stride): (usize, usize, usize),
) {
    debug_assert_eq!(ni % LANES, 0);
    xt.resize(stride * ni, T::zero()); // every element is written by the transposition
    transpose(x, xt, ni, stride);
    let m = Weights {
        w: delta,
        row: stride,
        col: 1,
    };
    blocked(m, None, xt, grad, (no, stride, ni), false);
}

/// `xt[b][i] = x[i][b]` for `x` of `rows` rows of `cols`: in f32 by tiles of register
/// shuffles, 16 × 16 with AVX-512F or 8 × 8 with AVX2 (the element loop was a quarter of the
/// weight gradient's time at 64 × 64), elsewhere, and on the edges, element by element.
fn transpose<T: Real>(x: &[T], xt: &mut [T], rows: usize, cols: usize) {
    assert!(
        x.len() >= rows * cols && xt.len() >= rows * cols,
        "transpose: too short"
    );
    let (mut rt, mut ct) = (0, 0);
    if let (Some(cpu), Some(src)) = (BlockCpu::detect(), T::f32s(x))
        && let Some(dst) = T::f32s_mut(xt)
    {
        let n = match cpu {
            BlockCpu::Avx512(_) => 16,
            BlockCpu::Avx2(_) => 8,
        };
        (rt, ct) = (rows / n * n, cols / n * n);
        #[cfg(target_arch = "x86_64")]
        for r in (0..rt).step_by(n) {
            for c in (0..ct).step_by(n) {
                let (s, d) = (
                    src[r * cols + c..].as_ptr(),
                    dst[c * rows + r..].as_mut_ptr(),
                );
                // SAFETY: `cpu` proves the features the kernel it names enables (AVX-512F for
                // `x86::transpose16`, AVX2 for `x86::transpose8`); each reads rows r..r+n of x
                // at columns c..c+n (r + n ≤ rows, c + n ≤ cols) and writes rows c..c+n of xt
                // at columns r..r+n, within the lengths asserted.
                unsafe {
                    match cpu {
                        BlockCpu::Avx512(_) => x86::transpose16(s, cols, d, rows),
                        BlockCpu::Avx2(_) => x86::transpose8(s, cols, d, rows),
                    }
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("vector kernels exist only on x86-64");
    }
    for r in 0..rows {
        let from = if r < rt { ct } else { 0 };
        for c in from..cols {
            xt[c * rows + r] = x[r * cols + c];
        }
    }
}

/// [`small_weight_grad`] in plain Rust: any `Real`, any CPU.
fn portable_weight_grad<T: Real>(
    delta: &[T],
    x: &[T],
    grad: &mut [T],
    (ni, no, stride): (usize, usize, usize),
) {
    for o in 0..no {
        let d = &delta[o * stride..(o + 1) * stride];
        let g = &mut grad[o * ni..(o + 1) * ni];
        let mut i0 = 0;
        while i0 < ni {
            if ni - i0 >= 2 * OB {
                wgrad::<T, { 2 * OB }>(d, x, g, i0, stride);
                i0 += 2 * OB;
            } else if ni - i0 >= OB {
                wgrad::<T, OB>(d, x, g, i0, stride);
                i0 += OB;
            } else {
                wgrad::<T, 1>(d, x, g, i0, stride);
                i0 += 1;
            }
        }
    }
}

#[inline(always)]
fn wgrad<T: Real, const B: usize>(d: &[T], x: &[T], g: &mut [T], i0: usize, stride: usize) {
    let mut acc = [[T::zero(); LANES]; B];
    for c in (0..stride).step_by(LANES) {
        let dc: &[T; LANES] = block(d, c);
        for (j, a) in acc.iter_mut().enumerate() {
            let xc: &[T; LANES] = block(x, (i0 + j) * stride + c);
            for k in 0..LANES {
                a[k] = dc[k].mul_add(xc[k], a[k]);
            }
        }
    }
    // The fold of every dot at once: lane k of all B accumulators side by side, then the
    // same tree as `fold_lanes` as vertical adds.
    let t: [[T; B]; LANES] = std::array::from_fn(|k| std::array::from_fn(|j| acc[j][k]));
    let add = |x: &[T; B], y: &[T; B]| -> [T; B] { std::array::from_fn(|j| x[j] + y[j]) };
    let r = add(
        &add(&add(&t[0], &t[4]), &add(&t[1], &t[5])),
        &add(&add(&t[2], &t[6]), &add(&t[3], &t[7])),
    );
    g[i0..i0 + B].copy_from_slice(&r);
}

/// Proof that the CPU runs AVX2 and FMA; only [`Avx2Fma::detect`] makes one.
#[derive(Debug, Clone, Copy)]
struct Avx2Fma(());

impl Avx2Fma {
    /// The proof, when this CPU has AVX2 and FMA.
    fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Some(Avx2Fma(()));
        }
        None
    }
}

/// [`small_weight_grad`] for f32 with AVX2 and FMA, bit-identical to the portable loop: each
/// dot keeps its [`LANES`] partial sums in one register across the chunks (one fused
/// multiply-add per product, chunk order), in blocks of 4 outputs × 4 inputs (8 loads per 16
/// FMAs, where the portable loop loads an output's δ again for every input block), and
/// folds 8 dots at once with shuffles and horizontal adds in `fold_lanes`'s tree, where the
/// portable loop's transposition compiled to one insert per element and was the largest
/// part of the thesis net's backward pass (`perf annotate`).
fn weight_grad_f32(
    cpu: Avx2Fma,
    delta: &[f32],
    x: &[f32],
    grad: &mut [f32],
    (ni, no, stride): (usize, usize, usize),
) {
    assert!(
        stride % LANES == 0,
        "weight_grad: stride {stride} is not lane-padded"
    );
    assert!(delta.len() >= no * stride, "weight_grad: δ too short");
    assert!(x.len() >= ni * stride, "weight_grad: input too short");
    assert!(grad.len() >= no * ni, "weight_grad: gradient too short");
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX2 and FMA, the features `x86::weight_grad` enables. The asserts
    // keep every access in bounds: it reads `delta[o·stride + c..+8]` for `o < no` and
    // `x[i·stride + c..+8]` for `i < ni`, `c + 8 ≤ stride`, and writes `grad[o·ni + i]`;
    // `grad` is borrowed mutably, so it aliases neither input.
    unsafe {
        x86::weight_grad(
            delta.as_ptr(),
            x.as_ptr(),
            grad.as_mut_ptr(),
            (ni, no, stride),
        );
    }
    #[cfg(not(target_arch = "x86_64"))]
    portable_weight_grad(delta, x, grad, (ni, no, stride));
}

/// [`blocked`] for f32 on vector kernels, bit-identical to the portable blocks. AVX-512F:
/// tiles of up to 8 rows × 2 vectors of 16 lanes (16 accumulators; per input 2 loads and 8
/// broadcasts for 16 fused multiply-adds of 16 lanes). AVX2 and FMA: up to 6 rows × 2
/// vectors of 8 lanes (12 of the 16 registers accumulate). The portable blocks, 4 rows × 4
/// vectors of 8 lanes, reload each input vector for every row, and LLVM spills their
/// accumulators. Every element keeps its own chain, bias then input 0, 1, …, so the tiling
/// does not change a bit.
fn blocked_f32(
    cpu: BlockCpu,
    m: Weights<'_, f32>,
    init: Option<&[f32]>,
    x: &[f32],
    out: &mut [f32],
    (rows, k, stride): (usize, usize, usize),
    relu: bool,
) {
    if rows == 0 || stride == 0 {
        return;
    }
    assert!(
        stride % LANES == 0,
        "blocked: stride {stride} is not lane-padded"
    );
    assert!(x.len() >= k * stride, "blocked: input too short");
    assert!(out.len() >= rows * stride, "blocked: output too short");
    if k > 0 {
        assert!(
            m.w.len() > (rows - 1) * m.row + (k - 1) * m.col,
            "blocked: weights too short"
        );
    }
    if let Some(i) = init {
        assert!(i.len() >= rows, "blocked: bias too short");
    }
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    {
        let w = (m.w.as_ptr(), m.row, m.col);
        let (init, x, out) = (init.map(<[f32]>::as_ptr), x.as_ptr(), out.as_mut_ptr());
        let p = x86::Pass::new(w, init, x, out, (k, stride), relu);
        // SAFETY: `cpu` proves the features the kernel it names enables (AVX-512F for
        // `x86::blocked`, AVX2 and FMA for `x86::blocked_avx2`). The asserts keep every
        // access in bounds: each reads `w[r·row + c·col]` for `r < rows`, `c < k`, `init[r]`,
        // and `x[c·stride + j]` for `j < stride` (`stride` being a multiple of 8, an AVX-512
        // vector that would pass it goes through a mask that loads only its first 8 lanes,
        // and AVX2's vectors are 8 lanes), and writes `out[r·stride + j]` the same way;
        // `out` is borrowed mutably, so it aliases none of the inputs.
        unsafe {
            match cpu {
                BlockCpu::Avx512(_) => x86::blocked(p, rows),
                BlockCpu::Avx2(_) => x86::blocked_avx2(p, rows),
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    unreachable!("vector kernels exist only on x86-64");
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// The inputs of one [`blocked`] pass (see `blocked_f32`), but its row count.
    #[derive(Clone, Copy)]
    pub(super) struct Pass {
        w: *const f32,
        row: usize,
        col: usize,
        init: Option<*const f32>,
        x: *const f32,
        out: *mut f32,
        k: usize,
        stride: usize,
        relu: bool,
    }

    impl Pass {
        /// The pass of `blocked_f32`'s arguments: weights `(w, row, col)`, and `k` inputs
        /// over `stride` lanes.
        pub(super) fn new(
            (w, row, col): (*const f32, usize, usize),
            init: Option<*const f32>,
            x: *const f32,
            out: *mut f32,
            (k, stride): (usize, usize),
            relu: bool,
        ) -> Self {
            Pass {
                w,
                row,
                col,
                init,
                x,
                out,
                k,
                stride,
                relu,
            }
        }
    }

    /// A 16 × 16 f32 tile from `src` (rows `ss` apart) transposed into `dst` (rows `ds`
    /// apart): pairs of rows interleaved by 32 bits, then by 64, then 128-bit blocks
    /// gathered twice. The caller checks the feature and bounds.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn transpose16(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
        // SAFETY (all loads and stores): the caller keeps the 16 rows of 16 in bounds.
        let r: [__m512; 16] = std::array::from_fn(|i| unsafe { _mm512_loadu_ps(src.add(i * ss)) });
        let t: [__m512; 16] = std::array::from_fn(|i| {
            let (a, b) = (r[i / 2 * 2], r[i / 2 * 2 + 1]);
            if i % 2 == 0 {
                _mm512_unpacklo_ps(a, b)
            } else {
                _mm512_unpackhi_ps(a, b)
            }
        });
        let u: [__m512; 16] = std::array::from_fn(|i| {
            let base = i / 4 * 4 + (i % 4) / 2;
            let (a, b) = (_mm512_castps_pd(t[base]), _mm512_castps_pd(t[base + 2]));
            _mm512_castpd_ps(if i % 2 == 0 {
                _mm512_unpacklo_pd(a, b)
            } else {
                _mm512_unpackhi_pd(a, b)
            })
        });
        let v: [__m512; 16] = std::array::from_fn(|i| {
            let (g, k) = (i / 8 * 8, i % 8);
            let (a, b) = (u[g + k % 4], u[g + k % 4 + 4]);
            if k < 4 {
                _mm512_shuffle_f32x4::<0x88>(a, b)
            } else {
                _mm512_shuffle_f32x4::<0xdd>(a, b)
            }
        });
        for i in 0..16 {
            let (a, b) = (v[i % 8], v[i % 8 + 8]);
            let w = if i < 8 {
                _mm512_shuffle_f32x4::<0x88>(a, b)
            } else {
                _mm512_shuffle_f32x4::<0xdd>(a, b)
            };
            unsafe { _mm512_storeu_ps(dst.add(i * ds), w) };
        }
    }

    /// An 8 × 8 f32 tile from `src` (rows `ss` apart) transposed into `dst` (rows `ds`
    /// apart): pairs of rows interleaved by 32 bits, then by 64, then 128-bit halves
    /// gathered. The caller checks the feature and bounds.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn transpose8(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
        // SAFETY (all loads and stores): the caller keeps the 8 rows of 8 in bounds.
        let r: [__m256; 8] = std::array::from_fn(|i| unsafe { _mm256_loadu_ps(src.add(i * ss)) });
        // t[2p] = rows 2p, 2p+1 interleaved low (columns 0, 1 | 4, 5), t[2p+1] high.
        let t: [__m256; 8] = std::array::from_fn(|i| {
            let (a, b) = (r[i / 2 * 2], r[i / 2 * 2 + 1]);
            if i % 2 == 0 {
                _mm256_unpacklo_ps(a, b)
            } else {
                _mm256_unpackhi_ps(a, b)
            }
        });
        // u[4h + q] = column q | q + 4 of rows 4h..4h+4.
        let u: [__m256; 8] = std::array::from_fn(|i| {
            let (h, q) = (i / 4, i % 4);
            let (a, b) = (t[4 * h + q / 2], t[4 * h + q / 2 + 2]);
            if q % 2 == 0 {
                _mm256_shuffle_ps::<0x44>(a, b)
            } else {
                _mm256_shuffle_ps::<0xEE>(a, b)
            }
        });
        for i in 0..8 {
            let (a, b) = (u[i % 4], u[i % 4 + 4]);
            let w = if i < 4 {
                _mm256_permute2f128_ps::<0x20>(a, b)
            } else {
                _mm256_permute2f128_ps::<0x31>(a, b)
            };
            unsafe { _mm256_storeu_ps(dst.add(i * ds), w) };
        }
    }

    /// See `blocked_f32`; the caller checks the feature and bounds.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn blocked(p: Pass, rows: usize) {
        let stride = p.stride;
        let mut lane0 = 0;
        while lane0 < stride {
            let left = stride - lane0;
            // Two full vectors, one, or one whose upper 8 lanes are past the stride.
            let (two, mask, step) = match left {
                l if l >= 32 => (true, 0xFFFF, 32),
                l if l >= 16 => (false, 0xFFFF, 16),
                _ => (false, 0x00FF, 8),
            };
            let mut r0 = 0;
            while r0 < rows {
                let left_rows = rows - r0;
                let r = if left_rows >= 8 {
                    8
                } else if left_rows >= 4 {
                    4
                } else if left_rows >= 2 {
                    2
                } else {
                    1
                };
                let at = (r0, lane0, mask);
                // SAFETY: rows r0..r0 + r and the tile's lanes are inside the pass.
                unsafe {
                    match (two, r) {
                        (true, 8) => tile::<8, 2>(p, at),
                        (true, 4) => tile::<4, 2>(p, at),
                        (true, 2) => tile::<2, 2>(p, at),
                        (true, _) => tile::<1, 2>(p, at),
                        (false, 8) => tile::<8, 1>(p, at),
                        (false, 4) => tile::<4, 1>(p, at),
                        (false, 2) => tile::<2, 1>(p, at),
                        (false, _) => tile::<1, 1>(p, at),
                    }
                }
                r0 += r;
            }
            lane0 += step;
        }
    }

    /// Rows r0..r0 + R × V vectors of 16 lanes from lane0 (the last vector through `mask`).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile<const R: usize, const V: usize>(
        p: Pass,
        (r0, lane0, mask): (usize, usize, u16),
    ) {
        let m = |v: usize| if v + 1 == V { mask } else { 0xFFFF };
        let mut acc = [[_mm512_setzero_ps(); V]; R];
        if let Some(init) = p.init {
            for (j, a) in acc.iter_mut().enumerate() {
                // SAFETY: r0 + j < rows.
                *a = [_mm512_set1_ps(unsafe { *init.add(r0 + j) }); V];
            }
        }
        for c in 0..p.k {
            // SAFETY: lanes lane0 + 16v + (lanes the mask keeps) ≤ stride.
            let xv: [__m512; V] = std::array::from_fn(|v| unsafe {
                _mm512_maskz_loadu_ps(m(v), p.x.add(c * p.stride + lane0 + 16 * v))
            });
            for (j, a) in acc.iter_mut().enumerate() {
                // SAFETY: r0 + j < rows, c < k.
                let wv = _mm512_set1_ps(unsafe { *p.w.add((r0 + j) * p.row + c * p.col) });
                for v in 0..V {
                    a[v] = _mm512_fmadd_ps(wv, xv[v], a[v]);
                }
            }
        }
        let zero = _mm512_setzero_ps();
        for (j, a) in acc.iter().enumerate() {
            for (v, &av) in a.iter().enumerate() {
                // max(a, 0) gives +0 for ±0 and NaN, as `f32::max(a, 0.0)` does.
                let y = if p.relu { _mm512_max_ps(av, zero) } else { av };
                // SAFETY: row r0 + j < rows, lanes as for the loads.
                unsafe {
                    _mm512_mask_storeu_ps(p.out.add((r0 + j) * p.stride + lane0 + 16 * v), m(v), y);
                }
            }
        }
    }

    /// See `blocked_f32`; the caller checks the features and bounds.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn blocked_avx2(p: Pass, rows: usize) {
        let stride = p.stride;
        let mut lane0 = 0;
        while lane0 < stride {
            let two = stride - lane0 >= 16;
            let mut r0 = 0;
            while r0 < rows {
                let r = match rows - r0 {
                    l if l >= 6 => 6,
                    l if l >= 4 => 4,
                    l if l >= 2 => 2,
                    _ => 1,
                };
                // SAFETY: rows r0..r0 + r and the tile's lanes are inside the pass.
                unsafe {
                    match (two, r) {
                        (true, 6) => tile8::<6, 2>(p, r0, lane0),
                        (true, 4) => tile8::<4, 2>(p, r0, lane0),
                        (true, 2) => tile8::<2, 2>(p, r0, lane0),
                        (true, _) => tile8::<1, 2>(p, r0, lane0),
                        (false, 6) => tile8::<6, 1>(p, r0, lane0),
                        (false, 4) => tile8::<4, 1>(p, r0, lane0),
                        (false, 2) => tile8::<2, 1>(p, r0, lane0),
                        (false, _) => tile8::<1, 1>(p, r0, lane0),
                    }
                }
                r0 += r;
            }
            lane0 += if two { 16 } else { 8 };
        }
    }

    /// Rows r0..r0 + R × V vectors of 8 lanes from lane0.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile8<const R: usize, const V: usize>(p: Pass, r0: usize, lane0: usize) {
        let mut acc = [[_mm256_setzero_ps(); V]; R];
        if let Some(init) = p.init {
            for (j, a) in acc.iter_mut().enumerate() {
                // SAFETY: r0 + j < rows.
                *a = [_mm256_set1_ps(unsafe { *init.add(r0 + j) }); V];
            }
        }
        for c in 0..p.k {
            // SAFETY: lanes lane0 + 8v..+8 ≤ stride.
            let xv: [__m256; V] = std::array::from_fn(|v| unsafe {
                _mm256_loadu_ps(p.x.add(c * p.stride + lane0 + 8 * v))
            });
            for (j, a) in acc.iter_mut().enumerate() {
                // SAFETY: r0 + j < rows, c < k.
                let wv = _mm256_set1_ps(unsafe { *p.w.add((r0 + j) * p.row + c * p.col) });
                for v in 0..V {
                    a[v] = _mm256_fmadd_ps(wv, xv[v], a[v]);
                }
            }
        }
        let zero = _mm256_setzero_ps();
        for (j, a) in acc.iter().enumerate() {
            for (v, &av) in a.iter().enumerate() {
                // max(a, 0) gives +0 for ±0 and NaN, as `f32::max(a, 0.0)` does.
                let y = if p.relu { _mm256_max_ps(av, zero) } else { av };
                // SAFETY: row r0 + j < rows, lanes as for the loads.
                unsafe { _mm256_storeu_ps(p.out.add((r0 + j) * p.stride + lane0 + 8 * v), y) };
            }
        }
    }

    /// See `weight_grad_f32`; the caller checks the features and bounds.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn weight_grad(
        d: *const f32,
        x: *const f32,
        g: *mut f32,
        (ni, no, stride): (usize, usize, usize),
    ) {
        let mut o0 = 0;
        while o0 < no {
            let bo = if no - o0 >= 4 { 4 } else { 1 };
            let mut i0 = 0;
            while i0 < ni {
                let bi = if ni - i0 >= 4 { 4 } else { 1 };
                let at = (d, x, g, o0, i0, ni, stride);
                // SAFETY: the block lies within `no × ni` (the caller's bounds).
                unsafe {
                    match (bo, bi) {
                        (4, 4) => block::<4, 4, 16>(at),
                        (4, _) => block::<4, 1, 4>(at),
                        (_, 4) => block::<1, 4, 4>(at),
                        _ => block::<1, 1, 1>(at),
                    }
                }
                i0 += bi;
            }
            o0 += bo;
        }
    }

    /// Dots (o0 + p, i0 + q) for p < BO, q < BI; N = BO·BI.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn block<const BO: usize, const BI: usize, const N: usize>(
        (d, x, g, o0, i0, ni, stride): (
            *const f32,
            *const f32,
            *mut f32,
            usize,
            usize,
            usize,
            usize,
        ),
    ) {
        let mut acc = [_mm256_setzero_ps(); N];
        let mut c = 0;
        while c < stride {
            // SAFETY (all loads): rows o0 + p < no of δ and i0 + q < ni of x, lanes c..c + 8
            // with c + 8 ≤ stride.
            let dv: [__m256; BO] =
                std::array::from_fn(|p| unsafe { _mm256_loadu_ps(d.add((o0 + p) * stride + c)) });
            let xv: [__m256; BI] =
                std::array::from_fn(|q| unsafe { _mm256_loadu_ps(x.add((i0 + q) * stride + c)) });
            for p in 0..BO {
                for q in 0..BI {
                    acc[p * BI + q] = _mm256_fmadd_ps(dv[p], xv[q], acc[p * BI + q]);
                }
            }
            c += 8;
        }
        let mut out = [0.0f32; 16];
        for (k, chunk) in acc.chunks(8).enumerate() {
            let mut eight = [_mm256_setzero_ps(); 8];
            eight[..chunk.len()].copy_from_slice(chunk);
            // SAFETY: `out` has room for 8 values at 8k (N ≤ 16).
            unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(8 * k), fold8(eight)) };
        }
        for p in 0..BO {
            for q in 0..BI {
                // SAFETY: (o0 + p, i0 + q) is inside the gradient.
                unsafe { *g.add((o0 + p) * ni + i0 + q) = out[p * BI + q] };
            }
        }
    }

    /// The 8 lanes of each of 8 vectors summed as `fold_lanes` does,
    /// `((a0 + a4) + (a1 + a5)) + ((a2 + a6) + (a3 + a7))`, as one vector of the 8 sums.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn fold8(a: [__m256; 8]) -> __m256 {
        // Halves added: [a0+a4, a1+a5, a2+a6, a3+a7] of vector j, two vectors per register.
        let half = |j: usize, k: usize| {
            let lo = _mm256_permute2f128_ps::<0x20>(a[j], a[k]);
            let hi = _mm256_permute2f128_ps::<0x31>(a[j], a[k]);
            _mm256_add_ps(lo, hi)
        };
        let (s01, s23, s45, s67) = (half(0, 1), half(2, 3), half(4, 5), half(6, 7));
        // Pairs added: (a0+a4)+(a1+a5) and (a2+a6)+(a3+a7), then the two: lanes hold the
        // sums of vectors 0, 2, 4, 6 | 1, 3, 5, 7.
        let h = _mm256_hadd_ps(_mm256_hadd_ps(s01, s23), _mm256_hadd_ps(s45, s67));
        _mm256_permutevar8x32_ps(h, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// `n` values in [−2, 2), every seventh an exact +0 and the next a −0.
    fn values(rng: &mut Rng, n: usize) -> Vec<f32> {
        (0..n)
            .map(|i| match i % 7 {
                0 => 0.0,
                1 => -0.0,
                _ => rng.uniform_range(-2.0, 2.0) as f32,
            })
            .collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    /// The AVX-512 blocks equal the portable ones bit for bit (forward with bias and ReLU,
    /// including exact zeros of both signs, and the transposed input-gradient read), on row
    /// counts 1–19, inputs 0–9 and strides 8–56, and leave the lanes past `stride` alone.
    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512f")),
        ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
    )]
    fn avx512_blocks_are_bit_identical_to_the_portable_ones() {
        let cpu = Avx512::detect().expect("built for AVX-512F, so this CPU has it");
        blocks_are_bit_identical_to_the_portable_ones(BlockCpu::Avx512(cpu));
    }

    /// The AVX2 blocks equal the portable ones bit for bit, on the same cases.
    #[test]
    #[cfg_attr(
        not(all(
            target_arch = "x86_64",
            target_feature = "avx2",
            target_feature = "fma"
        )),
        ignore = "needs a build for a CPU with AVX2 and FMA (target-cpu=native on one)"
    )]
    fn avx2_blocks_are_bit_identical_to_the_portable_ones() {
        let cpu = Avx2Fma::detect().expect("built for AVX2 and FMA, so this CPU has it");
        blocks_are_bit_identical_to_the_portable_ones(BlockCpu::Avx2(cpu));
    }

    /// `cpu`'s blocks against the portable ones: forward with bias and ReLU, including
    /// exact zeros of both signs, and the transposed input-gradient read, on row counts
    /// 1–19, inputs 0–9 and strides 8–56, leaving the lanes past `stride` alone.
    fn blocks_are_bit_identical_to_the_portable_ones(cpu: BlockCpu) {
        let mut rng = Rng::new(11);
        for rows in 1..=19 {
            for k in 0..=9 {
                for stride in [8, 16, 24, 32, 40, 56] {
                    let mut v = |n: usize| values(&mut rng, n);
                    let (w, x, bias) = (v(rows * k), v(k * stride), v(rows));
                    for (m, init, relu) in [
                        (
                            Weights {
                                w: &w,
                                row: k,
                                col: 1,
                            },
                            Some(&bias[..]),
                            true,
                        ),
                        (
                            Weights {
                                w: &w,
                                row: 1,
                                col: rows,
                            },
                            None,
                            false,
                        ),
                    ] {
                        let mut want = vec![f32::NAN; rows * stride + 3];
                        let mut got = want.clone();
                        portable_blocked(m, init, &x, &mut want, (rows, k, stride), relu);
                        blocked_f32(cpu, m, init, &x, &mut got, (rows, k, stride), relu);
                        assert_eq!(
                            bits(&got),
                            bits(&want),
                            "{cpu:?}: rows {rows} k {k} stride {stride}"
                        );
                    }
                }
            }
        }
    }

    /// The transposition puts every element where its definition says, on tiles and
    /// edges (f32 through the AVX-512 tiles where the CPU has them, f64 element by element).
    #[test]
    fn transpose_moves_every_element_to_its_place() {
        for rows in [1, 7, 16, 17, 32, 40, 64] {
            for cols in [1, 8, 16, 24, 33, 64] {
                let x: Vec<f32> = (0..rows * cols).map(|v| v as f32).collect();
                let mut xt = vec![f32::NAN; rows * cols];
                transpose(&x, &mut xt, rows, cols);
                let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
                let mut xt64 = vec![f64::NAN; rows * cols];
                transpose(&x64, &mut xt64, rows, cols);
                for r in 0..rows {
                    for c in 0..cols {
                        let want = x[r * cols + c];
                        assert_eq!(xt[c * rows + r], want, "{rows}×{cols} at ({r}, {c})");
                        assert_eq!(xt64[c * rows + r], f64::from(want));
                    }
                }
            }
        }
    }

    /// The wide weight gradient is, element by element, one fused chain from zero over the
    /// lanes in order (its documented sum), bit for bit.
    #[test]
    fn wide_weight_gradient_is_one_chain_per_element() {
        let mut rng = Rng::new(5);
        for (ni, no, stride) in [(64, 64, 64), (16, 72, 32), (128, 40, 96), (8, 3, 40)] {
            let (d, x) = (values(&mut rng, no * stride), values(&mut rng, ni * stride));
            let (mut g, mut xt) = (vec![f32::NAN; no * ni], Vec::new());
            wide_weight_grad(&d, &x, &mut xt, &mut g, (ni, no, stride));
            for o in 0..no {
                for i in 0..ni {
                    let want = (0..stride).fold(0.0f32, |acc, b| {
                        d[o * stride + b].mul_add(x[i * stride + b], acc)
                    });
                    assert_eq!(
                        g[o * ni + i].to_bits(),
                        want.to_bits(),
                        "({o}, {i}) of {ni}×{no}"
                    );
                }
            }
        }
    }

    /// The AVX2 weight gradient equals the portable loop bit for bit on every block shape
    /// and edge (outputs and inputs 1–9, strides 8–40).
    #[test]
    #[cfg_attr(
        not(all(
            target_arch = "x86_64",
            target_feature = "avx2",
            target_feature = "fma"
        )),
        ignore = "needs a build for a CPU with AVX2 and FMA (target-cpu=native on one)"
    )]
    fn avx2_weight_gradient_is_bit_identical_to_the_portable_loop() {
        let cpu = Avx2Fma::detect().expect("built for AVX2 and FMA, so this CPU has it");
        let mut rng = Rng::new(7);
        for no in 1..=9 {
            for ni in 1..=9 {
                for stride in [8, 16, 32, 40] {
                    let (d, x) = (values(&mut rng, no * stride), values(&mut rng, ni * stride));
                    let mut want = vec![f32::NAN; no * ni];
                    let mut got = vec![f32::NAN; no * ni];
                    portable_weight_grad(&d, &x, &mut want, (ni, no, stride));
                    weight_grad_f32(cpu, &d, &x, &mut got, (ni, no, stride));
                    assert_eq!(bits(&got), bits(&want), "no {no} ni {ni} stride {stride}");
                }
            }
        }
    }
}
