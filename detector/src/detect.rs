//! A whole frame through the engine: pyramid, dense scoring of every window at every scale,
//! boxes mapped back to image coordinates as `acfDetect.m` maps them, then NMS.
//!
//! [`Detector`] owns every buffer. The first frame of a resolution sizes them; later frames of
//! that resolution (or smaller) allocate nothing, which the daemon's hot path relies on.

use crate::cascade::Cascade;
use crate::cpu::CpuLevel;
use crate::features::FeatureView;
use crate::image::RgbView;
use crate::nms::{Detection, nms_maxg};
use crate::params::{ModelGeometry, PyramidParams};
use crate::pyramid::{Pyramid, PyramidError};
use crate::score::quant::{QuantKernel, QuantMap, QuantModel, score_map_quant};
use crate::score::{PackedModel, ScoreError, output_size, score_map};
use std::time::{Duration, Instant};

/// A model as the engine uses it: its geometry, the pyramid's lambdas, and packed weights.
#[derive(Clone, Debug)]
pub struct Model {
    /// Window and object geometry.
    pub geometry: ModelGeometry,
    /// Power-law exponents for colour, magnitude and histogram channels.
    pub lambdas: [f32; 3],
    /// The weights in the scorer's layout.
    pub packed: PackedModel,
    /// Optional early-rejection schedule (used when [`DetectorConfig::cascade`] is on).
    pub cascade: Option<Cascade>,
}

/// Errors from detecting in one frame.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The pyramid could not be built.
    #[error(transparent)]
    Pyramid(#[from] PyramidError),
    /// The scorer rejected its input.
    #[error(transparent)]
    Score(#[from] ScoreError),
    /// The model does not fit the configuration.
    #[error("model does not fit the detector: {0}")]
    Model(String),
}

/// How a [`Detector`] runs.
#[derive(Clone, Debug)]
pub struct DetectorConfig {
    /// Only windows scoring above this are kept (before NMS).
    pub threshold: f32,
    /// NMS overlap (intersection over the smaller area); 0.65 in the toolbox.
    pub nms_overlap: f32,
    /// People shorter than this (pixels) need not be found; sets how many octaves are upsampled.
    pub min_height: f64,
    /// Upper bound on windows kept per frame before NMS (the highest-scoring are kept).
    pub max_candidates: usize,
    /// Instruction set for the scorer.
    pub cpu: CpuLevel,
    /// Use the model's early-rejection cascade when it has one (faster; its AP cost is
    /// measured per model). Off by default: dense scoring is exact.
    pub cascade: bool,
    /// Screen every window with the 8-bit scorer (`score::quant`) and compute the exact score
    /// only of those whose screened score is above `threshold - margin`; `None` (the default)
    /// scores every window exactly. Every reported score is exact either way; a window the
    /// screen rules out wrongly is lost (counted by `StageTimes::rescored` only as the work
    /// done; its cost in AP is measured, see docs/benchmarks.md, "The 8-bit screen on PETS").
    pub quant_margin: Option<f32>,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            threshold: -1.0,
            nms_overlap: 0.65,
            min_height: 50.0,
            max_candidates: 20_000,
            cpu: CpuLevel::detect(),
            cascade: false,
            quant_margin: None,
        }
    }
}

impl DetectorConfig {
    /// The pyramid this configuration needs for a model: `acfTrain`'s pyramid, with enough
    /// upsampled octaves that an object of `min_height` pixels fills the model's object box.
    pub fn pyramid_for(&self, model: &Model) -> PyramidParams {
        detection_pyramid(&model.geometry, model.lambdas, self.min_height)
    }
}

/// The pyramid for detecting with a model of geometry `g`: `acfTrain`'s pyramid with the given
/// lambdas and enough upsampled octaves that an object of `min_height` pixels fills the
/// model's object box.
pub fn detection_pyramid(g: &ModelGeometry, lambdas: [f32; 3], min_height: f64) -> PyramidParams {
    let mut p = PyramidParams::for_model(g);
    p.lambdas = Some(lambdas);
    let up = (g.object_h / min_height.max(1.0)).log2().ceil();
    p.n_oct_up = if up.is_finite() && up > 0.0 {
        up as usize
    } else {
        0
    };
    p
}

/// Wall time of each stage of the last frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Channels and pyramid.
    pub pyramid: Duration,
    /// Dense scoring and thresholding.
    pub score: Duration,
    /// Non-maximum suppression.
    pub nms: Duration,
    /// Windows above threshold before NMS.
    pub candidates: usize,
    /// With the quantised screen: windows scored exactly after it.
    pub rescored: usize,
}

