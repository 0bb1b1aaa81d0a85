//! A whole frame through a boosted model, as `acfDetect.m` runs it: the pyramid
//! ([`crate::pyramid`], `chnsPyramid` with the model's `pPyramid`), every level scored with
//! the soft cascade ([`super::score_level`], `acfDetect1`), each window that passes mapped to
//! its object box in the image ([`BoostedModel::detection`]), then greedy NMS
//! ([`crate::nms::nms_maxg`], `bbNms` type `maxg` over the smaller area).
//!
//! [`BoostedDetector`] owns every buffer: the pyramid, the model resolved for each level's
//! layout, the windows of a level and NMS's scratch. The first frame of a resolution sizes
//! them; later frames of that resolution with the same model allocate nothing, with the
//! detections going into a caller-held `Vec` (the linear engine's
//! [`crate::detect::Detector::detect_with`] works the same way).
//!
//! Not here: the channels, the scorer's kernels and NMS themselves (this only wires them), and
//! choosing between the boosted and the linear model.

use super::{BoostedError, BoostedLayout, BoostedModel, BoostedWindow, score_level};
use crate::cpu::CpuLevel;
use crate::image::RgbView;
use crate::nms::{Detection, nms_maxg};
use crate::params::PyramidParams;
use crate::pyramid::{Pyramid, PyramidError};
use std::time::{Duration, Instant};

/// How a [`BoostedDetector`] runs.
#[derive(Clone, Debug, PartialEq)]
pub struct BoostedConfig {
    /// NMS overlap (intersection over the smaller area); the toolbox's detectors store 0.65.
    pub nms_overlap: f32,
    /// Upper bound on windows kept per frame before NMS: when full, the better half is kept
    /// and later windows must beat the weakest of it (as the linear engine's cap). The
    /// toolbox has none; at `cascThr` -1 the INRIA model passes a few hundred windows on a
    /// PETS frame, far below the default.
    pub max_candidates: usize,
    /// Instruction set for the scorer (the kernels agree bit for bit).
    pub cpu: CpuLevel,
}

impl Default for BoostedConfig {
    fn default() -> Self {
        BoostedConfig {
            nms_overlap: 0.65,
            max_candidates: 20_000,
            cpu: CpuLevel::detect(),
        }
    }
}

/// Errors from detecting in one frame with a boosted model.
#[derive(Debug, thiserror::Error)]
pub enum BoostedDetectError {
    /// The pyramid could not be built.
    #[error(transparent)]
    Pyramid(#[from] PyramidError),
    /// The model does not fit the pyramid, or the scorer rejected a level.
    #[error(transparent)]
    Boosted(#[from] BoostedError),
}

/// Wall time of each stage of the last frame (one thread).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BoostedTimes {
    /// Channels and pyramid.
    pub pyramid: Duration,
    /// The soft cascade over every level, with the boxes mapped to the image.
    pub cascade: Duration,
    /// Non-maximum suppression.
    pub nms: Duration,
    /// Window positions scored (over every level).
    pub positions: usize,
    /// Windows that passed the cascade (before NMS, after the candidate cap).
    pub candidates: usize,
}

/// What a cached layout was resolved for: the model (its id and cascade threshold) and the
/// level's row stride and plane length.
type LayoutKey = (u64, u32, usize, usize);

/// The engine for one stream of frames and a boosted model (see the module doc).
#[derive(Debug, Default)]
pub struct BoostedDetector {
    pyramid: Pyramid,
    /// Per pyramid level: the model resolved for that level's layout.
    layouts: Vec<Option<(LayoutKey, BoostedLayout)>>,
    windows: Vec<BoostedWindow>,
    keep: Vec<bool>,
}

/// Keeps the higher-scoring half of `v` (unordered) and returns the lowest score kept.
fn halve(v: &mut Vec<Detection>) -> f32 {
    let keep = v.len() / 2;
    let k = v.len() - keep;
    v.select_nth_unstable_by(k, |a, b| a.score.total_cmp(&b.score));
    v.drain(..k);
    v.iter().map(|d| d.score).fold(f32::INFINITY, f32::min)
}

impl BoostedDetector {
    /// A detector with no buffers yet.
    pub fn new() -> BoostedDetector {
        BoostedDetector::default()
    }

    /// The pyramid of the last frame.
    pub fn pyramid(&self) -> &Pyramid {
        &self.pyramid
    }

    /// Bytes held by all buffers.
    pub fn capacity_bytes(&self) -> usize {
        self.pyramid.capacity_bytes()
            + self.windows.capacity() * std::mem::size_of::<BoostedWindow>()
            + self.keep.capacity()
            + self
                .layouts
                .iter()
                .flatten()
                .map(|(_, l)| l.capacity_bytes())
                .sum::<usize>()
    }

