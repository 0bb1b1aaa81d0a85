//! A route directory's `route.csv` and `gt.csv` and a lap spec: see
//! [`placed_fuzz_checks::route`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/route/` and `fuzz/seeds/route/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::route(data));
