//! The boosted-tree scorer and NMS against Dollar's toolbox (`acfDetect` with its INRIA model,
//! `../shared/golden/acf-detect/`, see its README). Skips, saying so, when `../shared` is
//! absent (fails under CI).
//!
//! - On frame 398's channel arrays of scales 6, 9 and 11 (exactly what `acfDetect1` received),
//!   every kernel reports exactly the windows of `raw_bbs.csv` for that scale, in its order,
//!   with bit-identical scores, `acfDetect1`'s boxes and the mapped image boxes equal.
//! - `nms_maxg` on the reference's raw boxes of frames 398, 500 and 700 gives `final_bbs.csv`.
//! - From the reference's decoded pixels of those frames, the whole path (`BoostedDetector`:
//!   our pyramid, the cascade, NMS) gives the reference's scales exactly, about 98% of its raw
//!   windows (scores within a few tenths: our gradient channels are exact where the toolbox's
//!   are SSE approximations) and the same final boxes; and it allocates nothing after warm-up.

use placed_detector::CpuLevel;
use placed_detector::boosted::{
    AcfDetector, BoostedConfig, BoostedDetector, BoostedModel, BoostedWindow,
    acf_detector_from_json, from_acf_json, score_level,
};
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::nms::{Detection, nms_maxg};
use placed_detector::params::{ChnsParams, PyramidParams};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

const FRAMES: [&str; 3] = ["frame_000398", "frame_000500", "frame_000700"];
const SCALES: [usize; 3] = [6, 9, 11];

fn golden_dir() -> Option<PathBuf> {
    placed_testkit::shared_with(
        "golden/acf-detect",
        &[
            "detector_inria.json",
            "frame_000398/chns_scale_06.f32",
            "frame_000398/chns_scale_09.f32",
            "frame_000398/chns_scale_11.f32",
            "frame_000398/raw_bbs.csv",
            "frame_000500/raw_bbs.csv",
            "frame_000700/raw_bbs.csv",
            "frame_000398/rgb.u8",
            "frame_000500/rgb.u8",
            "frame_000700/rgb.u8",
            "frame_000398/final_bbs.csv",
            "frame_000500/final_bbs.csv",
            "frame_000700/final_bbs.csv",
        ],
    )
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The rows of a CSV of numbers (header skipped).
fn csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|x| x.trim().parse().unwrap()).collect())
        .collect()
}

/// A MATLAB column-major `(y, x, c)` float32 array as a planar map.
fn load_chns(path: &Path) -> FeatureMap {
    let meta = json(&path.with_extension("json"));
    let dim = |k: &str| meta[k].as_u64().unwrap() as usize;
    let (h, w, c) = (dim("height"), dim("width"), dim("channels"));
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(bytes.len(), h * w * c * 4, "{}", path.display());
    let v: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let mut m = FeatureMap::zeros(w, h, c);
    let (stride, plane) = (m.stride(), m.plane_len());
    let out = m.as_mut_slice();
    for ch in 0..c {
        for x in 0..w {
            for y in 0..h {
                out[ch * plane + y * stride + x] = v[y + h * (x + w * ch)];
            }
        }
    }
    m
}

/// The list of numbers under `"key"` in JSON text, each parsed with Rust's correctly rounded
/// `f64` parser (serde_json's default parser may be an ulp off, and the scales must be the
/// exact doubles the toolbox divided by).
fn number_list(text: &str, key: &str) -> Vec<f64> {
    let at = text
        .find(&format!("\"{key}\""))
        .unwrap_or_else(|| panic!("no {key}"));
    let open = at + text[at..].find('[').unwrap();
    let close = open + text[open..].find(']').unwrap();
    text[open + 1..close]
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect()
}

fn model(dir: &Path) -> BoostedModel {
    let text = std::fs::read_to_string(dir.join("detector_inria.json")).unwrap();
    from_acf_json(&text).unwrap()
}

