//! A heap policy for solves in a process adf does not own (the Python extension): blocks of
//! [`DIRECT_BYTES`] or more are mapped and unmapped directly, so a solve's freed factor,
//! basis and scratch go back to the system.
//!
//! glibc raises its mmap threshold each time a large block is freed, after which later
//! blocks of up to 32 MiB come from the heap and stay there when freed. The `adf` binary owns
//! its process and fixes the threshold at 128 KiB ([`crate::eigen::limit_heap_retention`]);
//! an extension doing so would change numpy's and the user's allocations too, so the Python
//! extension installs [`SolverHeap`] as its global allocator instead: large blocks to
//! `mmap`/`munmap` (`mremap` to grow, huge pages advised for middling blocks), the rest to
//! the system allocator, for adf's own allocations only. Measured (Intel Xeon, AVX-512, 2
//! cores, runs alternating, the same results): `adf.eigen` of k = 100 on the 163k sphere
//! peaked at 712 → 635 MB and held 293 → 182 MB afterwards beside its 125 MB result, in the
//! same time (5.6–7.4 s both ways; 8.6–9.8 s in a slow phase of the VM); 655k vertices held
//! 700 → 507 MB for a 500 MB result; `adf.match` of 46k → 30k vertices 6.6–8.1 s both ways
//! (7.5–12.0 s in the slow phase), peak 554–632 → 413–498 MB. What it costs: every block is
//! faulted in afresh, where the heap reused pages. `adf.match` of two 5k-vertex lions, three
//! runs of three, alternating: 0.81–0.98 s a match against 0.69–0.80 s, peak 145–150 → 101 MB
//! (407k page faults against 71k); in the binary the same pair took 0.3 s of system time
//! against 0.1 s, which is why `adf match` keeps glibc's own policy there. Tried and not
//! kept: huge pages from 2 MiB on 2 MiB-aligned blocks (314k faults, 0.79–1.05 s), blocks
//! mapped from 1 MiB (more held after a solve), a cache of freed blocks (see b42a0a5).

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks this large or larger are mapped directly (glibc's initial mmap threshold; the
/// solver sizes its per-chunk scratch to stay under it).
pub const DIRECT_BYTES: usize = 128 * 1024;

/// Blocks from this size up to [`HUGE_MAX_BYTES`] are faulted in 2 MiB at a time where
/// transparent huge pages are on by advice (`madvise`, the common setting): a freshly mapped
/// block otherwise costs a fault per 4 KiB page, which a match's many short-lived 1–40 MB
/// buffers feel.
const HUGE_BYTES: usize = 4 << 20;

/// Larger blocks (a big solve's basis and factor) are left as glibc mapped them: their page
/// faults are small next to the work done on them, and the kernel's compaction for huge
/// pages can stall a solve that fills the machine's memory.
const HUGE_MAX_BYTES: usize = 256 << 20;

/// Mapped blocks are page-aligned; a layout asking for more goes to the system allocator.
const PAGE_ALIGN: usize = 4096;

/// The Python extension's global allocator (Linux; elsewhere the system allocator).
pub struct SolverHeap;

#[cfg(target_os = "linux")]
fn direct(size: usize, align: usize) -> bool {
    size >= DIRECT_BYTES && align <= PAGE_ALIGN
}

#[cfg(target_os = "linux")]
unsafe fn map(size: usize) -> *mut u8 {
    // SAFETY: an anonymous private mapping; no existing memory is touched.
    let p = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            size,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
            -1,
            0,
        )
    };
    if p == libc::MAP_FAILED {
        return std::ptr::null_mut();
    }
    if (HUGE_BYTES..HUGE_MAX_BYTES).contains(&size) {
        // SAFETY: advice on the mapping just made; failure (THP off) changes nothing.
        unsafe { libc::madvise(p, size, libc::MADV_HUGEPAGE) };
    }
    p.cast()
}

// SAFETY: every block is freed the way it was allocated: whether a block is mapped depends
// only on its layout (`direct`), which Rust passes unchanged to `dealloc` and `realloc`.
#[cfg(target_os = "linux")]
unsafe impl GlobalAlloc for SolverHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if direct(layout.size(), layout.align()) {
            unsafe { map(layout.size()) }
        } else {
            unsafe { System.alloc(layout) }
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if direct(layout.size(), layout.align()) {
            // Fresh anonymous pages are zero.
            unsafe { map(layout.size()) }
        } else {
            unsafe { System.alloc_zeroed(layout) }
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if direct(layout.size(), layout.align()) {
            // SAFETY: ptr and size are those of a mapping made by `map` or `realloc`.
            unsafe { libc::munmap(ptr.cast(), layout.size()) };
        } else {
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let (was, will) = (
            direct(layout.size(), layout.align()),
            direct(new_size, layout.align()),
        );
        match (was, will) {
            (false, false) => unsafe { System.realloc(ptr, layout, new_size) },
            (true, true) => {
                // SAFETY: ptr is a mapping of layout.size() bytes; the kernel moves it.
                let p = unsafe {
                    libc::mremap(ptr.cast(), layout.size(), new_size, libc::MREMAP_MAYMOVE)
                };
                if p == libc::MAP_FAILED {
                    std::ptr::null_mut()
                } else {
                    p.cast()
                }
            }
            _ => {
                // Across the threshold: a new block of the other kind, the contents copied.
                // SAFETY: new_size is non-zero and the alignment a valid layout's.
                let new_layout =
                    unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
                let new = unsafe { self.alloc(new_layout) };
                if !new.is_null() {
                    unsafe {
                        std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                        self.dealloc(ptr, layout);
                    }
                }
                new
            }
        }
    }
}

// Elsewhere the system allocator (the retention this module avoids is glibc's).
#[cfg(not(target_os = "linux"))]
unsafe impl GlobalAlloc for SolverHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
