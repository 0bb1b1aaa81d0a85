//! Dollar's boosted ACF detector trained end to end: the protocol of the toolbox's
//! `acfTrain.m` (version 3.25, the one the golden INRIA detector's options come from).
//!
//! # The protocol
//! - **Positives** (`posWinDir`): windows at least `modelDsPad` large with the object
//!   (`modelDs`) centred, at most `nPos` of them (a seeded random subset), each followed by its
//!   left-right mirror image when [`AcfTrainParams::flip`] is set (`pJitter.flip`), cropped to
//!   multiples of `shrink` about their centre.
//! - **Lambdas**: when [`PyramidParams::lambdas`] is `None`, estimated from the positive
//!   windows as `chnsScaling` does ([`chns_scaling`]), rounded to 5 decimals, and stored in the
//!   detector's pyramid.
//! - **Features of a window** (`chnsCompute1`): the channels of the whole window, smoothed by
//!   the pyramid's `smooth`, the central `modelDsPad / shrink` cells, as one vector in the
//!   boosted model's feature order `f = y + cells_h * (x + cells_w * c)` ([`window_features`]).
//! - **Negatives of stage 0** (`sampleWins1`): in each negative image a grid of `nPerNeg`
//!   boxes of the object's size at the image's own scale (`meshgrid` of `linspace(1, w - w1,
//!   nx)` and `linspace(1, h - h1, ny)`, `ny = ceil(sqrt(n h / w))`, `nx = ceil(n / sqrt(n h /
//!   w))`, the first `nPerNeg`). **Later stages** mine them: the previous stage's detector runs
//!   over the whole image (pyramid, soft cascade, NMS, as `acfDetect`), and its `nPerNeg`
//!   highest-scoring boxes are taken (every box it reports is a false positive: negative
//!   images hold no object). Boxes overlapping one of the image's boxes to avoid
//!   ([`NegImage::avoid`]) by IoU `>=` [`AcfTrainParams::avoid_overlap`] are dropped
//!   (`bbGt('compOas') < .1` keeps), so annotated frames can serve as negatives.
//!   Each box is grown to `modelDsBig = max(8 shrink, modelDsPad) + max(2, ceil(64 / shrink))
//!   shrink` around its centre, cropped with replicated borders (`bbApply('crop')`), resized
//!   to `modelDsBig` (`imResample`, bilinear, rounded to `u8`) and turned into features.
//!   Images are visited in a seeded random order (`randperm`) in batches of 64; once a batch
//!   brings the count to `nNeg` or more, a seeded random `nNeg` of them are kept and sampling
//!   stops.
//! - **Accumulation** (stage `> 0`): all the stage's new negatives are kept, and of the
//!   previous stages' pool a seeded random subset fills up to `max(nNeg, nAccNeg)` (none when
//!   the new ones alone reach it).
//! - **Boosting**: [`ada_boost_train`] on the stage's negatives and the positives with the
//!   stage's `nWeak` trees (the stage's tree seed drawn from the run's generator), then
//!   `cascCal` added to every node value (`clf.hs + cascCal`).
//!
//! The result is an [`AcfDetector`]: the [`BoostedModel`] (`treeDepth` as `adaBoostTrain`
//! sets it), the pyramid the detector runs with (`nOctUp` 0 as trained; use
//! [`AcfDetector::pyramid_for_min_height`] for smaller objects) and NMS's overlap; with a
//! per-stage [`StageSummary`] and the last stage's [`AdaBoostModel`] ([`AcfTrained`]).
//! [`to_acf_json`] writes it in the toolbox's JSON export
//! ([`placed_detector::boosted::acf_detector_from_json`] reads it back).
//!
//! # What differs from the toolbox
//! Random choices (`randperm`, `randSample`, the trees' feature sampling) come from this
//! crate's seeded generator ([`crate::rng::SplitMix64`]), not MATLAB's `mrg32k3a`: the same
//! protocol, not the same draws. Mining optionally runs on a pyramid reaching smaller objects
//! ([`AcfTrainParams::mine_min_height`]; the toolbox mines with the detector's own pyramid,
//! which is the default). Boxes to avoid are all compared by IoU (the toolbox compares
//! ignore regions by the candidate's own area).
//!
//! # Threads and determinism
//! Window features, the negative images of a batch and the trees' per-feature split search
//! run on rayon's current pool; every random draw is made on the calling thread in a fixed
//! order and every parallel result is collected in input order, so a seed gives the same
//! trees bit for bit on any number of threads.

