//! The demo's generic model: hard negative mining on a synthetic *training world*, then
//! detection in lap 2 of a second synthetic route (the *demo route*) and its evaluation.
//!
//! 1. Renders two synthetic routes (`placed-dataset`): the training world (seed + 1000) and
//!    the demo route (the seed).
//! 2. Trains the generic model: positives are the people of the training world (cropped with
//!    the INRIA framing, mirrored copies included), negatives its frames with every person's
//!    box avoided.
//! 3. Detects in lap 2 of the demo route and evaluates against its ground truth (Dollar's
//!    protocol), writing detections, curves and plots.
//!
//! `placectl demo` runs this and then the bank and the daemon; `placectl experiment` trains its
//! default generic model with it.

use crate::files::write_dets;
use anyhow::{Context, Result};
use placed_dataset::Route;
use placed_dataset::synth::{SceneKind, SynthConfig, generate};
use placed_detector::detect::{Detector, DetectorConfig};
use placed_detector::image::RgbImage;
use placed_detector::nms::Detection;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_eval::cli::EvalArgs;
use placed_model_bank::ModelFile;
use placed_trainer::hnm::{HnmInputs, HnmParams, NegImage, Negatives, RoundLog, train_hnm};
use placed_trainer::trainset::{estimate_lambdas, neg_image, positive_features_of, route_crops};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How a generic model is trained on a synthetic training world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldGeneric {
    /// Frames per lap of the world (and of the demo route).
    pub frames_per_lap: usize,
    /// Most mining rounds.
    pub rounds: usize,
    /// Seed of the demo route (the world uses seed + 1000).
    pub seed: u64,
    /// Kinds of place in the world.
    #[serde(with = "scene_kinds")]
    pub world_places: Vec<SceneKind>,
    /// SVM cost.
    pub c: f64,
    /// Avoid overlap with the world's people when mining.
    pub avoid_iou: f32,
}

impl WorldGeneric {
    /// The demo's own recipe for a world of `frames_per_lap`: every kind of place, C = 100,
    /// avoid IoU 0.1.
    pub fn demo(frames_per_lap: usize, rounds: usize, seed: u64) -> WorldGeneric {
        WorldGeneric {
            frames_per_lap,
            rounds,
            seed,
            world_places: SceneKind::ALL.to_vec(),
            c: 100.0,
            avoid_iou: 0.1,
        }
    }

    /// One line naming every option, to tell whether a cached model was trained with them.
    pub fn recipe(&self) -> String {
        format!(
            "frames-per-lap={} rounds={} seed={} places={} c={} avoid-iou={}\n",
            self.frames_per_lap,
            self.rounds,
            self.seed,
            SceneKind::list_name(&self.world_places),
            self.c,
            self.avoid_iou
        )
    }
}

/// [`SceneKind`] lists as their names (`facade,park`).
mod scene_kinds {
    use placed_dataset::synth::SceneKind;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[SceneKind], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&SceneKind::list_name(v))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<SceneKind>, D::Error> {
        let s = String::deserialize(d)?;
        SceneKind::parse_list(&s).map_err(serde::de::Error::custom)
    }
}

/// What [`train_and_evaluate`] made.
#[derive(Clone, Debug)]
pub struct WorldOutcome {
    /// The demo route.
    pub route: PathBuf,
    /// The generic model written.
    pub model: PathBuf,
    /// Whether its mining converged.
    pub converged: bool,
    /// Mining rounds after the seed round.
    pub rounds: usize,
    /// Seconds to train it.
    pub train_seconds: f64,
    /// Frames of lap 2 scored.
    pub frames_scored: usize,
    /// Its evaluation on lap 2 (`placectl eval`'s JSON).
    pub eval: serde_json::Value,
    /// The evaluation's arguments (another detection file of lap 2 is evaluated the same way).
    pub eval_args: EvalArgs,
    /// Detection time per frame on one thread, ms: median and max.
    pub latency_ms: (Option<f64>, Option<f64>),
    /// Seconds to detect in lap 2 on every thread.
    pub detect_seconds: f64,
    /// The detection file of lap 2.
    pub detections: PathBuf,
    /// The evaluation's plots.
    pub plots: PathBuf,
}

