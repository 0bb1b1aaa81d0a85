//! Times each stage of the channel computation and the pyramid on a 640x480 frame (one thread).
//! `cargo run --release -p placed-detector --example stages [WxH]`
use placed_detector::chns::{self, ChnsWorkspace};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ChnsParams, ModelGeometry, PyramidParams};
use placed_detector::pyramid::Pyramid;
use placed_detector::stages::{self, Resampler};
use std::time::Instant;

/// Times `f` 15 times after a warm-up: median and minimum wall time.
fn t<F: FnMut()>(name: &str, mut f: F) {
    f();
    let mut v: Vec<f64> = (0..15)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    println!(
        "{name:28} median {:7.3} ms  min {:7.3} ms",
        v[v.len() / 2],
        v[0]
    );
}

fn main() {
    let arg = std::env::args().nth(1).unwrap_or("640x480".into());
    let only_pyramid = std::env::args().nth(2).as_deref() == Some("pyramid");
    let (w, h) = arg
        .split_once('x')
        .map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap()))
        .unwrap();
    let mut s = 1u64;
    let data: Vec<u8> = (0..w * h * 3)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((i % 640) as u64 / 3 + (s >> 60)) as u8
        })
        .collect();
    let img = RgbImage::from_raw(w, h, data).unwrap();
    let v = img.view();
    if only_pyramid {
        let mut pyr = Pyramid::new();
        let mut p = PyramidParams::for_model(&ModelGeometry::inria());
        p.lambdas = Some([0.0, 0.1105, 0.1083]);
        for _ in 0..10 {
            t("pyramid", || pyr.compute(&v, &p).unwrap());
        }
        phases(&mut pyr, &v, &p);
        return;
    }
    let mut luv = FeatureMap::new();
    t("rgb_to_luv", || stages::rgb_to_luv(&v, w, h, &mut luv));
    let mut sm = FeatureMap::zeros(w, h, 3);
    let mut scratch = Vec::new();
    t("conv_tri r=1 x3", || {
        for c in 0..3 {
            stages::conv_tri(luv.channel(c), w, h, 1.0, sm.channel_mut(c), &mut scratch)
        }
    });
    let (mut m, mut o, mut ms) = (vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]);
    t("gradient_mag", || {
        stages::gradient_mag(sm.as_slice(), w, h, 3, &mut m, &mut o, &mut scratch)
    });
    t("conv_tri r=5", || {
        stages::conv_tri(&m, w, h, 5.0, &mut ms, &mut scratch)
    });
    t("grad_mag_norm", || {
        stages::grad_mag_norm(&mut m.clone(), &ms, 0.005)
    });
    let mut hist = FeatureMap::new();
    t("grad_hist", || {
        stages::grad_hist(&m, &o, w, h, 4, 6, &mut hist, &mut scratch)
    });
    let rs = Resampler::new(w, h, w / 4, h / 4);
    let mut small = FeatureMap::zeros(w / 4, h / 4, 4);
    let mut row = Vec::new();
    t("shrink x4 (4 planes)", || {
        rs.map_channels(&sm, 0, 3, &mut small, 0, 1.0, &mut row);
    });
    // One approximated scale's work for one channel: 160x120 cells -> 147x110, then smoothing.
    {
        let (wa, ha, wb, hb) = (w / 4, h / 4, w / 4 * 147 / 160, h / 4 * 110 / 120);
        let src: Vec<f32> = (0..wa * ha).map(|i| (i % 7) as f32 * 0.1).collect();
        let rs = Resampler::new(wa, ha, wb, hb);
        let mut dst = vec![0f32; wb * hb];
        let mut row = vec![0f32; wa + 16];
        let lv = placed_detector::CpuLevel::detect();
        t("approx: resample x10", || {
            for _ in 0..10 {
                rs.plane_at(lv, &src, &mut dst, 0.9, &mut row)
            }
        });
        let mut sm = vec![0f32; wb * hb];
        t("approx: smooth r=1 x10", || {
            for _ in 0..10 {
                stages::conv_tri_at(lv, &dst, wb, hb, 1.0, &mut sm, &mut scratch)
            }
        });
    }
    let mut ws = ChnsWorkspace::new();
    let mut out = FeatureMap::new();
    let pc = ChnsParams::default();
    t("channels from LUV, planes", || {
        stages::compute_channels_planes(&luv, &pc, &mut ws, &mut out).unwrap()
    });
    t("channels from LUV, streamed", || {
        stages::compute_channels(&luv, &pc, &mut ws, &mut out).unwrap()
    });
    t("chns_compute", || {
        chns::chns_compute(&v, &ChnsParams::default(), &mut ws, &mut out).unwrap()
    });
    let mut pyr = Pyramid::new();
    let mut p = PyramidParams::for_model(&ModelGeometry::inria());
    p.lambdas = Some([0.0, 0.1105, 0.1083]);
    t("pyramid", || pyr.compute(&v, &p).unwrap());
    phases(&mut pyr, &v, &p);
}

/// Median of each pyramid phase over 15 frames.
fn phases(pyr: &mut Pyramid, v: &placed_detector::image::RgbView, p: &PyramidParams) {
    let mut runs: Vec<[f64; 5]> = (0..15)
        .map(|_| {
            pyr.compute(v, p).unwrap();
            let t = pyr.times();
            let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
            [
                ms(t.luv),
                ms(t.luv_resample),
                ms(t.channels),
                ms(t.approx),
                ms(t.smooth_pad),
            ]
        })
        .collect();
    let names = [
        "luv",
        "luv resample",
        "real channels",
        "approx",
        "smooth+pad",
    ];
    for (k, name) in names.iter().enumerate() {
        runs.sort_by(|a, b| a[k].total_cmp(&b[k]));
        println!(
            "  pyramid: {name:18} median {:7.3} ms",
            runs[runs.len() / 2][k]
        );
    }
}
