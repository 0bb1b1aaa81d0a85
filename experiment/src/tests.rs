//! The experiment's stages without the command line: the report's JSON and markdown from a
//! typed report, the shared-pyramid scorer against the engine, localisation and a whole run on
//! a tiny synthetic route.

use super::*;
use crate::report::{Kind, Spread, TrainErrors};
use placed_dataset::synth::{SynthConfig, generate};
use placed_detector::detect::{Detector, DetectorConfig, detection_pyramid, score_pyramid};
use placed_detector::image::RgbImage;
use placed_detector::params::ModelGeometry;
use placed_detector::pyramid::Pyramid;
use placed_eval::{Counts, Diagnosis, EvalSummary, FalsePositives, FrameSelection, Misses};
use std::path::{Path, PathBuf};

fn evaluation(
    name: &str,
    kind: Kind,
    lap: u32,
    place: Option<&str>,
    n: Option<&str>,
    ap: f64,
) -> EvaluationReport {
    let summary = EvalSummary {
        iou: 0.5,
        frames: FrameSelection::Present,
        n_frames: 60,
        counts: Counts {
            gt_total: 10,
            gt_matched_tp: 5,
            gt_missed_fn: 5,
            dt_total: 20,
            dt_tp: 5,
            dt_fp: 15,
            ..Counts::default()
        },
        lamr: 0.5,
        ap,
        ap_dbeval: ap,
        max_f1: 0.6,
        max_f1_score: Some(0.1),
    };
    let diagnosis = Diagnosis {
        people: 10,
        max_recall: 0.5,
        ap_ceiling: 0.545,
        top: 10,
        top_false: FalsePositives {
            duplicate: 1,
            near_miss: 2,
            partial: 1,
            background: 1,
        },
        missed: Misses {
            poorly_placed: 2,
            unseen: 3,
        },
    };
    EvaluationReport {
        name: name.into(),
        label: report::display_name(kind, name, place, n),
        kind,
        lap,
        place: place.map(str::to_string),
        n: n.map(str::to_string),
        dets: PathBuf::from(format!("/r/dets/{name}.csv")),
        gt: PathBuf::from("/route/gt.csv"),
        frames: Some("61-120".into()),
        frames_scored: 60,
        summary,
        diagnosis,
        background_on_decoys: Some([("statue".to_string(), 1)].into()),
        precision_at_ref: vec![1.0, 0.5],
    }
}

fn bank(place: &str, n: &str, models: usize) -> BankReport {
    BankReport {
        bank: format!("{place}-n{n}-lap1"),
        path: PathBuf::from(format!("/r/banks/k/{place}-n{n}-lap1.bank")),
        map_lap: 1,
        place: place.into(),
        n: n.into(),
        models,
        converged: models,
        hit_round_cap: 0,
        converged_as_paper: models - 1,
        stalled: 1,
        hit_cap_with_false_positives: 0,
        not_converged_as_paper: 1,
        false_positives_unrecorded: 0,
        separable: models - 1,
        not_separable: 1,
        train_errors_unrecorded: 0,
        mean_train_errors: TrainErrors {
            positives: 0.5,
            negatives: 1.25,
        },
        place_spread_m: Some(Spread {
            mean: 1.0,
            mean_farthest: 2.0,
            max: 3.0,
        }),
        mean_rounds: 2.5,
        mean_negatives: 120.0,
        built_now: models,
        build_seconds: 1.5,
        models_built_all_runs: models,
        build_seconds_all_runs: 1.5,
        map_frames: (1..=models as u32).collect(),
    }
}