use crate::adaboost::{AdaBoostModel, AdaBoostParams, ada_boost_train};
use crate::hnm::NegImage;
use crate::rng::SplitMix64;
use crate::tree::{Samples, TreeError, TreeParams};
use placed_detector::CpuLevel;
use placed_detector::boosted::{
    AcfDetector, BoostedConfig, BoostedDetectError, BoostedDetector, BoostedError, BoostedModel,
    MAX_TREE_DEPTH, TreeArrays,
};
use placed_detector::chns::ChnsWorkspace;
use placed_detector::detect::crop_features;
use placed_detector::features::FeatureMap;
use placed_detector::image::{RgbImage, RgbView};
use placed_detector::nms::Detection;
use placed_detector::params::{ChnsParams, ModelGeometry, PyramidParams};
use placed_detector::pyramid::{Pyramid, channel_types};
use placed_detector::stages::Resampler;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Negative images sampled per batch (`sampleWins`' `batch`): the count of windows is checked
/// against `nNeg` after each batch.
pub const SAMPLE_BATCH: usize = 64;

/// `acfTrain`'s options (see the module doc for what each does in the protocol).
#[derive(Clone, Debug, PartialEq)]
pub struct AcfTrainParams {
    /// `modelDsPad` (the window), `modelDs` (the object box), `shrink` and `stride`.
    pub geometry: ModelGeometry,
    /// `pPyramid`: the channels and the pyramid the detector runs with (and mines with).
    /// `lambdas: None` estimates them from the positives ([`chns_scaling`]).
    pub pyramid: PyramidParams,
    /// `nWeak`: trees after each stage, strictly increasing; one stage per entry.
    pub n_weak: Vec<usize>,
    /// `pBoost.pTree`: bins, depth, minimum weight, fraction of features per node (its `seed`
    /// is not used: each stage's seed is drawn from [`AcfTrainParams::seed`]).
    pub tree: TreeParams,
    /// `pBoost.discrete`: discrete AdaBoost.
    pub discrete: bool,
    /// `cascThr`: the soft cascade's threshold.
    pub casc_thr: f32,
    /// `cascCal`: added to every node value after each stage's boosting.
    pub casc_cal: f32,
    /// `pNms.overlap` (type `maxg`, over the smaller area).
    pub nms_overlap: f32,
    /// `seed`: every random choice of the run.
    pub seed: u64,
    /// `nPos`: most positive windows used (`None`: all, the toolbox's `inf`).
    pub n_pos: Option<usize>,
    /// `nNeg`: most negative windows sampled per stage.
    pub n_neg: usize,
    /// `nPerNeg`: most negative windows per image per stage.
    pub n_per_neg: usize,
    /// `nAccNeg`: most negatives accumulated over stages (at least `nNeg` are kept).
    pub n_acc_neg: usize,
    /// `pJitter.flip`: each positive window is followed by its mirror image.
    pub flip: bool,
    /// A candidate negative overlapping a box to avoid by IoU at least this much is dropped
    /// (the toolbox's 0.1).
    pub avoid_overlap: f32,
    /// Mine with the detector's pyramid set to reach objects this tall (`None`: the
    /// detector's own pyramid, as `acfTrain`).
    pub mine_min_height: Option<f64>,
    /// Instruction set of the mining detector (every level gives the same result).
    pub cpu: CpuLevel,
}

impl Default for AcfTrainParams {
    /// `acfTrain()`'s defaults: a 41x100 object in a 64x128 window, shrink 4, stride 4, one
    /// stage of 128 discrete AdaBoost rounds of depth-2 trees (256 bins, minimum weight 0.01,
    /// every feature), `cascThr` -1, `cascCal` 0.005, NMS 0.65, seed 0, `nPos` inf, `nNeg`
    /// 5000, `nPerNeg` 25, `nAccNeg` 10000, no flipping, lambdas estimated.
    fn default() -> Self {
        let geometry = ModelGeometry::inria();
        let pyramid = PyramidParams::for_model(&geometry);
        AcfTrainParams {
            geometry,
            pyramid,
            n_weak: vec![128],
            tree: TreeParams {
                n_bins: 256,
                max_depth: 2,
                min_weight: 0.01,
                frac_ftrs: 1.0,
                seed: 0,
            },
            discrete: true,
            casc_thr: -1.0,
            casc_cal: 0.005,
            nms_overlap: 0.65,
            seed: 0,
            n_pos: None,
            n_neg: 5000,
            n_per_neg: 25,
            n_acc_neg: 10_000,
            flip: false,
            avoid_overlap: 0.1,
            mine_min_height: None,
            cpu: CpuLevel::detect(),
        }
    }
}

impl AcfTrainParams {
    /// The options the toolbox's INRIA detector was trained with (`acfDemoInria`, stored in
    /// `detector_inria.json`): the defaults with stages `[32, 128, 512, 2048]`, `fracFtrs`
    /// 1/16 and flipped positives.
    pub fn inria() -> AcfTrainParams {
        let mut p = AcfTrainParams {
            n_weak: vec![32, 128, 512, 2048],
            flip: true,
            ..AcfTrainParams::default()
        };
        p.tree.frac_ftrs = 1.0 / 16.0;
        p
    }

    /// Features per window: `cells_h * cells_w * channels`.
    pub fn n_features(&self) -> usize {
        self.geometry.cells_h() * self.geometry.cells_w() * self.pyramid.chns.n_channels()
    }

    /// `modelDsBig` `[h, w]`: the size negative windows are cropped at.
    pub fn big_window(&self) -> [usize; 2] {
        let s = self.geometry.shrink;
        let grow = (64usize.div_ceil(s)).max(2) * s;
        [
            (8 * s).max(self.geometry.window_h as usize) + grow,
            (8 * s).max(self.geometry.window_w as usize) + grow,
        ]
    }

    /// Checks the options: a valid geometry matching the pyramid's shrink, a non-empty
    /// strictly increasing stage list without 0, tree parameters boosting accepts and the
    /// scorer can run (depth 1 to [`MAX_TREE_DEPTH`]), finite thresholds, positive counts.
    pub fn validate(&self) -> Result<(), AcfTrainError> {
        let bad = |s: String| Err(AcfTrainError::Params(s));
        self.geometry.validate().map_err(AcfTrainError::Params)?;
        if self.pyramid.chns.shrink != self.geometry.shrink {
            return bad(format!(
                "pyramid shrink {} differs from the model's {}",
                self.pyramid.chns.shrink, self.geometry.shrink
            ));
        }
        if !self.pyramid.pad[0].is_multiple_of(self.geometry.shrink)
            || !self.pyramid.pad[1].is_multiple_of(self.geometry.shrink)
        {
            return bad(format!(
                "pyramid pad {:?} is not a multiple of shrink {}",
                self.pyramid.pad, self.geometry.shrink
            ));
        }
        if let Some(l) = self.pyramid.lambdas
            && !l.iter().all(|v| v.is_finite())
        {
            return bad(format!("lambdas {l:?} are not finite"));
        }
        if self.n_weak.is_empty() {
            return bad("nWeak lists no stage".into());
        }
        if self.n_weak[0] == 0 || self.n_weak.windows(2).any(|w| w[1] <= w[0]) {
            return bad(format!(
                "nWeak {:?} must be positive and strictly increasing",
                self.n_weak
            ));
        }
        let t = &self.tree;
        if !(2..=256).contains(&t.n_bins) {
            return bad(format!("nBins {} outside 2..=256", t.n_bins));
        }
        if !(1..=MAX_TREE_DEPTH).contains(&t.max_depth) {
            return bad(format!(
                "maxDepth {} outside 1..={MAX_TREE_DEPTH} (what the scorer runs)",
                t.max_depth
            ));
        }
        if !(t.frac_ftrs.is_finite() && t.frac_ftrs > 0.0) {
            return bad(format!("fracFtrs {} must be positive", t.frac_ftrs));
        }
        if t.frac_ftrs < 1.0 && (self.n_features() as f64 * t.frac_ftrs).floor() < 1.0 {
            return bad(format!(
                "fracFtrs {} of {} features leaves none to try",
                t.frac_ftrs,
                self.n_features()
            ));
        }
        if !(t.min_weight.is_finite() && t.min_weight >= 0.0) {
            return bad(format!("minWeight {} must be finite, >= 0", t.min_weight));
        }
        if self.casc_thr.is_nan() {
            return bad("cascThr is NaN".into());
        }
        if !self.casc_cal.is_finite() {
            return bad(format!("cascCal {} is not finite", self.casc_cal));
        }
        if !(self.nms_overlap.is_finite() && self.nms_overlap > 0.0) {
            return bad(format!("NMS overlap {} must be positive", self.nms_overlap));
        }
        if self.n_pos == Some(0) {
            return bad("nPos is 0".into());
        }
        if self.n_neg == 0 || self.n_per_neg == 0 {
            return bad(format!(
                "nNeg {} and nPerNeg {} must be positive",
                self.n_neg, self.n_per_neg
            ));
        }
        if !(0.0..=1.0).contains(&self.avoid_overlap) {
            return bad(format!(
                "avoid overlap {} outside [0, 1]",
                self.avoid_overlap
            ));
        }
        if let Some(h) = self.mine_min_height
            && !(h.is_finite() && h > 0.0)
        {
            return bad(format!("mining min height {h} must be positive"));
        }
        Ok(())
    }
}

/// Errors from training.
#[derive(Debug, thiserror::Error)]
pub enum AcfTrainError {
    /// Options the protocol cannot run with.
    #[error("invalid acfTrain parameters: {0}")]
    Params(String),
    /// Training data the protocol cannot use (none, too small, no negative window).
    #[error("invalid training data: {0}")]
    Data(String),
    /// A positive window's channels could not be computed.
    #[error("positive window {index}: {message}")]
    Positive {
        /// Which window (index into the positives given).
        index: usize,
        /// Why.
        message: String,
    },
    /// The detector failed on a negative image while mining.
    #[error("negative image {index}: {source}")]
    Negative {
        /// Which image.
        index: usize,
        /// Why.
        source: BoostedDetectError,
    },
    /// Boosting rejected its input.
    #[error("boosting: {0}")]
    Boost(#[from] TreeError),
    /// The trained trees do not make a valid model.
    #[error("model: {0}")]
    Model(#[from] BoostedError),
    /// A file could not be read (an image) or written (a model).
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// What training reports as it goes (on the calling thread).
#[derive(Clone, Debug, PartialEq)]
pub enum AcfTrainEvent {
    /// The positive windows' features are computed.
    Positives {
        /// Windows (flipped copies included).
        windows: usize,
        /// Wall time, seconds.
        seconds: f64,
    },
    /// The lambdas the pyramid uses.
    Lambdas {
        /// Colour, magnitude, histograms.
        lambdas: [f32; 3],
        /// Estimated from the positives (`chnsScaling`) rather than given.
        estimated: bool,
    },
    /// A stage starts.
    StageStarted {
        /// 0-based stage.
        stage: usize,
        /// Its `nWeak`.
        trees: usize,
    },
    /// A batch of negative images is sampled (stage 0) or mined.
    Sampling {
        /// 0-based stage.
        stage: usize,
        /// Images visited so far this stage.
        images: usize,
        /// Of how many.
        of: usize,
        /// Windows taken so far this stage.
        windows: usize,
    },
    /// The stage's negatives are ready; boosting starts.
    Negatives {
        /// 0-based stage.
        stage: usize,
        /// Sampled or mined this stage.
        new: usize,
        /// Trained on (with the accumulated ones).
        total: usize,
    },
    /// A stage is trained.
    StageDone(StageSummary),
}

/// What one stage did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StageSummary {
    /// 0-based stage.
    pub stage: usize,
    /// Trees after the stage (`nWeak`).
    pub trees: usize,
    /// Positive windows trained on.
    pub positives: usize,
    /// Negative windows trained on (new and accumulated).
    pub negatives: usize,
    /// Negative windows sampled (stage 0) or mined (later stages) this stage.
    pub new_negatives: usize,
    /// Negative images visited this stage.
    pub images: usize,
    /// Later stages: the boxes the previous stage's detector reported on the images visited
    /// (after NMS, above `cascThr`, not overlapping a box to avoid): its false positives.
    pub false_positives: Option<usize>,
    /// Later stages: the windows that passed the previous detector's cascade on those images,
    /// before NMS.
    pub cascade_windows: Option<usize>,
    /// Fraction of the negatives the stage's trees score above 0 (before `cascCal`, as
    /// `adaBoostTrain` reports).
    pub train_fp: f64,
    /// Fraction of the positives scored below 0.
    pub train_fn: f64,
    /// Fraction of all training windows on the wrong side of 0.
    pub train_error: f64,
    /// Sampling or mining, seconds.
    pub sampling_seconds: f64,
    /// Boosting, seconds.
    pub boosting_seconds: f64,
    /// The whole stage, seconds.
    pub seconds: f64,
}

impl StageSummary {
    /// False positives per negative image visited (later stages).
    pub fn false_positives_per_image(&self) -> Option<f64> {
        self.false_positives
            .map(|f| f as f64 / self.images.max(1) as f64)
    }
}

/// A trained detector and how training went.
#[derive(Clone, Debug)]
pub struct AcfTrained {
    /// The detector: trees (with `cascCal`), the pyramid it runs with, NMS.
    pub detector: AcfDetector,
    /// The last stage's boosting output as `adaBoostTrain` returns it, `hs` with `cascCal`
    /// (node weights, depths, errors and losses for the JSON export).
    pub clf: AdaBoostModel,
    /// The options trained with, lambdas resolved (as the toolbox stores `opts`).
    pub opts: AcfTrainParams,
    /// One entry per stage.
    pub stages: Vec<StageSummary>,
    /// Positive windows trained on (flipped copies included).
    pub positives: usize,
    /// Wall time of the whole run, seconds.
    pub seconds: f64,
}

/// Reads images (PNG or JPEG) in parallel, in the order given.
pub fn read_images(paths: &[PathBuf]) -> Result<Vec<RgbImage>, AcfTrainError> {
    paths
        .par_iter()
        .map(|p| {
            RgbImage::open(p).map_err(|e| AcfTrainError::Io {
                path: p.clone(),
                message: e.to_string(),
            })
        })
        .collect()
}

/// People-free images as negatives (nothing to avoid), read in parallel.
pub fn read_negatives(paths: &[PathBuf]) -> Result<Vec<NegImage>, AcfTrainError> {
    Ok(read_images(paths)?
        .into_iter()
        .map(|image| NegImage {
            image,
            avoid: Vec::new(),
        })
        .collect())
}

/// The left-right mirror image.
pub fn flip_horizontal(img: &RgbImage) -> RgbImage {
    let (w, h) = (img.width, img.height);
    let mut data = vec![0u8; img.data.len()];
    for y in 0..h {
        let (src, dst) = (
            &img.data[y * w * 3..(y + 1) * w * 3],
            &mut data[y * w * 3..],
        );
        for x in 0..w {
            let (s, d) = (3 * x, 3 * (w - 1 - x));
            dst[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
    RgbImage {
        width: w,
        height: h,
        data,
    }
}

/// The central part of `img` whose sides are multiples of `shrink` (`sampleWins`: `floor(r /
/// 2)` rows or columns off the start, `ceil(r / 2)` off the end), as a view.
fn shrink_crop(img: &RgbImage, shrink: usize) -> RgbView<'_> {
    let (rh, rw) = (img.height % shrink, img.width % shrink);
    let (y0, x0) = (rh / 2, rw / 2);
    let (h, w) = (img.height - rh, img.width - rw);
    let off = (y0 * img.width + x0) * 3;
    RgbView {
        data: &img.data[off..],
        width: w,
        height: h,
        stride: img.width * 3,
    }
}

/// Reorders a window's features from the engine's canonical order (`[channel][cell
/// row][cell column]`, what [`crop_features`] writes) to the boosted model's `f = y +
/// cells_h * (x + cells_w * c)`.
pub fn to_model_order(canonical: &[f32], cells_w: usize, cells_h: usize, out: &mut [f32]) {
    let per = cells_w * cells_h;
    debug_assert_eq!(canonical.len(), out.len());
    for (plane, dst) in canonical.chunks_exact(per).zip(out.chunks_exact_mut(per)) {
        for y in 0..cells_h {
            for x in 0..cells_w {
                dst[y + cells_h * x] = plane[y * cells_w + x];
            }
        }
    }
}

/// Scratch of one feature worker.
#[derive(Default)]
struct FeatScratch {
    ws: ChnsWorkspace,
    tmp: FeatureMap,
    canon: Vec<f32>,
}

impl FeatScratch {
    /// `chnsCompute1` of one window into `out` (model order).
    fn features(
        &mut self,
        view: &RgbView<'_>,
        g: &ModelGeometry,
        pp: &PyramidParams,
        out: &mut [f32],
    ) -> Result<(), String> {
        self.canon.resize(out.len(), 0.0);
        crop_features(view, g, pp, &mut self.ws, &mut self.tmp, &mut self.canon)
            .map_err(|e| e.to_string())?;
        to_model_order(&self.canon, g.cells_w(), g.cells_h(), out);
        Ok(())
    }
}

/// The features of one window as `acfTrain`'s `chnsCompute1` computes them: channels of the
/// whole window, smoothed by `pyramid.smooth`, the central `cells_h x cells_w` cells, in the
/// boosted model's feature order `f = y + cells_h * (x + cells_w * c)`.
///
/// Errors when the window is smaller than the model's window.
pub fn window_features(
    img: &RgbView<'_>,
    geometry: &ModelGeometry,
    pyramid: &PyramidParams,
) -> Result<Vec<f32>, AcfTrainError> {
    let n = geometry.cells_w() * geometry.cells_h() * pyramid.chns.n_channels();
    let mut out = vec![0f32; n];
    FeatScratch::default()
        .features(img, geometry, pyramid, &mut out)
        .map_err(AcfTrainError::Data)?;
    Ok(out)
}

/// The score of one window's feature vector (model order, [`window_features`]) under
/// `model`, without the soft cascade: the sum in `f32` and tree order of the leaves reached
/// (`adaBoostApply`). Errors when `x` does not have the model's feature count.
pub fn window_score(model: &BoostedModel, x: &[f32]) -> Result<f32, AcfTrainError> {
    if x.len() != model.n_features() {
        return Err(AcfTrainError::Data(format!(
            "{} features for a model of {}",
            x.len(),
            model.n_features()
        )));
    }
    let t = model.trees();
    let mut h = 0f32;
    for tb in (0..model.n_trees()).map(|i| i * t.nodes) {
        let mut k = 0;
        while t.child[tb + k] != 0 {
            let c = t.child[tb + k] as usize;
            k = if x[t.fids[tb + k] as usize] < t.thrs[tb + k] {
                c - 1
            } else {
                c
            };
        }
        h += t.hs[tb + k];
    }
    Ok(h)
}

/// One image's pyramid scales and, per scale, the mean of each channel type.
type ScaleMeans = (Vec<f64>, Vec<[f64; 3]>);

/// `chnsScaling(pChns, Is)`: the power-law exponents (colour, magnitude, histograms) of the
/// channel means over scales, fitted by least squares over the images (each cropped, from its
/// top-left corner, to the smallest image's size rounded to whole cells), from real channels
/// at every scale of a pyramid without padding, smoothing or approximation (`minDs` 4 cells),
/// images whose first-scale mean of some type is below 1/50 of that type's largest left out;
/// rounded to 5 decimals as `acfTrain` stores them.
pub fn chns_scaling(images: &[RgbView<'_>], chns: &ChnsParams) -> Result<[f32; 3], AcfTrainError> {
    let s = chns.shrink.max(1);
    let h = images.iter().map(|v| v.height).min().unwrap_or(0);
    let w = images.iter().map(|v| v.width).min().unwrap_or(0);
    let round = |v: usize| {
        let r = ((v as f64 / s as f64).round() as usize) * s;
        if r > v { r - s } else { r }
    };
    let (h, w) = (round(h), round(w));
    let min_ds = (4 * s).max(8);
    if images.is_empty() || h < min_ds || w < min_ds {
        return Err(AcfTrainError::Data(format!(
            "lambdas need images of at least {min_ds}x{min_ds} pixels ({} given, smallest {w}x{h})",
            images.len()
        )));
    }
    let pp = PyramidParams {
        chns: chns.clone(),
        n_per_oct: 8,
        n_oct_up: 0,
        n_approx: 0,
        lambdas: Some([0.0; 3]),
        pad: [0, 0],
        min_ds: [min_ds, min_ds],
        smooth: 0.0,
    };
    let types = channel_types(chns.n_orients);
    let per_image: Vec<Result<ScaleMeans, AcfTrainError>> = images
        .par_iter()
        .map_init(Pyramid::new, |pyr, v| {
            let view = RgbView {
                data: v.data,
                width: w,
                height: h,
                stride: v.stride,
            };
            pyr.compute(&view, &pp)
                .map_err(|e| AcfTrainError::Data(format!("lambdas: {e}")))?;
            let scales = pyr.levels().iter().map(|l| l.scale).collect();
            let means = pyr
                .levels()
                .iter()
                .map(|l| {
                    let m = &l.data;
                    types.map(|(c0, k)| {
                        let mut sum = 0f64;
                        for c in c0..c0 + k {
                            for y in 0..m.height() {
                                for x in 0..m.width() {
                                    sum += f64::from(m.get(c, y, x));
                                }
                            }
                        }
                        sum / (k * m.width() * m.height()).max(1) as f64
                    })
                })
                .collect();
            Ok((scales, means))
        })
        .collect();
    let mut fs = Vec::with_capacity(images.len());
    let mut scales = Vec::new();
    for r in per_image {
        let (sc, m) = r?;
        scales = sc;
        fs.push(m);
    }
    let n_scales = scales.len();
    if n_scales < 3 {
        return Err(AcfTrainError::Data(format!(
            "lambdas need at least 3 scales, {w}x{h} images give {n_scales}"
        )));
    }
    // kp: every type's first-scale mean above 1/50 of that type's largest.
    let mut top = [0f64; 3];
    for f in &fs {
        for k in 0..3 {
            top[k] = top[k].max(f[0][k]);
        }
    }
    let kept: Vec<&Vec<[f64; 3]>> = fs
        .iter()
        .filter(|f| (0..3).all(|k| f[0][k] > top[k] / 50.0))
        .collect();
    if kept.is_empty() {
        return Err(AcfTrainError::Data(
            "lambdas: every image has a channel type with no signal".into(),
        ));
    }
    // mus(j, k): the mean over images of fs(i, j, k) / fs(i, 1, k), j > 1; then
    // log2(mus) = a - lambda * log2(scale) by least squares.
    let xs: Vec<f64> = scales[1..].iter().map(|s| -s.log2()).collect();
    let xm = xs.iter().sum::<f64>() / xs.len() as f64;
    let sxx: f64 = xs.iter().map(|x| (x - xm) * (x - xm)).sum();
    let mut lambdas = [0f32; 3];
    for (k, l) in lambdas.iter_mut().enumerate() {
        let ys: Vec<f64> = (1..n_scales)
            .map(|j| {
                let mu = kept.iter().map(|f| f[j][k] / f[0][k]).sum::<f64>() / kept.len() as f64;
                mu.log2()
            })
            .collect();
        let ym = ys.iter().sum::<f64>() / ys.len() as f64;
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - xm) * (y - ym)).sum();
        let lambda = sxy / sxx;
        if !lambda.is_finite() {
            return Err(AcfTrainError::Data(format!(
                "lambdas: the fit for channel type {k} is not finite"
            )));
        }
        *l = ((lambda * 1e5).round() / 1e5) as f32;
    }
    Ok(lambdas)
}

/// MATLAB's `linspace(a, b, n)`.
fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![b],
        _ => (0..n)
            .map(|i| {
                if i == n - 1 {
                    b
                } else {
                    a + i as f64 * (b - a) / (n - 1) as f64
                }
            })
            .collect(),
    }
}

/// Stage 0's candidate boxes `[x, y, w, h]` in an image of `w x h` pixels: the grid
/// `sampleWins1` lays out (see the module doc), the first `n`.
fn grid_boxes(w: usize, h: usize, obj_w: f64, obj_h: f64, n: usize) -> Vec<[f64; 4]> {
    let (wf, hf) = (w as f64, h as f64);
    let ny = (n as f64 * hf / wf).sqrt();
    let nx = (n as f64 / ny).ceil() as usize;
    let ny = ny.ceil() as usize;
    let xs = linspace(1.0, wf - obj_w, nx);
    let ys = linspace(1.0, hf - obj_h, ny);
    let mut out = Vec::with_capacity(nx * ny);
    // meshgrid(xs, ys)(:): column-major, y fastest.
    for &x in &xs {
        for &y in &ys {
            out.push([x, y, obj_w, obj_h]);
        }
    }
    out.truncate(n);
    out
}

/// IoU of two `[x, y, w, h]` boxes (0 when either is empty).
fn iou(a: &[f64; 4], b: &[f32; 4]) -> f64 {
    let b = b.map(f64::from);
    let iw = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
    let ih = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
    if iw <= 0.0 || ih <= 0.0 {
        return 0.0;
    }
    let i = iw * ih;
    i / (a[2] * a[3] + b[2] * b[3] - i)
}

/// Whether a candidate box is kept: it overlaps no box to avoid by `overlap` or more.
fn clear_of(bb: &[f64; 4], avoid: &[[f32; 4]], overlap: f32) -> bool {
    avoid.iter().all(|a| iou(bb, a) < f64::from(overlap))
}

/// Resamples an RGB image to `wb x hb` as `imResample` does for `uint8` (bilinear or box
/// average in `f32`, then `(uchar)(v + .5)`); the same size is returned unchanged.
fn resample_rgb(img: &RgbImage, wb: usize, hb: usize) -> RgbImage {
    let (wa, ha) = (img.width, img.height);
    if (wa, ha) == (wb, hb) {
        return img.clone();
    }
    let rs = Resampler::new(wa, ha, wb, hb);
    let mut src = vec![0f32; wa * ha];
    let mut dst = vec![0f32; wb * hb];
    let mut row = vec![0f32; wa.max(ha) + 16];
    let mut data = vec![0u8; wb * hb * 3];
    for c in 0..3 {
        for (s, px) in src.iter_mut().zip(img.data.chunks_exact(3)) {
            *s = f32::from(px[c]);
        }
        rs.plane(&src, &mut dst, 1.0, &mut row);
        for (d, px) in dst.iter().zip(data.chunks_exact_mut(3)) {
            px[c] = (d + 0.5) as u8;
        }
    }
    RgbImage {
        width: wb,
        height: hb,
        data,
    }
}

/// The window `sampleWins1` cuts around an object box `bb` `[x, y, w, h]`: grown by `big /
/// modelDs` about its centre (`bbApply('resize')`), cropped with replicated borders
/// (`bbApply('crop')`: rows from `round(y - .5)`, 1-based, `round(h)` of them), resized to
/// `big` (`[h, w]`).
fn crop_window(img: &RgbImage, bb: &[f64; 4], g: &ModelGeometry, big: [usize; 2]) -> RgbImage {
    let (rh, rw) = (big[0] as f64 / g.object_h, big[1] as f64 / g.object_w);
    let d = bb[3] * (rh - 1.0);
    let (y, h) = (bb[1] - d / 2.0, bb[3] + d);
    let d = bb[2] * (rw - 1.0);
    let (x, w) = (bb[0] - d / 2.0, bb[2] + d);
    // 1-based first row and column, MATLAB's round (half away from zero).
    let (r0, c0) = ((y - 0.5).round() as i64, (x - 0.5).round() as i64);
    let (ph, pw) = ((h.round() as i64).max(1), (w.round() as i64).max(1));
    let (ih, iw) = (img.height as i64, img.width as i64);
    let mut data = Vec::with_capacity((ph * pw * 3) as usize);
    for j in 0..ph {
        let yy = (r0 - 1 + j).clamp(0, ih - 1) as usize;
        for i in 0..pw {
            let xx = (c0 - 1 + i).clamp(0, iw - 1) as usize;
            let k = (yy * img.width + xx) * 3;
            data.extend_from_slice(&img.data[k..k + 3]);
        }
    }
    let patch = RgbImage {
        width: pw as usize,
        height: ph as usize,
        data,
    };
    resample_rgb(&patch, big[1], big[0])
}

/// The window `acfTrain` cuts around an object box `bb` `[x, y, w, h]` of `img` for training
/// (`sampleWins1`, see the module doc): `modelDsBig` pixels with the box grown about its
/// centre, replicated past the image's borders, resampled; its [`window_features`] are the
/// features a negative of that box is trained with.
pub fn object_window(img: &RgbImage, bb: &[f64; 4], p: &AcfTrainParams) -> RgbImage {
    crop_window(img, bb, &p.geometry, p.big_window())
}

/// Scratch of one negative-image worker.
#[derive(Default)]
struct NegScratch {
    det: BoostedDetector,
    dets: Vec<Detection>,
    feat: FeatScratch,
}

/// What one negative image gave: its windows' features (model order, row after row), and
/// with a detector its false positives and cascade windows.
struct FromImage {
    rows: Vec<f32>,
    windows: usize,
    false_positives: usize,
    cascade_windows: usize,
}

/// How a stage samples: stage 0's grid or a detector's false positives.
enum Source<'a> {
    Grid,
    Mine {
        detector: &'a AcfDetector,
        pyramid: &'a PyramidParams,
        cfg: &'a BoostedConfig,
    },
}

fn from_image(
    i: usize,
    neg: &NegImage,
    src: &Source<'_>,
    p: &AcfTrainParams,
    s: &mut NegScratch,
) -> Result<FromImage, AcfTrainError> {
    let g = &p.geometry;
    let img = &neg.image;
    let (mut false_positives, mut cascade_windows) = (0, 0);
    let boxes: Vec<[f64; 4]> = match src {
        Source::Grid => grid_boxes(img.width, img.height, g.object_w, g.object_h, p.n_per_neg),
        Source::Mine {
            detector,
            pyramid,
            cfg,
        } => {
            let t = s
                .det
                .detect_with(&img.view(), &detector.model, pyramid, cfg, &mut s.dets)
                .map_err(|source| AcfTrainError::Negative { index: i, source })?;
            cascade_windows = t.candidates;
            // `detect_with` returns the boxes by decreasing score.
            let all: Vec<[f64; 4]> = s
                .dets
                .iter()
                .map(|d| [d.x, d.y, d.w, d.h].map(f64::from))
                .collect();
            false_positives = all
                .iter()
                .filter(|b| clear_of(b, &neg.avoid, p.avoid_overlap))
                .count();
            all.into_iter().take(p.n_per_neg).collect()
        }
    };
    let kept: Vec<[f64; 4]> = boxes
        .into_iter()
        .filter(|b| clear_of(b, &neg.avoid, p.avoid_overlap))
        .collect();
    let d = p.n_features();
    let big = p.big_window();
    let mut rows = vec![0f32; kept.len() * d];
    for (bb, out) in kept.iter().zip(rows.chunks_exact_mut(d)) {
        let win = crop_window(img, bb, g, big);
        s.feat
            .features(&win.view(), g, &p.pyramid, out)
            .map_err(AcfTrainError::Data)?;
    }
    Ok(FromImage {
        rows,
        windows: kept.len(),
        false_positives,
        cascade_windows,
    })
}

/// `randSample(n, k)`: `k` distinct indices of `0..n` in random order.
fn rand_sample(rng: &mut SplitMix64, n: usize, k: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    rng.shuffle_prefix(&mut v, k);
    v.truncate(k);
    v
}

/// Rows `idx` of a row-major `n x d` matrix.
fn gather(rows: &[f32], d: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * d);
    for &i in idx {
        out.extend_from_slice(&rows[i * d..(i + 1) * d]);
    }
    out
}

