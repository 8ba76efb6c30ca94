#include "stages/convex.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "engine/config.h"
#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/phantoms.h"
#include "stages/harmonic.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"
#include "tests/test_meshes.h"

using namespace voxsphere;

namespace {

stages::HarmonicOptions krylov() {
    stages::HarmonicOptions o;
    o.tolerance = 1e-13;
    return o;
}

/// Random positive weights w_vu ≠ w_uv in [0.01, 1), one per adjacency entry of `g`.
std::vector<double> random_weights(const engine::Adjacency& g, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> d(0.01, 1.0);
    std::vector<double> w(g.neighbors.size());
    for (double& x : w) x = d(rng);
    return w;
}

}  // namespace

TEST(ConvexTest, uniform_weights_reproduce_the_harmonic_maps) {
    const auto mesh = test::icosphere(3);
    const auto n = static_cast<int32_t>(mesh.vertices.size() / 3);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, n);
    const std::vector<double> ones(g.neighbors.size(), 1.0);
    const auto a = stages::solve_latitude(g, 0, 11);
    const auto b = stages::solve_latitude(g, 0, 11, krylov(), ones);
    for (int32_t v = 0; v < n; ++v) EXPECT_NEAR(a.theta[v], b.theta[v], 1e-10) << v;
    const auto la = stages::solve_longitude(g, a.theta, 0, 11);
    const auto lb = stages::solve_longitude(g, a.theta, 0, 11, krylov(), ones);
    for (int32_t v = 0; v < n; ++v) {
        const double d = std::abs(la.phi[v] - lb.phi[v]);
        EXPECT_LT(std::min(d, 2 * M_PI - d), 1e-9) << v;
    }
    EXPECT_TRUE(lb.report.converged);
    EXPECT_EQ(lb.report.solver, "bicgstab_ilut");
}

TEST(ConvexTest, non_symmetric_weights_keep_the_maximum_principle) {
    // Random positive w_vu ≠ w_uv: every free value is a convex combination of its neighbours,
    // so it lies between the fixed values (0 and π) and each free vertex is within its
    // neighbours' range.
    const auto mesh = test::icosphere(3);
    const auto n = static_cast<int32_t>(mesh.vertices.size() / 3);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, n);
    const std::vector<double> w = random_weights(g, 7);
    const std::array<int32_t, 2> fixed{0, 11};
    const std::array<double, 2> values{0.0, std::numbers::pi};
    engine::SolveReport report;
    const auto f = stages::solve_convex_system(g, w, fixed, values, {}, {}, krylov(), &report);
    EXPECT_TRUE(report.converged);
    EXPECT_LT(report.residual, 1e-10);
    for (int32_t v = 0; v < n; ++v) {
        EXPECT_GE(f[v], 0.0);
        EXPECT_LE(f[v], std::numbers::pi);
        if (v == 0 || v == 11) continue;
        double lo = 1e300, hi = -1e300, sum = 0.0, wsum = 0.0;
        for (int32_t k = g.offsets[v]; k < g.offsets[v + 1]; ++k) {
            lo = std::min(lo, f[g.neighbors[k]]);
            hi = std::max(hi, f[g.neighbors[k]]);
            sum += w[k] * f[g.neighbors[k]];
            wsum += w[k];
        }
        EXPECT_GE(f[v], lo - 1e-10);
        EXPECT_LE(f[v], hi + 1e-10);
        EXPECT_NEAR(f[v], sum / wsum, 1e-9);
    }
    std::vector<double> bad = w;
    bad[3] = 0.0;
    EXPECT_THROW((void)stages::solve_convex_system(g, bad, fixed, values, {}, {}, krylov()),
                 engine::InvalidInput);
}

TEST(ConvexTest, graph_distance_counts_edges) {
    const auto mesh = test::octahedron();
    const auto g = engine::adjacency_from_triangles(mesh.triangles, 6);
    const auto d = engine::graph_distance(g, 0);
    EXPECT_EQ(d[0], 0);
    EXPECT_EQ(*std::max_element(d.begin(), d.end()), 2);
    EXPECT_EQ(std::count(d.begin(), d.end(), 1), 4);
}

TEST(ConvexTest, objects_without_dead_ends_have_no_regions) {
    // The 6×6×60 bar too: with the poles at its ends it has no dead end (harmonic min r 0.081).
    // Without regions the weights are uniform: the harmonic map, unless the max-min relaxation
    // (relax.*) takes a map below relax.trigger (cube_concavity: 6.2e-3), which may only raise
    // its min ratio and add no flip.
    engine::Config plain;
    plain.relax.enabled = false;
    for (const char* id : {"ellipsoid", "cube_concavity", "bar"}) {
        SCOPED_TRACE(id);
        const auto c = voxsphere::testing::map_record(id, "convex", false, plain);
        ASSERT_TRUE(c.failed_stage.empty()) << c.reason;
        EXPECT_EQ(c.clusters.clusters, 0);
        const auto h = voxsphere::testing::map_record(id, "harmonic", false);
        EXPECT_NEAR(c.metrics.area_ratio_min, h.metrics.area_ratio_min,
                    1e-6 * h.metrics.area_ratio_min);
        const auto t = voxsphere::testing::map_record(id, "convex", false);
        EXPECT_EQ(t.clusters.clusters, 0);
        EXPECT_EQ(t.metrics.flips, 0);
        EXPECT_GE(t.metrics.area_ratio_min, (1.0 - 1e-6) * h.metrics.area_ratio_min);
        EXPECT_EQ(t.clusters.resolved, 0);
        if (h.metrics.area_ratio_min >= plain.relax.trigger) {
            EXPECT_EQ(t.clusters.relaxed, 0);
        }
    }
}

