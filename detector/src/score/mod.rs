//! Dense sliding-window linear scoring: the detector's hot loop.
//!
//! # What it computes
//! A linear model is a window of `cells_w x cells_h` cells over `channels` feature channels, with
//! one weight per (channel, cell) and a bias. For a planar feature map `F` (see
//! [`crate::features`]) the score at output row `r` and column `x` is
//!
//! ```text
//! score(r, x) = bias + sum_{c < channels} sum_{dy < cells_h} sum_{dx < cells_w}
//!                      w[c][dy][dx] * F(c, r + dy, x + dx)
//! ```
//!
//! for `r in 0..=height - cells_h` and `x in 0..=width - cells_w`. [`score_map`] writes all of
//! them, row-major with row stride `out_w`; [`score_map_above`] keeps only those above a
//! threshold. The canonical weight order is `[c][dy][dx]`, i.e. index
//! `(c * cells_h + dy) * cells_w + dx`, the order [`PackedModel::pack`] takes and
//! [`PackedModel::weights`] gives back.
//!
//! # Back ends
//! Every entry point takes a [`CpuLevel`] (memchr / rav1e style: the caller decides, tests force
//! any level). A level the CPU does not have falls back to [`CpuLevel::Scalar`].
//! - `scalar`: portable Rust loops, the reference every other level is tested against.
//! - `avx2` (x86-64, AVX2 + FMA, checked at run time): the register-tiled kernel below, 8 lanes.
//! - `neon` (aarch64 only, NEON is always present): the same kernel, 4 lanes.
//!
//! The two SIMD back ends share one loop body, `tiled`, generic over a small vector trait
//! (`tiled::Lanes`); each back end only supplies the handful of intrinsics and a table that
//! instantiates the tile shapes with its target features enabled.
//!
//! # The tiled algorithm
//! Vectorised over output columns (`L` lanes), register-tiled over `R` output rows by `K`
//! vectors of columns (AVX2: `R = 6`, `K = 2`, 8 lanes: 12 accumulators, 2 feature vectors and
//! 1 broadcast weight of the 16 `ymm` registers; NEON: `4 x 4`, 4 lanes). The window's terms are
//! walked as one flat sequence `t = c * cells_h + dy`; at step `t` output row `r` of the tile
//! takes its term `t - r`, and all rows whose term lies in the same channel read the same input
//! row, so one loaded feature vector feeds up to `R` rows:
//!
//! ```text
//! for each band of R output rows r0.. (bands of equal height within one, R <= cells_h):
//!   for each block of K vectors of output columns x0.. (the last block narrower, shifted):
//!     acc[R][K] = bias
//!     for t in 0..channels * cells_h + R - 1:     // c = t / cells_h, m = t % cells_h
//!       rows 0..=m  (term t - r in channel c):     input row (c,   r0 + m)
//!       rows m+1..R (term t - r in channel c - 1): input row (c-1, r0 + m + cells_h)
//!       (rows whose term t - r is outside 0..channels * cells_h are idle)
//!       for dx in 0..cells_w:
//!         v[k] = load F(row, x0 + dx + k*L ..)     // K unaligned loads per input row used
//!         for each busy row r:
//!           b = broadcast packed[dx][t - r]        // adjacent weights, see PackedModel
//!           for k: acc[r][k] += b * v[k]           // K fused multiply-adds
//!     store acc
//! ```
//!
//! In the steady state (`m >= R - 1`, all rows on one input row) a step issues `K + R` loads per
//! `R * K` FMAs (8 per 12 on AVX2). Which rows are busy, and on which of the two input rows, is
//! a compile-time constant in every instantiation of the step (the tile is a loop over phases,
//! see `tiled::tile`), so the accumulators stay in registers throughout; only the first and
//! last `R - 1` steps of a whole tile have idle rows.
//!
//! Column tails: when fewer than `K * L` columns remain, the last block is narrowed to the
//! fewest vectors that cover them and shifted left so that it ends exactly at `out_w`,
//! recomputing a few columns (bit-identically: every column's terms are added in the same order
//! whatever the tile shape). Maps narrower than one vector (`out_w < L`) use the scalar kernel.
//! No kernel ever reads outside the feature slice or writes outside `out[..out_w * out_h]`.
//!
//! # Accuracy
//! Every back end adds the terms of one score in the same order: the bias, then `c`, `dy`, `dx`
//! ascending. The SIMD kernels fuse each multiply-add (one rounding instead of two), so they
//! differ from the scalar reference by rounding only. The tests accept
//! `|simd - scalar| <= 1e-5 * sum |w * F| + 1e-6` (the sum over the window's terms), which is a
//! relative bound on the magnitude of what was added, not on the possibly cancelled result.
//!
//! # Allocation
//! [`score_map`] and [`score_map_above`] never allocate (the latter only grows the caller's
//! candidate vector when it is out of capacity); scratch lives in caller buffers or on the stack.

use std::fmt;

use crate::cpu::CpuLevel;
use crate::features::FeatureView;

pub mod peak;
pub mod quant;
mod scalar;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "aarch64")]
mod neon;

/// Why a model could not be packed or a map could not be scored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScoreError {
    /// The model has a zero dimension; every dimension must be at least 1.
    #[error("model has a zero dimension: {cells_w} x {cells_h} cells x {channels} channels")]
    ZeroDimension {
        /// Window width in cells.
        cells_w: usize,
        /// Window height in cells.
        cells_h: usize,
        /// Channels.
        channels: usize,
    },
    /// `cells_w * cells_h * channels` does not fit in memory.
    #[error("model of {cells_w} x {cells_h} cells x {channels} channels is too large")]
    ModelTooLarge {
        /// Window width in cells.
        cells_w: usize,
        /// Window height in cells.
        cells_h: usize,
        /// Channels.
        channels: usize,
    },
    /// The weight slice's length is not `cells_w * cells_h * channels`.
    #[error("expected {expected} weights ([c][dy][dx] order), got {got}")]
    WeightCount {
        /// `cells_w * cells_h * channels`.
        expected: usize,
        /// The slice's length.
        got: usize,
    },
    /// A weight is NaN or infinite (canonical index, `(c * cells_h + dy) * cells_w + dx`).
    #[error("weight {index} is not finite ({value})")]
    NonFiniteWeight {
        /// Canonical index of the first offending weight.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// The bias is NaN or infinite.
    #[error("bias is not finite ({0})")]
    NonFiniteBias(f32),
    /// The feature view's fields do not fit its slice (see [`FeatureView::is_valid`]).
    #[error(
        "invalid feature view: {width} x {height} x {channels}, stride {stride}, plane {plane}, \
         but only {len} elements"
    )]
    InvalidView {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// Channels.
        channels: usize,
        /// Row stride.
        stride: usize,
        /// Plane stride.
        plane: usize,
        /// Length of the view's slice.
        len: usize,
    },
    /// The map and the model have different channel counts.
    #[error("feature map has {map} channels but the model expects {model}")]
    ChannelMismatch {
        /// Channels in the map.
        map: usize,
        /// Channels in the model.
        model: usize,
    },
    /// The map is narrower or shorter than the window, so there is no position to score.
    #[error(
        "feature map of {map_w} x {map_h} cells is smaller than the {window_w} x {window_h} window"
    )]
    MapTooSmall {
        /// Map width in cells.
        map_w: usize,
        /// Map height in cells.
        map_h: usize,
        /// Window width in cells.
        window_w: usize,
        /// Window height in cells.
        window_h: usize,
    },
    /// The output buffer is shorter than `out_w * out_h`.
    #[error("output buffer holds {got} scores but {needed} are needed ({out_w} x {out_h})")]
    OutputTooShort {
        /// `out_w * out_h`.
        needed: usize,
        /// The buffer's length.
        got: usize,
        /// Output columns.
        out_w: usize,
        /// Output rows.
        out_h: usize,
    },
}

