// SPHARM-PDM's basis, alignment and icosahedron (stages/spharm_pdm.h) against their definitions.
#include "stages/spharm_pdm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>
#include <random>

#include <Eigen/Dense>

#include "engine/errors.h"
#include "io/spharm_coef.h"
#include "stages/sh_fit.h"
#include "tests/helpers.h"

namespace voxsphere::stages {
namespace {

/// SPHARM-PDM's expansion of one coordinate at (θ, φ), from its formula, with the C++17
/// special function: std::assoc_legendre has no Condon–Shortley phase, so P_l^m = (−1)^m ×.
double spharm_pdm_value(std::span<const double> c, int32_t degree, int k, double theta,
                        double phi) {
    double sum = 0.0;
    for (int32_t l = 0; l <= degree; ++l)
        for (int32_t m = 0; m <= l; ++m) {
            const double n = std::sqrt((2 * l + 1) / (4 * std::numbers::pi) *
                                       std::exp(std::lgamma(l - m + 1) - std::lgamma(l + m + 1)));
            const double p = (m % 2 ? -1.0 : 1.0) * std::assoc_legendre(l, m, std::cos(theta));
            if (m == 0) {
                sum += c[3 * static_cast<size_t>(l * l) + k] * n * p;
            } else {
                sum += n * p *
                       (c[3 * static_cast<size_t>(l * l + 2 * m - 1) + k] * std::cos(m * phi) +
                        c[3 * static_cast<size_t>(l * l + 2 * m) + k] * std::sin(m * phi));
            }
        }
    return sum;
}

std::vector<double> random_unit_vectors(int n, std::mt19937_64& rng) {
    std::normal_distribution<double> g;
    std::vector<double> u;
    for (int i = 0; i < n; ++i) {
        Eigen::Vector3d v(g(rng), g(rng), g(rng));
        v.normalize();
        u.insert(u.end(), {v.x(), v.y(), v.z()});
    }
    return u;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
    std::normal_distribution<double> g;
    Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
    return q.normalized().toRotationMatrix();
}

/// An expansion whose degree-1 part is an ellipsoid (semi-axes 30, 20, 10) rotated in the
/// object and in the parameter space, with smaller random higher degrees.
std::vector<double> ellipsoid_like(int32_t degree, std::mt19937_64& rng) {
    std::vector<double> c(3 * static_cast<size_t>(sh_count(degree)));
    std::normal_distribution<double> g;
    for (auto& v : c) v = 0.5 * g(rng);
    const Eigen::Matrix3d a = random_rotation(rng) * Eigen::Vector3d(30, 20, 10).asDiagonal() *
                              random_rotation(rng).transpose();
    // x_1(u) = A u with Y_11 = s u_x, Y_1,−1 = s u_y, Y_10 = s u_z.
    const double s = std::sqrt(3.0 / (4.0 * std::numbers::pi));
    for (int k = 0; k < 3; ++k) {
        c[3 * sh_index(1, 1) + k] = a(k, 0) / s;
        c[3 * sh_index(1, -1) + k] = a(k, 1) / s;
        c[3 * sh_index(1, 0) + k] = a(k, 2) / s;
        c[3 * sh_index(0, 0) + k] = 50.0 * (k + 1);
    }
    return c;
}

TEST(SpharmPdmTest, basis_conversion_is_spharm_pdm_formula_and_round_trips) {
    std::mt19937_64 rng(7);
    std::normal_distribution<double> g;
    const int32_t degree = 9;
    std::vector<double> ours(3 * static_cast<size_t>(sh_count(degree)));
    for (auto& v : ours) v = g(rng);
    const auto theirs = to_spharm_pdm_basis(ours, degree);
    const auto points = random_unit_vectors(200, rng);
    const auto x = evaluate_sh_expansion(ours, degree, degree, points);
    double scale = 0.0, worst = 0.0;
    for (size_t p = 0; p < points.size() / 3; ++p) {
        const double theta = std::acos(points[3 * p + 2]);
        const double phi = std::atan2(points[3 * p + 1], points[3 * p]);
        for (int k = 0; k < 3; ++k) {
            scale = std::max(scale, std::abs(x[3 * p + k]));
            worst = std::max(
                worst, std::abs(spharm_pdm_value(theirs, degree, k, theta, phi) - x[3 * p + k]));
        }
    }
    EXPECT_LT(worst, 1e-12 * scale);
    const auto back = from_spharm_pdm_basis(theirs, degree);
    for (size_t i = 0; i < ours.size(); ++i)
        EXPECT_NEAR(back[i], ours[i], 1e-15 * std::abs(ours[i]) + 1e-300);
    EXPECT_THROW((void)to_spharm_pdm_basis(std::vector<double>(10), 2), engine::InvalidInput);
}

TEST(SpharmPdmTest, icosahedron_has_spharm_pdm_counts_order_and_clockwise_triangles) {
    for (int32_t n : {1, 2, 3, 4, 10}) {
        SCOPED_TRACE(n);
        const SphereMesh m = spharm_pdm_icosahedron(n);
        const size_t V = m.vertices.size() / 3, F = m.triangles.size() / 3;
        EXPECT_EQ(V, static_cast<size_t>(10 * n * n + 2));
        EXPECT_EQ(F, static_cast<size_t>(20 * n * n));
        for (size_t i = 0; i < V; ++i)
            EXPECT_NEAR(
                Eigen::Vector3d(m.vertices[3 * i], m.vertices[3 * i + 1], m.vertices[3 * i + 2])
                    .norm(),
                1.0, 1e-15);
        // Closed and consistently oriented: each directed edge once, with its reverse.
        std::map<std::pair<int32_t, int32_t>, int> edges;
        double volume = 0.0, antipodal_volume = 0.0;
        const auto antipodes = spharm_pdm_evaluation_points(m.vertices);
        for (size_t t = 0; t < F; ++t) {
            const int32_t* tri = &m.triangles[3 * t];
            for (int e = 0; e < 3; ++e) ++edges[{tri[e], tri[(e + 1) % 3]}];
            auto at = [&](const std::vector<double>& p, int e) {
                return Eigen::Vector3d(p[3 * tri[e]], p[3 * tri[e] + 1], p[3 * tri[e] + 2]);
            };
            volume += at(m.vertices, 0).dot(at(m.vertices, 1).cross(at(m.vertices, 2))) / 6;
            antipodal_volume += at(antipodes, 0).dot(at(antipodes, 1).cross(at(antipodes, 2))) / 6;
        }
        for (const auto& [e, count] : edges) {
            EXPECT_EQ(count, 1);
            EXPECT_EQ(edges.count({e.second, e.first}), 1u);
        }
        EXPECT_EQ(edges.size(), 3 * F);
        // SPHARM-PDM lists its triangles clockwise seen from outside; evaluated at the
        // antipodes (its mesh source's angles) the mesh is outward.
        EXPECT_LT(volume, 0.0);
        EXPECT_GT(antipodal_volume, 0.0);
        // Its first vertices are the icosahedron's, then the first edge (0, 1) split evenly.
        EXPECT_DOUBLE_EQ(m.vertices[0], -0.525731112119133606);
        EXPECT_DOUBLE_EQ(m.vertices[2], 0.850650808352039932);
        if (n == 2) {  // the midpoint of edge (0, 1) is the north pole
            EXPECT_NEAR(m.vertices[3 * 12], 0.0, 1e-16);
            EXPECT_NEAR(m.vertices[3 * 12 + 2], 1.0, 1e-15);
        }
    }
    EXPECT_EQ(spharm_pdm_icosahedron(10).vertices.size(), 3u * 1002u);
    EXPECT_THROW((void)spharm_pdm_icosahedron(0), engine::InvalidInput);
}

TEST(SpharmPdmTest, alignment_is_spharm_pdm_ellipsoid_alignment) {
    std::mt19937_64 rng(11);
    const int32_t degree = 6;
    for (int trial = 0; trial < 5; ++trial) {
        SCOPED_TRACE(trial);
        const auto c = ellipsoid_like(degree, rng);
        const SpharmPdmAlignment a = spharm_pdm_alignment(c, degree);
        const Eigen::Matrix3d P = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
            a.parameter_rotation.data());
        const Eigen::Matrix3d E = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
            a.object_rotation.data());
        EXPECT_LT((P.transpose() * P - Eigen::Matrix3d::Identity()).norm(), 1e-12);
        EXPECT_LT((E.transpose() * E - Eigen::Matrix3d::Identity()).norm(), 1e-12);
        EXPECT_NEAR(E.determinant(), 1.0, 1e-12);

