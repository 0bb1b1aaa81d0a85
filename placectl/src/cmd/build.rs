//! `placectl bank build` and `bank merge`: the command line of the bank builder
//! ([`placed_trainer::build`]: one model per map frame of a lap, resumable, shardable), its
//! progress bar and its last line.
//!
//! The pyramid cache of a build is `PLACED_BANK_CACHE_MB` MiB (default 2048).

use anyhow::Result;
use clap::Args;
use placed_dataset::LapSpec;
use placed_trainer::build::{
    BuildEvent, BuildPlan, DEFAULT_CACHE_BYTES, MergePlan, PlaceTraining, Shard,
};
use placed_trainer::places::{PlaceKind, PlaceSize};
use std::path::PathBuf;

/// Checks a lap spec (`1-397,398-795`) and keeps it as written.
pub fn lap_spec(s: &str) -> Result<String, String> {
    LapSpec::parse(s).map_err(|e| e.to_string())?;
    Ok(s.to_string())
}

/// Arguments of `placectl bank build`.
#[derive(Args, Debug)]
pub struct BuildArgs {
    /// The route recording.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv, e.g. `1-397,398-795`.
    #[arg(long, value_parser = lap_spec)]
    pub laps: Option<String>,
    /// The mapping lap whose frames get models.
    #[arg(long, value_name = "L", default_value_t = 1)]
    pub lap: u32,
    /// Place size: frames per place, or `lap`.
    #[arg(long, default_value = "10")]
    pub n: PlaceSize,
    /// Place definition: time, gist or mi.
    #[arg(long, default_value = "time")]
    pub place: PlaceKind,
    /// The generic model: every place model's warm start, the fallback.
    #[arg(long, value_name = "MODEL")]
    pub generic: PathBuf,
    /// Most mining rounds per place model.
    #[arg(long, value_name = "R", default_value_t = 20)]
    pub rounds: usize,
    /// No negative overlaps a person by more IoU than this.
    #[arg(long, value_name = "IOU", default_value_t = 0.1)]
    pub avoid_iou: f32,
    /// INRIA-style positive crops (default: the map lap's people).
    #[arg(long, value_name = "DIR")]
    pub positives: Option<PathBuf>,
    /// Build only the map frames at positions `i` modulo `k` (`i/k`).
    #[arg(long, value_name = "I/K")]
    pub shard: Option<Shard>,
    /// Output bank (written once every model of the lap is built).
    #[arg(long, value_name = "BANK")]
    pub out: PathBuf,
    /// Build only the first K map frames of the lap (benchmarks; no bank is written).
    #[arg(long, hide = true)]
    pub limit: Option<usize>,
    /// Start each place model cold instead of from the generic model (benchmarks).
    #[arg(long, hide = true)]
    pub cold: bool,
    /// The shard is all the caller wants: no bank merge is due.
    #[arg(long, hide = true)]
    pub shard_only: bool,
}

impl BuildArgs {
    /// The builder's plan (the pyramid cache from `PLACED_BANK_CACHE_MB`).
    pub fn plan(&self) -> BuildPlan {
        BuildPlan {
            data: self.data.clone(),
            laps: self.laps.clone(),
            lap: self.lap,
            size: self.n,
            place: self.place,
            generic: self.generic.clone(),
            rounds: self.rounds,
            avoid_iou: self.avoid_iou,
            positives: self.positives.clone(),
            out: self.out.clone(),
            limit: self.limit,
            cold: self.cold,
            cache_bytes: cache_bytes(),
        }
    }
}

/// The pyramid cache of a build: `PLACED_BANK_CACHE_MB` MiB, default 2048.
pub fn cache_bytes() -> usize {
    std::env::var("PLACED_BANK_CACHE_MB")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .map_or(DEFAULT_CACHE_BYTES, |mb| mb << 20)
}

