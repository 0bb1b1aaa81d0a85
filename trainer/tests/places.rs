//! GIST, mutual information and place definitions on constructed images.

use placed_detector::image::RgbImage;
use placed_trainer::gist::{Gist, GistParams, gist, gist_distance};
use placed_trainer::places::{
    DescriptorParams, MapFrame, PlaceKind, PlaceSize, map_frames, mutual_information,
    nearest_by_gist, nearest_frames, try_nearest_frames,
};

const W: usize = 160;
const H: usize = 120;

fn image(f: impl Fn(f64, f64) -> f64) -> RgbImage {
    let mut data = Vec::with_capacity(W * H * 3);
    for y in 0..H {
        for x in 0..W {
            let v = f(x as f64, y as f64).round().clamp(0.0, 255.0) as u8;
            data.extend_from_slice(&[v, v, v]);
        }
    }
    RgbImage::from_raw(W, H, data).unwrap()
}

/// Deterministic hash noise in [0, 1).
fn hash(x: i64, y: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

const PI: f64 = std::f64::consts::PI;

/// Textures, each shifted by `dx` pixels, with a small per-frame noise of amplitude `amp`.
fn texture(kind: usize, dx: f64, seed: u64, amp: f64) -> RgbImage {
    image(|x, y| {
        let xs = x - dx;
        let base = match kind {
            // Vertical sinusoidal stripes, period 24.
            0 => 128.0 + 100.0 * (2.0 * PI * xs / 24.0).sin(),
            // Horizontal stripes, period 16.
            1 => 128.0 + 100.0 * (2.0 * PI * y / 16.0).sin(),
            // Checkerboard of 20-pixel squares.
            2 => {
                if ((xs / 20.0).floor() as i64 + (y / 20.0).floor() as i64) % 2 == 0 {
                    40.0
                } else {
                    215.0
                }
            }
            // Diagonal stripes, period 12.
            3 => 128.0 + 100.0 * (2.0 * PI * (xs + y) / 12.0 / std::f64::consts::SQRT_2).sin(),
            // Concentric rings.
            _ => {
                let r = ((xs - 80.0).powi(2) + (y - 60.0).powi(2)).sqrt();
                128.0 + 100.0 * (2.0 * PI * r / 18.0).cos()
            }
        };
        base + amp * (hash(x as i64, y as i64, seed) - 0.5)
    })
}

/// A smooth "scene": a gradient, two blobs and a bar, shifted by `dx`.
fn scene(dx: f64) -> RgbImage {
    image(|x, y| {
        let xs = x - dx;
        let blob =
            |cx: f64, cy: f64, r: f64| (-((xs - cx).powi(2) + (y - cy).powi(2)) / (r * r)).exp();
        let bar = if (60.0..75.0).contains(&xs) {
            60.0
        } else {
            0.0
        };
        30.0 + 0.6 * xs + 0.3 * y + 90.0 * blob(40.0, 40.0, 18.0) - 60.0 * blob(110.0, 80.0, 25.0)
            + bar
    })
}

fn noise(seed: u64) -> RgbImage {
    image(|x, y| 255.0 * hash(x as i64, y as i64, seed))
}

#[test]
fn gist_has_lear_length_and_is_finite() {
    let p = GistParams::default();
    assert_eq!(p.descriptor_len(), 512);
    let g = gist(&scene(0.0), &p);
    assert_eq!(g.len(), 512);
    assert!(g.iter().all(|v| v.is_finite() && *v >= 0.0));
    assert!(g.iter().any(|&v| v > 0.0));
}

#[test]
fn gist_orders_identical_shifted_different() {
    let ex = Gist::new(&GistParams::default());
    for base in [scene(0.0), texture(0, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0)] {
        let g0 = ex.describe(&base);
        assert_eq!(gist_distance(&g0, &ex.describe(&base)), 0.0);
        let _ = g0;
    }
    // Shifted copy near, other textures far.
    let cases = [
        (
            scene(0.0),
            scene(3.0),
            vec![texture(0, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0), noise(7)],
        ),
        (
            texture(0, 0.0, 1, 0.0),
            texture(0, 3.0, 1, 0.0),
            vec![texture(1, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0), noise(7)],
        ),
        (
            texture(2, 0.0, 1, 0.0),
            texture(2, 3.0, 1, 0.0),
            vec![texture(0, 0.0, 1, 0.0), texture(3, 0.0, 1, 0.0), noise(7)],
        ),
        (
            noise(3),
            noise(4),
            vec![texture(0, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0), scene(0.0)],
        ),
    ];
    for (k, (a, near, fars)) in cases.iter().enumerate() {
        let ga = ex.describe(a);
        let d_self = gist_distance(&ga, &ex.describe(a));
        let d_near = gist_distance(&ga, &ex.describe(near));
        assert_eq!(d_self, 0.0);
        assert!(d_near > 0.0, "case {k}");
        for (f, far) in fars.iter().enumerate() {
            let d_far = gist_distance(&ga, &ex.describe(far));
            assert!(
                d_near < d_far,
                "case {k} far {f}: near {d_near} far {d_far}"
            );
        }
    }
}

#[test]
fn gist_is_deterministic_and_matches_one_shot() {
    let p = GistParams::default();
    let img = texture(4, 1.0, 5, 20.0);
    let a = gist(&img, &p);
    let b = Gist::new(&p).describe(&img);
    assert_eq!(a, b);
    // Non-square, larger, and smaller-than-128 inputs all give 512 finite values.
    let big = RgbImage::from_raw(640, 480, vec![90; 640 * 480 * 3]).unwrap();
    let g = gist(&big, &p);
    assert_eq!(g.len(), 512);
    assert!(g.iter().all(|v| v.is_finite()));
    let tiny =
        RgbImage::from_raw(30, 20, (0..30 * 20 * 3).map(|i| (i % 251) as u8).collect()).unwrap();
    assert!(gist(&tiny, &p).iter().all(|v| v.is_finite()));
}

#[test]
fn mi_orders_identical_shifted_different() {
    let cases = [
        (
            scene(0.0),
            scene(2.0),
            vec![texture(0, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0), noise(7)],
        ),
        (
            texture(0, 0.0, 1, 0.0),
            texture(0, 2.0, 1, 0.0),
            vec![texture(1, 0.0, 1, 0.0), texture(2, 0.0, 1, 0.0), noise(7)],
        ),
        (
            texture(2, 0.0, 1, 0.0),
            texture(2, 2.0, 1, 0.0),
            vec![texture(0, 0.0, 1, 0.0), texture(1, 0.0, 1, 0.0), noise(7)],
        ),
    ];
    for (k, (a, near, fars)) in cases.iter().enumerate() {
        let m_self = mutual_information(a, a, 32);
        let m_near = mutual_information(a, near, 32);
        assert!(m_self > m_near, "case {k}: self {m_self} near {m_near}");
        for (f, far) in fars.iter().enumerate() {
            let m_far = mutual_information(a, far, 32);
            assert!(
                m_near > m_far,
                "case {k} far {f}: near {m_near} far {m_far}"
            );
            assert!(m_far >= 0.0);
        }
        // Symmetric (to rounding).
        let m_rev = mutual_information(near, a, 32);
        assert!((m_rev - m_near).abs() < 1e-9);
    }
    // A constant image carries no information.
    let flat = image(|_, _| 100.0);
    assert_eq!(mutual_information(&flat, &scene(0.0), 32), 0.0);
}

fn time_lap(n: usize) -> Vec<MapFrame> {
    (0..n).map(|i| MapFrame::at(i as f64)).collect()
}

fn sorted(mut v: Vec<usize>) -> Vec<usize> {
    v.sort();
    v
}

#[test]
fn places_by_time() {
    let lap = time_lap(20);
    for i in 0..20 {
        assert_eq!(
            nearest_frames(PlaceKind::Time, &lap, i, PlaceSize::N(1)),
            vec![i]
        );
        assert_eq!(
            nearest_frames(PlaceKind::Time, &lap, i, PlaceSize::N(0)),
            vec![i]
        );
    }
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 5, PlaceSize::N(3)),
        vec![5, 4, 6]
    );
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 5, PlaceSize::N(4)),
        vec![5, 4, 6, 3]
    );
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 10, PlaceSize::N(5)),
        vec![10, 9, 11, 8, 12]
    );
    // Window shifts at the ends.
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 0, PlaceSize::N(3)),
        vec![0, 1, 2]
    );
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 19, PlaceSize::N(3)),
        vec![19, 18, 17]
    );
    assert_eq!(
        nearest_frames(PlaceKind::Time, &lap, 1, PlaceSize::N(4)),
        vec![1, 0, 2, 3]
    );
    // N larger than the lap, or Lap: the whole lap, ranked.
    let all: Vec<usize> = (0..20).collect();
    for n in [
        PlaceSize::N(20),
        PlaceSize::N(21),
        PlaceSize::N(1000),
        PlaceSize::Lap,
    ] {
        let p = nearest_frames(PlaceKind::Time, &lap, 7, n);
        assert_eq!(p.len(), 20);
        assert_eq!(p[0], 7);
        assert_eq!(sorted(p.clone()), all);
        let d: Vec<f64> = p.iter().map(|&j| (j as f64 - 7.0).abs()).collect();
        assert!(d.windows(2).all(|w| w[0] <= w[1]));
    }
    // Duplicate timestamps: the frame itself still comes first.
    let dup = vec![MapFrame::at(0.0), MapFrame::at(0.0), MapFrame::at(1.0)];
    assert_eq!(
        nearest_frames(PlaceKind::Time, &dup, 1, PlaceSize::N(2)),
        vec![1, 0]
    );
    // Errors.
    assert!(try_nearest_frames(PlaceKind::Time, &lap, 20, PlaceSize::N(1)).is_err());
    assert!(try_nearest_frames(PlaceKind::Gist, &lap, 0, PlaceSize::N(1)).is_err());
    assert!(try_nearest_frames(PlaceKind::Mi, &lap, 0, PlaceSize::N(1)).is_err());
}

