//! Dense `f32` kernels: a packed GEMM for training and a GEMV for
//! single-observation inference, each one safe body compiled for
//! AVX-512 or AVX2/FMA when the CPU has them (as in `optim.rs`), with a
//! fixed summation order, so every build gives the same bits.
//!
//! Matrices are row-major and contiguous, read transposed through strides
//! ([`Mat`]). The only unsafe calls are into the builds for wider vectors,
//! after the CPU features are detected (the bodies themselves are safe code).

mod packed;

pub(crate) use packed::PackedWeight;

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

    /// The transpose (the same elements, the strides swapped).
    fn t(self) -> Self {
        Self {
            data: self.data,
            col_stride: self.row_stride,
            row_stride: self.col_stride,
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

/// Rows of `A` per register tile.
const MR: usize = 8;
/// Columns of `B` per register tile.
const NR: usize = 32;

std::thread_local! {
    /// A packed panel of `B` (only for a `B` whose rows are not contiguous:
    /// the forward pass's `Wᵀ`), grown to the largest seen on this thread
    /// and then reused, so a training step allocates nothing once warm.
    static PACK: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `C (m×n) = [C +] A (m×k) · B (k×n)`, `C` row-major and contiguous: the
/// forward pass `Y = X Wᵀ` with `B` a [`Mat::transposed`] weight, the
/// input gradient `dX = dY W`, the weight gradient `dW = dYᵀ X`.
///
/// Every element is `Σ_k a_ik b_kj` summed from zero in `k` order with
/// fused multiply-adds (one rounding each), then added to `C` when `acc`.
/// The order does not depend on the tile, the vector width or the CPU, so
/// the AVX-512, the AVX2 and the portable builds of the kernel give the
/// same bits (test `matmul_is_the_same_bits_in_every_build`).
pub(crate) fn matmul(
    m: usize,
    k: usize,
    n: usize,
    a: Mat<'_>,
    b: Mat<'_>,
    c: &mut [f32],
    acc: bool,
) {
    matmul_with(m, k, n, a, b, c, acc, Kernel::detect());
}

/// Which build of the micro-kernel runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kernel {
    /// 512-bit fused multiply-adds.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// 256-bit fused multiply-adds.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Scalar `f32::mul_add` (the instruction where the target has one,
    /// libm's `fmaf` where not).
    Portable,
}

impl Kernel {
    /// The widest build the CPU runs.
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                return Self::Avx2;
            }
        }
        Self::Portable
    }

    /// Rows of `A` per register tile (at most [`MR`]): 8 × 32 in 16
    /// 512-bit registers, 6 × 16 (twice) in 12 256-bit ones. The tile
    /// shape changes no sum, only how many run at once.
    fn rows(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => 6,
            _ => MR,
        }
    }
}

/// One register tile's operands: up to [`MR`] rows of `A` (row `r` at
/// `a[rows[r] + kk · a_col]`) and up to [`NR`] columns of `B` (`b[kk ·
/// ldb + j]`, `j < w`), over `k`.
#[derive(Clone, Copy)]
struct Tile<'a> {
    a: &'a [f32],
    rows: [usize; MR],
    a_col: usize,
    b: &'a [f32],
    ldb: usize,
    w: usize,
    k: usize,
}

