//! Hand-written AVX2 kernels for the channel stages the compiler cannot vectorise on its own
//! (an interleaved RGB load, table lookups). Each computes exactly what its portable twin in
//! `channels.rs` computes, operation for operation (no FMA contraction, the same association), so
//! the two agree to the bit; `tests/simd_twins.rs` checks that on odd sizes.
//!
//! Every function here is `unsafe` for one reason only: it must run on a CPU with AVX2 and FMA
//! (the callers check [`crate::CpuLevel::Avx2Fma`] at run time). Memory is accessed through
//! slices whose bounds are checked once per row before the unchecked vector loads, as noted at
//! each load.

use super::{ACOS_B, ACOS_N, LuvTables, grad_px, luv_px};
use std::arch::x86_64::*;

/// RGB to LUV of one row: `rgb` holds `3 * l.len()` bytes; `l`, `u`, `v` are the output rows.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn luv_row(
    t: &LuvTables,
    rgb: &[u8],
    l: &mut [f32],
    u: &mut [f32],
    v: &mut [f32],
) {
    let w = l.len();
    assert!(rgb.len() >= 3 * w && u.len() >= w && v.len() >= w);
    let (c13un, c13vn) = (13.0 * t.un, 13.0 * t.vn);
    // Byte shuffles taking R, G, B of 4 pixels (12 bytes) of a 128-bit lane into 4 u32s.
    let sel = |o: i8| {
        _mm256_setr_epi8(
            o,
            -1,
            -1,
            -1,
            o + 3,
            -1,
            -1,
            -1,
            o + 6,
            -1,
            -1,
            -1,
            o + 9,
            -1,
            -1,
            -1,
            o,
            -1,
            -1,
            -1,
            o + 3,
            -1,
            -1,
            -1,
            o + 6,
            -1,
            -1,
            -1,
            o + 9,
            -1,
            -1,
            -1,
        )
    };
    let (sr, sg, sb) = (sel(0), sel(1), sel(2));
    let m = |i: usize, j: usize| _mm256_set1_ps(t.m[i][j]);
    let (m00, m01, m02) = (m(0, 0), m(0, 1), m(0, 2));
    let (m10, m11, m12) = (m(1, 0), m(1, 1), m(1, 2));
    let (m20, m21, m22) = (m(2, 0), m(2, 1), m(2, 2));
    let (k1024, k15, k3, k1, keps) = (
        _mm256_set1_ps(1024.0),
        _mm256_set1_ps(15.0),
        _mm256_set1_ps(3.0),
        _mm256_set1_ps(1.0),
        _mm256_set1_ps(1e-35),
    );
    let (k52, k117) = (_mm256_set1_ps(52.0), _mm256_set1_ps(117.0));
    let (kun, kvn) = (_mm256_set1_ps(c13un), _mm256_set1_ps(c13vn));
    let (kminu, kminv) = (_mm256_set1_ps(t.minu), _mm256_set1_ps(t.minv));
    let imax = _mm256_set1_epi32(1063);
    let mut x = 0;
    // Two 16-byte loads at 3x and 3x + 12 read bytes 3x..3x+28: in bounds while 3x + 28 <= 3w.
    while 3 * x + 28 <= 3 * w {
        // SAFETY: bytes 3x..3x+28 are inside `rgb` (loop condition, `rgb.len() >= 3w`).
        let (lo, hi) = unsafe {
            let p = rgb.as_ptr().add(3 * x);
            (
                _mm_loadu_si128(p as *const __m128i),
                _mm_loadu_si128(p.add(12) as *const __m128i),
            )
        };
        let px = _mm256_set_m128i(hi, lo);
        let r = _mm256_cvtepi32_ps(_mm256_shuffle_epi8(px, sr));
        let g = _mm256_cvtepi32_ps(_mm256_shuffle_epi8(px, sg));
        let b = _mm256_cvtepi32_ps(_mm256_shuffle_epi8(px, sb));
        let xx = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(m00, r), _mm256_mul_ps(m01, g)),
            _mm256_mul_ps(m02, b),
        );
        let yy = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(m10, r), _mm256_mul_ps(m11, g)),
            _mm256_mul_ps(m12, b),
        );
        let zz = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(m20, r), _mm256_mul_ps(m21, g)),
            _mm256_mul_ps(m22, b),
        );
        // yy >= 0, so truncation equals the scalar `as usize`; clamp to the table.
        let idx = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_mul_ps(yy, k1024)), imax);
        // SAFETY: every index is in 0..=1063 and the table has 1064 entries.
        let lv = unsafe { _mm256_i32gather_ps::<4>(t.l.as_ptr(), idx) };
        let den = _mm256_add_ps(
            _mm256_add_ps(
                _mm256_add_ps(xx, _mm256_mul_ps(k15, yy)),
                _mm256_mul_ps(k3, zz),
            ),
            keps,
        );
        let zi = _mm256_div_ps(k1, den);
        let uu = _mm256_sub_ps(
            _mm256_mul_ps(
                lv,
                _mm256_sub_ps(_mm256_mul_ps(_mm256_mul_ps(k52, xx), zi), kun),
            ),
            kminu,
        );
        let vv = _mm256_sub_ps(
            _mm256_mul_ps(
                lv,
                _mm256_sub_ps(_mm256_mul_ps(_mm256_mul_ps(k117, yy), zi), kvn),
            ),
            kminv,
        );
        // SAFETY: x + 8 <= w (3x + 28 <= 3w implies x + 8 <= w) and each row is w long.
        unsafe {
            _mm256_storeu_ps(l.as_mut_ptr().add(x), lv);
            _mm256_storeu_ps(u.as_mut_ptr().add(x), uu);
            _mm256_storeu_ps(v.as_mut_ptr().add(x), vv);
        }
        x += 8;
    }
    for x in x..w {
        let (a, b, c) = luv_px(t, rgb[3 * x], rgb[3 * x + 1], rgb[3 * x + 2]);
        l[x] = a;
        u[x] = b;
        v[x] = c;
    }
}

