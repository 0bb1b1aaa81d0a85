//! Boosted tree models (Dollar's ACF detectors) in `bench detect`: loading one, running a
//! whole frame with [`PyramidOptions`] (pyramid, soft cascade on every level, NMS), and the
//! cascade's statistics (trees evaluated per window, windows surviving each stage) from the
//! counting pass [`placed_detector::boosted::count`].

use anyhow::{Context, Result};
use placed_detector::CpuLevel;
use placed_detector::boosted::count::{CascadeCounts, count_level};
use placed_detector::boosted::{
    AcfDetector, BoostedLayout, BoostedWindow, acf_detector_from_json, score_level,
};
use placed_detector::image::RgbView;
use placed_detector::nms::{Detection, nms_maxg};
use placed_detector::params::PyramidParams;
use placed_detector::pyramid::{Pyramid, PyramidOptions, UpsampledScales};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::bench::{Stat, stat};

/// Loads a boosted detector: the toolbox's detector exported to JSON (`acfDetect`'s model,
/// with its pyramid and NMS options).
pub fn load_boosted(path: &Path) -> Result<AcfDetector> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading boosted model {}", path.display()))?;
    acf_detector_from_json(&text).with_context(|| format!("boosted model {}", path.display()))
}

/// Wall time of each stage of one frame (one thread).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TreeFrameTimes {
    /// Channels and pyramid.
    pub pyramid: Duration,
    /// The soft cascade over every level, boxes mapped to the image.
    pub cascade: Duration,
    /// Non-maximum suppression.
    pub nms: Duration,
    /// Windows that passed the cascade (before NMS).
    pub candidates: usize,
    /// Window positions scored.
    pub positions: usize,
}

impl TreeFrameTimes {
    /// Pyramid, cascade and NMS.
    pub fn total(&self) -> Duration {
        self.pyramid + self.cascade + self.nms
    }
}

/// A whole frame through a boosted detector with [`PyramidOptions`]: the pyramid
/// ([`Pyramid::compute_with`]), [`score_level`] on every level, the boxes mapped to the image
/// and [`nms_maxg`]. With the default options it computes what
/// [`placed_detector::boosted::BoostedDetector::detect_with`] computes (tested). Buffers are
/// kept between frames.
#[derive(Debug)]
pub struct TreeFrame {
    /// The detector.
    pub acf: AcfDetector,
    pyramid: Pyramid,
    layouts: Vec<Option<BoostedLayout>>,
    windows: Vec<BoostedWindow>,
    keep: Vec<bool>,
}

impl TreeFrame {
    /// A runner for `acf` with no buffers yet.
    pub fn new(acf: AcfDetector) -> TreeFrame {
        TreeFrame {
            acf,
            pyramid: Pyramid::new(),
            layouts: Vec::new(),
            windows: Vec::new(),
            keep: Vec::new(),
        }
    }

    /// The pyramid of the last frame.
    pub fn pyramid(&self) -> &Pyramid {
        &self.pyramid
    }

    /// Detects in `img` on the pyramid `p` computed with `opts`, boxes after NMS (by
    /// decreasing score) into `out` (cleared first).
    pub fn detect(
        &mut self,
        img: &RgbView,
        p: &PyramidParams,
        opts: &PyramidOptions,
        cpu: CpuLevel,
        out: &mut Vec<Detection>,
    ) -> Result<TreeFrameTimes> {
        let mut t = TreeFrameTimes::default();
        out.clear();
        let t0 = Instant::now();
        let model = &self.acf.model;
        let (layouts, windows) = (&mut self.layouts, &mut self.windows);
        let mut cascade = Duration::ZERO;
        // Each level is scored as soon as the pyramid has made it (still in cache).
        self.pyramid
            .compute_each(img, p, opts, |li, lvl| -> Result<()> {
                let t1 = Instant::now();
                let view = lvl.data.view();
                if layouts.len() <= li {
                    layouts.resize_with(li + 1, || None);
                }
                let slot = &mut layouts[li];
                let layout = match slot {
                    Some(l) if l.stride() == view.stride && l.plane() == view.plane => l,
                    _ => slot.insert(model.layout(view.stride, view.plane)?),
                };
                let grid = model.grid(view.height, view.width);
                t.positions += grid.rows * grid.cols;
                windows.clear();
                windows.reserve(grid.rows * grid.cols);
                score_level(cpu, model, layout, &view, windows)?;
                out.extend(
                    windows
                        .iter()
                        .map(|w| model.detection(w, li as u32, lvl.scale, lvl.scale_hw)),
                );
                cascade += t1.elapsed();
                Ok(())
            })?;
        t.cascade = cascade;
        t.pyramid = t0.elapsed().saturating_sub(cascade);
        t.candidates = out.len();
        let t2 = Instant::now();
        nms_maxg(out, self.acf.nms_overlap, &mut self.keep);
        t.nms = t2.elapsed();
        Ok(t)
    }

