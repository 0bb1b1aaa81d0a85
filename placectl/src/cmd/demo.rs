//! `placectl demo`: the whole offline pipeline on built-in data, no downloads.
//!
//! 1. Renders two synthetic routes (`placed-dataset`): a *training world* and the *demo route*.
//! 2. Trains a generic model by hard negative mining: positives are the people of the training
//!    world (cropped with the INRIA framing, mirrored copies included), negatives its frames
//!    with every person's box avoided.
//! 3. Detects in lap 2 of the demo route and evaluates against its ground truth (Dollar's
//!    protocol), writing detections, curves and plots.
//!
//! (Steps 1 to 3 are `placed_experiment::world`.)
//! 4. Builds the bank of the demo route: one place model per frame of lap 1, fitted to its N
//!    nearest frames in time, warm-started from the generic model (its fallback).
//! 5. Runs the daemon on that bank (in this process, on its own service namespace), replays
//!    lap 2 through it with localisation by map frame, prints the boxes a client receives from
//!    shared memory, draws them on the frames, and evaluates them like step 3.

use anyhow::{Context, Result};
use clap::Args;
use placed_dataset::Route;
use placed_dataset::synth::SceneKind;
use placed_detector::params::ModelGeometry;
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

pub use placed_experiment::world::WorldGeneric;

/// Trains the demo's generic model on a synthetic world into `out`, as the demo's offline part
/// does, without printing its summary (benchmarks use its model).
pub fn run_quiet(out: &std::path::Path, w: &WorldGeneric) -> Result<()> {
    placed_experiment::world::train_and_evaluate(out, w, &mut |m| eprintln!("{m}")).map(|_| ())
}

/// Runs the demo and prints its summary.
pub fn run(a: &DemoArgs) -> Result<()> {
    let summary = demo(a)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

fn demo(a: &DemoArgs) -> Result<serde_json::Value> {
    let t_all = Instant::now();
    let w = WorldGeneric {
        frames_per_lap: a.frames_per_lap,
        rounds: a.rounds,
        seed: a.seed,
        world_places: SceneKind::parse_list(&a.world_places).context("--world-places")?,
        c: a.generic_c,
        avoid_iou: a.generic_avoid_iou,
    };
    // 1-3. The routes, the generic model, its detections in lap 2 and their evaluation.
    let o = placed_experiment::world::train_and_evaluate(&a.out, &w, &mut |m| eprintln!("{m}"))?;
    let online = if a.offline_only {
        serde_json::Value::Null
    } else {
        online(a, &o.route, &o.model, &o.eval_args)?
    };
    let v = &o.eval;
    Ok(serde_json::json!({
        "route": o.route,
        "frames_scored": o.frames_scored,
        "generic_model": { "path": o.model, "converged": o.converged, "rounds": o.rounds, "train_seconds": o.train_seconds },
        "accuracy_lap2": { "ap": v["ap"], "lamr": v["lamr"], "max_f1": v["max_f1"] },
        "latency_ms_per_frame_one_thread": { "median": o.latency_ms.0, "max": o.latency_ms.1 },
        "detect_seconds_all_threads": o.detect_seconds,
        "detections": o.detections,
        "plots": o.plots,
        "daemon": online,
        "total_seconds": t_all.elapsed().as_secs_f64(),
    }))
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
    let plan = placed_trainer::build::BuildPlan {
        size: placed_trainer::places::PlaceSize::N(a.place_n),
        rounds: a.place_rounds,
        cache_bytes: crate::cmd::build::cache_bytes(),
        ..placed_trainer::build::BuildPlan::new(
            route_dir.to_path_buf(),
            generic.to_path_buf(),
            bank.clone(),
        )
    };
    let outcome = placed_trainer::build::build(
        &plan,
        &placed_trainer::build::PlaceTraining::default(),
        placed_trainer::build::Shard::ALL,
        &mut crate::cmd::build::progress_bar(),
    )?;
    eprintln!("{}", outcome.summary(&plan.out, false));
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
    let watch_cfg = placed_harness::watch::WatchConfig {
        namespace: ns.clone(),
        count: Some(lap2),
        idle_timeout: 30.0,
        csv: Some(a.out.join("dets-daemon-lap2.csv")),
        models: Some(a.out.join("daemon-models-lap2.csv")),
        overlay: Some(a.out.join("overlay-lap2")),
        quiet: a.quiet,
        stats_interval_ms: 100,
        lines_to_stderr: true,
        ..Default::default()
    };
    // The replay starts once the watch's subscribers exist, so it sees every result.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let watcher = std::thread::spawn(move || {
        placed_harness::watch::watch(&watch_cfg, move || {
            let _ = ready_tx.send(());
        })
    });
    // An error before readiness drops the sender; the join below reports it.
    let _ = ready_rx.recv();
    let replay_cfg = placed_harness::replay::ReplayConfig {
        data: route_dir.to_path_buf(),
        lap: 2,
        map_lap: 1,
        rate: 0.0,
        lockstep: true,
        namespace: ns,
        wait_daemon: 30.0,
        ..Default::default()
    };
    let sent = placed_harness::replay::replay(&replay_cfg);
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
