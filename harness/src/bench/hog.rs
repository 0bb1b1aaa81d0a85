//! The OpenCV HOG people detector as a peer: a Python script timed on the same frames.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::process::Command;

/// Whether to time the OpenCV HOG peer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HogMode {
    /// Time it when OpenCV 4 is importable, pip-installing it if missing; skip it otherwise.
    #[default]
    Auto,
    /// Do not time it.
    Skip,
    /// Time it, or fail.
    Require,
}

impl std::str::FromStr for HogMode {
    type Err = anyhow::Error;
    fn from_str(m: &str) -> Result<HogMode> {
        match m {
            "auto" => Ok(HogMode::Auto),
            "skip" => Ok(HogMode::Skip),
            "require" => Ok(HogMode::Require),
            m => anyhow::bail!("--hog must be auto, skip or require, not {m:?}"),
        }
    }
}

/// What happened to the HOG peer, for the user.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HogNotice {
    /// OpenCV 4 is not importable: installing `opencv-python-headless<5` with pip.
    Installing,
    /// It could not be installed: the peer is skipped.
    Skipped,
}

fn python_has_cv2() -> bool {
    Command::new("python3")
        .args([
            "-c",
            "import cv2; assert cv2.__version__.split('.')[0] == '4'",
        ])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Whether the peer runs, installing OpenCV if `mode` allows.
pub(crate) fn ensure_hog(mode: HogMode, notice: &mut dyn FnMut(HogNotice)) -> Result<bool> {
    if mode == HogMode::Skip {
        return Ok(false);
    }
    if python_has_cv2() {
        return Ok(true);
    }
    notice(HogNotice::Installing);
    let ok = Command::new("python3")
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--root-user-action=ignore",
            "opencv-python-headless>=4,<5",
        ])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok && python_has_cv2() {
        return Ok(true);
    }
    anyhow::ensure!(
        mode != HogMode::Require,
        "the OpenCV HOG peer is required but opencv-python-headless 4.x could not be installed"
    );
    notice(HogNotice::Skipped);
    Ok(false)
}

/// Times the peer on `paths` (`repeats` runs each, one thread): (ms, boxes) per image.
pub(crate) fn run_hog(
    paths: &[PathBuf],
    upscale: f64,
    repeats: usize,
) -> Result<Vec<(f64, usize)>> {
    let script = std::env::temp_dir().join(format!("placed-hog-peer-{}.py", std::process::id()));
    std::fs::write(&script, include_str!("../../assets/hog_peer.py"))?;
    let mut cmd = Command::new("python3");
    cmd.arg(&script)
        .arg(upscale.to_string())
        .arg(repeats.to_string())
        .args(paths)
        .env("OMP_NUM_THREADS", "1");
    let out = cmd.output().context("running the HOG peer")?;
    let _ = std::fs::remove_file(&script);
    anyhow::ensure!(
        out.status.success(),
        "HOG peer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).context("HOG peer output")?;
    let frames = v["frames"]
        .as_array()
        .context("HOG peer output has no frames")?;
    Ok(frames
        .iter()
        .map(|f| {
            (
                f["ms"].as_f64().unwrap_or(f64::NAN),
                f["boxes"].as_array().map_or(0, |b| b.len()),
            )
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_skip_runs_nothing() {
        assert_eq!("auto".parse::<HogMode>().unwrap(), HogMode::Auto);
        assert_eq!("require".parse::<HogMode>().unwrap(), HogMode::Require);
        let e = "maybe".parse::<HogMode>().unwrap_err().to_string();
        assert_eq!(e, "--hog must be auto, skip or require, not \"maybe\"");
        let mut notices = Vec::new();
        assert!(!ensure_hog(HogMode::Skip, &mut |n| notices.push(n)).unwrap());
        assert!(notices.is_empty());
    }
}
