//! What the workspace's tests need from outside the repository, and what happens when it is
//! not there.
//!
//! Owns: finding the shared folder (golden outputs and real data, `../shared` beside the
//! workspace, or `$PLACED_SHARED`), probing for external tools (a Python package, a compiler),
//! and reporting a missing prerequisite. It does not own reading or interpreting the data, nor
//! any test's assertions.
//!
//! A missing prerequisite is decided in one place, [`require`]:
//!
//! - under CI (`CI` set to anything but empty, `0` or `false`; CI services set `CI=true`) it
//!   fails the test with a message naming what is missing and how to get it, so a CI run
//!   without the data cannot pass while testing nothing;
//! - otherwise the test skips what needs it, and says so where it is seen: one line written
//!   straight to the process's stderr (libtest captures only `print!`/`eprint!`, not writes to
//!   [`std::io::stderr`]) when the test skips, and a counted summary per missing prerequisite
//!   when the test binary exits.
//!
//! ```no_run
//! // In a test: `None` means the test skips (outside CI) — reported already.
//! let Some(dir) = placed_testkit::shared("golden/acf-toolbox") else { return };
//! # let _ = dir;
//! ```
#![warn(missing_docs)]

pub mod alloc;

use std::collections::{BTreeMap, BTreeSet};
use std::ffi::OsStr;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, Once};

/// The environment variable that points at the shared folder, overriding `../shared`.
pub const SHARED_ENV: &str = "PLACED_SHARED";

/// What installs the iceoryx2 Python package the Python client needs (the version `.ci/run`
/// installs).
pub const PIP_ICEORYX2: &str = "python3 -m pip install iceoryx2==0.10.0";

/// Whether the tests run under CI: `CI` is set to anything but empty, `0` or `false`.
pub fn in_ci() -> bool {
    ci_value_means_ci(std::env::var_os("CI").as_deref())
}

fn ci_value_means_ci(v: Option<&OsStr>) -> bool {
    match v.and_then(OsStr::to_str) {
        None => v.is_some_and(|v| !v.is_empty()),
        Some(s) => {
            let s = s.trim();
            !(s.is_empty() || s == "0" || s.eq_ignore_ascii_case("false"))
        }
    }
}

/// The workspace's root: the parent of this crate's directory.
fn workspace_root() -> &'static Path {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here)
}

/// Where the shared folder is looked for: `$PLACED_SHARED` if set (and not empty), else
/// `shared` beside the workspace's root. The second value says whether it came from
/// `$PLACED_SHARED`.
pub fn shared_location() -> (PathBuf, bool) {
    match std::env::var_os(SHARED_ENV) {
        Some(p) if !p.is_empty() => (PathBuf::from(p), true),
        _ => {
            let root = workspace_root();
            let dir = match root.parent() {
                Some(parent) => parent.join("shared"),
                None => root.join("../shared"),
            };
            (dir, false)
        }
    }
}

/// The shared folder, if it is a directory where [`shared_location`] looks. Reports nothing:
/// tests use [`shared`] or [`shared_with`].
pub fn shared_dir() -> Option<PathBuf> {
    let (dir, _) = shared_location();
    dir.is_dir().then_some(dir)
}

/// `<shared>/<part>`, if the shared folder and `part` in it exist; otherwise [`require`]
/// decides (a failure under CI, a reported skip elsewhere) and this returns `None`.
#[track_caller]
pub fn shared(part: &str) -> Option<PathBuf> {
    shared_with(part, &[])
}

/// Like [`shared`], and every entry of `needs` (paths relative to `<shared>/<part>`) must exist
/// too. The message names the first thing missing.
#[track_caller]
pub fn shared_with(part: &str, needs: &[&str]) -> Option<PathBuf> {
    match find_shared(part, needs) {
        Ok(p) => Some(p),
        Err((what, how)) => {
            require(false, &what, &how);
            None
        }
    }
}

