//! The solver's inner loops: dot products of an `f32` feature row with the weight vector, the
//! weight update `w += delta * x`, and squared norms.
//!
//! Every kernel has a portable version ([`Kernels::Portable`], plain Rust written with lane
//! arrays so that the compiler vectorises it for the baseline target) and, on x86-64, an explicit
//! AVX2 + FMA version ([`Kernels::Avx2Fma`]) chosen at run time. Both follow the same blocked
//! summation, so they agree to a few `f32` ulps of the partial sums (tested below and in the
//! solver's tests).
//!
//! # Precision
//! Products are accumulated in `f32` lanes, 32 lanes at a time, over blocks of [`BLOCK`]
//! elements (each lane sums 8 products), and each block's lane sums are added into an `f64`
//! total. The fast part of the loop is pure `f32` (8 lanes per AVX2 register, fused multiply-add),
//! while the rounding error stays that of an 8-term `f32` sum per lane rather than of a
//! `d`-term one: about `1e-7` relative to `sum |x_j w_j|` however long the row.
//!
//! The weight vector is kept twice by the solver: an `f64` master that receives every update
//! (so that a million updates do not drift), and an `f32` mirror, rewritten from the master in
//! the same pass, that the dot product reads.

/// Elements per block of `f32` accumulation before the block's sum is added into `f64`.
pub const BLOCK: usize = 256;

/// Lanes of `f32` accumulators (four AVX2 registers).
const LANES: usize = 32;

/// Which implementation of the inner loops to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernels {
    /// Portable Rust, no explicit SIMD: the reference.
    Portable,
    /// x86-64 AVX2 with FMA3 (`std::arch`), used only where the CPU has both.
    Avx2Fma,
}

impl Kernels {
    /// The fastest implementation this CPU runs (checked once per call; cheap).
    pub fn detect() -> Kernels {
        if Kernels::Avx2Fma.is_supported() {
            Kernels::Avx2Fma
        } else {
            Kernels::Portable
        }
    }

    /// Whether this CPU (and this build's target) can run the implementation.
    pub fn is_supported(self) -> bool {
        match self {
            Kernels::Portable => true,
            Kernels::Avx2Fma => {
                #[cfg(target_arch = "x86_64")]
                {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    false
                }
            }
        }
    }

    /// `self` if the CPU supports it, otherwise [`Kernels::Portable`]: never an illegal
    /// instruction, whatever the caller asked for.
    pub fn or_portable(self) -> Kernels {
        if self.is_supported() {
            self
        } else {
            Kernels::Portable
        }
    }

    /// `sum_j x[j] * w[j]`, blocked `f32` accumulation into `f64` (see the module doc).
    /// Only the common prefix of the two slices is used.
    #[inline]
    pub fn dot(self, x: &[f32], w: &[f32]) -> f64 {
        let n = x.len().min(w.len());
        let (x, w) = (&x[..n], &w[..n]);
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernels::Avx2Fma if self.is_supported() => {
                // SAFETY: the CPU has AVX2 and FMA (checked just above); the slices have equal
                // lengths.
                unsafe { avx2::dot(x, w) }
            }
            _ => portable::dot(x, w),
        }
    }

    /// `sum_j x[j]^2` with the same blocked accumulation as [`Kernels::dot`].
    #[inline]
    pub fn sumsq(self, x: &[f32]) -> f64 {
        self.dot(x, x)
    }

    /// `w64[j] += delta * x[j]` in `f64`, then `w32[j] = w64[j] as f32`, for every `j`.
    /// Only the common prefix of the three slices is used.
    #[inline]
    pub fn axpy(self, delta: f64, x: &[f32], w64: &mut [f64], w32: &mut [f32]) {
        let n = x.len().min(w64.len()).min(w32.len());
        let (x, w64, w32) = (&x[..n], &mut w64[..n], &mut w32[..n]);
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernels::Avx2Fma if self.is_supported() => {
                // SAFETY: the CPU has AVX2 and FMA (checked just above); equal lengths.
                unsafe { avx2::axpy(delta, x, w64, w32) }
            }
            _ => portable::axpy(delta, x, w64, w32),
        }
    }
}

