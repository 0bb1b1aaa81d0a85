//! Hard negative mining: grow a linear model's negative set from the windows it gets wrong.
//!
//! As the paper (and Dalal & Triggs before it) trains: start from the positives and a few random
//! windows of every negative image, train, then repeatedly run the model over the negative
//! images, add the highest-scoring false positives it finds, and retrain (warm-started from the
//! previous round's dual variables), until a round finds no new hard negative (converged) or
//! the round cap is reached. Which of the two happened is recorded: the paper explains the
//! collapse of models fitted to very large places by mining that never converges. So is the
//! cause the paper gives for it, directly: the final model's errors on its own training set
//! ([`HnmResult::train_errors`]; none means the linear model separates what it was trained
//! on). A miner that skips windows it has already taken, as this one does, stops even when it
//! cannot separate them; the errors say whether it could, and the false positives the final
//! model still finds ([`HnmResult::false_positives_left`]) whether it stopped at such a fixed
//! point rather than the paper's convergence (no false positive left). With
//! [`HnmParams::remine_false_positives`] it takes a window again (another copy) whenever the
//! model still scores it above 0, the loop the paper describes, which keeps mining a place it
//! cannot separate until its false positives are outweighed or the round cap is reached.
//!
//! Negatives are taken from the detector's own pyramid (`extract_window` at the detection's
//! level and cell), so a window is trained on exactly the features it is scored with. A window
//! is a false positive when it overlaps no box to avoid (ground truth or ignore) by more than
//! `avoid_iou`; ignore boxes are never negatives.
//!
//! Each negative image's detection pyramid is computed once and scored every round
//! ([`MiningFrame`]; [`Negatives::Frames`] lets a bank builder share frames between places), or,
//! when the images' pyramids would not fit in [`CACHE_BYTES`], recomputed each round; the result
//! is the same either way. The detector's NMS is evaluated lazily, only as far as mining needs
//! boxes.
//!
//! Memory is bounded: between rounds the pool of negatives holds at most `max_negatives`. A
//! round takes at most half that many new ones (the highest-scoring; the rest stay unseen and
//! can be mined again), retrains on the old and the new together (at most 1.5 x
//! `max_negatives`), and then drops the negatives the *retrained* model scores lowest (the
//! easiest, farthest beyond the margin, which carry no weight in the solution), as DPM's
//! feature cache does. A round therefore never throws away the hard negatives of the rounds
//! before it to make room for its own; HNM still cannot converge when the hard negatives
//! themselves outnumber the pool.

use crate::primal::{PrimalParams, train_primal, train_primal_biased};
use crate::rng::SplitMix64 as Rng;
use crate::svm::{Loss, Problem, SvmError, SvmParams, WarmStart, train};
use placed_detector::CpuLevel;
use placed_detector::detect::{DetectError, DetectorConfig, detection_pyramid};
use placed_detector::features::{FeatureMap, extract_window};
use placed_detector::image::RgbImage;
use placed_detector::nms::Detection;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_detector::pyramid::Pyramid;
use placed_detector::score::PackedModel;
use rayon::prelude::*;
use std::collections::HashSet;
use std::time::Instant;

/// The version of the mining procedure: it changes whenever the same inputs would train a
/// different model (2: a round keeps the pool's hard negatives, see the module doc), so that
/// caches of trained models (`placectl experiment`'s banks) can be keyed by it.
pub const MINING_VERSION: u32 = 2;

/// A negative image: every window of it is a negative except those overlapping `avoid`.
#[derive(Clone, Debug)]
pub struct NegImage {
    /// The pixels.
    pub image: RgbImage,
    /// Boxes `[x, y, w, h]` no negative may overlap (ground truth and ignore regions).
    pub avoid: Vec<[f32; 4]>,
}

/// Parameters of hard negative mining.
#[derive(Clone, Debug)]
pub struct HnmParams {
    /// SVM cost (the paper: 100), class-balanced.
    pub c: f64,
    /// SVM loss (LIBLINEAR's default `-s 1`, squared hinge).
    pub loss: Loss,
    /// SVM stopping tolerance: for the squared hinge, the primal Newton solver's relative
    /// gradient tolerance; for the hinge, the dual solver's projected-gradient tolerance.
    pub eps: f64,
    /// Most solver passes per retraining.
    pub max_passes: usize,
    /// Most mining rounds after the seed round (the paper: 20).
    pub max_rounds: usize,
    /// Random seed windows per negative image (the paper: 10).
    pub seed_windows: usize,
    /// Most hard negatives added per image per round.
    pub per_image: usize,
    /// A negative scoring above this is hard (the SVM's margin: -1).
    pub margin: f32,
    /// Most negatives kept in the pool.
    pub max_negatives: usize,
    /// A window overlapping an avoid box by more IoU than this is not a negative.
    pub avoid_iou: f32,
    /// Smallest object height (pixels) the mining pyramid looks for.
    pub min_height: f64,
    /// Seed for the random windows and the solver.
    pub seed: u64,
    /// Instruction set for the scorer.
    pub cpu: CpuLevel,
    /// Take a window already in the pool again when the current model still scores it a
    /// false positive (above 0): each such round adds another copy, so its weight grows, as
    /// in a miner that does not remember what it has taken (the paper's loop: it reports that
    /// places it could not separate ran to the round cap). Mining then goes on until the
    /// copies outweigh the false positives or the cap is reached. Off (the default), a window
    /// is taken once and mining stops when nothing new is found, even with errors left.
    pub remine_false_positives: bool,
}

impl HnmParams {
    /// Most new negatives one mining round takes (the hardest): half the pool, at least one.
    pub fn round_intake(&self) -> usize {
        (self.max_negatives / 2).max(1)
    }
}

impl Default for HnmParams {
    fn default() -> Self {
        HnmParams {
            c: 100.0,
            loss: Loss::SquaredHinge,
            eps: 1e-3,
            max_passes: 1000,
            max_rounds: 20,
            seed_windows: 10,
            per_image: 25,
            margin: -1.0,
            max_negatives: 30_000,
            avoid_iou: 0.1,
            min_height: 100.0,
            seed: 0,
            cpu: CpuLevel::detect(),
            remine_false_positives: false,
        }
    }
}

