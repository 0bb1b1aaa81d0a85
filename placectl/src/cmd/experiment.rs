//! `placectl experiment`: the paper's experiments end to end (Hawke et al. 2017, Tables I and
//! II and the capacity curves) on one route recording with two laps.
//!
//! # Protocol
//! 1. **Generic model**: `--generic M`, or the demo's generic model (trained by hard negative
//!    mining on a synthetic *training world*, exactly as `placectl demo` trains it), trained once
//!    and cached in `REPORT_DIR/generic/`.
//! 2. **Banks**: for each mapping lap, each N and each place definition, one model per map frame
//!    fitted by `bank build` (HNM on the frame's place, warm-started from the generic model).
//!    `--stride K` builds a model only for every K-th map frame (positions 0, K, 2K, ... of the
//!    lap; places are still the N nearest frames of the whole lap). Two kinds of model are the
//!    same for every place definition and are built once: N = 1 (a place of one frame is the
//!    frame itself) and N >= the lap's length (the whole lap: one global model, as the paper's
//!    full-lap model). Banks live in `REPORT_DIR/banks/<generic hash>-r<rounds>/`; the
//!    builder's work folders keep every finished model, so a rerun (another N, another place, a
//!    smaller stride) builds only what is new.
//! 3. **Localisation**: every frame of the *other* lap is scored with the model of the built map
//!    frame it localises to: by pose (nearest pose; `--localise pose`, the default when every
//!    frame has a pose), by appearance (nearest GIST descriptor, `--localise gist`, the default
//!    otherwise), or by time order (the map frame at the nearest relative position in its lap,
//!    `--localise time`: for a static camera such as PETS, where every frame shows the same
//!    place, this is the frame correspondence of the two halves of the sequence).
//! 4. **Capacity**: each built map frame is also scored with its own model (the paper's dotted
//!    lines).
//! 5. **Detection**: one pass over the route's frames in parallel (rayon). All models share the
//!    generic model's geometry and lambdas, so each frame's feature pyramid is computed once and
//!    every model that scores the frame scores that pyramid (the engine's dense scorer and NMS,
//!    the same as `placectl detect`; a unit test checks the boxes are identical).
//! 6. **Evaluation** with `placed-eval` (Dollar's protocol): detections of every model in
//!    `dets/`, curves in `curves/`, figures in `plots/`, `report.md` (Table I and Table II),
//!    `report.json` (every number, the HNM convergence of every bank, wall time per stage).
//!    Test laps are evaluated over their whole frame range (`placectl eval --frames a-b`); a
//!    capacity run over a strided subset of map frames is evaluated against `gt/` files holding
//!    those frames' boxes only (`placectl eval` without `--frames`).

use crate::cmd::build::{BuildCli, PlaceTraining, build_with};
use crate::cmd::detect::write_dets;
use anyhow::{Context, Result, bail};
use clap::{Args, Parser};
use placed_dataset::synth::PlaceKind;
use placed_dataset::{LapSpec, Route, RouteFrame};
use placed_detector::detect::{DetectorConfig, Model, detection_pyramid};
use placed_detector::image::RgbImage;
use placed_detector::nms::{Detection, nms_maxg};
use placed_detector::params::PyramidParams;
use placed_detector::pyramid::Pyramid;
use placed_detector::score::PackedModel;
use placed_eval::plot::{Figure, PlotCurve};
use placed_eval::{
    Diagnosis, EvalOptions, EvalResult, FrameRange, FrameSelection, GtBox, OBJECT_IOU, Object,
    background_on_objects, diagnose, evaluate,
};
use placed_model_bank::bank::{MiningEnd, PlaceEntry, Pose, TrainingSummary, write_bank};
use placed_model_bank::{Bank, BankMeta, ModelFile};
use rayon::prelude::*;
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `placectl experiment`.
#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// The route recording (plain layout, two laps).
    #[arg(long)]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv, e.g. `1-397,398-795`.
    #[arg(long)]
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
    pub training: PlaceTraining,
    /// Build a model for every K-th map frame only.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub stride: usize,
    /// Mapping laps, e.g. `1` (default: both, each tested on the other).
    #[arg(long, value_name = "LAPS")]
    pub map_laps: Option<String>,
    /// How test frames localise: auto, pose, gist or time.
    #[arg(long, value_name = "HOW", default_value = "auto")]
    pub localise: String,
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

/// What the report measures models against (`--target`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
struct Targets {
    /// AP at least this.
    ap: Option<f64>,
    /// LAMR at most this.
    lamr: Option<f64>,
    /// Max F1 at least this.
    f1: Option<f64>,
}

impl Targets {
    fn parse(specs: &[String]) -> Result<Targets> {
        let mut t = Targets::default();
        for spec in specs.iter().map(|x| x.trim()).filter(|x| !x.is_empty()) {
            let (k, v) = spec
                .split_once('=')
                .with_context(|| format!("--target {spec:?} is not METRIC=VALUE"))?;
            let x: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|x: &f64| (0.0..=1.0).contains(x))
                .with_context(|| format!("--target {spec:?}: the value must be in 0..=1"))?;
            let slot = match k.trim() {
                "ap" => &mut t.ap,
                "lamr" => &mut t.lamr,
                "f1" | "max_f1" => &mut t.f1,
                other => bail!("--target {spec:?}: unknown metric {other:?} (ap, lamr, f1)"),
            };
            *slot = Some(x);
        }
        Ok(t)
    }

    fn any(&self) -> bool {
        self.ap.is_some() || self.lamr.is_some() || self.f1.is_some()
    }
}

/// A place size as the experiment sees it.
#[derive(Clone, Debug, PartialEq)]
struct Size {
    /// As written on the command line (`10`, `lap`).
    label: String,
    /// Frames per place; `None` for the whole lap.
    n: Option<usize>,
}

/// What distinguishes one set of place models of a map lap: size and place definition, with
/// the place-independent cases (N = 1, whole lap) merged.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct BankKey {
    /// `time`, `gist`, `mi`, or `any` when the place definition does not matter.
    place: String,
    /// `1`, `10`, ..., or `lap`.
    n: String,
    /// The mapping lap.
    lap: u32,
}

impl BankKey {
    fn stem(&self) -> String {
        format!("{}-n{}-lap{}", self.place, self.n, self.lap)
    }
}

/// The place models of one bank, loaded: per built map frame, the index of its model in the
/// experiment's model list, and how it was trained.
struct LoadedBank {
    key: BankKey,
    /// Positions in the map lap of the built frames.
    positions: Vec<usize>,
    /// Model ids, one per position (all the same for the whole-lap model).
    models: Vec<usize>,
    summaries: Vec<TrainingSummary>,
    path: PathBuf,
    built: usize,
    seconds: f64,
    /// Models built and seconds spent building them, over every run that used this cache.
    build_log: (usize, f64),
    /// How far its places reach ([`place_spreads`], set once every bank is loaded).
    spread: Option<Spread>,
}

/// One detection file the experiment writes.
struct Output {
    name: String,
    lap: u32,
    /// `generic`, `place` or `capacity`.
    kind: &'static str,
    place: Option<String>,
    size: Option<String>,
    rows: BTreeMap<u32, Vec<Detection>>,
}

fn parse_sizes(s: &str) -> Result<Vec<Size>> {
    let mut v = Vec::new();
    for p in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let n = if p == "lap" {
            None
        } else {
            let k: usize = p
                .parse()
                .with_context(|| format!("--n {p:?} is not a number or `lap`"))?;
            anyhow::ensure!(k >= 1, "--n must be at least 1");
            Some(k)
        };
        v.push(Size {
            label: p.to_string(),
            n,
        });
    }
    anyhow::ensure!(!v.is_empty(), "--n lists no place size");
    // Increasing N, the whole lap last (the tables and the shape read them in this order).
    v.sort_by_key(|s| s.n.unwrap_or(usize::MAX));
    v.dedup_by_key(|s| s.n);
    Ok(v)
}

fn parse_places(s: &str) -> Result<Vec<String>> {
    let v: Vec<String> = s
        .split(',')
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect();
    for p in &v {
        anyhow::ensure!(
            matches!(p.as_str(), "time" | "gist" | "mi"),
            "unknown place definition {p:?} (time, gist, mi)"
        );
    }
    anyhow::ensure!(!v.is_empty(), "--place lists no place definition");
    Ok(v)
}

