//! `acfTrain`'s protocol on real data: INRIA's positive crops and people-free images.
//!
//! - `a_small_model_mines_and_separates_held_out_windows`: stages [8, 64, 256] from 600 INRIA
//!   people and their mirror images and 19 negative images; mining finds negatives, the false
//!   positives per image fall from stage to stage, the detector loads and runs, round-trips
//!   through the toolbox's JSON, and separates held-out people (other INRIA crops) from
//!   windows of the 19 other negative images far better than chance.
//! - `window_features_are_what_the_toolbox_trains_on`: the toolbox's own INRIA detector
//!   separates our features of held-out INRIA people from background windows.
//! - `a_seed_gives_the_same_trees_on_any_thread_count`: pools of 1 and 2 threads.
//! - `bad_inputs_are_errors`.
//! - `full_protocol_on_pets` and `full_protocol_with_pets_negatives_on_pets` (ignored, minutes):
//!   the INRIA detector's options on all 2,416 crops and the 38 negative images (the second
//!   adds PETS frames 1-397 as negatives, people masked out, mined at 50 px), then the detector
//!   on PETS frames 398-795 at 50 px; writes the model (toolbox JSON) and `dets.csv` to
//!   `$PLACED_ACF_OUT` (default `/tmp/placed-acf-train/<name>`) for `placectl eval`.
//!   `PLACED_ACF_PETS_STEP=k` takes every k-th PETS frame as a negative (default every one),
//!   `PLACED_ACF_AVOID=x` drops candidate negatives overlapping a person by IoU `x` or more
//!   (default the toolbox's 0.1).
//!
//!   Measured (2026-12-21, 2 shared cores, load 4-6), then `placectl eval --gt
//!   ../shared/data/pets09-s2l1/gt.csv --dets DIR/dets.csv --frames 398-795`:
//!   - 38 images: trained in 28.5 s (3,725 negatives at the end: 950 per stage at most);
//!     AP 0.508, LAMR 0.840, max F1 0.555, 259 boxes per frame; the toolbox's own INRIA
//!     detector 0.8845 / 0.2767 / 0.9333 with 8 per frame (trained on 1,218 INRIA negative
//!     images: 5,000 new negatives per stage, 10,000 accumulated). Detecting took 636 s on 2
//!     threads: a weak model's windows run deep into the soft cascade.
//!   - every PETS frame 1-397 added (IoU 0.1): 189 s, AP 0.029 (max recall 0.43). The camera
//!     is static, so the same background boxes top every frame (the final model's best box
//!     in frames 50 and 500 alike is [678, 61, 20, 50]): mining takes the same few places
//!     frame after frame.
//!   - every 20th frame (`PLACED_ACF_PETS_STEP=20`): IoU 0.1: AP 0.473, LAMR 0.815, F1
//!     0.536; no overlap with a person at all (`PLACED_ACF_AVOID=0.000001`): 0.556 / 0.770 /
//!     0.629.
//!
//! The INRIA folder holds every person followed by its exact mirror image (`crop001001a` and
//! `b`, `c` and `d`, ...): the tests take the first of each pair and let training flip them,
//! the full runs take the whole folder unflipped (the same windows in the same order).
//!
//! All skip, saying so, when `../shared` is absent (fail under CI).

use placed_detector::boosted::{BoostedConfig, BoostedDetector, acf_detector_from_json};
use placed_detector::image::RgbImage;
use placed_trainer::acf_train::{
    AcfTrainError, AcfTrainEvent, AcfTrainParams, AcfTrained, acf_train, false_positives,
    read_images, read_negatives, to_acf_json, window_features, window_score,
};
use placed_trainer::hnm::NegImage;
use placed_trainer::rng::SplitMix64;
use placed_trainer::trainset::images_in;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `(INRIA crops sorted by name, negative images sorted by name)`, or `None` (a skip).
fn data() -> Option<(Vec<PathBuf>, Vec<PathBuf>)> {
    let pos = placed_testkit::shared("data/inria-person/train-pos-96x160")?;
    let neg = placed_testkit::shared("data/negatives")?;
    Some((images_in(&pos).unwrap(), images_in(&neg).unwrap()))
}

