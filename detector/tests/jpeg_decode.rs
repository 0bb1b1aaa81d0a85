//! JPEG decoding gives the pixels the reference toolbox saw: the PETS09-S2L1 frames 398, 500 and
//! 700 (`../shared/data/pets09-s2l1/frames/`) decode, through [`RgbImage::open`] and
//! [`RgbImage::decode`], to exactly the bytes of `../shared/golden/acf-detect/frame_*/rgb.u8`
//! (Octave's `imread`: GraphicsMagick on libjpeg-turbo). Skips, saying so, when `../shared` is
//! absent (fails under CI). Also: grey JPEGs come out as three equal channels, a JPEG cut
//! short is an error naming the file, and a header claiming gigapixels is refused before any
//! plane is allocated.

use placed_detector::image::RgbImage;
use std::path::{Path, PathBuf};

const FRAMES: [&str; 3] = ["000398", "000500", "000700"];

fn golden_dir() -> Option<PathBuf> {
    let needs: Vec<String> = FRAMES
        .iter()
        .flat_map(|f| [format!("frame_{f}/rgb.u8"), format!("frame_{f}/rgb.json")])
        .collect();
    let needs: Vec<&str> = needs.iter().map(String::as_str).collect();
    placed_testkit::shared_with("golden/acf-detect", &needs)
}

fn frames_dir() -> Option<PathBuf> {
    let needs: Vec<String> = FRAMES.iter().map(|f| format!("{f}.jpg")).collect();
    let needs: Vec<&str> = needs.iter().map(String::as_str).collect();
    placed_testkit::shared_with("data/pets09-s2l1/frames", &needs)
}

/// The reference's decoded frame: (width, height, bytes in MATLAB column-major order, element
/// (y, x, c) at `y + H*(x + W*c)`).
fn reference(dir: &Path, frame: &str) -> (usize, usize, Vec<u8>) {
    let meta = dir.join(format!("frame_{frame}/rgb.json"));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&meta).unwrap_or_else(|e| panic!("{}: {e}", meta.display())),
    )
    .unwrap();
    let dim = |k: &str| {
        meta[k]
            .as_u64()
            .unwrap_or_else(|| panic!("rgb.json: no {k}")) as usize
    };
    let (w, h) = (dim("width"), dim("height"));
    assert_eq!(dim("channels"), 3);
    let raw = dir.join(format!("frame_{frame}/rgb.u8"));
    let bytes = std::fs::read(&raw).unwrap_or_else(|e| panic!("{}: {e}", raw.display()));
    assert_eq!(bytes.len(), w * h * 3, "{}", raw.display());
    (w, h, bytes)
}

/// Per channel: (samples that differ, largest difference) between a decoded image and the
/// reference's column-major bytes.
fn differences(img: &RgbImage, w: usize, h: usize, reference: &[u8]) -> [(usize, u8); 3] {
    let mut out = [(0, 0); 3];
    for (c, o) in out.iter_mut().enumerate() {
        for x in 0..w {
            for y in 0..h {
                let d = img.data[(y * w + x) * 3 + c].abs_diff(reference[y + h * (x + w * c)]);
                if d > 0 {
                    o.0 += 1;
                    o.1 = o.1.max(d);
                }
            }
        }
    }
    out
}