fn fnv(h: &mut u64, bytes: &[u8]) {
    for &x in bytes {
        *h ^= u64::from(x);
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

/// FNV-1a of a file's bytes: names the bank cache of a generic model.
fn file_hash(path: &Path) -> Result<String> {
    let b = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    fnv(&mut h, &b);
    Ok(format!("{:08x}", h >> 32))
}

/// A fingerprint of the recording (lap spec, ground truth, route file, frame files and their
/// sizes and times), so cached banks of another or re-rendered route are never reused.
fn route_fingerprint(route: &Route, a: &ExperimentArgs) -> Result<String> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    fnv(&mut h, a.laps.as_deref().unwrap_or("").as_bytes());
    for f in ["gt.csv", "route.csv"] {
        if let Ok(b) = std::fs::read(a.data.join(f)) {
            fnv(&mut h, &b);
        }
    }
    for f in &route.frames {
        let m = std::fs::metadata(&f.path).with_context(|| format!("{}", f.path.display()))?;
        let mtime = m
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        fnv(&mut h, &f.frame.to_le_bytes());
        fnv(&mut h, &f.lap.to_le_bytes());
        fnv(&mut h, &m.len().to_le_bytes());
        fnv(&mut h, &mtime.to_le_bytes());
    }
    Ok(format!("{:08x}", h >> 32))
}

/// `p` relative to the report folder when it lies inside it.
fn rel(out: &Path, p: &Path) -> String {
    p.strip_prefix(out).unwrap_or(p).display().to_string()
}

/// Scores a computed pyramid with `model` exactly as `Detector::detect_with` does (dense, no
/// cascade): windows above the threshold at every `stride`, boxes mapped back to the image,
/// capped at `max_candidates`, then NMS.
fn score_pyramid(
    pyr: &Pyramid,
    p: &PyramidParams,
    model: &Model,
    cfg: &DetectorConfig,
    scores: &mut Vec<f32>,
    keep: &mut Vec<bool>,
    out: &mut Vec<Detection>,
) -> Result<()> {
    out.clear();
    placed_detector::detect::dense_candidates(
        pyr.levels()
            .iter()
            .map(|l| placed_detector::detect::LevelInput {
                view: l.data.view(),
                scale: l.scale,
                scale_hw: l.scale_hw,
            }),
        &model.packed,
        &model.geometry,
        p.pad,
        cfg,
        scores,
        out,
    )?;
    nms_maxg(out, cfg.nms_overlap, keep);
    Ok(())
}

fn pack(
    mf_geometry: &placed_detector::params::ModelGeometry,
    channels: usize,
    lambdas: [f32; 3],
    w: &[f32],
    bias: f32,
) -> Result<Model> {
    let packed = PackedModel::pack(
        mf_geometry.cells_w(),
        mf_geometry.cells_h(),
        channels,
        w,
        bias,
    )?;
    Ok(Model {
        geometry: mf_geometry.clone(),
        lambdas,
        packed,
        cascade: None,
    })
}

/// Runs `bank build` through its own argument parser (so new builder flags keep defaults).
fn run_build(args: &[String]) -> Result<()> {
    #[derive(Parser)]
    struct W {
        #[command(flatten)]
        b: BuildCli,
    }
    let w = W::try_parse_from(std::iter::once("build".to_string()).chain(args.iter().cloned()))
        .map_err(|e| anyhow::anyhow!("bank build arguments: {e}"))?;
    build_with(&w.b.base, &w.b.training)
}

/// `bank build` flags for the non-default training options.
fn training_args(t: &PlaceTraining) -> Vec<String> {
    let d = PlaceTraining::default();
    let mut v: Vec<String> = Vec::new();
    if t.map_positives {
        v.push("--map-positives".into());
    }
    if let Some(p) = &t.positives_route {
        v.extend(["--positives-route".into(), p.to_string_lossy().into()]);
    }
    if t.jitter != d.jitter {
        v.extend(["--jitter".into(), t.jitter.to_string()]);
    }
    if let Some(p) = &t.seed_negatives {
        v.extend(["--seed-negatives".into(), p.to_string_lossy().into()]);
    }
    if t.mine_seed_images {
        v.push("--mine-seed-images".into());
    }
    if t.seed_windows != d.seed_windows {
        v.extend(["--seed-windows".into(), t.seed_windows.to_string()]);
    }
    if t.seed_frame_step != d.seed_frame_step {
        v.extend(["--seed-frame-step".into(), t.seed_frame_step.to_string()]);
    }
    if t.c != d.c {
        v.extend(["--c".into(), t.c.to_string()]);
    }
    if t.per_image != d.per_image {
        v.extend(["--per-image".into(), t.per_image.to_string()]);
    }
    if t.frame_step != d.frame_step {
        v.extend(["--frame-step".into(), t.frame_step.to_string()]);
    }
    if t.max_negatives != d.max_negatives {
        v.extend(["--max-negatives".into(), t.max_negatives.to_string()]);
    }
    if let Some(h) = t.mine_min_height {
        v.extend(["--mine-min-height".into(), h.to_string()]);
    }
    if t.remine_false_positives {
        v.push("--remine-false-positives".into());
    }
    v
}

/// The part of a bank cache key that the non-default training options add (empty for the
/// defaults, so existing caches stay valid).
fn training_key(t: &PlaceTraining) -> Result<String> {
    let d = PlaceTraining::default();
    let mut k = String::new();
    if t.map_positives {
        k.push_str("-mp");
    }
    if let Some(p) = &t.positives_route {
        // Another route's people: its name and a hash of its ground truth.
        let name = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        k.push_str(&format!("-pr{name}{}", file_hash(&p.join("gt.csv"))?));
    }
    if t.jitter != d.jitter {
        k.push_str(&format!("-j{}", t.jitter));
    }
    if let Some(p) = &t.seed_negatives {
        let n = std::fs::read_dir(p)
            .with_context(|| format!("listing {}", p.display()))?
            .count();
        let name = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        k.push_str(&format!("-s{name}{n}"));
        let gt = p.join("gt.csv");
        if gt.is_file() {
            // A route as seed negatives: its ground truth (the people kept out) too.
            k.push_str(&file_hash(&gt)?);
        }
    }
    if t.mine_seed_images {
        k.push_str("-ms");
    }
    if t.seed_frame_step != d.seed_frame_step {
        k.push_str(&format!("-sf{}", t.seed_frame_step));
    }
    if t.seed_windows != d.seed_windows {
        k.push_str(&format!("-w{}", t.seed_windows));
    }
    if t.c != d.c {
        k.push_str(&format!("-c{}", t.c));
    }
    if t.per_image != d.per_image {
        k.push_str(&format!("-i{}", t.per_image));
    }
    if t.frame_step != d.frame_step {
        k.push_str(&format!("-f{}", t.frame_step));
    }
    if t.max_negatives != d.max_negatives {
        k.push_str(&format!("-n{}", t.max_negatives));
    }
    if let Some(h) = t.mine_min_height {
        k.push_str(&format!("-h{h}"));
    }
    if t.remine_false_positives {
        k.push_str("-rfp");
    }
    Ok(k)
}

/// Everything the experiment computed, for the report.
struct Evaluated {
    name: String,
    lap: u32,
    kind: String,
    place: Option<String>,
    size: Option<String>,
    dets: PathBuf,
    gt: PathBuf,
    frames: Option<FrameRange>,
    frames_scored: usize,
    result: EvalResult,
}

/// Runs the command.
pub fn run(a: &ExperimentArgs) -> Result<()> {
    let v = experiment(a)?;
    println!("{}", serde_json::to_string_pretty(&v["summary"])?);
    Ok(())
}

/// Runs the experiment and returns the report's JSON.
pub fn experiment(a: &ExperimentArgs) -> Result<Value> {
    let t_all = Instant::now();
    let mut stages: Vec<(String, f64)> = Vec::new();
    let sizes = parse_sizes(&a.n)?;
    let places = parse_places(&a.place)?;
    let targets = Targets::parse(&a.target)?;
    anyhow::ensure!(a.stride >= 1, "--stride must be at least 1");
    anyhow::ensure!(
        a.min_height.is_finite() && a.min_height > 0.0,
        "--min-height must be positive"
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    let out = a.out.clone();
    for d in ["dets", "curves", "plots", "gt", "banks"] {
        std::fs::create_dir_all(out.join(d))
            .with_context(|| format!("creating {}", out.join(d).display()))?;
    }
    let lapspec = a.laps.as_deref().map(LapSpec::parse).transpose()?;
    let route = Route::open(&a.data, lapspec.as_ref())
        .with_context(|| format!("opening {}", a.data.display()))?;
    let laps = route.laps();
    anyhow::ensure!(
        laps.len() == 2,
        "the experiment needs a route with exactly two laps (found {:?})",
        laps
    );
    let other = |l: u32| if l == laps[0] { laps[1] } else { laps[0] };
    let map_laps: Vec<u32> = match &a.map_laps {
        None => laps.clone(),
        Some(s) => {
            let v: Vec<u32> = s
                .split(',')
                .map(|x| x.trim().parse::<u32>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("--map-laps {s:?}"))?;
            for l in &v {
                anyhow::ensure!(laps.contains(l), "--map-laps: no lap {l}");
            }
            v
        }
    };
    let lap_frames: HashMap<u32, Vec<&RouteFrame>> =
        laps.iter().map(|&l| (l, route.frames_of_lap(l))).collect();
    let gt_path = a.data.join("gt.csv");
    let gt_all = placed_eval::read_gt(&gt_path).context("reading the ground truth")?;
    let decoys = read_decoys(&a.data)?;

    // 1. The generic model. (A typo in its options is refused even when `--generic` is given.)
    let t = Instant::now();
    let world_places = PlaceKind::parse_list(&a.generic_places).context("--generic-places")?;
    let generic_path = match &a.generic {
        Some(p) => p.clone(),
        None => {
            let dir = out.join("generic");
            let p = dir.join("generic.model");
            // The cached model is reused only when it was trained with these options (an
            // older report without the recipe file, or other options, retrains it).
            let w = crate::cmd::demo::WorldGeneric {
                frames_per_lap: a.generic_frames_per_lap,
                rounds: a.generic_rounds,
                seed: a.generic_seed,
                world_places: world_places.clone(),
                c: a.generic_c,
                avoid_iou: a.generic_avoid_iou,
            };
            let recipe = format!(
                "frames-per-lap={} rounds={} seed={} places={} c={} avoid-iou={}\n",
                w.frames_per_lap,
                w.rounds,
                w.seed,
                PlaceKind::list_name(&w.world_places),
                w.c,
                w.avoid_iou
            );
            let recipe_path = dir.join("recipe.txt");
            let cached =
                p.is_file() && std::fs::read_to_string(&recipe_path).is_ok_and(|r| r == recipe);
            if !cached {
                eprintln!(
                    "experiment: training the demo's generic model ({}) -> {}",
                    recipe.trim_end(),
                    p.display()
                );
                crate::cmd::demo::run_quiet(&dir, &w)?;
                // Only the model is needed: drop the rendered routes.
                for d in ["route", "training-world"] {
                    let _ = std::fs::remove_dir_all(dir.join(d));
                }
                placed_model_bank::atomic::write_atomic(&recipe_path, recipe.as_bytes())
                    .with_context(|| format!("writing {}", recipe_path.display()))?;
            }
            p
        }
    };
    let generic = ModelFile::read(&generic_path)
        .with_context(|| format!("reading the generic model {}", generic_path.display()))?;
    let g = generic.geometry.clone();
    stages.push(("generic model".into(), t.elapsed().as_secs_f64()));
    let gen_hash = file_hash(&generic_path)?;
    let route_hash = route_fingerprint(&route, a)?;
    // The mining procedure's version first: banks trained by another version are not reused.
    let mut bank_key = format!(
        "m{}-d{route_hash}-g{gen_hash}-r{}",
        placed_trainer::hnm::MINING_VERSION,
        a.rounds
    );
    if a.avoid_iou != 0.1 {
        bank_key.push_str(&format!("-a{}", a.avoid_iou));
    }
    if let Some(p) = &a.positives {
        // Other positives, other banks: the directory's name and file count in the key.
        let n = std::fs::read_dir(p).map(|d| d.count()).unwrap_or(0);
        let name = p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        bank_key.push_str(&format!("-p{name}{n}"));
    }
    bank_key.push_str(&training_key(&a.training)?);
    let bank_dir = out.join("banks").join(bank_key);
    std::fs::create_dir_all(&bank_dir)?;

    // 2. Banks.
    let t = Instant::now();
    let mut models: Vec<Model> = vec![generic.to_model()?];
    let mut banks: Vec<LoadedBank> = Vec::new();
    // (place, size label, map lap) -> index in `banks`.
    let mut bank_of: BTreeMap<(String, String, u32), usize> = BTreeMap::new();
    let data_s = a.data.to_string_lossy().to_string();
    for &ml in &map_laps {
        let lap = &lap_frames[&ml];
        let len = lap.len();
        for size in &sizes {
            let global = size.n.is_none_or(|n| n >= len);
            let n_key = if global {
                "lap".to_string()
            } else {
                size.n.unwrap().to_string()
            };
            for place in &places {
                let key = BankKey {
                    place: if global || n_key == "1" {
                        "any".into()
                    } else {
                        place.clone()
                    },
                    n: n_key.clone(),
                    lap: ml,
                };
                let idx = match banks.iter().position(|b| b.key == key) {
                    Some(i) => i,
                    None => {
                        let b = load_bank(
                            &key,
                            global,
                            lap,
                            a,
                            &data_s,
                            &bank_dir,
                            &generic_path,
                            &generic,
                            &mut models,
                        )?;
                        banks.push(b);
                        banks.len() - 1
                    }
                };
                bank_of.insert((place.clone(), size.label.clone(), ml), idx);
            }
        }
    }
    stages.push(("banks".into(), t.elapsed().as_secs_f64()));

    // How far each bank's places reach from their map frames (the paper's Fig. 8).
    let t = Instant::now();
    let spreads = pool.install(|| place_spreads(&banks, &lap_frames, a.training.frame_step))?;
    for (b, sp) in banks.iter_mut().zip(spreads) {
        b.spread = sp;
    }
    stages.push(("place spread".into(), t.elapsed().as_secs_f64()));

    // 3. Localisation of each test frame to a built map frame.
    let t = Instant::now();
    let all_pose = route.frames.iter().all(|f| f.pose.is_some());
    let localise = match a.localise.as_str() {
        "auto" if all_pose => "pose",
        "auto" => "gist",
        "pose" => {
            anyhow::ensure!(all_pose, "--localise pose: some frames have no pose");
            "pose"
        }
        "gist" => "gist",
        "time" => "time",
        other => bail!("unknown --localise {other:?} (auto, pose, gist, time)"),
    };
    let gists: HashMap<u32, Vec<f32>> = if localise == "gist" {
        let need: Vec<&RouteFrame> = route.frames.iter().collect();
        let times: Vec<f64> = need.iter().map(|f| f.t).collect();
        let paths: Vec<PathBuf> = need.iter().map(|f| f.path.clone()).collect();
        let dp = placed_trainer::places::DescriptorParams {
            mi_size: None,
            ..Default::default()
        };
        let mf =
            pool.install(|| placed_trainer::places::map_frames_from_paths(&times, &paths, &dp))?;
        need.iter()
            .zip(mf)
            .map(|(f, m)| (f.frame, m.gist.unwrap_or_default()))
            .collect()
    } else {
        HashMap::new()
    };
    // Positions in the map lap of the built frames (the same for every bank of a lap).
    let built_positions =
        |ml: u32| -> Vec<usize> { (0..lap_frames[&ml].len()).step_by(a.stride).collect() };
    // test frame -> index into built_positions(map lap)
    let mut loc: HashMap<(u32, u32), usize> = HashMap::new();
    let mut loc_dist: Vec<f64> = Vec::new();
    for &ml in &map_laps {
        let tl = other(ml);
        let map = &lap_frames[&ml];
        let built = built_positions(ml);
        let test = &lap_frames[&tl];
        let rel = |v: &[&RouteFrame], i: usize| {
            if v.len() < 2 {
                0.0
            } else {
                (v[i].t - v[0].t) / (v[v.len() - 1].t - v[0].t).max(1e-12)
            }
        };
        for (ti, tf) in test.iter().enumerate() {
            let best = (0..built.len())
                .map(|k| {
                    let mf = map[built[k]];
                    let d = match localise {
                        "pose" => tf.pose.unwrap().dist(&mf.pose.unwrap()),
                        "gist" => l2(&gists[&tf.frame], &gists[&mf.frame]),
                        _ => (rel(test, ti) - rel(map, built[k])).abs(),
                    };
                    (k, d)
                })
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                .context("no built map frame")?;
            if localise == "pose" {
                loc_dist.push(best.1);
            }
            loc.insert((ml, tf.frame), best.0);
        }
    }
    stages.push(("localisation".into(), t.elapsed().as_secs_f64()));

    // 4. The outputs and, per frame, which model scores it for which output.
    let mut outputs: Vec<Output> = Vec::new();
    let mut jobs: HashMap<u32, Vec<(usize, usize)>> = HashMap::new();
    let new_out = |outputs: &mut Vec<Output>,
                   name: String,
                   lap: u32,
                   kind: &'static str,
                   place: Option<String>,
                   size: Option<String>| {
        outputs.push(Output {
            name,
            lap,
            kind,
            place,
            size,
            rows: BTreeMap::new(),
        });
        outputs.len() - 1
    };
    for &ml in &map_laps {
        let tl = other(ml);
        let o = new_out(
            &mut outputs,
            format!("generic-lap{tl}"),
            tl,
            "generic",
            None,
            None,
        );
        for f in &lap_frames[&tl] {
            jobs.entry(f.frame).or_default().push((o, 0));
        }
        // The generic model on the frames the capacity runs score: their reference.
        let o = new_out(
            &mut outputs,
            format!("generic-capacity-lap{ml}"),
            ml,
            "generic-capacity",
            None,
            None,
        );
        for pos in built_positions(ml) {
            let f = lap_frames[&ml][pos];
            jobs.entry(f.frame).or_default().push((o, 0));
        }
        for size in &sizes {
            for place in &places {
                let b = &banks[bank_of[&(place.clone(), size.label.clone(), ml)]];
                let o = new_out(
                    &mut outputs,
                    format!("{place}-n{}-lap{tl}", size.label),
                    tl,
                    "place",
                    Some(place.clone()),
                    Some(size.label.clone()),
                );
                for f in &lap_frames[&tl] {
                    let k = loc[&(ml, f.frame)];
                    jobs.entry(f.frame).or_default().push((o, b.models[k]));
                }
                let o = new_out(
                    &mut outputs,
                    format!("capacity-{place}-n{}-lap{ml}", size.label),
                    ml,
                    "capacity",
                    Some(place.clone()),
                    Some(size.label.clone()),
                );
                for (k, &pos) in b.positions.iter().enumerate() {
                    let f = lap_frames[&ml][pos];
                    jobs.entry(f.frame).or_default().push((o, b.models[k]));
                }
            }
        }
    }

    // 5. Detection: one pyramid per frame, every model that scores it.
    let t = Instant::now();
    let cfg = DetectorConfig {
        min_height: a.min_height,
        ..DetectorConfig::default()
    };
    let pp = detection_pyramid(&g, generic.lambdas, a.min_height);
    let mut frames: Vec<u32> = jobs.keys().copied().collect();
    frames.sort_unstable();
    let scorings: usize = frames
        .iter()
        .map(|f| {
            let mut m: Vec<usize> = jobs[f].iter().map(|j| j.1).collect();
            m.sort_unstable();
            m.dedup();
            m.len()
        })
        .sum();
    let bar = indicatif::ProgressBar::new(frames.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} {bar:30} {pos}/{len} frames, {per_sec}, eta {eta}",
        )
        .unwrap(),
    );
    bar.set_prefix("experiment: detect");
    type FrameResult = (u32, Vec<(usize, Vec<Detection>)>);
    let results: Vec<Result<FrameResult>> = pool.install(|| {
        frames
            .par_iter()
            .map_init(
                || (Pyramid::new(), Vec::new(), Vec::new(), Vec::new()),
                |(pyr, scores, keep, buf), &fr| {
                    let f = route.frame(fr).context("frame vanished")?;
                    let img = RgbImage::open(&f.path)
                        .with_context(|| format!("reading {}", f.path.display()))?;
                    pyr.compute(&img.view(), &pp)
                        .with_context(|| format!("pyramid of {}", f.path.display()))?;
                    let mut by_model: HashMap<usize, Vec<Detection>> = HashMap::new();
                    let mut res = Vec::new();
                    for &(o, m) in &jobs[&fr] {
                        if let std::collections::hash_map::Entry::Vacant(e) = by_model.entry(m) {
                            score_pyramid(pyr, &pp, &models[m], &cfg, scores, keep, buf)?;
                            e.insert(buf.clone());
                        }
                        res.push((o, by_model[&m].clone()));
                    }
                    bar.inc(1);
                    Ok((fr, res))
                },
            )
            .collect()
    });
    bar.finish_and_clear();
    for r in results {
        let (fr, res) = r?;
        for (o, d) in res {
            outputs[o].rows.insert(fr, d);
        }
    }
    let detect_s = t.elapsed().as_secs_f64();
    stages.push(("detection".into(), detect_s));
    eprintln!(
        "experiment: {} frames, {scorings} model scorings ({} pyramids) in {detect_s:.1}s",
        frames.len(),
        frames.len()
    );

    // 6. Write detections, evaluate.
    let t = Instant::now();
    let mut evals: Vec<Evaluated> = Vec::new();
    let lap_range = |l: u32| -> Option<FrameRange> {
        let v = &lap_frames[&l];
        let lo = v.iter().map(|f| f.frame).min()?;
        let hi = v.iter().map(|f| f.frame).max()?;
        (hi - lo + 1 == v.len() as u32).then(|| FrameRange::new(lo.into(), hi.into()))?
    };
    for o in &outputs {
        let path = out.join("dets").join(format!("{}.csv", o.name));
        let rows: Vec<(u64, Vec<Detection>)> = o
            .rows
            .iter()
            .map(|(f, d)| (u64::from(*f), d.clone()))
            .collect();
        write_dets(&path, &rows)?;
        let scored: Vec<u32> = o.rows.keys().copied().collect();
        let whole_lap = scored.len() == lap_frames[&o.lap].len();
        let (gt_file, range) = match (whole_lap, lap_range(o.lap)) {
            (true, Some(r)) => (gt_path.clone(), Some(r)),
            _ => {
                let p = out.join("gt").join(format!("{}.csv", o.name));
                write_gt_subset(&p, &gt_all, &scored)?;
                (p, None)
            }
        };
        let r = eval_files(&gt_file, &path, range)?;
        evals.push(Evaluated {
            name: o.name.clone(),
            lap: o.lap,
            kind: o.kind.into(),
            place: o.place.clone(),
            size: o.size.clone(),
            dets: path,
            gt: gt_file,
            frames: range,
            frames_scored: scored.len(),
            result: r,
        });
    }
    for spec in &a.baseline {
        let (name, p) = spec
            .split_once('=')
            .with_context(|| format!("--baseline {spec:?} is not NAME=CSV"))?;
        for &ml in &map_laps {
            let tl = other(ml);
            let range = lap_range(tl).context("the test lap's frame numbers are not contiguous")?;
            let r = eval_files(&gt_path, Path::new(p), Some(range))?;
            evals.push(Evaluated {
                name: format!("{name}-lap{tl}"),
                lap: tl,
                kind: "baseline".into(),
                place: None,
                size: None,
                dets: PathBuf::from(p),
                gt: gt_path.clone(),
                frames: Some(range),
                frames_scored: lap_frames[&tl].len(),
                result: r,
            });
        }
    }
    for e in &evals {
        let stem = out.join("curves").join(&e.name);
        write_curve(&stem.with_extension("pr.csv"), |w| {
            placed_eval::write_pr_csv(w, &e.result.pr)
        })?;
        write_curve(&stem.with_extension("roc.csv"), |w| {
            placed_eval::write_roc_csv(w, &e.result.roc)
        })?;
    }
    stages.push(("evaluation".into(), t.elapsed().as_secs_f64()));

    // 7. Figures, report.
    let t = Instant::now();
    let mut plots = Vec::new();
    for &ml in &map_laps {
        let tl = other(ml);
        let mut groups: Vec<(String, Vec<String>)> = vec![("all".into(), places.clone())];
        if places.len() > 1 {
            groups.extend(places.iter().map(|p| (p.clone(), vec![p.clone()])));
        }
        for (gname, gplaces) in groups {
            let mut pr = Figure::pr(format!("Precision-recall, lap {tl} ({gname})"));
            let mut roc = Figure::roc(format!("Miss rate vs FPPI, lap {tl} ({gname})"));
            let mut add = |e: &Evaluated, color: [u8; 3], dotted: bool| {
                let label = display_name(e);
                let (mut c1, mut c2) = (
                    PlotCurve::pr(&label, &e.result).with_color(color),
                    PlotCurve::roc(&label, &e.result).with_color(color),
                );
                if dotted {
                    c1 = c1.dotted();
                    c2 = c2.dotted();
                }
                pr.push(c1);
                roc.push(c2);
            };
            let fixed = [[0, 0, 0], [120, 120, 120], [150, 90, 40], [90, 150, 150]];
            for (k, e) in evals
                .iter()
                .filter(|e| e.lap == tl && (e.kind == "generic" || e.kind == "baseline"))
                .enumerate()
            {
                add(e, fixed[k % fixed.len()], false);
            }
            for (pi, place) in gplaces.iter().enumerate() {
                for (si, size) in sizes.iter().enumerate() {
                    let color = palette(si, pi, gplaces.len());
                    let find =
                        |kind: &str, lap: u32| find_eval(&evals, kind, lap, place, &size.label);
                    if let Some(e) = find("place", tl) {
                        add(e, color, false);
                    }
                    if let Some(e) = find("capacity", ml) {
                        add(e, color, true);
                    }
                }
            }
            for (fig, kind) in [(&pr, "pr"), (&roc, "roc")] {
                for ext in ["png", "svg"] {
                    let p = out
                        .join("plots")
                        .join(format!("lap{tl}-{gname}-{kind}.{ext}"));
                    fig.save(&p)
                        .with_context(|| format!("writing {}", p.display()))?;
                    plots.push(p);
                }
            }
        }
    }
    stages.push(("plots".into(), t.elapsed().as_secs_f64()));

    // The JSON of every number.
    let eval_json = |e: &Evaluated| -> Result<Value> {
        Ok(json!({
            "name": e.name,
            "label": display_name(e),
            "kind": e.kind,
            "lap": e.lap,
            "place": e.place,
            "n": e.size,
            "dets": e.dets,
            "gt": e.gt,
            "frames": e.frames.map(|r| r.to_string()),
            "frames_scored": e.frames_scored,
            "summary": serde_json::to_value(e.result.summary())?,
            "diagnosis": serde_json::to_value(diagnose(&e.result))?,
            "background_on_decoys": if decoys.is_empty() {
                Value::Null
            } else {
                serde_json::to_value(background_on_objects(&e.result, &decoys))?
            },
        }))
    };
    let bank_json: Vec<Value> = banks
        .iter()
        .map(|b| {
            let conv = b.summaries.iter().filter(|s| s.converged).count();
            let [no_fp, stalled, cap_fp, fp_unrecorded] = mining_ends(&b.summaries);
            let rounds: Vec<u32> = b.summaries.iter().map(|s| s.rounds).collect();
            let sep = |want: Option<bool>| b.summaries.iter().filter(|s| s.separable() == want).count();
            let errs: Vec<[u32; 2]> = b.summaries.iter().filter_map(|s| s.train_errors).collect();
            json!({
                "bank": b.key.stem(),
                "path": b.path,
                "map_lap": b.key.lap,
                "place": b.key.place,
                "n": b.key.n,
                "models": b.summaries.len(),
                "converged": conv,
                "hit_round_cap": b.summaries.len() - conv,
                "converged_as_paper": no_fp,
                "stalled": stalled,
                "hit_cap_with_false_positives": cap_fp,
                "not_converged_as_paper": stalled + cap_fp,
                "false_positives_unrecorded": fp_unrecorded,
                "separable": sep(Some(true)),
                "not_separable": sep(Some(false)),
                "train_errors_unrecorded": sep(None),
                "mean_train_errors": {
                    "positives": mean(errs.iter().map(|e| f64::from(e[0]))),
                    "negatives": mean(errs.iter().map(|e| f64::from(e[1]))),
                },
                "place_spread_m": b.spread,
                "mean_rounds": mean(rounds.iter().map(|&r| r as f64)),
                "mean_negatives": mean(b.summaries.iter().map(|s| s.negatives as f64)),
                "built_now": b.built,
                "build_seconds": b.seconds,
                "models_built_all_runs": b.build_log.0,
                "build_seconds_all_runs": b.build_log.1,
                "map_frames": b.positions.iter().map(|&p| lap_frames[&b.key.lap][p].frame).collect::<Vec<_>>(),
            })
        })
        .collect();
    let mut loc_sorted = loc_dist.clone();
    loc_sorted.sort_by(f64::total_cmp);
    let total_s = t_all.elapsed().as_secs_f64();
    let shapes: Vec<Shape> = map_laps
        .iter()
        .filter_map(|&ml| {
            Shape::measure(
                &evals,
                &banks,
                &bank_of,
                &sizes,
                main_place(&places),
                (ml, other(ml)),
            )
        })
        .collect();
    let definitions: Vec<PlaceDefinitions> = map_laps
        .iter()
        .filter_map(|&ml| {
            PlaceDefinitions::measure(&evals, &banks, &bank_of, &sizes, &places, (ml, other(ml)))
        })
        .collect();
    let mut v = json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "config": {
            "data": a.data, "laps": a.laps, "n": sizes.iter().map(|s| s.label.clone()).collect::<Vec<_>>(),
            "place": places, "rounds": a.rounds, "stride": a.stride, "localise": localise,
            "min_height": a.min_height, "generic": generic_path, "generic_hash": gen_hash,
            "map_laps": map_laps, "lap_frames": laps.iter().map(|l| (l.to_string(), lap_frames[l].len())).collect::<BTreeMap<_,_>>(),
            "threads": pool.current_num_threads(),
            "targets": targets,
        },
        "localisation": {
            "method": localise,
            "median_pose_distance_m": loc_sorted.get(loc_sorted.len() / 2),
            "max_pose_distance_m": loc_sorted.last(),
        },
        "evaluations": evals.iter().map(eval_json).collect::<Result<Vec<_>>>()?,
        "banks": bank_json,
        "shape": serde_json::to_value(&shapes)?,
        "place_definitions": serde_json::to_value(&definitions)?,
        "detection": { "frames": frames.len(), "pyramids": frames.len(), "model_scorings": scorings, "seconds": detect_s },
        "stages_seconds": stages.iter().map(|(k, s)| json!({"stage": k, "seconds": s})).collect::<Vec<_>>(),
        "total_seconds": total_s,
        "plots": plots,
    });
    // The report.
    let md = report_md(
        a,
        &v,
        &evals,
        &banks,
        &bank_of,
        &sizes,
        &places,
        &map_laps,
        &laps,
        localise,
        &targets,
        &decoys,
        &shapes,
        &definitions,
    )?;
    placed_model_bank::atomic::write_atomic(&out.join("report.md"), md.as_bytes())?;
    // Headline numbers (also on stdout).
    let mut headline = serde_json::Map::new();
    for e in &evals {
        headline.insert(
            e.name.clone(),
            json!({"ap": e.result.ap, "lamr": e.result.lamr, "max_f1": e.result.max_f1}),
        );
    }
    v["summary"] = json!({
        "report": out.join("report.md"),
        "json": out.join("report.json"),
        "total_seconds": total_s,
        "metrics": headline,
    });
    placed_model_bank::atomic::write_atomic(
        &out.join("report.json"),
        (serde_json::to_string_pretty(&v)? + "\n").as_bytes(),
    )?;
    Ok(v)
}

