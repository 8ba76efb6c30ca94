#include "stages/optimize.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "engine/config.h"
#include "engine/errors.h"
#include "engine/phantoms.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/sh_fit.h"
#include "tests/helpers.h"
#include "tests/test_meshes.h"

using namespace voxsphere;
using stages::MapEnergy;
using stages::Objective;
using stages::OptimizeOptions;

namespace {

void normalize(std::vector<double>& u) {
    for (size_t i = 0; i < u.size() / 3; ++i) {
        const double n = std::hypot(u[3 * i], u[3 * i + 1], u[3 * i + 2]);
        for (size_t k = 0; k < 3; ++k) u[3 * i + k] /= n;
    }
}

/// An icosphere surface stretched to an ellipsoid (unequal A_t and ℓ_e) and a flip-free map:
/// the unit icosphere with every vertex moved by up to `jitter` of an edge length.
struct Fixture {
    test::TriMesh mesh;
    std::vector<double> map;
};

Fixture fixture(int level, double jitter, uint64_t seed) {
    Fixture f;
    f.mesh = test::icosphere(level);
    f.map = f.mesh.vertices;
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> d(-1.0, 1.0);
    const double edge = 1.1 / (1 << level);
    for (double& v : f.map) v += jitter * edge * d(rng);
    normalize(f.map);
    for (size_t i = 0; i < f.mesh.vertices.size() / 3; ++i) {
        f.mesh.vertices[3 * i] *= 3.0;
        f.mesh.vertices[3 * i + 1] *= 1.5;
    }
    return f;
}

/// max_k |g_k − (F(x + h e_k) − F(x − h e_k))/2h| / ‖g‖_∞ over all coordinates.
double gradient_error(const MapEnergy& energy, std::vector<double> x) {
    std::vector<double> g(x.size());
    (void)energy.evaluate(x, g.data(), nullptr);
    double gmax = 0.0, err = 0.0;
    for (double v : g) gmax = std::max(gmax, std::abs(v));
    const double h = 1e-6;
    for (size_t k = 0; k < x.size(); ++k) {
        const double x0 = x[k];
        x[k] = x0 + h;
        const double fp = energy.evaluate(x, nullptr, nullptr);
        x[k] = x0 - h;
        const double fm = energy.evaluate(x, nullptr, nullptr);
        x[k] = x0;
        err = std::max(err, std::abs(g[k] - (fp - fm) / (2 * h)));
    }
    return err / gmax;
}

OptimizeOptions with(Objective objective) {
    OptimizeOptions o;
    o.objective = objective;
    o.length_weight = 0.7;
    return o;
}

}  // namespace

TEST(OptimizeTest, gradient_matches_finite_differences) {
    for (Objective obj : {Objective::area, Objective::isometric, Objective::combined}) {
        SCOPED_TRACE(stages::to_string(obj));
        for (uint64_t seed : {1u, 2u}) {
            auto f = fixture(2, 0.3, seed);
            const MapEnergy energy(f.mesh.vertices, f.mesh.triangles, with(obj));
            // Off the sphere too: F is evaluated at x/‖x‖.
            for (size_t i = 0; i < f.map.size(); i += 5) f.map[i] *= 1.3;
            EXPECT_LT(gradient_error(energy, f.map), 1e-6);
        }
    }
}

TEST(OptimizeTest, gradient_matches_near_the_poles_and_with_active_constraints) {
    // The map squeezed towards ±z (every point within ~0.05 rad of a pole for the top and bottom
    // caps): no singularity for unit-vector variables. The squeezed triangles fall below the
    // margin κ (s < 0.1) and a few moved vertices flip some, so the constraint term is exercised.
    for (Objective obj : {Objective::area, Objective::combined}) {
        SCOPED_TRACE(stages::to_string(obj));
        auto f = fixture(2, 0.0, 3);
        for (size_t i = 0; i < f.map.size() / 3; ++i) {
            f.map[3 * i] *= 0.05;
            f.map[3 * i + 1] *= 0.05;
        }
        for (size_t i = 0; i < 12; ++i) f.map[3 * i + 1] += 0.3;  // fold a few triangles
        normalize(f.map);
        const MapEnergy energy(f.mesh.vertices, f.mesh.triangles, with(obj));
        int64_t flips = 0;
        (void)energy.evaluate(f.map, nullptr, &flips);
        EXPECT_GT(flips, 0);
        EXPECT_LT(gradient_error(energy, f.map), 1e-6);
    }
}

