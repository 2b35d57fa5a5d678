//! Allocator settings for a process that runs the frame loop.
//!
//! glibc serves every allocation above its mmap threshold with a fresh mapping and returns the
//! heap's free top to the kernel above its trim threshold. A frame allocates and frees the same
//! few-megabyte maps each time, so by default every frame page-faults them in again and the
//! kernel zeroes them: `clear_page` and page faults were ~3 % of a `lite` frame's samples in
//! `perf`, and the waits around them more: `model --config lite` went from 149.8 to 133.7 ms
//! (medians of 6 interleaved rounds of 10 frames) with both thresholds raised. Either
//! threshold alone was slower than the defaults, because setting one turns off glibc's
//! adjustment of the other.

/// The largest mmap threshold glibc accepts on 64-bit (`HEAP_MAX_SIZE / 2`); every per-frame
/// buffer of the network is smaller.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;

/// Arenas glibc may create. Each thread that allocates gets an arena of its own up to 8 per
/// core, and with freed memory kept, each arena stays at its own peak: camera images decoded
/// on whichever runtime thread received them raised one arena's peak after another, and a
/// 30-minute soak crept up by megabytes in steps. Two arenas: the frame loop's and the rest.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const ARENA_MAX: libc::c_int = 2;

/// Keeps freed memory in the process for the next frame; whether the allocator took the
/// settings (only glibc has them). Memory then stays at its peak, which a node running frame
/// after frame reaches anyway.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's parameters, under its own lock; it
        // reads and writes no memory of ours.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
                && libc::mallopt(libc::M_ARENA_MAX, ARENA_MAX) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_both_thresholds() {
        assert!(super::keep_freed_memory());
    }
}
