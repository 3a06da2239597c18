//! Register-blocked kernels for the MLP layers too small for gemm (every thesis network:
//! 4-16-8-2 at batch 32). Activations are feature-major `[unit][stride]`.
//!
//! The previous loops kept one running sum per output and walked the inputs, so every add
//! waited on the one before it (latency-bound, ~8 % of a core's peak). These compute a block
//! of outputs × a block of lanes at once, each element in its own register lane, so the
//! chains run side by side. Every element is summed in exactly the order of the old loops
//! (bias, then input 0, 1, …; the weight gradient with 8 partial sums per dot, folded in the
//! same tree), so results are bit-identical and the golden result lines hold. No fused
//! multiply-add for the same reason: it would change the last bits of every thesis result.

use super::{LANES, Real, fold_lanes};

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
    let mut lane0 = 0;
    while lane0 < stride {
        let left = stride - lane0;
        let mut o0 = 0;
        while o0 < no {
            let ob = (no - o0).min(OB);
            let at = (lane0, o0);
            match (left >= 4 * LANES, left >= 2 * LANES, ob == OB) {
                (true, _, true) => {
                    fwd::<T, OB, { 4 * LANES }>(w, bias, x, out, at, (ni, stride), relu)
                }
                (true, _, false) => {
                    fwd::<T, 1, { 4 * LANES }>(w, bias, x, out, at, (ni, stride), relu)
                }
                (false, true, true) => {
                    fwd::<T, OB, { 2 * LANES }>(w, bias, x, out, at, (ni, stride), relu)
                }
                (false, true, false) => {
                    fwd::<T, 1, { 2 * LANES }>(w, bias, x, out, at, (ni, stride), relu)
                }
                (false, false, true) => {
                    fwd::<T, OB, LANES>(w, bias, x, out, at, (ni, stride), relu)
                }
                (false, false, false) => {
                    fwd::<T, 1, LANES>(w, bias, x, out, at, (ni, stride), relu)
                }
            }
            o0 += if ob == OB { OB } else { 1 };
        }
        lane0 += if left >= 4 * LANES {
            4 * LANES
        } else if left >= 2 * LANES {
            2 * LANES
        } else {
            LANES
        };
    }
}

#[inline(always)]
fn fwd<T: Real, const B: usize, const L: usize>(
    w: &[T],
    bias: &[T],
    x: &[T],
    out: &mut [T],
    (lane0, o0): (usize, usize),
    (ni, stride): (usize, usize),
    relu: bool,
) {
    let mut acc = [[T::zero(); L]; B];
    for (j, a) in acc.iter_mut().enumerate() {
        *a = [bias[o0 + j]; L];
    }
    for i in 0..ni {
        let xi: &[T; L] = block(x, i * stride + lane0);
        for (j, a) in acc.iter_mut().enumerate() {
            let wij = w[(o0 + j) * ni + i];
            for k in 0..L {
                a[k] = a[k] + wij * xi[k];
            }
        }
    }
    for (j, a) in acc.iter_mut().enumerate() {
        if relu {
            for v in a.iter_mut() {
                *v = v.max(T::zero());
            }
        }
        let at = (o0 + j) * stride + lane0;
        out[at..at + L].copy_from_slice(a);
    }
}

/// `grad[o][i] = Σ_b delta[o][b]·x[i][b]` with [`LANES`] partial sums per dot, folded as
/// `lane_dot` folds them; several inputs at once. (Transposing the input so that the fold
/// becomes vertical adds was tried: slower on the thesis net, 6.6–7.9 against 5.6–6.1 µs
/// per DQN step in alternating `maces bench --only dqn` rounds.)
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
                a[k] = a[k] + dc[k] * xc[k];
            }
        }
    }
    for (j, a) in acc.into_iter().enumerate() {
        g[i0 + j] = fold_lanes(a);
    }
}

/// `next[i][b] = Σ_o w[o][i]·delta[o][b]`, summed from zero in the order o = 0, 1, ….
pub(super) fn small_input_grad<T: Real>(
    w: &[T],
    delta: &[T],
    next: &mut [T],
    (ni, no, stride): (usize, usize, usize),
) {
    let mut lane0 = 0;
    while lane0 < stride {
        let left = stride - lane0;
        let mut i0 = 0;
        while i0 < ni {
            let ib = (ni - i0).min(OB);
            let at = (lane0, i0);
            match (left >= 4 * LANES, left >= 2 * LANES, ib == OB) {
                (true, _, true) => {
                    igrad::<T, OB, { 4 * LANES }>(w, delta, next, at, (ni, no, stride))
                }
                (true, _, false) => {
                    igrad::<T, 1, { 4 * LANES }>(w, delta, next, at, (ni, no, stride))
                }
                (false, true, true) => {
                    igrad::<T, OB, { 2 * LANES }>(w, delta, next, at, (ni, no, stride))
                }
                (false, true, false) => {
                    igrad::<T, 1, { 2 * LANES }>(w, delta, next, at, (ni, no, stride))
                }
                (false, false, true) => igrad::<T, OB, LANES>(w, delta, next, at, (ni, no, stride)),
                (false, false, false) => igrad::<T, 1, LANES>(w, delta, next, at, (ni, no, stride)),
            }
            i0 += if ib == OB { OB } else { 1 };
        }
        lane0 += if left >= 4 * LANES {
            4 * LANES
        } else if left >= 2 * LANES {
            2 * LANES
        } else {
            LANES
        };
    }
}

#[inline(always)]
fn igrad<T: Real, const B: usize, const L: usize>(
    w: &[T],
    delta: &[T],
    next: &mut [T],
    (lane0, i0): (usize, usize),
    (ni, no, stride): (usize, usize, usize),
) {
    let mut acc = [[T::zero(); L]; B];
    for o in 0..no {
        let dc: &[T; L] = block(delta, o * stride + lane0);
        for (j, a) in acc.iter_mut().enumerate() {
            let wij = w[o * ni + i0 + j];
            for k in 0..L {
                a[k] = a[k] + wij * dc[k];
            }
        }
    }
    for (j, a) in acc.iter().enumerate() {
        let at = (i0 + j) * stride + lane0;
        next[at..at + L].copy_from_slice(a);
    }
}
