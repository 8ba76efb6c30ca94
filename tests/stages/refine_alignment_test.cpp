#include "stages/refine_alignment.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "engine/errors.h"
#include "stages/descriptor_space.h"
#include "stages/descriptors.h"
#include "stages/sh_fit.h"

using namespace voxsphere;

namespace {

std::vector<double> random_expansion(int32_t degree, std::mt19937_64& rng) {
    std::normal_distribution<double> g;
    std::vector<double> c(3 * static_cast<size_t>(stages::sh_count(degree)));
    for (size_t i = 3; i < c.size(); ++i) c[i] = g(rng) / (1.0 + static_cast<double>(i) / 6.0);
    return c;
}

/// min over the patterns of ‖A − T_p B‖ (no rotation): the unrefined coefficient distance.
double pattern_distance(const std::vector<double>& a, const std::vector<double>& b,
                        int32_t degree, std::span<const int32_t> patterns) {
    double best = INFINITY;
    for (int32_t p : patterns) {
        const auto f = stages::coefficient_pattern_factors(degree, p);
        double s = 0.0;
        for (size_t i = 3; i < a.size(); ++i) s += (a[i] - f[i] * b[i]) * (a[i] - f[i] * b[i]);
        best = std::min(best, std::sqrt(s));
    }
    return best;
}

std::array<double, 9> to_array(const Eigen::Matrix3d& m) {
    std::array<double, 9> a{};
    for (int i = 0; i < 9; ++i) a[static_cast<size_t>(i)] = m(i / 3, i % 3);
    return a;
}

}  // namespace

TEST(RefineAlignmentTest, never_above_the_unrefined_pattern_distance) {
    stages::RefineOptions o;
    o.degree = 4;
    o.steps = 3;
    const stages::RotationGrid grid(o);
    EXPECT_EQ(grid.size(), 27);
    const std::vector<int32_t> all{0, 1, 2, 3, 4, 5, 6, 7};
    std::mt19937_64 rng(6);
    for (int trial = 0; trial < 10; ++trial) {
        const auto a = random_expansion(4, rng);
        const auto b = random_expansion(4, rng);
        EXPECT_LE(stages::refined_distance(grid, a, b, all),
                  pattern_distance(a, b, 4, all) + 1e-12);
        EXPECT_NEAR(stages::refined_distance(grid, a, a, all), 0.0, 1e-6);
    }
}

// B is A seen in another frame: a sign pattern applied to object and parameters, a parameter
// rotation on the grid and any object rotation: the refined distance finds it (≈ 0), the plain
// pattern distance does not.
TEST(RefineAlignmentTest, finds_a_rotated_frame) {
    const stages::RefineOptions o;  // degree 5, ±0.35 rad, 7 steps
    const stages::RotationGrid grid(o);
    std::mt19937_64 rng(8);
    const auto a = random_expansion(o.degree, rng);
    const Eigen::Matrix3d q =
        Eigen::AngleAxisd(0.35 * std::sqrt(3.0), Eigen::Vector3d(1, 1, 1).normalized())
            .toRotationMatrix();  // the grid's corner (0.35, 0.35, 0.35)
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.2, -0.5, 0.8).normalized()).toRotationMatrix();
    auto b = stages::transform_expansion(a, o.degree, to_array(r), to_array(q), {0, 0, 0}, 1.0);
    const auto f = stages::coefficient_pattern_factors(o.degree, 5);
    for (size_t i = 0; i < b.size(); ++i) b[i] *= f[i];
    const std::vector<int32_t> proper{0, 3, 5, 6};
    EXPECT_LT(stages::refined_distance(grid, a, b, proper), 1e-6);
    EXPECT_GT(pattern_distance(a, b, o.degree, proper), 0.1);
    EXPECT_THROW((void)stages::refined_distance(grid, a, std::span<const double>(b).first(6),
                                                proper),
                 engine::InvalidInput);
    stages::RefineOptions bad;
    bad.steps = 0;
    EXPECT_THROW((void)stages::RotationGrid(bad), engine::InvalidInput);
}