impl FeatureView<'_> {
    /// `Ok` if [`FeatureView::is_valid`], else [`ScoreError::InvalidView`] naming its fields.
    pub fn check(&self) -> Result<(), ScoreError> {
        if self.is_valid() {
            return Ok(());
        }
        Err(ScoreError::InvalidView {
            width: self.width,
            height: self.height,
            channels: self.channels,
            stride: self.stride,
            plane: self.plane,
            len: self.data.len(),
        })
    }
}

/// Floats per 64-byte block of packed storage.
const BLOCK: usize = 16;

/// One cache line of weights; a `Vec` of these is 64-byte aligned storage.
#[derive(Clone, Copy, PartialEq)]
#[repr(C, align(64))]
struct Block([f32; BLOCK]);

/// A linear window model prepared once for the scoring kernels.
///
/// # Packed layout
/// Column-major over the window: `packed[dx * (channels * cells_h) + c * cells_h + dy] =
/// w[c][dy][dx]`, i.e. for each window column `dx` the `channels * cells_h` terms
/// `t = c * cells_h + dy` are contiguous, in the order the tiled kernels walk them. At one step
/// a register tile's output rows `r = 0..R` need the terms `t - r` of one column `dx`: `R`
/// adjacent floats, reached as compile-time offsets from a single pointer that moves by one
/// column (`channels * cells_h` floats) per `dx`. Storage starts on a 64-byte boundary and is
/// zero-padded to a whole number of 64-byte lines. Every weight is finite (checked by
/// [`PackedModel::pack`]). [`PackedModel::weights`] converts back to canonical order.
#[derive(Clone, PartialEq)]
pub struct PackedModel {
    cells_w: usize,
    cells_h: usize,
    channels: usize,
    bias: f32,
    len: usize,
    storage: Vec<Block>,
}

impl PackedModel {
    /// Packs `weights` (canonical `[c][dy][dx]` order, `cells_w * cells_h * channels` of them)
    /// and `bias`. Errors on a zero dimension, a wrong length, or a non-finite value.
    pub fn pack(
        cells_w: usize,
        cells_h: usize,
        channels: usize,
        weights: &[f32],
        bias: f32,
    ) -> Result<PackedModel, ScoreError> {
        if cells_w == 0 || cells_h == 0 || channels == 0 {
            return Err(ScoreError::ZeroDimension {
                cells_w,
                cells_h,
                channels,
            });
        }
        let len = cells_w
            .checked_mul(cells_h)
            .and_then(|n| n.checked_mul(channels))
            .filter(|n| n.checked_add(BLOCK).is_some())
            .ok_or(ScoreError::ModelTooLarge {
                cells_w,
                cells_h,
                channels,
            })?;
        if weights.len() != len {
            return Err(ScoreError::WeightCount {
                expected: len,
                got: weights.len(),
            });
        }
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !w.is_finite()) {
            return Err(ScoreError::NonFiniteWeight { index, value });
        }
        if !bias.is_finite() {
            return Err(ScoreError::NonFiniteBias(bias));
        }
        let terms = channels * cells_h;
        let mut packed = vec![0.0f32; len];
        for (i, &w) in weights.iter().enumerate() {
            // Canonical index i = t * cells_w + dx goes to packed index dx * terms + t.
            packed[(i % cells_w) * terms + i / cells_w] = w;
        }
        let mut storage = vec![Block([0.0; BLOCK]); len.div_ceil(BLOCK)];
        for (block, chunk) in storage.iter_mut().zip(packed.chunks(BLOCK)) {
            block.0[..chunk.len()].copy_from_slice(chunk);
        }
        Ok(PackedModel {
            cells_w,
            cells_h,
            channels,
            bias,
            len,
            storage,
        })
    }

    /// Validates the shape: returns `cells_w * cells_h * channels`.
    fn checked_len(cells_w: usize, cells_h: usize, channels: usize) -> Result<usize, ScoreError> {
        if cells_w == 0 || cells_h == 0 || channels == 0 {
            return Err(ScoreError::ZeroDimension {
                cells_w,
                cells_h,
                channels,
            });
        }
        cells_w
            .checked_mul(cells_h)
            .and_then(|n| n.checked_mul(channels))
            .filter(|n| n.checked_add(BLOCK).is_some())
            .ok_or(ScoreError::ModelTooLarge {
                cells_w,
                cells_h,
                channels,
            })
    }

    /// Checks already-packed weights given as little-endian `f32` bytes (`4 * n_weights`
    /// bytes, packed order `[dx][c][dy]`, without padding): the length, every weight finite
    /// (the error's index is the canonical one, as [`PackedModel::pack`] reports) and the bias.
    fn check_packed_le(
        cells_w: usize,
        cells_h: usize,
        channels: usize,
        bytes: &[u8],
        bias: f32,
    ) -> Result<usize, ScoreError> {
        let len = Self::checked_len(cells_w, cells_h, channels)?;
        if bytes.len() != len * 4 {
            return Err(ScoreError::WeightCount {
                expected: len,
                got: bytes.len() / 4,
            });
        }
        // Exponent all ones = NaN or infinity; checked on the raw bits (branch-free, vectorises).
        let bad = bytes.chunks_exact(4).fold(false, |acc, c| {
            acc | (u32::from_le_bytes([c[0], c[1], c[2], c[3]]) & 0x7f80_0000 == 0x7f80_0000)
        });
        if bad {
            let terms = channels * cells_h;
            let (p, c) = bytes
                .chunks_exact(4)
                .enumerate()
                .find(|(_, c)| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
                .expect("a non-finite weight was seen");
            return Err(ScoreError::NonFiniteWeight {
                // Packed index p = dx * terms + t is canonical t * cells_w + dx.
                index: (p % terms) * cells_w + p / terms,
                value: f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            });
        }
        if !bias.is_finite() {
            return Err(ScoreError::NonFiniteBias(bias));
        }
        Ok(len)
    }

    /// Copies validated packed bytes into `storage`, whose padding must already be zero.
    fn copy_packed_le(storage: &mut [Block], bytes: &[u8]) {
        #[cfg(target_endian = "little")]
        {
            // SAFETY: `Block` is `repr(C)` around `[f32; 16]`, 64 bytes without padding, and
            // every bit pattern is a valid `f32`, so the blocks may be written as bytes; the
            // caller sized `storage` to hold at least `bytes.len()` bytes (checked below).
            let dst = unsafe {
                std::slice::from_raw_parts_mut(
                    storage.as_mut_ptr().cast::<u8>(),
                    std::mem::size_of_val(storage),
                )
            };
            dst[..bytes.len()].copy_from_slice(bytes);
        }
        #[cfg(not(target_endian = "little"))]
        for (i, c) in bytes.chunks_exact(4).enumerate() {
            storage[i / BLOCK].0[i % BLOCK] = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
    }

    /// Builds a model from weights that are already in the packed layout (see the type's doc),
    /// given as little-endian `f32` bytes: `4 * cells_w * cells_h * channels` of them, without
    /// the zero padding (e.g. a model bank's weight block). A checked copy, no repacking: the
    /// same errors as [`PackedModel::pack`] (the index of a non-finite weight is canonical).
    pub fn from_packed_le_bytes(
        cells_w: usize,
        cells_h: usize,
        channels: usize,
        bytes: &[u8],
        bias: f32,
    ) -> Result<PackedModel, ScoreError> {
        let len = Self::check_packed_le(cells_w, cells_h, channels, bytes, bias)?;
        let mut storage = vec![Block([0.0; BLOCK]); len.div_ceil(BLOCK)];
        Self::copy_packed_le(&mut storage, bytes);
        Ok(PackedModel {
            cells_w,
            cells_h,
            channels,
            bias,
            len,
            storage,
        })
    }

    /// Overwrites this model with packed little-endian weights, as
    /// [`PackedModel::from_packed_le_bytes`] takes them, reusing the storage: when the shape
    /// (`cells_w`, `cells_h`, `channels`) is the model's own this never allocates. Everything is
    /// validated before anything is written, so on an error the model is left unchanged.
    pub fn assign_packed_le_bytes(
        &mut self,
        cells_w: usize,
        cells_h: usize,
        channels: usize,
        bytes: &[u8],
        bias: f32,
    ) -> Result<(), ScoreError> {
        let len = Self::check_packed_le(cells_w, cells_h, channels, bytes, bias)?;
        if (cells_w, cells_h, channels) != (self.cells_w, self.cells_h, self.channels) {
            self.storage.clear();
            self.storage
                .resize(len.div_ceil(BLOCK), Block([0.0; BLOCK]));
            self.cells_w = cells_w;
            self.cells_h = cells_h;
            self.channels = channels;
            self.len = len;
        }
        Self::copy_packed_le(&mut self.storage, bytes);
        self.bias = bias;
        Ok(())
    }

    /// The weights in the packed layout, `n_weights()` of them (without the zero padding):
    /// `packed[dx * (channels * cells_h) + c * cells_h + dy] = w[c][dy][dx]`. What a model bank
    /// stores, so that [`PackedModel::from_packed_le_bytes`] gives this model back.
    pub fn packed_weights(&self) -> &[f32] {
        self.as_slice()
    }

    /// Bytes of packed storage including the zero padding: `n_weights() * 4` rounded up to a
    /// multiple of 64.
    pub fn padded_bytes(&self) -> usize {
        self.storage.len() * std::mem::size_of::<Block>()
    }

    /// Window width in cells.
    pub fn cells_w(&self) -> usize {
        self.cells_w
    }

    /// Window height in cells.
    pub fn cells_h(&self) -> usize {
        self.cells_h
    }

    /// Feature channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The bias added to every score.
    pub fn bias(&self) -> f32 {
        self.bias
    }

    /// Number of weights, `cells_w * cells_h * channels`.
    pub fn n_weights(&self) -> usize {
        self.len
    }

    /// Bytes this model occupies, heap storage included (what an LRU of models should count).
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.storage.len() * std::mem::size_of::<Block>()
    }

    /// The weights in canonical `[c][dy][dx]` order (a copy; the packed order differs).
    pub fn weights(&self) -> Vec<f32> {
        let packed = self.as_slice();
        (0..self.len)
            .map(|i| packed[self.index_of(i / self.cells_w, i % self.cells_w)])
            .collect()
    }

    /// Weight `w[c][dy][dx]`. Panics if an index is out of range.
    pub fn weight(&self, c: usize, dy: usize, dx: usize) -> f32 {
        assert!(
            c < self.channels && dy < self.cells_h && dx < self.cells_w,
            "weight index out of range"
        );
        self.as_slice()[self.index_of(c * self.cells_h + dy, dx)]
    }

    /// Index in the packed storage of term `t = c * cells_h + dy`, column `dx`.
    #[inline]
    fn index_of(&self, t: usize, dx: usize) -> usize {
        dx * (self.channels * self.cells_h) + t
    }

    /// The packed weights, `n_weights()` of them (without the zero padding), `[dx][c][dy]`.
    fn as_slice(&self) -> &[f32] {
        // SAFETY: `Block` is `repr(C)` around `[f32; 16]` with size 64 and no padding, so the
        // `storage.len()` blocks are `16 * storage.len()` initialised, contiguous `f32`s, and
        // `pack` made `len <= 16 * storage.len()`. The borrow keeps `storage` alive and unchanged.
        unsafe { std::slice::from_raw_parts(self.storage.as_ptr().cast::<f32>(), self.len) }
    }
}

