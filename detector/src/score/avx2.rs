//! The AVX2 + FMA back end: 8 lanes, register tiles of up to 6 rows x 2 vectors (12
//! accumulators, 2 loaded feature vectors and 1 broadcast weight: 15 of the 16 `ymm` registers).
//!
//! Why 6 x 2: it issues 8 loads per 12 FMAs in the steady state and leaves one register spare.
//! A 4 x 3 tile (7 loads per 12 FMAs) needs all 16 registers, and LLVM's allocator then spills
//! and shuffles accumulators inside the hot loop (measured at about 40% of peak, against about
//! 90% for 6 x 2).
//!
//! The loop body is [`super::tiled`]; this file supplies the intrinsics and instantiates every
//! tile shape inside a `#[target_feature(enable = "avx2,fma")]` function, so that the
//! `#[inline(always)]` generic code is compiled with those features.

use std::arch::x86_64::{
    __m256, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_storeu_ps,
};

use super::Job;
use super::tiled::{self, Geometry, Lanes};

/// One `ymm` register of 8 floats.
#[derive(Clone, Copy)]
pub(super) struct Avx2(__m256);

impl Lanes for Avx2 {
    type Elem = f32;
    const N: usize = 8;
    const ROWS: usize = 6;
    const COLS: usize = 2;

    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        // SAFETY: the caller guarantees AVX is available.
        Avx2(unsafe { _mm256_set1_ps(x) })
    }

    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        // SAFETY: the caller guarantees AVX and that p..p + 8 is readable; loadu is unaligned.
        Avx2(unsafe { _mm256_loadu_ps(p) })
    }

    #[inline(always)]
    unsafe fn broadcast(p: *const f32) -> Self {
        // SAFETY: the caller guarantees AVX and that *p is readable.
        Avx2(unsafe { _mm256_broadcast_ss(&*p) })
    }

    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        // SAFETY: the caller guarantees FMA is available.
        Avx2(unsafe { _mm256_fmadd_ps(a.0, b.0, self.0) })
    }

    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        // SAFETY: the caller guarantees AVX and that p..p + 8 is writable; storeu is unaligned.
        unsafe { _mm256_storeu_ps(p, self.0) }
    }

    unsafe fn tile(rows: usize, cols: usize, g: &Geometry, r0: usize, x0: usize) {
        macro_rules! table {
            ($($r:literal $k:literal),*) => {
                match (rows, cols) {
                    // SAFETY: forwarded from the caller (AVX2 + FMA present, `tile`'s contract).
                    $(($r, $k) => unsafe { tile::<$r, $k>(g, r0, x0) },)*
                    _ => unreachable!("AVX2 tile of {rows} x {cols} vectors"),
                }
            };
        }
        table!(1 1, 1 2, 2 1, 2 2, 3 1, 3 2, 4 1, 4 2, 5 1, 5 2, 6 1, 6 2);
    }
}

/// [`tiled::tile`] compiled with AVX2 and FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA; the arguments must satisfy [`tiled::tile`]'s contract.
#[target_feature(enable = "avx2,fma")]
unsafe fn tile<const R: usize, const K: usize>(g: &Geometry, r0: usize, x0: usize) {
    // SAFETY: forwarded from the caller; this function enables the features `Avx2` needs.
    unsafe { tiled::tile::<Avx2, R, K>(g, r0, x0) }
}

/// Scores a validated job into `out` with AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA (`CpuLevel::Avx2Fma.is_supported()`), and `out` must be the
/// buffer `job` was validated against (at least `out_w * out_h` long).
pub(super) unsafe fn score(job: &Job<'_>, out: &mut [f32]) {
    if job.out_w < Avx2::N {
        return super::scalar::score(job, out);
    }
    let g = Geometry::new(job, out);
    // SAFETY: AVX2 + FMA are present (the caller's contract), `g` comes from a validated job
    // whose borrows outlive this call, and out_w >= 8 was just checked.
    unsafe { tiled::drive::<Avx2>(&g) }
}
