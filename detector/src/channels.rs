//! The ten ACF channels, computed as Dollar's toolbox computes them with its defaults
//! (`chnsCompute.m` and its MEX kernels `rgbConvertMex`, `convConst`, `gradientMex`,
//! `imResampleMex`).
//!
//! Order of work for one image whose sides are multiples of `shrink`:
//! 1. RGB (8-bit) to LUV with the toolbox's constants and L lookup table (L/270 scaling, U and V
//!    offset by 88/270 and 134/270 so they are non-negative);
//! 2. triangle smoothing of LUV, radius 1 (`[1 2 1]/4` in each direction, symmetric edges);
//! 3. gradient magnitude on the LUV channel with the largest gradient (central differences,
//!    one-sided at the border), orientation `acos` in `[0, pi)` from the toolbox's lookup table,
//!    magnitude normalised by a triangle-smoothed copy of itself (radius 5) plus 0.005;
//! 4. six orientation histograms over `shrink x shrink` cells, hard in space, linear between the
//!    two nearest orientation bins, each pixel weighted by magnitude / shrink^2;
//! 5. LUV and magnitude area-averaged down by `shrink`.
//!
//! Where the toolbox uses SSE approximations (`rcp`, `rsqrt`) we compute exactly; the golden
//! tests allow for the difference (about 1e-3 in U, V and the gradient channels).
//!
//! Planes here are tight (`stride == width`), row-major.
//!
//! # Speed
//! - [`compute_channels`] runs the stages row by row through small rings of rows (`stream`)
//!   rather than stage by stage over whole planes, so intermediates stay in cache; the plane
//!   version ([`compute_channels_planes`]) is kept as the reference and gives the same bits.
//! - Hand-written AVX2 kernels (`avx2`, picked at run time) where the compiler cannot
//!   vectorise: RGB to LUV (interleaved bytes, table lookup), gradient magnitude and
//!   orientation (table lookup), 4x4-cell histograms (one instance per orientation count, so
//!   the bins' sums stay in registers), and the resampler's horizontal pass (in-register
//!   permutes instead of gathers, from one table entry per block and tap; one permute per tap
//!   when every block's taps lie within 8 sources, as when upsampling; one instance per tap
//!   count). Each has a portable twin doing the same operations in the same order, so every
//!   level gives the same bits (`tests/simd_twins.rs`, `tests/simd_twins_kernels.rs`); on
//!   aarch64 the portable code is what runs (vectorised by the compiler for NEON).
//! - An approximated pyramid plane is resampled, smoothed and padded in one pass over its rows
//!   (`approx`), the resampled rows in a ring of three.
//! - The normalisation's radius-5 triangle is two box sums per direction (the triangle is a box
//!   convolved with itself), and is fused with the division by the smoothed energy.

use crate::cpu::CpuLevel;
use crate::features::FeatureMap;
use crate::image::RgbView;
use crate::params::ChnsParams;
use std::sync::OnceLock;

mod approx;
#[cfg(target_arch = "x86_64")]
mod avx2;
mod stream;
pub(crate) use approx::{ApproxBufs, resample_smooth_pad};
pub(crate) use stream::LuvSource;

/// Errors from channel computation.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ChnsError {
    /// The image is too small for the computation (gradients need 2x2; channels need one cell).
    #[error("image {width}x{height} is too small: {why}")]
    TooSmall {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// What needed more.
        why: &'static str,
    },
    /// A parameter is out of range.
    #[error("invalid channel parameters: {0}")]
    BadParams(&'static str),
}

/// Defines `$name(level, args...)`: calls `$imp(args...)` compiled with AVX2+FMA enabled when
/// `level` asks for it and the CPU has it, and the portable build otherwise. The bodies are the
/// same Rust code (the compiler vectorises each build for its target), and no FMA contraction
/// is applied, so every level gives bit-identical results (tested in `tests/simd_twins.rs`).
macro_rules! multiversion {
    ($name:ident => $imp:ident ( $($arg:ident : $ty:ty),* $(,)? )) => {
        #[allow(clippy::too_many_arguments)]
        fn $name(level: CpuLevel, $($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                if level == CpuLevel::Avx2Fma && level.is_supported() {
                    // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            let _ = level;
            $imp($($arg),*)
        }
    };
}

// ---------------------------------------------------------------- colour

struct LuvTables {
    l: [f32; 1064],
    m: [[f32; 3]; 3], // m[out][in]: x,y,z from r,g,b (already scaled by 1/255)
    un: f32,
    vn: f32,
    minu: f32,
    minv: f32,
}

fn luv_tables() -> &'static LuvTables {
    static T: OnceLock<LuvTables> = OnceLock::new();
    T.get_or_init(|| {
        let z = 1.0f32 / 255.0;
        let y0 = ((6.0f64 / 29.0) * (6.0 / 29.0) * (6.0 / 29.0)) as f32;
        let a = ((29.0f64 / 3.0) * (29.0 / 3.0) * (29.0 / 3.0)) as f32;
        let maxi = 1.0f32 / 270.0;
        let mut l = [0f32; 1064];
        for (i, v) in l.iter_mut().enumerate().take(1025) {
            let y = (i as f64 / 1024.0) as f32;
            let lv = if y > y0 {
                116.0 * ((y as f64).powf(1.0 / 3.0) as f32) - 16.0
            } else {
                y * a
            };
            *v = lv * maxi;
        }
        for i in 1025..1064 {
            l[i] = l[i - 1];
        }
        LuvTables {
            l,
            m: [
                [0.430574 * z, 0.341550 * z, 0.178325 * z],
                [0.222015 * z, 0.706655 * z, 0.071330 * z],
                [0.020183 * z, 0.129553 * z, 0.939180 * z],
            ],
            un: 0.197833,
            vn: 0.468331,
            minu: -88.0 * maxi,
            minv: -134.0 * maxi,
        }
    })
}

/// RGB to LUV for the top-left `width x height` pixels of `img`, into three planes of `out`
/// (reshaped to `width x height x 3`).
pub fn rgb_to_luv(img: &RgbView, width: usize, height: usize, out: &mut FeatureMap) {
    rgb_to_luv_at(CpuLevel::detect(), img, width, height, out)
}

/// [`rgb_to_luv`] compiled for a given instruction set (the same code, vectorised by the
/// compiler for that level; results are bit-identical across levels).
pub fn rgb_to_luv_at(
    level: CpuLevel,
    img: &RgbView,
    width: usize,
    height: usize,
    out: &mut FeatureMap,
) {
    assert!(
        width <= img.width && height <= img.height,
        "crop larger than image"
    );
    out.reshape(width, height, 3);
    rgb_to_luv_dispatch(level, img, width, height, out.as_mut_slice())
}

fn rgb_to_luv_dispatch(
    level: CpuLevel,
    img: &RgbView,
    width: usize,
    height: usize,
    data: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        let t = luv_tables();
        let plane = width * height;
        let (l_out, rest) = data.split_at_mut(plane);
        let (u_out, v_out) = rest.split_at_mut(plane);
        for y in 0..height {
            let o = y * width;
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            unsafe {
                avx2::luv_row(
                    t,
                    &img.row(y)[..3 * width],
                    &mut l_out[o..o + width],
                    &mut u_out[o..o + width],
                    &mut v_out[o..o + width],
                )
            };
        }
        return;
    }
    rgb_to_luv_portable(level, img, width, height, data)
}

multiversion!(rgb_to_luv_portable => rgb_to_luv_impl(img: &RgbView, width: usize, height: usize, data: &mut [f32]));

/// One pixel of RGB to LUV (the scalar twin of `avx2::luv_row`).
#[inline(always)]
fn luv_px(t: &LuvTables, r: u8, g: u8, b: u8) -> (f32, f32, f32) {
    let (c13un, c13vn) = (13.0 * t.un, 13.0 * t.vn);
    let (r, g, b) = (r as f32, g as f32, b as f32);
    let xx = t.m[0][0] * r + t.m[0][1] * g + t.m[0][2] * b;
    let yy = t.m[1][0] * r + t.m[1][1] * g + t.m[1][2] * b;
    let zz = t.m[2][0] * r + t.m[2][1] * g + t.m[2][2] * b;
    let idx = ((yy * 1024.0) as usize).min(1063);
    let l = t.l[idx];
    let zi = 1.0 / (xx + 15.0 * yy + 3.0 * zz + 1e-35);
    (
        l,
        l * (52.0 * xx * zi - c13un) - t.minu,
        l * (117.0 * yy * zi - c13vn) - t.minv,
    )
}

#[inline(always)]
fn rgb_to_luv_impl(img: &RgbView, width: usize, height: usize, data: &mut [f32]) {
    let t = luv_tables();
    let plane = width * height;
    let (l_out, rest) = data.split_at_mut(plane);
    let (u_out, v_out) = rest.split_at_mut(plane);
    for y in 0..height {
        let row = &img.row(y)[..3 * width];
        let o = y * width;
        let (lr, ur, vr) = (
            &mut l_out[o..o + width],
            &mut u_out[o..o + width],
            &mut v_out[o..o + width],
        );
        for (x, px) in row.chunks_exact(3).enumerate() {
            (lr[x], ur[x], vr[x]) = luv_px(t, px[0], px[1], px[2]);
        }
    }
}

