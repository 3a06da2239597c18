//! AVX-512 kernels for the CNN's shifted-window products (forward and input gradient).
//!
//! One output row is a weighted sum of input rows read at given offsets ("taps"):
//! `y[r][j] = Σ_k w(r, k) · x[offs[k] + j]`. A convolution in space-to-depth form is such a
//! sum over `kb² · c·s²` taps (kernel offset × input channel), and its input gradient is one
//! over `kb² · cout` taps of the output gradient read backwards. A tile keeps 8 rows × 3
//! vectors of 16 positions in 24 registers for the whole tap loop: each tap is 3 loads and 8
//! broadcasts for 24 fused multiply-adds, the weights are packed once per pass, and the output
//! is written once, where the gemm path packs the weights on every (sample, kernel offset)
//! call and reads and writes the output again for each offset.
//!
//! A tap's 3 position vectors start wherever the tap's offset falls, so in the
//! space-to-depth layout (planes of 441, 100 and 81 values, rows of 21, 10 and 9) nearly
//! every one straddles two cache lines and costs two loads: 14 load slots per 24 FMAs. A
//! matrix of a multiple of 64 rows (the Nature net's 64-channel layers forward, and the
//! input gradients of its 128- and 64-channel inputs) runs through channel-wide tiles
//! instead: 4 vectors of 16 rows × 6 positions, each tap's 64 weights in 4 loads from a
//! packed block that starts on a cache line, its inputs in 6 broadcasts: 10 load slots, none
//! split. On those four shapes (one thread, 60 interleaved rounds in one process, run twice)
//! they ran 6–17 % faster than the position tiles (medians 46.0–52.6 → 50.7–58.4 GFLOP/s).
//!
//! Why hand-written (issue 14): on the Nature net's three layers (128 samples, one thread,
//! fifteen interleaved rounds, best round) gemm took 13.2 / 10.6 / 7.5 ms and this kernel
//! 9.2 / 9.5 / 6.0 ms. The same loop written portably (`[f32; 16]` arrays and `mul_add`)
//! ran at 0.7–33 GFLOP/s: LLVM does not keep it in zmm registers. So the kernel uses
//! `std::arch` behind runtime detection, for f32 only; without AVX-512F (or in f64) the CNN
//! uses gemm. Every output is summed in tap order with one FMA per product, so results do
//! not depend on the tile sizes; they differ from the gemm path in the last bits.
//!
//! bf16 (`agent.precision = "bf16"`, issue 34): where the CPU has AVX512-BF16 the same
//! tiles run on 32-bit lanes that each hold a pair of bf16 values, one `vdpbf16ps` per
//! pair of taps (pairs of input channels forward, of output channels for the input
//! gradient, of positions for the weight gradient): the tile code is generic over its
//! multiply-add ([`x86::Madd`]) and the weight-gradient input ([`x86::TapInput`]), so the
//! f32 instantiation is the code it was (bit-identical, same speed: `--only cnn-nature
//! --no-peer`, three alternating runs against the binary before, 80.0–81.6 vs 80.6–82.5
//! ms). Measured on the Nature update, AMD EPYC with AVX512-BF16 (`--only cnn-nature-bf16
//! --no-peer`): the software path (f32 kernels on rounded operands) 84–98 ms, forward pairs
//! 70–72 ms, all three products 63–64 ms.

/// Proof that the CPU runs AVX-512F; only [`Avx512::detect`] makes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Avx512(());

impl Avx512 {
    /// The proof, when this CPU has AVX-512F.
    pub(super) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Some(Avx512(()));
        }
        None
    }
}

/// Proof that the CPU runs AVX-512F and AVX512-BF16; only [`Avx512Bf16::detect`] makes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Avx512Bf16(());

impl Avx512Bf16 {
    /// The proof, when this CPU has AVX-512F and AVX512-BF16.
    pub(super) fn detect() -> Option<Self> {
        Avx512::detect()
            .filter(|_| super::bf16::cpu_has_bf16())
            .map(|_| Avx512Bf16(()))
    }
}

/// Rows per block of the packed weights (and per tile).
const ROWS: usize = 8;

/// Rows per block of a matrix with a multiple of this many rows: such a matrix runs through
/// the channel-wide tiles (4 vectors of rows × 6 positions).
const WIDE: usize = 64;

/// Positions per channel-wide tile.
const WIDE_POS: usize = 6;

/// Whether a `rows`-row matrix runs through the channel-wide tiles.
fn is_wide(rows: usize) -> bool {
    rows.is_multiple_of(WIDE)
}

/// Where weight (row `r`, tap `k`) of a `rows × taps` matrix lies in the packed layout:
/// blocks of [`ROWS`] rows (the last one may be shorter), or of [`WIDE`] rows when the rows
/// are a multiple of it, each stored `[tap][row]`.
pub(super) fn packed_index(r: usize, k: usize, rows: usize, taps: usize) -> usize {
    let block = if is_wide(rows) { WIDE } else { ROWS };
    let r0 = r - r % block;
    let h = block.min(rows - r0);
    r0 * taps + k * h + (r - r0)
}

