//! Fixtures for the checks: a tiny real bank, an engine on it (no transport: the engine is what
//! reads frames and events), a route directory with four frames, and a cursor that reads
//! fixed-size fields out of the fuzzer's bytes.
//!
//! Owns nothing of the product; the checks call the product's own parsers and validators.

use placed_daemon::{Config, Engine};
use placed_model_bank::bank::{BankMeta, PlaceEntry, Pose, TrainingSummary, write_bank};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Width and height limits the engine is configured with.
pub const MAX_W: u32 = 96;
/// See [`MAX_W`].
pub const MAX_H: u32 = 80;

fn dir() -> &'static Path {
    static D: OnceLock<tempfile::TempDir> = OnceLock::new();
    D.get_or_init(|| tempfile::tempdir().expect("temp dir"))
        .path()
}

/// A valid bank of four small 32x64 models with poses on a line (map frames 1..=4).
pub fn bank_path() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let g = placed_detector::params::ModelGeometry::caltech();
        let n = g.cells_w() * g.cells_h() * 10;
        let meta = BankMeta::new(&g, 10, [0.0, 0.11, 0.11], "fuzz", -0.5);
        let places: Vec<(PlaceEntry, Vec<f32>)> = (1..=4u32)
            .map(|k| {
                (
                    PlaceEntry {
                        frame: k,
                        lap: 1,
                        t: k as f64,
                        pose: Some(Pose {
                            x: 2.0 * k as f64,
                            y: 0.0,
                            yaw: 0.0,
                        }),
                        appearance: vec![],
                        bias: 0.1 * k as f32,
                        summary: TrainingSummary::default(),
                        crc: 0,
                    },
                    (0..n)
                        .map(|i| ((i * 31 + k as usize) % 17) as f32 * 1e-3 - 8e-3)
                        .collect(),
                )
            })
            .collect();
        let p = dir().join("fuzz.bank");
        write_bank(&p, meta, &vec![0.001; n], &places).expect("writing the fuzz bank");
        p
    })
}

/// The bytes of [`bank_path`].
pub fn bank_bytes() -> &'static [u8] {
    static B: OnceLock<Vec<u8>> = OnceLock::new();
    B.get_or_init(|| std::fs::read(bank_path()).expect("reading the fuzz bank"))
}

/// An engine on [`bank_path`], frames up to [`MAX_W`] x [`MAX_H`].
pub fn engine() -> &'static Mutex<Engine> {
    static E: OnceLock<Mutex<Engine>> = OnceLock::new();
    E.get_or_init(|| {
        let text = format!(
            "[service]\nnamespace = \"fuzz\"\n[bank]\npath = \"{}\"\n[detector]\nmax_width = {MAX_W}\nmax_height = {MAX_H}\nmin_height = 50\n",
            bank_path().display()
        );
        let cfg = Config::parse(&text, "fuzz").expect("fuzz config");
        let mut e = Engine::open(&cfg).expect("engine on the fuzz bank");
        e.warm_up().expect("warm-up");
        Mutex::new(e)
    })
}

/// A route directory with frames 1..=4 (8x6 PNGs); targets write `route.csv` / `gt.csv` in it.
pub fn route_dir() -> &'static Path {
    static R: OnceLock<PathBuf> = OnceLock::new();
    R.get_or_init(|| {
        let r = dir().join("route");
        let f = r.join("frames");
        std::fs::create_dir_all(&f).expect("route dir");
        for i in 1..=4u8 {
            image::RgbImage::from_pixel(8, 6, image::Rgb([i * 10; 3]))
                .save(f.join(format!("{i:06}.png")))
                .expect("frame");
        }
        r
    })
}

/// Reads little-endian fields from the fuzzer's bytes; zeros once they run out.
pub struct Cursor<'a>(pub &'a [u8]);

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        let n = N.min(self.0.len());
        b[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        b
    }
    /// The next u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    /// The next u64.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    /// The next f64 (any bit pattern: NaN, infinities, subnormals).
    pub fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    /// The next f32.
    pub fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    /// What is left.
    pub fn rest(&self) -> &[u8] {
        self.0
    }
}

/// A zeroed result buffer, as the daemon's loaned sample starts.
pub fn detections() -> Box<placed_client::Detections> {
    // SAFETY: `Detections` is repr(C) plain data (integers, floats and arrays of them): all
    // zero bytes are a valid value.
    Box::new(unsafe { std::mem::zeroed() })
}