/// The gain in AP over the generic model that place models of N = 10–100 frames showed in the
/// paper (about +0.20), the experiment's target on the synthetic route.
const TARGET_GAIN: f64 = 0.20;

/// A model's AP on a test lap, by place size.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct SizeAp {
    /// The place size as given to `--n`.
    n: String,
    /// 11-point AP on the test lap.
    ap: f64,
}

/// One N = 10–100 against the generic model.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct ShapeGain {
    /// The place size as given to `--n`.
    n: String,
    /// 11-point AP on the test lap.
    ap: f64,
    /// AP minus the generic model's.
    gain: f64,
    /// `gain >= TARGET_GAIN`.
    met: bool,
}

/// How one N's models ended mining, counted the paper's way.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct ShapeMining {
    /// The place size as given to `--n`.
    n: String,
    /// Models in the bank (built map frames; 1 for the whole lap).
    models: usize,
    /// Mining stopped with false positives left, all taken before.
    stalled: usize,
    /// The round cap with false positives left (or not recorded).
    hit_cap: usize,
    /// `(stalled + hit_cap) / models`, from 0 to 1.
    share: f64,
}

/// The paper's shape on one test lap, for the main place definition (time when run): the
/// numbers and verdicts of report.md's "The paper's shape" section, in report.json as
/// `shape`. A verdict is `None` when the sizes it compares were not run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct Shape {
    /// The lap scored.
    test_lap: u32,
    /// The lap the models were built on.
    map_lap: u32,
    /// The place definition (`time`, `gist`, `mi`).
    place: String,
    /// The generic model's AP on the test lap.
    generic_ap: f64,
    /// [`TARGET_GAIN`].
    target_gain: f64,
    /// Every N from 10 to 100 that was run and is not the whole lap, in increasing N.
    gains: Vec<ShapeGain>,
    /// Sizes given as N = 10–100 that are the whole lap on this lap (N >= its length), so
    /// not counted in `gains`.
    mid_as_whole_lap: Vec<String>,
    /// Every one of `gains` met the target.
    gain_met: Option<bool>,
    /// The best of N = 10–100.
    best_mid: Option<SizeAp>,
    /// N = 1's AP.
    n1_ap: Option<f64>,
    /// N = 1 below every N = 10–100.
    n1_below: Option<bool>,
    /// The whole-lap model's AP.
    whole_lap_ap: Option<f64>,
    /// The whole lap's AP minus the best of N = 10–100 (negative: it falls).
    whole_lap_vs_best_mid: Option<f64>,
    /// The whole lap below every N = 10–100: the paper's collapse.
    whole_lap_falls: Option<bool>,
    /// The whole lap below the generic model, as the paper's full-lap model fell.
    whole_lap_below_generic: Option<bool>,
    /// Per N with a bank, in increasing N (the whole lap last).
    not_converged: Vec<ShapeMining>,
    /// [`rising_with_n`] of the shares.
    not_converged_trend: Option<&'static str>,
    /// The share never falls from one N to the next and ends above where it starts.
    not_converged_rises: Option<bool>,
}