/// The lookup behind [`shared_with`]: the path, or what is missing and how to get it.
fn find_shared(part: &str, needs: &[&str]) -> Result<PathBuf, (String, String)> {
    let (dir, from_env) = shared_location();
    if !dir.is_dir() {
        let what = if from_env {
            format!(
                "../shared not found: {SHARED_ENV}={} is not a directory",
                dir.display()
            )
        } else {
            format!("../shared not found at {}", dir.display())
        };
        let how = if from_env {
            format!("set {SHARED_ENV} to the shared folder")
        } else {
            format!(
                "put the shared folder beside the workspace, or set {SHARED_ENV} to the shared folder"
            )
        };
        return Err((what, how));
    }
    let base = dir.join(part);
    let missing = std::iter::once(base.clone())
        .chain(needs.iter().map(|n| base.join(n)))
        .find(|p| !p.exists());
    match missing {
        None => Ok(base),
        Some(p) => {
            let rel = p.strip_prefix(&dir).unwrap_or(&p);
            Err((
                format!(
                    "../shared/{} not found in the shared folder {}",
                    rel.display(),
                    dir.display()
                ),
                format!(
                    "the shared folder is incomplete: set {SHARED_ENV} to a complete copy of it"
                ),
            ))
        }
    }
}

/// Whether `python3` can import `module`.
pub fn python_module(module: &str) -> bool {
    command_succeeds("python3", &["-c", &format!("import {module}")])
}

/// Whether `program` can be run with `args` and exits with success (its output discarded).
/// `false` also when it cannot be started at all (not installed).
pub fn command_succeeds(program: &str, args: &[&str]) -> bool {
    Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The decision on one prerequisite: `true` if `found`. If not, under CI ([`in_ci`]) this
/// fails the test (panics) with `what` and `how_to_get`; elsewhere it reports the calling test
/// as skipped for that reason (see the crate's documentation) and returns `false`, and the
/// caller skips what needs it.
///
/// `what` names what is missing ("../shared not found at /x"), `how_to_get` what provides it
/// ("set PLACED_SHARED to the shared folder", "apt-get install g++").
#[track_caller]
pub fn require(found: bool, what: &str, how_to_get: &str) -> bool {
    if found {
        return true;
    }
    if in_ci() {
        panic!(
            "placed-testkit: {what} ({how_to_get}); under CI a missing test prerequisite fails \
             the test instead of skipping it"
        );
    }
    record_skip(&current_test(), &format!("{what} ({how_to_get})"));
    false
}

/// The running test's name: libtest runs each test on a thread named after it.
fn current_test() -> String {
    match std::thread::current().name() {
        Some(n) if n != "main" => n.to_string(),
        _ => "(unnamed test)".to_string(),
    }
}

/// Skipped tests by reason.
static SKIPS: Mutex<BTreeMap<String, BTreeSet<String>>> = Mutex::new(BTreeMap::new());
static AT_EXIT: Once = Once::new();

fn record_skip(test: &str, reason: &str) {
    let new = {
        let mut skips = SKIPS.lock().unwrap_or_else(|e| e.into_inner());
        skips
            .entry(reason.to_string())
            .or_default()
            .insert(test.to_string())
    };
    if new {
        to_stderr(&format!("placed-testkit: SKIP {test}: {reason}\n"));
    }
    AT_EXIT.call_once(|| {
        // SAFETY: `atexit` is the C library's; `summary_at_exit` is a valid `extern "C" fn()`
        // for the whole life of the process and does not unwind (see there). If registering
        // fails, only the summary is lost: each skip was written when it happened.
        unsafe {
            atexit(summary_at_exit);
        }
    });
}

unsafe extern "C" {
    fn atexit(callback: extern "C" fn()) -> std::os::raw::c_int;
}

/// Runs when the test binary exits: one line per missing prerequisite, with the number and
/// names of the tests it skipped. It must not unwind into C: it takes the lock without waiting
/// (a test still running on another thread when the process exits could hold it) and ignores
/// write errors.
extern "C" fn summary_at_exit() {
    let Ok(skips) = SKIPS.try_lock() else {
        return;
    };
    to_stderr(&summary(&binary_name(), &skips));
}

/// The summary printed at exit for `skips` (reason → tests) in test binary `binary`.
fn summary(binary: &str, skips: &BTreeMap<String, BTreeSet<String>>) -> String {
    let mut out = String::new();
    for (reason, tests) in skips {
        let n = tests.len();
        let names: Vec<&str> = tests.iter().map(String::as_str).collect();
        out.push_str(&format!(
            "placed-testkit: {n} test{} skipped in {binary}: {reason}: {}\n",
            if n == 1 { "" } else { "s" },
            names.join(", ")
        ));
    }
    out
}

/// The test binary's name without cargo's hash suffix (`golden-0123456789abcdef` → `golden`).
fn binary_name() -> String {
    let exe = std::env::args_os().next().map(PathBuf::from);
    let stem = exe
        .as_deref()
        .and_then(Path::file_stem)
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "the test binary".to_string());
    strip_hash(&stem).to_string()
}

