//! Times each stage of the channel computation and the pyramid on a 640x480 frame (one thread).
//! `cargo run --release -p placed-detector --example stages [WxH]`
use placed_detector::chns::{self, ChnsWorkspace, Resampler};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ChnsParams, ModelGeometry, PyramidParams};
use placed_detector::pyramid::Pyramid;
use std::time::Instant;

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
        return;
    }
    let mut luv = FeatureMap::new();
    t("rgb_to_luv", || chns::rgb_to_luv(&v, w, h, &mut luv));
    let mut sm = FeatureMap::zeros(w, h, 3);
    let mut scratch = Vec::new();
    t("conv_tri r=1 x3", || {
        for c in 0..3 {
            chns::conv_tri(luv.channel(c), w, h, 1.0, sm.channel_mut(c), &mut scratch)
        }
    });
    let (mut m, mut o, mut ms) = (vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]);
    t("gradient_mag", || {
        chns::gradient_mag(sm.as_slice(), w, h, 3, &mut m, &mut o, &mut scratch)
    });
    t("conv_tri r=5", || {
        chns::conv_tri(&m, w, h, 5.0, &mut ms, &mut scratch)
    });
    t("grad_mag_norm", || {
        chns::grad_mag_norm(&mut m.clone(), &ms, 0.005)
    });
    let mut hist = FeatureMap::new();
    t("grad_hist", || {
        chns::grad_hist(&m, &o, w, h, 4, 6, &mut hist, &mut scratch)
    });
    let rs = Resampler::new(w, h, w / 4, h / 4);
    let mut small = FeatureMap::zeros(w / 4, h / 4, 4);
    let mut row = Vec::new();
    t("shrink x4 (4 planes)", || {
        rs.map_channels(&sm, 0, 3, &mut small, 0, 1.0, &mut row);
    });
    let mut ws = ChnsWorkspace::new();
    let mut out = FeatureMap::new();
    t("chns_compute", || {
        chns::chns_compute(&v, &ChnsParams::default(), &mut ws, &mut out).unwrap()
    });
    let mut pyr = Pyramid::new();
    let mut p = PyramidParams::for_model(&ModelGeometry::inria());
    p.lambdas = Some([0.0, 0.1105, 0.1083]);
    t("pyramid", || pyr.compute(&v, &p).unwrap());
}