/// What one round did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RoundLog {
    /// 0 is the seed round (random windows); 1.. are mining rounds.
    pub round: usize,
    /// Negatives added this round.
    pub added: usize,
    /// Negatives dropped this round to respect the cap.
    pub dropped: usize,
    /// Negatives in the pool after the round.
    pub negatives: usize,
    /// Fraction of training samples misclassified by the retrained model.
    pub train_error: f64,
    /// The SVM's primal objective.
    pub objective: f64,
    /// Solver passes.
    pub passes: usize,
    /// Whether the solver met its stopping rule (false: it stopped at `max_passes`).
    pub svm_converged: bool,
    /// Wall time of the round, seconds.
    pub seconds: f64,
}

/// The result of mining.
#[derive(Clone, Debug)]
pub struct HnmResult {
    /// Weights, canonical order `[channel][cell row][cell column]`.
    pub w: Vec<f32>,
    /// Bias.
    pub bias: f32,
    /// One entry per round, the seed round first.
    pub rounds: Vec<RoundLog>,
    /// Whether a round found no new hard negative (true) or the round cap was hit (false).
    pub converged: bool,
    /// Positives trained on.
    pub positives: usize,
    /// The final model's errors on its own training set, `[positives, negatives]`: positives
    /// it scores at or below 0 and negatives (of the final pool) it scores above 0. Both 0
    /// means the linear model separates what it was trained on; an error left means it cannot,
    /// the paper's loss of class separability. (Mining stops when a round finds no *new* hard
    /// negative, so a model that cannot separate its place stops at a fixed point with errors;
    /// a miner that re-adds the windows it has already seen keeps mining them, which is how
    /// the paper's places ran to the round cap.)
    pub train_errors: [usize; 2],
    /// The false positives the final model still finds on the negative images, whether taken
    /// already or not (the detector's boxes, after NMS, scored above 0 and overlapping no box
    /// to avoid): counted by the last round when mining converged, by one more pass when the
    /// cap was hit. 0 is the paper's convergence (no false positive left to mine); more after
    /// converging is a fixed point with false positives left.
    pub false_positives_left: usize,
}

impl HnmResult {
    /// What a model file's metadata records of the mining (`rounds`, `converged`,
    /// `train_errors` as `positives,negatives`, `negatives`, `false_positives`),
    /// the keys `placed_model_bank::bank::TrainingSummary::from_meta` reads.
    pub fn meta(&self) -> Vec<(&'static str, String)> {
        vec![
            ("rounds", (self.rounds.len().saturating_sub(1)).to_string()),
            ("converged", self.converged.to_string()),
            (
                "train_errors",
                format!("{},{}", self.train_errors[0], self.train_errors[1]),
            ),
            (
                "negatives",
                self.rounds.last().map_or(0, |r| r.negatives).to_string(),
            ),
            ("false_positives", self.false_positives_left.to_string()),
        ]
    }
}

/// Errors from mining.
#[derive(Debug, thiserror::Error)]
pub enum HnmError {
    /// The solver failed.
    #[error("SVM: {0}")]
    Svm(#[from] SvmError),
    /// The detector failed on a negative image.
    #[error("negative image {index}: {source}")]
    Detect {
        /// Which image.
        index: usize,
        /// Why.
        source: DetectError,
    },
    /// The input cannot be trained on.
    #[error("{0}")]
    Input(String),
}

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let ih = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    if iw <= 0.0 || ih <= 0.0 {
        return 0.0;
    }
    let i = iw * ih;
    i / (a[2] * a[3] + b[2] * b[3] - i)
}

type Key = (u32, u32, u32, u32); // image, level, row, col
/// Seed windows of one image.
type Seeds = Result<Vec<(Key, Vec<f32>)>, HnmError>;
/// Hard negatives of one image (key, score, features), and how many false positives it has.
type Found = Result<(Vec<(Key, f32, Vec<f32>)>, usize), HnmError>;

/// The pool of training samples: positives first, then negatives, row-major `n x d`.
struct Pool {
    d: usize,
    x: Vec<f32>,
    y: Vec<i8>,
    alpha: Vec<f32>,
    keys: Vec<Option<Key>>,
    seen: HashSet<Key>,
}

impl Pool {
    fn push(&mut self, f: &[f32], label: i8, key: Option<Key>) {
        self.x.extend_from_slice(f);
        self.y.push(label);
        self.alpha.push(0.0);
        if let Some(k) = key {
            self.seen.insert(k);
        }
        self.keys.push(key);
    }
    fn n(&self) -> usize {
        self.y.len()
    }
    fn negatives(&self) -> usize {
        self.y.iter().filter(|&&v| v < 0).count()
    }
    /// Sample `i`'s decision value under `w`/`bias`.
    fn score(&self, i: usize, w: &[f32], bias: f32) -> f32 {
        let x = &self.x[i * self.d..(i + 1) * self.d];
        x.iter().zip(w).map(|(a, b)| a * b).sum::<f32>() + bias
    }
    /// Keeps the samples whose `keep` flag is set, compacting in place.
    fn retain(&mut self, keep: &[bool]) {
        let d = self.d;
        let mut j = 0;
        for (i, &k) in keep.iter().enumerate().take(self.n()) {
            if k {
                if i != j {
                    self.x.copy_within(i * d..(i + 1) * d, j * d);
                    self.y[j] = self.y[i];
                    self.alpha[j] = self.alpha[i];
                    self.keys[j] = self.keys[i];
                }
                j += 1;
            }
        }
        self.x.truncate(j * d);
        self.y.truncate(j);
        self.alpha.truncate(j);
        self.keys.truncate(j);
    }
}

/// Keeps the `limit` highest-scoring of a round's new negatives (ties by key, so the choice is
/// deterministic whatever order the frames were mined in).
fn cap_intake(new: &mut Vec<(Key, f32, Vec<f32>)>, limit: usize) {
    if new.len() > limit {
        new.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        new.truncate(limit);
    }
}