    /// Runs the counting cascade ([`count_level`]) over every level of the last frame's
    /// pyramid and adds its counts to `counts` (a scalar pass of its own, not timed).
    pub fn count(&mut self, counts: &mut CascadeCounts) -> Result<()> {
        let model = &self.acf.model;
        for lvl in self.pyramid.levels() {
            let view = lvl.data.view();
            let layout = model.layout(view.stride, view.plane)?;
            count_level(model, &layout, &view, counts)?;
        }
        Ok(())
    }
}

/// Tree counts after which the table reports the windows still running (clipped to the
/// model's trees; the model's last tree is always reported).
pub const CHECKPOINTS: [usize; 4] = [32, 128, 512, 2048];

/// One frame through a boosted model with one pyramid option, over the timed runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TreeResult {
    /// The image's file name, or `synthetic WxH`.
    pub name: String,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Octaves up (`nOctUp` for the bench's smallest person height).
    pub octaves_up: usize,
    /// How the upsampled scales were computed (`real`: exact, `approximated`).
    pub upsampled: String,
    /// Pyramid levels.
    pub scales: usize,
    /// Window positions per frame.
    pub positions: usize,
    /// Trees evaluated per window, on average (counting pass over every level).
    pub mean_trees: f64,
    /// `(t, windows still running after t trees)`.
    pub survivors: Vec<(usize, u64)>,
    /// Channels and pyramid.
    pub pyramid_ms: Stat,
    /// The soft cascade over every level (each scored as the pyramid makes it).
    pub cascade_ms: Stat,
    /// NMS.
    pub nms_ms: Stat,
    /// Pyramid, cascade and NMS.
    pub whole_ms: Stat,
    /// Windows passing the cascade.
    pub candidates: usize,
    /// Boxes after NMS.
    pub detections: usize,
    /// The OpenCV HOG peer's time on this frame in this run, ms.
    pub hog_ms: Option<f64>,
}

/// The pyramid options the tree table times: the exact path, and with upsampled scales the
/// approximated one.
pub fn tree_options(octaves_up: usize) -> Vec<(&'static str, PyramidOptions)> {
    let mut v = vec![(
        "real",
        PyramidOptions {
            upsampled: UpsampledScales::Real,
            level_max: false,
        },
    )];
    if octaves_up > 0 {
        v.push((
            "approximated",
            PyramidOptions {
                upsampled: UpsampledScales::Approximated,
                level_max: false,
            },
        ));
    }
    v
}

