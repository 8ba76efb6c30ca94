#include "stages/shape_descriptors.h"

#include <cmath>
#include <numbers>
#include <string>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

#include "engine/errors.h"
#include "stages/descriptors.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

void check_size(const char* what, double size) {
    if (!(size > 0.0) || !std::isfinite(size))
        throw engine::InvalidInput(std::string(what) + ": size " + std::to_string(size) +
                                   " is not positive");
}

}  // namespace

double volume_size(double volume) {
    if (!(volume > 0.0) || !std::isfinite(volume))
        throw engine::InvalidInput("volume_size: volume " + std::to_string(volume) +
                                   " is not positive");
    return std::cbrt(3.0 * volume / (4.0 * std::numbers::pi));
}

std::array<double, 5> whole_shape_numbers(std::span<const double> vertices, double volume,
                                          double area) {
    const size_t n = vertices.size() / 3;
    if (n < 4 || vertices.size() % 3 != 0)
        throw engine::InvalidInput("whole_shape_numbers: " + std::to_string(vertices.size()) +
                                   " vertex coordinates (need at least 4 vertices)");
    if (!(volume > 0.0) || !(area > 0.0))
        throw engine::InvalidInput("whole_shape_numbers: volume " + std::to_string(volume) +
                                   ", area " + std::to_string(area) + " (must be positive)");
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> v(
        vertices.data(), static_cast<Eigen::Index>(n), 3);
    const Eigen::RowVector3d mean = v.colwise().mean();
    const Eigen::MatrixX3d centred = v.rowwise() - mean;
    // Sample covariance (n − 1), as numpy's cov: the numbers of the retrieval baseline.
    const Eigen::Matrix3d cov =
        (centred.transpose() * centred) / static_cast<double>(n - 1);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov, Eigen::EigenvaluesOnly);
    std::array<double, 5> out{std::log(volume), std::log(area), 0.0, 0.0, 0.0};
    for (int k = 0; k < 3; ++k)
        out[static_cast<size_t>(2 + k)] = std::log(std::max(eig.eigenvalues()(k), 1e-12));
    return out;
}

std::vector<double> aligned_descriptor(std::span<const double> normalized,
                                       int32_t coefficient_degree, int32_t degree, double scale,
                                       double size, const std::array<double, 5>& whole_shape,
                                       double shape_weight) {
    check_expansion("aligned_descriptor", normalized, coefficient_degree);
    check_size("aligned_descriptor", size);
    if (degree < 1)
        throw engine::InvalidInput("aligned_descriptor: degree " + std::to_string(degree) +
                                   " (must be at least 1)");
    std::vector<double> out;
    out.reserve(6 + 3 * static_cast<size_t>(sh_count(degree) - 1));
    out.push_back(kSizeWeight * std::log(size));
    for (double w : whole_shape) out.push_back(shape_weight * w);
    const double f = scale / size;
    for (int32_t a = 1; a < sh_count(degree); ++a)
        for (int k = 0; k < 3; ++k)
            out.push_back(a < sh_count(coefficient_degree)
                              ? f * normalized[3 * static_cast<size_t>(a) + static_cast<size_t>(k)]
                              : 0.0);
    return out;
}

std::vector<double> normalized_energies(std::span<const double> coefficients,
                                        int32_t coefficient_degree, int32_t degree, double size) {
    check_expansion("normalized_energies", coefficients, coefficient_degree);
    check_size("normalized_energies", size);
    std::vector<double> out;
    out.reserve(1 + static_cast<size_t>(std::max(degree, 0)));
    out.push_back(kSizeWeight * std::log(size));
    for (int32_t l = 1; l <= degree; ++l) {
        double sum = 0.0;
        if (l <= coefficient_degree)
            for (size_t i = 3 * static_cast<size_t>(l * l);
                 i < 3 * static_cast<size_t>(sh_count(l)); ++i)
                sum += coefficients[i] * coefficients[i];
        out.push_back(std::sqrt(sum) / size);
    }
    return out;
}

}  // namespace voxsphere::stages
