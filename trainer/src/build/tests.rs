//! The builder on a tiny synthetic route: resume, damaged models, shards and their merge.

use super::*;
use placed_dataset::synth::{SynthConfig, generate};
use placed_detector::params::ModelGeometry;
use std::collections::BTreeSet;

/// A route of 20 frames per lap with people in most frames, and a hand-made generic model
/// (upright bright-over-dark structure in the magnitude channel, no training needed).
struct Fixture {
    dir: tempfile::TempDir,
    route: PathBuf,
    generic: PathBuf,
}

impl Fixture {
    fn new() -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let route = dir.path().join("route");
        let cfg = SynthConfig {
            seed: 5,
            frames_per_lap: 20,
            width: 240,
            height: 180,
            people_per_100m: 300.0,
            person_height_px: (60.0, 120.0),
            ..SynthConfig::default()
        };
        generate(&cfg, &route).unwrap();
        let g = ModelGeometry::caltech();
        let (cw, ch) = (g.cells_w(), g.cells_h());
        let mut w = vec![0f32; cw * ch * 10];
        for dy in 2..ch - 2 {
            for dx in 0..cw {
                w[(3 * ch + dy) * cw + dx] = if (2..6).contains(&dx) { 0.05 } else { -0.02 };
            }
        }
        let generic = dir.path().join("generic.model");
        ModelFile {
            geometry: g,
            channels: 10,
            lambdas: [0.0, 0.11, 0.11],
            weights: w,
            bias: -1.0,
            cascade: Vec::new(),
            meta: Default::default(),
        }
        .write(&generic)
        .unwrap();
        Fixture {
            dir,
            route,
            generic,
        }
    }

    /// A quick plan (places of 2 frames, one mining round) writing `name`.
    fn plan(&self, name: &str) -> BuildPlan {
        BuildPlan {
            size: PlaceSize::N(2),
            rounds: 1,
            ..BuildPlan::new(
                self.route.clone(),
                self.generic.clone(),
                self.dir.path().join(name),
            )
        }
    }

    fn lap_frames(&self) -> Vec<u32> {
        Route::open(&self.route, None)
            .unwrap()
            .frames_of_lap(1)
            .iter()
            .map(|f| f.frame)
            .collect()
    }
}

fn training() -> PlaceTraining {
    PlaceTraining {
        seed_windows: 3,
        per_image: 5,
        ..PlaceTraining::default()
    }
}

/// Builds, recording the events.
fn run(plan: &BuildPlan, shard: Shard) -> (BuildOutcome, Vec<BuildEvent>) {
    let mut events = Vec::new();
    let outcome = build(plan, &training(), shard, &mut |e| events.push(e)).unwrap();
    (outcome, events)
}

/// The frames with a model in a work folder.
fn models_in(work: &Path) -> BTreeSet<u32> {
    std::fs::read_dir(work)
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            name.strip_prefix("frame-")?
                .strip_suffix(".model")?
                .parse()
                .ok()
        })
        .collect()
}

#[cfg(unix)]
fn inode(p: &Path) -> u64 {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).unwrap().ino()
}

