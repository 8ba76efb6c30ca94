#include "stages/starshaped.h"

#include <gtest/gtest.h>

#include <cmath>

#include "engine/errors.h"
#include "engine/phantoms.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/surface.h"
#include "tests/helpers.h"
#include "tests/star_shapes.h"

using namespace voxsphere;
namespace vt = voxsphere::testing;

namespace {

template <class Shape>
engine::LabelImage image_of(const Shape& shape) {
    return engine::make_binary_image(shape.size(), shape);
}

engine::Config radial_config() {
    engine::Config c;
    c.param.method = "starshaped";
    c.optimize.enabled = false;  // the radial map itself
    return c;
}

}  // namespace

TEST(StarshapedTest, fibonacci_points_are_unit_and_balanced) {
    const auto p = stages::fibonacci_sphere(1000);
    ASSERT_EQ(p.size(), 3000u);
    double m[3] = {0, 0, 0};
    for (size_t i = 0; i < p.size(); i += 3) {
        EXPECT_NEAR(p[i] * p[i] + p[i + 1] * p[i + 1] + p[i + 2] * p[i + 2], 1.0, 1e-12);
        for (int a = 0; a < 3; ++a) m[a] += p[i + a] / 1000.0;
    }
    for (double x : m) EXPECT_LT(std::abs(x), 2e-3);
    EXPECT_THROW((void)stages::fibonacci_sphere(0), engine::InvalidInput);
}

TEST(StarshapedTest, radial_projection_is_unit_and_rejects_the_centre_as_a_vertex) {
    const std::vector<double> v = {2, 0, 0, 0, -3, 0, 1, 1, 1};
    const auto u = stages::radial_projection(v, {0, 0, 0});
    EXPECT_NEAR(u[0], 1.0, 1e-15);
    EXPECT_NEAR(u[4], -1.0, 1e-15);
    EXPECT_NEAR(u[6], 1 / std::sqrt(3.0), 1e-15);
    EXPECT_THROW((void)stages::radial_projection(v, {1, 1, 1}), engine::NumericalError);
}

TEST(StarshapedTest, interpolation_reproduces_vertices_and_stays_on_flat_faces) {
    const vt::Box box{10, 8, 6};
    const auto mask = vt::mask_from(box.size(), box);
    const auto surface = stages::build_surface(mask, {});
    // voxel (i,j,k) has corners i-0.5..i+0.5: the box is [1.5, 11.5]×[1.5, 9.5]×[1.5, 7.5]
    const std::array<double, 3> centre{6.5, 5.5, 4.5};
    const auto sphere = stages::radial_projection(surface.vertices, centre);
    ASSERT_EQ(stages::compute_map_metrics(surface.vertices, surface.triangles, sphere).flips, 0);
    // at the vertices' own directions: the vertices
    const auto at_vertices =
        stages::interpolate_on_sphere(surface.vertices, surface.triangles, sphere, sphere);
    ASSERT_EQ(at_vertices.values.size(), surface.vertices.size());
    for (size_t i = 0; i < surface.vertices.size(); ++i)
        EXPECT_NEAR(at_vertices.values[i], surface.vertices[i], 1e-9);
    // on a grid: every sample on the box surface (flat faces)
    const auto grid = stages::fibonacci_sphere(5000);
    const auto s = stages::interpolate_on_sphere(surface.vertices, surface.triangles, sphere, grid);
    ASSERT_EQ(s.interpolated, 5000);
    EXPECT_EQ(s.brute_force, 0);
    const double lo[3] = {1.5, 1.5, 1.5}, hi[3] = {11.5, 9.5, 7.5};
    for (size_t p = 0; p < s.values.size(); p += 3) {
        double face = 1e9;
        for (int a = 0; a < 3; ++a) {
            EXPECT_GE(s.values[p + a], lo[a] - 1e-9);
            EXPECT_LE(s.values[p + a], hi[a] + 1e-9);
            face = std::min(
                {face, std::abs(s.values[p + a] - lo[a]), std::abs(s.values[p + a] - hi[a])});
        }
        EXPECT_LT(face, 1e-9);
    }
}

