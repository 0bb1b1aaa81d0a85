//! Boosted decision trees over a window of channel cells with a soft cascade: the detector of
//! Dollar's toolbox (`acfDetect1.cpp` scoring an `adaBoostTrain` model).
//!
//! # What it computes
//! A model is `n` trees over the `cells_h x cells_w x channels` cells of its padded window
//! (`modelDsPad / shrink`). Feature `f` of a window is the cell at `f = y + cells_h * (x +
//! cells_w * c)` (the toolbox's column-major numbering). A tree node goes to its first child
//! when `feature < threshold` and to the second otherwise (a NaN feature goes to the second).
//! The score of a window is the sum, in `f32` and in tree order, of the value of the leaf each
//! tree reaches; the soft cascade stops as soon as the running sum is `<= casc_thr`, and a
//! window is reported iff its final sum is `> casc_thr`.
//!
//! Windows are placed every `stride` pixels: window `(r, c)` reads cell rows `r * stride /
//! shrink ..` and cell columns `c * stride / shrink ..` of the (padded) level, and a level of
//! `H x W` cells has `ceil((H * shrink - window_h + 1) / stride)` x `ceil((W * shrink -
//! window_w + 1) / stride)` positions. [`score_level`] reports them column by column (`c`
//! outer, `r` inner), the order `acfDetect1` reports them in.
//!
//! # How
//! [`BoostedModel`] holds the trees as stored, validated once (feature ids, child indices,
//! depth at most [`MAX_TREE_DEPTH`], finite thresholds and leaves). [`BoostedModel::layout`]
//! resolves every feature id into an offset in one level layout (row stride and plane length
//! of a [`FeatureView`]), with offsets, thresholds and leaf values in contiguous arrays, so the
//! per-window loop is loads and compares. Full depth-2 trees (every tree of the INRIA model)
//! take a fixed two-compare path; any other shape (the Caltech model's variable depth) walks
//! child indices. On x86-64 with AVX2, full depth-2 models score eight windows of a column per
//! tree step (gathers, a lane mask for the cascade); the scalar path is its reference and the
//! two agree bit for bit (`PLACED_CPU=scalar` selects the scalar path).
//!
//! A whole frame (pyramid, every level scored, boxes mapped, NMS) into reusable buffers is
//! [`detect::BoostedDetector`].
//!
//! # What it does not own
//! Channels and the pyramid ([`crate::pyramid`]), NMS ([`crate::nms`]), training (the trainer's
//! `tree` and `adaboost` modules). Models arrive as plain arrays ([`TreeArrays`]) or from the
//! toolbox's model exported to JSON ([`acf_json`], which also reads the pyramid and NMS
//! options the toolbox detects with).

use crate::cpu::CpuLevel;
use crate::features::FeatureView;
use crate::nms::Detection;
use crate::params::ModelGeometry;

pub mod acf_json;
#[cfg(target_arch = "x86_64")]
mod avx2;
pub mod count;
pub mod detect;

pub use acf_json::{AcfDetector, acf_detector_from_json, from_acf_json};
pub use detect::{BoostedConfig, BoostedDetectError, BoostedDetector, BoostedTimes};

/// The deepest tree a model may have (the toolbox's Caltech model goes to 5).
pub const MAX_TREE_DEPTH: usize = 5;

/// Errors from building or using a boosted model.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BoostedError {
    /// The model is inconsistent or outside what the scorer supports.
    #[error("invalid boosted model: {0}")]
    Model(String),
    /// A feature map that does not fit the model or the layout.
    #[error("invalid input for the boosted scorer: {0}")]
    Input(String),
    /// A model file that could not be read.
    #[error("boosted model file: {0}")]
    Format(String),
}

/// Trees as `adaBoostTrain` stores them: `nodes` rows per tree, node `k` of tree `t` at index
/// `k + nodes * t` of every array.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TreeArrays {
    /// Rows per tree (`nTreeNodes`).
    pub nodes: usize,
    /// 0-based feature id of each node (ignored at leaves).
    pub fids: Vec<u32>,
    /// Threshold of each node: first child iff `feature < threshold` (ignored at leaves).
    pub thrs: Vec<f32>,
    /// 1-based row of the node's first child within its tree (the second is the next row);
    /// 0 marks a leaf.
    pub child: Vec<u32>,
    /// Output of each node; a window adds the value of the leaf it reaches.
    pub hs: Vec<f32>,
    /// `treeDepth` as stored: `d > 0` says every tree is full of depth `d` (checked), 0 that
    /// depths vary.
    pub tree_depth: u32,
}

impl TreeArrays {
    /// Number of trees.
    pub fn n_trees(&self) -> usize {
        self.fids.len().checked_div(self.nodes).unwrap_or(0)
    }
}

/// A validated boosted tree model with its window geometry and soft-cascade threshold.
#[derive(Clone, Debug)]
pub struct BoostedModel {
    /// Distinct for every model [`BoostedModel::new`] builds (shared by clones, which hold
    /// the same trees): what a [`BoostedDetector`] keys its cached layouts on.
    id: u64,
    geometry: ModelGeometry,
    channels: usize,
    casc_thr: f32,
    pad: [usize; 2],
    trees: TreeArrays,
    n_trees: usize,
    max_depth: usize,
    full_depth2: bool,
}

/// One reported window: its position index and score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoostedWindow {
    /// Window row index: the window's top is at `r * stride` pixels of the padded level.
    pub r: u32,
    /// Window column index: the window's left is at `c * stride` pixels of the padded level.
    pub c: u32,
    /// The sum of leaf values (above the cascade threshold).
    pub score: f32,
}

/// Window positions of one level.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowGrid {
    /// Positions down (`r` in `0..rows`).
    pub rows: usize,
    /// Positions across (`c` in `0..cols`).
    pub cols: usize,
}

