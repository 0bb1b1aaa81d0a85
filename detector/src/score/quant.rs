//! Quantised scoring: an optional screen that scores every window with 8-bit arithmetic, so
//! that the exact `f32` score is computed only where it can matter.
//!
//! # What it computes
//! A level's features are quantised to 7 bits, `q = round(F * s_f)` clamped to `0..=127`, with
//! one scale per level (`s_f = 127 / max F`); the model's weights to signed 8 bits,
//! `round(w * s_w)` in `-127..=127` (`s_w = 127 / max |w|`). Four channels share one 32-bit word
//! (channel `4g + j` in byte `j`; a missing channel is 0), so a window is `groups * cells_h *
//! cells_w` word products of four byte products each, summed exactly in `i32`. The screen's
//! score is `sum / (s_f * s_w) + bias`: within the quantisation error of the linear score, not
//! equal to it.
//!
//! [`QuantModel::exact_score`] gives a window's `f32` score from the unquantised weights and
//! features (the dense score up to rounding: the terms summed in another order). The detector (see
//! `crate::detect`) screens with the quantised map and rescores exactly every window whose
//! screened score is above `threshold - margin`, so every score it reports is the linear score (to rounding); what the
//! screen can cost is a window whose exact score is above the threshold but whose screened
//! score fell below `threshold - margin`. That loss is measured on data (`placectl bench
//! detect` prints how many such windows a frame had; docs/benchmarks.md, "The 8-bit screen on
//! PETS", has the AP), not assumed.
//!
//! # Back ends
//! Integer arithmetic, so every back end gives the *same bits*:
//! - scalar: plain loops, the reference;
//! - AVX2 (x86-64): the tiled kernel of [`super::tiled`] with `vpmaddubsw` (unsigned x signed
//!   bytes to pairs summed in `i16`; 7-bit features keep a pair within `2 * 127 * 127 = 32258`,
//!   so it never saturates) and `vpmaddwd` to `i32`: 32 byte products in three instructions;
//! - AVX-512 VNNI (x86-64 with `avx512vnni` + `avx512vl`, checked at run time): `vpdpbusd`, the
//!   four products and the accumulation in one instruction, on 256-bit registers (the 32 of
//!   AVX-512VL allow 6 x 4 register tiles).
//!
//! On other architectures the scalar kernel runs, which is slower than the `f32` SIMD kernels:
//! the screen is then not worth enabling.
//!
//! # Allocation
//! [`QuantModel::assign`] and [`QuantMap::assign`] reuse their buffers (they allocate only to
//! grow); [`score_map_quant`] never allocates.

use super::{PackedModel, ScoreError, tiled};
use crate::cpu::CpuLevel;
use crate::features::FeatureView;

/// Largest quantised feature (7 bits, see the module doc).
pub const FEATURE_MAX: u32 = 127;
/// Largest quantised weight magnitude.
pub const WEIGHT_MAX: i32 = 127;

/// Which kernel [`score_map_quant`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QuantKernel {
    /// Portable loops.
    Scalar,
    /// x86-64 AVX2 (`vpmaddubsw` + `vpmaddwd`).
    Avx2,
    /// x86-64 AVX-512 VNNI on 256-bit registers (`vpdpbusd`).
    Avx512Vnni,
}

impl QuantKernel {
    /// The best kernel for a scorer level: with [`CpuLevel::Avx2Fma`], VNNI when this CPU has
    /// it, else AVX2; otherwise scalar (so `PLACED_CPU=scalar` also forces the scalar screen).
    pub fn for_level(level: CpuLevel) -> QuantKernel {
        if level != CpuLevel::Avx2Fma || !level.is_supported() {
            return QuantKernel::Scalar;
        }
        if QuantKernel::Avx512Vnni.is_supported() {
            QuantKernel::Avx512Vnni
        } else {
            QuantKernel::Avx2
        }
    }

