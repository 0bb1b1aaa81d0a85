//! What the `placectl` integration tests share: running this build's binary, scratch
//! directories, and a generic model that needs no training.
//!
//! Each test binary uses part of it, so unused items are allowed here.
#![allow(dead_code)]

use placed_detector::params::ModelGeometry;
use placed_model_bank::ModelFile;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs this build's `placectl` with `args` and returns what it did.
pub fn placectl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args(args)
        .output()
        .expect("run placectl")
}

/// Runs `placectl` with `args`, fails the test (with its stderr) unless it succeeds, and returns
/// its stdout.
pub fn placectl_ok(args: &[&str]) -> String {
    let o = placectl(args);
    assert!(
        o.status.success(),
        "placectl {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// Fails the test unless `o` succeeded, showing both its outputs.
pub fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({:?}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// An empty scratch directory `placectl-<name>-<pid>` under the system's temporary directory
/// (emptied first if a previous run left it).
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("placectl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A generic 32x64 model to warm-start from and keep as the fallback: responds to upright
/// bright-over-dark structure in the magnitude channel (no training needed).
pub fn generic_model(path: &Path) {
    let g = ModelGeometry::caltech();
    let (cw, ch) = (g.cells_w(), g.cells_h());
    let mut w = vec![0f32; cw * ch * 10];
    for dy in 2..ch - 2 {
        for dx in 0..cw {
            w[(3 * ch + dy) * cw + dx] = if (2..6).contains(&dx) { 0.05 } else { -0.02 };
        }
    }
    write_model(path, g, w);
}

/// Writes a 10-channel model of geometry `g` with weights `w` (canonical order), bias -1 and the
/// usual power-law lambdas.
pub fn write_model(path: &Path, g: ModelGeometry, w: Vec<f32>) {
    ModelFile {
        geometry: g,
        channels: 10,
        lambdas: [0.0, 0.11, 0.11],
        weights: w,
        bias: -1.0,
        cascade: Vec::new(),
        meta: Default::default(),
    }
    .write(path)
    .unwrap();
}
