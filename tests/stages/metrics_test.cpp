#include "stages/metrics.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

#include "engine/errors.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {
namespace {

constexpr double kPi = std::numbers::pi;

struct Mesh {
    std::vector<double> vertices;
    std::vector<int32_t> triangles;
    [[nodiscard]] size_t vertex_count() const { return vertices.size() / 3; }
    [[nodiscard]] size_t triangle_count() const { return triangles.size() / 3; }
};

double det_at(const Mesh& m, int32_t a, int32_t b, int32_t c) {
    const double* u = &m.vertices[3 * static_cast<size_t>(a)];
    const double* v = &m.vertices[3 * static_cast<size_t>(b)];
    const double* w = &m.vertices[3 * static_cast<size_t>(c)];
    return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
           u[2] * (v[0] * w[1] - v[1] * w[0]);
}

/// Append triangle (a, b, c), ordered counter-clockwise seen from outside (for a mesh around
/// the origin that is star-shaped w.r.t. it: det[a, b, c] > 0).
void add_outward(Mesh& m, int32_t a, int32_t b, int32_t c) {
    if (det_at(m, a, b, c) < 0.0) std::swap(b, c);
    m.triangles.insert(m.triangles.end(), {a, b, c});
}

Mesh octahedron() {
    Mesh m;
    m.vertices = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
    for (int32_t x : {0, 1}) {
        for (int32_t y : {2, 3}) {
            for (int32_t z : {4, 5}) add_outward(m, x, y, z);
        }
    }
    return m;
}

/// Icosahedron subdivided `level` times, vertices normalized onto the unit sphere, outward ccw.
Mesh icosphere(int level) {
    Mesh m;
    const double g = (1.0 + std::sqrt(5.0)) / 2.0;
    const double raw[12][3] = {{-1, g, 0}, {1, g, 0},  {-1, -g, 0}, {1, -g, 0},
                               {0, -1, g}, {0, 1, g},  {0, -1, -g}, {0, 1, -g},
                               {g, 0, -1}, {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
    for (const auto& v : raw) {
        const double r = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        m.vertices.insert(m.vertices.end(), {v[0] / r, v[1] / r, v[2] / r});
    }
    const int32_t faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                  {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                  {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                  {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    for (const auto& f : faces) add_outward(m, f[0], f[1], f[2]);
    for (int l = 0; l < level; ++l) {
        std::map<std::pair<int32_t, int32_t>, int32_t> midpoint;
        auto mid = [&](int32_t a, int32_t b) {
            const auto key = std::minmax(a, b);
            const auto it = midpoint.find(key);
            if (it != midpoint.end()) return it->second;
            double p[3];
            for (size_t c = 0; c < 3; ++c) {
                p[c] = 0.5 * (m.vertices[3 * static_cast<size_t>(a) + c] +
                              m.vertices[3 * static_cast<size_t>(b) + c]);
            }
            const double r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
            const auto id = static_cast<int32_t>(m.vertex_count());
            m.vertices.insert(m.vertices.end(), {p[0] / r, p[1] / r, p[2] / r});
            midpoint.emplace(key, id);
            return id;
        };
        std::vector<int32_t> next;
        for (size_t t = 0; t < m.triangle_count(); ++t) {
            const int32_t a = m.triangles[3 * t];
            const int32_t b = m.triangles[3 * t + 1];
            const int32_t c = m.triangles[3 * t + 2];
            const int32_t ab = mid(a, b);
            const int32_t bc = mid(b, c);
            const int32_t ca = mid(c, a);
            next.insert(next.end(), {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca});
        }
        m.triangles = std::move(next);
    }
    return m;
}

/// Axis-aligned box [lo, hi], 12 outward triangles.
Mesh box(const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    Mesh m;
    for (int i = 0; i < 8; ++i) {
        m.vertices.insert(m.vertices.end(), {(i & 1) ? hi[0] : lo[0], (i & 2) ? hi[1] : lo[1],
                                             (i & 4) ? hi[2] : lo[2]});
    }
    // Faces as corner bit patterns, each quad ccw seen from outside.
    const int32_t quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                 {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
    for (const auto& q : quads) {
        m.triangles.insert(m.triangles.end(), {q[0], q[1], q[2], q[0], q[2], q[3]});
    }
    return m;
}

TEST(MetricsTest, octahedron_identity_map) {
    const Mesh m = octahedron();
    ASSERT_EQ(m.triangle_count(), 8u);
    const auto areas = spherical_areas(m.vertices, m.triangles);
    for (double e : areas) EXPECT_NEAR(e, 4.0 * kPi / 8.0, 1e-14);

    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, m.vertices);
    const double area = 8.0 * (std::sqrt(3.0) / 4.0) * 2.0;
    EXPECT_EQ(mm.flips, 0);
    EXPECT_NEAR(mm.spherical_area_sum, 4.0 * kPi, 1e-14);
    EXPECT_NEAR(mm.surface_area, area, 1e-14);
    EXPECT_NEAR(mm.area_distortion, 0.0, 1e-14);
    EXPECT_NEAR(mm.area_ratio_min, 1.0, 1e-14);
    EXPECT_NEAR(mm.area_ratio_max, 1.0, 1e-14);
    EXPECT_EQ(mm.area_ratio_outside, 0.0);
    const double l_sphere = kPi / 2.0;
    const double l_surface = std::sqrt(2.0) * std::sqrt(4.0 * kPi / area);
    EXPECT_NEAR(mm.length_distortion, std::abs(std::log(l_sphere / l_surface)), 1e-12);
    EXPECT_GT(mm.length_distortion, 0.01);  // the octahedron is not isometric to the sphere
}

TEST(MetricsTest, van_oosterom_strackee_large_triangle) {
    // Octant triangle: π/2. A triangle with three vertices on the equator spanning more than a
    // hemisphere's worth of angle has denominator ≤ 0; atan2 keeps the area right.
    const double a[3] = {1, 0, 0};
    const double b[3] = {0, 1, 0};
    const double c[3] = {0, 0, 1};
    EXPECT_NEAR(spherical_triangle_area(a, b, c), kPi / 2.0, 1e-15);
    EXPECT_NEAR(spherical_triangle_area(a, c, b), kPi / 2.0, 1e-15);  // unsigned
    // Cap triangle near the equator: vertices at latitude −δ at longitudes 0, 120°, 240°.
    const double delta = 0.1;
    double p[3][3];
    for (int i = 0; i < 3; ++i) {
        const double phi = 2.0 * kPi * i / 3.0;
        p[i][0] = std::cos(delta) * std::cos(phi);
        p[i][1] = std::cos(delta) * std::sin(phi);
        p[i][2] = -std::sin(delta);
    }
    // The three geodesic edges split the sphere into the region around the north pole, made of
    // three triangles (north pole, p_i, p_i+1), and the smaller one around the south pole, which
    // is the one the formula gives (area in (π, 2π) with a negative denominator).
    const double n[3] = {0, 0, 1};
    const double piece = spherical_triangle_area(n, p[0], p[1]);
    const double big = spherical_triangle_area(p[0], p[1], p[2]);
    EXPECT_GT(big, kPi);
    EXPECT_LT(big, 2.0 * kPi);
    EXPECT_NEAR(big, 4.0 * kPi - 3.0 * piece, 1e-13);
}

TEST(MetricsTest, icosphere_areas_sum_to_4pi) {
    const Mesh m = icosphere(3);
    ASSERT_EQ(m.vertex_count(), 642u);
    ASSERT_EQ(m.triangle_count(), 1280u);
    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, m.vertices);
    EXPECT_EQ(mm.flips, 0);
    EXPECT_NEAR(mm.spherical_area_sum, 4.0 * kPi, 1e-12);
    EXPECT_LT(mm.area_distortion, 0.1);
    EXPECT_GT(mm.area_distortion, 0.0);
    EXPECT_LT(mm.area_ratio_min, 1.0);
    EXPECT_GT(mm.area_ratio_max, 1.0);
    EXPECT_EQ(mm.area_ratio_outside, 0.0);
    // Chord vs arc on a fine sphere: ℓ_sphere/ℓ_surface' ≈ 1, distortion small.
    EXPECT_LT(mm.length_distortion, 0.02);
    const auto areas = spherical_areas(m.vertices, m.triangles);
    double sum = 0.0;
    for (double e : areas) sum += e;
    EXPECT_NEAR(sum, 4.0 * kPi, 1e-12);
}

TEST(MetricsTest, flipped_triangle_and_mirrored_map) {
    Mesh m = icosphere(3);
    {
        std::vector<int32_t> tris = m.triangles;
        std::swap(tris[3 * 17 + 1], tris[3 * 17 + 2]);
        const engine::MapMetrics mm = compute_map_metrics(m.vertices, tris, m.vertices);
        EXPECT_EQ(mm.flips, 1);
    }
    std::vector<double> mirrored = m.vertices;
    for (size_t i = 0; i < m.vertex_count(); ++i) mirrored[3 * i + 2] = -mirrored[3 * i + 2];
    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, mirrored);
    EXPECT_EQ(mm.flips, static_cast<int64_t>(m.triangle_count()));
    // Unsigned areas still cover the sphere once.
    EXPECT_NEAR(mm.spherical_area_sum, 4.0 * kPi, 1e-12);
}

TEST(MetricsTest, area_ratios_of_a_distorted_map) {
    // Map the octahedron onto the sphere with the north vertex pulled towards the equator:
    // the four northern triangles get a known smaller area.
    Mesh m = octahedron();
    std::vector<double> sphere = m.vertices;
    // vertex 4 is (0,0,1); move it to latitude such that triangles keep positive orientation.
    const double tilt = 0.3;
    sphere[3 * 4 + 0] = std::sin(tilt);
    sphere[3 * 4 + 2] = std::cos(tilt);
    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, sphere);
    EXPECT_EQ(mm.flips, 0);
    EXPECT_NEAR(mm.spherical_area_sum, 4.0 * kPi, 1e-13);
    const auto areas = spherical_areas(sphere, m.triangles);
    double da = 0.0;
    double rmin = 1e300;
    double rmax = 0.0;
    int outside = 0;
    for (double e : areas) {
        const double r = (e / (4.0 * kPi)) / (1.0 / 8.0);
        da += std::abs(std::log(r)) / 8.0;
        rmin = std::min(rmin, r);
        rmax = std::max(rmax, r);
        outside += (r < 0.5 || r > 2.0) ? 1 : 0;
    }
    EXPECT_NEAR(mm.area_distortion, da, 1e-14);
    EXPECT_GT(mm.area_distortion, 0.05);
    EXPECT_DOUBLE_EQ(mm.area_ratio_min, rmin);
    EXPECT_DOUBLE_EQ(mm.area_ratio_max, rmax);
    EXPECT_DOUBLE_EQ(mm.area_ratio_outside, outside / 8.0);
}

TEST(MetricsTest, collapsed_triangle_gives_finite_distortion) {
    Mesh m = octahedron();
    std::vector<double> sphere = m.vertices;
    // Collapse vertex 4 onto vertex 0: two triangles get E_t = 0.
    for (size_t c = 0; c < 3; ++c) sphere[3 * 4 + c] = sphere[c];
    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, sphere);
    EXPECT_TRUE(std::isfinite(mm.area_distortion));
    EXPECT_TRUE(std::isfinite(mm.length_distortion));
    EXPECT_GT(mm.area_distortion, 100.0);  // |ln 1e-300| weighted by 2/8
    EXPECT_GE(mm.flips, 2);
}

TEST(MetricsTest, box_volume_is_exact) {
    const Mesh m = box({1.0, -2.0, 3.0}, {3.0, 1.0, 8.0});
    EXPECT_NEAR(mesh_volume(m.vertices, m.triangles), 2.0 * 3.0 * 5.0, 1e-12);
    // outward orientation: the box's own map onto the sphere (normalized about its centre)
    std::vector<double> sphere = m.vertices;
    const double centre[3] = {2.0, -0.5, 5.5};
    for (size_t i = 0; i < 8; ++i) {
        double r = 0.0;
        for (size_t c = 0; c < 3; ++c) {
            sphere[3 * i + c] -= centre[c];
            r += sphere[3 * i + c] * sphere[3 * i + c];
        }
        for (size_t c = 0; c < 3; ++c) sphere[3 * i + c] /= std::sqrt(r);
    }
    const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, sphere);
    EXPECT_EQ(mm.flips, 0);
    EXPECT_NEAR(mm.spherical_area_sum, 4.0 * kPi, 1e-12);
    EXPECT_NEAR(mm.surface_area, 2.0 * (6.0 + 10.0 + 15.0), 1e-12);
    // icosphere: volume approaches 4π/3 from below
    const Mesh s = icosphere(4);
    const double v = mesh_volume(s.vertices, s.triangles);
    EXPECT_LT(v, 4.0 * kPi / 3.0);
    EXPECT_GT(v, 0.99 * 4.0 * kPi / 3.0);
}

TEST(MetricsTest, reconstruction_of_a_sphere) {
    const Mesh m = icosphere(3);
    const double radius = 7.5;
    std::vector<double> vertices = m.vertices;
    for (double& x : vertices) x *= radius;
    constexpr int32_t L = 4;
    std::vector<double> coef(static_cast<size_t>(sh_count(L)) * 3, 0.0);
    const double s = radius * std::sqrt(4.0 * kPi / 3.0);
    coef[3 * sh_index(1, 1) + 0] = s;   // x = R·√(4π/3)·Y_11
    coef[3 * sh_index(1, -1) + 1] = s;  // y
    coef[3 * sh_index(1, 0) + 2] = s;   // z
    const double volume = mesh_volume(vertices, m.triangles);
    const engine::ReconstructionError e = reconstruction_error(
        vertices, m.triangles, m.vertices, coef, L, L, 0.5, volume);
    EXPECT_EQ(e.degree, L);
    EXPECT_LT(e.rms, 1e-13);
    EXPECT_LT(e.max, 1e-13);
    EXPECT_NEAR(e.volume, volume, 1e-10);
    EXPECT_NEAR(e.volume_rel_error, 0.0, 1e-13);

    // A translation by t through a00 (Y_00 = 1/√(4π)): error |t| everywhere, same volume.
    const double t[3] = {0.3, -0.4, 1.2};  // |t| = 1.3
    for (size_t c = 0; c < 3; ++c) coef[c] = t[c] * std::sqrt(4.0 * kPi);
    const engine::ReconstructionError moved = reconstruction_error(
        vertices, m.triangles, m.vertices, coef, L, 1, 0.5, 2.0 * volume);
    EXPECT_EQ(moved.degree, 1);
    EXPECT_NEAR(moved.rms, 1.3, 1e-12);
    EXPECT_NEAR(moved.max, 1.3, 1e-12);
    EXPECT_NEAR(moved.rms_voxels, 2.6, 1e-12);
    EXPECT_NEAR(moved.max_voxels, 2.6, 1e-12);
    EXPECT_NEAR(moved.volume, volume, 1e-9);
    EXPECT_NEAR(moved.volume_rel_error, -0.5, 1e-12);
    // Truncation at degree 0 keeps only the translation: error = distance to the centre t.
    const engine::ReconstructionError zero = reconstruction_error(
        vertices, m.triangles, m.vertices, coef, L, 0, 1.0, volume);
    EXPECT_NEAR(zero.volume, 0.0, 1e-12);
    EXPECT_GT(zero.rms, radius - 1.3);
}

TEST(MetricsTest, rejects_bad_input) {
    const Mesh m = octahedron();
    std::vector<int32_t> bad = m.triangles;
    bad[4] = 99;
    EXPECT_THROW((void)compute_map_metrics(m.vertices, bad, m.vertices), engine::InvalidInput);
    const std::vector<double> short_sphere(m.vertices.begin(), m.vertices.end() - 3);
    EXPECT_THROW((void)compute_map_metrics(m.vertices, m.triangles, short_sphere),
                 engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