TEST(StarshapedTest, sparse_resampling_adds_grid_points_only_in_coarse_triangles) {
    const vt::Ball ball{12.0};
    const auto surface = stages::build_surface(vt::mask_from(ball.size(), ball), {});
    const double c = static_cast<double>(ball.c());
    const auto sphere = stages::radial_projection(surface.vertices, {c, c, c});
    const int32_t grid = surface.triangle_count();  // a cell is the mean triangle
    const auto sparse = stages::starshaped_fit_samples(surface.vertices, surface.triangles, sphere,
                                                       stages::Resample::sparse, grid);
    EXPECT_GT(sparse.interpolated, 0);
    EXPECT_LT(sparse.interpolated, grid);
    EXPECT_EQ(sparse.points.size(),
              surface.vertices.size() + 3 * static_cast<size_t>(sparse.interpolated));
    const auto none = stages::starshaped_fit_samples(surface.vertices, surface.triangles, sphere,
                                                     stages::Resample::none, grid);
    EXPECT_EQ(none.points, sphere);
    EXPECT_EQ(none.interpolated, 0);
}

TEST(StarshapedTest, flip_repair_untangles_a_local_tangle) {
    const vt::Ball ball{10.0};
    const auto surface = stages::build_surface(vt::mask_from(ball.size(), ball), {});
    const double c = static_cast<double>(ball.c());
    auto sphere = stages::radial_projection(surface.vertices, {c, c, c});
    // push one vertex across its neighbours: a local fold
    const size_t v = 3 * 100;
    const double* far = &sphere[3 * 140];
    for (int a = 0; a < 3; ++a) sphere[v + a] = far[a] * 0.9 + sphere[v + a] * 0.1;
    const double len = std::sqrt(sphere[v] * sphere[v] + sphere[v + 1] * sphere[v + 1] +
                                 sphere[v + 2] * sphere[v + 2]);
    for (int a = 0; a < 3; ++a) sphere[v + a] /= len;
    const auto before = stages::compute_map_metrics(surface.vertices, surface.triangles, sphere);
    ASSERT_GT(before.flips, 0);
    const auto repair = stages::repair_flips(surface.triangles, sphere);
    EXPECT_EQ(repair.flips_before, before.flips);
    EXPECT_EQ(repair.flips_after, 0);
    EXPECT_GT(repair.moved_vertices, 0);
    const auto after = stages::compute_map_metrics(surface.vertices, surface.triangles, sphere);
    EXPECT_EQ(after.flips, 0);
    EXPECT_NEAR(after.spherical_area_sum, 4 * M_PI, 1e-9);
}

