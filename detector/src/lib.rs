//! The `placed` detector engine: Aggregate Channel Features (Dollar et al., PAMI 2014), the fast
//! feature pyramid, a sliding-window linear scorer and greedy non-maximum suppression.
//!
//! # What this crate owns
//! Pure compute, shared by the trainer, the evaluator and the daemon so that a model scores the
//! same offline as on the robot:
//! - [`chns`]: the ten ACF channels (LUV, gradient magnitude, six orientation histograms) exactly
//!   as Dollar's toolbox computes them with its defaults (`chnsCompute.m`), one call per image;
//!   its stage primitives (colour conversion, triangle filter, gradients, histograms,
//!   resampling), each with an explicit-[`CpuLevel`] twin, are in [`stages`];
//! - [`pyramid`]: the fast feature pyramid (`chnsPyramid.m`): real channels once per octave,
//!   power-law approximation in between, padding and smoothing;
//! - [`score`]: a linear model over a window of cells in a packed layout, with a scalar reference
//!   and SIMD kernels chosen at run time ([`cpu::CpuLevel`]);
//! - [`nms`]: greedy NMS by score with intersection over the smaller area (`bbNms.m`, `maxg`);
//! - [`detect`]: the whole frame (pyramid, scoring, box mapping, NMS) into reusable buffers that
//!   allocate nothing per frame once sized;
//! - [`boosted`]: the second model kind, Dollar's boosted tree ensemble (`adaBoostTrain`'s
//!   depth-2 trees) with its soft cascade (`acfDetect`), over the same channels and pyramid;
//! - [`image`]: decoding an image file into the engine's RGB input, the only I/O here.
//!
//! # What it does not own
//! Training (the `placed-trainer` crate), evaluation (`placed-eval`), model files and banks
//! (`placed-model-bank`), IPC (`placed-client`, the daemon). The scorer does not care how
//! weights arrive: it takes a [`score::PackedModel`] built from plain `f32`s.
#![deny(missing_docs)]

pub mod boosted;
pub mod cascade;
mod channels;
pub mod cpu;
pub mod detect;
pub mod features;
pub mod image;
pub mod model;
pub mod nms;
pub mod params;
pub mod pyramid;
pub mod score;

/// Channels of one image ([`chns_compute`](chns::chns_compute) into a
/// [`ChnsWorkspace`](chns::ChnsWorkspace)), as Dollar's toolbox computes them with its defaults
/// (`chnsCompute.m`). The stages it runs are in [`stages`].
pub mod chns {
    pub use crate::channels::{ChnsError, ChnsWorkspace, chns_compute};
}

/// The channel stages one by one, for golden comparisons, SIMD twin tests and stage
/// benchmarks: what [`chns::chns_compute`] and the pyramid call. Each `x_at` takes an explicit
/// [`CpuLevel`] (the scalar twin at [`CpuLevel::Scalar`]); `x` uses the detected level.
pub mod stages {
    pub use crate::channels::{
        Resampler, compute_channels, compute_channels_planes, conv_tri, conv_tri_at,
        conv_tri_strided, grad_hist, grad_hist_at, grad_mag_norm, gradient_mag, gradient_mag_at,
        reflect, rgb_to_luv, rgb_to_luv_at,
    };
}

pub use cpu::CpuLevel;
pub use features::{FeatureMap, FeatureView};