/// A lap of 5 groups x 4 frames (frames of a group interleaved through the lap), each group one
/// texture with small shifts and per-frame noise.
fn appearance_lap() -> (Vec<f64>, Vec<RgbImage>, Vec<usize>) {
    let mut times = Vec::new();
    let mut images = Vec::new();
    let mut groups = Vec::new();
    for k in 0..20 {
        let group = k % 5;
        let member = k / 5;
        times.push(k as f64);
        images.push(texture(group, member as f64, 100 + k as u64, 12.0));
        groups.push(group);
    }
    (times, images, groups)
}

#[test]
fn places_by_gist_and_mi_are_own_group() {
    let (times, images, groups) = appearance_lap();
    let lap = map_frames(&times, &images, &DescriptorParams::default()).unwrap();
    assert!(lap.iter().all(|f| f.gist.as_ref().unwrap().len() == 512));
    for kind in [PlaceKind::Gist, PlaceKind::Mi] {
        for i in 0..20 {
            let p = nearest_frames(kind, &lap, i, PlaceSize::N(4));
            assert_eq!(p[0], i);
            assert!(
                p.iter().all(|&j| groups[j] == groups[i]),
                "{kind:?} frame {i}: place {p:?}"
            );
            let whole = nearest_frames(kind, &lap, i, PlaceSize::Lap);
            assert_eq!(&whole[..4], &p[..]);
            assert_eq!(sorted(whole), (0..20).collect::<Vec<_>>());
        }
    }
    // Localisation: a fresh noisy, shifted view of each texture finds a frame of its group.
    let gists: Vec<Vec<f32>> = lap.iter().map(|f| f.gist.clone().unwrap()).collect();
    let ex = Gist::new(&GistParams::default());
    for group in 0..5 {
        let q = ex.describe(&texture(group, 1.5, 999, 12.0));
        assert_eq!(groups[nearest_by_gist(&q, &gists)], group);
    }
    assert_eq!(nearest_by_gist(&gists[7], &gists), 7);
}

