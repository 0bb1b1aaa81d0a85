//! A small-block pool in front of a backing allocator, installed as the `placed` binary's global
//! allocator, so that the hot path never reaches `malloc` after warm-up.
//!
//! Our hot path allocates nothing; iceoryx2 0.10 allocates one small reference-counted state per
//! loaned sample and frees it when the sample is sent (eclipse-iceoryx/iceoryx2#101). Requests
//! of at most [`BLOCK`] bytes and alignment at most [`BLOCK_ALIGN`] are therefore served from a
//! per-thread free list: a free returns the block to the freeing thread's list and the next
//! allocation on that thread takes it back, in O(1) with no lock and no system call. Other
//! requests go straight to the backing allocator.
//!
//! Every pooled block is one allocation of the backing allocator with the layout
//! (`BLOCK`, `BLOCK_ALIGN`), whatever smaller size it was asked for; the pool owns no memory of
//! its own, and any block may be given back to the backing allocator, on any thread.
//!
//! The bound: at any time a thread's list holds at most [`CAP`] free blocks (256 x 64 bytes =
//! 16 KiB, plus the backing allocator's header per block), and an exited thread holds none, so
//! the free memory the pool keeps is at most `CAP` blocks per live thread; blocks in use are the
//! program's. A block freed onto a full list goes back to the backing allocator at once: a
//! thread that frees what others allocate (the consumer of a channel, a rayon worker) keeps
//! `CAP` blocks and returns the rest, for the backing allocator to hand out again, which costs
//! one backing allocation and one free per block beyond the `CAP` kept
//! (`daemon/tests/pool_rss.rs`: 10 M cross-thread pairs grow the resident set by about 0.1 MB).
//! When a thread exits, a thread-local destructor returns its list to the backing allocator;
//! blocks freed on that thread afterwards go straight to the backing allocator. A thread that
//! allocates and frees on itself (the daemon's service loop) is served from its own list and,
//! after warm-up, never reaches the backing allocator.
//!
//! A thread's list holds the blocks of one backing allocator (its type and instance): a pool over
//! another backing on the same thread bypasses a list that is not empty and not its own, so a
//! block is only ever handed out or released by the allocator it came from.

use std::alloc::{GlobalAlloc, Layout, System};
use std::any::TypeId;
use std::cell::Cell;
use std::ptr::null_mut;

/// Largest request served from the pool, in bytes: the size of every pooled block.
pub const BLOCK: usize = 64;
/// Largest alignment served from the pool: the alignment of every pooled block. That of
/// `malloc` on 64-bit targets, so that the system allocator serves a block as a plain
/// `malloc(BLOCK)`.
pub const BLOCK_ALIGN: usize = 16;
/// Most free blocks a thread's list keeps; a free beyond this goes to the backing allocator.
/// (8 under Miri, so that the tests that fill a list stay small there.)
pub const CAP: usize = if cfg!(miri) { 8 } else { 256 };

/// A free block's first word: the next free block.
struct Node {
    next: *mut Node,
}

/// The backing allocator whose blocks a list holds.
#[derive(Clone, Copy)]
struct Owner {
    ty: TypeId,
    at: *const (),
    /// Gives one block back to the allocator at `at`.
    release: unsafe fn(*const (), *mut u8),
}

impl Owner {
    fn is(&self, other: &Owner) -> bool {
        self.ty == other.ty && self.at == other.at
    }
}

/// A thread's free list.
struct List {
    head: Cell<*mut Node>,
    len: Cell<usize>,
    owner: Cell<Option<Owner>>,
}

impl List {
    /// Takes a block of `me`'s, if the list has one.
    fn pop(&self, me: &Owner) -> *mut u8 {
        let head = self.head.get();
        if head.is_null() || !self.owner.get().is_some_and(|o| o.is(me)) {
            return null_mut();
        }
        // SAFETY: `head` is a free block on this list, which owns it; its first word is the link.
        self.head.set(unsafe { (*head).next });
        self.len.set(self.len.get() - 1);
        head.cast()
    }