TEST(OptimizeTest, max_feasible_step_is_the_first_flip) {
    // One triangle of an octahedron: c moves towards the edge ab, crossing it at t = 1 (the
    // straight path leaves the sphere; re-projection does not change the sign of det).
    const auto m = test::octahedron();
    std::vector<double> u = m.vertices;
    const MapEnergy energy(m.vertices, m.triangles, OptimizeOptions{});
    std::vector<double> d(u.size(), 0.0);
    const int32_t a = m.triangles[0], b = m.triangles[1], c = m.triangles[2];
    for (size_t k = 0; k < 3; ++k)
        d[3 * size_t(c) + k] = 0.5 * (u[3 * size_t(a) + k] + u[3 * size_t(b) + k]) -
                               u[3 * size_t(c) + k];
    EXPECT_NEAR(energy.max_feasible_step(u, d, 10.0), 1.0, 1e-12);
    EXPECT_DOUBLE_EQ(energy.max_feasible_step(u, d, 0.5), 0.5);  // capped: no flip before
}

TEST(OptimizeTest, flipped_triangles_are_brought_back) {
    // The harmonic map of the cube with a concavity, then vertices pushed across a neighbour
    // until ≥ 5 % of the triangles are flipped.
    engine::Config config;
    config.optimize.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    engine::ObjectRecord r;
    stages::run_pipeline(engine::demo_phantom("cube_concavity").image, 0, config, r);
    const auto& tri = r.surface.triangles;
    const auto graph_neighbour = [&](size_t v) {
        for (size_t t = 0; t < tri.size(); ++t)
            if (size_t(tri[t]) == v) return size_t(tri[t / 3 * 3 + (t + 1) % 3]);
        return v;
    };
    std::vector<double> map = r.sphere;
    std::mt19937_64 rng(7);
    std::uniform_int_distribution<size_t> pick(0, map.size() / 3 - 1);
    const auto flipped = [&] {
        return stages::compute_map_metrics(r.surface.vertices, tri, map).flips;
    };
    const int64_t want = static_cast<int64_t>(0.05 * double(tri.size() / 3));
    while (flipped() < want) {
        for (int k = 0; k < 50; ++k) {
            const size_t v = pick(rng), w = graph_neighbour(v);
            for (size_t c = 0; c < 3; ++c)  // reflect v through its neighbour w
                map[3 * v + c] = 2.0 * map[3 * w + c] - map[3 * v + c];
        }
        normalize(map);
    }
    const int64_t start_flips = flipped();
    ASSERT_GE(start_flips, want);
    OptimizeOptions o;
    o.objective = Objective::combined;
    const auto report = stages::optimize_map(r.surface.vertices, tri, map, o);
    EXPECT_EQ(report.before.flips, start_flips);
    EXPECT_GT(report.untangle_iterations, 0);
    EXPECT_EQ(report.after.flips, 0) << report.termination;
    EXPECT_EQ(flipped(), 0);
    EXPECT_NEAR(report.after.spherical_area_sum, 4 * M_PI, 1e-9);
    EXPECT_LT(report.after.area_distortion, 0.1);
}

