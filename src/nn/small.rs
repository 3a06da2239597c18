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

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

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

    /// The AVX2 weight gradient equals the portable loop bit for bit on every block shape
    /// and edge (outputs and inputs 1–9, strides 8–40).
    #[test]
    fn avx2_weight_gradient_is_bit_identical_to_the_portable_loop() {
        let Some(cpu) = Avx2Fma::detect() else {
            eprintln!("skipped: this CPU lacks AVX2/FMA");
            return;
        };
        let mut rng = Rng::new(7);
        for no in 1..=9 {
            for ni in 1..=9 {
                for stride in [8, 16, 32, 40] {
                    let mut v = |n: usize| -> Vec<f32> {
                        (0..n)
                            .map(|_| rng.uniform_range(-2.0, 2.0) as f32)
                            .collect()
                    };
                    let (d, x) = (v(no * stride), v(ni * stride));
                    let mut want = vec![f32::NAN; no * ni];
                    let mut got = vec![f32::NAN; no * ni];
                    portable_weight_grad(&d, &x, &mut want, (ni, no, stride));
                    weight_grad_f32(cpu, &d, &x, &mut got, (ni, no, stride));
                    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&got), bits(&want), "no {no} ni {ni} stride {stride}");
                }
            }
        }
    }
}