#[test]
fn scorer_reproduces_acf_detect1_on_frame_398() {
    let Some(dir) = golden_dir() else { return };
    let model = model(&dir);
    assert_eq!((model.n_trees(), model.channels()), (2048, 10));
    assert!(model.is_full_depth2());
    let frame = dir.join("frame_000398");
    let meta = std::fs::read_to_string(frame.join("pyramid_meta.json")).unwrap();
    let list = |k: &str| number_list(&meta, k);
    let (scales, sh, sw) = (list("scales"), list("scaleshw_h"), list("scaleshw_w"));
    let raw = csv(&frame.join("raw_bbs.csv"));
    let maps: Vec<FeatureMap> = SCALES
        .iter()
        .map(|s| load_chns(&frame.join(format!("chns_scale_{s:02}.f32"))))
        .collect();
    let layouts: Vec<_> = maps
        .iter()
        .map(|m| model.layout(m.stride(), m.plane_len()).unwrap())
        .collect();
    let mut matched = 0;
    for level in CpuLevel::supported() {
        let mut positions = 0;
        for (i, &s) in SCALES.iter().enumerate() {
            let want: Vec<&Vec<f64>> = raw.iter().filter(|r| r[0] == s as f64).collect();
            let mut got: Vec<BoostedWindow> = Vec::new();
            let grid = score_level(level, &model, &layouts[i], &maps[i].view(), &mut got).unwrap();
            positions += grid.rows * grid.cols;
            assert_eq!(got.len(), want.len(), "{level} scale {s}: windows");
            for (g, w) in got.iter().zip(&want) {
                let det1 = model.det1_box(g);
                assert_eq!(det1.as_slice(), &w[1..5], "{level} scale {s}: det1 box");
                assert_eq!(
                    (g.score as f64).to_bits(),
                    w[5].to_bits(),
                    "{level} scale {s} window {g:?}: score {} vs {}",
                    g.score,
                    w[5]
                );
                let b = model.image_box(g, scales[s - 1], [sh[s - 1], sw[s - 1]]);
                assert_eq!(b.as_slice(), &w[6..10], "{level} scale {s}: image box");
                let d = model.detection(g, s as u32 - 1, scales[s - 1], [sh[s - 1], sw[s - 1]]);
                assert_eq!([d.x, d.y, d.w, d.h], b.map(|v| v as f32));
            }
            matched += got.len();
        }
        // Time per frame (the three arrays together), the best of a few rounds.
        let mut best = f64::INFINITY;
        let mut sink = Vec::with_capacity(256);
        for _ in 0..5 {
            let t = Instant::now();
            for (m, l) in maps.iter().zip(&layouts) {
                sink.clear();
                score_level(level, &model, l, &m.view(), &mut sink).unwrap();
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "boosted scorer, {level}: {positions} window positions on scales 6, 9, 11 of frame \
             398, {:.2} ms (best of 5)",
            best * 1e3
        );
    }
    println!(
        "boosted scorer: {matched} windows matched over {} levels, max |score diff| 0 (bits equal)",
        CpuLevel::supported().len()
    );
}

/// `bbNms` type `maxg`, `ovrDnm` min, in `f64` as the toolbox computes it: sort by score
/// descending (stable), then greedy suppression of later boxes by earlier kept ones.
fn nms_reference(mut bbs: Vec<[f64; 5]>, overlap: f64) -> Vec<[f64; 5]> {
    bbs.sort_by(|a, b| b[4].total_cmp(&a[4]));
    let n = bbs.len();
    let mut kp = vec![true; n];
    for i in 0..n {
        if !kp[i] {
            continue;
        }
        for j in i + 1..n {
            if !kp[j] {
                continue;
            }
            let (a, b) = (&bbs[i], &bbs[j]);
            let iw = (a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]);
            if iw <= 0.0 {
                continue;
            }
            let ih = (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]);
            if ih <= 0.0 {
                continue;
            }
            let o = iw * ih / (a[2] * a[3]).min(b[2] * b[3]);
            if o > overlap {
                kp[j] = false;
            }
        }
    }
    bbs.into_iter()
        .zip(kp)
        .filter_map(|(b, k)| k.then_some(b))
        .collect()
}