TEST(OptimizeTest, compact_phantoms_meet_the_design_bounds) {
    // DESIGN §6/§7: 0 flips, D_A ≤ 0.05, min r ≥ 0.3, max r ≤ 3 after the default optimization.
    const engine::Config config;
    for (const char* id : {"ellipsoid", "cube_concavity"}) {
        SCOPED_TRACE(id);
        engine::ObjectRecord r;
        stages::run_pipeline(engine::demo_phantom(id).image, 0, config, r);
        ASSERT_TRUE(r.failed_stage.empty());
        const auto& m = r.metrics;
        EXPECT_TRUE(r.optimize.ran);
        EXPECT_GT(r.optimize.before.area_distortion, 0.8);  // the harmonic map (measured 0.86, 1.31)
        EXPECT_EQ(m.flips, 0);
        EXPECT_LE(m.area_distortion, 0.05);
        EXPECT_GE(m.area_ratio_min, 0.3);
        EXPECT_LE(m.area_ratio_max, 3.0);
        EXPECT_LT(m.length_distortion, r.optimize.before.length_distortion);
        EXPECT_NEAR(m.spherical_area_sum, 4 * M_PI, 1e-9);
        EXPECT_LT(r.optimize.objective_after, r.optimize.objective_before);
        // theta/phi follow the optimized map
        for (size_t i = 0; i < r.theta.size(); i += 97)
            EXPECT_NEAR(std::cos(r.theta[i]), r.sphere[3 * i + 2], 1e-12);
    }
}

namespace {

/// Largest |spherical area − 4π·surface area / A| over the caps {centroid z > c}, c = −0.8 … 0.8,
/// of the triangles' spherical areas (the map) and surface areas (the targets).
double worst_cap_error(const engine::ObjectRecord& r, std::span<const double> map) {
    const auto& tri = r.surface.triangles;
    const auto sph = stages::spherical_areas(map, tri);
    const auto surf = stages::surface_areas(r.surface.vertices, tri);
    double total = 0.0;
    for (const double a : surf) total += a;
    double worst = 0.0;
    for (double c = -0.8; c < 0.85; c += 0.2) {
        double s = 0.0, t = 0.0;
        for (size_t f = 0; f < surf.size(); ++f) {
            double z = 0.0;
            for (size_t k = 0; k < 3; ++k) z += map[3 * static_cast<size_t>(tri[3 * f + k]) + 2];
            if (z / 3.0 > c) s += sph[f], t += 4.0 * M_PI * surf[f] / total;
        }
        worst = std::max(worst, std::abs(s - t));
    }
    return worst;
}

}  // namespace

TEST(OptimizeTest, equalized_latitude_gives_every_cap_its_area) {
    // The harmonic map's latitude puts the pole caps far off their share of the sphere; the
    // equalized z gives every cap {z > c} the surface area of its triangles (up to the band of
    // triangles the cap's rim crosses), keeps the latitude order and azimuths, and no flip.
    engine::Config harmonic;
    harmonic.optimize.enabled = false;
    for (const char* id : {"ellipsoid", "cube_concavity", "bent_bar"}) {
        SCOPED_TRACE(id);
        engine::ObjectRecord r;
        stages::run_pipeline(engine::demo_phantom(id).image, 0, harmonic, r);
        ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
        std::vector<double> u = r.sphere;
        stages::equalize_latitude(r.surface.triangles,
                                  stages::surface_areas(r.surface.vertices, r.surface.triangles), u);
        const size_t n = u.size() / 3;
        std::vector<size_t> order(n);
        for (size_t i = 0; i < n; ++i) order[i] = i;
        std::stable_sort(order.begin(), order.end(),
                         [&](size_t a, size_t b) { return r.sphere[3 * a + 2] > r.sphere[3 * b + 2]; });
        for (size_t k = 1; k < n; ++k) ASSERT_GE(u[3 * order[k - 1] + 2], u[3 * order[k] + 2]) << k;
        for (size_t i = 0; i < n; ++i) {
            ASSERT_NEAR(std::hypot(u[3 * i], u[3 * i + 1], u[3 * i + 2]), 1.0, 1e-12);
            const double before = std::atan2(r.sphere[3 * i + 1], r.sphere[3 * i]);
            if (std::hypot(r.sphere[3 * i], r.sphere[3 * i + 1]) > 1e-9) {
                ASSERT_NEAR(std::atan2(u[3 * i + 1], u[3 * i]), before, 1e-9) << i;
            }
        }
        const double cap_before = worst_cap_error(r, r.sphere), cap_after = worst_cap_error(r, u);
        RecordProperty(std::string(id) + "_cap_error", std::to_string(cap_before) + " -> " + std::to_string(cap_after));
        EXPECT_LT(cap_after, 0.02) << cap_before;  // of 4π (measured 0.002–0.014, from 0.9–5.2)
        EXPECT_LT(cap_after, 0.05 * cap_before);
        const auto before = stages::compute_map_metrics(r.surface.vertices, r.surface.triangles, r.sphere);
        const auto after = stages::compute_map_metrics(r.surface.vertices, r.surface.triangles, u);
        EXPECT_EQ(after.flips, 0);
        EXPECT_LT(after.area_distortion, before.area_distortion);
        EXPECT_LT(after.area_ratio_max, before.area_ratio_max);
    }
    std::vector<double> u = {0, 0, 1, 1, 0, 0, 0, 1, 0};
    const std::vector<int32_t> tri = {0, 1, 2};
    EXPECT_THROW(stages::equalize_latitude(tri, std::vector<double>{0.0}, u), engine::InvalidInput);
    EXPECT_THROW(stages::equalize_latitude(tri, std::vector<double>{1.0, 1.0}, u), engine::InvalidInput);
}