/// A report of one mapping lap (1, tested on 2), place sizes 1 and 10 by time and GIST.
fn small_report() -> Report {
    let e = evaluation;
    let (t, g) = (Some("time"), Some("gist"));
    let evaluations = vec![
        e("generic-lap2", Kind::Generic, 2, None, None, 0.25),
        e(
            "generic-capacity-lap1",
            Kind::GenericCapacity,
            1,
            None,
            None,
            0.375,
        ),
        e("time-n1-lap2", Kind::Place, 2, t, Some("1"), 0.375),
        e("time-n10-lap2", Kind::Place, 2, t, Some("10"), 0.5),
        e("gist-n1-lap2", Kind::Place, 2, g, Some("1"), 0.375),
        e("gist-n10-lap2", Kind::Place, 2, g, Some("10"), 0.453125),
        e(
            "capacity-time-n10-lap1",
            Kind::Capacity,
            1,
            t,
            Some("10"),
            0.875,
        ),
    ];
    let banks = vec![
        bank("any", "1", 4),
        bank("time", "10", 4),
        bank("gist", "10", 4),
    ];
    let sizes = Size::parse_list("1,10").unwrap();
    let places = vec!["time".to_string(), "gist".to_string()];
    let shape = Shape::measure(&evaluations, &banks, &sizes, "time", 60, (1, 2))
        .into_iter()
        .collect();
    let place_definitions =
        PlaceDefinitions::measure(&evaluations, &banks, &sizes, &places, 60, (1, 2))
            .into_iter()
            .collect();
    Report {
        command: vec![
            "placectl".into(),
            "experiment".into(),
            "--data".into(),
            "/route".into(),
        ],
        config: Config {
            data: "/route".into(),
            laps: None,
            n: vec!["1".into(), "10".into()],
            place: places,
            rounds: 2,
            stride: 10,
            localise: Localise::Pose,
            min_height: 50.0,
            generic: "/r/generic/generic.model".into(),
            generic_hash: "0123abcd".into(),
            map_laps: vec![1],
            lap_frames: [("1".to_string(), 60), ("2".to_string(), 60)].into(),
            threads: 2,
            targets: Targets {
                ap: Some(0.9),
                ..Targets::default()
            },
        },
        localisation: LocalisationReport {
            method: Localise::Pose,
            median_pose_distance_m: Some(0.2),
            max_pose_distance_m: Some(0.4),
        },
        evaluations,
        banks,
        shape,
        place_definitions,
        detection: DetectionReport {
            frames: 66,
            pyramids: 66,
            model_scorings: 300,
            seconds: 4.0,
        },
        stages_seconds: vec![StageSeconds {
            stage: "banks".into(),
            seconds: 12.25,
        }],
        total_seconds: 20.0,
        plots: vec!["/r/plots/lap2-all-pr.png".into()],
        summary: Summary {
            report: "/r/report.md".into(),
            json: "/r/report.json".into(),
            total_seconds: 20.0,
            metrics: BTreeMap::new(),
        },
        decoy_labels: vec!["statue".into()],
    }
}

#[test]
fn the_report_renders_its_tables_from_the_typed_report() {
    let r = small_report();
    let md = markdown::render(&r);
    assert!(
        md.starts_with("# Place-dependent detection: experiment report\n"),
        "{md}"
    );
    assert!(
        md.contains("Command: `placectl experiment --data /route`"),
        "{md}"
    );
    assert!(md.contains("place sizes 1, 10; place definitions time, gist; 2 mining rounds at most; a model for every 10 map frame(s); test frames localised by pose; people down to 50 px"), "{md}");
    assert!(md.contains("## Test lap 2 (models built on lap 1)"), "{md}");
    // Table I: the generic row with its capacity frames, the place rows with their banks.
    assert!(md.contains("| Baseline: generic | 0.250 | 0.500 | 0.600 | 0.375 | 0.500 | 0.600 | | | `dets/generic-lap2.csv` |"), "{md}");
    assert!(md.contains("| P.D. model: N=10 | 0.500 | 0.500 | 0.600 | 0.875 | 0.500 | 0.600 | 3 / 1 / 0 | 3 / 1 | `dets/time-n10-lap2.csv` |"), "{md}");
    // Table II: N=1 is one model for every definition; the spread of each bank.
    assert!(
        md.contains("| P.D. gist: N=1 (same for every place) | 0.375 |"),
        "{md}"
    );
    assert!(
        md.contains("| 3 / 1 / 0 | 3 / 1 | 1.0 / 2.0 / 3.0 |"),
        "{md}"
    );
    assert!(md.contains("- N=10: time 0.500, gist 0.453 (-0.047); best time; all above the generic model (0.250)"), "{md}");
    // The shape, the targets, what limits the numbers, the decoys.
    assert!(
        md.contains("- N=10: AP 0.500 vs generic 0.250 (+0.250; target >= +0.20: met)"),
        "{md}"
    );
    assert!(
        md.contains("### Against the targets (AP >= 0.900, LAMR <= -, max F1 >= -)"),
        "{md}"
    );
    assert!(
        md.contains("| P.D. model: N=10 | 0.500 (missed by 0.400) | 0.500 | 0.600 |"),
        "{md}"
    );
    assert!(
        md.contains("its precision at recall 0, 0.1, ..., 1 is 1.000, 0.500."),
        "{md}"
    );
    assert!(
        md.contains(
            "| P.D. model: N=10 | 0.500 | 0.545 | 5 of 10 | 1 / 2 / 1 / 1 | 5 of 10 | 2 / 3 |"
        ),
        "{md}"
    );
    assert!(
        md.contains(
            "| model | background among the top boxes | on a decoy: statue | other background |"
        ),
        "{md}"
    );
    assert!(md.contains("| Baseline: generic | 1 | 1 | 0 |"), "{md}");
    // The banks and the wall time.
    assert!(md.contains("| `time-n10-lap1` | 4 | 3 | 1 | 0 | 0 | 3 / 1 | 0.5 / 1.2 | 2.5 | 120 | 4 | 1.5 | 1.5 (4) |"), "{md}");
    assert!(
        md.contains("| banks | 12.2 |") && md.contains("| total | 20.0 |"),
        "{md}"
    );
}