/// Drops the negatives `w`/`bias` score lowest until at most `max` remain; returns how many
/// were dropped. Positives are never dropped.
fn shrink_pool(pool: &mut Pool, w: &[f32], bias: f32, max: usize) -> usize {
    let over = pool.negatives().saturating_sub(max);
    if over == 0 {
        return 0;
    }
    let mut scored: Vec<(f32, usize)> = (0..pool.n())
        .filter(|&i| pool.y[i] < 0)
        .map(|i| (pool.score(i, w, bias), i))
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut keep = vec![true; pool.n()];
    for &(_, i) in scored.iter().take(over) {
        keep[i] = false;
    }
    pool.retain(&keep);
    over
}

fn model_of(g: &ModelGeometry, w: &[f32], bias: f32) -> Result<PackedModel, HnmError> {
    PackedModel::pack(
        g.cells_w(),
        g.cells_h(),
        w.len() / (g.cells_w() * g.cells_h()),
        w,
        bias,
    )
    .map_err(|e| HnmError::Input(e.to_string()))
}

/// A negative image prepared for mining: its detection pyramid, computed once. Every round of
/// mining scores the same pyramid (the model changes, the features do not), and a place model
/// builder shares one frame between all the places that contain it, so each frame's pyramid is
/// computed once per build instead of once per round per place.
#[derive(Debug)]
pub struct MiningFrame {
    levels: Vec<MiningLevel>,
    avoid: Vec<[f32; 4]>,
    lambdas: [f32; 3],
    min_height: f64,
    geometry: ModelGeometry,
}

impl MiningFrame {
    /// Computes `img`'s detection pyramid for models of geometry `g` with pyramid `lambdas`,
    /// down to people `min_height` pixels tall (what [`HnmParams::min_height`] must then be).
    pub fn new(
        img: &NegImage,
        g: &ModelGeometry,
        lambdas: [f32; 3],
        min_height: f64,
    ) -> Result<MiningFrame, DetectError> {
        MiningFrame::compute(img, g, lambdas, min_height, &mut Pyramid::new())
    }

    /// As [`MiningFrame::new`], computing in `scratch` (a worker's pyramid, reused): only the
    /// levels' scoring maps are kept, not the pyramid's working buffers.
    pub fn compute(
        img: &NegImage,
        g: &ModelGeometry,
        lambdas: [f32; 3],
        min_height: f64,
        scratch: &mut Pyramid,
    ) -> Result<MiningFrame, DetectError> {
        let pp = detection_pyramid(g, lambdas, min_height);
        scratch.compute(&img.image.view(), &pp)?;
        Ok(MiningFrame {
            levels: scratch
                .levels()
                .iter()
                .map(|l| MiningLevel {
                    scale: l.scale,
                    scale_hw: l.scale_hw,
                    data: l.data.clone(),
                })
                .collect(),
            avoid: img.avoid.clone(),
            lambdas,
            min_height,
            geometry: g.clone(),
        })
    }

    /// Heap bytes held (the levels' feature maps).
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.data.capacity_bytes()).sum()
    }
}

/// One scale of a mining frame: what scoring and box mapping need.
#[derive(Debug)]
struct MiningLevel {
    scale: f64,
    scale_hw: [f64; 2],
    data: FeatureMap,
}

/// A level of either source (a cached [`MiningFrame`] or a freshly computed pyramid).
#[derive(Clone, Copy)]
struct LevelRef<'a> {
    scale: f64,
    scale_hw: [f64; 2],
    data: &'a FeatureMap,
}

/// Random windows of one negative frame, avoiding its boxes.
#[allow(clippy::too_many_arguments)]
fn seed_windows(
    levels_of: &[LevelRef<'_>],
    avoid: &[[f32; 4]],
    index: usize,
    g: &ModelGeometry,
    pp: &PyramidParams,
    p: &HnmParams,
    rng: &mut Rng,
    out: &mut Vec<(Key, Vec<f32>)>,
) {
    let (cw, ch) = (g.cells_w(), g.cells_h());
    let levels: Vec<(usize, usize, usize)> = levels_of
        .iter()
        .enumerate()
        .filter(|(_, l)| l.data.width() >= cw && l.data.height() >= ch)
        .map(|(i, l)| (i, l.data.width() - cw + 1, l.data.height() - ch + 1))
        .collect();
    if levels.is_empty() {
        return;
    }
    let shift_x = (g.window_w - g.object_w) / 2.0 - pp.pad[1] as f64;
    let shift_y = (g.window_h - g.object_h) / 2.0 - pp.pad[0] as f64;
    let mut got = 0;
    for _ in 0..p.seed_windows * 20 {
        if got == p.seed_windows {
            break;
        }
        let (li, ow, oh) = levels[rng.below(levels.len() as u64) as usize];
        let (r, c) = (rng.below(oh as u64) as usize, rng.below(ow as u64) as usize);
        let lvl = &levels_of[li];
        let bx = [
            (((c * g.shrink) as f64 + shift_x) / lvl.scale_hw[1]) as f32,
            (((r * g.shrink) as f64 + shift_y) / lvl.scale_hw[0]) as f32,
            (g.object_w / lvl.scale) as f32,
            (g.object_h / lvl.scale) as f32,
        ];
        if avoid.iter().any(|a| iou(a, &bx) > p.avoid_iou) {
            continue;
        }
        let key = (index as u32, li as u32, r as u32, c as u32);
        if out.iter().any(|(k, _)| *k == key) {
            continue;
        }
        let mut f = vec![0f32; cw * ch * lvl.data.channels()];
        if extract_window(&lvl.data.view(), r, c, cw, ch, &mut f) {
            out.push((key, f));
            got += 1;
        }
    }
}

/// `placed_detector::nms`'s order: score descending, then height, y, x, width ascending.
fn nms_order(a: &Detection, b: &Detection) -> std::cmp::Ordering {
    b.score
        .total_cmp(&a.score)
        .then(a.h.total_cmp(&b.h))
        .then(a.y.total_cmp(&b.y))
        .then(a.x.total_cmp(&b.x))
        .then(a.w.total_cmp(&b.w))
}

/// Whether a surviving box `a` suppresses `b` in `nms_maxg` (intersection over the smaller
/// area above `overlap`). Greedy NMS in score order keeps a box iff no kept box before it
/// suppresses it, so evaluating it lazily, box by box, gives `nms_maxg`'s survivors in order;
/// mining stops as soon as it has its hard negatives (a test checks the equivalence).
fn suppresses(a: &Detection, b: &Detection, overlap: f32) -> bool {
    let inter = a.intersection(b);
    inter > 0.0 && inter / a.area().min(b.area()) > overlap
}

/// Scratch of one mining worker (reused across frames and rounds).
#[derive(Default)]
struct MineScratch {
    scores: Vec<f32>,
    /// Candidates of the frame, in NMS order.
    dets: Vec<Detection>,
    /// The boxes that survived NMS so far.
    kept: Vec<Detection>,
    /// The frame's pyramid when frames are not cached.
    pyramid: Pyramid,
}

/// Where mining gets each negative frame's pyramid: computed once and kept, or recomputed
/// every time it is needed (memory bounded by the workers, for large sets of images). Both give
/// the same pyramids, so the same model.
#[derive(Clone, Copy)]
enum Frames<'a> {
    Cached(&'a [&'a MiningFrame]),
    Streamed(&'a [NegImage]),
}

