//! Handing freed memory back to the system between the large, short-lived allocations of a
//! tiled run. glibc's allocator keeps the pages it frees mapped in its arenas (one per thread
//! that allocated), so after a tile's or a seam batch's buffers are dropped the resident size
//! stays where the largest one left it, and the next batch's differently sized buffers do not
//! always fit in those holes: on the 2M scene the seam pass peaked ~80-100 MB above its live
//! heap (`heaptrack`). `malloc_trim` returns every free page of every arena.

/// Returns the allocator's free pages to the system (glibc; elsewhere nothing to do).
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it takes no pointers.
    unsafe {
        libc::malloc_trim(0);
    }
}