impl fmt::Debug for PackedModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PackedModel")
            .field("cells_w", &self.cells_w)
            .field("cells_h", &self.cells_h)
            .field("channels", &self.channels)
            .field("bias", &self.bias)
            .field("bytes", &self.bytes())
            .finish_non_exhaustive()
    }
}

/// Same as [`PackedModel::pack`].
pub fn pack(
    cells_w: usize,
    cells_h: usize,
    channels: usize,
    weights: &[f32],
    bias: f32,
) -> Result<PackedModel, ScoreError> {
    PackedModel::pack(cells_w, cells_h, channels, weights, bias)
}

/// The score map's `(out_w, out_h)` for this map and model: `(width - cells_w + 1,
/// height - cells_h + 1)`, or `None` if the channel counts differ or the map is smaller than the
/// window. (It does not check [`FeatureView::is_valid`]; [`score_map`] does.)
pub fn output_size(view: &FeatureView<'_>, model: &PackedModel) -> Option<(usize, usize)> {
    if view.channels != model.channels || view.width < model.cells_w || view.height < model.cells_h
    {
        return None;
    }
    Some((
        view.width - model.cells_w + 1,
        view.height - model.cells_h + 1,
    ))
}

/// Scores every window position of `view` into `out[..out_w * out_h]` (row-major, row stride
/// `out_w`) and returns `(out_w, out_h)`. See the module doc for the formula.
///
/// `level` picks the kernel; a level this CPU cannot run falls back to [`CpuLevel::Scalar`].
/// Validates the view, the channel count, the map size and the output length and returns an
/// error instead of panicking. Never allocates. Elements of `out` past `out_w * out_h` are left
/// untouched.
pub fn score_map(
    level: CpuLevel,
    view: &FeatureView<'_>,
    model: &PackedModel,
    out: &mut [f32],
) -> Result<(usize, usize), ScoreError> {
    let job = Job::new(view, model, out.len())?;
    run(level, &job, out);
    Ok((job.out_w, job.out_h))
}

/// Scores every window position and appends `(x, r, score)` (column, row, score) to
/// `candidates` for each score strictly greater than `threshold`, in row-major order; returns
/// `(out_w, out_h)`. `candidates` is not cleared, so one vector can collect several scales.
///
/// Same kernels, validation and fallback as [`score_map`], but no dense output buffer: the map
/// is scored in bands of rows into a 16 KiB stack buffer and filtered there, so the only memory
/// written is the candidates (`candidates` grows, allocating, only when it runs out of
/// capacity). It does the same arithmetic as the dense map (there is no early rejection), so it
/// is cheaper only by the map's memory traffic and the caller's buffer. The scores are
/// bit-identical to [`score_map`]'s at the same level.
pub fn score_map_above(
    level: CpuLevel,
    view: &FeatureView<'_>,
    model: &PackedModel,
    threshold: f32,
    candidates: &mut Vec<(u32, u32, f32)>,
) -> Result<(usize, usize), ScoreError> {
    const SCRATCH: usize = 4096;
    // Validate the whole map first, with an output length that always passes.
    let job = Job::new(view, model, usize::MAX)?;
    let (out_w, out_h) = (job.out_w, job.out_h);
    let first = candidates.len();
    let mut scratch = [0.0f32; SCRATCH];
    // Bands of whole rows; only maps over 4096 positions wide are also cut into column chunks,
    // of equal widths (each over 2048 columns, so no chunk falls back to the scalar kernel).
    let chunk_w = out_w.div_ceil(out_w.div_ceil(SCRATCH));
    let band_h = (SCRATCH / chunk_w).min(out_h);
    let mut r0 = 0;
    while r0 < out_h {
        let bh = band_h.min(out_h - r0);
        let mut x0 = 0;
        while x0 < out_w {
            let cw = chunk_w.min(out_w - x0);
            // The sub-map whose window positions are rows r0..r0+bh, columns x0..x0+cw of the
            // full score map: same strides, data starting at feature (0, r0, x0).
            let sub = FeatureView {
                data: &view.data[r0 * view.stride + x0..],
                width: cw + model.cells_w - 1,
                height: bh + model.cells_h - 1,
                channels: view.channels,
                stride: view.stride,
                plane: view.plane,
            };
            let sub_job = Job::new(&sub, model, SCRATCH)?;
            run(level, &sub_job, &mut scratch);
            for (dr, row) in scratch[..cw * bh].chunks_exact(cw).enumerate() {
                for (dx, &s) in row.iter().enumerate() {
                    if s > threshold {
                        candidates.push(((x0 + dx) as u32, (r0 + dr) as u32, s));
                    }
                }
            }
            x0 += cw;
        }
        r0 += bh;
    }
    if chunk_w < out_w {
        // Column chunks came out chunk by chunk within each band: restore row-major order.
        candidates[first..].sort_unstable_by_key(|&(x, r, _)| (r, x));
    }
    Ok((out_w, out_h))
}

