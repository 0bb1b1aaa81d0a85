//! Localisation events from shared memory, then a frame, through the daemon's engine: see
//! [`placed_fuzz_checks::localisation`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/localisation/` and `fuzz/seeds/localisation/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::localisation(data));
