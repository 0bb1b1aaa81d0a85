//! The channels of one scale computed row by row through small rings of rows, instead of
//! stage by stage over whole planes.
//!
//! Every stage is a row operation with a short vertical reach (LUV smoothing 1 row, gradients 1
//! row, the normalisation's triangle `norm_rad` rows, the 4-row cells), so each row of every
//! intermediate is produced just before it is needed and read back while still in cache: at a
//! large (upsampled) scale the whole-plane version spends most of its time moving full-size
//! planes through memory. The row operations are the ones the plane version calls, in the same
//! order with the same inputs, so the result is bit-identical (tested against
//! `compute_channels_planes` at every level).
//!
//! Used when the parameters are the ones it handles (`shrink` 4, colour smoothing radius in
//! `(0, 1]`, normalisation radius 2..=5); otherwise the plane version runs.

use super::{
    ChnsWorkspace, PlaneRows, Resampler, RowSource, acos_table, grad_hist_row4, grad_row_at,
    grad_rows, reflect, tri_box_out_row, tri1_row,
};
use crate::cpu::CpuLevel;
use crate::features::FeatureMap;
use crate::params::ChnsParams;

/// Where a scale's LUV rows come from.
pub(crate) enum LuvSource<'a> {
    /// A whole LUV image of the scale's size.
    Plane(&'a FeatureMap),
    /// Resampled row by row from a larger or smaller LUV image.
    Resampled(&'a Resampler, &'a FeatureMap),
}

/// Ring sizes (rows). Each holds more rows than its consumers reach back (see `compute`).
const LUV_RING: usize = 4;
const SM_RING: usize = 8;
const M_RING: usize = 16;
const NM_RING: usize = 4;

/// The rows of a ring: row `y` in slot `y % n`.
struct RingRows<'a> {
    data: &'a [f32],
    w: usize,
    n: usize,
}

impl RowSource for RingRows<'_> {
    #[inline(always)]
    fn row(&self, y: usize) -> &[f32] {
        let s = (y % self.n) * self.w;
        &self.data[s..s + self.w]
    }
}

/// Reusable rings, grown to the widest scale seen.
#[derive(Clone, Debug, Default)]
pub(crate) struct StreamBufs {
    luv: Vec<f32>,
    sm: Vec<f32>,
    m: Vec<f32>,
    o: Vec<f32>,
    nm: Vec<f32>,
    boxes: Vec<f32>,
    pad: Vec<f32>,
    hbox: Vec<f32>,
    tmp: Vec<f32>,
    grad: Vec<f32>,
    row: Vec<f32>,
}

impl StreamBufs {
    pub(crate) fn capacity_floats(&self) -> usize {
        [
            &self.luv,
            &self.sm,
            &self.m,
            &self.o,
            &self.nm,
            &self.boxes,
            &self.pad,
            &self.hbox,
            &self.tmp,
            &self.grad,
            &self.row,
        ]
        .iter()
        .map(|v| v.capacity())
        .sum()
    }
}

fn grow(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

/// Whether the streamed computation handles these parameters (otherwise use the planes).
pub(crate) fn handles(p: &ChnsParams, w: usize, h: usize) -> bool {
    p.shrink == 4
        && p.color_smooth > 0.0
        && p.color_smooth <= 1.0
        && (2..=5).contains(&p.norm_rad)
        && w >= 2
        && h >= 2
}

/// The shrinking resampler's taps for cell row `yb` are the cell's own 4 rows (true of the
/// area resampler for an exact 4:1 ratio; checked so the rings can be trusted).
fn taps_within_cells(rs: &Resampler, hc: usize) -> bool {
    (0..hc).all(|yb| rs.y.taps(yb).0.iter().all(|&y| y as usize / 4 == yb))
}

/// The channels of a `w x h` scale (sides multiples of 4) from `src` into `out`
/// (`w/4 x h/4 x (4 + n_orients)`, already shaped), with the shrinking resampler `shrink_rs`.
/// Returns false (and does nothing) when the parameters are not ones this handles.
#[allow(clippy::too_many_arguments)]
pub(crate) fn compute(
    level: CpuLevel,
    src: &LuvSource,
    w: usize,
    h: usize,
    p: &ChnsParams,
    shrink_rs: &Resampler,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) -> bool {
    let (wc, hc) = (w / 4, h / 4);
    if !handles(p, w, h) || !taps_within_cells(shrink_rs, hc) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { run_avx2(level, src, w, h, p, shrink_rs, ws, out) };
        return true;
    }
    run_any(level, src, w, h, p, shrink_rs, ws, out);
    debug_assert_eq!((out.width(), out.height()), (wc, hc));
    true
}

