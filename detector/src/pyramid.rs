//! The fast feature pyramid (`chnsPyramid.m`, Dollar et al. PAMI 2014).
//!
//! Channels are computed for real once per octave (scales 1, 1/2, 1/4, ... and, with
//! `n_oct_up`, 2, 4, ...). The `n_approx` scales between are resampled from the nearest real
//! scale and multiplied by `(s / s_real)^-lambda`, with one `lambda` per channel type (colour,
//! magnitude, histograms). Every scale is then smoothed (triangle, radius `smooth`) and padded
//! by `pad / shrink` cells, colour by replication, gradients by zeros. Scales are chosen as the
//! toolbox chooses them, so that both sides of each scaled image are close to multiples of
//! `shrink`.
//!
//! A [`Pyramid`] keeps every buffer between frames: once it has seen a resolution it computes
//! further frames of that resolution without allocating.
//!
//! [`Pyramid::compute`] is the toolbox's pyramid. [`Pyramid::compute_with`] takes
//! [`PyramidOptions`] on top: [`UpsampledScales::Approximated`] computes no real scale above
//! 1 (every upsampled scale is resampled up from the real scale 1, which removes the
//! channels of the 2x-upsampled image, most of the cost of an upsampled pyramid), and
//! `level_max: false` skips the maxima only the linear model's 8-bit screen reads.
//! [`Pyramid::compute_each`] hands each level to a closure as soon as it is done, largest
//! first, so a scorer reads it while it is still in cache (on PETS with the boosted INRIA
//! model that halves the soft cascade's time against scoring the finished pyramid).
//!
//! Levels are made in order: a real scale is smoothed and padded, an approximated one is
//! resampled, smoothed and padded one row at a time (`channels::approx`), each plane in one
//! pass.

use crate::channels::{
    ApproxBufs, ChnsError, ChnsWorkspace, LuvSource, Resampler, compute_channels,
    compute_channels_from, conv_tri_strided, resample_smooth_pad, rgb_to_luv,
};
use crate::features::FeatureMap;
use crate::image::RgbView;
use crate::params::PyramidParams;
use std::time::Instant;