/// `sum_j x[j] * w[j]` with `f64` weights, accumulated in `f64`: the slow, exact-as-practical
/// path used once per solve for objectives and margins. Only the common prefix is used.
pub fn dot_f64(x: &[f32], w: &[f64]) -> f64 {
    let n = x.len().min(w.len());
    let (x, w) = (&x[..n], &w[..n]);
    let mut acc = [0f64; 8];
    let mut xc = x.chunks_exact(8);
    let mut wc = w.chunks_exact(8);
    for (xs, ws) in (&mut xc).zip(&mut wc) {
        for k in 0..8 {
            acc[k] += f64::from(xs[k]) * ws[k];
        }
    }
    let mut tail = 0f64;
    for (a, b) in xc.remainder().iter().zip(wc.remainder()) {
        tail += f64::from(*a) * b;
    }
    acc.iter().sum::<f64>() + tail
}

mod portable {
    use super::{BLOCK, LANES};

    pub(super) fn dot(x: &[f32], w: &[f32]) -> f64 {
        let mut total = 0f64;
        let mut xb = x.chunks_exact(BLOCK);
        let mut wb = w.chunks_exact(BLOCK);
        for (xs, ws) in (&mut xb).zip(&mut wb) {
            let mut acc = [0f32; LANES];
            for (xl, wl) in xs.chunks_exact(LANES).zip(ws.chunks_exact(LANES)) {
                for k in 0..LANES {
                    acc[k] += xl[k] * wl[k];
                }
            }
            total += f64::from(reduce(&acc));
        }
        // The last partial block: whole lane groups in f32, the rest in f64.
        let (xr, wr) = (xb.remainder(), wb.remainder());
        let mut acc = [0f32; LANES];
        let mut xl = xr.chunks_exact(LANES);
        let mut wl = wr.chunks_exact(LANES);
        for (xs, ws) in (&mut xl).zip(&mut wl) {
            for k in 0..LANES {
                acc[k] += xs[k] * ws[k];
            }
        }
        total += f64::from(reduce(&acc));
        for (a, b) in xl.remainder().iter().zip(wl.remainder()) {
            total += f64::from(*a) * f64::from(*b);
        }
        total
    }

    /// Sums 32 lanes in the same order as the AVX2 kernel: the four 8-lane registers first,
    /// then the eight lanes pairwise.
    #[inline]
    fn reduce(acc: &[f32; LANES]) -> f32 {
        let mut r = [0f32; 8];
        for k in 0..8 {
            r[k] = (acc[k] + acc[8 + k]) + (acc[16 + k] + acc[24 + k]);
        }
        ((r[0] + r[4]) + (r[2] + r[6])) + ((r[1] + r[5]) + (r[3] + r[7]))
    }