impl BoostedModel {
    /// Validates `trees` for a window of `geometry` over `channels` channels. `pad` is the
    /// pyramid padding `[top/bottom, left/right]` in pixels the model was trained with (used
    /// to map windows back to the image); `casc_thr` the soft-cascade threshold.
    ///
    /// Errors: a geometry [`ModelGeometry::validate`] rejects, a pad that is not a multiple of
    /// the shrink, array lengths that disagree, a child index out of its tree, a tree deeper
    /// than [`MAX_TREE_DEPTH`] (or a cycle), a feature id outside the window's cells, a NaN
    /// threshold or a non-finite leaf, a NaN `casc_thr`, or a `tree_depth` the trees do not
    /// have.
    pub fn new(
        geometry: ModelGeometry,
        channels: usize,
        casc_thr: f32,
        pad: [usize; 2],
        trees: TreeArrays,
    ) -> Result<BoostedModel, BoostedError> {
        check_frame(&geometry, channels, pad)?;
        let len = trees.fids.len();
        if trees.thrs.len() != len || trees.child.len() != len || trees.hs.len() != len {
            return Err(BoostedError::Model(format!(
                "tree arrays disagree: fids {}, thrs {}, child {}, hs {} for {} nodes per tree",
                len,
                trees.thrs.len(),
                trees.child.len(),
                trees.hs.len(),
                trees.nodes
            )));
        }
        let shape = check_trees(
            &TreeSource {
                nodes: trees.nodes,
                len,
                tree_depth: trees.tree_depth,
                casc_thr,
                fid: |i| trees.fids[i],
                thr: |i| trees.thrs[i],
                child: |i| trees.child[i],
                hs: |i| trees.hs[i],
            },
            &geometry,
            channels,
        )?;
        Ok(BoostedModel {
            id: next_id(),
            geometry,
            channels,
            casc_thr,
            pad,
            trees,
            n_trees: shape.n_trees,
            max_depth: shape.max_depth,
            full_depth2: shape.full_depth2,
        })
    }

