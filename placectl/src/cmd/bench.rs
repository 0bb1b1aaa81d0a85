//! `placectl bench …`: the command lines of the benchmarks ([`placed_harness::bench`], and
//! `bench latency`: [`placed_harness::latency`]), which print ratios against a baseline
//! measured in the same run, and their printed reports.
//!
//! `bench detect` times the engine stage by stage on one thread (channels, pyramid, dense
//! scoring at every scale, NMS, the whole frame), the scoring kernel's throughput against the
//! core's FMA peak, the SIMD scorer against the scalar one, the 8-bit screen, and, as a peer,
//! OpenCV's HOG people detector on the same frames; with `--boosted M.json`, a table for the
//! boosted tree model too (trees per window, survivors of the soft cascade, the stages, the
//! ratio against HOG). `bench bank` times bank building.

use anyhow::Result;
use clap::{Args, Subcommand};
use placed_dataset::frames::{FrameRanges, list_frames};
use placed_harness::bench::HogNotice;
use placed_harness::bench::bank::{BankBenchConfig, BankBuild, BankBuilder, BankProgress};
use placed_harness::bench::detect::{DEFAULT_QUANT_MARGIN, DetectBenchConfig, ModelSource};
use std::path::{Path, PathBuf};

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
    /// A boosted tree model to time too, in a table of its own (the toolbox's detector
    /// exported to JSON, e.g. `detector_inria.json`).
    #[arg(long)]
    boosted: Option<PathBuf>,
}

/// Runs a benchmark.
pub fn run(a: &BenchArgs) -> Result<()> {
    match &a.what {
        BenchWhat::Detect(d) => bench_detect(d),
        BenchWhat::Bank(b) => bench_bank(b),
        BenchWhat::Latency(l) => crate::cmd::latency::run(l),
    }
}

impl DetectBench {
    /// The harness's configuration (`--images` listed, `--frames` applied).
    fn config(&self) -> Result<DetectBenchConfig> {
        let images = match &self.images {
            Some(dir) => list_frames(dir, self.frames.as_ref())?
                .into_iter()
                .map(|f| f.path)
                .collect(),
            None => Vec::new(),
        };
        let model = match (&self.model, &self.bank, &self.place) {
            (Some(p), _, _) => ModelSource::File(p.clone()),
            (None, Some(b), Some(place)) => ModelSource::Bank {
                bank: b.clone(),
                place: place.clone(),
            },
            _ => ModelSource::Timing,
        };
        Ok(DetectBenchConfig {
            sizes: self.sizes.clone(),
            images,
            model,
            iters: self.iters,
            min_height: self.min_height,
            threshold: self.threshold,
            cpu: self.cpu.clone(),
            hog: self.hog.parse()?,
            hog_upscale: self.hog_upscale,
            cascade: self.cascade,
            quant_margin: self.quant_margin.unwrap_or(DEFAULT_QUANT_MARGIN),
            json: self.json.clone(),
            boosted: self.boosted.clone(),
        })
    }
}

fn bench_detect(a: &DetectBench) -> Result<()> {
    let report = placed_harness::bench::detect::run(&a.config()?, &mut |n| match n {
        HogNotice::Installing => eprintln!(
            "bench: OpenCV 4 not importable; installing opencv-python-headless<5 with pip (the HOG peer)..."
        ),
        HogNotice::Skipped => eprintln!(
            "bench: SKIPPED the OpenCV HOG peer: opencv-python-headless 4.x could not be installed"
        ),
    })?;
    print!("{}", report.text());
    Ok(())
}

/// Builds banks with `placectl bank build` and trains the demo's generic model.
struct Builder;

impl BankBuilder for Builder {
    fn generic(&mut self, dir: &Path) -> Result<PathBuf> {
        crate::cmd::demo::run_quiet(dir, &crate::cmd::demo::WorldGeneric::demo(100, 5, 1))?;
        Ok(dir.join("generic.model"))
    }

    fn build(&mut self, b: &BankBuild) -> Result<()> {
        crate::cmd::build::build(&crate::cmd::build::BuildArgs {
            data: b.data.to_path_buf(),
            laps: None,
            lap: 1,
            n: placed_trainer::places::PlaceSize::N(b.n),
            place: placed_trainer::places::PlaceKind::Time,
            generic: b.generic.to_path_buf(),
            rounds: b.rounds,
            avoid_iou: 0.1,
            positives: None,
            shard: None,
            out: b.out.clone(),
            limit: Some(b.limit),
            cold: b.cold,
            shard_only: false,
        })
    }
}

impl BankBench {
    /// The harness's configuration.
    fn config(&self) -> BankBenchConfig {
        BankBenchConfig {
            data: self.data.clone(),
            generic: self.generic.clone(),
            models: self.models,
            n: self.n.clone(),
            rounds: self.rounds,
        }
    }
}

fn bench_bank(a: &BankBench) -> Result<()> {
    let cfg = a.config();
    let report = placed_harness::bench::bank::run(&cfg, &mut Builder, &mut |p| match p {
        BankProgress::Start => println!(
            "placectl bench bank: {} models per configuration, up to {} mining rounds, {} threads",
            a.models,
            a.rounds,
            rayon::current_num_threads()
        ),
        BankProgress::SetUp {
            lap_frames,
            setup_s,
        } => {
            println!(
                "per-build set-up (read the {lap_frames}-frame lap, crop its positives): {setup_s:.1} s"
            );
            println!();
            println!(
                "(load average at the start {}; CPU s/model is the time on all cores, which other \
                 processes on the machine do not inflate as much as the wall time)",
                placed_harness::sys::load_average()
            );
            println!();
            println!(
                "| N | start | models/s | s/model | CPU s/model | mining rounds (mean) | converged | projected 4,000-frame lap |"
            );
            println!("|---|---|---|---|---|---|---|---|");
        }
        BankProgress::Row(r) => println!(
            "| {} | {} | {:.2} | {:.3} | {:.3} | {:.1} | {}/{} | {:.1} min |",
            r.n,
            if r.cold { "cold" } else { "warm (generic)" },
            r.models_per_s,
            r.s_per_model,
            r.cpu_s_per_model,
            r.mean_rounds,
            r.converged,
            r.models,
            r.projected_lap_min
        ),
    })?;
    println!();
    println!("peak RSS {:.0} MiB", report.peak_rss_mib);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        what: BenchWhat,
    }

    #[test]
    fn the_flags_defaults_are_the_harness_defaults() {
        let BenchWhat::Detect(d) = Cli::parse_from(["bench", "detect"]).what else {
            unreachable!()
        };
        assert_eq!(d.config().unwrap(), DetectBenchConfig::default());
        let BenchWhat::Bank(b) = Cli::parse_from(["bench", "bank"]).what else {
            unreachable!()
        };
        assert_eq!(b.config(), BankBenchConfig::default());
        let BenchWhat::Detect(d) = Cli::parse_from(["bench", "detect", "--hog", "often"]).what
        else {
            unreachable!()
        };
        let e = d.config().unwrap_err().to_string();
        assert_eq!(e, "--hog must be auto, skip or require, not \"often\"");
    }
}
