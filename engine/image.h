#pragma once
/// Voxel images as flat arrays (x fastest, then y, then z), with the physical frame of the file.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace voxsphere::engine {

/// Physical frame of a voxel grid: world = origin + direction * diag(spacing) * index.
/// `direction` is a row-major 3×3 matrix whose columns are the axis directions.
struct ImageFrame {
    std::array<int64_t, 3> size{0, 0, 0};
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};

    [[nodiscard]] int64_t voxel_count() const { return size[0] * size[1] * size[2]; }
    [[nodiscard]] int64_t linear(int64_t x, int64_t y, int64_t z) const {
        return x + size[0] * (y + size[1] * z);
    }
    /// Physical position of the continuous index (x, y, z); voxel centres are at integers.
    [[nodiscard]] std::array<double, 3> to_physical(double x, double y, double z) const {
        const double sx = x * spacing[0], sy = y * spacing[1], sz = z * spacing[2];
        return {origin[0] + direction[0] * sx + direction[1] * sy + direction[2] * sz,
                origin[1] + direction[3] * sx + direction[4] * sy + direction[5] * sz,
                origin[2] + direction[6] * sx + direction[7] * sy + direction[8] * sz};
    }
    /// Determinant of the direction matrix (negative for a left-handed index frame).
    [[nodiscard]] double direction_determinant() const {
        const auto& d = direction;
        return d[0] * (d[4] * d[8] - d[5] * d[7]) - d[1] * (d[3] * d[8] - d[5] * d[6]) +
               d[2] * (d[3] * d[7] - d[4] * d[6]);
    }
};

/// An integer label image as read from a file (binary masks are label images with values 0/1).
struct LabelImage {
    ImageFrame frame;
    std::vector<int32_t> labels;  ///< #voxels, x fastest
    std::string source;           ///< path it was read from (for messages)
};

/// A binary mask of one object, usually cropped to the object's bounding box plus a margin.
/// `index_offset` is the index, in the source image, of this mask's voxel (0,0,0); the mask's
/// frame has the origin moved accordingly, so physical positions agree with the source.
struct VoxelMask {
    ImageFrame frame;
    std::array<int64_t, 3> index_offset{0, 0, 0};
    std::vector<uint8_t> data;  ///< #voxels, 1 = object, x fastest
};

}  // namespace voxsphere::engine
