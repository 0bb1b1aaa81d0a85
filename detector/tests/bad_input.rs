//! Bad input gets a clear error or a correct result, never a panic.

use placed_detector::chns::{ChnsWorkspace, chns_compute};
use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_detector::features::FeatureMap;
use placed_detector::image::{ImageError, RgbImage, RgbView};
use placed_detector::params::{ChnsParams, ModelGeometry};
use placed_detector::pyramid::PyramidError;
use placed_detector::score::PackedModel;

fn model() -> Model {
    let g = ModelGeometry::inria();
    let n = g.cells_w() * g.cells_h() * 10;
    Model {
        geometry: g.clone(),
        lambdas: [0.0, 0.11, 0.11],
        packed: PackedModel::pack(g.cells_w(), g.cells_h(), 10, &vec![0.01; n], -1.0).unwrap(),
        cascade: None,
    }
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    let mut v = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::Png)
        .unwrap();
    v
}

#[test]
fn zero_sized_and_inconsistent_buffers_are_errors() {
    assert!(matches!(
        RgbView::new(&[], 0, 10, 0),
        Err(ImageError::Empty { .. })
    ));
    assert!(matches!(
        RgbView::new(&[0; 10], 4, 4, 12),
        Err(ImageError::BadBuffer { .. })
    ));
    assert!(matches!(
        RgbView::new(&[0; 100], 4, 4, 2),
        Err(ImageError::BadBuffer { .. })
    ));
    assert!(matches!(
        RgbView::new(&[0; 100], usize::MAX / 2, 4, usize::MAX),
        Err(ImageError::BadBuffer { .. })
    ));
    assert!(RgbImage::from_raw(3, 3, vec![0; 26]).is_err());
}

#[test]
fn images_smaller_than_the_model_are_a_clear_error() {
    let data = vec![100u8; 40 * 60 * 3];
    let v = RgbView::new(&data, 40, 60, 120).unwrap();
    let mut out = Vec::new();
    let mut cfg = DetectorConfig {
        min_height: 100.0,
        ..DetectorConfig::default()
    };
    let err = Detector::new()
        .detect(&v, &model(), &cfg, &mut out)
        .unwrap_err();
    assert!(
        matches!(
            err,
            placed_detector::detect::DetectError::Pyramid(PyramidError::TooSmall { .. })
        ),
        "{err}"
    );
    assert!(err.to_string().contains("smaller than the model"), "{err}");
    // Upsampling makes the same image usable.
    cfg.min_height = 25.0;
    Detector::new()
        .detect(&v, &model(), &cfg, &mut out)
        .unwrap();
}

#[test]
fn tiny_images_are_errors_for_channels() {
    for (w, h) in [(1, 1), (3, 9), (9, 3), (1, 100)] {
        let data = vec![7u8; w * h * 3];
        let v = RgbView::new(&data, w, h, w * 3).unwrap();
        let r = chns_compute(
            &v,
            &ChnsParams::default(),
            &mut ChnsWorkspace::new(),
            &mut FeatureMap::new(),
        );
        assert!(r.is_err(), "{w}x{h}");
    }
}

#[test]
fn odd_sizes_and_strides_work() {
    let m = model();
    let cfg = DetectorConfig {
        min_height: 100.0,
        ..DetectorConfig::default()
    };
    let mut det = Detector::new();
    for (w, h) in [(41, 101), (97, 131), (133, 257), (255, 129), (64, 128)] {
        let stride = w * 3 + 5;
        let data: Vec<u8> = (0..stride * h).map(|i| (i * 31 % 251) as u8).collect();
        let v = RgbView::new(&data, w, h, stride).unwrap();
        let mut out = Vec::new();
        det.detect(&v, &m, &cfg, &mut out).unwrap();
        for d in &out {
            assert!(
                d.x.is_finite() && d.y.is_finite() && d.w > 0.0 && d.h > 0.0 && d.score.is_finite()
            );
        }
        let r = chns_compute(
            &v,
            &ChnsParams::default(),
            &mut ChnsWorkspace::new(),
            &mut FeatureMap::new(),
        );
        r.unwrap();
    }
    // A stride with padding gives the same result as the packed image.
    let (w, h) = (97, 131);
    let packed: Vec<u8> = (0..w * h * 3).map(|i| (i * 17 % 253) as u8).collect();
    let mut padded = vec![0u8; (w * 3 + 7) * h];
    for y in 0..h {
        padded[y * (w * 3 + 7)..y * (w * 3 + 7) + w * 3]
            .copy_from_slice(&packed[y * w * 3..(y + 1) * w * 3]);
    }
    let (mut a, mut b) = (FeatureMap::new(), FeatureMap::new());
    let mut ws = ChnsWorkspace::new();
    chns_compute(
        &RgbView::new(&packed, w, h, w * 3).unwrap(),
        &ChnsParams::default(),
        &mut ws,
        &mut a,
    )
    .unwrap();
    chns_compute(
        &RgbView::new(&padded, w, h, w * 3 + 7).unwrap(),
        &ChnsParams::default(),
        &mut ws,
        &mut b,
    )
    .unwrap();
    assert_eq!(a.as_slice(), b.as_slice());
}