// ---------------------------------------------------------------- smoothing

/// Index `i` reflected into `0..n` the way MATLAB's `padarray(..., 'symmetric')` does
/// (the edge sample repeated, then mirrored, periodically).
#[inline]
pub fn reflect(i: isize, n: usize) -> usize {
    if i >= 0 && (i as usize) < n {
        return i as usize;
    }
    let n2 = 2 * n as isize;
    let m = i.rem_euclid(n2);
    if m < n as isize {
        m as usize
    } else {
        (n2 - 1 - m) as usize
    }
}

/// Triangle filter of radius `r` (`convTri.m`) on one tight `w x h` plane, symmetric edges.
/// `r <= 1` uses the `[1 p 1]` filter with `p = 12/r/(r+2) - 2`; larger radii use the triangle
/// `[1 .. r+1 .. 1] / (r+1)^2` with `r` rounded down to an integer. `r == 0` copies.
/// `scratch` grows as needed and is reused across calls.
pub fn conv_tri(src: &[f32], w: usize, h: usize, r: f32, dst: &mut [f32], scratch: &mut Vec<f32>) {
    conv_tri_dispatch(CpuLevel::detect(), src, w, h, r, dst, w, scratch)
}

/// [`conv_tri`] compiled for a given instruction set (bit-identical results).
pub fn conv_tri_at(
    level: CpuLevel,
    src: &[f32],
    w: usize,
    h: usize,
    r: f32,
    dst: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    conv_tri_dispatch(level, src, w, h, r, dst, w, scratch)
}

/// [`conv_tri`] writing output row `y` at `dst[y * dst_stride..][..w]` (e.g. straight into the
/// interior of a padded plane); elements between rows are left untouched.
#[allow(clippy::too_many_arguments)]
pub fn conv_tri_strided(
    level: CpuLevel,
    src: &[f32],
    w: usize,
    h: usize,
    r: f32,
    dst: &mut [f32],
    dst_stride: usize,
    scratch: &mut Vec<f32>,
) {
    conv_tri_dispatch(level, src, w, h, r, dst, dst_stride, scratch)
}

multiversion!(conv_tri_dispatch => conv_tri_impl(src: &[f32], w: usize, h: usize, r: f32, dst: &mut [f32], ds: usize, scratch: &mut Vec<f32>));

#[inline(always)]
fn conv_tri_impl(
    src: &[f32],
    w: usize,
    h: usize,
    r: f32,
    dst: &mut [f32],
    ds: usize,
    scratch: &mut Vec<f32>,
) {
    let n = w * h;
    if n == 0 {
        return;
    }
    assert!(src.len() >= n && ds >= w && dst.len() >= (h - 1) * ds + w);
    if r <= 0.0 {
        for y in 0..h {
            dst[y * ds..y * ds + w].copy_from_slice(&src[y * w..y * w + w]);
        }
        return;
    }
    if r <= 1.0 {
        let p = 12.0 / r / (r + 2.0) - 2.0;
        let nrm = 1.0 / ((p + 2.0) * (p + 2.0));
        if scratch.len() < w + 2 {
            scratch.resize(w + 2, 0.0);
        }
        let tmp = &mut scratch[..w + 2];
        for y in 0..h {
            let ym = reflect(y as isize - 1, h);
            let yp = reflect(y as isize + 1, h);
            let (a, b, c) = (
                &src[ym * w..ym * w + w],
                &src[y * w..y * w + w],
                &src[yp * w..yp * w + w],
            );
            tri1_row(a, b, c, p, nrm, tmp, &mut dst[y * ds..y * ds + w]);
        }
        return;
    }
    // Radius r >= 2: the triangle [1 .. r+1 .. 1] is a box of r+1 convolved with itself, so
    // each direction is two box sums of r+1 terms (2r additions instead of 2r+1 products and
    // sums). Vertically, the boxes of the r+1 rows an output row needs are kept in a ring, so
    // each source row's box is summed once. Radii up to 5 (the toolbox's normalisation uses 5)
    // sum their r+1 terms in one pass over the row.
    match r as usize {
        2 => conv_tri_box::<3>(src, w, h, dst, ds, None, scratch),
        3 => conv_tri_box::<4>(src, w, h, dst, ds, None, scratch),
        4 => conv_tri_box::<5>(src, w, h, dst, ds, None, scratch),
        5 => conv_tri_box::<6>(src, w, h, dst, ds, None, scratch),
        _ => conv_tri_box_any(src, w, h, r as usize, dst, ds, scratch),
    }
}

/// `dst = src / (conv_tri(src, r) + norm_const)`: [`conv_tri`] then [`grad_mag_norm`] in one
/// pass for radii 2..=5 (bit-identical to the two calls), the two calls otherwise.
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv_tri_norm(
    level: CpuLevel,
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    norm_const: f32,
    dst: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    conv_tri_norm_dispatch(level, src, w, h, r, norm_const, dst, scratch)
}

multiversion!(conv_tri_norm_dispatch => conv_tri_norm_impl(src: &[f32], w: usize, h: usize, r: usize, norm_const: f32, dst: &mut [f32], scratch: &mut Vec<f32>));

#[inline(always)]
fn conv_tri_norm_impl(
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    norm_const: f32,
    dst: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let n = w * h;
    if n == 0 {
        return;
    }
    assert!(src.len() >= n && dst.len() >= n);
    let c = Some(norm_const);
    match r {
        2 => conv_tri_box::<3>(src, w, h, dst, w, c, scratch),
        3 => conv_tri_box::<4>(src, w, h, dst, w, c, scratch),
        4 => conv_tri_box::<5>(src, w, h, dst, w, c, scratch),
        5 => conv_tri_box::<6>(src, w, h, dst, w, c, scratch),
        _ => {
            conv_tri_impl(src, w, h, r as f32, dst, w, scratch);
            for (d, &m) in dst[..n].iter_mut().zip(&src[..n]) {
                *d = m / (*d + norm_const);
            }
        }
    }
}

/// One output row of the `[1 p 1]` triangle (radius <= 1) from its three (reflected) source
/// rows `a`, `b`, `c`; `tmp` holds `w + 2` floats.
#[inline(always)]
fn tri1_row(a: &[f32], b: &[f32], c: &[f32], p: f32, nrm: f32, tmp: &mut [f32], out: &mut [f32]) {
    let w = out.len();
    let (a, b, c) = (&a[..w], &b[..w], &c[..w]);
    let tmp = &mut tmp[..w + 2];
    // tmp[1..=w] = vertical filter; tmp[0] and tmp[w+1] the reflected edges.
    for (((t, &a), &b), &c) in tmp[1..=w].iter_mut().zip(a).zip(b).zip(c) {
        *t = a + p * b + c;
    }
    tmp[0] = tmp[1];
    tmp[w + 1] = tmp[w];
    for (((o, &l), &m), &r) in out
        .iter_mut()
        .zip(&tmp[..w])
        .zip(&tmp[1..=w])
        .zip(&tmp[2..])
    {
        *o = nrm * (l + p * m + r);
    }
}

/// `out[x] = (((rows[0][x] + rows[1][x]) + rows[2][x]) + ...) * scale`, in that order.
#[inline(always)]
fn sum_rows<const N: usize>(rows: [&[f32]; N], out: &mut [f32], scale: Option<f32>) {
    let w = out.len();
    let rows = rows.map(|r| &r[..w]);
    match scale {
        None => {
            for (x, o) in out.iter_mut().enumerate() {
                let mut s = rows[0][x];
                for row in &rows[1..] {
                    s += row[x];
                }
                *o = s;
            }
        }
        Some(k) => {
            for (x, o) in out.iter_mut().enumerate() {
                let mut s = rows[0][x];
                for row in &rows[1..] {
                    s += row[x];
                }
                *o = s * k;
            }
        }
    }
}

/// The triangle of radius `R1 - 1 >= 2` as two box sums of `R1` terms per direction. With
/// `norm = Some(c)`, writes `src / (smoothed + c)` instead of the smoothed plane.
#[inline(always)]
fn conv_tri_box<const R1: usize>(
    src: &[f32],
    w: usize,
    h: usize,
    dst: &mut [f32],
    ds: usize,
    norm: Option<f32>,
    scratch: &mut Vec<f32>,
) {
    let r = R1 - 1;
    let nrm = 1.0 / ((R1 * R1 * R1 * R1) as f32);
    let need = R1 * w + (w + 2 * r) + (w + r);
    if scratch.len() < need {
        scratch.resize(need, 0.0);
    }
    let (ring, rest) = scratch.split_at_mut(R1 * w);
    let (pad, rest) = rest.split_at_mut(w + 2 * r);
    let hbox = &mut rest[..w + r];
    let src_rows = PlaneRows { data: src, w };
    for i in -(r as isize)..0 {
        box_row::<R1>(&src_rows, i, h, w, ring);
    }
    for y in 0..h {
        box_row::<R1>(&src_rows, y as isize, h, w, ring);
        let m = norm.map(|c| (c, &src[y * w..y * w + w]));
        tri_box_out_row::<R1>(ring, y, w, pad, hbox, nrm, m, &mut dst[y * ds..y * ds + w]);
    }
}

