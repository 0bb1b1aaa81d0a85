//! The core's fused multiply-add peak, measured, so benches can say how close a kernel gets.
//!
//! [`measure_fma_peak`] runs a loop of independent FMA chains on registers only (no memory
//! traffic): enough accumulators to cover the FMA latency on every pipe (12 `ymm` on AVX2, 16
//! `v` registers on NEON), each updated as `acc = acc * a + b` with `a` just below one so the
//! values settle and never become denormal. Every FMA lane counts as 2 flops. The level
//! [`CpuLevel::Scalar`] measures separate multiply and add on plain `f32` accumulators (also 2
//! flops per pair), whatever the compiler makes of them: it vectorises them as it
//! vectorises the scalar kernel (SSE2 on x86-64), so this is the peak of portable code, and the
//! scalar kernel's ratio is against that. Use it with
//! [`super::scorer_flops`]: `kernel_flops_per_sec / peak.flops_per_sec`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use crate::cpu::CpuLevel;

/// Flops of one dense score map (also at [`super::scorer_flops`]).
pub use super::scorer_flops;

/// The outcome of [`measure_fma_peak`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakResult {
    /// The level actually measured (`Scalar` if the requested one is not supported here).
    pub level: CpuLevel,
    /// Best rate over the timed batches, in flops per second (2 per FMA lane).
    pub flops_per_sec: f64,
    /// `f32` lanes per FMA instruction (8 on AVX2, 4 on NEON; 1 for scalar, counted per `f32`).
    pub lanes: usize,
    /// Independent accumulators in the loop (registers; `f32` values for scalar).
    pub accumulators: usize,
    /// Total wall-clock time spent in timed batches, in seconds.
    pub seconds: f64,
    /// Number of timed batches (the rate is the best of them).
    pub batches: usize,
}

impl PeakResult {
    /// `flops_per_sec` in GFLOP/s.
    pub fn gflops(&self) -> f64 {
        self.flops_per_sec * 1e-9
    }
}

/// Measures the FMA peak of one core at `level` for at least `min_seconds` (at least one batch
/// of about 2 ms; the result is the best batch, which on a busy machine is the
/// one least disturbed). Falls back to scalar if `level` is not
/// supported on this CPU.
pub fn measure_fma_peak(level: CpuLevel, min_seconds: f64) -> PeakResult {
    let level = if level.is_supported() {
        level
    } else {
        CpuLevel::Scalar
    };
    let (lanes, accumulators) = shape(level);
    let flops_per_iter = (2 * lanes * accumulators) as f64;
    // Calibrate: grow the batch until it takes about 2 ms (short batches make the best one a
    // good estimate of the undisturbed rate when other processes share the core).
    let mut iters: u64 = 1 << 12;
    loop {
        let t = time(level, iters);
        if t >= Duration::from_millis(2) || iters >= 1 << 40 {
            break;
        }
        iters *= 2;
    }
    let deadline = Duration::from_secs_f64(min_seconds.max(0.0));
    let (mut best, mut total, mut batches) = (0.0f64, Duration::ZERO, 0usize);
    while batches == 0 || total < deadline {
        let t = time(level, iters);
        total += t;
        batches += 1;
        best = best.max(flops_per_iter * iters as f64 / t.as_secs_f64().max(1e-12));
    }
    PeakResult {
        level,
        flops_per_sec: best,
        lanes,
        accumulators,
        seconds: total.as_secs_f64(),
        batches,
    }
}

/// Independent `f32` chains of the scalar loop.
const SCALAR_CHAINS: usize = 32;

/// `(lanes, accumulators)` of the loop for a supported level.
fn shape(level: CpuLevel) -> (usize, usize) {
    match level {
        CpuLevel::Avx2Fma => (8, 12),
        CpuLevel::Neon => (4, 16),
        CpuLevel::Scalar => (1, SCALAR_CHAINS),
    }
}

