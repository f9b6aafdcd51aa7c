//! A linear layer's weight laid out for single-observation inference.
//!
//! [`super::gemv_bias`] reads `W` row by row and sums each row in sixteen
//! running sums (two 8-lane accumulators), which it then adds across the
//! lanes. [`PackedWeight`] computes exactly those sums, but for sixteen rows
//! at once: the weight is stored in tiles of sixteen rows, column-major
//! within a tile (`tile[c]` holds column `c` of the tile's sixteen rows,
//! 64 bytes, 64-byte aligned), so that each of the sixteen running sums of a
//! row is one lane of a 512-bit register, and the cross-lane additions
//! become additions of whole registers. Every sum is the same operations in
//! the same order as [`super::gemv_bias`]'s, so the result is the same bits.
//!
//! Only CPUs with AVX-512F get tiles ([`PackedWeight::for_this_cpu`] is
//! `None` elsewhere, and the caller keeps [`super::gemv_bias`] on its
//! row-major weight, see [`Build::detect`]); the portable body over the
//! tiles states the arithmetic, and the tests check the AVX-512 build
//! against it.

use super::gemv_one_chain;

/// Rows (output lanes) per tile.
const T: usize = 16;

/// One column of a tile: sixteen weights, one per row, in a cache line.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(64))]
struct Lanes([f32; T]);

/// The weight `W` (`n × k`, row-major) of `y = b + W x`, packed for
/// [`PackedWeight::gemv`], which gives [`super::gemv_bias`]'s bits.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PackedWeight {
    n: usize,
    k: usize,
    build: Build,
    /// The first `n / 4 · 4` rows, in tiles of `k` columns (rows past them
    /// zero).
    tiles: Vec<Lanes>,
    /// The last `n mod 4` rows, row-major.
    rest: Vec<f32>,
}

/// Which build of the tiled GEMV runs (detected once, at packing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Build {
    /// Sixteen rows per 512-bit register.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// The lane-by-lane body (the tests' reference).
    #[cfg(test)]
    Portable,
}

impl Build {
    /// The tiles where the training GEMM runs its AVX-512 build, else none:
    /// [`super::gemv_bias`]'s row-major kernel (its AVX2/FMA build, or its
    /// fallback without FMA) stays. Tiles in 256-bit registers were tried:
    /// on a Zen 5 running its AVX2 build, a 3 × 256 policy's `act` took
    /// 10.0–11.0 µs in two layouts of the work (two halves in two passes
    /// each, or four column passes serving both halves) against 7.6 µs for
    /// the row-major kernel, which needs one broadcast per 16 columns of a
    /// row instead of one per column.
    fn detect() -> Option<Self> {
        match super::Kernel::detect() {
            #[cfg(target_arch = "x86_64")]
            super::Kernel::Avx512 => Some(Self::Avx512),
            _ => None,
        }
    }
}

impl PackedWeight {
    /// Packs `w` (`n × k`, row-major) in tiles where this CPU has AVX-512F;
    /// `None` where it has not (the row-major kernel is faster there).
    pub(crate) fn for_this_cpu(w: &[f32], n: usize, k: usize) -> Option<Self> {
        Build::detect().map(|build| Self::with(w, n, k, build))
    }

    fn with(w: &[f32], n: usize, k: usize, build: Build) -> Self {
        assert_eq!(w.len(), n * k, "a weight of n × k values");
        let n4 = n / 4 * 4;
        let count = n4.div_ceil(T);
        let mut tiles = vec![Lanes::default(); count * k];
        for (t, tile) in tiles.chunks_exact_mut(k.max(1)).enumerate().take(count) {
            for (c, col) in tile.iter_mut().enumerate() {
                for (r, v) in col.0.iter_mut().enumerate() {
                    let row = t * T + r;
                    if row < n4 {
                        *v = w[row * k + c];
                    }
                }
            }
        }
        Self {
            n,
            k,
            build,
            tiles,
            rest: w[n4 * k..].to_vec(),
        }
    }

