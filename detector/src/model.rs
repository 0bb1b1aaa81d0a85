//! One model of either kind, and one engine that runs it: a linear model ([`Model`], packed
//! weights for the dense scorer) or a boosted tree ensemble with its pyramid options
//! ([`AcfDetector`], the soft cascade). Callers that serve both kinds (the daemon's LRU,
//! `placectl detect`, the experiments) hold an [`AnyModel`] and an [`AnyDetector`] and need
//! not know which kind they run.
//!
//! [`AnyDetector`] keeps the buffers of both engines; only the kind in use ever sizes them, so
//! a stream of one kind holds one pyramid. Like the engines it wraps, it allocates nothing per
//! frame after the first frame of a resolution (and, for boosted models, after the first
//! frame with a model of that many trees: swapping models re-resolves the per-level tables
//! into the same buffers).
//!
//! Not here: the engines themselves ([`crate::detect`], [`crate::boosted`]) and reading models
//! from files (the model bank crate).

use crate::boosted::{AcfDetector, BoostedConfig, BoostedDetectError, BoostedDetector};
use crate::detect::{DetectError, Detector, DetectorConfig, Model, StageTimes};
use crate::image::RgbView;
use crate::nms::Detection;
use crate::params::{ModelGeometry, PyramidParams};
use crate::pyramid::Pyramid;

/// The kinds of model the engine runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// A linear sliding-window model (an SVM over ACF cells), scored densely.
    Linear,
    /// Boosted decision trees over ACF cells with a soft cascade (the toolbox's detector).
    Boosted,
}

impl ModelKind {
    /// The kind's name as the tools print and parse it: `linear` or `boosted`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Linear => "linear",
            ModelKind::Boosted => "boosted",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<ModelKind, String> {
        match s {
            "linear" => Ok(ModelKind::Linear),
            "boosted" => Ok(ModelKind::Boosted),
            _ => Err(format!("unknown model kind {s:?}: linear or boosted")),
        }
    }
}

/// A model of either kind, ready to run.
#[derive(Clone, Debug)]
pub enum AnyModel {
    /// A linear model.
    Linear(Model),
    /// A boosted model with the pyramid and NMS options it detects with.
    Boosted(AcfDetector),
}

impl From<Model> for AnyModel {
    fn from(m: Model) -> AnyModel {
        AnyModel::Linear(m)
    }
}

impl From<AcfDetector> for AnyModel {
    fn from(m: AcfDetector) -> AnyModel {
        AnyModel::Boosted(m)
    }
}

impl AnyModel {
    /// Which kind it is.
    pub fn kind(&self) -> ModelKind {
        match self {
            AnyModel::Linear(_) => ModelKind::Linear,
            AnyModel::Boosted(_) => ModelKind::Boosted,
        }
    }

    /// Window and object geometry.
    pub fn geometry(&self) -> &ModelGeometry {
        match self {
            AnyModel::Linear(m) => &m.geometry,
            AnyModel::Boosted(d) => d.model.geometry(),
        }
    }

    /// The pyramid a frame is computed with so that people of `min_height` pixels are found:
    /// for a linear model `acfTrain`'s pyramid with its lambdas, for a boosted one its stored
    /// pyramid options with enough upsampled octaves (as `acfModify` sets `nOctUp`).
    pub fn pyramid_for(&self, min_height: f64) -> PyramidParams {
        match self {
            AnyModel::Linear(m) => {
                crate::detect::detection_pyramid(&m.geometry, m.lambdas, min_height)
            }
            AnyModel::Boosted(d) => d.pyramid_for_min_height(min_height),
        }
    }
}

