//! Loading a model from a bank into an existing `PackedModel` of the right shape allocates
//! nothing (what the daemon's LRU of models does on every swap): a counting global allocator
//! watches `Bank::packed_into` and `Bank::fallback_packed_into`.

use placed_detector::params::ModelGeometry;
use placed_model_bank::bank::{BankMeta, PlaceEntry, TrainingSummary, write_bank_bytes};
use placed_model_bank::{Bank, BankError};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts calls made on this thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn allocations() -> u64 {
    COUNT.with(|c| c.get())
}

fn bank_bytes(g: &ModelGeometry, n: usize) -> Vec<u8> {
    let d = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(g, 10, [0.0, 0.11, 0.11], "time-n10", -0.5);
    let places: Vec<(PlaceEntry, Vec<f32>)> = (0..n)
        .map(|k| {
            let e = PlaceEntry {
                frame: k as u32,
                lap: 1,
                t: k as f64,
                pose: None,
                appearance: vec![],
                bias: k as f32 * 0.1,
                summary: TrainingSummary::default(),
                crc: 0,
            };
            let w = (0..d)
                .map(|i| ((i * 31 + k * 7) % 97) as f32 * 1e-3)
                .collect();
            (e, w)
        })
        .collect();
    let fallback: Vec<f32> = (0..d).map(|i| (i % 13) as f32 * -1e-3).collect();
    write_bank_bytes(meta, &fallback, &places).unwrap()
}

#[test]
fn packed_into_allocates_nothing_when_the_shape_matches() {
    for g in [ModelGeometry::inria(), ModelGeometry::caltech()] {
        let bytes = bank_bytes(&g, 5);
        let bank = Bank::new(bytes.as_slice()).unwrap();
        let mut slot = bank.packed(0).unwrap();
        let before = allocations();
        for round in 0..3 {
            for k in 0..5 {
                bank.packed_into((k + round) % 5, &mut slot).unwrap();
            }
            bank.fallback_packed_into(&mut slot).unwrap();
        }
        bank.packed_into(3, &mut slot).unwrap();
        let after = allocations();
        assert_eq!(after - before, 0, "packed_into allocated");
        // And the copy is the model.
        assert_eq!(slot, bank.packed(3).unwrap());
        assert_eq!(slot.bias(), 0.3f32);
        let (w, b) = bank.model(3).unwrap();
        assert_eq!(slot.weights(), w);
        assert_eq!(slot.bias(), b);
    }
}

#[test]
fn packed_into_a_model_of_another_shape_reshapes_it() {
    let small = bank_bytes(&ModelGeometry::caltech(), 2);
    let large = bank_bytes(&ModelGeometry::inria(), 2);
    let small = Bank::new(small.as_slice()).unwrap();
    let large = Bank::new(large.as_slice()).unwrap();
    let mut slot = small.packed(1).unwrap();
    large.packed_into(1, &mut slot).unwrap();
    assert_eq!(slot, large.packed(1).unwrap());
    small.fallback_packed_into(&mut slot).unwrap();
    assert_eq!(slot, small.fallback_packed().unwrap());
    assert!(matches!(
        small.packed_into(9, &mut slot),
        Err(BankError::NoSuchModel { index: 9, n: 2 })
    ));
}