/// Gradient magnitude and orientation of one row (the body of `grad_row_portable`):
/// `rows[c] = [ym, y, yp]` are channel `c`'s rows (each at least `w` long, `w >= 2`), `ry`
/// the vertical factor (0.5, or 1 at the image's top and bottom rows).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn grad_row(
    rows: &[[&[f32]; 3]],
    w: usize,
    ry: f32,
    acos: &[f32],
    mrow: &mut [f32],
    orow: &mut [f32],
) {
    assert!(!rows.is_empty() && w >= 2 && mrow.len() >= w && orow.len() >= w);
    assert!(rows.iter().all(|r| r.iter().all(|r| r.len() >= w)));
    assert!(acos.len() == (2 * ACOS_N + 2 * ACOS_B) as usize);
    let (half, kry) = (_mm256_set1_ps(0.5), _mm256_set1_ps(ry));
    let (one, big, tiny, k1e4) = (
        _mm256_set1_ps(1.0),
        _mm256_set1_ps(1e10),
        _mm256_set1_ps(1e-10),
        _mm256_set1_ps(10000.0),
    );
    let sign = _mm256_set1_ps(-0.0);
    let (lo, hi) = (
        _mm256_set1_ps(-(ACOS_N + ACOS_B) as f32),
        _mm256_set1_ps((ACOS_N + ACOS_B - 1) as f32),
    );
    let off = _mm256_set1_epi32(ACOS_N + ACOS_B);
    let mut x = 1;
    // Interior columns x..x+8 with x >= 1 and x + 8 <= w - 1: reads columns x-1..x+9 <= w.
    while x + 9 <= w {
        let mut m = _mm256_setzero_ps();
        let mut bx = m;
        let mut by = m;
        for (c, [ra, row, rb]) in rows.iter().enumerate() {
            // SAFETY: columns x-1..x+9 <= w of rows at least w long (asserted above).
            let (l, r, a, b) = unsafe {
                (
                    _mm256_loadu_ps(row.as_ptr().add(x - 1)),
                    _mm256_loadu_ps(row.as_ptr().add(x + 1)),
                    _mm256_loadu_ps(ra.as_ptr().add(x)),
                    _mm256_loadu_ps(rb.as_ptr().add(x)),
                )
            };
            let gx = _mm256_mul_ps(_mm256_sub_ps(r, l), half);
            let gy = _mm256_mul_ps(_mm256_sub_ps(b, a), kry);
            let m2 = _mm256_add_ps(_mm256_mul_ps(gx, gx), _mm256_mul_ps(gy, gy));
            if c == 0 {
                (m, bx, by) = (m2, gx, gy);
            } else {
                let take = _mm256_cmp_ps::<_CMP_GT_OQ>(m2, m);
                m = _mm256_blendv_ps(m, m2, take);
                bx = _mm256_blendv_ps(bx, gx, take);
                by = _mm256_blendv_ps(by, gy, take);
            }
        }
        let mm = _mm256_sqrt_ps(m);
        let minv = _mm256_min_ps(_mm256_div_ps(one, mm), big);
        let mag = _mm256_max_ps(mm, tiny);
        let g = _mm256_mul_ps(_mm256_mul_ps(bx, minv), k1e4);
        let g = _mm256_xor_ps(g, _mm256_and_ps(by, sign));
        // max/min return the second operand when the first is NaN, as f32::max/min do here.
        let g = _mm256_min_ps(_mm256_max_ps(g, lo), hi);
        let idx = _mm256_add_epi32(_mm256_cvttps_epi32(g), off);
        // SAFETY: g is in [lo, hi], so idx is in 0..2 * (ACOS_N + ACOS_B) = acos.len().
        let o = unsafe { _mm256_i32gather_ps::<4>(acos.as_ptr(), idx) };
        // SAFETY: x + 8 <= w and both rows are at least w long.
        unsafe {
            _mm256_storeu_ps(mrow.as_mut_ptr().add(x), mag);
            _mm256_storeu_ps(orow.as_mut_ptr().add(x), o);
        }
        x += 8;
    }
    for x in std::iter::once(0).chain(x..w) {
        let (m, o) = grad_px(rows, w, x, ry, acos);
        mrow[x] = m;
        orow[x] = o;
    }
}

