//! Dense `f32` kernels: GEMM through the `gemm` crate for training, a GEMV
//! for single-observation inference (one safe body, compiled for AVX2/FMA
//! when the CPU has them, as in `optim.rs`).
//!
//! Matrices are row-major and contiguous, read transposed through strides
//! ([`Mat`]). Two calls are unsafe: into `gemm`, after the slices are
//! checked against the strides, and into the AVX2/FMA build of the GEMV
//! body, after the CPU features are detected (the body itself is safe code).

/// A matrix operand of [`matmul`]: its elements and the strides between
/// columns and between rows.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mat<'a> {
    data: &'a [f32],
    col_stride: usize,
    row_stride: usize,
}

impl<'a> Mat<'a> {
    /// A row-major matrix with `cols` columns.
    pub(crate) fn rows(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            col_stride: 1,
            row_stride: cols,
        }
    }

    /// The transpose of a row-major matrix stored with `cols` columns (a
    /// PyTorch `Linear` weight `n_out × n_in` read as `Wᵀ`).
    pub(crate) fn transposed(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            col_stride: cols,
            row_stride: 1,
        }
    }

    /// Elements a `rows × cols` matrix with these strides addresses.
    fn span(&self, rows: usize, cols: usize) -> usize {
        if rows == 0 || cols == 0 {
            0
        } else {
            (rows - 1) * self.row_stride + (cols - 1) * self.col_stride + 1
        }
    }
}

/// `C (m×n) = [C +] A (m×k) · B (k×n)`, `C` row-major and contiguous: the
/// forward pass `Y = X Wᵀ` with `B` a [`Mat::transposed`] weight, the
/// input gradient `dX = dY W`, the weight gradient `dW = dYᵀ X`.
pub(crate) fn matmul(
    m: usize,
    k: usize,
    n: usize,
    a: Mat<'_>,
    b: Mat<'_>,
    c: &mut [f32],
    acc: bool,
) {
    assert!(a.span(m, k) <= a.data.len() && b.span(k, n) <= b.data.len() && c.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    let s = |x: usize| x as isize;
    // SAFETY: lengths checked above against the strides, so every element
    // addressed lies in its slice; `c` is borrowed mutably, so it aliases
    // neither `a` nor `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            s(n),
            acc,
            a.data.as_ptr(),
            s(a.col_stride),
            s(a.row_stride),
            b.data.as_ptr(),
            s(b.col_stride),
            s(b.row_stride),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// `y = b + W x`, `W` stored `n×k` row-major (`n = y.len()`, `k = x.len()`).
/// Never allocates.
pub(crate) fn gemv_bias(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) {
    let (n, k) = (y.len(), x.len());
    assert!(w.len() >= n * k && b.len() >= n);
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA.
            unsafe { gemv_avx2_fma(w, x, b, y) };
            return;
        }
    }
    gemv_scalar(w, x, b, y);
}

/// Without FMA: eight running sums per row, added in order.
fn gemv_scalar(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) {
    let k = x.len();
    for (j, yj) in y.iter_mut().enumerate() {
        let row = &w[j * k..(j + 1) * k];
        let mut acc = [0.0f32; 8];
        let mut rc = row.chunks_exact(8);
        let mut xc = x.chunks_exact(8);
        for (r, xv) in (&mut rc).zip(&mut xc) {
            for l in 0..8 {
                acc[l] += r[l] * xv[l];
            }
        }
        let mut s: f32 = acc.iter().sum();
        for (r, xv) in rc.remainder().iter().zip(xc.remainder()) {
            s += r * xv;
        }
        *yj = b[j] + s;
    }
}

/// [`gemv_fused`] compiled for AVX2 and FMA: the lane loops become 256-bit
/// fused multiply-adds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gemv_avx2_fma(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) {
    gemv_fused(w, x, b, y)
}

/// `s` as an array (its length is `N` where this is called).
#[inline(always)]
fn arr<const N: usize>(s: &[f32]) -> &[f32; N] {
    s.try_into().expect("a chunk of N")
}

/// `acc[l] = w[l] · x[l] + acc[l]`, fused (one rounding).
#[inline(always)]
fn fma8(acc: &mut [f32; 8], w: &[f32; 8], x: &[f32; 8]) {
    for l in 0..8 {
        acc[l] = w[l].mul_add(x[l], acc[l]);
    }
}

