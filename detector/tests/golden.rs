//! The engine against the outputs of Dollar's toolbox in `../shared/golden/acf-toolbox/`
//! (see its README for the layout and tolerances). Skips, saying so, when `../shared` is absent
//! (fails under CI).

use placed_detector::chns::{self, ChnsWorkspace};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ChnsParams, ModelGeometry, PyramidParams};
use placed_detector::pyramid::{self, Pyramid, get_scales};
use placed_detector::stages::{self, Resampler};
use std::path::{Path, PathBuf};

/// `../shared/golden/acf-toolbox`: `None`, reported as a skip, when it is missing outside CI;
/// under CI that fails the test (`placed_testkit::shared`).
fn golden_dir() -> Option<PathBuf> {
    placed_testkit::shared("golden/acf-toolbox")
}

const IMAGES: [&str; 4] = [
    "a_640x480",
    "b_160x120_noise",
    "c_64x128_figure",
    "d_97x61_noise",
];

/// A golden array: (height, width, channels) and values indexed (c, y, x).
struct Golden {
    h: usize,
    w: usize,
    c: usize,
    v: Vec<f32>,
}

impl Golden {
    fn load(path: &Path) -> Golden {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path.with_extension("json")).unwrap())
                .unwrap();
        let h = meta["height"].as_u64().unwrap() as usize;
        let w = meta["width"].as_u64().unwrap() as usize;
        let c = meta["channels"].as_u64().unwrap_or(1) as usize;
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(bytes.len(), h * w * c * 4, "{}", path.display());
        let v = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Golden { h, w, c, v }
    }
    /// Column-major (y, x, c) -> value.
    fn at(&self, c: usize, y: usize, x: usize) -> f32 {
        self.v[y + self.h * (x + self.w * c)]
    }
}

#[allow(clippy::too_many_arguments)]
/// Compares channels `c0..c0+n` of `ours` to golden channels `g0..g0+n`; returns the worst
/// absolute error and panics when it exceeds `tol` (absolute, scaled by max(1, |ref|) if `rel`).
fn compare(
    name: &str,
    ours: &FeatureMap,
    c0: usize,
    g: &Golden,
    g0: usize,
    n: usize,
    tol: f32,
    rel: bool,
) -> f32 {
    assert_eq!((ours.width(), ours.height()), (g.w, g.h), "{name}: size");
    let mut worst = 0f32;
    let mut at = (0, 0, 0, 0.0, 0.0);
    for c in 0..n {
        for y in 0..g.h {
            for x in 0..g.w {
                let (a, b) = (ours.get(c0 + c, y, x), g.at(g0 + c, y, x));
                let mut e = (a - b).abs();
                if rel {
                    e /= b.abs().max(1.0);
                }
                if e > worst || !e.is_finite() {
                    worst = e;
                    at = (c, y, x, a, b);
                }
            }
        }
    }
    assert!(
        worst <= tol,
        "{name}: worst error {worst} > {tol} at (c,y,x)=({},{},{}): ours {} golden {}",
        at.0,
        at.1,
        at.2,
        at.3,
        at.4
    );
    worst
}

/// Mean and worst absolute error over channels; asserts both bounds and prints them.
#[allow(clippy::too_many_arguments)]
fn compare_mean(
    name: &str,
    ours: &FeatureMap,
    c0: usize,
    g: &Golden,
    g0: usize,
    n: usize,
    mean_tol: f64,
    max_tol: f32,
) {
    assert_eq!((ours.width(), ours.height()), (g.w, g.h), "{name}: size");
    for c in 0..n {
        let (mut sum, mut worst) = (0f64, 0f32);
        for y in 0..g.h {
            for x in 0..g.w {
                let e = (ours.get(c0 + c, y, x) - g.at(g0 + c, y, x)).abs();
                assert!(e.is_finite(), "{name}: non-finite");
                sum += e as f64;
                worst = worst.max(e);
            }
        }
        let mean = sum / (g.w * g.h) as f64;
        eprintln!(
            "{name} channel {}: mean |err| {mean:.2e}, max {worst:.2e}",
            g0 + c
        );
        assert!(
            mean <= mean_tol && worst <= max_tol,
            "{name} channel {}: mean {mean} (tol {mean_tol}), max {worst} (tol {max_tol})",
            g0 + c
        );
    }
}

/// A golden array as tight planes (our layout).
fn to_planes(g: &Golden) -> FeatureMap {
    let mut m = FeatureMap::zeros(g.w, g.h, g.c);
    for c in 0..g.c {
        let p = m.channel_mut(c);
        for y in 0..g.h {
            for x in 0..g.w {
                p[y * g.w + x] = g.at(c, y, x);
            }
        }
    }
    m
}

