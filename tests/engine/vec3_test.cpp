// engine::orientation, the flip test of every sphere map, on the triangles where the plain
// a·(b × c) fails: edges of 1e-9 rad (det ~1e-18, below that form's rounding error of ~1e-16),
// as inside the resolved clusters of large objects' maps (session 22: brain1 label 7).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engine/vec3.h"

namespace voxsphere {
namespace {

using engine::Vec3;

Vec3 unit(const Vec3& x) {
    const double n = engine::norm(x);
    return {x[0] / n, x[1] / n, x[2] / n};
}

/// A triangle of unit vectors near the random direction c: corners c, c + h·e1, c + h·(s·e2)
/// (s = ±1) normalized, so its orientation is s. With h = 1e-9 the rounding of the stored
/// corners changes det by ~1e-25, far below |det| ~ h² = 1e-18: the sign is known.
struct Tiny {
    Vec3 a, b, c;
    int sign;
};

Tiny tiny(std::mt19937_64& rng, double h) {
    std::normal_distribution<double> g;
    std::uniform_int_distribution<int> coin(0, 1);
    const Vec3 c = unit({g(rng), g(rng), g(rng)});
    const Vec3 e1 = unit(engine::cross(c, unit({g(rng), g(rng), g(rng)})));
    const Vec3 e2 = engine::cross(c, e1);
    const int s = coin(rng) == 0 ? 1 : -1;
    Tiny t;
    t.a = c;
    t.b = unit({c[0] + h * e1[0], c[1] + h * e1[1], c[2] + h * e1[2]});
    t.c = unit({c[0] + s * h * e2[0], c[1] + s * h * e2[1], c[2] + s * h * e2[2]});
    t.sign = s;
    return t;
}

TEST(Vec3Test, orientation_has_the_right_sign_on_triangles_of_1e_9_rad) {
    std::mt19937_64 rng(22);
    int wrong = 0, naive_wrong = 0;
    constexpr int kTrials = 20'000;
    for (int i = 0; i < kTrials; ++i) {
        const Tiny t = tiny(rng, 1e-9);
        // Cyclic rotations are the same triangle: all three must agree.
        for (const double d : {engine::orientation(t.a, t.b, t.c),
                               engine::orientation(t.b, t.c, t.a),
                               engine::orientation(t.c, t.a, t.b)})
            wrong += (d > 0.0 ? 1 : -1) != t.sign;
        naive_wrong += (engine::det3(t.a, t.b, t.c) > 0.0 ? 1 : -1) != t.sign;
    }
    EXPECT_EQ(wrong, 0);
    // The case is one where it matters: the plain form is close to a coin toss here.
    EXPECT_GT(naive_wrong, kTrials / 10);
}

TEST(Vec3Test, orientation_equals_det_on_ordinary_triangles_and_gives_tiny_areas) {
    std::mt19937_64 rng(5);
    for (int i = 0; i < 1000; ++i) {
        const Tiny t = tiny(rng, 0.1);
        const double d = engine::orientation(t.a, t.b, t.c);
        EXPECT_NEAR(d, engine::det3(t.a, t.b, t.c), 1e-15);
        EXPECT_EQ(d > 0.0 ? 1 : -1, t.sign);
    }
    // Signed area of a right triangle with legs h: ≈ ±h²/2, to the relative 1e-6 that the
    // corners' rounding (1e-16 of 1e-9) allows.
    for (int i = 0; i < 1000; ++i) {
        const Tiny t = tiny(rng, 1e-9);
        const double e = engine::signed_spherical_area(t.a, t.b, t.c);
        EXPECT_NEAR(e / (t.sign * 0.5e-18), 1.0, 1e-6);
    }
}

}  // namespace
}  // namespace voxsphere
