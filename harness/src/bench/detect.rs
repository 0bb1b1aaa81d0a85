//! The detector engine on one thread, stage by stage: channels, pyramid (and its phases), dense
//! scoring at every scale, NMS, the whole frame; the scoring kernel's throughput against the
//! core's FMA peak (a plain FMA loop, measured in the same run), the SIMD scorer against the
//! scalar one, the 8-bit screen against dense scoring, and, as a peer, OpenCV's HOG people
//! detector on the same frames. With a boosted tree model ([`DetectBenchConfig::boosted`]) a
//! second table ([`trees`]): the soft cascade's trees per window and survivors, the stages and
//! the whole frame against the same HOG run, for the exact pyramid and, with upsampled scales,
//! the approximated one.

pub mod trees;

use super::hog::{ensure_hog, run_hog};
use super::{HogMode, HogNotice, Stat, stat, time};
use crate::models::{cpu_level, load_bank_model, load_model, timing_model};
use anyhow::{Context, Result};
use placed_detector::CpuLevel;
use placed_detector::chns::{ChnsWorkspace, chns_compute};
use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::nms::{Detection, nms_maxg};
use placed_detector::params::ChnsParams;
use placed_detector::pyramid::{Pyramid, PyramidTimes};
use placed_detector::score::quant::{QuantKernel, QuantMap, QuantModel, score_map_quant};
use placed_detector::score::{output_size, peak::measure_fma_peak, score_map, scorer_flops};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The model a benchmark times.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelSource {
    /// A fixed pseudo-random 64x128 model ([`timing_model`]).
    #[default]
    Timing,
    /// A model file.
    File(PathBuf),
    /// The model of a bank's place (a map frame number, or `fallback`), as the daemon loads it.
    Bank {
        /// The bank.
        bank: PathBuf,
        /// Map frame number or `fallback`.
        place: String,
    },
}

/// What `bench detect` runs; the defaults are the command's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectBenchConfig {
    /// Frame sizes (`WxH`) of built-in synthetic frames, used when `images` is empty.
    pub sizes: Vec<String>,
    /// Image files to time instead (e.g. PETS frames), in order.
    pub images: Vec<PathBuf>,
    /// The model.
    pub model: ModelSource,
    /// Timed repetitions per frame (after one warm-up).
    pub iters: usize,
    /// Smallest person height for the pyramid, pixels (100: no upsampling).
    pub min_height: f64,
    /// Detection threshold (default: -1 with a model file or bank, 3.0 with the timing model).
    pub threshold: Option<f32>,
    /// Scorer instruction set for the fast path, by name (default: the CPU's best).
    pub cpu: Option<String>,
    /// The OpenCV HOG peer.
    pub hog: HogMode,
    /// Upscale factor of the images for the HOG peer.
    pub hog_upscale: f64,
    /// Use the model's early-rejection cascade for the whole-frame timing.
    pub cascade: bool,
    /// Margin of the 8-bit screen timed beside dense scoring (score units).
    pub quant_margin: f32,
    /// Also write the results as JSON here.
    pub json: Option<PathBuf>,
    /// A boosted tree model (the toolbox's detector exported to JSON, see
    /// [`trees::load_boosted`]) timed on the same frames, in a table of its own.
    pub boosted: Option<PathBuf>,
}

/// The screen's margin when none is given (score units).
pub const DEFAULT_QUANT_MARGIN: f32 = 0.5;

impl Default for DetectBenchConfig {
    fn default() -> DetectBenchConfig {
        DetectBenchConfig {
            sizes: vec!["640x480".into(), "768x576".into()],
            images: Vec::new(),
            model: ModelSource::Timing,
            iters: 10,
            min_height: 100.0,
            threshold: None,
            cpu: None,
            hog: HogMode::Auto,
            hog_upscale: 1.0,
            cascade: false,
            quant_margin: DEFAULT_QUANT_MARGIN,
            json: None,
            boosted: None,
        }
    }
}

