//! A bank built from real data: PETS 2009 S2.L1 (`../shared/data/pets09-s2l1`), read through the
//! PETS adapter (`--laps`). To run in seconds it uses a few frames of each lap: a temporary
//! recording whose `frames/` are symbolic links to the shared frames (nothing is copied) and
//! whose `gt.csv` is the shared one restricted to them. `bank verify` must pass on the bank and
//! fail clearly on a truncated copy, a flipped byte in a weight block and a wrong version.
//! Skips, saying so, when the shared directory is absent (set `PLACED_SHARED` to point at it);
//! fails under CI.

mod common;
use common::{generic_model, placectl};
use placed_detector::score::PackedModel;
use placed_model_bank::{Bank, ModelFile};
use std::path::{Path, PathBuf};

/// `../shared/data/pets09-s2l1` with its `gt.csv`: `None`, reported as a skip, when missing
/// outside CI; under CI that fails the test (`placed_testkit::shared_with`).
fn pets_dir() -> Option<PathBuf> {
    placed_testkit::shared_with("data/pets09-s2l1", &["gt.csv"])
}

/// The map lap's frames and the second lap's (a few of each).
const LAP1: std::ops::RangeInclusive<u32> = 1..=8;
const LAP2: std::ops::RangeInclusive<u32> = 398..=401;

/// A small PETS recording in the plain layout's frames/ + gt.csv, without route.csv (so it is
/// read through the PETS adapter with `--laps 1-8,398-401`).
fn small_pets(src: &Path, dst: &Path) {
    let frames = dst.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let keep = |f: u32| LAP1.contains(&f) || LAP2.contains(&f);
    for f in LAP1.chain(LAP2) {
        let name = format!("{f:06}.jpg");
        std::os::unix::fs::symlink(src.join("frames").join(&name), frames.join(&name)).unwrap();
    }
    let gt = std::fs::read_to_string(src.join("gt.csv")).unwrap();
    let mut lines = gt.lines();
    let mut out = String::from(lines.next().unwrap());
    out.push('\n');
    for l in lines {
        let frame: u32 = l.split(',').next().unwrap().trim().parse().unwrap();
        if keep(frame) {
            out.push_str(l);
            out.push('\n');
        }
    }
    std::fs::write(dst.join("gt.csv"), out).unwrap();
}

#[test]
fn a_pets_bank_verifies_and_its_corruptions_fail_clearly() {
    let Some(pets) = pets_dir() else { return };
    let d = std::env::temp_dir().join(format!("placectl-bank-pets-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let data = d.join("pets");
    small_pets(&pets, &data);
    let generic = d.join("generic.model");
    generic_model(&generic);
    let bank = d.join("pets.bank");
    let laps = format!(
        "{}-{},{}-{}",
        LAP1.start(),
        LAP1.end(),
        LAP2.start(),
        LAP2.end()
    );
    let o = placectl(&[
        "bank",
        "build",
        "--data",
        data.to_str().unwrap(),
        "--laps",
        &laps,
        "--lap",
        "1",
        "--n",
        "3",
        "--place",
        "time",
        "--rounds",
        "2",
        "--generic",
        generic.to_str().unwrap(),
        "--out",
        bank.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // info and verify pass; one model per map frame of lap 1.
    let o = placectl(&["bank", "info", bank.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["models"], LAP1.count());
    assert_eq!(v["place"], "time-n3");
    let frames: Vec<u64> = LAP1.map(u64::from).collect();
    assert_eq!(v["frames"], serde_json::json!(frames));
    // Every model records its training errors, so separated + not = all.
    assert_eq!(v["training_errors_unrecorded"], 0);
    assert_eq!(
        v["separable_models"].as_u64().unwrap() + v["not_separable_models"].as_u64().unwrap(),
        LAP1.count() as u64
    );
    let o = placectl(&["bank", "verify", bank.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // The blocks are the scorer's packed layout: loading is a copy that equals packing the
    // canonical weights, and the fallback is the generic model.
    let b = Bank::read(&bank).unwrap();
    let g = b.meta().model_geometry();
    for k in 0..b.entries().len() {
        let (w, bias) = b.model(k).unwrap();
        assert_eq!(
            b.packed(k).unwrap(),
            PackedModel::pack(g.cells_w(), g.cells_h(), 10, &w, bias).unwrap()
        );
    }
    let gm = ModelFile::read(&generic).unwrap();
    assert_eq!(b.fallback().unwrap(), (gm.weights.clone(), gm.bias));
    let block = (b.weights_per_model() * 4).div_ceil(64) * 64;

    let bytes = std::fs::read(&bank).unwrap();
    let check = |name: &str, c: &[u8], needle: &str| {
        let p = d.join(name);
        std::fs::write(&p, c).unwrap();
        let o = placectl(&["bank", "verify", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name} verified");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{name}: expected {needle:?} in {e}");
    };
    // A truncated copy (half the file, and one byte short).
    check("half.bank", &bytes[..bytes.len() / 2], "truncated");
    check("short.bank", &bytes[..bytes.len() - 1], "truncated");
    // A flipped byte in the weights of the third place model (block 0 is the fallback).
    let at = bytes.len() - (b.entries().len() - 3) * block - block + 100;
    let mut flipped = bytes.clone();
    flipped[at] ^= 0x10;
    check("flipped.bank", &flipped, "weight block 3 checksum mismatch");
    // A wrong version: the never-shipped v1 layout, v2 (no training errors), v3 (no false
    // positives at the end of mining), and a future one.
    let future = placed_model_bank::bank::VERSION + 1;
    for v in [1u32, 2, 3, future] {
        let mut c = bytes.clone();
        c[8..12].copy_from_slice(&v.to_le_bytes());
        check(
            &format!("v{v}.bank"),
            &c,
            &format!("unsupported bank format version {v}"),
        );
    }
    std::fs::remove_dir_all(&d).unwrap();
}
