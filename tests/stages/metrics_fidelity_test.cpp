// The fidelity measures of stages/metrics.h: the stretch of a map (Sander et al. 2001, with the
// surface scaled to area 4π as Praun & Hoppe 2003) and the held-back-points error of a fit.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "stages/metrics.h"
#include "stages/reconstruct.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {
namespace {

constexpr double kPi = std::numbers::pi;

/// Σ of the chord triangles' areas of a sphere mesh.
double chord_area(const SphereMesh& m) { return mesh_area(m.vertices, m.triangles); }

/// The ellipsoid x²/a² + y²/b² + z²/c² = 1 as the radial graph r(u)·u of the unit sphere.
struct RadialEllipsoid {
    double a, b, c;
    [[nodiscard]] double q(const double* u) const {  // uᵀMu, M = diag(1/a², 1/b², 1/c²)
        return u[0] * u[0] / (a * a) + u[1] * u[1] / (b * b) + u[2] * u[2] / (c * c);
    }
    [[nodiscard]] double radius(const double* u) const { return 1.0 / std::sqrt(q(u)); }
    /// |∇_T r|² on the sphere: r⁶ (|Mu|² − (uᵀMu)²).
    [[nodiscard]] double gradient_sq(const double* u) const {
        const double mu[3] = {u[0] / (a * a), u[1] / (b * b), u[2] / (c * c)};
        const double r = radius(u);
        const double qq = q(u);
        const double mu2 = mu[0] * mu[0] + mu[1] * mu[1] + mu[2] * mu[2];
        return std::pow(r, 6) * std::max(mu2 - qq * qq, 0.0);
    }
    [[nodiscard]] std::vector<double> surface(const SphereMesh& m) const {
        std::vector<double> v(m.vertices.size());
        for (size_t i = 0; i < v.size(); i += 3) {
            const double r = radius(&m.vertices[i]);
            for (size_t k = 0; k < 3; ++k) v[i + k] = r * m.vertices[i + k];
        }
        return v;
    }
};

/// L2 and L∞ stretch of the radial parametrization u ↦ r(u)u by quadrature of the closed-form
/// metric G = r²I + ∇r∇rᵀ (tangent frame): Γ² + γ² = s²(2r² + |∇r|²), dA = r·sqrt(r² + |∇r|²) dΩ,
/// Γ = s·sqrt(r² + |∇r|²), s² = 4π/A (midpoint rule in θ and φ).
std::array<double, 2> analytic_stretch(const RadialEllipsoid& e) {
    const int nt = 800, np = 1600;
    double area = 0.0, weighted = 0.0, largest = 0.0;
    for (int i = 0; i < nt; ++i) {
        const double theta = kPi * (i + 0.5) / nt;
        for (int j = 0; j < np; ++j) {
            const double phi = 2.0 * kPi * (j + 0.5) / np;
            const double u[3] = {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                 std::cos(theta)};
            const double r = e.radius(u), g2 = e.gradient_sq(u);
            const double d_omega = std::sin(theta) * (kPi / nt) * (2.0 * kPi / np);
            const double da = r * std::sqrt(r * r + g2) * d_omega;
            area += da;
            weighted += 0.5 * (2.0 * r * r + g2) * da;
            largest = std::max(largest, std::sqrt(r * r + g2));
        }
    }
    const double s2 = 4.0 * kPi / area;
    return {std::sqrt(s2 * weighted / area), std::sqrt(s2) * largest};
}

std::vector<double> rotated(const std::vector<double>& p, const std::array<double, 9>& r) {
    std::vector<double> out(p.size());
    for (size_t i = 0; i < p.size(); i += 3)
        for (size_t k = 0; k < 3; ++k)
            out[i + k] = r[3 * k] * p[i] + r[3 * k + 1] * p[i + 1] + r[3 * k + 2] * p[i + 2];
    return out;
}

/// A rotation from a seeded random unit quaternion.
std::array<double, 9> random_rotation(uint32_t seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    double q[4] = {n(rng), n(rng), n(rng), n(rng)};
    const double l = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (double& x : q) x /= l;
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    return {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
            2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
}

TEST(StretchTest, triangle_singular_values_of_a_known_affine_map) {
    // Domain: the unit right triangle; surface: the same stretched 2× along x, 0.5× along y,
    // then rotated and moved in space: Γ = 2, γ = 0.5 whatever the rotation.
    const double ua[3] = {0, 0, 0}, ub[3] = {1, 0, 0}, uc[3] = {0, 1, 0};
    const std::vector<double> q = rotated({0, 0, 0, 2, 0, 0, 0, 0.5, 0}, random_rotation(3));
    std::vector<double> moved = q;
    for (size_t i = 0; i < moved.size(); ++i) moved[i] += 10.0 * static_cast<double>(i % 3 + 1);
    const TriangleStretch s =
        triangle_stretch(ua, ub, uc, &moved[0], &moved[3], &moved[6], 1.0);
    EXPECT_NEAR(s.largest, 2.0, 1e-12);
    EXPECT_NEAR(s.smallest, 0.5, 1e-12);
    EXPECT_NEAR(s.mean_square, (4.0 + 0.25) / 2.0, 1e-12);
    // A shear: (s, t) ↦ (s + t, t) has singular values φ and 1/φ (golden ratio).
    const double sa[3] = {0, 0, 0}, sb[3] = {1, 0, 0}, sc[3] = {1, 1, 0};
    const TriangleStretch sh = triangle_stretch(ua, ub, uc, sa, sb, sc, 3.0);
    const double golden = (1.0 + std::sqrt(5.0)) / 2.0;
    EXPECT_NEAR(sh.largest, 3.0 * golden, 1e-12);
    EXPECT_NEAR(sh.smallest, 3.0 / golden, 1e-12);
    // A collapsed domain triangle: infinite stretch.
    EXPECT_TRUE(std::isinf(triangle_stretch(ua, ub, ub, sa, sb, sc, 1.0).largest));
}

TEST(StretchTest, identity_map_of_a_sphere_mesh_tends_to_one) {
    double previous = std::numeric_limits<double>::infinity();
    for (int32_t level = 1; level <= 5; ++level) {
        const SphereMesh m = icosphere(level);
        const engine::MapMetrics mm = compute_map_metrics(m.vertices, m.triangles, m.vertices);
        // The surface is the chord mesh scaled to 4π: every triangle is scaled by the same
        // sqrt(4π/Σ chord areas), so L2 = L∞ = that factor, > 1, falling to 1 as h².
        const double expected = std::sqrt(4.0 * kPi / chord_area(m));
        EXPECT_NEAR(mm.stretch_l2, expected, 1e-12) << "level " << level;
        EXPECT_NEAR(mm.stretch_linf, expected, 1e-12) << "level " << level;
        EXPECT_GT(mm.stretch_l2, 1.0);
        EXPECT_LT(mm.stretch_l2, previous);
        previous = mm.stretch_l2;
    }
    EXPECT_LT(previous - 1.0, 1e-3);  // level 5: 20,480 triangles
}

TEST(StretchTest, radial_ellipsoid_matches_the_analytic_integral) {
    const RadialEllipsoid e{2.0, 1.2, 0.7};
    const auto exact = analytic_stretch(e);
    ASSERT_GT(exact[0], 1.05);  // far from an isometry: a real test of the weighting
    double error_before = std::numeric_limits<double>::infinity();
    for (int32_t level = 4; level <= 6; ++level) {
        const SphereMesh m = icosphere(level);
        const auto v = e.surface(m);
        const engine::MapMetrics mm = compute_map_metrics(v, m.triangles, m.vertices);
        const double error = std::abs(mm.stretch_l2 - exact[0]) / exact[0];
        std::printf("level %d: L2 %.6f, Linf %.6f (analytic %.6f, %.6f)\n", level, mm.stretch_l2,
                    mm.stretch_linf, exact[0], exact[1]);
        EXPECT_LT(error, error_before) << "level " << level;  // converges with refinement
        error_before = error;
        if (level == 6) {
            EXPECT_LT(error, 1e-3) << mm.stretch_l2 << " vs " << exact[0];
            EXPECT_NEAR(mm.stretch_linf, exact[1], 5e-3 * exact[1]);
        }
    }
}

TEST(StretchTest, invariant_under_rotation_of_the_map_and_of_the_surface) {
    const RadialEllipsoid e{1.6, 1.1, 0.8};
    const SphereMesh m = icosphere(4);
    const auto v = e.surface(m);
    const engine::MapMetrics base = compute_map_metrics(v, m.triangles, m.vertices);
    const auto turned_map = rotated(m.vertices, random_rotation(11));
    const auto turned_surface = rotated(v, random_rotation(12));
    for (const auto& [surface, sphere] :
         {std::pair{&v, &turned_map}, std::pair{&turned_surface, &m.vertices},
          std::pair{&turned_surface, &turned_map}}) {
        const engine::MapMetrics r = compute_map_metrics(*surface, m.triangles, *sphere);
        EXPECT_NEAR(r.stretch_l2, base.stretch_l2, 1e-12 * base.stretch_l2);
        EXPECT_NEAR(r.stretch_linf, base.stretch_linf, 1e-12 * base.stretch_linf);
    }
    // A rotation of the map changes the map, not its stretch: the same for a scaled surface.
    std::vector<double> scaled = v;
    for (double& x : scaled) x *= 7.5;
    const engine::MapMetrics s = compute_map_metrics(scaled, m.triangles, m.vertices);
    EXPECT_NEAR(s.stretch_l2, base.stretch_l2, 1e-12 * base.stretch_l2);
}

TEST(StretchTest, bit_identical_at_any_thread_count) {
    const RadialEllipsoid e{1.9, 1.0, 0.6};
    const SphereMesh m = icosphere(5);
    const auto v = e.surface(m);
    auto at_threads = [&](int threads) {
        const tbb::global_control c(tbb::global_control::max_allowed_parallelism,
                                    static_cast<size_t>(threads));
        return compute_map_metrics(v, m.triangles, m.vertices);
    };
    const auto one = at_threads(1), two = at_threads(2);
    EXPECT_EQ(one.stretch_l2, two.stretch_l2);
    EXPECT_EQ(one.stretch_linf, two.stretch_linf);
}

/// A bumpy star-shaped surface over a sphere mesh: r(u) = 1 + 0.25 sin(4x) cos(3y) + 0.15 z³.
std::vector<double> bumpy(const SphereMesh& m) {
    std::vector<double> v(m.vertices.size());
    for (size_t i = 0; i < v.size(); i += 3) {
        const double* u = &m.vertices[i];
        const double r = 1.0 + 0.25 * std::sin(4.0 * u[0]) * std::cos(3.0 * u[1]) +
                         0.15 * u[2] * u[2] * u[2];
        for (size_t k = 0; k < 3; ++k) v[i + k] = r * u[k];
    }
    return v;
}

TEST(HeldbackTest, chord_sag_of_the_identity_fit) {
    // x(u) = u is exact at degree 1: the vertex error is 0 and the held-back error is the
    // distance from each chord triangle's centroid c to the sphere, 1 − |c|.
    const SphereMesh m = icosphere(3);
    ShFitOptions o;
    o.degree = 2;
    const auto fit = fit_sh(m.vertices, m.vertices, o);
    const int32_t degrees[] = {1, 2};
    const auto errors = reconstruction_errors(m.vertices, m.triangles, m.vertices,
                                              fit.coefficients, fit.degree, degrees, 0.5, 1.0);
    double sq = 0.0, mx = 0.0;
    const size_t nf = m.triangles.size() / 3;
    for (size_t t = 0; t < nf; ++t) {
        double c[3] = {0, 0, 0};
        for (size_t k = 0; k < 3; ++k)
            for (size_t d = 0; d < 3; ++d)
                c[d] += m.vertices[3 * static_cast<size_t>(m.triangles[3 * t + k]) + d] / 3.0;
        const double sag = 1.0 - std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        sq += sag * sag;
        mx = std::max(mx, sag);
    }
    for (const auto& e : errors) {
        EXPECT_LT(e.rms, 1e-12);
        EXPECT_NEAR(e.heldback_rms, std::sqrt(sq / static_cast<double>(nf)), 1e-12);
        EXPECT_NEAR(e.heldback_max, mx, 1e-12);
        EXPECT_DOUBLE_EQ(e.heldback_rms_voxels, e.heldback_rms / 0.5);
        EXPECT_DOUBLE_EQ(e.heldback_max_voxels, e.heldback_max / 0.5);
    }
}

TEST(HeldbackTest, overfitting_between_vertices_shows) {
    // A coarse mesh (162 vertices) and the highest degree its samples allow (11: 144 unknowns
    // per coordinate), no regularization: the fit nearly interpolates the vertices and swings
    // between them. A low degree on the same mesh does not.
    const SphereMesh m = icosphere(2);
    const auto v = bumpy(m);
    auto errors_at = [&](int32_t degree, double lambda) {
        ShFitOptions o;
        o.degree = fit_degree(static_cast<int64_t>(m.vertices.size() / 3), degree);
        o.regularization = lambda;
        const auto fit = fit_sh(m.vertices, v, o);
        return reconstruction_error(v, m.triangles, m.vertices, fit.coefficients, fit.degree,
                                    fit.degree, 1.0, 1.0);
    };
    const auto high = errors_at(11, 0.0);
    EXPECT_GT(high.heldback_rms, 4.0 * high.rms) << high.heldback_rms << " vs " << high.rms;
    std::printf("coarse mesh: degree %d vertex RMS %.3g, held-back %.3g\n", 11, high.rms,
                high.heldback_rms);
    const auto low = errors_at(4, 0.0);
    EXPECT_LT(low.heldback_rms, 2.0 * low.rms) << low.heldback_rms << " vs " << low.rms;
    // The same degree on a fine mesh of the same shape: the fit follows the shape between the
    // vertices, and what is left at the centroids is mostly the flat triangles' own distance
    // to the smooth shape.
    const SphereMesh fine = icosphere(4);
    const auto vf = bumpy(fine);
    ShFitOptions o;
    o.degree = 11;
    const auto fit = fit_sh(fine.vertices, vf, o);
    const auto e = reconstruction_error(vf, fine.triangles, fine.vertices, fit.coefficients,
                                        fit.degree, fit.degree, 1.0, 1.0);
    EXPECT_LT(e.heldback_rms, 0.1 * high.heldback_rms) << e.heldback_rms << " vs "
                                                         << high.heldback_rms;
}

TEST(HeldbackTest, bit_identical_at_any_thread_count) {
    const SphereMesh m = icosphere(6);  // 81,920 triangles: more than one block of centroids
    const auto v = bumpy(m);
    ShFitOptions o;
    o.degree = 8;
    const auto fit = fit_sh(m.vertices, v, o);
    auto at_threads = [&](int threads) {
        const tbb::global_control c(tbb::global_control::max_allowed_parallelism,
                                    static_cast<size_t>(threads));
        return reconstruction_error(v, m.triangles, m.vertices, fit.coefficients, fit.degree,
                                    fit.degree, 1.0, 1.0);
    };
    const auto one = at_threads(1), two = at_threads(2);
    EXPECT_EQ(one.heldback_rms, two.heldback_rms);
    EXPECT_EQ(one.heldback_max, two.heldback_max);
    EXPECT_TRUE(std::isfinite(one.heldback_rms));
}

}  // namespace
}  // namespace voxsphere::stages
