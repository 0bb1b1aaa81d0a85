//! `placectl detect`: run a model over image files, write `frame,x,y,w,h,score`.

use anyhow::{Context, Result};
use clap::Args;
use placed_dataset::frames::{FrameRanges, list_frames};
use placed_detector::detect::DetectorConfig;
use placed_detector::image::RgbImage;
use placed_detector::model::{AnyDetector, AnyModel};
use placed_detector::nms::Detection;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `placectl detect`.
#[derive(Args, Debug)]
pub struct DetectArgs {
    /// Model file (`.model`, linear or boosted).
    #[arg(long, required_unless_present = "bank", conflicts_with = "bank")]
    pub model: Option<PathBuf>,
    /// Take the model from a bank instead (with `--place`), as the daemon does.
    #[arg(long, requires = "place")]
    pub bank: Option<PathBuf>,
    /// With `--bank`: the map frame whose place model to use, or `fallback`.
    #[arg(long)]
    pub place: Option<String>,
    /// An image file or a directory of PNG/JPEG images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output CSV (`frame,x,y,w,h,score` with a header line).
    #[arg(long)]
    pub out: PathBuf,
    /// Only these frames (numbers from the file names), e.g. `398-795`.
    #[arg(long)]
    pub frames: Option<FrameRanges>,
    /// Smallest person height to find, pixels (upsamples as needed).
    #[arg(long, default_value_t = 50.0)]
    pub min_height: f64,
    /// Keep windows scoring above this before NMS (linear models).
    #[arg(long, default_value_t = -1.0, allow_hyphen_values = true)]
    pub threshold: f32,
    /// NMS overlap threshold (intersection over the smaller box).
    #[arg(long, default_value_t = 0.65)]
    pub nms: f32,
    /// Scorer instruction set: scalar, avx2 or neon (default: the CPU's best).
    #[arg(long)]
    pub cpu: Option<String>,
    /// Use a linear model's early-rejection cascade (faster; see `train cascade`). A boosted
    /// model always runs its soft cascade.
    #[arg(long)]
    pub cascade: bool,
    /// 8-bit screen: rescore exactly within this margin (default: no screen).
    #[arg(long, value_name = "M", conflicts_with = "cascade")]
    pub quant_margin: Option<f32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

use placed_harness::models::{cpu_level, load_any_model, load_bank_any_model};

/// Writes detections as CSV.
pub fn write_dets(path: &Path, rows: &[(u64, Vec<Detection>)]) -> Result<()> {
    placed_experiment::files::write_dets(path, rows)
}

/// Runs the command.
pub fn run(a: &DetectArgs) -> Result<()> {
    let model = match (&a.model, &a.bank, &a.place) {
        (Some(m), _, _) => load_any_model(m)?,
        (None, Some(b), Some(p)) => load_bank_any_model(b, p)?,
        _ => anyhow::bail!("give --model, or --bank with --place"),
    };
    let cfg = DetectorConfig {
        threshold: a.threshold,
        nms_overlap: a.nms,
        min_height: a.min_height,
        cpu: cpu_level(a.cpu.as_deref())?,
        cascade: a.cascade,
        quant_margin: a.quant_margin,
        ..DetectorConfig::default()
    };
    anyhow::ensure!(
        a.quant_margin.is_none_or(|m| m.is_finite()),
        "--quant-margin must be finite"
    );
    match &model {
        AnyModel::Linear(m) => anyhow::ensure!(
            !a.cascade || m.cascade.is_some(),
            "--cascade: the model has no cascade (calibrate one with `placectl train cascade`)"
        ),
        AnyModel::Boosted(_) => anyhow::ensure!(
            !a.cascade && a.quant_margin.is_none() && a.threshold == -1.0,
            "--cascade, --quant-margin and --threshold are for linear models: a boosted model \
             keeps every window its soft cascade passes (its threshold is in the model)"
        ),
    }
    anyhow::ensure!(
        a.min_height.is_finite() && a.min_height > 0.0,
        "--min-height must be positive"
    );
    let frames = list_frames(&a.images, a.frames.as_ref())?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    let bar = indicatif::ProgressBar::new(frames.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} {bar:40} {pos}/{len} frames, {per_sec}, eta {eta}",
        )
        .unwrap(),
    );
    bar.set_prefix("detect");
    let results: Vec<Result<(u64, Vec<Detection>)>> = pool.install(|| {
        frames
            .par_iter()
            .map_init(AnyDetector::new, |det, f| {
                let img = RgbImage::open(&f.path)?;
                let mut out = Vec::new();
                det.detect(&img.view(), &model, &cfg, &mut out)
                    .with_context(|| format!("detecting in {}", f.path.display()))?;
                bar.inc(1);
                Ok((f.frame, out))
            })
            .collect()
    });
    bar.finish_and_clear();
    let rows: Vec<(u64, Vec<Detection>)> = results.into_iter().collect::<Result<_>>()?;
    write_dets(&a.out, &rows)?;
    let n: usize = rows.iter().map(|r| r.1.len()).sum();
    let _ = writeln!(
        std::io::stderr(),
        "{} frames, {n} detections -> {}",
        rows.len(),
        a.out.display()
    );
    Ok(())
}
