//! Every channel stage compiled for each supported instruction set gives bit-identical output
//! to the portable build (the stages are the same Rust code, vectorised by the compiler; FMA
//! contraction is never applied, so rounding is the same). On a CPU with the portable level
//! only there is nothing to compare: each case says so, and fails under CI (`CI` set).

use placed_detector::CpuLevel;
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbView;
use placed_detector::stages::{self, Resampler};
use proptest::prelude::*;

fn img(w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut s = seed | 1;
    (0..w * h * 3)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u8
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn stages_agree_across_levels(w in 2usize..90, h in 2usize..70, seed in any::<u64>(), r in prop_oneof![Just(0.5f32), Just(1.0), Just(2.0), Just(5.0)]) {
        let data = img(w, h, seed);
        let v = RgbView::new(&data, w, h, w * 3).unwrap();
        let mut reference: Option<Vec<Vec<f32>>> = None;
        let mut compared = 0;
        for level in CpuLevel::supported() {
            let mut luv = FeatureMap::new();
            stages::rgb_to_luv_at(level, &v, w, h, &mut luv);
            let mut sm = FeatureMap::zeros(w, h, 3);
            let mut scratch = Vec::new();
            for c in 0..3 {
                stages::conv_tri_at(level, luv.channel(c), w, h, r, sm.channel_mut(c), &mut scratch);
            }
            let (mut m, mut o) = (vec![0f32; w * h], vec![0f32; w * h]);
            stages::gradient_mag_at(level, sm.as_slice(), w, h, 3, &mut m, &mut o, &mut scratch);
            let mut hist = FeatureMap::new();
            stages::grad_hist_at(level, &m, &o, w, h, 2, 6, &mut hist, &mut scratch);
            // bin 4 (the AVX2 kernel's case), with 6 and with 5 orientations.
            let mut hist4 = FeatureMap::new();
            stages::grad_hist_at(level, &m, &o, w, h, 4, 6, &mut hist4, &mut scratch);
            let mut hist45 = FeatureMap::new();
            stages::grad_hist_at(level, &m, &o, w, h, 4, 5, &mut hist45, &mut scratch);
            let (wb, hb) = ((w / 3).max(1), (h / 2).max(1));
            let rs = Resampler::new(w, h, wb, hb);
            let mut small = vec![0f32; wb * hb];
            let mut row = vec![0f32; w];
            rs.plane_at(level, &m, &mut small, 0.7, &mut row);
            // A pyramid-like mild shrink (taps within 16 sources per block of 8).
            let (wm, hm) = ((w * 4 / 5).max(1), (h * 5 / 6).max(1));
            let mild = Resampler::new(w, h, wm, hm);
            let mut mild_out = vec![0f32; wm * hm];
            let mut long_row = vec![0f32; w + 16];
            mild.plane_at(level, &m, &mut mild_out, 0.9, &mut long_row);
            let up = Resampler::new(w, h, w * 2 - 1, h + 3);
            let mut big = vec![0f32; (w * 2 - 1) * (h + 3)];
            up.plane_at(level, &m, &mut big, 1.3, &mut row);
            let outs = vec![luv.as_slice().to_vec(), sm.as_slice().to_vec(), m, o, hist.as_slice().to_vec(), small, big, hist4.as_slice().to_vec(), hist45.as_slice().to_vec(), mild_out];
            match &reference {
                None => reference = Some(outs),
                Some(r0) => {
                    prop_assert_eq!(r0.len(), outs.len());
                    for (k, (a, b)) in r0.iter().zip(&outs).enumerate() {
                        prop_assert_eq!(a.len(), b.len(), "stage {} size at {}", k, level);
                        prop_assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "stage {} differs at {}", k, level);
                    }
                    compared += 1;
                }
            }
        }
        // One level only (a CPU without AVX2+FMA, not aarch64): nothing was compared. Said
        // on every case; a failure under CI, whose machines must have a SIMD level.
        if compared == 0 {
            prop_assert!(
                std::env::var_os("CI").is_none(),
                "only {:?} is supported here: the SIMD twins compared nothing", CpuLevel::supported()
            );
            eprintln!("simd_twins: only {:?} is supported on this CPU: nothing compared", CpuLevel::supported());
        }
    }
}
