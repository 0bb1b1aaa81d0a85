//! The report: every number of a run, typed ([`Report`], serialised to `report.json`; its
//! markdown rendering is [`crate::markdown`]).

use crate::banks::{BankKey, LoadedBank};
use crate::plan::{Localise, Size, Targets};
use crate::shape::{PlaceDefinitions, Shape};
use anyhow::Result;
use placed_dataset::RouteFrame;
use placed_eval::{
    Diagnosis, EvalResult, EvalSummary, FrameRange, Object, background_on_objects, diagnose,
};
use placed_model_bank::bank::{MiningEnd, TrainingSummary};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Everything a run computed: `report.json` (keys sorted, as written) and the source of
/// `report.md`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The command line of the run.
    pub command: Vec<String>,
    /// What was run.
    pub config: Config,
    /// How test frames localised.
    pub localisation: LocalisationReport,
    /// Every detection file evaluated.
    pub evaluations: Vec<EvaluationReport>,
    /// Every bank: how its models were trained and built.
    pub banks: Vec<BankReport>,
    /// The paper's shape per test lap.
    pub shape: Vec<Shape>,
    /// Table II's numbers per test lap.
    pub place_definitions: Vec<PlaceDefinitions>,
    /// The detection pass.
    pub detection: DetectionReport,
    /// Wall time per stage.
    pub stages_seconds: Vec<StageSeconds>,
    /// Wall time of the run.
    pub total_seconds: f64,
    /// The figures written.
    pub plots: Vec<PathBuf>,
    /// The headline numbers (also printed on stdout).
    pub summary: Summary,
    /// The kinds of the route's decoys (`decoys.csv`), sorted, each once (not in
    /// `report.json`: the markdown's decoy table needs them).
    #[serde(skip)]
    pub decoy_labels: Vec<String>,
}

/// What was run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// The route recording.
    pub data: PathBuf,
    /// Its lap spec, when given.
    pub laps: Option<String>,
    /// Place sizes as given to `--n`, in increasing N.
    pub n: Vec<String>,
    /// Place definitions.
    pub place: Vec<String>,
    /// Most mining rounds per place model.
    pub rounds: usize,
    /// A model for every `stride`-th map frame.
    pub stride: usize,
    /// How test frames localised (never `auto`).
    pub localise: Localise,
    /// Smallest person height found, px.
    pub min_height: f64,
    /// The generic model.
    pub generic: PathBuf,
    /// A hash of its bytes.
    pub generic_hash: String,
    /// The mapping laps.
    pub map_laps: Vec<u32>,
    /// Frames per lap, by lap number.
    pub lap_frames: BTreeMap<String, usize>,
    /// Worker threads.
    pub threads: usize,
    /// Targets the models are measured against.
    pub targets: Targets,
}

impl Config {
    /// The laps of the route, in increasing order.
    pub fn laps(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self
            .lap_frames
            .keys()
            .filter_map(|l| l.parse().ok())
            .collect();
        v.sort_unstable();
        v
    }

    /// The lap tested with models of map lap `ml`: the other one.
    pub fn other_lap(&self, ml: u32) -> u32 {
        let laps = self.laps();
        if laps.first() == Some(&ml) {
            laps.get(1).copied().unwrap_or(ml)
        } else {
            laps.first().copied().unwrap_or(ml)
        }
    }

    /// Frames of lap `lap`.
    pub fn lap_len(&self, lap: u32) -> usize {
        self.lap_frames.get(&lap.to_string()).copied().unwrap_or(0)
    }

    /// The place sizes, as [`Size`]s.
    pub fn sizes(&self) -> Vec<Size> {
        self.n
            .iter()
            .map(|label| Size {
                label: label.clone(),
                n: label.parse().ok(),
            })
            .collect()
    }
}

/// How test frames localised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalisationReport {
    /// The way used.
    pub method: Localise,
    /// With poses: the median distance from a test frame to its map frame, m.
    pub median_pose_distance_m: Option<f64>,
    /// With poses: the largest.
    pub max_pose_distance_m: Option<f64>,
}