    /// Keeps block `p` of `me`'s if the list is `me`'s (or empty) and not full.
    ///
    /// # Safety
    /// `p` is a block of `me`'s backing allocator, of layout [`block_layout`], that nothing else
    /// uses any more.
    unsafe fn push(&self, me: Owner, p: *mut u8) -> bool {
        let len = self.len.get();
        if len >= CAP {
            return false;
        }
        match self.owner.get() {
            Some(o) if o.is(&me) => {}
            _ if len == 0 => self.owner.set(Some(me)),
            _ => return false,
        }
        let n = p.cast::<Node>();
        // SAFETY: `p` is BLOCK bytes, BLOCK_ALIGN-aligned and ours now (the caller's contract).
        unsafe {
            n.write(Node {
                next: self.head.get(),
            })
        };
        self.head.set(n);
        self.len.set(len + 1);
        true
    }
}

impl Drop for List {
    /// The thread is exiting: every block goes back to its backing allocator.
    fn drop(&mut self) {
        let Some(owner) = self.owner.get() else {
            return;
        };
        let mut n = self.head.replace(null_mut());
        self.len.set(0);
        while !n.is_null() {
            // SAFETY: `n` is a free block of `owner`'s on this list; it is read, then released
            // once.
            unsafe {
                let next = (*n).next;
                (owner.release)(owner.at, n.cast());
                n = next;
            }
        }
    }
}

thread_local! {
    static FREE: List = const {
        List { head: Cell::new(null_mut()), len: Cell::new(0), owner: Cell::new(None) }
    };
}

/// The pool over a backing allocator (`System` in the daemon; a counting one in tests).
#[derive(Debug, Clone, Copy)]
pub struct PoolAlloc<A: GlobalAlloc + 'static = System> {
    backing: &'static A,
}

impl<A: GlobalAlloc + 'static> PoolAlloc<A> {
    /// The pool in front of `backing`.
    pub const fn new(backing: &'static A) -> Self {
        Self { backing }
    }

    fn owner(&self) -> Owner {
        Owner {
            ty: TypeId::of::<A>(),
            at: std::ptr::from_ref(self.backing).cast(),
            release: release::<A>,
        }
    }
}

impl Default for PoolAlloc<System> {
    fn default() -> Self {
        Self::new(&System)
    }
}

/// # Safety
/// `at` is a live `A` and `p` a block it allocated with [`block_layout`].
unsafe fn release<A: GlobalAlloc>(at: *const (), p: *mut u8) {
    // SAFETY: the caller's contract.
    unsafe { (*at.cast::<A>()).dealloc(p, block_layout()) }
}

fn pooled(l: &Layout) -> bool {
    l.size() <= BLOCK && l.align() <= BLOCK_ALIGN
}

const fn block_layout() -> Layout {
    match Layout::from_size_align(BLOCK, BLOCK_ALIGN) {
        Ok(l) => l,
        Err(_) => panic!("BLOCK_ALIGN is a power of two and BLOCK a multiple of it"),
    }
}
const _: Layout = block_layout();

