//! The fuzz targets' checks, one function per target, each taking the raw input bytes.
//!
//! The libFuzzer targets in `fuzz/fuzz_targets/` are one-line calls of these functions, and
//! `tests/regressions.rs` calls the same functions on every file of `fuzz/regressions/TARGET/`
//! and `fuzz/seeds/TARGET/` in an ordinary `cargo test`, so an input that once crashed a target
//! is replayed through exactly the code that crashed.
//!
//! A check returns normally when the product behaved (refused the input with an error, or
//! accepted it and what it produced holds the stated properties) and panics otherwise: a
//! panic inside the product, or a failed assertion here.
#![warn(missing_docs)]

pub mod fixtures;

use fixtures::{Cursor, MAX_H, MAX_W};
use placed_client::{FrameHeader, Localisation, PixelFormat, status};
use placed_dataset::{LapSpec, Route};
use placed_model_bank::Bank;
use std::path::Path;
use std::sync::Mutex;

/// A target's check: returns when the product behaved, panics when it did not.
pub type Check = fn(&[u8]);

/// Every target: its name (the directory under `fuzz/seeds/` and `fuzz/regressions/`, and the
/// libFuzzer binary) and its check.
pub const TARGETS: [(&str, Check); 7] = [
    ("bank", bank),
    ("frame", frame),
    ("localisation", localisation),
    ("config", config),
    ("csv", csv),
    ("route", route),
    ("image", image),
];

/// An image file's bytes (frames on disk, training crops: anything a user points the tools
/// at): decoding either fails with an error or yields an image whose size describes its pixels.
pub fn image(data: &[u8]) {
    if let Ok(img) = placed_detector::image::RgbImage::decode(data) {
        assert!(img.width > 0 && img.height > 0);
        assert_eq!(img.data.len(), img.width * img.height * 3);
        assert_eq!(img.view().width, img.width);
    }
}

/// A model bank's bytes (a file anyone may have truncated, flipped or replaced): opening it
/// either fails with an error or yields models that passed their checks (finite weights).
///
/// The first byte picks: odd, the valid fixture bank with the rest XORed over it (and, when
/// bit 1 is set, truncated); even, the bytes themselves.
pub fn bank(data: &[u8]) {
    let bytes = match data.split_first() {
        Some((&k, rest)) if k & 1 == 1 => {
            let mut b = fixtures::bank_bytes().to_vec();
            for (i, &x) in rest.iter().enumerate() {
                let j = (i * 131 + x as usize) % b.len();
                b[j] ^= x;
            }
            if k & 2 == 2 {
                b.truncate((k as usize * 97) % b.len());
            }
            b
        }
        _ => data.to_vec(),
    };
    if let Ok(bank) = Bank::new(bytes) {
        let _ = bank.verify();
        for i in 0..bank.entries().len() {
            if let Ok(p) = bank.packed(i) {
                assert!(p.weights().iter().all(|w| w.is_finite()));
            }
        }
    }
}

/// A frame from shared memory (a peer may be buggy or hostile): any header and any payload go
/// through the daemon's engine, which validates and scores or rejects it. An accepted header
/// really describes the payload; the result is `REJECTED` exactly when the header is invalid;
/// boxes are finite and of positive size.
///
/// Layout: version, pixel format, width, height, stride (u32 each, reduced modulo small
/// bounds), sequence, timestamp, frame id (u64 each), then the pixels.
pub fn frame(data: &[u8]) {
    let mut c = Cursor(data);
    let hdr = FrameHeader {
        version: c.u32() % 3,
        pixel_format: c.u32() % 5,
        width: c.u32() % (2 * MAX_W),
        height: c.u32() % (2 * MAX_H),
        stride: c.u32() % (8 * MAX_W),
        sequence: c.u64(),
        timestamp_ns: c.u64(),
        frame_id: c.u64(),
        ..FrameHeader::default()
    };
    let pixels = c.rest();
    let valid = hdr.validate(pixels.len(), MAX_W, MAX_H);
    if let Ok(f) = valid {
        let row = hdr.width as u64 * f.bytes_per_pixel() as u64;
        assert!(hdr.stride as u64 >= row);
        assert!(pixels.len() as u64 >= hdr.stride as u64 * (hdr.height as u64 - 1) + row);
    }
    let mut out = fixtures::detections();
    let mut e = fixtures::engine().lock().unwrap_or_else(|e| e.into_inner());
    e.process_frame(&hdr, pixels, hdr.timestamp_ns, &mut out);
    assert_eq!(out.status == status::REJECTED, valid.is_err());
    assert!(
        out.boxes()
            .iter()
            .all(|b| b.score.is_finite() && b.w > 0.0 && b.h > 0.0)
    );
}

