//! `placectl bench …`: benchmarks that print ratios against a baseline measured in the same run.
//!
//! `bench detect` times the engine stage by stage on one thread (channels, pyramid, dense
//! scoring at every scale, NMS, the whole frame), the scoring kernel's throughput against the
//! core's FMA peak (a plain FMA loop, measured in the same run), the SIMD scorer against the
//! scalar one, and, as a peer, OpenCV's HOG people detector on the same frames.

use crate::cmd::detect::{cpu_level, load_bank_model, load_model};
use crate::frames::{FrameRanges, list_frames};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use placed_detector::CpuLevel;
use placed_detector::chns::{ChnsWorkspace, chns_compute};
use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::nms::{Detection, nms_maxg};
use placed_detector::params::{ChnsParams, ModelGeometry};
use placed_detector::pyramid::{Pyramid, PyramidTimes};
use placed_detector::score::quant::{QuantKernel, QuantMap, QuantModel, score_map_quant};
use placed_detector::score::{
    PackedModel, output_size, peak::measure_fma_peak, score_map, scorer_flops,
};

/// The screen's margin when `--quant-margin` is not given (score units).
const DEFAULT_QUANT_MARGIN: f32 = 0.5;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Arguments of `placectl bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Subcommand, Debug)]
enum BenchWhat {
    /// The detector engine, stage by stage, against the FMA peak, the scalar scorer and OpenCV HOG.
    Detect(DetectBench),
    /// Bank building speed: models per second for N = 10 and 100, warm vs cold start.
    Bank(BankBench),
    /// Latency of the daemon end to end and per stage, against raw iceoryx2 in the same run.
    Latency(crate::cmd::latency::LatencyArgs),
}

/// Arguments of `placectl bench bank`.
#[derive(Args, Debug)]
pub struct BankBench {
    /// A route recording (default: a built-in synthetic route is rendered).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Generic model to warm-start from (default: the demo's, trained on the fly).
    #[arg(long)]
    generic: Option<PathBuf>,
    /// Place models built per configuration.
    #[arg(long, default_value_t = 12)]
    models: usize,
    /// Place sizes to time.
    #[arg(long, value_delimiter = ',', default_value = "10,100")]
    n: Vec<usize>,
    /// Mining rounds per model.
    #[arg(long, default_value_t = 20)]
    rounds: usize,
}

/// Arguments of `placectl bench detect`.
#[derive(Args, Debug)]
pub struct DetectBench {
    /// Frame sizes of the built-in synthetic frames (ignored with --images).
    #[arg(long, default_value = "640x480,768x576", value_delimiter = ',')]
    sizes: Vec<String>,
    /// Real images to time instead (a file or directory); e.g. PETS frames.
    #[arg(long)]
    images: Option<PathBuf>,
    /// Frames of --images to use, e.g. `398-405`.
    #[arg(long)]
    frames: Option<FrameRanges>,
    /// Model file (default: a fixed pseudo-random 64x128 model).
    #[arg(long, conflicts_with = "bank")]
    model: Option<PathBuf>,
    /// Take the model from a bank instead (with `--place`), as `detect --bank`.
    #[arg(long, requires = "place")]
    bank: Option<PathBuf>,
    /// With `--bank`: the map frame whose place model to time, or `fallback`.
    #[arg(long, requires = "bank")]
    place: Option<String>,
    /// Timed repetitions per frame (after one warm-up).
    #[arg(long, default_value_t = 10)]
    iters: usize,
    /// Smallest person height for the pyramid, pixels (100: no upsampling).
    #[arg(long, default_value_t = 100.0)]
    min_height: f64,
    /// Detection threshold (default: -1 with a model or bank, 3.0 without).
    #[arg(long, allow_hyphen_values = true)]
    threshold: Option<f32>,
    /// Scorer instruction set for the fast path (default: best).
    #[arg(long)]
    cpu: Option<String>,
    /// OpenCV HOG peer: `auto` (pip-installs it if missing), `skip`, `require`.
    #[arg(long, default_value = "auto")]
    hog: String,
    /// Upscale factor of the images for the HOG peer.
    #[arg(long, default_value_t = 1.0)]
    hog_upscale: f64,
    /// Use the model's early-rejection cascade for the whole-frame timing.
    #[arg(long)]
    cascade: bool,
    /// Margin of the 8-bit screen timed beside dense scoring [default: 0.5].
    #[arg(long, allow_hyphen_values = true)]
    quant_margin: Option<f32>,
    /// Also write the results as JSON here (default: not written).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs a benchmark.
pub fn run(a: &BenchArgs) -> Result<()> {
    match &a.what {
        BenchWhat::Detect(d) => bench_detect(d),
        BenchWhat::Bank(b) => bench_bank(b),
        BenchWhat::Latency(l) => crate::cmd::latency::run(l),
    }
}

/// Median and minimum of repeated timings.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
struct Stat {
    median_ms: f64,
    min_ms: f64,
}

fn stat(mut v: Vec<Duration>) -> Stat {
    v.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    Stat {
        median_ms: ms(v[v.len() / 2]),
        min_ms: ms(v[0]),
    }
}

fn time<F: FnMut()>(iters: usize, mut f: F) -> Stat {
    f();
    stat(
        (0..iters.max(1))
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed()
            })
            .collect(),
    )
}

/// A fixed pseudo-random model of the toolbox's INRIA geometry (for timing only).
pub fn timing_model() -> Model {
    let g = ModelGeometry::inria();
    let n = g.cells_w() * g.cells_h() * 10;
    let mut rng = crate::synth::Rng::new(42);
    let w: Vec<f32> = (0..n).map(|_| rng.range(-0.05, 0.05)).collect();
    Model {
        geometry: g.clone(),
        lambdas: [0.0, 0.1105, 0.1083],
        packed: PackedModel::pack(g.cells_w(), g.cells_h(), 10, &w, -0.2).unwrap(),
        cascade: None,
    }
}

/// The pyramid's phases (as [`Pyramid::times`] reports them), over the timed runs.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
struct PyramidPhases {
    /// RGB to LUV at full resolution.
    luv_ms: Stat,
    /// LUV resampled to the other real scales.
    luv_resample_ms: Stat,
    /// Channels at the real scales.
    real_channels_ms: Stat,
    /// Approximated scales (resampled, smoothed and padded).
    approx_ms: Stat,
    /// Smoothing and padding the real scales.
    smooth_pad_ms: Stat,
}

#[derive(Debug, serde::Serialize)]
struct FrameResult {
    name: String,
    width: usize,
    height: usize,
    scales: usize,
    channels_ms: Stat,
    pyramid_ms: Stat,
    pyramid_phases: PyramidPhases,
    score_ms: Stat,
    score_scalar_ms: Stat,
    nms_ms: Stat,
    candidates: usize,
    whole_ms: Stat,
    detections: usize,
    kernel_gflops: f64,
    hog_ms: Option<f64>,
    hog_detections: Option<usize>,
    screen: ScreenResult,
}

/// The 8-bit screen on one frame, against dense f32 scoring of the same pyramid.
#[derive(Debug, serde::Serialize)]
struct ScreenResult {
    kernel: &'static str,
    margin: f32,
    /// Quantising every level's features.
    quantise_ms: Stat,
    /// Quantising the model's weights, which `Detector::detect` redoes on every frame.
    model_quantise_ms: Stat,
    /// Quantising plus screening every level.
    screen_ms: Stat,
    /// The whole frame with the screen (pyramid, screen, exact rescoring, NMS).
    whole_ms: Stat,
    /// Windows rescored exactly per frame.
    rescored: usize,
    /// Largest |screened - exact| over windows whose exact score is above threshold - 1.
    max_error: f32,
    /// Windows above the threshold (every stride position, before NMS and the cap) that the
    /// screen ruled out: what the screen lost.
    lost: usize,
    /// Windows above the threshold, dense.
    above: usize,
    /// Boxes after NMS equal (same window, same score bits) with and without the screen.
    same_boxes: bool,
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
        kernel: kernel.name(),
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

fn python_has_cv2() -> bool {
    Command::new("python3")
        .args([
            "-c",
            "import cv2; assert cv2.__version__.split('.')[0] == '4'",
        ])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn ensure_hog(mode: &str) -> Result<bool> {
    match mode {
        "skip" => return Ok(false),
        "auto" | "require" => {}
        m => anyhow::bail!("--hog must be auto, skip or require, not {m:?}"),
    }
    if python_has_cv2() {
        return Ok(true);
    }
    eprintln!(
        "bench: OpenCV 4 not importable; installing opencv-python-headless<5 with pip (the HOG peer)..."
    );
    let ok = Command::new("python3")
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--root-user-action=ignore",
            "opencv-python-headless>=4,<5",
        ])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok && python_has_cv2() {
        return Ok(true);
    }
    anyhow::ensure!(
        mode != "require",
        "the OpenCV HOG peer is required but opencv-python-headless 4.x could not be installed"
    );
    eprintln!(
        "bench: SKIPPED the OpenCV HOG peer: opencv-python-headless 4.x could not be installed"
    );
    Ok(false)
}

fn run_hog(paths: &[PathBuf], upscale: f64, repeats: usize) -> Result<Vec<(f64, usize)>> {
    let script = std::env::temp_dir().join(format!("placed-hog-peer-{}.py", std::process::id()));
    std::fs::write(&script, include_str!("../../assets/hog_peer.py"))?;
    let mut cmd = Command::new("python3");
    cmd.arg(&script)
        .arg(upscale.to_string())
        .arg(repeats.to_string())
        .args(paths)
        .env("OMP_NUM_THREADS", "1");
    let out = cmd.output().context("running the HOG peer")?;
    let _ = std::fs::remove_file(&script);
    anyhow::ensure!(
        out.status.success(),
        "HOG peer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).context("HOG peer output")?;
    let frames = v["frames"]
        .as_array()
        .context("HOG peer output has no frames")?;
    Ok(frames
        .iter()
        .map(|f| {
            (
                f["ms"].as_f64().unwrap_or(f64::NAN),
                f["boxes"].as_array().map_or(0, |b| b.len()),
            )
        })
        .collect())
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

fn bench_detect(a: &DetectBench) -> Result<()> {
    let model = match (&a.model, &a.bank, &a.place) {
        (Some(p), _, _) => load_model(p)?,
        (None, Some(b), Some(place)) => load_bank_model(b, place)?,
        _ => timing_model(),
    };
    let trained = a.model.is_some() || a.bank.is_some();
    let threshold = a.threshold.unwrap_or(if trained { -1.0 } else { 3.0 });
    let cfg = DetectorConfig {
        threshold,
        min_height: a.min_height,
        cpu: cpu_level(a.cpu.as_deref())?,
        cascade: a.cascade,
        ..DetectorConfig::default()
    };
    anyhow::ensure!(
        !a.cascade || model.cascade.is_some(),
        "--cascade needs a --model with a calibrated cascade"
    );
    let tmp = std::env::temp_dir().join(format!("placed-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let mut inputs: Vec<(String, RgbImage, PathBuf)> = Vec::new();
    if let Some(dir) = &a.images {
        for f in list_frames(dir, a.frames.as_ref())? {
            let img = RgbImage::open(&f.path)?;
            inputs.push((
                f.path.file_name().unwrap().to_string_lossy().into_owned(),
                img,
                f.path.clone(),
            ));
        }
    } else {
        for (k, s) in a.sizes.iter().enumerate() {
            let (w, h) = parse_size(s)?;
            let (img, _) = crate::synth::frame(w, h, 1000 + k as u64, 4);
            let path = tmp.join(format!("synthetic-{w}x{h}.png"));
            write_png(&path, &img)?;
            inputs.push((format!("synthetic {w}x{h}"), img, path));
        }
    }
    let peak = measure_fma_peak(cfg.cpu, 0.3);
    let hog = ensure_hog(&a.hog)?;
    let mut results = Vec::new();
    for (name, img, path) in &inputs {
        let margin = a.quant_margin.unwrap_or(DEFAULT_QUANT_MARGIN);
        let mut r = bench_frame(name, img, &model, &cfg, a.iters, margin)?;
        if hog {
            let h = run_hog(
                std::slice::from_ref(path),
                a.hog_upscale,
                a.iters.div_ceil(3),
            )?;
            r.hog_ms = h.first().map(|x| x.0);
            r.hog_detections = h.first().map(|x| x.1);
        }
        results.push(r);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let source = match (&a.model, &a.bank, &a.place) {
        (Some(p), _, _) => p.display().to_string(),
        (None, Some(b), Some(place)) => format!("{} place {place}", b.display()),
        _ => "built-in timing model (pseudo-random weights)".into(),
    };
    println!(
        "model: {source}, {}x{} window, threshold {threshold}",
        model.geometry.window_w, model.geometry.window_h
    );
    print_report(&results, &peak, &cfg, a);
    if let Some(p) = &a.json {
        let v = serde_json::json!({
            "cpu_level": cfg.cpu.to_string(),
            "fma_peak_gflops": peak.gflops(),
            "threads": 1,
            "frames": results,
        });
        std::fs::write(p, serde_json::to_string_pretty(&v)?)?;
    }
    Ok(())
}

fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .context("image buffer")?;
    buf.save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn print_report(
    rs: &[FrameResult],
    peak: &placed_detector::score::peak::PeakResult,
    cfg: &DetectorConfig,
    a: &DetectBench,
) {
    println!(
        "placectl bench detect: one thread, scorer {} , {} timed runs per frame (median, min in brackets)",
        cfg.cpu, a.iters
    );
    println!(
        "load average at the start of the report: {}",
        load_average()
    );
    println!(
        "FMA peak measured in this run: {:.1} GFLOP/s ({} lanes)",
        peak.gflops(),
        peak.lanes
    );
    println!();
    println!(
        "| frame | scales | channels ms | pyramid ms | scoring ms | scalar scoring ms | SIMD/scalar | kernel GFLOP/s (of peak) | NMS ms (cands) | whole frame ms | OpenCV HOG ms | HOG / ours |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rs {
        let hog = r.hog_ms.map_or("skipped".into(), |h| format!("{h:.1}"));
        let ratio = r
            .hog_ms
            .map_or("-".into(), |h| format!("{:.1}x", h / r.whole_ms.median_ms));
        println!(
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
            100.0 * r.kernel_gflops / peak.gflops(),
            r.nms_ms.median_ms,
            r.candidates,
            r.whole_ms.median_ms,
            r.whole_ms.min_ms,
            hog,
            ratio
        );
    }
    println!();
    println!(
        "The 8-bit screen (`--quant-margin`, `detect --quant-margin`): every window scored with \
         7-bit features x 8-bit weights, then exactly where the screen is above threshold - margin. \
         Screen = quantising every level + the integer kernel, against dense f32 scoring of the same \
         pyramid; lost = windows above the threshold (dense) that the screen ruled out; same boxes = \
         the boxes after NMS are the dense ones (windows, and scores to rounding)."
    );
    println!();
    println!(
        "| frame | screen kernel | margin | model quantise ms (per frame) | quantise ms | screen ms | dense scoring / screen | max error near threshold | rescored | lost / above threshold | same boxes | whole frame, screen ms | whole dense / screen | OpenCV HOG / screen |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rs {
        let q = &r.screen;
        let ratio = r
            .hog_ms
            .map_or("-".into(), |h| format!("{:.1}x", h / q.whole_ms.median_ms));
        println!(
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
    println!();
    println!(
        "Pyramid phases (median ms): LUV at full size, LUV resampled to the other real scales, \
         channels at the real scales, approximated scales (resampled, smoothed, padded), \
         smoothing and padding of the real scales."
    );
    println!();
    println!(
        "| frame | scales | LUV | LUV resample | real channels | approximated | smooth+pad real | pyramid | target <= 5 ms (640x480, 19 scales) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in rs {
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
        println!(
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
    println!();
    let load = load_average();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("load average: {load} ({cores} cores)");
    if load.parse::<f64>().is_ok_and(|l| l > cores as f64 * 0.5) {
        println!(
            "warning: the machine is busy, so these times (and the 5 ms verdict, which is on the \
             median) are inflated; compare ratios within this run, minimum times in brackets"
        );
    }
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// CPU time (user + system) of this process so far, all threads, seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes one `rusage` into the zeroed struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

fn bench_bank(a: &BankBench) -> Result<()> {
    let tmp = std::env::temp_dir().join(format!("placed-bench-bank-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let data = match &a.data {
        Some(d) => d.clone(),
        None => {
            let d = tmp.join("route");
            let cfg = placed_dataset::synth::SynthConfig {
                frames_per_lap: 200,
                ..Default::default()
            };
            placed_dataset::synth::generate(&cfg, &d)?;
            d
        }
    };
    let generic = match &a.generic {
        Some(g) => g.clone(),
        None => {
            crate::cmd::demo::run_quiet(
                &tmp.join("demo"),
                &crate::cmd::demo::WorldGeneric::demo(100, 5, 1),
            )?;
            tmp.join("demo/generic.model")
        }
    };
    println!(
        "placectl bench bank: {} models per configuration, up to {} mining rounds, {} threads",
        a.models,
        a.rounds,
        rayon::current_num_threads()
    );
    let args = |n: usize, cold: bool, limit: usize, out: PathBuf| crate::cmd::build::BuildArgs {
        data: data.clone(),
        laps: None,
        lap: 1,
        n: n.to_string(),
        place: "time".into(),
        generic: generic.clone(),
        rounds: a.rounds,
        avoid_iou: 0.1,
        positives: None,
        shard: None,
        out,
        limit: Some(limit),
        cold,
        shard_only: false,
    };
    // What every build does once whatever its size (read the lap, crop the positives): timed
    // alone (a build of no model) and taken out of the per-model time.
    let lap_frames = placed_dataset::Route::open(&data, None)?
        .frames_of_lap(1)
        .len();
    let (t, c) = (Instant::now(), cpu_seconds());
    crate::cmd::build::build(&args(10, false, 0, tmp.join("setup.bank")))?;
    let setup = t.elapsed().as_secs_f64();
    let setup_cpu = cpu_seconds() - c;
    println!(
        "per-build set-up (read the {lap_frames}-frame lap, crop its positives): {setup:.1} s"
    );
    println!();
    println!(
        "(load average at the start {}; CPU s/model is the time on all cores, which other \
         processes on the machine do not inflate as much as the wall time)",
        load_average()
    );
    println!();
    println!(
        "| N | start | models/s | s/model | CPU s/model | mining rounds (mean) | converged | projected 4,000-frame lap |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &n in &a.n {
        for cold in [false, true] {
            let out = tmp.join(format!("n{n}-{}.bank", if cold { "cold" } else { "warm" }));
            let (t, c) = (Instant::now(), cpu_seconds());
            crate::cmd::build::build(&args(n, cold, a.models, out.clone()))?;
            let s = t.elapsed().as_secs_f64();
            let per = (s - setup).max(1e-9) / a.models as f64;
            let per_cpu = (cpu_seconds() - c - setup_cpu).max(0.0) / a.models as f64;
            // The models' own summaries (rounds, converged) from the work folder.
            let mut work = out.into_os_string();
            work.push(".work");
            let (mut rounds, mut conv, mut k) = (0usize, 0usize, 0usize);
            for e in std::fs::read_dir(&work)? {
                let m = placed_model_bank::ModelFile::read(&e?.path())?;
                rounds += m
                    .meta
                    .get("rounds")
                    .and_then(|v| v.parse::<usize>().ok())
                    .unwrap_or(0);
                conv += usize::from(m.meta.get("converged").is_some_and(|v| v == "true"));
                k += 1;
            }
            let lap_setup = setup * 4000.0 / lap_frames.max(1) as f64;
            println!(
                "| {n} | {} | {:.2} | {:.3} | {per_cpu:.3} | {:.1} | {conv}/{k} | {:.1} min |",
                if cold { "cold" } else { "warm (generic)" },
                1.0 / per,
                per,
                rounds as f64 / k.max(1) as f64,
                (4000.0 * per + lap_setup) / 60.0
            );
        }
    }
    println!();
    println!("peak RSS {:.0} MiB", peak_rss_mib());
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
