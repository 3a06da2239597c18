//! A bounds-checked, safe face for the `gemm` crate's strided matrix product.
//!
//! `gemm` (with its AVX-512 kernels, feature `x86-v4`) takes raw pointers and arbitrary row
//! and column strides; the CNN uses strided views of its inputs as matrices (shifted-window
//! convolution), so the views here carry an offset and strides. Every view is checked to lie
//! inside its slice before the call. Measured against `matrixmultiply` on the Nature DQN's
//! shapes (one thread): 94 vs 108 ms of gemm work per batch-128 update.

use super::Real;

/// A read-only strided matrix inside a slice: element (i, j) is `data[off + i·rs + j·cs]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Mat<'a, T> {
    data: &'a [T],
    off: usize,
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

/// A writable strided matrix inside a slice; its elements never overlap (`cs == 1`, `rs ≥ cols`).
#[derive(Debug)]
pub(crate) struct MatMut<'a, T> {
    data: &'a mut [T],
    off: usize,
    rows: usize,
    cols: usize,
    rs: usize,
}

fn last_index(off: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    off + (rows.max(1) - 1) * rs + (cols.max(1) - 1) * cs
}

impl<'a, T> Mat<'a, T> {
    /// A view with element (i, j) at `off + i·rs + j·cs`; panics if it leaves `data`.
    pub fn new(data: &'a [T], off: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> Self {
        assert!(
            rows == 0 || cols == 0 || last_index(off, rows, cols, rs, cs) < data.len(),
            "matrix view {rows}x{cols} at {off} (strides {rs}, {cs}) leaves a slice of {}",
            data.len()
        );
        Mat {
            data,
            off,
            rows,
            cols,
            rs,
            cs,
        }
    }
    /// A dense row-major `rows × cols` matrix at the start of `data`.
    pub fn rows(data: &'a [T], rows: usize, cols: usize) -> Self {
        Mat::new(data, 0, rows, cols, cols, 1)
    }
    /// The transposed view (no copy).
    pub fn t(self) -> Self {
        Mat {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }
}

impl<'a, T> MatMut<'a, T> {
    /// Rows of `cols` contiguous elements, `rs` apart, from `off`; panics if it leaves `data`
    /// or if rows would overlap.
    pub fn new(data: &'a mut [T], off: usize, rows: usize, cols: usize, rs: usize) -> Self {
        assert!(rs >= cols || rows <= 1, "rows of a writable view overlap");
        assert!(
            rows == 0 || cols == 0 || last_index(off, rows, cols, rs, 1) < data.len(),
            "matrix view {rows}x{cols} at {off} (row stride {rs}) leaves a slice of {}",
            data.len()
        );
        MatMut {
            data,
            off,
            rows,
            cols,
            rs,
        }
    }
    /// A dense row-major `rows × cols` matrix at the start of `data`.
    pub fn rows(data: &'a mut [T], rows: usize, cols: usize) -> Self {
        MatMut::new(data, 0, rows, cols, cols)
    }
}

/// `dst = a·b` (or `dst += a·b` when `accumulate`), one thread.
pub(crate) fn matmul<T: Real>(dst: MatMut<'_, T>, accumulate: bool, a: Mat<'_, T>, b: Mat<'_, T>) {
    assert!(
        a.rows == dst.rows && b.cols == dst.cols && a.cols == b.rows,
        "matmul shapes: {}x{} · {}x{} into {}x{}",
        a.rows,
        a.cols,
        b.rows,
        b.cols,
        dst.rows,
        dst.cols
    );
    if dst.rows == 0 || dst.cols == 0 {
        return;
    }
    if a.cols == 0 {
        if !accumulate {
            for i in 0..dst.rows {
                let r = dst.off + i * dst.rs;
                dst.data[r..r + dst.cols].fill(T::zero());
            }
        }
        return;
    }
    let s = |x: usize| x as isize;
    // SAFETY: the constructors checked that every element of the three views lies inside its
    // slice; `dst` is borrowed mutably and `a`, `b` shared, so they cannot alias, and the
    // elements of `dst` are distinct (cs = 1, rs ≥ cols). `gemm` reads `m·k`, `k·n` and
    // writes `m·n` elements at exactly these strides, and supports f32/f64 (all `Real`s).
    unsafe {
        gemm::gemm(
            dst.rows,
            dst.cols,
            a.cols,
            dst.data.as_mut_ptr().add(dst.off),
            1,
            s(dst.rs),
            accumulate,
            a.data.as_ptr().add(a.off),
            s(a.cs),
            s(a.rs),
            b.data.as_ptr().add(b.off),
            s(b.cs),
            s(b.rs),
            T::one(),
            T::one(),
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f64], b: &[f64], m: usize, k: usize, n: usize) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|l| a[i * k + l] * b[l * n + j]).sum();
            }
        }
        c
    }

    #[test]
    fn products_transposes_and_accumulation_match_the_naive_loop() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.11).cos()).collect();
        let want = naive(&a, &b, m, k, n);
        let mut c = vec![1.0; m * n];
        matmul(
            MatMut::rows(&mut c, m, n),
            false,
            Mat::rows(&a, m, k),
            Mat::rows(&b, k, n),
        );
        for (x, y) in c.iter().zip(&want) {
            assert!((x - y).abs() < 1e-12);
        }
        // bᵀ stored row-major, read back through a transposed view; accumulate onto c.
        let bt: Vec<f64> = (0..n * k).map(|i| b[(i % k) * n + i / k]).collect();
        matmul(
            MatMut::rows(&mut c, m, n),
            true,
            Mat::rows(&a, m, k),
            Mat::rows(&bt, n, k).t(),
        );
        for (x, y) in c.iter().zip(&want) {
            assert!((x - 2.0 * y).abs() < 1e-12);
        }
    }

    #[test]
    #[should_panic(expected = "leaves a slice")]
    fn a_view_outside_its_slice_is_refused() {
        let a = [0.0f32; 10];
        let _ = Mat::new(&a, 2, 3, 3, 3, 1);
    }
}