    /// Whether this CPU can run it.
    pub fn is_supported(self) -> bool {
        match self {
            QuantKernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            QuantKernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            QuantKernel::Avx512Vnni => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("avx512vnni")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// `scalar`, `avx2` or `avx512vnni`.
    pub fn name(self) -> &'static str {
        match self {
            QuantKernel::Scalar => "scalar",
            QuantKernel::Avx2 => "avx2",
            QuantKernel::Avx512Vnni => "avx512vnni",
        }
    }
}

/// Byte `j` of a word as an unsigned feature.
fn byte_u(word: u32, j: usize) -> i32 {
    ((word >> (8 * j)) & 0xff) as i32
}

/// Byte `j` of a word as a signed weight.
fn byte_s(word: u32, j: usize) -> i32 {
    ((word >> (8 * j)) as u8 as i8) as i32
}

/// A model's weights quantised for the screen, with its `f32` weights for exact rescoring.
#[derive(Clone, Debug, Default)]
pub struct QuantModel {
    cells_w: usize,
    cells_h: usize,
    channels: usize,
    groups: usize,
    /// `[dx][g * cells_h + dy]`, four signed bytes per word.
    words: Vec<u32>,
    /// Canonical `[c][dy][dx]` weights.
    canon: Vec<f32>,
    /// `1 / s_w`.
    weight_step: f32,
    bias: f32,
}

impl QuantModel {
    /// An empty model (assign one before scoring).
    pub fn new() -> QuantModel {
        QuantModel::default()
    }

    /// Quantises `m`.
    pub fn from_packed(m: &PackedModel) -> QuantModel {
        let mut q = QuantModel::new();
        q.assign(m);
        q
    }

    /// Quantises `m` into this model's buffers (allocating only to grow them).
    pub fn assign(&mut self, m: &PackedModel) {
        let (cw, ch, nc) = (m.cells_w(), m.cells_h(), m.channels());
        let groups = nc.div_ceil(4);
        self.cells_w = cw;
        self.cells_h = ch;
        self.channels = nc;
        self.groups = groups;
        self.bias = m.bias();
        self.canon.clear();
        self.canon.resize(nc * ch * cw, 0.0);
        let mut max = 0.0f32;
        for c in 0..nc {
            for dy in 0..ch {
                for dx in 0..cw {
                    let w = m.weight(c, dy, dx);
                    self.canon[(c * ch + dy) * cw + dx] = w;
                    max = max.max(w.abs());
                }
            }
        }
        let scale = if max > 0.0 {
            WEIGHT_MAX as f32 / max
        } else {
            1.0
        };
        self.weight_step = 1.0 / scale;
        let terms = groups * ch;
        self.words.clear();
        self.words.resize(cw * terms, 0);
        for g in 0..groups {
            for dy in 0..ch {
                for dx in 0..cw {
                    let mut word = 0u32;
                    for j in 0..4 {
                        let c = 4 * g + j;
                        if c < nc {
                            let q = (self.canon[(c * ch + dy) * cw + dx] * scale)
                                .round()
                                .clamp(-WEIGHT_MAX as f32, WEIGHT_MAX as f32)
                                as i32;
                            word |= ((q as i8) as u8 as u32) << (8 * j);
                        }
                    }
                    self.words[dx * terms + g * ch + dy] = word;
                }
            }
        }
    }

    /// Window width in cells.
    pub fn cells_w(&self) -> usize {
        self.cells_w
    }

    /// Window height in cells.
    pub fn cells_h(&self) -> usize {
        self.cells_h
    }

