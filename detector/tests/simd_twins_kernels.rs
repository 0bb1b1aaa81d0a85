//! The hand-written AVX2 resampling and histogram kernels against their scalar twins, bit for
//! bit, on the shapes each specialisation handles: the resampler's horizontal pass with one
//! permute per tap (every block's taps within 8 sources: upsampling), two permutes and a
//! blend (within 16: mild shrinking), and gathers (wider), for each tap count it has an
//! instance for, with scratch rows exactly the source width and 16 longer; the 4x4-cell
//! histograms for every orientation count from 1 to 8, with orientations at and past the
//! ends of `[0, pi]` and NaN. On a CPU without AVX2 there is nothing to compare (said, and a
//! failure under CI).

use placed_detector::CpuLevel;
use placed_detector::features::FeatureMap;
use placed_detector::stages::{Resampler, grad_hist_at};

fn values(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            lo + (hi - lo) * ((s >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}

/// The levels to compare with the scalar one; empty (after saying so) without AVX2.
fn simd_levels() -> Vec<CpuLevel> {
    let v: Vec<CpuLevel> = CpuLevel::supported()
        .into_iter()
        .filter(|&l| l != CpuLevel::Scalar)
        .collect();
    if v.is_empty() {
        eprintln!("SKIPPED: this CPU has no SIMD level to compare with the scalar one");
        assert!(
            std::env::var_os("CI").is_none(),
            "CI machines must have a SIMD level"
        );
    }
    v
}

fn same(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn resampling_agrees_with_the_scalar_pass_for_every_tap_shape() {
    let levels = simd_levels();
    // (source, destination) sizes: 2x and 1.3x up (one permute per tap, 2 taps), exactly 1x
    // (1 tap), 0.9x and 0.6x (two permutes: 2 and 3 taps), 1/2 (3 taps), 1/4 (4 taps,
    // gathers), 1/3.3 (5 taps, gathers), and odd sizes throughout.
    let shapes = [
        ((97, 61), (194, 122)),
        ((192, 144), (384, 288)),
        ((150, 40), (197, 53)),
        ((64, 30), (64, 30)),
        ((200, 90), (180, 81)),
        ((203, 77), (121, 47)),
        ((160, 60), (80, 30)),
        ((384, 64), (96, 16)),
        ((331, 50), (100, 15)),
        ((9, 5), (23, 11)),
    ];
    let mut compared = 0;
    for (k, &((wa, ha), (wb, hb))) in shapes.iter().enumerate() {
        let src = values(wa * ha, k as u64 + 1, 0.0, 1.0);
        let rs = Resampler::new(wa, ha, wb, hb);
        for spare in [0, 16] {
            let mut want = vec![0f32; wb * hb];
            rs.plane_at(
                CpuLevel::Scalar,
                &src,
                &mut want,
                0.83,
                &mut vec![0.0; wa + spare],
            );
            for &level in &levels {
                let mut got = vec![0f32; wb * hb];
                rs.plane_at(level, &src, &mut got, 0.83, &mut vec![0.0; wa + spare]);
                assert!(
                    same(&want, &got),
                    "{wa}x{ha} -> {wb}x{hb}, {spare} spare, {level}"
                );
                compared += 1;
            }
        }
    }
    assert!(levels.is_empty() || compared == 2 * shapes.len() * levels.len());
}

#[test]
fn histograms_agree_with_the_scalar_cells_for_every_orientation_count() {
    let levels = simd_levels();
    let pi = std::f32::consts::PI;
    for (w, h) in [(64usize, 32usize), (36, 8), (45, 13), (4, 4)] {
        let mag = values(w * h, 11, 0.0, 2.0);
        let mut ori = values(w * h, 12, -0.1, pi + 0.1);
        // The ends of the range, and a NaN orientation (it lands in bin 0).
        for (i, v) in [0.0, pi, pi - 1e-6, f32::NAN, 1e-7].into_iter().enumerate() {
            if i * 7 < ori.len() {
                ori[i * 7] = v;
            }
        }
        for n_orients in 1..=8 {
            let mut scratch = Vec::new();
            let mut want = FeatureMap::new();
            grad_hist_at(
                CpuLevel::Scalar,
                &mag,
                &ori,
                w,
                h,
                4,
                n_orients,
                &mut want,
                &mut scratch,
            );
            for &level in &levels {
                let mut got = FeatureMap::new();
                grad_hist_at(
                    level,
                    &mag,
                    &ori,
                    w,
                    h,
                    4,
                    n_orients,
                    &mut got,
                    &mut scratch,
                );
                assert!(
                    same(want.as_slice(), got.as_slice()),
                    "{w}x{h}, {n_orients} orientations, {level}"
                );
            }
            let total: f32 = want.as_slice().iter().sum();
            assert!(total > 0.0, "{w}x{h}, {n_orients}: empty histograms");
        }
    }
}
