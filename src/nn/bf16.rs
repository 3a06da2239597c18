//! bfloat16 arithmetic for the CNN: `agent.precision = "bf16"`.
//!
//! What it means (the choice PyTorch's CPU autocast makes for convolutions and linear
//! layers): every operand of a product, the weights and biases, the network's input, the
//! hidden activations and, in the backward pass, each layer's output gradient, is rounded
//! to bfloat16 (8 bits of mantissa, round to nearest, ties to even), and the products are
//! summed in f32. The parameters, Adam's state and the loss stay f32 ("master weights").
//! One difference from autocast: the network's last layer hands back its f32 sums, where
//! autocast rounds the Q-values to bf16 too (that costs the TD target its resolution and
//! saves nothing).
//!
//! How: a bf16 × bf16 product is exact in f32 (8 + 8 bits of mantissa fit in 24), so the
//! f32 kernels on operands rounded here compute exactly "bf16 inputs, f32 accumulation";
//! [`round`] is the software reference of the rounding and is checked against the CPU's
//! own conversion (`vcvtneps2bf16`) where the CPU has AVX512-BF16. The option therefore
//! runs on every CPU, with the same bits wherever the f32 kernels give the same bits.

/// The precision of a network's products.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32 operands and sums.
    #[default]
    F32,
    /// bfloat16 operands, f32 sums.
    Bf16,
}

/// `x` rounded to the nearest bfloat16 (ties to even), as an f32; NaN stays NaN (quiet),
/// ±∞ stays, values past bf16's largest finite one round to ±∞. Denormals are rounded like
/// any other value (no flush to zero), as PyTorch's `c10::BFloat16` does.
pub fn round(x: f32) -> f32 {
    let b = x.to_bits();
    if x.is_nan() {
        // Keep the sign and set the quiet bit, so truncation cannot make it ∞.
        return f32::from_bits((b | 0x0040_0000) & 0xFFFF_0000);
    }
    let r = b.wrapping_add(0x7FFF + ((b >> 16) & 1));
    f32::from_bits(r & 0xFFFF_0000)
}

/// Rounds every element of `xs` to bfloat16 in place (see [`round`]).
pub fn round_slice<T: super::Real>(xs: &mut [T]) {
    if let Some(v) = T::f32s_mut(xs) {
        for x in v {
            *x = round(*x);
        }
        return;
    }
    for x in xs {
        let r = x.to_f32().map_or(f32::NAN, round);
        *x = T::from(r).unwrap_or_else(T::zero);
    }
}

/// Whether this CPU converts to bf16 in hardware (AVX512-BF16).
pub fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512bf16") {
        return true;
    }
    false
}

/// The CPU's own rounding of 16 values (`vcvtneps2bf16`), widened back to f32; `None`
/// where the CPU lacks AVX512-BF16. Used to check [`round`].
pub fn cpu_round16(x: &[f32; 16]) -> Option<[f32; 16]> {
    #[cfg(target_arch = "x86_64")]
    if cpu_has_bf16() {
        // SAFETY: the CPU has AVX512-BF16 (and so AVX-512F), checked just above; the loads
        // and stores are of 16-float arrays and 16 u16s.
        return Some(unsafe { x86::round16(x) });
    }
    let _ = x;
    None
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f,avx512bf16")]
    pub(super) unsafe fn round16(x: &[f32; 16]) -> [f32; 16] {
        // SAFETY: 16 floats read, 16 u16 written, from and into local arrays.
        unsafe {
            let h: __m256bh = _mm512_cvtneps_pbh(_mm512_loadu_ps(x.as_ptr()));
            let mut bits = [0u16; 16];
            _mm256_storeu_si256(
                bits.as_mut_ptr().cast(),
                std::mem::transmute::<__m256bh, __m256i>(h),
            );
            bits.map(|b| f32::from_bits(u32::from(b) << 16))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_with_ties_to_even() {
        // 1 + 2⁻⁸ is halfway between 1 and 1 + 2⁻⁷: even (1). 1 + 3·2⁻⁸ is halfway between
        // 1 + 2⁻⁷ and 1 + 2⁻⁶: even (1 + 2⁻⁶). Just above a half rounds up.
        let h = 2f32.powi(-8);
        assert_eq!(round(1.0 + h), 1.0);
        assert_eq!(round(1.0 + 3.0 * h), 1.0 + 4.0 * h);
        assert_eq!(round(1.0 + h + 2f32.powi(-20)), 1.0 + 2.0 * h);
        assert_eq!(round(-(1.0 + 3.0 * h)), -(1.0 + 4.0 * h));
        // 1/255 = 2⁻⁸ · 1.00392…: 7 bits of fraction hold 128.502/128, which rounds up.
        assert_eq!(round(1.0 / 255.0), 129.0 / 32768.0);
        assert_eq!(round(f32::INFINITY), f32::INFINITY);
        assert_eq!(round(f32::MAX), f32::INFINITY);
        assert_eq!(round(-0.0).to_bits(), (-0.0f32).to_bits());
        assert!(round(f32::NAN).is_nan());
        // A NaN whose payload sits only in the low bits must not truncate to ∞.
        assert!(round(f32::from_bits(0x7F80_0001)).is_nan());
        // Already bf16: unchanged.
        for v in [0.5f32, -3.0, 1.0 + 2.0 * h, 2f32.powi(-126)] {
            assert_eq!(round(v), v);
        }
    }

    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512bf16")),
        ignore = "needs a build for a CPU with AVX512-BF16 (target-cpu=native on one)"
    )]
    fn rounding_matches_the_cpus_own_conversion() {
        assert!(cpu_has_bf16(), "built for AVX512-BF16, so this CPU has it");
        // Normal numbers of every exponent and sign, ties, and just off the ties (the
        // instruction flushes denormal inputs to zero, so those are left out).
        let mut rng = crate::rng::Rng::new(7);
        let mut checked = 0;
        for round_no in 0..20_000u32 {
            let mut x = [0f32; 16];
            for (i, v) in x.iter_mut().enumerate() {
                let bits = rng.next_u64() as u32;
                let bits = match (round_no + i as u32) % 4 {
                    0 => (bits & 0xFFFF_0000) | 0x8000, // a tie
                    1 => (bits & 0xFFFF_0000) | 0x8001, // just above a tie
                    2 => (bits & 0xFFFF_0000) | 0x7FFF, // just below a tie
                    _ => bits,
                };
                let f = f32::from_bits(bits);
                *v = if f.is_normal() { f } else { 1.5 };
            }
            let hw = cpu_round16(&x).expect("the CPU has AVX512-BF16");
            for (v, h) in x.iter().zip(&hw) {
                assert_eq!(
                    round(*v).to_bits(),
                    h.to_bits(),
                    "{v:e} ({:#x})",
                    v.to_bits()
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 320_000);
    }

    #[test]
    fn slices_round_in_f32_and_f64_alike() {
        let xs: Vec<f32> = (0..100).map(|i| (i as f32 * 0.731).sin() * 3.0).collect();
        let mut a = xs.clone();
        round_slice(&mut a);
        let mut b: Vec<f64> = xs.iter().map(|&v| f64::from(v)).collect();
        round_slice(&mut b);
        for ((x, a), b) in xs.iter().zip(&a).zip(&b) {
            assert_eq!(*a, round(*x));
            assert_eq!(*b, f64::from(round(*x)));
            assert!((a - x).abs() <= x.abs() * 2f32.powi(-8));
        }
    }
}
