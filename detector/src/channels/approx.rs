//! One approximated channel plane of the pyramid in a single pass over its rows: resampled
//! with the power law's gain, smoothed by the triangle filter (radius in `(0, 1]`, the
//! toolbox's `smooth = 1`) and written straight into the interior of its padded plane, the
//! border replicated or zeroed.
//!
//! Each resampled row is made once, into a ring of three, just before the smoothing needs it,
//! so the unsmoothed plane is never stored. The operations are those of
//! [`Resampler::plane_at`] then [`super::conv_tri_strided`] then the padding, in the same
//! order on the same values: bit-identical to the separate passes (tested), at every level.

use super::{Resampler, reflect, tri1_row};
use crate::cpu::CpuLevel;

/// Scratch rows of [`resample_smooth_pad`], grown to the widest plane seen.
#[derive(Clone, Debug, Default)]
pub(crate) struct ApproxBufs {
    ring: Vec<f32>,
    row: Vec<f32>,
    tmp: Vec<f32>,
}

impl ApproxBufs {
    /// Floats held.
    pub(crate) fn capacity_floats(&self) -> usize {
        self.ring.capacity() + self.row.capacity() + self.tmp.capacity()
    }
}

/// `rs` applied to the tight plane `src` with gain `norm`, smoothed with radius `r` (in
/// `(0, 1]`), into the padded plane `dst` (`(wb + 2 pl) x (hb + 2 pt)`, tight), its border
/// replicated (`replicate`) or zero. Returns the largest value written when `track_max`
/// (NaN is never larger), 0 otherwise.
///
/// Panics when `r` is outside `(0, 1]` or a buffer is too small for the sizes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn resample_smooth_pad(
    level: CpuLevel,
    rs: &Resampler,
    src: &[f32],
    norm: f32,
    r: f32,
    pt: usize,
    pl: usize,
    replicate: bool,
    track_max: bool,
    dst: &mut [f32],
    bufs: &mut ApproxBufs,
) -> f32 {
    assert!(r > 0.0 && r <= 1.0, "radius {r} is not in (0, 1]");
    let (wa, ha) = (rs.wa, rs.ha);
    let (wb, hb) = rs.out_size();
    let (wp, hp) = (wb + 2 * pl, hb + 2 * pt);
    assert!(src.len() >= wa * ha && dst.len() >= wp * hp);
    if bufs.ring.len() < 3 * wb {
        bufs.ring.resize(3 * wb, 0.0);
    }
    if bufs.row.len() < wa + 16 {
        bufs.row.resize(wa + 16, 0.0);
    }
    if bufs.tmp.len() < wb + 2 {
        bufs.tmp.resize(wb + 2, 0.0);
    }
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe {
            run_avx2(
                level, rs, src, norm, r, pt, pl, replicate, track_max, dst, bufs,
            )
        };
    }
    run(
        level, rs, src, norm, r, pt, pl, replicate, track_max, dst, bufs,
    )
}

