//! A small-block pool in front of the system allocator, installed as the `placed` binary's
//! global allocator, so that the hot path never reaches `malloc` after warm-up.
//!
//! Our hot path allocates nothing; iceoryx2 0.10 allocates one small reference-counted state per
//! loaned sample and frees it when the sample is sent (eclipse-iceoryx/iceoryx2#101). Blocks of
//! at most [`BLOCK`] bytes are therefore served from a per-thread free list of `BLOCK`-sized,
//! `BLOCK`-aligned blocks: the first one comes from the backing allocator, every later one is the
//! block freed just before, in O(1) with no lock and no system call. Larger blocks go straight
//! to the backing allocator. A block freed on another thread joins that thread's list (all
//! blocks are alike); a list only grows to the most small blocks a thread had live at once.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ptr::null_mut;

/// Size and alignment of a pooled block.
pub const BLOCK: usize = 64;

struct Node {
    next: *mut Node,
}

thread_local! {
    static FREE: Cell<*mut Node> = const { Cell::new(null_mut()) };
}

/// The pool over a backing allocator (`System` in the daemon; a counting one in tests).
#[derive(Debug, Default, Clone, Copy)]
pub struct PoolAlloc<A: GlobalAlloc = System>(pub A);

fn pooled(l: &Layout) -> bool {
    l.size() <= BLOCK && l.align() <= BLOCK
}

fn block_layout() -> Layout {
    // BLOCK is a power of two and non-zero.
    Layout::from_size_align(BLOCK, BLOCK).expect("valid block layout")
}

// SAFETY: every pooled block is BLOCK bytes, BLOCK-aligned, obtained from the backing allocator
// with `block_layout()` and handed out to one owner at a time (a free list holds only blocks
// their owners freed); other requests are forwarded unchanged.
unsafe impl<A: GlobalAlloc> GlobalAlloc for PoolAlloc<A> {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if pooled(&l) {
            let hit = FREE
                .try_with(|f| {
                    let head = f.get();
                    if head.is_null() {
                        return null_mut();
                    }
                    // SAFETY: `head` is a free block we own; its first word is the link.
                    f.set(unsafe { (*head).next });
                    head as *mut u8
                })
                .unwrap_or(null_mut());
            if !hit.is_null() {
                return hit;
            }
            // SAFETY: a valid, non-zero layout.
            return unsafe { self.0.alloc(block_layout()) };
        }
        // SAFETY: forwarded as given.
        unsafe { self.0.alloc(l) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if pooled(&l) {
            let kept = FREE
                .try_with(|f| {
                    let n = p as *mut Node;
                    // SAFETY: `p` is a pooled block (BLOCK bytes, aligned) its owner gave back.
                    unsafe { (*n).next = f.get() };
                    f.set(n);
                })
                .is_ok();
            if !kept {
                // The thread is exiting: give the block back.
                // SAFETY: it was allocated with this layout.
                unsafe { self.0.dealloc(p, block_layout()) };
            }
            return;
        }
        // SAFETY: forwarded as given.
        unsafe { self.0.dealloc(p, l) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        let new = Layout::from_size_align(new_size, l.align()).expect("valid layout");
        if !pooled(&l) && !pooled(&new) {
            // SAFETY: forwarded as given.
            return unsafe { self.0.realloc(p, l, new_size) };
        }
        if pooled(&l) && pooled(&new) {
            return p; // a block holds any small size
        }
        // SAFETY: moving between the pool and the backing allocator.
        unsafe {
            let q = self.alloc(new);
            if !q.is_null() {
                std::ptr::copy_nonoverlapping(p, q, l.size().min(new_size));
                self.dealloc(p, l);
            }
            q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reuses_freed_blocks_and_forwards_large_ones() {
        let a = PoolAlloc(System);
        let small = Layout::from_size_align(48, 8).unwrap();
        let big = Layout::from_size_align(4096, 8).unwrap();
        // SAFETY: each pointer is used within its layout and freed once with it.
        unsafe {
            let p = a.alloc(small);
            assert!(!p.is_null() && (p as usize) % BLOCK == 0);
            p.write_bytes(7, 48);
            a.dealloc(p, small);
            let q = a.alloc(small);
            assert_eq!(p, q, "the freed block is handed out again");
            // Growing a small block within BLOCK keeps it; beyond, it moves and keeps the bytes.
            q.write_bytes(9, 48);
            let r = a.realloc(q, small, 64);
            assert_eq!(r, q);
            let s = a.realloc(r, Layout::from_size_align(64, 8).unwrap(), 1000);
            assert!(!s.is_null());
            assert!((0..48).all(|i| *s.add(i) == 9));
            a.dealloc(s, Layout::from_size_align(1000, 8).unwrap());
            let b = a.alloc(big);
            assert!(!b.is_null());
            a.dealloc(b, big);
            // A block freed on another thread is usable there.
            let t = a.alloc(small) as usize;
            std::thread::spawn(move || {
                let a = PoolAlloc(System);
                a.dealloc(t as *mut u8, small);
                let u = a.alloc(small) as usize;
                assert_eq!(u, t);
                a.dealloc(u as *mut u8, small);
            })
            .join()
            .unwrap();
        }
    }
}
