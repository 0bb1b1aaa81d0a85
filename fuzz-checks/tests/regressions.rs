//! Replays the checked-in fuzz inputs through the fuzz targets' own checks: every file of
//! `fuzz/regressions/TARGET/` (minimised crashes and a minimised corpus of interesting inputs)
//! and of `fuzz/seeds/TARGET/` (plus, for `config`, the example config the fuzzer starts
//! from). Each test names every input that failed and why, and fails if a target's
//! regression directory holds no input.

use placed_fuzz_checks::Check;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// The files directly in `dir`, sorted by name (replay order is fixed: the frame and
/// localisation checks share one engine); none when `dir` does not exist.
fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .map(|e| e.expect("reading a corpus directory").path())
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

fn check_of(target: &str) -> Check {
    placed_fuzz_checks::TARGETS
        .iter()
        .find(|(name, _)| *name == target)
        .unwrap_or_else(|| panic!("no check named {target}"))
        .1
}

/// Runs `check` on each of `inputs`; returns how many ran, panicking with the list of inputs
/// whose check panicked and each one's panic message.
fn replay(target: &str, check: Check, inputs: &[PathBuf]) -> usize {
    let mut failed = Vec::new();
    for p in inputs {
        let data = std::fs::read(p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()));
        if let Err(e) = catch_unwind(AssertUnwindSafe(|| check(&data))) {
            let why = e
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| e.downcast_ref::<&str>().copied())
                .unwrap_or("(non-text panic)");
            failed.push(format!("{}: {why}", p.display()));
        }
    }
    assert!(
        failed.is_empty(),
        "{target}: {} of {} inputs failed:\n{}",
        failed.len(),
        inputs.len(),
        failed.join("\n")
    );
    inputs.len()
}

/// Replays `fuzz/regressions/TARGET/`, `fuzz/seeds/TARGET/` and `extra`; asserts the
/// regression directory held at least one input.
fn replay_target(target: &str, extra: &[PathBuf]) {
    let regressions = files(&fuzz_dir().join("regressions").join(target));
    let mut rest = files(&fuzz_dir().join("seeds").join(target));
    rest.extend_from_slice(extra);
    let check = check_of(target);
    let n = replay(target, check, &regressions);
    assert!(
        n > 0,
        "fuzz/regressions/{target}/ holds no input: it should hold at least the minimised corpus"
    );
    let m = replay(target, check, &rest);
    eprintln!("{target}: replayed {n} regression inputs and {m} seeds");
}

#[test]
fn bank_regressions() {
    replay_target("bank", &[]);
}

#[test]
fn frame_regressions() {
    replay_target("frame", &[]);
}

#[test]
fn localisation_regressions() {
    replay_target("localisation", &[]);
}

#[test]
fn config_regressions() {
    // `.ci/fuzz` starts the config target from the example deployment config.
    let example = fuzz_dir().join("../deploy/placed.toml");
    assert!(example.is_file(), "{} is missing", example.display());
    replay_target("config", &[example]);
}

#[test]
fn csv_regressions() {
    replay_target("csv", &[]);
}

#[test]
fn route_regressions() {
    replay_target("route", &[]);
}

#[test]
fn image_regressions() {
    replay_target("image", &[]);
}

/// Every target has a seed or regression directory under its name, and every such directory
/// names a target: a misspelt directory would otherwise be silently never replayed.
#[test]
fn every_corpus_directory_names_a_target() {
    let names: Vec<&str> = placed_fuzz_checks::TARGETS.iter().map(|t| t.0).collect();
    for kind in ["regressions", "seeds"] {
        let dir = fuzz_dir().join(kind);
        for e in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let p = e.expect("reading a corpus directory").path();
            if p.is_dir() {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
                assert!(
                    names.contains(&name),
                    "{} is not a fuzz target's directory (targets: {names:?})",
                    p.display()
                );
            }
        }
    }
}

/// The replay does not swallow a failure: a check that panics on an input fails the replay,
/// and the failure names the input and the panic's message.
#[test]
fn a_failing_input_fails_the_replay_and_is_named() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (ok, bad) = (dir.path().join("empty"), dir.path().join("crash-1"));
    std::fs::write(&ok, b"").expect("writing");
    std::fs::write(&bad, b"x").expect("writing");
    let check: Check = |d| assert!(d.is_empty(), "input not empty");
    assert_eq!(replay("t", check, std::slice::from_ref(&ok)), 1);
    let e = catch_unwind(|| replay("t", check, &[ok.clone(), bad.clone()]))
        .expect_err("a failing input must fail the replay");
    let msg = e.downcast_ref::<String>().expect("a formatted message");
    assert!(msg.contains("1 of 2 inputs failed"), "{msg}");
    assert!(
        msg.contains(&format!("{}: input not empty", bad.display())),
        "{msg}"
    );
    assert!(!msg.contains(&format!("{}:", ok.display())), "{msg}");
}