fn plane_map(v: &[f32], w: usize, h: usize) -> FeatureMap {
    let mut m = FeatureMap::zeros(w, h, 1);
    m.as_mut_slice().copy_from_slice(&v[..w * h]);
    m
}

fn load_image(dir: &Path, name: &str) -> RgbImage {
    RgbImage::open(&dir.join("images").join(format!("{name}.png"))).unwrap()
}

#[test]
fn every_stage_matches_the_toolbox_on_all_four_images() {
    let Some(dir) = golden_dir() else { return };
    let p = ChnsParams::default();
    for name in IMAGES {
        let img = load_image(&dir, name);
        let g = |f: &str| Golden::load(&dir.join("chns").join(name).join(format!("{f}.f32")));
        let (w, h) = (img.width - img.width % 4, img.height - img.height % 4);
        let mut luv = FeatureMap::new();
        stages::rgb_to_luv(&img.view(), w, h, &mut luv);
        let gl = g("full_rgb2luv");
        compare(&format!("{name} L"), &luv, 0, &gl, 0, 1, 1e-5, false);
        compare(&format!("{name} UV"), &luv, 1, &gl, 1, 2, 1e-3, false);

        // Smoothing alone, on the toolbox's own LUV.
        let mut sm = FeatureMap::zeros(w, h, 3);
        let mut scratch = Vec::new();
        let gl_planes = to_planes(&gl);
        for c in 0..3 {
            stages::conv_tri(
                gl_planes.channel(c),
                w,
                h,
                1.0,
                sm.channel_mut(c),
                &mut scratch,
            );
        }
        let gs = g("full_luv_convTri1");
        compare(&format!("{name} smooth"), &sm, 0, &gs, 0, 3, 1e-5, false);

        // Gradients on the toolbox's own smoothed LUV, so that this stage is tested alone.
        let mut gin = FeatureMap::zeros(w, h, 3);
        for c in 0..3 {
            for y in 0..h {
                for x in 0..w {
                    gin.channel_mut(c)[y * w + x] = gs.at(c, y, x);
                }
            }
        }
        let (mut m, mut o) = (vec![0f32; w * h], vec![0f32; w * h]);
        stages::gradient_mag(gin.as_slice(), w, h, 3, &mut m, &mut o, &mut scratch);
        let gm_un = g("full_gradmag_unnormalized");
        compare(
            &format!("{name} M unnormalised"),
            &plane_map(&m, w, h),
            0,
            &gm_un,
            0,
            1,
            1e-3,
            true,
        );
        if name == "a_640x480" {
            let ex = g("full_gradmag_unnormalized_exact");
            compare(
                &format!("{name} M unnormalised exact"),
                &plane_map(&m, w, h),
                0,
                &ex,
                0,
                1,
                1e-5,
                true,
            );
        }
        // Normalisation alone, on the toolbox's unnormalised magnitude (it divides with SSE rcp).
        let mut mref = to_planes(&gm_un).as_slice().to_vec();
        let mut s = vec![0f32; w * h];
        stages::conv_tri(&mref.clone(), w, h, 5.0, &mut s, &mut scratch);
        stages::grad_mag_norm(&mut mref, &s, 0.005);
        compare(
            &format!("{name} M normalised"),
            &plane_map(&mref, w, h),
            0,
            &g("full_gradmag_M"),
            0,
            1,
            1e-3,
            true,
        );
        if name == "a_640x480" {
            // Ours vs the double-precision file: 1.1e-4 relative at worst, at one pixel where an
            // independent float64 computation from `full_gradmag_unnormalized_exact` (numpy:
            // triangle r=5, symmetric edges) gives our value, not the file's.
            stages::conv_tri(&m.clone(), w, h, 5.0, &mut s, &mut scratch);
            stages::grad_mag_norm(&mut m, &s, 0.005);
            compare(
                &format!("{name} M exact"),
                &plane_map(&m, w, h),
                0,
                &g("full_gradmag_M_exact"),
                0,
                1,
                2e-4,
                true,
            );
        }
        // Orientation is acos of gx/|g| looked up in a table of step 1e-4; the reference takes
        // 1/|g| from SSE rsqrt (~1e-4 relative), which near gx/|g| = +-1 moves the angle by up to
        // ~0.02 rad. So compare the table's argument, cos(O), where the gradient is not
        // negligible (the orientation of a zero gradient is arbitrary).
        let go = g("full_gradmag_O");
        let mut worst = 0f32;
        for y in 0..h {
            for x in 0..w {
                if gm_un.at(0, y, x) < 1e-4 {
                    continue;
                }
                let d = (o[y * w + x].cos() - go.at(0, y, x).cos()).abs();
                worst = worst.max(d);
            }
        }
        assert!(worst < 5e-4, "{name} O: worst |cos O - cos O_ref| {worst}");

        // Shrinking colour alone, on the toolbox's smoothed LUV.
        let rs = Resampler::new(w, h, w / 4, h / 4);
        let mut small = FeatureMap::zeros(w / 4, h / 4, 3);
        let mut row = Vec::new();
        rs.map_channels(&to_planes(&gs), 0, 3, &mut small, 0, 1.0, &mut row);
        compare(
            &format!("{name} colour shrink"),
            &small,
            0,
            &g("color_luv_shrink4"),
            0,
            3,
            1e-5,
            false,
        );

        // The whole of chnsCompute from RGB. L is exact; U and V carry the reference's SSE `rcp`
        // error (up to 7e-4). That error, differentiated and then divided by the local gradient
        // energy (normalisation), reaches the magnitude and histogram channels amplified in
        // flat regions, and where two colour channels nearly tie for the largest gradient it
        // can pick the other channel's orientation. So those channels are held to a mean error
        // (every stage above is held tightly on the reference's own inputs).
        let mut ws = ChnsWorkspace::new();
        let mut out = FeatureMap::new();
        chns::chns_compute(&img.view(), &p, &mut ws, &mut out).unwrap();
        let all = g("all_concat_shrink4");
        assert_eq!(all.c, 10);
        compare(&format!("{name} chns L"), &out, 0, &all, 0, 1, 1e-5, false);
        compare(&format!("{name} chns UV"), &out, 1, &all, 1, 2, 1e-3, false);
        compare_mean(
            &format!("{name} chns M+hist"),
            &out,
            3,
            &all,
            3,
            7,
            1e-3,
            0.1,
        );
    }
}