#[test]
fn nms_reproduces_bb_nms_on_the_reference_raw_boxes() {
    let Some(dir) = golden_dir() else { return };
    let mut keep = Vec::new();
    for frame in FRAMES {
        let raw = csv(&dir.join(frame).join("raw_bbs.csv"));
        let fin = csv(&dir.join(frame).join("final_bbs.csv"));
        // The toolbox's own algorithm, in f64, as a check on the golden data's reading.
        let boxes: Vec<[f64; 5]> = raw.iter().map(|r| [r[6], r[7], r[8], r[9], r[5]]).collect();
        let reference = nms_reference(boxes, 0.65);
        assert_eq!(reference.len(), fin.len(), "{frame}: f64 reference");
        for (a, b) in reference.iter().zip(&fin) {
            assert_eq!(a.as_slice(), b.as_slice(), "{frame}: f64 reference");
        }
        // The engine's NMS on the same boxes as f32.
        let mut dets: Vec<Detection> = raw
            .iter()
            .map(|r| Detection {
                x: r[6] as f32,
                y: r[7] as f32,
                w: r[8] as f32,
                h: r[9] as f32,
                score: r[5] as f32,
                level: r[0] as u32 - 1,
                ..Default::default()
            })
            .collect();
        nms_maxg(&mut dets, 0.65, &mut keep);
        assert_eq!(dets.len(), fin.len(), "{frame}: nms_maxg kept");
        for (d, f) in dets.iter().zip(&fin) {
            let want = [
                f[0] as f32,
                f[1] as f32,
                f[2] as f32,
                f[3] as f32,
                f[4] as f32,
            ];
            assert_eq!([d.x, d.y, d.w, d.h, d.score], want, "{frame}");
        }
        println!(
            "{frame}: {} raw boxes -> {} after nms_maxg, equal to final_bbs.csv",
            raw.len(),
            dets.len()
        );
    }
}

/// A frame's `rgb.u8` (MATLAB column-major `(y, x, c)`) as interleaved RGB rows.
fn load_rgb(frame: &Path) -> RgbImage {
    let meta = json(&frame.join("rgb.json"));
    let dim = |k: &str| meta[k].as_u64().unwrap() as usize;
    let (h, w) = (dim("height"), dim("width"));
    assert_eq!(dim("channels"), 3);
    let cm = std::fs::read(frame.join("rgb.u8")).unwrap();
    assert_eq!(cm.len(), h * w * 3);
    let mut data = vec![0u8; h * w * 3];
    for c in 0..3 {
        for x in 0..w {
            for y in 0..h {
                data[(y * w + x) * 3 + c] = cm[y + h * (x + w * c)];
            }
        }
    }
    RgbImage::from_raw(w, h, data).unwrap()
}

/// The golden detector with the pyramid the frames were run with (`nOctUp` 1: people down to
/// 50 px).
fn detector_and_pyramid(dir: &Path) -> (AcfDetector, PyramidParams) {
    let text = std::fs::read_to_string(dir.join("detector_inria.json")).unwrap();
    let acf = acf_detector_from_json(&text).unwrap();
    let p = acf.pyramid_for_min_height(50.0);
    let want = PyramidParams {
        chns: ChnsParams::default(),
        n_per_oct: 8,
        n_oct_up: 1,
        n_approx: 7,
        lambdas: Some([0.0, 0.11579, 0.11579]),
        pad: [16, 12],
        min_ds: [100, 41],
        smooth: 1.0,
    };
    assert_eq!(p, want, "the stored pPyramid with nOctUp 1");
    assert_eq!(acf.pyramid.n_oct_up, 0, "nOctUp as stored");
    assert_eq!(acf.nms_overlap, 0.65);
    (acf, p)
}

/// Per channel type (LUV, M, histograms): the worst and mean absolute difference between a
/// pyramid level and the reference's array for it.
fn channel_diffs(ours: &FeatureMap, want: &FeatureMap) -> [(f32, f64); 3] {
    assert_eq!(
        (ours.width(), ours.height(), ours.channels()),
        (want.width(), want.height(), want.channels())
    );
    let mut out = [(0f32, 0f64); 3];
    for (t, chans) in [0..3, 3..4, 4..10].into_iter().enumerate() {
        let (mut worst, mut sum, mut n) = (0f32, 0f64, 0usize);
        for c in chans {
            for y in 0..want.height() {
                for x in 0..want.width() {
                    let e = (ours.get(c, y, x) - want.get(c, y, x)).abs();
                    assert!(e.is_finite());
                    worst = worst.max(e);
                    sum += e as f64;
                    n += 1;
                }
            }
        }
        out[t] = (worst, sum / n as f64);
    }
    out
}

/// Tree-node comparisons that go the other way on our channels than on the reference's.
#[derive(Debug, Default)]
struct Flips {
    /// Comparisons made by both walks (the same node reached).
    compares: usize,
    /// Those that differ, by the channel type of the node's feature: LUV, M, histograms.
    flips: [usize; 3],
    /// Trees reaching a different leaf.
    leaf_changes: usize,
    /// Mean over windows of |sum of the leaf value changes|.
    mean_abs_change: f64,
}