/// How place models are trained beyond [`BuildArgs`] ([`PlaceTraining`]; the defaults are
/// its `Default`: the mapping lap's people as positives, seed negatives from the place's
/// frames only, C = 100).
#[derive(Args, Debug, Clone)]
pub struct PlaceTrainingArgs {
    /// Add the map lap's people to `--positives`/`--positives-route`.
    #[arg(long)]
    pub map_positives: bool,
    /// Positives: the people of another route recording (default: none).
    #[arg(long, value_name = "DIR")]
    pub positives_route: Option<PathBuf>,
    /// Shifted, scaled copies per map-lap positive.
    #[arg(long, value_name = "K", default_value_t = PlaceTraining::default().jitter)]
    pub jitter: usize,
    /// People-free images or a route: seed negatives (default: none).
    #[arg(long, value_name = "DIR")]
    pub seed_negatives: Option<PathBuf>,
    /// Take every K-th `--seed-negatives` image or frame.
    #[arg(long, value_name = "K", default_value_t = PlaceTraining::default().seed_frame_step)]
    pub seed_frame_step: usize,
    /// With `--seed-negatives`: mine those images too, every round.
    #[arg(long)]
    pub mine_seed_images: bool,
    /// Random seed windows per place frame and seed image.
    #[arg(long, value_name = "N", default_value_t = PlaceTraining::default().seed_windows)]
    pub seed_windows: usize,
    /// SVM cost of the place models (class-balanced).
    #[arg(long, default_value_t = PlaceTraining::default().c)]
    pub c: f64,
    /// Most hard negatives per frame per round.
    #[arg(long, value_name = "N", default_value_t = PlaceTraining::default().per_image)]
    pub per_image: usize,
    /// Smallest person height mined for, px (default: the model's).
    #[arg(long, value_name = "PX")]
    pub mine_min_height: Option<f64>,
    /// Mine only every K-th frame of each place.
    #[arg(long, value_name = "K", default_value_t = PlaceTraining::default().frame_step)]
    pub frame_step: usize,
    /// Most negatives in a mining pool between rounds.
    #[arg(long, value_name = "N", default_value_t = PlaceTraining::default().max_negatives)]
    pub max_negatives: usize,
    /// Take a window again while it scores above 0 (default: once).
    #[arg(long)]
    pub remine_false_positives: bool,
    /// Adapt the generic model (regularise toward its weights: `0.5 |w - w_g|^2 + C sum
    /// loss`) instead of re-solving from scratch.
    #[arg(long)]
    pub adapt: bool,
    /// Hold out every other frame of each place; use the place model only where it beats the
    /// generic model there (recorded in the bank: the daemon and `detect --bank` agree).
    #[arg(long)]
    pub hold_out: bool,
}

impl From<&PlaceTrainingArgs> for PlaceTraining {
    fn from(a: &PlaceTrainingArgs) -> PlaceTraining {
        PlaceTraining {
            map_positives: a.map_positives,
            positives_route: a.positives_route.clone(),
            jitter: a.jitter,
            seed_negatives: a.seed_negatives.clone(),
            seed_frame_step: a.seed_frame_step,
            mine_seed_images: a.mine_seed_images,
            seed_windows: a.seed_windows,
            c: a.c,
            per_image: a.per_image,
            mine_min_height: a.mine_min_height,
            frame_step: a.frame_step,
            max_negatives: a.max_negatives,
            remine_false_positives: a.remine_false_positives,
            adapt: a.adapt,
            hold_out: a.hold_out,
        }
    }
}

/// `bank build`'s command line: [`BuildArgs`] and [`PlaceTrainingArgs`].
#[derive(Args, Debug)]
pub struct BuildCli {
    /// The bank and its places.
    #[command(flatten)]
    pub base: BuildArgs,
    /// How each place model is trained.
    #[command(flatten)]
    pub training: PlaceTrainingArgs,
}

