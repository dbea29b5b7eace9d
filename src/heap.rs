//! The process's heap policy for solves: blocks of [`DIRECT_BYTES`] or more are mapped and
//! unmapped directly, so a solve's freed factor, basis and scratch go back to the system.
//!
//! glibc raises its mmap threshold each time a large block is freed, after which later
//! blocks of up to 32 MiB come from the heap and stay there when freed. [`SolverHeap`] is
//! a global allocator that sends large blocks to `mmap`/`munmap` (`mremap` to grow, huge
//! pages advised for middling blocks) and the rest to the system allocator. The `adf`
//! binary and the Python extension install it; in Python it changes only the extension's
//! own allocations, not numpy's or the user's. Measured (163k sphere, k = 100, AVX2 EPYC):
//! `adf.eigen`'s peak 712 → 635 MB and the memory held afterwards beside its 125 MB result
//! 293 → 182 MB in the same time (5.6–7.4 s both ways; 8.6–9.8 s in a slow phase of the
//! VM); 655k vertices 700 → 507 MB held for a 500 MB result; the CLI on 2.62M vertices 6.83
//! → 6.84 GB, 143.9 → 133.1 s. A match's many 1–40 MB buffers cost the same time as from the
//! heap, within the VM's noise (46k → 30k vertices in Python: 6.6–8.1 s both ways, 7.5–12.0 s
//! in the slow phase; peak 554–632 → 413–498 MB): a fresh
//! mapping is faulted in 2 MiB at a time, where the fixed 128 KiB mmap threshold that the
//! binary used before faulted each 4 KiB page and cost that pair 1.4 s in the kernel.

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

/// The global allocator of the `adf` binary and the Python extension (Linux; elsewhere
/// the system allocator).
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