/// Keeps the higher-scoring half of `v` (unordered) and returns the lowest score kept.
fn halve(v: &mut Vec<Detection>) -> f32 {
    let keep = v.len() / 2;
    let k = v.len() - keep;
    v.select_nth_unstable_by(k, |a, b| a.score.total_cmp(&b.score));
    v.drain(..k);
    v.iter().map(|d| d.score).fold(f32::INFINITY, f32::min)
}

/// One pyramid level for [`dense_candidates`]: its features, scale and per-axis scale.
#[derive(Clone, Copy, Debug)]
pub struct LevelInput<'a> {
    /// The level's (smoothed, padded) channels.
    pub view: FeatureView<'a>,
    /// Its scale.
    pub scale: f64,
    /// Its scale per axis `[h, w]` (as the toolbox maps boxes back).
    pub scale_hw: [f64; 2],
}

/// Dense scoring of every level with `model`: windows above the threshold at every stride,
/// boxes mapped back to the image as `acfDetect.m` maps them (`pad` is the pyramid's), at most
/// `cfg.max_candidates` kept (the better half when full), appended to `out` unsuppressed. The
/// one candidate loop of the engine, the miner and the experiments.
pub fn dense_candidates<'a>(
    levels: impl IntoIterator<Item = LevelInput<'a>>,
    model: &PackedModel,
    g: &ModelGeometry,
    pad: [usize; 2],
    cfg: &DetectorConfig,
    scores: &mut Vec<f32>,
    out: &mut Vec<Detection>,
) -> Result<(), DetectError> {
    let mut sink = Sink::new(g, pad, cfg);
    for (li, lvl) in levels.into_iter().enumerate() {
        let Some((ow, oh)) = output_size(&lvl.view, model) else {
            continue;
        };
        if scores.len() < ow * oh {
            scores.resize(ow * oh, 0.0);
        }
        score_map(cfg.cpu, &lvl.view, model, &mut scores[..ow * oh])?;
        let at = sink.level(li, &lvl);
        for r in (0..oh).step_by(sink.step) {
            let row = &scores[r * ow..r * ow + ow];
            for c in (0..ow).step_by(sink.step) {
                sink.push(out, &at, r, c, row[c]);
            }
        }
    }
    Ok(())
}

/// Scores an already computed pyramid (computed with `p`) with `model` exactly as
/// [`Detector::detect_with`] scores a frame without cascade or screen: [`dense_candidates`]
/// of every level, then NMS, the boxes into `out` (cleared first) by decreasing score. Several
/// models of one geometry and lambdas can so share one frame's pyramid. `scores` and `keep`
/// are the caller's scratch buffers: once they (and `out`) have grown to a frame's size,
/// nothing is allocated.
pub fn score_pyramid(
    pyramid: &Pyramid,
    p: &PyramidParams,
    model: &Model,
    cfg: &DetectorConfig,
    scores: &mut Vec<f32>,
    keep: &mut Vec<bool>,
    out: &mut Vec<Detection>,
) -> Result<(), DetectError> {
    out.clear();
    let levels = pyramid.levels().iter().map(|l| LevelInput {
        view: l.data.view(),
        scale: l.scale,
        scale_hw: l.scale_hw,
    });
    dense_candidates(
        levels,
        &model.packed,
        &model.geometry,
        p.pad,
        cfg,
        scores,
        out,
    )?;
    nms_maxg(out, cfg.nms_overlap, keep);
    Ok(())
}

/// Where the windows of one level go in the image: its index, box size and per-axis scale.
struct LevelMap {
    li: u32,
    bw: f32,
    bh: f32,
    sh: f64,
    sw: f64,
}

/// The one candidate filter of every scoring path: windows above the threshold, boxes mapped
/// back to the image as `acfDetect.m` maps them, at most `cfg.max_candidates` kept (the better
/// half when full, raising the threshold to the weakest kept).
struct Sink<'g> {
    g: &'g ModelGeometry,
    /// Window step in cells.
    step: usize,
    shift_x: f64,
    shift_y: f64,
    cap: usize,
    threshold: f32,
}

