//! Property-based fuzzing on stable Rust (cargo-fuzz needs a nightly toolchain, which this
//! project's machines do not have): arbitrary bytes and structures into every parser and
//! validator the daemon exposes to other processes or files. None may panic; each either
//! accepts or returns an error.
//!
//! Longer runs: `PROPTEST_CASES=100000 cargo test --release -p placed-daemon --test fuzz`.

use placed_client::{FrameHeader, Localisation};
use placed_model_bank::Bank;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn frame_headers_never_panic(
        version in any::<u32>(), fmt in any::<u32>(), w in any::<u32>(), h in any::<u32>(),
        stride in any::<u32>(), len in 0usize..(1 << 24), mw in any::<u32>(), mh in any::<u32>(),
    ) {
        let hd = FrameHeader { version, pixel_format: fmt, width: w, height: h, stride, ..FrameHeader::default() };
        if let Ok(f) = hd.validate(len, mw, mh) {
            // Accepted: the payload really holds every row the header describes.
            let row = w as u64 * f.bytes_per_pixel() as u64;
            prop_assert!(stride as u64 >= row);
            prop_assert!(len as u64 >= stride as u64 * (h as u64 - 1) + row);
            prop_assert!(w <= mw && h <= mh && w > 0 && h > 0);
        }
    }

    #[test]
    fn config_text_never_panics(text in "\\PC{0,400}") {
        let _ = placed_daemon::Config::parse(&text, "fuzz");
    }

    #[test]
    fn config_values_never_panic(
        lru in any::<i64>(), pf in any::<i64>(), q in any::<i64>(), dist in any::<f64>(),
        thr in any::<f64>(), mh in any::<f64>(), prio in any::<i64>(), wait in "[a-z]{0,6}",
    ) {
        let t = format!("[bank]\npath = \"x\"\n[models]\nlru_models = {lru}\nprefetch_ahead = {pf}\n[localisation]\nqueue = {q}\nmax_pose_distance_m = {dist:?}\n[detector]\nthreshold = {thr:?}\nmin_height = {mh:?}\n[runtime]\nsched_fifo_priority = {prio}\nwait = \"{wait}\"\n");
        let _ = placed_daemon::Config::parse(&t, "fuzz");
    }

    #[test]
    fn bank_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        if let Ok(b) = Bank::new(bytes) {
            let _ = b.verify();
        }
    }

    #[test]
    fn localisation_events_never_panic(
        state in any::<u32>(), version in any::<u32>(), mf in any::<u64>(), x in any::<f64>(),
        y in any::<f64>(), has_pose in any::<u32>(), ts in any::<u64>(),
    ) {
        // Through the engine, on a real (tiny) bank.
        let engine = ENGINE.with(|e| e.clone());
        let mut e = engine.lock().unwrap();
        let ev = Localisation { version, state, sequence: 0, timestamp_ns: ts, map_frame: mf, x, y, yaw: 0.0, has_pose, confidence: 1.0 };
        e.on_localisation(&ev);
        let _ = e.prefetch_one();
    }
}

/// A mutated copy of a valid bank is rejected or yields only checked models.
#[test]
fn mutated_banks_never_panic_or_load_unchecked_models() {
    let dir = tempfile::tempdir().unwrap();
    let path = common::make_bank(dir.path());
    let good = std::fs::read(&path).unwrap();
    let mut r = common::Rng(5);
    for _ in 0..3000 {
        let mut b = good.clone();
        match r.next_u64() % 3 {
            0 => {
                let n = (r.next_u64() % 4) + 1;
                for _ in 0..n {
                    let i = (r.next_u64() as usize) % b.len();
                    b[i] ^= 1 << (r.next_u64() % 8);
                }
            }
            1 => b.truncate((r.next_u64() as usize) % b.len()),
            _ => {
                let i = (r.next_u64() as usize) % b.len();
                b.insert(i, r.next_u64() as u8);
            }
        }
        if let Ok(bank) = Bank::new(b) {
            for i in 0..bank.entries().len() {
                if let Ok(p) = bank.packed(i) {
                    assert!(p.weights().iter().all(|w| w.is_finite()));
                }
            }
        }
    }
}

mod common;

thread_local! {
    static ENGINE: std::sync::Arc<std::sync::Mutex<placed_daemon::Engine>> = {
        let dir = Box::leak(Box::new(tempfile::tempdir().unwrap()));
        let bank = common::make_bank(dir.path());
        let cfg = common::config(&bank, "fuzz", "");
        std::sync::Arc::new(std::sync::Mutex::new(placed_daemon::Engine::open(&cfg).unwrap()))
    };
}