/// A row-major `n x d` matrix transposed to the column-major layout boosting reads.
fn column_major(rows: &[f32], d: usize) -> Vec<f32> {
    let n = rows.len() / d.max(1);
    let mut out = vec![0f32; rows.len()];
    if n == 0 {
        return out;
    }
    out.par_chunks_mut(n).enumerate().for_each(|(f, col)| {
        for (i, v) in col.iter_mut().enumerate() {
            *v = rows[i * d + f];
        }
    });
    out
}

/// One stage's sampling: what it took and what the detector found.
struct Sampled {
    rows: Vec<f32>,
    images: usize,
    false_positives: usize,
    cascade_windows: usize,
}

fn sample_negatives(
    stage: usize,
    negs: &[NegImage],
    src: &Source<'_>,
    p: &AcfTrainParams,
    rng: &mut SplitMix64,
    progress: &mut (dyn FnMut(AcfTrainEvent) + Send),
) -> Result<Sampled, AcfTrainError> {
    let d = p.n_features();
    let mut order: Vec<usize> = (0..negs.len()).collect();
    rng.shuffle_prefix(&mut order, negs.len());
    let mut out = Sampled {
        rows: Vec::new(),
        images: 0,
        false_positives: 0,
        cascade_windows: 0,
    };
    let mut k = 0;
    for batch in order.chunks(SAMPLE_BATCH) {
        if k >= p.n_neg {
            break;
        }
        let got: Vec<Result<FromImage, AcfTrainError>> = batch
            .par_iter()
            .map_init(NegScratch::default, |s, &i| {
                from_image(i, &negs[i], src, p, s)
            })
            .collect();
        for r in got {
            let r = r?;
            out.rows.extend_from_slice(&r.rows);
            k += r.windows;
            out.false_positives += r.false_positives;
            out.cascade_windows += r.cascade_windows;
        }
        out.images += batch.len();
        if k > p.n_neg {
            let idx = rand_sample(rng, k, p.n_neg);
            out.rows = gather(&out.rows, d, &idx);
            k = p.n_neg;
        }
        progress(AcfTrainEvent::Sampling {
            stage,
            images: out.images,
            of: negs.len(),
            windows: k,
        });
    }
    Ok(out)
}