impl<'g> Sink<'g> {
    fn new(g: &'g ModelGeometry, pad: [usize; 2], cfg: &DetectorConfig) -> Sink<'g> {
        Sink {
            g,
            step: g.stride / g.shrink,
            shift_x: (g.window_w - g.object_w) / 2.0 - pad[1] as f64,
            shift_y: (g.window_h - g.object_h) / 2.0 - pad[0] as f64,
            cap: cfg.max_candidates.max(2),
            threshold: cfg.threshold,
        }
    }

    fn level(&self, li: usize, lvl: &LevelInput<'_>) -> LevelMap {
        LevelMap {
            li: li as u32,
            bw: (self.g.object_w / lvl.scale) as f32,
            bh: (self.g.object_h / lvl.scale) as f32,
            sh: lvl.scale_hw[0],
            sw: lvl.scale_hw[1],
        }
    }

    /// Offers the window at cell `(r, c)` with score `s` (the caller walks the step).
    #[inline]
    fn push(&mut self, out: &mut Vec<Detection>, at: &LevelMap, r: usize, c: usize, s: f32) {
        if s <= self.threshold {
            return;
        }
        if out.len() >= self.cap {
            // Full: keep the better half and raise the bar to its weakest score (amortised
            // O(1) per window, no allocation).
            self.threshold = halve(out);
            if s <= self.threshold {
                return;
            }
        }
        let x = ((c * self.g.shrink) as f64 + self.shift_x) / at.sw;
        let y = ((r * self.g.shrink) as f64 + self.shift_y) / at.sh;
        out.push(Detection {
            x: x as f32,
            y: y as f32,
            w: at.bw,
            h: at.bh,
            score: s,
            level: at.li,
            row: r as u32,
            col: c as u32,
        });
    }
}

/// The engine for one stream of frames.
#[derive(Debug, Default)]
pub struct Detector {
    pyramid: Pyramid,
    scores: Vec<f32>,
    keep: Vec<bool>,
    cands: Vec<(u32, u32, f32)>,
    qmodel: QuantModel,
    qmap: QuantMap,
}

impl Detector {
    /// A detector with no buffers yet.
    pub fn new() -> Detector {
        Detector::default()
    }

    /// The pyramid of the last frame.
    pub fn pyramid(&self) -> &Pyramid {
        &self.pyramid
    }

    /// Bytes held by all buffers.
    pub fn capacity_bytes(&self) -> usize {
        self.pyramid.capacity_bytes() + self.scores.capacity() * 4 + self.keep.capacity()
    }