/// Errors from building a pyramid.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum PyramidError {
    /// The image is smaller than the pyramid's minimum size at every scale.
    #[error("image {width}x{height} is smaller than the model ({min_w}x{min_h} px) at every scale")]
    TooSmall {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Minimum width.
        min_w: usize,
        /// Minimum height.
        min_h: usize,
    },
    /// A channel computation failed.
    #[error(transparent)]
    Chns(#[from] ChnsError),
    /// A parameter is out of range.
    #[error("invalid pyramid parameters: {0}")]
    BadParams(&'static str),
}

/// The scales of a pyramid for an image of `height x width` (`getScales` in `chnsPyramid.m`):
/// returns `(scales, scaleshw)` where `scaleshw[i] = [sh, sw]` are the exact per-axis scales of
/// the resized image.
pub fn get_scales(
    n_per_oct: usize,
    n_oct_up: usize,
    min_ds: [usize; 2],
    shrink: usize,
    height: usize,
    width: usize,
) -> (Vec<f64>, Vec<[f64; 2]>) {
    if height == 0 || width == 0 || n_per_oct == 0 {
        return (Vec::new(), Vec::new());
    }
    let min_ds = [min_ds[0].max(shrink * 4), min_ds[1].max(shrink * 4)];
    let sz = [height as f64, width as f64];
    let ratio = (sz[0] / min_ds[0] as f64).min(sz[1] / min_ds[1] as f64);
    let n = (n_per_oct as f64 * (n_oct_up as f64 + ratio.log2()) + 1.0).floor();
    if n < 1.0 {
        return (Vec::new(), Vec::new());
    }
    let n = n as usize;
    let shrink_f = shrink as f64;
    let (d0, d1) = if sz[0] < sz[1] {
        (sz[0], sz[1])
    } else {
        (sz[1], sz[0])
    };
    let mut scales: Vec<f64> = Vec::with_capacity(n);
    for i in 0..n {
        let s = 2f64.powf(-(i as f64) / n_per_oct as f64 + n_oct_up as f64);
        let base = (d0 * s / shrink_f).round() * shrink_f;
        let s0 = (base - 0.25 * shrink_f) / d0;
        let s1 = (base + 0.25 * shrink_f) / d0;
        let mut best = (f64::INFINITY, s0);
        for k in 0..100 {
            let ss = (k as f64 * 0.01) * (s1 - s0) + s0;
            let e0 = d0 * ss;
            let e0 = (e0 - (e0 / shrink_f).round() * shrink_f).abs();
            let e1 = d1 * ss;
            let e1 = (e1 - (e1 / shrink_f).round() * shrink_f).abs();
            let e = e0.max(e1);
            if e < best.0 {
                best = (e, ss);
            }
        }
        scales.push(best.1);
    }
    let mut kept = Vec::with_capacity(n);
    for i in 0..n {
        if i + 1 == n || scales[i] != scales[i + 1] {
            kept.push(scales[i]);
        }
    }
    let hw = kept
        .iter()
        .map(|&s| {
            [
                (sz[0] * s / shrink_f).round() * shrink_f / sz[0],
                (sz[1] * s / shrink_f).round() * shrink_f / sz[1],
            ]
        })
        .collect();
    (kept, hw)
}

/// One scale of a pyramid.
#[derive(Clone, Debug, Default)]
pub struct Level {
    /// The nominal scale `s` (image resized by `s`).
    pub scale: f64,
    /// The exact per-axis scales `[sh, sw]` after rounding to whole cells.
    pub scale_hw: [f64; 2],
    /// Whether the channels were computed at this scale (true) or approximated (false).
    pub real: bool,
    /// For an approximated scale, the index of the real scale it came from.
    pub source: usize,
    /// The channels, smoothed and padded, ready for the scorer.
    pub data: FeatureMap,
    /// The largest value in `data` (0 if none is positive; NaN is never larger): the 8-bit
    /// screen's quantisation scale, tracked while each plane is still in cache.
    pub max: f32,
    raw: FeatureMap,
}

/// How the scales above the image's own resolution (`n_oct_up > 0`) get their channels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum UpsampledScales {
    /// As `chnsPyramid`: one real scale per octave up, computed on the upsampled image (LUV
    /// resampled to 2x, 4x, ...), the others approximated from it. Exact.
    #[default]
    Real,
    /// No real scale above 1: every upsampled scale is approximated from the real scale at the
    /// image's own resolution (resampled up with the power-law gain), as `chnsPyramid`
    /// already does for the upper half of the octave below the first real scale.
    Approximated,
}

/// Options of [`Pyramid::compute_with`] beyond the toolbox's parameters ([`PyramidParams`]).
/// The default computes exactly what [`Pyramid::compute`] computes.
#[derive(Clone, Debug, PartialEq)]
pub struct PyramidOptions {
    /// How scales above 1 are computed.
    pub upsampled: UpsampledScales,
    /// Track each level's largest value ([`Level::max`], for the linear model's 8-bit
    /// screen). Without it `max` is `f32::INFINITY` (an unknown bound) and each level is read
    /// once less.
    pub level_max: bool,
}

impl Default for PyramidOptions {
    fn default() -> Self {
        PyramidOptions {
            upsampled: UpsampledScales::Real,
            level_max: true,
        }
    }
}

/// What a scale plan depends on: image height and width, scales per octave, octaves up,
/// minimum size, approximated scales, shrink, how upsampled scales are computed.
type PlanKey = (
    usize,
    usize,
    usize,
    usize,
    [usize; 2],
    usize,
    usize,
    UpsampledScales,
);

/// The scale plan for one image size, cached between frames.
#[derive(Clone, Debug, Default)]
struct Plan {
    key: Option<PlanKey>,
    scales: Vec<f64>,
    hw: Vec<[f64; 2]>,
    real: Vec<usize>,
    source: Vec<usize>,
    /// Per real scale: the LUV resampler from its source image.
    luv_rs: Vec<Option<Resampler>>,
    /// Whether each real scale's resized image becomes the source of later ones (`s == 0.5`).
    becomes_base: Vec<bool>,
    /// Per approximated scale: resampler from its real scale's channels.
    approx_rs: Vec<Option<Resampler>>,
}