/// Floating-point operations of one dense score map: `2 * out_w * out_h * n_weights` (one
/// multiply and one add per weight per position; the bias is not counted).
pub fn scorer_flops(out_w: usize, out_h: usize, model: &PackedModel) -> f64 {
    2.0 * out_w as f64 * out_h as f64 * model.n_weights() as f64
}

/// A validated scoring job: every kernel may rely on these invariants.
///
/// Only [`Job::new`] builds one, so holding a `Job` proves that:
/// - `view.is_valid()`, so every `(c, y, x)` with `c < channels`, `y < height`, `x < width` is in
///   `view.data`;
/// - `view.channels == model.channels`, `view.width >= model.cells_w`,
///   `view.height >= model.cells_h`;
/// - `out_w = width - cells_w + 1 >= 1`, `out_h = height - cells_h + 1 >= 1`, and the output
///   buffer the job was checked against holds at least `out_w * out_h` elements.
struct Job<'a> {
    view: FeatureView<'a>,
    model: &'a PackedModel,
    out_w: usize,
    out_h: usize,
}

impl<'a> Job<'a> {
    fn new(
        view: &FeatureView<'a>,
        model: &'a PackedModel,
        out_len: usize,
    ) -> Result<Job<'a>, ScoreError> {
        view.check()?;
        if view.channels != model.channels {
            return Err(ScoreError::ChannelMismatch {
                map: view.channels,
                model: model.channels,
            });
        }
        let (out_w, out_h) = output_size(view, model).ok_or(ScoreError::MapTooSmall {
            map_w: view.width,
            map_h: view.height,
            window_w: model.cells_w,
            window_h: model.cells_h,
        })?;
        // `is_valid` bounds width * height by the slice length, so this cannot overflow.
        let needed = out_w * out_h;
        if out_len < needed {
            return Err(ScoreError::OutputTooShort {
                needed,
                got: out_len,
                out_w,
                out_h,
            });
        }
        Ok(Job {
            view: *view,
            model,
            out_w,
            out_h,
        })
    }
}

/// Runs the kernel for `level` (or scalar if this CPU cannot run it) on a validated job.
fn run(level: CpuLevel, job: &Job<'_>, out: &mut [f32]) {
    debug_assert!(out.len() >= job.out_w * job.out_h);
    match level {
        #[cfg(target_arch = "x86_64")]
        CpuLevel::Avx2Fma if level.is_supported() => {
            // SAFETY: `is_supported` checked at run time that this CPU has AVX2 and FMA; the job
            // is validated and `out` is the buffer it was validated against.
            unsafe { avx2::score(job, out) }
        }
        #[cfg(target_arch = "aarch64")]
        CpuLevel::Neon => {
            // SAFETY: NEON is part of every aarch64 target; the job is validated and `out` is
            // the buffer it was validated against.
            unsafe { neon::score(job, out) }
        }
        _ => scalar::score(job, out),
    }
}

/// The SIMD loop body shared by the AVX2 and NEON back ends (see the module doc).
#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64", test)),
    allow(dead_code)
)]
mod tiled {
    use super::Job;

    /// The tallest register tile any back end may ask for.
    pub(crate) const MAX_ROWS: usize = 6;

    /// A vector of `f32` lanes: all the tiled kernel needs from an instruction set.
    ///
    /// Implementations are `Copy` wrappers around one register type. Their methods are
    /// `#[inline(always)]` and are only called from functions compiled with the ISA's target
    /// features (the [`Lanes::tile`] table), where they inline to single instructions.
    pub(crate) trait Lanes: Copy {
        /// What one lane of the input holds: an `f32` for the float kernels, four packed bytes
        /// (`u32`) for the quantised ones (see `super::quant`).
        type Elem: Copy;
        /// Lanes per vector.
        const N: usize;
        /// Output rows of the tallest register tile (at most [`MAX_ROWS`]).
        const ROWS: usize;
        /// Vectors of output columns of the widest register tile.
        const COLS: usize;

        /// All lanes `x`.
        ///
        /// # Safety
        /// The CPU must support the back end's instruction set.
        unsafe fn splat(x: f32) -> Self;

        /// Loads `N` elements from `p` (no alignment needed).
        ///
        /// # Safety
        /// The CPU must support the back end; `p..p + N` must be readable.
        unsafe fn load(p: *const Self::Elem) -> Self;

        /// All lanes `*p`.
        ///
        /// # Safety
        /// The CPU must support the back end; `p` must be readable.
        unsafe fn broadcast(p: *const Self::Elem) -> Self;

        /// `self + a * b` lane-wise: fused (one rounding) for floats; for the quantised lanes
        /// `a` is the broadcast weight word and `b` the feature words, multiplied byte by byte
        /// and summed exactly.
        ///
        /// # Safety
        /// The CPU must support the back end.
        unsafe fn mul_add(self, a: Self, b: Self) -> Self;

        /// Stores the `N` lanes to `p` as `f32`s (no alignment needed; integer lanes are
        /// converted, rounding to nearest).
        ///
        /// # Safety
        /// The CPU must support the back end; `p..p + N` must be writable `f32`s.
        unsafe fn store(self, p: *mut f32);

        /// Runs [`tile`]`::<Self, rows, cols>` compiled with the back end's target features.
        ///
        /// # Safety
        /// The CPU must support the back end, `1 <= rows <= ROWS`, `1 <= cols <= COLS`, and the
        /// arguments must satisfy [`tile`]'s contract.
        unsafe fn tile(rows: usize, cols: usize, g: &Geometry<Self::Elem>, r0: usize, x0: usize);
    }

    /// A validated job as raw pointers and sizes (the kernels' only input).
    pub(crate) struct Geometry<E = f32> {
        /// Feature element `(0, 0, 0)`.
        f: *const E,
        stride: usize,
        plane: usize,
        channels: usize,
        cw: usize,
        ch: usize,
        /// Packed weights, `channels * ch * cw` of them.
        w: *const E,
        bias: f32,
        /// Output element `(0, 0)`; row stride `out_w`.
        out: *mut f32,
        out_w: usize,
        out_h: usize,
    }

    impl<E: Copy> Geometry<E> {
        /// The pointers and sizes of a job that was validated elsewhere: `f` holds every
        /// element `(c, y, x)` at `c * plane + y * stride + x` for `c < channels`,
        /// `y < out_h + ch - 1`, `x < out_w + cw - 1`; `w` holds the `channels * ch * cw`
        /// packed weights (`[dx][c * ch + dy]`); `out` holds `out_w * out_h` elements. Valid
        /// for as long as the borrows are, and `out` must not be used otherwise meanwhile.
        #[allow(clippy::too_many_arguments)]
        pub(crate) fn from_parts(
            f: &[E],
            stride: usize,
            plane: usize,
            channels: usize,
            (cw, ch): (usize, usize),
            w: &[E],
            bias: f32,
            out: &mut [f32],
            (out_w, out_h): (usize, usize),
        ) -> Geometry<E> {
            debug_assert!(channels >= 1 && cw >= 1 && ch >= 1 && out_w >= 1 && out_h >= 1);
            debug_assert!(
                f.len() > (channels - 1) * plane + (out_h + ch - 2) * stride + out_w + cw - 2
            );
            debug_assert!(w.len() >= channels * ch * cw && out.len() >= out_w * out_h);
            Geometry {
                f: f.as_ptr(),
                stride,
                plane,
                channels,
                cw,
                ch,
                w: w.as_ptr(),
                bias,
                out: out.as_mut_ptr(),
                out_w,
                out_h,
            }
        }
    }

    impl Geometry {
        /// The pointers and sizes of `job` writing to `out`. The result is valid for as long as
        /// `job`'s borrows and `out` are, and `out` must not be used otherwise meanwhile.
        pub(crate) fn new(job: &Job<'_>, out: &mut [f32]) -> Geometry {
            Geometry::from_parts(
                job.view.data,
                job.view.stride,
                job.view.plane,
                job.view.channels,
                (job.model.cells_w, job.model.cells_h),
                job.model.as_slice(),
                job.model.bias,
                out,
                (job.out_w, job.out_h),
            )
        }
    }