/// Orientation histograms of one row of 4x4 cells (`grad_hist_impl` with `bin == 4` and
/// `n_orients <= 8`): cell row `yb` of the tight `w`-wide planes `mag` and `ori`, into
/// `hist[k * plane + yb * wb + xb]`. Sums in the portable code's order: each column down the
/// cell's four rows, then the cell's four columns left to right.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn hist_row4(
    mag: &[f32],
    ori: &[f32],
    w: usize,
    yb: usize,
    wb: usize,
    n_orients: usize,
    plane: usize,
    hist: &mut [f32],
) {
    // One instance per orientation count, so that the bins' sums stay in registers.
    // SAFETY (for every call): AVX2 and FMA by this function's contract.
    unsafe {
        match n_orients {
            1 => hist_row4_n::<1>(mag, ori, w, yb, wb, plane, hist),
            2 => hist_row4_n::<2>(mag, ori, w, yb, wb, plane, hist),
            3 => hist_row4_n::<3>(mag, ori, w, yb, wb, plane, hist),
            4 => hist_row4_n::<4>(mag, ori, w, yb, wb, plane, hist),
            5 => hist_row4_n::<5>(mag, ori, w, yb, wb, plane, hist),
            6 => hist_row4_n::<6>(mag, ori, w, yb, wb, plane, hist),
            7 => hist_row4_n::<7>(mag, ori, w, yb, wb, plane, hist),
            8 => hist_row4_n::<8>(mag, ori, w, yb, wb, plane, hist),
            _ => panic!("hist_row4 takes 1 to 8 orientations, not {n_orients}"),
        }
    }
}

