//! The toolbox's own INRIA detector (`../shared/golden/acf-detect/detector_inria.json`, 2048
//! boosted depth-2 trees) run by this engine on PETS09-S2L1 frames 398-795, people down to
//! 50 px (one octave up, as `acfModify(detector, 'nOctUp', 1)`), scored with the protocol of
//! `placectl eval --frames 398-795`, against the reference's own run of the same detector
//! (`eval_results.json`: AP 0.8846, LAMR 0.2764, max F1 0.9327).
//!
//! - `reference_detections_score_as_the_reference_says`: the reference's detections
//!   (`dets/inria_up1.csv`) through this evaluator give the reference's three numbers.
//! - `jpeg_decoding_against_the_reference`: our JPEG decoder (`libjpeg-turbo-rs`, a port of
//!   libjpeg-turbo) against the pixels the reference decoded (Octave's `imread`, libjpeg-turbo
//!   underneath): every sample equal.
//! - `boosted_inria_model_on_pets` (ignored: 398 frames, about 20 s in release): our
//!   detections, written as `placectl detect` writes them and read back, against the
//!   reference's numbers; prints the time per frame of the pyramid (by phase), the cascade and
//!   NMS (one thread). Set `PLACED_EVAL_OUT=DIR` to keep `dets.csv`.
//!
//!   Measured (2026-12-21): AP 0.8845 / LAMR 0.2767 / max F1 0.9333, the reference's run to
//!   0.0006 on each number. (With the `image` crate's JPEG decoder, which differs from
//!   libjpeg-turbo in about 12% of the samples by up to 4, LAMR was 0.2842: its low-FPPI end
//!   rests on the few highest-scoring false positives, 0.01 FPPI being 4 boxes over 398
//!   frames.) The test asserts 0.005 on each number. `PLACED_PETS_PPM=DIR` reads the frames
//!   from PPM files instead (e.g. decoded by libjpeg-turbo's `djpeg`: `for f in $(seq -f %06g
//!   398 795); do djpeg -outfile DIR/$f.ppm ../shared/data/pets09-s2l1/frames/$f.jpg; done`),
//!   after checking that frames 398, 500 and 700 are the reference's `rgb.u8` byte for byte.
//!
//! All skip, saying so, when `../shared` is absent (fail under CI).

mod common;

