//! The synthetic route generator: determinism, laps, pose offsets, boxes, and that a place
//! looks alike in both laps.

use placed_dataset::Route;
use placed_dataset::synth::{Synth, SynthConfig, generate};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tempfile::TempDir;

/// The default configuration, generated once for all tests here.
fn default_route() -> &'static (TempDir, Route) {
    static R: OnceLock<(TempDir, Route)> = OnceLock::new();
    R.get_or_init(|| {
        let d = TempDir::new().unwrap();
        let t = std::time::Instant::now();
        let r = generate(&SynthConfig::default(), &d.path().join("route")).unwrap();
        eprintln!(
            "default synthetic route: {} frames in {:.2} s",
            r.frames.len(),
            t.elapsed().as_secs_f64()
        );
        (d, r)
    })
}

fn small(seed: u64) -> SynthConfig {
    SynthConfig {
        seed,
        frames_per_lap: 40,
        width: 320,
        height: 240,
        person_height_px: (30.0, 90.0),
        ..SynthConfig::default()
    }
}

fn files(dir: &Path) -> [Vec<u8>; 3] {
    [
        fs::read(dir.join("route.csv")).unwrap(),
        fs::read(dir.join("gt.csv")).unwrap(),
        fs::read(dir.join("frames/000001.png")).unwrap(),
    ]
}

#[test]
fn same_seed_same_bytes_other_seed_differs() {
    let d = TempDir::new().unwrap();
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    generate(&small(7), &a).unwrap();
    generate(&small(7), &b).unwrap();
    generate(&small(8), &c).unwrap();
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert_eq!(
        fa, fb,
        "same seed must give identical route.csv, gt.csv and first frame"
    );
    for k in 0..3 {
        assert_ne!(fa[k], fc[k], "another seed must differ (file {k})");
    }
    // Every frame is identical too.
    for n in 1..=80 {
        let p = format!("frames/{n:06}.png");
        assert_eq!(
            fs::read(a.join(&p)).unwrap(),
            fs::read(b.join(&p)).unwrap(),
            "{p}"
        );
    }
}

#[test]
fn two_laps_with_poses() {
    let (_, r) = default_route();
    assert_eq!(r.laps(), vec![1, 2]);
    assert_eq!(r.frames_of_lap(1).len(), 300);
    assert_eq!(r.frames_of_lap(2).len(), 300);
    assert!(r.frames.iter().all(|f| f.pose.is_some()));
    let l1 = r.frames_of_lap(1);
    let l2 = r.frames_of_lap(2);
    assert!(l1.last().unwrap().t < l2[0].t);
    // Consecutive frames are ~0.5 m apart.
    let step = l1[0].pose.unwrap().dist(&l1[1].pose.unwrap());
    assert!((0.4..0.6).contains(&step), "{step}");
}

#[test]
fn median_lap_to_lap_distance_is_about_0_4_m() {
    let (_, r) = default_route();
    let mut d: Vec<f64> = r
        .frames_of_lap(2)
        .iter()
        .map(|f| r.nearest_in_lap(1, &f.pose.unwrap()).unwrap().1)
        .collect();
    d.sort_by(f64::total_cmp);
    let med = d[d.len() / 2];
    eprintln!("median lap-2 to nearest lap-1 distance {med:.3} m");
    assert!((0.2..=0.6).contains(&med), "{med}");
}

#[test]
fn boxes_inside_the_image_and_heights_in_range() {
    let (_, r) = default_route();
    let cfg = SynthConfig::default();
    let (lo, hi) = cfg.person_height_px;
    let mut per_lap = [0usize; 2];
    for f in &r.frames {
        for b in r.boxes(f.frame) {
            assert!(b.x >= 0.0 && b.y >= 0.0, "{b:?}");
            assert!(b.x + b.w <= cfg.width as f64 + 1e-9, "{b:?}");
            assert!(b.y + b.h <= cfg.height as f64 + 1e-9, "{b:?}");
            assert!(b.h >= lo - 0.01 && b.h <= hi + 0.01, "{b:?}");
            assert!((b.w / b.h - 0.41).abs() < 0.01, "{b:?}");
            assert!(!b.ignore);
            per_lap[(f.lap - 1) as usize] += 1;
        }
    }
    eprintln!("boxes per lap {per_lap:?}");
    assert!(per_lap.iter().all(|&n| n > 300), "{per_lap:?}");
    let info = r.info();
    let [mn, _, mx] = info.box_height_px.unwrap();
    // The heights span the range.
    assert!(mn < lo + 10.0 && mx > hi - 20.0, "{mn}..{mx}");
}