    /// The trees and cascade threshold as one block of bytes (little-endian): `nodes`,
    /// `n_trees`, `tree_depth` (`u32`), `casc_thr` (`f32`), then the `nodes * n_trees` values
    /// of `fids` (`u32`), `thrs` (`f32`), `child` (`u32`) and `hs` (`f32`), in that order.
    /// Geometry, channels and pad are not in it: a bank stores them once for all its models.
    /// [`BoostedModel::assign_trees_block`] reads it back.
    pub fn trees_block(&self) -> Vec<u8> {
        let t = &self.trees;
        let mut out = Vec::with_capacity(trees_block_len(t.fids.len()));
        for v in [t.nodes as u32, self.n_trees as u32, t.tree_depth] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.casc_thr.to_le_bytes());
        t.fids
            .iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        t.thrs
            .iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        t.child
            .iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        t.hs.iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
        out
    }

    /// Node rows stored in all (`nodes * n_trees`): what [`BoostedModel::reserve_nodes`] takes.
    pub fn n_nodes(&self) -> usize {
        self.trees.fids.len()
    }

    /// Reserves room for models of up to `total` node rows, so that
    /// [`BoostedModel::assign_trees_block`] of any such model does not allocate.
    pub fn reserve_nodes(&mut self, total: usize) {
        let t = &mut self.trees;
        for v in [&mut t.fids, &mut t.child] {
            v.reserve(total.saturating_sub(v.len()));
        }
        for v in [&mut t.thrs, &mut t.hs] {
            v.reserve(total.saturating_sub(v.len()));
        }
    }

    /// A model from a block written by [`BoostedModel::trees_block`] (trailing zero bytes
    /// allowed, as a bank pads blocks), for a window of `geometry` over `channels` channels
    /// trained with `pad`. Everything [`BoostedModel::new`] checks is checked.
    pub fn from_trees_block(
        geometry: ModelGeometry,
        channels: usize,
        pad: [usize; 2],
        block: &[u8],
    ) -> Result<BoostedModel, BoostedError> {
        let mut m = BoostedModel {
            id: 0,
            geometry,
            channels,
            casc_thr: 0.0,
            pad,
            trees: TreeArrays::default(),
            n_trees: 0,
            max_depth: 0,
            full_depth2: false,
        };
        check_frame(&m.geometry, channels, pad)?;
        m.assign_trees_block(block)?;
        Ok(m)
    }

    /// Replaces this model's trees and cascade threshold with those of `block` (written by
    /// [`BoostedModel::trees_block`] for a model of this geometry, channels and pad; trailing
    /// zero bytes allowed). The block is validated in place before anything is copied, so on
    /// an error the model is unchanged, and nothing is allocated when the model's arrays have
    /// room ([`BoostedModel::reserve_nodes`]). The model gets a new identity, so detectors
    /// re-resolve their layouts for it.
    pub fn assign_trees_block(&mut self, block: &[u8]) -> Result<(), BoostedError> {
        let fmt = |s: String| BoostedError::Format(s);
        let word = |i: usize| -> u32 {
            u32::from_le_bytes(block[4 * i..4 * i + 4].try_into().expect("4 bytes"))
        };
        if block.len() < 16 {
            return Err(fmt(format!(
                "trees block of {} bytes is shorter than its 16-byte header",
                block.len()
            )));
        }
        let (nodes, n_trees) = (word(0) as usize, word(1) as usize);
        let len = nodes
            .checked_mul(n_trees)
            .filter(|&l| l <= MAX_NODE_ROWS)
            .ok_or_else(|| fmt(format!("{n_trees} trees of {nodes} nodes is too many")))?;
        let need = trees_block_len(len);
        if block.len() < need {
            return Err(fmt(format!(
                "trees block truncated: {n_trees} trees of {nodes} nodes need {need} bytes, it has {}",
                block.len()
            )));
        }
        if block[need..].iter().any(|&b| b != 0) {
            return Err(fmt("trees block has non-zero bytes after its trees".into()));
        }
        let (tree_depth, casc_thr) = (word(2), f32::from_bits(word(3)));
        let at = |array: usize, i: usize| word(4 + array * len + i);
        let shape = check_trees(
            &TreeSource {
                nodes,
                len,
                tree_depth,
                casc_thr,
                fid: |i| at(0, i),
                thr: |i| f32::from_bits(at(1, i)),
                child: |i| at(2, i),
                hs: |i| f32::from_bits(at(3, i)),
            },
            &self.geometry,
            self.channels,
        )?;
        let t = &mut self.trees;
        t.nodes = nodes;
        t.tree_depth = tree_depth;
        t.fids.clear();
        t.fids.extend((0..len).map(|i| at(0, i)));
        t.thrs.clear();
        t.thrs.extend((0..len).map(|i| f32::from_bits(at(1, i))));
        t.child.clear();
        t.child.extend((0..len).map(|i| at(2, i)));
        t.hs.clear();
        t.hs.extend((0..len).map(|i| f32::from_bits(at(3, i))));
        self.casc_thr = casc_thr;
        self.n_trees = shape.n_trees;
        self.max_depth = shape.max_depth;
        self.full_depth2 = shape.full_depth2;
        self.id = next_id();
        Ok(())
    }

    /// Window and object geometry (`modelDsPad`, `modelDs`, shrink, stride).
    pub fn geometry(&self) -> &ModelGeometry {
        &self.geometry
    }
    /// Channels of the feature maps the model reads.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// The soft-cascade threshold (`cascThr`).
    pub fn casc_thr(&self) -> f32 {
        self.casc_thr
    }
    /// Sets the soft-cascade threshold (as `acfModify` does); NaN is rejected.
    pub fn set_casc_thr(&mut self, casc_thr: f32) -> Result<(), BoostedError> {
        if casc_thr.is_nan() {
            return Err(BoostedError::Model("cascade threshold is NaN".into()));
        }
        self.casc_thr = casc_thr;
        Ok(())
    }
    /// Pyramid padding `[top/bottom, left/right]` in pixels.
    pub fn pad(&self) -> [usize; 2] {
        self.pad
    }
    /// The trees as stored.
    pub fn trees(&self) -> &TreeArrays {
        &self.trees
    }
    /// Number of trees.
    pub fn n_trees(&self) -> usize {
        self.n_trees
    }
    /// Depth of the deepest leaf reachable.
    pub fn max_depth(&self) -> usize {
        self.max_depth
    }
    /// Whether every tree is a full depth-2 tree in heap order (the fixed-shape fast path).
    pub fn is_full_depth2(&self) -> bool {
        self.full_depth2
    }
    /// Features per window: `cells_h * cells_w * channels`.
    pub fn n_features(&self) -> usize {
        self.geometry.cells_h() * self.geometry.cells_w() * self.channels
    }

    /// Window positions on a level of `height x width` cells: `ceil((height * shrink -
    /// window_h + 1) / stride)` x the same across, computed as `acfDetect1` does (in `f32`),
    /// none when the level is smaller than the window.
    pub fn grid(&self, height: usize, width: usize) -> WindowGrid {
        let g = &self.geometry;
        let n = |cells: usize, win: f64| -> usize {
            let span = (cells * g.shrink) as f64 - win + 1.0;
            if span <= 0.0 {
                return 0;
            }
            (span as f32 / g.stride as f32).ceil() as usize
        };
        WindowGrid {
            rows: n(height, g.window_h),
            cols: n(width, g.window_w),
        }
    }

    /// Resolves the model for feature maps with row stride `stride`, plane length `plane` and
    /// [`BoostedModel::channels`] channels: every feature id becomes the offset
    /// `c * plane + y * stride + x` from a window's top-left cell. Build it once per model and
    /// level layout and reuse it for every frame.
    ///
    /// Errors when an offset does not fit 32 bits. (A layout too small for a window is not an
    /// error: a map of that layout has no window positions.)
    pub fn layout(&self, stride: usize, plane: usize) -> Result<BoostedLayout, BoostedError> {
        let mut l = BoostedLayout {
            stride: 0,
            plane: 0,
            channels: 0,
            span: 0,
            cells_w: 0,
            cells_h: 0,
            casc_thr: 0.0,
            n_trees: 0,
            tables: Tables::Depth2 {
                off: Vec::new(),
                thr: Vec::new(),
                leaf: Vec::new(),
            },
        };
        self.layout_into(stride, plane, &mut l)?;
        Ok(l)
    }

    /// [`BoostedModel::layout`] into an existing layout, reusing its tables: no allocation
    /// when `dst` was resolved before for a model of the same tree shape (full depth 2 or
    /// not) and at least as many node rows. On an error `dst` is unchanged.
    pub fn layout_into(
        &self,
        stride: usize,
        plane: usize,
        dst: &mut BoostedLayout,
    ) -> Result<(), BoostedError> {
        let g = &self.geometry;
        let (bw, bh, nc) = (g.cells_w(), g.cells_h(), self.channels);
        let span = (nc - 1)
            .checked_mul(plane)
            .and_then(|a| a.checked_add((bh - 1) * stride + bw))
            .filter(|&s| u32::try_from(s).is_ok())
            .ok_or_else(|| {
                BoostedError::Input(format!(
                    "{nc} planes of {plane} elements do not fit 32-bit offsets"
                ))
            })?;
        let off = |f: u32| -> u32 {
            let f = f as usize;
            let (y, x, c) = (f % bh, (f / bh) % bw, f / (bh * bw));
            (c * plane + y * stride + x) as u32
        };
        let t = &self.trees;
        if self.full_depth2 {
            if !matches!(dst.tables, Tables::Depth2 { .. }) {
                dst.tables = Tables::Depth2 {
                    off: Vec::new(),
                    thr: Vec::new(),
                    leaf: Vec::new(),
                };
            }
            let Tables::Depth2 {
                off: offs,
                thr: thrs,
                leaf: leaves,
            } = &mut dst.tables
            else {
                unreachable!("set just above")
            };
            offs.clear();
            thrs.clear();
            leaves.clear();
            for tb in (0..self.n_trees).map(|i| i * t.nodes) {
                for k in 0..3 {
                    offs.push(off(t.fids[tb + k]));
                    thrs.push(t.thrs[tb + k]);
                }
                leaves.extend_from_slice(&t.hs[tb + 3..tb + 7]);
            }
        } else {
            if !matches!(dst.tables, Tables::General { .. }) {
                dst.tables = Tables::General {
                    nodes: 0,
                    off: Vec::new(),
                    thr: Vec::new(),
                    child: Vec::new(),
                    hs: Vec::new(),
                };
            }
            let Tables::General {
                nodes,
                off: offs,
                thr,
                child,
                hs,
            } = &mut dst.tables
            else {
                unreachable!("set just above")
            };
            *nodes = t.nodes;
            offs.clear();
            offs.extend(
                t.fids
                    .iter()
                    .zip(&t.child)
                    .map(|(&f, &c)| if c == 0 { 0 } else { off(f) }),
            );
            thr.clear();
            thr.extend_from_slice(&t.thrs);
            child.clear();
            child.extend_from_slice(&t.child);
            hs.clear();
            hs.extend_from_slice(&t.hs);
        }
        dst.stride = stride;
        dst.plane = plane;
        dst.channels = nc;
        dst.span = span;
        dst.cells_w = bw;
        dst.cells_h = bh;
        dst.casc_thr = self.casc_thr;
        dst.n_trees = self.n_trees;
        Ok(())
    }

    /// The window as `acfDetect1` reports it, `[x, y, w, h]` in pixels of the padded level:
    /// `[c * stride, r * stride, window_w, window_h]`.
    pub fn det1_box(&self, w: &BoostedWindow) -> [f64; 4] {
        let g = &self.geometry;
        [
            (w.c as usize * g.stride) as f64,
            (w.r as usize * g.stride) as f64,
            g.window_w,
            g.window_h,
        ]
    }

    /// The window's object box in image pixels as `acfDetect` maps it (in `f64`): with
    /// `shift = (window - object) / 2 - pad`, `x = (det1_x + shift_x) / scale_hw[1]`, `y =
    /// (det1_y + shift_y) / scale_hw[0]`, `w = object_w / scale`, `h = object_h / scale`.
    pub fn image_box(&self, w: &BoostedWindow, scale: f64, scale_hw: [f64; 2]) -> [f64; 4] {
        let g = &self.geometry;
        let [x1, y1, _, _] = self.det1_box(w);
        let shift_y = (g.window_h - g.object_h) / 2.0 - self.pad[0] as f64;
        let shift_x = (g.window_w - g.object_w) / 2.0 - self.pad[1] as f64;
        [
            (x1 + shift_x) / scale_hw[1],
            (y1 + shift_y) / scale_hw[0],
            g.object_w / scale,
            g.object_h / scale,
        ]
    }

    /// The window as a [`Detection`] of pyramid level `level` (the [`BoostedModel::image_box`]
    /// rounded to `f32`; `row`/`col` the top-left cell of the window in the padded level).
    pub fn detection(
        &self,
        w: &BoostedWindow,
        level: u32,
        scale: f64,
        scale_hw: [f64; 2],
    ) -> Detection {
        let [x, y, bw, bh] = self.image_box(w, scale, scale_hw);
        let g = &self.geometry;
        Detection {
            x: x as f32,
            y: y as f32,
            w: bw as f32,
            h: bh as f32,
            score: w.score,
            level,
            row: (w.r as usize * g.stride / g.shrink) as u32,
            col: (w.c as usize * g.stride / g.shrink) as u32,
        }
    }
}