TEST(OptimizeTest, equalized_start_needs_fewer_iterations) {
    // The voxel ellipsoid's harmonic map to D_A ≤ 0.05 with the area objective: the pole caps
    // hold the steps back without the equalized start (README "The optimizer": 21 → 4 iterations
    // at 200k vertices); here the ellipsoid phantom.
    engine::Config harmonic;
    harmonic.optimize.enabled = false;
    engine::ObjectRecord r;
    stages::run_pipeline(engine::demo_phantom("ellipsoid").image, 0, harmonic, r);
    ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
    OptimizeOptions o;
    o.target_area_distortion = 0.05;
    o.target_check_interval = 1;
    const auto run = [&](bool equalize) {
        o.equalize_latitude = equalize;
        std::vector<double> map = r.sphere;
        return stages::optimize_map(r.surface.vertices, r.surface.triangles, map, o);
    };
    const auto plain = run(false), equalized = run(true);
    EXPECT_EQ(plain.termination.find("equalized"), std::string::npos);
    EXPECT_NE(equalized.termination.find("equalized latitude: D_A"), std::string::npos)
        << equalized.termination;
    EXPECT_EQ(plain.after.flips, 0);
    EXPECT_EQ(equalized.after.flips, 0);
    EXPECT_LE(equalized.after.area_distortion, 0.05);
    // measured 6 against 11 (ellipsoid phantom, 2026-12-14)
    EXPECT_LE(3 * equalized.iterations, 2 * plain.iterations)
        << equalized.iterations << " vs " << plain.iterations;
    EXPECT_NEAR(equalized.before.area_distortion, plain.before.area_distortion, 0.0);  // the input's
}

TEST(OptimizeTest, multigrid_preconditioner_matches_the_factor) {
    // From multigrid_vertices the preconditioner is the V-cycle (stages/multigrid.h) instead of
    // the exact factor: a flip-free map within the same D_A bound in a comparable count.
    const auto f = fixture(5, 0.3, 7);
    OptimizeOptions o;
    o.target_area_distortion = 0.02;
    o.target_check_interval = 1;
    const auto run = [&](int32_t multigrid_vertices) {
        o.multigrid_vertices = multigrid_vertices;
        std::vector<double> map = f.map;
        return stages::optimize_map(f.mesh.vertices, f.mesh.triangles, map, o);
    };
    const auto factor = run(1 << 30), cycle = run(1);
    EXPECT_EQ(factor.after.flips, 0);
    EXPECT_EQ(cycle.after.flips, 0);
    EXPECT_LE(factor.after.area_distortion, 0.02);
    EXPECT_LE(cycle.after.area_distortion, 0.02);
    RecordProperty("iterations", std::to_string(factor.iterations) + " factor, " +
                                     std::to_string(cycle.iterations) + " cycle");
    EXPECT_LE(cycle.iterations, 2 * factor.iterations + 5) << factor.iterations;
}