/// The vertical box of rows `i ..= i + R1 - 1` (reflected into `0..h`) of `src`, into ring
/// slot `(i + R1 - 1) mod R1` of `ring` (`R1` rows of `w`).
#[inline(always)]
fn box_row<const R1: usize>(src: &dyn RowSource, i: isize, h: usize, w: usize, ring: &mut [f32]) {
    let r = R1 - 1;
    let slot = (i + r as isize).rem_euclid(R1 as isize) as usize;
    let rows: [&[f32]; R1] = std::array::from_fn(|k| src.row(reflect(i + k as isize, h)));
    sum_rows(rows, &mut ring[slot * w..slot * w + w], None);
}

/// Output row `y` of [`conv_tri_box`] from the ring of vertical boxes starting at rows
/// `y - R1 + 1 ..= y`; with `norm = Some((c, m))` writes `m / (smoothed + c)`. `pad` holds
/// `w + 2 (R1 - 1)` floats, `hbox` `w + R1 - 1`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tri_box_out_row<const R1: usize>(
    ring: &[f32],
    y: usize,
    w: usize,
    pad: &mut [f32],
    hbox: &mut [f32],
    nrm: f32,
    norm: Option<(f32, &[f32])>,
    out: &mut [f32],
) {
    let r = R1 - 1;
    {
        // The boxes starting at rows y-r ..= y (slots y, y+1, ... mod R1), in that order,
        // summed into the middle of the padded row.
        let rows: [&[f32]; R1] = std::array::from_fn(|j| {
            let slot = (y + j) % R1;
            &ring[slot * w..slot * w + w]
        });
        sum_rows(rows, &mut pad[r..r + w], None);
    }
    for i in 0..r {
        pad[i] = pad[r + reflect(i as isize - r as isize, w)];
        pad[r + w + i] = pad[r + reflect((w + i) as isize, w)];
    }
    {
        let pad: &[f32] = pad;
        let rows: [&[f32]; R1] = std::array::from_fn(|k| &pad[k..k + w + r]);
        sum_rows(rows, &mut hbox[..w + r], None);
    }
    let hb: &[f32] = hbox;
    let rows: [&[f32]; R1] = std::array::from_fn(|k| &hb[k..k + w]);
    let out = &mut out[..w];
    sum_rows(rows, out, Some(nrm));
    if let Some((c, m)) = norm {
        for (o, &m) in out.iter_mut().zip(&m[..w]) {
            *o = m / (*o + c);
        }
    }
}

/// [`conv_tri_box`] for any radius `r >= 2` (box sums as repeated passes).
#[inline(always)]
fn conv_tri_box_any(
    src: &[f32],
    w: usize,
    h: usize,
    r: usize,
    dst: &mut [f32],
    ds: usize,
    scratch: &mut Vec<f32>,
) {
    let r1 = r + 1;
    let nrm = 1.0 / ((r1 * r1 * r1 * r1) as f32);
    let need = r1 * w + (w + 2 * r) + (w + r) + w;
    if scratch.len() < need {
        scratch.resize(need, 0.0);
    }
    let (ring, rest) = scratch.split_at_mut(r1 * w);
    let (pad, rest) = rest.split_at_mut(w + 2 * r);
    let (hbox, rest) = rest.split_at_mut(w + r);
    let tmp = &mut rest[..w];
    let box_row = |ring: &mut [f32], i: isize| {
        let slot = (i + r as isize).rem_euclid(r1 as isize) as usize;
        let b = &mut ring[slot * w..slot * w + w];
        let y0 = reflect(i, h);
        b.copy_from_slice(&src[y0 * w..y0 * w + w]);
        for k in 1..=r {
            let yy = reflect(i + k as isize, h);
            for (b, &v) in b.iter_mut().zip(&src[yy * w..yy * w + w]) {
                *b += v;
            }
        }
    };
    for i in -(r as isize)..0 {
        box_row(ring, i);
    }
    for y in 0..h {
        box_row(ring, y as isize);
        let first = y % r1;
        tmp.copy_from_slice(&ring[first * w..first * w + w]);
        for j in 1..=r {
            let slot = (first + j) % r1;
            for (t, &v) in tmp.iter_mut().zip(&ring[slot * w..slot * w + w]) {
                *t += v;
            }
        }
        pad[r..r + w].copy_from_slice(tmp);
        for i in 0..r {
            pad[i] = tmp[reflect(i as isize - r as isize, w)];
            pad[r + w + i] = tmp[reflect((w + i) as isize, w)];
        }
        hbox.copy_from_slice(&pad[..w + r]);
        for k in 1..=r {
            for (b, &v) in hbox.iter_mut().zip(&pad[k..k + w + r]) {
                *b += v;
            }
        }
        let out = &mut dst[y * ds..y * ds + w];
        out.copy_from_slice(&hbox[..w]);
        for k in 1..=r {
            for (o, &v) in out.iter_mut().zip(&hbox[k..k + w]) {
                *o += v;
            }
        }
        for v in out.iter_mut() {
            *v *= nrm;
        }
    }
}

// ---------------------------------------------------------------- gradients

const ACOS_N: i32 = 10000;
const ACOS_B: i32 = 10;

fn acos_table() -> &'static [f32] {
    static T: OnceLock<Vec<f32>> = OnceLock::new();
    T.get_or_init(|| {
        let pi = std::f32::consts::PI; // the toolbox's 3.14159265f is the same f32
        let (n, b) = (ACOS_N, ACOS_B);
        let mut a = vec![0f32; (2 * n + 2 * b) as usize];
        let off = (n + b) as usize;
        for i in -n - b..-n {
            a[(i + off as i32) as usize] = pi;
        }
        for i in -n..n {
            a[(i + off as i32) as usize] = ((i as f32 / n as f32) as f64).acos() as f32;
        }
        for i in n..n + b {
            a[(i + off as i32) as usize] = 0.0;
        }
        for i in -n - b..n / 10 {
            let v = &mut a[(i + off as i32) as usize];
            if *v > pi - 1e-6 {
                *v = pi - 1e-6;
            }
        }
        a
    })
}

/// Gradient magnitude and orientation (`gradientMag` with `channel = 0`, `full = 0`, before
/// normalisation) of a tight multi-channel image (`chans` planes of `w x h`, `w, h >= 2`): at
/// each pixel the channel with the largest squared gradient wins. `scratch` holds 5 rows.
///
/// The loops are branch-free over the interior so that the compiler vectorises them; only the
/// table lookup of the orientation is scalar.
pub fn gradient_mag(
    img: &[f32],
    w: usize,
    h: usize,
    chans: usize,
    mag: &mut [f32],
    ori: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    gradient_mag_at(CpuLevel::detect(), img, w, h, chans, mag, ori, scratch)
}

/// [`gradient_mag`] compiled for a given instruction set (bit-identical results).
#[allow(clippy::too_many_arguments)]
pub fn gradient_mag_at(
    level: CpuLevel,
    img: &[f32],
    w: usize,
    h: usize,
    chans: usize,
    mag: &mut [f32],
    ori: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        let n = w * h;
        assert!(w >= 2 && h >= 2 && img.len() >= n * chans && mag.len() >= n && ori.len() >= n);
        let acos = acos_table();
        let mut rows = [[&[][..]; 3]; 8];
        if chans <= rows.len() {
            for y in 0..h {
                let (ym, yp, ry) = grad_rows(y, h);
                for (c, r) in rows.iter_mut().enumerate().take(chans) {
                    let p = &img[c * n..c * n + n];
                    *r = [
                        &p[ym * w..ym * w + w],
                        &p[y * w..y * w + w],
                        &p[yp * w..yp * w + w],
                    ];
                }
                let (mr, or) = (&mut mag[y * w..y * w + w], &mut ori[y * w..y * w + w]);
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                unsafe { avx2::grad_row(&rows[..chans], w, ry, acos, mr, or) };
            }
            return;
        }
    }
    gradient_mag_portable(level, img, w, h, chans, mag, ori, scratch)
}

multiversion!(gradient_mag_portable => gradient_mag_impl(img: &[f32], w: usize, h: usize, chans: usize, mag: &mut [f32], ori: &mut [f32], scratch: &mut Vec<f32>));

#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
/// Gradient magnitude and orientation of one pixel (the scalar twin of `avx2::grad_row`, the
/// same operations as `grad_row_portable`); `rows[c] = [ym, y, yp]` of channel `c`.
#[inline(always)]
fn grad_px(rows: &[[&[f32]; 3]], w: usize, x: usize, ry: f32, acos: &[f32]) -> (f32, f32) {
    let (mut m, mut bx, mut by) = (0f32, 0f32, 0f32);
    for (c, [ra, row, rb]) in rows.iter().enumerate() {
        let gx = if x == 0 {
            row[1] - row[0]
        } else if x == w - 1 {
            row[w - 1] - row[w - 2]
        } else {
            (row[x + 1] - row[x - 1]) * 0.5
        };
        let gy = (rb[x] - ra[x]) * ry;
        let m2 = gx * gx + gy * gy;
        if c == 0 || m2 > m {
            (m, bx, by) = (m2, gx, gy);
        }
    }
    let (lo, hi) = (-(ACOS_N + ACOS_B), ACOS_N + ACOS_B - 1);
    let m = m.sqrt();
    let minv = (1.0 / m).min(1e10);
    let g = f32::from_bits((bx * minv * 10000.0).to_bits() ^ (by.to_bits() & 0x8000_0000));
    let g = g.max(lo as f32).min(hi as f32);
    // SAFETY: `g` is finite and in [lo, hi], representable as i32.
    let i = unsafe { g.to_int_unchecked::<i32>() };
    (m.max(1e-10), acos[(i + ACOS_N + ACOS_B) as usize])
}