#[test]
fn configured_height_range_is_respected() {
    let d = TempDir::new().unwrap();
    let r = generate(&small(3), &d.path().join("r")).unwrap();
    assert!(r.n_boxes() > 0);
    for b in r.gt.values().flatten() {
        assert!((29.99..=90.01).contains(&b.h), "{b:?}");
        assert!(b.x >= 0.0 && b.y >= 0.0 && b.x + b.w <= 320.0 && b.y + b.h <= 240.0);
    }
}

fn load(p: &Path) -> image::RgbImage {
    image::open(p).unwrap().to_rgb8()
}

/// 8x8-block means of an image over pixels outside `mask`; a block is masked when more than
/// half its pixels are.
fn blocks(im: &image::RgbImage, mask: &[bool]) -> (Vec<[f64; 3]>, Vec<bool>) {
    let (w, h) = (im.width() as usize, im.height() as usize);
    let (bw, bh) = (w / 8, h / 8);
    let mut out = vec![[0f64; 3]; bw * bh];
    let mut cnt = vec![0usize; bw * bh];
    for y in 0..bh * 8 {
        for x in 0..bw * 8 {
            if mask[y * w + x] {
                continue;
            }
            let b = (y / 8) * bw + x / 8;
            let p = im.get_pixel(x as u32, y as u32).0;
            for c in 0..3 {
                out[b][c] += p[c] as f64;
            }
            cnt[b] += 1;
        }
    }
    for (o, &n) in out.iter_mut().zip(&cnt) {
        for v in o.iter_mut() {
            *v /= n.max(1) as f64;
        }
    }
    (out, cnt.iter().map(|&n| n <= 32).collect())
}

/// Mean absolute difference of two images' 8x8-block means after normalising each channel to
/// zero mean and unit variance (which removes a global gain/offset/tint), over blocks outside
/// `mask`.
fn norm_mad(a: &image::RgbImage, b: &image::RgbImage, mask: &[bool]) -> f64 {
    let (ba, ma) = blocks(a, mask);
    let (bb, _) = blocks(b, mask);
    let norm = |v: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let mut m = [0f64; 3];
        let mut s = [0f64; 3];
        let mut n = 0.0;
        for (p, &k) in v.iter().zip(&ma) {
            if !k {
                n += 1.0;
                for c in 0..3 {
                    m[c] += p[c];
                    s[c] += p[c] * p[c];
                }
            }
        }
        let sd: Vec<f64> = (0..3)
            .map(|c| ((s[c] / n - (m[c] / n).powi(2)).max(1e-9)).sqrt())
            .collect();
        v.iter()
            .map(|p| {
                let mut o = [0f64; 3];
                for c in 0..3 {
                    o[c] = (p[c] - m[c] / n) / sd[c];
                }
                o
            })
            .collect()
    };
    let (na, nb) = (norm(&ba), norm(&bb));
    let mut sum = 0.0;
    let mut n = 0.0;
    for ((x, y), &k) in na.iter().zip(&nb).zip(&ma) {
        if !k {
            sum += (0..3).map(|c| (x[c] - y[c]).abs()).sum::<f64>() / 3.0;
            n += 1.0;
        }
    }
    sum / n
}

fn mask_people(r: &Route, frames: &[u32], w: u32, h: u32, mask: &mut [bool]) {
    for &f in frames {
        for b in r.boxes(f) {
            let (x0, x1) = (
                (b.x - 0.1 * b.w).floor().max(0.0) as u32,
                ((b.x + 1.1 * b.w).ceil() as u32).min(w),
            );
            let (y0, y1) = (
                (b.y - 2.0).max(0.0) as u32,
                ((b.y + b.h + 2.0).ceil() as u32).min(h),
            );
            for y in y0..y1 {
                for x in x0..x1 {
                    mask[(y * w + x) as usize] = true;
                }
            }
        }
    }
}