/// What an evaluated detection file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// The generic model on a test lap.
    Generic,
    /// The generic model on the map frames the capacity runs score.
    GenericCapacity,
    /// Place models on a test lap.
    Place,
    /// Each built map frame scored with its own model.
    Capacity,
    /// Detections given with `--baseline`.
    Baseline,
}

/// A row's name in the figures' legends and the tables.
pub fn display_name(kind: Kind, name: &str, place: Option<&str>, size: Option<&str>) -> String {
    let (p, n) = (place.unwrap_or("?"), size.unwrap_or("?"));
    match kind {
        Kind::Generic => "generic".into(),
        Kind::Baseline => name
            .rsplit_once("-lap")
            .map_or(name.to_string(), |x| x.0.to_string()),
        Kind::Place => format!("{p} N={n}"),
        Kind::GenericCapacity => "generic (capacity frames)".into(),
        Kind::Capacity => format!("capacity {p} N={n}"),
    }
}

/// One detection file evaluated, with the whole evaluation (curves and flags, for the figures).
#[derive(Clone, Debug)]
pub struct Evaluated {
    /// The file's name (`time-n10-lap2`).
    pub name: String,
    /// The lap scored.
    pub lap: u32,
    /// What it is.
    pub kind: Kind,
    /// Its place definition, for place models.
    pub place: Option<String>,
    /// Its place size, for place models.
    pub size: Option<String>,
    /// The detection file.
    pub dets: PathBuf,
    /// The ground truth it was evaluated against.
    pub gt: PathBuf,
    /// The frames evaluated (all of the ground truth's when `None`).
    pub frames: Option<FrameRange>,
    /// Frames scored.
    pub frames_scored: usize,
    /// The evaluation.
    pub result: EvalResult,
}

impl Evaluated {
    /// Its name in legends and tables.
    pub fn label(&self) -> String {
        display_name(
            self.kind,
            &self.name,
            self.place.as_deref(),
            self.size.as_deref(),
        )
    }
}

/// One detection file's numbers in the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// The file's name.
    pub name: String,
    /// Its name in legends and tables.
    pub label: String,
    /// What it is.
    pub kind: Kind,
    /// The lap scored.
    pub lap: u32,
    /// Its place definition.
    pub place: Option<String>,
    /// Its place size.
    pub n: Option<String>,
    /// The detection file.
    pub dets: PathBuf,
    /// The ground truth.
    pub gt: PathBuf,
    /// The frames evaluated (`a-b`), or every frame of `gt`.
    pub frames: Option<String>,
    /// Frames scored.
    pub frames_scored: usize,
    /// The evaluator's numbers.
    pub summary: EvalSummary,
    /// What limits them.
    pub diagnosis: Diagnosis,
    /// Background false positives on the route's decoys, by kind (`None` without decoys).
    pub background_on_decoys: Option<BTreeMap<String, usize>>,
    /// Precision at recall 0, 0.1, ..., 1 (not in `report.json`: the markdown's targets
    /// section quotes it).
    #[serde(skip)]
    pub precision_at_ref: Vec<f64>,
}

impl EvaluationReport {
    /// The numbers of `e`, its background false positives attributed to `decoys`.
    pub fn of(e: &Evaluated, decoys: &[Object]) -> EvaluationReport {
        EvaluationReport {
            name: e.name.clone(),
            label: e.label(),
            kind: e.kind,
            lap: e.lap,
            place: e.place.clone(),
            n: e.size.clone(),
            dets: e.dets.clone(),
            gt: e.gt.clone(),
            frames: e.frames.map(|r| r.to_string()),
            frames_scored: e.frames_scored,
            summary: e.result.summary(),
            diagnosis: diagnose(&e.result),
            background_on_decoys: (!decoys.is_empty())
                .then(|| background_on_objects(&e.result, decoys)),
            precision_at_ref: e.result.pr_precision_at_ref.clone(),
        }
    }
}

