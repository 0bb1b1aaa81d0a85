//! A model bank's bytes, raw or a valid bank XOR-mutated and truncated: see
//! [`placed_fuzz_checks::bank`].
//!
//! The check is a library function so that `cargo test -p placed-fuzz-checks` replays
//! `fuzz/regressions/bank/` and `fuzz/seeds/bank/` through the same code.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| placed_fuzz_checks::bank(data));