/// One gradient row at the given level: the AVX2 kernel or the portable loop.
#[allow(clippy::too_many_arguments)]
fn grad_row_at(
    level: CpuLevel,
    rows: &[[&[f32]; 3]],
    w: usize,
    ry: f32,
    acos: &[f32],
    mrow: &mut [f32],
    orow: &mut [f32],
    bufs: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { avx2::grad_row(rows, w, ry, acos, mrow, orow) };
        return;
    }
    grad_row_portable_at(level, rows, w, ry, acos, mrow, orow, bufs)
}

multiversion!(grad_row_portable_at => grad_row_portable_slices(rows: &[[&[f32]; 3]], w: usize, ry: f32, acos: &[f32], mrow: &mut [f32], orow: &mut [f32], bufs: &mut [f32]));

#[inline(always)]
fn grad_row_portable_slices(
    rows: &[[&[f32]; 3]],
    w: usize,
    ry: f32,
    acos: &[f32],
    mrow: &mut [f32],
    orow: &mut [f32],
    bufs: &mut [f32],
) {
    grad_row_portable(rows.len(), &|c| rows[c], w, ry, acos, mrow, orow, bufs)
}

#[inline(always)]
fn gradient_mag_impl(
    img: &[f32],
    w: usize,
    h: usize,
    chans: usize,
    mag: &mut [f32],
    ori: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let n = w * h;
    assert!(w >= 2 && h >= 2 && img.len() >= n * chans && mag.len() >= n && ori.len() >= n);
    if scratch.len() < 5 * w {
        scratch.resize(5 * w, 0.0);
    }
    let acos = acos_table();
    for y in 0..h {
        let (ym, yp, ry) = grad_rows(y, h);
        let rows = |c: usize| -> [&[f32]; 3] {
            let p = &img[c * n..c * n + n];
            [
                &p[ym * w..ym * w + w],
                &p[y * w..y * w + w],
                &p[yp * w..yp * w + w],
            ]
        };
        let mrow = &mut mag[y * w..y * w + w];
        let orow = &mut ori[y * w..y * w + w];
        grad_row_portable(chans, &rows, w, ry, acos, mrow, orow, &mut scratch[..5 * w]);
    }
}

/// The rows a gradient at row `y` of `h` differentiates (`ym`, `yp`) and its vertical factor.
#[inline(always)]
fn grad_rows(y: usize, h: usize) -> (usize, usize, f32) {
    if y == 0 {
        (0, 1, 1.0f32)
    } else if y == h - 1 {
        (h - 2, h - 1, 1.0)
    } else {
        (y - 1, y + 1, 0.5)
    }
}

/// One row of [`gradient_mag`]: `rows(c)` gives channel `c`'s rows `[ym, y, yp]`; `bufs`
/// holds 5 rows of scratch. Branch-free so that the compiler vectorises it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grad_row_portable<'a>(
    chans: usize,
    rows: &dyn Fn(usize) -> [&'a [f32]; 3],
    w: usize,
    ry: f32,
    acos: &[f32],
    mrow: &mut [f32],
    orow: &mut [f32],
    bufs: &mut [f32],
) {
    let (bm2, rest) = bufs.split_at_mut(w);
    let (bgx, rest) = rest.split_at_mut(w);
    let (bgy, rest) = rest.split_at_mut(w);
    let (gx, rest) = rest.split_at_mut(w);
    let gy = &mut rest[..w];
    let off = ACOS_N + ACOS_B;
    let (lo, hi) = (-(ACOS_N + ACOS_B), ACOS_N + ACOS_B - 1);
    for c in 0..chans {
        let [ra, row, rb] = rows(c);
        let (ra, row, rb) = (&ra[..w], &row[..w], &rb[..w]);
        gx[0] = row[1] - row[0];
        gx[w - 1] = row[w - 1] - row[w - 2];
        for ((g, a), b) in gx[1..w - 1].iter_mut().zip(&row[..w - 2]).zip(&row[2..]) {
            *g = (b - a) * 0.5;
        }
        for ((g, a), b) in gy.iter_mut().zip(ra).zip(rb) {
            *g = (b - a) * ry;
        }
        if c == 0 {
            for ((m, &a), &b) in bm2.iter_mut().zip(gx.iter()).zip(gy.iter()) {
                *m = a * a + b * b;
            }
            bgx.copy_from_slice(gx);
            bgy.copy_from_slice(gy);
        } else {
            for ((((m, bx), by), &a), &b) in bm2
                .iter_mut()
                .zip(bgx.iter_mut())
                .zip(bgy.iter_mut())
                .zip(gx.iter())
                .zip(gy.iter())
            {
                let m2 = a * a + b * b;
                let take = m2 > *m;
                *m = if take { m2 } else { *m };
                *bx = if take { a } else { *bx };
                *by = if take { b } else { *by };
            }
        }
    }
    let mrow = &mut mrow[..w];
    let orow = &mut orow[..w];
    // Table indices into `gx` (as bit patterns of i32), vectorised.
    for ((((mo, &m2), &bx), &by), gi) in mrow
        .iter_mut()
        .zip(bm2.iter())
        .zip(bgx.iter())
        .zip(bgy.iter())
        .zip(gx.iter_mut())
    {
        let m = m2.sqrt();
        let minv = (1.0 / m).min(1e10);
        *mo = m.max(1e-10);
        // Flip the sign of gx/|g| when gy is negative (the toolbox XORs gy's sign bit in).
        let g = f32::from_bits((bx * minv * 10000.0).to_bits() ^ (by.to_bits() & 0x8000_0000));
        // max/min return the non-NaN operand, so `g` is finite and within i32 range.
        let g = g.max(lo as f32).min(hi as f32);
        // SAFETY: `g` is finite and in [lo, hi], representable as i32.
        let i = unsafe { g.to_int_unchecked::<i32>() };
        *gi = f32::from_bits((i + off) as u32);
    }
    for (o, i) in orow.iter_mut().zip(gx.iter()) {
        *o = acos[i.to_bits() as usize];
    }
}

/// `gradientMagNorm`: `mag /= smooth + norm_const`, elementwise.
pub fn grad_mag_norm(mag: &mut [f32], smooth: &[f32], norm_const: f32) {
    for (m, s) in mag.iter_mut().zip(smooth) {
        *m /= *s + norm_const;
    }
}

/// Orientation histograms (`gradientHist` with `softBin = 0`): for each `bin x bin` cell of the
/// tight `w x h` planes `mag`/`ori`, `n_orients` sums of `mag / bin^2`, split linearly between
/// the two nearest orientation bins. `out` is reshaped to `w/bin x h/bin x n_orients`.
/// `scratch` holds `3 + n_orients` rows.
#[allow(clippy::too_many_arguments)]
pub fn grad_hist(
    mag: &[f32],
    ori: &[f32],
    w: usize,
    h: usize,
    bin: usize,
    n_orients: usize,
    out: &mut FeatureMap,
    scratch: &mut Vec<f32>,
) {
    grad_hist_at(
        CpuLevel::detect(),
        mag,
        ori,
        w,
        h,
        bin,
        n_orients,
        out,
        scratch,
    )
}

/// [`grad_hist`] compiled for a given instruction set (bit-identical results).
#[allow(clippy::too_many_arguments)]
pub fn grad_hist_at(
    level: CpuLevel,
    mag: &[f32],
    ori: &[f32],
    w: usize,
    h: usize,
    bin: usize,
    n_orients: usize,
    out: &mut FeatureMap,
    scratch: &mut Vec<f32>,
) {
    let (wb, hb) = (w / bin, h / bin);
    out.reshape(wb, hb, n_orients);
    out.as_mut_slice().fill(0.0);
    grad_hist_dispatch(
        level,
        mag,
        ori,
        w,
        h,
        bin,
        n_orients,
        out.as_mut_slice(),
        scratch,
    )
}

#[allow(clippy::too_many_arguments)]
fn grad_hist_dispatch(
    level: CpuLevel,
    mag: &[f32],
    ori: &[f32],
    w: usize,
    h: usize,
    bin: usize,
    n_orients: usize,
    hist: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma
        && level.is_supported()
        && bin == 4
        && (1..=8).contains(&n_orients)
    {
        let (wb, hb) = (w / bin, h / bin);
        for yb in 0..hb {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            unsafe { avx2::hist_row4(mag, ori, w, yb, wb, n_orients, wb * hb, hist) };
        }
        return;
    }
    grad_hist_portable(
        level,
        mag,
        ori,
        w,
        h,
        bin,
        n_orients,
        (w / bin) * (h / bin),
        hist,
        scratch,
    )
}