/// The evaluation of `kind` on `lap` for `place` and place size `n`.
pub fn find_eval<'a>(
    evals: &'a [EvaluationReport],
    kind: Kind,
    lap: u32,
    place: &str,
    n: &str,
) -> Option<&'a EvaluationReport> {
    evals.iter().find(|e| {
        e.kind == kind
            && e.lap == lap
            && e.place.as_deref() == Some(place)
            && e.n.as_deref() == Some(n)
    })
}

/// The bank that holds the models of place definition `place` and size `size` on map lap
/// `ml` (of `lap_len` frames): N = 1 and the whole lap are one bank for every definition.
pub fn find_bank<'a>(
    banks: &'a [BankReport],
    place: &str,
    size: &Size,
    ml: u32,
    lap_len: usize,
) -> Option<&'a BankReport> {
    let whole = size.is_whole_lap(lap_len);
    let n = match size.n {
        Some(n) if !whole => n.to_string(),
        _ => "lap".to_string(),
    };
    let place = if whole || n == "1" { "any" } else { place };
    let stem = format!("{place}-n{n}-lap{ml}");
    banks.iter().find(|b| b.bank == stem)
}

/// Mean training errors of a bank's models.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainErrors {
    /// Positives scored at or below 0, per model.
    pub positives: f64,
    /// Negatives scored above -1, per model.
    pub negatives: f64,
}

/// How far one bank's places reach along the route (m), by the pose distance of each built
/// model's training frames from the model's own map frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean over the models of their frames' mean distance.
    pub mean: f64,
    /// Mean over the models of their farthest frame's distance (the paper's Fig. 8 caption:
    /// a 100-frame place by time "on average" reaches "up to 22 metres").
    pub mean_farthest: f64,
    /// The farthest frame of any model.
    pub max: f64,
}

/// One bank in the report: how its models ended mining and what building them cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BankReport {
    /// `<place>-n<N>-lap<L>`.
    pub bank: String,
    /// The bank file.
    pub path: PathBuf,
    /// The mapping lap.
    pub map_lap: u32,
    /// The place definition, or `any`.
    pub place: String,
    /// The place size, or `lap`.
    pub n: String,
    /// Models (built map frames; 1 for the whole lap).
    pub models: usize,
    /// Mining stopped before the round cap.
    pub converged: usize,
    /// Mining hit the round cap.
    pub hit_round_cap: usize,
    /// No false positive left ([`MiningEnd::Converged`]).
    pub converged_as_paper: usize,
    /// Stopped with false positives left, all taken before.
    pub stalled: usize,
    /// The round cap with false positives left.
    pub hit_cap_with_false_positives: usize,
    /// `stalled + hit_cap_with_false_positives`.
    pub not_converged_as_paper: usize,
    /// Models whose false positives were not recorded.
    pub false_positives_unrecorded: usize,
    /// Models that separate their training set.
    pub separable: usize,
    /// Models that do not.
    pub not_separable: usize,
    /// Models whose training errors were not recorded.
    pub train_errors_unrecorded: usize,
    /// Mean training errors.
    pub mean_train_errors: TrainErrors,
    /// How far its places reach (`None` without poses).
    pub place_spread_m: Option<Spread>,
    /// Mean mining rounds.
    pub mean_rounds: f64,
    /// Mean negatives in the final pool.
    pub mean_negatives: f64,
    /// Models built in this run.
    pub built_now: usize,
    /// Seconds spent on this bank in this run.
    pub build_seconds: f64,
    /// Models built over every run that used this cache.
    pub models_built_all_runs: usize,
    /// Seconds spent building them.
    pub build_seconds_all_runs: f64,
    /// The built map frames.
    pub map_frames: Vec<u32>,
}

