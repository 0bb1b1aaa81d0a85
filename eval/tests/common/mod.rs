//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The project's `shared/` folder: `$PLACED_SHARED`, else `<crate>/../../shared`. `None` (with a
/// message on stderr) if it is not there, so that tests needing it can skip.
pub fn shared_dir(what: &str) -> Option<PathBuf> {
    let dir = match std::env::var_os("PLACED_SHARED") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"),
    };
    let p = dir.join(what);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "SKIP: {} not found (set PLACED_SHARED to the shared/ folder)",
            p.display()
        );
        None
    }
}

/// Rows of a simple CSV file (header skipped), fields trimmed.
pub fn csv_rows(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect()
}
