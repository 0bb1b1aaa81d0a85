//! Image files (JPEG, PNG) through the engine's decoder: see [`placed_fuzz_checks::image`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/image/` and `fuzz/seeds/image/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::image(data));