TEST(OptimizeTest, optimized_cube_reconstructs_three_times_better) {
    // Thesis Fig. 2.4 vs 2.6: the degree-20 fit of the optimized map is far closer to the surface.
    engine::Config harmonic;
    harmonic.optimize.enabled = false;
    const engine::Config optimized;
    engine::ObjectRecord a, b;
    const auto image = engine::demo_phantom("cube_concavity").image;
    stages::run_pipeline(image, 0, harmonic, a);
    stages::run_pipeline(image, 0, optimized, b);
    ASSERT_EQ(a.reconstruction.back().degree, 20);
    ASSERT_EQ(b.reconstruction.back().degree, 20);
    const double ra = a.reconstruction.back().rms, rb = b.reconstruction.back().rms;
    EXPECT_GE(ra / rb, 3.0) << "harmonic " << ra << ", optimized " << rb;  // measured 4.1×
}

TEST(OptimizeTest, results_do_not_depend_on_the_thread_count) {
    auto f = fixture(3, 0.3, 11);
    const auto solve = [&](int threads) {
        std::vector<double> map = f.map;
        tbb::task_arena arena(threads);
        arena.execute([&] {
            OptimizeOptions o;
            o.objective = Objective::combined;
            o.max_iterations = 60;
            (void)stages::optimize_map(f.mesh.vertices, f.mesh.triangles, map, o);
        });
        return map;
    };
    const auto one = solve(1), two = solve(2);
    ASSERT_EQ(one.size(), two.size());
    for (size_t i = 0; i < one.size(); ++i) ASSERT_EQ(one[i], two[i]) << i;
}

TEST(OptimizeTest, every_variant_keeps_a_flip_free_map_flip_free) {
    // Spherical coordinates, unpreconditioned L-BFGS, Ceres and the pure isometric objective
    // must all end flip-free from a flip-free start and not increase the objective.
    const engine::ObjectRecord r = voxsphere::testing::map_record("ellipsoid", "harmonic", false);
    struct Variant {
        const char* name;
        OptimizeOptions o;
    };
    std::vector<Variant> variants;
    OptimizeOptions base;
    base.max_iterations = 300;
    variants.push_back({"spherical", base});
    variants.back().o.variables = stages::Variables::spherical;
    variants.push_back({"no preconditioner", base});
    variants.back().o.preconditioner = false;
    variants.push_back({"ceres", base});
    variants.back().o.solver = stages::Solver::ceres;
    variants.push_back({"isometric", base});
    variants.back().o.objective = Objective::isometric;
    for (const auto& v : variants) {
        SCOPED_TRACE(v.name);
        std::vector<double> map = r.sphere;
        const auto rep = stages::optimize_map(r.surface.vertices, r.surface.triangles, map, v.o);
        EXPECT_EQ(rep.before.flips, 0);
        EXPECT_EQ(rep.after.flips, 0) << rep.termination;
        EXPECT_LE(rep.objective_after, rep.objective_before);
        EXPECT_GT(rep.iterations, 0);
        if (v.o.objective == Objective::area) {
            EXPECT_LT(rep.after.area_distortion, 0.5 * rep.before.area_distortion);
        }
    }
}