/// `y[r·ys + j] = Σ_k w(r, k) · x[offs[k] + j]` for `r < rows`, `j < n`, with `w` packed as
/// [`packed_index`] says; summed in tap order, one fused multiply-add per product.
pub(super) fn correlate(
    cpu: Avx512,
    w: &[f32],
    x: &[f32],
    offs: &[usize],
    y: &mut [f32],
    (rows, n, ys): (usize, usize, usize),
) {
    if rows == 0 || n == 0 {
        return;
    }
    check_correlate((w.len(), x.len(), y.len()), offs, (rows, n, ys));
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX-512F, the only feature `run` enables. The asserts above keep
    // every access in bounds: `run` reads `w[..rows·taps]`, `x[off + j]` for each tap and
    // `j < n` (the last vector of a row through a mask that loads no lane at or past `n`, and
    // whose first lane is in bounds), and writes `y[r·ys + j]` for `r < rows`, `j < n` the
    // same way; `y` is borrowed mutably, so it aliases neither `w` nor `x`.
    unsafe {
        if is_wide(rows) {
            x86::run_wide_f32(w.as_ptr(), x.as_ptr(), offs, y.as_mut_ptr(), (rows, n, ys))
        } else {
            x86::run_f32(w.as_ptr(), x.as_ptr(), offs, y.as_mut_ptr(), (rows, n, ys))
        }
    }
}

/// The bounds [`correlate`] and [`correlate_bf16`] check: `ys ≥ n`, the output rows inside
/// `y`, `rows × taps` weights, every tap's `n` inputs inside `x`.
fn check_correlate(
    (w, x, y): (usize, usize, usize),
    offs: &[usize],
    (rows, n, ys): (usize, usize, usize),
) {
    assert!(
        ys >= n,
        "correlate: output rows of {n} overlap at stride {ys}"
    );
    assert!(
        (rows - 1) * ys + n <= y,
        "correlate: {rows} rows of {n} leave an output of {y}"
    );
    assert!(w >= rows * offs.len(), "correlate: weights too short");
    if let Some(&max) = offs.iter().max() {
        assert!(max + n <= x, "correlate: a tap reads past the input");
    }
}

/// [`correlate`] on bf16 pairs: each "tap" of `offs` is two taps, each element of `w` and `x`
/// a pair of bf16 values (the first tap's in the low 16 bits), and a pair's two products
/// are added by one `vdpbf16ps` in f32. `w` is packed as [`packed_index`] says with
/// `offs.len()` pair taps.
pub(super) fn correlate_bf16(
    cpu: Avx512Bf16,
    w: &[u32],
    x: &[u32],
    offs: &[usize],
    y: &mut [f32],
    (rows, n, ys): (usize, usize, usize),
) {
    if rows == 0 || n == 0 {
        return;
    }
    check_correlate((w.len(), x.len(), y.len()), offs, (rows, n, ys));
    let _ = cpu;
    let (w, x) = (w.as_ptr().cast::<f32>(), x.as_ptr().cast::<f32>());
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX-512F and AVX512-BF16, the features the `_bf16` runs enable;
    // the bounds are those of `correlate` (checked above), in 32-bit elements: u32 and f32
    // have the same size and the kernels only move the pairs' bits into vectors.
    unsafe {
        if is_wide(rows) {
            x86::run_wide_bf16(w, x, offs, y.as_mut_ptr(), (rows, n, ys))
        } else {
            x86::run_bf16(w, x, offs, y.as_mut_ptr(), (rows, n, ys))
        }
    }
}

/// `out[t·cols + c] += Σ_{j<n} x[offs[t] + j] · g[j·cols + c]` for every tap `t` and
/// `c < cols` (a convolution's weight gradient, `g` the output gradient position-major);
/// each element continues from its value in `out` in position order, one fused
/// multiply-add per product.
pub(super) fn accumulate_taps(
    cpu: Avx512,
    x: &[f32],
    offs: &[usize],
    g: &[f32],
    out: &mut [f32],
    (n, cols): (usize, usize),
) {
    if n == 0 || cols == 0 || offs.is_empty() {
        return;
    }
    assert!(
        out.len() >= offs.len() * cols,
        "accumulate_taps: output too short"
    );
    assert!(g.len() >= n * cols, "accumulate_taps: gradient too short");
    if let Some(&max) = offs.iter().max() {
        assert!(
            max + n <= x.len(),
            "accumulate_taps: a tap reads past the input"
        );
    }
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX-512F, the only feature `run_taps` enables. The asserts above
    // keep every access in bounds: it reads `x[off + j]` for each tap and `j < n`,
    // `g[j·cols + c]` and `out[t·cols + c]` for `c < cols` (the last vector of a row through a
    // mask that touches no lane at or past `cols`, and whose first lane is in bounds), and
    // writes only those `out` elements; `out` is borrowed mutably, so it aliases nothing.
    unsafe {
        x86::run_taps_f32(x.as_ptr(), offs, g.as_ptr(), out.as_mut_ptr(), (n, cols))
    }
}