#[test]
fn the_report_json_has_the_documented_keys_and_round_trips() {
    let r = small_report();
    let text = r.to_json().unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "banks",
            "command",
            "config",
            "detection",
            "evaluations",
            "localisation",
            "place_definitions",
            "plots",
            "shape",
            "stages_seconds",
            "summary",
            "total_seconds"
        ]
    );
    assert_eq!(v["config"]["localise"], "pose");
    assert_eq!(v["evaluations"][1]["kind"], "generic-capacity");
    assert_eq!(v["evaluations"][0]["summary"]["ap"], 0.25);
    assert!(v["evaluations"][0].get("precision_at_ref").is_none());
    assert_eq!(v["banks"][1]["mean_train_errors"]["negatives"], 1.25);
    assert_eq!(v["shape"][0]["gains"][0]["n"], "10");
    // Read back, it writes the same JSON.
    let back: Report = serde_json::from_str(&text).unwrap();
    assert_eq!(back.to_json().unwrap(), text);
    // Keys are sorted at every level, as serde_json's maps sort them.
    assert!(text.find("\"ap\"").unwrap() < text.find("\"ap_dbeval\"").unwrap());
}

/// Scoring a shared pyramid gives exactly the engine's boxes.
#[test]
fn shared_pyramid_scores_like_the_engine() {
    let (w, h) = (200usize, 160usize);
    let mut data = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) * 3;
            let bar = (80..100).contains(&x) && (30..140).contains(&y);
            data[i] = if bar {
                230
            } else {
                ((x * 7 + y * 3) % 50) as u8
            };
            data[i + 1] = if bar {
                220
            } else {
                ((x * 3 + y * 11) % 60) as u8
            };
            data[i + 2] = if bar { 210 } else { 40 };
        }
    }
    let img = RgbImage::from_raw(w, h, data).unwrap();
    let g = ModelGeometry::caltech();
    let d = g.cells_w() * g.cells_h() * 10;
    let mut pyr = Pyramid::new();
    let lambdas = [0.0, 0.11, 0.11];
    let p = detection_pyramid(&g, lambdas, 40.0);
    pyr.compute(&img.view(), &p).unwrap();
    let cfg = DetectorConfig {
        min_height: 40.0,
        max_candidates: 50,
        ..DetectorConfig::default()
    };
    let (mut s, mut k, mut got) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..3u32 {
        let wts: Vec<f32> = (0..d)
            .map(|i| {
                (((i as u32).wrapping_mul(2654435761).wrapping_add(seed * 977)) % 1000) as f32
                    / 1000.0
                    - 0.45
            })
            .collect();
        let m = banks::pack(&g, 10, lambdas, &wts, -0.5).unwrap();
        let mut want = Vec::new();
        Detector::new()
            .detect(&img.view(), &m, &cfg, &mut want)
            .unwrap();
        score_pyramid(&pyr, &p, &m, &cfg, &mut s, &mut k, &mut got).unwrap();
        assert!(!want.is_empty());
        assert_eq!(got, want, "model {seed}");
    }
}

/// A hand-made generic 32x64 model (upright bright-over-dark structure in the magnitude
/// channel, no training needed).
fn generic_model(path: &Path) {
    let g = ModelGeometry::caltech();
    let (cw, ch) = (g.cells_w(), g.cells_h());
    let mut w = vec![0f32; cw * ch * 10];
    for dy in 2..ch - 2 {
        for dx in 0..cw {
            w[(3 * ch + dy) * cw + dx] = if (2..6).contains(&dx) { 0.05 } else { -0.02 };
        }
    }
    placed_model_bank::ModelFile {
        geometry: g,
        channels: 10,
        lambdas: [0.0, 0.11, 0.11],
        weights: w,
        bias: -1.0,
        cascade: Vec::new(),
        meta: Default::default(),
    }
    .write(path)
    .unwrap();
}

