//! Handing freed memory back to the system between the seam pass's batches. glibc's allocator
//! keeps the pages it frees mapped in its arenas (one per thread that allocated), so the
//! resident size can stay above the live heap after a batch's buffers are dropped: full 2M runs
//! peaked at 391-516 MB where the seam pass's live heap was ~350 MB (`heaptrack`). Measured so
//! far only together with the batch cap (20M: 1162 -> 1115 MB, bench/results/tiling.md);
//! alone it did not change a seam-only 2M rerun, whose peak is live memory. `malloc_trim`
//! returns every free page of every arena.

/// Returns the allocator's free pages to the system (glibc; elsewhere nothing to do).
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it takes no pointers.
    unsafe {
        libc::malloc_trim(0);
    }
}