    /// The `f32` score of the window whose top-left cell is `(row, col)`, from the unquantised
    /// weights and features: the linear model's score up to rounding (the terms are summed in
    /// interleaved partial sums, not in the dense kernels' order; see the tests for the
    /// bound). AVX2 + FMA when the CPU has them, else portable. The window must lie inside `view`, whose channels must be the model's.
    pub fn exact_score(&self, view: &FeatureView<'_>, col: usize, row: usize) -> f32 {
        debug_assert!(view.channels == self.channels && col + self.cells_w <= view.width);
        debug_assert!(row + self.cells_h <= view.height);
        #[cfg(target_arch = "x86_64")]
        if CpuLevel::Avx2Fma.is_supported() {
            // SAFETY: AVX2 and FMA were detected at run time; the caller keeps the window
            // inside the view (the slices below are bounds-checked all the same).
            return unsafe { x86::exact_score_avx2(self, view, col, row) };
        }
        exact_score_body(self, view, col, row)
    }
}

/// Partial sums of [`QuantModel::exact_score`].
const EXACT_LANES: usize = 16;

/// [`QuantModel::exact_score`]'s portable arithmetic: term `i` of each window row goes to
/// partial sum `i % 16` (unfused multiply and add), the partial sums are added pairwise, then
/// the bias.
#[inline(always)]
fn exact_score_body(m: &QuantModel, view: &FeatureView<'_>, col: usize, row: usize) -> f32 {
    let (cw, ch) = (m.cells_w, m.cells_h);
    let mut lanes = [0.0f32; EXACT_LANES];
    for c in 0..m.channels {
        for dy in 0..ch {
            let f = &view.data[c * view.plane + (row + dy) * view.stride + col..][..cw];
            let w = &m.canon[(c * ch + dy) * cw..][..cw];
            let mut fc = f.chunks_exact(EXACT_LANES);
            let mut wc = w.chunks_exact(EXACT_LANES);
            for (f, w) in (&mut fc).zip(&mut wc) {
                for k in 0..EXACT_LANES {
                    lanes[k] += w[k] * f[k];
                }
            }
            for (k, (&f, &w)) in fc.remainder().iter().zip(wc.remainder()).enumerate() {
                lanes[k] += w * f;
            }
        }
    }
    let mut n = EXACT_LANES;
    while n > 1 {
        n /= 2;
        for k in 0..n {
            lanes[k] += lanes[k + n];
        }
    }
    m.bias + lanes[0]
}

/// A level's features quantised for the screen: `[g][y][x]` words, four channels each.
#[derive(Clone, Debug, Default)]
pub struct QuantMap {
    data: Vec<u32>,
    width: usize,
    height: usize,
    channels: usize,
    groups: usize,
    /// `1 / s_f`.
    step: f32,
}

impl QuantMap {
    /// An empty map.
    pub fn new() -> QuantMap {
        QuantMap::default()
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Quantises `view` into this map's buffer (allocating only to grow it), its scale set by
    /// the view's largest element. NaN and negative features quantise to 0.
    pub fn assign(&mut self, view: &FeatureView<'_>) -> Result<(), ScoreError> {
        self.assign_bounded(view, None)
    }

    /// As [`QuantMap::assign`], with the view's largest element given (`Some(max)`, e.g. a
    /// pyramid level's `max`): one pass over the features instead of two. A `max` below some
    /// element only clamps those elements to 127 (the screen is then less accurate there).
    pub fn assign_bounded(
        &mut self,
        view: &FeatureView<'_>,
        max: Option<f32>,
    ) -> Result<(), ScoreError> {
        view.check()?;
        let (w, h, nc) = (view.width, view.height, view.channels);
        let groups = nc.div_ceil(4);
        self.width = w;
        self.height = h;
        self.channels = nc;
        self.groups = groups;
        let row = |c: usize, y: usize| &view.data[c * view.plane + y * view.stride..][..w];
        let max = max.unwrap_or_else(|| {
            let mut lanes = [0.0f32; 8];
            for c in 0..nc {
                for y in 0..h {
                    max_into(&mut lanes, row(c, y));
                }
            }
            lanes.iter().fold(0.0f32, |m, &x| m.max(x))
        });
        let scale = if max > 0.0 && max.is_finite() {
            FEATURE_MAX as f32 / max
        } else {
            1.0
        };
        self.step = 1.0 / scale;
        self.data.resize(groups * h * w, 0);
        let avx2 = QuantKernel::Avx2.is_supported();
        for g in 0..groups {
            for y in 0..h {
                let rows: [Option<&[f32]>; 4] =
                    std::array::from_fn(|j| (4 * g + j < nc).then(|| row(4 * g + j, y)));
                let out = &mut self.data[(g * h + y) * w..][..w];
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: AVX2 was detected at run time.
                    unsafe { x86::quantise_row_avx2(out, rows, scale) };
                    continue;
                }
                let _ = avx2;
                quantise_row(out, rows, scale);
            }
        }
        Ok(())
    }
}

/// The largest element of `data`, or 0 if none is positive (NaN is never larger).
pub fn max_of(data: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    max_into(&mut lanes, data);
    lanes.iter().fold(0.0f32, |m, &x| m.max(x))
}

/// Folds the largest element of `row` into `lanes` (8 running maxima, so the loop
/// vectorises; NaN is never larger).
fn max_into(lanes: &mut [f32; 8], row: &[f32]) {
    let mut chunks = row.chunks_exact(8);
    for ch in &mut chunks {
        for (m, &f) in lanes.iter_mut().zip(ch) {
            *m = if f > *m { f } else { *m };
        }
    }
    for (m, &f) in lanes.iter_mut().zip(chunks.remainder()) {
        *m = if f > *m { f } else { *m };
    }
}

/// One feature as 7 bits: `round(f * scale)` within `0..=127`; NaN and negatives give 0.
#[inline(always)]
fn quantise_one(f: f32, scale: f32) -> u32 {
    // `max` returns the non-NaN operand, so NaN becomes 0, and `min` caps at 127.
    let v = (f * scale + 0.5).max(0.0).min(FEATURE_MAX as f32);
    // SAFETY: `v` is finite and in 0..=127, so it truncates to an i32 in range (the unchecked
    // conversion is what lets the loop vectorise).
    (unsafe { v.to_int_unchecked::<i32>() }) as u32
}

/// Packs one row of up to four channels (`None`: a missing channel, 0) into words.
#[inline(always)]
fn quantise_row(out: &mut [u32], rows: [Option<&[f32]>; 4], scale: f32) {
    match rows {
        [Some(a), Some(b), Some(c), Some(d)] => {
            for (x, o) in out.iter_mut().enumerate() {
                *o = quantise_one(a[x], scale)
                    | quantise_one(b[x], scale) << 8
                    | quantise_one(c[x], scale) << 16
                    | quantise_one(d[x], scale) << 24;
            }
        }
        _ => {
            out.fill(0);
            for (j, r) in rows.iter().enumerate() {
                if let Some(r) = r {
                    for (o, &f) in out.iter_mut().zip(r.iter()) {
                        *o |= quantise_one(f, scale) << (8 * j);
                    }
                }
            }
        }
    }
}

/// Screens every window position of `map` with `model` into `out[..out_w * out_h]` (row-major)
/// and returns `(out_w, out_h)`: the quantised score of the module doc. Validates the sizes and
/// never allocates. Every kernel gives the same bits.
pub fn score_map_quant(
    kernel: QuantKernel,
    map: &QuantMap,
    model: &QuantModel,
    out: &mut [f32],
) -> Result<(usize, usize), ScoreError> {
    if map.channels != model.channels {
        return Err(ScoreError::ChannelMismatch {
            map: map.channels,
            model: model.channels,
        });
    }
    if map.width < model.cells_w || map.height < model.cells_h || model.cells_w == 0 {
        return Err(ScoreError::MapTooSmall {
            map_w: map.width,
            map_h: map.height,
            window_w: model.cells_w,
            window_h: model.cells_h,
        });
    }
    let (out_w, out_h) = (
        map.width - model.cells_w + 1,
        map.height - model.cells_h + 1,
    );
    let needed = out_w * out_h;
    if out.len() < needed {
        return Err(ScoreError::OutputTooShort {
            needed,
            got: out.len(),
            out_w,
            out_h,
        });
    }
    let out = &mut out[..needed];
    let kernel = if kernel.is_supported() {
        kernel
    } else {
        QuantKernel::Scalar
    };
    match kernel {
        #[cfg(target_arch = "x86_64")]
        QuantKernel::Avx2 | QuantKernel::Avx512Vnni if out_w >= 8 => {
            let g = tiled::Geometry::from_parts(
                &map.data,
                map.width,
                map.width * map.height,
                map.groups,
                (model.cells_w, model.cells_h),
                &model.words,
                0.0,
                out,
                (out_w, out_h),
            );
            // SAFETY: the CPU has the kernel's features (checked above); `g` describes a map
            // of `groups` planes of `width x height` words and the model's packed words, both
            // complete (built by `assign`), an output of `out_w * out_h`, and out_w >= 8.
            unsafe {
                if kernel == QuantKernel::Avx2 {
                    x86::score_avx2(&g)
                } else {
                    x86::score_vnni(&g)
                }
            }
        }
        _ => scalar(map, model, out, out_w),
    }
    // The integer sums (already converted to f32, rounding to nearest) to scores: the same
    // arithmetic for every kernel.
    let step = map.step * model.weight_step;
    for o in out.iter_mut() {
        *o = *o * step + model.bias;
    }
    Ok((out_w, out_h))
}

/// The reference kernel: every window's exact integer sum, converted to `f32`.
fn scalar(map: &QuantMap, model: &QuantModel, out: &mut [f32], out_w: usize) {
    let (cw, ch, w, h) = (model.cells_w, model.cells_h, map.width, map.height);
    let terms = model.groups * ch;
    for (r, orow) in out.chunks_exact_mut(out_w).enumerate() {
        for (x, o) in orow.iter_mut().enumerate() {
            let mut acc = 0i32;
            for g in 0..model.groups {
                for dy in 0..ch {
                    let frow = &map.data[(g * h + r + dy) * w + x..][..cw];
                    for (dx, &f) in frow.iter().enumerate() {
                        let wd = model.words[dx * terms + g * ch + dy];
                        for j in 0..4 {
                            acc += byte_u(f, j) * byte_s(wd, j);
                        }
                    }
                }
            }
            *o = acc as f32;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The two x86-64 screens: the tiled kernel of [`super::tiled`] over `i32` lanes of packed
    //! byte words.
    use std::arch::x86_64::{
        __m256i, _mm256_add_epi32, _mm256_cvtepi32_ps, _mm256_dpbusd_epi32, _mm256_loadu_ps,
        _mm256_loadu_si256, _mm256_madd_epi16, _mm256_maddubs_epi16, _mm256_set1_epi16,
        _mm256_set1_epi32, _mm256_storeu_ps,
    };

    use super::tiled::{self, Geometry, Lanes};

    /// Eight `i32` sums; AVX2 (`vpmaddubsw` + `vpmaddwd` + `vpaddd`).
    #[derive(Clone, Copy)]
    pub(super) struct Avx2Q(__m256i);

    /// Eight `i32` sums; AVX-512 VNNI (`vpdpbusd`).
    #[derive(Clone, Copy)]
    pub(super) struct VnniQ(__m256i);

    macro_rules! common {
        () => {
            #[inline(always)]
            unsafe fn splat(x: f32) -> Self {
                // SAFETY: the caller guarantees AVX2.
                Self(unsafe { _mm256_set1_epi32(x as i32) })
            }

            #[inline(always)]
            unsafe fn load(p: *const u32) -> Self {
                // SAFETY: the caller guarantees AVX2 and that p..p + 8 is readable.
                Self(unsafe { _mm256_loadu_si256(p.cast()) })
            }

            #[inline(always)]
            unsafe fn broadcast(p: *const u32) -> Self {
                // SAFETY: the caller guarantees AVX2 and that *p is readable.
                Self(unsafe { _mm256_set1_epi32(*p as i32) })
            }

            #[inline(always)]
            unsafe fn store(self, p: *mut f32) {
                // SAFETY: the caller guarantees AVX2 and that p..p + 8 is writable.
                unsafe { _mm256_storeu_ps(p, _mm256_cvtepi32_ps(self.0)) }
            }
        };
    }

    impl Lanes for Avx2Q {
        type Elem = u32;
        const N: usize = 8;
        // 8 accumulators, 2 feature vectors, the weight, the ones and the products: 14 of 16.
        const ROWS: usize = 4;
        const COLS: usize = 2;
        common!();

        #[inline(always)]
        unsafe fn mul_add(self, w: Self, f: Self) -> Self {
            // SAFETY: the caller guarantees AVX2. Features are unsigned (<= 127), weights
            // signed: each i16 pair sum is within +-32258, so vpmaddubsw does not saturate.
            unsafe {
                let pairs = _mm256_maddubs_epi16(f.0, w.0);
                Self(_mm256_add_epi32(
                    self.0,
                    _mm256_madd_epi16(pairs, _mm256_set1_epi16(1)),
                ))
            }
        }

        unsafe fn tile(rows: usize, cols: usize, g: &Geometry<u32>, r0: usize, x0: usize) {
            match (rows, cols) {
                // SAFETY (every arm): forwarded from the caller (AVX2, `tile`'s contract).
                (1, 1) => unsafe { tile_avx2::<1, 1>(g, r0, x0) },
                (1, 2) => unsafe { tile_avx2::<1, 2>(g, r0, x0) },
                (2, 1) => unsafe { tile_avx2::<2, 1>(g, r0, x0) },
                (2, 2) => unsafe { tile_avx2::<2, 2>(g, r0, x0) },
                (3, 1) => unsafe { tile_avx2::<3, 1>(g, r0, x0) },
                (3, 2) => unsafe { tile_avx2::<3, 2>(g, r0, x0) },
                (4, 1) => unsafe { tile_avx2::<4, 1>(g, r0, x0) },
                (4, 2) => unsafe { tile_avx2::<4, 2>(g, r0, x0) },
                _ => unreachable!("AVX2 screen tile of {rows} x {cols} vectors"),
            }
        }
    }

    impl Lanes for VnniQ {
        type Elem = u32;
        const N: usize = 8;
        // 24 accumulators, 4 feature vectors and the weight: 29 of AVX-512VL's 32 registers.
        const ROWS: usize = 6;
        const COLS: usize = 4;
        common!();

        #[inline(always)]
        unsafe fn mul_add(self, w: Self, f: Self) -> Self {
            // SAFETY: the caller guarantees AVX-512 VNNI + VL. Unsigned features, signed weights.
            Self(unsafe { _mm256_dpbusd_epi32(self.0, f.0, w.0) })
        }

        unsafe fn tile(rows: usize, cols: usize, g: &Geometry<u32>, r0: usize, x0: usize) {
            macro_rules! table {
                ($($r:literal $k:literal),*) => {
                    match (rows, cols) {
                        // SAFETY: forwarded from the caller (VNNI, `tile`'s contract).
                        $(($r, $k) => unsafe { tile_vnni::<$r, $k>(g, r0, x0) },)*
                        _ => unreachable!("VNNI screen tile of {rows} x {cols} vectors"),
                    }
                };
            }
            table!(
                1 1, 1 2, 1 3, 1 4, 2 1, 2 2, 2 3, 2 4, 3 1, 3 2, 3 3, 3 4,
                4 1, 4 2, 4 3, 4 4, 5 1, 5 2, 5 3, 5 4, 6 1, 6 2, 6 3, 6 4
            );
        }
    }

    /// [`tiled::tile`] compiled with AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2; the arguments must satisfy [`tiled::tile`]'s contract.
    #[target_feature(enable = "avx2")]
    unsafe fn tile_avx2<const R: usize, const K: usize>(g: &Geometry<u32>, r0: usize, x0: usize) {
        // SAFETY: forwarded from the caller; this function enables the features needed.
        unsafe { tiled::tile::<Avx2Q, R, K>(g, r0, x0) }
    }

    /// [`tiled::tile`] compiled with AVX-512 VNNI + VL.
    ///
    /// # Safety
    /// The CPU must support AVX2, AVX-512 VNNI and VL; the arguments must satisfy
    /// [`tiled::tile`]'s contract.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    unsafe fn tile_vnni<const R: usize, const K: usize>(g: &Geometry<u32>, r0: usize, x0: usize) {
        // SAFETY: forwarded from the caller; this function enables the features needed.
        unsafe { tiled::tile::<VnniQ, R, K>(g, r0, x0) }
    }

    /// [`super::QuantModel::exact_score`] with AVX2 + FMA: each window row's terms in chunks of
    /// 8 fused multiply-adds into four rotating accumulators (independent chains), the last
    /// `cells_w % 8` terms unfused into a scalar sum; the accumulators added pairwise, then the
    /// bias. Agrees with [`super::exact_score_body`] to rounding (tested).
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA; the window must lie inside `view` (which must be
    /// valid) and its channels must be the model's.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn exact_score_avx2(
        m: &super::QuantModel,
        view: &crate::features::FeatureView<'_>,
        col: usize,
        row: usize,
    ) -> f32 {
        use std::arch::x86_64::{
            _mm_add_ps, _mm_cvtss_f32, _mm_hadd_ps, _mm256_add_ps, _mm256_castps256_ps128,
            _mm256_extractf128_ps, _mm256_fmadd_ps, _mm256_setzero_ps,
        };
        let (cw, ch) = (m.cells_w, m.cells_h);
        let n8 = cw / 8 * 8;
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut k = 0;
        let mut tail = 0.0f32;
        for c in 0..m.channels {
            for dy in 0..ch {
                let f = &view.data[c * view.plane + (row + dy) * view.stride + col..][..cw];
                let w = &m.canon[(c * ch + dy) * cw..][..cw];
                let mut x = 0;
                while x < n8 {
                    // SAFETY: x + 8 <= cw, and both slices are cw long.
                    unsafe {
                        let (fv, wv) = (
                            _mm256_loadu_ps(f.as_ptr().add(x)),
                            _mm256_loadu_ps(w.as_ptr().add(x)),
                        );
                        acc[k] = _mm256_fmadd_ps(wv, fv, acc[k]);
                    }
                    k = (k + 1) & 3;
                    x += 8;
                }
                for x in n8..cw {
                    tail += w[x] * f[x];
                }
            }
        }
        let s = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
        let q = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps::<1>(s));
        let q = _mm_hadd_ps(q, q);
        let q = _mm_hadd_ps(q, q);
        m.bias + (_mm_cvtss_f32(q) + tail)
    }

    /// [`super::quantise_row`] compiled with AVX2 (the same arithmetic, so the same words).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn quantise_row_avx2(out: &mut [u32], rows: [Option<&[f32]>; 4], scale: f32) {
        super::quantise_row(out, rows, scale)
    }