/// Times `img` through `acf` with people down to `min_height` pixels, `iters` runs after a
/// warm-up per option of [`tree_options`], then counts the cascade over the last frame.
pub fn bench_trees(
    name: &str,
    img: &RgbView,
    acf: &AcfDetector,
    min_height: f64,
    iters: usize,
    cpu: CpuLevel,
) -> Result<Vec<TreeResult>> {
    let p = acf.pyramid_for_min_height(min_height);
    let mut run = TreeFrame::new(acf.clone());
    let mut out = Vec::new();
    let mut results = Vec::new();
    for (label, opts) in tree_options(p.n_oct_up) {
        let mut times = Vec::with_capacity(iters + 1);
        for _ in 0..iters.max(1) + 1 {
            times.push(run.detect(img, &p, &opts, cpu, &mut out)?);
        }
        let last = times[times.len() - 1];
        let timed = &times[1..];
        let st = |f: fn(&TreeFrameTimes) -> Duration| stat(timed.iter().map(f).collect());
        let mut counts = CascadeCounts::new(acf.model.n_trees());
        run.count(&mut counts)?;
        let n = acf.model.n_trees();
        let mut checks: Vec<usize> = CHECKPOINTS.iter().copied().filter(|&t| t < n).collect();
        checks.push(n);
        results.push(TreeResult {
            name: name.to_string(),
            width: img.width,
            height: img.height,
            octaves_up: p.n_oct_up,
            upsampled: label.to_string(),
            scales: run.pyramid().levels().len(),
            positions: last.positions,
            mean_trees: counts.mean_trees(),
            survivors: checks.iter().map(|&t| (t, counts.survivors(t))).collect(),
            pyramid_ms: st(|t| t.pyramid),
            cascade_ms: st(|t| t.cascade),
            nms_ms: st(|t| t.nms),
            whole_ms: st(|t| t.total()),
            candidates: last.candidates,
            detections: out.len(),
            hog_ms: None,
        });
    }
    Ok(results)
}