/// One place size's part in the shape: its AP on the test lap and how its bank's models ended
/// mining (`[converged, stalled, at the cap, not recorded]`, as [`mining_ends`]).
#[derive(Clone, Debug)]
struct ShapeRow {
    label: String,
    /// Frames per place; `None` for `lap`.
    n: Option<usize>,
    /// The bank is the whole-lap model (`lap`, or N >= the lap's length).
    whole: bool,
    ap: Option<f64>,
    mining: Option<[usize; 4]>,
}

impl Shape {
    /// Measures it on test lap `tl` (models built on `ml`); `None` without a generic model.
    fn measure(
        evals: &[Evaluated],
        banks: &[LoadedBank],
        bank_of: &BTreeMap<(String, String, u32), usize>,
        sizes: &[Size],
        place: &str,
        (ml, tl): (u32, u32),
    ) -> Option<Shape> {
        let generic_ap = evals
            .iter()
            .find(|e| e.lap == tl && e.kind == "generic")?
            .result
            .ap;
        let rows: Vec<ShapeRow> = sizes
            .iter()
            .map(|n| {
                let bank = bank_of
                    .get(&(place.to_string(), n.label.clone(), ml))
                    .map(|&i| &banks[i]);
                ShapeRow {
                    label: n.label.clone(),
                    n: n.n,
                    whole: n.n.is_none() || bank.is_some_and(|b| b.key.n == "lap"),
                    ap: find_eval(evals, "place", tl, place, &n.label).map(|e| e.result.ap),
                    mining: bank.map(|b| mining_ends(&b.summaries)),
                }
            })
            .collect();
        Some(Shape::from_rows(place, (ml, tl), generic_ap, rows))
    }

    /// The shape from each size's numbers (in any order).
    fn from_rows(
        place: &str,
        (ml, tl): (u32, u32),
        generic_ap: f64,
        mut rows: Vec<ShapeRow>,
    ) -> Shape {
        rows.sort_by_key(|r| (r.whole, r.n.unwrap_or(usize::MAX)));
        let is_mid = |r: &ShapeRow| r.n.is_some_and(|k| (10..=100).contains(&k));
        let gains: Vec<ShapeGain> = rows
            .iter()
            .filter(|r| is_mid(r) && !r.whole)
            .filter_map(|r| {
                r.ap.map(|ap| ShapeGain {
                    n: r.label.clone(),
                    ap,
                    gain: ap - generic_ap,
                    met: ap - generic_ap >= TARGET_GAIN,
                })
            })
            .collect();
        let mid_as_whole_lap = rows
            .iter()
            .filter(|r| is_mid(r) && r.whole)
            .map(|r| r.label.clone())
            .collect();
        let best_mid = gains
            .iter()
            .max_by(|a, b| a.ap.total_cmp(&b.ap))
            .map(|g| SizeAp {
                n: g.n.clone(),
                ap: g.ap,
            });
        let best = best_mid.as_ref().map(|b| b.ap);
        let worst = gains.iter().map(|g| g.ap).reduce(f64::min);
        let n1_ap = rows
            .iter()
            .find(|r| r.n == Some(1) && !r.whole)
            .and_then(|r| r.ap);
        // The whole lap as `lap` when run, else the first size that is the whole lap.
        let whole_lap_ap = rows
            .iter()
            .filter(|r| r.whole)
            .min_by_key(|r| r.n.is_some())
            .and_then(|r| r.ap);
        let not_converged: Vec<ShapeMining> = rows
            .iter()
            .filter_map(|r| {
                let [c, stalled, hit_cap, unknown] = r.mining?;
                let models = c + stalled + hit_cap + unknown;
                Some(ShapeMining {
                    n: r.label.clone(),
                    models,
                    stalled,
                    hit_cap,
                    share: (stalled + hit_cap) as f64 / models.max(1) as f64,
                })
            })
            .collect();
        let shares: Vec<f64> = not_converged.iter().map(|m| m.share).collect();
        let not_converged_trend = rising_with_n(&shares);
        Shape {
            test_lap: tl,
            map_lap: ml,
            place: place.to_string(),
            generic_ap,
            target_gain: TARGET_GAIN,
            gain_met: (!gains.is_empty()).then(|| gains.iter().all(|g| g.met)),
            gains,
            mid_as_whole_lap,
            n1_below: n1_ap.zip(worst).map(|(one, w)| one < w),
            n1_ap,
            whole_lap_vs_best_mid: whole_lap_ap.zip(best).map(|(w, b)| w - b),
            whole_lap_falls: whole_lap_ap.zip(worst).map(|(w, lo)| w < lo),
            whole_lap_below_generic: whole_lap_ap.map(|w| w < generic_ap),
            whole_lap_ap,
            best_mid,
            not_converged,
            not_converged_rises: not_converged_trend.map(|t| t == RISING),
            not_converged_trend,
        }
    }

    /// report.md's section.
    fn markdown(&self, s: &mut String) {
        let g0 = self.generic_ap;
        for g in &self.gains {
            let _ = writeln!(
                s,
                "- N={}: AP {} vs generic {} ({:+.3}; target >= +{:.2}: {})",
                g.n,
                fmt3(g.ap),
                fmt3(g0),
                g.gain,
                self.target_gain,
                if g.met { "met" } else { "NOT met" }
            );
        }
        if self.gains.is_empty() {
            let _ = writeln!(
                s,
                "- no place model of N=10-100 was run{}: the target gain and the comparisons with N=1 and the whole lap need one",
                if self.mid_as_whole_lap.is_empty() {
                    String::new()
                } else {
                    format!(
                        " (N={} is the whole lap here)",
                        self.mid_as_whole_lap.join(", N=")
                    )
                }
            );
        } else if !self.mid_as_whole_lap.is_empty() {
            let _ = writeln!(
                s,
                "- N={} is the whole lap here (N >= the lap's length), so not counted as N=10-100",
                self.mid_as_whole_lap.join(", N=")
            );
        }
        let mid = || {
            self.gains
                .iter()
                .map(|g| format!("{} at N={}", fmt3(g.ap), g.n))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if let (Some(one), Some(below)) = (self.n1_ap, self.n1_below) {
            let _ = writeln!(
                s,
                "- N=1: AP {} ({} every N=10-100: {})",
                fmt3(one),
                if below { "below" } else { "NOT below" },
                mid()
            );
        }
        if let (Some(w), Some(below)) = (self.whole_lap_ap, self.whole_lap_below_generic) {
            let against_mid = match (self.whole_lap_vs_best_mid, self.whole_lap_falls) {
                (Some(d), Some(falls)) => format!(
                    "{d:+.3} against the best of N=10-100; {} every N=10-100; ",
                    if falls { "below" } else { "NOT below" }
                ),
                _ => String::new(),
            };
            let _ = writeln!(
                s,
                "- whole lap: AP {} ({against_mid}{} the generic model, as the paper's full-lap model fell)",
                fmt3(w),
                if below { "below" } else { "NOT below" }
            );
        }
        let caps: Vec<String> = self
            .not_converged
            .iter()
            .map(|m| {
                let how: Vec<String> = [(m.stalled, "stalled"), (m.hit_cap, "at the cap")]
                    .iter()
                    .filter(|(k, _)| *k > 0)
                    .map(|(k, what)| format!("{k} {what}"))
                    .collect();
                let mut t = format!("N={} {}/{}", m.n, m.stalled + m.hit_cap, m.models);
                if !how.is_empty() {
                    let _ = write!(t, " ({})", how.join(", "));
                }
                t
            })
            .collect();
        let _ = writeln!(
            s,
            "- HNM not converged the paper's way (false positives left: stalled, or at the round cap): {}{}",
            caps.join("; "),
            match self.not_converged_trend {
                Some(v) => format!("; {v}"),
                None => String::new(),
            }
        );
    }
}

/// One place size's APs by place definition (the paper's Table II), against time's and the
/// generic model's.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct DefinitionRow {
    /// The place size as given to `--n`.
    n: String,
    /// AP on the test lap per place definition run.
    ap: BTreeMap<String, f64>,
    /// Each other definition's AP minus time's (empty when time was not run).
    vs_time: BTreeMap<String, f64>,
    /// The definition with the highest AP at this N (of equal APs, the last by name).
    best: String,
    /// Every definition above the generic model.
    all_above_generic: bool,
    /// Mutual information below both time and GIST, as in the paper (`None` unless all three
    /// were run).
    mi_lowest: Option<bool>,
}

/// Table II's numbers on one test lap, in report.json as `place_definitions`: the sizes whose
/// models depend on the place definition (not N = 1 or the whole lap), with two or more
/// definitions run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct PlaceDefinitions {
    /// The lap scored.
    test_lap: u32,
    /// The lap the models were built on.
    map_lap: u32,
    /// The generic model's AP on the test lap.
    generic_ap: f64,
    /// In increasing N.
    rows: Vec<DefinitionRow>,
}

impl PlaceDefinitions {
    /// Measures it on test lap `tl` (models built on `ml`); `None` without a generic model or
    /// with fewer than two place definitions.
    fn measure(
        evals: &[Evaluated],
        banks: &[LoadedBank],
        bank_of: &BTreeMap<(String, String, u32), usize>,
        sizes: &[Size],
        places: &[String],
        (ml, tl): (u32, u32),
    ) -> Option<PlaceDefinitions> {
        if places.len() < 2 {
            return None;
        }
        let generic_ap = evals
            .iter()
            .find(|e| e.lap == tl && e.kind == "generic")?
            .result
            .ap;
        let per_size = sizes
            .iter()
            .map(|n| {
                let aps = places
                    .iter()
                    .filter(|p| {
                        bank_of
                            .get(&(p.to_string(), n.label.clone(), ml))
                            .is_some_and(|&i| banks[i].key.place != "any")
                    })
                    .filter_map(|p| {
                        find_eval(evals, "place", tl, p, &n.label).map(|e| (p.clone(), e.result.ap))
                    })
                    .collect();
                (n.label.clone(), aps)
            })
            .collect();
        Some(PlaceDefinitions::from_aps((ml, tl), generic_ap, per_size))
    }