#[test]
fn histograms_and_resampling_match_tightly_on_reference_inputs() {
    // Fed the toolbox's own M and O, histograms and shrinking must agree to ~1e-5.
    let Some(dir) = golden_dir() else { return };
    for name in IMAGES {
        let g = |f: &str| Golden::load(&dir.join("chns").join(name).join(format!("{f}.f32")));
        let (gm, go) = (g("full_gradmag_M"), g("full_gradmag_O"));
        let (w, h) = (gm.w, gm.h);
        let mut m = vec![0f32; w * h];
        let mut o = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                m[y * w + x] = gm.at(0, y, x);
                o[y * w + x] = go.at(0, y, x);
            }
        }
        let mut hist = FeatureMap::new();
        stages::grad_hist(&m, &o, w, h, 4, 6, &mut hist, &mut Vec::new());
        compare(
            &format!("{name} hist (ref input)"),
            &hist,
            0,
            &g("gradhist_shrink4"),
            0,
            6,
            1e-5,
            false,
        );
        let rs = Resampler::new(w, h, w / 4, h / 4);
        let mut small = FeatureMap::zeros(w / 4, h / 4, 1);
        let mut row = vec![0f32; w];
        rs.plane(&m, small.channel_mut(0), 1.0, &mut row);
        compare(
            &format!("{name} M shrink (ref input)"),
            &small,
            0,
            &g("gradmag_shrink4"),
            0,
            1,
            1e-5,
            false,
        );
    }
}

fn pyramid_meta(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("pyramid/pyramid_meta.json")).unwrap())
        .unwrap()
}

fn golden_pyramid_params(meta: &serde_json::Value) -> PyramidParams {
    let mut p = PyramidParams::for_model(&ModelGeometry::inria());
    assert_eq!(p.pad, [16, 12]);
    assert_eq!(p.min_ds, [100, 41]);
    p.lambdas = None;
    let _ = meta;
    p
}

