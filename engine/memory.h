#pragma once
#include <cstdint>

namespace voxsphere::engine {

/// Peak resident set size of this process so far, in bytes (getrusage; 0 if unavailable).
[[nodiscard]] int64_t peak_rss_bytes();
/// Current resident set size in bytes (from /proc/self/statm; 0 if unavailable).
[[nodiscard]] int64_t current_rss_bytes();

}  // namespace voxsphere::engine