fn check_data(
    positives: &[RgbImage],
    negatives: &[NegImage],
    p: &AcfTrainParams,
) -> Result<(), AcfTrainError> {
    let g = &p.geometry;
    if positives.is_empty() {
        return Err(AcfTrainError::Data("no positive window".into()));
    }
    if negatives.is_empty() {
        return Err(AcfTrainError::Data("no negative image".into()));
    }
    let s = g.shrink;
    let (wh, ww) = (g.window_h as usize, g.window_w as usize);
    if let Some((i, w)) = positives.iter().enumerate().find(|(_, w)| {
        w.height - w.height % s < wh
            || w.width - w.width % s < ww
            || w.data.len() != w.width * w.height * 3
    }) {
        return Err(AcfTrainError::Data(format!(
            "positive window {i} is {}x{}, smaller than the model's {ww}x{wh} window",
            w.width, w.height
        )));
    }
    let (oh, ow) = (g.object_h, g.object_w);
    if let Some((i, n)) = negatives.iter().enumerate().find(|(_, n)| {
        (n.image.height as f64) < oh
            || (n.image.width as f64) < ow
            || n.image.data.len() != n.image.width * n.image.height * 3
    }) {
        return Err(AcfTrainError::Data(format!(
            "negative image {i} is {}x{}, smaller than the {ow}x{oh} object box",
            n.image.width, n.image.height
        )));
    }
    Ok(())
}