    /// Detects objects in `img` with `model`, writing boxes (after NMS, by decreasing score)
    /// into `out` (cleared first; keep it between frames so it does not reallocate).
    pub fn detect(
        &mut self,
        img: &RgbView,
        model: &Model,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<StageTimes, DetectError> {
        let p = cfg.pyramid_for(model);
        self.detect_with(img, model, &p, cfg, out)
    }

    /// As [`Detector::detect`] with an explicit pyramid (for tests and benches).
    pub fn detect_with(
        &mut self,
        img: &RgbView,
        model: &Model,
        p: &PyramidParams,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<StageTimes, DetectError> {
        let g = &model.geometry;
        g.validate().map_err(DetectError::Model)?;
        if g.cells_w() != model.packed.cells_w()
            || g.cells_h() != model.packed.cells_h()
            || model.packed.channels() != p.chns.n_channels()
        {
            return Err(DetectError::Model(format!(
                "geometry {}x{} cells x {} channels does not match packed weights {}x{}x{}",
                g.cells_w(),
                g.cells_h(),
                p.chns.n_channels(),
                model.packed.cells_w(),
                model.packed.cells_h(),
                model.packed.channels()
            )));
        }
        let mut t = StageTimes::default();
        out.clear();
        let t0 = Instant::now();
        self.pyramid.compute(img, p)?;
        t.pyramid = t0.elapsed();
        let t1 = Instant::now();
        let levels = self.pyramid.levels().iter().map(|l| LevelInput {
            view: l.data.view(),
            scale: l.scale,
            scale_hw: l.scale_hw,
        });
        let cascade = if cfg.cascade {
            model.cascade.as_ref()
        } else {
            None
        };
        let mut sink = Sink::new(g, p.pad, cfg);
        if let Some(cas) = cascade {
            // The cascade: sparse candidates per level.
            for (li, lvl) in levels.enumerate() {
                let at = sink.level(li, &lvl);
                self.cands.clear();
                cas.score(
                    cfg.cpu,
                    &lvl.view,
                    sink.threshold,
                    &mut self.scores,
                    &mut self.cands,
                )?;
                for &(c, r, s) in &self.cands {
                    let (r, c) = (r as usize, c as usize);
                    if r.is_multiple_of(sink.step) && c.is_multiple_of(sink.step) {
                        sink.push(out, &at, r, c, s);
                    }
                }
            }
        } else if let Some(margin) = cfg.quant_margin {
            // The 8-bit screen, then the exact score of every window it does not rule out.
            self.qmodel.assign(&model.packed);
            let kernel = QuantKernel::for_level(cfg.cpu);
            for (li, (lvl, pl)) in levels.zip(self.pyramid.levels()).enumerate() {
                let Some((ow, oh)) = output_size(&lvl.view, &model.packed) else {
                    continue;
                };
                if self.scores.len() < ow * oh {
                    self.scores.resize(ow * oh, 0.0);
                }
                self.qmap.assign_bounded(&lvl.view, Some(pl.max))?;
                score_map_quant(
                    kernel,
                    &self.qmap,
                    &self.qmodel,
                    &mut self.scores[..ow * oh],
                )?;
                let at = sink.level(li, &lvl);
                for r in (0..oh).step_by(sink.step) {
                    for c in (0..ow).step_by(sink.step) {
                        if self.scores[r * ow + c] > sink.threshold - margin {
                            t.rescored += 1;
                            let s = self.qmodel.exact_score(&lvl.view, c, r);
                            sink.push(out, &at, r, c, s);
                        }
                    }
                }
            }
        } else {
            dense_candidates(levels, &model.packed, g, p.pad, cfg, &mut self.scores, out)?;
        }
        t.candidates = out.len();
        t.score = t1.elapsed();
        let t2 = Instant::now();
        nms_maxg(out, cfg.nms_overlap, &mut self.keep);
        t.nms = t2.elapsed();
        Ok(t)
    }

    /// Reserves every buffer for frames of `width x height` with `model`, so that the first
    /// real frame does not allocate either (runs one detection on a grey frame).
    pub fn warm_up(
        &mut self,
        width: usize,
        height: usize,
        model: &Model,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<(), DetectError> {
        let grey = vec![128u8; width * height * 3];
        let view = RgbView::new(&grey, width, height, width * 3)
            .map_err(|e| DetectError::Model(e.to_string()))?;
        out.reserve(cfg.max_candidates.saturating_sub(out.capacity()));
        self.keep.reserve(cfg.max_candidates);
        self.cands.reserve(cfg.max_candidates);
        self.detect(&view, model, cfg, out)?;
        Ok(())
    }
}

/// Features of one image crop as a training sample (`chnsCompute1` in `acfTrain.m`): channels
/// of the whole crop, smoothed like a pyramid level, then the central `cells_w x cells_h`
/// cells of the model window, canonical order `[channel][cell row][cell column]`. A crop larger
/// than the window (e.g. INRIA's 96x160 around a 64x128 window) gives the window real context
/// at its border instead of padding. `out` must be `channels * cells` long.
pub fn crop_features(
    img: &RgbView,
    g: &ModelGeometry,
    p: &PyramidParams,
    ws: &mut crate::channels::ChnsWorkspace,
    tmp: &mut crate::features::FeatureMap,
    out: &mut [f32],
) -> Result<(), DetectError> {
    let (cw, ch) = (g.cells_w(), g.cells_h());
    crate::channels::chns_compute(img, &p.chns, ws, tmp)
        .map_err(|e| DetectError::Pyramid(e.into()))?;
    let (w, h, nc) = (tmp.width(), tmp.height(), tmp.channels());
    if w < cw || h < ch {
        return Err(DetectError::Model(format!(
            "crop of {}x{} px is smaller than the {}x{} px window",
            img.width, img.height, g.window_w, g.window_h
        )));
    }
    if out.len() != nc * cw * ch {
        return Err(DetectError::Model(format!(
            "feature buffer of {} for {} features",
            out.len(),
            nc * cw * ch
        )));
    }
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    let mut plane = vec![0f32; w * h];
    let mut scratch = Vec::new();
    for c in 0..nc {
        crate::channels::conv_tri(tmp.channel(c), w, h, p.smooth, &mut plane, &mut scratch);
        for dy in 0..ch {
            let s = (y0 + dy) * w + x0;
            let o = (c * ch + dy) * cw;
            out[o..o + cw].copy_from_slice(&plane[s..s + cw]);
        }
    }
    Ok(())
}
