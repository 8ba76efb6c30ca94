#include "stages/latitude.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "tests/test_meshes.h"

namespace voxsphere::stages {
namespace {

constexpr double kPi = std::numbers::pi;

void check_latitude(const engine::Adjacency& g, int32_t north, int32_t south,
                    const LatitudeResult& r) {
    ASSERT_EQ(r.theta.size(), static_cast<size_t>(g.vertex_count()));
    EXPECT_EQ(r.theta[north], 0.0);
    EXPECT_EQ(r.theta[south], kPi);
    EXPECT_TRUE(r.report.converged);
    for (int32_t v = 0; v < g.vertex_count(); ++v) {
        EXPECT_GE(r.theta[v], 0.0);
        EXPECT_LE(r.theta[v], kPi);
        if (v == north || v == south) continue;
        double mean = 0.0;
        bool larger = false, smaller = false;
        for (const int32_t u : g.of(v)) {
            mean += r.theta[u];
            larger = larger || r.theta[u] > r.theta[v];
            smaller = smaller || r.theta[u] < r.theta[v];
        }
        mean /= g.degree(v);
        EXPECT_NEAR(r.theta[v], mean, 1e-12) << "vertex " << v;
        // Maximum principle: no interior extremum.
        EXPECT_TRUE(larger && smaller) << "vertex " << v;
    }
}

TEST(LatitudeTest, icospheres_are_harmonic_with_max_principle) {
    for (const int32_t level : {1, 2, 3, 4}) {
        const auto mesh = test::icosphere(level);
        const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
        // Vertex 0 is +z, vertex 11 is −z.
        const auto r = solve_latitude(g, 0, 11);
        check_latitude(g, 0, 11, r);
        EXPECT_EQ(r.report.solver, "cholesky");
        // The sphere is symmetric under z → −z: the equator vertices of the icosphere sit at
        // θ = π/2, and θ is symmetric about it (θ(v) + θ(mirror v) = π) — check via the mean.
        double sum = 0.0;
        for (const double t : r.theta) sum += t;
        EXPECT_NEAR(sum / mesh.vertex_count(), kPi / 2, 1e-12) << "level " << level;
    }
}

TEST(LatitudeTest, cg_agrees_with_cholesky) {
    const auto mesh = test::icosphere(3);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    HarmonicOptions cg;
    cg.solver = LinearSolver::cg;
    const auto a = solve_latitude(g, 0, 11);
    const auto b = solve_latitude(g, 0, 11, cg);
    EXPECT_EQ(b.report.solver, "cg");
    EXPECT_TRUE(b.report.converged);
    for (size_t v = 0; v < a.theta.size(); ++v) EXPECT_NEAR(a.theta[v], b.theta[v], 1e-9);
}

TEST(LatitudeTest, capsule_latitude_is_linear_along_the_tube) {
    // On a long tube θ grows by the same step from ring to ring (rotational symmetry makes
    // every ring a level set, and the ring equation is then a 1-D second difference).
    const int32_t rings = 30, segments = 8;
    const auto mesh = test::capsule(rings, segments);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    const auto r = solve_latitude(g, 0, 1);
    check_latitude(g, 0, 1, r);
    auto ring_theta = [&](int32_t k) { return r.theta[2 + k * segments]; };
    for (int32_t k = 0; k < rings; ++k)
        for (int32_t s = 1; s < segments; ++s)
            EXPECT_NEAR(r.theta[2 + k * segments + s], ring_theta(k), 1e-12);
    for (int32_t k = 1; k + 1 < rings; ++k)
        EXPECT_NEAR(ring_theta(k + 1) - ring_theta(k), ring_theta(k) - ring_theta(k - 1), 1e-12);
}

TEST(LatitudeTest, invalid_poles_throw) {
    const auto mesh = test::octahedron();
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    EXPECT_THROW((void)solve_latitude(g, 2, 2), engine::InvalidInput);
    EXPECT_THROW((void)solve_latitude(g, 0, 6), engine::InvalidInput);
    EXPECT_THROW((void)solve_latitude(g, -1, 3), engine::InvalidInput);
    // The octahedron: the four equator vertices sit at π/2.
    const auto r = solve_latitude(g, 4, 5);
    for (int32_t v = 0; v < 4; ++v) EXPECT_NEAR(r.theta[v], kPi / 2, 1e-14);
}

}  // namespace
}  // namespace voxsphere::stages