    /// From each size's APs by definition; sizes with fewer than two are left out.
    fn from_aps(
        (ml, tl): (u32, u32),
        generic_ap: f64,
        per_size: Vec<(String, BTreeMap<String, f64>)>,
    ) -> PlaceDefinitions {
        let rows = per_size
            .into_iter()
            .filter(|(_, ap)| ap.len() >= 2)
            .map(|(n, ap)| {
                let vs_time = match ap.get("time") {
                    Some(&t) => ap
                        .iter()
                        .filter(|(p, _)| *p != "time")
                        .map(|(p, &a)| (p.clone(), a - t))
                        .collect(),
                    None => BTreeMap::new(),
                };
                let best = ap
                    .iter()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map(|(p, _)| p.clone())
                    .unwrap_or_default();
                let mi_lowest = match (ap.get("time"), ap.get("gist"), ap.get("mi")) {
                    (Some(&t), Some(&g), Some(&m)) => Some(m < t && m < g),
                    _ => None,
                };
                DefinitionRow {
                    all_above_generic: ap.values().all(|&a| a > generic_ap),
                    n,
                    ap,
                    vs_time,
                    best,
                    mi_lowest,
                }
            })
            .collect();
        PlaceDefinitions {
            test_lap: tl,
            map_lap: ml,
            generic_ap,
            rows,
        }
    }

    /// report.md's section under Table II.
    fn markdown(&self, s: &mut String) {
        if self.rows.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "\nAgainst the paper's Table II (GIST about as good as time, mutual information below both, all above the generic model):\n"
        );
        for r in &self.rows {
            let order = |p: &str| ["time", "gist", "mi"].iter().position(|x| *x == p);
            let mut items: Vec<(&String, &f64)> = r.ap.iter().collect();
            items.sort_by_key(|(p, _)| order(p));
            let parts: Vec<String> = items
                .into_iter()
                .map(|(p, &a)| match r.vs_time.get(p) {
                    Some(d) => format!("{p} {} ({d:+.3})", fmt3(a)),
                    None => format!("{p} {}", fmt3(a)),
                })
                .collect();
            let _ = writeln!(
                s,
                "- N={}: {}; best {}; {} above the generic model ({}){}",
                r.n,
                parts.join(", "),
                r.best,
                if r.all_above_generic {
                    "all"
                } else {
                    "NOT all"
                },
                fmt3(self.generic_ap),
                match r.mi_lowest {
                    Some(true) => "; MI the lowest, as in the paper",
                    Some(false) => "; MI NOT the lowest",
                    None => "",
                }
            );
        }
    }
}

/// How far one bank's places reach along the route (m), by the pose distance of each built
/// model's training frames from the model's own map frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Spread {
    /// Mean over the models of their frames' mean distance.
    mean: f64,
    /// Mean over the models of their farthest frame's distance (the paper's Fig. 8 caption:
    /// a 100-frame place by time "on average" reaches "up to 22 metres").
    mean_farthest: f64,
    /// The farthest frame of any model.
    max: f64,
}

/// Every bank's [`Spread`], in `banks`' order: the places are the builder's (the N nearest
/// frames by the bank's definition, from the same descriptors, thinned by `--frame-step` as
/// the builder thins them). The whole-lap model's one place is measured from each built map
/// frame, as it is used. `None` for a lap with a frame without a pose. Each is cached beside
/// its bank (`<bank>.spread.json`, with the map frames and frame step it was measured for), so
/// a rerun reads no frame for banks it has measured.
fn place_spreads(
    banks: &[LoadedBank],
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    frame_step: usize,
) -> Result<Vec<Option<Spread>>> {
    use crate::cmd::build::{descriptors_for, training_frames};
    use placed_trainer::places::{MapFrame, PlaceKind, PlaceSize, map_frames_from_paths};
    let kind_of = |place: &str| match place {
        "gist" => PlaceKind::Gist,
        "mi" => PlaceKind::Mi,
        _ => PlaceKind::Time,
    };
    #[derive(serde::Serialize, serde::Deserialize)]
    struct Cached {
        positions: Vec<usize>,
        frame_step: usize,
        spread: Spread,
    }
    let cache_of = |b: &LoadedBank| PathBuf::from(format!("{}.spread.json", b.path.display()));
    let cached: Vec<Option<Spread>> = banks
        .iter()
        .map(|b| {
            let text = std::fs::read_to_string(cache_of(b)).ok()?;
            let c: Cached = serde_json::from_str(&text).ok()?;
            (c.positions == b.positions && c.frame_step == frame_step).then_some(c.spread)
        })
        .collect();
    // Descriptors once per map lap, only those its unmeasured banks need (none for places by
    // time: no frame is read).
    let mut maps = HashMap::new();
    for (&ml, lap) in lap_frames {
        let kinds: Vec<PlaceKind> = banks
            .iter()
            .zip(&cached)
            .filter(|(b, c)| b.key.lap == ml && c.is_none())
            .map(|(b, _)| kind_of(&b.key.place))
            .collect();
        if kinds.is_empty() || lap.iter().any(|f| f.pose.is_none()) {
            continue;
        }
        let times: Vec<f64> = lap.iter().map(|f| f.t).collect();
        let map = if kinds.iter().any(|&k| k != PlaceKind::Time) {
            let paths: Vec<PathBuf> = lap.iter().map(|f| f.path.clone()).collect();
            map_frames_from_paths(&times, &paths, &descriptors_for(&kinds))?
        } else {
            times.iter().map(|&t| MapFrame::at(t)).collect()
        };
        maps.insert(ml, map);
    }
    banks
        .iter()
        .zip(cached)
        .map(|(b, cached)| {
            if cached.is_some() {
                return Ok(cached);
            }
            let Some(map) = maps.get(&b.key.lap) else {
                return Ok(None);
            };
            let lap = &lap_frames[&b.key.lap];
            let size = match b.key.n.as_str() {
                "lap" => PlaceSize::Lap,
                n => PlaceSize::N(n.parse().context("a bank's place size")?),
            };
            let per_model = b
                .positions
                .par_iter()
                .map(|&p| {
                    let near = training_frames(kind_of(&b.key.place), map, p, size, frame_step)?;
                    let pose = |i: usize| {
                        lap[i]
                            .pose
                            .context("a frame without a pose (checked before)")
                    };
                    let home = pose(p)?;
                    let d: Vec<f64> = near
                        .iter()
                        .map(|&j| Ok(pose(j)?.dist(&home)))
                        .collect::<Result<_>>()?;
                    Ok([
                        mean(d.iter().copied()),
                        d.iter().copied().fold(0.0, f64::max),
                    ])
                })
                .collect::<Result<Vec<[f64; 2]>>>()?;
            let spread = Spread {
                mean: mean(per_model.iter().map(|x| x[0])),
                mean_farthest: mean(per_model.iter().map(|x| x[1])),
                max: per_model.iter().map(|x| x[1]).fold(0.0, f64::max),
            };
            let c = Cached {
                positions: b.positions.clone(),
                frame_step,
                spread,
            };
            placed_model_bank::atomic::write_atomic(
                &cache_of(b),
                serde_json::to_string(&c)?.as_bytes(),
            )?;
            Ok(Some(spread))
        })
        .collect()
}

/// The evaluation of `kind` (`place`, `capacity`) on `lap` for `place` and place size `n`.
fn find_eval<'a>(
    evals: &'a [Evaluated],
    kind: &str,
    lap: u32,
    place: &str,
    n: &str,
) -> Option<&'a Evaluated> {
    evals.iter().find(|e| {
        e.kind == kind
            && e.lap == lap
            && e.place.as_deref() == Some(place)
            && e.size.as_deref() == Some(n)
    })
}

/// The place definition the report's Table I and shape use: time when run, else the first.
fn main_place(places: &[String]) -> &str {
    if places.iter().any(|p| p == "time") {
        "time"
    } else {
        places[0].as_str()
    }
}

/// [`rising_with_n`]'s verdict for a share that never falls and ends above where it starts.
const RISING: &str = "rising with N, as in the paper";

/// Whether a share (of models whose mining did not converge), given per N in increasing order,
/// rises with N as the paper's did; `None` with fewer than two N.
fn rising_with_n(shares: &[f64]) -> Option<&'static str> {
    let (first, last) = (*shares.first()?, *shares.last()?);
    if shares.len() < 2 {
        return None;
    }
    Some(if shares.iter().all(|&x| x == first) {
        "the same at every N"
    } else if last > first && shares.iter().all(|&x| x <= last) {
        if shares.windows(2).all(|w| w[1] >= w[0]) {
            RISING
        } else {
            "highest for the largest place, but not rising at every step"
        }
    } else {
        "NOT rising with N"
    })
}

/// `[converged (no false positive left), stalled, at the cap (with false positives left, or
/// not recorded), stopped before the cap with its false positives not recorded]` (see
/// [`placed_model_bank::bank::MiningEnd`]).
fn mining_ends(summaries: &[TrainingSummary]) -> [usize; 4] {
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

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = it.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = f64::from(*x) - f64::from(*y);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Colours by place size (one hue per N), shaded by place definition.
fn palette(si: usize, pi: usize, n_places: usize) -> [u8; 3] {
    const HUES: [[u8; 3]; 6] = [
        [214, 39, 40],
        [31, 119, 180],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [23, 190, 207],
    ];
    let c = HUES[si % HUES.len()];
    if n_places <= 1 {
        return c;
    }
    let f = 1.0 - 0.35 * pi as f64 / (n_places - 1).max(1) as f64;
    [
        (c[0] as f64 * f) as u8,
        (c[1] as f64 * f) as u8,
        (c[2] as f64 * f) as u8,
    ]
}

fn display_name(e: &Evaluated) -> String {
    match e.kind.as_str() {
        "generic" => "generic".into(),
        "baseline" => e
            .name
            .rsplit_once("-lap")
            .map_or(e.name.clone(), |x| x.0.to_string()),
        "place" => format!(
            "{} N={}",
            e.place.as_deref().unwrap_or("?"),
            e.size.as_deref().unwrap_or("?")
        ),
        "generic-capacity" => "generic (capacity frames)".into(),
        _ => format!(
            "capacity {} N={}",
            e.place.as_deref().unwrap_or("?"),
            e.size.as_deref().unwrap_or("?")
        ),
    }
}

fn write_curve(
    path: &Path,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    use std::io::Write;
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w)
        .and_then(|()| w.flush())
        .with_context(|| format!("writing {}", path.display()))
}

