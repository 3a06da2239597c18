//! One core's single-precision peak and the arithmetic of the benchmarked updates, for
//! `maces bench`'s "share of peak" figures.
//!
//! The peak kernel uses AVX-512 intrinsics where the CPU has them: the portable form of
//! the same loop compiles to 256-bit instructions on this project's CPUs (LLVM prefers
//! 256-bit vectors there; `objdump` of `nn::small::blocked` shows no zmm register), so it
//! would report half the peak the hardware offers.

use std::hint::black_box;
use std::time::Instant;

/// Independent accumulators: enough to cover the FMA latency on two ports.
const CHAINS: usize = 12;

/// Best of `reps` runs of a multiply-add loop on one thread, in GFLOP/s (2 flops per lane).
pub fn peak_gflops(reps: usize) -> f64 {
    let iters = 2_000_000u64;
    let mut best = 0.0f64;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let (flops, sink) = fma_loop(black_box(iters));
        black_box(sink);
        best = best.max(flops / t.elapsed().as_secs_f64() / 1e9);
    }
    best
}

/// Runs the loop with the widest vectors available: (flops done, a value to keep alive).
fn fma_loop(iters: u64) -> (f64, f32) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked on the line above), the only feature the
        // function enables; it reads and writes no memory through pointers.
        let sink = unsafe { fma_loop_avx512(iters) };
        return ((iters as usize * CHAINS * 16 * 2) as f64, sink);
    }
    let mut acc = [[1.0f32; 8]; CHAINS];
    let (m, a) = (black_box(0.999_999f32), black_box(1e-7f32));
    for _ in 0..iters {
        for lane in acc.iter_mut() {
            for x in lane.iter_mut() {
                *x = x.mul_add(m, a);
            }
        }
    }
    let sink = acc.iter().flatten().sum();
    ((iters as usize * CHAINS * 8 * 2) as f64, sink)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fma_loop_avx512(iters: u64) -> f32 {
    use std::arch::x86_64::*;
    let m = _mm512_set1_ps(black_box(0.999_999));
    let a = _mm512_set1_ps(black_box(1e-7));
    let mut acc = [_mm512_set1_ps(1.0); CHAINS];
    for _ in 0..iters {
        for v in acc.iter_mut() {
            *v = _mm512_fmadd_ps(*v, m, a);
        }
    }
    acc.iter().map(|&v| _mm512_reduce_add_ps(v)).sum()
}

/// Flops of one Double-DQN update on `batch` samples of a net whose forward pass costs
/// `layer_macs` per sample: the online and target passes on s′ and the online pass on s,
/// then weight gradients of every layer and input gradients of all but the first
/// (matrix products only: biases, activations and Adam are left out).
pub fn double_dqn_update_flops(layer_macs: &[u64], batch: usize) -> f64 {
    let f: u64 = layer_macs.iter().sum();
    let first = layer_macs.first().copied().unwrap_or(0);
    2.0 * batch as f64 * (5 * f - first) as f64
}

/// Flops of one env step of the bench's wide DQN (4-64-64-2, batch 64): acting on one
/// state, then one update.
pub fn wide_dqn_step_flops() -> f64 {
    let macs = mlp_layer_macs(&[4, 64, 64, 2]);
    2.0 * macs.iter().sum::<u64>() as f64 + double_dqn_update_flops(&macs, 64)
}

/// Flops of the bench's Nature CNN update (4 × 84 × 84 input, 4 actions, batch 128).
pub fn nature_update_flops() -> f64 {
    let macs = maces::nn::Cnn::nature((4, 84, 84), 4).map_or(vec![], |n| n.layer_macs());
    double_dqn_update_flops(&macs, 128)
}

/// Share of `peak` GFLOP/s that `flops` done in `us` microseconds reach.
pub fn share_of_peak(flops: f64, us: f64, peak: f64) -> f64 {
    flops / us * 1e-3 / peak
}

/// "x % of one core's peak (y GFLOP/s)", the bench's wording for a share of the peak.
pub fn describe(share: f64, peak: f64) -> String {
    format!(
        "{:.1} % of one core's peak ({peak:.0} GFLOP/s)",
        100.0 * share
    )
}

/// Multiply-adds per sample of each layer of an MLP with these layer sizes.
pub fn mlp_layer_macs(sizes: &[usize]) -> Vec<u64> {
    sizes.windows(2).map(|w| (w[0] * w[1]) as u64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_flops_count_three_forwards_and_two_backward_products() {
        // 4-64-64-2: 256 + 4096 + 128 = 4480 MACs per forward; 5·4480 − 256 per sample.
        let macs = mlp_layer_macs(&[4, 64, 64, 2]);
        assert_eq!(macs, vec![256, 4096, 128]);
        assert_eq!(double_dqn_update_flops(&macs, 64), 2.0 * 64.0 * 22_144.0);
    }
}