/// Errors from detecting in one frame with either kind.
#[derive(Debug, thiserror::Error)]
pub enum AnyDetectError {
    /// From the linear engine.
    #[error(transparent)]
    Linear(#[from] DetectError),
    /// From the boosted engine.
    #[error(transparent)]
    Boosted(#[from] BoostedDetectError),
}

/// The engine for one stream of frames and models of either kind (see the module doc).
#[derive(Debug, Default)]
pub struct AnyDetector {
    linear: Detector,
    boosted: BoostedDetector,
    last: Option<ModelKind>,
}

/// The boosted engine's settings taken from the linear engine's configuration: the same NMS
/// overlap, candidate cap and instruction set. (A boosted model keeps every window its soft
/// cascade passes: `threshold`, the cascade and the 8-bit screen are linear-only options.)
fn boosted_config(cfg: &DetectorConfig) -> BoostedConfig {
    BoostedConfig {
        nms_overlap: cfg.nms_overlap,
        max_candidates: cfg.max_candidates,
        cpu: cfg.cpu,
    }
}

impl AnyDetector {
    /// A detector with no buffers yet.
    pub fn new() -> AnyDetector {
        AnyDetector::default()
    }

    /// The pyramid of the last frame (of the kind that ran it; empty before any frame).
    pub fn pyramid(&self) -> &Pyramid {
        match self.last {
            Some(ModelKind::Boosted) => self.boosted.pyramid(),
            _ => self.linear.pyramid(),
        }
    }

    /// Bytes held by all buffers of both engines.
    pub fn capacity_bytes(&self) -> usize {
        self.linear.capacity_bytes() + self.boosted.capacity_bytes()
    }

    /// Detects objects in `img` with `model`, boxes after NMS by decreasing score into `out`
    /// (cleared first), on the pyramid [`AnyModel::pyramid_for`] gives for `cfg.min_height`.
    /// For a boosted model `StageTimes::score` is the soft cascade's time.
    pub fn detect(
        &mut self,
        img: &RgbView,
        model: &AnyModel,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<StageTimes, AnyDetectError> {
        let p = model.pyramid_for(cfg.min_height);
        self.detect_with(img, model, &p, cfg, out)
    }

    /// As [`AnyDetector::detect`] on an explicit pyramid.
    pub fn detect_with(
        &mut self,
        img: &RgbView,
        model: &AnyModel,
        p: &PyramidParams,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<StageTimes, AnyDetectError> {
        self.last = Some(model.kind());
        match model {
            AnyModel::Linear(m) => Ok(self.linear.detect_with(img, m, p, cfg, out)?),
            AnyModel::Boosted(d) => {
                let t = self
                    .boosted
                    .detect_with(img, &d.model, p, &boosted_config(cfg), out)?;
                Ok(StageTimes {
                    pyramid: t.pyramid,
                    score: t.cascade,
                    nms: t.nms,
                    candidates: t.candidates,
                    rescored: 0,
                })
            }
        }
    }

    /// Reserves every buffer for frames of `width x height` with `model` (see the engines'
    /// `warm_up`), so that the first real frame allocates nothing either.
    pub fn warm_up(
        &mut self,
        width: usize,
        height: usize,
        model: &AnyModel,
        cfg: &DetectorConfig,
        out: &mut Vec<Detection>,
    ) -> Result<(), AnyDetectError> {
        self.last = Some(model.kind());
        match model {
            AnyModel::Linear(m) => Ok(self.linear.warm_up(width, height, m, cfg, out)?),
            AnyModel::Boosted(d) => {
                let p = d.pyramid_for_min_height(cfg.min_height);
                Ok(self
                    .boosted
                    .warm_up(width, height, &d.model, &p, &boosted_config(cfg), out)?)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boosted::{BoostedModel, TreeArrays};

    /// A small full depth-2 model over the INRIA window (64x128, 10 channels).
    fn small_boosted() -> AcfDetector {
        let g = ModelGeometry::inria();
        let n = 4;
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..TreeArrays::default()
        };
        for i in 0..n {
            for k in 0..7u32 {
                let internal = k < 3;
                t.fids.push(if internal {
                    (i * 97 + k * 131) % 5120
                } else {
                    0
                });
                t.thrs
                    .push(if internal { 0.01 * (k + 1) as f32 } else { 0.0 });
                t.child.push(if internal { 2 * k + 2 } else { 0 });
                t.hs.push(if internal {
                    0.0
                } else {
                    (k as f32 - 4.5) * 0.25
                });
            }
        }
        let mut p = PyramidParams::for_model(&g);
        p.lambdas = Some([0.0, 0.11579, 0.11579]);
        AcfDetector {
            model: BoostedModel::new(g, 10, -1.0, p.pad, t).expect("valid model"),
            pyramid: p,
            nms_overlap: 0.65,
        }
    }

    #[test]
    fn kinds_parse_and_print() {
        for k in [ModelKind::Linear, ModelKind::Boosted] {
            assert_eq!(k.to_string().parse::<ModelKind>(), Ok(k));
        }
        assert!(
            "svm"
                .parse::<ModelKind>()
                .unwrap_err()
                .contains("linear or boosted")
        );
    }

    #[test]
    fn boosted_runs_as_its_own_engine_does() {
        let d = small_boosted();
        let (w, h) = (160, 200);
        let px: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect();
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        let cfg = DetectorConfig::default();
        let mut any = AnyDetector::new();
        let mut got = Vec::new();
        let model = AnyModel::from(d.clone());
        any.detect(&img, &model, &cfg, &mut got).unwrap();
        let mut direct = BoostedDetector::new();
        let mut want = Vec::new();
        let p = d.pyramid_for_min_height(cfg.min_height);
        direct
            .detect_with(&img, &d.model, &p, &BoostedConfig::default(), &mut want)
            .unwrap();
        assert!(!want.is_empty(), "the test model passes some windows");
        assert_eq!(got, want);
        assert_eq!(
            any.pyramid().levels().len(),
            direct.pyramid().levels().len()
        );
    }

    #[test]
    fn a_swapped_model_is_re_resolved() {
        let a = small_boosted();
        let mut b = a.clone();
        // The same trees with every leaf negated: a different model under the same shape.
        let mut block = a.model.trees_block();
        let len = a.model.n_nodes();
        for i in 0..len {
            let at = 16 + 12 * len + 4 * i;
            let v = f32::from_le_bytes(block[at..at + 4].try_into().unwrap());
            block[at..at + 4].copy_from_slice(&(-v).to_le_bytes());
        }
        b.model.assign_trees_block(&block).unwrap();
        let (w, h) = (160, 200);
        let px: Vec<u8> = (0..w * h * 3).map(|i| ((i * 31) % 253) as u8).collect();
        let img = RgbView::new(&px, w, h, w * 3).unwrap();
        let cfg = DetectorConfig::default();
        let mut any = AnyDetector::new();
        let (mut first, mut second, mut fresh) = (Vec::new(), Vec::new(), Vec::new());
        any.detect(&img, &AnyModel::from(a), &cfg, &mut first)
            .unwrap();
        any.detect(&img, &AnyModel::from(b.clone()), &cfg, &mut second)
            .unwrap();
        AnyDetector::new()
            .detect(&img, &AnyModel::from(b), &cfg, &mut fresh)
            .unwrap();
        assert_eq!(second, fresh, "the swap gives what a fresh detector gives");
        assert_ne!(first, second, "the two models differ on this frame");
    }
}