impl Tile<'_> {
    /// Panics unless every element the tile reads lies in its slices (so
    /// the vector builds may read without further checks).
    fn check(&self) {
        if self.k == 0 {
            return;
        }
        let last_k = (self.k - 1) * self.a_col;
        assert!(self.rows.iter().all(|&r| r + last_k < self.a.len()));
        assert!(self.w >= 1 && self.w <= NR);
        assert!((self.k - 1) * self.ldb + self.w <= self.b.len());
    }

    fn run(&self, kernel: Kernel, out: &mut [[f32; NR]; MR]) {
        self.check();
        match kernel {
            // SAFETY: `detect` found the CPU features each build enables,
            // and `check` the bounds of every read.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => unsafe { tile_avx512(self, out) },
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { tile_avx2(self, out) },
            Kernel::Portable => tile_portable(self, out),
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn matmul_with(
    m: usize,
    k: usize,
    n: usize,
    a: Mat<'_>,
    b: Mat<'_>,
    c: &mut [f32],
    acc: bool,
    kernel: Kernel,
) {
    assert!(a.span(m, k) <= a.data.len() && b.span(k, n) <= b.data.len() && c.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !acc {
            c[..m * n].fill(0.0);
        }
        return;
    }
    if b.col_stride != 1 && m < n {
        // A `B` without contiguous rows has to be packed, `k × n` values;
        // `Cᵀ = Bᵀ Aᵀ` packs `Aᵀ` instead, `k × m`. Its sums are the same
        // products in the same order (`a b` and `b a` round alike), so the
        // same bits; the tiles are written back transposed.
        product(n, k, m, b.t(), a.t(), (c, n, true), acc, kernel);
    } else {
        product(m, k, n, a, b, (c, n, false), acc, kernel);
    }
}

/// [`matmul_with`]'s product `A (m×k) · B (k×n)` into `out` = (`C`, its
/// row length, whether `C` holds the transpose of the product).
#[allow(clippy::too_many_arguments)]
fn product(
    m: usize,
    k: usize,
    n: usize,
    a: Mat<'_>,
    b: Mat<'_>,
    out: (&mut [f32], usize, bool),
    acc: bool,
    kernel: Kernel,
) {
    let (c, ldc, transposed) = out;
    PACK.with(|pack| {
        let mut pack = pack.borrow_mut();
        let mut tile = [[0.0f32; NR]; MR];
        for j0 in (0..n).step_by(NR) {
            let w = NR.min(n - j0);
            // B's columns j0..j0 + w: read in place when its rows are
            // contiguous, else packed (NR values per k).
            let (bs, ldb): (&[f32], usize) = if b.col_stride == 1 {
                (&b.data[j0..], b.row_stride)
            } else {
                if pack.len() < NR * k {
                    pack.resize(NR * k, 0.0);
                }
                if b.row_stride == 1 {
                    // Each column of B is contiguous (a row of the stored
                    // matrix, as for the swapped forward pass's Xᵀ): read
                    // it in order, write it down the pack's column.
                    for j in 0..w {
                        let col = &b.data[(j0 + j) * b.col_stride..][..k];
                        for (row, v) in pack[..NR * k].chunks_exact_mut(NR).zip(col) {
                            row[j] = *v;
                        }
                    }
                } else {
                    for (kk, row) in pack[..NR * k].chunks_exact_mut(NR).enumerate() {
                        let from = &b.data[kk * b.row_stride + j0 * b.col_stride..];
                        for (j, v) in row[..w].iter_mut().enumerate() {
                            *v = from[j * b.col_stride];
                        }
                    }
                }
                (&pack[..NR * k], NR)
            };
            let mr = kernel.rows();
            for i0 in (0..m).step_by(mr) {
                let h = mr.min(m - i0);
                // rows past the end repeat the last one; their sums are dropped
                let rows = std::array::from_fn(|r| (i0 + r.min(h - 1)) * a.row_stride);
                let t = Tile {
                    a: a.data,
                    rows,
                    a_col: a.col_stride,
                    b: bs,
                    ldb,
                    w,
                    k,
                };
                t.run(kernel, &mut tile);
                if transposed {
                    // Column j of the tile is row j0 + j of C, contiguous
                    // from i0: one slice per column, the adds unchanged.
                    for j in 0..w {
                        let at = (j0 + j) * ldc + i0;
                        let dst = &mut c[at..at + h];
                        if acc {
                            for (o, sums) in dst.iter_mut().zip(&tile) {
                                *o += sums[j];
                            }
                        } else {
                            for (o, sums) in dst.iter_mut().zip(&tile) {
                                *o = sums[j];
                            }
                        }
                    }
                    continue;
                }
                for (r, sums) in tile.iter().enumerate().take(h) {
                    let i = i0 + r;
                    let dst = &mut c[i * ldc + j0..i * ldc + j0 + w];
                    if acc {
                        for (o, v) in dst.iter_mut().zip(sums) {
                            *o += v;
                        }
                    } else {
                        dst.copy_from_slice(&sums[..w]);
                    }
                }
            }
        }
    });
}

/// The portable micro-kernel: `MR × NR` sums, each from zero in `k` order
/// with fused multiply-adds. The vector builds below do exactly this
/// arithmetic, lane by lane (columns past `w` stay zero).
fn tile_portable(t: &Tile<'_>, out: &mut [[f32; NR]; MR]) {
    *out = [[0.0; NR]; MR];
    for kk in 0..t.k {
        let b = &t.b[kk * t.ldb..kk * t.ldb + t.w];
        for (o, &row) in out.iter_mut().zip(&t.rows) {
            let a = t.a[row + kk * t.a_col];
            for (ov, bv) in o.iter_mut().zip(b) {
                *ov = a.mul_add(*bv, *ov);
            }
        }
    }
}

/// The lanes `< w` of the two 16-lane halves of a tile row.
#[cfg(target_arch = "x86_64")]
fn masks16(w: usize) -> [u16; 2] {
    let lo = if w >= 16 { u16::MAX } else { (1u16 << w) - 1 };
    let hi = if w >= 32 {
        u16::MAX
    } else if w > 16 {
        (1u16 << (w - 16)) - 1
    } else {
        0
    };
    [lo, hi]
}

/// [`tile_portable`] in 512-bit registers: two per tile row (16
/// accumulators), `B` read with masked loads past `w` (which never fault).
///
/// # Safety
/// The CPU must support AVX-512F, and [`Tile::check`] must have passed.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn tile_avx512(t: &Tile<'_>, out: &mut [[f32; NR]; MR]) {
    use std::arch::x86_64::*;
    let [m0, m1] = masks16(t.w);
    let (a, b) = (t.a.as_ptr(), t.b.as_ptr());
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    for kk in 0..t.k {
        // SAFETY: `check` bounds every row's and column's read for kk < k;
        // masked-off lanes are not read.
        unsafe {
            let bk = b.add(kk * t.ldb);
            let b0 = _mm512_maskz_loadu_ps(m0, bk);
            let b1 = _mm512_maskz_loadu_ps(m1, bk.add(16));
            let off = kk * t.a_col;
            for (r, tr) in acc.iter_mut().enumerate() {
                let ar = _mm512_set1_ps(*a.add(t.rows[r] + off));
                tr[0] = _mm512_fmadd_ps(ar, b0, tr[0]);
                tr[1] = _mm512_fmadd_ps(ar, b1, tr[1]);
            }
        }
    }
    for (tr, o) in acc.iter().zip(out.iter_mut()) {
        // SAFETY: each output row holds NR = 32 floats.
        unsafe {
            _mm512_storeu_ps(o.as_mut_ptr(), tr[0]);
            _mm512_storeu_ps(o.as_mut_ptr().add(16), tr[1]);
        }
    }
}

/// [`tile_portable`] in 256-bit registers: the first 6 rows of the tile in
/// two 6 × 16 blocks of 12 accumulators, `B` read with masked loads past
/// `w`.
///
/// # Safety
/// The CPU must support AVX2 and FMA, and [`Tile::check`] must have passed.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2(t: &Tile<'_>, out: &mut [[f32; NR]; MR]) {
    use std::arch::x86_64::*;
    const R: usize = 6;
    let lane = |c: usize| -> __m256i {
        let m: [i32; 8] = std::array::from_fn(|l| if c + l < t.w { -1 } else { 0 });
        // SAFETY: reads the 8 lanes of a local array.
        unsafe { _mm256_loadu_si256(m.as_ptr().cast()) }
    };
    let (a, b) = (t.a.as_ptr(), t.b.as_ptr());
    let rows: [usize; R] = std::array::from_fn(|r| t.rows[r]);
    for c0 in [0, 16] {
        if c0 >= t.w {
            break;
        }
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        let step = |acc: &mut [[__m256; 2]; R], kk: usize, b0: __m256, b1: __m256| {
            let off = kk * t.a_col;
            for (tr, &row) in acc.iter_mut().zip(&rows) {
                // SAFETY: `check` bounds every row's read for kk < k.
                let ar = unsafe { _mm256_set1_ps(*a.add(row + off)) };
                tr[0] = _mm256_fmadd_ps(ar, b0, tr[0]);
                tr[1] = _mm256_fmadd_ps(ar, b1, tr[1]);
            }
        };
        if c0 + 16 <= t.w {
            for kk in 0..t.k {
                // SAFETY: as in `tile_avx512`; the 16 lanes lie below `w`.
                let (b0, b1) = unsafe {
                    let bk = b.add(kk * t.ldb + c0);
                    (_mm256_loadu_ps(bk), _mm256_loadu_ps(bk.add(8)))
                };
                step(&mut acc, kk, b0, b1);
            }
        } else {
            let (k0, k1) = (lane(c0), lane(c0 + 8));
            for kk in 0..t.k {
                // SAFETY: as in `tile_avx512`; masked-off lanes are not read.
                let (b0, b1) = unsafe {
                    let bk = b.add(kk * t.ldb + c0);
                    (
                        _mm256_maskload_ps(bk, k0),
                        _mm256_maskload_ps(bk.add(8), k1),
                    )
                };
                step(&mut acc, kk, b0, b1);
            }
        }
        for (tr, o) in acc.iter().zip(out.iter_mut()) {
            let o = &mut o[c0..c0 + 16];
            // SAFETY: `o` holds 16 floats.
            unsafe {
                _mm256_storeu_ps(o.as_mut_ptr(), tr[0]);
                _mm256_storeu_ps(o.as_mut_ptr().add(8), tr[1]);
            }
        }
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
    gemv_one_chain(&w[n4 * k..], x, &b[n4..], &mut y[n4..]);
}

/// [`gemv_fused`]'s last `n mod 4` rows (`w` holds them, row-major): one
/// accumulator of eight lanes per row over every 8-column block, then the
/// rest of the row one by one.
#[inline(always)]
pub(super) fn gemv_one_chain(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) {
    let k = x.len();
    if k == 0 {
        for (yj, bj) in y.iter_mut().zip(b) {
            *yj = bj + 0.0;
        }
        return;
    }
    let k8 = k / 8 * 8;
    for ((yj, bj), row) in y.iter_mut().zip(b).zip(w.chunks_exact(k)) {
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

    /// Every build of the micro-kernel that this CPU runs gives the
    /// portable build's bits, for shapes with and without partial tiles,
    /// every operand layout, and with and without `acc`; and the result is
    /// the naive product within rounding.
    #[test]
    fn matmul_is_the_same_bits_in_every_build() {
        let mut kernels = vec![Kernel::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                kernels.push(Kernel::Avx2);
            }
            if std::is_x86_feature_detected!("avx512f") {
                kernels.push(Kernel::Avx512);
            }
        }
        for (m, k, n) in [
            (1, 1, 1),
            (8, 32, 32),
            (9, 5, 33),
            (32, 47, 112),
            (64, 256, 17),
            (3, 0, 4),
        ] {
            let a = data(m * k, 3);
            let b = data(n * k, 4);
            let want = naive_abt(m, k, n, &a, &b);
            let bt = transpose(&b, n, k);
            let at = transpose(&a, m, k);
            for layout in 0..3 {
                let (lhs, rhs) = match layout {
                    0 => (Mat::rows(&a, k), Mat::transposed(&b, k)),
                    1 => (Mat::rows(&a, k), Mat::rows(&bt, n)),
                    _ => (Mat::transposed(&at, m), Mat::rows(&bt, n)),
                };
                for acc in [false, true] {
                    let run = |kernel| {
                        let mut c = data(m * n, 5);
                        matmul_with(m, k, n, lhs, rhs, &mut c, acc, kernel);
                        c
                    };
                    let portable = run(Kernel::Portable);
                    let init = data(m * n, 5);
                    for (i, (x, w)) in portable.iter().zip(&want).enumerate() {
                        let w = if acc { w + init[i] } else { *w };
                        assert!(
                            (x - w).abs() < 1e-4,
                            "{m}×{k}×{n} layout {layout}: {x} vs {w}"
                        );
                    }
                    for &kernel in &kernels[1..] {
                        let got = run(kernel);
                        assert!(
                            got.iter()
                                .zip(&portable)
                                .all(|(x, y)| x.to_bits() == y.to_bits()),
                            "{kernel:?} {m}×{k}×{n} layout {layout} acc {acc}"
                        );
                    }
                }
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
