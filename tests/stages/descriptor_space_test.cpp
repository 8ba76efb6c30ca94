#include "stages/descriptor_space.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <numbers>
#include <random>

#include "engine/config.h"
#include "engine/errors.h"
#include "engine/phantoms.h"
#include "stages/descriptors.h"
#include "stages/pipeline.h"
#include "stages/search.h"
#include "stages/sh_fit.h"
#include "stages/shape_descriptors.h"

using namespace voxsphere;

namespace {

stages::DescriptorOptions aligned(int32_t degree) {
    stages::DescriptorOptions o;
    o.kind = stages::DescriptorKind::aligned;
    o.aligned_degree = degree;
    return o;
}

std::vector<float> random_vector(size_t n, std::mt19937_64& rng) {
    std::normal_distribution<float> g;
    std::vector<float> v(n);
    for (auto& x : v) x = g(rng);
    return v;
}

double l2(std::span<const float> a, std::span<const float> b) {
    double s = 0.0;
    for (size_t i = 0; i < a.size(); ++i) s += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    return std::sqrt(s);
}

/// min over the patterns of ‖T_S q − x‖.
double pattern_distance(std::span<const float> q, std::span<const float> x,
                        const stages::DescriptorOptions& o, bool mirror) {
    const auto patterns = stages::sign_patterns(o, mirror);
    const auto t = stages::transformed_queries(q, o, patterns);
    double best = INFINITY;
    for (size_t p = 0; p < patterns.size(); ++p)
        best = std::min(best, l2({t.data() + p * q.size(), q.size()}, x));
    return best;
}

std::array<double, 9> diag(int pattern) {
    return {(pattern & 1) ? -1.0 : 1.0, 0, 0, 0, (pattern & 2) ? -1.0 : 1.0, 0,
            0, 0, (pattern & 4) ? -1.0 : 1.0};
}

/// The descriptor row of a phantom under `config`, the image's direction replaced by `dir`.
std::vector<float> phantom_descriptor(const std::string& id, const engine::Config& config,
                                      const std::array<double, 9>& dir) {
    engine::LabelImage image = engine::demo_phantom(id).image;
    image.frame.direction = dir;
    engine::ObjectRecord r;
    stages::run_pipeline(image, 0, config, r);
    return r.descriptors;
}

}  // namespace

TEST(DescriptorSpaceTest, parts_cover_every_dimension) {
    using K = stages::DescriptorKind;
    for (K kind : {K::singular_values, K::energies, K::normalized_energies, K::aligned}) {
        stages::DescriptorOptions o;
        o.kind = kind;
        o.degree = 6;
        o.aligned_degree = 4;
        const auto parts = stages::descriptor_parts(o);
        EXPECT_EQ(static_cast<int32_t>(parts.size()), stages::descriptor_dimension(o));
        EXPECT_EQ(stages::pattern_factors(o, 5).size(), parts.size());
        EXPECT_EQ(stages::sign_patterns(o, true).size(), kind == K::aligned ? 8u : 1u);
    }
    const auto o = aligned(3);
    EXPECT_EQ(stages::descriptor_dimension(o), 6 + 3 * 15);
    const auto parts = stages::descriptor_parts(o);
    EXPECT_EQ(parts[0], stages::DistancePart::size);
    EXPECT_EQ(parts[5], stages::DistancePart::shape);
    EXPECT_EQ(parts[6], stages::DistancePart::low_degrees);                 // l = 1
    EXPECT_EQ(parts[6 + 3 * 8 - 1], stages::DistancePart::low_degrees);     // l = 2, m = 2
    EXPECT_EQ(parts[6 + 3 * 8], stages::DistancePart::high_degrees);        // l = 3, m = −3
    EXPECT_EQ(stages::sign_patterns(o, false), (std::vector<int32_t>{0, 3, 5, 6}));
    EXPECT_EQ(stages::pattern_name(6), "diag(+1,-1,-1)");
    EXPECT_THROW((void)stages::pattern_factors(o, 8), engine::InvalidInput);
}

// The factors are the exact action of S on object and parameter space: the expansion of
// S·x(S u), computed by quadrature, equals the coefficients times the factors.
TEST(DescriptorSpaceTest, factors_are_the_sign_pattern_applied_to_object_and_parameters) {
    const int32_t n = 5;
    std::mt19937_64 rng(3);
    std::normal_distribution<double> g;
    std::vector<double> c(3 * static_cast<size_t>(stages::sh_count(n)));
    for (auto& x : c) x = g(rng);
    for (int k = 0; k < 3; ++k) c[static_cast<size_t>(k)] = 0.0;
    const auto o = aligned(n);
    for (int p = 0; p < 8; ++p) {
        SCOPED_TRACE(p);
        const auto t = stages::transform_expansion(c, n, diag(p), diag(p), {0, 0, 0}, 1.0);
        const auto f = stages::pattern_factors(o, p);
        for (size_t a = 3; a < c.size(); ++a)
            EXPECT_NEAR(t[a], f[a - 3 + 6] * c[a], 1e-12) << "coefficient " << a / 3;
    }
}

