//! `placectl demo`: the whole offline pipeline on built-in data, no downloads.
//!
//! 1. Renders two synthetic routes (`placed-dataset`): a *training world* and the *demo route*.
//! 2. Trains a generic model by hard negative mining: positives are the people of the training
//!    world (cropped with the INRIA framing, mirrored copies included), negatives its frames
//!    with every person's box avoided.
//! 3. Detects in lap 2 of the demo route and evaluates against its ground truth (Dollar's
//!    protocol), writing detections, curves and plots.
//! 4. Builds the bank of the demo route: one place model per frame of lap 1, fitted to its N
//!    nearest frames in time, warm-started from the generic model (its fallback).
//! 5. Runs the daemon on that bank (in this process, on its own service namespace), replays
//!    lap 2 through it with localisation by map frame, prints the boxes a client receives from
//!    shared memory, draws them on the frames, and evaluates them like step 3.

use crate::cmd::train::{estimate_lambdas, positive_features_of};
use anyhow::{Context, Result};
use clap::{Args, Parser};
use placed_dataset::Route;
use placed_dataset::synth::{PlaceKind, SynthConfig, generate};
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
    #[arg(long, value_name = "N", default_value_t = 150)]
    frames_per_lap: usize,
    /// Most hard-negative-mining rounds.
    #[arg(long, default_value_t = 10)]
    rounds: usize,
    /// Seed of the demo route (the training world uses seed + 1000).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames per place of the demo route's bank.
    #[arg(long, value_name = "N", default_value_t = 10)]
    place_n: usize,
    /// Most mining rounds per place model.
    #[arg(long, value_name = "R", default_value_t = 3)]
    place_rounds: usize,
    /// Stop after the offline part (no bank, no daemon).
    #[arg(long)]
    offline_only: bool,
    /// Do not print a line per frame received from the daemon.
    #[arg(long)]
    quiet: bool,
    /// Kinds of place in the training world (`dataset synth --places`).
    #[arg(long, value_name = "KINDS", default_value = "all")]
    world_places: String,
    /// SVM cost of the generic model (class-balanced).
    #[arg(long, value_name = "C", default_value_t = 100.0)]
    generic_c: f64,
    /// No negative overlaps a person by more IoU than this.
    #[arg(long, value_name = "IOU", default_value_t = 0.1)]
    generic_avoid_iou: f32,
}

/// How a generic model is trained on a synthetic training world ([`run_quiet`]).
#[derive(Clone, Debug)]
pub struct WorldGeneric {
    /// Frames per lap of the world (and of the unused demo route).
    pub frames_per_lap: usize,
    /// Most mining rounds.
    pub rounds: usize,
    /// Seed (the world uses seed + 1000).
    pub seed: u64,
    /// Kinds of place in the world.
    pub world_places: Vec<PlaceKind>,
    /// SVM cost.
    pub c: f64,
    /// Avoid overlap with the world's people when mining.
    pub avoid_iou: f32,
}

impl WorldGeneric {
    /// The demo's own recipe for a world of `frames_per_lap`.
    pub fn demo(frames_per_lap: usize, rounds: usize, seed: u64) -> WorldGeneric {
        WorldGeneric {
            frames_per_lap,
            rounds,
            seed,
            world_places: PlaceKind::ALL.to_vec(),
            c: 100.0,
            avoid_iou: 0.1,
        }
    }
}

