//! The paper's experiments end to end (Hawke et al. 2017, Tables I and II and the capacity
//! curves) on one route recording with two laps, as a library: [`run`] takes an
//! [`ExperimentPlan`] and returns the typed [`Report`] it also writes (`report.json`,
//! `report.md`).
//!
//! # Protocol
//! 1. **Generic model**: the plan's, or the demo's generic model (trained by hard negative
//!    mining on a synthetic *training world*, [`world`], exactly as `placectl demo` trains
//!    it), trained once and cached in `REPORT_DIR/generic/` with its recipe.
//! 2. **Banks** ([`banks`]): for each mapping lap, each N and each place definition, one model
//!    per map frame fitted by the bank builder (`placed_trainer::build`: HNM on the frame's
//!    place, warm-started from the generic model). A stride K builds a model only for every
//!    K-th map frame (positions 0, K, 2K, ... of the lap; places are still the N nearest
//!    frames of the whole lap). Two kinds of model are the same for every place definition
//!    and are built once: N = 1 (a place of one frame is the frame itself) and N >= the lap's
//!    length (the whole lap: one global model, as the paper's full-lap model). Banks live in
//!    `REPORT_DIR/banks/<key>/` ([`cache`]: the key names everything the models depend on);
//!    the builder's work folders keep every finished model, so a rerun (another N, another
//!    place, a smaller stride) builds only what is new.
//! 3. **Localisation**: every frame of the *other* lap is scored with the model of the built
//!    map frame it localises to: by pose, by appearance (GIST), or by time order
//!    ([`Localise`]).
//! 4. **Capacity**: each built map frame is also scored with its own model (the paper's dotted
//!    lines).
//! 5. **Detection**: one pass over the route's frames in parallel (rayon). All models share the
//!    generic model's geometry and lambdas, so each frame's feature pyramid is computed once
//!    and every model that scores the frame scores that pyramid
//!    (`placed_detector::detect::score_pyramid`, the engine's dense scorer and NMS).
//! 6. **Evaluation** with `placed-eval` (Dollar's protocol): detections of every model in
//!    `dets/`, curves in `curves/`, figures in `plots/`, `report.md` (Table I and Table II,
//!    [`markdown`]), `report.json` (every number, the HNM convergence of every bank, wall time
//!    per stage, [`report`]). Test laps are evaluated over their whole frame range; a capacity
//!    run over a strided subset of map frames is evaluated against `gt/` files holding those
//!    frames' boxes only.
//!
//! # What this crate owns
//! The experiment's protocol, its caches, its report (typed, JSON and markdown), and the
//! demo's offline pipeline that trains its generic model ([`world`]).
//!
//! # What it does not own
//! Training and bank building (`placed-trainer`), the engine (`placed-detector`), evaluation
//! and figures (`placed-eval`), file formats (`placed-model-bank`, `placed-dataset`), the
//! command line, progress bars and printing (`placectl`: progress arrives as [`Event`]s).
#![warn(missing_docs)]

pub mod banks;
pub mod cache;
pub mod files;
pub mod markdown;
pub mod plan;
pub mod report;
pub mod shape;
pub mod stages;
pub mod world;

pub use plan::{Baseline, ExperimentPlan, Localise, Size, Targets};
pub use report::Report;

use anyhow::{Context, Result};
use placed_model_bank::ModelFile;
use placed_trainer::build::BuildEvent;
use report::{
    BankReport, Config, DetectionReport, EvaluationReport, LocalisationReport, Metrics,
    StageSeconds, Summary,
};
use shape::{PlaceDefinitions, Shape, main_place};
use std::collections::BTreeMap;
use std::time::Instant;

/// What a run reports as it goes (from its worker threads too).
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// A line for the log.
    Note(String),
    /// The bank builder's progress.
    Build(BuildEvent),
    /// Detection starts on `frames` frames.
    DetectStarted {
        /// Frames to detect in.
        frames: usize,
    },
    /// One more frame detected.
    FrameDetected,
    /// Detection is done.
    DetectFinished,
}