TEST(DescriptorSpaceTest, distance_invariant_when_an_object_is_transformed_by_any_pattern) {
    std::mt19937_64 rng(11);
    const auto o = aligned(3);
    const auto dim = static_cast<size_t>(stages::descriptor_dimension(o));
    for (int trial = 0; trial < 20; ++trial) {
        const auto q = random_vector(dim, rng);
        const auto x = random_vector(dim, rng);
        const double mirror = pattern_distance(q, x, o, true);
        const double proper = pattern_distance(q, x, o, false);
        for (int p = 0; p < 8; ++p) {
            const int32_t pattern = p;
            const auto tx = stages::transformed_queries(x, o, {&pattern, 1});
            EXPECT_NEAR(pattern_distance(q, tx, o, true), mirror, 1e-9);
            // The rotations form a group: a rotated object keeps its distance without mirror.
            if (std::popcount(static_cast<unsigned>(p)) % 2 == 0) {
                EXPECT_NEAR(pattern_distance(q, tx, o, false), proper, 1e-9);
            }
            // Symmetric: the pattern of q to x is the inverse (itself) of x to q.
            EXPECT_NEAR(pattern_distance(tx, q, o, true), mirror, 1e-9);
        }
    }
}

TEST(DescriptorSpaceTest, explain_parts_add_up_to_the_distance) {
    std::mt19937_64 rng(5);
    const auto o = aligned(4);
    const auto parts = stages::descriptor_parts(o);
    for (int trial = 0; trial < 10; ++trial) {
        const auto q = random_vector(parts.size(), rng);
        const auto x = random_vector(parts.size(), rng);
        const auto e = stages::explain_distance(q, x, parts);
        EXPECT_NEAR(e.total(), l2(q, x), 1e-9 * l2(q, x));
        for (double v : e.part) EXPECT_GE(v, 0.0);
    }
    const auto q = random_vector(parts.size(), rng);
    EXPECT_EQ(stages::explain_distance(q, q, parts).total(), 0.0);
    EXPECT_THROW((void)stages::explain_distance(q, std::span<const float>(q).first(3), parts),
                 engine::InvalidInput);
}

TEST(DescriptorSpaceTest, size_and_shape_features) {
    EXPECT_NEAR(stages::volume_size(4.0 * std::numbers::pi / 3.0 * 8.0), 2.0, 1e-12);
    EXPECT_THROW((void)stages::volume_size(0.0), engine::InvalidInput);
    // A size-normalized descriptor does not change when the coefficients scale with the size.
    std::vector<double> c(3 * 16, 0.5);
    std::vector<double> c2 = c;
    for (double& x : c2) x *= 3.0;
    const auto a = stages::normalized_energies(c, 3, 5, 2.0);
    const auto b = stages::normalized_energies(c2, 3, 5, 6.0);
    ASSERT_EQ(a.size(), 6u);
    for (size_t i = 1; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-12);
    EXPECT_NEAR(b[0] - a[0], stages::kSizeWeight * std::log(3.0), 1e-12);
    EXPECT_EQ(a[4], 0.0);  // degree 4 > the coefficients' 3
    const std::array<double, 5> whole{1, 2, 3, 4, 5};
    const auto d = stages::aligned_descriptor(c, 3, 4, 1.0, 2.0, whole, 0.5);
    ASSERT_EQ(d.size(), 6u + 3u * 24u);
    EXPECT_EQ(d[1], 0.5);
    EXPECT_EQ(d[6], 0.25);
    EXPECT_EQ(d.back(), 0.0);
}

// A phantom rotated in space (its image's direction a rotation: no resampling) comes back
// first among the phantoms; a mirror image (direction a reflection) needs --mirror's patterns.
TEST(DescriptorSpaceTest, rotated_phantom_first_and_mirror_finds_the_reflection) {
    engine::Config config;
    ASSERT_EQ(config.descriptors.kind, "aligned");
    const char* ids[] = {"ellipsoid", "cube_concavity", "bar", "bent_bar", "protrusions"};
    const std::array<double, 9> identity{1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::vector<float> rows;
    for (const char* id : ids) {
        const auto d = phantom_descriptor(id, config, identity);
        rows.insert(rows.end(), d.begin(), d.end());
    }
    const auto o = stages::descriptor_options(config);
    const int64_t dim = stages::descriptor_dimension(o);
    ASSERT_EQ(static_cast<int64_t>(rows.size()), 5 * dim);
    const auto read = [&](int64_t first, int64_t count, float* out) {
        std::copy_n(rows.data() + first * dim, count * dim, out);
    };
    const Eigen::Matrix3d r =
        (Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())).toRotationMatrix();
    std::array<double, 9> rotated{};
    for (int i = 0; i < 9; ++i) rotated[static_cast<size_t>(i)] = r(i / 3, i % 3);
    std::array<double, 9> reflected = rotated;
    for (int i = 0; i < 3; ++i) reflected[static_cast<size_t>(3 * i)] *= -1.0;  // r · diag(−1,1,1)
    stages::SearchOptions so;
    so.k = 5;
    for (int which : {1, 3}) {  // cube_concavity, bent_bar: no mirror symmetry in every plane
        SCOPED_TRACE(ids[which]);
        const auto q = phantom_descriptor(ids[which], config, rotated);
        const auto found = stages::exact_knn_min(
            5, dim, read, stages::transformed_queries(q, o, stages::sign_patterns(o, false)), so);
        ASSERT_FALSE(found.empty());
        EXPECT_EQ(found[0].row, which);
        EXPECT_LT(found[0].distance, 0.05 * found[1].distance);
        const auto m = phantom_descriptor(ids[which], config, reflected);
        const auto mirrored = stages::exact_knn_min(
            5, dim, read, stages::transformed_queries(m, o, stages::sign_patterns(o, true)), so);
        EXPECT_EQ(mirrored[0].row, which);
        EXPECT_LT(mirrored[0].distance, 0.05 * mirrored[1].distance);
    }
}
