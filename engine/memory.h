#pragma once
#include <cstdint>

namespace voxsphere::engine {

/// Peak resident set size of this process so far, in bytes (getrusage; 0 if unavailable).
[[nodiscard]] int64_t peak_rss_bytes();
/// Current resident set size in bytes (from /proc/self/statm; 0 if unavailable).
[[nodiscard]] int64_t current_rss_bytes();

/// Process-wide allocator settings for the engine's allocation pattern, called once at the
/// start of `main` (the executable and the benchmarks). glibc's default returns freed memory at
/// the heap's top to the kernel as soon as 128 KiB–32 MiB is free (the threshold follows the
/// largest mmap'ed block), so every fit's Gram matrix and Eigen's GEMM packing buffers, and every
/// object's optimizer vectors, were page-faulted in again: measured in session 8 on this VM
/// (page faults are expensive under its paravirtualized MMU), the degree-15 fit of 5k points took
/// 116 ms wall with 30 % of its profile in the page-fault handler, 38 ms with these settings, and
/// the 5k-object batch (40 objects, 1 thread) 17.9 s instead of 14.0 s. Settings: blocks up to
/// 32 MiB from the heap (M_MMAP_THRESHOLD), and the heap keeps up to 64 MiB free at its top
/// (M_TRIM_THRESHOLD); peak memory is unchanged (freed memory is reused, not added), the resident
/// size after a large object stays up to 64 MiB higher. A no-op on other C libraries.
void configure_allocator();

/// Returns the heap's free pages to the kernel (glibc malloc_trim): between the phases of a
/// large object, whose freed arrays would otherwise stay resident while the next phase's differently
/// sized ones add to the peak. A no-op on other C libraries.
void release_free_memory();

}  // namespace voxsphere::engine