fn write_gt_subset(path: &Path, gt: &[GtBox], frames: &[u32]) -> Result<()> {
    let keep: std::collections::HashSet<u64> = frames.iter().map(|&f| u64::from(f)).collect();
    let mut s = String::from("frame,x,y,w,h,ignore\n");
    for b in gt.iter().filter(|b| keep.contains(&b.frame)) {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{}",
            b.frame,
            b.x,
            b.y,
            b.w,
            b.h,
            u8::from(b.ignore)
        );
    }
    placed_model_bank::atomic::write_atomic(path, s.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Evaluates a detection file as `placectl eval --gt GT --dets DETS [--frames a-b]` does.
pub fn eval_files(gt: &Path, dets: &Path, frames: Option<FrameRange>) -> Result<EvalResult> {
    let g = placed_eval::read_gt(gt).with_context(|| format!("reading {}", gt.display()))?;
    let d = placed_eval::read_dets(dets).with_context(|| format!("reading {}", dets.display()))?;
    let opts = EvalOptions {
        frames: frames.map_or(FrameSelection::Present, FrameSelection::Range),
        ..EvalOptions::default()
    };
    Ok(evaluate(&g, &d, &opts)?)
}

/// Builds (or finds cached) the models of one bank and loads them into `models`.
#[allow(clippy::too_many_arguments)]
fn load_bank(
    key: &BankKey,
    global: bool,
    lap: &[&RouteFrame],
    a: &ExperimentArgs,
    data_s: &str,
    bank_dir: &Path,
    generic_path: &Path,
    generic: &ModelFile,
    models: &mut Vec<Model>,
) -> Result<LoadedBank> {
    let t = Instant::now();
    let len = lap.len();
    // The whole-lap model is one model (position 0's place is the whole lap).
    let (positions, shards): (Vec<usize>, usize) = if global {
        (vec![0], len)
    } else {
        ((0..len).step_by(a.stride).collect(), a.stride)
    };
    let base = bank_dir.join(key.stem());
    let work = PathBuf::from(format!("{}.bank.work", base.display()));
    let full_bank = PathBuf::from(format!("{}.bank", base.display()));
    let have = |p: usize| work.join(format!("frame-{}.model", lap[p].frame)).is_file();
    let missing = positions.iter().filter(|&&p| !have(p)).count();
    // A bank this build cannot open (an older format, from an older placectl) is not reused;
    // its models are, from the work folder.
    let full_ok = is_current_bank(&full_bank);
    let complete_bank = !global && shards == 1 && full_ok;
    let mut built = 0;
    if missing > 0 && !complete_bank {
        let place = if key.place == "any" {
            "time"
        } else {
            key.place.as_str()
        };
        let n = if global {
            "lap".to_string()
        } else {
            key.n.clone()
        };
        eprintln!(
            "experiment: bank {} (map lap {}): building {missing} of {} models",
            key.stem(),
            key.lap,
            positions.len()
        );
        let mut args = vec![
            "--data".to_string(),
            data_s.to_string(),
            "--lap".into(),
            key.lap.to_string(),
            "--n".into(),
            n,
            "--place".into(),
            place.into(),
            "--generic".into(),
            generic_path.to_string_lossy().into(),
            "--rounds".into(),
            a.rounds.to_string(),
            "--avoid-iou".into(),
            a.avoid_iou.to_string(),
            "--shard".into(),
            format!("0/{shards}"),
            "--shard-only".into(),
            "--out".into(),
            full_bank.to_string_lossy().into(),
        ];
        if let Some(l) = &a.laps {
            args.push("--laps".into());
            args.push(l.clone());
        }
        if let Some(p) = &a.positives {
            args.push("--positives".into());
            args.push(p.to_string_lossy().into());
        }
        args.extend(training_args(&a.training));
        let tb = Instant::now();
        run_build(&args)?;
        built = missing;
        let secs = tb.elapsed().as_secs_f64();
        eprintln!(
            "experiment: bank {}: {missing} models in {secs:.1}s",
            key.stem()
        );
        // The build time of every model in the work folder, over all runs (for cached reruns).
        let log = work.join("experiment-build-seconds.csv");
        let mut text = std::fs::read_to_string(&log).unwrap_or_default();
        let _ = writeln!(text, "{missing},{secs:.3}");
        placed_model_bank::atomic::write_atomic(&log, text.as_bytes())?;
    }
    let (models_timed, seconds_all_runs) =
        std::fs::read_to_string(work.join("experiment-build-seconds.csv"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| {
                let (m, s) = l.split_once(',')?;
                Some((m.parse::<usize>().ok()?, s.parse::<f64>().ok()?))
            })
            .fold((0, 0.0), |(m0, s0), (m, s)| (m0 + m, s0 + s));
    // Load: the full bank when the builder wrote one, else the strided subset, written as a
    // bank of its own.
    let bank_path = if complete_bank || (!global && shards == 1 && is_current_bank(&full_bank)) {
        full_bank
    } else {
        let name = if global {
            format!("{}.bank", base.display())
        } else {
            format!("{}-s{}.bank", base.display(), a.stride)
        };
        let p = PathBuf::from(name);
        if !is_current_bank(&p) || built > 0 {
            let mut places = Vec::new();
            for &pos in &positions {
                let f = lap[pos];
                let mp = work.join(format!("frame-{}.model", f.frame));
                let m =
                    ModelFile::read(&mp).with_context(|| format!("reading {}", mp.display()))?;
                anyhow::ensure!(
                    m.geometry == generic.geometry && m.weights.len() == generic.weights.len(),
                    "{} does not match the generic model",
                    mp.display()
                );
                let entry = PlaceEntry {
                    frame: f.frame,
                    lap: f.lap,
                    t: f.t,
                    pose: f.pose.map(|p| Pose {
                        x: p.x,
                        y: p.y,
                        yaw: p.yaw,
                    }),
                    appearance: Vec::new(),
                    bias: m.bias,
                    summary: TrainingSummary::from_meta(&m.meta),
                    crc: 0,
                };
                places.push((entry, m.weights));
            }
            let meta = BankMeta::of_generic(generic, &format!("{}-n{}", key.place, key.n));
            write_bank(&p, meta, &generic.weights, &places)?;
        }
        p
    };
    let bank =
        Bank::read(&bank_path).with_context(|| format!("opening {}", bank_path.display()))?;
    let meta = bank.meta().clone();
    let bg = meta.model_geometry();
    anyhow::ensure!(
        bg == generic.geometry && meta.lambdas == generic.lambdas,
        "{}: geometry or lambdas differ from the generic model's",
        bank_path.display()
    );
    let index: HashMap<u32, usize> = bank
        .entries()
        .iter()
        .enumerate()
        .map(|(i, e)| (e.frame, i))
        .collect();
    let mut ids = Vec::new();
    let mut summaries = Vec::new();
    for &pos in &positions {
        let f = lap[pos];
        let i = *index.get(&f.frame).with_context(|| {
            format!("{} has no model for frame {}", bank_path.display(), f.frame)
        })?;
        let (w, b) = bank.model(i)?;
        models.push(pack(&bg, meta.channels as usize, meta.lambdas, &w, b)?);
        ids.push(models.len() - 1);
        summaries.push(bank.entries()[i].summary.clone());
    }
    let (positions, ids) = if global {
        // One model for every built position of the lap.
        let all: Vec<usize> = (0..len).step_by(a.stride).collect();
        let id = ids[0];
        (all.clone(), vec![id; all.len()])
    } else {
        (positions, ids)
    };
    Ok(LoadedBank {
        key: key.clone(),
        positions,
        models: ids,
        summaries,
        path: bank_path,
        built,
        seconds: t.elapsed().as_secs_f64(),
        build_log: (models_timed, seconds_all_runs),
        spread: None,
    })
}

/// Whether `p` is a bank this build opens (so one of an older format, or damaged, is written
/// again from the work folder instead of failing the run).
fn is_current_bank(p: &Path) -> bool {
    p.is_file() && Bank::read(p).is_ok()
}

fn fmt3(x: f64) -> String {
    format!("{x:.3}")
}

/// A row's name in the targets and diagnosis tables.
fn row_label(e: &Evaluated) -> String {
    match e.kind.as_str() {
        "place" => format!("P.D. model: N={}", e.size.as_deref().unwrap_or("?")),
        _ => format!("Baseline: {}", display_name(e)),
    }
}

/// `0.857 (missed by 0.033)` or `0.912 (met)`; `higher` = the metric should be at least the
/// target.
fn against(x: f64, target: Option<f64>, higher: bool) -> String {
    match target {
        None => fmt3(x),
        Some(t) => {
            let gap = if higher { t - x } else { x - t };
            if gap <= 0.0 {
                format!("{} (met)", fmt3(x))
            } else {
                format!("{} (missed by {})", fmt3(x), fmt3(gap))
            }
        }
    }
}

/// The targets table and, for the best row by AP, why the missed targets were missed.
fn targets_md(s: &mut String, t: &Targets, rows: &[&Evaluated]) {
    let show = |x: Option<f64>| x.map_or("-".to_string(), fmt3);
    let _ = writeln!(
        s,
        "\n### Against the targets (AP >= {}, LAMR <= {}, max F1 >= {})\n",
        show(t.ap),
        show(t.lamr),
        show(t.f1)
    );
    let _ = writeln!(s, "| model | AP | LAMR | max F1 |");
    let _ = writeln!(s, "|---|---|---|---|");
    for e in rows {
        let r = &e.result;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            row_label(e),
            against(r.ap, t.ap, true),
            against(r.lamr, t.lamr, false),
            against(r.max_f1, t.f1, true)
        );
    }
    let Some(best) = rows
        .iter()
        .filter(|e| e.kind == "place")
        .max_by(|a, b| a.result.ap.total_cmp(&b.result.ap))
    else {
        return;
    };
    let (r, d) = (&best.result, diagnose(&best.result));
    let missed_ap = t.ap.is_some_and(|x| r.ap < x);
    let missed_lamr = t.lamr.is_some_and(|x| r.lamr > x);
    let missed_f1 = t.f1.is_some_and(|x| r.max_f1 < x);
    if !(missed_ap || missed_lamr || missed_f1) {
        let _ = writeln!(
            s,
            "\nThe best place model ({}) meets every target.",
            row_label(best)
        );
        return;
    }
    let _ = writeln!(
        s,
        "\nWhy the best place model by AP ({}) misses:\n",
        row_label(best)
    );
    if missed_ap {
        let samples: Vec<String> = r.pr_precision_at_ref.iter().map(|p| fmt3(*p)).collect();
        let _ = writeln!(
            s,
            "- AP {} < {}: its detections reach recall {}, so the 11-point AP can be at most {}; its precision at recall 0, 0.1, ..., 1 is {}.",
            fmt3(r.ap),
            fmt3(t.ap.unwrap_or(0.0)),
            fmt3(d.max_recall),
            fmt3(d.ap_ceiling),
            samples.join(", ")
        );
    }
    if missed_lamr || missed_f1 {
        let f = &d.top_false;
        let _ = writeln!(
            s,
            "- {}: of its {} highest-scoring boxes (as many as there are people), {} are false: {} near misses (IoU 0.3-0.5 with a person), {} duplicates, {} on parts of people (IoU 0.1-0.3), {} on background.",
            match (missed_lamr, missed_f1) {
                (true, true) => format!("LAMR {} and max F1 {}", fmt3(r.lamr), fmt3(r.max_f1)),
                (true, false) => format!("LAMR {}", fmt3(r.lamr)),
                _ => format!("max F1 {}", fmt3(r.max_f1)),
            },
            d.top,
            f.total(),
            f.near_miss,
            f.duplicate,
            f.partial,
            f.background
        );
        let _ = writeln!(
            s,
            "- {} of the {} people are never found: {} with a box within IoU 0.3 (poorly placed), {} unseen.",
            d.missed.poorly_placed + d.missed.unseen,
            d.people,
            d.missed.poorly_placed,
            d.missed.unseen
        );
    }
}

/// What limits each row: recall reached and the AP it allows, the top false positives by
/// overlap with people, and the missed people.
fn diagnosis_md(s: &mut String, rows: &[&Evaluated]) {
    let _ = writeln!(s, "\n### What limits the numbers\n");
    let _ = writeln!(
        s,
        "| model | max recall | AP ceiling | false among the top boxes | duplicate / near miss / part / background | people missed | poorly placed / unseen |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for e in rows {
        let d: Diagnosis = diagnose(&e.result);
        let f = &d.top_false;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} of {} | {} / {} / {} / {} | {} of {} | {} / {} |",
            row_label(e),
            fmt3(d.max_recall),
            fmt3(d.ap_ceiling),
            f.total(),
            d.top,
            f.duplicate,
            f.near_miss,
            f.partial,
            f.background,
            d.missed.poorly_placed + d.missed.unseen,
            d.people,
            d.missed.poorly_placed,
            d.missed.unseen
        );
    }
    let _ = writeln!(
        s,
        "\nTop boxes: the highest-scoring detections, as many as there are people; a false one is a duplicate (IoU >= 0.5 with a person another box found), a near miss (0.3-0.5), on a part of a person (0.1-0.3) or on background (< 0.1). Missed people: found by no box at any score; poorly placed when some box overlaps them by IoU >= 0.3. The AP ceiling is the 11-point AP's maximum at that recall."
    );
}

/// Where each row's background false positives stand, when the route says where its decoys
/// are (`decoys.csv` of a synthetic route).
fn decoys_md(s: &mut String, rows: &[&Evaluated], decoys: &[Object]) {
    if decoys.is_empty() {
        return;
    }
    let mut labels: Vec<&str> = decoys.iter().map(|o| o.label.as_str()).collect();
    labels.sort_unstable();
    labels.dedup();
    let _ = writeln!(
        s,
        "\n### Background false positives on the route's decoys\n"
    );
    let _ = writeln!(
        s,
        "| model | background among the top boxes | on a decoy: {} | other background |",
        labels.join(" / ")
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for e in rows {
        let c = background_on_objects(&e.result, decoys);
        let on: Vec<String> = labels
            .iter()
            .map(|l| c.get(*l).copied().unwrap_or(0).to_string())
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            row_label(e),
            c.values().sum::<usize>(),
            on.join(" / "),
            c.get("other").copied().unwrap_or(0)
        );
    }
    let _ = writeln!(
        s,
        "\nA background false positive (best IoU with a person < 0.1, among the top boxes above) is on a decoy when its IoU with one of the frame's decoys (`decoys.csv`: drawn person-like figures that are not people, standing at the same places in both laps) is >= {OBJECT_IOU}. They are the place's own clutter, where a model fitted to the place could take them as negatives."
    );
}

