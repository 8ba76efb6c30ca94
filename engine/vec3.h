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

/// Orientation of the sphere triangle (a, b, c): det[a, b, c], evaluated as a·((b − a) × (c − a))
/// (equal in exact arithmetic). Every flip test and signed area of a sphere map goes through it.
/// The plain a·(b × c) of unit vectors carries an absolute rounding error of ~1e-16 whatever the
/// triangle's size, so on the clustered maps of large objects (edges of 1e-10 rad, det ~1e-20)
/// its sign is noise: brain1 label 7's convex map (115k vertices) had 23 "flips" by a·(b × c)
/// and 0 by exact rational arithmetic (session 22). The differences of nearby points are exact
/// (Sterbenz), so this form's error is relative to |b − a|·|c − a|, the triangle's own size; on
/// 22,485 near-zero triangles of that object's maps it agreed with the exact sign every time.
inline double orientation(const Vec3& a, const Vec3& b, const Vec3& c) {
    return dot(a, cross(sub(b, a), sub(c, a)));
}

/// Signed area of the geodesic triangle (a, b, c) of unit vectors (Van Oosterom–Strackee):
/// positive when det[a, b, c] > 0, negative for a flipped triangle, 0 for a degenerate one.
inline double signed_spherical_area(const Vec3& a, const Vec3& b, const Vec3& c) {
    return 2.0 * std::atan2(orientation(a, b, c), 1.0 + dot(a, b) + dot(b, c) + dot(c, a));
}

}  // namespace voxsphere::engine
