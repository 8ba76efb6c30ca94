#include "stages/clusters.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "engine/config.h"
#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/phantoms.h"
#include "stages/metrics.h"
#include "stages/optimize.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"
#include "tests/test_meshes.h"

using namespace voxsphere;

namespace {

/// ∫₀^π cos^(2n)(r/2) dr by the trapezoid rule (the expectation behind uniform_edge_length).
double nearest_neighbour_integral(int64_t vertices) {
    const double n = static_cast<double>(vertices - 1);
    constexpr int kSteps = 200000;
    const double h = std::numbers::pi / kSteps;
    double s = 0.5;  // f(0) = 1, f(π) = 0
    for (int i = 1; i < kSteps; ++i) s += std::pow(std::cos(0.5 * i * h), 2.0 * n);
    return s * h;
}

double angle_between(const double* a, const double* b) {
    return std::acos(std::clamp(a[0] * b[0] + a[1] * b[1] + a[2] * b[2], -1.0, 1.0));
}

}  // namespace

TEST(ClustersTest, uniform_edge_length_is_the_expected_nearest_neighbour_distance) {
    EXPECT_NEAR(stages::uniform_edge_length(2), std::numbers::pi / 2, 1e-12);  // two points
    for (const int64_t v : {10, 1000, 100000}) {
        SCOPED_TRACE(v);
        EXPECT_NEAR(stages::uniform_edge_length(v) / nearest_neighbour_integral(v), 1.0, 1e-6);
        EXPECT_NEAR(stages::uniform_edge_length(v) * std::sqrt(static_cast<double>(v - 1)) /
                        std::sqrt(M_PI),
                    1.0,
                    1.0 / static_cast<double>(v - 1));  // Wallis: √(π/n)(1 − 1/8n + …)
        for (const double p : {0.01, 0.1}) {
            const double r = stages::cluster_edge_length(v, p);
            EXPECT_NEAR(1.0 - std::pow(std::cos(r / 2), 2.0 * static_cast<double>(v - 1)), p, 1e-9);
            EXPECT_LT(r, stages::uniform_edge_length(v));
        }
    }
    EXPECT_THROW((void)stages::uniform_edge_length(1), engine::InvalidInput);
    EXPECT_THROW((void)stages::cluster_edge_length(100, 0.0), engine::InvalidInput);
}

TEST(ClustersTest, planted_cluster_is_detected_exactly_and_resolved_without_flips) {
    const auto mesh = test::icosphere(4);  // 2562 vertices, a uniform map
    const auto n = static_cast<int32_t>(mesh.vertices.size() / 3);
    const auto graph = engine::adjacency_from_triangles(mesh.triangles, n);
    std::vector<double> map = mesh.vertices;
    // Contract the geodesic disk of radius 0.3 around c towards c by 1e-5.
    const double c[3] = {0.6, 0.0, 0.8};
    std::vector<uint8_t> planted(static_cast<size_t>(n), 0);
    for (int32_t v = 0; v < n; ++v) {
        double* u = &map[3 * v];
        if (angle_between(u, c) >= 0.3) continue;
        planted[v] = 1;
        double w[3], len = 0.0;
        for (int d = 0; d < 3; ++d) {
            w[d] = c[d] + 1e-5 * (u[d] - c[d]);
            len += w[d] * w[d];
        }
        for (int d = 0; d < 3; ++d) u[d] = w[d] / std::sqrt(len);
    }
    ASSERT_EQ(stages::count_flips(map, mesh.triangles), 0);
    const auto before = stages::compute_map_metrics(mesh.vertices, mesh.triangles, map);
    ASSERT_LT(before.area_ratio_min, 1e-8);

    const double edge = stages::cluster_edge_length(n, 0.01);
    const auto found = stages::detect_clusters(graph, map, edge, 4);
    ASSERT_EQ(found.sizes.size(), 1u);
    int32_t planted_count = 0;
    for (int32_t v = 0; v < n; ++v) {
        planted_count += planted[v];
        EXPECT_EQ(found.label[v], planted[v] ? 0 : -1) << v;
    }
    EXPECT_EQ(found.sizes[0], planted_count);
    // Nothing on the unperturbed icosphere.
    EXPECT_TRUE(stages::detect_clusters(graph, mesh.vertices, edge, 4).sizes.empty());

    const auto report = stages::resolve_clusters(graph, mesh.vertices, mesh.triangles, map);
    EXPECT_EQ(report.clusters, 1);
    ASSERT_EQ(report.sizes.size(), 1u);
    EXPECT_EQ(report.sizes[0], planted_count);
    EXPECT_GE(report.transforms, 1);
    EXPECT_EQ(report.flips_after, 0);
    EXPECT_EQ(stages::count_flips(map, mesh.triangles), 0);
    EXPECT_EQ(report.clusters_after, 0);
    EXPECT_GT(report.area_ratio_min_after, 1e4 * report.area_ratio_min_before);
    const auto after = stages::compute_map_metrics(mesh.vertices, mesh.triangles, map);
    EXPECT_NEAR(after.spherical_area_sum, 4 * M_PI, 1e-9);
}