/// The pyramid's phases (as [`Pyramid::times`] reports them), over the timed runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PyramidPhases {
    /// RGB to LUV at full resolution.
    pub luv_ms: Stat,
    /// LUV resampled to the other real scales.
    pub luv_resample_ms: Stat,
    /// Channels at the real scales.
    pub real_channels_ms: Stat,
    /// Approximated scales (resampled, smoothed and padded).
    pub approx_ms: Stat,
    /// Smoothing and padding the real scales.
    pub smooth_pad_ms: Stat,
}

/// One frame's timings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameResult {
    /// The image's file name, or `synthetic WxH`.
    pub name: String,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Pyramid levels.
    pub scales: usize,
    /// Channels at full resolution.
    pub channels_ms: Stat,
    /// The whole pyramid.
    pub pyramid_ms: Stat,
    /// Its phases.
    pub pyramid_phases: PyramidPhases,
    /// Dense scoring of every level with the fast scorer.
    pub score_ms: Stat,
    /// The same with the scalar scorer.
    pub score_scalar_ms: Stat,
    /// NMS of the frame's candidates.
    pub nms_ms: Stat,
    /// Candidates before NMS.
    pub candidates: usize,
    /// The whole frame (`Detector::detect`).
    pub whole_ms: Stat,
    /// Boxes after NMS.
    pub detections: usize,
    /// The scoring kernel's throughput (median), GFLOP/s.
    pub kernel_gflops: f64,
    /// The OpenCV HOG peer's time, ms, when it ran.
    pub hog_ms: Option<f64>,
    /// Its boxes.
    pub hog_detections: Option<usize>,
    /// The 8-bit screen.
    pub screen: ScreenResult,
}

/// The 8-bit screen on one frame, against dense f32 scoring of the same pyramid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScreenResult {
    /// The integer kernel.
    pub kernel: String,
    /// Its margin.
    pub margin: f32,
    /// Quantising every level's features.
    pub quantise_ms: Stat,
    /// Quantising the model's weights, which `Detector::detect` redoes on every frame.
    pub model_quantise_ms: Stat,
    /// Quantising plus screening every level.
    pub screen_ms: Stat,
    /// The whole frame with the screen (pyramid, screen, exact rescoring, NMS).
    pub whole_ms: Stat,
    /// Windows rescored exactly per frame.
    pub rescored: usize,
    /// Largest |screened - exact| over windows whose exact score is above threshold - 1.
    pub max_error: f32,
    /// Windows above the threshold (every stride position, before NMS and the cap) that the
    /// screen ruled out: what the screen lost.
    pub lost: usize,
    /// Windows above the threshold, dense.
    pub above: usize,
    /// Boxes after NMS equal (same window, same score bits) with and without the screen.
    pub same_boxes: bool,
}

/// What `bench detect` measured. Serialises to the `--json` file (level, peak, threads,
/// frames); the rest is for the printed report ([`DetectReport::text`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DetectReport {
    /// The fast scorer's instruction set.
    pub cpu_level: String,
    /// The FMA peak measured in this run, GFLOP/s.
    pub fma_peak_gflops: f64,
    /// Threads used (one).
    pub threads: usize,
    /// Per frame.
    pub frames: Vec<FrameResult>,
    /// Per frame and pyramid option, with `--boosted`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub trees: Vec<trees::TreeResult>,
    /// The boosted model timed (its path) and its tree count.
    #[serde(skip)]
    pub tree_model: Option<(String, usize)>,
    /// The model timed.
    #[serde(skip)]
    pub model: String,
    /// Its window, pixels (width, height).
    #[serde(skip)]
    pub window: (f64, f64),
    /// The detection threshold.
    #[serde(skip)]
    pub threshold: f32,
    /// `f32` lanes per FMA of the peak loop.
    #[serde(skip)]
    pub fma_lanes: usize,
    /// Timed runs per frame.
    #[serde(skip)]
    pub iters: usize,
    /// The 1-minute load average at the end of the run.
    #[serde(skip)]
    pub load_average: String,
    /// Cores this thread may run on.
    #[serde(skip)]
    pub cores: usize,
}