#[test]
fn lap_descriptors_are_deterministic() {
    let (times, images, _) = appearance_lap();
    let p = DescriptorParams::default();
    let a = map_frames(&times, &images, &p).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| map_frames(&times, &images, &p).unwrap());
    assert_eq!(a, b);
    for kind in [PlaceKind::Time, PlaceKind::Gist, PlaceKind::Mi] {
        for i in [0, 7, 19] {
            assert_eq!(
                nearest_frames(kind, &a, i, PlaceSize::N(6)),
                nearest_frames(kind, &b, i, PlaceSize::N(6))
            );
        }
    }
    assert!(map_frames(&times[..3], &images, &p).is_err());
}

/// Timing of one GIST on a 640x480 frame (filter bank built once, as in a lap):
/// `cargo test -p placed-trainer --release --test places -- --ignored --nocapture gist_speed`.
#[test]
#[ignore]
fn gist_speed_640x480() {
    let img = RgbImage::from_raw(
        640,
        480,
        (0..640 * 480 * 3)
            .map(|i| (hash(i as i64, 0, 1) * 255.0) as u8)
            .collect(),
    )
    .unwrap();
    let p = GistParams::default();
    let t0 = std::time::Instant::now();
    let ex = Gist::new(&p);
    let build = t0.elapsed();
    let reps = 10;
    let t1 = std::time::Instant::now();
    for _ in 0..reps {
        std::hint::black_box(ex.describe(&img));
    }
    let per = t1.elapsed() / reps;
    let t2 = std::time::Instant::now();
    std::hint::black_box(gist(&img, &p));
    let oneshot = t2.elapsed();
    let a = RgbImage::from_raw(640, 480, img.data.clone()).unwrap();
    let t3 = std::time::Instant::now();
    std::hint::black_box(mutual_information(&a, &img, 32));
    let mi = t3.elapsed();
    println!(
        "Gist::new {build:?}; describe 640x480 {per:?} (mean of {reps}); gist() one-shot {oneshot:?}; mutual_information 640x480 {mi:?}"
    );
}
