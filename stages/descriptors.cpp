#include "stages/descriptors.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "engine/errors.h"
#include "stages/sh_fit.h"
#include "stages/shape_descriptors.h"

namespace voxsphere::stages {

namespace {

using Mat3 = Eigen::Matrix3d;

/// C_l as a 3×(2l+1) matrix (column m+l).
Eigen::MatrixXd block(std::span<const double> c, int32_t l) {
    Eigen::MatrixXd b(3, 2 * l + 1);
    for (int32_t m = -l; m <= l; ++m)
        for (int k = 0; k < 3; ++k)
            b(k, m + l) = c[3 * static_cast<size_t>(sh_index(l, m)) + static_cast<size_t>(k)];
    return b;
}

/// x_1(u) = A u: Y_1,−1 = s·u_y, Y_10 = s·u_z, Y_11 = s·u_x with s = √(3/4π).
Mat3 degree_one_matrix(std::span<const double> c) {
    const double s = std::sqrt(3.0 / (4.0 * std::numbers::pi));
    const Eigen::MatrixXd b = block(c, 1);  // columns m = −1 (y), 0 (z), 1 (x)
    Mat3 a;
    a.col(0) = s * b.col(2);
    a.col(1) = s * b.col(0);
    a.col(2) = s * b.col(1);
    return a;
}

std::array<double, 9> to_array(const Mat3& m) {
    std::array<double, 9> out{};
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) out[static_cast<size_t>(3 * r + c)] = m(r, c);
    return out;
}
Mat3 from_array(const std::array<double, 9>& a) {
    Mat3 m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m(r, c) = a[static_cast<size_t>(3 * r + c)];
    return m;
}

/// Gauss–Legendre nodes and weights on [−1, 1] (n points, exact for polynomials of degree
/// ≤ 2n − 1) by Golub–Welsch: the nodes are the eigenvalues of the Jacobi matrix of the Legendre
/// recurrence, the weights 2·v₀² from its normalized eigenvectors. (By hand: Eigen has no
/// quadrature rules; the 16–31-point rules needed here cost microseconds.)
void gauss_legendre(int32_t n, std::vector<double>& nodes, std::vector<double>& weights) {
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(n, n);
    for (int32_t k = 1; k < n; ++k) {
        const double b = k / std::sqrt(4.0 * k * k - 1.0);
        j(k, k - 1) = b;
        j(k - 1, k) = b;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(j);
    nodes.resize(static_cast<size_t>(n));
    weights.resize(static_cast<size_t>(n));
    for (int32_t i = 0; i < n; ++i) {
        nodes[static_cast<size_t>(i)] = eig.eigenvalues()(i);
        const double v = eig.eigenvectors()(0, i);
        weights[static_cast<size_t>(i)] = 2.0 * v * v;
    }
}

}  // namespace

void check_expansion(const char* what, std::span<const double> coefficients, int32_t degree) {
    if (degree < 0 || coefficients.size() != 3 * static_cast<size_t>(sh_count(degree)))
        throw engine::InvalidInput(std::string(what) + ": " +
                                   std::to_string(coefficients.size()) +
                                   " coefficients do not form (N+1)²×3 for N = " +
                                   std::to_string(degree));
}

std::optional<DescriptorKind> descriptor_kind_from_string(const std::string& s) {
    if (s == "singular_values") return DescriptorKind::singular_values;
    if (s == "energies") return DescriptorKind::energies;
    if (s == "normalized_energies") return DescriptorKind::normalized_energies;
    if (s == "aligned") return DescriptorKind::aligned;
    return std::nullopt;
}

const char* descriptor_kind_name(DescriptorKind kind) {
    switch (kind) {
        case DescriptorKind::singular_values: return "singular_values";
        case DescriptorKind::energies: return "energies";
        case DescriptorKind::normalized_energies: return "normalized_energies";
        case DescriptorKind::aligned: return "aligned";
    }
    return "?";
}

DescriptorOptions descriptor_options(const engine::Config& config) {
    const auto& c = config.descriptors;
    DescriptorOptions o;
    o.degree = c.degree;
    o.kind = descriptor_kind_from_string(c.kind).value_or(DescriptorKind::singular_values);
    o.scale = scale_from_string(c.scale).value_or(ScaleNormalization::none);
    o.aligned_degree = c.aligned_degree;
    o.shape_weight = c.shape_weight;
    return o;
}

std::optional<ScaleNormalization> scale_from_string(const std::string& s) {
    if (s == "none") return ScaleNormalization::none;
    if (s == "area") return ScaleNormalization::area;
    if (s == "ellipsoid") return ScaleNormalization::ellipsoid;
    return std::nullopt;
}

int32_t descriptor_dimension(const DescriptorOptions& options) {
    switch (options.kind) {
        case DescriptorKind::singular_values: return 3 * options.degree;
        case DescriptorKind::energies: return options.degree;
        case DescriptorKind::normalized_energies: return 1 + options.degree;
        case DescriptorKind::aligned: return 6 + 3 * (sh_count(options.aligned_degree) - 1);
    }
    return 0;
}

SphereMesh quadrature_sphere(int32_t coefficient_degree) {
    const int64_t need = 4 * static_cast<int64_t>(sh_count(coefficient_degree));
    int32_t level = 0;
    while (10 * (int64_t{1} << (2 * level)) + 2 < need) ++level;
    return icosphere(level);
}

double shape_scale(std::span<const double> coefficients, int32_t coefficient_degree,
                   ScaleNormalization scale, const SphereMesh& quadrature) {
    check_expansion("shape_scale", coefficients, coefficient_degree);
    double s = 1.0;
    if (scale == ScaleNormalization::area) {
        const Reconstruction r =
            reconstruct(coefficients, coefficient_degree, quadrature, {coefficient_degree});
        s = std::sqrt(r.area / (4.0 * std::numbers::pi));
    } else if (scale == ScaleNormalization::ellipsoid) {
        if (coefficient_degree < 1)
            throw engine::InvalidInput("shape_scale: no degree-1 coefficients (N = 0)");
        const Eigen::JacobiSVD<Mat3> svd(degree_one_matrix(coefficients));
        s = std::cbrt(svd.singularValues().prod());
    }
    if (!(s > 0.0) || !std::isfinite(s))
        throw engine::InvalidInput("shape_scale: scale " + std::to_string(s) +
                                   " is not positive (degenerate shape)");
    return s;
}

std::vector<double> invariant_descriptors(std::span<const double> coefficients,
                                          int32_t coefficient_degree,
                                          const DescriptorOptions& options, double scale) {
    check_expansion("invariant_descriptors", coefficients, coefficient_degree);
    if (!(scale > 0.0))
        throw engine::InvalidInput("invariant_descriptors: scale " + std::to_string(scale) +
                                   " is not positive");
    if (options.kind != DescriptorKind::singular_values && options.kind != DescriptorKind::energies)
        throw engine::InvalidInput("invariant_descriptors: the kind needs the object's size "
                                   "(stages/shape_descriptors.h)");
    std::vector<double> out;
    out.reserve(static_cast<size_t>(descriptor_dimension(options)));
    for (int32_t l = 1; l <= options.degree; ++l) {
        if (l > coefficient_degree) {
            out.resize(out.size() + (options.kind == DescriptorKind::singular_values ? 3 : 1), 0.0);
            continue;
        }
        const Eigen::MatrixXd b = block(coefficients, l) / scale;
        if (options.kind == DescriptorKind::energies) {
            out.push_back(b.norm());
        } else {
            // Singular values of the 3×(2l+1) block = √eigenvalues of the 3×3 Gram matrix B Bᵀ;
            // the SVD of B itself keeps the small ones accurate.
            const Eigen::JacobiSVD<Eigen::MatrixXd> svd(b);
            const auto& sv = svd.singularValues();  // descending
            for (int k = 0; k < 3; ++k) out.push_back(k < sv.size() ? sv(k) : 0.0);
        }
    }
    return out;
}

std::vector<double> transform_expansion(std::span<const double> coefficients,
                                        int32_t coefficient_degree,
                                        const std::array<double, 9>& object_rotation,
                                        const std::array<double, 9>& parameter_rotation,
                                        const std::array<double, 3>& translation, double scale) {
    check_expansion("transform_expansion", coefficients, coefficient_degree);
    const Mat3 r = from_array(object_rotation);
    const Mat3 q = from_array(parameter_rotation);
    // x(Q u) has degree N again (rotations keep each degree's space), so its coefficients are the
    // projections ∫ x(Q u) Y_a(u) dS, computed exactly by the product rule of N+1 Gauss–Legendre
    // nodes in cos θ and 2N+1 equispaced φ: every product Y_a·Y_b of degree ≤ 2N is integrated
    // exactly. (Before: evaluated on an icosphere of ≥ 4(N+1)² points and refitted by least
    // squares — as exact, but ~10× the points and a (N+1)²-sized eigen-solve per object.)
    const int32_t n = coefficient_degree;
    std::vector<double> nodes, weights;
    gauss_legendre(n + 1, nodes, weights);
    const int32_t longitudes = 2 * n + 1;
    const size_t count = nodes.size() * static_cast<size_t>(longitudes);
    std::vector<double> points(3 * count), rotated(3 * count), w(count);
    for (size_t i = 0; i < nodes.size(); ++i) {
        const double z = nodes[i];
        const double rho = std::sqrt(std::max(0.0, 1.0 - z * z));
        for (int32_t k = 0; k < longitudes; ++k) {
            const double phi = 2.0 * std::numbers::pi * k / longitudes;
            const size_t p = i * static_cast<size_t>(longitudes) + static_cast<size_t>(k);
            const Eigen::Vector3d u(rho * std::cos(phi), rho * std::sin(phi), z);
            const Eigen::Vector3d v = q * u;
            for (int c = 0; c < 3; ++c) {
                points[3 * p + static_cast<size_t>(c)] = u(c);
                rotated[3 * p + static_cast<size_t>(c)] = v(c);
            }
            w[p] = weights[i] * 2.0 * std::numbers::pi / longitudes;
        }
    }
    std::vector<double> values =
        evaluate_sh_expansion(coefficients, coefficient_degree, coefficient_degree, rotated);
    const Eigen::Vector3d t(translation.data());
    for (size_t p = 0; p < count; ++p) {
        Eigen::Map<Eigen::Vector3d> x(&values[3 * p]);
        x = r * (x - t) / scale;
    }
    const ShBasis basis(n);
    const auto k = static_cast<size_t>(basis.size());
    std::vector<double> out(3 * k, 0.0), y(k);
    for (size_t p = 0; p < count; ++p) {
        basis.evaluate(&points[3 * p], y.data());
        const double* x = &values[3 * p];
        for (size_t a = 0; a < k; ++a) {
            const double wy = w[p] * y[a];
            out[3 * a] += wy * x[0];
            out[3 * a + 1] += wy * x[1];
            out[3 * a + 2] += wy * x[2];
        }
    }
    return out;
}

NormalizedShape normalize_shape(std::span<const double> coefficients, int32_t coefficient_degree,
                                ScaleNormalization scale, const SphereMesh& quadrature) {
    check_expansion("normalize_shape", coefficients, coefficient_degree);
    if (coefficient_degree < 1)
        throw engine::InvalidInput("normalize_shape: no degree-1 coefficients (N = 0)");
    NormalizedShape out;
    const double c0 = 1.0 / std::sqrt(4.0 * std::numbers::pi);  // Y_00
    for (int k = 0; k < 3; ++k) out.translation[static_cast<size_t>(k)] = coefficients[k] * c0;

    const Eigen::JacobiSVD<Mat3> svd(degree_one_matrix(coefficients),
                                     Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Eigen::Vector3d sigma = svd.singularValues();
    if (!(sigma(2) > 1e-12 * sigma(0)))
        throw engine::InvalidInput("normalize_shape: the degree-1 ellipsoid is degenerate "
                                   "(semi-axes " + std::to_string(sigma(0)) + ", " +
                                   std::to_string(sigma(1)) + ", " + std::to_string(sigma(2)) +
                                   ")");
    Mat3 u = svd.matrixU();
    Mat3 v = svd.matrixV();
    if (u.determinant() < 0.0) {  // (u3, v3) → (−u3, −v3) leaves A = UΣVᵀ unchanged
        u.col(2) *= -1.0;
        v.col(2) *= -1.0;
    }
    for (int k = 0; k < 3; ++k) out.semi_axes[static_cast<size_t>(k)] = sigma(k);
    out.scale = shape_scale(coefficients, coefficient_degree, scale, quadrature);

    // Sign rule: third moments of the degree-N reconstruction along the axes U.
    const Reconstruction rec =
        reconstruct(coefficients, coefficient_degree, quadrature, {coefficient_degree});
    const Eigen::Vector3d t(out.translation.data());
    Eigen::Vector3d moment = Eigen::Vector3d::Zero();
    for (size_t f = 0; f < rec.triangles.size(); f += 3) {
        const Eigen::Vector3d a(&rec.vertices[3 * static_cast<size_t>(rec.triangles[f])]);
        const Eigen::Vector3d b(&rec.vertices[3 * static_cast<size_t>(rec.triangles[f + 1])]);
        const Eigen::Vector3d c(&rec.vertices[3 * static_cast<size_t>(rec.triangles[f + 2])]);
        const double area = 0.5 * (b - a).cross(c - a).norm();
        const Eigen::Vector3d centroid = u.transpose() * ((a + b + c) / 3.0 - t);
        moment += area * centroid.cwiseProduct(centroid).cwiseProduct(centroid);
    }
    const double s1 = moment(0) < 0.0 ? -1.0 : 1.0;
    const double s2 = moment(1) < 0.0 ? -1.0 : 1.0;
    const Eigen::Vector3d signs(s1, s2, s1 * s2);
    const Mat3 r = signs.asDiagonal() * u.transpose();
    const Mat3 q = v * signs.asDiagonal();
    out.rotation = to_array(r);
    out.parameter_rotation = to_array(q);
    out.coefficients = transform_expansion(coefficients, coefficient_degree, out.rotation,
                                           out.parameter_rotation, out.translation, out.scale);
    for (int k = 0; k < 3; ++k) out.coefficients[static_cast<size_t>(k)] = 0.0;  // ≈ 1e-15
    return out;
}

void describe_object(engine::ObjectRecord& record, const DescriptorOptions& options) {
    const SphereMesh quadrature = quadrature_sphere(record.sh_degree);
    NormalizedShape n =
        normalize_shape(record.coefficients, record.sh_degree, options.scale, quadrature);
    std::vector<double> d;
    if (options.kind == DescriptorKind::aligned) {
        const double size = volume_size(record.extract.voxel_volume);
        const auto whole = whole_shape_numbers(record.surface.vertices,
                                               record.extract.voxel_volume,
                                               record.metrics.surface_area);
        d = aligned_descriptor(n.coefficients, record.sh_degree, options.aligned_degree, n.scale,
                               size, whole, options.shape_weight);
    } else if (options.kind == DescriptorKind::normalized_energies) {
        d = normalized_energies(record.coefficients, record.sh_degree, options.degree,
                                volume_size(record.extract.voxel_volume));
    } else {
        d = invariant_descriptors(record.coefficients, record.sh_degree, options, n.scale);
    }
    record.descriptors.assign(d.begin(), d.end());
    record.normalized_coefficients = std::move(n.coefficients);
    record.normalize_translation = n.translation;
    record.normalize_rotation = n.rotation;
    record.normalize_parameter_rotation = n.parameter_rotation;
    record.ellipsoid_axes = n.semi_axes;
    record.shape_scale = n.scale;
}

}  // namespace voxsphere::stages