/// A feature pyramid whose buffers are reused from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct Pyramid {
    levels: Vec<Level>,
    n_levels: usize,
    lambdas: [f32; 3],
    plan: Plan,
    luv_full: FeatureMap,
    luv_base: FeatureMap,
    luv_scaled: FeatureMap,
    ws: ChnsWorkspace,
    tmp: Vec<f32>,
    scratch: Vec<f32>,
    row: Vec<f32>,
    approx: ApproxBufs,
    times: PyramidTimes,
}

/// Wall time of each phase of the last [`Pyramid::compute`] (one thread).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PyramidTimes {
    /// RGB to LUV of the full image.
    pub luv: std::time::Duration,
    /// Resampling LUV to the real scales that later octaves are resampled from (the others
    /// resample their LUV rows inside `channels`).
    pub luv_resample: std::time::Duration,
    /// Channels at the real scales.
    pub channels: std::time::Duration,
    /// The approximated scales: resampling with the power-law gain, smoothing and padding.
    pub approx: std::time::Duration,
    /// Smoothing and padding the real scales.
    pub smooth_pad: std::time::Duration,
}

impl Pyramid {
    /// An empty pyramid.
    pub fn new() -> Pyramid {
        Pyramid::default()
    }

    /// The scales of the last computed frame, largest first.
    pub fn levels(&self) -> &[Level] {
        &self.levels[..self.n_levels]
    }

    /// Per-phase wall time of the last frame.
    pub fn times(&self) -> PyramidTimes {
        self.times
    }

    /// The lambdas used for the last frame (given, or estimated from it).
    pub fn lambdas(&self) -> [f32; 3] {
        self.lambdas
    }

    /// Bytes held by all buffers (for memory accounting).
    pub fn capacity_bytes(&self) -> usize {
        let f = std::mem::size_of::<f32>();
        self.levels
            .iter()
            .map(|l| l.data.capacity_bytes() + l.raw.capacity_bytes())
            .sum::<usize>()
            + self.luv_full.capacity_bytes()
            + self.luv_base.capacity_bytes()
            + self.luv_scaled.capacity_bytes()
            + self.ws.capacity_bytes()
            + f * (self.tmp.capacity() + self.scratch.capacity() + self.row.capacity())
            + f * self.approx.capacity_floats()
    }

