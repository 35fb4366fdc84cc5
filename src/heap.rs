//! The heap settings of the `s2a` process.
//!
//! glibc's allocator hands every block above its mmap threshold (at most 32 MiB on 64-bit) back
//! to the kernel when it is freed. A training step frees and reallocates activations of that
//! size hundreds of times, so each one arrives as fresh pages, and every first touch of a page
//! is a page fault (about 10 % of the paper-sized VAE step's time under `perf`). With mmap
//! off and trimming rare, freed blocks stay in the heap and the next step reuses them: the VAE
//! step of `s2a bench mld` went from 25.1 s to 19.1 s. The heap keeps its peak size until the
//! process ends instead of shrinking between steps.

/// Keeps freed memory in the process for reuse (glibc on Linux; elsewhere a no-op). Call it
/// first in `main`, before other threads start.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only changes the allocator's parameters; no other thread runs yet.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}