impl Frames<'_> {
    fn len(&self) -> usize {
        match self {
            Frames::Cached(f) => f.len(),
            Frames::Streamed(f) => f.len(),
        }
    }
    fn avoid(&self, i: usize) -> &[[f32; 4]] {
        match self {
            Frames::Cached(f) => &f[i].avoid,
            Frames::Streamed(f) => &f[i].avoid,
        }
    }
    /// Frame `i`'s pyramid levels: the cached ones, or computed into `scratch`.
    fn levels<'s>(
        &'s self,
        i: usize,
        pp: &PyramidParams,
        scratch: &'s mut Pyramid,
    ) -> Result<Vec<LevelRef<'s>>, HnmError> {
        match self {
            Frames::Cached(f) => Ok(f[i]
                .levels
                .iter()
                .map(|l| LevelRef {
                    scale: l.scale,
                    scale_hw: l.scale_hw,
                    data: &l.data,
                })
                .collect()),
            Frames::Streamed(f) => {
                scratch
                    .compute(&f[i].image.view(), pp)
                    .map_err(|e| HnmError::Detect {
                        index: i,
                        source: e.into(),
                    })?;
                Ok(scratch
                    .levels()
                    .iter()
                    .map(|l| LevelRef {
                        scale: l.scale,
                        scale_hw: l.scale_hw,
                        data: &l.data,
                    })
                    .collect())
            }
        }
    }
}

/// Most bytes of pyramids [`train_hnm`] keeps between rounds (beyond that it recomputes them).
pub const CACHE_BYTES: usize = 1 << 30;

/// One mining pass of `model` over every frame. Per frame: the hard negatives to take (scored
/// above the margin, the highest first, at most `per_image`; windows in `seen` only again when
/// re-mining false positives), and its false positives (boxes after the detector's NMS scored
/// above 0 and overlapping no box to avoid, taken already or not), counted in full when no
/// negative is taken. With `seen` = `None` it only counts the false positives.
#[allow(clippy::too_many_arguments)]
fn mine_pass(
    frames: Frames<'_>,
    pp: &PyramidParams,
    model: &PackedModel,
    g: &ModelGeometry,
    cfg: &DetectorConfig,
    p: &HnmParams,
    seen: Option<&HashSet<Key>>,
    d: usize,
) -> Vec<Found> {
    (0..frames.len())
        .into_par_iter()
        .map_init(MineScratch::default, |s, i| {
            let levels = frames.levels(i, pp, &mut s.pyramid)?;
            detect_on(&levels, model, g, pp, cfg, &mut s.scores, &mut s.dets).map_err(|e| {
                HnmError::Detect {
                    index: i,
                    source: e,
                }
            })?;
            let avoid = frames.avoid(i);
            let mut hard = Vec::new();
            let mut false_pos = 0usize;
            s.kept.clear();
            for dt in &s.dets {
                if hard.len() == p.per_image || (seen.is_none() && dt.score <= 0.0) {
                    break;
                }
                // The detector's greedy NMS, evaluated only this far: in score order a box
                // survives iff no surviving box before it overlaps it too much.
                if s.kept.iter().any(|k| suppresses(k, dt, cfg.nms_overlap)) {
                    continue;
                }
                s.kept.push(*dt);
                let bx = [dt.x, dt.y, dt.w, dt.h];
                if avoid.iter().any(|a| iou(a, &bx) > p.avoid_iou) {
                    continue;
                }
                if dt.score > 0.0 {
                    false_pos += 1;
                }
                let Some(seen) = seen else {
                    continue;
                };
                let key = (i as u32, dt.level, dt.row, dt.col);
                if seen.contains(&key) && !(p.remine_false_positives && dt.score > 0.0) {
                    continue;
                }
                let lvl = &levels[dt.level as usize];
                let mut f = vec![0f32; d];
                if extract_window(
                    &lvl.data.view(),
                    dt.row as usize,
                    dt.col as usize,
                    g.cells_w(),
                    g.cells_h(),
                    &mut f,
                ) {
                    hard.push((key, dt.score, f));
                }
            }
            Ok((hard, false_pos))
        })
        .collect()
}

