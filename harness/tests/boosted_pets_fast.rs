//! The boosted INRIA detector's pyramid options on PETS09-S2L1 frames 398-795 (people down to
//! 50 px, one octave up), each scored with `placectl eval --frames 398-795`'s protocol
//! against the exact path's numbers.
//!
//! - `upsampled_scale_options_on_pets` (ignored: 398 frames per option) reads the JPEG frames
//!   (or `djpeg`'s PPM files in `PLACED_PETS_PPM`, the same pixels) and the shared folder
//!   through placed-testkit (a skip outside CI, a failure under it, when missing). The exact
//!   path must give the reference's AP, LAMR and max F1
//!   (`eval_results.json`) within 0.005; the approximated one no more than 0.005 below the
//!   exact AP and F1 and within 0.03 of its LAMR, with a faster pyramid.
//!
//!   Measured (2026-12-21, load 5-6 on the 2-core machine): exact AP 0.8845 / LAMR 0.2767 /
//!   max F1 0.9333; approximated 0.8902 / 0.2580 / 0.9320 (+0.0057 / -0.0187 / -0.0013).
//! - `cascade_counts_on_pets` (ignored): the counting cascade on frames 398, 500 and 700 for
//!   both options (trees per window, windows still running after 1 to 2048 trees).

use placed_detector::CpuLevel;
use placed_detector::image::RgbImage;
use placed_detector::pyramid::{PyramidOptions, UpsampledScales};
use placed_eval::{
    DEFAULT_IOU, EvalOptions, FrameRange, FrameSelection, ScoredBox, evaluate, read_gt,
};
use placed_harness::bench::detect::trees::{TreeFrame, load_boosted};
use std::path::{Path, PathBuf};
use std::time::Duration;

const FIRST: u64 = 398;
const LAST: u64 = 795;

/// The shared folder, or `None` (a skip, reported by placed-testkit) when missing.
fn shared() -> Option<PathBuf> {
    placed_testkit::shared_with(
        "",
        &[
            "golden/acf-detect/detector_inria.json",
            "golden/acf-detect/eval_results.json",
            "data/pets09-s2l1/gt.csv",
        ],
    )
}

/// A binary PPM (`P6`, maxval 255) as `djpeg` writes it.
fn read_ppm(path: &Path) -> RgbImage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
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
    assert_eq!((fields[0].as_str(), fields[3].as_str()), ("P6", "255"));
    let (w, h) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    RgbImage::from_raw(w, h, bytes[i + 1..].to_vec()).unwrap()
}

fn option(name: &str) -> PyramidOptions {
    let upsampled = match name {
        "real" => UpsampledScales::Real,
        "approximated" => UpsampledScales::Approximated,
        other => panic!("unknown option {other}"),
    };
    PyramidOptions {
        upsampled,
        level_max: false,
    }
}

fn median_ms(v: &mut [Duration]) -> f64 {
    v.sort();
    v[v.len() / 2].as_secs_f64() * 1e3
}