fn strip_hash(stem: &str) -> &str {
    match stem.rsplit_once('-') {
        Some((name, hash))
            if !name.is_empty()
                && hash.len() == 16
                && hash.bytes().all(|b| b.is_ascii_hexdigit()) =>
        {
            name
        }
        _ => stem,
    }
}

/// One write of `s` to the process's stderr, bypassing libtest's output capture.
fn to_stderr(s: &str) {
    let _ = io::stderr().lock().write_all(s.as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ci_values() {
        for (v, ci) in [
            (None, false),
            (Some(""), false),
            (Some("0"), false),
            (Some("false"), false),
            (Some("FALSE"), false),
            (Some("true"), true),
            (Some("1"), true),
            (Some("yes"), true),
        ] {
            assert_eq!(ci_value_means_ci(v.map(OsStr::new)), ci, "CI={v:?}");
        }
    }

    #[test]
    fn cargo_hash_is_stripped_from_binary_names() {
        assert_eq!(strip_hash("golden-0123456789abcdef"), "golden");
        assert_eq!(strip_hash("bank_pets-fedcba9876543210"), "bank_pets");
        assert_eq!(strip_hash("golden"), "golden");
        assert_eq!(strip_hash("golden-liblinear"), "golden-liblinear");
        assert_eq!(strip_hash("-0123456789abcdef"), "-0123456789abcdef");
    }

    #[test]
    fn summary_counts_tests_per_reason() {
        let mut skips = BTreeMap::new();
        skips.insert(
            "../shared not found at /x (set PLACED_SHARED to the shared folder)".to_string(),
            ["b", "a", "c"].map(String::from).into_iter().collect(),
        );
        skips.insert(
            "a C++ compiler not found (apt-get install g++)".to_string(),
            ["layout"].map(String::from).into_iter().collect(),
        );
        assert_eq!(
            summary("golden", &skips),
            "placed-testkit: 3 tests skipped in golden: ../shared not found at /x (set \
             PLACED_SHARED to the shared folder): a, b, c\n\
             placed-testkit: 1 test skipped in golden: a C++ compiler not found (apt-get install \
             g++): layout\n"
        );
    }

    #[test]
    fn shared_is_found_beside_the_workspace_by_default() {
        let root = workspace_root();
        assert!(root.join("Cargo.toml").is_file(), "{}", root.display());
        assert!(root.join("testkit").is_dir(), "{}", root.display());
    }

    #[test]
    fn missing_parts_are_named() {
        // Whatever the shared folder's state, a part that cannot exist is named in the
        // message (and nothing is reported: this calls the lookup, not `require`).
        let (what, how) = find_shared("no-such-part/really", &[]).unwrap_err();
        assert!(what.starts_with("../shared"), "{what}");
        assert!(how.contains(SHARED_ENV), "{how}");
    }
}