/// [`accumulate_taps`] on bf16 pairs of positions: `out[t·cols + c] += Σ_{i<n2}
/// x[offs[t] + 2i]·g₀ + x[offs[t] + 2i + 1]·g₁` with `(g₀, g₁)` the pair `g[i·cols + c]`
/// (the even position in the low 16 bits), `x` bf16 values; one `vdpbf16ps` per pair.
pub(super) fn accumulate_taps_bf16(
    cpu: Avx512Bf16,
    x: &[u16],
    offs: &[usize],
    g: &[u32],
    out: &mut [f32],
    (n2, cols): (usize, usize),
) {
    if n2 == 0 || cols == 0 || offs.is_empty() {
        return;
    }
    assert!(
        out.len() >= offs.len() * cols,
        "accumulate_taps_bf16: output too short"
    );
    assert!(
        g.len() >= n2 * cols,
        "accumulate_taps_bf16: gradient too short"
    );
    if let Some(&max) = offs.iter().max() {
        assert!(
            max + 2 * n2 <= x.len(),
            "accumulate_taps_bf16: a tap reads past the input"
        );
    }
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX-512F and AVX512-BF16, the features `run_taps_bf16` enables.
    // The asserts above keep every access in bounds as for `accumulate_taps`, a pair of
    // positions being one 32-bit element of `g` and two u16 of `x` (read unaligned).
    unsafe {
        x86::run_taps_bf16(
            x.as_ptr(),
            offs,
            g.as_ptr().cast::<f32>(),
            out.as_mut_ptr(),
            (n2, cols),
        )
    }
}