/// The first of each mirror pair among `paths[range]` (even positions of the folder).
fn originals(paths: &[PathBuf], range: std::ops::Range<usize>) -> Vec<PathBuf> {
    paths[range].iter().step_by(2).cloned().collect()
}

/// Random windows the size of the protocol's negative crops
/// (192x128, the object at its own scale) from `negs`, `per` per image.
fn negative_windows(negs: &[NegImage], per: usize, seed: u64) -> Vec<RgbImage> {
    let (cw, ch) = (128usize, 192usize);
    let mut r = SplitMix64::new(seed);
    let mut out = Vec::new();
    for n in negs {
        let img = &n.image;
        for _ in 0..per {
            let x0 = r.below((img.width - cw + 1) as u64) as usize;
            let y0 = r.below((img.height - ch + 1) as u64) as usize;
            let mut data = Vec::with_capacity(cw * ch * 3);
            for y in y0..y0 + ch {
                data.extend_from_slice(
                    &img.data[(y * img.width + x0) * 3..(y * img.width + x0 + cw) * 3],
                );
            }
            out.push(RgbImage::from_raw(cw, ch, data).unwrap());
        }
    }
    out
}

/// Window scores (no cascade) of `windows` under the trained model.
fn scores(t: &AcfTrained, windows: &[RgbImage]) -> Vec<f32> {
    let (g, p) = (t.detector.model.geometry(), &t.detector.pyramid);
    windows
        .iter()
        .map(|w| {
            window_score(
                &t.detector.model,
                &window_features(&w.view(), g, p).unwrap(),
            )
            .unwrap()
        })
        .collect()
}