/// [`hist_row4`] for `NO` orientations.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn hist_row4_n<const NO: usize>(
    mag: &[f32],
    ori: &[f32],
    w: usize,
    yb: usize,
    wb: usize,
    plane: usize,
    hist: &mut [f32],
) {
    const BIN: usize = 4;
    assert!((1..=8).contains(&NO) && wb * BIN <= w);
    assert!(mag.len() >= (yb * BIN + BIN) * w && ori.len() >= (yb * BIN + BIN) * w);
    assert!(hist.len() >= (NO - 1) * plane + yb * wb + wb && yb * wb + wb <= plane);
    let nf = NO as f32;
    let o_mult = _mm256_set1_ps(NO as f32 / std::f32::consts::PI);
    let norm = _mm256_set1_ps(1.0 / BIN as f32 / BIN as f32);
    let (zero, knf) = (_mm256_setzero_ps(), _mm256_set1_ps(nf));
    let w0 = wb * BIN;
    let mut x = 0;
    while x + 8 <= w0 {
        let mut acc = [zero; NO];
        for dy in 0..BIN {
            let o = (yb * BIN + dy) * w + x;
            // SAFETY: row yb*4+dy < h0 and columns x..x+8 <= w0 <= w (asserted above).
            let (mr, or) = unsafe {
                (
                    _mm256_loadu_ps(mag.as_ptr().add(o)),
                    _mm256_loadu_ps(ori.as_ptr().add(o)),
                )
            };
            let of = _mm256_min_ps(_mm256_max_ps(_mm256_mul_ps(or, o_mult), zero), knf);
            let o0 = _mm256_cvtepi32_ps(_mm256_cvttps_epi32(of));
            let od = _mm256_sub_ps(of, o0);
            let m = _mm256_mul_ps(mr, norm);
            let m1 = _mm256_mul_ps(od, m);
            let m0 = _mm256_sub_ps(m, m1);
            let b = _mm256_andnot_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(o0, knf), o0);
            // Bin k takes m0 where b == k and m1 where b == k - 1 (mod NO): walk the bins
            // carrying the previous bin's mask.
            let mut prev = _mm256_cmp_ps::<_CMP_EQ_OQ>(b, _mm256_set1_ps((NO - 1) as f32));
            for (k, a) in acc.iter_mut().enumerate() {
                let eq = if k == NO - 1 {
                    // The last bin's mask was computed first.
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(b, _mm256_set1_ps((NO - 1) as f32))
                } else {
                    _mm256_cmp_ps::<_CMP_EQ_OQ>(b, _mm256_set1_ps(k as f32))
                };
                let t = _mm256_add_ps(_mm256_and_ps(eq, m0), _mm256_and_ps(prev, m1));
                *a = _mm256_add_ps(*a, t);
                prev = eq;
            }
        }
        let xb = x / BIN;
        for (k, &a) in acc.iter().enumerate() {
            // Within each 128-bit lane (one cell): ((a0 + a1) + a2) + a3 in element 0.
            let s = _mm256_add_ps(a, _mm256_permute_ps::<0b01>(a));
            let s = _mm256_add_ps(s, _mm256_permute_ps::<0b10>(a));
            let s = _mm256_add_ps(s, _mm256_permute_ps::<0b11>(a));
            let i = k * plane + yb * wb + xb;
            hist[i] = _mm256_cvtss_f32(s);
            hist[i + 1] = _mm_cvtss_f32(_mm256_extractf128_ps::<1>(s));
        }
        x += 8;
    }
    for xb in x / BIN..wb {
        super::hist_cell4(mag, ori, w, xb, yb, wb, NO, plane, hist);
    }
}