TEST(StarshapedTest, radial_maps_of_star_shaped_phantoms_are_bijective_and_fit_within_a_voxel) {
    struct Case {
        std::string id;
        engine::LabelImage image;
        /// The voxel polyhedron is star-shaped about the centre (no face plane on the wrong
        /// side): the radial projection itself is a bijection. The blob's bump flanks have
        /// axis-parallel faces whose planes pass the wrong side of the centre (measured: 120 of
        /// 11364 triangles), untangled by repair_flips.
        bool radial_bijection;
    };
    std::vector<Case> cases;
    cases.push_back({"ball", image_of(vt::Ball{12.0}), true});
    cases.push_back({"box", image_of(vt::Box{20, 14, 9}), true});
    cases.push_back({"l_shape", image_of(vt::LShape{}), true});
    cases.push_back({"notched_cube", image_of(vt::NotchedCube{}), true});
    cases.push_back({"ellipsoid", engine::demo_phantom("ellipsoid").image, true});
    cases.push_back({"star_blob", engine::star_blob(16.0, 0.3), false});
    {
        // Anisotropic, mirrored frame: star-shapedness and the kernel are affine invariants.
        auto image = image_of(vt::Ball{12.0});
        image.frame.spacing = {0.8, 1.0, 2.0};
        image.frame.direction = {1, 0, 0, 0, -1, 0, 0, 0, 1};
        image.frame.origin = {-5.0, 3.0, 10.0};
        cases.push_back({"ball_anisotropic_mirrored", std::move(image), true});
    }
    for (const auto& c : cases) {
        SCOPED_TRACE(c.id);
        engine::ObjectRecord r;
        stages::run_pipeline(c.image, 0, radial_config(), r);
        EXPECT_TRUE(r.failed_stage.empty());
        EXPECT_EQ(r.method, "starshaped");
        EXPECT_TRUE(r.kernel.computed);
        EXPECT_TRUE(r.kernel.star_shaped);
        EXPECT_GT(r.kernel.voxels, 0);
        EXPECT_FALSE(r.kernel_runs.empty());
        if (c.radial_bijection) {
            EXPECT_EQ(r.kernel.radial_flips, 0);
            EXPECT_EQ(r.kernel.repaired_vertices, 0);
        } else {
            EXPECT_GT(r.kernel.radial_flips, 0);
            EXPECT_GT(r.kernel.repaired_vertices, 0);
        }
        EXPECT_EQ(r.metrics.flips, 0);
        EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
        ASSERT_FALSE(r.reconstruction.empty());
        EXPECT_EQ(r.reconstruction.back().degree, 20);
        EXPECT_LT(r.reconstruction.back().rms_voxels, 1.0);
        for (const char* stage : {"kernel", "radial", "metrics", "sh_fit"})
            EXPECT_TRUE(std::any_of(r.timings.begin(), r.timings.end(), [&](const auto& t) {
                return t.stage == stage;
            })) << stage;
    }
}

TEST(StarshapedTest, every_resampling_mode_fits) {
    const auto image = engine::demo_phantom("ellipsoid").image;
    for (const char* mode : {"none", "sparse", "sphere"}) {
        SCOPED_TRACE(mode);
        auto config = radial_config();
        config.starshaped.resample = mode;
        engine::ObjectRecord r;
        stages::run_pipeline(image, 0, config, r);
        EXPECT_LT(r.reconstruction.back().rms_voxels, 1.0);
    }
}

TEST(StarshapedTest, optimization_starts_from_the_radial_map) {
    auto config = radial_config();
    config.optimize.enabled = true;
    config.optimize.max_iterations = 100;
    engine::ObjectRecord r;
    stages::run_pipeline(engine::star_blob(12.0, 0.3), 0, config, r);
    EXPECT_EQ(r.method, "starshaped");
    ASSERT_TRUE(r.optimize.ran);
    EXPECT_EQ(r.optimize.before.flips, 0);  // after the flip repair
    EXPECT_EQ(r.metrics.flips, 0);
    EXPECT_LE(r.metrics.area_distortion, r.optimize.before.area_distortion);
}

TEST(StarshapedTest, objects_without_kernel_fail_as_not_star_shaped) {
    for (const auto& image : {image_of(vt::UShape{}), image_of(vt::Spiral{})}) {
        engine::ObjectRecord r;
        try {
            stages::run_pipeline(image, 0, radial_config(), r);
            ADD_FAILURE() << "expected a failure";
        } catch (const engine::InvalidInput& e) {
            EXPECT_NE(std::string(e.what()).find("not star-shaped"), std::string::npos) << e.what();
        }
        EXPECT_EQ(r.failed_stage, "kernel");
        EXPECT_TRUE(r.kernel.computed);
        EXPECT_FALSE(r.kernel.star_shaped);
        EXPECT_EQ(r.kernel.voxels, 0);
        EXPECT_TRUE(r.sphere.empty());
    }
}

TEST(StarshapedTest, same_seed_and_threads_give_identical_results) {
    const auto image = engine::star_blob(12.0, 0.3);
    engine::ObjectRecord a, b;
    stages::run_pipeline(image, 0, radial_config(), a);
    stages::run_pipeline(image, 0, radial_config(), b);
    EXPECT_EQ(a.kernel_runs, b.kernel_runs);
    EXPECT_EQ(a.sphere, b.sphere);
    EXPECT_EQ(a.coefficients, b.coefficients);
}
