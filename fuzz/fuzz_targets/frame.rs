//! A frame header and payload from shared memory, through the daemon's engine: see
//! [`placed_fuzz_checks::frame`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/frame/` and `fuzz/seeds/frame/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::frame(data));