TEST(OptimizeTest, free_start_opens_maps_the_flip_free_phase_crawls_on) {
    // The stress set's eight arms from Paper III's map (flip-free, D_A 2.9) and its hand from
    // Paper II's (flip-free, D_A 2.4): the flip-free phase alone crawled (D_A 2.50 and 0.639
    // after 1,500 iterations, default config, README "The optimizer", Free start; here, with
    // 500 + 300, 2.59 and 1.09); with the free start both end flip-free within the converged
    // area distortion (0.049 in 467 and 442 iterations, 2026-12-15). The 1:20 bar
    // converges before free_after and is not touched (bit-identical).
    struct Case {
        const char* id;
        const char* method;
        bool crawls;
    };
    const engine::Config defaults;
    for (const Case& c : {Case{"eight_arms", "convex", true}, Case{"hand", "cluster_resolve", true},
                          Case{"bar_1x20", "harmonic", false}}) {
        SCOPED_TRACE(c.id);
        engine::ObjectRecord r;
        engine::Config initial;
        initial.param.method = c.method;
        initial.optimize.enabled = false;
        initial.sh.degree = 1;
        initial.sh.error_degrees = {1};
        for (auto& p : engine::stress_phantoms())
            if (p.id == c.id) stages::run_pipeline(p.image, 0, initial, r);
        ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
        ASSERT_FALSE(r.sphere.empty());
        OptimizeOptions o = stages::optimize_options(defaults.optimize);
        o.time_budget = 1e9;  // iteration limits only
        o.max_iterations = 500;  // (1,000 by default: the plain runs' cost, 77 s under ASan)
        o.area_bound_iterations = 300;
        const auto run = [&](int32_t free_iterations, std::vector<double>& map) {
            o.free_iterations = free_iterations;
            map = r.sphere;
            return stages::optimize_map(r.surface.vertices, r.surface.triangles, map, o);
        };
        std::vector<double> plain_map, free_map;
        const auto plain = run(0, plain_map), free = run(100, free_map);
        std::printf("[ free     ] %s: without D_A %.3f in %d iterations, with %.3f in %d\n", c.id,
                    plain.after.area_distortion, plain.iterations, free.after.area_distortion,
                    free.iterations);
        EXPECT_EQ(plain.before.flips, 0);
        EXPECT_EQ(plain.free_iterations, 0);
        EXPECT_EQ(plain.after.flips, 0);
        EXPECT_EQ(free.after.flips, 0) << free.termination;
        EXPECT_LE(free.after.area_distortion, o.converged_area_distortion) << free.termination;
        if (c.crawls) {
            EXPECT_GT(free.free_iterations, 0) << free.termination;
            EXPECT_NE(free.termination.find("free start: "), std::string::npos);
            EXPECT_GT(plain.after.area_distortion, 2.0 * o.converged_area_distortion)
                << "the flip-free phase no longer crawls here: " << plain.termination;
            EXPECT_LT(free.iterations, plain.iterations);
        } else {
            EXPECT_EQ(free.free_iterations, 0) << free.termination;
            EXPECT_EQ(free.iterations, plain.iterations);
            EXPECT_EQ(free_map, plain_map);
        }
    }
}

TEST(OptimizeTest, stopping_rules) {
    auto f = fixture(3, 0.3, 5);
    OptimizeOptions o;
    o.max_iterations = 7;
    std::vector<double> map = f.map;
    auto rep = stages::optimize_map(f.mesh.vertices, f.mesh.triangles, map, o);
    EXPECT_EQ(rep.iterations, 7);
    EXPECT_NE(rep.termination.find("maximum iterations"), std::string::npos);
    o.max_iterations = 5000;
    o.target_area_distortion = 0.2;
    map = f.map;
    rep = stages::optimize_map(f.mesh.vertices, f.mesh.triangles, map, o);
    EXPECT_NE(rep.termination.find("target area distortion"), std::string::npos);
    EXPECT_LE(rep.after.area_distortion, 0.2);
    o.target_area_distortion = 0.0;
    o.relative_decrease = 1e-2;  // over decrease_window = 10 iterations
    map = f.map;
    rep = stages::optimize_map(f.mesh.vertices, f.mesh.triangles, map, o);
    EXPECT_NE(rep.termination.find("relative decrease"), std::string::npos) << rep.termination;
    EXPECT_LT(rep.iterations, 5000);
}