/// Trains a boosted ACF detector by `acfTrain`'s protocol (see the module doc) from positive
/// windows (`posWinDir`: each at least the model's window, the object centred at the model's
/// size) and negative images (`negImgDir`, with boxes to avoid when they hold objects).
/// `progress` hears what happens as it happens.
///
/// Errors: options [`AcfTrainParams::validate`] rejects; no positive or negative, a positive
/// smaller than the window, a negative image smaller than the object box, no negative window
/// ([`AcfTrainError::Data`]); a detector failure on a negative image; boosting or model
/// errors.
pub fn acf_train(
    positives: &[RgbImage],
    negatives: &[NegImage],
    params: &AcfTrainParams,
    progress: &mut (dyn FnMut(AcfTrainEvent) + Send),
) -> Result<AcfTrained, AcfTrainError> {
    let t_run = Instant::now();
    params.validate()?;
    check_data(positives, negatives, params)?;
    let mut p = params.clone();
    let g = p.geometry.clone();
    let d = p.n_features();
    let mut rng = SplitMix64::new(p.seed);

    // Positives: at most nPos windows (a random subset), each with its mirror image.
    let t0 = Instant::now();
    let chosen: Vec<usize> = match p.n_pos {
        Some(n) if n < positives.len() => rand_sample(&mut rng, positives.len(), n),
        _ => (0..positives.len()).collect(),
    };
    let flipped: Vec<Option<RgbImage>> = chosen
        .par_iter()
        .map(|&i| p.flip.then(|| flip_horizontal(&positives[i])))
        .collect();
    let (lambdas, estimated, x1c, n1) = {
        let mut windows: Vec<(usize, &RgbImage)> = Vec::with_capacity(chosen.len() * 2);
        for (&i, f) in chosen.iter().zip(&flipped) {
            windows.push((i, &positives[i]));
            if let Some(f) = f {
                windows.push((i, f));
            }
        }
        let views: Vec<RgbView<'_>> = windows
            .iter()
            .map(|(_, w)| shrink_crop(w, g.shrink))
            .collect();
        let (lambdas, estimated) = match p.pyramid.lambdas {
            Some(l) => (l, false),
            None => (chns_scaling(&views, &p.pyramid.chns)?, true),
        };
        p.pyramid.lambdas = Some(lambdas);
        let n1 = views.len();
        let mut x1 = vec![0f32; n1 * d];
        x1.par_chunks_mut(d)
            .zip(views.par_iter().zip(windows.par_iter()))
            .map_init(FeatScratch::default, |s, (out, (v, (i, _)))| {
                s.features(v, &g, &p.pyramid, out)
                    .map_err(|message| AcfTrainError::Positive { index: *i, message })
            })
            .collect::<Result<(), _>>()?;
        (lambdas, estimated, column_major(&x1, d), n1)
    };
    drop(flipped);
    progress(AcfTrainEvent::Positives {
        windows: n1,
        seconds: t0.elapsed().as_secs_f64(),
    });
    progress(AcfTrainEvent::Lambdas { lambdas, estimated });

    let channels = p.pyramid.chns.n_channels();
    let cfg = BoostedConfig {
        nms_overlap: p.nms_overlap,
        cpu: p.cpu,
        ..BoostedConfig::default()
    };
    let mut detector: Option<AcfDetector> = None;
    let mut clf = AdaBoostModel::default();
    let mut x0p: Vec<f32> = Vec::new();
    let mut stages = Vec::with_capacity(p.n_weak.len());
    for (stage, &n_weak) in p.n_weak.clone().iter().enumerate() {
        let t_stage = Instant::now();
        progress(AcfTrainEvent::StageStarted {
            stage,
            trees: n_weak,
        });
        // Sample (stage 0) or mine (later stages) negatives.
        let mine_pyramid = detector.as_ref().map(|det| match p.mine_min_height {
            Some(h) => det.pyramid_for_min_height(h),
            None => det.pyramid.clone(),
        });
        let src = match (&detector, &mine_pyramid) {
            (Some(detector), Some(pyramid)) => Source::Mine {
                detector,
                pyramid,
                cfg: &cfg,
            },
            _ => Source::Grid,
        };
        let sampled = sample_negatives(stage, negatives, &src, &p, &mut rng, progress)?;
        let new = sampled.rows.len() / d;
        // Accumulate with the previous stages' negatives up to max(nNeg, nAccNeg).
        let x0 = if stage > 0 {
            let n0 = x0p.len() / d;
            let room = p.n_neg.max(p.n_acc_neg) as i64 - new as i64;
            if n0 > 0 && room > 0 {
                let old = if n0 as i64 > room {
                    gather(&x0p, d, &rand_sample(&mut rng, n0, room as usize))
                } else {
                    std::mem::take(&mut x0p)
                };
                let mut v = old;
                v.extend_from_slice(&sampled.rows);
                v
            } else {
                sampled.rows
            }
        } else {
            sampled.rows
        };
        let n0 = x0.len() / d;
        if n0 == 0 {
            return Err(AcfTrainError::Data(format!(
                "stage {stage}: no negative window (every candidate overlaps a box to avoid, \
                 or the detector finds nothing)"
            )));
        }
        progress(AcfTrainEvent::Negatives {
            stage,
            new,
            total: n0,
        });
        let sampling_seconds = t_stage.elapsed().as_secs_f64();

        // Boost the stage's trees.
        let t_boost = Instant::now();
        let x0c = column_major(&x0, d);
        x0p = x0;
        let bp = AdaBoostParams {
            tree: TreeParams {
                seed: rng.next_u64(),
                ..p.tree.clone()
            },
            n_weak,
            discrete: p.discrete,
        };
        let trained = ada_boost_train(&Samples::f32(&x0c, n0, d), &Samples::f32(&x1c, n1, d), &bp)?;
        drop(x0c);
        let fp = trained.h0.iter().filter(|&&h| h > 0.0).count();
        let fneg = trained.h1.iter().filter(|&&h| h < 0.0).count();
        clf = trained.model;
        for h in &mut clf.hs {
            *h += p.casc_cal;
        }
        let model = BoostedModel::new(
            g.clone(),
            channels,
            p.casc_thr,
            p.pyramid.pad,
            TreeArrays {
                nodes: clf.nodes,
                fids: clf.fids.clone(),
                thrs: clf.thrs.clone(),
                child: clf.child.clone(),
                hs: clf.hs.clone(),
                tree_depth: clf.tree_depth,
            },
        )?;
        detector = Some(AcfDetector {
            model,
            pyramid: p.pyramid.clone(),
            nms_overlap: p.nms_overlap,
        });
        let boosting_seconds = t_boost.elapsed().as_secs_f64();
        let summary = StageSummary {
            stage,
            trees: n_weak,
            positives: n1,
            negatives: n0,
            new_negatives: new,
            images: sampled.images,
            false_positives: (stage > 0).then_some(sampled.false_positives),
            cascade_windows: (stage > 0).then_some(sampled.cascade_windows),
            train_fp: fp as f64 / n0 as f64,
            train_fn: fneg as f64 / n1 as f64,
            train_error: (fp + fneg) as f64 / (n0 + n1) as f64,
            sampling_seconds,
            boosting_seconds,
            seconds: t_stage.elapsed().as_secs_f64(),
        };
        progress(AcfTrainEvent::StageDone(summary.clone()));
        stages.push(summary);
    }
    let detector = detector.ok_or_else(|| AcfTrainError::Params("no stage".into()))?;
    Ok(AcfTrained {
        detector,
        clf,
        opts: p,
        stages,
        positives: n1,
        seconds: t_run.elapsed().as_secs_f64(),
    })
}

