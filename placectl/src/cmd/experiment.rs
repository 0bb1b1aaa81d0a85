//! `placectl experiment`: the paper's experiments end to end (Hawke et al. 2017, Tables I and
//! II and the capacity curves) on one route recording with two laps. The protocol, its caches
//! and its report are [`placed_experiment`]'s; this is its command line, its progress bars and
//! the summary it prints.

use crate::cmd::build::{PlaceTrainingArgs, lap_spec};
use anyhow::{Context, Result};
use clap::Args;
use placed_dataset::synth::SceneKind;
use placed_experiment::world::WorldGeneric;
use placed_experiment::{Baseline, Event, ExperimentPlan, Localise, Size, Targets};
use std::path::PathBuf;

/// Arguments of `placectl experiment`.
#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// The route recording (plain layout, two laps).
    #[arg(long)]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv, e.g. `1-397,398-795`.
    #[arg(long, value_parser = lap_spec)]
    pub laps: Option<String>,
    /// Place sizes (frames per place, or `lap`).
    #[arg(long, default_value = "1,10,100,1000,lap")]
    pub n: String,
    /// Place definitions: time, gist, mi.
    #[arg(long, default_value = "time,gist,mi")]
    pub place: String,
    /// Report folder (also caches the generic model and the banks).
    #[arg(long)]
    pub out: PathBuf,
    /// The generic model (default: the demo's, trained once).
    #[arg(long, value_name = "MODEL")]
    pub generic: Option<PathBuf>,
    /// Baseline detections, `NAME=dets.csv`; repeatable.
    #[arg(long = "baseline", value_name = "NAME=CSV")]
    pub baseline: Vec<String>,
    /// Most mining rounds per place model.
    #[arg(long, value_name = "R", default_value_t = 20)]
    pub rounds: usize,
    /// No negative overlaps a person by more IoU than this.
    #[arg(long, value_name = "IOU", default_value_t = 0.1)]
    pub avoid_iou: f32,
    /// INRIA-style positive crops (default: the map lap's people).
    #[arg(long, value_name = "DIR")]
    pub positives: Option<PathBuf>,
    /// Passed to `bank build`: how the place models are trained (positives from both sets,
    /// jitter, seed negatives and mining them, C, hard negatives per frame, upsampled mining,
    /// frame step); non-default options are part of the bank cache key.
    #[command(flatten)]
    pub training: PlaceTrainingArgs,
    /// Build a model for every K-th map frame only.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub stride: usize,
    /// Mapping laps, e.g. `1` (default: both, each tested on the other).
    #[arg(long, value_name = "LAPS")]
    pub map_laps: Option<String>,
    /// How test frames localise: auto, pose, gist or time.
    #[arg(long, value_name = "HOW", default_value = "auto")]
    pub localise: Localise,
    /// Smallest person height to find, px.
    #[arg(long, value_name = "PX", default_value_t = 50.0)]
    pub min_height: f64,
    /// Mining rounds of a generic model trained here.
    #[arg(long, value_name = "R", default_value_t = 10)]
    pub generic_rounds: usize,
    /// Frames per lap of that model's synthetic world.
    #[arg(long, value_name = "N", default_value_t = 150)]
    pub generic_frames_per_lap: usize,
    /// Seed of that model (its world: seed + 1000).
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    pub generic_seed: u64,
    /// That world's kinds of place (as `dataset synth`).
    #[arg(long, value_name = "KINDS", default_value = "all")]
    pub generic_places: String,
    /// SVM cost of that generic model (the paper's 100).
    #[arg(long, value_name = "C", default_value_t = 100.0)]
    pub generic_c: f64,
    /// `--avoid-iou` of that generic model.
    #[arg(long, value_name = "IOU", default_value_t = 0.1)]
    pub generic_avoid_iou: f32,
    /// Worker threads (default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Targets, e.g. `ap=0.89,lamr=0.25,f1=0.93` (default: none).
    #[arg(long = "target", value_name = "METRIC=VALUE", value_delimiter = ',')]
    pub target: Vec<String>,
}