    /// Detects objects in `img` with `model` on the pyramid `p`, writing boxes (after NMS, by
    /// decreasing score) into `out` (cleared first; keep it between frames so it does not
    /// reallocate).
    ///
    /// Errors when `p` does not fit the model (shrink, channel count, pad: the boxes are
    /// mapped back with the model's pad), or when the pyramid cannot be built.
    pub fn detect_with(
        &mut self,
        img: &RgbView,
        model: &BoostedModel,
        p: &PyramidParams,
        cfg: &BoostedConfig,
        out: &mut Vec<Detection>,
    ) -> Result<BoostedTimes, BoostedDetectError> {
        let mut t = self.candidates_with(img, model, p, cfg, out)?;
        let t0 = Instant::now();
        nms_maxg(out, cfg.nms_overlap, &mut self.keep);
        t.nms = t0.elapsed();
        Ok(t)
    }

    /// [`BoostedDetector::detect_with`] without the NMS: every window that passes the
    /// cascade, as a [`Detection`] (level, cell row and column, image box, score), level by
    /// level from the largest scale and within a level in `acfDetect`'s order (column by
    /// column), into `out` (cleared first). With more than `cfg.max_candidates` windows the
    /// cap reorders them (see [`BoostedConfig::max_candidates`]).
    pub fn candidates_with(
        &mut self,
        img: &RgbView,
        model: &BoostedModel,
        p: &PyramidParams,
        cfg: &BoostedConfig,
        out: &mut Vec<Detection>,
    ) -> Result<BoostedTimes, BoostedDetectError> {
        check_fit(model, p)?;
        let mut t = BoostedTimes::default();
        out.clear();
        let t0 = Instant::now();
        self.pyramid.compute(img, p)?;
        t.pyramid = t0.elapsed();

        let t1 = Instant::now();
        let n = self.pyramid.levels().len();
        if self.layouts.len() < n {
            self.layouts.resize_with(n, || None);
        }
        let cap = cfg.max_candidates.max(2);
        let mut floor = f32::NEG_INFINITY;
        for (li, lvl) in self.pyramid.levels().iter().enumerate() {
            let view = lvl.data.view();
            let key = (
                model.id,
                model.casc_thr().to_bits(),
                view.stride,
                view.plane,
            );
            let slot = &mut self.layouts[li];
            let layout = match slot {
                Some((k, l)) if *k == key => l,
                // Another model (an LRU swap) or level layout: re-resolved into the same
                // tables, which allocates nothing once they have room.
                Some((k, l)) => {
                    model.layout_into(view.stride, view.plane, l)?;
                    *k = key;
                    l
                }
                None => &mut slot.insert((key, model.layout(view.stride, view.plane)?)).1,
            };
            let grid = model.grid(view.height, view.width);
            t.positions += grid.rows * grid.cols;
            // Room for every position of the level: after the first frame of a resolution the
            // kernels never grow the buffer.
            self.windows.clear();
            self.windows.reserve(grid.rows * grid.cols);
            score_level(cfg.cpu, model, layout, &view, &mut self.windows)?;
            for w in &self.windows {
                if w.score <= floor {
                    continue;
                }
                if out.len() >= cap {
                    floor = halve(out);
                    if w.score <= floor {
                        continue;
                    }
                }
                out.push(model.detection(w, li as u32, lvl.scale, lvl.scale_hw));
            }
        }
        t.candidates = out.len();
        t.cascade = t1.elapsed();
        Ok(t)
    }

