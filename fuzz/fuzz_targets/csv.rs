//! Detection and ground-truth CSVs, then the evaluator: see [`placed_fuzz_checks::csv`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/csv/` and `fuzz/seeds/csv/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::csv(data));