    /// Scores the whole map with tiles of at most `V::ROWS x V::COLS` vectors.
    ///
    /// Rows are cut into bands of equal height (within one) of at most `min(V::ROWS, cells_h)`
    /// rows, so that no band is much shorter than the others; columns into blocks of `V::COLS`
    /// vectors with a narrower last block shifted left to end at `out_w`.
    ///
    /// # Safety
    /// The CPU must support `V`'s instruction set; `g` must come from [`Geometry::new`] on a
    /// validated job whose borrows are still live; `g.out_w >= V::N`.
    #[inline(always)]
    pub(crate) unsafe fn drive<V: Lanes>(g: &Geometry<V::Elem>) {
        let l = V::N;
        debug_assert!(g.out_w >= l && V::ROWS <= MAX_ROWS);
        let max_rows = V::ROWS.min(g.ch);
        let bands = g.out_h.div_ceil(max_rows);
        let (base, taller) = (g.out_h / bands, g.out_h % bands);
        let mut r0 = 0;
        for band in 0..bands {
            // `taller` bands of base + 1 rows, then base rows: 1 <= rows <= max_rows.
            let rows = base + usize::from(band < taller);
            let mut x0 = 0;
            while x0 < g.out_w {
                let rem = g.out_w - x0;
                // SAFETY (all three calls): `rows` is in `1..=min(ROWS, cells_h)` and the vector
                // counts in `1..=COLS`, rows `r0..r0 + rows` are within `out_h`, and each tile's
                // columns `xs..xs + k * l` lie within `0..out_w` (shown at each call), as
                // `tile` needs.
                if rem >= V::COLS * l {
                    // x0 + COLS * l <= out_w.
                    unsafe { V::tile(rows, V::COLS, g, r0, x0) };
                    x0 += V::COLS * l;
                    continue;
                }
                // The fewest vectors covering the rest; shifted left to end at out_w if it fits.
                let k = rem.div_ceil(l);
                if k * l <= g.out_w {
                    // out_w - k * l >= 0 and it ends at out_w.
                    unsafe { V::tile(rows, k, g, r0, g.out_w - k * l) };
                    break;
                }
                // Only when out_w < k * l: then x0 == 0 (x0 is a multiple of COLS * l > rem -
                // l) and k >= 2 (out_w >= l), so k - 1 vectors from x0 = 0 fit; the rest, fewer
                // than l columns, is the shifted single vector of the next iteration.
                unsafe { V::tile(rows, k - 1, g, r0, x0) };
                x0 += (k - 1) * l;
            }
            r0 += rows;
        }
        debug_assert_eq!(r0, g.out_h);
    }

    /// One register tile: output rows `r0..r0 + R`, columns `x0..x0 + K * N`.
    ///
    /// The window's terms are walked as one flat sequence `t = c * cells_h + dy`, output row
    /// `r` of the tile taking term `t - r` at step `t`. At a step, rows whose term lies in the
    /// same channel read the same input row, so a step touches at most two input rows (this
    /// needs `R <= cells_h`): with `t = c * cells_h + m`, rows `0..=m` read channel `c` at row
    /// `r0 + m`, the others channel `c - 1` at row `r0 + m + cells_h`. Only the first and the
    /// last `R - 1` steps of the whole tile have fewer than `R` rows busy, not those of every
    /// channel, and a tile is one phase loop:
    ///
    /// ```text
    /// for c in channels:
    ///   m in 0..R-1:       c == 0: rows 0..=m on (c, m)            (the tile's start)
    ///                      c > 0:  rows 0..=m on (c, m), rows m+1..R on (c-1, m+ch)
    ///   m in R-1..cells_h: all rows on (c, m)                       (the steady state)
    /// m in 0..R-1:         rows m+1..R on (channels-1, m+ch)        (the tile's end)
    /// ```
    ///
    /// # Safety
    /// The CPU must support `V`'s instruction set; `g` as for [`drive`];
    /// `1 <= R <= min(MAX_ROWS, cells_h)`, `K >= 1`, `r0 + R <= out_h`,
    /// `x0 + K * V::N <= out_w`.
    #[inline(always)]
    pub(crate) unsafe fn tile<V: Lanes, const R: usize, const K: usize>(
        g: &Geometry<V::Elem>,
        r0: usize,
        x0: usize,
    ) {
        const { assert!(R >= 1 && R <= MAX_ROWS && K >= 1) };
        debug_assert!(R <= g.ch && r0 + R <= g.out_h && x0 + K * V::N <= g.out_w);
        let (ch, plane, stride) = (g.ch, g.plane, g.stride);
        let k = Kernel {
            w: g.w,
            terms: g.channels * ch,
            cw: g.cw,
        };
        // SAFETY: the caller guarantees the back end is available.
        let mut acc = [[unsafe { V::splat(g.bias) }; K]; R];
        // SAFETY (every pointer below): rows r0..r0 + R - 1 + ch - 1 and columns x0..x0 + K * N
        // - 1 + cw - 1 are inside the (valid) view for every channel, since r0 + R <= out_h =
        // height - ch + 1 and x0 + K * N <= out_w = width - cw + 1. Row r0 + m + ch with
        // m < R - 1 is at most r0 + R - 2 + ch.
        let f0 = unsafe { g.f.add(r0 * stride + x0) };
        // SAFETY (every `step` call): the input rows passed are those of the rows named (see
        // the doc above), readable for cw - 1 + K * N elements from x0 by the bound above; each
        // row's term t - r is in 0..terms exactly for those rows; the back end is available.
        macro_rules! by_m {
            ($m:expr, $fa:expr, $fb:expr, $t:expr; $($mm:literal => $a:expr, $b:expr;)*) => {
                match $m {
                    $($mm if $mm + 1 < R => unsafe {
                        step::<V, R, K, { $a }, { $b }>(&mut acc, $fa, $fb, &k, $t)
                    },)*
                    _ => unreachable!("start or end step {} of a {R}-row tile", $m),
                }
            };
        }
        for c in 0..g.channels {
            // SAFETY: channel c's plane at (r0, x0), see above.
            let fc = unsafe { f0.add(c * plane) };
            for m in 0..R - 1 {
                // SAFETY: see above.
                let fa = unsafe { fc.add(m * stride) };
                let t = c * ch + m;
                if c == 0 {
                    by_m!(m, fa, fa, t; 0 => 1, R; 1 => 2, R; 2 => 3, R; 3 => 4, R; 4 => 5, R;);
                } else {
                    // SAFETY: channel c - 1 exists; its row r0 + m + ch, see above.
                    let fb = unsafe { fc.sub(plane).add((m + ch) * stride) };
                    by_m!(m, fa, fb, t; 0 => 1, 1; 1 => 2, 2; 2 => 3, 3; 3 => 4, 4; 4 => 5, 5;);
                }
            }
            for m in R - 1..ch {
                // SAFETY: see above (m < ch).
                let fa = unsafe { fc.add(m * stride) };
                unsafe { step::<V, R, K, R, R>(&mut acc, fa, fa, &k, c * ch + m) };
            }
        }
        // SAFETY: the last channel's plane, see above.
        let fl = unsafe { f0.add((g.channels - 1) * plane) };
        for m in 0..R - 1 {
            // SAFETY: row r0 + m + ch with m < R - 1, see above.
            let fb = unsafe { fl.add((m + ch) * stride) };
            by_m!(m, fb, fb, k.terms + m; 0 => 0, 1; 1 => 0, 2; 2 => 0, 3; 3 => 0, 4; 4 => 0, 5;);
        }
        for (r, row) in acc.iter().enumerate() {
            for (kk, v) in row.iter().enumerate() {
                // SAFETY: (r0 + r, x0 + kk * N .. + N) is inside the out_w x out_h output.
                unsafe { v.store(g.out.add((r0 + r) * g.out_w + x0 + kk * V::N)) };
            }
        }
    }

