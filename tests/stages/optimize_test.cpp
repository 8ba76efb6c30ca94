#include "stages/optimize.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <numbers>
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

namespace {

/// A random tangent field of the map u.
std::vector<double> tangent_field(const std::vector<double>& u, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> d(-1.0, 1.0);
    std::vector<double> v(u.size());
    for (size_t i = 0; i < v.size() / 3; ++i) {
        double r = 0.0;
        for (size_t k = 0; k < 3; ++k) v[3 * i + k] = d(rng);
        for (size_t k = 0; k < 3; ++k) r += v[3 * i + k] * u[3 * i + k];
        for (size_t k = 0; k < 3; ++k) v[3 * i + k] -= r * u[3 * i + k];
    }
    return v;
}

}  // namespace

TEST(OptimizeTest, gauss_newton_product_is_the_hessian_where_the_area_residuals_vanish) {
    // Where every residual is zero the Hessian of F = Σ r² is 2JᵀJ exactly, so H·v must equal
    // the central difference of the gradient along v: the area targets are the map's own
    // spherical areas, and every s ≈ 1 is above the constraint's and the barrier's margins.
    for (const bool barrier : {false, true}) {
        auto f = fixture(2, 0.3, 5);
        OptimizeOptions o = with(Objective::area);
        const std::vector<double> areas = stages::spherical_areas(f.map, f.mesh.triangles);
        o.target_areas = areas;
        MapEnergy energy(f.mesh.vertices, f.mesh.triangles, o);
        energy.set_barrier(barrier);
        energy.set_gauss_newton_cache(true);
        const std::vector<double> v = tangent_field(f.map, 9);
        std::vector<double> g0(v.size()), hv(v.size()), gp(v.size()), gm(v.size());
        (void)energy.evaluate(f.map, g0.data(), nullptr);
        energy.gauss_newton_product(v, hv);
        const double h = 1e-6;
        std::vector<double> x = f.map;
        for (size_t k = 0; k < x.size(); ++k) x[k] = f.map[k] + h * v[k];
        (void)energy.evaluate(x, gp.data(), nullptr);
        for (size_t k = 0; k < x.size(); ++k) x[k] = f.map[k] - h * v[k];
        (void)energy.evaluate(x, gm.data(), nullptr);
        double err = 0.0, scale = 0.0, g0max = 0.0;
        for (size_t k = 0; k < v.size(); ++k) {
            err = std::max(err, std::abs(hv[k] - (gp[k] - gm[k]) / (2 * h)));
            scale = std::max(scale, std::abs(hv[k]));
            g0max = std::max(g0max, std::abs(g0[k]));
        }
        EXPECT_LT(g0max, 1e-9 * scale);  // the residuals do vanish
        EXPECT_GT(scale, 0.0);
        EXPECT_LT(err, 1e-5 * scale);
    }
}

