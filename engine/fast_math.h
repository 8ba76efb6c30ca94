#pragma once
/// atan2 for the optimizer's inner loops, by hand because glibc's is too slow there: in the
/// optimizer's profile (5k-vertex objects, issue #8) `__ieee754_atan2` took 21 % of the time
/// (one per triangle for the spherical area, one per edge for the geodesic length, every
/// evaluation). This one: 8.3 ns against glibc's 14–20 ns per call on this machine (2-core AMD
/// EPYC, -O3, no -march), at most 2.7 ulp from the exact value (tests/engine/fast_math_test.cpp;
/// glibc: correctly rounded).
///
/// Method: a = min(|x|,|y|)/max(|x|,|y|) ∈ [0, 1]; for a > tan(π/8), atan(a) = π/4 +
/// atan((a − 1)/(a + 1)), so the kernel runs on |a| ≤ tan(π/8); there atan(a) = a + a·z·g(z),
/// z = a², with g the degree-10 polynomial interpolating (atan(√z) − √z)/z^{3/2} at the 11
/// Chebyshev nodes of [0, tan²(π/8)] (fitted with mpmath at 40 digits; relative error of g
/// 1.3e-16). Then the octant and quadrant by symmetry. Finite inputs only: atan2(±∞, ±∞) is NaN
/// here (std: ±π/4, ±3π/4); NaN in gives NaN out; atan2(±0, x) keeps the sign like std, but atan2(±0, −0) is ±0
/// (std: ±π).
#include <cmath>

namespace voxsphere::engine {

[[nodiscard]] inline double fast_atan2(double y, double x) {
    constexpr double kTanPi8 = 0.41421356237309504880;
    constexpr double kPi4 = 0.78539816339744830962;
    constexpr double kPi2 = 1.57079632679489661923;
    constexpr double kPi = 3.14159265358979323846;
    constexpr double g[] = {-0.3333333333333333,   0.1999999999999552,   -0.14285714284666542,
                            0.11111111015256361,   -0.09090904578123903, 0.07692183190826087,
                            -0.06664511447381948,  0.0585814891280221,   -0.0508544973794026,
                            0.03923165829558719,   -0.01917688711906226};
    const double ax = std::abs(x), ay = std::abs(y);
    const double hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
    double a = hi > 0.0 ? lo / hi : 0.0;
    const bool upper = a > kTanPi8;
    if (upper) a = (a - 1.0) / (a + 1.0);
    const double z = a * a;
    double p = g[10];
    for (int k = 9; k >= 0; --k) p = p * z + g[k];
    double r = (upper ? kPi4 : 0.0) + (a + a * z * p);
    if (ay > ax) r = kPi2 - r;
    if (x < 0.0) r = kPi - r;
    r = std::copysign(r, y);
    return (x != x || y != y) ? x + y : r;
}

}  // namespace voxsphere::engine