/// The area under the ROC curve: the chance that a positive outscores a negative.
fn auc(pos: &[f32], neg: &[f32]) -> f64 {
    let mut wins = 0f64;
    for &p in pos {
        for &n in neg {
            wins += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (pos.len() * neg.len()) as f64
}

#[test]
fn a_small_model_mines_and_separates_held_out_windows() {
    let Some((pos, neg)) = data() else { return };
    let t0 = Instant::now();
    let positives = read_images(&originals(&pos, 0..1200)).unwrap();
    let every_other =
        |first: usize| -> Vec<PathBuf> { neg.iter().skip(first).step_by(2).cloned().collect() };
    let train_negs = read_negatives(&every_other(0)).unwrap();
    let test_negs = read_negatives(&every_other(1)).unwrap();
    assert_eq!(
        (positives.len(), train_negs.len(), test_negs.len()),
        (600, 19, 19)
    );
    let params = AcfTrainParams {
        n_weak: vec![8, 64, 256],
        ..AcfTrainParams::inria()
    };
    let mut events = Vec::new();
    let t = acf_train(&positives, &train_negs, &params, &mut |e| events.push(e)).unwrap();
    let train_s = t0.elapsed().as_secs_f64();

    // The protocol as it ran.
    assert_eq!(t.positives, 1200, "600 people and their mirror images");
    assert_eq!(t.stages.len(), 3);
    let lambdas = t.detector.pyramid.lambdas.unwrap();
    assert!(
        lambdas[0].abs() < 0.02 && lambdas[1] > 0.05 && lambdas[1] == lambdas[2],
        "{lambdas:?}"
    );
    let s = &t.stages;
    assert_eq!(
        s[0].new_negatives,
        19 * 25,
        "stage 0: a grid of nPerNeg per image"
    );
    assert_eq!(s[0].negatives, s[0].new_negatives);
    for k in 1..3 {
        assert!(s[k].new_negatives > 0, "stage {k} mined nothing");
        assert!(s[k].new_negatives <= 19 * 25, "at most nPerNeg per image");
        assert_eq!(
            s[k].negatives,
            s[k - 1].negatives + s[k].new_negatives,
            "below nAccNeg every negative is kept"
        );
    }
    let fp_final = false_positives(&t.detector, &t.detector.pyramid, &train_negs, 0.1).unwrap();
    let fp_final = fp_final.iter().sum::<usize>() as f64 / train_negs.len() as f64;
    let fp: Vec<f64> = vec![
        s[1].false_positives_per_image().unwrap(),
        s[2].false_positives_per_image().unwrap(),
        fp_final,
    ];
    for st in s {
        println!(
            "stage {}: {} trees, {} pos, {} neg ({} new), fp/img of the previous detector {:?}, \
             train fp {:.4} fn {:.4}, {:.2} s",
            st.stage,
            st.trees,
            st.positives,
            st.negatives,
            st.new_negatives,
            st.false_positives_per_image(),
            st.train_fp,
            st.train_fn,
            st.seconds
        );
    }
    println!("false positives per training negative image after 8, 64, 256 trees: {fp:?}");
    assert!(
        fp[1] < 0.95 * fp[0] && fp[2] < 0.95 * fp[1],
        "false positives per image do not fall: {fp:?}"
    );
    let n_started = events
        .iter()
        .filter(|e| matches!(e, AcfTrainEvent::StageStarted { .. }))
        .count();
    let n_done = events
        .iter()
        .filter(|e| matches!(e, AcfTrainEvent::StageDone(_)))
        .count();
    assert_eq!((n_started, n_done), (3, 3));
    assert!(matches!(
        events[0],
        AcfTrainEvent::Positives { windows: 1200, .. }
    ));

    // The detector: 256 depth-2 trees with cascCal, running over whole images.
    let m = &t.detector.model;
    assert_eq!(m.n_trees(), 256);
    assert_eq!(m.max_depth(), 2);
    assert_eq!(m.trees().tree_depth, t.clf.tree_depth);
    assert_eq!(t.detector.nms_overlap, 0.65);
    let mut out = Vec::new();
    let img = &test_negs[0].image;
    BoostedDetector::new()
        .detect_with(
            &img.view(),
            m,
            &t.detector.pyramid,
            &BoostedConfig::default(),
            &mut out,
        )
        .unwrap();
    assert!(out.iter().all(|d| d.score > m.casc_thr()));
    // The toolbox's JSON export reads back to the same model and pyramid.
    let back = acf_detector_from_json(&to_acf_json(&t)).unwrap();
    assert_eq!(back.model.trees(), m.trees());
    assert_eq!(back.pyramid, t.detector.pyramid);
    assert_eq!(back.nms_overlap, t.detector.nms_overlap);

    // Held out: 400 windows of other people (INRIA crops 2000-2399, other photos) and 40
    // random windows of each of the 19 other negative images.
    let held = read_images(&pos[2000..2400]).unwrap();
    let sp = scores(&t, &held);
    let sn = scores(&t, &negative_windows(&test_negs, 40, 7));
    let tp = sp.iter().filter(|&&v| v > 0.0).count() as f64 / sp.len() as f64;
    let tn = sn.iter().filter(|&&v| v <= 0.0).count() as f64 / sn.len() as f64;
    let a = auc(&sp, &sn);
    println!(
        "held out: {} people scored > 0: {:.3}; {} negative windows scored <= 0: {:.3}; \
         balanced accuracy {:.3}; AUC {a:.4} (chance 0.5); trained in {train_s:.1} s",
        sp.len(),
        tp,
        sn.len(),
        tn,
        (tp + tn) / 2.0
    );
    assert!(a > 0.9, "AUC {a}");
    assert!(
        (tp + tn) / 2.0 > 0.8,
        "balanced accuracy {}",
        (tp + tn) / 2.0
    );
}

/// The toolbox's own INRIA detector (trained on `chnsCompute1` features of INRIA people)
/// through [`window_features`] and [`window_score`]: if the features or their order differed
/// from what the toolbox trained on, its trees would not separate these windows.
#[test]
fn window_features_are_what_the_toolbox_trains_on() {
    let Some((pos, neg)) = data() else { return };
    let Some(golden) = placed_testkit::shared_with("golden/acf-detect", &["detector_inria.json"])
    else {
        return;
    };
    let text = std::fs::read_to_string(golden.join("detector_inria.json")).unwrap();
    let acf = acf_detector_from_json(&text).unwrap();
    let g = acf.model.geometry();
    let score = |ws: &[RgbImage]| -> Vec<f32> {
        ws.iter()
            .map(|w| {
                let x = window_features(&w.view(), g, &acf.pyramid).unwrap();
                window_score(&acf.model, &x).unwrap()
            })
            .collect()
    };
    let people = score(&read_images(&pos[2000..2200]).unwrap());
    let negs = read_negatives(&neg.iter().skip(1).step_by(2).cloned().collect::<Vec<_>>()).unwrap();
    let background = score(&negative_windows(&negs, 10, 3));
    let tp = people.iter().filter(|&&v| v > 0.0).count() as f64 / people.len() as f64;
    let tn = background.iter().filter(|&&v| v <= 0.0).count() as f64 / background.len() as f64;
    let a = auc(&people, &background);
    println!(
        "the toolbox's INRIA detector on our window features: {} people scored > 0: {tp:.3}; \
         {} background windows <= 0: {tn:.3}; AUC {a:.4}",
        people.len(),
        background.len()
    );
    assert!(tp > 0.95 && tn > 0.99 && a > 0.995, "{tp} {tn} {a}");
}

#[test]
fn a_seed_gives_the_same_trees_on_any_thread_count() {
    let Some((pos, neg)) = data() else { return };
    let positives = read_images(&originals(&pos, 0..120)).unwrap();
    let negs = read_negatives(&neg[..4]).unwrap();
    let params = AcfTrainParams {
        n_weak: vec![4, 16],
        ..AcfTrainParams::inria()
    };
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let p = AcfTrainParams {
            seed,
            ..params.clone()
        };
        pool.install(|| acf_train(&positives, &negs, &p, &mut |_| {}).unwrap())
    };
    let (a, b) = (run(1, 0), run(2, 0));
    assert_eq!(a.detector.model.trees(), b.detector.model.trees());
    assert_eq!(a.clf, b.clf);
    assert_eq!(a.detector.pyramid, b.detector.pyramid);
    let counts = |t: &AcfTrained| {
        t.stages
            .iter()
            .map(|s| (s.negatives, s.new_negatives, s.false_positives))
            .collect::<Vec<_>>()
    };
    assert_eq!(counts(&a), counts(&b));
    // Another seed: another order of images and other features tried at each node.
    let c = run(2, 1);
    assert_ne!(c.detector.model.trees(), a.detector.model.trees());
}

#[test]
fn bad_inputs_are_errors() {
    let Some((pos, neg)) = data() else { return };
    let positives = read_images(&originals(&pos, 0..20)).unwrap();
    let negs = read_negatives(&neg[..1]).unwrap();
    let p = AcfTrainParams {
        n_weak: vec![2],
        ..AcfTrainParams::inria()
    };
    let train = |pos: &[RgbImage], negs: &[NegImage], p: &AcfTrainParams| {
        acf_train(pos, negs, p, &mut |_| {})
    };
    let data_err = |r: Result<AcfTrained, AcfTrainError>, what: &str| match r {
        Err(AcfTrainError::Data(m)) => println!("{what}: {m}"),
        other => panic!("{what}: {:?}", other.map(|t| t.stages)),
    };
    data_err(train(&[], &negs, &p), "no positive");
    data_err(train(&positives, &[], &p), "no negative");
    let small = RgbImage::from_raw(60, 128, vec![0; 60 * 128 * 3]).unwrap();
    data_err(
        train(&[small], &negs, &p),
        "positive narrower than the window",
    );
    let tiny = NegImage {
        image: RgbImage::from_raw(200, 90, vec![0; 200 * 90 * 3]).unwrap(),
        avoid: Vec::new(),
    };
    data_err(
        train(&positives, &[tiny], &p),
        "negative lower than the object",
    );
    let covered = AcfTrainParams {
        avoid_overlap: 0.0,
        ..p.clone()
    };
    let boxed = vec![NegImage {
        image: negs[0].image.clone(),
        avoid: vec![[0.0, 0.0, 1.0, 1.0]],
    }];
    data_err(
        train(&positives, &boxed, &covered),
        "every candidate avoided",
    );
    for (what, bad) in [
        ("decreasing stages", vec![8, 4]),
        ("repeated stage", vec![8, 8]),
        ("no stage", vec![]),
        ("a stage of 0 trees", vec![0]),
    ] {
        let q = AcfTrainParams {
            n_weak: bad,
            ..p.clone()
        };
        assert!(
            matches!(train(&positives, &negs, &q), Err(AcfTrainError::Params(_))),
            "{what}"
        );
    }
    let q = AcfTrainParams {
        n_per_neg: 0,
        ..p.clone()
    };
    assert!(matches!(
        train(&positives, &negs, &q),
        Err(AcfTrainError::Params(_))
    ));
    let mut q = p.clone();
    q.pyramid.chns.shrink = 8;
    assert!(matches!(
        train(&positives, &negs, &q),
        Err(AcfTrainError::Params(_))
    ));
    let mut q = p.clone();
    q.tree.n_bins = 300;
    assert!(matches!(
        train(&positives, &negs, &q),
        Err(AcfTrainError::Params(_))
    ));
    assert!(read_images(&[PathBuf::from("/nonexistent/x.png")]).is_err());
}

// ------------------------------------------------------------------ full runs (ignored)

const FIRST: u64 = 398;
const LAST: u64 = 795;

/// PETS's ground truth: per frame, the boxes `[x, y, w, h]` (ignore regions included).
fn pets_gt(path: &Path) -> std::collections::BTreeMap<u64, Vec<[f32; 4]>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut m = std::collections::BTreeMap::<u64, Vec<[f32; 4]>>::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let v = |i: usize| f[i].trim().parse::<f32>().unwrap();
        m.entry(f[0].trim().parse().unwrap())
            .or_default()
            .push([v(1), v(2), v(3), v(4)]);
    }
    m
}