    fn make_plan(
        &mut self,
        height: usize,
        width: usize,
        p: &PyramidParams,
        upsampled: UpsampledScales,
    ) -> Result<(), PyramidError> {
        let shrink = p.chns.shrink;
        let key = (
            height,
            width,
            p.n_per_oct,
            p.n_oct_up,
            p.min_ds,
            p.n_approx,
            shrink,
            upsampled,
        );
        if self.plan.key == Some(key) {
            return Ok(());
        }
        let (scales, hw) = get_scales(p.n_per_oct, p.n_oct_up, p.min_ds, shrink, height, width);
        if scales.is_empty() {
            return Err(PyramidError::TooSmall {
                width,
                height,
                min_w: p.min_ds[1],
                min_h: p.min_ds[0],
            });
        }
        let n = scales.len();
        let mut real: Vec<usize> = (0..n).step_by(p.n_approx + 1).collect();
        if upsampled == UpsampledScales::Approximated {
            // Keep the real scales at or below the image's own resolution (a scale within
            // half a cell of 1 counts as 1), if any.
            let tol = 0.5 * shrink as f64 / height.max(width) as f64;
            let below: Vec<usize> = real
                .iter()
                .copied()
                .filter(|&i| scales[i] <= 1.0 + tol)
                .collect();
            if !below.is_empty() {
                real = below;
            }
        }
        // nearest real scale for each approximated one (`isN` in chnsPyramid.m)
        let mut source = vec![0usize; n];
        let mut bounds = vec![0usize];
        for k in 0..real.len().saturating_sub(1) {
            bounds.push((real[k] + 1 + real[k + 1]).div_ceil(2)); // 1-based midpoint, floor
        }
        bounds.push(n);
        for (k, &r) in real.iter().enumerate() {
            for s in source.iter_mut().take(bounds[k + 1]).skip(bounds[k]) {
                *s = r;
            }
        }
        let mut luv_rs = vec![None; n];
        let mut becomes_base = vec![false; n];
        let sz = [height as f64, width as f64];
        let (mut base_h, mut base_w) = (height, width);
        for &i in &real {
            let s = scales[i];
            let h1 = ((sz[0] * s / shrink as f64).round() * shrink as f64) as usize;
            let w1 = ((sz[1] * s / shrink as f64).round() * shrink as f64) as usize;
            if h1 == 0 || w1 == 0 {
                return Err(PyramidError::TooSmall {
                    width,
                    height,
                    min_w: p.min_ds[1],
                    min_h: p.min_ds[0],
                });
            }
            if !(h1 == height && w1 == width) {
                luv_rs[i] = Some(Resampler::new(base_w, base_h, w1, h1));
            }
            // chnsPyramid resamples later octaves from the half-size image (`if s == .5`).
            if (s - 0.5).abs() < 1e-12 && (p.n_approx > 0 || p.n_per_oct == 1) {
                becomes_base[i] = true;
                base_h = h1;
                base_w = w1;
            }
        }
        let mut approx_rs = vec![None; n];
        for i in 0..n {
            if real.contains(&i) {
                continue;
            }
            let r = source[i];
            let (hr, wr) = (
                ((sz[0] * scales[r] / shrink as f64).round()) as usize,
                ((sz[1] * scales[r] / shrink as f64).round()) as usize,
            );
            let (hi, wi) = (
                ((sz[0] * scales[i] / shrink as f64).round()) as usize,
                ((sz[1] * scales[i] / shrink as f64).round()) as usize,
            );
            if hi == 0 || wi == 0 {
                return Err(PyramidError::TooSmall {
                    width,
                    height,
                    min_w: p.min_ds[1],
                    min_h: p.min_ds[0],
                });
            }
            approx_rs[i] = Some(Resampler::new(wr, hr, wi, hi));
        }
        self.plan = Plan {
            key: Some(key),
            scales,
            hw,
            real,
            source,
            luv_rs,
            becomes_base,
            approx_rs,
        };
        Ok(())
    }

    /// Computes the pyramid of an RGB image.
    pub fn compute(&mut self, img: &RgbView, p: &PyramidParams) -> Result<(), PyramidError> {
        self.compute_with(img, p, &PyramidOptions::default())
    }

    /// [`Pyramid::compute`] with [`PyramidOptions`] (the default options compute the same).
    pub fn compute_with(
        &mut self,
        img: &RgbView,
        p: &PyramidParams,
        opts: &PyramidOptions,
    ) -> Result<(), PyramidError> {
        self.compute_each(img, p, opts, |_, _| Ok(()))
    }

    /// [`Pyramid::compute_with`], handing each level to `each` (its index and the level) as
    /// soon as it is complete, largest scale first, so that a scorer reads it while it is
    /// still in cache. The levels are the same as [`Pyramid::compute_with`]'s. An error from
    /// `each` stops the computation there ([`Pyramid::levels`] then ends with that level) and
    /// is returned. The phase times ([`Pyramid::times`]) do not include `each`.
    pub fn compute_each<E: From<PyramidError>>(
        &mut self,
        img: &RgbView,
        p: &PyramidParams,
        opts: &PyramidOptions,
        mut each: impl FnMut(usize, &Level) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut times = self.real_scales(img, p, opts)?;
        let shrink = p.chns.shrink;
        let n = self.n_levels;
        // Every level in order, each handed to `each` as soon as it is done (while its data is
        // still in cache).
        let (pt, pl) = (p.pad[0] / shrink, p.pad[1] / shrink);
        for i in 0..n {
            let lvl = &mut self.levels[i];
            lvl.scale = self.plan.scales[i];
            lvl.scale_hw = self.plan.hw[i];
            lvl.real = self.plan.real.contains(&i);
            lvl.source = self.plan.source[i];
            let t = Instant::now();
            if lvl.real {
                // Smooth and pad a real scale.
                smooth_and_pad(
                    &lvl.raw,
                    p.smooth,
                    pt,
                    pl,
                    3,
                    &mut lvl.data,
                    &mut self.tmp,
                    &mut self.scratch,
                );
                lvl.max = if opts.level_max {
                    (0..lvl.data.channels())
                        .map(|c| crate::score::quant::max_of(lvl.data.channel(c)))
                        .fold(0.0, f32::max)
                } else {
                    f32::INFINITY
                };
                times.smooth_pad += t.elapsed();
            } else {
                self.approximate_level(i, p, opts);
                times.approx += t.elapsed();
            }
            if let Err(e) = each(i, &self.levels[i]) {
                self.n_levels = i + 1;
                self.times = times;
                return Err(e);
            }
        }
        self.times = times;
        Ok(())
    }