/// Walks every tree of `model` (no cascade) for the windows whose top-left cells are `at`
/// (`(row, col)`) on `ours` and on `want`, counting the comparisons that differ.
fn node_flips(
    model: &BoostedModel,
    ours: &FeatureMap,
    want: &FeatureMap,
    at: &[(usize, usize)],
) -> Flips {
    let t = model.trees();
    let (bh, bw) = (model.geometry().cells_h(), model.geometry().cells_w());
    let feat = |m: &FeatureMap, (r, c): (usize, usize), f: u32| {
        let f = f as usize;
        m.get(f / (bh * bw), r + f % bh, c + (f / bh) % bw)
    };
    let mut out = Flips::default();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &w in at {
        let mut change = 0f64;
        for tr in 0..model.n_trees() {
            let base = tr * t.nodes;
            let walk = |m: &FeatureMap, trace: &mut Vec<(usize, bool)>| {
                trace.clear();
                let mut k = 0;
                while t.child[base + k] != 0 {
                    let lt = feat(m, w, t.fids[base + k]) < t.thrs[base + k];
                    trace.push((k, lt));
                    k = t.child[base + k] as usize - usize::from(lt);
                }
                k
            };
            let (ka, kb) = (walk(ours, &mut a), walk(want, &mut b));
            for (x, y) in a.iter().zip(&b) {
                if x.0 != y.0 {
                    break;
                }
                out.compares += 1;
                if x.1 != y.1 {
                    let ch = t.fids[base + x.0] as usize / (bh * bw);
                    let ty = match ch {
                        0..=2 => 0,
                        3 => 1,
                        _ => 2,
                    };
                    out.flips[ty] += 1;
                }
            }
            if ka != kb {
                out.leaf_changes += 1;
                change += (t.hs[base + ka] - t.hs[base + kb]) as f64;
            }
        }
        out.mean_abs_change += change.abs() / at.len() as f64;
    }
    out
}

/// What the comparison of one frame's raw windows found.
#[derive(Debug, Default)]
struct Agreement {
    reference: usize,
    ours: usize,
    /// Reference windows we report too.
    found: usize,
    /// Of those, the ones whose score differs by at most `CLOSE`.
    close: usize,
    /// |score difference| of the windows found, sorted.
    diffs: Vec<f64>,
    /// Reference windows we do not report: the best reference score among them.
    missing_best: f64,
    /// Windows we report that the reference does not: the best score among them.
    extra_best: f64,
}

impl Agreement {
    fn quantile(&self, q: f64) -> f64 {
        self.diffs[((self.diffs.len() - 1) as f64 * q).round() as usize]
    }
}

/// A score difference small enough to call two scores the same (reported, not asserted: see
/// the test's doc).
const CLOSE: f64 = 0.05;

