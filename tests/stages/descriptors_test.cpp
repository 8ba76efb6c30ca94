#include "stages/descriptors.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "engine/errors.h"
#include "engine/phantoms.h"
#include "stages/pipeline.h"
#include "stages/sh_fit.h"
#include "stages/shape_descriptors.h"

using namespace voxsphere;

namespace {

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
    std::normal_distribution<double> n;
    const Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
    return q.normalized().toRotationMatrix();
}

std::vector<double> rotate_rows(const Eigen::Matrix3d& r, const std::vector<double>& points) {
    std::vector<double> out(points.size());
    for (size_t i = 0; i < points.size(); i += 3) {
        const Eigen::Vector3d p = r * Eigen::Vector3d(&points[i]);
        for (int k = 0; k < 3; ++k) out[i + static_cast<size_t>(k)] = p(k);
    }
    return out;
}

double max_abs(const std::vector<double>& a) {
    double m = 0.0;
    for (double x : a) m = std::max(m, std::abs(x));
    return m;
}

/// max |a − b| / max |a|.
double relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
    EXPECT_EQ(a.size(), b.size());
    double d = 0.0;
    for (size_t i = 0; i < a.size(); ++i) d = std::max(d, std::abs(a[i] - b[i]));
    return d / max_abs(a);
}

/// Phantom records, computed once (each costs a pipeline run).
const engine::ObjectRecord& phantom_record(const std::string& id) {
    static std::map<std::string, engine::ObjectRecord> cache;
    auto it = cache.find(id);
    if (it == cache.end()) {
        engine::ObjectRecord r;
        stages::run_pipeline(engine::demo_phantom(id).image, 0, engine::Config{}, r);
        it = cache.emplace(id, std::move(r)).first;
    }
    return it->second;
}

/// The fit of the pipeline (its default regularization: the penalty is rotation invariant, so
/// the refit of a rotated map is the rotated fit), or plain least squares with lambda = 0.
std::vector<double> refit(const std::vector<double>& sphere, const std::vector<double>& vertices,
                          int32_t degree, double lambda = engine::Config{}.sh.regularization) {
    stages::ShFitOptions o;
    o.degree = degree;
    o.regularization = lambda;
    return stages::fit_sh(sphere, vertices, o).coefficients;
}

const char* kPhantoms[] = {"ellipsoid", "cube_concavity", "bent_bar", "protrusions"};

}  // namespace

TEST(DescriptorsTest, dimension_and_layout) {
    stages::DescriptorOptions o;
    o.degree = 7;
    EXPECT_EQ(stages::descriptor_dimension(o), 21);
    o.kind = stages::DescriptorKind::energies;
    EXPECT_EQ(stages::descriptor_dimension(o), 7);
    // Degrees above the fitted degree are zeros; energies are the norms of the singular values.
    const auto& r = phantom_record("ellipsoid");
    o.degree = r.sh_degree + 2;
    const auto e = stages::invariant_descriptors(r.coefficients, r.sh_degree, o);
    o.kind = stages::DescriptorKind::singular_values;
    const auto s = stages::invariant_descriptors(r.coefficients, r.sh_degree, o);
    ASSERT_EQ(e.size(), static_cast<size_t>(o.degree));
    ASSERT_EQ(s.size(), 3u * static_cast<size_t>(o.degree));
    for (int32_t l = 0; l < o.degree; ++l) {
        const double* sv = &s[3 * static_cast<size_t>(l)];
        EXPECT_GE(sv[0], sv[1]);
        EXPECT_GE(sv[1], sv[2]);
        EXPECT_NEAR(e[static_cast<size_t>(l)],
                    std::sqrt(sv[0] * sv[0] + sv[1] * sv[1] + sv[2] * sv[2]), 1e-12 * e[0]);
    }
    EXPECT_EQ(e[static_cast<size_t>(r.sh_degree)], 0.0);
    EXPECT_EQ(s.back(), 0.0);
    // The ellipsoid (semi-axes 20, 12, 8 voxels): degree-1 singular values √(4π/3)·(a, b, c)
    // of its degree-1 ellipsoid, which is the least-squares ellipsoid of the map, not the
    // object's: measured a = 19.0 (the long ends are sampled less densely by the map).
    const double k = std::sqrt(4.0 * std::numbers::pi / 3.0);
    EXPECT_NEAR(s[0] / k, 20.0, 1.5);
    EXPECT_NEAR(s[1] / k, 12.0, 1.5);
    EXPECT_NEAR(s[2] / k, 8.0, 1.5);
    EXPECT_THROW((void)stages::invariant_descriptors(r.coefficients, r.sh_degree + 1, o),
                 engine::InvalidInput);
    EXPECT_THROW((void)stages::invariant_descriptors(r.coefficients, r.sh_degree, o, 0.0),
                 engine::InvalidInput);
}