    pub(super) fn axpy(delta: f64, x: &[f32], w64: &mut [f64], w32: &mut [f32]) {
        for ((a, w), v) in x.iter().zip(w64.iter_mut()).zip(w32.iter_mut()) {
            *w += delta * f64::from(*a);
            *v = *w as f32;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{BLOCK, LANES};
    use std::arch::x86_64::*;

    /// Horizontal sum of the four accumulators, in the portable kernel's order, as `f64`s added
    /// to `tot` (two registers of four lanes).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fold(acc: [__m256; 4], tot: &mut [__m256d; 2]) {
        let s = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
        let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(s));
        let hi = _mm256_cvtps_pd(_mm256_extractf128_ps(s, 1));
        tot[0] = _mm256_add_pd(tot[0], lo);
        tot[1] = _mm256_add_pd(tot[1], hi);
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA; `x.len() == w.len()`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn dot(x: &[f32], w: &[f32]) -> f64 {
        debug_assert_eq!(x.len(), w.len());
        let n = x.len();
        let (px, pw) = (x.as_ptr(), w.as_ptr());
        let mut tot = [_mm256_setzero_pd(); 2];
        let mut j = 0;
        // SAFETY: every load reads 8 floats at an offset `j + 8k` with `j + LANES <= n`.
        unsafe {
            while j + BLOCK <= n {
                let mut acc = [_mm256_setzero_ps(); 4];
                let end = j + BLOCK;
                while j < end {
                    for (k, a) in acc.iter_mut().enumerate() {
                        let xv = _mm256_loadu_ps(px.add(j + 8 * k));
                        let wv = _mm256_loadu_ps(pw.add(j + 8 * k));
                        *a = _mm256_fmadd_ps(xv, wv, *a);
                    }
                    j += LANES;
                }
                fold(acc, &mut tot);
            }
            let mut acc = [_mm256_setzero_ps(); 4];
            while j + LANES <= n {
                for (k, a) in acc.iter_mut().enumerate() {
                    let xv = _mm256_loadu_ps(px.add(j + 8 * k));
                    let wv = _mm256_loadu_ps(pw.add(j + 8 * k));
                    *a = _mm256_fmadd_ps(xv, wv, *a);
                }
                j += LANES;
            }
            fold(acc, &mut tot);
        }
        let t = _mm256_add_pd(tot[0], tot[1]);
        let mut lanes = [0f64; 4];
        // SAFETY: `lanes` holds four f64.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), t) };
        let mut total = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]);
        for k in j..n {
            total += f64::from(x[k]) * f64::from(w[k]);
        }
        total
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA; the three slices have the same length.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn axpy(delta: f64, x: &[f32], w64: &mut [f64], w32: &mut [f32]) {
        debug_assert!(x.len() == w64.len() && x.len() == w32.len());
        let n = x.len();
        let d = _mm256_set1_pd(delta);
        let (px, p64, p32) = (x.as_ptr(), w64.as_mut_ptr(), w32.as_mut_ptr());
        let mut j = 0;
        // SAFETY: every access covers `[j, j + 8)` with `j + 8 <= n`.
        unsafe {
            while j + 8 <= n {
                let xv = _mm256_loadu_ps(px.add(j));
                let xlo = _mm256_cvtps_pd(_mm256_castps256_ps128(xv));
                let xhi = _mm256_cvtps_pd(_mm256_extractf128_ps(xv, 1));
                let lo = _mm256_fmadd_pd(d, xlo, _mm256_loadu_pd(p64.add(j)));
                let hi = _mm256_fmadd_pd(d, xhi, _mm256_loadu_pd(p64.add(j + 4)));
                _mm256_storeu_pd(p64.add(j), lo);
                _mm256_storeu_pd(p64.add(j + 4), hi);
                let f = _mm256_set_m128(_mm256_cvtpd_ps(hi), _mm256_cvtpd_ps(lo));
                _mm256_storeu_ps(p32.add(j), f);
                j += 8;
            }
        }
        for k in j..n {
            w64[k] += delta * f64::from(x[k]);
            w32[k] = w64[k] as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn vec_f32(rng: &mut SplitMix64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| lo + (hi - lo) * rng.next_f32()).collect()
    }

    #[test]
    fn dot_is_accurate_and_levels_agree() {
        let mut rng = SplitMix64::new(7);
        for &n in &[
            0usize, 1, 7, 31, 32, 33, 255, 256, 257, 300, 320, 1000, 5120, 5121,
        ] {
            let x = vec_f32(&mut rng, n, 0.0, 3.0);
            let w = vec_f32(&mut rng, n, -2.0, 2.0);
            let exact: f64 = x
                .iter()
                .zip(&w)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum();
            let scale: f64 = x
                .iter()
                .zip(&w)
                .map(|(a, b)| f64::from((a * b).abs()))
                .sum();
            let tol = 1e-6 * scale.max(1.0);
            for k in [Kernels::Portable, Kernels::Avx2Fma] {
                let k = k.or_portable();
                let got = k.dot(&x, &w);
                assert!((got - exact).abs() <= tol, "{k:?} n={n}: {got} vs {exact}");
            }
            let p = Kernels::Portable.dot(&x, &w);
            let v = Kernels::Avx2Fma.or_portable().dot(&x, &w);
            assert!((p - v).abs() <= tol, "levels disagree at n={n}: {p} vs {v}");
            assert!(
                (dot_f64(&x, &w.iter().map(|&v| f64::from(v)).collect::<Vec<_>>()) - exact).abs()
                    <= 1e-12 * scale.max(1.0)
            );
        }
    }

    #[test]
    fn axpy_levels_agree() {
        let mut rng = SplitMix64::new(9);
        for &n in &[0usize, 1, 7, 8, 9, 320, 5121] {
            let x = vec_f32(&mut rng, n, 0.0, 3.0);
            let w0: Vec<f64> = (0..n).map(|_| rng.next_f64() - 0.5).collect();
            let mut a64 = w0.clone();
            let mut a32 = vec![0f32; n];
            let mut b64 = w0.clone();
            let mut b32 = vec![0f32; n];
            Kernels::Portable.axpy(-0.37, &x, &mut a64, &mut a32);
            Kernels::Avx2Fma
                .or_portable()
                .axpy(-0.37, &x, &mut b64, &mut b32);
            for j in 0..n {
                assert!((a64[j] - b64[j]).abs() <= 1e-15, "n={n} j={j}");
                assert!(
                    (a32[j] - b32[j]).abs() <= f32::EPSILON * a32[j].abs(),
                    "n={n} j={j}"
                );
                assert_eq!(a32[j], a64[j] as f32);
            }
        }
    }
}
