// engine::fast_atan2 against the long-double atan2l: ulp error over random arguments of all
// magnitudes and signs, the arguments the optimizer passes (small det over den ≈ 3, short
// geodesics), and the special values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "engine/fast_math.h"

namespace voxsphere {
namespace {

/// |f − exact| in units of the last place of the exact value.
double ulps(double f, long double exact) {
    const double e = static_cast<double>(exact);
    const double ulp = std::nextafter(std::abs(e), std::numeric_limits<double>::infinity()) -
                       std::abs(e);
    return static_cast<double>(std::abs(static_cast<long double>(f) - exact)) / ulp;
}

TEST(FastMathTest, atan2_is_within_3_ulp_everywhere) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> mantissa(-1.0, 1.0), exponent(-30.0, 30.0);
    double worst = 0.0;
    for (int i = 0; i < 2'000'000; ++i) {
        const double y = mantissa(rng) * std::pow(10.0, exponent(rng));
        const double x = mantissa(rng) * std::pow(10.0, exponent(rng));
        worst = std::max(worst, ulps(engine::fast_atan2(y, x),
                                     atan2l(static_cast<long double>(y), x)));
    }
    EXPECT_LT(worst, 3.0);
    EXPECT_GT(worst, 0.0);  // it is an approximation: exact everywhere would be suspicious
}

TEST(FastMathTest, atan2_on_the_optimizers_arguments) {
    std::mt19937_64 rng(8);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    double worst = 0.0;
    for (int i = 0; i < 1'000'000; ++i) {
        // Spherical triangle: det ∈ (−1e-2, 1e-2), den near 3; geodesic: sin small, cos ≈ 1.
        const double det = (unit(rng) - 0.5) * 2e-2 * std::pow(10.0, -6.0 * unit(rng));
        const double den = 2.0 + unit(rng);
        const double angle = 0.3 * std::pow(10.0, -5.0 * unit(rng));
        worst = std::max(worst, ulps(engine::fast_atan2(det, den), atan2l(det, den)));
        worst = std::max(worst, ulps(engine::fast_atan2(std::sin(angle), std::cos(angle)),
                                     atan2l(std::sin(angle), std::cos(angle))));
    }
    EXPECT_LT(worst, 2.0);
}

TEST(FastMathTest, atan2_special_values) {
    constexpr double pi = 3.14159265358979323846;
    EXPECT_EQ(engine::fast_atan2(0.0, 0.0), 0.0);
    EXPECT_EQ(engine::fast_atan2(0.0, 1.0), 0.0);
    EXPECT_TRUE(std::signbit(engine::fast_atan2(-0.0, 1.0)));
    EXPECT_DOUBLE_EQ(engine::fast_atan2(0.0, -1.0), pi);
    EXPECT_DOUBLE_EQ(engine::fast_atan2(-0.0, -1.0), -pi);
    EXPECT_DOUBLE_EQ(engine::fast_atan2(1.0, 0.0), pi / 2);
    EXPECT_DOUBLE_EQ(engine::fast_atan2(-1.0, 0.0), -pi / 2);
    EXPECT_DOUBLE_EQ(engine::fast_atan2(1.0, 1.0), pi / 4);
    EXPECT_DOUBLE_EQ(engine::fast_atan2(-1.0, -1.0), -3 * pi / 4);
    EXPECT_EQ(engine::fast_atan2(1.0, std::numeric_limits<double>::infinity()), 0.0);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    EXPECT_TRUE(std::isnan(engine::fast_atan2(nan, 1.0)));
    EXPECT_TRUE(std::isnan(engine::fast_atan2(1.0, nan)));
    EXPECT_TRUE(std::isnan(engine::fast_atan2(nan, nan)));
}

}  // namespace
}  // namespace voxsphere
