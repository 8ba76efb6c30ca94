#pragma once
/// Test shapes for the kernel and the star-shaped path (thesis §2.1, §3.1): convex (ball, box),
/// star-shaped with a known kernel (L-shape, cube with a corner notch), not star-shaped
/// (U-shape, spiral). Predicates over voxel indices, for tests/helpers.h's mask_from and
/// engine::make_binary_image. Every shape keeps a background margin of ≥ 2 voxels.
#include <array>
#include <cmath>
#include <cstdint>

namespace voxsphere::testing {

/// Ball of radius r centred at voxel (c, c, c), c = r + 3; grid size 2c + 1.
struct Ball {
    double r;
    [[nodiscard]] int64_t c() const { return static_cast<int64_t>(std::ceil(r)) + 3; }
    [[nodiscard]] std::array<int64_t, 3> size() const {
        return {2 * c() + 1, 2 * c() + 1, 2 * c() + 1};
    }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        const auto dx = static_cast<double>(x - c()), dy = static_cast<double>(y - c()),
                   dz = static_cast<double>(z - c());
        return dx * dx + dy * dy + dz * dz <= r * r;
    }
};

/// Box of a × b × c voxels starting at voxel (2, 2, 2).
struct Box {
    int64_t a, b, c;
    [[nodiscard]] std::array<int64_t, 3> size() const { return {a + 4, b + 4, c + 4}; }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        return x >= 2 && y >= 2 && z >= 2 && x < a + 2 && y < b + 2 && z < c + 2;
    }
};

/// L-shape extruded along z: the bars [0, w)×[0, t) and [0, t)×[0, h) (offset 2), depth d.
/// Kernel (Theorem 1): the corner square [0, t)² × [0, d).
struct LShape {
    int64_t w = 30, h = 24, t = 8, d = 10;
    [[nodiscard]] std::array<int64_t, 3> size() const { return {w + 4, h + 4, d + 4}; }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        x -= 2, y -= 2, z -= 2;
        if (x < 0 || y < 0 || z < 0 || z >= d) return false;
        return (x < w && y < t) || (x < t && y < h);
    }
    bool in_kernel(int64_t x, int64_t y, int64_t z) const {
        return (*this)(x, y, z) && x - 2 < t && y - 2 < t;
    }
};

/// Cube [0, n)³ (offset 2) without the corner cube [a, n)³. Kernel: [0, a)³.
struct NotchedCube {
    int64_t n = 24, a = 14;
    [[nodiscard]] std::array<int64_t, 3> size() const { return {n + 4, n + 4, n + 4}; }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        x -= 2, y -= 2, z -= 2;
        if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) return false;
        return !(x >= a && y >= a && z >= a);
    }
    bool in_kernel(int64_t x, int64_t y, int64_t z) const {
        return (*this)(x, y, z) && x - 2 < a && y - 2 < a && z - 2 < a;
    }
};

/// U-shape: a base 30×8 and two arms 8 wide rising to 30, depth 8 (gap of 14 between arms).
struct UShape {
    [[nodiscard]] std::array<int64_t, 3> size() const { return {34, 34, 12}; }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        x -= 2, y -= 2, z -= 2;
        if (x < 0 || y < 0 || z < 0 || x >= 30 || y >= 30 || z >= 8) return false;
        return y < 8 || x < 8 || x >= 22;
    }
};

/// A tube of radius 2.5 along the planar Archimedean spiral ρ = 4 + 2.2 φ, φ ∈ [0, 4π],
/// thickness 6 in z.
struct Spiral {
    [[nodiscard]] std::array<int64_t, 3> size() const { return {80, 80, 10}; }
    bool operator()(int64_t x, int64_t y, int64_t z) const {
        if (z < 2 || z >= 8) return false;
        const double px = static_cast<double>(x) - 40.0, py = static_cast<double>(y) - 40.0;
        for (int s = 0; s <= 400; ++s) {  // samples 0.2 voxels apart on the outer turn
            const double phi = 4.0 * M_PI * s / 400.0, rho = 4.0 + 2.2 * phi;
            const double dx = px - rho * std::cos(phi), dy = py - rho * std::sin(phi);
            if (dx * dx + dy * dy <= 2.5 * 2.5) return true;
        }
        return false;
    }
};

}  // namespace voxsphere::testing