#[test]
fn same_place_looks_alike_across_laps() {
    let (_, r) = default_route();
    let (w, h) = (640u32, 480u32);
    let l1 = r.frames_of_lap(1);
    let l2 = r.frames_of_lap(2);
    let (mut same, mut far) = (Vec::new(), Vec::new());
    for k in (0..300).step_by(30) {
        let f2 = l2[k];
        let (f1, dist) = r.nearest_in_lap(1, &f2.pose.unwrap()).unwrap();
        assert!(dist < 0.8);
        let other = l1[(l1.iter().position(|f| f.frame == f1.frame).unwrap() + 150) % 300];
        let (a, b, c) = (load(&f2.path), load(&f1.path), load(&other.path));
        let mut mask = vec![false; (w * h) as usize];
        mask_people(r, &[f2.frame, f1.frame, other.frame], w, h, &mut mask);
        same.push(norm_mad(&a, &b, &mask));
        far.push(norm_mad(&b, &c, &mask));
    }
    let ms = same.iter().sum::<f64>() / same.len() as f64;
    let mf = far.iter().sum::<f64>() / far.len() as f64;
    eprintln!("normalised MAD: same place {ms:.3} {same:.2?}, distant places {mf:.3} {far:.2?}");
    assert!(ms < 0.4 * mf, "same place {ms} vs distant {mf}");
    // Every sampled pair: same place closer than distant.
    for (s, f) in same.iter().zip(&far) {
        assert!(s < f, "{s} vs {f}");
    }
}

#[test]
fn lighting_differs_between_laps() {
    let (_, r) = default_route();
    let mean = |p: &PathBuf| {
        let im = load(p);
        let s: [f64; 3] = im.pixels().fold([0.0; 3], |a, p| {
            [
                a[0] + p.0[0] as f64,
                a[1] + p.0[1] as f64,
                a[2] + p.0[2] as f64,
            ]
        });
        s
    };
    let l2 = r.frames_of_lap(2);
    let (f1, _) = r.nearest_in_lap(1, &l2[0].pose.unwrap()).unwrap();
    let (a, b) = (mean(&f1.path), mean(&l2[0].path));
    let ratio: Vec<f64> = (0..3).map(|c| b[c] / a[c]).collect();
    eprintln!("lap-2 / lap-1 channel mean ratios {ratio:.3?}");
    assert!(ratio.iter().any(|r| (r - 1.0).abs() > 0.05), "{ratio:?}");
}

#[test]
fn textures_from_a_directory() {
    let d = TempDir::new().unwrap();
    let tex = d.path().join("tex");
    fs::create_dir(&tex).unwrap();
    let img = image::RgbImage::from_fn(64, 64, |x, y| {
        image::Rgb([(x * 4) as u8, (y * 4) as u8, ((x ^ y) * 4) as u8])
    });
    img.save(tex.join("a.png")).unwrap();
    let plain = generate(&small(5), &d.path().join("plain")).unwrap();
    let cfg = SynthConfig {
        textures: Some(tex.clone()),
        ..small(5)
    };
    let textured = generate(&cfg, &d.path().join("textured")).unwrap();
    // Same route and people; different facades.
    assert_eq!(plain.gt, textured.gt);
    let differs = plain
        .frames
        .iter()
        .zip(&textured.frames)
        .any(|(a, b)| fs::read(&a.path).unwrap() != fs::read(&b.path).unwrap());
    assert!(differs);
    // An empty texture directory is an error.
    let empty = d.path().join("empty");
    fs::create_dir(&empty).unwrap();
    let cfg = SynthConfig {
        textures: Some(empty),
        ..small(5)
    };
    assert!(
        Synth::new(&cfg)
            .err()
            .unwrap()
            .to_string()
            .contains("no png/jpg")
    );
}

#[test]
fn bad_configs_are_rejected() {
    for cfg in [
        SynthConfig {
            frames_per_lap: 5,
            ..SynthConfig::default()
        },
        SynthConfig {
            width: 10,
            ..SynthConfig::default()
        },
        SynthConfig {
            person_height_px: (100.0, 50.0),
            ..SynthConfig::default()
        },
        SynthConfig {
            spacing_m: f64::NAN,
            ..SynthConfig::default()
        },
    ] {
        assert!(Synth::new(&cfg).is_err(), "{cfg:?}");
    }
}