impl BankReport {
    /// The report of a loaded bank of map lap `lap`.
    pub fn of(b: &LoadedBank, lap: &[&RouteFrame]) -> BankReport {
        let s = &b.summaries;
        let conv = s.iter().filter(|s| s.converged).count();
        let [no_fp, stalled, cap_fp, fp_unrecorded] = mining_ends(s);
        let sep = |want: Option<bool>| s.iter().filter(|s| s.separable() == want).count();
        let errs: Vec<[u32; 2]> = s.iter().filter_map(|s| s.train_errors).collect();
        let BankKey { lap: ml, size, .. } = b.key;
        BankReport {
            bank: b.key.stem(),
            path: b.path.clone(),
            map_lap: ml,
            place: b.key.place_name(),
            n: size.to_string(),
            models: s.len(),
            converged: conv,
            hit_round_cap: s.len() - conv,
            converged_as_paper: no_fp,
            stalled,
            hit_cap_with_false_positives: cap_fp,
            not_converged_as_paper: stalled + cap_fp,
            false_positives_unrecorded: fp_unrecorded,
            separable: sep(Some(true)),
            not_separable: sep(Some(false)),
            train_errors_unrecorded: sep(None),
            mean_train_errors: TrainErrors {
                positives: mean(errs.iter().map(|e| f64::from(e[0]))),
                negatives: mean(errs.iter().map(|e| f64::from(e[1]))),
            },
            place_spread_m: b.spread,
            mean_rounds: mean(s.iter().map(|s| f64::from(s.rounds))),
            mean_negatives: mean(s.iter().map(|s| s.negatives as f64)),
            built_now: b.built,
            build_seconds: b.seconds,
            models_built_all_runs: b.build_log.0,
            build_seconds_all_runs: b.build_log.1,
            map_frames: b.positions.iter().map(|&p| lap[p].frame).collect(),
        }
    }

    /// `[converged (no false positive left), stalled, at the cap (with false positives left,
    /// or not recorded), stopped before the cap with its false positives not recorded]`.
    pub fn mining_ends(&self) -> [usize; 4] {
        [
            self.converged_as_paper,
            self.stalled,
            self.hit_cap_with_false_positives,
            self.false_positives_unrecorded,
        ]
    }
}

/// The detection pass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionReport {
    /// Frames read.
    pub frames: usize,
    /// Pyramids computed (one per frame).
    pub pyramids: usize,
    /// Models scored on a pyramid.
    pub model_scorings: usize,
    /// Wall time.
    pub seconds: f64,
}

/// One stage's wall time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// The stage.
    pub stage: String,
    /// Seconds.
    pub seconds: f64,
}

/// One row's headline numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// 11-point AP.
    pub ap: f64,
    /// Log-average miss rate.
    pub lamr: f64,
    /// Maximum F1.
    pub max_f1: f64,
}

/// The headline numbers: what `placectl experiment` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `report.md`.
    pub report: PathBuf,
    /// `report.json`.
    pub json: PathBuf,
    /// Wall time of the run.
    pub total_seconds: f64,
    /// Every row's numbers by name.
    pub metrics: BTreeMap<String, Metrics>,
}

/// `[converged (no false positive left), stalled, at the cap (with false positives left, or
/// not recorded), stopped before the cap with its false positives not recorded]` (see
/// [`MiningEnd`]).
pub fn mining_ends(summaries: &[TrainingSummary]) -> [usize; 4] {
    let mut c = [0usize; 4];
    for s in summaries {
        c[match s.mining_end() {
            Some(MiningEnd::Converged) => 0,
            Some(MiningEnd::Stalled) => 1,
            Some(MiningEnd::HitCap) => 2,
            None => 3,
        }] += 1;
    }
    c
}

/// The mean, 0 for no value.
pub fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = it.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

impl Report {
    /// The JSON written to `report.json` (keys sorted at every level).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(&serde_json::to_value(self)?)? + "\n")
    }

    /// The summary printed on stdout.
    pub fn summary_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(&serde_json::to_value(
            &self.summary,
        )?)?)
    }
}