/// One row of 4x4 cells: `mag` and `ori` hold the cell row's 4 pixel rows (tight, `w` wide),
/// `hist[k * plane + xb]` receives orientation `k` of cell `xb`. The same sums as
/// [`grad_hist`] gives that cell row.
#[allow(clippy::too_many_arguments)]
pub(crate) fn grad_hist_row4(
    level: CpuLevel,
    mag: &[f32],
    ori: &[f32],
    w: usize,
    n_orients: usize,
    plane: usize,
    hist: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let wb = w / 4;
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() && (1..=8).contains(&n_orients) {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { avx2::hist_row4(mag, ori, w, 0, wb, n_orients, plane, hist) };
        return;
    }
    grad_hist_portable(level, mag, ori, w, 4, 4, n_orients, plane, hist, scratch)
}

multiversion!(grad_hist_portable => grad_hist_impl(mag: &[f32], ori: &[f32], w: usize, h: usize, bin: usize, n_orients: usize, plane: usize, hist: &mut [f32], scratch: &mut Vec<f32>));

/// The histograms of one 4x4 cell (the scalar twin of `avx2::hist_row4`, the same operations
/// and order as `grad_hist_impl`): each column summed down the cell's rows, then the columns.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[allow(clippy::too_many_arguments)]
fn hist_cell4(
    mag: &[f32],
    ori: &[f32],
    w: usize,
    xb: usize,
    yb: usize,
    wb: usize,
    no: usize,
    plane: usize,
    hist: &mut [f32],
) {
    const BIN: usize = 4;
    let o_mult = no as f32 / std::f32::consts::PI;
    let norm = 1.0 / BIN as f32 / BIN as f32;
    let nf = no as f32;
    let mut col = [[0f32; BIN]; 8];
    for dy in 0..BIN {
        for dx in 0..BIN {
            let i = (yb * BIN + dy) * w + xb * BIN + dx;
            let o = (ori[i] * o_mult).max(0.0).min(nf);
            // SAFETY: `o` is in [0, n_orients], representable as i32.
            let o0 = unsafe { o.to_int_unchecked::<i32>() } as f32;
            let od = o - o0;
            let m = mag[i] * norm;
            let m1 = od * m;
            let m0 = m - m1;
            let b = if o0 >= nf { 0.0 } else { o0 };
            for (k, c) in col.iter_mut().enumerate().take(no) {
                let (kf, kp) = (k as f32, ((k + no - 1) % no) as f32);
                c[dx] += if b == kf { m0 } else { 0.0 } + if b == kp { m1 } else { 0.0 };
            }
        }
    }
    for (k, c) in col.iter().enumerate().take(no) {
        hist[k * plane + yb * wb + xb] = ((c[0] + c[1]) + c[2]) + c[3];
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grad_hist_impl(
    mag: &[f32],
    ori: &[f32],
    w: usize,
    h: usize,
    bin: usize,
    n_orients: usize,
    plane: usize,
    hist: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let (wb, hb) = (w / bin, h / bin);
    let (w0, h0) = (wb * bin, hb * bin);
    let o_mult = n_orients as f32 / std::f32::consts::PI;
    let norm = 1.0 / bin as f32 / bin as f32;
    let no = n_orients;
    if scratch.len() < (3 + no) * w0 {
        scratch.resize((3 + no) * w0, 0.0);
    }
    let (bins, rest) = scratch.split_at_mut(w0);
    let (m0s, rest) = rest.split_at_mut(w0);
    let (m1s, acc) = rest.split_at_mut(w0);
    let acc = &mut acc[..no * w0];
    acc.fill(0.0);
    let nf = no as f32;
    for y in 0..h0 {
        let (mrow, orow) = (&mag[y * w..y * w + w0], &ori[y * w..y * w + w0]);
        // Quantise the row (vectorised): lower bin as a float, and the two weights.
        for ((((b, m0), m1o), &or), &mr) in bins
            .iter_mut()
            .zip(m0s.iter_mut())
            .zip(m1s.iter_mut())
            .zip(orow)
            .zip(mrow)
        {
            // max/min return the non-NaN operand: `o` is finite, in [0, n_orients].
            let o = (or * o_mult).max(0.0).min(nf);
            // SAFETY: `o` is in [0, n_orients], representable as i32.
            let o0 = unsafe { o.to_int_unchecked::<i32>() } as f32;
            let od = o - o0;
            let m = mr * norm;
            let m1 = od * m;
            *b = if o0 >= nf { 0.0 } else { o0 };
            *m0 = m - m1;
            *m1o = m1;
        }
        // Each orientation's share of every pixel, summed down the cell's rows (dense and
        // vectorised instead of a scatter): bin k takes m0 where o0 == k, m1 where o0 == k-1.
        for k in 0..no {
            let (kf, kp) = (k as f32, ((k + no - 1) % no) as f32);
            let a = &mut acc[k * w0..(k + 1) * w0];
            for (((a, &b), &m0), &m1) in a
                .iter_mut()
                .zip(bins.iter())
                .zip(m0s.iter())
                .zip(m1s.iter())
            {
                *a += if b == kf { m0 } else { 0.0 } + if b == kp { m1 } else { 0.0 };
            }
        }
        if y % bin == bin - 1 {
            let yb = y / bin;
            for k in 0..no {
                let a = &mut acc[k * w0..(k + 1) * w0];
                let hrow = &mut hist[k * plane + yb * wb..k * plane + yb * wb + wb];
                for (hv, cell) in hrow.iter_mut().zip(a.chunks_exact(bin)) {
                    *hv = cell.iter().sum();
                }
                a.fill(0.0);
            }
        }
    }
}

// ---------------------------------------------------------------- resampling

/// Rows of a plane by index, wherever they are kept (a whole plane, or a ring of recent rows).
pub(crate) trait RowSource {
    /// Row `y` (at least the plane's width long).
    fn row(&self, y: usize) -> &[f32];
}

/// The rows of a tight plane.
pub(crate) struct PlaneRows<'a> {
    pub(crate) data: &'a [f32],
    pub(crate) w: usize,
}

impl RowSource for PlaneRows<'_> {
    #[inline(always)]
    fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.w..y * self.w + self.w]
    }
}

/// Interpolation coefficients along one axis, as `imResampleMex`'s `resampleCoef` builds them.
#[derive(Clone, Debug, Default)]
struct AxisCoef {
    start: Vec<u32>, // per output: first tap index
    src: Vec<u32>,
    wt: Vec<f32>,
    /// The same taps transposed to a fixed count per output (zero-weight padding), tap-major:
    /// `fixed_src[t * nb + i]`, so that the horizontal pass is `taps` vectorisable gathers.
    n_taps: usize,
    fixed_src: Vec<u32>,
    fixed_wt: Vec<f32>,
    /// For the AVX2 horizontal pass, per block of 8 outputs: the first source index of the
    /// block when all its taps lie within 16 sources of it (`u32::MAX` when not).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    perm_base: Vec<u32>,
    /// Per block and tap (`(blk * n_taps + t) * 16`), 8 permute indices then the 8 weights'
    /// bits: index `i = fixed_src - base` (in `0..16`) stored as `(i & 7) | (i >> 3) << 31`,
    /// so that `vpermps` takes its low bits and `vblendvps` its sign bit. Zero for blocks
    /// without a base.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    perm: Vec<u32>,
    /// Whether every block has a base and all its taps within 8 sources of it (one permute
    /// per tap instead of two and a blend).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    narrow: bool,
}

impl AxisCoef {
    fn new(na: usize, nb: usize) -> AxisCoef {
        let mut c = AxisCoef {
            start: Vec::with_capacity(nb + 1),
            ..Default::default()
        };
        let s = nb as f32 / na as f32;
        let s_inv = 1.0 / s;
        if na > nb {
            let wt0 = 1e-3f32 * s;
            for yb in 0..nb {
                c.start.push(c.src.len() as u32);
                let ya0f = yb as f32 * s_inv;
                let ya1f = ya0f + s_inv;
                let ya0 = ya0f.ceil() as i64;
                let ya1 = ya1f as i64;
                let first = c.src.len();
                let mut total = 0f32;
                for ya in ya0 - 1..ya1 + 1 {
                    let wt = if ya == ya0 - 1 {
                        (ya0 as f32 - ya0f) * s
                    } else if ya == ya1 {
                        (ya1f - ya1 as f32) * s
                    } else {
                        s
                    };
                    if wt > wt0 && ya >= 0 && (ya as usize) < na {
                        c.src.push(ya as u32);
                        c.wt.push(wt);
                        total += wt;
                    }
                }
                if total > 1.0 {
                    for v in &mut c.wt[first..] {
                        *v /= total;
                    }
                }
            }
        } else {
            for yb in 0..nb {
                c.start.push(c.src.len() as u32);
                let yaf = (0.5 + yb as f32) * s_inv - 0.5;
                let ya = yaf.floor() as i64;
                if ya >= 0 && ya < na as i64 - 1 {
                    let wt = 1.0 - (yaf - ya as f32);
                    c.src.push(ya as u32);
                    c.wt.push(wt);
                    c.src.push(ya as u32 + 1);
                    c.wt.push(1.0 - wt);
                } else {
                    let ya = ya.clamp(0, na as i64 - 1);
                    c.src.push(ya as u32);
                    c.wt.push(1.0);
                }
            }
        }
        c.start.push(c.src.len() as u32);
        c.n_taps = (0..nb)
            .map(|i| (c.start[i + 1] - c.start[i]) as usize)
            .max()
            .unwrap_or(0);
        let mut fs = vec![0; c.n_taps * nb];
        let mut fw = vec![0.0; c.n_taps * nb];
        for i in 0..nb {
            let (s, w) = c.taps(i);
            for t in 0..c.n_taps {
                fs[t * nb + i] = if t < s.len() { s[t] } else { s[0] };
                fw[t * nb + i] = if t < w.len() { w[t] } else { 0.0 };
            }
        }
        let nblk = nb / 8;
        let nt = c.n_taps;
        let mut pb = vec![u32::MAX; nblk];
        let mut perm = vec![0u32; nblk * nt * 16];
        let mut narrow = nt > 0;
        for (blk, base) in pb.iter_mut().enumerate() {
            let x0 = 8 * blk;
            let srcs = (0..nt).flat_map(|t| fs[t * nb + x0..t * nb + x0 + 8].iter());
            let (lo, hi) = srcs.fold((u32::MAX, 0), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            if nt > 0 && hi - lo < 16 {
                *base = lo;
                narrow &= hi - lo < 8;
                for t in 0..nt {
                    let o = (blk * nt + t) * 16;
                    for k in 0..8 {
                        let i = fs[t * nb + x0 + k] - lo;
                        perm[o + k] = (i & 7) | ((i >> 3) << 31);
                        perm[o + 8 + k] = fw[t * nb + x0 + k].to_bits();
                    }
                }
            } else {
                narrow = false;
            }
        }
        c.fixed_src = fs;
        c.fixed_wt = fw;
        c.perm_base = pb;
        c.perm = perm;
        c.narrow = narrow;
        c
    }

    #[inline]
    fn taps(&self, i: usize) -> (&[u32], &[f32]) {
        let (a, b) = (self.start[i] as usize, self.start[i + 1] as usize);
        (&self.src[a..b], &self.wt[a..b])
    }
}

/// Bilinear / area resampling of planes from `wa x ha` to `wb x hb` with a constant gain, as
/// `imResampleMex(A, hb, wb, norm)`: box-averaging when shrinking, bilinear when growing.
/// Built once per pair of sizes and reused, so resampling allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct Resampler {
    wa: usize,
    ha: usize,
    wb: usize,
    hb: usize,
    x: AxisCoef,
    y: AxisCoef,
}