/// Frames 398, 500 and 700 from the reference's decoded pixels (`rgb.u8`) through our whole
/// path: pyramid, cascade, box mapping, NMS.
///
/// - The 29 scales, per-axis scales and padded level sizes equal `pyramid_meta.json` bit for
///   bit (the same `getScales` arithmetic in `f64`).
/// - Channels are not bit-equal: the toolbox's colour and gradient code uses SSE
///   `rcp`/`rsqrt` approximations where ours is exact (`chns` module doc; its orientations
///   come from the approximate magnitude), so M and the histograms differ by ~3e-4 on
///   average and up to ~1.6e-2, LUV by ~2e-5 on average.
/// - On frame 398's scales 6, 9 and 11, that moves about 0.1% of the trees' comparisons
///   (93% of them on histogram features): about 5 of 2048 trees per window reach another
///   leaf, changing the score by ~0.7 on average. So most windows' scores differ by more than
///   0.05 (median |d| ~0.43, p90 ~1.3, up to ~3.2 on scores up to ~130).
/// - The soft cascade turns some of those into a different set: a window whose running sum
///   comes near -1 midway in one computation and crosses it in the other (e.g. frame 398
///   scale 11 cell (36, 55): minimum running sum -0.72 in the reference, -1.53 here, final
///   sums 24.8 and 24.0). About 2% of the reference's windows are missing and as many are
///   extra; none of them changes the final boxes.
/// - After NMS the boxes are the same on all three frames (the same windows win; only the
///   order of two near-tied low scores can swap), their scores within ~2.7.
#[test]
fn whole_frames_from_pixels_match_acf_detect() {
    let Some(dir) = golden_dir() else { return };
    let (acf, p) = detector_and_pyramid(&dir);
    let model = &acf.model;
    let g = model.geometry().clone();
    let cfg = BoostedConfig {
        nms_overlap: acf.nms_overlap,
        ..BoostedConfig::default()
    };
    let mut det = BoostedDetector::new();
    let (mut raw, mut fin) = (Vec::new(), Vec::new());
    for frame in FRAMES {
        let fdir = dir.join(frame);
        let img = load_rgb(&fdir);
        let meta = std::fs::read_to_string(fdir.join("pyramid_meta.json")).unwrap();
        let list = |k: &str| number_list(&meta, k);
        let (scales, sh, sw) = (list("scales"), list("scaleshw_h"), list("scaleshw_w"));
        let (dh, dw) = (list("data_h"), list("data_w"));
        let real: Vec<usize> = list("real_scales_1based")
            .iter()
            .map(|&s| s as usize - 1)
            .collect();

        det.candidates_with(&img.view(), model, &p, &cfg, &mut raw)
            .unwrap();
        let levels = det.pyramid().levels();
        assert_eq!(levels.len(), scales.len(), "{frame}: number of scales");
        for (i, l) in levels.iter().enumerate() {
            let s = i + 1;
            assert_eq!(l.scale.to_bits(), scales[i].to_bits(), "{frame} scale {s}");
            assert_eq!(l.scale_hw, [sh[i], sw[i]], "{frame} scaleshw {s}");
            assert_eq!(
                [l.data.height() as f64, l.data.width() as f64],
                [dh[i], dw[i]],
                "{frame} scale {s}: padded size"
            );
            assert_eq!(l.real, real.contains(&i), "{frame} scale {s}: real");
        }
        println!(
            "{frame}: {} scales, scales and scaleshw equal to the bit, sizes equal",
            levels.len()
        );

        if frame == "frame_000398" {
            let raw_ref = csv(&fdir.join("raw_bbs.csv"));
            for s in SCALES {
                let want = load_chns(&fdir.join(format!("chns_scale_{s:02}.f32")));
                let d = channel_diffs(&levels[s - 1].data, &want);
                let at: Vec<(usize, usize)> = raw_ref
                    .iter()
                    .filter(|r| r[0] == s as f64)
                    .map(|r| (r[2] as usize / g.shrink, r[1] as usize / g.shrink))
                    .collect();
                let f = node_flips(model, &levels[s - 1].data, &want, &at);
                let flips: usize = f.flips.iter().sum();
                println!(
                    "{frame} scale {s}: |ours - reference| worst / mean: LUV {:.1e} / {:.1e}, \
                     M {:.1e} / {:.1e}, H {:.1e} / {:.1e}; on its {} reference windows {flips} \
                     of {} tree comparisons differ ({:.3}%; LUV/M/H {:?}), {:.1} trees per \
                     window reach another leaf, mean |score change| {:.2}",
                    d[0].0,
                    d[0].1,
                    d[1].0,
                    d[1].1,
                    d[2].0,
                    d[2].1,
                    at.len(),
                    f.compares,
                    100.0 * flips as f64 / f.compares as f64,
                    f.flips,
                    f.leaf_changes as f64 / at.len() as f64,
                    f.mean_abs_change,
                );
                assert!(d[0].0 < 1e-3, "LUV worst {}", d[0].0);
                assert!(d[1].1 < 1e-3 && d[2].1 < 1e-3, "M/H mean {d:?}");
                assert!(d[1].0 < 0.05 && d[2].0 < 0.05, "M/H worst {d:?}");
                assert!(
                    (flips as f64) < 0.0025 * f.compares as f64,
                    "{flips} of {} comparisons differ",
                    f.compares
                );
            }
        }

        // Raw windows, keyed by (1-based scale, acfDetect1's x, y).
        let want = csv(&fdir.join("raw_bbs.csv"));
        let key = |d: &Detection| {
            (
                d.level as usize + 1,
                d.col as usize * g.shrink,
                d.row as usize * g.shrink,
            )
        };
        let ours: HashMap<_, &Detection> = raw.iter().map(|d| (key(d), d)).collect();
        assert_eq!(ours.len(), raw.len(), "{frame}: a window twice");
        let mut a = Agreement {
            reference: want.len(),
            ours: raw.len(),
            missing_best: f64::NEG_INFINITY,
            extra_best: f64::NEG_INFINITY,
            ..Agreement::default()
        };
        let mut theirs = HashSet::new();
        for w in &want {
            let k = (w[0] as usize, w[1] as usize, w[2] as usize);
            theirs.insert(k);
            let Some(d) = ours.get(&k) else {
                a.missing_best = a.missing_best.max(w[5]);
                continue;
            };
            a.found += 1;
            let diff = (d.score as f64 - w[5]).abs();
            a.close += usize::from(diff <= CLOSE);
            a.diffs.push(diff);
            // The same window maps to the same box (the scales are the same bits).
            let b = [w[6] as f32, w[7] as f32, w[8] as f32, w[9] as f32];
            assert_eq!([d.x, d.y, d.w, d.h], b, "{frame} {k:?}: box");
        }
        for (k, d) in &ours {
            if !theirs.contains(k) {
                a.extra_best = a.extra_best.max(d.score as f64);
            }
        }
        a.diffs.sort_by(f64::total_cmp);
        let pct = |n: usize| 100.0 * n as f64 / a.reference as f64;
        println!(
            "{frame}: raw windows: reference {}, ours {}; found {} ({:.1}%), of them {} ({:.1}%) \
             within {CLOSE}; |d score| median {:.3}, p90 {:.3}, max {:.3}; missing {} (best \
             reference score {:.2}), extra {} (best score {:.2})",
            a.reference,
            a.ours,
            a.found,
            pct(a.found),
            a.close,
            pct(a.close),
            a.quantile(0.5),
            a.quantile(0.9),
            a.quantile(1.0),
            a.reference - a.found,
            a.missing_best,
            a.ours - a.found,
            a.extra_best,
        );
        assert!(pct(a.found) >= 97.0, "{frame}: {a:?}");
        assert!(
            (a.ours - a.found) as f64 <= 0.03 * a.reference as f64,
            "{frame}: extra windows"
        );
        assert!(a.quantile(0.5) <= 0.6, "{frame}: median |d score|");
        assert!(a.quantile(0.9) <= 2.0, "{frame}: p90 |d score|");
        assert!(a.quantile(1.0) <= 4.5, "{frame}: max |d score|");

        // Final boxes: acfDetect's after NMS, the same boxes; order by score may swap
        // near-ties.
        det.detect_with(&img.view(), model, &p, &cfg, &mut fin)
            .unwrap();
        let want_fin = csv(&fdir.join("final_bbs.csv"));
        assert_eq!(fin.len(), want_fin.len(), "{frame}: final boxes");
        let (mut max_fin, mut swapped) = (0f64, 0);
        for (i, w) in want_fin.iter().enumerate() {
            let b = [w[0] as f32, w[1] as f32, w[2] as f32, w[3] as f32];
            let j = fin
                .iter()
                .position(|d| [d.x, d.y, d.w, d.h] == b)
                .unwrap_or_else(|| panic!("{frame}: final box {b:?} not found"));
            swapped += usize::from(i != j);
            max_fin = max_fin.max((fin[j].score as f64 - w[4]).abs());
        }
        println!(
            "{frame}: final boxes: {} equal ({swapped} in another place of the order), max \
             |d score| {max_fin:.2}",
            fin.len()
        );
        assert!(max_fin <= 4.5, "{frame}: final scores");
    }
}