/// Runs `iters` iterations of the loop for a supported `level` and times them.
fn time(level: CpuLevel, iters: u64) -> Duration {
    let (a, b) = (black_box(0.999_999_f32), black_box(1e-7_f32));
    let start = Instant::now();
    let sink = match level {
        #[cfg(target_arch = "x86_64")]
        CpuLevel::Avx2Fma => {
            // SAFETY: `measure_fma_peak` only passes levels that `is_supported` accepted, so
            // the CPU has AVX2 and FMA.
            unsafe { avx2::fma_loop(iters, a, b) }
        }
        #[cfg(target_arch = "aarch64")]
        CpuLevel::Neon => neon::fma_loop(iters, a, b),
        _ => scalar_loop(iters, a, b),
    };
    let t = start.elapsed();
    black_box(sink);
    t
}

/// 32 independent multiply-add chains on plain `f32`, left for the compiler to vectorise as it
/// vectorises the scalar kernel (SSE2 on x86-64: 8 registers of 4 lanes; more chains spill).
fn scalar_loop(iters: u64, a: f32, b: f32) -> f32 {
    let mut acc = black_box([1.0f32; SCALAR_CHAINS]);
    for _ in 0..iters {
        for x in acc.iter_mut() {
            *x = *x * a + b;
        }
    }
    acc.iter().sum()
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::{
        __m256, _mm_cvtss_f32, _mm256_add_ps, _mm256_castps256_ps128, _mm256_fmadd_ps,
        _mm256_set1_ps,
    };

    /// `iters` iterations of 12 independent `ymm` FMA chains; returns a value depending on all.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    // The intrinsics are `unsafe fn`s in older toolchains and safe in a function with these
    // features in newer ones; keep the `unsafe` block and accept both.
    #[allow(unused_unsafe)]
    pub(super) unsafe fn fma_loop(iters: u64, a: f32, b: f32) -> f32 {
        // SAFETY: the caller guarantees AVX2 and FMA; nothing here touches memory.
        unsafe {
            let (va, vb) = (_mm256_set1_ps(a), _mm256_set1_ps(b));
            let mut acc: [__m256; 12] = [_mm256_set1_ps(1.0); 12];
            for _ in 0..iters {
                // Fully unrolled by the compiler: 12 independent FMAs per iteration.
                for x in acc.iter_mut() {
                    *x = _mm256_fmadd_ps(*x, va, vb);
                }
            }
            let mut s = acc[0];
            for x in &acc[1..] {
                s = _mm256_add_ps(s, *x);
            }
            _mm_cvtss_f32(_mm256_castps256_ps128(s))
        }
    }
}

#[cfg(target_arch = "aarch64")]
mod neon {
    // Value-only NEON intrinsics are `unsafe fn`s in older toolchains, safe in newer ones.
    #![allow(unused_unsafe)]
    use std::arch::aarch64::{float32x4_t, vaddq_f32, vdupq_n_f32, vfmaq_f32, vgetq_lane_f32};

    /// `iters` iterations of 16 independent `v`-register FMA chains.
    pub(super) fn fma_loop(iters: u64, a: f32, b: f32) -> f32 {
        // SAFETY: NEON is always available on aarch64 and nothing here touches memory.
        unsafe {
            let (va, vb) = (vdupq_n_f32(a), vdupq_n_f32(b));
            let mut acc: [float32x4_t; 16] = [vdupq_n_f32(1.0); 16];
            for _ in 0..iters {
                for x in acc.iter_mut() {
                    *x = vfmaq_f32(vb, *x, va);
                }
            }
            let mut s = acc[0];
            for x in &acc[1..] {
                s = vaddq_f32(s, *x);
            }
            vgetq_lane_f32::<0>(s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_is_positive_for_every_supported_level() {
        for level in CpuLevel::supported() {
            let p = measure_fma_peak(level, 0.0);
            assert_eq!(p.level, level);
            assert!(
                p.flops_per_sec.is_finite() && p.flops_per_sec > 1e6,
                "{p:?}"
            );
            assert!(p.batches >= 1);
        }
    }

    #[test]
    fn unsupported_level_falls_back_to_scalar() {
        #[cfg(target_arch = "x86_64")]
        assert_eq!(
            measure_fma_peak(CpuLevel::Neon, 0.0).level,
            CpuLevel::Scalar
        );
        #[cfg(target_arch = "aarch64")]
        assert_eq!(
            measure_fma_peak(CpuLevel::Avx2Fma, 0.0).level,
            CpuLevel::Scalar
        );
    }
}