#[test]
fn a_rerun_skips_finished_models_and_rebuilds_damaged_ones() {
    let fx = Fixture::new();
    let plan = fx.plan("whole.bank");
    let frames = fx.lap_frames();
    let (first, events) = run(&plan, Shard::ALL);
    assert_eq!(first.built, frames.len());
    assert_eq!(first.bank, Some(frames.len()));
    assert_eq!(
        events.first(),
        Some(&BuildEvent::Started {
            models: frames.len()
        })
    );
    assert_eq!(events.last(), Some(&BuildEvent::Finished));
    let built: BTreeSet<u32> = events
        .iter()
        .filter_map(|e| match e {
            BuildEvent::ModelBuilt { frame } => Some(*frame),
            _ => None,
        })
        .collect();
    assert_eq!(built, frames.iter().copied().collect());
    let bank = std::fs::read(&plan.out).unwrap();
    let work = plan.work_dir();
    // Nothing to do on a rerun: every model is kept, the same bank written.
    let kept = model_path(&work, frames[5]);
    #[cfg(unix)]
    let ino = inode(&kept);
    let (again, events) = run(&plan, Shard::ALL);
    assert_eq!((again.built, again.bank), (0, Some(frames.len())));
    assert_eq!(
        events,
        [BuildEvent::Started { models: 0 }, BuildEvent::Finished]
    );
    // A model cut short and one damaged are rebuilt; one missing is built; the rest are not.
    let cut = model_path(&work, frames[0]);
    let bytes = std::fs::read(&cut).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let damaged = model_path(&work, frames[1]);
    let mut bytes = std::fs::read(&damaged).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&damaged, &bytes).unwrap();
    std::fs::remove_file(model_path(&work, frames[2])).unwrap();
    assert!(!finished_model(
        &cut,
        &ModelFile::read(&fx.generic).unwrap()
    ));
    let (resumed, events) = run(&plan, Shard::ALL);
    assert_eq!(resumed.built, 3, "{events:?}");
    assert_eq!(std::fs::read(&plan.out).unwrap(), bank, "the same bank");
    #[cfg(unix)]
    assert_eq!(inode(&kept), ino, "a finished model is not rebuilt");
}

#[test]
fn disjoint_shards_cover_the_lap_and_merge_to_the_same_bank() {
    let fx = Fixture::new();
    let frames = fx.lap_frames();
    let whole = fx.plan("whole.bank");
    run(&whole, Shard::ALL);
    let reference = std::fs::read(&whole.out).unwrap();
    let mut seen = BTreeSet::new();
    let mut from = Vec::new();
    for i in 0..3 {
        let plan = fx.plan(&format!("s{i}.bank"));
        let (o, _) = run(&plan, Shard::new(i, 3).unwrap());
        assert_eq!(o.bank, None, "a shard alone writes no bank");
        assert!(!plan.out.exists());
        let mine = models_in(&plan.work_dir());
        assert_eq!(mine.len(), o.built);
        for (pos, f) in frames.iter().enumerate() {
            assert_eq!(mine.contains(f), pos % 3 == i, "frame {f} in shard {i}");
        }
        assert!(seen.is_disjoint(&mine));
        seen.extend(mine);
        from.push(plan.work_dir());
    }
    assert_eq!(
        seen,
        frames.iter().copied().collect(),
        "the shards cover the lap"
    );
    let merge_plan = |from: Vec<PathBuf>, out: &str| MergePlan {
        data: fx.route.clone(),
        laps: None,
        lap: 1,
        generic: fx.generic.clone(),
        place: whole.place_name(),
        from,
        out: fx.dir.path().join(out),
    };
    // Two of the three shards: refused, no bank.
    let part = merge_plan(from[..2].to_vec(), "part.bank");
    let e = format!("{:#}", merge(&part).unwrap_err());
    assert!(e.contains("have no model yet"), "{e}");
    assert!(!part.out.exists());
    let all = merge_plan(from, "merged.bank");
    assert_eq!(merge(&all).unwrap(), frames.len());
    assert_eq!(std::fs::read(&all.out).unwrap(), reference);
}

#[test]
fn a_limited_build_writes_no_bank() {
    let fx = Fixture::new();
    let plan = BuildPlan {
        limit: Some(2),
        ..fx.plan("limited.bank")
    };
    let (o, _) = run(&plan, Shard::ALL);
    assert_eq!((o.built, o.bank), (2, None));
    assert!(!plan.out.exists());
    assert_eq!(models_in(&plan.work_dir()).len(), 2);
}