/// [`run`] compiled with AVX2 and FMA enabled, so that the row loops it inlines are
/// vectorised for them (without FMA contraction: the same bits).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn run_avx2(
    level: CpuLevel,
    rs: &Resampler,
    src: &[f32],
    norm: f32,
    r: f32,
    pt: usize,
    pl: usize,
    replicate: bool,
    track_max: bool,
    dst: &mut [f32],
    bufs: &mut ApproxBufs,
) -> f32 {
    run(
        level, rs, src, norm, r, pt, pl, replicate, track_max, dst, bufs,
    )
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn run(
    level: CpuLevel,
    rs: &Resampler,
    src: &[f32],
    norm: f32,
    r: f32,
    pt: usize,
    pl: usize,
    replicate: bool,
    track_max: bool,
    dst: &mut [f32],
    bufs: &mut ApproxBufs,
) -> f32 {
    let wa = rs.wa;
    let (wb, hb) = rs.out_size();
    let wp = wb + 2 * pl;
    // `conv_tri`'s `[1 p 1]` filter for radius r <= 1.
    let p = 12.0 / r / (r + 2.0) - 2.0;
    let nrm = 1.0 / ((p + 2.0) * (p + 2.0));
    let rows = super::PlaneRows { data: src, w: wa };
    let ApproxBufs { ring, row, tmp } = bufs;
    let mut made = 0;
    let mut max = 0f32;
    for y in 0..hb {
        let (ym, yp) = (reflect(y as isize - 1, hb), reflect(y as isize + 1, hb));
        while made <= yp {
            let slot = (made % 3) * wb;
            rs.row_at(level, made, &rows, &mut ring[slot..slot + wb], norm, row);
            made += 1;
        }
        let at = |k: usize| (k % 3) * wb;
        let (a, b, c) = (at(ym), at(y), at(yp));
        let o = (pt + y) * wp;
        let out = &mut dst[o + pl..o + pl + wb];
        tri1_row(
            &ring[a..a + wb],
            &ring[b..b + wb],
            &ring[c..c + wb],
            p,
            nrm,
            tmp,
            out,
        );
        if track_max {
            max = out.iter().fold(max, |m, &v| if v > m { v } else { m });
        }
        let line = &mut dst[o..o + wp];
        let (lv, rv) = if replicate {
            (line[pl], line[pl + wb - 1])
        } else {
            (0.0, 0.0)
        };
        line[..pl].fill(lv);
        line[pl + wb..].fill(rv);
    }
    pad_rows(dst, wp, hb, pt, replicate);
    max
}

/// The `pt` rows above and below the `hb` interior rows of a padded plane `wp` wide: copies
/// of the first and last interior rows (`replicate`) or zeros.
pub(crate) fn pad_rows(dst: &mut [f32], wp: usize, hb: usize, pt: usize, replicate: bool) {
    if replicate {
        let (above, rest) = dst.split_at_mut(pt * wp);
        let first = &rest[..wp];
        for chunk in above.chunks_exact_mut(wp) {
            chunk.copy_from_slice(first);
        }
        let (body, below) = dst.split_at_mut((pt + hb) * wp);
        let last = &body[(pt + hb - 1) * wp..];
        for chunk in below[..pt * wp].chunks_exact_mut(wp) {
            chunk.copy_from_slice(last);
        }
    } else {
        dst[..pt * wp].fill(0.0);
        dst[(pt + hb) * wp..(hb + 2 * pt) * wp].fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::conv_tri_strided;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect()
    }

    /// The separate passes: the whole resampled plane, `conv_tri` into the padded interior,
    /// then the border.
    #[allow(clippy::too_many_arguments)]
    fn separate(
        level: CpuLevel,
        rs: &Resampler,
        src: &[f32],
        norm: f32,
        r: f32,
        pt: usize,
        pl: usize,
        replicate: bool,
    ) -> Vec<f32> {
        let (wb, hb) = rs.out_size();
        let wp = wb + 2 * pl;
        let mut plane = vec![0f32; wb * hb];
        rs.plane_at(level, src, &mut plane, norm, &mut vec![0.0; rs.wa + 16]);
        let mut dst = vec![f32::NAN; wp * (hb + 2 * pt)];
        conv_tri_strided(
            level,
            &plane,
            wb,
            hb,
            r,
            &mut dst[pt * wp + pl..],
            wp,
            &mut Vec::new(),
        );
        for y in pt..pt + hb {
            let line = &mut dst[y * wp..y * wp + wp];
            let (l, rv) = if replicate {
                (line[pl], line[pl + wb - 1])
            } else {
                (0.0, 0.0)
            };
            line[..pl].fill(l);
            line[pl + wb..].fill(rv);
        }
        pad_rows(&mut dst, wp, hb, pt, replicate);
        dst
    }

    #[test]
    fn one_pass_equals_the_separate_passes_at_every_level() {
        let sizes = [
            ((48, 36), (96, 72)),
            ((48, 36), (41, 30)),
            ((50, 40), (25, 20)),
            ((7, 9), (13, 17)),
            ((12, 12), (1, 1)),
            ((5, 3), (5, 2)),
        ];
        for (k, &((wa, ha), (wb, hb))) in sizes.iter().enumerate() {
            let src = values(wa * ha, k as u64 + 3);
            let rs = Resampler::new(wa, ha, wb, hb);
            for (r, pt, pl, replicate) in [
                (1.0, 4, 3, true),
                (1.0, 4, 3, false),
                (0.5, 0, 0, true),
                (1.0, 2, 0, false),
            ] {
                for level in CpuLevel::supported() {
                    let want = separate(level, &rs, &src, 0.9, r, pt, pl, replicate);
                    let mut got = vec![f32::NAN; want.len()];
                    let mut bufs = ApproxBufs::default();
                    let max = resample_smooth_pad(
                        level, &rs, &src, 0.9, r, pt, pl, replicate, true, &mut got, &mut bufs,
                    );
                    assert!(
                        want.iter()
                            .zip(&got)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{wa}x{ha} -> {wb}x{hb}, r {r}, pad {pt},{pl}, {level}"
                    );
                    let want_max = crate::score::quant::max_of(&want);
                    assert_eq!(max.to_bits(), want_max.to_bits());
                }
            }
        }
    }
}
