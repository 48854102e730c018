//! The C allocator's settings for a training process: keep freed memory for the next iteration.
//!
//! Every op of Flex (Burn's CPU backend) allocates its output afresh: a matrix product's output,
//! for one, is a zeroed `Vec` copied into memory of the runtime's alignment. An iteration
//! therefore allocates and frees the same few megabytes over and over. glibc's `malloc`, left at
//! its defaults, returns the freed top of its heap to the kernel once it exceeds the trim
//! threshold (128 KiB at first, raised to twice the largest freed `mmap` chunk as it goes), and
//! serves blocks above the `mmap` threshold by `mmap`/`munmap` of their own; the next
//! iteration's ops then fault their pages in again, a minor page fault and a page zeroed by the
//! kernel per 4 KiB. Measured (`train --experiment simple-matrix --method st-dru --seeds 0-4
//! --iterations 2000`, flex, `/usr/bin/time`): 1.1–1.2 million minor faults and 3.3–3.7 s of an
//! 11.7–12.6 s run in the kernel; with the thresholds below, 2 700 faults and 0.03 s. No number
//! a run computes changes: only where its buffers come from.
//!
//! [`keep_freed_memory`] sets both thresholds, once, at the start of the process; the
//! `burn-comm` CLI calls it first thing. A program of its own that trains with this crate can
//! call it too. The cost is that the process keeps its peak heap until it exits, which a
//! training process reaches in its first iteration anyway.

/// Blocks up to this size come from the heap, not from an `mmap` of their own: glibc's largest
/// allowed value on 64-bit targets (its dynamic threshold's ceiling, `DEFAULT_MMAP_THRESHOLD_MAX`).
pub const MMAP_THRESHOLD: i32 = 32 << 20;

/// The heap's free top is returned to the kernel only beyond this size.
pub const TRIM_THRESHOLD: i32 = 1 << 30;

/// Sets glibc's `M_MMAP_THRESHOLD` and `M_TRIM_THRESHOLD` to [`MMAP_THRESHOLD`] and
/// [`TRIM_THRESHOLD`] (this also turns off glibc's dynamic adjustment of both), so memory a
/// training iteration frees is kept for the next one instead of being unmapped and faulted in
/// again. Returns whether both were set: `false` on a target whose C library is not glibc (musl,
/// macOS, Windows: nothing is changed there) or where glibc refuses a value.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` only changes two of malloc's tuning parameters under its own lock;
        // it takes no pointers and is safe to call at any time, from any thread.
        let mmap = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) };
        let trim = unsafe { libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) };
        mmap == 1 && trim == 1
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far (`/proc/thread-self/stat`, field 10).
    fn minor_faults() -> u64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        // The command name (field 2) is in parentheses and may hold spaces: count after it.
        let after_name = &stat[stat.rfind(')').unwrap() + 2..];
        after_name.split(' ').nth(7).unwrap().parse().unwrap()
    }

    /// One round of an iteration's pattern: 20 blocks of 256 KiB, each written, then all freed.
    fn allocate_write_free() {
        let blocks: Vec<Vec<u8>> = (0..20).map(|i| vec![i as u8 + 1; 256 << 10]).collect();
        std::hint::black_box(&blocks);
    }

    #[test]
    fn freed_memory_is_kept_for_the_next_round_instead_of_faulted_in_again() {
        assert!(keep_freed_memory(), "glibc refused the thresholds");
        allocate_write_free();
        let before = minor_faults();
        for _ in 0..10 {
            allocate_write_free();
        }
        let faults = minor_faults() - before;
        // 10 rounds of 5 MiB are 12 800 pages: at glibc's defaults each round is trimmed at
        // the free and faulted in again; kept, the rounds reuse the first one's pages.
        assert!(
            faults < 1_280,
            "{faults} minor page faults over 10 rounds of 5 MiB"
        );
    }
}
