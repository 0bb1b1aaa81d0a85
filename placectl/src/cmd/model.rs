//! `placectl model M`: what a model file holds; `placectl model import-acf`: a detector trained
//! with Dollar's toolbox, exported to JSON, as a model file.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use placed_detector::boosted::acf_detector_from_json;
use placed_model_bank::{AnyModelFile, BoostedFile, ModelFile};
use std::path::{Path, PathBuf};

/// Arguments of `placectl model`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ModelArgs {
    /// The model file to describe (kind, window, trees or weights, cascade, provenance).
    #[arg(required = true)]
    pub model: Option<PathBuf>,
    /// Or an action.
    #[command(subcommand)]
    pub action: Option<ModelAction>,
}

/// `placectl model` actions.
#[derive(Subcommand, Debug)]
pub enum ModelAction {
    /// Import a toolbox ACF detector exported to JSON (docs/boosted.md says how to export
    /// one from MATLAB or Octave) as a boosted model file.
    ImportAcf(ImportArgs),
}

/// Arguments of `placectl model import-acf`.
#[derive(Args, Debug)]
pub struct ImportArgs {
    /// The detector as JSON (`clf` and `opts` of the toolbox's `detector` struct).
    pub json: PathBuf,
    /// The model file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(a: &ModelArgs) -> Result<()> {
    match (&a.action, &a.model) {
        (Some(ModelAction::ImportAcf(i)), _) => import(i),
        (None, Some(m)) => describe(m),
        (None, None) => anyhow::bail!("give a model file, or `import-acf`"),
    }
}

fn import(a: &ImportArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.json)
        .with_context(|| format!("reading {}", a.json.display()))?;
    let detector =
        acf_detector_from_json(&text).with_context(|| format!("importing {}", a.json.display()))?;
    let name = a
        .json
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let meta = [
        (
            "source".to_string(),
            "Dollar toolbox detector (JSON)".to_string(),
        ),
        ("imported_from".to_string(), name),
    ]
    .into();
    let m = detector.model.clone();
    BoostedFile { detector, meta }
        .write(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "{} trees of depth {} over a {}x{} window -> {}",
        m.n_trees(),
        m.max_depth(),
        m.geometry().window_w,
        m.geometry().window_h,
        a.out.display()
    );
    Ok(())
}

/// Prints the model's kind, geometry, content and metadata as JSON.
fn describe(path: &Path) -> Result<()> {
    let any =
        AnyModelFile::read(path).with_context(|| format!("reading model {}", path.display()))?;
    let v = match &any {
        AnyModelFile::Linear(m) => linear_json(m),
        AnyModelFile::Boosted(b) => boosted_json(b),
    };
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

fn linear_json(m: &ModelFile) -> serde_json::Value {
    let g = &m.geometry;
    let norm = m
        .weights
        .iter()
        .map(|w| (*w as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    serde_json::json!({
        "kind": "linear",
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
    })
}

fn boosted_json(b: &BoostedFile) -> serde_json::Value {
    let m = &b.detector.model;
    let g = m.geometry();
    let p = &b.detector.pyramid;
    serde_json::json!({
        "kind": "boosted",
        "trees": m.n_trees(),
        "nodes_per_tree": m.trees().nodes,
        "depth": m.max_depth(),
        "full_depth2": m.is_full_depth2(),
        "window_px": [g.window_w, g.window_h],
        "object_px": [g.object_w, g.object_h],
        "cells": [g.cells_w(), g.cells_h()],
        "channels": m.channels(),
        "shrink": g.shrink,
        "stride": g.stride,
        "pad": m.pad(),
        "cascade": { "kind": "soft", "casc_thr": m.casc_thr() },
        "pyramid": {
            "n_per_oct": p.n_per_oct,
            "n_oct_up": p.n_oct_up,
            "n_approx": p.n_approx,
            "lambdas": p.lambdas,
            "min_ds": p.min_ds,
            "smooth": p.smooth,
        },
        "nms_overlap": b.detector.nms_overlap,
        "meta": b.meta,
    })
}
