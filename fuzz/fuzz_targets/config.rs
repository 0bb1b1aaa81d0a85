//! The daemon's TOML config: see [`placed_fuzz_checks::config`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/config/` and `fuzz/seeds/config/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::config(data));