    /// Output rows `n`.
    pub(crate) fn rows(&self) -> usize {
        self.n
    }

    /// Input columns `k`.
    pub(crate) fn cols(&self) -> usize {
        self.k
    }

    /// `y = b + W x`, the same bits as [`super::gemv_bias`] on the unpacked
    /// weight. Never allocates.
    pub(crate) fn gemv(&self, x: &[f32], b: &[f32], y: &mut [f32]) {
        assert!(x.len() == self.k && y.len() == self.n && b.len() >= self.n);
        let (n4, tiles) = (self.n / 4 * 4, self.tiles.as_slice());
        match self.build {
            // SAFETY: `Build::detect` found AVX-512F (the tests build it
            // only where the CPU has it), and the tiles hold
            // `n4.div_ceil(16) · k` columns.
            #[cfg(target_arch = "x86_64")]
            Build::Avx512 => unsafe { tiles_avx512(tiles, n4, x, b, y) },
            #[cfg(test)]
            Build::Portable => tiles_portable(tiles, n4, x, b, y),
        }
        gemv_one_chain(&self.rest, x, &b[n4..self.n], &mut y[n4..]);
    }
}

/// The tiles' arithmetic, lane by lane: for row `r` of a tile, `acc[c][r]`
/// for `c < 8` is [`super::gemv_bias`]'s low accumulator lane `c` and for
/// `c ≥ 8` its high one, lane `c − 8`.
#[cfg(test)]
fn tiles_portable(tiles: &[Lanes], n4: usize, x: &[f32], b: &[f32], y: &mut [f32]) {
    let k = x.len();
    let (k16, k8) = (k / 16 * 16, k / 8 * 8);
    for t in 0..n4.div_ceil(T) {
        let tile = &tiles[t * k..(t + 1) * k];
        let mut acc = [[0.0f32; T]; 16];
        for c0 in (0..k16).step_by(16) {
            for (c, a) in acc.iter_mut().enumerate() {
                for (av, wv) in a.iter_mut().zip(&tile[c0 + c].0) {
                    *av = wv.mul_add(x[c0 + c], *av);
                }
            }
        }
        for (c, a) in acc.iter_mut().enumerate().take(k8 - k16) {
            for (av, wv) in a.iter_mut().zip(&tile[k16 + c].0) {
                *av = wv.mul_add(x[k16 + c], *av);
            }
        }
        let rows = T.min(n4 - t * T);
        for r in 0..rows {
            let v: [f32; 8] = std::array::from_fn(|l| acc[l][r] + acc[l + 8][r]);
            let s4: [f32; 4] = std::array::from_fn(|i| v[i] + v[i + 4]);
            let mut s = (s4[0] + s4[2]) + (s4[1] + s4[3]);
            for (c, col) in tile.iter().enumerate().skip(k8) {
                s += col.0[r] * x[c];
            }
            y[t * T + r] = b[t * T + r] + s;
        }
    }
}