#[test]
fn grey_16_bit_and_alpha_pngs_decode_like_their_8_bit_rgb() {
    let (w, h) = (70, 130);
    let rgb = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 3) as u8, (y * 2) as u8, ((x + y) % 256) as u8])
    });
    let base = RgbImage::decode(&png(image::DynamicImage::ImageRgb8(rgb.clone()))).unwrap();
    let rgb16 = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(w, h, |x, y| {
        let p = rgb.get_pixel(x, y).0;
        image::Rgb([p[0] as u16 * 257, p[1] as u16 * 257, p[2] as u16 * 257])
    });
    assert_eq!(
        RgbImage::decode(&png(image::DynamicImage::ImageRgb16(rgb16))).unwrap(),
        base
    );
    let rgba = image::RgbaImage::from_fn(w, h, |x, y| {
        let p = rgb.get_pixel(x, y).0;
        image::Rgba([p[0], p[1], p[2], 10])
    });
    assert_eq!(
        RgbImage::decode(&png(image::DynamicImage::ImageRgba8(rgba))).unwrap(),
        base
    );
    let grey = image::GrayImage::from_fn(w, h, |x, _| image::Luma([(x * 3) as u8]));
    let g = RgbImage::decode(&png(image::DynamicImage::ImageLuma8(grey))).unwrap();
    assert!(g.data.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]));
    let grey16 = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(w, h, |x, _| {
        image::Luma([(x * 3) as u16 * 257])
    });
    assert_eq!(
        RgbImage::decode(&png(image::DynamicImage::ImageLuma16(grey16))).unwrap(),
        g
    );
    // and a grey image runs through the detector
    let mut out = Vec::new();
    Detector::new()
        .detect(
            &g.view(),
            &model(),
            &DetectorConfig {
                min_height: 100.0,
                ..DetectorConfig::default()
            },
            &mut out,
        )
        .unwrap();
}

#[test]
fn truncated_and_garbage_files_are_errors() {
    let rgb = image::RgbImage::from_fn(64, 128, |x, y| image::Rgb([x as u8, y as u8, 9]));
    let bytes = png(image::DynamicImage::ImageRgb8(rgb.clone()));
    for cut in [0, 8, 30, bytes.len() / 2, bytes.len() - 13] {
        let e = RgbImage::decode(&bytes[..cut]);
        assert!(e.is_err(), "PNG cut at {cut} decoded");
    }
    let mut jpg = Vec::new();
    image::DynamicImage::ImageRgb8(rgb)
        .write_to(
            &mut std::io::Cursor::new(&mut jpg),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
    // A JPEG cut short decodes to an error or to a full-size image (decoders pad missing scans);
    // either is fine, a panic is not.
    for cut in [0, 2, 100, jpg.len() / 2] {
        if let Ok(img) = RgbImage::decode(&jpg[..cut]) {
            assert_eq!((img.width, img.height), (64, 128));
        }
    }
    assert!(RgbImage::decode(b"definitely not an image").is_err());
    let dir = std::env::temp_dir().join(format!("placed-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("cut.png");
    std::fs::write(&p, &bytes[..bytes.len() / 3]).unwrap();
    let e = RgbImage::open(&p).unwrap_err();
    assert!(e.to_string().contains("cut.png"), "{e}");
    assert!(RgbImage::open(&dir.join("missing.png")).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