/// The builder's progress on stderr: a bar of the models built, its warnings.
pub fn progress_bar() -> impl FnMut(BuildEvent) + Send {
    use indicatif::{ProgressBar, ProgressStyle};
    let mut bar: Option<ProgressBar> = None;
    move |e| match e {
        BuildEvent::Started { models } => {
            let style = "{prefix} {bar:30} {pos}/{len} models, {per_sec}, eta {eta}";
            let b = ProgressBar::new(models as u64).with_prefix("bank");
            b.set_style(ProgressStyle::with_template(style).unwrap());
            bar = Some(b);
        }
        BuildEvent::Warning(w) => {
            let line = || eprintln!("bank: warning: {w}");
            bar.as_ref().map_or_else(line, |b| b.suspend(line));
        }
        BuildEvent::ModelBuilt { .. } => bar.iter().for_each(|b| b.inc(1)),
        BuildEvent::Finished => bar.take().iter().for_each(ProgressBar::finish_and_clear),
    }
}

/// Builds (this shard of) a bank with the default training; writes the bank when the whole
/// lap is done.
pub fn build(a: &BuildArgs) -> Result<()> {
    build_with(a, &PlaceTraining::default())
}

/// [`build`] with place models trained as `t` says.
pub fn build_with(a: &BuildArgs, t: &PlaceTraining) -> Result<()> {
    let plan = a.plan();
    let shard = a.shard.unwrap_or(Shard::ALL);
    let outcome = placed_trainer::build::build(&plan, t, shard, &mut progress_bar())?;
    if plan.limit.is_none() {
        eprintln!("{}", outcome.summary(&plan.out, a.shard_only));
    }
    Ok(())
}

/// Arguments of `placectl bank merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The route recording the shards were built from.
    #[arg(long)]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv.
    #[arg(long, value_parser = lap_spec)]
    pub laps: Option<String>,
    /// The mapping lap.
    #[arg(long, default_value_t = 1)]
    pub lap: u32,
    /// The generic model the shards used.
    #[arg(long)]
    pub generic: PathBuf,
    /// Place definition name stored in the bank, e.g. `time-n10`.
    #[arg(long, default_value = "unknown")]
    pub place: String,
    /// Work folders of the shards (default: the output's `.work` folder).
    #[arg(long = "from")]
    pub from: Vec<PathBuf>,
    /// Output bank.
    #[arg(long)]
    pub out: PathBuf,
}

/// Collects shard work folders into the output's work folder and writes the bank.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let plan = MergePlan {
        data: a.data.clone(),
        laps: a.laps.clone(),
        lap: a.lap,
        generic: a.generic.clone(),
        place: a.place.clone(),
        from: a.from.clone(),
        out: a.out.clone(),
    };
    let k = placed_trainer::build::merge(&plan)?;
    eprintln!("bank: {k} place models + fallback -> {}", a.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct W {
        #[command(flatten)]
        b: BuildCli,
    }

    fn parse(extra: &[&str]) -> Result<W, clap::Error> {
        let base = ["build", "--data", "d", "--generic", "g", "--out", "o"];
        W::try_parse_from(base.iter().chain(extra))
    }

    /// The command line's defaults are the library's, and every training flag reaches it.
    #[test]
    fn training_flags_reach_the_builder() {
        let w = parse(&[]).unwrap();
        assert_eq!(PlaceTraining::from(&w.b.training), PlaceTraining::default());
        let mut want = BuildPlan::new("d".into(), "g".into(), "o".into());
        want.cache_bytes = cache_bytes();
        assert_eq!(w.b.base.plan(), want);
        let args = "--max-negatives 100000 --remine-false-positives --adapt --hold-out --c 0.5 --n lap --place mi";
        let w = parse(&[args.split(' ').collect::<Vec<_>>(), vec!["--shard", "1/4"]].concat());
        let w = w.unwrap();
        let t = PlaceTraining::from(&w.b.training);
        assert_eq!(
            (
                t.max_negatives,
                t.remine_false_positives,
                t.adapt,
                t.hold_out,
                t.c
            ),
            (100_000, true, true, true, 0.5)
        );
        let b = &w.b.base;
        assert_eq!((b.n, b.place), (PlaceSize::Lap, PlaceKind::Mi));
        assert_eq!(b.shard, Some(Shard::new(1, 4).unwrap()));
        for bad in ["--place colour", "--n ten", "--shard 4/4", "--laps 5-1"] {
            assert!(parse(&bad.split(' ').collect::<Vec<_>>()).is_err(), "{bad}");
        }
    }
}