TEST(DescriptorsTest, invariant_under_object_rotation_translation_and_scale) {
    std::mt19937_64 rng(7);
    for (const char* id : kPhantoms) {
        SCOPED_TRACE(id);
        const auto& r = phantom_record(id);
        for (int trial = 0; trial < 5; ++trial) {
            const Eigen::Matrix3d rot = random_rotation(rng);
            // C_l → R·C_l is row-wise x → R x on the (N+1)²×3 array; translation adds to C_0.
            std::vector<double> c = rotate_rows(rot, r.coefficients);
            for (int k = 0; k < 3; ++k) c[static_cast<size_t>(k)] += 100.0 * (k + 1);
            for (auto kind : {stages::DescriptorKind::singular_values,
                              stages::DescriptorKind::energies}) {
                stages::DescriptorOptions o;
                o.kind = kind;
                const auto a = stages::invariant_descriptors(r.coefficients, r.sh_degree, o);
                const auto b = stages::invariant_descriptors(c, r.sh_degree, o);
                EXPECT_LT(relative_difference(a, b), 1e-12);
            }
        }
        // Scale normalizations: the object doubled gives the same scaled descriptors.
        std::vector<double> doubled = r.coefficients;
        for (double& x : doubled) x *= 2.0;
        const auto quadrature = stages::quadrature_sphere(r.sh_degree);
        for (auto scale : {stages::ScaleNormalization::area, stages::ScaleNormalization::ellipsoid}) {
            stages::DescriptorOptions o;
            const double s1 = stages::shape_scale(r.coefficients, r.sh_degree, scale, quadrature);
            const double s2 = stages::shape_scale(doubled, r.sh_degree, scale, quadrature);
            EXPECT_NEAR(s2 / s1, 2.0, 1e-12);
            EXPECT_LT(relative_difference(
                          stages::invariant_descriptors(r.coefficients, r.sh_degree, o, s1),
                          stages::invariant_descriptors(doubled, r.sh_degree, o, s2)),
                      1e-12);
        }
    }
}

TEST(DescriptorsTest, invariant_under_rotation_of_parameter_space_to_1e8) {
    // Rotate the sphere map by a random Q and refit the surface: C_l → C_l·D_l(Q)ᵀ up to the
    // rounding of the least-squares solve. Measured max relative difference (over the vector,
    // relative to its largest entry): 4e-16 – 1.1e-14 on these phantoms at N = 20 (recorded as
    // test properties).
    std::mt19937_64 rng(11);
    for (const char* id : kPhantoms) {
        SCOPED_TRACE(id);
        const auto& r = phantom_record(id);
        stages::DescriptorOptions o;
        o.degree = r.sh_degree;
        const auto a = stages::invariant_descriptors(r.coefficients, r.sh_degree, o);
        for (int trial = 0; trial < 3; ++trial) {
            const auto q = random_rotation(rng);
            const auto c = refit(rotate_rows(q, r.sphere), r.surface.vertices, r.sh_degree);
            // The coefficients themselves change (the test is not vacuous) ...
            EXPECT_GT(relative_difference(r.coefficients, c), 1e-3);
            // ... their invariants do not.
            const auto b = stages::invariant_descriptors(c, r.sh_degree, o);
            const double d = relative_difference(a, b);
            EXPECT_LT(d, 1e-8);
            char text[32];
            std::snprintf(text, sizeof text, "%.3g", d);
            RecordProperty(std::string(id) + "_trial" + std::to_string(trial), text);
        }
    }
}

TEST(DescriptorsTest, normalization_undoes_rotations_and_translation) {
    // bent_bar and cube_concavity have distinct ellipsoid axes; bent_bar has non-zero third
    // moments along its two major axes, so its frame (signs included) is unique. The
    // ellipsoid is symmetric (moments 0): only its degree-1 part is compared.
    std::mt19937_64 rng(3);
    for (const char* id : {"bent_bar", "ellipsoid"}) {
        SCOPED_TRACE(id);
        const auto& r = phantom_record(id);
        const int32_t n = r.sh_degree;
        const auto quadrature = stages::quadrature_sphere(n);
        const auto base =
            stages::normalize_shape(r.coefficients, n, stages::ScaleNormalization::none, quadrature);
        // Degree-1 part of the normalized shape: diag(a, b, c) in x'_1(u') = Σ u'.
        const double s = std::sqrt(4.0 * std::numbers::pi / 3.0);
        const auto& nc = base.coefficients;
        EXPECT_NEAR(nc[3 * stages::sh_index(1, 1)] / s, base.semi_axes[0], 1e-9 * base.semi_axes[0]);
        EXPECT_NEAR(nc[3 * stages::sh_index(1, -1) + 1] / s, base.semi_axes[1],
                    1e-9 * base.semi_axes[0]);
        EXPECT_NEAR(nc[3 * stages::sh_index(1, 0) + 2] / s, base.semi_axes[2],
                    1e-9 * base.semi_axes[0]);
        EXPECT_GE(base.semi_axes[0], base.semi_axes[1]);
        EXPECT_GE(base.semi_axes[1], base.semi_axes[2]);
        using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
        EXPECT_NEAR(Eigen::Map<const RowMatrix3>(base.rotation.data()).determinant(), 1.0, 1e-12);
        for (int trial = 0; trial < 3; ++trial) {
            const auto ro = random_rotation(rng);
            const auto q = random_rotation(rng);
            auto moved = rotate_rows(ro, r.surface.vertices);
            for (size_t i = 0; i < moved.size(); ++i) moved[i] += 37.0 * static_cast<double>(i % 3 + 1);
            const auto c = refit(rotate_rows(q, r.sphere), moved, n);
            const auto other =
                stages::normalize_shape(c, n, stages::ScaleNormalization::none, quadrature);
            if (std::string(id) == "bent_bar") {
                EXPECT_LT(relative_difference(base.coefficients, other.coefficients), 1e-8);
            } else {
                for (int32_t k = stages::sh_index(1, -1); k <= stages::sh_index(1, 1); ++k)
                    for (int j = 0; j < 3; ++j) {
                        const auto i = static_cast<size_t>(3 * k + j);
                        EXPECT_NEAR(std::abs(base.coefficients[i]), std::abs(other.coefficients[i]),
                                    1e-8 * max_abs(base.coefficients));
                    }
            }
        }
    }
}

