//! The 8-bit screen (`DetectorConfig::quant_margin`) against dense scoring on whole frames:
//! with a margin above the screen's error it finds exactly the dense detector's windows (before
//! NMS, whose order among near-equal scores depends on rounding), with the same scores up to
//! rounding, whichever kernel runs.

use placed_detector::nms::Detection;

/// Windows by position, for comparing sets.
fn by_window(v: &[Detection]) -> Vec<((u32, u32, u32), f32)> {
    let mut w: Vec<_> = v
        .iter()
        .map(|d| ((d.level, d.row, d.col), d.score))
        .collect();
    w.sort_by_key(|x| x.0);
    w
}

use placed_detector::CpuLevel;
use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_detector::image::RgbView;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;

fn frame(w: usize, h: usize, seed: u32) -> Vec<u8> {
    let mut s = seed;
    (0..w * h * 3)
        .map(|i| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let (x, y) = ((i / 3) % w, (i / 3) / w);
            // Bars and blobs, so that gradients and colours vary over the frame.
            let bar = if (x / 9 + y / 23) % 3 == 0 { 90 } else { 0 };
            (bar + (x * y / 97) % 120 + (s >> 27) as usize) as u8
        })
        .collect()
}

fn model(g: &ModelGeometry, seed: usize, bias: f32) -> Model {
    let n = g.cells_w() * g.cells_h() * 10;
    let w: Vec<f32> = (0..n)
        .map(|i| (((i + seed) * 7919) % 211) as f32 / 2000.0 - 0.0525)
        .collect();
    Model {
        geometry: g.clone(),
        lambdas: [0.0, 0.11, 0.11],
        packed: PackedModel::pack(g.cells_w(), g.cells_h(), 10, &w, bias).unwrap(),
        cascade: None,
    }
}

#[test]
fn the_screen_finds_the_dense_boxes() {
    for (g, seed, bias) in [
        (ModelGeometry::inria(), 1, -0.3),
        (ModelGeometry::caltech(), 5, 0.0),
    ] {
        let m = model(&g, seed, bias);
        for cpu in [CpuLevel::Scalar, CpuLevel::detect()] {
            let dense_cfg = DetectorConfig {
                threshold: 0.0,
                min_height: 60.0,
                nms_overlap: f32::INFINITY,
                // No cap: it would cut the two sets at slightly different scores.
                max_candidates: usize::MAX / 2,
                cpu,
                ..DetectorConfig::default()
            };
            let screen_cfg = DetectorConfig {
                quant_margin: Some(1.0),
                ..dense_cfg.clone()
            };
            let (w, h) = (256, 192);
            let mut det = Detector::new();
            let (mut dense, mut screened) = (Vec::new(), Vec::new());
            let mut compared = 0;
            for s in 0..3 {
                let f = frame(w, h, s);
                let v = RgbView::new(&f, w, h, w * 3).unwrap();
                let td = det.detect(&v, &m, &dense_cfg, &mut dense).unwrap();
                let ts = det.detect(&v, &m, &screen_cfg, &mut screened).unwrap();
                assert!(td.candidates > 0);
                assert!(ts.rescored >= ts.candidates);
                let (a, b) = (by_window(&dense), by_window(&screened));
                assert_eq!(a.len(), b.len(), "{cpu}: windows above threshold");
                for (a, b) in a.iter().zip(&b) {
                    assert_eq!(a.0, b.0, "{cpu}");
                    assert!((a.1 - b.1).abs() <= 1e-4 * (1.0 + a.1.abs()), "{a:?} {b:?}");
                }
                compared += dense.len();
            }
            assert!(compared > 10, "{cpu}: only {compared} boxes compared");
        }
    }
}

#[test]
fn a_margin_below_the_error_loses_windows_but_never_reports_a_wrong_score() {
    // With a negative margin the screen rescores only windows it scores well above the
    // threshold: fewer boxes, but each one the dense detector also reports.
    let g = ModelGeometry::inria();
    let m = model(&g, 3, -0.3);
    let cfg = DetectorConfig {
        threshold: 0.0,
        min_height: 60.0,
        nms_overlap: f32::INFINITY,
        max_candidates: usize::MAX / 2,
        ..DetectorConfig::default()
    };
    let tight = DetectorConfig {
        quant_margin: Some(-0.05),
        ..cfg.clone()
    };
    let f = frame(256, 192, 11);
    let v = RgbView::new(&f, 256, 192, 768).unwrap();
    let mut det = Detector::new();
    let (mut dense, mut few) = (Vec::new(), Vec::new());
    det.detect(&v, &m, &cfg, &mut dense).unwrap();
    det.detect(&v, &m, &tight, &mut few).unwrap();
    assert!(few.len() < dense.len(), "{} vs {}", few.len(), dense.len());
    for b in &few {
        let a = dense
            .iter()
            .find(|a| (a.level, a.row, a.col) == (b.level, b.row, b.col))
            .expect("a screened box the dense detector does not report");
        assert!((a.score - b.score).abs() <= 1e-4 * (1.0 + a.score.abs()));
    }
}
