// The max-min relaxation of a sphere map's smallest area ratios (stages/relax.h).
#include "stages/relax.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "engine/config.h"
#include "engine/errors.h"
#include "io/image_io.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/reconstruct.h"
#include "tests/helpers.h"

namespace voxsphere::stages {
namespace {

/// r_t = (E_t/4π)/(A_t/A) of every triangle (signed: a flip is negative).
std::vector<double> ratios(const SphereMesh& surface, std::span<const double> sphere) {
    const auto e = spherical_areas(sphere, surface.triangles);
    const auto a = surface_areas(surface.vertices, surface.triangles);
    double total = 0.0;
    for (const double x : a) total += x;
    std::vector<double> r(a.size());
    for (size_t t = 0; t < a.size(); ++t) {
        const double* p = &sphere[3 * static_cast<size_t>(surface.triangles[3 * t])];
        const double* q = &sphere[3 * static_cast<size_t>(surface.triangles[3 * t + 1])];
        const double* s = &sphere[3 * static_cast<size_t>(surface.triangles[3 * t + 2])];
        const double det = p[0] * (q[1] * s[2] - q[2] * s[1]) - p[1] * (q[0] * s[2] - q[2] * s[0]) +
                           p[2] * (q[0] * s[1] - q[1] * s[0]);
        r[t] = (det > 0.0 ? 1.0 : -1.0) * e[t] / (4.0 * std::numbers::pi * a[t] / total);
    }
    return r;
}

double min_ratio(const SphereMesh& surface, std::span<const double> sphere) {
    const auto r = ratios(surface, sphere);
    return *std::min_element(r.begin(), r.end());
}

void set(std::vector<double>& sphere, int32_t v, std::array<double, 3> x) {
    const double l = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    for (int d = 0; d < 3; ++d) sphere[3 * static_cast<size_t>(v) + d] = x[d] / l;
}

std::array<double, 3> point(std::span<const double> sphere, int32_t v) {
    return {sphere[3 * static_cast<size_t>(v)], sphere[3 * static_cast<size_t>(v) + 1],
            sphere[3 * static_cast<size_t>(v) + 2]};
}

/// The surface is the icosphere itself, so its own vertices are a map with every r_t near 1.
SphereMesh surface(int32_t level) { return icosphere(level); }

TEST(RelaxTest, a_planted_sliver_is_opened_without_a_flip) {
    const auto s = surface(3);
    auto sphere = s.vertices;
    const double unperturbed = min_ratio(s, sphere);
    // Triangle 0's first corner moved to within 1e-4 of its opposite edge's midpoint (inside
    // the triangle's side: a sliver, no flip).
    const int32_t v = s.triangles[0], a = s.triangles[1], b = s.triangles[2];
    const auto pa = point(sphere, a), pb = point(sphere, b), pv = point(sphere, v);
    std::array<double, 3> x;
    for (int d = 0; d < 3; ++d)
        x[d] = 0.5 * (pa[d] + pb[d]) + 1e-4 * (pv[d] - 0.5 * (pa[d] + pb[d]));
    set(sphere, v, x);
    const double planted = min_ratio(s, sphere);
    ASSERT_GT(planted, 0.0);
    ASSERT_LT(planted, 1e-3);
    ASSERT_EQ(count_flips(sphere, s.triangles), 0);
    const auto report = relax_min_area_ratio(s.vertices, s.triangles, sphere);
    EXPECT_EQ(count_flips(sphere, s.triangles), 0);
    EXPECT_DOUBLE_EQ(report.ratio_before, planted);
    EXPECT_NEAR(report.ratio_after, min_ratio(s, sphere), 1e-12);
    // Back to the icosphere's own level (its star is the LP's to balance: at least as good).
    EXPECT_GT(report.ratio_after, 0.9 * unperturbed);
    EXPECT_GT(report.moves, 0);
}

TEST(RelaxTest, a_flipped_star_is_unflipped) {
    const auto s = surface(3);
    auto sphere = s.vertices;
    // Triangle 0's first corner pushed across its opposite edge: that triangle flips.
    const int32_t v = s.triangles[0], a = s.triangles[1], b = s.triangles[2];
    const auto pa = point(sphere, a), pb = point(sphere, b), pv = point(sphere, v);
    std::array<double, 3> x;
    for (int d = 0; d < 3; ++d)
        x[d] = 0.5 * (pa[d] + pb[d]) - 0.2 * (pv[d] - 0.5 * (pa[d] + pb[d]));
    set(sphere, v, x);
    ASSERT_GT(count_flips(sphere, s.triangles), 0);
    const auto report = relax_min_area_ratio(s.vertices, s.triangles, sphere);
    EXPECT_LT(report.ratio_before, 0.0);
    EXPECT_EQ(count_flips(sphere, s.triangles), 0);
    EXPECT_GT(report.ratio_after, 0.5);
}

// The LP of one vertex against a brute-force search: random stars (a ring polygon around the
// origin, the vertex's triangles (p, a_k, a_k+1), random positive targets); a grid over the
// ring's box finds no position whose smallest area/target is larger than the LP's, and the LP's
// position reaches its s.
TEST(RelaxTest, the_vertex_lp_finds_the_max_min_of_its_star) {
    std::mt19937 rng(3);
    int compared = 0;
    std::uniform_real_distribution<double> radius(0.5, 1.5), target(0.2, 1.0), jitter(-0.3, 0.3);
    for (int trial = 0; trial < 30; ++trial) {
        const int n = 3 + trial % 9;
        std::vector<std::array<double, 2>> ring(n);
        for (int k = 0; k < n; ++k) {
            const double angle = 2.0 * std::numbers::pi * (k + 0.5 + jitter(rng)) / n;
            ring[k] = {radius(rng) * std::cos(angle), radius(rng) * std::sin(angle)};
        }
        std::vector<std::array<double, 4>> rows(n);
        for (int k = 0; k < n; ++k) {
            const auto& a = ring[k];
            const auto& b = ring[(k + 1) % n];
            rows[k] = {-0.5 * (b[1] - a[1]), 0.5 * (b[0] - a[0]), 0.5 * (a[0] * b[1] - a[1] * b[0]),
                       target(rng)};
        }
        auto value = [&](double x, double y) {
            double m = 1e300;
            for (const auto& r : rows) m = std::min(m, (r[0] * x + r[1] * y + r[2]) / r[3]);
            return m;
        };
        double p1 = 0.0, p2 = 0.0, s = 0.0;
        const bool found = max_min_position(rows, p1, p2, s);
        double grid = -1e300;
        for (int i = -150; i <= 150; ++i)
            for (int j = -150; j <= 150; ++j) grid = std::max(grid, value(i / 100.0, j / 100.0));
        if (!(grid > 0.0)) continue;  // a ring whose kernel is empty: nothing to compare
        ++compared;
        ASSERT_TRUE(found) << trial;
        EXPECT_GE(s, grid - 1e-12) << trial;
        EXPECT_NEAR(value(p1, p2), s, 1e-9 * (1.0 + std::fabs(s))) << trial;
    }
    EXPECT_GE(compared, 20);
    std::vector<std::array<double, 4>> two = {{1, 0, 0, 1}, {0, 1, 0, 1}};
    double p1 = 0.0, p2 = 0.0, s = 0.0;
    EXPECT_FALSE(max_min_position(two, p1, p2, s));
}

// Random flip-free perturbations: the min ratio never falls, no flip appears, and a triangle
// none of whose corners moved keeps its exact area; 0 sweeps leave the map bitwise alone.
TEST(RelaxTest, min_ratio_never_falls_and_no_flip_appears) {
    const auto s = surface(3);
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, 0.02);
    int relaxed = 0;
    for (int trial = 0; trial < 20; ++trial) {
        auto sphere = s.vertices;
        for (size_t v = 0; v < sphere.size() / 3; ++v) {
            const auto p = point(sphere, static_cast<int32_t>(v));
            set(sphere, static_cast<int32_t>(v),
                {p[0] + noise(rng), p[1] + noise(rng), p[2] + noise(rng)});
        }
        if (count_flips(sphere, s.triangles) > 0) continue;
        auto off = sphere;
        RelaxOptions none;
        none.sweeps = 0;
        relax_min_area_ratio(s.vertices, s.triangles, off, none);
        EXPECT_EQ(off, sphere);
        const double before = min_ratio(s, sphere);
        const auto start = sphere;
        const auto report = relax_min_area_ratio(s.vertices, s.triangles, sphere);
        EXPECT_EQ(count_flips(sphere, s.triangles), 0);
        EXPECT_GE(report.ratio_after, before);
        relaxed += report.ratio_after > before ? 1 : 0;
        EXPECT_NEAR(report.ratio_after, min_ratio(s, sphere), 1e-12);
        const auto e0 = spherical_areas(start, s.triangles);
        const auto e1 = spherical_areas(sphere, s.triangles);
        for (size_t t = 0; t < e0.size(); ++t) {
            bool moved = false;
            for (int k = 0; k < 3; ++k) {
                const size_t v = static_cast<size_t>(s.triangles[3 * t + k]);
                moved = moved || start[3 * v] != sphere[3 * v] ||
                        start[3 * v + 1] != sphere[3 * v + 1] ||
                        start[3 * v + 2] != sphere[3 * v + 2];
            }
            if (!moved) {
                EXPECT_EQ(e0[t], e1[t]);
            }
        }
    }
    EXPECT_GE(relaxed, 10);  // flip-free starts whose min ratio rose
}

// The joint solve against a known max-min: on the icosahedron with equal targets, the three
// corners of one face moved away (a flip among their triangles) and solved together over every
// triangle they touch. Those triangles cover a fixed region (its boundary stays), so their
// smallest ratio is at most 1, with equality only at the regular positions.
TEST(RelaxTest, the_joint_solve_finds_the_regular_positions_of_three_corners) {
    const auto s = surface(0);
    auto sphere = s.vertices;
    const std::array<int32_t, 3> free = {s.triangles[0], s.triangles[1], s.triangles[2]};
    set(sphere, free[0], {0.3, -0.2, 1.0});
    set(sphere, free[1], {-0.5, 0.4, 0.2});
    set(sphere, free[2], {0.1, 0.9, -0.3});
    ASSERT_GT(count_flips(sphere, s.triangles), 0);
    std::vector<int32_t> touched;
    std::vector<double> target;
    for (size_t t = 0; t < s.triangles.size() / 3; ++t) {
        bool hit = false;
        for (int k = 0; k < 3; ++k)
            hit = hit || std::count(free.begin(), free.end(), s.triangles[3 * t + k]) > 0;
        if (!hit) continue;
        touched.insert(touched.end(), &s.triangles[3 * t], &s.triangles[3 * t] + 3);
        target.push_back(4.0 * std::numbers::pi / 20.0);
    }
    // Three stars of 5 triangles: the face is in all three, the 3 across its edges in two.
    ASSERT_EQ(target.size(), 10u);
    const double s_max = joint_max_min(free, touched, target, sphere);
    EXPECT_GT(s_max, 0.999);
    EXPECT_LE(s_max, 1.0 + 1e-12);
    EXPECT_EQ(count_flips(sphere, s.triangles), 0);
    for (const int32_t v : free)
        for (int d = 0; d < 3; ++d)
            EXPECT_NEAR(sphere[3 * static_cast<size_t>(v) + d],
                        s.vertices[3 * static_cast<size_t>(v) + d], 2e-3);
}

// The joint solve is scale-free: a hexagonal fan around the north pole with its ring fixed at
// radius h (gnomonic) and its centre pushed outside the ring (3 triangles flipped), targets
// 4π/1000 each, so the max-min ratio (centre at the pole) is (√3/4)h²/(4π/1000) — 3.4e-15 at
// h = 1e-8, the scale of the resolved clusters of large objects' maps (session 22: brain1
// label 7's smallest ratios 1e-16..1e-14). Session 21 suspected the barrier's absolute start
// (s = min − 0.1, μ from 0.1 to 1e-8) of failing there; it does not: the Gauss–Newton steps
// are invariant to the ratios' scale, and with s far below the ratios the barrier's centre
// still evens them out.
TEST(RelaxTest, the_joint_solve_unflips_a_fan_at_every_scale) {
    for (const double h : {0.1, 1e-4, 1e-8}) {
        SCOPED_TRACE("h = " + std::to_string(h));
        std::vector<double> sphere;
        const auto put = [&](double x, double y) {  // gnomonic (x, y) at the north pole
            const double l = std::sqrt(x * x + y * y + 1.0);
            sphere.insert(sphere.end(), {x / l, y / l, 1.0 / l});
        };
        put(1.5 * h, 0.2 * h);  // the centre, outside the ring
        for (int k = 0; k < 6; ++k)
            put(h * std::cos(k * std::numbers::pi / 3), h * std::sin(k * std::numbers::pi / 3));
        std::vector<int32_t> touched;
        for (int32_t k = 0; k < 6; ++k) touched.insert(touched.end(), {0, 1 + k, 1 + (k + 1) % 6});
        const std::vector<double> target(6, 4.0 * std::numbers::pi / 1000.0);
        ASSERT_GT(count_flips(sphere, touched), 0);
        const std::vector<int32_t> free = {0};
        const double s_max = joint_max_min(free, touched, target, sphere);
        const double best = std::sqrt(3.0) / 4.0 * h * h / target[0];
        EXPECT_EQ(count_flips(sphere, touched), 0);
        EXPECT_GT(s_max, 0.99 * best);
        EXPECT_LT(std::hypot(sphere[0], sphere[1]), 1e-2 * h);  // the centre at the pole
    }
}

// Two vertices two edges apart on a coarse icosphere swapped: 4 triangles flip, and the
// single-vertex moves leave them (each vertex would have to pass through the other's ring). The
// joint move of the flips' corners undoes it: 0 flips, the ratios back near the icosphere's.
TEST(RelaxTest, a_swap_that_single_vertex_moves_cannot_undo_is_undone_jointly) {
    const auto s = surface(1);
    const auto nv = static_cast<int32_t>(s.vertices.size() / 3);
    std::vector<std::vector<int32_t>> ring(static_cast<size_t>(nv));
    for (size_t t = 0; t < s.triangles.size() / 3; ++t)
        for (int k = 0; k < 3; ++k)
            ring[s.triangles[3 * t + k]].push_back(s.triangles[3 * t + (k + 1) % 3]);
    int swapped = 0;
    for (int32_t a = 0; a < 12; ++a) {  // the icosahedron's vertices (degree 5)
        const auto& ra = ring[a];
        int32_t b = -1;  // the first neighbour of a neighbour that is neither a nor next to a
        for (const int32_t c : ring[ra[0]])
            if (b < 0 && c != a && std::count(ra.begin(), ra.end(), c) == 0) b = c;
        ASSERT_GE(b, 0);
        auto sphere = s.vertices;
        const auto pa = point(sphere, a);
        set(sphere, a, point(sphere, b));
        set(sphere, b, pa);
        ASSERT_EQ(count_flips(sphere, s.triangles), 4);
        auto single = sphere;
        RelaxOptions alone;
        alone.joint_vertices = 0;
        const auto r0 = relax_min_area_ratio(s.vertices, s.triangles, single, alone);
        EXPECT_EQ(count_flips(single, s.triangles), 4) << "single-vertex moves undid swap " << a;
        EXPECT_EQ(r0.joint_moves, 0);
        const auto report = relax_min_area_ratio(s.vertices, s.triangles, sphere);
        EXPECT_EQ(count_flips(sphere, s.triangles), 0) << a;
        EXPECT_EQ(report.joint_moves, 1) << a;
        EXPECT_GT(report.ratio_after, 0.99 * min_ratio(s, s.vertices)) << a;
        EXPECT_NEAR(report.ratio_after, min_ratio(s, sphere), 1e-12);
        ++swapped;
    }
    EXPECT_EQ(swapped, 12);
}

// Where the joint move matters (issue #4): inia19-NeuroMaps label 87 (202 vertices), whose
// Paper III map kept 1 flipped triangle after the sweeps and Paper II's 2 (one corner's ring
// with an empty kernel, the others' stars beyond their hemisphere). With the joint moves both
// maps are flip-free at a min area ratio over 10⁴ times the harmonic map's (the criterion's
// first half; the optimizer's half is in clusters_shared_data_slow_test).
TEST(RelaxTest, joint_moves_unflip_the_coarse_inia19_label_87) {
    const auto path =
        voxsphere::testing::shared_data("debian-mricron-data/inia19-NeuroMaps.nii.gz");
    if (path.empty()) GTEST_SKIP() << "../shared/data absent";
    const auto image = io::read_label_image(path);
    for (const char* method : {"convex", "cluster_resolve"}) {
        for (const int32_t joint : {0, 24}) {
            engine::Config config;
            config.param.method = method;
            config.optimize.enabled = false;
            config.relax.joint_vertices = joint;
            config.sh.degree = 1;
            config.sh.error_degrees = {1};
            config.descriptors.enabled = false;
            engine::ObjectRecord r;
            try {
                run_pipeline(image, 87, config, r);
            } catch (const std::exception&) {  // the metrics stage refuses a map with flips
            }
            const auto& c = r.clusters;
            SCOPED_TRACE(std::string(method) + " joint_vertices " + std::to_string(joint));
            ASSERT_EQ(r.surface.vertex_count(), 202);
            if (joint == 0) {
                EXPECT_GT(c.flips_after, 0);
                continue;
            }
            EXPECT_EQ(c.flips_after, 0);
            EXPECT_EQ(count_flips(r.sphere, r.surface.triangles), 0);
            EXPECT_GE(c.area_ratio_min_after, 1e4 * c.area_ratio_min_before);
        }
    }
}

TEST(RelaxTest, mismatched_sizes_are_refused) {
    const auto s = surface(1);
    std::vector<double> sphere(s.vertices.size() - 3);
    EXPECT_THROW(relax_min_area_ratio(s.vertices, s.triangles, sphere), engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