/// A route of 20 frames per lap with people in most frames, and a plan on it.
fn tiny(dir: &Path) -> ExperimentPlan {
    let route = dir.join("route");
    let cfg = SynthConfig {
        seed: 4,
        frames_per_lap: 20,
        width: 240,
        height: 180,
        people_per_100m: 300.0,
        person_height_px: (60.0, 120.0),
        ..SynthConfig::default()
    };
    generate(&cfg, &route).unwrap();
    let generic = dir.join("generic.model");
    generic_model(&generic);
    ExperimentPlan {
        sizes: Size::parse_list("1,lap").unwrap(),
        places: vec![placed_trainer::places::PlaceKind::Time],
        generic: Some(generic),
        rounds: 1,
        stride: 5,
        map_laps: Some(vec![1]),
        training: placed_trainer::build::PlaceTraining {
            seed_windows: 3,
            per_image: 5,
            ..Default::default()
        },
        command: vec!["placectl".into(), "experiment".into()],
        ..ExperimentPlan::new(route, dir.join("report"))
    }
}

#[test]
fn test_frames_localise_to_the_built_map_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = tiny(tmp.path());
    let rs = stages::RouteSet::open(&plan).unwrap();
    assert_eq!(
        (rs.laps.clone(), rs.map_laps.clone()),
        (vec![1, 2], vec![1])
    );
    let lap_frames = rs.lap_frames();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for how in [Localise::Auto, Localise::Time] {
        let loc = stages::localise(
            &ExperimentPlan {
                localise: how,
                ..plan.clone()
            },
            &rs,
            &lap_frames,
            &pool,
        )
        .unwrap();
        let test = &lap_frames[&2];
        assert_eq!(loc.of.len(), test.len());
        // Four built map frames (positions 0, 5, 10, 15); by time the i-th test frame goes
        // to the built frame nearest its relative position.
        assert!(loc.of.values().all(|&k| k < 4));
        if how == Localise::Time {
            assert_eq!(loc.method, Localise::Time);
            assert_eq!(loc.of[&(1, test[0].frame)], 0);
            assert_eq!(loc.of[&(1, test[19].frame)], 3);
            assert!(loc.pose_distances.is_empty());
        } else {
            assert_eq!(loc.method, Localise::Pose, "a synthetic route has poses");
            assert_eq!(loc.pose_distances.len(), test.len());
        }
    }
    let bad = ExperimentPlan {
        map_laps: Some(vec![3]),
        ..plan
    };
    let e = format!("{:#}", stages::RouteSet::open(&bad).err().unwrap());
    assert!(e.contains("--map-laps: no lap 3"), "{e}");
}

#[test]
fn a_tiny_run_writes_its_report_and_reuses_its_banks() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = tiny(tmp.path());
    let mut events = Vec::new();
    let r = run(&plan, &mut |e| events.push(e)).unwrap();
    assert!(
        events.contains(&Event::DetectStarted { frames: 24 }),
        "{events:?}"
    );
    let stems: Vec<&str> = r.banks.iter().map(|b| b.bank.as_str()).collect();
    assert_eq!(stems, ["any-n1-lap1", "any-nlap-lap1"]);
    assert_eq!((r.banks[0].models, r.banks[0].built_now), (4, 4));
    assert_eq!(r.banks[1].models, 1);
    let names: Vec<&str> = r.evaluations.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "generic-lap2",
            "generic-capacity-lap1",
            "time-n1-lap2",
            "capacity-time-n1-lap1",
            "time-nlap-lap2",
            "capacity-time-nlap-lap1"
        ]
    );
    let json = std::fs::read_to_string(plan.out.join("report.json")).unwrap();
    assert_eq!(json, r.to_json().unwrap());
    let md = std::fs::read_to_string(plan.out.join("report.md")).unwrap();
    assert_eq!(md, markdown::render(&r));
    assert!(plan.out.join("dets/time-n1-lap2.csv").is_file());
    // A rerun builds nothing and finds the same numbers.
    let again = run(&plan, &mut |_| {}).unwrap();
    assert!(again.banks.iter().all(|b| b.built_now == 0));
    assert_eq!(again.summary.metrics, r.summary.metrics);
    // Another training option: another cache folder, built again.
    let other = ExperimentPlan {
        training: placed_trainer::build::PlaceTraining {
            c: 1.0,
            ..plan.training.clone()
        },
        ..plan.clone()
    };
    let third = run(&other, &mut |_| {}).unwrap();
    assert!(third.banks.iter().all(|b| b.built_now > 0));
    assert_ne!(third.banks[0].path.parent(), r.banks[0].path.parent());
}