impl Resampler {
    /// Coefficients for `wa x ha -> wb x hb` (all sides positive).
    pub fn new(wa: usize, ha: usize, wb: usize, hb: usize) -> Resampler {
        assert!(
            wa > 0 && ha > 0 && wb > 0 && hb > 0,
            "resample sizes must be positive"
        );
        Resampler {
            wa,
            ha,
            wb,
            hb,
            x: AxisCoef::new(wa, wb),
            y: AxisCoef::new(ha, hb),
        }
    }

    /// Whether the resampler is for these sizes.
    pub fn is_for(&self, wa: usize, ha: usize, wb: usize, hb: usize) -> bool {
        (self.wa, self.ha, self.wb, self.hb) == (wa, ha, wb, hb)
    }

    /// Output width and height.
    pub fn out_size(&self) -> (usize, usize) {
        (self.wb, self.hb)
    }

    /// Resamples one tight plane `src` (`wa x ha`) into `dst` (`wb x hb`), multiplying by `norm`.
    /// `row` is scratch of at least `wa` floats.
    pub fn plane(&self, src: &[f32], dst: &mut [f32], norm: f32, row: &mut [f32]) {
        self.plane_at(CpuLevel::detect(), src, dst, norm, row)
    }

    /// [`Resampler::plane`] compiled for a given instruction set (bit-identical results).
    pub fn plane_at(
        &self,
        level: CpuLevel,
        src: &[f32],
        dst: &mut [f32],
        norm: f32,
        row: &mut [f32],
    ) {
        resample_dispatch(level, self, src, dst, norm, row)
    }

    #[inline(always)]
    fn plane_impl(&self, src: &[f32], dst: &mut [f32], norm: f32, row: &mut [f32]) {
        let (wa, wb) = (self.wa, self.wb);
        assert!(src.len() >= wa * self.ha && dst.len() >= wb * self.hb && row.len() >= wa);
        for yb in 0..self.hb {
            self.vert_row(yb, &PlaneRows { data: src, w: wa }, norm, row);
            self.horiz_portable(row, &mut dst[yb * wb..yb * wb + wb]);
        }
    }

    /// The vertical pass for output row `yb`: `row[..wa]` = the weighted sum of the source
    /// rows `src_row(ya)` it takes, times `norm`.
    #[inline(always)]
    fn vert_row(&self, yb: usize, src_row: &dyn RowSource, norm: f32, row: &mut [f32]) {
        let wa = self.wa;
        // The toolbox divides the gain by (1 + 1e-6) so that sums of exactly-1 weights stay
        // strictly below the value they average; keep it for bit-level closeness.
        let r = norm / 1.000001f32;
        let row = &mut row[..wa];
        let (ys, yw) = self.y.taps(yb);
        let w0 = yw[0] * r;
        let s0 = &src_row.row(ys[0] as usize)[..wa];
        for x in 0..wa {
            row[x] = s0[x] * w0;
        }
        for (&ya, &wy) in ys[1..].iter().zip(&yw[1..]) {
            let wy = wy * r;
            let s = &src_row.row(ya as usize)[..wa];
            for x in 0..wa {
                row[x] += s[x] * wy;
            }
        }
    }

    /// The portable horizontal pass: `out[..wb]` from the vertically filtered `row[..wa]`.
    #[inline(always)]
    fn horiz_portable(&self, row: &[f32], out: &mut [f32]) {
        let (wa, wb) = (self.wa, self.wb);
        let row = &row[..wa];
        let out = &mut out[..wb];
        out.fill(0.0);
        for t in 0..self.x.n_taps {
            let (xs, xw) = (
                &self.x.fixed_src[t * wb..(t + 1) * wb],
                &self.x.fixed_wt[t * wb..(t + 1) * wb],
            );
            for ((o, &xa), &wx) in out.iter_mut().zip(xs).zip(xw) {
                // SAFETY: every source index of an `AxisCoef` built for `wa -> wb` is below
                // `wa` (see `AxisCoef::new`), and `row` is exactly `wa` long. Unchecked so
                // the compiler can turn the loop into vector gathers.
                *o += unsafe { *row.get_unchecked(xa as usize) } * wx;
            }
        }
    }

    /// One output row `yb` of [`Resampler::plane`], its source rows given by `src_row(ya)`
    /// (each at least `wa` long); `row` is scratch of at least `wa` floats (16 more let the
    /// AVX2 pass use whole blocks to the end). Bit-identical to the same row of `plane_at`.
    pub(crate) fn row_at(
        &self,
        level: CpuLevel,
        yb: usize,
        src_row: &dyn RowSource,
        out: &mut [f32],
        norm: f32,
        row: &mut [f32],
    ) {
        assert!(yb < self.hb && out.len() >= self.wb && row.len() >= self.wa);
        #[cfg(target_arch = "x86_64")]
        if level == CpuLevel::Avx2Fma && level.is_supported() {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            unsafe { self.row_avx2(yb, src_row, out, norm, row) };
            return;
        }
        resample_row_portable(level, self, yb, src_row, out, norm, row)
    }

    /// [`Resampler::row_at`] for AVX2: the vertical pass vectorised for it, then
    /// [`Resampler::horiz_avx2`].
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2(
        &self,
        yb: usize,
        src_row: &dyn RowSource,
        out: &mut [f32],
        norm: f32,
        row: &mut [f32],
    ) {
        self.vert_row(yb, src_row, norm, row);
        // SAFETY: AVX2 and FMA (this function's own contract).
        unsafe { self.horiz_avx2(row, out) };
    }

