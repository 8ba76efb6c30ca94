#include "stages/sh_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "engine/errors.h"

namespace voxsphere::stages {
namespace {

constexpr double kPi = std::numbers::pi;

/// Gauss–Legendre nodes and weights on [−1, 1] by Newton on P_n (three-term recurrence).
void gauss_legendre(int n, std::vector<double>& nodes, std::vector<double>& weights) {
    nodes.assign(static_cast<size_t>(n), 0.0);
    weights.assign(static_cast<size_t>(n), 0.0);
    for (int i = 0; i < n; ++i) {
        double x = std::cos(kPi * (i + 0.75) / (n + 0.5));
        double dp = 0.0;
        for (int iter = 0; iter < 100; ++iter) {
            double p0 = 1.0;
            double p1 = x;
            for (int l = 2; l <= n; ++l) {
                const double p2 = ((2.0 * l - 1.0) * x * p1 - (l - 1.0) * p0) / l;
                p0 = p1;
                p1 = p2;
            }
            dp = n * (x * p1 - p0) / (x * x - 1.0);
            const double dx = p1 / dp;
            x -= dx;
            if (std::abs(dx) < 1e-16) break;
        }
        nodes[static_cast<size_t>(i)] = x;
        weights[static_cast<size_t>(i)] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
}

std::vector<double> unit(double theta, double phi) {
    return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

std::vector<double> random_sphere_points(size_t n, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> normal(0.0, 1.0);
    std::vector<double> p(3 * n);
    for (size_t i = 0; i < n; ++i) {
        double x = normal(rng);
        double y = normal(rng);
        double z = normal(rng);
        const double r = std::sqrt(x * x + y * y + z * z);
        p[3 * i] = x / r;
        p[3 * i + 1] = y / r;
        p[3 * i + 2] = z / r;
    }
    return p;
}

std::vector<double> basis(int32_t degree, const std::vector<double>& u) {
    std::vector<double> out(static_cast<size_t>(sh_count(degree)));
    evaluate_sh(degree, u.data(), out.data());
    return out;
}

TEST(ShFitTest, orthonormal_by_quadrature_to_degree_30) {
    constexpr int32_t L = 30;
    const int nt = 2 * L + 2;
    const int np = 2 * L + 2;
    std::vector<double> nodes;
    std::vector<double> weights;
    gauss_legendre(nt, nodes, weights);
    double weight_sum = 0.0;
    for (double w : weights) weight_sum += w;
    ASSERT_NEAR(weight_sum, 2.0, 1e-14);

    const int k = sh_count(L);
    Eigen::MatrixXd y(nt * np, k);  // rows: quadrature points scaled by √weight
    int row = 0;
    for (int i = 0; i < nt; ++i) {
        const double ct = nodes[static_cast<size_t>(i)];
        const double st = std::sqrt(1.0 - ct * ct);
        for (int j = 0; j < np; ++j) {
            const double phi = 2.0 * kPi * j / np;
            const double u[3] = {st * std::cos(phi), st * std::sin(phi), ct};
            std::vector<double> b(static_cast<size_t>(k));
            evaluate_sh(L, u, b.data());
            const double w = std::sqrt(weights[static_cast<size_t>(i)] * 2.0 * kPi / np);
            for (int c = 0; c < k; ++c) y(row, c) = w * b[static_cast<size_t>(c)];
            ++row;
        }
    }
    const Eigen::MatrixXd gram = y.transpose() * y;
    const double err = (gram - Eigen::MatrixXd::Identity(k, k)).cwiseAbs().maxCoeff();
    EXPECT_LT(err, 1e-10);
}

TEST(ShFitTest, known_low_degree_values) {
    const double c = std::sqrt(3.0 / (4.0 * kPi));
    for (const auto& [theta, phi] : std::vector<std::pair<double, double>>{
             {0.3, 1.1}, {1.9, -2.5}, {2.8, 0.4}, {kPi / 2, kPi / 3}}) {
        const auto b = basis(2, unit(theta, phi));
        const double st = std::sin(theta);
        const double ct = std::cos(theta);
        EXPECT_NEAR(b[sh_index(0, 0)], 1.0 / std::sqrt(4.0 * kPi), 1e-15);
        EXPECT_NEAR(b[sh_index(1, 0)], c * ct, 1e-15);
        EXPECT_NEAR(b[sh_index(1, 1)], c * st * std::cos(phi), 1e-15);
        EXPECT_NEAR(b[sh_index(1, -1)], c * st * std::sin(phi), 1e-15);
        EXPECT_NEAR(b[sh_index(2, 0)], std::sqrt(5.0 / (16.0 * kPi)) * (3.0 * ct * ct - 1.0),
                    1e-15);
        EXPECT_NEAR(b[sh_index(2, 1)], std::sqrt(15.0 / (4.0 * kPi)) * st * ct * std::cos(phi),
                    1e-15);
        EXPECT_NEAR(b[sh_index(2, -2)],
                    std::sqrt(15.0 / (16.0 * kPi)) * st * st * std::sin(2.0 * phi), 1e-15);
    }
}

TEST(ShFitTest, poles_are_zonal) {
    for (double z : {1.0, -1.0}) {
        const std::vector<double> u = {0.0, 0.0, z};
        const auto b = basis(20, u);
        for (int32_t l = 0; l <= 20; ++l) {
            const double expected = std::sqrt((2.0 * l + 1.0) / (4.0 * kPi)) *
                                    ((z < 0 && l % 2 == 1) ? -1.0 : 1.0);
            EXPECT_NEAR(b[sh_index(l, 0)], expected, 1e-13) << "l=" << l;
            for (int32_t m = 1; m <= l; ++m) {
                EXPECT_EQ(b[sh_index(l, m)], 0.0);
                EXPECT_EQ(b[sh_index(l, -m)], 0.0);
            }
        }
    }
}

TEST(ShFitTest, degree_60_finite_and_matches_direct_formulas) {
    constexpr int32_t L = 60;
    const auto north = basis(L, {0.0, 0.0, 1.0});
    EXPECT_NEAR(north[sh_index(60, 0)], std::sqrt(121.0 / (4.0 * kPi)), 1e-12);

    const double theta = 1.234;
    const double phi = 0.567;
    const auto b = basis(L, unit(theta, phi));
    for (double v : b) ASSERT_TRUE(std::isfinite(v));

    // Y_60,0 = √(121/4π) P_60(cosθ) with the (stable for m = 0) unnormalized recurrence.
    const double x = std::cos(theta);
    double p0 = 1.0;
    double p1 = x;
    for (int l = 2; l <= L; ++l) {
        const double p2 = ((2.0 * l - 1.0) * x * p1 - (l - 1.0) * p0) / l;
        p0 = p1;
        p1 = p2;
    }
    EXPECT_NEAR(b[sh_index(60, 0)], std::sqrt(121.0 / (4.0 * kPi)) * p1, 1e-12);

    // Y_ll = √2 √((2l+1)/(4π (2l)!)) (2l−1)!! sin^l θ cos(lφ), in logarithms.
    const double l = L;
    const double log_mag = 0.5 * (std::log(2.0 * l + 1.0) - std::log(4.0 * kPi) -
                                  std::lgamma(2.0 * l + 1.0)) +
                           (std::lgamma(2.0 * l + 1.0) - l * std::log(2.0) -
                            std::lgamma(l + 1.0)) +
                           l * std::log(std::sin(theta));
    const double yll = std::sqrt(2.0) * std::exp(log_mag);
    EXPECT_NEAR(b[sh_index(60, 60)], yll * std::cos(l * phi), 1e-12 * yll + 1e-300);
    EXPECT_NEAR(b[sh_index(60, -60)], yll * std::sin(l * phi), 1e-12 * yll + 1e-300);
    EXPECT_GT(yll, 1e-3);  // a real check, not an underflowed zero
}

std::vector<double> random_coefficients(int32_t degree, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(-1.0, 1.0);
    std::vector<double> c(static_cast<size_t>(sh_count(degree)) * 3);
    for (double& v : c) v = uni(rng);
    return c;
}

TEST(ShFitTest, exact_refit_recovers_coefficients) {
    constexpr int32_t L = 12;
    const auto coef = random_coefficients(L, 7);
    const auto points = random_sphere_points(5000, 11);
    const auto values = evaluate_sh_expansion(coef, L, L, points);
    const ShFitResult fit = fit_sh(points, values, {.degree = L});
    ASSERT_EQ(fit.degree, L);
    ASSERT_EQ(fit.coefficients.size(), coef.size());
    double err = 0.0;
    for (size_t i = 0; i < coef.size(); ++i) err = std::max(err, std::abs(fit.coefficients[i] - coef[i]));
    EXPECT_LT(err, 1e-10);
    EXPECT_LT(fit.residual_rms, 1e-11);
    EXPECT_GT(fit.condition_estimate, 1.0);
    EXPECT_LT(fit.condition_estimate, 10.0);

    // Deterministic: a second run gives the same bits.
    const ShFitResult again = fit_sh(points, values, {.degree = L});
    EXPECT_EQ(again.coefficients, fit.coefficients);
    EXPECT_EQ(again.residual_rms, fit.residual_rms);
}

TEST(ShFitTest, residual_of_noisy_data_is_the_noise) {
    // Degree-3 fit of data with a degree-6 component: the residual is that component's RMS
    // (orthogonal on a near-uniform sample, ≈ ‖c_high‖/√(4π) · … within a few percent).
    const auto points = random_sphere_points(20000, 3);
    std::vector<double> coef(static_cast<size_t>(sh_count(6)) * 3, 0.0);
    coef[3 * sh_index(1, 1)] = 1.0;
    coef[3 * sh_index(6, 2) + 2] = 0.5;
    const auto values = evaluate_sh_expansion(coef, 6, 6, points);
    const ShFitResult fit = fit_sh(points, values, {.degree = 3});
    // mean of (0.5 Y_62)² over the sphere = 0.25/(4π)
    EXPECT_NEAR(fit.residual_rms, 0.5 / std::sqrt(4.0 * kPi), 0.01);
    EXPECT_NEAR(fit.coefficients[3 * sh_index(1, 1)], 1.0, 0.01);
}

/// Points like the harmonic map of a thin elongated voxel object: rings of 16 vertices around
/// the bar (θ = 2 atan(e^t), t uniform along it: crowded near the poles), each ring at nearly the
/// same 16 longitudes. cos(mφ) for m ≥ 8 aliases onto lower orders, so W is close to singular.
std::vector<double> harmonic_like_points(size_t rings, double half_length, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(-1.0, 1.0);
    std::vector<double> p;
    for (size_t r = 0; r < rings; ++r) {
        const double t =
            half_length * (2.0 * (static_cast<double>(r) + 0.5) / static_cast<double>(rings) - 1.0);
        const double theta = 2.0 * std::atan(std::exp(t));
        for (int j = 0; j < 16; ++j) {
            const double phi = 2.0 * kPi * j / 16.0 + 1e-3 * uni(rng);
            const auto u = unit(theta, phi);
            p.insert(p.end(), u.begin(), u.end());
        }
    }
    return p;
}

/// Uniform points on the cap z ≥ zmin (a large empty region: κ(W) ≈ 5e8 at degree 20 for
/// zmin = −0.5, beyond the normal equations).
std::vector<double> cap_points(size_t n, double zmin, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    std::vector<double> p;
    for (size_t i = 0; i < n; ++i) {
        const double z = zmin + (1.0 - zmin) * uni(rng);  // area-uniform in z
        const auto u = unit(std::acos(z), 2.0 * kPi * uni(rng));
        p.insert(p.end(), u.begin(), u.end());
    }
    return p;
}

TEST(ShFitTest, badly_distributed_points_fall_back_and_stay_finite) {
    constexpr int32_t L = 20;
    const auto points = harmonic_like_points(1250, 8.0, 5);
    const auto coef = random_coefficients(L, 9);
    const auto values = evaluate_sh_expansion(coef, L, L, points);
    const ShFitResult fit = fit_sh(points, values, {.degree = L});
    EXPECT_GT(fit.condition_estimate, 1e6);
    for (double c : fit.coefficients) ASSERT_TRUE(std::isfinite(c));
    // QR is backward stable: consistent data is still fitted to rounding level at the points.
    EXPECT_LT(fit.residual_rms, 1e-9);
}

TEST(ShFitTest, ill_conditioned_fit_is_accurate) {
    constexpr int32_t L = 20;
    const auto points = cap_points(20000, -0.5, 13);
    const auto coef = random_coefficients(L, 17);
    const auto values = evaluate_sh_expansion(coef, L, L, points);
    const ShFitResult fit = fit_sh(points, values, {.degree = L});
    EXPECT_GT(fit.condition_estimate, 1e7);
    EXPECT_LT(fit.condition_estimate, 1e11);
    double err = 0.0;
    for (size_t i = 0; i < coef.size(); ++i) err = std::max(err, std::abs(fit.coefficients[i] - coef[i]));
    // κ·ε ≈ 1e-7; the normal equations (κ²·ε > 1) would have no correct digit.
    EXPECT_LT(err, 1e-5);
    EXPECT_LT(fit.residual_rms, 1e-10);
}

/// Reference for the penalized fit: the stacked least-squares problem [W; √D] c = [X; 0] with
/// D = P·λ/(4π)·(l(l+1))², solved densely by Householder QR (independent of fit_sh's paths).
std::vector<double> penalized_reference(const std::vector<double>& points,
                                        const std::vector<double>& values, int32_t degree,
                                        double lambda) {
    const auto n = static_cast<Eigen::Index>(points.size() / 3);
    const Eigen::Index k = sh_count(degree);
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n + k, k), b = Eigen::MatrixXd::Zero(n + k, 3);
    std::vector<double> y(static_cast<size_t>(k));
    for (Eigen::Index p = 0; p < n; ++p) {
        evaluate_sh(degree, &points[static_cast<size_t>(3 * p)], y.data());
        for (Eigen::Index j = 0; j < k; ++j) a(p, j) = y[static_cast<size_t>(j)];
        for (int c = 0; c < 3; ++c) b(p, c) = values[static_cast<size_t>(3 * p + c)];
    }
    for (int32_t l = 0; l <= degree; ++l)
        for (int32_t m = -l; m <= l; ++m)
            a(n + sh_index(l, m), sh_index(l, m)) =
                std::sqrt(static_cast<double>(n) * lambda / (4.0 * kPi)) * l * (l + 1.0);
    const Eigen::MatrixXd c = a.householderQr().solve(b);
    std::vector<double> out(static_cast<size_t>(3 * k));
    for (Eigen::Index j = 0; j < k; ++j)
        for (int d = 0; d < 3; ++d) out[static_cast<size_t>(3 * j + d)] = c(j, d);
    return out;
}

double max_difference(const std::vector<double>& a, const std::vector<double>& b) {
    double err = 0.0, scale = 0.0;
    for (size_t i = 0; i < a.size(); ++i) {
        err = std::max(err, std::abs(a[i] - b[i]));
        scale = std::max(scale, std::abs(b[i]));
    }
    return err / scale;
}

TEST(ShFitTest, regularized_fit_solves_the_penalized_problem) {
    // Normal-equation path (well spread points) and TSQR path (a cap: κ > 1e6 even with the
    // tiny penalty) against the dense reference.
    constexpr int32_t L = 10;
    const auto coef = random_coefficients(L, 21);
    for (const auto& [points, lambda] :
         {std::pair{random_sphere_points(3000, 23), 1e-4}, std::pair{cap_points(3000, 0.2, 29), 1e-14}}) {
        const auto values = evaluate_sh_expansion(coef, L, L, points);
        const ShFitResult fit = fit_sh(points, values, {.degree = L, .regularization = lambda});
        const auto ref = penalized_reference(points, values, L, lambda);
        if (lambda < 1e-12) EXPECT_GT(fit.condition_estimate, 1e6);  // the TSQR path
        EXPECT_LT(max_difference(fit.coefficients, ref), 1e-8) << "lambda " << lambda;
        // The penalty is not vacuous: it moves the solution off the exact coefficients.
        EXPECT_GT(max_difference(fit.coefficients, coef), 1e-12) << "lambda " << lambda;
    }
    EXPECT_THROW((void)fit_sh(random_sphere_points(300, 1), random_sphere_points(300, 2),
                              {.degree = 3, .regularization = -1.0}),
                 engine::InvalidInput);
}

TEST(ShFitTest, regularization_damps_the_fit_where_the_sphere_has_no_samples) {
    // A smooth shape (degree 2) sampled with noise on the cap z ≥ −0.3 only, fitted at degree 20:
    // the plain fit oscillates in the empty part of the sphere, the penalized one (the default
    // λ = 1e-7) stays near the shape there; at the samples both fit as well as the noise allows.
    constexpr int32_t L = 20;
    std::vector<double> smooth(static_cast<size_t>(sh_count(2)) * 3, 0.0);
    smooth[3 * sh_index(1, 1)] = 10.0;
    smooth[3 * sh_index(1, -1) + 1] = 6.0;
    smooth[3 * sh_index(1, 0) + 2] = 4.0;
    smooth[3 * sh_index(2, 1)] = 1.0;
    const auto points = cap_points(4000, -0.3, 31);
    auto values = evaluate_sh_expansion(smooth, 2, 2, points);
    std::mt19937_64 rng(37);
    std::normal_distribution<double> noise(0.0, 0.05);
    for (double& v : values) v += noise(rng);
    const auto probe = cap_points(2000, -1.0, 41);
    std::vector<double> empty;  // probe points in the empty region z < −0.5
    for (size_t i = 0; i < probe.size(); i += 3)
        if (probe[i + 2] < -0.5) empty.insert(empty.end(), {probe[i], probe[i + 1], probe[i + 2]});
    const auto truth = evaluate_sh_expansion(smooth, 2, 2, empty);
    auto rms_error = [&](double lambda, double& residual) {
        const ShFitResult fit = fit_sh(points, values, {.degree = L, .regularization = lambda});
        residual = fit.residual_rms;
        const auto got = evaluate_sh_expansion(fit.coefficients, L, L, empty);
        double sq = 0.0;
        for (size_t i = 0; i < got.size(); ++i) sq += (got[i] - truth[i]) * (got[i] - truth[i]);
        return std::sqrt(sq / static_cast<double>(got.size() / 3));
    };
    double r0 = 0.0, r1 = 0.0;
    const double plain = rms_error(0.0, r0), damped = rms_error(1e-7, r1);
    RecordProperty("plain_rms_in_empty_region", std::to_string(plain));
    RecordProperty("damped_rms_in_empty_region", std::to_string(damped));
    EXPECT_GT(plain, 10.0 * damped) << plain << " vs " << damped;
    EXPECT_LT(damped, 1.0);  // the shape is ~10 across
    const double noise_rms = 0.05 * std::sqrt(3.0);
    EXPECT_LT(r0, noise_rms);
    EXPECT_LT(r1, 1.05 * noise_rms);
}

TEST(ShFitTest, truncated_expansion_equals_first_rows) {
    constexpr int32_t L = 12;
    constexpr int32_t low = 5;
    const auto coef = random_coefficients(L, 21);
    const auto points = random_sphere_points(300, 22);
    const auto truncated = evaluate_sh_expansion(coef, L, low, points);
    const std::vector<double> first(coef.begin(), coef.begin() + 3 * sh_count(low));
    const auto direct = evaluate_sh_expansion(first, low, low, points);
    ASSERT_EQ(truncated.size(), points.size());
    for (size_t i = 0; i < truncated.size(); ++i) EXPECT_DOUBLE_EQ(truncated[i], direct[i]);
    // and differs from the full expansion
    const auto full = evaluate_sh_expansion(coef, L, L, points);
    double diff = 0.0;
    for (size_t i = 0; i < full.size(); ++i) diff = std::max(diff, std::abs(full[i] - direct[i]));
    EXPECT_GT(diff, 0.1);
    // a hand-evaluated point
    const std::vector<double> u = {points[0], points[1], points[2]};
    const auto b = basis(low, u);
    double x = 0.0;
    for (int32_t j = 0; j < sh_count(low); ++j) x += b[static_cast<size_t>(j)] * coef[3 * j];
    EXPECT_NEAR(truncated[0], x, 1e-13);
}

TEST(ShFitTest, rejects_bad_input) {
    const auto points = random_sphere_points(10, 1);
    EXPECT_THROW((void)fit_sh(points, points, {.degree = 3}), engine::InvalidInput);  // 10 < 16
    const std::vector<double> short_values(27, 0.0);
    EXPECT_THROW((void)fit_sh(points, short_values, {.degree = 1}), engine::InvalidInput);
    const auto coef = random_coefficients(2, 1);
    EXPECT_THROW((void)evaluate_sh_expansion(coef, 2, 3, points), engine::InvalidInput);
    EXPECT_THROW((void)evaluate_sh_expansion(coef, 3, 3, points), engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