/// The whole-frame path allocates nothing on frames of a resolution it has seen (as the linear
/// engine's `Detector::detect_with`), counted by this binary's allocator on this thread.
#[test]
fn whole_frames_allocate_nothing_after_warm_up() {
    let Some(dir) = golden_dir() else { return };
    let (acf, p) = detector_and_pyramid(&dir);
    let cfg = BoostedConfig::default();
    let imgs: Vec<RgbImage> = FRAMES.iter().map(|f| load_rgb(&dir.join(f))).collect();
    let (w, h) = (imgs[0].width, imgs[0].height);
    let mut det = BoostedDetector::new();
    let mut out = Vec::new();
    det.warm_up(w, h, &acf.model, &p, &cfg, &mut out).unwrap();
    let before = allocations();
    let mut total = 0;
    for img in imgs.iter().chain(imgs.iter().rev()) {
        det.detect_with(&img.view(), &acf.model, &p, &cfg, &mut out)
            .unwrap();
        total += out.len();
    }
    let n = allocations() - before;
    assert!(total > 0);
    assert_eq!(n, 0, "{n} allocations in 6 frames after warm-up");
}

#[global_allocator]
static A: placed_testkit::alloc::Counting = placed_testkit::alloc::Counting;

use placed_testkit::alloc::allocations;