/// The false positives `detector` reports on each negative image with pyramid `pyramid`
/// (boxes after NMS, above its cascade threshold, not overlapping a box to avoid by IoU
/// `avoid_overlap` or more), in parallel.
pub fn false_positives(
    detector: &AcfDetector,
    pyramid: &PyramidParams,
    negatives: &[NegImage],
    avoid_overlap: f32,
) -> Result<Vec<usize>, AcfTrainError> {
    let cfg = BoostedConfig {
        nms_overlap: detector.nms_overlap,
        ..BoostedConfig::default()
    };
    negatives
        .par_iter()
        .enumerate()
        .map_init(
            || (BoostedDetector::new(), Vec::new()),
            |(det, dets), (i, neg)| {
                det.detect_with(&neg.image.view(), &detector.model, pyramid, &cfg, dets)
                    .map_err(|source| AcfTrainError::Negative { index: i, source })?;
                Ok(dets
                    .iter()
                    .filter(|d| {
                        clear_of(
                            &[d.x, d.y, d.w, d.h].map(f64::from),
                            &neg.avoid,
                            avoid_overlap,
                        )
                    })
                    .count())
            },
        )
        .collect()
}

/// A number for JSON: integers without a fraction, others as the shortest text that reads
/// back as the same `f64` (an `f32` widened to `f64` reads back exactly), `null` if not
/// finite.
fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".into()
    }
}

/// A `{shape, dtype, order, data}` array object.
fn array<T: Copy>(
    out: &mut String,
    shape: [usize; 2],
    dtype: &str,
    data: &[T],
    f: impl Fn(T) -> f64,
) {
    let _ = write!(
        out,
        "{{\"shape\": [{}, {}], \"dtype\": \"{dtype}\", \"order\": \"F\", \"data\": [",
        shape[0], shape[1]
    );
    for (i, &v) in data.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str(&num(f(v)));
    }
    out.push_str("]}");
}

