//! Heap allocations per frame in the daemon's hot path after warm-up: receive, event handling,
//! model lookup (hits and misses: LRU smaller than the route), scoring, NMS, writing the result
//! into shared memory, publishing, stats, prefetching. Counted by a global allocator, only
//! while the daemon's `poll_once` runs on this thread.
//!
//! Our code allocates nothing. iceoryx2 0.10 itself allocates one small reference-counted
//! state per loaned sample (`ChunkMutSharedState::new`, an `Rc`/`Arc` of 48 bytes, freed when
//! the sample is sent; eclipse-iceoryx/iceoryx2#101): so the test requires exactly one
//! allocation request per published sample, of that size, and nothing else — and, with the
//! `placed` binary's allocator (`placed_daemon::pool::PoolAlloc`) in between, that none of them
//! reaches the system allocator: each is served by the block the previous sample freed.
//! Receiving allocates nothing.

mod common;
use common::*;
use placed_client::{Localisation, monotonic_ns};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts requests made to the pool (what the program asks for).
struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);
/// Counts requests that reach the system allocator (the pool's misses and large blocks).
struct System2;
static SYSTEM: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to `System`, counting.
unsafe impl GlobalAlloc for System2 {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ON.with(|c| c.get()) {
            SYSTEM.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded as given.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded as given.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ON.with(|c| c.get()) {
            SYSTEM.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded as given.
        unsafe { System.realloc(p, l, n) }
    }
}

static POOL: placed_daemon::pool::PoolAlloc<System2> =
    placed_daemon::pool::PoolAlloc::new(&System2);
/// Allocations of another size than iceoryx2's per-loan state.
static OTHER: AtomicU64 = AtomicU64::new(0);
const LOAN_STATE_BYTES: usize = 48;
thread_local! {
    static ON: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the pool, counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ON.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            if l.size() != LOAN_STATE_BYTES {
                OTHER.fetch_add(1, Ordering::Relaxed);
            }
        }
        // SAFETY: forwarded as given.
        unsafe { POOL.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded as given.
        unsafe { POOL.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ON.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            OTHER.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded as given.
        unsafe { POOL.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

const CONFIG: &str = "[models]\nlru_models = 4\nprefetch_ahead = 2\n[stats]\ninterval_ms = 1\n";

/// With a linear bank, then with a boosted one (place models with more trees than the
/// fallback: swaps re-resolve each level's tables into buffers warm-up sized for the largest
/// model). One test, one after the other: the counts are process-wide.
#[test]
fn the_hot_path_never_reaches_the_system_allocator_after_warm_up() {
    hot_path_allocations(rig("alloc", CONFIG));
    hot_path_allocations(rig_of(make_boosted_bank, "allocb", CONFIG, |_| {}));
}

fn hot_path_allocations(mut rig: Rig) {
    let frames: Vec<Vec<u8>> = (0..4).map(|s| noise_frame(s + 20)).collect();
    let mut seq = 0u64;
    let mut run = |rig: &mut Rig, n: usize, count: bool| -> (u64, u64, u64, u64) {
        let before = (
            ALLOCS.load(Ordering::Relaxed),
            OTHER.load(Ordering::Relaxed),
            SYSTEM.load(Ordering::Relaxed),
        );
        let stats_before = rig.daemon.stats_published();
        for i in 0..n {
            // Jump around the route so the LRU (4 slots, 12 places) misses as well as hits.
            let k = (((i / 3) * 5) % PLACES as usize) as u32;
            rig.loc
                .send(&Localisation::at_frame(map_frame(k), seq, monotonic_ns()))
                .unwrap();
            rig.send_frame(seq, &frames[i % 4]);
            seq += 1;
            let mut got = false;
            for _ in 0..1000 {
                ON.with(|c| c.set(count));
                rig.daemon.poll_once().unwrap();
                ON.with(|c| c.set(false));
                if rig.dets.try_receive().unwrap().is_some() {
                    got = true;
                    break;
                }
            }
            assert!(got, "no result for frame {seq}");
        }
        (
            ALLOCS.load(Ordering::Relaxed) - before.0,
            OTHER.load(Ordering::Relaxed) - before.1,
            rig.daemon.stats_published() - stats_before,
            SYSTEM.load(Ordering::Relaxed) - before.2,
        )
    };
    run(&mut rig, 24, false);
    let c0 = *rig.daemon.engine().counters();
    let (n, other, stats, system) = run(&mut rig, 48, true);
    let c1 = *rig.daemon.engine().counters();
    assert!(
        c1.model_misses > c0.model_misses,
        "the test must exercise misses: {c1:?}"
    );
    assert!(c1.model_hits > c0.model_hits, "and hits: {c1:?}");
    assert_eq!(c1.frames_out - c0.frames_out, 48);
    assert!(stats > 0, "the test must exercise stats publishing");
    assert_eq!(
        other, 0,
        "{other} allocations besides iceoryx2's per-loan state"
    );
    assert_eq!(
        n,
        48 + stats,
        "one per published sample (48 results + {stats} stats), no more"
    );
    assert_eq!(
        system, 0,
        "{system} requests reached the system allocator after warm-up"
    );
}
