//! The Python extension's allocator (`adf::heap`), in a process of its
//! own: a freed block's address is checked unmapped, which another test's allocation in the
//! same process could map again.
#![cfg(target_os = "linux")]

use adf::heap::{DIRECT_BYTES, SolverHeap};
use std::alloc::{GlobalAlloc, Layout};

/// Whether an address lies in one of this process's mappings (`/proc/self/maps`).
fn mapped(address: usize) -> bool {
    std::fs::read_to_string("/proc/self/maps")
        .unwrap()
        .lines()
        .filter_map(|l| l.split(' ').next()?.split_once('-'))
        .any(|(a, b)| {
            let (a, b) = (
                usize::from_str_radix(a, 16).unwrap(),
                usize::from_str_radix(b, 16).unwrap(),
            );
            (a..b).contains(&address)
        })
}

/// A large block is its own mapping, gone when freed, its contents kept across growth
/// (mremap) and across the threshold both ways; small blocks and over-aligned ones are
/// the system allocator's.
#[test]
fn large_blocks_are_unmapped_when_freed_and_keep_their_contents_when_grown() {
    let heap = SolverHeap;
    unsafe {
        let layout = Layout::from_size_align(8 << 20, 8).unwrap();
        let p = heap.alloc_zeroed(layout);
        assert!(!p.is_null() && (p as usize).is_multiple_of(4096));
        assert!(
            std::slice::from_raw_parts(p, layout.size())
                .iter()
                .all(|&x| x == 0)
        );
        let pattern = |i: usize| (i % 251) as u8;
        for i in (0..1000).chain((1000..layout.size()).step_by(4096)) {
            *p.add(i) = pattern(i);
        }
        let q = heap.realloc(p, layout, 32 << 20);
        let grown = Layout::from_size_align(32 << 20, 8).unwrap();
        for i in (0..1000).chain((1000..layout.size()).step_by(4096)) {
            assert_eq!(*q.add(i), pattern(i));
        }
        // Down across the threshold and back up.
        let small = heap.realloc(q, grown, 1000);
        let small_layout = Layout::from_size_align(1000, 8).unwrap();
        let again = heap.realloc(small, small_layout, 1 << 20);
        assert!((0..1000).all(|i| *again.add(i) == pattern(i)));
        let again_layout = Layout::from_size_align(1 << 20, 8).unwrap();
        assert!(mapped(again as usize));
        heap.dealloc(again, again_layout);
        assert!(!mapped(again as usize), "a freed large block stays mapped");
        // Over-aligned: the system's.
        let aligned = Layout::from_size_align(1 << 20, 1 << 16).unwrap();
        let a = heap.alloc(aligned);
        assert!(!a.is_null() && (a as usize).is_multiple_of(1 << 16));
        heap.dealloc(a, aligned);
    }
    // The threshold itself is mapped.
    unsafe {
        let at = Layout::from_size_align(DIRECT_BYTES, 8).unwrap();
        let p = heap.alloc(at);
        assert!((p as usize).is_multiple_of(4096) && mapped(p as usize));
        heap.dealloc(p, at);
        assert!(
            !mapped(p as usize),
            "a freed block of DIRECT_BYTES stays mapped"
        );
    }
}