/// `next[to + i] = max(map[src + i·step] + bias[ch], 0)` for `i < len` and every span
/// `[ch, src, to, len]` (`len` 1 to 16): a conv layer's bias and ReLU while its output is
/// scattered into the next layer's input, one gather (or masked load) and one masked store
/// per span where the element pairs cost two index loads and a store per element. The same
/// f32 add and `max` as the scalar loop, so the same values.
pub(super) fn scatter_bias_relu(
    cpu: Avx512,
    map: &[f32],
    next: &mut [f32],
    (spans, step): (&[[u32; 4]], usize),
    bias: &[f32],
) {
    for &[ch, src, to, len] in spans {
        let (src, to, len) = (src as usize, to as usize, len as usize);
        assert!(
            (1..=16).contains(&len) && (ch as usize) < bias.len(),
            "scatter_bias_relu: span of {len} elements, channel {ch}"
        );
        assert!(
            src + (len - 1) * step < map.len() && to + len <= next.len(),
            "scatter_bias_relu: a span reads or writes out of bounds"
        );
    }
    assert!(
        15 * step <= i32::MAX as usize,
        "scatter_bias_relu: step {step} too large"
    );
    let _ = cpu;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `cpu` proves AVX-512F, the only feature `scatter_spans` enables. The asserts
    // above keep every access in bounds: a span reads `map[src + i·step]` and writes
    // `next[to + i]` only for the `len` lanes of its mask, and reads `bias[ch]`; `next` is
    // borrowed mutably, so it aliases neither `map` nor `bias`.
    unsafe {
        x86::scatter_spans(map.as_ptr(), next.as_mut_ptr(), spans, step, bias.as_ptr())
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{ROWS, WIDE, WIDE_POS};
    use std::arch::x86_64::*;

    /// One lane's multiply-add of the correlate kernels: `acc + a·b` per f32 lane, or per
    /// pair of bf16 lanes `acc + a₀b₀ + a₁b₁`.
    pub(super) trait Madd {
        /// `acc + a · b` in this kernel's arithmetic.
        ///
        /// # Safety
        /// The CPU must have the instructions (AVX-512F; for pairs AVX512-BF16 too).
        unsafe fn madd(acc: __m512, a: __m512, b: __m512) -> __m512;
    }

    /// f32 lanes, one fused multiply-add.
    pub(super) struct F32;
    impl Madd for F32 {
        #[inline(always)]
        unsafe fn madd(acc: __m512, a: __m512, b: __m512) -> __m512 {
            // SAFETY: the caller's promise of AVX-512F.
            unsafe { _mm512_fmadd_ps(b, a, acc) }
        }
    }

    /// bf16 pairs in 32-bit lanes, one `vdpbf16ps`.
    pub(super) struct Bf16Pairs;
    impl Madd for Bf16Pairs {
        #[inline(always)]
        unsafe fn madd(acc: __m512, a: __m512, b: __m512) -> __m512 {
            // SAFETY: the caller's promise of AVX512-BF16; the transmutes only rename the
            // 512 bits.
            unsafe {
                _mm512_dpbf16_ps(
                    acc,
                    std::mem::transmute::<__m512, __m512bh>(a),
                    std::mem::transmute::<__m512, __m512bh>(b),
                )
            }
        }
    }

    /// Entry points that enable a kernel's features and run its generic body (inlined
    /// there): `name(args) = body::<M>(args)` under `#[target_feature(enable = features)]`.
    macro_rules! entry {
        ($(#[doc = $doc:literal] $name:ident = $body:ident::<$m:ty>, $features:literal,
           ($($arg:ident: $ty:ty),*);)*) => {$(
            #[doc = $doc]
            #[target_feature(enable = $features)]
            pub(super) unsafe fn $name($($arg: $ty),*) {
                // SAFETY: forwarded; this function enables the features `$m` needs.
                unsafe { $body::<$m>($($arg),*) }
            }
        )*};
    }

    entry! {
        /// See [`super::correlate`]: f32.
        run_f32 = run::<F32>, "avx512f",
            (w: *const f32, x: *const f32, offs: &[usize], y: *mut f32, dims: (usize, usize, usize));
        /// See [`super::correlate`]: f32, channel-wide tiles.
        run_wide_f32 = run_wide::<F32>, "avx512f",
            (w: *const f32, x: *const f32, offs: &[usize], y: *mut f32, dims: (usize, usize, usize));
        /// See [`super::correlate_bf16`].
        run_bf16 = run::<Bf16Pairs>, "avx512f,avx512bf16",
            (w: *const f32, x: *const f32, offs: &[usize], y: *mut f32, dims: (usize, usize, usize));
        /// See [`super::correlate_bf16`]: channel-wide tiles.
        run_wide_bf16 = run_wide::<Bf16Pairs>, "avx512f,avx512bf16",
            (w: *const f32, x: *const f32, offs: &[usize], y: *mut f32, dims: (usize, usize, usize));
        /// See [`super::accumulate_taps`]: f32.
        run_taps_f32 = run_taps::<F32>, "avx512f",
            (x: *const f32, offs: &[usize], g: *const f32, out: *mut f32, dims: (usize, usize));
        /// See [`super::accumulate_taps_bf16`].
        run_taps_bf16 = run_taps::<Bf16Pairs>, "avx512f,avx512bf16",
            (x: *const u16, offs: &[usize], g: *const f32, out: *mut f32, dims: (usize, usize));
    }

    /// The first `n` (at most 16) lanes.
    fn lane_mask(n: u32) -> u16 {
        if n >= 16 { u16::MAX } else { (1u16 << n) - 1 }
    }

    /// See [`super::scatter_bias_relu`]; raw pointers whose bounds the caller checked.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn scatter_spans(
        map: *const f32,
        next: *mut f32,
        spans: &[[u32; 4]],
        step: usize,
        bias: *const f32,
    ) {
        let lanes = _mm512_mullo_epi32(
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            _mm512_set1_epi32(step as i32),
        );
        let evens = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
        let zero = _mm512_setzero_ps();
        for &[ch, src, to, len] in spans {
            let mask = lane_mask(len);
            // SAFETY: the span's values only (masked lanes read nothing), as
            // `scatter_bias_relu` checked.
            unsafe {
                let from = map.add(src as usize);
                let v = match step {
                    1 => _mm512_maskz_loadu_ps(mask, from),
                    2 => {
                        // The span covers 2·len − 1 values: two masked loads, then the even
                        // ones picked out by one permute (a gather was half of this loop).
                        let n = 2 * len - 1;
                        let lo = _mm512_maskz_loadu_ps(lane_mask(n.min(16)), from);
                        let hi =
                            _mm512_maskz_loadu_ps(lane_mask(n.saturating_sub(16)), from.add(16));
                        _mm512_permutex2var_ps(lo, evens, hi)
                    }
                    _ => _mm512_mask_i32gather_ps::<4>(zero, mask, lanes, from),
                };
                let b = _mm512_set1_ps(*bias.add(ch as usize));
                let r = _mm512_max_ps(_mm512_add_ps(v, b), zero);
                _mm512_mask_storeu_ps(next.add(to as usize), mask, r);
            }
        }
    }

    /// Vectors of 16 positions per tile.
    const VECS: usize = 3;

    /// `n` lanes cut into vectors of 16, grouped into as few tiles of at most `max` vectors
    /// as possible, as even as possible (27 vectors by 3: nine of 3; 7: 3, 2, 2; 4: 2, 2 —
    /// a one-vector tile does 8 multiply-adds for 8 broadcasts and 2 loads and stalls on
    /// loads): each tile's first vector, its vector count, and the lanes of its last vector.
    fn even_tiles(n: usize, max: usize) -> impl Iterator<Item = (usize, usize, u16)> {
        let nv = n.div_ceil(16);
        let tail: u16 = match n % 16 {
            0 => u16::MAX,
            r => (1u16 << r) - 1,
        };
        let tiles = nv.div_ceil(max);
        (0..tiles).scan(0, move |first, t| {
            let v = nv / tiles + usize::from(t < nv % tiles);
            let at = *first;
            *first += v;
            let mask = if at + v == nv { tail } else { u16::MAX };
            Some((at, v, mask))
        })
    }

    /// See [`super::correlate`]; raw pointers whose bounds the caller checked, inlined into
    /// a `run_…` that enables `M`'s features.
    #[inline(always)]
    unsafe fn run<M: Madd>(
        w: *const f32,
        x: *const f32,
        offs: &[usize],
        y: *mut f32,
        (rows, n, ys): (usize, usize, usize),
    ) {
        let taps = offs.len();
        for (j, v, mask) in even_tiles(n, VECS) {
            let mut r0 = 0;
            while r0 < rows {
                let h = ROWS.min(rows - r0);
                // SAFETY: in bounds as `correlate` checked (block `r0` of the packed weights,
                // positions from 16·j, rows from r0).
                unsafe {
                    let t = Tile::at((w, x, y), (taps, ys), (r0, 16 * j), mask);
                    dispatch::<M>(t, offs, h, v);
                }
                r0 += h;
            }
        }
    }

    /// See [`super::correlate`] for a multiple of [`WIDE`] rows: tiles of 64 rows (4
    /// vectors, their weights loaded per tap in 4 loads, aligned when `w` is) × 6 positions
    /// (6 broadcasts), so no tap's input is read by a vector load that straddles two cache
    /// lines as the position tiles' loads do at every unaligned tap. Inlined into a
    /// `run_wide_…` that enables `M`'s features.
    #[inline(always)]
    unsafe fn run_wide<M: Madd>(
        w: *const f32,
        x: *const f32,
        offs: &[usize],
        y: *mut f32,
        (rows, n, ys): (usize, usize, usize),
    ) {
        let taps = offs.len();
        for r0 in (0..rows).step_by(WIDE) {
            let mut j = 0;
            while j < n {
                let p = WIDE_POS.min(n - j);
                // SAFETY: in bounds as `correlate` checked (block `r0` of the packed weights,
                // positions j..j + p < n, rows from r0).
                unsafe {
                    let t = Tile::at((w, x, y), (taps, ys), (r0, j), 0);
                    match p {
                        6 => wide_tile::<6, M>(t, offs),
                        5 => wide_tile::<5, M>(t, offs),
                        4 => wide_tile::<4, M>(t, offs),
                        3 => wide_tile::<3, M>(t, offs),
                        2 => wide_tile::<2, M>(t, offs),
                        _ => wide_tile::<1, M>(t, offs),
                    }
                }
                j += p;
            }
        }
    }

    /// 64 rows × `P` positions of outputs, accumulated in registers over every tap.
    #[inline(always)]
    unsafe fn wide_tile<const P: usize, M: Madd>(t: Tile, offs: &[usize]) {
        const V: usize = WIDE / 16;
        // SAFETY: inlined into a function that enables AVX-512F.
        let mut acc = [[unsafe { _mm512_setzero_ps() }; P]; V];
        let mut w = t.w;
        for &off in offs {
            // SAFETY: tap `off` from the tile's first position plus p < P, and the tap's 64
            // packed weights, as `run_wide` guarantees.
            unsafe {
                let xp = t.x.add(off);
                let wv: [__m512; V] = std::array::from_fn(|v| _mm512_loadu_ps(w.add(16 * v)));
                for p in 0..P {
                    let b = _mm512_set1_ps(*xp.add(p));
                    for (a, wv) in acc.iter_mut().zip(&wv) {
                        a[p] = M::madd(a[p], *wv, b);
                    }
                }
                w = w.add(WIDE);
            }
        }
        // Rows are the lanes: write each row's P positions through a small transpose.
        let mut lanes = [[0.0f32; 16]; P];
        for (v, acc) in acc.iter().enumerate() {
            for (p, a) in acc.iter().enumerate() {
                // SAFETY: a 16-float local array.
                unsafe { _mm512_storeu_ps(lanes[p].as_mut_ptr(), *a) };
            }
            for l in 0..16 {
                // SAFETY: row 16·v + l of the tile's 64, positions p < P, as `run_wide`
                // guarantees.
                unsafe {
                    let yp = t.y.add((16 * v + l) * t.ys);
                    for (p, lane) in lanes.iter().enumerate() {
                        *yp.add(p) = lane[l];
                    }
                }
            }
        }
    }

    /// Multiply-add accumulators of a weight-gradient tile (taps × column vectors).
    const TAP_ACC: usize = 24;

    /// The input side of a weight-gradient tile: one tap's input at a step, broadcast.
    pub(super) trait TapInput: Madd {
        /// The input's element type.
        type X;
        /// Input `j` of the row at `row` in every lane (for pairs: elements 2j and 2j + 1).
        ///
        /// # Safety
        /// The element(s) must be readable, and the CPU must have the instructions.
        unsafe fn broadcast(row: *const Self::X, j: usize) -> __m512;
    }
    impl TapInput for F32 {
        type X = f32;
        #[inline(always)]
        unsafe fn broadcast(row: *const f32, j: usize) -> __m512 {
            // SAFETY: the caller's promise.
            unsafe { _mm512_set1_ps(*row.add(j)) }
        }
    }
    impl TapInput for Bf16Pairs {
        type X = u16;
        #[inline(always)]
        unsafe fn broadcast(row: *const u16, j: usize) -> __m512 {
            // SAFETY: the caller's promise: two u16 from 2j on, read as one unaligned i32.
            unsafe {
                let pair = row.add(2 * j).cast::<i32>().read_unaligned();
                _mm512_castsi512_ps(_mm512_set1_epi32(pair))
            }
        }
    }

    /// See [`super::accumulate_taps`]; raw pointers whose bounds the caller checked, inlined
    /// into a `run_taps_…` that enables `M`'s features.
    #[inline(always)]
    unsafe fn run_taps<M: TapInput>(
        x: *const M::X,
        offs: &[usize],
        g: *const f32,
        out: *mut f32,
        (n, cols): (usize, usize),
    ) {
        // Column tiles of at most 4 vectors, as even as possible; then as many taps as keep
        // 24 accumulators (4 vectors: 6 taps; 2 vectors: 12).
        for (c, v, mask) in even_tiles(cols, 4) {
            let h = TAP_ACC / v;
            for (i, taps) in offs.chunks(h).enumerate() {
                // SAFETY: in bounds as `accumulate_taps` checked (taps from i·h, columns from
                // 16·c).
                unsafe {
                    let t = TapTile {
                        x,
                        g: g.add(16 * c),
                        out: out.add(i * h * cols + 16 * c),
                        cols,
                        n,
                        mask,
                    };
                    match v {
                        1 => tap_tile::<24, 1, M>(t, taps),
                        2 => tap_tile::<12, 2, M>(t, taps),
                        3 => tap_tile::<8, 3, M>(t, taps),
                        _ => tap_tile::<6, 4, M>(t, taps),
                    }
                }
            }
        }
    }

    /// One weight-gradient tile's pointers: the input, its first gradient column, its first
    /// output element; the row length of both, the positions, the lanes of its last vector.
    #[derive(Clone, Copy)]
    struct TapTile<X> {
        x: *const X,
        g: *const f32,
        out: *mut f32,
        cols: usize,
        n: usize,
        mask: u16,
    }

    /// Up to `H` taps (`taps.len()`) × `V` column vectors, accumulated in registers over every
    /// position; missing taps repeat the last one and are not stored.
    #[inline(always)]
    unsafe fn tap_tile<const H: usize, const V: usize, M: TapInput>(
        t: TapTile<M::X>,
        taps: &[usize],
    ) {
        let hn = taps.len();
        let mut rows = [t.x; H];
        // SAFETY: inlined into a function that enables AVX-512F.
        let mut acc = [[unsafe { _mm512_setzero_ps() }; V]; H];
        // SAFETY: the taps' rows and the tile's output rows, as `run_taps` guarantees; the
        // last vector of a row touches only `mask`'s lanes.
        unsafe {
            for (h, row) in rows.iter_mut().enumerate() {
                *row = t.x.add(taps[h.min(hn - 1)]);
            }
            for (h, acc) in acc.iter_mut().enumerate().take(hn) {
                for (v, a) in acc.iter_mut().enumerate() {
                    let o = t.out.add(h * t.cols + 16 * v);
                    *a = if v + 1 < V {
                        _mm512_loadu_ps(o)
                    } else {
                        _mm512_maskz_loadu_ps(t.mask, o)
                    };
                }
            }
            for j in 0..t.n {
                let gp = t.g.add(j * t.cols);
                let mut gv = [_mm512_setzero_ps(); V];
                for (v, gv) in gv.iter_mut().enumerate() {
                    *gv = if v + 1 < V {
                        _mm512_loadu_ps(gp.add(16 * v))
                    } else {
                        _mm512_maskz_loadu_ps(t.mask, gp.add(16 * v))
                    };
                }
                for (acc, row) in acc.iter_mut().zip(&rows) {
                    let b = M::broadcast(*row, j);
                    for (a, gv) in acc.iter_mut().zip(&gv) {
                        *a = M::madd(*a, *gv, b);
                    }
                }
            }
            for (h, acc) in acc.iter().enumerate().take(hn) {
                for (v, a) in acc.iter().enumerate() {
                    let o = t.out.add(h * t.cols + 16 * v);
                    if v + 1 < V {
                        _mm512_storeu_ps(o, *a);
                    } else {
                        _mm512_mask_storeu_ps(o, t.mask, *a);
                    }
                }
            }
        }
    }

    /// One tile's pointers: packed weights of its row block, first input position, first
    /// output element; output row stride; the lanes of its last vector.
    #[derive(Clone, Copy)]
    struct Tile {
        w: *const f32,
        x: *const f32,
        y: *mut f32,
        ys: usize,
        mask: u16,
    }

    impl Tile {
        /// The tile of the row block from `r0` and the positions from `j` of a product of
        /// `taps` taps with output rows `ys` apart (`mask`: the lanes of its last vector).
        ///
        /// # Safety
        /// The block's packed weights, its input from `j` and its output must lie within
        /// the allocations `w`, `x` and `y` point into.
        unsafe fn at(
            (w, x, y): (*const f32, *const f32, *mut f32),
            (taps, ys): (usize, usize),
            (r0, j): (usize, usize),
            mask: u16,
        ) -> Tile {
            // SAFETY: the caller's promise.
            unsafe {
                Tile {
                    w: w.add(r0 * taps),
                    x: x.add(j),
                    y: y.add(r0 * ys + j),
                    ys,
                    mask,
                }
            }
        }
    }

    macro_rules! dispatch_tiles {
        ($t:expr, $offs:expr, $h:expr, $v:expr; $($hh:literal),*) => {
            match ($h, $v) {
                $(
                    ($hh, 1) => tile::<$hh, 1, M>($t, $offs),
                    ($hh, 2) => tile::<$hh, 2, M>($t, $offs),
                    ($hh, 3) => tile::<$hh, 3, M>($t, $offs),
                )*
                _ => unreachable!("tile sizes are at most {ROWS} rows and 3 vectors"),
            }
        };
    }

    /// The tile of `h` rows and `v` vectors.
    #[inline(always)]
    unsafe fn dispatch<M: Madd>(t: Tile, offs: &[usize], h: usize, v: usize) {
        // SAFETY: forwarded from `run`.
        unsafe { dispatch_tiles!(t, offs, h, v; 1, 2, 3, 4, 5, 6, 7, 8) }
    }

    /// `H` rows × `V` vectors of outputs, accumulated in registers over every tap.
    #[inline(always)]
    unsafe fn tile<const H: usize, const V: usize, M: Madd>(t: Tile, offs: &[usize]) {
        // SAFETY: inlined into a function that enables AVX-512F.
        let mut acc = [[unsafe { _mm512_setzero_ps() }; V]; H];
        let mut w = t.w;
        for &off in offs {
            // SAFETY: tap `off` from the tile's first position, as `run` guarantees; the last
            // vector loads only the lanes in `mask`.
            unsafe {
                let xp = t.x.add(off);
                let mut xv = [_mm512_setzero_ps(); V];
                for (v, xv) in xv.iter_mut().enumerate() {
                    *xv = if v + 1 < V {
                        _mm512_loadu_ps(xp.add(16 * v))
                    } else {
                        _mm512_maskz_loadu_ps(t.mask, xp.add(16 * v))
                    };
                }
                for (r, acc) in acc.iter_mut().enumerate() {
                    let b = _mm512_set1_ps(*w.add(r));
                    for (a, xv) in acc.iter_mut().zip(&xv) {
                        *a = M::madd(*a, *xv, b);
                    }
                }
                w = w.add(H);
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            for (v, a) in acc.iter().enumerate() {
                // SAFETY: row r of the tile, vector v; the last one stores only `mask`'s lanes.
                unsafe {
                    let yp = t.y.add(r * t.ys + 16 * v);
                    if v + 1 < V {
                        _mm512_storeu_ps(yp, *a);
                    } else {
                        _mm512_mask_storeu_ps(yp, t.mask, *a);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` input values in [−1, 1).
    fn inputs(n: usize) -> Vec<f32> {
        (0..n)
            .map(|i| ((i * 7919) % 1013) as f32 / 517.0 - 1.0)
            .collect()
    }

    /// `n` weight values in [−1.5, 1.5].
    fn weights(n: usize) -> Vec<f32> {
        (0..n)
            .map(|i| ((i * 104_729) % 997) as f32 / 331.0 - 1.5)
            .collect()
    }

    fn same_bits(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (i, (a, e)) in got.iter().zip(want).enumerate() {
            assert!(
                a.to_bits() == e.to_bits(),
                "{what}: element {i} is {a}, want {e}"
            );
        }
    }

    /// The sum written out plainly, in the same order.
    fn naive(
        w: &[f32],
        x: &[f32],
        offs: &[usize],
        (rows, n, ys): (usize, usize, usize),
    ) -> Vec<f32> {
        let mut y = vec![f32::NAN; (rows - 1) * ys + n];
        for r in 0..rows {
            for j in 0..n {
                let mut s = 0.0f32;
                for (k, &off) in offs.iter().enumerate() {
                    s = w[packed_index(r, k, rows, offs.len())].mul_add(x[off + j], s);
                }
                y[r * ys + j] = s;
            }
        }
        y
    }

    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512f")),
        ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
    )]
    fn every_tile_shape_and_tail_equals_the_plain_sum_bit_for_bit() {
        let cpu = Avx512::detect().expect("built for AVX-512F, so this CPU has it");
        // Rows 1..=19 cover full and short row blocks, 64 and 128 the channel-wide tiles
        // (with 300 taps); n covers whole, partial and several tiles of vectors (and of 6
        // positions); ys > n leaves gaps that must stay untouched.
        for rows in [1, 3, 8, 11, 19, 64, 128] {
            for (n, ys) in [
                (1, 1),
                (16, 16),
                (17, 20),
                (47, 47),
                (48, 50),
                (100, 100),
                (130, 131),
            ] {
                let taps = if rows >= 64 { 300 } else { 7 };
                let offs: Vec<usize> = (0..taps).map(|k| (k * 37) % 23 + k).collect();
                let xlen = offs.iter().max().map_or(0, |m| m + n);
                let (x, w) = (inputs(xlen), weights(rows * taps));
                let want = naive(&w, &x, &offs, (rows, n, ys));
                let mut y = vec![f32::NAN; want.len()];
                correlate(cpu, &w, &x, &offs, &mut y, (rows, n, ys));
                same_bits(&y, &want, &format!("rows {rows} n {n} ys {ys}"));
            }
        }
    }

    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512f")),
        ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
    )]
    fn weight_gradient_tiles_equal_the_plain_sum_bit_for_bit() {
        let cpu = Avx512::detect().expect("built for AVX-512F, so this CPU has it");
        // Columns 8..80 cover one to five vectors (tiles of 1-3 and 4, masked tails); 31
        // taps leave a short tap tile in every layout.
        for cols in [8, 16, 32, 40, 64, 80] {
            for n in [1, 5, 64] {
                let taps = 31;
                let offs: Vec<usize> = (0..taps).map(|k| (k * 53) % 41 + 2 * k).collect();
                let xlen = offs.iter().max().map_or(0, |m| m + n);
                let (x, g) = (inputs(xlen), weights(n * cols));
                let start: Vec<f32> = (0..taps * cols).map(|i| (i % 7) as f32 - 3.0).collect();
                let mut want = start.clone();
                for (t, &off) in offs.iter().enumerate() {
                    for c in 0..cols {
                        let s = &mut want[t * cols + c];
                        for j in 0..n {
                            *s = x[off + j].mul_add(g[j * cols + c], *s);
                        }
                    }
                }
                let mut got = start.clone();
                got.push(f32::NAN); // past the output: must stay untouched
                accumulate_taps(cpu, &x, &offs, &g, &mut got, (n, cols));
                assert!(
                    got[taps * cols].is_nan(),
                    "cols {cols} n {n}: wrote past the output"
                );
                same_bits(&got[..want.len()], &want, &format!("cols {cols} n {n}"));
            }
        }
    }

    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512bf16")),
        ignore = "needs a build for a CPU with AVX512-BF16 (target-cpu=native on one)"
    )]
    fn bf16_pair_tiles_equal_the_plain_sum_of_products() {
        let cpu = Avx512Bf16::detect().expect("built for AVX512-BF16, so this CPU has it");
        let bits = |v: f32| crate::nn::bf16::round(v).to_bits() >> 16;
        let back = |b: u32| f32::from_bits(b << 16);
        // Each element of `w` and `x` is two bf16 values; every tile shape as above.
        for rows in [1, 3, 8, 11, 19, 64, 128] {
            for (n, ys) in [(1, 1), (17, 20), (48, 50), (130, 131)] {
                let taps = if rows >= 64 { 150 } else { 7 };
                let offs: Vec<usize> = (0..taps).map(|k| (k * 37) % 23 + k).collect();
                let xlen = offs.iter().max().map_or(0, |m| m + n);
                let (xa, xb, wa, wb) = (
                    inputs(xlen),
                    inputs(xlen + 3)[3..].to_vec(),
                    weights(rows * taps),
                    weights(rows * taps + 5)[5..].to_vec(),
                );
                let pair = |a: &[f32], b: &[f32]| -> Vec<u32> {
                    a.iter()
                        .zip(b)
                        .map(|(a, b)| bits(*a) | bits(*b) << 16)
                        .collect()
                };
                let (x2, w2) = (pair(&xa, &xb), pair(&wa, &wb));
                let mut y = vec![f32::NAN; (rows - 1) * ys + n];
                correlate_bf16(cpu, &w2, &x2, &offs, &mut y, (rows, n, ys));
                for r in 0..rows {
                    for j in 0..n {
                        let (mut s, mut scale) = (0.0f64, 0.0f64);
                        for (k, &off) in offs.iter().enumerate() {
                            let (w, x) = (w2[packed_index(r, k, rows, taps)], x2[off + j]);
                            for h in [0, 16] {
                                let p = f64::from(back(w >> h & 0xFFFF))
                                    * f64::from(back(x >> h & 0xFFFF));
                                s += p;
                                scale += p.abs();
                            }
                        }
                        let got = f64::from(y[r * ys + j]);
                        assert!(
                            (got - s).abs() <= 1e-6 * scale,
                            "rows {rows} n {n}: ({r}, {j}) is {got}, the sum {s}"
                        );
                    }
                }
                for (i, v) in y.iter().enumerate() {
                    assert!(
                        i % ys < n || v.is_nan(),
                        "rows {rows}: wrote into a gap at {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn packed_blocks_tile_the_matrix_without_gaps() {
        for (rows, taps) in [(19, 5), (64, 3), (128, 7)] {
            let mut seen: Vec<usize> = (0..rows)
                .flat_map(|r| (0..taps).map(move |k| packed_index(r, k, rows, taps)))
                .collect();
            seen.sort_unstable();
            assert_eq!(seen, (0..rows * taps).collect::<Vec<_>>());
        }
    }

    #[test]
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx512f")),
        ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
    )]
    fn a_tap_past_the_input_is_refused() {
        let cpu = Avx512::detect().expect("built for AVX-512F, so this CPU has it");
        let refused = std::panic::catch_unwind(|| {
            let mut y = [0.0f32; 4];
            correlate(cpu, &[1.0], &[0.0; 4], &[1], &mut y, (1, 4, 4));
        });
        assert!(refused.is_err());
    }
}
