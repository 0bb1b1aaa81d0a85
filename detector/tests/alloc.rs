//! The hot path allocates nothing once its buffers are sized: a counting global allocator
//! watches `Detector::detect` on frames of a resolution it has already seen.

use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_detector::image::RgbView;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;

#[global_allocator]
static A: placed_testkit::alloc::Counting = placed_testkit::alloc::Counting;

use placed_testkit::alloc::allocations;

fn frame(w: usize, h: usize, seed: u32) -> Vec<u8> {
    let mut s = seed;
    (0..w * h * 3)
        .map(|i| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            ((i / 3 % w) as u32 / 4 + (s >> 28)) as u8
        })
        .collect()
}

#[test]
fn detect_allocates_nothing_after_warm_up() {
    no_allocation_after_warm_up(None);
}

#[test]
fn screened_detect_allocates_nothing_after_warm_up() {
    no_allocation_after_warm_up(Some(0.5));
}

/// Dense scoring (`quant_margin = None`) or the 8-bit screen.
fn no_allocation_after_warm_up(quant_margin: Option<f32>) {
    let g = ModelGeometry::inria();
    let n = g.cells_w() * g.cells_h() * 10;
    let w: Vec<f32> = (0..n)
        .map(|i| ((i * 7919) % 101) as f32 / 1000.0 - 0.05)
        .collect();
    let model = Model {
        geometry: g.clone(),
        lambdas: [0.0, 0.11, 0.11],
        packed: PackedModel::pack(g.cells_w(), g.cells_h(), 10, &w, 0.0).unwrap(),
        cascade: None,
    };
    // A threshold every window passes, so that the candidate cap and NMS have real work;
    // min height 50 px upsamples one octave.
    let cfg = DetectorConfig {
        threshold: -1.0,
        max_candidates: 3000,
        quant_margin,
        ..DetectorConfig::default()
    };
    let (fw, fh) = (320, 240);
    let frames: Vec<Vec<u8>> = (0..4).map(|s| frame(fw, fh, s)).collect();
    let mut det = Detector::new();
    let mut out = Vec::new();
    det.warm_up(fw, fh, &model, &cfg, &mut out).unwrap();
    for f in &frames {
        // a first pass over the actual frames may still grow the candidate vector
        det.detect(
            &RgbView::new(f, fw, fh, fw * 3).unwrap(),
            &model,
            &cfg,
            &mut out,
        )
        .unwrap();
    }
    let before = allocations();
    let mut total = 0;
    for _ in 0..3 {
        for f in &frames {
            let v = RgbView::new(f, fw, fh, fw * 3).unwrap();
            det.detect(&v, &model, &cfg, &mut out).unwrap();
            total += out.len();
        }
    }
    let after = allocations();
    assert!(total > 0, "the test should exercise NMS");
    assert_eq!(
        after - before,
        0,
        "{} allocations in 12 frames after warm-up",
        after - before
    );
    // A smaller frame fits the buffers too.
    let small = frame(200, 150, 9);
    let before = allocations();
    det.detect(
        &RgbView::new(&small, 200, 150, 600).unwrap(),
        &model,
        &cfg,
        &mut out,
    )
    .unwrap();
    // The scale plan of a new resolution is built once (a handful of allocations), not per frame.
    let first = allocations() - before;
    let before = allocations();
    det.detect(
        &RgbView::new(&small, 200, 150, 600).unwrap(),
        &model,
        &cfg,
        &mut out,
    )
    .unwrap();
    assert_eq!(
        allocations() - before,
        0,
        "second frame at a new resolution allocated (first: {first})"
    );
}