/// The decoys of a synthetic route: `DIR/decoys.csv` (`frame,x,y,w,h,...` with an optional
/// `kind` column), or none when the file is absent.
fn read_decoys(dir: &Path) -> Result<Vec<Object>> {
    let p = dir.join("decoys.csv");
    if !p.is_file() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .with_context(|| format!("{}: empty (no header line)", p.display()))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let need = |name: &str| {
        col(name).with_context(|| format!("{}: no {name:?} column in {header:?}", p.display()))
    };
    let (cf, cx, cy, cw, ch) = (
        need("frame")?,
        need("x")?,
        need("y")?,
        need("w")?,
        need("h")?,
    );
    let ck = col("kind");
    let mut out = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        anyhow::ensure!(
            f.len() == cols.len(),
            "{}:{}: {} fields, the header has {}",
            p.display(),
            i + 1,
            f.len(),
            cols.len()
        );
        let num = |c: usize| -> Result<f64> {
            let v: f64 = f[c].parse().with_context(|| {
                format!("{}:{}: {:?} is not a number", p.display(), i + 1, f[c])
            })?;
            anyhow::ensure!(
                v.is_finite(),
                "{}:{}: {v} is not finite",
                p.display(),
                i + 1
            );
            Ok(v)
        };
        let frame: u64 = f[cf]
            .parse()
            .with_context(|| format!("{}:{}: bad frame {:?}", p.display(), i + 1, f[cf]))?;
        out.push(Object {
            frame,
            bbox: [num(cx)?, num(cy)?, num(cw)?, num(ch)?],
            label: ck.map_or("decoy", |k| f[k]).to_string(),
        });
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn report_md(
    a: &ExperimentArgs,
    v: &Value,
    evals: &[Evaluated],
    banks: &[LoadedBank],
    bank_of: &BTreeMap<(String, String, u32), usize>,
    sizes: &[Size],
    places: &[String],
    map_laps: &[u32],
    laps: &[u32],
    localise: &str,
    targets: &Targets,
    decoys: &[Object],
    shapes: &[Shape],
    definitions: &[PlaceDefinitions],
) -> Result<String> {
    let other = |l: u32| if l == laps[0] { laps[1] } else { laps[0] };
    let mut s = String::new();
    let _ = writeln!(s, "# Place-dependent detection: experiment report\n");
    let _ = writeln!(
        s,
        "Command: `placectl {}`\n",
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let _ = writeln!(
        s,
        "Route `{}`; place sizes {}; place definitions {}; {} mining rounds at most; a model for every {} map frame(s); test frames localised by {}; people down to {} px. Every number below is in `report.json`; every detection file in `dets/`.\n",
        a.data.display(),
        sizes
            .iter()
            .map(|x| x.label.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        places.join(", "),
        a.rounds,
        a.stride,
        localise,
        a.min_height
    );
    let find = |kind: &str, lap: u32, place: &str, n: &str| find_eval(evals, kind, lap, place, n);
    let bank_for = |place: &str, n: &Size, ml: u32| {
        bank_of
            .get(&(place.to_string(), n.label.clone(), ml))
            .map(|&i| &banks[i])
    };
    // How mining ended: converged / stalled with false positives left / hit the cap.
    let hnm = |b: Option<&LoadedBank>| match b {
        Some(b) => {
            let [c, st, cap, unknown] = mining_ends(&b.summaries);
            let mut t = format!("{c} / {st} / {cap}");
            if unknown > 0 {
                let _ = write!(t, " ({unknown} converged, false positives not recorded)");
            }
            t
        }
        None => "-".into(),
    };
    // The paper's loss of class separability: models whose final fit still misclassifies
    // part of its own training set (models trained before this was recorded are counted apart).
    let separated = |b: Option<&LoadedBank>| match b {
        Some(b) => {
            let count = |want| b.summaries.iter().filter(|s| s.separable() == want).count();
            let unknown = count(None);
            let mut t = format!("{} / {}", count(Some(true)), count(Some(false)));
            if unknown > 0 {
                let _ = write!(t, " ({unknown} not recorded)");
            }
            t
        }
        None => "-".into(),
    };
    let main_place = main_place(places);
    for &ml in map_laps {
        let tl = other(ml);
        let _ = writeln!(s, "## Test lap {tl} (models built on lap {ml})\n");
        let _ = writeln!(
            s,
            "### Table I: baselines and place models (place = {main_place})\n"
        );
        let _ = writeln!(
            s,
            "| model | AP | LAMR | max F1 | capacity AP | capacity LAMR | capacity F1 | HNM converged / stalled / hit cap | training set separated / not | detections |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        let gen_cap = evals
            .iter()
            .find(|e| e.lap == ml && e.kind == "generic-capacity");
        for e in evals
            .iter()
            .filter(|e| e.lap == tl && (e.kind == "generic" || e.kind == "baseline"))
        {
            let c = gen_cap.filter(|_| e.kind == "generic");
            let _ = writeln!(
                s,
                "| Baseline: {} | {} | {} | {} | {} | {} | {} | | | `{}` |",
                display_name(e),
                fmt3(e.result.ap),
                fmt3(e.result.lamr),
                fmt3(e.result.max_f1),
                c.map_or(String::new(), |c| fmt3(c.result.ap)),
                c.map_or(String::new(), |c| fmt3(c.result.lamr)),
                c.map_or(String::new(), |c| fmt3(c.result.max_f1)),
                rel(&a.out, &e.dets)
            );
        }
        for n in sizes {
            let Some(e) = find("place", tl, main_place, &n.label) else {
                continue;
            };
            let c = find("capacity", ml, main_place, &n.label);
            let b = bank_for(main_place, n, ml);
            let whole = b.is_some_and(|b| b.key.n == "lap");
            let _ = writeln!(
                s,
                "| P.D. model: N={}{} | {} | {} | {} | {} | {} | {} | {} | {} | `dets/{}.csv` |",
                n.label,
                if whole && n.label != "lap" {
                    " (= whole lap)"
                } else {
                    ""
                },
                fmt3(e.result.ap),
                fmt3(e.result.lamr),
                fmt3(e.result.max_f1),
                c.map_or("-".into(), |c| fmt3(c.result.ap)),
                c.map_or("-".into(), |c| fmt3(c.result.lamr)),
                c.map_or("-".into(), |c| fmt3(c.result.max_f1)),
                hnm(b),
                separated(b),
                e.name
            );
        }
        let _ = writeln!(
            s,
            "\nHNM, counted the paper's way: *converged* = the final model finds no false positive on its place's frames (a box after NMS scored above 0, overlapping no person), whether mining stopped or reached the round cap (this miner also takes windows inside the margin, which the paper's, taking only false positives, does not); *stalled* = mining stopped (no new hard negative) with false positives left, all taken before (a fixed point: the next round would retrain on the same set and find the same windows, so a loop that mines until no false positive is left and never takes a window twice would repeat it up to the cap; `--remine-false-positives` takes them again instead); *hit cap* = the round cap with false positives left. The banks table also gives the miner's own round-cap count. Separated = no training error at all (positives scored <= 0 count too)."
        );
        let _ = writeln!(
            s,
            "\n### Table II: place definitions (time vs GIST vs MI)\n"
        );
        let _ = writeln!(
            s,
            "| model | AP | LAMR | max F1 | capacity AP | HNM converged / stalled / hit cap | training set separated / not | place spread, mean / mean farthest / farthest (m) |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        // How far the bank's places reach from their map frames (`place_spread_m`).
        let spread = |b: Option<&LoadedBank>| match b.and_then(|b| b.spread) {
            Some(sp) => format!("{:.1} / {:.1} / {:.1}", sp.mean, sp.mean_farthest, sp.max),
            None => "-".into(),
        };
        if let Some(e) = evals.iter().find(|e| e.lap == tl && e.kind == "generic") {
            let _ = writeln!(
                s,
                "| Baseline: generic | {} | {} | {} | | | | |",
                fmt3(e.result.ap),
                fmt3(e.result.lamr),
                fmt3(e.result.max_f1)
            );
        }
        for place in places {
            for n in sizes {
                let Some(e) = find("place", tl, place, &n.label) else {
                    continue;
                };
                let c = find("capacity", ml, place, &n.label);
                let b = bank_for(place, n, ml);
                let shared = b.is_some_and(|b| b.key.place == "any");
                let _ = writeln!(
                    s,
                    "| P.D. {place}: N={}{} | {} | {} | {} | {} | {} | {} | {} |",
                    n.label,
                    if shared {
                        " (same for every place)"
                    } else {
                        ""
                    },
                    fmt3(e.result.ap),
                    fmt3(e.result.lamr),
                    fmt3(e.result.max_f1),
                    c.map_or("-".into(), |c| fmt3(c.result.ap)),
                    hnm(b),
                    separated(b),
                    spread(b)
                );
            }
        }
        let _ = writeln!(
            s,
            "\nPlace spread: how far a place reaches, by the pose distance of its training frames from the model's own map frame: the mean over the bank's models of each model's mean distance and of its farthest frame, and the farthest frame of all (the whole lap's one place measured from each built map frame); `-` without poses."
        );
        if let Some(d) = definitions.iter().find(|x| x.test_lap == tl) {
            d.markdown(&mut s);
        }
        // The paper's shape, measured.
        let _ = writeln!(s, "\n### The paper's shape on this lap ({main_place})\n");
        if let Some(shape) = shapes.iter().find(|x| x.test_lap == tl) {
            shape.markdown(&mut s);
        }
        // What limits the numbers, and the targets.
        let rows: Vec<&Evaluated> = evals
            .iter()
            .filter(|e| e.lap == tl && (e.kind == "generic" || e.kind == "baseline"))
            .chain(
                sizes
                    .iter()
                    .filter_map(|n| find("place", tl, main_place, &n.label)),
            )
            .collect();
        if targets.any() {
            targets_md(&mut s, targets, &rows);
        }
        diagnosis_md(&mut s, &rows);
        decoys_md(&mut s, &rows, decoys);
        let _ = writeln!(
            s,
            "\nFigures: `plots/lap{tl}-all-pr.png`, `plots/lap{tl}-all-roc.png` (every model; capacity dotted), and one pair per place definition (`plots/lap{tl}-<place>-pr.png`). Curves: `curves/<name>.pr.csv`, `curves/<name>.roc.csv`.\n"
        );
    }
    let _ = writeln!(s, "## Banks (HNM convergence per model)\n");
    let _ = writeln!(
        s,
        "| bank | models | converged (no false positive left) | stalled | at the cap with false positives | mining hit the round cap | separated / not (training set) | mean training errors (positives / negatives) | mean rounds | mean negatives | built in this run | seconds (this run) | build seconds, all runs (models) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for b in v["banks"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} / {}{} | {:.1} / {:.1} | {:.1} | {:.0} | {} | {:.1} | {:.1} ({}) |",
            b["bank"].as_str().unwrap_or(""),
            b["models"],
            b["converged_as_paper"],
            b["stalled"],
            b["hit_cap_with_false_positives"],
            b["hit_round_cap"],
            b["separable"],
            b["not_separable"],
            match b["train_errors_unrecorded"].as_u64() {
                Some(0) | None => String::new(),
                Some(u) => format!(" ({u} not recorded)"),
            },
            b["mean_train_errors"]["positives"].as_f64().unwrap_or(0.0),
            b["mean_train_errors"]["negatives"].as_f64().unwrap_or(0.0),
            b["mean_rounds"].as_f64().unwrap_or(0.0),
            b["mean_negatives"].as_f64().unwrap_or(0.0),
            b["built_now"],
            b["build_seconds"].as_f64().unwrap_or(0.0),
            b["build_seconds_all_runs"].as_f64().unwrap_or(0.0),
            b["models_built_all_runs"]
        );
    }
    let _ = writeln!(s, "\n## Wall time per stage\n");
    let _ = writeln!(s, "| stage | seconds |");
    let _ = writeln!(s, "|---|---|");
    for st in v["stages_seconds"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "| {} | {:.1} |",
            st["stage"].as_str().unwrap_or(""),
            st["seconds"].as_f64().unwrap_or(0.0)
        );
    }
    let _ = writeln!(
        s,
        "| total | {:.1} |",
        v["total_seconds"].as_f64().unwrap_or(0.0)
    );
    let _ = writeln!(
        s,
        "\n## Notes\n\n- The capacity columns of the generic row are the generic model on the same map frames the capacity runs score (`dets/generic-capacity-lap<L>.csv`).\n- N=1 is the same model for every place definition (a place of one frame is the frame), and a place of N >= the lap's length is the whole lap (one model, the paper's full-lap model), so each is built once per lap.\n- With a stride K > 1 each test frame uses the model of the nearest *built* map frame, and capacity is measured on the built map frames only (evaluated against `gt/<name>.csv`, which holds just those frames).\n- Re-evaluate any row with `placectl eval --gt <gt> --dets <dets> [--frames <a-b>]` using the `gt` and `frames` recorded for it in `report.json`."
    );
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoys_csv_is_read_or_refused_with_its_line() {
        let d = std::env::temp_dir().join(format!("placed-decoys-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        // No file: no decoys.
        assert!(read_decoys(&d).unwrap().is_empty());
        let write = |text: &str| std::fs::write(d.join("decoys.csv"), text).unwrap();
        write("frame,x,y,w,h,ignore,track,kind\n3,1.5,2,4.1,10,0,7,statue\n\n4,0,0,1,2,0,8,prop\n");
        let v = read_decoys(&d).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(
            (v[0].frame, v[0].bbox, v[0].label.as_str()),
            (3, [1.5, 2.0, 4.1, 10.0], "statue")
        );
        assert_eq!(v[1].label, "prop");
        // Without a kind column every decoy is "decoy".
        write("frame,x,y,w,h\n3,1,2,4,10\n");
        assert_eq!(read_decoys(&d).unwrap()[0].label, "decoy");
        for (text, want) in [
            ("", "empty"),
            ("frame,x,y,w\n", "no \"h\" column"),
            ("frame,x,y,w,h\n3,1,2,4\n", "decoys.csv:2: 4 fields"),
            (
                "frame,x,y,w,h\n3,1,2,four,10\n",
                "decoys.csv:2: \"four\" is not a number",
            ),
            (
                "frame,x,y,w,h\n3,1,2,4,10\nx,1,2,4,10\n",
                "decoys.csv:3: bad frame",
            ),
            (
                "frame,x,y,w,h\n3,1,2,inf,10\n",
                "decoys.csv:2: inf is not finite",
            ),
        ] {
            write(text);
            let e = format!("{:#}", read_decoys(&d).unwrap_err());
            assert!(e.contains(want), "{text:?}: {e}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn non_convergence_rising_with_n() {
        assert_eq!(rising_with_n(&[]), None);
        assert_eq!(rising_with_n(&[0.5]), None);
        assert_eq!(rising_with_n(&[1.0, 1.0]), Some("the same at every N"));
        assert_eq!(
            rising_with_n(&[0.0, 0.0, 0.7, 1.0]),
            Some("rising with N, as in the paper")
        );
        assert_eq!(
            rising_with_n(&[0.03, 0.0, 0.7, 1.0]),
            Some("highest for the largest place, but not rising at every step")
        );
        assert_eq!(rising_with_n(&[0.0, 0.8, 0.5]), Some("NOT rising with N"));
        assert_eq!(rising_with_n(&[0.5, 0.0]), Some("NOT rising with N"));
    }
    use placed_detector::detect::Detector;
    use placed_detector::params::ModelGeometry;

    /// Every non-default training option reaches `bank build` and the bank cache key, and
    /// different options give different keys (so a cached bank is never reused wrongly).
    #[test]
    fn training_options_reach_the_builder_and_the_cache_key() {
        let d = PlaceTraining::default();
        assert_eq!(training_key(&d).unwrap(), "");
        assert!(training_args(&d).is_empty());
        // Another route's people: keyed by its name and its ground truth.
        let tmp = tempfile::tempdir().unwrap();
        let world = tmp.path().join("world");
        std::fs::create_dir_all(&world).unwrap();
        std::fs::write(world.join("gt.csv"), "frame,x,y,w,h\n1,0,0,10,20\n").unwrap();
        let routed = PlaceTraining {
            positives_route: Some(world.clone()),
            ..PlaceTraining::default()
        };
        let k1 = training_key(&routed).unwrap();
        assert!(k1.starts_with("-prworld"), "{k1}");
        std::fs::write(world.join("gt.csv"), "frame,x,y,w,h\n1,0,0,10,21\n").unwrap();
        assert_ne!(
            training_key(&routed).unwrap(),
            k1,
            "other ground truth, other key"
        );
        assert_eq!(
            training_args(&routed),
            ["--positives-route", world.to_str().unwrap()]
        );
        let no_gt = PlaceTraining {
            positives_route: Some(tmp.path().join("nowhere")),
            ..PlaceTraining::default()
        };
        assert!(training_key(&no_gt).is_err());
        let variants = [
            PlaceTraining {
                max_negatives: 100_000,
                ..PlaceTraining::default()
            },
            PlaceTraining {
                per_image: 10,
                ..PlaceTraining::default()
            },
            PlaceTraining {
                frame_step: 4,
                ..PlaceTraining::default()
            },
            PlaceTraining {
                c: 0.01,
                ..PlaceTraining::default()
            },
            PlaceTraining {
                remine_false_positives: true,
                ..PlaceTraining::default()
            },
        ];
        let keys: Vec<String> = variants.iter().map(|t| training_key(t).unwrap()).collect();
        for (i, k) in keys.iter().enumerate() {
            assert!(!k.is_empty());
            assert!(keys[..i].iter().all(|o| o != k), "{keys:?}");
        }
        let args = training_args(&variants[0]);
        assert_eq!(args, ["--max-negatives", "100000"]);
        #[derive(Parser)]
        struct W {
            #[command(flatten)]
            b: BuildCli,
        }
        let base = [
            "build",
            "--data",
            "d",
            "--lap",
            "1",
            "--n",
            "10",
            "--place",
            "time",
            "--generic",
            "g",
            "--out",
            "o",
        ];
        let build_with = |args: Vec<String>| {
            W::try_parse_from(base.into_iter().map(String::from).chain(args)).unwrap()
        };
        assert_eq!(build_with(args).b.training.max_negatives, 100_000);
        // The paper's loop reaches the builder too.
        let args = training_args(variants.last().unwrap());
        assert_eq!(args, ["--remine-false-positives"]);
        assert!(build_with(args).b.training.remine_false_positives);
    }

    /// Scoring a shared pyramid gives exactly the engine's boxes.
    #[test]
    fn shared_pyramid_scores_like_the_engine() {
        let (w, h) = (200usize, 160usize);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) * 3;
                let bar = (80..100).contains(&x) && (30..140).contains(&y);
                data[i] = if bar {
                    230
                } else {
                    ((x * 7 + y * 3) % 50) as u8
                };
                data[i + 1] = if bar {
                    220
                } else {
                    ((x * 3 + y * 11) % 60) as u8
                };
                data[i + 2] = if bar { 210 } else { 40 };
            }
        }
        let img = RgbImage::from_raw(w, h, data).unwrap();
        let g = ModelGeometry::caltech();
        let d = g.cells_w() * g.cells_h() * 10;
        let mut pyr = Pyramid::new();
        let lambdas = [0.0, 0.11, 0.11];
        let p = detection_pyramid(&g, lambdas, 40.0);
        pyr.compute(&img.view(), &p).unwrap();
        let cfg = DetectorConfig {
            min_height: 40.0,
            max_candidates: 50,
            ..DetectorConfig::default()
        };
        for seed in 0..3u32 {
            let wts: Vec<f32> = (0..d)
                .map(|i| {
                    (((i as u32).wrapping_mul(2654435761).wrapping_add(seed * 977)) % 1000) as f32
                        / 1000.0
                        - 0.45
                })
                .collect();
            let m = pack(&g, 10, lambdas, &wts, -0.5).unwrap();
            let mut want = Vec::new();
            Detector::new()
                .detect(&img.view(), &m, &cfg, &mut want)
                .unwrap();
            let (mut s, mut k, mut got) = (Vec::new(), Vec::new(), Vec::new());
            score_pyramid(&pyr, &p, &m, &cfg, &mut s, &mut k, &mut got).unwrap();
            assert!(!want.is_empty());
            assert_eq!(got, want, "model {seed}");
        }
    }

    #[test]
    fn sizes_and_places_parse() {
        let s = parse_sizes("1,10,lap").unwrap();
        assert_eq!(s[2].n, None);
        assert_eq!(s[1].n, Some(10));
        assert!(parse_sizes("0").is_err());
        assert!(parse_sizes("x").is_err());
        assert!(parse_places("time,gist").is_ok());
        assert!(parse_places("space").is_err());
        // Increasing N, the whole lap last, each once.
        let s = parse_sizes("lap,100,1,10,100").unwrap();
        let labels: Vec<&str> = s.iter().map(|x| x.label.as_str()).collect();
        assert_eq!(labels, ["1", "10", "100", "lap"]);
    }

    #[test]
    fn table_two_compares_the_place_definitions_per_n() {
        let aps = |v: &[(&str, f64)]| -> BTreeMap<String, f64> {
            v.iter().map(|(p, a)| (p.to_string(), *a)).collect()
        };
        let d = PlaceDefinitions::from_aps(
            (1, 2),
            0.3,
            vec![
                // N=1 is one model for every definition: one AP, left out.
                ("1".into(), aps(&[("time", 0.5)])),
                (
                    "10".into(),
                    aps(&[("time", 0.6), ("gist", 0.62), ("mi", 0.5)]),
                ),
                (
                    "100".into(),
                    aps(&[("time", 0.6), ("gist", 0.4), ("mi", 0.25)]),
                ),
            ],
        );
        assert_eq!((d.map_lap, d.test_lap), (1, 2));
        let ns: Vec<&str> = d.rows.iter().map(|r| r.n.as_str()).collect();
        assert_eq!(ns, ["10", "100"]);
        let r = &d.rows[0];
        assert!((r.vs_time["gist"] - 0.02).abs() < 1e-12 && (r.vs_time["mi"] + 0.1).abs() < 1e-12);
        assert!(!r.vs_time.contains_key("time"));
        assert_eq!(
            (r.best.as_str(), r.all_above_generic, r.mi_lowest),
            ("gist", true, Some(true))
        );
        let r = &d.rows[1];
        assert_eq!(
            (r.best.as_str(), r.all_above_generic, r.mi_lowest),
            ("time", false, Some(true))
        );
        let mut md = String::new();
        d.markdown(&mut md);
        assert!(md.contains("- N=10: time 0.600, gist 0.620 (+0.020), mi 0.500 (-0.100); best gist; all above the generic model (0.300); MI the lowest, as in the paper"), "{md}");
        assert!(md.contains("- N=100: time 0.600, gist 0.400 (-0.200), mi 0.250 (-0.350); best time; NOT all above"), "{md}");
        // Without MI there is no verdict on it; without time, no differences.
        let d = PlaceDefinitions::from_aps(
            (2, 1),
            0.3,
            vec![("10".into(), aps(&[("gist", 0.6), ("mi", 0.7)]))],
        );
        assert_eq!(d.rows[0].mi_lowest, None);
        assert!(d.rows[0].vs_time.is_empty());
        assert_eq!(d.rows[0].best, "mi");
    }

    fn row(label: &str, whole: bool, ap: f64, mining: [usize; 4]) -> ShapeRow {
        ShapeRow {
            label: label.into(),
            n: label.parse().ok(),
            whole,
            ap: Some(ap),
            mining: Some(mining),
        }
    }

    #[test]
    fn the_shape_compares_every_mid_size_and_counts_mining_per_n() {
        // The paper's shape, given out of order: N=10 and N=100 both +0.20 over the generic
        // model, N=1 below both, the whole lap below both, non-convergence rising.
        let rows = vec![
            row("lap", true, 0.30, [0, 1, 0, 0]),
            row("100", false, 0.45, [5, 4, 1, 0]),
            row("1", false, 0.35, [10, 0, 0, 0]),
            row("10", false, 0.50, [9, 1, 0, 0]),
        ];
        let sh = Shape::from_rows("time", (1, 2), 0.2, rows);
        assert_eq!((sh.map_lap, sh.test_lap), (1, 2));
        let gains: Vec<(&str, bool)> = sh.gains.iter().map(|g| (g.n.as_str(), g.met)).collect();
        assert_eq!(gains, [("10", true), ("100", true)]);
        assert!((sh.gains[1].gain - 0.25).abs() < 1e-12);
        assert_eq!(sh.gain_met, Some(true));
        assert_eq!(
            sh.best_mid,
            Some(SizeAp {
                n: "10".into(),
                ap: 0.50
            })
        );
        assert_eq!(sh.n1_below, Some(true));
        assert_eq!(sh.whole_lap_falls, Some(true));
        assert!((sh.whole_lap_vs_best_mid.unwrap() + 0.20).abs() < 1e-12);
        assert_eq!(sh.whole_lap_below_generic, Some(false));
        let shares: Vec<(&str, f64)> = sh
            .not_converged
            .iter()
            .map(|m| (m.n.as_str(), m.share))
            .collect();
        assert_eq!(
            shares,
            [("1", 0.0), ("10", 0.1), ("100", 0.5), ("lap", 1.0)]
        );
        assert_eq!(sh.not_converged[2].models, 10);
        assert_eq!(sh.not_converged_rises, Some(true));
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("- N=1: AP 0.350 (below every N=10-100: 0.500 at N=10, 0.450 at N=100)"),
            "{md}"
        );
        assert!(md.contains("- whole lap: AP 0.300 (-0.200 against the best of N=10-100; below every N=10-100; NOT below the generic model"), "{md}");
        assert!(
            md.contains(
                "N=100 5/10 (4 stalled, 1 at the cap); N=lap 1/1 (1 stalled); rising with N"
            ),
            "{md}"
        );

        // "Every", not "the best": N=1 and the whole lap between N=10 and N=100 are not below
        // them; one N short of +0.20 misses the target.
        let rows = vec![
            row("1", false, 0.46, [10, 0, 0, 0]),
            row("10", false, 0.50, [10, 0, 0, 0]),
            row("100", false, 0.39, [10, 0, 0, 0]),
            row("lap", true, 0.47, [1, 0, 0, 0]),
        ];
        let sh = Shape::from_rows("time", (2, 1), 0.2, rows);
        assert_eq!(sh.gain_met, Some(false));
        assert_eq!(
            (sh.n1_below, sh.whole_lap_falls),
            (Some(false), Some(false))
        );
        assert_eq!(sh.not_converged_rises, Some(false));
        assert_eq!(sh.not_converged_trend, Some("the same at every N"));
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("N=100: AP 0.390 vs generic 0.200 (+0.190; target >= +0.20: NOT met)"),
            "{md}"
        );
        assert!(
            md.contains("- N=1: AP 0.460 (NOT below every N=10-100"),
            "{md}"
        );

        // An N of at least the lap's length is the whole lap: not a mid size. With no mid size
        // the verdicts that need one are absent, not false.
        let rows = vec![
            row("1", false, 0.40, [6, 0, 0, 0]),
            row("100", true, 0.30, [1, 0, 0, 0]),
            row("lap", true, 0.30, [1, 0, 0, 0]),
        ];
        let sh = Shape::from_rows("gist", (1, 2), 0.2, rows);
        assert!(sh.gains.is_empty());
        assert_eq!(sh.mid_as_whole_lap, ["100"]);
        assert_eq!(sh.gain_met, None);
        assert_eq!((sh.n1_below, sh.whole_lap_falls), (None, None));
        assert_eq!(sh.whole_lap_ap, Some(0.30));
        assert_eq!(sh.whole_lap_below_generic, Some(false));
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("no place model of N=10-100 was run (N=100 is the whole lap here)"),
            "{md}"
        );
        assert!(
            md.contains("- whole lap: AP 0.300 (NOT below the generic model"),
            "{md}"
        );
        assert!(!md.contains("- N=1:"), "{md}");
    }
}