/// Runs a small demo into `out` without printing its summary (benchmarks use its model).
pub fn run_quiet(out: &std::path::Path, w: &WorldGeneric) -> Result<()> {
    let a = DemoArgs {
        out: out.to_path_buf(),
        frames_per_lap: w.frames_per_lap,
        rounds: w.rounds,
        seed: w.seed,
        place_n: 10,
        place_rounds: 3,
        offline_only: true,
        quiet: true,
        world_places: PlaceKind::list_name(&w.world_places),
        generic_c: w.c,
        generic_avoid_iou: w.avoid_iou,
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
    anyhow::ensure!(
        a.generic_c > 0.0 && a.generic_c.is_finite(),
        "--generic-c must be a positive number"
    );
    anyhow::ensure!(
        (0.0..1.0).contains(&a.generic_avoid_iou),
        "--generic-avoid-iou must be in [0, 1)"
    );
    let world_places = PlaceKind::parse_list(&a.world_places).context("--world-places")?;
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
    let world_cfg = SynthConfig {
        place_kinds: world_places,
        ..cfg(a.seed + 1000)
    };
    generate(&world_cfg, &world_dir).context("rendering the training world")?;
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
        c: a.generic_c,
        avoid_iou: a.generic_avoid_iou,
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
            (
                "train_errors".to_string(),
                format!("{},{}", res.train_errors[0], res.train_errors[1]),
            ),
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
    let online = if a.offline_only {
        serde_json::Value::Null
    } else {
        online(a, &route_dir, &model_path, &eval_args)?
    };
    let summary = serde_json::json!({
        "route": route_dir,
        "frames_scored": lap2.len(),
        "generic_model": { "path": model_path, "converged": res.converged, "rounds": res.rounds.len() - 1, "train_seconds": train_s },
        "accuracy_lap2": { "ap": v["ap"], "lamr": v["lamr"], "max_f1": v["max_f1"] },
        "latency_ms_per_frame_one_thread": { "median": ms.get(ms.len() / 2), "max": ms.last() },
        "detect_seconds_all_threads": detect_s,
        "detections": dets_path,
        "plots": a.out.join("eval-generic-lap2"),
        "daemon": online,
        "total_seconds": t_all.elapsed().as_secs_f64(),
    });
    Ok(summary)
}

/// Steps 4 and 5: the bank, then the daemon, the replay and a client.
fn online(
    a: &DemoArgs,
    route_dir: &std::path::Path,
    generic: &std::path::Path,
    generic_eval: &placed_eval::cli::EvalArgs,
) -> Result<serde_json::Value> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    // 4. The bank.
    let t = Instant::now();
    let bank = a.out.join("route.bank");
    let n = a.place_n.to_string();
    let rounds = a.place_rounds.to_string();
    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        b: crate::cmd::build::BuildArgs,
    }
    let args = Wrap::try_parse_from([
        "build".as_ref(),
        "--data".as_ref(),
        route_dir.as_os_str(),
        "--lap".as_ref(),
        "1".as_ref(),
        "--n".as_ref(),
        n.as_ref(),
        "--place".as_ref(),
        "time".as_ref(),
        "--rounds".as_ref(),
        rounds.as_ref(),
        "--generic".as_ref(),
        generic.as_os_str(),
        "--out".as_ref(),
        bank.as_os_str(),
    ] as [&std::ffi::OsStr; 15])
    .map_err(|e| anyhow::anyhow!("{e}"))?
    .b;
    crate::cmd::build::build(&args)?;
    let bank_s = t.elapsed().as_secs_f64();
    eprintln!(
        "demo: bank of lap 1 (time places, N = {n}) in {bank_s:.1}s -> {}",
        bank.display()
    );

    // 5. The daemon, on a namespace of its own so a demo never meets another.
    let ns = format!("placed-demo-{}", std::process::id());
    let cfg_path = a.out.join("placed.toml");
    let cfg_text = format!(
        "# Written by `placectl demo`; see deploy/placed.toml for every key.\n[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n\n[bank]\npath = \"route.bank\"\nverify_on_start = true\n\n[detector]\nmax_width = 640\nmax_height = 480\nmin_height = {}\n\n[stats]\ninterval_ms = 100\n",
        ModelGeometry::caltech().object_h
    );
    placed_model_bank::atomic::write_atomic(&cfg_path, cfg_text.as_bytes())?;
    let cfg = placed_daemon::Config::load(&cfg_path)?;
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let daemon = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("placed-worker".into())
            .spawn(move || -> Result<placed_daemon::Counters> {
                let mut d = placed_daemon::Daemon::new(&cfg)?;
                let _ = ready_tx.send(());
                d.run_until(&stop)?;
                Ok(*d.engine().counters())
            })?
    };
    if ready_rx
        .recv_timeout(std::time::Duration::from_secs(30))
        .is_err()
    {
        stop.store(true, Ordering::Relaxed);
        return match daemon.join() {
            Ok(Err(e)) => Err(e.context("starting the daemon")),
            _ => Err(anyhow::anyhow!("the daemon did not start")),
        };
    }
    let lap2 = Route::open(route_dir, None)?.frames_of_lap(2).len() as u64;
    let watch_args = crate::cmd::watch::WatchArgs {
        namespace: ns.clone(),
        camera: "cam0".into(),
        count: Some(lap2),
        idle_timeout: 30.0,
        csv: Some(a.out.join("dets-daemon-lap2.csv")),
        models: Some(a.out.join("daemon-models-lap2.csv")),
        overlay: Some(a.out.join("overlay-lap2")),
        min_score: 0.0,
        quiet: a.quiet,
        stats_interval_ms: 100,
        lines_to_stderr: true,
    };
    let watcher = std::thread::spawn(move || crate::cmd::watch::watch(&watch_args));
    std::thread::sleep(std::time::Duration::from_millis(300));
    let replay_args = crate::cmd::replay::ReplayArgs {
        data: route_dir.to_path_buf(),
        laps: None,
        lap: 2,
        map_lap: 1,
        rate: 0.0,
        lockstep: true,
        localise: crate::cmd::replay::Localise::Frame,
        limit: None,
        namespace: ns,
        camera: "cam0".into(),
        wait_daemon: 30.0,
    };
    let sent = crate::cmd::replay::replay(&replay_args);
    let seen = watcher
        .join()
        .map_err(|_| anyhow::anyhow!("the client thread panicked"))?;
    stop.store(true, Ordering::Relaxed);
    let counters = daemon
        .join()
        .map_err(|_| anyhow::anyhow!("the daemon panicked"))??;
    let sent = sent?;
    let seen = seen?;
    let mut ev = generic_eval.clone();
    ev.dets = a.out.join("dets-daemon-lap2.csv");
    ev.plot = Some(a.out.join("eval-daemon-lap2"));
    ev.name = Some(format!("place models (time, N = {n}), via the daemon"));
    let v = placed_eval::cli::run_cli(&ev)?;
    Ok(serde_json::json!({
        "bank": bank,
        "bank_seconds": bank_s,
        "config": cfg_path,
        "frames_sent": sent.frames,
        "results_received": seen.results,
        "fallback_results": seen.fallback,
        "accuracy_lap2_place_models": { "ap": v["ap"], "lamr": v["lamr"], "max_f1": v["max_f1"] },
        "latency_us_capture_to_client": { "median": seen.e2e_p50_us, "max": seen.e2e_max_us },
        "daemon_counters": {
            "frames_in": counters.frames_in, "frames_out": counters.frames_out,
            "frames_dropped": counters.frames_dropped, "model_hits": counters.model_hits,
            "model_misses": counters.model_misses, "model_swaps": counters.model_swaps,
            "model_prefetches": counters.model_prefetches,
        },
        "detections": a.out.join("dets-daemon-lap2.csv"),
        "overlays": a.out.join("overlay-lap2"),
    }))
}