/// [`tiles_portable`] in 512-bit registers: the sixteen accumulators of a
/// tile in sixteen registers, one aligned load and one broadcast per column.
///
/// # Safety
/// The CPU must support AVX-512F; `tiles` must hold `n4.div_ceil(16) · k`
/// columns (`k = x.len()`), `b` and `y` at least `n4` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn tiles_avx512(tiles: &[Lanes], n4: usize, x: &[f32], b: &[f32], y: &mut [f32]) {
    use std::arch::x86_64::*;
    let k = x.len();
    let count = n4.div_ceil(T);
    assert!(tiles.len() >= count * k && b.len() >= n4 && y.len() >= n4);
    let (k16, k8) = (k / 16 * 16, k / 8 * 8);
    let xp = x.as_ptr();
    for t in 0..count {
        // SAFETY: the assert above bounds every column, bias and output
        // read or written below; the loads are 64-byte aligned (`Lanes`).
        unsafe {
            let w = tiles.as_ptr().add(t * k).cast::<f32>();
            let mut acc = [_mm512_setzero_ps(); 16];
            let mut c0 = 0;
            while c0 < k16 {
                for (c, a) in acc.iter_mut().enumerate() {
                    let col = _mm512_load_ps(w.add((c0 + c) * T));
                    *a = _mm512_fmadd_ps(col, _mm512_set1_ps(*xp.add(c0 + c)), *a);
                }
                c0 += 16;
            }
            for (c, a) in acc.iter_mut().enumerate().take(k8 - k16) {
                let col = _mm512_load_ps(w.add((k16 + c) * T));
                *a = _mm512_fmadd_ps(col, _mm512_set1_ps(*xp.add(k16 + c)), *a);
            }
            let v: [__m512; 8] = std::array::from_fn(|l| _mm512_add_ps(acc[l], acc[l + 8]));
            let s4: [__m512; 4] = std::array::from_fn(|i| _mm512_add_ps(v[i], v[i + 4]));
            let mut s = _mm512_add_ps(_mm512_add_ps(s4[0], s4[2]), _mm512_add_ps(s4[1], s4[3]));
            for c in k8..k {
                let col = _mm512_load_ps(w.add(c * T));
                s = _mm512_add_ps(s, _mm512_mul_ps(col, _mm512_set1_ps(*xp.add(c))));
            }
            let rows = T.min(n4 - t * T);
            let mask: u16 = if rows == T {
                u16::MAX
            } else {
                (1u16 << rows) - 1
            };
            let bias = _mm512_maskz_loadu_ps(mask, b.as_ptr().add(t * T));
            _mm512_mask_storeu_ps(y.as_mut_ptr().add(t * T), mask, _mm512_add_ps(bias, s));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(len: usize, seed: u32) -> Vec<f32> {
        (0..len)
            .map(|i| (((i as u32).wrapping_mul(2654435761) ^ seed) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    /// The builds of the tiled GEMV this CPU runs.
    fn builds() -> Vec<Build> {
        #[allow(unused_mut)]
        let mut builds = vec![Build::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                builds.push(Build::Avx512);
            }
        }
        builds
    }

    /// Every build of the tiles gives the fused row-major body's bits (what
    /// `gemv_bias` runs wherever FMA exists), for row counts with and
    /// without partial tiles, half tiles and a rest, and column counts with
    /// and without 16- and 8-column tails.
    #[test]
    fn packed_gemv_is_gemv_bias_bit_for_bit() {
        for n in [1, 3, 4, 5, 8, 12, 13, 16, 17, 20, 28, 112, 256] {
            for k in [0, 1, 7, 8, 9, 15, 16, 17, 23, 24, 32, 40, 256] {
                let w = data(n * k, 6);
                let x = data(k, 7);
                let b = data(n, 8);
                let mut want = vec![0.0; n];
                super::super::gemv_fused(&w, &x, &b, &mut want);
                for build in builds() {
                    let packed = PackedWeight::with(&w, n, k, build);
                    let mut y = vec![f32::NAN; n];
                    packed.gemv(&x, &b, &mut y);
                    assert_eq!(bits(&y), bits(&want), "{build:?} n {n} k {k}");
                }
            }
        }
    }

    #[test]
    fn packed_gemv_writes_only_its_rows() {
        let (n, k) = (20, 9);
        let w = data(n * k, 1);
        let packed = PackedWeight::with(&w, n, k, Build::Portable);
        assert_eq!((packed.rows(), packed.cols()), (n, k));
        let (x, b) = (data(k, 2), data(n + 3, 3));
        let mut y = vec![0.0; n];
        packed.gemv(&x, &b, &mut y);
        let mut want = vec![0.0; n];
        super::super::gemv_fused(&w, &x, &b[..n], &mut want);
        assert_eq!(bits(&y), bits(&want));
    }
}
