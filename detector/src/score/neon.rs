//! The NEON back end (aarch64 only): 4 lanes, register tiles of up to 4 rows x 4 vectors
//! (16 accumulators, 4 loaded feature vectors and 1 broadcast weight of the 32 `v` registers).
//!
//! The loop body is [`super::tiled`]; NEON is part of every aarch64 target, so no
//! `#[target_feature]` or run-time check is needed. The tiling and tails of this exact shape are
//! tested on every machine through the emulated 4-lane `Lanes` in `tiled::emulated`; only the
//! five intrinsic wrappers below are specific to this file.

// Value-only NEON intrinsics (`vdupq_n_f32`, `vfmaq_f32`) are `unsafe fn`s in older toolchains
// and safe ones in newer; keep the `unsafe` blocks and accept both.
#![allow(unused_unsafe)]

use std::arch::aarch64::{
    float32x4_t, vdupq_n_f32, vfmaq_f32, vld1q_dup_f32, vld1q_f32, vst1q_f32,
};

use super::Job;
use super::tiled::{self, Geometry, Lanes};

/// One `v` register of 4 floats.
#[derive(Clone, Copy)]
pub(super) struct Neon(float32x4_t);

impl Lanes for Neon {
    type Elem = f32;
    const N: usize = 4;
    const ROWS: usize = 4;
    const COLS: usize = 4;

    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        // SAFETY: NEON is always available on aarch64.
        Neon(unsafe { vdupq_n_f32(x) })
    }

    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        // SAFETY: the caller guarantees p..p + 4 is readable; vld1q has no alignment need.
        Neon(unsafe { vld1q_f32(p) })
    }

    #[inline(always)]
    unsafe fn broadcast(p: *const f32) -> Self {
        // SAFETY: the caller guarantees *p is readable.
        Neon(unsafe { vld1q_dup_f32(p) })
    }

    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        // SAFETY: NEON is always available on aarch64. vfmaq_f32(acc, a, b) = acc + a * b, fused.
        Neon(unsafe { vfmaq_f32(self.0, a.0, b.0) })
    }

    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        // SAFETY: the caller guarantees p..p + 4 is writable; vst1q has no alignment need.
        unsafe { vst1q_f32(p, self.0) }
    }

    unsafe fn tile(rows: usize, cols: usize, g: &Geometry, r0: usize, x0: usize) {
        macro_rules! table {
            ($($r:literal $k:literal),*) => {
                match (rows, cols) {
                    // SAFETY: forwarded from the caller (`tile`'s contract).
                    $(($r, $k) => unsafe { tile::<$r, $k>(g, r0, x0) },)*
                    _ => unreachable!("NEON tile of {rows} x {cols} vectors"),
                }
            };
        }
        table!(1 1, 1 2, 1 3, 1 4, 2 1, 2 2, 2 3, 2 4, 3 1, 3 2, 3 3, 3 4, 4 1, 4 2, 4 3, 4 4);
    }
}

/// [`tiled::tile`] for NEON, one function per tile shape (kept out of line so that the table
/// above stays a small dispatcher).
///
/// # Safety
/// The arguments must satisfy [`tiled::tile`]'s contract.
#[inline(never)]
unsafe fn tile<const R: usize, const K: usize>(g: &Geometry, r0: usize, x0: usize) {
    // SAFETY: forwarded from the caller; NEON is always available on aarch64.
    unsafe { tiled::tile::<Neon, R, K>(g, r0, x0) }
}

/// Scores a validated job into `out` with NEON.
///
/// # Safety
/// `out` must be the buffer `job` was validated against (at least `out_w * out_h` long).
pub(super) unsafe fn score(job: &Job<'_>, out: &mut [f32]) {
    if job.out_w < Neon::N {
        return super::scalar::score(job, out);
    }
    let g = Geometry::new(job, out);
    // SAFETY: NEON is always present on aarch64, `g` comes from a validated job whose borrows
    // outlive this call, and out_w >= 4 was just checked.
    unsafe { tiled::drive::<Neon>(&g) }
}