/// The most node rows a model may hold (2^24: the toolbox's largest models have ~30,000).
const MAX_NODE_ROWS: usize = 1 << 24;

/// Bytes of a trees block holding `len` node rows.
fn trees_block_len(len: usize) -> usize {
    16 + 16 * len
}

/// A fresh model identity.
fn next_id() -> u64 {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The checks of the window and padding a model runs in.
fn check_frame(
    geometry: &ModelGeometry,
    channels: usize,
    pad: [usize; 2],
) -> Result<(), BoostedError> {
    geometry.validate().map_err(BoostedError::Model)?;
    if channels == 0 {
        return Err(BoostedError::Model(
            "a model needs at least one channel".into(),
        ));
    }
    if !pad[0].is_multiple_of(geometry.shrink) || !pad[1].is_multiple_of(geometry.shrink) {
        return Err(BoostedError::Model(format!(
            "pad {pad:?} is not a multiple of shrink {}",
            geometry.shrink
        )));
    }
    Ok(())
}

/// Trees read through accessors (from [`TreeArrays`] or straight from a block's bytes), so
/// one validation serves both without copying.
struct TreeSource<F, T, C, H> {
    nodes: usize,
    len: usize,
    tree_depth: u32,
    casc_thr: f32,
    fid: F,
    thr: T,
    child: C,
    hs: H,
}

/// What validation found out about the trees.
struct TreeShape {
    n_trees: usize,
    max_depth: usize,
    full_depth2: bool,
}

/// Validates trees for a window of `geometry` over `channels` channels (see
/// [`BoostedModel::new`] for the rules). Allocates nothing: the walk's stack is bounded by
/// the depth limit.
fn check_trees<F, T, C, H>(
    s: &TreeSource<F, T, C, H>,
    geometry: &ModelGeometry,
    channels: usize,
) -> Result<TreeShape, BoostedError>
where
    F: Fn(usize) -> u32,
    T: Fn(usize) -> f32,
    C: Fn(usize) -> u32,
    H: Fn(usize) -> f32,
{
    let bad = |s: String| Err(BoostedError::Model(s));
    if s.casc_thr.is_nan() {
        return bad("cascade threshold is NaN".into());
    }
    let nodes = s.nodes;
    if nodes == 0 {
        return bad("trees need at least one node (nodes = 0)".into());
    }
    if !s.len.is_multiple_of(nodes) {
        return bad(format!(
            "{} node rows are not a whole number of trees of {nodes} nodes",
            s.len
        ));
    }
    if u32::try_from(nodes).is_err() || s.len > MAX_NODE_ROWS {
        return bad(format!("{} node rows of {nodes} nodes per tree", s.len));
    }
    let n_features = geometry.cells_h() * geometry.cells_w() * channels;
    let n_trees = s.len / nodes;
    let mut max_depth = 0;
    let mut full_depth2 = true;
    // Depth-first: at most one pending sibling per level plus the two children just pushed.
    const STACK: usize = MAX_TREE_DEPTH + 2;
    let mut stack = [(0usize, 0usize); STACK];
    for t in 0..n_trees {
        let tb = t * nodes;
        let mut top = 1;
        stack[0] = (0, 0);
        while top > 0 {
            top -= 1;
            let (k, d) = stack[top];
            let i = tb + k;
            let c = (s.child)(i) as usize;
            let leaf_shape = (3..7).contains(&k);
            if c == 0 {
                let h = (s.hs)(i);
                if !h.is_finite() {
                    return bad(format!("tree {t} node {k}: leaf value {h}"));
                }
                max_depth = max_depth.max(d);
                full_depth2 &= leaf_shape;
                continue;
            }
            if d >= MAX_TREE_DEPTH || top + 2 > STACK {
                return bad(format!(
                    "tree {t} is deeper than {MAX_TREE_DEPTH} (or has a cycle) at node {k}"
                ));
            }
            if c >= nodes {
                return bad(format!(
                    "tree {t} node {k}: child {c} out of range (1-based, {nodes} nodes, the \
                     second child is child + 1)"
                ));
            }
            let f = (s.fid)(i) as usize;
            if f >= n_features {
                return bad(format!(
                    "tree {t} node {k}: feature id {f} out of range ({n_features} features)"
                ));
            }
            if (s.thr)(i).is_nan() {
                return bad(format!("tree {t} node {k}: threshold is NaN"));
            }
            // Full depth 2: node k (0-based) has children 2k + 1 and 2k + 2, so the 1-based
            // row of its first child is 2k + 2.
            full_depth2 &= k < 3 && c == 2 * k + 2;
            stack[top] = (c, d + 1);
            stack[top + 1] = (c - 1, d + 1);
            top += 2;
        }
    }
    if n_trees == 0 {
        full_depth2 = false;
    }
    if s.tree_depth > 0 {
        // The toolbox then walks heap indices (k -> 2k + 1, 2k + 2) and ignores `child`:
        // only trees of exactly that shape give the same result both ways.
        let d = s.tree_depth as usize;
        if d > MAX_TREE_DEPTH || !full_of_depth(s, n_trees, d) {
            return bad(format!(
                "treeDepth {d} but the trees are not all full binary trees of that depth"
            ));
        }
    }
    Ok(TreeShape {
        n_trees,
        max_depth,
        full_depth2,
    })
}

/// Whether every tree is full of depth `d` in heap order (node `k`'s children at `2k + 1`,
/// `2k + 2`, leaves exactly at depth `d`).
fn full_of_depth<F, T, C, H>(s: &TreeSource<F, T, C, H>, n_trees: usize, d: usize) -> bool
where
    C: Fn(usize) -> u32,
{
    let internal = (1usize << d) - 1;
    if s.nodes < 2 * internal + 1 {
        return false;
    }
    (0..n_trees).all(|t| {
        let tb = t * s.nodes;
        (0..internal).all(|k| (s.child)(tb + k) as usize == 2 * k + 2)
            && (internal..2 * internal + 1).all(|k| (s.child)(tb + k) == 0)
    })
}

/// A model resolved for one level layout (see [`BoostedModel::layout`]).
#[derive(Clone, Debug)]
pub struct BoostedLayout {
    stride: usize,
    plane: usize,
    channels: usize,
    /// One past the largest offset a window may read.
    span: usize,
    cells_w: usize,
    cells_h: usize,
    casc_thr: f32,
    n_trees: usize,
    tables: Tables,
}

/// Offsets, thresholds and leaf values, each contiguous.
#[derive(Clone, Debug)]
enum Tables {
    /// Full depth-2 trees: 3 offsets and thresholds (nodes 0, 1, 2) and 4 leaves (nodes 3..7)
    /// per tree.
    Depth2 {
        off: Vec<u32>,
        thr: Vec<f32>,
        leaf: Vec<f32>,
    },
    /// Any shape: the stored rows, offsets resolved, `child` 1-based as stored (0 = leaf).
    General {
        nodes: usize,
        off: Vec<u32>,
        thr: Vec<f32>,
        child: Vec<u32>,
        hs: Vec<f32>,
    },
}

impl BoostedLayout {
    /// Row stride the layout was resolved for.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// Plane length the layout was resolved for.
    pub fn plane(&self) -> usize {
        self.plane
    }
    /// Bytes held by the layout's tables.
    pub fn capacity_bytes(&self) -> usize {
        match &self.tables {
            Tables::Depth2 { off, thr, leaf } => {
                4 * (off.capacity() + thr.capacity() + leaf.capacity())
            }
            Tables::General {
                off,
                thr,
                child,
                hs,
                ..
            } => 4 * (off.capacity() + thr.capacity() + child.capacity() + hs.capacity()),
        }
    }
    /// Whether `view` has this layout's stride, plane length and channel count.
    pub fn fits(&self, view: &FeatureView<'_>) -> bool {
        view.stride == self.stride && view.plane == self.plane && view.channels == self.channels
    }

    /// The score of the window whose top-left cell is at `base` (`row * stride + col`) of
    /// `data`, with the soft cascade: `Some(score)` iff it passes. `data[base..]` must hold
    /// the layout's span (checked).
    pub fn score_at(&self, data: &[f32], base: usize) -> Option<f32> {
        let win = data.get(base..base.checked_add(self.span)?)?;
        let h = match &self.tables {
            Tables::Depth2 { off, thr, leaf } => depth2_window(off, thr, leaf, win, self.casc_thr),
            Tables::General {
                nodes,
                off,
                thr,
                child,
                hs,
            } => general_window(*nodes, off, thr, child, hs, win, self.casc_thr),
        };
        (h > self.casc_thr).then_some(h)
    }
}

/// One window through full depth-2 trees: the scalar reference of every kernel.
#[inline]
fn depth2_window(off: &[u32], thr: &[f32], leaf: &[f32], win: &[f32], casc_thr: f32) -> f32 {
    let mut h = 0f32;
    for ((o, t), l) in off
        .chunks_exact(3)
        .zip(thr.chunks_exact(3))
        .zip(leaf.chunks_exact(4))
    {
        // 1 unless `f < t`: a NaN feature goes to the second child, as in the toolbox.
        let a = 1 - usize::from(win[o[0] as usize] < t[0]);
        let n = 1 + a;
        let b = 1 - usize::from(win[o[n] as usize] < t[n]);
        h += l[2 * a + b];
        if h <= casc_thr {
            break;
        }
    }
    h
}

/// One window through trees of any shape (child indices as stored).
#[inline]
fn general_window(
    nodes: usize,
    off: &[u32],
    thr: &[f32],
    child: &[u32],
    hs: &[f32],
    win: &[f32],
    casc_thr: f32,
) -> f32 {
    let mut h = 0f32;
    for tb in (0..off.len()).step_by(nodes) {
        let mut k = tb;
        loop {
            let c = child[k] as usize;
            if c == 0 {
                break;
            }
            let lt = usize::from(win[off[k] as usize] < thr[k]);
            k = tb + c - lt;
        }
        h += hs[k];
        if h <= casc_thr {
            break;
        }
    }
    h
}

/// Scores every window position of `view` with `layout` at `level` and appends the windows
/// that pass the cascade to `out` (not cleared), column by column (`c` outer, `r` inner) as
/// `acfDetect1` reports them. Returns the level's window grid.
///
/// `level` picks the kernel: AVX2 (x86-64, when supported) for full depth-2 models, scalar
/// otherwise; both give identical windows and scores.
///
/// Errors when `view` is inconsistent ([`FeatureView::is_valid`]) or does not have the
/// layout's stride, plane length and channels. A level smaller than the window has no
/// positions (`Ok`, nothing appended).
pub fn score_level(
    level: CpuLevel,
    model: &BoostedModel,
    layout: &BoostedLayout,
    view: &FeatureView<'_>,
    out: &mut Vec<BoostedWindow>,
) -> Result<WindowGrid, BoostedError> {
    if !view.is_valid() {
        return Err(BoostedError::Input(
            "feature view's fields disagree with its data".into(),
        ));
    }
    if !layout.fits(view) {
        return Err(BoostedError::Input(format!(
            "feature view (stride {}, plane {}, {} channels) does not match the layout \
             (stride {}, plane {}, {} channels)",
            view.stride, view.plane, view.channels, layout.stride, layout.plane, layout.channels
        )));
    }
    if layout.cells_w != model.geometry.cells_w()
        || layout.cells_h != model.geometry.cells_h()
        || layout.n_trees != model.n_trees
        || layout.casc_thr.to_bits() != model.casc_thr.to_bits()
    {
        return Err(BoostedError::Input(
            "layout was resolved for a different model".into(),
        ));
    }
    let grid = model.grid(view.height, view.width);
    if grid.rows == 0 || grid.cols == 0 {
        return Ok(grid);
    }
    let g = &model.geometry;
    // The last window's cells end inside the view (window_h, window_w are multiples of shrink
    // and stride of shrink), so every base + span is in bounds; checked once here.
    let last = ((grid.rows - 1) * g.stride / g.shrink) * view.stride
        + (grid.cols - 1) * g.stride / g.shrink;
    if last + layout.span > view.data.len()
        || (grid.rows - 1) * g.stride / g.shrink + layout.cells_h > view.height
        || (grid.cols - 1) * g.stride / g.shrink + layout.cells_w > view.width
    {
        return Err(BoostedError::Input(
            "window grid exceeds the feature view".into(),
        ));
    }
    match (&layout.tables, level) {
        #[cfg(target_arch = "x86_64")]
        (Tables::Depth2 { off, thr, leaf }, CpuLevel::Avx2Fma) if level.is_supported() => {
            // SAFETY: AVX2 checked at run time; every window base of the grid plus the layout's
            // span is within `view.data` (checked above), every offset is below the span, and
            // `stride` is a multiple of `shrink` (`ModelGeometry::validate`), so window (r, c)
            // starts at cell (r * step, c * step).
            let first = out.len();
            unsafe {
                avx2::depth2_level(
                    off,
                    thr,
                    leaf,
                    layout.casc_thr,
                    layout.span,
                    view,
                    grid,
                    g.stride / g.shrink,
                    out,
                )
            };
            column_major(&mut out[first..]);
        }
        _ => scalar_level(model, layout, view, grid, out),
    }
    Ok(grid)
}

/// The scalar kernel over a whole level.
fn scalar_level(
    model: &BoostedModel,
    layout: &BoostedLayout,
    view: &FeatureView<'_>,
    grid: WindowGrid,
    out: &mut Vec<BoostedWindow>,
) {
    let g = &model.geometry;
    let first = out.len();
    for r in 0..grid.rows {
        let row = (r * g.stride / g.shrink) * view.stride;
        for c in 0..grid.cols {
            let base = row + c * g.stride / g.shrink;
            if let Some(score) = layout.score_at(view.data, base) {
                out.push(BoostedWindow {
                    r: r as u32,
                    c: c as u32,
                    score,
                });
            }
        }
    }
    column_major(&mut out[first..]);
}

/// Puts windows found row by row into `acfDetect1`'s order (`c` outer, `r` inner). The
/// kernels walk rows because a map row is contiguous here (consecutive windows of a row read
/// the same cache lines), where the toolbox's column-major arrays make a column contiguous.
fn column_major(found: &mut [BoostedWindow]) {
    found.sort_unstable_by_key(|w| (w.c, w.r));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureMap;

    /// A small deterministic model: `n` full depth-2 trees over a 2x3-cell window of 2
    /// channels (shrink 4: an 8x12-pixel window).
    fn small_geometry() -> ModelGeometry {
        ModelGeometry {
            window_w: 8.0,
            window_h: 12.0,
            object_w: 6.0,
            object_h: 10.0,
            shrink: 4,
            stride: 4,
        }
    }

    fn lcg(s: &mut u64) -> u32 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 33) as u32
    }

    fn depth2_trees(n: usize, n_features: u32, seed: u64) -> TreeArrays {
        let mut s = seed;
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..Default::default()
        };
        for _ in 0..n {
            for k in 0..7 {
                let internal = k < 3;
                t.fids.push(if internal {
                    lcg(&mut s) % n_features
                } else {
                    0
                });
                t.thrs.push(if internal {
                    (lcg(&mut s) % 1000) as f32 / 1000.0
                } else {
                    0.0
                });
                t.child.push(if internal { 2 * k as u32 + 2 } else { 0 });
                t.hs.push((lcg(&mut s) % 2001) as f32 / 1000.0 - 0.9);
            }
        }
        t
    }

    fn map(w: usize, h: usize, c: usize, seed: u64) -> FeatureMap {
        let mut m = FeatureMap::zeros(w, h, c);
        let mut s = seed;
        for v in m.as_mut_slice() {
            *v = (lcg(&mut s) % 1000) as f32 / 1000.0;
        }
        m
    }

    /// The toolbox's loop, written straight from `acfDetect1.cpp` over a column-major copy.
    fn reference(model: &BoostedModel, m: &FeatureMap) -> Vec<BoostedWindow> {
        let (h, w, nc) = (m.height(), m.width(), m.channels());
        let mut cm = vec![0f32; h * w * nc];
        for c in 0..nc {
            for x in 0..w {
                for y in 0..h {
                    cm[y + h * (x + w * c)] = m.get(c, y, x);
                }
            }
        }
        let g = model.geometry();
        let (bh, bw) = (g.cells_h(), g.cells_w());
        let mut cids = Vec::new();
        for z in 0..nc {
            for c in 0..bw {
                for r in 0..bh {
                    cids.push(z * w * h + c * h + r);
                }
            }
        }
        let t = model.trees();
        let grid = model.grid(h, w);
        let mut out = Vec::new();
        for c in 0..grid.cols {
            for r in 0..grid.rows {
                let base = r * g.stride / g.shrink + (c * g.stride / g.shrink) * h;
                let mut hsum = 0f32;
                for tr in 0..model.n_trees() {
                    let off = tr * t.nodes;
                    let mut k = off;
                    let mut k0 = k;
                    while t.child[k] != 0 {
                        let f = cm[base + cids[t.fids[k] as usize]];
                        let lt = usize::from(f < t.thrs[k]);
                        k = t.child[k0] as usize - lt + off;
                        k0 = k;
                    }
                    hsum += t.hs[k];
                    if hsum <= model.casc_thr() {
                        break;
                    }
                }
                if hsum > model.casc_thr() {
                    out.push(BoostedWindow {
                        r: r as u32,
                        c: c as u32,
                        score: hsum,
                    });
                }
            }
        }
        out
    }

    fn run(level: CpuLevel, model: &BoostedModel, m: &FeatureMap) -> Vec<BoostedWindow> {
        let layout = model.layout(m.stride(), m.plane_len()).unwrap();
        let mut out = Vec::new();
        score_level(level, model, &layout, &m.view(), &mut out).unwrap();
        out
    }

    #[test]
    fn trees_block_round_trips_and_refuses_damage() {
        let g = small_geometry();
        let model = BoostedModel::new(g.clone(), 2, -0.5, [0, 0], depth2_trees(9, 12, 3)).unwrap();
        let mut block = model.trees_block();
        let back = BoostedModel::from_trees_block(g.clone(), 2, [0, 0], &block).unwrap();
        assert_eq!(back.trees(), model.trees());
        assert_eq!(back.casc_thr().to_bits(), model.casc_thr().to_bits());
        assert!(back.is_full_depth2());
        // Zero padding after the trees is accepted (a bank pads its blocks), anything else not.
        block.extend_from_slice(&[0; 40]);
        assert!(BoostedModel::from_trees_block(g.clone(), 2, [0, 0], &block).is_ok());
        *block.last_mut().unwrap() = 1;
        assert!(BoostedModel::from_trees_block(g.clone(), 2, [0, 0], &block).is_err());
        let block = model.trees_block();
        for cut in [0, 3, 15, 16, block.len() - 1] {
            let e = BoostedModel::from_trees_block(g.clone(), 2, [0, 0], &block[..cut]);
            assert!(
                matches!(e, Err(BoostedError::Format(_))),
                "cut at {cut}: {e:?}"
            );
        }
        // A feature id out of range is refused, and the model it was assigned to is unchanged.
        let mut bad = block.clone();
        let n = model.n_nodes();
        bad[16..20].copy_from_slice(&999u32.to_le_bytes());
        let mut dst = back.clone();
        let e = dst.assign_trees_block(&bad).unwrap_err();
        assert!(e.to_string().contains("feature id 999"), "{e}");
        assert_eq!(dst.trees(), model.trees());
        // A child out of its tree, a NaN threshold, a huge tree count.
        let mut bad = block.clone();
        bad[16 + 8 * n..20 + 8 * n].copy_from_slice(&77u32.to_le_bytes());
        assert!(dst.assign_trees_block(&bad).is_err());
        let mut bad = block.clone();
        bad[16 + 4 * n..20 + 4 * n].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(dst.assign_trees_block(&bad).is_err());
        let mut bad = block.clone();
        bad[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(dst.assign_trees_block(&bad).is_err());
    }

    #[test]
    fn layout_into_reuses_and_matches_a_fresh_layout() {
        let g = small_geometry();
        let a = BoostedModel::new(g.clone(), 2, -1.0, [0, 0], depth2_trees(40, 12, 5)).unwrap();
        let b = BoostedModel::new(g, 2, -1.0, [0, 0], depth2_trees(40, 12, 6)).unwrap();
        let m = map(30, 20, 2, 9);
        let mut l = a.layout(m.stride(), m.plane_len()).unwrap();
        let before = l.capacity_bytes();
        b.layout_into(m.stride(), m.plane_len(), &mut l).unwrap();
        assert_eq!(
            l.capacity_bytes(),
            before,
            "same shape: the tables are reused"
        );
        let (mut got, mut want) = (Vec::new(), Vec::new());
        score_level(CpuLevel::Scalar, &b, &l, &m.view(), &mut got).unwrap();
        let fresh = b.layout(m.stride(), m.plane_len()).unwrap();
        score_level(CpuLevel::Scalar, &b, &fresh, &m.view(), &mut want).unwrap();
        assert_eq!(got, want);
        assert_eq!(got, reference(&b, &m));
    }

    #[test]
    fn depth2_matches_the_toolbox_loop_at_every_level() {
        let g = small_geometry();
        let trees = depth2_trees(300, 2 * 3 * 2, 7);
        let mut model = BoostedModel::new(g, 2, -1.0, [0, 0], trees).unwrap();
        assert!(model.is_full_depth2());
        let mut wide = small_geometry();
        wide.stride = 8;
        let mut stepped = BoostedModel::new(wide, 2, -1.0, [0, 0], trees_of(&model)).unwrap();
        let mut passed = 0;
        for casc in [-1.0f32, -3.0, 0.5, f32::NEG_INFINITY] {
            model.set_casc_thr(casc).unwrap();
            stepped.set_casc_thr(casc).unwrap();
            for (w, h, seed) in [(7, 9, 1), (2, 3, 2), (31, 17, 3), (1, 5, 4), (12, 40, 5)] {
                let m = map(w, h, 2, seed);
                for model in [&model, &stepped] {
                    let want = reference(model, &m);
                    passed += want.len();
                    for level in CpuLevel::supported() {
                        assert_eq!(run(level, model, &m), want, "{level} {w}x{h} casc {casc}");
                    }
                }
            }
        }
        assert!(passed > 100, "{passed} windows passed");
    }

    fn trees_of(m: &BoostedModel) -> TreeArrays {
        m.trees().clone()
    }

    #[test]
    fn variable_depth_trees_walk_child_indices() {
        // Tree 0: a stump with its children stored out of heap order; tree 1: a chain of
        // depth 5 down the second children; tree 2: a single leaf.
        let nodes = 11;
        let mut t = TreeArrays {
            nodes,
            fids: vec![0; 3 * nodes],
            thrs: vec![0.0; 3 * nodes],
            child: vec![0; 3 * nodes],
            hs: vec![0.0; 3 * nodes],
            tree_depth: 0,
        };
        // Tree 0: root -> rows 9, 10 (1-based child 9: 0-based 8 and 9).
        t.fids[0] = 5;
        t.thrs[0] = 0.5;
        t.child[0] = 9;
        t.hs[8] = 0.25;
        t.hs[9] = -0.75;
        // Tree 1: node 2j (j < 5) -> 2j + 1 (leaf), 2j + 2.
        for j in 0..5 {
            let k = nodes + 2 * j;
            t.fids[k] = j as u32;
            t.thrs[k] = 0.1 * (j + 1) as f32;
            t.child[k] = (2 * j + 2) as u32;
            t.hs[k + 1] = j as f32 * 0.125;
        }
        t.hs[nodes + 10] = 2.0;
        t.hs[2 * nodes] = 0.0625;
        let model = BoostedModel::new(small_geometry(), 2, -1.0, [0, 0], t).unwrap();
        assert!(!model.is_full_depth2());
        assert_eq!(model.max_depth(), 5);
        for (w, h, seed) in [(7, 9, 11), (9, 12, 12)] {
            let m = map(w, h, 2, seed);
            let want = reference(&model, &m);
            assert!(!want.is_empty());
            for level in CpuLevel::supported() {
                assert_eq!(run(level, &model, &m), want);
            }
        }
    }

    #[test]
    fn nan_features_go_to_the_second_child() {
        let g = small_geometry();
        let mut t = depth2_trees(1, 12, 3);
        t.fids[..3].copy_from_slice(&[0, 1, 2]);
        t.hs[3..7].copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        let model = BoostedModel::new(g, 2, -1.0, [0, 0], t).unwrap();
        let mut m = FeatureMap::zeros(2, 3, 2);
        m.as_mut_slice().fill(f32::NAN);
        for level in CpuLevel::supported() {
            assert_eq!(run(level, &model, &m)[0].score, 4.0);
        }
    }

    #[test]
    fn grid_follows_acf_detect1() {
        let model = BoostedModel::new(
            ModelGeometry::inria(),
            10,
            -1.0,
            [16, 12],
            depth2_trees(1, 10, 1),
        )
        .unwrap();
        assert_eq!(
            model.grid(152, 198),
            WindowGrid {
                rows: 121,
                cols: 183
            }
        );
        assert_eq!(model.grid(32, 16), WindowGrid { rows: 1, cols: 1 });
        assert_eq!(model.grid(31, 16), WindowGrid { rows: 0, cols: 1 });
        let w = BoostedWindow {
            r: 104,
            c: 133,
            score: 1.0,
        };
        assert_eq!(model.det1_box(&w), [532.0, 416.0, 64.0, 128.0]);
        assert_eq!(
            model.image_box(&w, 2.0, [2.0, 2.0]),
            [265.75, 207.0, 20.5, 50.0]
        );
        let d = model.detection(&w, 0, 2.0, [2.0, 2.0]);
        assert_eq!((d.row, d.col, d.x, d.h), (104, 133, 265.75, 50.0));
    }

    #[test]
    fn bad_models_are_errors() {
        let g = small_geometry();
        let ok = depth2_trees(4, 12, 9);
        let check = |f: &dyn Fn(&mut TreeArrays), what: &str| {
            let mut t = ok.clone();
            f(&mut t);
            let e = BoostedModel::new(g.clone(), 2, -1.0, [0, 0], t).unwrap_err();
            assert!(matches!(e, BoostedError::Model(_)), "{what}: {e}");
        };
        check(&|t| t.fids[7] = 12, "fid out of range");
        check(&|t| t.child[1] = 7, "child out of range");
        check(&|t| t.child[2] = 1, "cycle");
        check(&|t| t.thrs[8] = f32::NAN, "NaN threshold");
        check(&|t| t.hs[10] = f32::INFINITY, "infinite leaf");
        check(&|t| t.hs.pop().map(|_| ()).unwrap(), "lengths");
        check(&|t| t.tree_depth = 3, "wrong treeDepth");
        check(
            &|t| {
                t.nodes = 0;
            },
            "no nodes",
        );
        // Depth 6: a chain down the second children.
        let nodes = 13;
        let mut deep = TreeArrays {
            nodes,
            fids: vec![0; nodes],
            thrs: vec![0.0; nodes],
            child: vec![0; nodes],
            hs: vec![0.0; nodes],
            tree_depth: 0,
        };
        for j in 0..6 {
            deep.child[2 * j] = (2 * j + 2) as u32;
        }
        let e = BoostedModel::new(g.clone(), 2, -1.0, [0, 0], deep.clone()).unwrap_err();
        assert!(e.to_string().contains("deeper"), "{e}");
        deep.child[10] = 0;
        assert!(BoostedModel::new(g.clone(), 2, -1.0, [0, 0], deep).is_ok());
        assert!(BoostedModel::new(g.clone(), 2, f32::NAN, [0, 0], ok.clone()).is_err());
        assert!(BoostedModel::new(g.clone(), 2, -1.0, [2, 0], ok.clone()).is_err());
        assert!(BoostedModel::new(g, 0, -1.0, [0, 0], ok).is_err());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let model =
            BoostedModel::new(small_geometry(), 2, -1.0, [0, 0], depth2_trees(3, 12, 2)).unwrap();
        let m = map(7, 9, 2, 1);
        let layout = model.layout(m.stride(), m.plane_len()).unwrap();
        let mut out = Vec::new();
        // A different stride, a different channel count, an inconsistent view.
        let other = map(8, 9, 2, 1);
        assert!(score_level(CpuLevel::Scalar, &model, &layout, &other.view(), &mut out).is_err());
        let three = map(7, 9, 3, 1);
        assert!(score_level(CpuLevel::Scalar, &model, &layout, &three.view(), &mut out).is_err());
        let mut v = m.view();
        v.data = &v.data[..10];
        assert!(score_level(CpuLevel::Scalar, &model, &layout, &v, &mut out).is_err());
        assert!(model.layout(16, 1 << 33).is_err());
        // A level smaller than the window has no positions.
        let tiny = map(1, 2, 2, 1);
        let lt = model.layout(tiny.stride(), tiny.plane_len()).unwrap();
        assert_eq!(
            score_level(CpuLevel::Scalar, &model, &lt, &tiny.view(), &mut out).unwrap(),
            WindowGrid { rows: 0, cols: 0 }
        );
        assert!(out.is_empty());
        assert_eq!(layout.score_at(m.as_slice(), m.as_slice().len()), None);
    }
}