TEST(OptimizeTest, area_bound_finish_caps_the_area_distortion_of_a_length_objective) {
    // The isometric objective alone leaves the area distortion of an elongated object well above
    // 0.05; the finish continues with the area objective until D_A ≤ bound, still flip-free.
    const engine::ObjectRecord r = voxsphere::testing::map_record("bar", "harmonic", false);
    ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
    OptimizeOptions o;
    o.objective = Objective::isometric;
    o.max_iterations = 400;
    std::vector<double> plain = r.sphere;
    const auto without = stages::optimize_map(r.surface.vertices, r.surface.triangles, plain, o);
    ASSERT_EQ(without.after.flips, 0);
    EXPECT_EQ(without.area_bound_iterations, 0);
    ASSERT_GT(without.after.area_distortion, 0.1);
    o.area_bound = 0.05;
    std::vector<double> bounded = r.sphere;
    const auto with = stages::optimize_map(r.surface.vertices, r.surface.triangles, bounded, o);
    EXPECT_EQ(with.after.flips, 0) << with.termination;
    EXPECT_GT(with.area_bound_iterations, 0);
    EXPECT_LE(with.after.area_distortion, 0.05) << with.termination;
    EXPECT_NE(with.termination.find("area bound: target area distortion reached"),
              std::string::npos)
        << with.termination;
    EXPECT_NEAR(with.after.spherical_area_sum, 4 * M_PI, 1e-9);
    // The area objective itself needs no finish.
    o.objective = Objective::area;
    o.max_iterations = 50;
    std::vector<double> area = r.sphere;
    EXPECT_EQ(stages::optimize_map(r.surface.vertices, r.surface.triangles, area, o)
                  .area_bound_iterations,
              0);
}

TEST(OptimizeTest, plateau_above_the_bound_hands_over_to_the_area_finish) {
    // A ~5k-vertex bent bar (demo --generate's shape 4): under the default combined objective the
    // length term holds D_A near 0.08, above the converged bound 0.05. Without the area-bound
    // finish the phase can only end by the stall rule, hundreds of iterations later; with it, the
    // plateau ends the phase and the finish takes D_A below the bound, with far fewer iterations.
    std::string shape;
    const engine::Phantom p = engine::generated_phantom(9, 1, shape, 4500, 5500);
    ASSERT_EQ(shape, "bent_bar");
    engine::Config config;
    config.param.method = "harmonic";
    config.optimize.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    engine::ObjectRecord r;
    stages::run_pipeline(p.image, 0, config, r);
    ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
    OptimizeOptions o = stages::optimize_options(engine::Config{}.optimize);
    std::vector<double> finish = r.sphere;
    const auto with = stages::optimize_map(r.surface.vertices, r.surface.triangles, finish, o);
    EXPECT_EQ(with.after.flips, 0) << with.termination;
    EXPECT_NE(with.termination.find("plateau above the converged area distortion"),
              std::string::npos)
        << with.termination;
    EXPECT_GT(with.area_bound_iterations, 0);
    EXPECT_LE(with.after.area_distortion, 0.05) << with.termination;
    o.area_bound = 0.0;
    std::vector<double> plain = r.sphere;
    const auto without = stages::optimize_map(r.surface.vertices, r.surface.triangles, plain, o);
    EXPECT_EQ(without.after.flips, 0) << without.termination;
    EXPECT_EQ(without.termination.find("plateau"), std::string::npos) << without.termination;
    EXPECT_GT(without.after.area_distortion, 0.05) << without.termination;
    EXPECT_GT(without.iterations, 3 * with.iterations)
        << with.termination << " | " << without.termination;
}

TEST(OptimizeTest, rejects_mismatched_sizes) {
    const auto m = test::octahedron();
    std::vector<double> map(3 * 5, 0.0);
    EXPECT_THROW((void)stages::optimize_map(m.vertices, m.triangles, map, OptimizeOptions{}),
                 engine::InvalidInput);
}
