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
