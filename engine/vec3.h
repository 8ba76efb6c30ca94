#pragma once
/// Small 3-vector helpers shared by the stages that work on sphere points (optimize, untangle,
/// relax, metrics): header-only so that the optimizer's inner loops keep them inlined.
#include <array>
#include <cmath>

namespace voxsphere::engine {

using Vec3 = std::array<double, 3>;

inline Vec3 load(const double* p) { return {p[0], p[1], p[2]}; }
inline double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
/// det of the matrix with columns a, b, c.
inline double det3(const Vec3& a, const Vec3& b, const Vec3& c) { return dot(a, cross(b, c)); }

/// Signed area of the geodesic triangle (a, b, c) of unit vectors (Van Oosterom–Strackee):
/// positive when det[a, b, c] > 0, negative for a flipped triangle, 0 for a degenerate one.
inline double signed_spherical_area(const Vec3& a, const Vec3& b, const Vec3& c) {
    return 2.0 * std::atan2(det3(a, b, c), 1.0 + dot(a, b) + dot(b, c) + dot(c, a));
}

}  // namespace voxsphere::engine
