//! The AVX2 soft-cascade kernel for full depth-2 models against the scalar loop, window for
//! window and bit for bit, on maps wide enough for many blocks of eight windows and models
//! whose windows stop after very different numbers of trees (so that blocks end with every
//! window stopped, with one window going on alone, and with several going to the last tree),
//! on rows of up to a few hundred windows.

use placed_detector::CpuLevel;
use placed_detector::boosted::{BoostedModel, TreeArrays, score_level};
use placed_detector::features::FeatureMap;
use placed_detector::params::ModelGeometry;

fn lcg(s: &mut u64) -> u32 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*s >> 33) as u32
}

/// `n` random full depth-2 trees over a 4x6-cell window of 3 channels; leaves drawn around
/// `bias` so that the running sums drift down (windows stop) or stay up (windows pass).
fn model(n: usize, seed: u64, bias: f32, casc_thr: f32) -> BoostedModel {
    let g = ModelGeometry {
        window_w: 16.0,
        window_h: 24.0,
        object_w: 12.0,
        object_h: 20.0,
        shrink: 4,
        stride: 4,
    };
    let mut s = seed;
    let mut t = TreeArrays {
        nodes: 7,
        tree_depth: 2,
        ..Default::default()
    };
    for _ in 0..n {
        for k in 0..7u32 {
            let internal = k < 3;
            t.fids.push(if internal {
                lcg(&mut s) % (4 * 6 * 3)
            } else {
                0
            });
            t.thrs.push(if internal {
                (lcg(&mut s) % 1000) as f32 / 1000.0
            } else {
                0.0
            });
            t.child.push(if internal { 2 * k + 2 } else { 0 });
            t.hs.push(bias + (lcg(&mut s) % 1001) as f32 / 1000.0 - 0.5);
        }
    }
    BoostedModel::new(g, 3, casc_thr, [0, 0], t).unwrap()
}

fn map(w: usize, h: usize, seed: u64) -> FeatureMap {
    let mut m = FeatureMap::zeros(w, h, 3);
    let mut s = seed;
    // Smooth regions with noise: neighbouring windows often agree, as on real levels.
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let base = (((x / 9 + y / 7 + c) % 3) as f32) * 0.3;
                let noise = (lcg(&mut s) % 300) as f32 / 1000.0;
                m.as_mut_slice()[c * w * h + y * w + x] = base + noise;
            }
        }
    }
    m
}

#[test]
fn the_simd_cascade_reports_the_scalar_windows_and_scores() {
    let levels: Vec<CpuLevel> = CpuLevel::supported()
        .into_iter()
        .filter(|&l| l != CpuLevel::Scalar)
        .collect();
    if levels.is_empty() {
        eprintln!("SKIPPED: no SIMD level on this CPU");
        assert!(
            std::env::var_os("CI").is_none(),
            "CI machines must have one"
        );
        return;
    }
    let mut passed = 0;
    let mut compared = 0;
    for (k, (bias, casc, n)) in [
        (0.0f32, -1.0f32, 200usize),
        (0.02, -1.0, 300),
        (-0.01, -0.5, 150),
        (0.05, -2.0, 64),
        (0.0, f32::NEG_INFINITY, 40),
        (0.0, -1.0, 3),
        (0.1, -1.0, 2),
    ]
    .into_iter()
    .enumerate()
    {
        let m = model(n, 17 + k as u64, bias, casc);
        for (w, h) in [(230usize, 20usize), (70, 40), (35, 12), (12, 9), (4, 6)] {
            let f = map(w, h, 5 + k as u64);
            let layout = m.layout(f.stride(), f.plane_len()).unwrap();
            let mut want = Vec::new();
            score_level(CpuLevel::Scalar, &m, &layout, &f.view(), &mut want).unwrap();
            for &level in &levels {
                let mut got = Vec::new();
                score_level(level, &m, &layout, &f.view(), &mut got).unwrap();
                assert_eq!(got.len(), want.len(), "{level} {w}x{h} model {k}");
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| (a.r, a.c) == (b.r, b.c)
                            && a.score.to_bits() == b.score.to_bits()),
                    "{level} {w}x{h} model {k}"
                );
                compared += 1;
            }
            let grid = m.grid(h, w);
            assert!(want.len() <= grid.rows * grid.cols);
            passed += want.len();
        }
    }
    assert!(compared > 0 && passed > 100, "{passed} windows passed");
}