    /// The packed weights (`[dx][t]`, see [`super::PackedModel`]) as the steps see them.
    struct Kernel<E> {
        w: *const E,
        /// `channels * cells_h`: the packed stride between window columns.
        terms: usize,
        cw: usize,
    }

    /// One step `t` of a tile: rows `0..A` take their term `t - r` from input row `fa`, rows
    /// `B..R` from input row `fb`, for every window column `dx`.
    ///
    /// # Safety
    /// The CPU must support `V`'s instruction set; `A <= B <= R`; for rows `0..A` (resp.
    /// `B..R`) `fa` (resp. `fb`) `+ dx + k * N .. + N` must be readable for `dx < cw`, `k < K`,
    /// and `t - r` must be in `0..terms` for `r` in those rows.
    #[inline(always)]
    // Index loops with compile-time bounds, not iterators: fully unrolled, they let LLVM keep
    // every accumulator in a register (iterator adaptors here left `acc` in memory).
    #[allow(clippy::needless_range_loop)]
    unsafe fn step<V: Lanes, const R: usize, const K: usize, const A: usize, const B: usize>(
        acc: &mut [[V; K]; R],
        fa: *const V::Elem,
        fb: *const V::Elem,
        k: &Kernel<V::Elem>,
        t: usize,
    ) {
        for dx in 0..k.cw {
            // Row r's weight (term t - r, column dx) is at w + dx * terms + t - r.
            let col = dx * k.terms + t;
            if A > 0 {
                // SAFETY: fa + dx + j * N .. + N is readable (the caller's contract).
                let v: [V; K] = std::array::from_fn(|j| unsafe { V::load(fa.add(dx + j * V::N)) });
                for r in 0..A.min(R) {
                    // SAFETY: term t - r of column dx is a packed weight; the back end is there.
                    unsafe {
                        let b = V::broadcast(k.w.add(col - r));
                        for j in 0..K {
                            acc[r][j] = acc[r][j].mul_add(b, v[j]);
                        }
                    }
                }
            }
            if B < R {
                // SAFETY: fb + dx + j * N .. + N is readable (the caller's contract).
                let v: [V; K] = std::array::from_fn(|j| unsafe { V::load(fb.add(dx + j * V::N)) });
                for r in B..R {
                    // SAFETY: term t - r of column dx is a packed weight; the back end is there.
                    unsafe {
                        let b = V::broadcast(k.w.add(col - r));
                        for j in 0..K {
                            acc[r][j] = acc[r][j].mul_add(b, v[j]);
                        }
                    }
                }
            }
        }
    }

    #[cfg(test)]
    pub(crate) mod emulated {
        //! Portable `Lanes` implementations, so the tiled driver's tiling and tails are tested
        //! with NEON's shape and AVX2's on any machine.
        use super::{Geometry, Lanes, tile};

        /// `N` lanes of plain `f32` with `f32::mul_add`, tiles of up to `R x C` vectors.
        #[derive(Clone, Copy)]
        pub(crate) struct Emu<const N: usize, const R: usize, const C: usize>([f32; N]);

        impl<const N: usize, const R: usize, const C: usize> Lanes for Emu<N, R, C> {
            type Elem = f32;
            const N: usize = N;
            const ROWS: usize = R;
            const COLS: usize = C;
            unsafe fn splat(x: f32) -> Self {
                Emu([x; N])
            }
            unsafe fn load(p: *const f32) -> Self {
                // SAFETY: the caller guarantees p..p + N is readable.
                Emu(std::array::from_fn(|i| unsafe { *p.add(i) }))
            }
            unsafe fn broadcast(p: *const f32) -> Self {
                // SAFETY: the caller guarantees *p is readable.
                Emu([unsafe { *p }; N])
            }
            unsafe fn mul_add(self, a: Self, b: Self) -> Self {
                Emu(std::array::from_fn(|i| a.0[i].mul_add(b.0[i], self.0[i])))
            }
            unsafe fn store(self, p: *mut f32) {
                for (i, x) in self.0.into_iter().enumerate() {
                    // SAFETY: the caller guarantees p..p + N is writable.
                    unsafe { *p.add(i) = x };
                }
            }
            unsafe fn tile(rows: usize, cols: usize, g: &Geometry, r0: usize, x0: usize) {
                macro_rules! table {
                    ($($r:literal $k:literal),*) => {
                        match (rows, cols) {
                            // SAFETY: forwarded from the caller.
                            $(($r, $k) if $r <= R && $k <= C => unsafe {
                                tile::<Self, $r, $k>(g, r0, x0)
                            },)*
                            _ => unreachable!("tile {rows} x {cols}"),
                        }
                    };
                }
                table!(
                    1 1, 1 2, 1 3, 1 4, 2 1, 2 2, 2 3, 2 4, 3 1, 3 2, 3 3, 3 4,
                    4 1, 4 2, 4 3, 4 4, 5 1, 5 2, 5 3, 5 4, 6 1, 6 2, 6 3, 6 4
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! Every back end against the scalar reference, and the scalar reference against a naive
    //! `f64` one-liner.
    //!
    //! Tolerance: for a score whose terms are `w * F`, two results `a`, `b` agree if
    //! `|a - b| <= 1e-5 * (|bias| + sum |w * F|) + 1e-6`. Measuring against the sum of the
    //! magnitudes (not the possibly cancelled score) is what rounding in a sum can be held to.
    //!
    //! Test maps have padded rows and planes; the padding is NaN, so any kernel that reads an
    //! element outside the window turns the score into NaN and fails.
    use super::tiled::emulated::Emu;
    use super::tiled::{self, Geometry, Lanes};
    use super::*;
    use proptest::prelude::*;

    const REL_TOL: f64 = 1e-5;
    const ABS_TOL: f64 = 1e-6;

    /// splitmix64, for reproducible data from a proptest-chosen seed.
    pub(super) struct Rng(pub(super) u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in `[lo, hi)`.
        pub(super) fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
        }
    }

    /// A feature map with padded rows and planes, the padding NaN.
    pub(super) struct Map {
        data: Vec<f32>,
        pub(super) width: usize,
        pub(super) height: usize,
        channels: usize,
        stride: usize,
        plane: usize,
    }

    impl Map {
        /// `nonneg` draws features in `[0, 2)` (like real ACF channels), otherwise `[-2, 2)`.
        #[allow(clippy::too_many_arguments)]
        pub(super) fn random(
            width: usize,
            height: usize,
            channels: usize,
            pad_row: usize,
            pad_plane: usize,
            pad_end: usize,
            nonneg: bool,
            seed: u64,
        ) -> Map {
            let stride = width + pad_row;
            let plane = stride * height + pad_plane;
            let len = (channels - 1) * plane + (height - 1) * stride + width + pad_end;
            let mut data = vec![f32::NAN; len];
            let mut rng = Rng(seed);
            let lo = if nonneg { 0.0 } else { -2.0 };
            for c in 0..channels {
                for y in 0..height {
                    for x in 0..width {
                        data[c * plane + y * stride + x] = rng.uniform(lo, 2.0);
                    }
                }
            }
            Map {
                data,
                width,
                height,
                channels,
                stride,
                plane,
            }
        }

        pub(super) fn view(&self) -> FeatureView<'_> {
            FeatureView {
                data: &self.data,
                width: self.width,
                height: self.height,
                channels: self.channels,
                stride: self.stride,
                plane: self.plane,
            }
        }
    }

    fn random_model(cw: usize, ch: usize, c: usize, seed: u64) -> PackedModel {
        let mut rng = Rng(seed ^ 0x5EED);
        let w: Vec<f32> = (0..cw * ch * c).map(|_| rng.uniform(-1.0, 1.0)).collect();
        PackedModel::pack(cw, ch, c, &w, rng.uniform(-1.0, 1.0)).unwrap()
    }

    /// The naive score at `(r, x)` in `f64`, and `|bias| + sum |w * F|`.
    fn naive(view: &FeatureView<'_>, m: &PackedModel, r: usize, x: usize) -> (f64, f64) {
        let (mut s, mut a) = (m.bias() as f64, m.bias().abs() as f64);
        for c in 0..m.channels() {
            for dy in 0..m.cells_h() {
                for dx in 0..m.cells_w() {
                    let t = m.weight(c, dy, dx) as f64 * view.get(c, r + dy, x + dx) as f64;
                    s += t;
                    a += t.abs();
                }
            }
        }
        (s, a)
    }