// SAFETY: every pooled block is one allocation of the backing allocator with `block_layout()`
// (BLOCK bytes, BLOCK_ALIGN-aligned, so it fits any pooled layout), handed out to one owner at
// a time: a list holds only blocks their owners freed, of the one backing allocator it records,
// and gives each back once (to a pool over that allocator, or to the allocator itself). Other
// requests are forwarded unchanged. Nothing here panics or unwinds.
unsafe impl<A: GlobalAlloc + 'static> GlobalAlloc for PoolAlloc<A> {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if pooled(&l) {
            let me = self.owner();
            let hit = FREE.try_with(|f| f.pop(&me)).unwrap_or(null_mut());
            if !hit.is_null() {
                return hit;
            }
            // SAFETY: a valid, non-zero layout.
            return unsafe { self.backing.alloc(block_layout()) };
        }
        // SAFETY: forwarded as given.
        unsafe { self.backing.alloc(l) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if pooled(&l) {
            let me = self.owner();
            // SAFETY: `p` is a pooled block (allocated by `alloc` above with this backing
            // allocator) that its owner gave back.
            let kept = FREE.try_with(|f| unsafe { f.push(me, p) }).unwrap_or(false);
            if !kept {
                // The list is full, another allocator's, or gone (the thread is exiting).
                // SAFETY: it was allocated with this layout.
                unsafe { self.backing.dealloc(p, block_layout()) };
            }
            return;
        }
        // SAFETY: forwarded as given.
        unsafe { self.backing.dealloc(p, l) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        let Ok(new) = Layout::from_size_align(new_size, l.align()) else {
            // The caller's contract excludes this; report it as a failed allocation.
            return null_mut();
        };
        match (pooled(&l), pooled(&new)) {
            // SAFETY: forwarded as given.
            (false, false) => unsafe { self.backing.realloc(p, l, new_size) },
            (true, true) => p, // a block holds any pooled size
            // SAFETY: moving between the pool and the backing allocator; `q` is a fresh block
            // of at least `new_size` bytes, `p` holds at least `l.size()`.
            _ => unsafe {
                let q = self.alloc(new);
                if !q.is_null() {
                    std::ptr::copy_nonoverlapping(p, q, l.size().min(new_size));
                    self.dealloc(p, l);
                }
                q
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicIsize, Ordering};

    /// A backing allocator that counts its live allocations.
    struct Counting(AtomicIsize);

    impl Counting {
        const fn new() -> Self {
            Self(AtomicIsize::new(0))
        }
        fn live(&self) -> isize {
            self.0.load(Ordering::SeqCst)
        }
    }

    // SAFETY: forwards to `System`.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, l: Layout) -> *mut u8 {
            self.0.fetch_add(1, Ordering::SeqCst);
            // SAFETY: forwarded as given.
            unsafe { System.alloc(l) }
        }
        unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
            self.0.fetch_sub(1, Ordering::SeqCst);
            // SAFETY: forwarded as given.
            unsafe { System.dealloc(p, l) }
        }
    }

    fn small() -> Layout {
        Layout::from_size_align(48, 8).unwrap()
    }

    /// Runs `f` on a new thread and waits until the thread has exited (its destructors run).
    fn on_thread(f: impl FnOnce() + Send + 'static) {
        std::thread::spawn(f).join().unwrap();
    }

    #[test]
    fn pool_reuses_freed_blocks_and_forwards_large_ones() {
        static B: Counting = Counting::new();
        on_thread(|| {
            let a = PoolAlloc::new(&B);
            let big = Layout::from_size_align(4096, 8).unwrap();
            // SAFETY: each pointer is used within its layout and freed once with it.
            unsafe {
                let p = a.alloc(small());
                assert!(!p.is_null() && p.addr().is_multiple_of(BLOCK_ALIGN));
                p.write_bytes(7, 48);
                a.dealloc(p, small());
                let q = a.alloc(small());
                assert_eq!(p, q, "the freed block is handed out again");
                // Growing a small block within BLOCK keeps it; beyond, it moves and keeps the
                // bytes.
                q.write_bytes(9, 48);
                let r = a.realloc(q, small(), 64);
                assert_eq!(r, q);
                let s = a.realloc(r, Layout::from_size_align(64, 8).unwrap(), 1000);
                assert!(!s.is_null());
                assert!((0..48).all(|i| *s.add(i) == 9));
                a.dealloc(s, Layout::from_size_align(1000, 8).unwrap());
                // Over-aligned small requests are not pooled.
                let o = Layout::from_size_align(32, 64).unwrap();
                let t = a.alloc(o);
                assert!(!t.is_null() && t.addr().is_multiple_of(64));
                a.dealloc(t, o);
                let b = a.alloc(big);
                assert!(!b.is_null());
                a.dealloc(b, big);
            }
        });
        assert_eq!(B.live(), 0, "the exited thread's list went back");
    }

    #[test]
    fn pool_list_keeps_at_most_cap_blocks_and_returns_them_at_thread_exit() {
        static B: Counting = Counting::new();
        on_thread(|| {
            let a = PoolAlloc::new(&B);
            // SAFETY: each block is freed once with its layout.
            unsafe {
                let blocks: Vec<*mut u8> = (0..CAP + 8).map(|_| a.alloc(small())).collect();
                assert_eq!(B.live(), (CAP + 8) as isize);
                for &p in &blocks {
                    a.dealloc(p, small());
                }
                assert_eq!(
                    B.live(),
                    CAP as isize,
                    "the list keeps CAP blocks, returns the rest"
                );
                // The kept blocks are served again without the backing allocator.
                let again: Vec<*mut u8> = (0..CAP).map(|_| a.alloc(small())).collect();
                assert_eq!(B.live(), CAP as isize);
                for p in again {
                    a.dealloc(p, small());
                }
            }
            assert_eq!(B.live(), CAP as isize);
        });
        assert_eq!(B.live(), 0, "the exited thread's list went back");
    }

    /// A block handed from one thread to another.
    struct Block(*mut u8);
    // SAFETY: a block is plain memory; the receiving thread becomes its only user.
    unsafe impl Send for Block {}

    #[test]
    fn pool_blocks_freed_on_another_thread_do_not_pile_up_there() {
        static B: Counting = Counting::new();
        let n = 4 * CAP;
        let (tx, rx) = std::sync::mpsc::channel::<Block>();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<isize>();
        let (exit_tx, exit_rx) = std::sync::mpsc::channel::<()>();
        let consumer = std::thread::spawn(move || {
            let a = PoolAlloc::new(&B);
            for b in rx {
                // SAFETY: a block the producer allocated with this backing and layout.
                unsafe { a.dealloc(b.0, small()) };
            }
            // Report while this thread's list is still alive.
            done_tx.send(B.live()).unwrap();
            exit_rx.recv().unwrap();
        });
        on_thread(move || {
            let a = PoolAlloc::new(&B);
            for _ in 0..n {
                // SAFETY: a valid small layout; the consumer frees it.
                let p = unsafe { a.alloc(small()) };
                assert!(!p.is_null());
                tx.send(Block(p)).unwrap();
            }
        });
        let live = done_rx.recv().unwrap();
        assert_eq!(live, CAP as isize, "the consumer keeps CAP of {n} blocks");
        exit_tx.send(()).unwrap();
        consumer.join().unwrap();
        assert_eq!(B.live(), 0, "the exited consumer's list went back");
    }

    #[test]
    fn pool_lists_never_mix_backing_allocators() {
        static B1: Counting = Counting::new();
        static B2: Counting = Counting::new();
        on_thread(|| {
            let a1 = PoolAlloc::new(&B1);
            let a2 = PoolAlloc::new(&B2);
            // SAFETY: each block is freed once, with the pool and layout it came from.
            unsafe {
                let p = a1.alloc(small());
                a1.dealloc(p, small()); // the list is B1's now
                let q = a2.alloc(small());
                assert_ne!(p, q, "B2's pool does not hand out B1's block");
                assert_eq!((B1.live(), B2.live()), (1, 1));
                a2.dealloc(q, small()); // not kept: the list is B1's
                assert_eq!(B2.live(), 0);
                let r = a1.alloc(small());
                assert_eq!(r, p, "B1's block is still on the list");
                // Once empty, the list may change hands.
                let q = a2.alloc(small());
                a2.dealloc(q, small()); // the list is B2's now
                assert_eq!(B2.live(), 1);
                a1.dealloc(r, small()); // not kept
                assert_eq!(B1.live(), 0);
                assert_eq!(a2.alloc(small()), q);
                a2.dealloc(q, small());
            }
        });
        assert_eq!(
            (B1.live(), B2.live()),
            (0, 0),
            "the exited thread's list went back"
        );
    }
}
