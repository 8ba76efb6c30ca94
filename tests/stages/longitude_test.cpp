#include "stages/longitude.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "stages/latitude.h"
#include "tests/test_meshes.h"

namespace voxsphere::stages {
namespace {

constexpr double kPi = std::numbers::pi;

struct SphereMap {
    engine::Adjacency graph;
    LatitudeResult latitude;
    LongitudeResult longitude;
    std::vector<double> u;  // #V×3
};

SphereMap map_mesh(const test::TriMesh& mesh, int32_t north, int32_t south,
                   const HarmonicOptions& options = {}) {
    SphereMap m;
    m.graph = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    m.latitude = solve_latitude(m.graph, north, south, options);
    m.longitude = solve_longitude(m.graph, m.latitude.theta, north, south, options);
    m.u = spherical_to_cartesian(m.latitude.theta, m.longitude.phi);
    return m;
}

double det3(const double* a, const double* b, const double* c) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

// Flips (det ≤ 0) and Σ of Van Oosterom–Strackee areas over the outward triangles.
std::pair<int64_t, double> flips_and_area(const std::vector<double>& u,
                                          const std::vector<int32_t>& triangles) {
    int64_t flips = 0;
    double area = 0.0;
    for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
        const double* a = &u[3 * static_cast<size_t>(triangles[t])];
        const double* b = &u[3 * static_cast<size_t>(triangles[t + 1])];
        const double* c = &u[3 * static_cast<size_t>(triangles[t + 2])];
        const double det = det3(a, b, c);
        if (det <= 0.0) ++flips;
        auto dot = [](const double* p, const double* q) {
            return p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
        };
        area += 2.0 * std::atan2(std::abs(det), 1.0 + dot(a, b) + dot(b, c) + dot(c, a));
    }
    return {flips, area};
}

// φ difference across an edge, wrapped into (−π, π].
double wrapped(double d) {
    while (d > kPi) d -= 2 * kPi;
    while (d <= -kPi) d += 2 * kPi;
    return d;
}

TEST(LongitudeTest, icospheres_harmonic_orientation_preserving_full_area) {
    for (const int32_t level : {1, 2, 3, 4}) {
        const auto mesh = test::icosphere(level);
        const int32_t north = 0, south = 11;  // +z, −z
        const auto m = map_mesh(mesh, north, south);
        const auto& phi = m.longitude.phi;
        const auto& line = m.longitude.date_line;
        EXPECT_TRUE(m.longitude.report.converged);
        EXPECT_EQ(m.longitude.report.solver, "cholesky");

        // Date line: north → south, θ strictly increasing, consecutive vertices adjacent.
        ASSERT_GE(line.size(), 3u);
        EXPECT_EQ(line.front(), north);
        EXPECT_EQ(line.back(), south);
        for (size_t i = 0; i + 1 < line.size(); ++i) {
            EXPECT_LT(m.latitude.theta[line[i]], m.latitude.theta[line[i + 1]]);
            const auto ring = m.graph.of(line[i]);
            EXPECT_NE(std::find(ring.begin(), ring.end(), line[i + 1]), ring.end());
        }
        EXPECT_EQ(phi[line[1]], 0.0);
        EXPECT_EQ(phi[north], 0.0);
        EXPECT_EQ(phi[south], 0.0);

        std::vector<uint8_t> near_pole(phi.size(), 0);
        near_pole[north] = near_pole[south] = 1;
        for (const int32_t p : {north, south})
            for (const int32_t u : m.graph.of(p)) near_pole[u] = 1;
        int32_t checked = 0;
        for (int32_t v = 0; v < m.graph.vertex_count(); ++v) {
            EXPECT_GE(phi[v], 0.0);
            EXPECT_LT(phi[v], 2 * kPi);
            if (near_pole[v]) continue;
            // Harmonic with the 2π jump: the wrapped differences to the neighbours sum to 0.
            // This holds off the date line and on it (except d2, the boundary condition).
            if (v == line[1]) continue;
            double sum = 0.0;
            for (const int32_t u : m.graph.of(v)) sum += wrapped(phi[u] - phi[v]);
            EXPECT_NEAR(sum, 0.0, 1e-10) << "level " << level << " vertex " << v;
            ++checked;
        }
        EXPECT_GT(checked, m.graph.vertex_count() / 2);

        const auto [flips, area] = flips_and_area(m.u, mesh.triangles);
        EXPECT_EQ(flips, 0) << "level " << level;
        EXPECT_NEAR(area, 4 * kPi, 1e-9) << "level " << level;
    }
}

TEST(LongitudeTest, longitude_increases_eastward) {
    // Right-handed convention: with north at +z, φ grows counter-clockwise seen from +z,
    // like atan2(y, x) of the icosphere's own vertices (up to the date-line offset).
    const auto mesh = test::icosphere(3);
    const auto m = map_mesh(mesh, 0, 11);
    const auto& phi = m.longitude.phi;
    const double* p0 = &mesh.vertices[3 * static_cast<size_t>(m.longitude.date_line[1])];
    const double offset = std::atan2(p0[1], p0[0]);
    double worst = 0.0;
    for (int32_t v = 0; v < mesh.vertex_count(); ++v) {
        const double* p = &mesh.vertices[3 * static_cast<size_t>(v)];
        if (std::hypot(p[0], p[1]) < 0.5) continue;  // away from the poles
        worst = std::max(worst, std::abs(wrapped(phi[v] - (std::atan2(p[1], p[0]) - offset))));
    }
    // The harmonic longitude of the icosphere is close to the true one (not equal: the mesh is
    // not rotationally symmetric), and certainly not its mirror image.
    EXPECT_LT(worst, 0.2);
}

TEST(LongitudeTest, elongated_capsule_has_no_flips) {
    for (const int32_t rings : {10, 40, 80}) {
        const auto mesh = test::capsule(rings, 12, 0.5);
        const auto m = map_mesh(mesh, 0, 1);
        const auto [flips, area] = flips_and_area(m.u, mesh.triangles);
        EXPECT_EQ(flips, 0) << "rings " << rings;
        EXPECT_NEAR(area, 4 * kPi, 1e-9) << "rings " << rings;
    }
}

TEST(LongitudeTest, cg_gives_the_same_map_on_a_small_sphere) {
    HarmonicOptions cg;
    cg.solver = LinearSolver::cg;
    const auto mesh = test::icosphere(3);
    const auto a = map_mesh(mesh, 0, 11);
    // Same θ for both: the icosphere's 5-fold symmetry makes the date line's first step a tie
    // that rounding decides, so a CG latitude may start the date line elsewhere.
    const auto b = solve_longitude(a.graph, a.latitude.theta, 0, 11, cg);
    EXPECT_EQ(b.report.solver, "cg");
    EXPECT_TRUE(b.report.converged);
    EXPECT_EQ(b.date_line, a.longitude.date_line);
    for (size_t v = 0; v < a.longitude.phi.size(); ++v)
        EXPECT_NEAR(wrapped(a.longitude.phi[v] - b.phi[v]), 0.0, 1e-8);
    const auto u = spherical_to_cartesian(a.latitude.theta, b.phi);
    EXPECT_EQ(flips_and_area(u, mesh.triangles).first, 0);
}

TEST(LongitudeTest, no_increasing_date_line_throws) {
    const auto mesh = test::icosphere(1);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    std::vector<double> theta(static_cast<size_t>(mesh.vertex_count()), 0.0);
    theta[11] = kPi;  // flat everywhere else: no strictly increasing step out of the north pole
    EXPECT_THROW((void)solve_longitude(g, theta, 0, 11), engine::NumericalError);
    EXPECT_THROW((void)solve_longitude(g, std::vector<double>(3, 0.0), 0, 11),
                 engine::InvalidInput);
}

TEST(LongitudeTest, spherical_to_cartesian_is_documented_formula) {
    const std::vector<double> theta{0.0, kPi / 2, kPi / 2, kPi, 1.0};
    const std::vector<double> phi{0.0, 0.0, kPi / 2, 0.0, 2.0};
    const auto u = spherical_to_cartesian(theta, phi);
    const std::vector<double> expected{0, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0, -1,
                                       std::sin(1.0) * std::cos(2.0),
                                       std::sin(1.0) * std::sin(2.0), std::cos(1.0)};
    ASSERT_EQ(u.size(), expected.size());
    for (size_t i = 0; i < u.size(); ++i) EXPECT_NEAR(u[i], expected[i], 1e-15);
    EXPECT_THROW((void)spherical_to_cartesian(theta, std::vector<double>(2)),
                 engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