    /// [`Resampler::plane_impl`] with the horizontal pass done by in-register permutes of 16
    /// loaded sources instead of gathers, for blocks of 8 outputs whose taps lie within 16
    /// sources (all but extreme shrink factors); other blocks use gathers, and outputs past
    /// the last whole block the portable loop. Same operations in the same order:
    /// bit-identical.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn plane_avx2(&self, src: &[f32], dst: &mut [f32], norm: f32, row: &mut [f32]) {
        let (wa, wb) = (self.wa, self.wb);
        assert!(src.len() >= wa * self.ha && dst.len() >= wb * self.hb && row.len() >= wa);
        for yb in 0..self.hb {
            self.vert_row(yb, &PlaneRows { data: src, w: wa }, norm, row);
            // SAFETY: AVX2 and FMA (this function's own contract).
            unsafe { self.horiz_avx2(row, &mut dst[yb * wb..yb * wb + wb]) };
        }
    }

    /// The AVX2 horizontal pass: `out[..wb]` from `row[..wa]` (`row` may be longer).
    ///
    /// Blocks of 8 outputs whose taps lie within 16 sources of the block's first (all but
    /// extreme shrink factors) load those sources into registers and pick each tap's value by
    /// a permute (`vpermps`; with a blend of two when the taps reach past 8 sources); other
    /// blocks use gathers, and outputs past the last whole block the portable loop. Each
    /// output is `((0 + v0 w0) + v1 w1) + ...` in tap order, as in the portable pass:
    /// bit-identical.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn horiz_avx2(&self, row: &[f32], out: &mut [f32]) {
        let x = &self.x;
        let nt = x.n_taps;
        // SAFETY (for the calls below): AVX2 and FMA by this function's contract.
        unsafe {
            match (x.narrow, nt) {
                (true, 1) => self.horiz_blocks::<true, 1>(row, out),
                (true, 2) => self.horiz_blocks::<true, 2>(row, out),
                (true, 3) => self.horiz_blocks::<true, 3>(row, out),
                (false, 2) => self.horiz_blocks::<false, 2>(row, out),
                (false, 3) => self.horiz_blocks::<false, 3>(row, out),
                (false, 4) => self.horiz_blocks::<false, 4>(row, out),
                (false, 5) => self.horiz_blocks::<false, 5>(row, out),
                _ => self.horiz_blocks::<false, 0>(row, out),
            }
        }
    }

    /// [`Resampler::horiz_avx2`] for `NT` taps per output (`NT == 0`: any count, read at run
    /// time), every block narrow (`NARROW`: one permute per tap) or not.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn horiz_blocks<const NARROW: bool, const NT: usize>(
        &self,
        row: &[f32],
        out: &mut [f32],
    ) {
        use std::arch::x86_64::*;
        let (wa, wb) = (self.wa, self.wb);
        assert!(row.len() >= wa && out.len() >= wb);
        let x = &self.x;
        let nt = if NT == 0 { x.n_taps } else { NT };
        assert!(nt == x.n_taps);
        let (fs, fw, perm) = (&x.fixed_src, &x.fixed_wt, &x.perm);
        let nblk = x.perm_base.len();
        assert!(fs.len() == nt * wb && fw.len() == nt * wb && nblk * 8 <= wb);
        assert!(perm.len() == nblk * nt * 16);
        let rlen = row.len();
        for (blk, &base) in x.perm_base.iter().enumerate() {
            let x0 = 8 * blk;
            let base = base as usize;
            if base != u32::MAX as usize && base + if NARROW { 8 } else { 16 } <= rlen {
                // SAFETY: row[base..base + 8 (16)] is in bounds (just checked); the block's
                // table entries (blk * nt + t) * 16 + 16 <= perm.len() (asserted), and outputs
                // x0..x0 + 8 <= wb <= out.len().
                unsafe {
                    let a = _mm256_loadu_ps(row.as_ptr().add(base));
                    let b = if NARROW {
                        a
                    } else {
                        _mm256_loadu_ps(row.as_ptr().add(base + 8))
                    };
                    let p = perm.as_ptr().add(blk * nt * 16);
                    let mut acc = _mm256_setzero_ps();
                    for t in 0..nt {
                        let idx = _mm256_loadu_si256(p.add(16 * t) as *const __m256i);
                        let wv = _mm256_loadu_ps(p.add(16 * t + 8) as *const f32);
                        let v = if NARROW {
                            _mm256_permutevar8x32_ps(a, idx)
                        } else {
                            _mm256_blendv_ps(
                                _mm256_permutevar8x32_ps(a, idx),
                                _mm256_permutevar8x32_ps(b, idx),
                                _mm256_castsi256_ps(idx),
                            )
                        };
                        acc = _mm256_add_ps(acc, _mm256_mul_ps(v, wv));
                    }
                    _mm256_storeu_ps(out.as_mut_ptr().add(x0), acc);
                }
            } else {
                // SAFETY: every source index of an `AxisCoef` built for `wa -> wb` is below
                // `wa <= row.len()` (see `AxisCoef::new`); tables as above.
                unsafe {
                    let mut acc = _mm256_setzero_ps();
                    for t in 0..nt {
                        let o = t * wb + x0;
                        let idx = _mm256_loadu_si256(fs.as_ptr().add(o) as *const __m256i);
                        let v = _mm256_i32gather_ps::<4>(row.as_ptr(), idx);
                        let wv = _mm256_loadu_ps(fw.as_ptr().add(o));
                        acc = _mm256_add_ps(acc, _mm256_mul_ps(v, wv));
                    }
                    _mm256_storeu_ps(out.as_mut_ptr().add(x0), acc);
                }
            }
        }
        for (i, o) in out[..wb].iter_mut().enumerate().skip(nblk * 8) {
            let mut v = 0f32;
            for t in 0..nt {
                v += row[..wa][fs[t * wb + i] as usize] * fw[t * wb + i];
            }
            *o = v;
        }
    }

    /// Resamples every channel of `src` into `dst` (reshaped), with one gain for all.
    pub fn map(&self, src: &FeatureMap, dst: &mut FeatureMap, norm: f32, row: &mut Vec<f32>) {
        assert!(src.width() == self.wa && src.height() == self.ha);
        dst.reshape(self.wb, self.hb, src.channels());
        self.map_channels(src, 0, src.channels(), dst, 0, norm, row);
    }

    /// Resamples channels `c0..c0+n` of `src` into channels `d0..d0+n` of `dst` (already shaped
    /// `wb x hb`).
    #[allow(clippy::too_many_arguments)]
    pub fn map_channels(
        &self,
        src: &FeatureMap,
        c0: usize,
        n: usize,
        dst: &mut FeatureMap,
        d0: usize,
        norm: f32,
        row: &mut Vec<f32>,
    ) {
        // 16 spare floats let the AVX2 pass load whole blocks near the row's end.
        if row.len() < self.wa + 16 {
            row.resize(self.wa + 16, 0.0);
        }
        for c in 0..n {
            self.plane(src.channel(c0 + c), dst.channel_mut(d0 + c), norm, row);
        }
    }
}

fn resample_dispatch(
    level: CpuLevel,
    rs: &Resampler,
    src: &[f32],
    dst: &mut [f32],
    norm: f32,
    row: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if level == CpuLevel::Avx2Fma && level.is_supported() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { rs.plane_avx2(src, dst, norm, row) };
        return;
    }
    resample_portable(level, rs, src, dst, norm, row)
}

multiversion!(resample_portable => resample_impl(rs: &Resampler, src: &[f32], dst: &mut [f32], norm: f32, row: &mut [f32]));

multiversion!(resample_row_portable => resample_row_impl(rs: &Resampler, yb: usize, src_row: &dyn RowSource, out: &mut [f32], norm: f32, row: &mut [f32]));

#[inline(always)]
fn resample_row_impl(
    rs: &Resampler,
    yb: usize,
    src_row: &dyn RowSource,
    out: &mut [f32],
    norm: f32,
    row: &mut [f32],
) {
    rs.vert_row(yb, src_row, norm, row);
    rs.horiz_portable(row, out);
}

#[inline(always)]
fn resample_impl(rs: &Resampler, src: &[f32], dst: &mut [f32], norm: f32, row: &mut [f32]) {
    rs.plane_impl(src, dst, norm, row)
}

// ---------------------------------------------------------------- all channels

/// Reusable buffers for [`compute_channels`]; sized by the first call at a resolution, then
/// allocation-free for that resolution and every smaller one.
#[derive(Clone, Debug, Default)]
pub struct ChnsWorkspace {
    luv: FeatureMap,
    smooth: FeatureMap,
    mag: Vec<f32>,
    ori: Vec<f32>,
    mag_s: Vec<f32>,
    scratch: Vec<f32>,
    row: Vec<f32>,
    /// Shrinking resamplers for the sizes seen (a pyramid computes channels at a few sizes).
    shrink_rs: Vec<Resampler>,
    /// Row rings of the streamed computation.
    stream: stream::StreamBufs,
}

impl ChnsWorkspace {
    /// An empty workspace.
    pub fn new() -> ChnsWorkspace {
        ChnsWorkspace::default()
    }

    /// Bytes held by the workspace's buffers.
    pub fn capacity_bytes(&self) -> usize {
        let f = std::mem::size_of::<f32>();
        self.luv.capacity_bytes()
            + self.smooth.capacity_bytes()
            + f * (self.mag.capacity() + self.ori.capacity() + self.mag_s.capacity())
            + f * (self.scratch.capacity() + self.row.capacity())
            + f * self.stream.capacity_floats()
    }
}

/// Checks that `w x h` (already multiples of `shrink`) can produce at least one cell.
fn check_size(w: usize, h: usize, p: &ChnsParams) -> Result<(), ChnsError> {
    if p.shrink == 0 || p.n_orients == 0 {
        return Err(ChnsError::BadParams("shrink and nOrients must be positive"));
    }
    if !(p.color_smooth >= 0.0 && p.color_smooth.is_finite() && p.norm_const.is_finite()) {
        return Err(ChnsError::BadParams(
            "smoothing radius and normConst must be finite and non-negative",
        ));
    }
    if w < p.shrink.max(2) || h < p.shrink.max(2) {
        return Err(ChnsError::TooSmall {
            width: w,
            height: h,
            why: "need at least one cell and 2x2 pixels",
        });
    }
    Ok(())
}

/// `chnsCompute` on an RGB image: crops to multiples of `shrink` (top-left), converts to LUV and
/// computes the channels into `out` (`w/shrink x h/shrink x (4 + n_orients)`).
pub fn chns_compute(
    img: &RgbView,
    p: &ChnsParams,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) -> Result<(), ChnsError> {
    let s = p.shrink.max(1);
    let (w, h) = (img.width - img.width % s, img.height - img.height % s);
    check_size(w, h, p)?;
    let mut luv = std::mem::take(&mut ws.luv);
    rgb_to_luv(img, w, h, &mut luv);
    let r = compute_channels(&luv, p, ws, out);
    ws.luv = luv;
    r
}