/// Runs `model` over a frame's precomputed pyramid exactly as
/// [`placed_detector::detect::Detector::detect`] does (dense scores at every level, threshold,
/// candidate cap, boxes as `acfDetect.m` maps them) into `out`, sorted in NMS order but not yet
/// suppressed: mining applies the detector's greedy NMS lazily (see [`suppresses`]), only as
/// far as it needs boxes.
#[allow(clippy::too_many_arguments)]
fn detect_on(
    levels: &[LevelRef<'_>],
    model: &PackedModel,
    g: &ModelGeometry,
    pp: &PyramidParams,
    cfg: &DetectorConfig,
    scores: &mut Vec<f32>,
    out: &mut Vec<Detection>,
) -> Result<(), DetectError> {
    out.clear();
    placed_detector::detect::dense_candidates(
        levels.iter().map(|l| placed_detector::detect::LevelInput {
            view: l.data.view(),
            scale: l.scale,
            scale_hw: l.scale_hw,
        }),
        model,
        g,
        pp.pad,
        cfg,
        scores,
        out,
    )?;
    out.sort_unstable_by(nms_order);
    Ok(())
}

fn trace_on() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("PLACED_HNM_TRACE").is_some())
}

/// The negatives of [`train_hnm`]: images whose pyramids mining computes, or frames whose
/// pyramids are already computed (shared between several models).
#[derive(Clone, Copy, Debug)]
pub enum Negatives<'a> {
    /// Negative images. Each image's pyramid is computed once (in parallel) and mined every
    /// round when all of them fit in [`CACHE_BYTES`], else recomputed each round.
    Images(&'a [NegImage]),
    /// Prepared pyramids ([`MiningFrame`], with the model's geometry, lambdas and
    /// [`HnmParams::min_height`]; checked).
    Frames(&'a [&'a MiningFrame]),
}

impl Negatives<'_> {
    fn len(&self) -> usize {
        match self {
            Negatives::Images(v) => v.len(),
            Negatives::Frames(v) => v.len(),
        }
    }
}

