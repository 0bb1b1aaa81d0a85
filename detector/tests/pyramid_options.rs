//! `Pyramid::compute_with` and `Pyramid::compute_each` with `PyramidOptions`: the default
//! options give `compute`'s levels bit for bit, `compute_each` hands over exactly those levels
//! in order, `UpsampledScales::Approximated` computes no real scale above 1 and leaves every
//! level from the first real scale at or below 1 unchanged, and the level maxima are tracked
//! or not as asked.

use placed_detector::image::RgbView;
use placed_detector::params::PyramidParams;
use placed_detector::pyramid::{Level, Pyramid, PyramidError, PyramidOptions, UpsampledScales};

/// A deterministic frame with edges at several scales (so every channel has content).
fn frame(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut s = seed | 1;
    (0..w * h * 3)
        .map(|i| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let (x, y) = ((i / 3) % w, (i / 3) / w);
            let block = if (x / 23 + y / 37) % 2 == 0 { 60 } else { 190 };
            (block + (s >> 60) as usize * 3 + (i % 3) * 10) as u8
        })
        .collect()
}

fn params(n_oct_up: usize) -> PyramidParams {
    PyramidParams {
        n_oct_up,
        lambdas: Some([0.0, 0.1158, 0.1158]),
        ..PyramidParams::default()
    }
}

fn same_bits(a: &Level, b: &Level) -> bool {
    let (x, y) = (a.data.view(), b.data.view());
    (x.width, x.height, x.channels) == (y.width, y.height, y.channels)
        && a.scale == b.scale
        && a.scale_hw == b.scale_hw
        && x.data
            .iter()
            .zip(y.data)
            .all(|(p, q)| p.to_bits() == q.to_bits())
}

fn opts(upsampled: UpsampledScales, level_max: bool) -> PyramidOptions {
    PyramidOptions {
        upsampled,
        level_max,
    }
}

#[test]
fn default_options_and_each_level_in_order_are_compute() {
    let (w, h) = (200, 260);
    let px = frame(w, h, 3);
    let img = RgbView::new(&px, w, h, w * 3).unwrap();
    for up in [0, 1] {
        let p = params(up);
        let mut a = Pyramid::new();
        a.compute(&img, &p).unwrap();
        let mut b = Pyramid::new();
        b.compute_with(&img, &p, &PyramidOptions::default())
            .unwrap();
        assert_eq!(a.levels().len(), b.levels().len());
        assert!(
            a.levels()
                .iter()
                .zip(b.levels())
                .all(|(x, y)| same_bits(x, y))
        );
        assert!(
            a.levels()
                .iter()
                .zip(b.levels())
                .all(|(x, y)| x.max.to_bits() == y.max.to_bits() && x.real == y.real)
        );
        // Each level handed over complete and in order.
        let mut c = Pyramid::new();
        let mut seen = Vec::new();
        c.compute_each(&img, &p, &PyramidOptions::default(), |i, lvl| {
            assert!(same_bits(lvl, &a.levels()[i]), "level {i}");
            seen.push(i);
            Ok::<(), PyramidError>(())
        })
        .unwrap();
        assert_eq!(seen, (0..a.levels().len()).collect::<Vec<_>>());
    }
}

#[test]
fn an_error_from_each_stops_the_pyramid() {
    let (w, h) = (160, 220);
    let px = frame(w, h, 5);
    let img = RgbView::new(&px, w, h, w * 3).unwrap();
    let mut pyr = Pyramid::new();
    let mut calls = 0;
    let r = pyr.compute_each(&img, &params(0), &PyramidOptions::default(), |i, _| {
        calls += 1;
        if i == 2 {
            Err(PyramidError::BadParams("stop"))
        } else {
            Ok(())
        }
    });
    assert_eq!(r, Err(PyramidError::BadParams("stop")));
    assert_eq!((calls, pyr.levels().len()), (3, 3));
    // Errors of the pyramid itself come through `each`'s error type.
    let tiny = RgbView::new(&px, 10, 10, w * 3).unwrap();
    let r = pyr.compute_each(&tiny, &params(0), &PyramidOptions::default(), |_, _| {
        Ok::<(), PyramidError>(())
    });
    assert!(matches!(r, Err(PyramidError::TooSmall { .. })));
}

#[test]
fn approximated_upsampled_scales_leave_the_rest_unchanged() {
    let (w, h) = (192, 256);
    let px = frame(w, h, 7);
    let img = RgbView::new(&px, w, h, w * 3).unwrap();
    let p = params(1);
    let mut real = Pyramid::new();
    real.compute_with(&img, &p, &opts(UpsampledScales::Real, true))
        .unwrap();
    let mut approx = Pyramid::new();
    approx
        .compute_with(&img, &p, &opts(UpsampledScales::Approximated, true))
        .unwrap();
    let (a, b) = (real.levels(), approx.levels());
    assert_eq!(a.len(), b.len());
    // The exact pyramid computes real channels at scale 2; the approximated one none above 1.
    assert!(a[0].real && a[0].scale > 1.9);
    assert!(b.iter().all(|l| !l.real || l.scale <= 1.0 + 1e-9));
    let first_real = b.iter().position(|l| l.real).unwrap();
    assert!((b[first_real].scale - 1.0).abs() < 1e-9);
    // Every level above it is approximated from it, with the exact pyramid's sizes; those
    // the exact pyramid takes from its scale-2 channels differ, the others (approximated
    // from scale 1 there too, and every level from scale 1 down) are the same bit for bit.
    let mut differ = 0;
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(
            (x.data.width(), x.data.height(), x.scale),
            (y.data.width(), y.data.height(), y.scale)
        );
        if i < first_real {
            assert!(!y.real && y.source == first_real, "level {i}");
        }
        if x.source == 0 {
            assert!(!same_bits(x, y), "scale {} should differ", x.scale);
            differ += 1;
        } else {
            assert!(same_bits(x, y), "scale {} should be the same", x.scale);
        }
    }
    assert!(differ >= 4 && differ < first_real, "{differ} levels differ");
    // No octave up: both are the same pyramid.
    let p0 = params(0);
    real.compute_with(&img, &p0, &opts(UpsampledScales::Real, true))
        .unwrap();
    approx
        .compute_with(&img, &p0, &opts(UpsampledScales::Approximated, true))
        .unwrap();
    assert!(
        real.levels()
            .iter()
            .zip(approx.levels())
            .all(|(x, y)| same_bits(x, y))
    );
}

#[test]
fn level_maxima_are_tracked_when_asked() {
    let (w, h) = (160, 200);
    let px = frame(w, h, 9);
    let img = RgbView::new(&px, w, h, w * 3).unwrap();
    let p = params(1);
    let mut pyr = Pyramid::new();
    pyr.compute_with(&img, &p, &opts(UpsampledScales::Approximated, true))
        .unwrap();
    for l in pyr.levels() {
        let max = l.data.view().data.iter().fold(0f32, |m, &v| m.max(v));
        assert_eq!(l.max.to_bits(), max.to_bits(), "scale {}", l.scale);
    }
    pyr.compute_with(&img, &p, &opts(UpsampledScales::Approximated, false))
        .unwrap();
    assert!(pyr.levels().iter().all(|l| l.max == f32::INFINITY));
}