    /// Everything before the levels: checks, the scale plan, LUV, the real scales' channels
    /// and the lambdas. Returns the phase times so far.
    fn real_scales(
        &mut self,
        img: &RgbView,
        p: &PyramidParams,
        opts: &PyramidOptions,
    ) -> Result<PyramidTimes, PyramidError> {
        let shrink = p.chns.shrink;
        if shrink == 0 || p.n_per_oct == 0 {
            return Err(PyramidError::BadParams(
                "shrink and nPerOct must be positive",
            ));
        }
        if !p.pad[0].is_multiple_of(shrink) || !p.pad[1].is_multiple_of(shrink) {
            return Err(PyramidError::BadParams("pad must be a multiple of shrink"));
        }
        if let Some(l) = p.lambdas
            && !l.iter().all(|v| v.is_finite())
        {
            return Err(PyramidError::BadParams("lambdas must be finite"));
        }
        let (width, height) = (img.width, img.height);
        self.make_plan(height, width, p, opts.upsampled)?;
        let n = self.plan.scales.len();
        if self.levels.len() < n {
            self.levels.resize_with(n, Level::default);
        }
        self.n_levels = n;

        let mut times = PyramidTimes::default();
        let t0 = Instant::now();
        rgb_to_luv(img, width, height, &mut self.luv_full);
        times.luv = t0.elapsed();
        // Real scales.
        let mut base_is_full = true;
        for k in 0..self.plan.real.len() {
            let i = self.plan.real[k];
            let lvl_raw = &mut self.levels[i].raw;
            match &self.plan.luv_rs[i] {
                None => {
                    let src = if base_is_full {
                        &self.luv_full
                    } else {
                        &self.luv_base
                    };
                    let t = Instant::now();
                    compute_channels(src, &p.chns, &mut self.ws, lvl_raw)?;
                    times.channels += t.elapsed();
                }
                Some(rs) if self.plan.becomes_base[i] => {
                    // This scale's LUV is the source of later octaves: keep it whole.
                    let src = if base_is_full {
                        &self.luv_full
                    } else {
                        &self.luv_base
                    };
                    let t = Instant::now();
                    rs.map(src, &mut self.luv_scaled, 1.0, &mut self.row);
                    times.luv_resample += t.elapsed();
                    let t = Instant::now();
                    compute_channels(&self.luv_scaled, &p.chns, &mut self.ws, lvl_raw)?;
                    times.channels += t.elapsed();
                }
                Some(rs) => {
                    // LUV rows resampled as the channels need them (never stored whole).
                    let src = if base_is_full {
                        &self.luv_full
                    } else {
                        &self.luv_base
                    };
                    let t = Instant::now();
                    compute_channels_from(
                        crate::cpu::CpuLevel::detect(),
                        &LuvSource::Resampled(rs, src),
                        &p.chns,
                        &mut self.ws,
                        lvl_raw,
                    )?;
                    times.channels += t.elapsed();
                }
            }
            if self.plan.becomes_base[i] {
                if self.plan.luv_rs[i].is_some() {
                    std::mem::swap(&mut self.luv_base, &mut self.luv_scaled);
                } else {
                    let (w, h) = (self.luv_full.width(), self.luv_full.height());
                    self.luv_base.reshape(w, h, 3);
                    self.luv_base
                        .as_mut_slice()
                        .copy_from_slice(self.luv_full.as_slice());
                }
                base_is_full = false;
            }
        }
        // Lambdas: given by the model, or estimated from two real scales as the toolbox does.
        let types = channel_types(p.chns.n_orients);
        self.lambdas = match p.lambdas {
            Some(l) => l,
            None => {
                let real = &self.plan.real;
                if p.n_approx > 0 && real.len() >= 2 {
                    let (a, b) = if real.len() > 2 {
                        (real[1], real[2])
                    } else {
                        (real[0], real[1])
                    };
                    let mean = |m: &FeatureMap, c0: usize, k: usize| {
                        let mut s = 0f64;
                        for c in c0..c0 + k {
                            s += m.channel(c).iter().map(|&v| v as f64).sum::<f64>();
                        }
                        s / (k * m.width() * m.height()) as f64
                    };
                    let (sa, sb) = (self.plan.scales[a], self.plan.scales[b]);
                    let mut l = [0f32; 3];
                    for (t, &(c0, k)) in types.iter().enumerate() {
                        let (f0, f1) = (
                            mean(&self.levels[a].raw, c0, k),
                            mean(&self.levels[b].raw, c0, k),
                        );
                        l[t] = (-(f0 / f1).log2() / (sa / sb).log2()) as f32;
                        if !l[t].is_finite() {
                            l[t] = 0.0;
                        }
                    }
                    l
                } else {
                    [0.0; 3]
                }
            }
        };
        Ok(times)
    }