TEST(DescriptorsTest, pipeline_fills_the_record) {
    const auto& r = phantom_record("bent_bar");
    // Default: aligned, degree 3: size, five whole-shape numbers, 3·15 aligned coefficients.
    EXPECT_EQ(r.descriptors.size(), 51u);
    EXPECT_EQ(r.normalized_coefficients.size(), r.coefficients.size());
    EXPECT_DOUBLE_EQ(r.shape_scale, 1.0);
    const engine::Config config;
    const stages::DescriptorOptions o = stages::descriptor_options(config);
    const double size = stages::volume_size(r.extract.voxel_volume);
    const auto whole = stages::whole_shape_numbers(r.surface.vertices, r.extract.voxel_volume,
                                                   r.metrics.surface_area);
    const auto d = stages::aligned_descriptor(r.normalized_coefficients, r.sh_degree,
                                              o.aligned_degree, r.shape_scale, size, whole,
                                              o.shape_weight);
    ASSERT_EQ(d.size(), r.descriptors.size());
    for (size_t i = 0; i < d.size(); ++i) EXPECT_EQ(r.descriptors[i], static_cast<float>(d[i]));
    // The other kinds from the same record: the former default (singular values) and the
    // normalized energies.
    engine::ObjectRecord copy = r;
    stages::DescriptorOptions sv = o;
    sv.kind = stages::DescriptorKind::singular_values;
    stages::describe_object(copy, sv);
    const auto s = stages::invariant_descriptors(r.coefficients, r.sh_degree, sv);
    ASSERT_EQ(copy.descriptors.size(), 30u);
    for (size_t i = 0; i < s.size(); ++i) EXPECT_EQ(copy.descriptors[i], static_cast<float>(s[i]));
    EXPECT_EQ(copy.normalized_coefficients, r.normalized_coefficients);
    stages::DescriptorOptions ne = o;
    ne.kind = stages::DescriptorKind::normalized_energies;
    stages::describe_object(copy, ne);
    EXPECT_EQ(copy.descriptors.size(), 11u);
    EXPECT_THROW((void)stages::invariant_descriptors(r.coefficients, r.sh_degree, ne),
                 engine::InvalidInput);
}

TEST(DescriptorsTest, parameter_rotation_by_exact_quadrature_equals_refit) {
    // transform_expansion projects x(Q u) with a Gauss–Legendre × equispaced rule; the same
    // coefficients come from evaluating x(Q u) on a dense icosphere and refitting by least
    // squares (both exact for a degree-N function, up to rounding).
    std::mt19937_64 rng(5);
    const auto& r = phantom_record("bent_bar");
    const int32_t n = r.sh_degree;
    const std::array<double, 9> identity{1, 0, 0, 0, 1, 0, 0, 0, 1};
    const std::array<double, 3> zero{0, 0, 0};
    const auto same = stages::transform_expansion(r.coefficients, n, identity, identity, zero, 1.0);
    EXPECT_LT(relative_difference(r.coefficients, same), 1e-13);
    const Eigen::Matrix3d q = random_rotation(rng);
    std::array<double, 9> qa{}, qt{};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            qa[static_cast<size_t>(3 * i + j)] = q(i, j);
            qt[static_cast<size_t>(3 * j + i)] = q(i, j);
        }
    const auto rotated = stages::transform_expansion(r.coefficients, n, identity, qa, zero, 1.0);
    EXPECT_GT(relative_difference(r.coefficients, rotated), 1e-3);
    const stages::SphereMesh dense = stages::icosphere(5);
    const auto values = stages::evaluate_sh_expansion(r.coefficients, n, n, rotate_rows(q, dense.vertices));
    EXPECT_LT(relative_difference(refit(dense.vertices, values, n, 0.0), rotated), 1e-10);
    // Q then Qᵀ gives the expansion back.
    const auto back = stages::transform_expansion(rotated, n, identity, qt, zero, 1.0);
    EXPECT_LT(relative_difference(r.coefficients, back), 1e-12);
}
