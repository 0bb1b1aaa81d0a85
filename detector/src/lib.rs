//! The `placed` detector engine: Aggregate Channel Features (Dollar et al., PAMI 2014), the fast
//! feature pyramid, a sliding-window linear scorer and greedy non-maximum suppression.
//!
//! # What this crate owns
//! Pure compute, shared by the trainer, the evaluator and the daemon so that a model scores the
//! same offline as on the robot:
//! - [`chns`]: the ten ACF channels (LUV, gradient magnitude, six orientation histograms) exactly
//!   as Dollar's toolbox computes them with its defaults (`chnsCompute.m`);
//! - [`pyramid`]: the fast feature pyramid (`chnsPyramid.m`): real channels once per octave,
//!   power-law approximation in between, padding and smoothing;
//! - [`score`]: a linear model over a window of cells in a packed layout, with a scalar reference
//!   and SIMD kernels chosen at run time ([`cpu::CpuLevel`]);
//! - [`nms`]: greedy NMS by score with intersection over the smaller area (`bbNms.m`, `maxg`);
//! - [`detect`]: the whole frame (pyramid, scoring, box mapping, NMS) into reusable buffers that
//!   allocate nothing per frame once sized;
//! - [`image`]: decoding an image file into the engine's RGB input, the only I/O here.
//!
//! # What it does not own
//! Training (the `placed-trainer` crate), evaluation (`placed-eval`), model files and banks
//! (`placed-model-bank`), IPC (`placed-client`, the daemon). The scorer does not care how
//! weights arrive: it takes a [`score::PackedModel`] built from plain `f32`s.
#![deny(missing_docs)]

pub mod boosted;
pub mod cascade;
pub mod chns;
pub mod cpu;
pub mod detect;
pub mod features;
pub mod image;
pub mod nms;
pub mod params;
pub mod pyramid;
pub mod score;

pub use cpu::CpuLevel;
pub use features::{FeatureMap, FeatureView};
