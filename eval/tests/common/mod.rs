//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// `<shared>/<what>` (see `placed_testkit::shared`): `None`, reported as a skip, if it is not
/// there outside CI; under CI a missing folder fails the test.
pub fn shared_dir(what: &str) -> Option<PathBuf> {
    placed_testkit::shared(what)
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