TEST(ConvexTest, protrusion_regions_are_found_and_their_cluster_is_reduced) {
    // The two protrusions along x without a pole are dead ends (~281 vertices each are in
    // Paper II's clusters); the weights lift the map's min area ratio from ~6e-15 by > 10⁴
    // (measured 1.1×10⁵ with η = β = 0.3) and the map stays an embedding.
    const auto h = voxsphere::testing::map_record("protrusions", "harmonic", false);
    const auto c = voxsphere::testing::map_record("protrusions", "convex", false);
    ASSERT_TRUE(c.failed_stage.empty()) << c.reason;
    EXPECT_EQ(c.method, "convex");
    ASSERT_EQ(c.clusters.clusters, 2);
    for (const int32_t s : c.clusters.sizes) {
        EXPECT_GT(s, 250);
        EXPECT_LT(s, 400);
    }
    EXPECT_EQ(c.metrics.flips, 0);
    EXPECT_NEAR(c.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
    EXPECT_NEAR(c.clusters.area_ratio_min_before, h.metrics.area_ratio_min, 1e-20);
    EXPECT_GE(c.metrics.area_ratio_min, 1e4 * h.metrics.area_ratio_min)
        << h.metrics.area_ratio_min << " -> " << c.metrics.area_ratio_min;
    EXPECT_DOUBLE_EQ(c.clusters.area_ratio_min_after, c.metrics.area_ratio_min);
    // Without the symmetry search the regions are the pre-detected branches (smaller or equal).
    engine::Config config;
    config.param.method = "convex";
    config.convex.symmetry = false;
    config.optimize.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    engine::ObjectRecord b;
    stages::run_pipeline(engine::demo_phantom("protrusions").image, 0, config, b);
    ASSERT_EQ(b.clusters.sizes.size(), c.clusters.sizes.size());
    for (size_t k = 0; k < b.clusters.sizes.size(); ++k)
        EXPECT_LE(b.clusters.sizes[k], c.clusters.sizes[k]);

    // Then the optimizer: 0 flips, D_A ≤ 0.1.
    const auto o = voxsphere::testing::map_record("protrusions", "convex", true);
    ASSERT_TRUE(o.failed_stage.empty()) << o.reason;
    EXPECT_EQ(o.metrics.flips, 0);
    EXPECT_LE(o.metrics.area_distortion, 0.1) << o.optimize.termination;
}

TEST(ConvexTest, cheap_test_drops_dead_ends_that_do_not_shrink) {
    // bent_bar's bend is a dead end of ~130 vertices whose harmonic image is no cluster (min
    // ratio 0.065): its predicted shrink exp(−Σ 2π/m_k) is under one decade (measured 0.76)
    // while each protrusion's is ~6 decades (their harmonic min ratio is 5.6e-15).
    engine::Config config;
    config.convex.min_decades = 0.0;
    for (const char* id : {"bent_bar", "protrusions"}) {
        SCOPED_TRACE(id);
        engine::ObjectRecord r;
        config.param.method = "harmonic";
        config.optimize.enabled = false;
        config.sh.degree = 1;
        config.sh.error_degrees = {1};
        stages::run_pipeline(engine::demo_phantom(id).image, 0, config, r);
        ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
        const auto g = engine::adjacency_from_triangles(r.surface.triangles,
                                                        r.surface.vertex_count());
        stages::ConvexOptions all;
        all.min_decades = 0.0;
        const auto w = stages::convex_weights(g, r.north, r.south, all);
        ASSERT_FALSE(w.branches.empty());
        ASSERT_EQ(w.branch_decades.size(), w.branches.size());
        stages::ConvexOptions cheap;
        cheap.min_decades = 1.0;
        const auto k = stages::convex_weights(g, r.north, r.south, cheap);
        ASSERT_EQ(k.branch_decades, w.branch_decades);
        const bool bent = std::string(id) == "bent_bar";
        for (const double d : w.branch_decades) {
            if (bent) EXPECT_LT(d, 1.0);
            else EXPECT_GT(d, 3.0);
        }
        EXPECT_EQ(k.sizes.size(), bent ? 0u : w.sizes.size());
        if (bent) {
            for (const double x : k.weights) EXPECT_EQ(x, 1.0);
            for (const int32_t b : k.branch) EXPECT_EQ(b, -1);
        }
    }
}

TEST(ConvexTest, softening_a_region_moves_its_weights_to_uniform) {
    const auto r = voxsphere::testing::map_record("protrusions", "harmonic", false);
    const auto g = engine::adjacency_from_triangles(r.surface.triangles, r.surface.vertex_count());
    const auto w0 = stages::convex_weights(g, r.north, r.south);
    ASSERT_EQ(w0.sizes.size(), 2u);
    auto w = w0;
    stages::soften_region(g, w, 0, 0.5);
    for (size_t k = 0; k < w.weights.size(); ++k) {
        const auto v = static_cast<size_t>(
            std::upper_bound(g.offsets.begin(), g.offsets.end(), static_cast<int32_t>(k)) -
            g.offsets.begin() - 1);
        const double expect = w0.region[v] == 0 ? 1.0 + 0.5 * (w0.weights[k] - 1.0) : w0.weights[k];
        EXPECT_DOUBLE_EQ(w.weights[k], expect) << k;
        EXPECT_GT(w.weights[k], 0.0);
    }
    stages::soften_region(g, w, 0, 0.0);
    stages::soften_region(g, w, 1, 0.0);
    for (const double x : w.weights) EXPECT_DOUBLE_EQ(x, 1.0);
    EXPECT_THROW(stages::soften_region(g, w, 0, 1.5), engine::InvalidInput);
    // No flips on the harmonic map: no region is on one; a flipped triangle in region 1 is.
    EXPECT_TRUE(stages::regions_on_flips(w0, r.surface.triangles, r.sphere).empty());
    auto sphere = r.sphere;
    for (size_t t = 0; t < r.surface.triangles.size(); t += 3) {
        const int32_t a = r.surface.triangles[t];
        if (w0.region[a] != 1) continue;
        for (int d = 0; d < 3; ++d) sphere[3 * a + d] = -sphere[3 * a + d];  // antipode
        break;
    }
    EXPECT_EQ(stages::regions_on_flips(w0, r.surface.triangles, sphere),
              std::vector<int32_t>{1});
}

TEST(ConvexTest, flips_left_in_the_convex_map_are_re_embedded) {
    // The stress set's eight_arms (eight thin arms in one plane): its convex initial map keeps
    // the harmonic map's 30 flipped triangles (convex.reembed off); with
    // the re-embedding (stages::reembed_flips, layout weights) it is flip-free and its min area
    // ratio at least 10⁴ × the harmonic map's.
    engine::Phantom arms;
    for (auto& p : engine::stress_phantoms())
        if (p.id == "eight_arms") arms = std::move(p);
    ASSERT_EQ(arms.id, "eight_arms");
    engine::Config config;
    config.param.method = "convex";
    config.optimize.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    ASSERT_TRUE(config.convex.reembed);  // the default
    engine::ObjectRecord on;
    ASSERT_NO_THROW(stages::run_pipeline(arms.image, 0, config, on));
    const auto& c = on.clusters;
    EXPECT_GT(c.flips_before, 0);  // the harmonic map
    EXPECT_EQ(c.flips_after, 0);
    EXPECT_EQ(on.metrics.flips, 0);
    EXPECT_GT(c.reembedded, 0);
    EXPECT_GE(c.area_ratio_min_after, 1e4 * c.area_ratio_min_before)
        << c.area_ratio_min_before << " -> " << c.area_ratio_min_after;
    EXPECT_NEAR(on.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
    // θ, φ follow the re-embedded sphere map.
    const auto again = stages::spherical_to_cartesian(on.theta, on.phi);
    ASSERT_EQ(again.size(), on.sphere.size());
    for (size_t i = 0; i < again.size(); ++i) EXPECT_NEAR(again[i], on.sphere[i], 1e-12) << i;

    // The max-min relaxation (relax.*, on by default) took the re-embedded map further up, and
    // from a flip-free map adds no flip.
    engine::Config unrelaxed = config;
    unrelaxed.relax.enabled = false;
    engine::ObjectRecord u;
    ASSERT_NO_THROW(stages::run_pipeline(arms.image, 0, unrelaxed, u));
    EXPECT_EQ(u.clusters.relaxed, 0);
    EXPECT_EQ(u.clusters.flips_after, 0);
    ASSERT_LT(u.clusters.area_ratio_min_after, config.relax.trigger);
    EXPECT_GT(on.clusters.relaxed, 0);
    EXPECT_GT(on.clusters.area_ratio_min_after, u.clusters.area_ratio_min_after);
    EXPECT_DOUBLE_EQ(on.clusters.area_ratio_min_before, u.clusters.area_ratio_min_before);

    // Without the re-embedding (and without the max-min relaxation after it, which unflips
    // stars one vertex at a time) the flips stay.
    config.convex.reembed = false;
    config.relax.enabled = false;
    engine::ObjectRecord off;
    EXPECT_THROW(stages::run_pipeline(arms.image, 0, config, off), std::exception);  // flips
    EXPECT_GT(off.clusters.flips_after, 0);
    EXPECT_EQ(off.clusters.reembedded, 0);
}

