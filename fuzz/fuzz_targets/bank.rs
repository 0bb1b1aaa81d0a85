//! A model bank's bytes (a file anyone may have truncated, flipped or replaced): opening it
//! either fails with an error or yields models that passed their checks. Starts from mutations
//! of a real bank as well as from the fuzzer's own bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use placed_model_bank::Bank;

fuzz_target!(|data: &[u8]| {
    // The first byte picks: raw bytes, or the valid bank with the rest XORed over it.
    let bytes = match data.split_first() {
        Some((&k, rest)) if k & 1 == 1 => {
            let mut b = placed_fuzz::bank_bytes().to_vec();
            for (i, &x) in rest.iter().enumerate() {
                let j = (i * 131 + x as usize) % b.len();
                b[j] ^= x;
            }
            if k & 2 == 2 {
                b.truncate((k as usize * 97) % b.len());
            }
            b
        }
        _ => data.to_vec(),
    };
    if let Ok(bank) = Bank::new(bytes) {
        let _ = bank.verify();
        for i in 0..bank.entries().len() {
            if let Ok(p) = bank.packed(i) {
                assert!(p.weights().iter().all(|w| w.is_finite()));
            }
        }
    }
});
