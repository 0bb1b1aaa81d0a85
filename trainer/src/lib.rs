//! Training for `placed`: the models the detector scores with.
//!
//! # What this crate owns
//! - [`svm`]: the linear SVM solver, LIBLINEAR's dual coordinate descent for the L2-regularised
//!   hinge and squared-hinge losses (`-s 3`, `-s 1`) over dense `f32` features, with per-class
//!   costs, a regularised bias feature, shrinking, LIBLINEAR's stopping rule, and warm starts
//!   from dual variables or from a neighbouring model's weights. Checked against LIBLINEAR's
//!   own solutions (`shared/golden/liblinear/`).
//! - [`kernels`]: the solver's inner loops (portable and AVX2 + FMA, chosen at run time).
//! - [`synth`]: synthetic ACF-like training sets for tests and benchmarks.
//! - [`rng`]: the small seeded generator the solver shuffles with.
//!
//! - [`primal`]: a primal Newton (conjugate-gradient) solver for the squared hinge, as LIBLINEAR's
//!   `-s 2`: converges at C = 100 where dual coordinate descent needs tens of thousands of passes,
//!   and warm-starts from any weights.
//! - [`hnm`]: hard negative mining (seed windows, mining rounds, a capped pool, warm starts).
//! - [`cascade`]: calibrating a model's early-rejection thresholds on its positives.
//! - [`places`]: place definitions (time, GIST, mutual information) and the N nearest frames.
//! - [`trainset`]: training sets: positives cropped with the INRIA framing (jittered copies,
//!   mirror images), negative images with their people avoided, lambdas estimated from images.
//! - [`build`]: bank building: one place model per map frame of a lap, resumable and
//!   shardable, the lap's mining pyramids shared between the places that contain them, and
//!   the merge of shards into a bank.
//!
//! This crate owns fitting models and building banks from them.
//!
//! # What it does not own
//! Features (ACF channels, the pyramid, window layout: `placed-detector`), evaluation (AP, miss
//! rate: `placed-eval`), file formats (model files and banks: `placed-model-bank`; route
//! recordings: `placed-dataset`), the command line and its progress display (`placectl`). The
//! solver takes a plain row-major `f32` matrix and returns plain `f32` weights; it does not know
//! what a feature means.
#![deny(missing_docs)]

pub mod acf_train;
pub mod adaboost;
pub mod build;
pub mod cascade;
pub mod gist;
pub mod hnm;
pub mod kernels;
pub mod places;
pub mod primal;
pub mod rng;
pub mod svm;
pub mod synth;
pub mod trainset;
pub mod tree;

pub use acf_train::{AcfTrainError, AcfTrainEvent, AcfTrainParams, AcfTrained, acf_train};
pub use kernels::Kernels;
pub use svm::{
    Loss, Problem, SvmError, SvmModel, SvmParams, WarmStart, accuracy, balanced_class_weights,
    primal_objective, train,
};
