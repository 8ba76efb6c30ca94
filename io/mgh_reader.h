#pragma once
/// Private helpers of io/image_io.cpp: the FreeSurfer MGH/MGZ reader and the checks and label
/// conversion shared by all image readers. Not part of the public io interface.
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "engine/errors.h"
#include "engine/image.h"
#include "io/image_io.h"

namespace voxsphere::io::detail {

/// Refuses a frame before its voxels are allocated: non-positive sizes, NaN/zero/negative
/// spacing, more voxels than options.max_voxels.
/// \throws engine::InvalidInput naming the path and the reason.
void check_frame(const engine::ImageFrame& frame, const std::string& path,
                 const ReadOptions& options);

/// "(x,y,z)" of linear voxel index i in frame.
[[nodiscard]] std::string voxel_string(const engine::ImageFrame& frame, int64_t i);

/// Whether to_labels accepts the value: a finite integer within int32's range.
template <typename T>
[[nodiscard]] bool is_label_value(T v) {
    if constexpr (std::is_floating_point_v<T>) {
        return std::isfinite(v) && std::trunc(v) == v &&
               static_cast<double>(v) >= std::numeric_limits<int32_t>::min() &&
               static_cast<double>(v) <= std::numeric_limits<int32_t>::max();
    } else if constexpr (sizeof(T) >= 4) {
        return std::in_range<int32_t>(v);
    } else {
        return true;
    }
}

/// The error of to_labels for the value v (not is_label_value) at linear voxel index i.
template <typename T>
[[noreturn]] void throw_not_label(T v, const engine::ImageFrame& frame, const std::string& path,
                                  int64_t i) {
    std::ostringstream s;
    if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(v) || std::trunc(v) != v) {
            s << path << ": float image has non-integer value " << v << " at voxel "
              << voxel_string(frame, i) << "; not a label image";
            throw engine::InvalidInput(s.str());
        }
    }
    s << path << ": value " << +v << " at voxel " << voxel_string(frame, i)
      << " outside the int32 label range";
    throw engine::InvalidInput(s.str());
}

/// Converts #voxels values of type T (x fastest) to int32 labels. Floating-point values must be
/// finite integers; every value must fit in int32.
/// \throws engine::InvalidInput "<path>: float image has non-integer value 0.5 at voxel (x,y,z);
///         not a label image" or "<path>: value ... outside the int32 label range" for the
///         first such voxel.
template <typename T>
void to_labels(const T* src, const engine::ImageFrame& frame, const std::string& path,
               std::vector<int32_t>& out) {
    const int64_t n = frame.voxel_count();
    out.resize(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
        const T v = src[i];
        if (!is_label_value(v)) throw_not_label(v, frame, path, i);
        out[static_cast<size_t>(i)] = static_cast<int32_t>(v);
    }
}

/// Reads a FreeSurfer .mgh / .mgz volume (see mgh_reader.cpp for the format), frame in ITK's
/// LPS convention like every other reader.
/// \throws engine::IoError (truncated, not an MGH file), engine::InvalidInput (several frames,
///         non-integer values, bad spacing, too many voxels).
[[nodiscard]] engine::LabelImage read_mgh(const std::string& path, const ReadOptions& options);

}  // namespace voxsphere::io::detail