#[test]
#[ignore = "398 PETS frames per pyramid option"]
fn upsampled_scale_options_on_pets() {
    let Some(shared) = shared() else { return };
    let model = shared.join("golden/acf-detect/detector_inria.json");
    let gt = shared.join("data/pets09-s2l1/gt.csv");
    let ppm = std::env::var_os("PLACED_PETS_PPM").map(PathBuf::from);
    let gt = read_gt(&gt).unwrap();
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(shared.join("golden/acf-detect/eval_results.json")).unwrap(),
    )
    .unwrap();
    let want = ["ap", "lamr", "max_f1"].map(|k| reference["inria_up1"][k].as_f64().unwrap());
    let names = "real,approximated";
    let frames: Vec<RgbImage> = (FIRST..=LAST)
        .map(|f| match &ppm {
            Some(dir) => read_ppm(&dir.join(format!("{f:06}.ppm"))),
            None => {
                RgbImage::open(&shared.join(format!("data/pets09-s2l1/frames/{f:06}.jpg"))).unwrap()
            }
        })
        .collect();
    let mut exact: Option<[f64; 3]> = None;
    let mut pyramid_ms = Vec::new();
    for name in names.split(',') {
        let opts = option(name);
        let acf = load_boosted(&model).unwrap();
        let p = acf.pyramid_for_min_height(50.0);
        let mut run = TreeFrame::new(acf);
        let mut out = Vec::new();
        let mut boxes = Vec::new();
        let (mut tp, mut tc, mut tt) = (Vec::new(), Vec::new(), Vec::new());
        for (k, img) in frames.iter().enumerate() {
            let t = run
                .detect(&img.view(), &p, &opts, CpuLevel::detect(), &mut out)
                .unwrap();
            tp.push(t.pyramid);
            tc.push(t.cascade);
            tt.push(t.total());
            boxes.extend(out.iter().map(|d| ScoredBox::from((FIRST + k as u64, d))));
        }
        let s = evaluate(
            &gt,
            &boxes,
            &EvalOptions {
                iou: DEFAULT_IOU,
                frames: FrameSelection::Range(FrameRange::new(FIRST, LAST).unwrap()),
            },
        )
        .unwrap()
        .summary();
        let got = [s.ap, s.lamr, s.max_f1];
        let base = *exact.get_or_insert(got);
        pyramid_ms.push(median_ms(&mut tp.clone()));
        println!(
            "{name}: AP {:.4} LAMR {:.4} max F1 {:.4} (against the first option {:+.4} / {:+.4} / \
             {:+.4}); median ms per frame: pyramid {:.2}, cascade {:.2}, total {:.2}",
            got[0],
            got[1],
            got[2],
            got[0] - base[0],
            got[1] - base[1],
            got[2] - base[2],
            median_ms(&mut tp),
            median_ms(&mut tc),
            median_ms(&mut tt),
        );
        if name == "real" {
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 0.005,
                    "exact path {got:?} vs the reference {want:?}"
                );
            }
        } else {
            assert!(
                got[0] >= base[0] - 0.005,
                "AP {} vs exact {}",
                got[0],
                base[0]
            );
            assert!(
                (got[1] - base[1]).abs() <= 0.03,
                "LAMR {} vs {}",
                got[1],
                base[1]
            );
            assert!(
                got[2] >= base[2] - 0.005,
                "F1 {} vs exact {}",
                got[2],
                base[2]
            );
        }
    }
    assert!(
        pyramid_ms[1] < pyramid_ms[0],
        "approximated pyramid {pyramid_ms:?} ms is not faster"
    );
}

#[test]
#[ignore = "cascade statistics on a few PETS frames"]
fn cascade_counts_on_pets() {
    use placed_detector::boosted::count::CascadeCounts;
    let Some(shared) = shared() else { return };
    let model = shared.join("golden/acf-detect/detector_inria.json");
    let acf = load_boosted(&model).unwrap();
    let p = acf.pyramid_for_min_height(50.0);
    let n = acf.model.n_trees();
    let mut run = TreeFrame::new(acf);
    for name in ["real", "approximated"] {
        let mut counts = CascadeCounts::new(n);
        for f in [398, 500, 700] {
            let img = RgbImage::open(&shared.join(format!("data/pets09-s2l1/frames/{f:06}.jpg")))
                .unwrap();
            run.detect(
                &img.view(),
                &p,
                &option(name),
                CpuLevel::detect(),
                &mut Vec::new(),
            )
            .unwrap();
            run.count(&mut counts).unwrap();
        }
        let s: Vec<String> = [1, 2, 4, 8, 16, 32, 64, 128, 512, 2048]
            .iter()
            .map(|&t| {
                format!(
                    "{t}:{:.4}",
                    counts.survivors(t) as f64 / counts.windows as f64
                )
            })
            .collect();
        println!(
            "{name}: {} windows, mean trees {:.2}, survivors {}",
            counts.windows,
            counts.mean_trees(),
            s.join(" ")
        );
    }
}
