#include "stages/refine_alignment.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "engine/errors.h"
#include "stages/descriptor_space.h"
#include "stages/descriptors.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

using Coefficients = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

}  // namespace

RotationGrid::RotationGrid(const RefineOptions& options) : degree_(options.degree) {
    if (options.degree < 1 || options.steps < 1 || !(options.max_angle >= 0.0) ||
        !std::isfinite(options.max_angle))
        throw engine::InvalidInput("refine: degree " + std::to_string(options.degree) +
                                   ", steps " + std::to_string(options.steps) + ", angle " +
                                   std::to_string(options.max_angle));
    n_ = static_cast<size_t>(sh_count(degree_));
    const int32_t steps = options.steps;
    const auto angle = [&](int32_t i) {
        return steps == 1 ? 0.0 : options.max_angle * (2.0 * i / (steps - 1) - 1.0);
    };
    const std::array<double, 9> identity{1, 0, 0, 0, 1, 0, 0, 0, 1};
    const std::array<double, 3> zero{0, 0, 0};
    matrices_.reserve(static_cast<size_t>(steps * steps * steps) * n_ * n_);
    std::vector<double> unit(3 * n_);
    std::vector<double> d(n_ * n_);
    for (int32_t i = 0; i < steps; ++i)
        for (int32_t j = 0; j < steps; ++j)
            for (int32_t k = 0; k < steps; ++k) {
                const Eigen::Vector3d v(angle(i), angle(j), angle(k));
                const double t = v.norm();
                const Eigen::Matrix3d q =
                    t > 0.0 ? Eigen::AngleAxisd(t, v / t).toRotationMatrix()
                            : Eigen::Matrix3d::Identity();
                std::array<double, 9> qa{};
                for (int r = 0; r < 9; ++r) qa[static_cast<size_t>(r)] = q(r / 3, r % 3);
                // Columns c, c+1, c+2 of D at once: three unit expansions, one per coordinate.
                for (size_t c = 0; c < n_; c += 3) {
                    std::fill(unit.begin(), unit.end(), 0.0);
                    for (size_t e = 0; e < 3 && c + e < n_; ++e) unit[3 * (c + e) + e] = 1.0;
                    const auto out = transform_expansion(unit, degree_, identity, qa, zero, 1.0);
                    for (size_t row = 0; row < n_; ++row)
                        for (size_t e = 0; e < 3 && c + e < n_; ++e)
                            d[row * n_ + c + e] = out[3 * row + e];
                }
                matrices_.insert(matrices_.end(), d.begin(), d.end());
            }
}

std::span<const double> RotationGrid::matrix(int64_t g) const {
    return {matrices_.data() + static_cast<size_t>(g) * n_ * n_, n_ * n_};
}

double refined_distance(const RotationGrid& grid, std::span<const double> a,
                        std::span<const double> b, std::span<const int32_t> patterns) {
    const auto n = static_cast<Eigen::Index>(sh_count(grid.degree()));
    check_expansion("refined_distance", a, grid.degree());
    check_expansion("refined_distance", b, grid.degree());
    Coefficients ca = Eigen::Map<const Coefficients>(a.data(), n, 3);
    Coefficients cb = Eigen::Map<const Coefficients>(b.data(), n, 3);
    ca.row(0).setZero();
    cb.row(0).setZero();
    const double norms = ca.squaredNorm() + cb.squaredNorm();
    double best = -INFINITY;  // max over p, g of max over proper R of tr(R-aligned overlap)
    for (int32_t p : patterns) {
        const auto f = coefficient_pattern_factors(grid.degree(), p);
        const Coefficients bp =
            cb.cwiseProduct(Eigen::Map<const Coefficients>(f.data(), n, 3));
        for (int64_t g = 0; g < grid.size(); ++g) {
            const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                                 Eigen::RowMajor>>
                dg(grid.matrix(g).data(), n, n);
            const Eigen::Matrix3d m = (dg * bp).transpose() * ca;
            // max over proper R of tr(M R): σ1 + σ2 ± σ3 (the sign of det M).
            const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m);
            const Eigen::Vector3d s = svd.singularValues();
            const double overlap = s(0) + s(1) + (m.determinant() < 0.0 ? -s(2) : s(2));
            best = std::max(best, overlap);
        }
    }
    return std::sqrt(std::max(0.0, norms - 2.0 * best));
}

}  // namespace voxsphere::stages
