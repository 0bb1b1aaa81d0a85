//! Shared fixtures: a bank of random models with poses on a line, frames of noise, and a
//! daemon on its own namespace, all in this process (real iceoryx2 services).

#![allow(dead_code)]

use placed_client::{FrameHeader, PixelFormat, ServiceNames, Transport};
use placed_daemon::{Config, Daemon};
use placed_detector::boosted::{AcfDetector, BoostedModel, TreeArrays};
use placed_detector::detect::DetectorConfig;
use placed_detector::image::RgbView;
use placed_detector::model::AnyDetector;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_model_bank::bank::{
    BankMeta, HeldOut, PlaceEntry, Pose, TrainingSummary, write_bank, write_boosted_bank_bytes,
};
use std::path::{Path, PathBuf};

pub const W: u32 = 160;
pub const H: u32 = 128;
pub const PLACES: u32 = 12;

pub struct Rng(pub u64);
impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Map frames are 100, 101, ... at poses x = 0, 2, 4, ... metres.
pub fn map_frame(i: u32) -> u64 {
    100 + i as u64
}

pub fn make_bank(dir: &Path) -> PathBuf {
    make_bank_choosing(dir, &[])
}

/// Place models whose held-out measure lost to the generic model: the places of
/// [`make_bank_with_choices`].
pub const GENERIC_CHOSEN: [u32; 2] = [3, 7];

/// [`make_bank`] with the places [`GENERIC_CHOSEN`] recorded as no better than the generic
/// model on held-out frames, and every other place as better.
pub fn make_bank_with_choices(dir: &Path) -> PathBuf {
    make_bank_choosing(dir, &GENERIC_CHOSEN)
}

fn make_bank_choosing(dir: &Path, generic_for: &[u32]) -> PathBuf {
    let g = ModelGeometry::caltech();
    let n = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(&g, 10, [0.0, 0.11, 0.11], "time-n10", -0.5);
    let mut r = Rng(7);
    let weights = |r: &mut Rng| -> Vec<f32> { (0..n).map(|_| r.f32() * 0.2 - 0.1).collect() };
    let places: Vec<(PlaceEntry, Vec<f32>)> = (0..PLACES)
        .map(|k| {
            (
                PlaceEntry {
                    frame: map_frame(k) as u32,
                    lap: 1,
                    t: k as f64,
                    pose: Some(Pose {
                        x: 2.0 * k as f64,
                        y: 0.0,
                        yaw: 0.0,
                    }),
                    appearance: vec![],
                    bias: 0.1 * k as f32,
                    summary: TrainingSummary {
                        held_out: (!generic_for.is_empty()).then_some(HeldOut {
                            frames: 5,
                            people: 9,
                            place_ap: if generic_for.contains(&k) { 0.5 } else { 0.9 },
                            generic_ap: 0.7,
                        }),
                        ..TrainingSummary::default()
                    },
                    crc: 0,
                },
                weights(&mut r),
            )
        })
        .collect();
    let fb = weights(&mut r);
    let path = dir.join("test.bank");
    write_bank(&path, meta, &fb, &places).unwrap();
    path
}

/// The bank's place entries: map frames 100.. at poses x = 0, 2, 4, ... metres.
fn entries() -> Vec<PlaceEntry> {
    (0..PLACES)
        .map(|k| PlaceEntry {
            frame: map_frame(k) as u32,
            lap: 1,
            t: k as f64,
            pose: Some(Pose {
                x: 2.0 * k as f64,
                y: 0.0,
                yaw: 0.0,
            }),
            appearance: vec![],
            bias: 0.0,
            summary: TrainingSummary::default(),
            crc: 0,
        })
        .collect()
}

/// A bank of boosted models (random full depth-2 trees over the Caltech window, leaves
/// around zero so that many windows pass the cascade), place model `k` with `24 + 4k` trees:
/// more than the fallback's 20, as adapted place models have.
pub fn make_boosted_bank(dir: &Path) -> PathBuf {
    let g = ModelGeometry::caltech();
    let nf = (g.cells_w() * g.cells_h() * 10) as u64;
    let mut r = Rng(11);
    let model = |trees: usize, r: &mut Rng| {
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..TreeArrays::default()
        };
        for _ in 0..trees {
            for k in 0..7u32 {
                let internal = k < 3;
                t.fids.push(if internal {
                    (r.next_u64() % nf) as u32
                } else {
                    0
                });
                t.thrs.push(if internal { r.f32() * 0.2 } else { 0.0 });
                t.child.push(if internal { 2 * k + 2 } else { 0 });
                t.hs.push(if internal { 0.0 } else { r.f32() * 0.2 - 0.1 });
            }
        }
        let pad = PyramidParams::for_model(&g).pad;
        BoostedModel::new(g.clone(), 10, -1.0, pad, t).unwrap()
    };
    let mut pyramid = PyramidParams::for_model(&g);
    pyramid.lambdas = Some([0.0, 0.11, 0.11]);
    let fallback = AcfDetector {
        model: model(20, &mut r),
        pyramid,
        nms_overlap: 0.65,
    };
    let places: Vec<BoostedModel> = (0..PLACES as usize)
        .map(|k| model(24 + 4 * k, &mut r))
        .collect();
    let entries = entries();
    let pairs: Vec<_> = entries.iter().zip(&places).collect();
    let meta = BankMeta::of_boosted(&fallback, "time-n10");
    let b = write_boosted_bank_bytes(meta, &fallback.model, &pairs).unwrap();
    let path = dir.join("boosted.bank");
    std::fs::write(&path, b).unwrap();
    path
}