/// Steps 1 to 3 of the module doc into `out` (`training-world/`, `route/`,
/// `generic.model`, `dets-generic-lap2.csv`, `eval-generic-lap2/`); `note` hears a line per
/// step and per mining round.
pub fn train_and_evaluate(
    out: &Path,
    w: &WorldGeneric,
    note: &mut (dyn FnMut(String) + Send),
) -> Result<WorldOutcome> {
    anyhow::ensure!(
        w.frames_per_lap >= 60,
        "--frames-per-lap must be at least 60"
    );
    anyhow::ensure!(
        w.c > 0.0 && w.c.is_finite(),
        "--generic-c must be a positive number"
    );
    anyhow::ensure!(
        (0.0..1.0).contains(&w.avoid_iou),
        "--generic-avoid-iou must be in [0, 1)"
    );
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let g = ModelGeometry::caltech();
    // 1. Two routes.
    let t = Instant::now();
    let world_dir = out.join("training-world");
    let route_dir = out.join("route");
    let cfg = |seed| SynthConfig {
        seed,
        frames_per_lap: w.frames_per_lap,
        ..SynthConfig::default()
    };
    let world_cfg = SynthConfig {
        place_kinds: w.world_places.clone(),
        ..cfg(w.seed + 1000)
    };
    generate(&world_cfg, &world_dir).context("rendering the training world")?;
    let route = generate(&cfg(w.seed), &route_dir).context("rendering the demo route")?;
    let world = Route::open(&world_dir, None)?;
    note(format!(
        "demo: rendered 2 routes x 2 laps x {} frames in {:.1}s -> {}, {}",
        w.frames_per_lap,
        t.elapsed().as_secs_f64(),
        world_dir.display(),
        route_dir.display()
    ));

    // 2. The generic model.
    let t = Instant::now();
    let negs: Vec<NegImage> = world
        .frames
        .par_iter()
        .map(|f| neg_image(&world, f))
        .collect::<Result<_>>()?;
    let crops = route_crops(&world);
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
    note(format!(
        "demo: {} positives (mirrored copies included) and {} negative frames from the training world",
        pos.len() / d,
        negs.len()
    ));
    let params = HnmParams {
        max_rounds: w.rounds,
        min_height: g.object_h,
        seed: w.seed,
        c: w.c,
        avoid_iou: w.avoid_iou,
        ..HnmParams::default()
    };
    let res = {
        let note = std::sync::Mutex::new(&mut *note);
        let log = |r: &RoundLog| {
            (note.lock().unwrap_or_else(|e| e.into_inner()))(format!(
                "demo: round {:2}: +{:4} negatives -> {:5}, training error {:.4}, {:.1}s",
                r.round, r.added, r.negatives, r.train_error, r.seconds
            ))
        };
        train_hnm(
            &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
            &params,
            &log,
        )?
    };
    drop(negs);
    let model_path = out.join("generic.model");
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
    note(format!(
        "demo: generic model ({}, {} rounds) in {train_s:.1}s -> {}",
        if res.converged {
            "converged"
        } else {
            "round cap"
        },
        res.rounds.len() - 1,
        model_path.display()
    ));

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
    let dets_path = out.join("dets-generic-lap2.csv");
    write_dets(&dets_path, &dets)?;
    let (first, last) = (
        lap2.first().map_or(0, |f| f.frame),
        lap2.last().map_or(0, |f| f.frame),
    );
    let eval_args = EvalArgs {
        gt: route_dir.join("gt.csv"),
        dets: dets_path.clone(),
        frames: Some(
            format!("{first}-{last}")
                .parse()
                .map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
        plot: Some(out.join("eval-generic-lap2")),
        iou: 0.5,
        name: Some("generic (demo)".into()),
        compare: Vec::new(),
    };
    let eval = placed_eval::cli::run_cli(&eval_args)?;
    Ok(WorldOutcome {
        route: route_dir,
        model: model_path,
        converged: res.converged,
        rounds: res.rounds.len() - 1,
        train_seconds: train_s,
        frames_scored: lap2.len(),
        eval,
        eval_args,
        latency_ms: (ms.get(ms.len() / 2).copied(), ms.last().copied()),
        detect_seconds: detect_s,
        detections: dets_path,
        plots: out.join("eval-generic-lap2"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recipe_names_every_option_and_round_trips() {
        let w = WorldGeneric::demo(60, 2, 1);
        assert_eq!(
            w.recipe(),
            "frames-per-lap=60 rounds=2 seed=1 places=facade,shopfront,colonnade,park,fence c=100 avoid-iou=0.1\n"
        );
        let other = WorldGeneric {
            world_places: SceneKind::parse_list("park,fence").unwrap(),
            c: 0.01,
            avoid_iou: 0.4,
            ..w.clone()
        };
        assert_eq!(
            other.recipe(),
            "frames-per-lap=60 rounds=2 seed=1 places=park,fence c=0.01 avoid-iou=0.4\n"
        );
        let text = serde_json::to_string(&other).unwrap();
        assert!(text.contains("\"park,fence\""), "{text}");
        assert_eq!(serde_json::from_str::<WorldGeneric>(&text).unwrap(), other);
    }
}