/// [`run_any`] compiled with AVX2 and FMA enabled, so that the portable row loops it inlines
/// are vectorised for them (without FMA contraction: the same bits).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn run_avx2(
    level: CpuLevel,
    src: &LuvSource,
    w: usize,
    h: usize,
    p: &ChnsParams,
    shrink_rs: &Resampler,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) {
    run_any(level, src, w, h, p, shrink_rs, ws, out)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn run_any(
    level: CpuLevel,
    src: &LuvSource,
    w: usize,
    h: usize,
    p: &ChnsParams,
    shrink_rs: &Resampler,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) {
    match p.norm_rad {
        2 => run::<3>(level, src, w, h, p, shrink_rs, ws, out),
        3 => run::<4>(level, src, w, h, p, shrink_rs, ws, out),
        4 => run::<5>(level, src, w, h, p, shrink_rs, ws, out),
        _ => run::<6>(level, src, w, h, p, shrink_rs, ws, out),
    }
}

/// The pipeline for a normalisation radius of `R1 - 1`.
///
/// Rows are pulled: normalised row `q` needs the vertical boxes starting at rows `q-r ..= q`,
/// box `i` needs magnitude rows `i ..= i+r`, gradient row `g` smoothed rows `g-1 ..= g+1`,
/// smoothed row `s` LUV rows `s-1 ..= s+1` (reflected or clamped at the edges). So when
/// normalised row `q` is made, the newest magnitude row is `q + r` (reach back `2r + 1 < 16`
/// rows, and orientation rows `q-3 ..= q` for the cell's histogram, 9 back), the newest
/// smoothed row `q + r + 1` (gradients reach 2 back; the colour shrink reads a cell's 4 rows
/// as soon as its last one is made), the newest LUV row one past the newest smoothed one.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn run<const R1: usize>(
    level: CpuLevel,
    src: &LuvSource,
    w: usize,
    h: usize,
    p: &ChnsParams,
    shrink_rs: &Resampler,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) {
    let r = R1 - 1;
    let (wc, hc) = (w / 4, h / 4);
    let no = p.n_orients;
    let b = &mut ws.stream;
    grow(&mut b.luv, 3 * LUV_RING * w);
    grow(&mut b.sm, 3 * SM_RING * w);
    grow(&mut b.m, M_RING * w);
    grow(&mut b.o, M_RING * w);
    grow(&mut b.nm, NM_RING * w);
    grow(&mut b.boxes, R1 * w);
    grow(&mut b.pad, w + 2 * r);
    grow(&mut b.hbox, w + r);
    grow(&mut b.tmp, w + 2);
    grow(&mut b.grad, 5 * w);
    let src_w = match src {
        LuvSource::Plane(_) => w,
        LuvSource::Resampled(_, m) => m.width(),
    };
    grow(&mut b.row, src_w.max(w) + 16);
    let acos = acos_table();
    let cs = p.color_smooth;
    let tp = 12.0 / cs / (cs + 2.0) - 2.0;
    let tnrm = 1.0 / ((tp + 2.0) * (tp + 2.0));
    let bnrm = 1.0 / ((R1 * R1 * R1 * R1) as f32);
    let plane_c = wc * hc;
    let (mut n_luv, mut n_sm, mut n_g) = (0usize, 0usize, 0usize);
    let mut next_box = -(r as isize);
    for q in 0..h {
        while next_box <= q as isize {
            let i = next_box;
            // The newest magnitude row the box reaches (above the top, reflection reaches
            // down to row -i-1).
            let need_m = (0..=r as isize)
                .map(|k| reflect(i + k, h))
                .max()
                .unwrap_or(0);
            while n_g <= need_m {
                let g = n_g;
                let need_sm = (g + 1).min(h - 1);
                while n_sm <= need_sm {
                    let s = n_sm;
                    let need_luv = (s + 1).min(h - 1);
                    while n_luv <= need_luv {
                        if let LuvSource::Resampled(rs, base) = src {
                            for c in 0..3 {
                                let slot = (c * LUV_RING + n_luv % LUV_RING) * w;
                                let rows = PlaneRows {
                                    data: base.channel(c),
                                    w: base.width(),
                                };
                                rs.row_at(
                                    level,
                                    n_luv,
                                    &rows,
                                    &mut b.luv[slot..slot + w],
                                    1.0,
                                    &mut b.row,
                                );
                            }
                        }
                        n_luv += 1;
                    }
                    // Smoothed row s of each colour channel.
                    let (ym, yp) = (reflect(s as isize - 1, h), reflect(s as isize + 1, h));
                    for c in 0..3 {
                        let slot = (c * SM_RING + s % SM_RING) * w;
                        let out_row = &mut b.sm[slot..slot + w];
                        match src {
                            LuvSource::Plane(m) => {
                                let pl = m.channel(c);
                                tri1_row(
                                    &pl[ym * w..ym * w + w],
                                    &pl[s * w..s * w + w],
                                    &pl[yp * w..yp * w + w],
                                    tp,
                                    tnrm,
                                    &mut b.tmp,
                                    out_row,
                                );
                            }
                            LuvSource::Resampled(..) => {
                                let lr = RingRows {
                                    data: &b.luv[c * LUV_RING * w..(c + 1) * LUV_RING * w],
                                    w,
                                    n: LUV_RING,
                                };
                                tri1_row(
                                    lr.row(ym),
                                    lr.row(s),
                                    lr.row(yp),
                                    tp,
                                    tnrm,
                                    &mut b.tmp,
                                    out_row,
                                );
                            }
                        }
                    }
                    if s % 4 == 3 {
                        // The colour channels of cell row s / 4.
                        let yb = s / 4;
                        for c in 0..3 {
                            let rows = RingRows {
                                data: &b.sm[c * SM_RING * w..(c + 1) * SM_RING * w],
                                w,
                                n: SM_RING,
                            };
                            let dst = &mut out.channel_mut(c)[yb * wc..yb * wc + wc];
                            shrink_rs.row_at(level, yb, &rows, dst, 1.0, &mut b.row);
                        }
                    }
                    n_sm += 1;
                }
                // Gradient row g.
                let (ym, yp, ry) = grad_rows(g, h);
                let sm: &[f32] = &b.sm;
                let rows: [[&[f32]; 3]; 3] = std::array::from_fn(|c| {
                    let at = |y: usize| {
                        let o = (c * SM_RING + y % SM_RING) * w;
                        &sm[o..o + w]
                    };
                    [at(ym), at(g), at(yp)]
                });
                let slot = (g % M_RING) * w;
                grad_row_at(
                    level,
                    &rows,
                    w,
                    ry,
                    acos,
                    &mut b.m[slot..slot + w],
                    &mut b.o[slot..slot + w],
                    &mut b.grad,
                );
                n_g += 1;
            }
            let mrows = RingRows {
                data: &b.m,
                w,
                n: M_RING,
            };
            super::box_row::<R1>(&mrows, i, h, w, &mut b.boxes);
            next_box += 1;
        }
        // Normalised magnitude row q.
        {
            let slot = (q % NM_RING) * w;
            let m_row = &b.m[(q % M_RING) * w..(q % M_RING) * w + w];
            tri_box_out_row::<R1>(
                &b.boxes,
                q,
                w,
                &mut b.pad,
                &mut b.hbox,
                bnrm,
                Some((p.norm_const, m_row)),
                &mut b.nm[slot..slot + w],
            );
        }
        if q % 4 == 3 {
            let yb = q / 4;
            // Histograms of cell row yb: the 4 normalised rows (the whole `nm` ring) and the
            // matching 4 orientation rows (contiguous: M_RING is a multiple of 4).
            let o0 = ((4 * yb) % M_RING) * w;
            let hist = &mut out.as_mut_slice()[4 * plane_c + yb * wc..];
            grad_hist_row4(
                level,
                &b.nm[..4 * w],
                &b.o[o0..o0 + 4 * w],
                w,
                no,
                plane_c,
                hist,
                &mut ws.scratch,
            );
            let rows = RingRows {
                data: &b.nm,
                w,
                n: NM_RING,
            };
            let dst = &mut out.channel_mut(3)[yb * wc..yb * wc + wc];
            shrink_rs.row_at(level, yb, &rows, dst, 1.0, &mut b.row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::{compute_channels_planes, rgb_to_luv_at};
    use crate::image::RgbView;
    use proptest::prelude::*;

    fn img(w: usize, h: usize, seed: u64) -> Vec<u8> {
        let mut s = seed | 1;
        (0..w * h * 3)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                // smooth ramps plus noise, so that gradients and orientations vary
                ((i / 3 % w) as u64 * 3 + (s >> 59)) as u8
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(miri) { 1 } else { 24 }))]
        /// Streamed channels are bit-identical to the stage-by-stage planes at every level,
        /// from a plane and from rows resampled on the fly (shrinking and growing).
        #[test]
        // Under Miri, which interprets every operation, small images only.
        fn streamed_equals_planes(cw in 1usize..if cfg!(miri) { 3 } else { 30 },
                                  ch in 1usize..if cfg!(miri) { 3 } else { 24 }, seed in any::<u64>(),
                                  rad in 2usize..=5, cs in prop_oneof![Just(1.0f32), Just(0.5)],
                                  grow_w in 0usize..3, grow_h in 0usize..3) {
            let (w, h) = (4 * cw, 4 * ch);
            let p = ChnsParams { norm_rad: rad, color_smooth: cs, ..ChnsParams::default() };
            let data = img(w, h, seed);
            let v = RgbView::new(&data, w, h, w * 3).unwrap();
            // A resampled source: the target is (w2 x h2), from the w x h LUV.
            let (w2, h2) = (4 * (cw + grow_w).max(1) + 4 * (grow_w == 2) as usize * cw,
                            4 * (ch + grow_h - 1).max(1));
            for level in CpuLevel::supported() {
                let mut luv = FeatureMap::new();
                rgb_to_luv_at(level, &v, w, h, &mut luv);
                let (mut ws, mut a, mut b) = (ChnsWorkspace::new(), FeatureMap::new(), FeatureMap::new());
                let rs0 = Resampler::new(w, h, w / 4, h / 4);
                b.reshape(w / 4, h / 4, 10);
                prop_assert!(compute(level, &LuvSource::Plane(&luv), w, h, &p, &rs0, &mut ws, &mut b));
                compute_channels_planes(&luv, &p, &mut ws, &mut a).unwrap();
                let bad = a.as_slice().iter().zip(b.as_slice()).position(|(x, y)| x.to_bits() != y.to_bits());
                prop_assert!(bad.is_none(),
                    "plane source differs at {} index {:?} of {} per channel: {:?} vs {:?}", level, bad, a.plane_len(),
                    &a.as_slice()[..10.min(a.as_slice().len())], &b.as_slice()[..10.min(a.as_slice().len())]);
                // Rows resampled on the fly against the resampled plane.
                let rs = Resampler::new(w, h, w2, h2);
                let mut scaled = FeatureMap::new();
                rs.map(&luv, &mut scaled, 1.0, &mut Vec::new());
                let rs2 = Resampler::new(w2, h2, w2 / 4, h2 / 4);
                let mut c = FeatureMap::new();
                c.reshape(w2 / 4, h2 / 4, 10);
                if w2 >= 4 && h2 >= 4 {
                    prop_assert!(compute(level, &LuvSource::Resampled(&rs, &luv), w2, h2, &p, &rs2, &mut ws, &mut c));
                    compute_channels_planes(&scaled, &p, &mut ws, &mut a).unwrap();
                    prop_assert!(a.as_slice().iter().zip(c.as_slice()).all(|(x, y)| x.to_bits() == y.to_bits()),
                        "resampled source differs at {}", level);
                }
            }
        }
    }
}