/// The trained detector in the toolbox's JSON export (`shared/golden/acf-detect/README.md`):
/// `clf` (`fids` 0-based, `thrs`, `child` 1-based, `hs` with `cascCal`, `weights`, `depth`
/// as nodes x trees arrays, `errs`, `losses`, `treeDepth`), `opts` (the geometry, cascade,
/// NMS, `pPyramid` with the lambdas used, and the training options) and `info` (the channel
/// types). [`placed_detector::boosted::acf_detector_from_json`] reads it back to the same
/// model and pyramid.
pub fn to_acf_json(t: &AcfTrained) -> String {
    let c = &t.clf;
    let o = &t.opts;
    let pp = &t.detector.pyramid;
    let g = &o.geometry;
    let shape = [c.nodes, c.n_trees];
    let mut s = String::with_capacity(64 * c.fids.len() + 4096);
    s.push_str("{\"clf\": {\"fids\": ");
    array(&mut s, shape, "uint32", &c.fids, f64::from);
    s.push_str(", \"thrs\": ");
    array(&mut s, shape, "single", &c.thrs, f64::from);
    s.push_str(", \"child\": ");
    array(&mut s, shape, "uint32", &c.child, f64::from);
    s.push_str(", \"hs\": ");
    array(&mut s, shape, "single", &c.hs, f64::from);
    s.push_str(", \"weights\": ");
    array(&mut s, shape, "single", &c.weights, f64::from);
    s.push_str(", \"depth\": ");
    array(&mut s, shape, "uint32", &c.depth, f64::from);
    s.push_str(", \"errs\": ");
    array(&mut s, [1, c.errs.len()], "double", &c.errs, f64::from);
    s.push_str(", \"losses\": ");
    array(&mut s, [1, c.losses.len()], "double", &c.losses, f64::from);
    let _ = write!(s, ", \"treeDepth\": {}}}", c.tree_depth);
    let lambdas = pp.lambdas.unwrap_or([0.0; 3]);
    let ch = &pp.chns;
    let list = |v: &[usize]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = write!(
        s,
        ", \"opts\": {{\"modelDs\": [{}, {}], \"modelDsPad\": [{}, {}], \"stride\": {}, \
         \"cascThr\": {}, \"cascCal\": {}, \"shrink\": {}, \
         \"pNms\": {{\"type\": \"maxg\", \"overlap\": {}, \"ovrDnm\": \"min\"}}, \
         \"pPyramid\": {{\"pChns\": {{\"shrink\": {}, \
         \"pColor\": {{\"enabled\": 1, \"smooth\": {}, \"colorSpace\": \"luv\"}}, \
         \"pGradMag\": {{\"enabled\": 1, \"colorChn\": 0, \"normRad\": {}, \"normConst\": {}, \"full\": 0}}, \
         \"pGradHist\": {{\"enabled\": 1, \"binSize\": [], \"nOrients\": {}, \"softBin\": 0, \"useHog\": 0, \"clipHog\": 0.2}}, \
         \"pCustom\": [], \"complete\": 1}}, \
         \"nPerOct\": {}, \"nOctUp\": {}, \"nApprox\": {}, \"lambdas\": [{}, {}, {}], \
         \"pad\": [{}, {}], \"minDs\": [{}, {}], \"smooth\": {}, \"concat\": 1, \"complete\": 1}}, \
         \"nWeak\": [{}], \
         \"pBoost\": {{\"pTree\": {{\"nBins\": {}, \"maxDepth\": {}, \"minWeight\": {}, \"fracFtrs\": {}}}, \
         \"nWeak\": {}, \"discrete\": {}}}, \
         \"seed\": {}, \"nPos\": {}, \"nNeg\": {}, \"nPerNeg\": {}, \"nAccNeg\": {}, \
         \"pJitter\": {{\"flip\": {}}}}}",
        num(g.object_h),
        num(g.object_w),
        num(g.window_h),
        num(g.window_w),
        g.stride,
        num(f64::from(o.casc_thr)),
        num(f64::from(o.casc_cal)),
        g.shrink,
        num(f64::from(t.detector.nms_overlap)),
        ch.shrink,
        num(f64::from(ch.color_smooth)),
        ch.norm_rad,
        num(f64::from(ch.norm_const)),
        ch.n_orients,
        pp.n_per_oct,
        pp.n_oct_up,
        pp.n_approx,
        num(f64::from(lambdas[0])),
        num(f64::from(lambdas[1])),
        num(f64::from(lambdas[2])),
        pp.pad[0],
        pp.pad[1],
        pp.min_ds[0],
        pp.min_ds[1],
        num(f64::from(pp.smooth)),
        list(&o.n_weak),
        o.tree.n_bins,
        o.tree.max_depth,
        num(o.tree.min_weight),
        num(o.tree.frac_ftrs),
        o.n_weak.last().copied().unwrap_or(0),
        u8::from(o.discrete),
        o.seed,
        o.n_pos.map_or("null".to_string(), |n| n.to_string()),
        o.n_neg,
        o.n_per_neg,
        o.n_acc_neg,
        u8::from(o.flip),
    );
    let _ = write!(
        s,
        ", \"info\": [{{\"name\": \"color channels\", \"nChns\": 3, \"padWith\": \"replicate\"}}, \
         {{\"name\": \"gradient magnitude\", \"nChns\": 1, \"padWith\": 0}}, \
         {{\"name\": \"gradient histogram\", \"nChns\": {}, \"padWith\": 0}}]}}",
        ch.n_orients
    );
    s
}