use placed_detector::boosted::{BoostedConfig, BoostedDetector, acf_detector_from_json};
use placed_detector::image::RgbImage;
use placed_eval::{
    DEFAULT_IOU, EvalOptions, EvalSummary, FrameRange, FrameSelection, ScoredBox, evaluate,
    read_dets, read_gt, write_dets,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const FIRST: u64 = 398;
const LAST: u64 = 795;

/// `(golden/acf-detect, data/pets09-s2l1)`, or `None` (a skip) when either is missing.
fn dirs() -> Option<(PathBuf, PathBuf)> {
    let golden = placed_testkit::shared_with(
        "golden/acf-detect",
        &[
            "detector_inria.json",
            "eval_results.json",
            "dets/inria_up1.csv",
        ],
    )?;
    let data = common::shared_dir("data/pets09-s2l1")?;
    Some((golden, data))
}

/// `placectl eval --gt GT --dets DETS --frames 398-795`'s options.
fn protocol() -> EvalOptions {
    EvalOptions {
        iou: DEFAULT_IOU,
        frames: FrameSelection::Range(FrameRange::new(FIRST, LAST).unwrap()),
    }
}

/// The reference's numbers for `inria_up1`: (AP, LAMR, max F1, ground truth, detections).
fn reference_numbers(golden: &Path) -> (f64, f64, f64, u64, u64) {
    let text = std::fs::read_to_string(golden.join("eval_results.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let r = &v["inria_up1"];
    let f = |k: &str| r[k].as_f64().unwrap();
    let n = |k: &str| r[k].as_u64().unwrap();
    (f("ap"), f("lamr"), f("max_f1"), n("n_gt"), n("n_dt"))
}

fn numbers(s: &EvalSummary) -> [f64; 3] {
    [s.ap, s.lamr, s.max_f1]
}

#[test]
fn reference_detections_score_as_the_reference_says() {
    let Some((golden, data)) = dirs() else { return };
    let gt = read_gt(data.join("gt.csv")).unwrap();
    let dets = read_dets(golden.join("dets/inria_up1.csv")).unwrap();
    let s = evaluate(&gt, &dets, &protocol()).unwrap().summary();
    let (ap, lamr, f1, n_gt, n_dt) = reference_numbers(&golden);
    println!(
        "reference detections (dets/inria_up1.csv) through placed-eval: AP {:.4} LAMR {:.4} max \
         F1 {:.4}; reference {ap:.4} / {lamr:.4} / {f1:.4}",
        s.ap, s.lamr, s.max_f1
    );
    assert_eq!(s.n_frames, LAST - FIRST + 1);
    assert_eq!(s.counts.gt_total as u64, n_gt);
    assert_eq!(s.counts.dt_total as u64, n_dt);
    for (got, want, what) in [
        (s.ap, ap, "AP"),
        (s.lamr, lamr, "LAMR"),
        (s.max_f1, f1, "F1"),
    ] {
        assert!((got - want).abs() < 1e-9, "{what}: {got} vs {want}");
    }
}

/// Median and mean of durations, in milliseconds.
fn ms(v: &[Duration]) -> (f64, f64) {
    let mut x: Vec<f64> = v.iter().map(|d| d.as_secs_f64() * 1e3).collect();
    x.sort_by(f64::total_cmp);
    (x[x.len() / 2], x.iter().sum::<f64>() / x.len() as f64)
}

/// The pixels the reference decoded for frame `f` (`rgb.u8`, column-major `(y, x, c)`) as
/// interleaved RGB rows.
fn reference_rgb(golden: &Path, f: u64, w: usize, h: usize) -> Vec<u8> {
    let cm = std::fs::read(golden.join(format!("frame_{f:06}/rgb.u8"))).unwrap();
    assert_eq!(cm.len(), w * h * 3);
    let mut out = vec![0u8; w * h * 3];
    for c in 0..3 {
        for x in 0..w {
            for y in 0..h {
                out[(y * w + x) * 3 + c] = cm[y + h * (x + w * c)];
            }
        }
    }
    out
}

/// A binary PPM (`P6`, maxval 255) as `djpeg` writes it.
fn read_ppm(path: &Path) -> RgbImage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Four whitespace-separated header fields, then one whitespace byte, then the samples.
    let (mut fields, mut i) = (Vec::new(), 0);
    while fields.len() < 4 {
        while bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(std::str::from_utf8(&bytes[start..i]).unwrap().to_string());
    }
    assert_eq!(
        (fields[0].as_str(), fields[3].as_str()),
        ("P6", "255"),
        "{}",
        path.display()
    );
    let (w, h) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    RgbImage::from_raw(w, h, bytes[i + 1..].to_vec()).unwrap()
}

#[test]
#[ignore = "398 frames through the boosted INRIA model (about 20 s in release)"]
fn boosted_inria_model_on_pets() {
    let Some((golden, data)) = dirs() else { return };
    let text = std::fs::read_to_string(golden.join("detector_inria.json")).unwrap();
    let acf = acf_detector_from_json(&text).unwrap();
    let p = acf.pyramid_for_min_height(50.0);
    assert_eq!(p.n_oct_up, 1);
    let cfg = BoostedConfig {
        nms_overlap: acf.nms_overlap,
        ..BoostedConfig::default()
    };
    let ppm = std::env::var_os("PLACED_PETS_PPM").map(PathBuf::from);
    let frames = data.join("frames");
    let load = |f: u64| match &ppm {
        Some(dir) => read_ppm(&dir.join(format!("{f:06}.ppm"))),
        None => RgbImage::open(&frames.join(format!("{f:06}.jpg"))).unwrap(),
    };
    let first = load(FIRST);
    let (w, h) = (first.width, first.height);
    if let Some(dir) = &ppm {
        for f in [398, 500, 700] {
            assert!(
                load(f).data == reference_rgb(&golden, f, w, h),
                "{}: frame {f} is not the reference's decoding",
                dir.display()
            );
        }
    }
    let source = match &ppm {
        Some(dir) => format!("libjpeg-turbo's pixels ({})", dir.display()),
        None => "our decoder's pixels".to_string(),
    };
    let mut det = BoostedDetector::new();
    let mut out = Vec::new();
    det.warm_up(w, h, &acf.model, &p, &cfg, &mut out).unwrap();

    let mut boxes: Vec<ScoredBox> = Vec::new();
    let mut times: [Vec<Duration>; 10] = Default::default();
    let mut candidates = 0;
    for f in FIRST..=LAST {
        let t0 = Instant::now();
        let img = load(f);
        let decode = t0.elapsed();
        let t = det
            .detect_with(&img.view(), &acf.model, &p, &cfg, &mut out)
            .unwrap();
        let pt = det.pyramid().times();
        for (v, d) in times.iter_mut().zip([
            t.pyramid,
            t.cascade,
            t.nms,
            t.pyramid + t.cascade + t.nms,
            decode,
            pt.luv,
            pt.luv_resample,
            pt.channels,
            pt.approx,
            pt.smooth_pad,
        ]) {
            v.push(d);
        }
        candidates += t.candidates;
        boxes.extend(out.iter().map(|d| ScoredBox::from((f, d))));
    }
    let n = (LAST - FIRST + 1) as usize;

    // dets.csv as `placectl detect` writes it, read back as `placectl eval` reads it.
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("PLACED_EVAL_OUT").map_or(tmp.path().to_path_buf(), Into::into);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dets.csv");
    let mut buf = Vec::new();
    write_dets(&mut buf, &boxes).unwrap();
    std::fs::write(&path, &buf).unwrap();
    let gt = read_gt(data.join("gt.csv")).unwrap();
    let dets = read_dets(&path).unwrap();
    let s = evaluate(&gt, &dets, &protocol()).unwrap().summary();
    let (ap, lamr, f1, _, n_dt) = reference_numbers(&golden);

    let m = times.each_ref().map(|v| ms(v));
    let positions: usize = det
        .pyramid()
        .levels()
        .iter()
        .map(|l| acf.model.grid(l.data.height(), l.data.width()))
        .map(|g| g.rows * g.cols)
        .sum();
    println!(
        "boosted INRIA model (nOctUp 1) on PETS {FIRST}-{LAST} from {source}: {} detections \
         ({n_dt} in the reference's run), {:.0} windows per frame before NMS; AP {:.4} LAMR \
         {:.4} max F1 {:.4}; reference {ap:.4} / {lamr:.4} / {f1:.4}; differences {:+.4} / \
         {:+.4} / {:+.4}",
        dets.len(),
        candidates as f64 / n as f64,
        s.ap,
        s.lamr,
        s.max_f1,
        s.ap - ap,
        s.lamr - lamr,
        s.max_f1 - f1,
    );
    println!(
        "ms per frame, one thread, median (mean): pyramid {:.1} ({:.1}), cascade {:.1} ({:.1}) \
         over {positions} window positions, NMS {:.2} ({:.2}), total {:.1} ({:.1}); decoding \
         {:.1} (not in the total)",
        m[0].0, m[0].1, m[1].0, m[1].1, m[2].0, m[2].1, m[3].0, m[3].1, m[4].0,
    );
    println!(
        "pyramid phases, median ms: RGB to LUV {:.1}, LUV resampling {:.1}, channels at the 4 \
         real scales {:.1}, 25 approximated scales {:.1}, smoothing and padding the real ones \
         {:.1}",
        m[5].0, m[6].0, m[7].0, m[8].0, m[9].0,
    );
    if std::env::var_os("PLACED_EVAL_OUT").is_some() {
        println!("detections in {}", path.display());
    }
    for (got, want, tol, what) in [
        (s.ap, ap, 0.005, "AP"),
        (s.lamr, lamr, 0.005, "LAMR"),
        (s.max_f1, f1, 0.005, "max F1"),
    ] {
        assert!(
            (got - want).abs() <= tol,
            "{what}: {got:.4} vs the reference's {want:.4} ({:?})",
            numbers(&s)
        );
    }
}

/// Our JPEG decoding (`RgbImage::open`) against the reference's (Octave's `imread`) on the
/// three frames whose decoded pixels the golden data holds: every sample equal.
#[test]
fn jpeg_decoding_against_the_reference() {
    let Some((golden, data)) = dirs() else { return };
    for f in [398u64, 500, 700] {
        let img = RgbImage::open(&data.join(format!("frames/{f:06}.jpg"))).unwrap();
        let want = reference_rgb(&golden, f, img.width, img.height);
        let (mut equal, mut worst, mut sum) = (0usize, 0u8, 0u64);
        for (&a, &b) in img.data.iter().zip(&want) {
            let d = a.abs_diff(b);
            equal += usize::from(d == 0);
            worst = worst.max(d);
            sum += d as u64;
        }
        let n = want.len();
        let pct = 100.0 * equal as f64 / n as f64;
        println!(
            "frame {f}: decoded samples equal to the reference's {pct:.2}%, mean |d| {:.3}, \
             worst {worst}",
            sum as f64 / n as f64
        );
        assert_eq!(worst, 0, "frame {f}: {pct:.2}% of the samples equal");
    }
}