TEST(ClustersTest, transform_is_a_bijection_of_the_sphere) {
    // T_v⁻¹(y) = v + t·y with t > 0 and ‖v + t·y‖ = 1: t = −v·y + √((v·y)² + 1 − ‖v‖²).
    const auto mesh = test::icosphere(3);
    for (const double a : {0.3, 0.9, 0.999}) {
        SCOPED_TRACE(a);
        std::vector<double> map = mesh.vertices;
        const double v[3] = {0.0, a * 0.6, a * 0.8};
        stages::transform_sphere(map, v);
        for (size_t i = 0; i < map.size(); i += 3) {
            const double* y = &map[i];
            EXPECT_NEAR(std::hypot(y[0], y[1], y[2]), 1.0, 1e-14);
            const double vy = v[0] * y[0] + v[1] * y[1] + v[2] * y[2];
            const double t = -vy + std::sqrt(vy * vy + 1.0 - a * a);
            for (int d = 0; d < 3; ++d) EXPECT_NEAR(v[d] + t * y[d], mesh.vertices[i + d], 1e-12);
        }
        // Geodesic triangles keep their orientation while v stays inside every face plane of
        // the (Delaunay) icosphere polyhedron: at 0.3 and 0.9, not at 0.999.
        const int64_t flips = stages::count_flips(map, mesh.triangles);
        if (a < 0.95) {
            EXPECT_EQ(flips, 0);
            const auto m = stages::compute_map_metrics(mesh.vertices, mesh.triangles, map);
            EXPECT_NEAR(m.spherical_area_sum, 4 * M_PI, 1e-9);
        } else {
            EXPECT_GT(flips, 0);
        }
    }
}

TEST(ClustersTest, protrusions_clusters_are_found_and_transformed_within_the_embedding) {
    // The four-protrusion phantom's harmonic map has area ratios down to ~1e-14 (Fig. 3.3c): two
    // exponential clusters of 281 vertices at the tips of the protrusions along x. Paper II's
    // global T_v can magnify them only as far as v stays inside the map's polyhedron (beyond,
    // the large triangles around the funnel whose circumcircles hold the cluster flip), which
    // gains ~10× here (README); the 10⁴ of issue #4 is Paper III's job.
    const auto h = voxsphere::testing::map_record("protrusions", "harmonic", false);
    ASSERT_TRUE(h.failed_stage.empty()) << h.reason;
    ASSERT_LT(h.metrics.area_ratio_min, 1e-6);

    const auto r = voxsphere::testing::map_record("protrusions", "cluster_resolve", false);
    ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
    const auto& c = r.clusters;
    EXPECT_TRUE(c.ran);
    EXPECT_EQ(r.method, "cluster_resolve");
    EXPECT_EQ(c.clusters, 2);
    ASSERT_EQ(c.sizes.size(), 2u);
    EXPECT_EQ(c.sizes[0], 281);
    EXPECT_GT(c.transforms, 0);
    EXPECT_EQ(c.rejected, 0);  // a is chosen inside the polyhedron: no trial flips
    // The stopping rule ended the rounds (measured 4 of max_rounds 100: the first gains 9.1×,
    // the re-detected clusters of 261 and 237 vertices after it gain nothing on the global min).
    EXPECT_LT(c.rounds, engine::Config{}.clusters.max_rounds);
    EXPECT_EQ(c.flips_after, 0);
    EXPECT_EQ(r.metrics.flips, 0);
    EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
    EXPECT_NEAR(c.area_ratio_min_before, h.metrics.area_ratio_min, 1e-12);
    EXPECT_GE(c.area_ratio_min_after, 5.0 * c.area_ratio_min_before)  // measured 9.1×
        << c.area_ratio_min_before << " -> " << c.area_ratio_min_after;
}