    fn magnitudes(view: &FeatureView<'_>, m: &PackedModel) -> Vec<f64> {
        let (ow, oh) = output_size(view, m).unwrap();
        (0..oh)
            .flat_map(|r| (0..ow).map(move |x| (r, x)))
            .map(|(r, x)| naive(view, m, r, x).1)
            .collect()
    }

    fn assert_close(what: &str, got: &[f32], want: &[f32], mag: &[f64], ow: usize) {
        assert_eq!(got.len(), want.len());
        for (i, ((&g, &w), &m)) in got.iter().zip(want).zip(mag).enumerate() {
            let tol = REL_TOL * m + ABS_TOL;
            assert!(
                (g as f64 - w as f64).abs() <= tol,
                "{what}: score (r {}, x {}) = {g}, reference {w}, |diff| {} > tol {tol}",
                i / ow,
                i % ow,
                (g as f64 - w as f64).abs()
            );
        }
    }

    /// Runs `score_map` at `level` into a buffer with a sentinel tail, checks the tail.
    fn dense(level: CpuLevel, view: &FeatureView<'_>, m: &PackedModel) -> Vec<f32> {
        let (ow, oh) = output_size(view, m).unwrap();
        let mut out = vec![-7.25f32; ow * oh + 9];
        assert_eq!(score_map(level, view, m, &mut out), Ok((ow, oh)));
        assert!(
            out[ow * oh..].iter().all(|&v| v == -7.25),
            "{level} wrote past out_w * out_h"
        );
        out.truncate(ow * oh);
        out
    }

    /// Runs the tiled driver with an emulated vector type (scalar if narrower than one vector).
    fn emulated<V: Lanes<Elem = f32>>(view: &FeatureView<'_>, m: &PackedModel) -> Vec<f32> {
        let (ow, oh) = output_size(view, m).unwrap();
        let mut out = vec![f32::NAN; ow * oh];
        let job = Job::new(view, m, out.len()).unwrap();
        if ow < V::N {
            scalar::score(&job, &mut out);
        } else {
            let g = Geometry::new(&job, &mut out);
            // SAFETY: the emulated type needs no CPU feature; `g` is from a validated job whose
            // borrows outlive the call; out_w >= N.
            unsafe { tiled::drive::<V>(&g) };
        }
        out
    }

    /// Checks scalar against the naive oracle, then every supported level and the emulated
    /// NEON-shaped and AVX2-shaped drivers against scalar.
    fn check_all(view: &FeatureView<'_>, m: &PackedModel) {
        let (ow, _) = output_size(view, m).unwrap();
        let mag = magnitudes(view, m);
        let reference = dense(CpuLevel::Scalar, view, m);
        let exact: Vec<f32> = (0..reference.len())
            .map(|i| naive(view, m, i / ow, i % ow).0 as f32)
            .collect();
        assert_close("scalar vs naive f64", &reference, &exact, &mag, ow);
        for level in CpuLevel::all() {
            assert_close(
                &format!("{level} vs scalar"),
                &dense(level, view, m),
                &reference,
                &mag,
                ow,
            );
        }
        assert_close(
            "emulated NEON shape",
            &emulated::<Emu<4, 4, 4>>(view, m),
            &reference,
            &mag,
            ow,
        );
        assert_close(
            "emulated AVX2 shape",
            &emulated::<Emu<8, 6, 2>>(view, m),
            &reference,
            &mag,
            ow,
        );
        assert_close(
            "emulated 8 lanes, 3 x 3",
            &emulated::<Emu<8, 3, 3>>(view, m),
            &reference,
            &mag,
            ow,
        );
    }