#[test]
fn shards_parse_and_print() {
    let s: Shard = "1/3".parse().unwrap();
    assert_eq!(s, Shard { index: 1, count: 3 });
    assert_eq!(s.to_string(), "1/3");
    assert!(s.contains(4) && !s.contains(3));
    assert_eq!(
        " 0 / 2 ".trim().parse::<Shard>(),
        Ok(Shard::new(0, 2).unwrap())
    );
    for bad in ["3/3", "1/0", "x/2", "12"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
    assert!(Shard::ALL.contains(7));
}

#[test]
fn plans_round_trip_through_json() {
    let plan = BuildPlan {
        laps: Some("1-20,21-40".into()),
        size: PlaceSize::Lap,
        place: PlaceKind::Gist,
        ..BuildPlan::new("d".into(), "g".into(), "o.bank".into())
    };
    let text = serde_json::to_string(&plan).unwrap();
    assert_eq!(serde_json::from_str::<BuildPlan>(&text).unwrap(), plan);
    assert_eq!(plan.place_name(), "gist-nlap");
    assert_eq!(plan.work_dir(), PathBuf::from("o.bank.work"));
    let t = PlaceTraining {
        c: 0.5,
        ..PlaceTraining::default()
    };
    let text = serde_json::to_string(&t).unwrap();
    assert_eq!(serde_json::from_str::<PlaceTraining>(&text).unwrap(), t);
}

/// With `hold_out`, every place model is measured against the generic model on frames it did
/// not train on, and the bank records it: places of 2 frames train on both and are measured on
/// the 4 next-nearest; places of 6 frames train on 3 and are measured on the other 3.
#[test]
fn held_out_frames_are_measured_and_recorded_in_the_bank() {
    let fx = Fixture::new();
    for (n, held) in [(2, 4), (6, 3)] {
        let plan = BuildPlan {
            size: PlaceSize::N(n),
            ..fx.plan(&format!("held-{n}.bank"))
        };
        let t = PlaceTraining {
            hold_out: true,
            ..training()
        };
        build(&plan, &t, Shard::ALL, &mut |_| {}).unwrap();
        let bank = placed_model_bank::Bank::read(&plan.out).unwrap();
        assert_eq!(bank.entries().len(), fx.lap_frames().len());
        let mut with_people = 0;
        for e in bank.entries() {
            let h = e.summary.held_out.expect("every place measured");
            assert_eq!(h.frames, held, "place {}", e.frame);
            assert!((0.0..=1.0).contains(&h.place_ap) && (0.0..=1.0).contains(&h.generic_ap));
            assert_eq!(e.summary.uses_place_model(), h.place_wins());
            if h.people > 0 {
                with_people += 1;
            } else {
                assert!(
                    !e.summary.uses_place_model(),
                    "no evidence: the generic model"
                );
            }
        }
        assert!(with_people > 0, "the route has people on held-out frames");
        // The same measure for the same model: the generic model's AP on a place's held-out
        // frames is the evaluator's, recomputed here for the first place.
        let e = &bank.entries()[0];
        let route = Route::open(&fx.route, None).unwrap();
        let lap = route.frames_of_lap(1);
        let times: Vec<f64> = lap.iter().map(|f| f.t).collect();
        let paths: Vec<PathBuf> = lap.iter().map(|f| f.path.clone()).collect();
        let map = map_frames_from_paths(&times, &paths, &descriptors_for(&[plan.place])).unwrap();
        let (_, held_frames) = held_out::split(plan.place, &map, 0, plan.size, 1).unwrap();
        assert_eq!(held_frames.len(), held as usize);
        assert!(!held_frames.contains(&0));
        let generic = ModelFile::read(&fx.generic).unwrap().to_model().unwrap();
        let cfg = placed_detector::detect::DetectorConfig {
            min_height: ModelGeometry::caltech().object_h,
            ..Default::default()
        };
        let mut det = placed_detector::detect::Detector::new();
        let (mut gt, mut dets) = (Vec::new(), Vec::new());
        for &j in &held_frames {
            let img = RgbImage::open(&lap[j].path).unwrap();
            let mut out = Vec::new();
            det.detect(&img.view(), &generic, &cfg, &mut out).unwrap();
            dets.extend(
                out.iter()
                    .map(|d| placed_eval::ScoredBox::from((lap[j].frame as u64, d))),
            );
            gt.extend(route.boxes(lap[j].frame).iter().copied());
        }
        let want = placed_eval::evaluate(&gt, &dets, &placed_eval::EvalOptions::default())
            .unwrap()
            .ap as f32;
        assert_eq!(e.summary.held_out.unwrap().generic_ap, want);
    }
}