#[test]
fn pets_frames_decode_to_the_reference_pixels() {
    let (Some(golden), Some(frames)) = (golden_dir(), frames_dir()) else {
        return;
    };
    for frame in FRAMES {
        let (w, h, want) = reference(&golden, frame);
        let path = frames.join(format!("{frame}.jpg"));
        let img = RgbImage::open(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((img.width, img.height), (w, h), "{frame}");
        assert_eq!(img.data.len(), w * h * 3);
        let diff = differences(&img, w, h, &want);
        assert!(
            diff.iter().all(|&(n, _)| n == 0),
            "frame {frame}: (differing samples, max |diff|) per channel R, G, B: {diff:?}"
        );
        let bytes = std::fs::read(&path).unwrap();
        let from_memory = RgbImage::decode(&bytes).unwrap();
        assert_eq!(from_memory, img, "{frame}: decode and open differ");
    }
}

#[test]
fn a_jpeg_cut_short_is_an_error_naming_the_file() {
    let Some(frames) = frames_dir() else { return };
    let bytes = std::fs::read(frames.join("000398.jpg")).unwrap();
    let whole = RgbImage::decode(&bytes).unwrap();
    // Without its end-of-image marker but with all its entropy data, it is the same image (as
    // libjpeg decodes it).
    assert!(bytes.ends_with(&[0xFF, 0xD9]));
    assert_eq!(RgbImage::decode(&bytes[..bytes.len() - 2]).unwrap(), whole);
    // Cut inside the headers or the entropy data: an error, not a grey-padded image.
    let dir = std::env::temp_dir().join(format!("placed-jpeg-cut-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (i, cut) in [200, bytes.len() / 2, bytes.len() - 100]
        .into_iter()
        .enumerate()
    {
        assert!(RgbImage::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        let p = dir.join(format!("cut{i}.jpg"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = RgbImage::open(&p).unwrap_err();
        assert!(e.to_string().contains(&format!("cut{i}.jpg")), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn grey_and_odd_sized_jpegs_decode_to_rgb() {
    // Encoded here by the `image` crate; sizes that are not multiples of the 8 or 16 pixel MCU.
    for (w, h) in [(37u32, 21u32), (1, 1), (64, 128)] {
        // Smooth ramps, so the lossy round trip stays close to them.
        let ramp =
            |x: u32, y: u32, a: u32, b: u32| ((a * x * 255 / w + b * y * 255 / h) / (a + b)) as u8;
        let grey = image::GrayImage::from_fn(w, h, |x, y| image::Luma([ramp(x, y, 1, 1)]));
        let rgb = image::RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([ramp(x, y, 1, 0), ramp(x, y, 0, 1), ramp(x, y, 1, 2)])
        });
        for (src, is_grey) in [
            (image::DynamicImage::ImageLuma8(grey.clone()), true),
            (image::DynamicImage::ImageRgb8(rgb.clone()), false),
        ] {
            let mut jpg = Vec::new();
            src.write_to(
                &mut std::io::Cursor::new(&mut jpg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
            let img = RgbImage::decode(&jpg).unwrap();
            assert_eq!((img.width, img.height), (w as usize, h as usize));
            let want: Vec<u8> = if is_grey {
                grey.as_raw().iter().flat_map(|&g| [g; 3]).collect()
            } else {
                rgb.as_raw().clone()
            };
            assert_eq!(img.data.len(), want.len());
            for (i, (px, src_px)) in img
                .data
                .chunks_exact(3)
                .zip(want.chunks_exact(3))
                .enumerate()
            {
                if is_grey {
                    assert!(
                        px[0] == px[1] && px[1] == px[2],
                        "{w}x{h} pixel {i}: {px:?}"
                    );
                }
                for (a, b) in px.iter().zip(src_px) {
                    assert!(
                        a.abs_diff(*b) <= 12,
                        "{w}x{h} pixel {i}: {px:?} vs {src_px:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_forged_huge_jpeg_header_is_an_error_before_allocating() {
    let rgb = image::RgbImage::from_fn(32, 16, |x, y| image::Rgb([x as u8 * 8, y as u8 * 16, 0]));
    let mut jpg = Vec::new();
    image::DynamicImage::ImageRgb8(rgb)
        .write_to(
            &mut std::io::Cursor::new(&mut jpg),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
    assert_eq!(RgbImage::decode(&jpg).unwrap().width, 32);
    // The baseline frame header: FF C0, length (2), precision (1), height (2), width (2).
    let sof = jpg
        .windows(2)
        .position(|w| w == [0xFF, 0xC0])
        .expect("a baseline SOF0 marker");
    // 3.6 gigapixels (over the decoder's own pixel cap), 1.3 and 0.16 gigapixels (under it:
    // refused by the memory limit, 512 MiB).
    for (h, w) in [(60_000u16, 60_000u16), (65_000, 20_000), (20_000, 8_000)] {
        let mut forged = jpg.clone();
        forged[sof + 5..sof + 7].copy_from_slice(&h.to_be_bytes());
        forged[sof + 7..sof + 9].copy_from_slice(&w.to_be_bytes());
        let t = std::time::Instant::now();
        let e = RgbImage::decode(&forged).unwrap_err();
        // Refused from the header (gigabytes of planes), not after filling them.
        assert!(t.elapsed().as_secs_f64() < 1.0, "{w}x{h}: {e}");
        assert!(e.to_string().contains("<memory>"), "{e}");
        assert!(e.to_string().contains("exceeds limit"), "{w}x{h}: {e}");
    }
}