/// What [`train_hnm`] trains on: positives, negatives, the model's geometry and pyramid, and
/// optionally extra seed negatives and a warm start.
#[derive(Clone, Copy, Debug)]
pub struct HnmInputs<'a> {
    /// The positives' features, `n_pos x d` in canonical window order, where `d` is the
    /// geometry's cells times 10 channels.
    pub positives: &'a [f32],
    /// Extra seed negatives (`n x d` features, e.g. random windows of people-free images, the
    /// paper's initial negative set, see [`random_negatives`]): they join the pool in the seed
    /// round beside the random windows of the negatives; mining then runs on the negatives
    /// only. Empty for none.
    pub seed_negatives: &'a [f32],
    /// The negative images (or their pyramids) that are mined.
    pub negatives: Negatives<'a>,
    /// The model's window geometry.
    pub geometry: &'a ModelGeometry,
    /// The pyramid's lambdas.
    pub lambdas: [f32; 3],
    /// Start the solver from another model's weights and bias (e.g. the generic model, or a
    /// neighbouring place's).
    pub warm: Option<(&'a [f32], f32)>,
    /// Adapt this source model's weights and bias instead of training from scratch: every
    /// round solves `0.5 |w - w_s|^2 + C sum loss` (biased regularisation,
    /// [`crate::primal::train_primal_biased`]; squared hinge only).
    pub prior: Option<(&'a [f32], f32)>,
}

impl<'a> HnmInputs<'a> {
    /// Positives and negatives for a model of geometry `geometry` and pyramid `lambdas`, with
    /// no seed negatives and a cold start.
    pub fn new(
        positives: &'a [f32],
        negatives: Negatives<'a>,
        geometry: &'a ModelGeometry,
        lambdas: [f32; 3],
    ) -> HnmInputs<'a> {
        HnmInputs {
            positives,
            seed_negatives: &[],
            negatives,
            geometry,
            lambdas,
            warm: None,
            prior: None,
        }
    }

    /// With extra seed negatives ([`HnmInputs::seed_negatives`]).
    pub fn seed_negatives(self, seed_negatives: &'a [f32]) -> HnmInputs<'a> {
        HnmInputs {
            seed_negatives,
            ..self
        }
    }

    /// Warm-started from `warm` (weights, bias) when given ([`HnmInputs::warm`]).
    pub fn warm(self, warm: Option<(&'a [f32], f32)>) -> HnmInputs<'a> {
        HnmInputs { warm, ..self }
    }

    /// Adapting `prior` (weights, bias) when given ([`HnmInputs::prior`]).
    pub fn prior(self, prior: Option<(&'a [f32], f32)>) -> HnmInputs<'a> {
        HnmInputs { prior, ..self }
    }

    /// Features per window: the geometry's cells times 10 channels.
    pub fn dims(&self) -> usize {
        self.geometry.cells_w() * self.geometry.cells_h() * 10
    }
}

/// Trains a linear model by hard negative mining on `inputs` with `p`. `log` is called after
/// every round.
///
/// Negative images ([`Negatives::Images`]) and their prepared pyramids
/// ([`Negatives::Frames`]) give the same result: sharing pyramids between several models does
/// not change any of them.
pub fn train_hnm(
    inputs: &HnmInputs<'_>,
    p: &HnmParams,
    log: &(dyn Fn(&RoundLog) + Sync),
) -> Result<HnmResult, HnmError> {
    let d = inputs.dims();
    check_input(inputs.positives, d, inputs.negatives.len(), inputs.geometry)?;
    check_seed(inputs.seed_negatives, d)?;
    let (g, lambdas) = (inputs.geometry, inputs.lambdas);
    match inputs.negatives {
        Negatives::Frames(frames) => {
            if let Some(f) = frames
                .iter()
                .find(|f| f.lambdas != lambdas || f.min_height != p.min_height || &f.geometry != g)
            {
                return Err(HnmError::Input(format!(
                    "a mining frame was prepared for another model or pyramid (lambdas {:?}, min height {})",
                    f.lambdas, f.min_height
                )));
            }
            mine(inputs, Frames::Cached(frames), p, log)
        }
        Negatives::Images(negs) => {
            // Keep every pyramid between rounds if they fit in CACHE_BYTES (estimated from
            // the first).
            let first = MiningFrame::new(&negs[0], g, lambdas, p.min_height)
                .map_err(|source| HnmError::Detect { index: 0, source })?;
            if first.bytes().saturating_mul(negs.len()) > CACHE_BYTES {
                drop(first);
                return mine(inputs, Frames::Streamed(negs), p, log);
            }
            let mut frames = vec![first];
            frames.extend(
                negs[1..]
                    .par_iter()
                    .enumerate()
                    .map(|(k, img)| {
                        MiningFrame::new(img, g, lambdas, p.min_height).map_err(|source| {
                            HnmError::Detect {
                                index: k + 1,
                                source,
                            }
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            );
            let refs: Vec<&MiningFrame> = frames.iter().collect();
            mine(inputs, Frames::Cached(&refs), p, log)
        }
    }
}

/// Random windows of people-free images (`p.seed_windows` per image, avoiding each image's
/// `avoid` boxes), from the detector's own pyramid, as the seed round draws them: the paper's
/// initial negative set of a place model (10 random patches of every negative image), to pass
/// to [`train_hnm`] as [`HnmInputs::seed_negatives`]. Deterministic in `p.seed`.
pub fn random_negatives(
    negs: &[NegImage],
    g: &ModelGeometry,
    lambdas: [f32; 3],
    p: &HnmParams,
) -> Result<Vec<f32>, HnmError> {
    let pp = detection_pyramid(g, lambdas, p.min_height);
    let rows: Vec<Result<Vec<f32>, HnmError>> = negs
        .par_iter()
        .enumerate()
        .map_init(Pyramid::new, |scratch, (i, img)| {
            let mut rng = Rng::new(!p.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let f = Frames::Streamed(std::slice::from_ref(img));
            let levels = f.levels(0, &pp, scratch).map_err(|e| match e {
                HnmError::Detect { source, .. } => HnmError::Detect { index: i, source },
                e => e,
            })?;
            let mut out = Vec::new();
            seed_windows(&levels, &img.avoid, i, g, &pp, p, &mut rng, &mut out);
            Ok(out.into_iter().flat_map(|(_, f)| f).collect())
        })
        .collect();
    let mut all = Vec::new();
    for r in rows {
        all.extend(r?);
    }
    Ok(all)
}

fn check_seed(seed_negs: &[f32], d: usize) -> Result<(), HnmError> {
    if !seed_negs.len().is_multiple_of(d) {
        return Err(HnmError::Input(format!(
            "seed negatives must be n x {d} features"
        )));
    }
    Ok(())
}

fn check_input(pos: &[f32], d: usize, n_negs: usize, g: &ModelGeometry) -> Result<(), HnmError> {
    if d != g.cells_w() * g.cells_h() * 10 || !pos.len().is_multiple_of(d) || pos.is_empty() {
        return Err(HnmError::Input(format!(
            "positives must be n x {} features",
            g.cells_w() * g.cells_h() * 10
        )));
    }
    if n_negs == 0 {
        return Err(HnmError::Input("no negative images".into()));
    }
    Ok(())
}

fn mine(
    inputs: &HnmInputs<'_>,
    frames: Frames<'_>,
    p: &HnmParams,
    log: &(dyn Fn(&RoundLog) + Sync),
) -> Result<HnmResult, HnmError> {
    let (pos, seed_negs, g, lambdas, warm) = (
        inputs.positives,
        inputs.seed_negatives,
        inputs.geometry,
        inputs.lambdas,
        inputs.warm,
    );
    let d = inputs.dims();
    let pp = detection_pyramid(g, lambdas, p.min_height);
    let n_pos = pos.len() / d;
    let mut pool = Pool {
        d,
        x: Vec::with_capacity(pos.len() + d * p.seed_windows * frames.len()),
        y: Vec::new(),
        alpha: Vec::new(),
        keys: Vec::new(),
        seen: HashSet::new(),
    };
    for f in pos.chunks_exact(d) {
        pool.push(f, 1, None);
    }
    for f in seed_negs.chunks_exact(d) {
        pool.push(f, -1, None);
    }
    // Seed round: random windows.
    let t0 = Instant::now();
    let seeds: Vec<Seeds> = (0..frames.len())
        .into_par_iter()
        .map_init(Pyramid::new, |scratch, i| {
            let mut rng = Rng::new(p.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let mut out = Vec::new();
            let levels = frames.levels(i, &pp, scratch)?;
            seed_windows(&levels, frames.avoid(i), i, g, &pp, p, &mut rng, &mut out);
            Ok(out)
        })
        .collect();
    for s in seeds {
        for (k, f) in s? {
            pool.push(&f, -1, Some(k));
        }
    }
    if pool.negatives() == 0 {
        return Err(HnmError::Input(
            "no negative window fits in any negative image".into(),
        ));
    }
    let mut rounds = Vec::new();
    let first_added = pool.negatives();
    let prior = inputs.prior;
    if prior.is_some() && p.loss != Loss::SquaredHinge {
        return Err(HnmError::Input(
            "adapting a source model needs the squared hinge loss (the primal solver)".into(),
        ));
    }
    let (mut w, mut bias, mut round_log) = retrain(&mut pool, p, warm, prior, 0, first_added, t0)?;
    log(&round_log);
    rounds.push(round_log);
    let mut converged = false;
    let mut false_positives_left = None;
    let cfg = DetectorConfig {
        threshold: p.margin,
        min_height: p.min_height,
        cpu: p.cpu,
        ..DetectorConfig::default()
    };
    for round in 1..=p.max_rounds {
        let t0 = Instant::now();
        let model = model_of(g, &w, bias)?;
        let found = mine_pass(frames, &pp, &model, g, &cfg, p, Some(&pool.seen), d);
        let t_mine = t0.elapsed().as_secs_f64();
        let mut new: Vec<(Key, f32, Vec<f32>)> = Vec::new();
        let mut false_pos = 0;
        for f in found {
            let (hard, fp) = f?;
            new.extend(hard);
            false_pos += fp;
        }
        if new.is_empty() {
            converged = true;
            false_positives_left = Some(false_pos);
            break;
        }
        // Take at most half a pool of new negatives, the hardest first, so that a round
        // never trains on more than 1.5 x `max_negatives`.
        cap_intake(&mut new, p.round_intake());
        let added = new.len();
        for (k, _, f) in &new {
            pool.push(f, -1, Some(*k));
        }
        drop(new);
        // Train on the old and the new together, then shrink the pool back to the cap by
        // dropping what the *retrained* model finds easiest (as DPM's cache does): a round
        // never throws away the hard negatives of the rounds before it.
        let r = retrain(&mut pool, p, Some((&w, bias)), prior, round, added, t0)?;
        w = r.0;
        bias = r.1;
        round_log = r.2;
        round_log.dropped = shrink_pool(&mut pool, &w, bias, p.max_negatives);
        round_log.negatives = pool.negatives();
        if trace_on() {
            eprintln!(
                "hnm round {round}: mine {t_mine:.3}s, solve {:.3}s, +{added} -> {} samples, {} passes",
                round_log.seconds - t_mine,
                pool.n(),
                round_log.passes
            );
        }
        log(&round_log);
        rounds.push(round_log);
    }
    let false_positives_left = match false_positives_left {
        Some(fp) => fp,
        // The cap was hit: the last round mined with the model before its retraining, so
        // count the final model's false positives with one more pass.
        None => {
            let model = model_of(g, &w, bias)?;
            let mut fp = 0;
            for f in mine_pass(frames, &pp, &model, g, &cfg, p, None, d) {
                fp += f?.1;
            }
            fp
        }
    };
    let train_errors = training_errors(&pool, &w, bias);
    if trace_on() {
        eprintln!(
            "hnm end: converged {converged}, training errors {train_errors:?}, false positives left {false_positives_left:?}"
        );
    }
    Ok(HnmResult {
        w,
        bias,
        rounds,
        converged,
        positives: n_pos,
        train_errors,
        false_positives_left,
    })
}

/// `[positives scored <= 0, negatives scored > 0]` by `w`/`bias` over the pool (LIBLINEAR's
/// `predict`: a decision value of 0 is the negative class).
fn training_errors(pool: &Pool, w: &[f32], bias: f32) -> [usize; 2] {
    let mut e = [0usize; 2];
    for i in 0..pool.n() {
        let s = pool.score(i, w, bias);
        if pool.y[i] > 0 && s <= 0.0 {
            e[0] += 1;
        } else if pool.y[i] < 0 && s > 0.0 {
            e[1] += 1;
        }
    }
    e
}

/// Retrains on the pool; the log's `dropped` is 0 (the caller's shrink, after retraining, sets it).
fn retrain(
    pool: &mut Pool,
    p: &HnmParams,
    warm_w: Option<(&[f32], f32)>,
    prior: Option<(&[f32], f32)>,
    round: usize,
    added: usize,
    t0: Instant,
) -> Result<(Vec<f32>, f32, RoundLog), HnmError> {
    let n = pool.n();
    let problem = Problem::new(&pool.x, n, pool.d, &pool.y).with_bias(1.0);
    let (np, nn) = problem.class_counts();
    let params = SvmParams {
        eps: p.eps,
        max_iter: p.max_passes,
        seed: p.seed,
        ..SvmParams::new(p.loss, p.c)
    }
    .balanced(np, nn)?;
    let m = if p.loss == Loss::SquaredHinge {
        // The primal Newton solver converges at C = 100 and warm-starts from weights: the
        // previous round's model (or the caller's, in the seed round).
        let pp = PrimalParams {
            eps: p.eps,
            ..PrimalParams::default()
        };
        match prior {
            Some(source) => train_primal_biased(&problem, &params, &pp, source, warm_w)?,
            None => train_primal(&problem, &params, &pp, warm_w)?,
        }
    } else {
        let warm = match warm_w {
            Some((w, b)) if round == 0 => WarmStart::Weights { w, bias: b },
            _ if round == 0 => WarmStart::Cold,
            _ => WarmStart::Alpha(&pool.alpha),
        };
        train(&problem, &params, warm)?
    };
    pool.alpha.copy_from_slice(&m.alpha);
    let log = RoundLog {
        round,
        added,
        dropped: 0,
        negatives: nn,
        train_error: 1.0 - m.train_accuracy,
        objective: m.primal_objective,
        passes: m.passes,
        svm_converged: m.converged,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok((m.w, m.bias, log))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lazy_nms_equals_nms_maxg() {
        let mut s = 12345u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        for _ in 0..20 {
            let mut dets: Vec<Detection> = (0..300)
                .map(|k| {
                    let h = 40.0 + 60.0 * next();
                    Detection {
                        x: 200.0 * next(),
                        y: 100.0 * next(),
                        w: h * 0.41,
                        h,
                        score: (4.0 * next()).round() / 2.0 - 1.0,
                        level: k % 5,
                        row: k,
                        col: k,
                    }
                })
                .collect();
            let mut want = dets.clone();
            placed_detector::nms::nms_maxg(&mut want, 0.65, &mut Vec::new());
            dets.sort_unstable_by(nms_order);
            let mut kept: Vec<Detection> = Vec::new();
            for d in &dets {
                if !kept.iter().any(|k| suppresses(k, d, 0.65)) {
                    kept.push(*d);
                }
            }
            assert_eq!(kept, want);
        }
    }

    /// A round's intake keeps the hardest new negatives, whatever order they were found in.
    #[test]
    fn intake_keeps_the_hardest_deterministically() {
        let mk = |k: u32, s: f32| ((k, 0, 0, 0), s, vec![s]);
        let mut a = vec![mk(0, 0.5), mk(1, 2.0), mk(2, -0.5), mk(3, 2.0), mk(4, 1.0)];
        let mut b: Vec<_> = a.iter().rev().cloned().collect();
        cap_intake(&mut a, 3);
        cap_intake(&mut b, 3);
        let keys = |v: &[(Key, f32, Vec<f32>)]| v.iter().map(|x| x.0.0).collect::<Vec<_>>();
        assert_eq!(keys(&a), [1, 3, 4]);
        assert_eq!(keys(&a), keys(&b));
        let mut c = vec![mk(0, 0.5)];
        cap_intake(&mut c, 3);
        assert_eq!(c.len(), 1, "under the limit nothing is dropped");
    }

    fn empty_pool(d: usize) -> Pool {
        Pool {
            d,
            x: Vec::new(),
            y: Vec::new(),
            alpha: Vec::new(),
            keys: Vec::new(),
            seen: HashSet::new(),
        }
    }

    /// Shrinking drops the negatives the given model scores lowest, never a positive, and
    /// keeps every sample's features, label, weight and key together.
    #[test]
    fn shrink_drops_the_easiest_negatives_only() {
        let mut pool = empty_pool(2);
        // Score = x0 - x1 + 0.5 under w = (1, -1), bias 0.5.
        let samples = [
            ([3.0, 0.0], 1i8), // positive, would score 3.5
            ([-5.0, 0.0], 1),  // positive scoring -4.5: kept all the same
            ([0.0, 4.0], -1),  // -3.5: easiest negative
            ([1.0, 0.0], -1),  // 1.5: hardest
            ([0.0, 1.0], -1),  // -0.5
            ([0.0, 2.0], -1),  // -1.5
        ];
        for (k, (x, y)) in samples.iter().enumerate() {
            pool.push(x, *y, Some((k as u32, 0, 0, 0)));
            let last = pool.alpha.len() - 1;
            pool.alpha[last] = k as f32;
        }
        let w = [1.0f32, -1.0];
        assert_eq!(shrink_pool(&mut pool, &w, 0.5, 4), 0, "under the cap");
        assert_eq!(shrink_pool(&mut pool, &w, 0.5, 2), 2);
        assert_eq!(pool.y, [1, 1, -1, -1]);
        assert_eq!(pool.x, [3.0, 0.0, -5.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
        assert_eq!(pool.alpha, [0.0, 1.0, 3.0, 4.0]);
        let keys: Vec<u32> = pool.keys.iter().map(|k| k.unwrap().0).collect();
        assert_eq!(keys, [0, 1, 3, 4]);
        // Dropped negatives stay seen: they are not mined again.
        assert!(pool.seen.contains(&(2, 0, 0, 0)));
    }

    /// Training errors count positives at or below 0 and negatives above 0, as LIBLINEAR's
    /// `predict` labels them.
    #[test]
    fn training_errors_count_each_side_of_zero() {
        let mut pool = empty_pool(2);
        // Score = x0 - x1 under w = (1, -1), bias 0.
        let samples = [
            ([2.0, 0.0], 1i8), // 2: right
            ([0.0, 0.0], 1),   // 0: wrong (0 is the negative class)
            ([0.0, 3.0], 1),   // -3: wrong
            ([0.0, 1.0], -1),  // -1: right
            ([0.0, 0.0], -1),  // 0: right
            ([1.0, 0.5], -1),  // 0.5: wrong
        ];
        for (x, y) in &samples {
            pool.push(x, *y, None);
        }
        assert_eq!(training_errors(&pool, &[1.0, -1.0], 0.0), [2, 1]);
        assert_eq!(training_errors(&pool, &[1.0, -1.0], -10.0), [3, 0]);
    }

    fn noise_image(w: usize, h: usize, seed: u64) -> RgbImage {
        let mut r = Rng::new(seed);
        let data: Vec<u8> = (0..w * h * 3).map(|_| r.below(256) as u8).collect();
        RgbImage::from_raw(w, h, data).unwrap()
    }

    #[test]
    fn seed_negatives_join_the_pool_deterministically() {
        let g = ModelGeometry::caltech();
        let lambdas = [0.0, 0.15, 0.15];
        let d = g.cells_w() * g.cells_h() * 10;
        let negs: Vec<NegImage> = (0..2)
            .map(|k| NegImage {
                image: noise_image(120, 100, 7 + k),
                avoid: Vec::new(),
            })
            .collect();
        let p = HnmParams {
            seed_windows: 4,
            max_rounds: 1,
            min_height: 50.0,
            ..HnmParams::default()
        };
        let seeds = random_negatives(&negs, &g, lambdas, &p).unwrap();
        assert_eq!(seeds.len(), 2 * 4 * d);
        assert_eq!(seeds, random_negatives(&negs, &g, lambdas, &p).unwrap());
        // A box over the whole image, no overlap allowed: no window to draw.
        let covered = [NegImage {
            image: negs[0].image.clone(),
            avoid: vec![[0.0, 0.0, 120.0, 100.0]],
        }];
        let strict = HnmParams {
            avoid_iou: 0.0,
            ..p.clone()
        };
        assert!(
            random_negatives(&covered, &g, lambdas, &strict)
                .unwrap()
                .is_empty()
        );
        let pos: Vec<f32> = (0..4).flat_map(|k| vec![0.5 + k as f32; d]).collect();
        let run = |seeds: &[f32]| {
            let inputs = HnmInputs::new(&pos, Negatives::Images(&negs[..1]), &g, lambdas)
                .seed_negatives(seeds);
            train_hnm(&inputs, &p, &|_| {})
        };
        let plain = run(&[]).unwrap();
        let seeded = run(&seeds).unwrap();
        assert_eq!(
            seeded.rounds[0].negatives,
            plain.rounds[0].negatives + 8,
            "the 8 seed negatives join the seed round's pool"
        );
        assert_ne!(seeded.w, plain.w);
        let none = run(&[]).unwrap();
        assert_eq!(
            none.w, plain.w,
            "no seed negatives: exactly the unseeded model"
        );
        assert!(run(&seeds[..d - 1]).is_err());
    }

    #[test]
    fn iou_basics() {
        assert_eq!(iou(&[0.0, 0.0, 10.0, 10.0], &[20.0, 0.0, 5.0, 5.0]), 0.0);
        assert!((iou(&[0.0, 0.0, 10.0, 10.0], &[0.0, 0.0, 10.0, 10.0]) - 1.0).abs() < 1e-6);
        assert!(
            (iou(&[0.0, 0.0, 10.0, 10.0], &[5.0, 0.0, 10.0, 10.0]) - 50.0 / 150.0).abs() < 1e-6
        );
    }
}
