//! `placectl model info M`: what a model file holds.

use anyhow::{Context, Result};
use clap::Args;
use placed_model_bank::ModelFile;
use std::path::PathBuf;

/// Arguments of `placectl model`.
#[derive(Args, Debug)]
pub struct ModelArgs {
    /// The model file.
    pub model: PathBuf,
}

/// Prints the model's geometry, lambdas and metadata as JSON.
pub fn run(a: &ModelArgs) -> Result<()> {
    let m = ModelFile::read(&a.model)
        .with_context(|| format!("reading model {}", a.model.display()))?;
    let g = &m.geometry;
    let norm = m
        .weights
        .iter()
        .map(|w| (*w as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    let v = serde_json::json!({
        "window_px": [g.window_w, g.window_h],
        "object_px": [g.object_w, g.object_h],
        "cells": [g.cells_w(), g.cells_h()],
        "channels": m.channels,
        "shrink": g.shrink,
        "stride": g.stride,
        "lambdas": m.lambdas,
        "bias": m.bias,
        "n_weights": m.weights.len(),
        "weight_l2_norm": norm,
        "cascade": m.cascade,
        "meta": m.meta,
    });
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}