#[test]
fn decoys_are_drawn_in_both_laps_and_never_labelled() {
    let d = TempDir::new().unwrap();
    let with = SynthConfig {
        decoys_per_100m: 80.0,
        ..small(11)
    };
    let without = SynthConfig {
        decoys_per_100m: 0.0,
        ..small(11)
    };
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    generate(&with, &a).unwrap();
    generate(&with, &c).unwrap();
    generate(&without, &b).unwrap();
    // Deterministic, and the people (their boxes) and poses do not depend on the decoys.
    assert_eq!(files(&a), files(&c));
    for f in ["route.csv", "gt.csv"] {
        assert_eq!(
            fs::read(a.join(f)).unwrap(),
            fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    // They show up in frames of both laps (as pixels only: no box is added).
    let differs = |n: usize| {
        let p = format!("frames/{n:06}.png");
        load(&a.join(&p)) != load(&b.join(&p))
    };
    let lap1 = (1..=40).filter(|&n| differs(n)).count();
    let lap2 = (41..=80).filter(|&n| differs(n)).count();
    assert!(
        lap1 > 5 && lap2 > 5,
        "decoys seen in {lap1} + {lap2} frames"
    );
    assert!(
        Synth::new(&SynthConfig {
            decoys_per_100m: -1.0,
            ..small(1)
        })
        .is_err()
    );
}

#[test]
fn cutouts_change_only_the_decoys_and_are_checked() {
    let d = TempDir::new().unwrap();
    let plain = SynthConfig {
        decoys_per_100m: 80.0,
        ..small(12)
    };
    let cut = SynthConfig {
        decoy_cutouts: 1.0,
        ..plain.clone()
    };
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    generate(&plain, &a).unwrap();
    generate(&cut, &b).unwrap();
    generate(&cut, &c).unwrap();
    assert_eq!(files(&b), files(&c), "deterministic");
    // People, boxes and poses are the same; some frames show other decoys.
    for f in ["route.csv", "gt.csv"] {
        assert_eq!(
            fs::read(a.join(f)).unwrap(),
            fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let differ = (1..=80)
        .filter(|n| {
            let p = format!("frames/{n:06}.png");
            load(&a.join(&p)) != load(&b.join(&p))
        })
        .count();
    assert!(differ > 5, "cut-outs changed {differ} frames");
    for bad in [-0.1, 1.5, f64::NAN] {
        assert!(
            Synth::new(&SynthConfig {
                decoy_cutouts: bad,
                ..small(1)
            })
            .is_err(),
            "{bad}"
        );
    }
}

#[test]
fn unlabelled_people_are_drawn_without_a_box_and_checked() {
    let full = SynthConfig {
        people_per_100m: 200.0,
        frames_per_lap: 80,
        ..small(5)
    };
    let gaps = SynthConfig {
        unlabelled: 0.3,
        ..full.clone()
    };
    let (a, b) = (Synth::new(&full).unwrap(), Synth::new(&gaps).unwrap());
    let (mut kept, mut all) = (0usize, 0usize);
    for i in 0..a.frames().len() {
        let (ia, ba) = a.render(i);
        let (ib, bb) = b.render(i);
        assert_eq!(ia, ib, "frame {i}: the pixels do not change");
        // The boxes left are a subset of the full ground truth, in order.
        let mut it = ba.iter();
        for x in &bb {
            assert!(it.any(|y| y == x), "frame {i}: {x:?} is not a full box");
        }
        kept += bb.len();
        all += ba.len();
    }
    let missing = 1.0 - kept as f64 / all as f64;
    assert!(all > 150, "{all} boxes");
    assert!(
        (0.15..0.45).contains(&missing),
        "{missing} of the boxes missing"
    );
    // Deterministic, and all or nothing at the ends.
    let again = Synth::new(&gaps).unwrap();
    assert_eq!(again.render(7).1, b.render(7).1);
    let none = Synth::new(&SynthConfig {
        unlabelled: 1.0,
        ..full.clone()
    })
    .unwrap();
    assert!((0..none.frames().len()).all(|i| none.render(i).1.is_empty()));
    for bad in [-0.1, 1.5, f64::NAN] {
        assert!(
            Synth::new(&SynthConfig {
                unlabelled: bad,
                ..small(1)
            })
            .is_err(),
            "{bad}"
        );
    }
}

#[test]
fn place_kinds_restrict_the_segments_and_are_checked() {
    use placed_dataset::synth::SceneKind;
    // The default draws every kind; listing all five in order is the default exactly.
    let all = Synth::new(&small(21)).unwrap();
    let explicit = Synth::new(&SynthConfig {
        place_kinds: SceneKind::ALL.to_vec(),
        ..small(21)
    })
    .unwrap();
    assert_eq!(all.segments(), explicit.segments());
    assert_eq!(all.render(3), explicit.render(3));
    let long = Synth::new(&SynthConfig {
        frames_per_lap: 600,
        ..small(21)
    })
    .unwrap();
    let mut seen: Vec<SceneKind> = long.segments().iter().map(|s| s.kind).collect();
    seen.sort_by_key(|k| k.name());
    seen.dedup();
    assert_eq!(seen.len(), 5, "a 300 m loop shows every kind: {seen:?}");
    // Segments tile each side of the loop.
    for side in [1i8, -1] {
        let segs: Vec<_> = long.segments().iter().filter(|s| s.side == side).collect();
        assert!(segs[0].s0 == 0.0);
        for w in segs.windows(2) {
            assert_eq!(w[0].s1, w[1].s0);
        }
        assert!((segs.last().unwrap().s1 - long.loop_length_m()).abs() < 1e-9);
    }
    // A subset: only those kinds, and other pixels.
    let parks = Synth::new(&SynthConfig {
        frames_per_lap: 600,
        place_kinds: vec![SceneKind::Park, SceneKind::Fence],
        ..small(21)
    })
    .unwrap();
    assert!(
        parks
            .segments()
            .iter()
            .all(|s| matches!(s.kind, SceneKind::Park | SceneKind::Fence))
    );
    assert!(parks.segments().iter().any(|s| s.kind == SceneKind::Park));
    assert!(parks.segments().iter().any(|s| s.kind == SceneKind::Fence));
    assert_ne!(parks.render(3).0, long.render(3).0);
    // Names round-trip; bad lists are refused with the known names.
    assert_eq!(
        SceneKind::parse_list(" park, fence").unwrap(),
        vec![SceneKind::Park, SceneKind::Fence]
    );
    assert_eq!(
        SceneKind::parse_list("all").unwrap(),
        SceneKind::ALL.to_vec()
    );
    assert_eq!(
        SceneKind::parse_list(&SceneKind::list_name(&SceneKind::ALL)).unwrap(),
        SceneKind::ALL.to_vec()
    );
    let e = SceneKind::parse_list("park,lake").unwrap_err().to_string();
    assert!(e.contains("\"lake\"") && e.contains("colonnade"), "{e}");
    assert!(SceneKind::parse_list("park,park").is_err());
    assert!(SceneKind::parse_list("").is_err());
    for kinds in [vec![], vec![SceneKind::Park, SceneKind::Park]] {
        assert!(
            Synth::new(&SynthConfig {
                place_kinds: kinds,
                ..small(1)
            })
            .is_err()
        );
    }
}

#[test]
fn decoys_csv_gives_the_decoys_boxes_by_kind() {
    let d = TempDir::new().unwrap();
    let read = |dir: &Path| -> Vec<(u32, [f64; 4], String)> {
        let text = fs::read_to_string(dir.join("decoys.csv")).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("frame,x,y,w,h,ignore,track,kind"));
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                assert_eq!(f.len(), 8, "{l}");
                let n = |i: usize| f[i].parse::<f64>().unwrap();
                (
                    f[0].parse().unwrap(),
                    [n(1), n(2), n(3), n(4)],
                    f[7].to_string(),
                )
            })
            .collect()
    };
    let mixed = SynthConfig {
        decoys_per_100m: 120.0,
        ..small(13)
    };
    let a = d.path().join("a");
    let route = generate(&mixed, &a).unwrap();
    let boxes = read(&a);
    assert!(boxes.len() > 40, "{} decoy boxes", boxes.len());
    let cfg = &mixed;
    for (frame, b, kind) in &boxes {
        assert!(route.frame(*frame).is_some(), "frame {frame}");
        assert!(matches!(kind.as_str(), "statue" | "mannequin"), "{kind}");
        assert!(
            (b[2] - 0.41 * b[3]).abs() < 0.02,
            "{b:?}: the people's aspect"
        );
        // In the image (partly at least), and never a labelled person's box.
        assert!(b[0] + b[2] > 0.0 && b[0] < cfg.width as f64 && b[1] < cfg.height as f64);
        assert!(
            !route
                .boxes(*frame)
                .iter()
                .any(|g| [g.x, g.y, g.w, g.h] == *b)
        );
    }
    // Both kinds by default; statues only or mannequins only on request, same boxes.
    let kinds = |v: &[(u32, [f64; 4], String)]| {
        let mut k: Vec<String> = v.iter().map(|x| x.2.clone()).collect();
        k.sort();
        k.dedup();
        k
    };
    assert_eq!(kinds(&boxes), ["mannequin", "statue"]);
    for (f, want) in [(1.0, "statue"), (0.0, "mannequin")] {
        let dir = d.path().join(want);
        generate(
            &SynthConfig {
                decoy_statues: f,
                ..mixed.clone()
            },
            &dir,
        )
        .unwrap();
        let v = read(&dir);
        assert_eq!(kinds(&v), [want]);
        // The same people and boxes: only what the decoys look like changes.
        assert_eq!(
            fs::read(a.join("gt.csv")).unwrap(),
            fs::read(dir.join("gt.csv")).unwrap()
        );
    }
    // Cut-outs are named so.
    let c = d.path().join("c");
    generate(
        &SynthConfig {
            decoy_cutouts: 1.0,
            ..mixed.clone()
        },
        &c,
    )
    .unwrap();
    assert_eq!(kinds(&read(&c)), ["cutout"]);
    // Props too, with the same people and boxes, and other pixels where they stand.
    let pr = d.path().join("props");
    generate(
        &SynthConfig {
            decoy_props: 1.0,
            ..mixed.clone()
        },
        &pr,
    )
    .unwrap();
    let props = read(&pr);
    assert_eq!(kinds(&props), ["prop"]);
    assert_eq!(
        fs::read(a.join("gt.csv")).unwrap(),
        fs::read(pr.join("gt.csv")).unwrap()
    );
    let differ = (1..=80)
        .filter(|n| {
            let p = format!("frames/{n:06}.png");
            load(&a.join(&p)) != load(&pr.join(&p))
        })
        .count();
    assert!(differ > 5, "props changed {differ} frames");
    // Half props: both kinds of decoy groups.
    let half = d.path().join("half");
    generate(
        &SynthConfig {
            decoy_props: 0.5,
            ..mixed.clone()
        },
        &half,
    )
    .unwrap();
    assert_eq!(kinds(&read(&half)), ["mannequin", "prop", "statue"]);
    for bad in [-0.5, 2.0, f64::NAN] {
        for cfg in [
            SynthConfig {
                decoy_statues: bad,
                ..small(1)
            },
            SynthConfig {
                decoy_props: bad,
                ..small(1)
            },
        ] {
            assert!(Synth::new(&cfg).is_err());
        }
    }
}

#[test]
fn each_group_of_props_has_its_own_look() {
    // Props only, in lap 1 (one lighting), big enough to see: the groups differ.
    let cfg = SynthConfig {
        decoys_per_100m: 150.0,
        decoy_props: 1.0,
        ..small(17)
    };
    let s = Synth::new(&cfg).unwrap();
    let mut looks: Vec<(u32, Vec<[u8; 3]>)> = Vec::new();
    for i in 0..40 {
        let (img, _, decoys) = s.render_with_decoys(i);
        for b in decoys
            .iter()
            .filter(|b| b.h >= 30.0 && b.x >= 0.0 && b.x + b.w < 320.0 && b.y >= 0.0)
        {
            // The colour on the figure's axis at a third and at five sixths of its height.
            let at = |fy: f64| {
                let (x, y) = ((b.x + b.w / 2.0) as u32, (b.y + fy * b.h) as u32);
                img.get_pixel(x, y.min(239)).0
            };
            looks.push((b.track.unwrap(), vec![at(0.3), at(0.85)]));
        }
    }
    assert!(looks.len() >= 3, "{} props in view", looks.len());
    let mut distinct: Vec<&Vec<[u8; 3]>> = looks.iter().map(|l| &l.1).collect();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() >= 2, "props all look alike: {looks:?}");
}
