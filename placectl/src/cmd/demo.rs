//! `placectl demo`: the whole offline pipeline on built-in data, no downloads.
//!
//! 1. Renders two synthetic routes (`placed-dataset`): a *training world* and the *demo route*.
//! 2. Trains a generic model by hard negative mining: positives are the people of the training
//!    world (cropped with the INRIA framing, mirrored copies included), negatives its frames
//!    with every person's box avoided.
//! 3. Detects in lap 2 of the demo route and evaluates against its ground truth (Dollar's
//!    protocol), writing detections, curves and plots.
//!
//! Place models, the bank and the daemon join this demo as their issues land.

use crate::cmd::train::{estimate_lambdas, positive_features_of};
use anyhow::{Context, Result};
use clap::Args;
use placed_dataset::Route;
use placed_dataset::synth::{SynthConfig, generate};
use placed_detector::detect::{Detector, DetectorConfig};
use placed_detector::image::RgbImage;
use placed_detector::nms::Detection;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_model_bank::ModelFile;
use placed_trainer::hnm::{HnmParams, NegImage, RoundLog, train_hnm};
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `placectl demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Where everything is written.
    #[arg(long, default_value = "placed-demo")]
    out: PathBuf,
    /// Frames per lap of each synthetic route.
    #[arg(long, default_value_t = 150)]
    frames_per_lap: usize,
    /// Most hard-negative-mining rounds.
    #[arg(long, default_value_t = 10)]
    rounds: usize,
    /// Seed of the demo route (the training world uses seed + 1000).
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Runs a small demo into `out` without printing its summary (benchmarks use its model).
pub fn run_quiet(
    out: &std::path::Path,
    frames_per_lap: usize,
    rounds: usize,
    seed: u64,
) -> Result<()> {
    let a = DemoArgs {
        out: out.to_path_buf(),
        frames_per_lap,
        rounds,
        seed,
    };
    demo(&a).map(|_| ())
}

/// Runs the demo and prints its summary.
pub fn run(a: &DemoArgs) -> Result<()> {
    let summary = demo(a)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

fn demo(a: &DemoArgs) -> Result<serde_json::Value> {
    let t_all = Instant::now();
    anyhow::ensure!(
        a.frames_per_lap >= 60,
        "--frames-per-lap must be at least 60"
    );
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let g = ModelGeometry::caltech();
    // 1. Two routes.
    let t = Instant::now();
    let world_dir = a.out.join("training-world");
    let route_dir = a.out.join("route");
    let cfg = |seed| SynthConfig {
        seed,
        frames_per_lap: a.frames_per_lap,
        ..SynthConfig::default()
    };
    generate(&cfg(a.seed + 1000), &world_dir).context("rendering the training world")?;
    let route = generate(&cfg(a.seed), &route_dir).context("rendering the demo route")?;
    let world = Route::open(&world_dir, None)?;
    eprintln!(
        "demo: rendered 2 routes x 2 laps x {} frames in {:.1}s -> {}, {}",
        a.frames_per_lap,
        t.elapsed().as_secs_f64(),
        world_dir.display(),
        route_dir.display()
    );

    // 2. The generic model.
    let t = Instant::now();
    let negs: Vec<NegImage> = world
        .frames
        .par_iter()
        .map(|f| {
            let image = RgbImage::open(&f.path)?;
            let avoid = world
                .boxes(f.frame)
                .iter()
                .map(|b| [b.x as f32, b.y as f32, b.w as f32, b.h as f32])
                .collect();
            Ok(NegImage { image, avoid })
        })
        .collect::<Result<_>>()?;
    let mut crops = Vec::new();
    for (k, f) in world.frames.iter().enumerate() {
        let boxes: Vec<[f64; 4]> = world
            .boxes(f.frame)
            .iter()
            .filter(|b| !b.ignore && b.h >= 60.0)
            .map(|b| [b.x, b.y, b.w, b.h])
            .collect();
        if !boxes.is_empty() {
            crops.push((k, boxes));
        }
    }
    let images: Vec<RgbImage> = negs.iter().step_by(10).map(|n| n.image.clone()).collect();
    let lambdas = estimate_lambdas(&images, &g);
    let mut pp = PyramidParams::for_model(&g);
    pp.lambdas = Some(lambdas);
    let pos = positive_features_of(&negs, &crops, &g, &pp)?;
    let d = g.cells_w() * g.cells_h() * 10;
    anyhow::ensure!(
        !pos.is_empty(),
        "the training world has no person tall enough to crop"
    );
    eprintln!(
        "demo: {} positives (mirrored copies included) and {} negative frames from the training world",
        pos.len() / d,
        negs.len()
    );
    let params = HnmParams {
        max_rounds: a.rounds,
        min_height: g.object_h,
        seed: a.seed,
        ..HnmParams::default()
    };
    let log = |r: &RoundLog| {
        eprintln!(
            "demo: round {:2}: +{:4} negatives -> {:5}, training error {:.4}, {:.1}s",
            r.round, r.added, r.negatives, r.train_error, r.seconds
        )
    };
    let res = train_hnm(&pos, d, &negs, &g, lambdas, &params, None, &log)?;
    drop(negs);
    let model_path = a.out.join("generic.model");
    let mf = ModelFile {
        geometry: g.clone(),
        channels: 10,
        lambdas,
        weights: res.w.clone(),
        bias: res.bias,
        cascade: Vec::new(),
        meta: [
            ("kind".to_string(), "demo generic".to_string()),
            ("converged".to_string(), res.converged.to_string()),
        ]
        .into(),
    };
    mf.write(&model_path)?;
    let train_s = t.elapsed().as_secs_f64();
    eprintln!(
        "demo: generic model ({}, {} rounds) in {train_s:.1}s -> {}",
        if res.converged {
            "converged"
        } else {
            "round cap"
        },
        res.rounds.len() - 1,
        model_path.display()
    );

    // 3. Detect in lap 2 of the demo route, evaluate.
    let model = mf.to_model()?;
    let dcfg = DetectorConfig {
        min_height: g.object_h,
        ..DetectorConfig::default()
    };
    let lap2 = route.frames_of_lap(2);
    let t = Instant::now();
    let rows: Vec<Result<(u32, Vec<Detection>, f64)>> = lap2
        .par_iter()
        .map_init(Detector::new, |det, f| {
            let img = RgbImage::open(&f.path)?;
            let mut out = Vec::new();
            let st = det.detect(&img.view(), &model, &dcfg, &mut out)?;
            Ok((
                f.frame,
                out,
                (st.pyramid + st.score + st.nms).as_secs_f64() * 1e3,
            ))
        })
        .collect();
    let rows = rows.into_iter().collect::<Result<Vec<_>>>()?;
    let detect_s = t.elapsed().as_secs_f64();
    let mut ms: Vec<f64> = rows.iter().map(|r| r.2).collect();
    ms.sort_by(f64::total_cmp);
    let dets: Vec<(u64, Vec<Detection>)> = rows
        .into_iter()
        .map(|(f, d, _)| (u64::from(f), d))
        .collect();
    let dets_path = a.out.join("dets-generic-lap2.csv");
    crate::cmd::detect::write_dets(&dets_path, &dets)?;
    let (first, last) = (
        lap2.first().map_or(0, |f| f.frame),
        lap2.last().map_or(0, |f| f.frame),
    );
    let eval_args = placed_eval::cli::EvalArgs {
        gt: route_dir.join("gt.csv"),
        dets: dets_path.clone(),
        frames: Some(
            format!("{first}-{last}")
                .parse()
                .map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
        plot: Some(a.out.join("eval-generic-lap2")),
        iou: 0.5,
        name: Some("generic (demo)".into()),
        compare: Vec::new(),
    };
    let v = placed_eval::cli::run_cli(&eval_args)?;
    let summary = serde_json::json!({
        "route": route_dir,
        "frames_scored": lap2.len(),
        "generic_model": { "path": model_path, "converged": res.converged, "rounds": res.rounds.len() - 1, "train_seconds": train_s },
        "accuracy_lap2": { "ap": v["ap"], "lamr": v["lamr"], "max_f1": v["max_f1"] },
        "latency_ms_per_frame_one_thread": { "median": ms.get(ms.len() / 2), "max": ms.last() },
        "detect_seconds_all_threads": detect_s,
        "detections": dets_path,
        "plots": a.out.join("eval-generic-lap2"),
        "total_seconds": t_all.elapsed().as_secs_f64(),
    });
    Ok(summary)
}
