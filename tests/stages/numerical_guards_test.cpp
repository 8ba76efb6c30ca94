// Numerical guards (issue #11): solver non-convergence, NaN in the optimizer's input and
// gradient, degenerate spherical triangles and non-finite results become failures (or a handled
// fallback), never a `done` record carrying NaN.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "engine/errors.h"
#include "stages/metrics.h"
#include "stages/optimize.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"
#include "tests/test_meshes.h"

namespace {

using namespace voxsphere;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool contains(const std::string& s, const std::string& part) {
    return s.find(part) != std::string::npos;
}

// The icosphere of level 2 as a surface (its own unit sphere as the perfect map).
test::TriMesh sphere_mesh() { return test::icosphere(2); }

}  // namespace

TEST(NumericalGuardsTest, solver_that_cannot_converge_fails_the_object) {
    engine::Config config;
    config.param.method = "harmonic";
    config.param.solver = "cg";
    config.param.max_iterations = 1;
    config.param.tolerance = 1e-300;
    config.optimize.enabled = false;
    config.sh.degree = 1;
    config.sh.error_degrees = {1};
    engine::ObjectRecord r;
    try {
        stages::run_pipeline(engine::demo_phantom("ellipsoid").image, 0, config, r);
        FAIL() << "a CG solve of one iteration to 1e-300 converged";
    } catch (const engine::NumericalError& e) {
        EXPECT_TRUE(contains(e.what(), "did not converge")) << e.what();
        EXPECT_EQ(r.failed_stage, "latitude");
        EXPECT_FALSE(r.latitude_report.converged);
        EXPECT_EQ(r.latitude_report.iterations, 1);
    }
}

TEST(NumericalGuardsTest, non_finite_results_are_refused_where_the_record_is_finished) {
    const engine::ObjectRecord good = voxsphere::testing::map_record("ellipsoid", "harmonic", false);
    ASSERT_EQ(good.status, engine::ObjectStatus::pending);  // the engine sets done
    ASSERT_TRUE(good.failed_stage.empty()) << good.failed_stage;
    EXPECT_NO_THROW(stages::check_record_finite(good));
    auto refused = [](engine::ObjectRecord r, const char* part) {
        try {
            stages::check_record_finite(r);
            ADD_FAILURE() << "accepted: " << part;
        } catch (const engine::NumericalError& e) {
            EXPECT_TRUE(contains(e.what(), part)) << e.what();
        }
    };
    {
        auto r = good;
        r.sphere[7] = kNaN;
        refused(r, "sphere[7]");
    }
    {
        auto r = good;
        for (int k = 0; k < 3; ++k) r.sphere[3 * 4 + k] *= 2.0;
        refused(r, "sphere point 4 has length 2");
    }
    {
        auto r = good;
        r.coefficients.back() = std::numeric_limits<double>::infinity();
        refused(r, "coefficients[");
    }
    {
        auto r = good;
        r.theta[0] = kNaN;
        refused(r, "theta[0]");
    }
    {
        auto r = good;
        r.metrics.area_distortion = kNaN;
        refused(r, "metrics.area_distortion");
    }
    {
        auto r = good;
        r.sphere.resize(r.sphere.size() - 3);
        refused(r, "points for");
    }
}

TEST(NumericalGuardsTest, degenerate_spherical_triangle_is_a_flip_with_finite_metrics) {
    const auto mesh = sphere_mesh();
    std::vector<double> sphere = mesh.vertices;
    // Vertex 1 of triangle 0 moved onto vertex 0: a zero-area spherical triangle.
    const int32_t a = mesh.triangles[0], b = mesh.triangles[1];
    for (int k = 0; k < 3; ++k) sphere[3 * b + k] = sphere[3 * a + k];
    const auto m = stages::compute_map_metrics(mesh.vertices, mesh.triangles, sphere);
    EXPECT_GE(m.flips, 1);
    EXPECT_TRUE(std::isfinite(m.spherical_area_sum));
    EXPECT_EQ(stages::count_flips(sphere, mesh.triangles), m.flips);
}

// Found by this test: a NaN point gave NaN determinants, which `det <= 0` did not count, so a
// NaN map was reported flip-free. Now a NaN determinant is a flip and the optimizer refuses a
// non-finite start.
TEST(NumericalGuardsTest, nan_point_is_a_flip_and_the_optimizer_refuses_it) {
    const auto mesh = sphere_mesh();
    std::vector<double> sphere = mesh.vertices;
    sphere[3 * 5] = kNaN;
    int64_t around = 0;  // triangles at vertex 5
    for (int32_t v : mesh.triangles) around += v == 5;
    EXPECT_EQ(stages::count_flips(sphere, mesh.triangles), around);
    EXPECT_EQ(stages::compute_map_metrics(mesh.vertices, mesh.triangles, sphere).flips, around);
    for (const auto objective : {stages::Objective::area, stages::Objective::combined}) {
        stages::OptimizeOptions o;
        o.objective = objective;
        o.max_iterations = 50;
        try {
            (void)stages::optimize_map(mesh.vertices, mesh.triangles, sphere, o);
            ADD_FAILURE() << "optimized a map with a NaN point";
        } catch (const engine::NumericalError& e) {
            EXPECT_TRUE(contains(e.what(), "non-finite point (vertex 5)")) << e.what();
        }
    }
}

TEST(NumericalGuardsTest, optimizer_from_a_degenerate_map_stays_finite) {
    const auto mesh = sphere_mesh();
    std::vector<double> sphere = mesh.vertices;
    const int32_t a = mesh.triangles[0], b = mesh.triangles[1];
    for (int k = 0; k < 3; ++k) sphere[3 * b + k] = sphere[3 * a + k];
    stages::OptimizeOptions o;
    o.max_iterations = 100;
    const auto report = stages::optimize_map(mesh.vertices, mesh.triangles, sphere, o);
    for (double v : sphere) ASSERT_TRUE(std::isfinite(v)) << report.termination;
    EXPECT_TRUE(std::isfinite(report.after.area_distortion)) << report.termination;
}