fn out_dir(name: &str) -> PathBuf {
    let base = std::env::var_os("PLACED_ACF_OUT")
        .map_or_else(|| PathBuf::from("/tmp/placed-acf-train"), PathBuf::from);
    let d = base.join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Trains with the INRIA detector's options on all 2,416 crops (unflipped: the folder holds
/// the mirror images) and `extra` negatives beside the 38 images, writes the model, runs it on
/// PETS 398-795 at 50 px and writes `dets.csv`.
fn full_run(name: &str, extra: Vec<NegImage>, mine_min_height: Option<f64>) {
    let Some((pos, neg)) = data() else { return };
    let Some(pets) = placed_testkit::shared_with("data/pets09-s2l1", &["gt.csv", "frames"]) else {
        return;
    };
    let dir = out_dir(name);
    let t0 = Instant::now();
    let positives = read_images(&pos).unwrap();
    let mut negs = read_negatives(&neg).unwrap();
    negs.extend(extra);
    let load_s = t0.elapsed().as_secs_f64();
    // `PLACED_ACF_AVOID`: the IoU with a box to avoid at which a candidate negative is
    // dropped (the toolbox's 0.1 by default).
    let avoid_overlap = std::env::var("PLACED_ACF_AVOID")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.1);
    let params = AcfTrainParams {
        flip: false,
        mine_min_height,
        avoid_overlap,
        ..AcfTrainParams::inria()
    };
    let mut log = |e: AcfTrainEvent| match e {
        AcfTrainEvent::Sampling { .. } => {}
        e => eprintln!("[{:7.1} s] {e:?}", t0.elapsed().as_secs_f64()),
    };
    let t = acf_train(&positives, &negs, &params, &mut log).unwrap();
    drop(positives);
    let json = to_acf_json(&t);
    std::fs::write(dir.join("model.json"), &json).unwrap();
    let acf = acf_detector_from_json(&json).unwrap();
    assert_eq!(acf.model.trees(), t.detector.model.trees());
    for s in &t.stages {
        println!(
            "stage {}: {} trees, {} pos, {} neg ({} new from {} images), fp/img of the previous \
             detector {:?} ({:?} cascade windows), train fp {:.4} fn {:.4}, sampling {:.1} s, \
             boosting {:.1} s",
            s.stage,
            s.trees,
            s.positives,
            s.negatives,
            s.new_negatives,
            s.images,
            s.false_positives_per_image(),
            s.cascade_windows,
            s.train_fp,
            s.train_fn,
            s.sampling_seconds,
            s.boosting_seconds
        );
    }
    println!(
        "{name}: trained in {:.1} s (images read in {load_s:.1} s), lambdas {:?}",
        t.seconds, t.detector.pyramid.lambdas
    );

    // PETS 398-795, people down to 50 px, as the imported detector is evaluated.
    let p = acf.pyramid_for_min_height(50.0);
    let cfg = BoostedConfig {
        nms_overlap: acf.nms_overlap,
        ..BoostedConfig::default()
    };
    let t1 = Instant::now();
    let frames: Vec<u64> = (FIRST..=LAST).collect();
    use rayon::prelude::*;
    let per_frame: Vec<String> = frames
        .par_iter()
        .map_init(
            || (BoostedDetector::new(), Vec::new()),
            |(det, out), &f| {
                let img = RgbImage::open(&pets.join(format!("frames/{f:06}.jpg"))).unwrap();
                det.detect_with(&img.view(), &acf.model, &p, &cfg, out)
                    .unwrap();
                out.iter()
                    .map(|d| {
                        format!(
                            "{f},{:.2},{:.2},{:.2},{:.2},{:.5}\n",
                            d.x, d.y, d.w, d.h, d.score
                        )
                    })
                    .collect()
            },
        )
        .collect();
    let mut csv = String::from("frame,x,y,w,h,score\n");
    for s in &per_frame {
        csv.push_str(s);
    }
    std::fs::write(dir.join("dets.csv"), csv).unwrap();
    println!(
        "{name}: detected on {} PETS frames in {:.1} s; wrote {} and {}",
        frames.len(),
        t1.elapsed().as_secs_f64(),
        dir.join("model.json").display(),
        dir.join("dets.csv").display()
    );
}

#[test]
#[ignore = "the full protocol: 2,720 trees on 2,416 positives, then 398 PETS frames (minutes)"]
fn full_protocol_on_pets() {
    full_run("inria", Vec::new(), None);
}

#[test]
#[ignore = "the full protocol with PETS frames 1-397 as negatives (minutes)"]
fn full_protocol_with_pets_negatives_on_pets() {
    let Some(pets) = placed_testkit::shared_with("data/pets09-s2l1", &["gt.csv", "frames"]) else {
        return;
    };
    let gt = pets_gt(&pets.join("gt.csv"));
    let step: u64 = std::env::var("PLACED_ACF_PETS_STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let paths: Vec<PathBuf> = (1..FIRST)
        .step_by(step as usize)
        .map(|f| pets.join(format!("frames/{f:06}.jpg")))
        .collect();
    let frames: Vec<u64> = (1..FIRST).step_by(step as usize).collect();
    let extra: Vec<NegImage> = read_images(&paths)
        .unwrap()
        .into_iter()
        .zip(&frames)
        .map(|(image, f)| NegImage {
            image,
            avoid: gt.get(f).cloned().unwrap_or_default(),
        })
        .collect();
    full_run("inria-pets-negatives", extra, Some(50.0));
}