    /// Approximates level `i` from its real scale: each channel is resampled (with the power
    /// law's gain) into a small scratch plane that stays in cache and smoothed from there
    /// straight into the padded level (the same operations as [`approximate`] then
    /// [`smooth_and_pad`], without a full-size intermediate).
    fn approximate_level(&mut self, i: usize, p: &PyramidParams, opts: &PyramidOptions) {
        let shrink = p.chns.shrink;
        let (pt, pl) = (p.pad[0] / shrink, p.pad[1] / shrink);
        let level = crate::cpu::CpuLevel::detect();
        let types = channel_types(p.chns.n_orients);
        let Some(rs) = &self.plan.approx_rs[i] else {
            return;
        };
        let r = self.plan.source[i];
        let (lo, hi) = if r < i {
            self.levels.split_at_mut(i)
        } else {
            self.levels.split_at_mut(r)
        };
        let (src, dst) = if r < i {
            (&lo[r].raw, &mut hi[0].data)
        } else {
            (&hi[0].raw, &mut lo[i].data)
        };
        let (wo, ho) = rs.out_size();
        let nc = src.channels();
        dst.reshape(wo + 2 * pl, ho + 2 * pt, nc);
        let mut max = 0.0f32;
        if self.tmp.len() < wo * ho {
            self.tmp.resize(wo * ho, 0.0);
        }
        if self.row.len() < src.width() + 16 {
            self.row.resize(src.width() + 16, 0.0);
        }
        // The toolbox's smoothing (radius in (0, 1]) in one pass per plane; other radii
        // through a whole resampled plane.
        let fused = p.smooth > 0.0 && p.smooth <= 1.0;
        for (ty, &(c0, k)) in types.iter().enumerate() {
            let ratio = ((self.plan.scales[i] / self.plan.scales[r])
                .powf(-(self.lambdas[ty] as f64))) as f32;
            for c in c0..c0 + k {
                if fused {
                    let m = resample_smooth_pad(
                        level,
                        rs,
                        src.channel(c),
                        ratio,
                        p.smooth,
                        pt,
                        pl,
                        c < 3,
                        opts.level_max,
                        dst.channel_mut(c),
                        &mut self.approx,
                    );
                    max = max.max(m);
                    continue;
                }
                let plane = &mut self.tmp[..wo * ho];
                rs.plane_at(level, src.channel(c), plane, ratio, &mut self.row);
                smooth_pad_plane(
                    level,
                    plane,
                    wo,
                    ho,
                    p.smooth,
                    pt,
                    pl,
                    c < 3,
                    dst.channel_mut(c),
                    &mut self.scratch,
                );
                if opts.level_max {
                    max = max.max(crate::score::quant::max_of(dst.channel(c)));
                }
            }
        }
        self.levels[i].max = if opts.level_max { max } else { f32::INFINITY };
    }
}