    fn standard_model(seed: u64) -> PackedModel {
        random_model(16, 32, 10, seed)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(miri) { 2 } else { 160 }))]
        #[test]
        fn levels_agree_small_models(
            cw in 1usize..=6, ch in 1usize..=8, channels in 1usize..=4,
            extra_w in 0usize..=45, extra_h in 0usize..=12,
            pad_row in 0usize..=5, pad_plane in 0usize..=7, pad_end in 0usize..=3,
            nonneg in any::<bool>(), seed in any::<u64>(),
        ) {
            let (w, h) = (cw + extra_w, ch + extra_h);
            let map = Map::random(w, h, channels, pad_row, pad_plane, pad_end, nonneg, seed);
            check_all(&map.view(), &random_model(cw, ch, channels, seed));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(6))]
        #[test]
        fn levels_agree_standard_model(
            extra_w in 0usize..=60, extra_h in 0usize..=14,
            pad_row in 0usize..=9, pad_plane in 0usize..=33,
            nonneg in any::<bool>(), seed in any::<u64>(),
        ) {
            let (w, h) = (16 + extra_w, 32 + extra_h);
            let map = Map::random(w, h, 10, pad_row, pad_plane, 0, nonneg, seed);
            check_all(&map.view(), &standard_model(seed));
        }
    }

    /// Every output width 1..=52 and height 1..=9 (all column and row tails of both tile shapes).
    #[test]
    fn every_small_output_shape() {
        let m = random_model(3, 2, 2, 11);
        // Under Miri, which interprets every operation: the scalar fallback, part vectors, and
        // one past the 16- and 24-column tiles, in one and in two row bands.
        let (ows, ohs): (Vec<usize>, Vec<usize>) = if cfg!(miri) {
            (vec![3, 5, 9, 17, 25], vec![1, 3])
        } else {
            ((1..=52).collect(), (1..=9).collect())
        };
        for &ow in &ows {
            for &oh in &ohs {
                let map = Map::random(
                    ow + 2,
                    oh + 1,
                    2,
                    ow % 3,
                    oh % 2,
                    0,
                    ow % 2 == 0,
                    (ow * 100 + oh) as u64,
                );
                check_all(&map.view(), &m);
            }
        }
    }

    #[test]
    fn window_sized_map_gives_one_score() {
        for m in [random_model(5, 7, 3, 1), standard_model(2)] {
            let map = Map::random(m.cells_w(), m.cells_h(), m.channels(), 3, 5, 0, true, 3);
            assert_eq!(output_size(&map.view(), &m), Some((1, 1)));
            for level in CpuLevel::all() {
                let mut out = [0.0f32; 1];
                assert_eq!(score_map(level, &map.view(), &m, &mut out), Ok((1, 1)));
                let (want, mag) = naive(&map.view(), &m, 0, 0);
                assert!(
                    (out[0] as f64 - want).abs() <= REL_TOL * mag + ABS_TOL,
                    "{level}"
                );
            }
        }
    }

    #[test]
    fn map_smaller_than_window_is_an_error() {
        let m = random_model(4, 6, 2, 1);
        for (w, h) in [(3, 6), (4, 5), (3, 5), (0, 0), (0, 10), (10, 0)] {
            let data = vec![1.0f32; 2 * (w * h).max(1)];
            let view = FeatureView {
                data: &data,
                width: w,
                height: h,
                channels: 2,
                stride: w,
                plane: w * h,
            };
            assert_eq!(output_size(&view, &m), None);
            for level in CpuLevel::all() {
                let mut out = vec![0.0f32; 64];
                let err = score_map(level, &view, &m, &mut out).unwrap_err();
                assert!(
                    matches!(err, ScoreError::MapTooSmall { .. }),
                    "{w}x{h}: {err}"
                );
                let mut cands = Vec::new();
                assert_eq!(score_map_above(level, &view, &m, 0.0, &mut cands), Err(err));
                assert!(cands.is_empty());
            }
        }
    }

    #[test]
    fn wrong_channels_is_an_error() {
        let m = random_model(2, 2, 3, 1);
        let map = Map::random(8, 8, 2, 0, 0, 0, true, 1);
        assert_eq!(output_size(&map.view(), &m), None);
        let mut out = vec![0.0f32; 49];
        for level in CpuLevel::all() {
            assert_eq!(
                score_map(level, &map.view(), &m, &mut out),
                Err(ScoreError::ChannelMismatch { map: 2, model: 3 })
            );
        }
    }

    #[test]
    fn short_output_is_an_error() {
        let m = random_model(2, 3, 1, 1);
        let map = Map::random(10, 5, 1, 1, 0, 0, true, 1);
        let mut out = vec![0.0f32; 9 * 3 - 1];
        for level in CpuLevel::all() {
            let err = score_map(level, &map.view(), &m, &mut out).unwrap_err();
            assert_eq!(
                err,
                ScoreError::OutputTooShort {
                    needed: 27,
                    got: 26,
                    out_w: 9,
                    out_h: 3
                }
            );
            assert!(err.to_string().contains("27"));
        }
        assert!(score_map(CpuLevel::Scalar, &map.view(), &m, &mut []).is_err());
    }

    #[test]
    fn invalid_view_is_an_error() {
        let m = random_model(2, 2, 2, 1);
        let data = vec![0.5f32; 100];
        let bad = [
            // Slice too short for the second plane.
            FeatureView {
                data: &data[..60],
                width: 6,
                height: 6,
                channels: 2,
                stride: 6,
                plane: 36,
            },
            // Stride shorter than a row.
            FeatureView {
                data: &data,
                width: 6,
                height: 4,
                channels: 2,
                stride: 5,
                plane: 30,
            },
            // Planes overlap.
            FeatureView {
                data: &data,
                width: 6,
                height: 4,
                channels: 2,
                stride: 6,
                plane: 20,
            },
            // Sizes that overflow.
            FeatureView {
                data: &data,
                width: 6,
                height: 4,
                channels: 2,
                stride: 6,
                plane: usize::MAX,
            },
        ];
        for view in bad {
            assert!(!view.is_valid());
            for level in CpuLevel::all() {
                let mut out = vec![0.0f32; 100];
                let err = score_map(level, &view, &m, &mut out).unwrap_err();
                assert!(matches!(err, ScoreError::InvalidView { .. }), "{err}");
                assert!(score_map_above(level, &view, &m, 0.0, &mut Vec::new()).is_err());
            }
        }
    }

    #[test]
    fn forcing_scalar_works_and_unsupported_levels_fall_back() {
        let m = random_model(4, 5, 3, 9);
        let map = Map::random(40, 19, 3, 2, 3, 1, false, 9);
        let view = map.view();
        let scalar = dense(CpuLevel::Scalar, &view, &m);
        let (ow, _) = output_size(&view, &m).unwrap();
        let mag = magnitudes(&view, &m);
        let exact: Vec<f32> = (0..scalar.len())
            .map(|i| naive(&view, &m, i / ow, i % ow).0 as f32)
            .collect();
        assert_close("scalar", &scalar, &exact, &mag, ow);
        for level in CpuLevel::all().into_iter().filter(|l| !l.is_supported()) {
            // Falls back to the scalar kernel: identical results.
            assert_eq!(dense(level, &view, &m), scalar, "{level}");
        }
    }

    #[test]
    fn pack_checks_its_input() {
        let w = vec![0.5f32; 24];
        assert!(matches!(
            PackedModel::pack(0, 4, 2, &[], 0.0),
            Err(ScoreError::ZeroDimension { .. })
        ));
        assert!(matches!(
            PackedModel::pack(3, 0, 2, &[], 0.0),
            Err(ScoreError::ZeroDimension { .. })
        ));
        assert!(matches!(
            PackedModel::pack(3, 4, 0, &[], 0.0),
            Err(ScoreError::ZeroDimension { .. })
        ));
        assert_eq!(
            PackedModel::pack(3, 4, 2, &w[..23], 0.0),
            Err(ScoreError::WeightCount {
                expected: 24,
                got: 23
            })
        );
        assert!(matches!(
            PackedModel::pack(usize::MAX, 2, 2, &w, 0.0),
            Err(ScoreError::ModelTooLarge { .. })
        ));
        let mut bad = w.clone();
        bad[17] = f32::NAN;
        assert!(matches!(
            PackedModel::pack(3, 4, 2, &bad, 0.0),
            Err(ScoreError::NonFiniteWeight { index: 17, .. })
        ));
        bad[17] = f32::NEG_INFINITY;
        assert!(matches!(
            PackedModel::pack(3, 4, 2, &bad, 0.0),
            Err(ScoreError::NonFiniteWeight { index: 17, .. })
        ));
        assert!(matches!(
            PackedModel::pack(3, 4, 2, &w, f32::INFINITY),
            Err(ScoreError::NonFiniteBias(_))
        ));
        assert!(pack(3, 4, 2, &w, 1.0).is_ok());
    }

    #[test]
    fn packed_model_round_trips_and_is_aligned() {
        let w: Vec<f32> = (0..5 * 3 * 2).map(|i| i as f32 * 0.25 - 3.0).collect();
        let m = PackedModel::pack(5, 3, 2, &w, -1.5).unwrap();
        assert_eq!(
            (
                m.cells_w(),
                m.cells_h(),
                m.channels(),
                m.bias(),
                m.n_weights()
            ),
            (5, 3, 2, -1.5, 30)
        );
        assert_eq!(m.weights(), w);
        assert_eq!(m.weight(1, 2, 3), w[(3 + 2) * 5 + 3]);
        assert_eq!(m.as_slice().as_ptr() as usize % 64, 0);
        assert!(m.bytes() >= 30 * 4 && m.bytes() < 30 * 4 + 64 + 256);
        let std = standard_model(1);
        assert_eq!(std.n_weights(), 5120);
        assert_eq!(std.bytes(), std::mem::size_of::<PackedModel>() + 5120 * 4);
        assert_eq!(m.clone(), m);
        assert!(format!("{m:?}").contains("cells_w: 5"));
    }

    #[test]
    fn score_map_above_matches_dense() {
        // Out widths across the scratch banding (151 wide: 27-row bands) and the column
        // chunking (> 4096 wide).
        let cases = [
            (
                standard_model(4),
                Map::random(166, 128, 10, 2, 0, 0, true, 4),
            ),
            (
                random_model(2, 1, 1, 5),
                Map::random(5000, 3, 1, 3, 1, 0, false, 5),
            ),
            (
                random_model(3, 2, 2, 6),
                Map::random(7, 3, 2, 0, 0, 0, false, 6),
            ),
        ];
        for (m, map) in &cases {
            let view = map.view();
            let (ow, oh) = output_size(&view, m).unwrap();
            for level in CpuLevel::supported() {
                let d = dense(level, &view, m);
                let mut sorted = d.clone();
                sorted.sort_by(f32::total_cmp);
                for thr in [
                    f32::NEG_INFINITY,
                    sorted[sorted.len() / 2],
                    sorted[sorted.len() - 1],
                ] {
                    let mut cands = vec![(9, 9, 9.0)];
                    assert_eq!(
                        score_map_above(level, &view, m, thr, &mut cands),
                        Ok((ow, oh))
                    );
                    assert_eq!(cands.remove(0), (9, 9, 9.0), "appends, does not clear");
                    let want: Vec<(u32, u32, f32)> = d
                        .iter()
                        .enumerate()
                        .filter(|&(_, &s)| s > thr)
                        .map(|(i, &s)| ((i % ow) as u32, (i / ow) as u32, s))
                        .collect();
                    // Band boundaries do not change any column's arithmetic, so equality is exact.
                    assert_eq!(cands, want, "{level}, threshold {thr}");
                }
            }
        }
    }

    #[test]
    fn scorer_flops_counts_two_per_weight_and_position() {
        assert_eq!(
            scorer_flops(151, 97, &standard_model(1)),
            2.0 * 151.0 * 97.0 * 5120.0
        );
    }

    #[test]
    fn errors_display() {
        let e = ScoreError::ChannelMismatch { map: 3, model: 10 };
        assert_eq!(
            e.to_string(),
            "feature map has 3 channels but the model expects 10"
        );
        let _: &dyn std::error::Error = &e;
    }
}