    /// Reserves every buffer for frames of `width x height` with `model` on `p`, so that the
    /// first real frame does not allocate either: runs two detections on a grey frame (the
    /// pyramid alternates two buffers for the half-size image, each sized on first use).
    pub fn warm_up(
        &mut self,
        width: usize,
        height: usize,
        model: &BoostedModel,
        p: &PyramidParams,
        cfg: &BoostedConfig,
        out: &mut Vec<Detection>,
    ) -> Result<(), BoostedDetectError> {
        let grey = vec![128u8; width * height * 3];
        let view = RgbView::new(&grey, width, height, width * 3)
            .map_err(|e| BoostedError::Input(e.to_string()))?;
        out.reserve(cfg.max_candidates.saturating_sub(out.len()));
        self.keep.reserve(cfg.max_candidates);
        for _ in 0..2 {
            self.detect_with(&view, model, p, cfg, out)?;
        }
        Ok(())
    }
}

/// Whether the pyramid `p` computes what `model` reads, and pads as it was trained.
fn check_fit(model: &BoostedModel, p: &PyramidParams) -> Result<(), BoostedError> {
    let g = model.geometry();
    if p.chns.shrink != g.shrink {
        return Err(BoostedError::Input(format!(
            "pyramid shrink {} but the model's is {}",
            p.chns.shrink, g.shrink
        )));
    }
    if p.chns.n_channels() != model.channels() {
        return Err(BoostedError::Input(format!(
            "pyramid computes {} channels but the model reads {}",
            p.chns.n_channels(),
            model.channels()
        )));
    }
    if p.pad != model.pad() {
        return Err(BoostedError::Input(format!(
            "pyramid pad {:?} but the model was trained with {:?}",
            p.pad,
            model.pad()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boosted::TreeArrays;
    use crate::params::ModelGeometry;

    /// A model of `n` full depth-2 trees over the INRIA window, each reading one L cell of
    /// window column 8: -0.5 when it is below `thr`, 0.25 otherwise.
    fn model(n: usize, thr: f32) -> BoostedModel {
        let g = ModelGeometry::inria();
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..Default::default()
        };
        for i in 0..n {
            let f = ((i * 37) % 32 + 32 * 8) as u32;
            t.fids.extend([f, f, f, 0, 0, 0, 0]);
            t.thrs.extend([thr, thr, thr, 0.0, 0.0, 0.0, 0.0]);
            t.child.extend([2, 4, 6, 0, 0, 0, 0]);
            t.hs.extend([0.0, 0.0, 0.0, -0.5, -0.5, 0.25, 0.25]);
        }
        BoostedModel::new(g, 10, -1.0, [16, 12], t).unwrap()
    }

    fn image(w: usize, h: usize) -> Vec<u8> {
        (0..w * h * 3)
            .map(|i| {
                let (x, y) = ((i / 3) % w, (i / 3) / w);
                if (x / 40 + y / 60) % 2 == 0 { 40 } else { 200 }
            })
            .collect()
    }

    #[test]
    fn a_frame_maps_windows_and_suppresses_them() {
        let m = model(16, 0.15);
        let p = PyramidParams::for_model(m.geometry());
        let (w, h) = (160, 240);
        let px = image(w, h);
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        let cfg = BoostedConfig::default();
        let mut det = BoostedDetector::new();
        let mut raw = Vec::new();
        let t = det.candidates_with(&img, &m, &p, &cfg, &mut raw).unwrap();
        assert!(t.positions > 0);
        assert_eq!(t.candidates, raw.len());
        assert!(!raw.is_empty());
        // Each candidate is the model's own mapping of its window on its level.
        for d in &raw {
            let lvl = &det.pyramid().levels()[d.level as usize];
            let g = m.geometry();
            let win = BoostedWindow {
                r: d.row * g.shrink as u32 / g.stride as u32,
                c: d.col * g.shrink as u32 / g.stride as u32,
                score: d.score,
            };
            assert_eq!(*d, m.detection(&win, d.level, lvl.scale, lvl.scale_hw));
        }
        let mut out = Vec::new();
        det.detect_with(&img, &m, &p, &cfg, &mut out).unwrap();
        let mut want = raw.clone();
        nms_maxg(&mut want, 0.65, &mut Vec::new());
        assert_eq!(out, want);
        assert!(out.len() < raw.len());
        // A cap keeps the best windows.
        let capped = BoostedConfig {
            max_candidates: 4,
            ..cfg.clone()
        };
        let mut few = Vec::new();
        det.candidates_with(&img, &m, &p, &capped, &mut few)
            .unwrap();
        assert!(few.len() <= 4 && !few.is_empty());
        let mut best: Vec<f32> = raw.iter().map(|d| d.score).collect();
        best.sort_by(|a, b| b.total_cmp(a));
        assert!(few.iter().all(|d| d.score >= best[4.min(best.len() - 1)]));
    }

    #[test]
    fn layouts_follow_the_model() {
        let (w, h) = (160, 240);
        let px = image(w, h);
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        let cfg = BoostedConfig::default();
        let (a, b) = (model(16, 0.15), model(16, 1000.0));
        let p = PyramidParams::for_model(a.geometry());
        let mut det = BoostedDetector::new();
        let (mut da, mut db, mut again) = (Vec::new(), Vec::new(), Vec::new());
        det.candidates_with(&img, &a, &p, &cfg, &mut da).unwrap();
        det.candidates_with(&img, &b, &p, &cfg, &mut db).unwrap();
        det.candidates_with(&img, &a, &p, &cfg, &mut again).unwrap();
        assert_ne!(da, db);
        assert_eq!(da, again);
        let mut lowered = a.clone();
        lowered.set_casc_thr(f32::NEG_INFINITY).unwrap();
        let mut all = Vec::new();
        let t = det
            .candidates_with(&img, &lowered, &p, &cfg, &mut all)
            .unwrap();
        assert_eq!(all.len(), t.positions);
    }

    #[test]
    fn a_pyramid_that_does_not_fit_is_an_error() {
        let m = model(2, 0.15);
        let px = image(160, 240);
        let img = RgbView::new(&px, 160, 240, 480).unwrap();
        let cfg = BoostedConfig::default();
        let mut det = BoostedDetector::new();
        let mut out = Vec::new();
        let mut p = PyramidParams::for_model(m.geometry());
        p.pad = [8, 8];
        assert!(det.detect_with(&img, &m, &p, &cfg, &mut out).is_err());
        let mut p = PyramidParams::for_model(m.geometry());
        p.chns.n_orients = 4;
        assert!(det.detect_with(&img, &m, &p, &cfg, &mut out).is_err());
        let tiny = RgbView::new(&px, 20, 20, 480).unwrap();
        let p = PyramidParams::for_model(m.geometry());
        assert!(matches!(
            det.detect_with(&tiny, &m, &p, &cfg, &mut out),
            Err(BoostedDetectError::Pyramid(_))
        ));
    }
}