TEST(OptimizeTest, gauss_newton_product_of_the_length_term_is_twice_the_squared_jacobian) {
    // vᵀHv = 2‖Jv‖², with J of the residuals √w (λ_e − ℓ'_e), w = 1/Σℓ'², written out here:
    // (Jv)_e = √w (u_i − u_j)·(v_i − v_j)/λ_e. The triangles' constraint is inactive (s ≈ 1).
    auto f = fixture(2, 0.3, 6);
    OptimizeOptions o = with(Objective::isometric);
    const std::vector<double> areas = stages::spherical_areas(f.map, f.mesh.triangles);
    o.target_areas = areas;
    const MapEnergy energy(f.mesh.vertices, f.mesh.triangles, o);
    energy.set_gauss_newton_cache(true);
    const std::vector<double> v = tangent_field(f.map, 10);
    std::vector<double> hv(v.size());
    (void)energy.evaluate(f.map, nullptr, nullptr);
    energy.gauss_newton_product(v, hv);
    double vhv = 0.0;
    for (size_t k = 0; k < v.size(); ++k) vhv += v[k] * hv[k];
    const auto& tri = f.mesh.triangles;
    const auto& s = f.mesh.vertices;
    double area = 0.0;
    for (const double a : stages::surface_areas(s, tri)) area += a;
    std::vector<std::pair<int32_t, int32_t>> edges;
    for (size_t t = 0; t < tri.size() / 3; ++t) {
        for (size_t k = 0; k < 3; ++k) {
            const int32_t i = tri[3 * t + k], j = tri[3 * t + (k + 1) % 3];
            if (i < j) edges.emplace_back(i, j);
        }
    }
    double norm = 0.0, jv2 = 0.0;
    for (const auto& [i, j] : edges) {
        const auto at = [&](const std::vector<double>& p, int32_t q, size_t k) {
            return p[3 * static_cast<size_t>(q) + k];
        };
        double l2 = 0.0, lam2 = 0.0, w = 0.0;
        for (size_t k = 0; k < 3; ++k) {
            l2 += (at(s, i, k) - at(s, j, k)) * (at(s, i, k) - at(s, j, k));
            lam2 += (at(f.map, i, k) - at(f.map, j, k)) * (at(f.map, i, k) - at(f.map, j, k));
            w += (at(f.map, i, k) - at(f.map, j, k)) * (at(v, i, k) - at(v, j, k));
        }
        norm += l2 * 4.0 * std::numbers::pi / area;
        jv2 += w * w / lam2;
    }
    EXPECT_NEAR(vhv, 2.0 * jv2 / norm, 1e-12 * vhv);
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
    // Spherical coordinates, unpreconditioned L-BFGS, L-BFGS alone, Gauss–Newton alone and the
    // pure isometric objective must all end flip-free from a flip-free start and not increase
    // the objective.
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
    variants.push_back({"lbfgs", base});
    variants.back().o.solver = stages::Solver::lbfgs;
    variants.push_back({"gauss_newton", base});
    variants.back().o.solver = stages::Solver::gauss_newton;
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

TEST(OptimizeTest, gauss_newton_opens_clustered_maps_in_few_iterations) {
    // The stress set's eight arms from Paper III's map and its hand from Paper II's (flip-free,
    // D_A 2.9 and 2.4), the default options but the solver. `auto` is L-BFGS up to the free
    // start and Gauss–Newton from there; `gauss_newton` throughout (free start at once). Both
    // end flip-free within the converged area distortion in a fraction of L-BFGS's iterations.
    // The 1:20 bar converges before the free start: `auto` is L-BFGS there, bit for bit.
    const engine::Config defaults;
    for (const auto& [id, method] : {std::pair{"eight_arms", "convex"},
                                     std::pair{"hand", "cluster_resolve"},
                                     std::pair{"bar_1x20", "harmonic"}}) {
        SCOPED_TRACE(id);
        engine::ObjectRecord r;
        engine::Config initial;
        initial.param.method = method;
        initial.optimize.enabled = false;
        initial.sh.degree = 1;
        initial.sh.error_degrees = {1};
        for (auto& p : engine::stress_phantoms())
            if (p.id == id) stages::run_pipeline(p.image, 0, initial, r);
        ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
        const auto run = [&](stages::Solver solver, int32_t free_after, std::vector<double>& map) {
            OptimizeOptions o = stages::optimize_options(defaults.optimize);
            o.max_iterations = 500;
            o.solver = solver;
            o.free_after = free_after;
            map = r.sphere;
            return stages::optimize_map(r.surface.vertices, r.surface.triangles, map, o);
        };
        const int32_t free_after = defaults.optimize.free_after;
        std::vector<double> lbfgs_map, auto_map, newton_map;
        const auto lbfgs = run(stages::Solver::lbfgs, free_after, lbfgs_map);
        const auto hybrid = run(stages::Solver::automatic, free_after, auto_map);
        const auto newton = run(stages::Solver::gauss_newton, 0, newton_map);
        std::printf("[ newton   ] %s: L-BFGS D_A %.3f in %d iterations; auto %.3f in %d (%lld CG); "
                    "Gauss-Newton %.3f in %d (%lld CG)\n",
                    id, lbfgs.after.area_distortion, lbfgs.iterations, hybrid.after.area_distortion,
                    hybrid.iterations, static_cast<long long>(hybrid.cg_iterations),
                    newton.after.area_distortion, newton.iterations,
                    static_cast<long long>(newton.cg_iterations));
        for (const auto* rep : {&hybrid, &newton}) {
            EXPECT_EQ(rep->after.flips, 0) << rep->termination;
            EXPECT_LE(rep->after.area_distortion, defaults.optimize.converged_area_distortion)
                << rep->termination;
        }
        if (std::string(id) == "bar_1x20") {
            EXPECT_EQ(hybrid.cg_iterations, 0);
            EXPECT_EQ(auto_map, lbfgs_map);
        } else {
            EXPECT_GT(hybrid.cg_iterations, 0);
            EXPECT_LT(2 * hybrid.iterations, lbfgs.iterations);
            EXPECT_LT(5 * newton.iterations, lbfgs.iterations);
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
    EXPECT_EQ(without.termination.find("plateau above"), std::string::npos) << without.termination;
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