/// Writes [`to_acf_json`] to `path`.
pub fn write_acf_json(t: &AcfTrained, path: &Path) -> Result<(), AcfTrainError> {
    std::fs::write(path, to_acf_json(t)).map_err(|e| AcfTrainError::Io {
        path: path.to_path_buf(),
        message: format!("cannot write: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use placed_detector::boosted::BoostedModel;

    fn pattern(w: usize, h: usize, seed: u64) -> RgbImage {
        let mut r = SplitMix64::new(seed);
        let data = (0..w * h * 3)
            .map(|i| {
                let (x, y) = ((i / 3) % w, (i / 3) / w);
                let base = if (x / 9 + y / 13) % 2 == 0 { 60 } else { 190 };
                (base + r.below(40) as usize + x % 5) as u8
            })
            .collect();
        RgbImage::from_raw(w, h, data).unwrap()
    }

    #[test]
    fn flip_mirrors_columns_and_twice_is_identity() {
        let img = pattern(7, 3, 1);
        let f = flip_horizontal(&img);
        for y in 0..3 {
            for x in 0..7 {
                let (a, b) = ((y * 7 + x) * 3, (y * 7 + 6 - x) * 3);
                assert_eq!(img.data[a..a + 3], f.data[b..b + 3]);
            }
        }
        assert_ne!(f, img);
        assert_eq!(flip_horizontal(&f), img);
        // The mirrored window's colour and magnitude channels are the original's, mirrored
        // (cells are symmetric about the window's centre).
        let g = ModelGeometry::inria();
        let p = PyramidParams::for_model(&g);
        let win = pattern(96, 160, 2);
        let a = window_features(&win.view(), &g, &p).unwrap();
        let b = window_features(&flip_horizontal(&win).view(), &g, &p).unwrap();
        let (bh, bw) = (g.cells_h(), g.cells_w());
        let mut worst = 0f32;
        for c in 0..4 {
            for x in 0..bw {
                for y in 0..bh {
                    let (u, v) = (a[y + bh * (x + bw * c)], b[y + bh * (bw - 1 - x + bw * c)]);
                    worst = worst.max((u - v).abs() / u.abs().max(1e-3));
                }
            }
        }
        assert!(worst < 1e-4, "relative difference {worst}");
        assert_ne!(a, b);
    }

    /// A model of one depth-2 tree per feature `f`, reaching the leaf worth 1 iff the value
    /// it reads equals `want[f]` exactly (root: `v < next_up(want)`, then `v >= want`).
    fn equality_model(want: &[f32], g: &ModelGeometry, channels: usize) -> BoostedModel {
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..Default::default()
        };
        for (f, &v) in want.iter().enumerate() {
            let f = f as u32;
            t.fids.extend([f, f, f, 0, 0, 0, 0]);
            t.thrs.extend([v.next_up(), v, v, 0.0, 0.0, 0.0, 0.0]);
            t.child.extend([2, 4, 6, 0, 0, 0, 0]);
            t.hs.extend([0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        }
        let mut m = BoostedModel::new(g.clone(), channels, -1.0, [16, 12], t).unwrap();
        m.set_casc_thr(f32::NEG_INFINITY).unwrap();
        m
    }

    #[test]
    fn model_order_matches_the_scorers_layout() {
        let g = ModelGeometry::inria();
        let p = PyramidParams::for_model(&g);
        let (bw, bh, nc) = (g.cells_w(), g.cells_h(), 10);
        let n = bw * bh * nc;
        // Distinct values: every misplaced feature would show.
        let canon: Vec<f32> = (0..n).map(|i| i as f32 * 0.5 + 1.0).collect();
        let mut ours = vec![0f32; n];
        to_model_order(&canon, bw, bh, &mut ours);
        let m = equality_model(&ours, &g, nc);
        // The canonical vector is a window-sized map: stride cells_w, plane cells_w * cells_h.
        let layout = m.layout(bw, bw * bh).unwrap();
        assert_eq!(layout.score_at(&canon, 0), Some(n as f32));
        assert_eq!(window_score(&m, &ours).unwrap(), n as f32);
        // A window placed inside a larger map reads the same cells.
        let (mw, mh) = (bw + 5, bh + 3);
        let mut map = FeatureMap::zeros(mw, mh, nc);
        for c in 0..nc {
            for y in 0..bh {
                for x in 0..bw {
                    map.as_mut_slice()[c * mw * mh + (y + 2) * mw + x + 4] =
                        canon[(c * bh + y) * bw + x];
                }
            }
        }
        let layout = m.layout(map.stride(), map.plane_len()).unwrap();
        assert_eq!(layout.score_at(map.as_slice(), 2 * mw + 4), Some(n as f32));
        // Real features of a window: the trainer's vector through the layout, read from the
        // engine's own crop.
        let win = pattern(96, 160, 3);
        let x = window_features(&win.view(), &g, &p).unwrap();
        let mut canon = vec![0f32; n];
        crop_features(
            &win.view(),
            &g,
            &p,
            &mut ChnsWorkspace::new(),
            &mut FeatureMap::new(),
            &mut canon,
        )
        .unwrap();
        let m = equality_model(&x, &g, nc);
        let layout = m.layout(bw, bw * bh).unwrap();
        assert_eq!(layout.score_at(&canon, 0), Some(n as f32));
        assert!(window_score(&m, &x[1..]).is_err());
    }

    #[test]
    fn grid_follows_sample_wins1() {
        // 1280x800, 25 windows: ny = ceil(3.95) = 4, nx = ceil(6.32) = 7, 28 boxes, first 25.
        let b = grid_boxes(1280, 800, 41.0, 100.0, 25);
        assert_eq!(b.len(), 25);
        assert_eq!(b[0], [1.0, 1.0, 41.0, 100.0]);
        assert_eq!(b[3], [1.0, 700.0, 41.0, 100.0]);
        assert_eq!(b[4][0], 1.0 + (1239.0 - 1.0) / 6.0);
        assert_eq!(b[24], [1239.0, 1.0, 41.0, 100.0]);
        assert_eq!(linspace(1.0, 5.0, 1), vec![5.0]);
        assert_eq!(linspace(1.0, 5.0, 5), vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn crops_grow_about_the_centre_with_replicated_borders() {
        let g = ModelGeometry::inria();
        let big = AcfTrainParams::default().big_window();
        assert_eq!(big, [192, 128]);
        let img = pattern(300, 400, 4);
        // An object box exactly modelDs: the crop is modelDsBig with no resampling, rows
        // from round(y - d/2 - .5) (1-based).
        // (x, y) = (101.2, 151.3) grown by 87 x 92 pixels: 1-based first column round(101.2 -
        // 43.5 - .5) = 57, first row round(151.3 - 46 - .5) = 105.
        let bb = [101.2, 151.3, 41.0, 100.0];
        let w = crop_window(&img, &bb, &g, big);
        assert_eq!((w.width, w.height), (128, 192));
        let (y0, x0) = (104, 56);
        for (j, i) in [(0, 0), (191, 127), (50, 60)] {
            let a = ((y0 + j) * 300 + x0 + i) * 3;
            let b = (j * 128 + i) * 3;
            assert_eq!(img.data[a..a + 3], w.data[b..b + 3], "pixel {j},{i}");
        }
        // Off the image's top-left corner: the first pixel is replicated.
        let w = crop_window(&img, &[1.0, 1.0, 41.0, 100.0], &g, big);
        assert_eq!(w.data[..3], img.data[..3]);
        assert_eq!(
            w.data[(10 * 128 + 10) * 3..(10 * 128 + 10) * 3 + 3],
            img.data[..3]
        );
        // A larger box is resampled to modelDsBig.
        let w = crop_window(&img, &[50.0, 60.0, 82.0, 200.0], &g, big);
        assert_eq!((w.width, w.height), (128, 192));
        // Overlap with boxes to avoid.
        assert!(clear_of(&bb, &[[0.0, 0.0, 10.0, 10.0]], 0.1));
        assert!(!clear_of(&bb, &[[101.0, 151.0, 41.0, 100.0]], 0.1));
        assert!(clear_of(&bb, &[[101.0, 151.0, 41.0, 100.0]], 1.0));
    }

    #[test]
    fn lambdas_fit_the_power_law_of_channel_means() {
        // Noise-free blocks with sharp edges: shrinking keeps the edges' contrast and packs
        // more of them into each pixel, so gradient means grow as the scale falls (lambda >
        // 0, as for natural images); pixel noise averages away instead (lambda < 0).
        let blocks = |w: usize, h: usize, k: usize| {
            let data = (0..w * h * 3)
                .map(|i| {
                    let (x, y, c) = ((i / 3) % w, (i / 3) / w, i % 3);
                    if (x / (7 + k) + y / (11 + k)).is_multiple_of(2) {
                        40 + 20 * c as u8
                    } else {
                        200 - 30 * c as u8
                    }
                })
                .collect();
            RgbImage::from_raw(w, h, data).unwrap()
        };
        let imgs: Vec<RgbImage> = (0..6).map(|k| blocks(96, 160, k)).collect();
        let views: Vec<RgbView<'_>> = imgs.iter().map(|i| i.view()).collect();
        let l = chns_scaling(&views, &ChnsParams::default()).unwrap();
        // Colour means do not change with scale; the histograms sum to the magnitude, so
        // both follow the same law.
        assert!(l[0].abs() < 0.01, "{l:?}");
        assert!(l[1] > 0.02 && (l[1] - l[2]).abs() < 2e-3, "{l:?}");
        assert_eq!(l, chns_scaling(&views, &ChnsParams::default()).unwrap());
        let noisy: Vec<RgbImage> = (0..6).map(|k| pattern(96, 160, 10 + k)).collect();
        let views: Vec<RgbView<'_>> = noisy.iter().map(|i| i.view()).collect();
        let n = chns_scaling(&views, &ChnsParams::default()).unwrap();
        assert!(n[1] < l[1], "{n:?} {l:?}");
        let tiny = pattern(10, 10, 1);
        assert!(chns_scaling(&[tiny.view()], &ChnsParams::default()).is_err());
        assert!(chns_scaling(&[], &ChnsParams::default()).is_err());
    }

    #[test]
    fn params_are_checked() {
        assert!(AcfTrainParams::default().validate().is_ok());
        assert!(AcfTrainParams::inria().validate().is_ok());
        for bad in [
            AcfTrainParams {
                n_weak: vec![],
                ..AcfTrainParams::default()
            },
            AcfTrainParams {
                n_weak: vec![32, 32],
                ..AcfTrainParams::default()
            },
            AcfTrainParams {
                n_weak: vec![0, 8],
                ..AcfTrainParams::default()
            },
            AcfTrainParams {
                n_neg: 0,
                ..AcfTrainParams::default()
            },
            AcfTrainParams {
                casc_thr: f32::NAN,
                ..AcfTrainParams::default()
            },
        ] {
            assert!(matches!(bad.validate(), Err(AcfTrainError::Params(_))));
        }
        let mut deep = AcfTrainParams::default();
        deep.tree.max_depth = MAX_TREE_DEPTH + 1;
        assert!(deep.validate().is_err());
    }
}