/// The tree table of `bench detect --boosted` (markdown), with the model's name.
pub fn tree_table(model: &str, n_trees: usize, rows: &[TreeResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Boosted tree model: {model} ({n_trees} trees). Trees per window and survivors from a \
         counting pass over every level of the last frame; survivors after t trees = windows \
         the soft cascade had not stopped yet. Each level is scored as soon as the pyramid has \
         made it; pyramid = the frame minus the cascade. `real` is the exact path, \
         `approximated` computes no real scale above 1."
    );
    let _ = writeln!(s);
    let heads: Vec<String> = rows
        .first()
        .map(|r| {
            r.survivors
                .iter()
                .map(|(t, _)| format!("after {t}"))
                .collect()
        })
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "| frame | up | upsampled scales | scales | windows | trees/window | {} | pyramid ms | cascade ms | NMS ms | whole frame ms | boxes | OpenCV HOG ms | HOG / ours |",
        heads.join(" | ")
    );
    let _ = writeln!(s, "|{}", "---|".repeat(13 + heads.len()));
    for r in rows {
        let surv: Vec<String> = r
            .survivors
            .iter()
            .map(|&(_, n)| format!("{n} ({:.2}%)", 100.0 * n as f64 / r.positions.max(1) as f64))
            .collect();
        let hog = r.hog_ms.map_or("skipped".into(), |h| format!("{h:.1}"));
        let ratio = r
            .hog_ms
            .map_or("-".into(), |h| format!("{:.1}x", h / r.whole_ms.median_ms));
        let _ = writeln!(
            s,
            "| {} {}x{} | {} | {} | {} | {} | {:.2} | {} | {:.2} ({:.2}) | {:.2} ({:.2}) | {:.3} | {:.2} ({:.2}) | {} | {} | {} |",
            r.name,
            r.width,
            r.height,
            r.octaves_up,
            r.upsampled,
            r.scales,
            r.positions,
            r.mean_trees,
            surv.join(" | "),
            r.pyramid_ms.median_ms,
            r.pyramid_ms.min_ms,
            r.cascade_ms.median_ms,
            r.cascade_ms.min_ms,
            r.nms_ms.median_ms,
            r.whole_ms.median_ms,
            r.whole_ms.min_ms,
            r.detections,
            hog,
            ratio
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use placed_detector::boosted::{BoostedConfig, BoostedDetector, BoostedModel, TreeArrays};
    use placed_detector::params::ModelGeometry;

    /// `n` full depth-2 trees over the INRIA window, each reading cells of the L and
    /// magnitude channels against `thr`: a detector with the toolbox's pyramid options.
    fn detector(n: usize, thr: f32) -> AcfDetector {
        let g = ModelGeometry::inria();
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..Default::default()
        };
        for i in 0..n {
            let f = ((i * 37) % 32 + 32 * (i % 16)) as u32;
            let m = f + 3 * 512;
            t.fids.extend([f, m, f, 0, 0, 0, 0]);
            t.thrs.extend([thr, 0.05, thr, 0.0, 0.0, 0.0, 0.0]);
            t.child.extend([2, 4, 6, 0, 0, 0, 0]);
            t.hs.extend([0.0, 0.0, 0.0, -0.6, 0.1, 0.2, 0.3]);
        }
        let model = BoostedModel::new(g.clone(), 10, -1.0, [16, 12], t).unwrap();
        AcfDetector {
            model,
            pyramid: PyramidParams {
                lambdas: Some([0.0, 0.1158, 0.1158]),
                ..PyramidParams::for_model(&g)
            },
            nms_overlap: 0.65,
        }
    }

    fn image(w: usize, h: usize) -> Vec<u8> {
        (0..w * h * 3)
            .map(|i| {
                let (x, y) = ((i / 3) % w, (i / 3) / w);
                if (x / 30 + y / 70) % 2 == 0 { 50 } else { 200 }
            })
            .collect()
    }

    #[test]
    fn the_runner_with_default_options_is_the_boosted_detector() {
        let acf = detector(24, 0.3);
        let (w, h) = (200, 260);
        let px = image(w, h);
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        for min_height in [100.0, 50.0] {
            let p = acf.pyramid_for_min_height(min_height);
            let mut det = BoostedDetector::new();
            let mut want = Vec::new();
            let cfg = BoostedConfig::default();
            det.detect_with(&img, &acf.model, &p, &cfg, &mut want)
                .unwrap();
            let mut run = TreeFrame::new(acf.clone());
            let mut got = Vec::new();
            let t = run
                .detect(&img, &p, &PyramidOptions::default(), cfg.cpu, &mut got)
                .unwrap();
            assert!(!want.is_empty());
            assert_eq!(got, want, "min height {min_height}");
            assert!(t.candidates >= got.len() && t.positions > 0);
            // The counting pass sees every position once, and the passing windows.
            let mut counts = CascadeCounts::new(acf.model.n_trees());
            run.count(&mut counts).unwrap();
            assert_eq!(counts.windows as usize, t.positions);
            assert_eq!(counts.passed as usize, t.candidates);
        }
    }

    #[test]
    fn the_tree_table_has_a_row_per_option_with_the_ratio() {
        let acf = detector(40, 0.3);
        let (w, h) = (160, 240);
        let px = image(w, h);
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        let rows = bench_trees("x.png", &img, &acf, 50.0, 1, CpuLevel::Scalar).unwrap();
        assert_eq!(
            rows.iter()
                .map(|r| r.upsampled.as_str())
                .collect::<Vec<_>>(),
            ["real", "approximated"]
        );
        let r0 = &rows[0];
        assert_eq!((r0.octaves_up, r0.width, r0.height), (1, 160, 240));
        // 40 trees: checkpoints 32 and the last tree, where the survivors are the windows
        // that passed.
        assert_eq!(r0.survivors.len(), 2);
        assert_eq!(r0.survivors[0].0, 32);
        assert!(r0.survivors[0].1 >= r0.survivors[1].1);
        assert_eq!(r0.survivors[1], (40, r0.candidates as u64));
        assert!(r0.mean_trees >= 1.0 && r0.mean_trees <= 40.0);
        let up0 = bench_trees("y.png", &img, &acf, 100.0, 1, CpuLevel::Scalar).unwrap();
        assert_eq!(up0.len(), 1);
        let mut with_hog = rows.clone();
        with_hog[1].hog_ms = Some(100.0);
        let text = tree_table("m.json", 40, &with_hog);
        assert!(
            text.starts_with("Boosted tree model: m.json (40 trees)."),
            "{text}"
        );
        assert!(text.contains("| x.png 160x240 | 1 | real | "), "{text}");
        let want = format!("{:.1}x |", 100.0 / with_hog[1].whole_ms.median_ms);
        let last = text.lines().last().unwrap();
        assert!(
            last.contains("| approximated |") && last.ends_with(&want),
            "{last}"
        );
        // Header and separator have the same number of columns as the rows.
        let cols = |l: &str| l.matches('|').count();
        let lines: Vec<&str> = text.lines().filter(|l| l.starts_with('|')).collect();
        assert!(lines.iter().all(|l| cols(l) == cols(lines[0])), "{text}");
    }
}
