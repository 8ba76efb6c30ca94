#include "stages/reconstruct.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "engine/errors.h"
#include "engine/phantoms.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/sh_fit.h"

using namespace voxsphere;

namespace {

double det(const double* a, const double* b, const double* c) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

/// The pipeline's record of a phantom fitted at degree `degree` (optimized map, default config).
engine::ObjectRecord fitted(const engine::LabelImage& image, int32_t degree) {
    engine::Config config;
    config.sh.degree = degree;
    config.sh.error_degrees = {degree};
    engine::ObjectRecord r;
    stages::run_pipeline(image, 0, config, r);
    EXPECT_TRUE(r.failed_stage.empty()) << r.reason;
    return r;
}

}  // namespace

TEST(ReconstructTest, icosphere_is_a_closed_outward_sphere_mesh) {
    for (int32_t level = 0; level <= 5; ++level) {
        SCOPED_TRACE(level);
        const stages::SphereMesh m = stages::icosphere(level);
        const size_t nv = m.vertices.size() / 3, nf = m.triangles.size() / 3;
        EXPECT_EQ(nv, 10u * (size_t{1} << (2 * level)) + 2);
        EXPECT_EQ(nf, 20u * (size_t{1} << (2 * level)));
        for (size_t v = 0; v < nv; ++v) {
            const double* p = &m.vertices[3 * v];
            ASSERT_NEAR(p[0] * p[0] + p[1] * p[1] + p[2] * p[2], 1.0, 1e-14);
        }
        for (size_t f = 0; f < nf; ++f) {
            const auto* t = &m.triangles[3 * f];
            ASSERT_GT(det(&m.vertices[3 * static_cast<size_t>(t[0])],
                          &m.vertices[3 * static_cast<size_t>(t[1])],
                          &m.vertices[3 * static_cast<size_t>(t[2])]),
                      0.0);
        }
        // Spherical areas sum to 4π for a closed outward mesh (no overlaps, no gaps).
        double sum = 0.0;
        for (double e : stages::spherical_areas(m.vertices, m.triangles)) sum += e;
        EXPECT_NEAR(sum, 4.0 * std::numbers::pi, 1e-9);
    }
    // The chordal mesh approaches the sphere from inside: volume and area increase with level.
    const auto l4 = stages::icosphere(4), l5 = stages::icosphere(5);
    const double v4 = stages::mesh_volume(l4.vertices, l4.triangles);
    const double v5 = stages::mesh_volume(l5.vertices, l5.triangles);
    EXPECT_LT(v4, v5);
    EXPECT_LT(v5, 4.0 * std::numbers::pi / 3.0);
    EXPECT_GT(v5, 0.999 * 4.0 * std::numbers::pi / 3.0);
    // Measured: level 5 area is 3.0e-4 below 4π.
    EXPECT_NEAR(stages::mesh_area(l5.vertices, l5.triangles), 4.0 * std::numbers::pi,
                5e-4 * 4.0 * std::numbers::pi);
    EXPECT_THROW((void)stages::icosphere(-1), engine::InvalidInput);
    EXPECT_THROW((void)stages::icosphere(11), engine::InvalidInput);
}

TEST(ReconstructTest, expansion_of_an_ellipsoid_is_exact) {
    // x = a·u_x, y = b·u_y, z = c·u_z is a degree-1 expansion: the reconstruction is the
    // icosphere scaled, at any degree ≥ 1, with the same triangles.
    const double a = 3.0, b = 2.0, c = 1.5;
    const int32_t n = 4;
    std::vector<double> coefficients(3 * static_cast<size_t>(stages::sh_count(n)), 0.0);
    const double s = std::sqrt(4.0 * std::numbers::pi / 3.0);  // Y_11 = u_x/s, Y_1,−1 = u_y/s
    coefficients[3 * stages::sh_index(1, 1)] = a * s;
    coefficients[3 * stages::sh_index(1, -1) + 1] = b * s;
    coefficients[3 * stages::sh_index(1, 0) + 2] = c * s;
    coefficients[3 * stages::sh_index(0, 0)] = 7.0 * std::sqrt(4.0 * std::numbers::pi);
    const auto sphere = stages::icosphere(5);
    for (int32_t degree : {1, 2, 4}) {
        const auto r = stages::reconstruct(coefficients, n, sphere, {degree});
        ASSERT_EQ(r.vertices.size(), sphere.vertices.size());
        EXPECT_EQ(r.triangles, sphere.triangles);
        for (size_t v = 0; v < r.vertices.size(); v += 3) {
            ASSERT_NEAR(r.vertices[v], 7.0 + a * sphere.vertices[v], 1e-12);
            ASSERT_NEAR(r.vertices[v + 1], b * sphere.vertices[v + 1], 1e-12);
            ASSERT_NEAR(r.vertices[v + 2], c * sphere.vertices[v + 2], 1e-12);
        }
        // Linear map of the icosphere: volume scales by abc exactly.
        EXPECT_NEAR(r.volume, a * b * c * stages::mesh_volume(sphere.vertices, sphere.triangles),
                    1e-9);
    }
    EXPECT_THROW((void)stages::reconstruct(coefficients, n, sphere, {5}), engine::InvalidInput);
    EXPECT_THROW((void)stages::reconstruct(coefficients, n, sphere, {-1}), engine::InvalidInput);
}

TEST(ReconstructTest, degree_n_volume_of_smooth_phantoms_within_one_percent) {
    // Icosphere level 5 (10242 vertices); the voxel volume is exact for the voxel surface.
    // Measured at N = 20: ellipsoid +0.55 %, cube_concavity −0.07 %.
    const auto sphere = stages::icosphere(5);
    for (const char* id : {"ellipsoid", "cube_concavity"}) {
        SCOPED_TRACE(id);
        const auto r = fitted(engine::demo_phantom(id).image, 20);
        const auto rec = stages::reconstruct(r.coefficients, r.sh_degree, sphere, {20});
        EXPECT_LT(std::abs(rec.volume - r.extract.voxel_volume) / r.extract.voxel_volume, 0.01);
        // The pipeline records the same figure.
        ASSERT_EQ(r.reconstruction.size(), 1u);
        EXPECT_DOUBLE_EQ(r.reconstruction[0].mesh_volume, rec.volume);
        EXPECT_DOUBLE_EQ(r.reconstruction[0].mesh_area, rec.area);
    }
}

TEST(ReconstructTest, low_degree_error_decreases_with_degree_on_all_phantoms) {
    // Truncations L = 1..6 of the degree-20 fit: the RMS distance to the surface vertices never
    // increases (on the point-symmetric phantoms it stays equal from odd L to the next even L,
    // whose even-degree terms vanish), and it drops by more than 30 % from L = 1 to L = 6.
    // The relative volume error is not monotone in L (cube_concavity: −4.2 %, +3.7 %, −4.8 %,
    // −3.2 %, −1.5 %, −0.4 %), so it is not asserted here.
    for (const auto& p : engine::demo_phantoms()) {
        SCOPED_TRACE(p.id);
        const auto r = fitted(p.image, 20);
        double previous = 0.0, first = 0.0;
        for (int32_t l = 1; l <= 6; ++l) {
            const auto e = stages::reconstruction_error(r.surface.vertices, r.surface.triangles,
                                                        r.sphere, r.coefficients, r.sh_degree, l,
                                                        1.0, r.extract.voxel_volume);
            if (l == 1) first = e.rms;
            else EXPECT_LE(e.rms, previous * (1.0 + 1e-9)) << "L = " << l;
            previous = e.rms;
        }
        EXPECT_LT(previous, 0.7 * first);
    }
}