    /// The AVX2 screen over a whole map.
    ///
    /// # Safety
    /// The CPU must support AVX2; `g` must describe a complete map, model and output, with
    /// `out_w >= 8`.
    pub(super) unsafe fn score_avx2(g: &Geometry<u32>) {
        // SAFETY: forwarded from the caller.
        unsafe { tiled::drive::<Avx2Q>(g) }
    }

    /// The VNNI screen over a whole map.
    ///
    /// # Safety
    /// The CPU must support AVX2, AVX-512 VNNI and VL; `g` as for [`score_avx2`].
    pub(super) unsafe fn score_vnni(g: &Geometry<u32>) {
        // SAFETY: forwarded from the caller.
        unsafe { tiled::drive::<VnniQ>(g) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::score::tests::{Map, Rng};
    use crate::score::{pack, score_map};
    use proptest::prelude::*;

    /// A random map (features in `[0, 2)`, padded rows and planes, padding NaN) and a random
    /// model.
    struct Case {
        map: Map,
        model: PackedModel,
    }

    impl Case {
        fn new(w: usize, h: usize, nc: usize, cw: usize, ch: usize, seed: u64) -> Case {
            let map = Map::random(w, h, nc, 3, 5, 0, true, seed);
            let mut st = Rng(seed ^ 0x5eed);
            let weights: Vec<f32> = (0..nc * cw * ch).map(|_| st.uniform(-0.1, 0.1)).collect();
            let model = pack(cw, ch, nc, &weights, st.uniform(-1.0, 1.0)).unwrap();
            Case { map, model }
        }

        fn view(&self) -> FeatureView<'_> {
            self.map.view()
        }
    }

    fn kernels() -> Vec<QuantKernel> {
        [
            QuantKernel::Scalar,
            QuantKernel::Avx2,
            QuantKernel::Avx512Vnni,
        ]
        .into_iter()
        .filter(|k| k.is_supported())
        .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(miri) { 1 } else { 48 }))]

        /// Every kernel gives the scalar kernel's bits, on odd sizes and channel counts that
        /// leave bytes of the last word empty; the screen is within its quantisation bound of
        /// the exact score; the exact rescoring is the scalar dense reference's bits.
        #[test]
        fn kernels_agree_and_the_screen_is_within_its_bound(
            cw in 1usize..9, ch in 1usize..12, nc in 1usize..11,
            extra_w in 0usize..40, extra_h in 0usize..9, seed in any::<u64>(),
        ) {
            let c = Case::new(cw + extra_w, ch + extra_h, nc, cw, ch, seed);
            let view = c.view();
            let mut qm = QuantMap::new();
            qm.assign(&view).unwrap();
            let q = QuantModel::from_packed(&c.model);
            let (ow, oh) = (c.map.width - cw + 1, c.map.height - ch + 1);
            let mut reference = vec![0.0f32; ow * oh];
            score_map_quant(QuantKernel::Scalar, &qm, &q, &mut reference).unwrap();
            for k in kernels() {
                let mut out = vec![f32::NAN; ow * oh + 3];
                prop_assert_eq!(score_map_quant(k, &qm, &q, &mut out).unwrap(), (ow, oh));
                for (i, (a, b)) in out.iter().zip(&reference).enumerate() {
                    prop_assert_eq!(a.to_bits(), b.to_bits(), "{} at {}: {} vs {}", k.name(), i, a, b);
                }
                prop_assert!(out[ow * oh..].iter().all(|x| x.is_nan()), "wrote past the map");
            }
            let mut dense = vec![0.0f32; ow * oh];
            score_map(CpuLevel::Scalar, &view, &c.model, &mut dense).unwrap();
            // Bound: sum over terms of (|qw| * 0.5 + qf * 0.5 + 0.25) / (s_w * s_f).
            let step = qm.step * q.weight_step;
            let terms = (q.groups * ch) as f64;
            for r in 0..oh {
                for x in 0..ow {
                    let exact = q.exact_score(&view, x, r);
                    // The portable twin and the dense reference agree to rounding in a sum
                    // of magnitude sum |w * F|.
                    let portable = exact_score_body(&q, &view, x, r);
                    let mut magnitude = q.bias.abs() as f64;
                    for ci in 0..nc {
                        for dy in 0..ch {
                            for dx in 0..cw {
                                magnitude += (c.model.weight(ci, dy, dx)
                                    * view.get(ci, r + dy, x + dx)).abs() as f64;
                            }
                        }
                    }
                    for other in [dense[r * ow + x], portable] {
                        prop_assert!(
                            ((exact - other) as f64).abs() <= 1e-5 * magnitude + 1e-6,
                            "exact {} against {}", exact, other
                        );
                    }
                    let mut bound = 0.0f64;
                    for g in 0..q.groups {
                        for dy in 0..ch {
                            for dx in 0..cw {
                                let f = qm.data[(g * c.map.height + r + dy) * c.map.width + x + dx];
                                let w = q.words[dx * q.groups * ch + g * ch + dy];
                                for j in 0..4 {
                                    bound += 0.5 * byte_s(w, j).abs() as f64
                                        + 0.5 * byte_u(f, j) as f64 + 0.25;
                                }
                            }
                        }
                    }
                    bound *= step as f64;
                    let screened = reference[r * ow + x] as f64;
                    let slack = 1e-4 * (1.0 + exact.abs() as f64) + 1e-6 * terms;
                    prop_assert!(
                        (screened - exact as f64).abs() <= bound + slack,
                        "({}, {}): screened {} exact {} bound {}", x, r, screened, exact, bound
                    );
                }
            }
        }
    }

    #[test]
    fn quantising_rounds_clamps_and_has_a_simd_twin() {
        // 5 channels: one full group and one with a single channel.
        let w = 37;
        let mut st = Rng(3);
        let mut data: Vec<f32> = (0..5 * w).map(|_| st.uniform(-0.5, 3.0)).collect();
        data[3] = f32::NAN;
        data[w + 4] = 10.0; // the level's maximum: quantises to exactly 127
        let view = FeatureView {
            data: &data,
            width: w,
            height: 1,
            channels: 5,
            stride: w,
            plane: w,
        };
        let mut q = QuantMap::new();
        q.assign(&view).unwrap();
        let scale = 127.0 / 10.0;
        assert!((q.step - 1.0 / scale).abs() < 1e-9);
        for x in 0..w {
            for c in 0..5 {
                let (g, j) = (c / 4, c % 4);
                let got = byte_u(q.data[g * w + x], j) as u32;
                let f = data[c * w + x];
                let want = if f.is_nan() || f <= 0.0 {
                    0
                } else {
                    ((f * scale).round() as u32).min(127)
                };
                assert_eq!(got, want, "channel {c} x {x}: {f}");
            }
            assert_eq!(q.data[w + x] >> 8, 0, "bytes of missing channels are 0");
        }
        assert_eq!(byte_u(q.data[4], 1), 127);
        // The AVX2 build of the row packer gives the portable one's words.
        #[cfg(target_arch = "x86_64")]
        if QuantKernel::Avx2.is_supported() {
            for n in [1, 2, 3, 4] {
                let rows: [Option<&[f32]>; 4] =
                    std::array::from_fn(|j| (j < n).then(|| &data[j * w..(j + 1) * w]));
                let (mut a, mut b) = (vec![7u32; w], vec![9u32; w]);
                quantise_row(&mut a, rows, scale);
                // SAFETY: AVX2 was detected.
                unsafe { x86::quantise_row_avx2(&mut b, rows, scale) };
                assert_eq!(a, b, "{n} channels");
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let c = Case::new(20, 12, 10, 4, 8, 7);
        let mut qm = QuantMap::new();
        qm.assign(&c.view()).unwrap();
        let q = QuantModel::from_packed(&c.model);
        let mut out = vec![0.0; 17 * 5];
        assert!(matches!(
            score_map_quant(QuantKernel::Scalar, &qm, &q, &mut out[..10]),
            Err(ScoreError::OutputTooShort { .. })
        ));
        let other = Case::new(20, 12, 3, 4, 8, 7);
        let q3 = QuantModel::from_packed(&other.model);
        assert!(matches!(
            score_map_quant(QuantKernel::Scalar, &qm, &q3, &mut out),
            Err(ScoreError::ChannelMismatch { .. })
        ));
        let tall = Case::new(20, 30, 10, 4, 20, 7);
        let qt = QuantModel::from_packed(&tall.model);
        assert!(matches!(
            score_map_quant(QuantKernel::Scalar, &qm, &qt, &mut out),
            Err(ScoreError::MapTooSmall { .. })
        ));
        let mut v = c.view();
        v.data = &v.data[..100];
        assert!(matches!(qm.assign(&v), Err(ScoreError::InvalidView { .. })));
        // An all-zero map and model quantise without dividing by zero.
        let zero = vec![0.0f32; 3 * 16 * 16];
        let zv = FeatureView {
            data: &zero,
            width: 16,
            height: 16,
            channels: 3,
            stride: 16,
            plane: 256,
        };
        let mut qz = QuantMap::new();
        qz.assign(&zv).unwrap();
        let m = QuantModel::from_packed(&pack(4, 4, 3, &[0.0; 48], 0.5).unwrap());
        let mut o = vec![0.0; 13 * 13];
        score_map_quant(QuantKernel::for_level(CpuLevel::detect()), &qz, &m, &mut o).unwrap();
        assert!(o.iter().all(|&s| s == 0.5));
    }
}