        // x_pa(u) = x(P u), x_ea(u) = E (x_pa(u) − t) at random points.
        const auto u = random_unit_vectors(100, rng);
        std::vector<double> pu(u.size());
        for (size_t i = 0; i < u.size(); i += 3) {
            const Eigen::Vector3d r = P * Eigen::Vector3d(u[i], u[i + 1], u[i + 2]);
            pu[i] = r.x(), pu[i + 1] = r.y(), pu[i + 2] = r.z();
        }
        const auto x = evaluate_sh_expansion(c, degree, degree, pu);
        const auto xpa = evaluate_sh_expansion(a.parameter_aligned, degree, degree, u);
        const auto xea = evaluate_sh_expansion(a.ellipsoid_aligned, degree, degree, u);
        const Eigen::Vector3d t(a.translation.data());
        for (size_t i = 0; i < u.size(); i += 3) {
            const Eigen::Vector3d orig(x[i], x[i + 1], x[i + 2]),
                pa(xpa[i], xpa[i + 1], xpa[i + 2]);
            EXPECT_LT((pa - orig).norm(), 1e-9 * orig.norm());
            EXPECT_LT((E * (pa - t) - Eigen::Vector3d(xea[i], xea[i + 1], xea[i + 2])).norm(),
                      1e-9 * orig.norm());
        }

