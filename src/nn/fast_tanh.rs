//! tanh over f32 slices, branch-free so the compiler vectorises it: Cephes's `tanhf`
//! (an odd polynomial below |x| = 0.625, 1 − 2/(e^{2|x|} + 1) above) over Cephes's `expf`
//! polynomial, its exponent found by the 1.5·2²³ rounding trick.
//!
//! Why our own: libm's `tanhf` (through `expm1f`) was 71 % of a PPO step on CartPole with
//! SB3's 64-64 tanh networks (`perf record` of `maces bench --only ppo`); it is scalar
//! and branchy. This one stays within 2 ulp of it (checked against f64 in the tests),
//! uses plain multiplies and adds (no fused operations, so every machine gives the same
//! bits) and handles ±0, large |x| and NaN.

/// e^x for x in [−88, 88] (Cephes `expf`: x = n·ln 2 + r, a degree-6 polynomial in r).
#[inline(always)]
fn exp_poly(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    let x = x.clamp(-87.0, 88.0);
    // n = round(x·log₂e) without a libm call or a (scalar, saturating) float-to-int cast:
    // adding 1.5·2²³ leaves n in the low bits of the sum.
    const MAGIC: f32 = 12_582_912.0;
    let t = x * LOG2E + MAGIC;
    let nf = t - MAGIC;
    let n = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let r = x - nf * 0.693_359_4 - nf * -2.121_944_4e-4;
    let z = r * r;
    let mut y = 1.987_569_1e-4f32;
    y = y * r + 1.398_199_9e-3;
    y = y * r + 8.333_452e-3;
    y = y * r + 4.166_579_6e-2;
    y = y * r + 1.666_666_5e-1;
    y = y * r + 5e-1;
    y = y * z + r + 1.0;
    y * f32::from_bits((n.wrapping_add(127) as u32) << 23)
}

/// tanh(x), within 2 ulp of the correctly rounded value.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let a = x.abs();
    // |x| < 0.625: x + x³·P(x²).
    let z = x * x;
    let mut p = -5.704_988_7e-3f32;
    p = p * z + 2.063_909e-2;
    p = p * z - 5.373_971_6e-2;
    p = p * z + 1.333_144_2e-1;
    p = p * z - 3.333_328e-1;
    // x's sign keeps −0 as −0 (x + x³·P(x²) alone would give +0).
    let small = (p * z * x + x).copysign(x);
    // |x| ≥ 0.625: 1 − 2/(e^{2|x|} + 1), with x's sign; NaN goes through `exp_poly`'s
    // clamp as NaN. No select back to x itself: LLVM turns `if c { x } else { y }` into a
    // masked store of y, which is slow on AMD (`vmaskmovps`: 27 % of a PPO step).
    let e = exp_poly(a + a);
    let big = (1.0 - 2.0 / (e + 1.0)).copysign(x);
    if a < 0.625 { small } else { big }
}

/// Every element of `v` replaced by its tanh.
pub fn tanh_in_place(v: &mut [f32]) {
    for x in v.iter_mut() {
        *x = tanh_f32(*x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite f32s of one sign.
    fn ulps(a: f32, b: f32) -> u32 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
    }

    #[test]
    fn within_two_ulp_of_the_rounded_f64_tanh_everywhere() {
        let mut worst = 0;
        let mut x = -12.0f32;
        while x < 12.0 {
            let want = (x as f64).tanh() as f32;
            let got = tanh_f32(x);
            assert_eq!(
                got.is_sign_negative(),
                want.is_sign_negative() || want == 0.0,
                "{x}"
            );
            worst = worst.max(ulps(got, want));
            x += 1.7e-4;
        }
        assert!(worst <= 2, "worst error {worst} ulp");
        for x in [1e-30f32, 1e-8, 3e-4, 0.6249, 0.625, 0.6251] {
            assert!(ulps(tanh_f32(x), (x as f64).tanh() as f32) <= 2, "{x}");
            assert!(ulps(tanh_f32(-x), (-x as f64).tanh() as f32) <= 2, "-{x}");
        }
    }

    #[test]
    fn edges_are_exact() {
        assert_eq!(tanh_f32(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh_f32(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh_f32(50.0), 1.0);
        assert_eq!(tanh_f32(-1e30), -1.0);
        assert_eq!(tanh_f32(f32::INFINITY), 1.0);
        assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
        assert!(tanh_f32(f32::NAN).is_nan());
    }
}
