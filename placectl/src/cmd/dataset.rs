//! `placectl dataset synth|info`: generate a synthetic route, summarise a route dataset.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use placed_dataset::synth::{SceneKind, Synth, SynthConfig};
use placed_dataset::{LapSpec, Route};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `placectl dataset`.
#[derive(Args, Debug)]
pub struct DatasetArgs {
    /// What to do.
    #[command(subcommand)]
    pub cmd: DatasetCmd,
}

/// The `dataset` subcommands.
#[derive(Subcommand, Debug)]
pub enum DatasetCmd {
    /// Write a deterministic two-lap synthetic route in the plain layout.
    Synth(SynthArgs),
    /// Print frames per lap, people, box heights and pose availability as JSON.
    Info(InfoArgs),
}

/// Arguments of `placectl dataset synth`.
#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Output directory (replaced atomically if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed: the same seed writes identical files.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames per lap (two laps).
    #[arg(long, value_name = "N", default_value_t = 300)]
    pub frames_per_lap: usize,
    /// Frame width in pixels.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Directory of png/jpg images blended into the facades (default: none).
    #[arg(long, value_name = "DIR")]
    pub textures: Option<PathBuf>,
    /// Person-shaped decoys (statues, mannequins, cut-outs) per 100 m of route.
    #[arg(long, value_name = "N", default_value_t = 60.0)]
    pub decoys_per_100m: f64,
    /// Fraction of decoy groups that are life-size cut-outs of people.
    #[arg(long, value_name = "F", default_value_t = 0.0)]
    pub decoy_cutouts: f64,
    /// Fraction of the other decoy groups that are statues, not mannequins.
    #[arg(long, value_name = "F", default_value_t = 0.5)]
    pub decoy_statues: f64,
    /// Fraction of decoy groups that are props (person-like figures).
    #[arg(long, value_name = "F", default_value_t = 0.0)]
    pub decoy_props: f64,
    /// Probability that a drawn person's box is left out of gt.csv in a frame.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub unlabelled: f64,
    /// Kinds of place: facade, shopfront, colonnade, park, fence, or all.
    #[arg(long, value_name = "KINDS", default_value = "all")]
    pub places: String,
}

/// Arguments of `placectl dataset info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The dataset directory.
    pub dir: PathBuf,
    /// Frame ranges per lap, e.g. `1-397,398-795` (required without route.csv).
    #[arg(long)]
    pub laps: Option<String>,
}

/// Runs `placectl dataset`.
pub fn run(a: &DatasetArgs) -> Result<()> {
    match &a.cmd {
        DatasetCmd::Synth(s) => {
            let cfg = SynthConfig {
                seed: s.seed,
                frames_per_lap: s.frames_per_lap,
                width: s.width,
                height: s.height,
                textures: s.textures.clone(),
                decoys_per_100m: s.decoys_per_100m,
                decoy_cutouts: s.decoy_cutouts,
                decoy_statues: s.decoy_statues,
                decoy_props: s.decoy_props,
                unlabelled: s.unlabelled,
                place_kinds: SceneKind::parse_list(&s.places).context("--places")?,
                ..SynthConfig::default()
            };
            let t0 = Instant::now();
            let synth = Synth::new(&cfg).context("building the synthetic route")?;
            let route = synth
                .write(&s.out)
                .with_context(|| format!("writing {}", s.out.display()))?;
            let secs = t0.elapsed().as_secs_f64();
            let v = serde_json::json!({
                "out": s.out,
                "loop_length_m": synth.loop_length_m(),
                "seconds": secs,
                "info": route.info(),
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        }
        DatasetCmd::Info(i) => {
            let spec = i
                .laps
                .as_deref()
                .map(LapSpec::parse)
                .transpose()
                .context("--laps")?;
            let route = Route::open(&i.dir, spec.as_ref())
                .with_context(|| format!("opening dataset {}", i.dir.display()))?;
            println!("{}", serde_json::to_string_pretty(&route.info())?);
        }
    }
    Ok(())
}