/// Localisation events from shared memory: one to four events of any bytes, each followed by
/// a prefetch, then a valid 64x64 frame, through the daemon's engine. The frame is still
/// scored (a bad event means the fallback model), status `OK`.
pub fn localisation(data: &[u8]) {
    let mut c = Cursor(data);
    let mut e = fixtures::engine().lock().unwrap_or_else(|e| e.into_inner());
    for _ in 0..(c.u32() % 4 + 1) {
        let ev = Localisation {
            version: c.u32() % 3,
            state: c.u32() % 4,
            sequence: c.u64(),
            timestamp_ns: c.u64(),
            map_frame: c.u64() % 8,
            x: c.f64(),
            y: c.f64(),
            yaw: c.f64(),
            has_pose: c.u32() % 3,
            confidence: c.f32(),
        };
        e.on_localisation(&ev);
        let _ = e.prefetch_one();
    }
    let (w, h) = (64u32, 64u32);
    let mut hdr = FrameHeader::new(PixelFormat::Rgb8, w, h, c.u64());
    hdr.timestamp_ns = c.u64();
    let pixels = vec![128u8; (w * h * 3) as usize];
    let mut out = fixtures::detections();
    e.process_frame(&hdr, &pixels, hdr.timestamp_ns, &mut out);
    assert_eq!(out.status, status::OK);
}

/// The daemon's TOML config: any text is parsed into a config (whose warnings are then
/// computed) or refused with an error. Bytes that are not UTF-8 are not a config.
pub fn config(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(cfg) = placed_daemon::Config::parse(text, "fuzz")
    {
        let _ = cfg.warnings(Path::new("fuzz.toml"));
    }
}

/// Detection and ground-truth CSVs, and the evaluator on what they parse to: refused with an
/// error, or finite boxes (ground truth of positive size, detections of non-negative size);
/// metrics in [0, 1] (or NaN); every missed person diagnosed once; the AP ceiling in [0, 1].
/// What the reader accepts, its writer writes back and the reader reads again unchanged.
///
/// The input holds a ground-truth file, then (after a form feed) a detection file; without a
/// form feed the same text is both.
pub fn csv(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (g, d) = text.split_once('\u{c}').unwrap_or((text, text));
    let gt = placed_eval::parse_gt(g, Path::new("gt.csv"));
    let dets = placed_eval::parse_dets(d, Path::new("dets.csv"));
    if let Ok(gt) = &gt {
        assert!(
            gt.iter()
                .all(|b| b.w > 0.0 && b.h > 0.0 && b.x.is_finite() && b.y.is_finite())
        );
        assert!(gt.iter().all(placed_eval::GtBox::is_valid));
        let mut text = Vec::new();
        placed_eval::write_gt(&mut text, gt).expect("writing to memory");
        let text = String::from_utf8(text).expect("the writer writes UTF-8");
        let back = placed_eval::parse_gt(&text, Path::new("gt.csv")).expect("reading it back");
        assert_eq!(&back, gt, "gt.csv does not round-trip:\n{text}");
    }
    if let Ok(dets) = &dets {
        assert!(
            dets.iter()
                .all(|b| b.w >= 0.0 && b.h >= 0.0 && b.score.is_finite())
        );
    }
    if let (Ok(gt), Ok(dets)) = (gt, dets) {
        let r = placed_eval::evaluate(&gt, &dets, &placed_eval::EvalOptions::default())
            .expect("the default options are valid");
        let s = r.summary();
        for v in [s.ap, s.max_f1, s.lamr] {
            assert!(v.is_nan() || (0.0..=1.0).contains(&v), "{s:?}");
        }
        let d = placed_eval::diagnose(&r);
        assert_eq!(
            d.missed.poorly_placed + d.missed.unseen,
            s.counts.gt_missed_fn
        );
        assert!(d.top_false.total() <= d.top && (0.0..=1.0).contains(&d.ap_ceiling));
    }
}

/// A route directory's `route.csv` and `gt.csv` (beside four real frames), and a lap spec: read
/// into a sane route (laps >= 1, finite times and poses, positive finite boxes, every frame
/// once) or refused with an error.
///
/// The input holds `route.csv`, `gt.csv` and a lap spec, separated by form feeds; a part that
/// is absent means that file is absent (or no lap spec).
pub fn route(data: &[u8]) {
    // The route directory is one per process: one input at a time writes and reads it.
    static DIR: Mutex<()> = Mutex::new(());
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _dir = DIR.lock().unwrap_or_else(|e| e.into_inner());
    let mut parts = text.splitn(3, '\u{c}');
    let (route, gt, spec) = (parts.next(), parts.next(), parts.next());
    let dir = fixtures::route_dir();
    let write = |name: &str, body: Option<&str>| {
        let p = dir.join(name);
        match body {
            Some(b) => std::fs::write(&p, b).expect("writing"),
            None => {
                let _ = std::fs::remove_file(&p);
            }
        }
    };
    write("route.csv", route);
    write("gt.csv", gt);
    let laps = spec.and_then(|s| LapSpec::parse(s).ok());
    if let Ok(r) = Route::open(dir, laps.as_ref()) {
        let mut total = 0;
        for lap in r.laps() {
            assert!(lap >= 1);
            let frames = r.frames_of_lap(lap);
            total += frames.len();
            for f in frames {
                assert!(f.t.is_finite());
                if let Some(p) = f.pose {
                    assert!(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite());
                }
                for b in r.boxes(f.frame) {
                    assert!(b.w > 0.0 && b.h > 0.0 && b.x.is_finite() && b.y.is_finite());
                }
            }
        }
        assert_eq!(total, 4);
    }
}