impl ExperimentArgs {
    /// The experiment's plan (the bank builders' pyramid cache from `PLACED_BANK_CACHE_MB`,
    /// the command line as the report records it). A typo in any option is refused here,
    /// before any work (the generic model's options even when `--generic` is given).
    pub fn plan(&self) -> Result<ExperimentPlan> {
        let map_laps = match &self.map_laps {
            None => None,
            Some(s) => Some(
                s.split(',')
                    .map(|x| x.trim().parse::<u32>())
                    .collect::<Result<Vec<u32>, _>>()
                    .with_context(|| format!("--map-laps {s:?}"))?,
            ),
        };
        Ok(ExperimentPlan {
            data: self.data.clone(),
            laps: self.laps.clone(),
            sizes: Size::parse_list(&self.n)?,
            places: placed_experiment::plan::parse_places(&self.place)?,
            out: self.out.clone(),
            generic: self.generic.clone(),
            baselines: self
                .baseline
                .iter()
                .map(|b| b.parse::<Baseline>())
                .collect::<Result<_>>()?,
            rounds: self.rounds,
            avoid_iou: self.avoid_iou,
            positives: self.positives.clone(),
            training: (&self.training).into(),
            stride: self.stride,
            map_laps,
            localise: self.localise,
            min_height: self.min_height,
            world: WorldGeneric {
                frames_per_lap: self.generic_frames_per_lap,
                rounds: self.generic_rounds,
                seed: self.generic_seed,
                world_places: SceneKind::parse_list(&self.generic_places)
                    .context("--generic-places")?,
                c: self.generic_c,
                avoid_iou: self.generic_avoid_iou,
            },
            threads: self.threads,
            targets: Targets::parse(&self.target)?,
            bank_cache_bytes: crate::cmd::build::cache_bytes(),
            command: std::env::args().collect(),
        })
    }
}

/// The run's progress on stderr: its notes, the bank builder's bars, the detection bar.
fn progress() -> impl FnMut(Event) + Send {
    let mut build = crate::cmd::build::progress_bar();
    let mut bar: Option<indicatif::ProgressBar> = None;
    move |e| match e {
        Event::Note(line) => eprintln!("{line}"),
        Event::Build(b) => build(b),
        Event::DetectStarted { frames } => {
            let b = indicatif::ProgressBar::new(frames as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} {bar:30} {pos}/{len} frames, {per_sec}, eta {eta}",
                )
                .unwrap(),
            );
            b.set_prefix("experiment: detect");
            bar = Some(b);
        }
        Event::FrameDetected => {
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
        Event::DetectFinished => {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
        }
    }
}

/// Runs the command: the experiment, then its summary on stdout.
pub fn run(a: &ExperimentArgs) -> Result<()> {
    let plan = a.plan()?;
    let report = placed_experiment::run(&plan, &mut progress())?;
    println!("{}", report.summary_json()?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use placed_trainer::build::PlaceTraining;

    #[derive(Parser)]
    struct W {
        #[command(flatten)]
        a: ExperimentArgs,
    }

    fn parse(extra: &[&str]) -> Result<ExperimentPlan> {
        let base = ["experiment", "--data", "d", "--out", "o"];
        W::try_parse_from(base.iter().chain(extra))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .a
            .plan()
    }

    /// The defaults are the library's, and every option reaches the plan.
    #[test]
    fn options_reach_the_plan() {
        let p = parse(&[]).unwrap();
        let want = ExperimentPlan {
            bank_cache_bytes: p.bank_cache_bytes,
            command: p.command.clone(),
            ..ExperimentPlan::new("d".into(), "o".into())
        };
        assert_eq!(p, want);
        let p = parse(&[
            "--max-negatives",
            "100000",
            "--remine-false-positives",
            "--n",
            "lap,10",
            "--place",
            "gist",
            "--localise",
            "time",
            "--map-laps",
            "2",
            "--baseline",
            "hog=h.csv",
            "--target",
            "ap=0.5,f1=0.6",
            "--generic-places",
            "park,fence",
        ])
        .unwrap();
        assert_eq!(
            p.training,
            PlaceTraining {
                max_negatives: 100_000,
                remine_false_positives: true,
                ..PlaceTraining::default()
            }
        );
        let labels: Vec<&str> = p.sizes.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, ["10", "lap"]);
        assert_eq!(p.place_names(), ["gist"]);
        assert_eq!((p.localise, p.map_laps), (Localise::Time, Some(vec![2])));
        assert_eq!(p.baselines[0].name, "hog");
        assert_eq!((p.targets.ap, p.targets.f1), (Some(0.5), Some(0.6)));
        assert_eq!(
            p.world.recipe().split(' ').nth(3),
            Some("places=park,fence")
        );
        for (bad, want) in [
            (&["--target", "apx=0.9"][..], "unknown metric \"apx\""),
            (&["--generic-places", "park,lake"], "\"lake\""),
            (&["--localise", "gps"], "gps"),
            (&["--place", "space"], "\"space\""),
            (&["--n", "0"], "at least 1"),
            (&["--map-laps", "one"], "--map-laps"),
            (&["--baseline", "nocsv"], "NAME=CSV"),
        ] {
            let e = format!("{:#}", parse(bad).unwrap_err());
            assert!(e.contains(want), "{bad:?}: {e}");
        }
    }
}