#[test]
fn pyramid_scales_sizes_and_values_match() {
    let Some(dir) = golden_dir() else { return };
    let meta = pyramid_meta(&dir);
    let img = load_image(&dir, "a_640x480");
    let (scales, hw) = get_scales(8, 0, [100, 41], 4, img.height, img.width);
    let gs: Vec<f64> = meta["scales"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(scales.len(), gs.len());
    for (a, b) in scales.iter().zip(&gs) {
        assert!((a - b).abs() < 1e-9, "scale {a} vs {b}");
    }
    for (a, b) in hw.iter().zip(meta["scaleshw"].as_array().unwrap()) {
        assert!(
            (a[0] - b[0].as_f64().unwrap()).abs() < 1e-12
                && (a[1] - b[1].as_f64().unwrap()).abs() < 1e-12
        );
    }
    let p = golden_pyramid_params(&meta);
    let mut pyr = Pyramid::new();
    pyr.compute(&img.view(), &p).unwrap();
    let levels = pyr.levels();
    assert_eq!(levels.len(), 19);
    // Lambdas estimated from real scales 9 and 17 (1-based) as the toolbox does.
    let gl: Vec<f64> = meta["lambdas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let l = pyr.lambdas();
    assert!(
        (l[0] as f64 - gl[0]).abs() < 1e-4,
        "lambda colour {} vs {}",
        l[0],
        gl[0]
    );
    for t in 1..3 {
        assert!(
            ((l[t] as f64 - gl[t]) / gl[t]).abs() < 1e-3,
            "lambda {t}: {} vs {}",
            l[t],
            gl[t]
        );
    }
    let real: Vec<u64> = meta["is_real_scale"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let src: Vec<u64> = meta["source_real_scale_index_1based"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let sizes = meta["channel_sizes_hwc_padded"].as_array().unwrap();
    for (i, lvl) in levels.iter().enumerate() {
        assert_eq!(lvl.real, real[i] == 1, "scale {i} real");
        assert_eq!(lvl.source as u64 + 1, src[i], "scale {i} source");
        let sz = sizes[i].as_array().unwrap();
        assert_eq!(
            (lvl.data.height() as u64, lvl.data.width() as u64),
            (sz[0].as_u64().unwrap(), sz[1].as_u64().unwrap()),
            "scale {i} size"
        );
        let g = Golden::load(&dir.join(format!("pyramid/scale_{:02}.f32", i + 1)));
        let name = format!("pyramid scale {}", i + 1);
        compare(&format!("{name} L"), &lvl.data, 0, &g, 0, 1, 1e-4, false);
        compare(&format!("{name} UV"), &lvl.data, 1, &g, 1, 2, 1e-3, false);
        // See `every_stage_matches...` for why gradient channels are held to a mean here.
        compare_mean(&format!("{name} M+hist"), &lvl.data, 3, &g, 3, 7, 1e-3, 0.1);
    }
}

#[test]
fn pyramid_stages_match_tightly_on_reference_inputs() {
    // Scale 1 is the toolbox's chnsCompute output smoothed and padded; scales 2-5 are
    // approximated from it with the golden lambdas. Fed `all_concat_shrink4` (which is those
    // real channels), smoothing, padding and the power-law approximation must agree to ~1e-5.
    let Some(dir) = golden_dir() else { return };
    let meta = pyramid_meta(&dir);
    let raw = to_planes(&Golden::load(
        &dir.join("chns/a_640x480/all_concat_shrink4.f32"),
    ));
    let gl: Vec<f32> = meta["lambdas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let scales: Vec<f64> = meta["scales"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let unpadded = meta["channel_sizes_hw_unpadded"].as_array().unwrap();
    let (mut out, mut tmp, mut scratch, mut row) =
        (FeatureMap::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..5 {
        let g = Golden::load(&dir.join(format!("pyramid/scale_{:02}.f32", i + 1)));
        let src = if i == 0 {
            raw.clone()
        } else {
            let sz = unpadded[i].as_array().unwrap();
            let (h, w) = (
                sz[0].as_u64().unwrap() as usize,
                sz[1].as_u64().unwrap() as usize,
            );
            let rs = Resampler::new(raw.width(), raw.height(), w, h);
            let mut a = FeatureMap::new();
            pyramid::approximate(
                &rs,
                &raw,
                scales[0],
                scales[i],
                [gl[0], gl[1], gl[2]],
                6,
                &mut a,
                &mut row,
            );
            a
        };
        pyramid::smooth_and_pad(&src, 1.0, 4, 3, 3, &mut out, &mut tmp, &mut scratch);
        compare(
            &format!("scale {} from reference channels", i + 1),
            &out,
            0,
            &g,
            0,
            10,
            1e-5,
            true,
        );
    }
}

#[test]
fn exact_scales_check_resampling_alone() {
    // `napprox0_scale_XX`: those scales computed for real (nApprox = 0), padded and smoothed.
    let Some(dir) = golden_dir() else { return };
    let img = load_image(&dir, "a_640x480");
    let mut p = PyramidParams::for_model(&ModelGeometry::inria());
    p.n_approx = 0;
    let mut pyr = Pyramid::new();
    pyr.compute(&img.view(), &p).unwrap();
    for i in [2usize, 5, 19] {
        let g = Golden::load(&dir.join(format!("pyramid/napprox0_scale_{i:02}.f32")));
        let lvl = &pyr.levels()[i - 1];
        assert!(lvl.real);
        compare(
            &format!("napprox0 {i} L"),
            &lvl.data,
            0,
            &g,
            0,
            1,
            1e-4,
            false,
        );
        compare(
            &format!("napprox0 {i} UV"),
            &lvl.data,
            1,
            &g,
            1,
            2,
            1e-3,
            false,
        );
        compare_mean(
            &format!("napprox0 {i} M+hist"),
            &lvl.data,
            3,
            &g,
            3,
            7,
            1e-3,
            0.1,
        );
    }
}