/// Runs the experiment `plan` describes, writes its report (`report.json`, `report.md`) and
/// returns it; `progress` hears what happens.
pub fn run(plan: &ExperimentPlan, progress: &mut (dyn FnMut(Event) + Send)) -> Result<Report> {
    let t_all = Instant::now();
    let mut stages: Vec<StageSeconds> = Vec::new();
    let mut stage = |name: &str, t: Instant| {
        stages.push(StageSeconds {
            stage: name.into(),
            seconds: t.elapsed().as_secs_f64(),
        })
    };
    plan.validate()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(plan.threads.unwrap_or(0))
        .build()?;
    let out = &plan.out;
    for d in ["dets", "curves", "plots", "gt", "banks"] {
        stages::ensure_dir(&out.join(d))?;
    }
    let rs = stages::RouteSet::open(plan)?;
    let lap_frames = rs.lap_frames();

    // 1. The generic model.
    let t = Instant::now();
    let generic_path = stages::generic_model(plan, progress)?;
    let generic = ModelFile::read(&generic_path)
        .with_context(|| format!("reading the generic model {}", generic_path.display()))?;
    stage("generic model", t);
    let gen_hash = cache::file_hash(&generic_path)?;
    let route_hash = cache::route_fingerprint(&rs.route, &plan.data, plan.laps.as_deref())?;
    let bank_dir = cache::bank_dir(plan, &route_hash, &gen_hash)?;
    stages::ensure_dir(&bank_dir)?;

    // 2. Banks.
    let t = Instant::now();
    let mut banks = banks::load_banks(
        plan,
        &lap_frames,
        &rs.map_laps,
        &bank_dir,
        &generic_path,
        &generic,
        progress,
    )?;
    stage("banks", t);
    // How far each bank's places reach from their map frames (the paper's Fig. 8).
    let t = Instant::now();
    let spreads =
        pool.install(|| banks::place_spreads(&banks.banks, &lap_frames, plan.training.frame_step))?;
    for (b, sp) in banks.banks.iter_mut().zip(spreads) {
        b.spread = sp;
    }
    stage("place spread", t);

    // 3. Localisation of each test frame to a built map frame.
    let t = Instant::now();
    let loc = stages::localise(plan, &rs, &lap_frames, &pool)?;
    stage("localisation", t);

    // 4, 5. The outputs, then detection: one pyramid per frame, every model that scores it.
    let mut jobs = stages::jobs(plan, &rs, &lap_frames, &banks, &loc);
    let t = Instant::now();
    let detected = stages::detect(plan, &rs, &generic, &banks, &mut jobs, &pool, progress)?;
    let detect_s = t.elapsed().as_secs_f64();
    stage("detection", t);
    progress(Event::Note(format!(
        "experiment: {} frames, {} model scorings ({} pyramids) in {detect_s:.1}s",
        detected.frames, detected.scorings, detected.frames
    )));

    // 6. Write detections, evaluate.
    let t = Instant::now();
    let evals = stages::evaluate(plan, &rs, &lap_frames, &jobs.outputs)?;
    stage("evaluation", t);

    // 7. Figures, report.
    let t = Instant::now();
    let plots = stages::plots(plan, &rs, &evals)?;
    stage("plots", t);

    let evaluations: Vec<EvaluationReport> = evals
        .iter()
        .map(|e| EvaluationReport::of(e, &rs.decoys))
        .collect();
    let bank_reports: Vec<BankReport> = banks
        .banks
        .iter()
        .map(|b| BankReport::of(b, &lap_frames[&b.key.lap]))
        .collect();
    let places = plan.place_names();
    let shape: Vec<Shape> = rs
        .map_laps
        .iter()
        .filter_map(|&ml| {
            Shape::measure(
                &evaluations,
                &bank_reports,
                &plan.sizes,
                main_place(&places),
                lap_frames[&ml].len(),
                (ml, rs.other(ml)),
            )
        })
        .collect();
    let place_definitions: Vec<PlaceDefinitions> = rs
        .map_laps
        .iter()
        .filter_map(|&ml| {
            PlaceDefinitions::measure(
                &evaluations,
                &bank_reports,
                &plan.sizes,
                &places,
                lap_frames[&ml].len(),
                (ml, rs.other(ml)),
            )
        })
        .collect();
    let mut loc_sorted = loc.pose_distances.clone();
    loc_sorted.sort_by(f64::total_cmp);
    let total_seconds = t_all.elapsed().as_secs_f64();
    let mut decoy_labels: Vec<String> = rs.decoys.iter().map(|o| o.label.clone()).collect();
    decoy_labels.sort_unstable();
    decoy_labels.dedup();
    let metrics: BTreeMap<String, Metrics> = evals
        .iter()
        .map(|e| {
            let r = &e.result;
            let m = Metrics {
                ap: r.ap,
                lamr: r.lamr,
                max_f1: r.max_f1,
            };
            (e.name.clone(), m)
        })
        .collect();
    let report = Report {
        command: plan.command.clone(),
        config: Config {
            data: plan.data.clone(),
            laps: plan.laps.clone(),
            n: plan.sizes.iter().map(|s| s.label.clone()).collect(),
            place: places,
            rounds: plan.rounds,
            stride: plan.stride,
            localise: loc.method,
            min_height: plan.min_height,
            generic: generic_path,
            generic_hash: gen_hash,
            map_laps: rs.map_laps.clone(),
            lap_frames: rs
                .laps
                .iter()
                .map(|l| (l.to_string(), lap_frames[l].len()))
                .collect(),
            threads: pool.current_num_threads(),
            targets: plan.targets,
        },
        localisation: LocalisationReport {
            method: loc.method,
            median_pose_distance_m: loc_sorted.get(loc_sorted.len() / 2).copied(),
            max_pose_distance_m: loc_sorted.last().copied(),
        },
        evaluations,
        banks: bank_reports,
        shape,
        place_definitions,
        detection: DetectionReport {
            frames: detected.frames,
            pyramids: detected.frames,
            model_scorings: detected.scorings,
            seconds: detect_s,
        },
        stages_seconds: stages,
        total_seconds,
        plots,
        summary: Summary {
            report: out.join("report.md"),
            json: out.join("report.json"),
            total_seconds,
            metrics,
        },
        decoy_labels,
    };
    placed_model_bank::atomic::write_atomic(
        &out.join("report.md"),
        markdown::render(&report).as_bytes(),
    )?;
    placed_model_bank::atomic::write_atomic(
        &out.join("report.json"),
        report.to_json()?.as_bytes(),
    )?;
    Ok(report)
}

#[cfg(test)]
mod tests;