/// `chnsCompute` on an image already in LUV (three tight planes whose sides are multiples of
/// `shrink`), as the pyramid calls it at each real scale.
///
/// With the default parameters the channels are computed row by row through small rings
/// (`stream`), which keeps every intermediate in cache; other parameters take the stage-by-
/// stage computation over whole planes ([`compute_channels_planes`]). Both give the same bits.
pub fn compute_channels(
    luv: &FeatureMap,
    p: &ChnsParams,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) -> Result<(), ChnsError> {
    compute_channels_from(
        CpuLevel::detect(),
        &stream::LuvSource::Plane(luv),
        p,
        ws,
        out,
    )
}

/// [`compute_channels`] from LUV rows given by `src` (a plane, or rows resampled on the fly
/// from another plane, so that an upsampled scale's LUV is never stored whole).
pub(crate) fn compute_channels_from(
    level: CpuLevel,
    src: &stream::LuvSource,
    p: &ChnsParams,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) -> Result<(), ChnsError> {
    let (w, h) = match src {
        stream::LuvSource::Plane(m) => {
            if m.channels() != 3 {
                return Err(ChnsError::BadParams("LUV input must have 3 channels"));
            }
            (m.width(), m.height())
        }
        stream::LuvSource::Resampled(rs, m) => {
            if m.channels() != 3 || !rs.is_for(m.width(), m.height(), rs.wb, rs.hb) {
                return Err(ChnsError::BadParams(
                    "LUV input must have 3 channels and fit its resampler",
                ));
            }
            rs.out_size()
        }
    };
    check_size(w, h, p)?;
    if w % p.shrink != 0 || h % p.shrink != 0 {
        return Err(ChnsError::BadParams(
            "LUV input must have sides that are multiples of shrink",
        ));
    }
    if stream::handles(p, w, h) {
        let (wc, hc) = (w / p.shrink, h / p.shrink);
        let k = shrink_resampler(ws, w, h, wc, hc);
        out.reshape(wc, hc, 4 + p.n_orients);
        let rs = std::mem::take(&mut ws.shrink_rs[k]);
        let done = stream::compute(level, src, w, h, p, &rs, ws, out);
        ws.shrink_rs[k] = rs;
        if done {
            return Ok(());
        }
    }
    match src {
        stream::LuvSource::Plane(m) => compute_channels_planes(m, p, ws, out),
        stream::LuvSource::Resampled(rs, m) => {
            let mut luv = std::mem::take(&mut ws.luv);
            let mut row = std::mem::take(&mut ws.row);
            rs.map(m, &mut luv, 1.0, &mut row);
            ws.row = row;
            let r = compute_channels_planes(&luv, p, ws, out);
            ws.luv = luv;
            r
        }
    }
}

/// The index in `ws.shrink_rs` of the `w x h -> wc x hc` resampler, made if missing.
fn shrink_resampler(ws: &mut ChnsWorkspace, w: usize, h: usize, wc: usize, hc: usize) -> usize {
    match ws.shrink_rs.iter().position(|r| r.is_for(w, h, wc, hc)) {
        Some(k) => k,
        None => {
            if ws.shrink_rs.len() >= 8 {
                ws.shrink_rs.remove(0);
            }
            ws.shrink_rs.push(Resampler::new(w, h, wc, hc));
            ws.shrink_rs.len() - 1
        }
    }
}

/// [`compute_channels`] stage by stage over whole planes (the reference the streamed version
/// is tested against, and the path for parameters it does not handle).
pub fn compute_channels_planes(
    luv: &FeatureMap,
    p: &ChnsParams,
    ws: &mut ChnsWorkspace,
    out: &mut FeatureMap,
) -> Result<(), ChnsError> {
    let (w, h) = (luv.width(), luv.height());
    check_size(w, h, p)?;
    if w % p.shrink != 0 || h % p.shrink != 0 || luv.channels() != 3 {
        return Err(ChnsError::BadParams(
            "LUV input must have 3 channels and sides that are multiples of shrink",
        ));
    }
    let n = w * h;
    let (wc, hc) = (w / p.shrink, h / p.shrink);
    // 1. smooth LUV
    ws.smooth.reshape(w, h, 3);
    for c in 0..3 {
        let (src, dst) = (luv.channel(c), ws.smooth.channel_mut(c));
        conv_tri(src, w, h, p.color_smooth, dst, &mut ws.scratch);
    }
    // 2. gradient magnitude + orientation, normalised
    if ws.mag.len() < n {
        ws.mag.resize(n, 0.0);
        ws.ori.resize(n, 0.0);
        ws.mag_s.resize(n, 0.0);
    }
    gradient_mag(
        ws.smooth.as_slice(),
        w,
        h,
        3,
        &mut ws.mag[..n],
        &mut ws.ori[..n],
        &mut ws.scratch,
    );
    // The normalised magnitude goes to `mag_s` (in one pass with its smoothing).
    if p.norm_rad > 0 {
        conv_tri_norm(
            CpuLevel::detect(),
            &ws.mag[..n],
            w,
            h,
            p.norm_rad,
            p.norm_const,
            &mut ws.mag_s[..n],
            &mut ws.scratch,
        );
    } else {
        ws.mag_s[..n].copy_from_slice(&ws.mag[..n]);
    }
    let k = shrink_resampler(ws, w, h, wc, hc);
    let mag = &ws.mag_s[..n];
    // 3. histograms at cell resolution, straight into their channels of `out`
    out.reshape(wc, hc, 4 + p.n_orients);
    {
        let plane = out.plane_len();
        let hist = &mut out.as_mut_slice()[4 * plane..];
        hist.fill(0.0);
        grad_hist_dispatch(
            CpuLevel::detect(),
            mag,
            &ws.ori[..n],
            w,
            h,
            p.shrink,
            p.n_orients,
            hist,
            &mut ws.scratch,
        );
    }
    // 4. shrink colour and magnitude
    if ws.row.len() < w {
        ws.row.resize(w, 0.0);
    }
    let rs = &ws.shrink_rs[k];
    rs.map_channels(&ws.smooth, 0, 3, out, 0, 1.0, &mut ws.row);
    rs.plane(&ws.mag_s[..n], out.channel_mut(3), 1.0, &mut ws.row);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_matches_symmetric_padding() {
        // padarray([a b c], 'symmetric') extends as ... c c b a | a b c | c b a a ...
        let n = 3;
        let got: Vec<usize> = (-4..7).map(|i| reflect(i, n)).collect();
        assert_eq!(got, vec![2, 2, 1, 0, 0, 1, 2, 2, 1, 0, 0]);
    }

    #[test]
    fn conv_tri_preserves_constants_and_mass() {
        let (w, h) = (13, 7);
        let src = vec![2.5f32; w * h];
        let mut dst = vec![0f32; w * h];
        let mut s = Vec::new();
        for r in [0.5f32, 1.0, 2.0, 5.0] {
            conv_tri(&src, w, h, r, &mut dst, &mut s);
            for v in &dst {
                assert!((v - 2.5).abs() < 1e-5, "r={r}: {v}");
            }
        }
    }

    #[test]
    fn fused_normalisation_equals_smoothing_then_dividing() {
        for (w, h) in [(13usize, 7usize), (2, 2), (40, 31)] {
            let src: Vec<f32> = (0..w * h)
                .map(|i| ((i * 7919) % 97) as f32 / 50.0)
                .collect();
            let mut s = Vec::new();
            for r in [0usize, 1, 2, 3, 5, 7] {
                for level in CpuLevel::supported() {
                    let mut sm = vec![0f32; w * h];
                    conv_tri_at(level, &src, w, h, r as f32, &mut sm, &mut s);
                    let mut want = src.clone();
                    grad_mag_norm(&mut want, &sm, 0.005);
                    let mut got = vec![0f32; w * h];
                    conv_tri_norm(level, &src, w, h, r, 0.005, &mut got, &mut s);
                    assert!(
                        want.iter()
                            .zip(&got)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "r={r} {w}x{h} {level}"
                    );
                }
            }
        }
    }

    #[test]
    fn resampler_identity_and_box_average() {
        let (w, h) = (8, 4);
        let src: Vec<f32> = (0..w * h).map(|i| i as f32).collect();
        let mut dst = vec![0f32; 4 * 2];
        let mut row = vec![0f32; w];
        Resampler::new(w, h, 4, 2).plane(&src, &mut dst, 1.0, &mut row);
        // each output is the mean of a 2x2 block
        let want = |bx: usize, by: usize| {
            let mut s = 0.0;
            for y in 0..2 {
                for x in 0..2 {
                    s += src[(2 * by + y) * w + 2 * bx + x];
                }
            }
            s / 4.0
        };
        for by in 0..2 {
            for bx in 0..4 {
                assert!((dst[by * 4 + bx] - want(bx, by)).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn too_small_images_are_errors() {
        let data = vec![0u8; 3 * 3 * 3];
        let img = RgbView::new(&data, 3, 3, 9).unwrap();
        let mut ws = ChnsWorkspace::new();
        let mut out = FeatureMap::new();
        assert!(matches!(
            chns_compute(&img, &ChnsParams::default(), &mut ws, &mut out),
            Err(ChnsError::TooSmall { .. })
        ));
    }
}