pub fn config(bank: &Path, ns: &str, extra: &str) -> Config {
    let text = format!(
        "[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n[bank]\npath = \"{}\"\n[detector]\nmax_width = {W}\nmax_height = {H}\nmin_height = 50\n{extra}",
        bank.display()
    );
    Config::parse(&text, "test").unwrap()
}

pub fn noise_frame(seed: u64) -> Vec<u8> {
    let mut r = Rng(seed);
    (0..W * H * 3).map(|_| (r.next_u64() >> 56) as u8).collect()
}

pub struct Rig {
    pub dir: tempfile::TempDir,
    pub bank: PathBuf,
    pub names: ServiceNames,
    pub daemon: Daemon,
    pub tr: Transport,
    pub frames: placed_client::FramePublisher,
    pub loc: placed_client::Publisher<placed_client::Localisation>,
    pub dets: placed_client::Subscriber<placed_client::Detections>,
}

pub fn rig(tag: &str, extra: &str) -> Rig {
    rig_with(tag, extra, |_| {})
}

pub fn rig_with(tag: &str, extra: &str, edit: impl FnOnce(&mut Config)) -> Rig {
    rig_of(make_bank, tag, extra, edit)
}

/// A rig serving the bank `make` writes.
pub fn rig_of(
    make: fn(&Path) -> PathBuf,
    tag: &str,
    extra: &str,
    edit: impl FnOnce(&mut Config),
) -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let bank = make(dir.path());
    let ns = format!("placed-dtest-{}-{tag}", std::process::id());
    let mut cfg = config(&bank, &ns, extra);
    edit(&mut cfg);
    let daemon = Daemon::new(&cfg).unwrap();
    let names = ServiceNames::new(&ns, "cam0").unwrap();
    let tr = Transport::new("test-peer").unwrap();
    let frames = tr.frame_publisher(&names, (W * H * 3) as usize).unwrap();
    let loc = tr.localisation_publisher(&names).unwrap();
    let dets = tr.detections_subscriber(&names).unwrap();
    Rig {
        dir,
        bank,
        names,
        daemon,
        tr,
        frames,
        loc,
        dets,
    }
}

impl Rig {
    pub fn send_frame(&self, seq: u64, pixels: &[u8]) -> FrameHeader {
        let mut h = FrameHeader::new(PixelFormat::Rgb8, W, H, seq);
        h.frame_id = 1000 + seq;
        self.frames.send(&h, pixels).unwrap();
        h
    }

    /// Runs the daemon until it publishes one result and returns it.
    pub fn result(&mut self) -> placed_client::Detections {
        for _ in 0..10_000 {
            self.daemon.poll_once().unwrap();
            if let Some(d) = self.dets.try_receive().unwrap() {
                return *d;
            }
        }
        panic!("no result");
    }
}

/// Offline detection of `pixels` with bank block `block` (0 = fallback): what `placectl detect
/// --bank` computes.
pub fn offline(bank: &Path, block: u32, pixels: &[u8]) -> Vec<(f32, f32, f32, f32, f32)> {
    let b = placed_model_bank::Bank::read(bank).unwrap();
    let model = b.any_model(block as usize).unwrap();
    let cfg = DetectorConfig {
        min_height: 50.0,
        ..DetectorConfig::default()
    };
    let mut det = AnyDetector::new();
    let mut out = vec![];
    let v = RgbView::new(pixels, W as usize, H as usize, W as usize * 3).unwrap();
    det.detect(&v, &model, &cfg, &mut out).unwrap();
    out.iter()
        .take(placed_client::MAX_BOXES)
        .map(|d| (d.x, d.y, d.w, d.h, d.score))
        .collect()
}

pub fn boxes(d: &placed_client::Detections) -> Vec<(f32, f32, f32, f32, f32)> {
    d.boxes()
        .iter()
        .map(|b| (b.x, b.y, b.w, b.h, b.score))
        .collect()
}