        // SPHARM-PDM's definitions in its basis. Parameter alignment: P's columns are the
        // eigenvectors of AᵀA (x_1 = A u), largest first, up to sign.
        const auto theirs = to_spharm_pdm_basis(c, degree);
        Eigen::Matrix3d coef;  // rows: their coefficients 1, 2, 3
        for (int r = 0; r < 3; ++r)
            for (int k = 0; k < 3; ++k) coef(r, k) = theirs[3 * (r + 1) + k];
        Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
        const double s1 = std::sqrt(3.0 / (8.0 * std::numbers::pi)),
                     s0 = std::sqrt(3.0 / (4.0 * std::numbers::pi));
        M(0, 1) = -s1, M(1, 2) = -s1, M(2, 0) = s0;
        const Eigen::Matrix3d axes = M * coef;  // = Aᵀ
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(axes * axes.transpose());
        for (int i = 0; i < 3; ++i)  // Eigen sorts ascending: column 2 − i is the i-th largest
            EXPECT_NEAR(std::abs(P.col(i).dot(eig.eigenvectors().col(2 - i))), 1.0, 1e-9);
        // Ellipsoid alignment of the parameter-aligned coefficients: degree 0 zero, and E's
        // rows the directions of coefficients 2, 3, 1 (right-handed).
        const auto pa = to_spharm_pdm_basis(a.parameter_aligned, degree);
        const int rows[3] = {2, 3, 1};
        for (int r = 0; r < 3; ++r) {
            const Eigen::Vector3d d(&pa[3 * rows[r]]);
            EXPECT_LT((d.normalized() - E.row(r).transpose()).norm(), 1e-9);
        }
        const auto ea = to_spharm_pdm_basis(a.ellipsoid_aligned, degree);
        const double big = Eigen::Vector3d(&ea[3 * 2]).norm();
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(ea[k], 0.0, 1e-9 * big);
        EXPECT_GT(ea[3 * 2 + 0], 0.0);
        EXPECT_GT(ea[3 * 3 + 1], 0.0);
        EXPECT_GT(ea[3 * 1 + 2], 0.0);
        EXPECT_NEAR(ea[3 * 2 + 1], 0.0, 1e-9 * big);
        EXPECT_NEAR(ea[3 * 3 + 0], 0.0, 1e-9 * big);
        EXPECT_NEAR(ea[3 * 1 + 0], 0.0, 1e-9 * big);
        // Semi-axes 30 ≥ 20 ≥ 10 along x, y, z: |c2|·s1 = 30 etc.
        EXPECT_NEAR(ea[3 * 2 + 0] * s1, 30.0, 1e-9);
        EXPECT_NEAR(ea[3 * 3 + 1] * s1, 20.0, 1e-9);
        EXPECT_NEAR(ea[3 * 1 + 2] * s0, 10.0, 1e-9);
    }
    EXPECT_THROW((void)spharm_pdm_alignment(std::vector<double>(3, 1.0), 0), engine::InvalidInput);
}

TEST(SpharmPdmTest, a_spharm_pdm_coef_file_is_already_parameter_aligned) {
    // ParaToSPHARMMesh's _SPHARM.coef of a hippocampus: aligning it again must leave it as it
    // is, up to the half turns that SPHARM-PDM's eigenvector signs choose (P diagonal, ±1).
    const std::string path =
        voxsphere::testing::shared_data("debian-insighttoolkit5-examples/case0_hippoL.coef");
    if (path.empty()) GTEST_SKIP() << "../shared/data/debian-insighttoolkit5-examples is absent";
    const auto file = io::read_spharm_coef(path);
    const auto ours = from_spharm_pdm_basis(file.coefficients, file.degree);
    const SpharmPdmAlignment a = spharm_pdm_alignment(ours, file.degree);
    // Six decimals and a single-precision fit: the file's axes are orthogonal to ~1e-3.
    for (int r = 0; r < 3; ++r) EXPECT_GT(std::abs(a.parameter_rotation[4 * r]), 0.999) << r;
    // E's rows are the file's coefficients 2, 3, 1 (up to the same signs).
    for (int r = 0; r < 3; ++r) {
        const int row = r == 2 ? 1 : r + 2;
        const Eigen::Vector3d d(&file.coefficients[3 * row]);
        const Eigen::Vector3d e(&a.object_rotation[3 * r]);
        EXPECT_GT(std::abs(d.normalized().dot(e)), 0.999) << r;
    }
}

}  // namespace
}  // namespace voxsphere::stages