fn parse_size(s: &str) -> Result<(usize, usize)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("size {s:?} is not WxH"))?;
    let (w, h): (usize, usize) = (w.trim().parse()?, h.trim().parse()?);
    anyhow::ensure!(
        w >= 64 && h >= 128 && w <= 8192 && h <= 8192,
        "size {s} out of range"
    );
    Ok((w, h))
}

fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .context("image buffer")?;
    buf.save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Times every frame and writes `cfg.json` if asked; `notice` hears what happens to the HOG
/// peer (installing, skipped).
pub fn run(cfg: &DetectBenchConfig, notice: &mut dyn FnMut(HogNotice)) -> Result<DetectReport> {
    let model = match &cfg.model {
        ModelSource::File(p) => load_model(p)?,
        ModelSource::Bank { bank, place } => load_bank_model(bank, place)?,
        ModelSource::Timing => timing_model(),
    };
    let trained = cfg.model != ModelSource::Timing;
    let threshold = cfg.threshold.unwrap_or(if trained { -1.0 } else { 3.0 });
    let dcfg = DetectorConfig {
        threshold,
        min_height: cfg.min_height,
        cpu: cpu_level(cfg.cpu.as_deref())?,
        cascade: cfg.cascade,
        ..DetectorConfig::default()
    };
    anyhow::ensure!(
        !cfg.cascade || model.cascade.is_some(),
        "--cascade needs a --model with a calibrated cascade"
    );
    let tmp = std::env::temp_dir().join(format!("placed-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let mut inputs: Vec<(String, RgbImage, PathBuf)> = Vec::new();
    if !cfg.images.is_empty() {
        for path in &cfg.images {
            let img = RgbImage::open(path)?;
            let name = path.file_name().map_or_else(
                || path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            inputs.push((name, img, path.clone()));
        }
    } else {
        for (k, s) in cfg.sizes.iter().enumerate() {
            let (w, h) = parse_size(s)?;
            let (img, _) = crate::synth::frame(w, h, 1000 + k as u64, 4);
            let path = tmp.join(format!("synthetic-{w}x{h}.png"));
            write_png(&path, &img)?;
            inputs.push((format!("synthetic {w}x{h}"), img, path));
        }
    }
    let boosted = cfg
        .boosted
        .as_deref()
        .map(trees::load_boosted)
        .transpose()?;
    let peak = measure_fma_peak(dcfg.cpu, 0.3);
    let hog = ensure_hog(cfg.hog, notice)?;
    let mut frames = Vec::new();
    let mut tree_rows = Vec::new();
    for (name, img, path) in &inputs {
        let mut r = bench_frame(name, img, &model, &dcfg, cfg.iters, cfg.quant_margin)?;
        if hog {
            let h = run_hog(
                std::slice::from_ref(path),
                cfg.hog_upscale,
                cfg.iters.div_ceil(3),
            )?;
            r.hog_ms = h.first().map(|x| x.0);
            r.hog_detections = h.first().map(|x| x.1);
        }
        if let Some(acf) = &boosted {
            let mut rows =
                trees::bench_trees(name, &img.view(), acf, cfg.min_height, cfg.iters, dcfg.cpu)?;
            for t in &mut rows {
                t.hog_ms = r.hog_ms;
            }
            tree_rows.extend(rows);
        }
        frames.push(r);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let source = match &cfg.model {
        ModelSource::File(p) => p.display().to_string(),
        ModelSource::Bank { bank, place } => format!("{} place {place}", bank.display()),
        ModelSource::Timing => "built-in timing model (pseudo-random weights)".into(),
    };
    let report = DetectReport {
        cpu_level: dcfg.cpu.to_string(),
        fma_peak_gflops: peak.gflops(),
        threads: 1,
        frames,
        trees: tree_rows,
        tree_model: cfg
            .boosted
            .as_ref()
            .zip(boosted.as_ref())
            .map(|(p, a)| (p.display().to_string(), a.model.n_trees())),
        model: source,
        window: (model.geometry.window_w, model.geometry.window_h),
        threshold,
        fma_lanes: peak.lanes,
        iters: cfg.iters,
        load_average: crate::sys::load_average(),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    if let Some(p) = &cfg.json {
        std::fs::write(p, crate::sorted_json(&report)?)?;
    }
    Ok(report)
}

fn bench_frame(
    name: &str,
    img: &RgbImage,
    model: &Model,
    cfg: &DetectorConfig,
    iters: usize,
    margin: f32,
) -> Result<FrameResult> {
    let view = img.view();
    let p = cfg.pyramid_for(model);
    let mut ws = ChnsWorkspace::new();
    let mut chns = FeatureMap::new();
    let channels_ms = time(iters, || {
        chns_compute(&view, &ChnsParams::default(), &mut ws, &mut chns).unwrap()
    });
    let mut pyr = Pyramid::new();
    let mut phases: Vec<PyramidTimes> = Vec::with_capacity(iters + 1);
    let pyramid_ms = time(iters, || {
        pyr.compute(&view, &p).unwrap();
        phases.push(pyr.times());
    });
    let phase = |f: fn(&PyramidTimes) -> Duration| stat(phases.iter().skip(1).map(f).collect());
    let pyramid_phases = PyramidPhases {
        luv_ms: phase(|t| t.luv),
        luv_resample_ms: phase(|t| t.luv_resample),
        real_channels_ms: phase(|t| t.channels),
        approx_ms: phase(|t| t.approx),
        smooth_pad_ms: phase(|t| t.smooth_pad),
    };
    let mut scores = Vec::new();
    let mut flops = 0.0;
    let score_all = |level: CpuLevel, scores: &mut Vec<f32>| {
        let mut f = 0.0;
        for lvl in pyr.levels() {
            let v = lvl.data.view();
            if let Some((w, h)) = output_size(&v, &model.packed) {
                if scores.len() < w * h {
                    scores.resize(w * h, 0.0);
                }
                score_map(level, &v, &model.packed, &mut scores[..w * h]).unwrap();
                f += scorer_flops(w, h, &model.packed);
            }
        }
        f
    };
    let score_ms = time(iters, || flops = score_all(cfg.cpu, &mut scores));
    let score_scalar_ms = time(iters.div_ceil(3), || {
        score_all(CpuLevel::Scalar, &mut scores);
    });
    let mut det = Detector::new();
    let mut out: Vec<Detection> = Vec::new();
    let whole_ms = time(iters, || {
        det.detect(&view, model, cfg, &mut out).unwrap();
    });
    // NMS alone on the frame's candidates (re-run on a copy each time).
    let mut cands = Vec::new();
    let t = det.detect(
        &view,
        model,
        &DetectorConfig {
            nms_overlap: f32::INFINITY,
            ..cfg.clone()
        },
        &mut cands,
    )?;
    let mut work = Vec::with_capacity(cands.len());
    let mut keep = Vec::new();
    let nms_ms = time(iters, || {
        work.clear();
        work.extend_from_slice(&cands);
        nms_maxg(&mut work, cfg.nms_overlap, &mut keep);
    });
    let screen = bench_screen(&view, model, cfg, &pyr, iters, &out, margin)?;
    Ok(FrameResult {
        name: name.to_string(),
        width: img.width,
        height: img.height,
        scales: pyr.levels().len(),
        channels_ms,
        pyramid_ms,
        pyramid_phases,
        score_ms,
        score_scalar_ms,
        nms_ms,
        candidates: t.candidates,
        whole_ms,
        detections: out.len(),
        kernel_gflops: flops / (score_ms.median_ms * 1e-3) / 1e9,
        hog_ms: None,
        hog_detections: None,
        screen,
    })
}

/// Times the 8-bit screen on the pyramid `pyr` and measures what it costs against dense
/// scoring: its error near the threshold, the windows above the threshold it rules out, and
/// whether the boxes after NMS are the same as `dense_boxes`.
fn bench_screen(
    view: &placed_detector::image::RgbView,
    model: &Model,
    cfg: &DetectorConfig,
    pyr: &Pyramid,
    iters: usize,
    dense_boxes: &[Detection],
    margin: f32,
) -> Result<ScreenResult> {
    let kernel = QuantKernel::for_level(cfg.cpu);
    let qmodel = QuantModel::from_packed(&model.packed);
    let mut qmap = QuantMap::new();
    let mut scores = Vec::new();
    let mut requant = QuantModel::from_packed(&model.packed);
    let model_quantise_ms = time(iters, || requant.assign(&model.packed));
    let quantise_ms = time(iters, || {
        for lvl in pyr.levels() {
            qmap.assign_bounded(&lvl.data.view(), Some(lvl.max))
                .unwrap();
        }
    });
    let screen_ms = time(iters, || {
        for lvl in pyr.levels() {
            let v = lvl.data.view();
            if let Some((w, h)) = output_size(&v, &model.packed) {
                if scores.len() < w * h {
                    scores.resize(w * h, 0.0);
                }
                qmap.assign_bounded(&v, Some(lvl.max)).unwrap();
                score_map_quant(kernel, &qmap, &qmodel, &mut scores[..w * h]).unwrap();
            }
        }
    });
    // Error and loss, level by level, against the dense map.
    let step = model.geometry.stride / model.geometry.shrink;
    let (mut max_error, mut lost, mut above) = (0.0f32, 0usize, 0usize);
    let mut dense = Vec::new();
    for lvl in pyr.levels() {
        let v = lvl.data.view();
        let Some((w, h)) = output_size(&v, &model.packed) else {
            continue;
        };
        scores.resize(scores.len().max(w * h), 0.0);
        dense.resize(dense.len().max(w * h), 0.0);
        qmap.assign_bounded(&v, Some(lvl.max))?;
        score_map_quant(kernel, &qmap, &qmodel, &mut scores[..w * h])?;
        score_map(cfg.cpu, &v, &model.packed, &mut dense[..w * h])?;
        for r in (0..h).step_by(step) {
            for c in (0..w).step_by(step) {
                let (q, d) = (scores[r * w + c], dense[r * w + c]);
                if d > cfg.threshold - 1.0 {
                    max_error = max_error.max((q - d).abs());
                }
                if d > cfg.threshold {
                    above += 1;
                    if q <= cfg.threshold - margin {
                        lost += 1;
                    }
                }
            }
        }
    }
    let qcfg = DetectorConfig {
        quant_margin: Some(margin),
        ..cfg.clone()
    };
    let mut det = Detector::new();
    let mut out: Vec<Detection> = Vec::new();
    let mut rescored = 0;
    let whole_ms = time(iters, || {
        rescored = det.detect(view, model, &qcfg, &mut out).unwrap().rescored;
    });
    // The screen's boxes are exact scores (scalar order); dense ones are the SIMD kernel's:
    // compare windows, and scores to rounding.
    let same_boxes = out.len() == dense_boxes.len()
        && out.iter().zip(dense_boxes).all(|(a, b)| {
            (a.level, a.row, a.col) == (b.level, b.row, b.col)
                && (a.score - b.score).abs() <= 1e-4 * (1.0 + b.score.abs())
        });
    Ok(ScreenResult {
        kernel: kernel.name().to_string(),
        margin,
        quantise_ms,
        model_quantise_ms,
        screen_ms,
        whole_ms,
        rescored,
        max_error,
        lost,
        above,
        same_boxes,
    })
}

impl DetectReport {
    /// The report as `bench detect` prints it: the model, then markdown tables (the stages,
    /// the 8-bit screen, the pyramid's phases) and the machine's load.
    pub fn text(&self) -> String {
        let mut s = String::new();
        macro_rules! out {
            ($($t:tt)*) => {
                let _ = writeln!(s, $($t)*);
            };
        }
        out!(
            "model: {}, {}x{} window, threshold {}",
            self.model,
            self.window.0,
            self.window.1,
            self.threshold
        );
        out!(
            "placectl bench detect: one thread, scorer {} , {} timed runs per frame (median, min in brackets)",
            self.cpu_level,
            self.iters
        );
        out!(
            "load average at the start of the report: {}",
            self.load_average
        );
        out!(
            "FMA peak measured in this run: {:.1} GFLOP/s ({} lanes)",
            self.fma_peak_gflops,
            self.fma_lanes
        );
        out!();
        out!(
            "| frame | scales | channels ms | pyramid ms | scoring ms | scalar scoring ms | SIMD/scalar | kernel GFLOP/s (of peak) | NMS ms (cands) | whole frame ms | OpenCV HOG ms | HOG / ours |"
        );
        out!("|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &self.frames {
            let hog = r.hog_ms.map_or("skipped".into(), |h| format!("{h:.1}"));
            let ratio = r
                .hog_ms
                .map_or("-".into(), |h| format!("{:.1}x", h / r.whole_ms.median_ms));
            out!(
                "| {} {}x{} | {} | {:.2} ({:.2}) | {:.2} ({:.2}) | {:.2} ({:.2}) | {:.1} | {:.1}x | {:.1} ({:.0}%) | {:.2} ({}) | {:.2} ({:.2}) | {} | {} |",
                r.name,
                r.width,
                r.height,
                r.scales,
                r.channels_ms.median_ms,
                r.channels_ms.min_ms,
                r.pyramid_ms.median_ms,
                r.pyramid_ms.min_ms,
                r.score_ms.median_ms,
                r.score_ms.min_ms,
                r.score_scalar_ms.median_ms,
                r.score_scalar_ms.median_ms / r.score_ms.median_ms,
                r.kernel_gflops,
                100.0 * r.kernel_gflops / self.fma_peak_gflops,
                r.nms_ms.median_ms,
                r.candidates,
                r.whole_ms.median_ms,
                r.whole_ms.min_ms,
                hog,
                ratio
            );
        }
        out!();
        out!(
            "The 8-bit screen (`--quant-margin`, `detect --quant-margin`): every window scored with \
         7-bit features x 8-bit weights, then exactly where the screen is above threshold - margin. \
         Screen = quantising every level + the integer kernel, against dense f32 scoring of the same \
         pyramid; lost = windows above the threshold (dense) that the screen ruled out; same boxes = \
         the boxes after NMS are the dense ones (windows, and scores to rounding)."
        );
        out!();
        out!(
            "| frame | screen kernel | margin | model quantise ms (per frame) | quantise ms | screen ms | dense scoring / screen | max error near threshold | rescored | lost / above threshold | same boxes | whole frame, screen ms | whole dense / screen | OpenCV HOG / screen |"
        );
        out!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &self.frames {
            let q = &r.screen;
            let ratio = r
                .hog_ms
                .map_or("-".into(), |h| format!("{:.1}x", h / q.whole_ms.median_ms));
            out!(
                "| {} | {} | {} | {:.4} ({:.2}% of the frame) | {:.2} | {:.2} ({:.2}) | {:.2}x | {:.3} | {} | {} / {} | {} | {:.2} ({:.2}) | {:.2}x | {} |",
                r.name,
                q.kernel,
                q.margin,
                q.model_quantise_ms.median_ms,
                100.0 * q.model_quantise_ms.median_ms / q.whole_ms.median_ms,
                q.quantise_ms.median_ms,
                q.screen_ms.median_ms,
                q.screen_ms.min_ms,
                r.score_ms.median_ms / q.screen_ms.median_ms,
                q.max_error,
                q.rescored,
                q.lost,
                q.above,
                if q.same_boxes { "yes" } else { "no" },
                q.whole_ms.median_ms,
                q.whole_ms.min_ms,
                r.whole_ms.median_ms / q.whole_ms.median_ms,
                ratio
            );
        }
        out!();
        out!(
            "Pyramid phases (median ms): LUV at full size, LUV resampled to the other real scales, \
         channels at the real scales, approximated scales (resampled, smoothed, padded), \
         smoothing and padding of the real scales."
        );
        out!();
        out!(
            "| frame | scales | LUV | LUV resample | real channels | approximated | smooth+pad real | pyramid | target <= 5 ms (640x480, 19 scales) |"
        );
        out!("|---|---|---|---|---|---|---|---|---|");
        for r in &self.frames {
            let ph = &r.pyramid_phases;
            // The pyramid's speed target (docs/benchmarks.md, "Against the speed targets") is for
            // 640x480 with 19 scales only.
            let verdict = if (r.width, r.height, r.scales) == (640, 480, 19) {
                if r.pyramid_ms.median_ms <= 5.0 {
                    "met"
                } else {
                    "not met"
                }
            } else {
                "-"
            };
            out!(
                "| {} {}x{} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
                r.name,
                r.width,
                r.height,
                r.scales,
                ph.luv_ms.median_ms,
                ph.luv_resample_ms.median_ms,
                ph.real_channels_ms.median_ms,
                ph.approx_ms.median_ms,
                ph.smooth_pad_ms.median_ms,
                r.pyramid_ms.median_ms,
                verdict
            );
        }
        out!();
        if let Some((model, n_trees)) = &self.tree_model {
            s.push_str(&trees::tree_table(model, *n_trees, &self.trees));
            out!();
        }
        let (load, cores) = (&self.load_average, self.cores);
        out!("load average: {load} ({cores} cores)");
        if load.parse::<f64>().is_ok_and(|l| l > cores as f64 * 0.5) {
            out!(
                "warning: the machine is busy, so these times (and the 5 ms verdict, which is on the \
             median) are inflated; compare ratios within this run, minimum times in brackets"
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_are_the_commands() {
        let c = DetectBenchConfig::default();
        assert_eq!(c.sizes, ["640x480", "768x576"]);
        assert_eq!((c.iters, c.min_height, c.hog_upscale), (10, 100.0, 1.0));
        assert_eq!((c.hog, c.quant_margin), (HogMode::Auto, 0.5));
        assert_eq!(c.model, ModelSource::Timing);
        let c: DetectBenchConfig =
            serde_json::from_str(r#"{"model": {"bank": {"bank": "b.bank", "place": "12"}}}"#)
                .unwrap();
        assert_eq!(
            c.model,
            ModelSource::Bank {
                bank: "b.bank".into(),
                place: "12".into()
            }
        );
    }

    #[test]
    fn sizes_are_checked() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert!(parse_size("32x32").is_err());
        assert!(parse_size("640").is_err());
    }

    #[test]
    fn a_small_frame_is_timed_and_reported() {
        let dir = tempfile::tempdir().unwrap();
        let json = dir.path().join("bench.json");
        let cfg = DetectBenchConfig {
            sizes: vec!["160x128".into()],
            iters: 1,
            hog: HogMode::Skip,
            cpu: Some("scalar".into()),
            json: Some(json.clone()),
            ..DetectBenchConfig::default()
        };
        let r = run(&cfg, &mut |_| panic!("no HOG notice when skipped")).unwrap();
        assert_eq!(r.frames.len(), 1);
        let f = &r.frames[0];
        assert_eq!(
            (f.name.as_str(), f.width, f.height),
            ("synthetic 160x128", 160, 128)
        );
        assert!(f.scales > 0 && f.whole_ms.median_ms > 0.0);
        assert_eq!((f.hog_ms, f.hog_detections), (None, None));
        let text = r.text();
        assert!(text.starts_with(
            "model: built-in timing model (pseudo-random weights), 64x128 window, threshold 3\n"
        ));
        assert!(text.contains("| synthetic 160x128 160x128 |"), "{text}");
        // The JSON file: the level, the peak, one thread, the frames; keys sorted.
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(keys, ["cpu_level", "fma_peak_gflops", "frames", "threads"]);
        assert_eq!(v["cpu_level"], "scalar");
        assert_eq!(v["frames"][0]["hog_ms"], serde_json::Value::Null);
        assert_eq!(v["frames"][0]["screen"]["margin"], 0.5);
    }
}