/// The sum of eight lanes as a 256-bit register's horizontal add takes it:
/// the halves, then pairs, then the last two.
#[inline(always)]
fn hsum8(v: [f32; 8]) -> f32 {
    let s: [f32; 4] = std::array::from_fn(|i| v[i] + v[i + 4]);
    (s[0] + s[2]) + (s[1] + s[3])
}

/// Asks the cache for the same 16 columns of the next block of four rows,
/// `ahead` floats on (past the matrix's end this is the next tensor in the
/// parameter vector, or nothing: a prefetch never faults). A hint only: the
/// arithmetic, and so the bits, are those without it. Measured on a 2-core
/// AMD EPYC (Zen 3, 512 KiB L2), whose 672 KiB policy does not fit in L2: a
/// forward pass streaming from L3 took about 20 % less time with it.
#[inline(always)]
fn prefetch_next_block(rows: [&[f32]; 4], ahead: usize) {
    #[cfg(target_arch = "x86_64")]
    for r in rows {
        let at = r.as_ptr().wrapping_add(ahead).cast::<i8>();
        // SAFETY: a prefetch reads nothing architecturally and never faults,
        // whatever the address; SSE is part of every x86_64 CPU.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (rows, ahead);
}

/// `s` plus the products of the columns from `k8` on, one by one.
#[inline(always)]
fn tail(mut s: f32, row: &[f32], x: &[f32], k8: usize) -> f32 {
    for (r, xv) in row[k8..].iter().zip(&x[k8..]) {
        s += r * xv;
    }
    s
}

/// The GEMV with fused multiply-adds: four rows at a time with two
/// accumulators per row (eight independent FMA chains) over 16-column
/// blocks, one more 8-column block, then the rest of the row one by one;
/// the last `n mod 4` rows with one accumulator. The summation order is
/// fixed, so the result is the same bits wherever it runs.
#[inline(always)]
fn gemv_fused(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) {
    let (n, k) = (y.len(), x.len());
    if k == 0 {
        for (yj, bj) in y.iter_mut().zip(b) {
            *yj = bj + 0.0;
        }
        return;
    }
    let k8 = k / 8 * 8;
    let n4 = n / 4 * 4;
    // The 8-column block after the 16-column ones, if there is one.
    let x8 = x.chunks_exact(16).remainder().get(..8);
    let rows4 = y[..n4]
        .chunks_exact_mut(4)
        .zip(b.chunks_exact(4))
        .zip(w.chunks_exact(4 * k));
    for ((y4, b4), block) in rows4 {
        let (r0, block) = block.split_at(k);
        let (r1, block) = block.split_at(k);
        let (r2, r3) = block.split_at(k);
        let r = [r0, r1, r2, r3];
        let mut lo = [[0.0f32; 8]; 4];
        let mut hi = [[0.0f32; 8]; 4];
        let blocks = x
            .chunks_exact(16)
            .zip(r0.chunks_exact(16))
            .zip(r1.chunks_exact(16))
            .zip(r2.chunks_exact(16))
            .zip(r3.chunks_exact(16));
        for ((((xc, c0), c1), c2), c3) in blocks {
            prefetch_next_block([c0, c1, c2, c3], 4 * k);
            let (xa, xb) = (arr::<8>(&xc[..8]), arr::<8>(&xc[8..]));
            for (i, ci) in [c0, c1, c2, c3].into_iter().enumerate() {
                fma8(&mut lo[i], arr(&ci[..8]), xa);
                fma8(&mut hi[i], arr(&ci[8..]), xb);
            }
        }
        if let Some(xa) = x8 {
            let at = k / 16 * 16;
            for (i, ri) in r.into_iter().enumerate() {
                fma8(&mut lo[i], arr(&ri[at..at + 8]), arr(xa));
            }
        }
        for (i, ((yj, bj), ri)) in y4.iter_mut().zip(b4).zip(r).enumerate() {
            let s = hsum8(std::array::from_fn(|l| lo[i][l] + hi[i][l]));
            *yj = bj + tail(s, ri, x, k8);
        }
    }
    let rest = y[n4..]
        .iter_mut()
        .zip(&b[n4..])
        .zip(w[n4 * k..].chunks_exact(k));
    for ((yj, bj), row) in rest {
        let mut a = [0.0f32; 8];
        for (xc, rc) in x.chunks_exact(8).zip(row.chunks_exact(8)) {
            fma8(&mut a, arr(rc), arr(xc));
        }
        *yj = bj + tail(hsum8(a), row, x, k8);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive_abt(m: usize, k: usize, n: usize, a: &[f32], b: &[f32]) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for l in 0..k {
                    s += a[i * k + l] as f64 * b[j * k + l] as f64;
                }
                c[i * n + j] = s as f32;
            }
        }
        c
    }

    fn data(len: usize, seed: u32) -> Vec<f32> {
        (0..len)
            .map(|i| (((i as u32).wrapping_mul(2654435761) ^ seed) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    /// `m × n` row-major `v` transposed.
    fn transpose(v: &[f32], m: usize, n: usize) -> Vec<f32> {
        let mut t = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                t[j * m + i] = v[i * n + j];
            }
        }
        t
    }

    #[test]
    fn matmul_agrees_with_naive_for_every_layout() {
        let (m, k, n) = (5, 7, 3);
        let a = data(m * k, 1);
        let b = data(n * k, 2);
        let want = naive_abt(m, k, n, &a, &b);
        let (at, bt) = (transpose(&a, m, k), transpose(&b, n, k));
        // C starts at 1: overwritten, or added to (`acc`).
        let run = |lhs: Mat<'_>, rhs: Mat<'_>, acc: bool| {
            let mut c = vec![1.0; m * n];
            matmul(m, k, n, lhs, rhs, &mut c, acc);
            c.iter()
                .map(|v| v - f32::from(u8::from(acc)))
                .collect::<Vec<_>>()
        };
        for (what, got) in [
            ("A Bᵀ", run(Mat::rows(&a, k), Mat::transposed(&b, k), false)),
            ("C + A B", run(Mat::rows(&a, k), Mat::rows(&bt, n), true)),
            (
                "Aᵀ B",
                run(Mat::transposed(&at, m), Mat::rows(&bt, n), false),
            ),
        ] {
            for (x, y) in got.iter().zip(&want) {
                assert!((x - y).abs() < 1e-5, "{what}: {x} vs {y}");
            }
        }
    }

    #[test]
    #[should_panic]
    fn matmul_refuses_short_operands() {
        let (m, k, n) = (3, 4, 5);
        let (a, b) = (vec![0.0; m * k], vec![0.0; n * k - 1]);
        let lhs = Mat::rows(&a, k);
        matmul(m, k, n, lhs, Mat::transposed(&b, k), &mut [0.0; 15], false);
    }

    /// The AVX2/FMA build of the fused body gives the same bits as the
    /// same body compiled without them (libm's `fmaf`): vectorising it
    /// changes nothing, so inference is the same wherever FMA exists.
    #[test]
    fn gemv_fused_is_the_same_bits_with_and_without_avx2() {
        for n in [1, 3, 4, 5, 8, 13, 112, 256] {
            for k in [0, 1, 7, 8, 9, 15, 16, 17, 23, 32, 40, 256] {
                let w = data(n * k, 6);
                let x = data(k, 7);
                let b = data(n, 8);
                let mut plain = vec![0.0; n];
                gemv_fused(&w, &x, &b, &mut plain);
                let mut y = vec![0.0; n];
                gemv_bias(&w, &x, &b, &mut y);
                #[cfg(target_arch = "x86_64")]
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&y), bits(&plain), "n {n} k {k}");
                }
                for j in 0..n {
                    let want = naive_abt(1, k, n, &x, &w)[j] + b[j];
                    assert!((plain[j] - want).abs() < 1e-4, "n {n} k {k} j {j}");
                }
            }
        }
    }

    #[test]
    fn gemv_matches_naive_for_all_tails() {
        for &(n, k) in &[
            (1, 1),
            (3, 7),
            (4, 8),
            (5, 16),
            (9, 23),
            (13, 40),
            (256, 256),
        ] {
            let w = data(n * k, 3);
            let x = data(k, 4);
            let b = data(n, 5);
            let want = naive_abt(1, k, n, &x, &w);
            let mut y = vec![0.0; n];
            gemv_bias(&w, &x, &b, &mut y);
            let mut ys = vec![0.0; n];
            gemv_scalar(&w, &x, &b, &mut ys);
            for j in 0..n {
                assert!((y[j] - b[j] - want[j]).abs() < 1e-4, "n {n} k {k} j {j}");
                assert!((ys[j] - b[j] - want[j]).abs() < 1e-4, "n {n} k {k} j {j}");
            }
        }
    }
}