/// The channel ranges `(first, count)` of the three types that share a lambda: colour,
/// gradient magnitude, orientation histograms.
pub fn channel_types(n_orients: usize) -> [(usize, usize); 3] {
    [(0, 3), (3, 1), (4, n_orients)]
}

/// Approximates the channels at scale `s_to` from real channels at `s_from` (one level of
/// `chnsPyramid`'s second loop): resample each type with gain `(s_to / s_from)^-lambda`.
#[allow(clippy::too_many_arguments)]
pub fn approximate(
    rs: &Resampler,
    src: &FeatureMap,
    s_from: f64,
    s_to: f64,
    lambdas: [f32; 3],
    n_orients: usize,
    dst: &mut FeatureMap,
    row: &mut Vec<f32>,
) {
    let (wo, ho) = rs.out_size();
    dst.reshape(wo, ho, src.channels());
    for (t, &(c0, k)) in channel_types(n_orients).iter().enumerate() {
        let ratio = ((s_to / s_from).powf(-(lambdas[t] as f64))) as f32;
        rs.map_channels(src, c0, k, dst, c0, ratio, row);
    }
}

/// Smooths every channel of `raw` (triangle of radius `smooth`) and pads it by `pt` cells
/// top and bottom and `pl` left and right (`imPad`): the first `n_replicate` channels
/// replicate their edge, the others are padded with zeros. `tmp` and `scratch` are reused.
#[allow(clippy::too_many_arguments)]
pub fn smooth_and_pad(
    raw: &FeatureMap,
    smooth: f32,
    pt: usize,
    pl: usize,
    n_replicate: usize,
    out: &mut FeatureMap,
    tmp: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
) {
    let (w, h, nc) = (raw.width(), raw.height(), raw.channels());
    let (wp, hp) = (w + 2 * pl, h + 2 * pt);
    out.reshape(wp, hp, nc);
    let _ = tmp;
    let level = crate::cpu::CpuLevel::detect();
    for c in 0..nc {
        smooth_pad_plane(
            level,
            raw.channel(c),
            w,
            h,
            smooth,
            pt,
            pl,
            c < n_replicate,
            out.channel_mut(c),
            scratch,
        );
    }
}

/// One plane of [`smooth_and_pad`]: `src` (`w x h`, tight) smoothed into the interior of the
/// padded `dst` (`(w + 2 pl) x (h + 2 pt)`), its border replicated or zeroed.
#[allow(clippy::too_many_arguments)]
fn smooth_pad_plane(
    level: crate::cpu::CpuLevel,
    src: &[f32],
    w: usize,
    h: usize,
    smooth: f32,
    pt: usize,
    pl: usize,
    replicate: bool,
    dst: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let (wp, hp) = (w + 2 * pl, h + 2 * pt);
    // Smooth straight into the interior of the padded plane, then fill the border.
    conv_tri_strided(
        level,
        src,
        w,
        h,
        smooth,
        &mut dst[pt * wp + pl..],
        wp,
        scratch,
    );
    for y in pt..pt + h {
        let row = &mut dst[y * wp..y * wp + wp];
        let (l, r) = if replicate {
            (row[pl], row[pl + w - 1])
        } else {
            (0.0, 0.0)
        };
        row[..pl].fill(l);
        row[pl + w..].fill(r);
    }
    if replicate {
        let (above, rest) = dst.split_at_mut(pt * wp);
        let first = &rest[..wp];
        for chunk in above.chunks_exact_mut(wp) {
            chunk.copy_from_slice(first);
        }
        let (body, below) = dst.split_at_mut((pt + h) * wp);
        let last = &body[(pt + h - 1) * wp..];
        for chunk in below[..pt * wp].chunks_exact_mut(wp) {
            chunk.copy_from_slice(last);
        }
    } else {
        dst[..pt * wp].fill(0.0);
        dst[(pt + h) * wp..hp * wp].fill(0.0);
    }
}
