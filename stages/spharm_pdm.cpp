#include "stages/spharm_pdm.h"

#include <cmath>
#include <numbers>
#include <string>

#include <Eigen/Dense>

#include "engine/errors.h"
#include "stages/descriptors.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

void check_size(const char* what, std::span<const double> coefficients, int32_t degree) {
    if (degree < 0 || coefficients.size() != 3 * static_cast<size_t>(sh_count(degree)))
        throw engine::InvalidInput(
            std::string(what) + ": " + std::to_string(coefficients.size()) +
            " values do not form (N+1)²×3 coefficients for N = " + std::to_string(degree));
}

/// Row of SPHARM-PDM's order holding our row sh_index(l, m): l² for m = 0, l²+2m−1 for the
/// cosine (m > 0) and l²+2|m| for the sine (m < 0).
int32_t spharm_pdm_row(int32_t l, int32_t m) {
    if (m == 0) return l * l;
    return m > 0 ? l * l + 2 * m - 1 : l * l - 2 * m;
}

/// √2 (−1)^m for m ≠ 0, 1 for m = 0: our Y_lm = factor × their basis function.
double basis_factor(int32_t m) {
    if (m == 0) return 1.0;
    return (m % 2 == 0 ? 1.0 : -1.0) * std::numbers::sqrt2;
}

/// Our order and basis to SPHARM-PDM's (`to_theirs`) or back.
std::vector<double> change_basis(std::span<const double> coefficients, int32_t degree,
                                 bool to_theirs) {
    check_size("SPHARM-PDM basis", coefficients, degree);
    std::vector<double> out(coefficients.size());
    for (int32_t l = 0; l <= degree; ++l)
        for (int32_t m = -l; m <= l; ++m) {
            const size_t ours = 3 * static_cast<size_t>(sh_index(l, m));
            const size_t theirs = 3 * static_cast<size_t>(spharm_pdm_row(l, m));
            for (size_t k = 0; k < 3; ++k) {
                if (to_theirs)
                    out[theirs + k] = basis_factor(m) * coefficients[ours + k];
                else
                    out[ours + k] = coefficients[theirs + k] / basis_factor(m);
            }
        }
    return out;
}

// The 12 vertices, 20 faces and 30 edges of SPHARM-PDM's icosahedron, in its order.
constexpr double kX = 0.525731112119133606, kZ = 0.850650808352039932;
constexpr double kIcoVertices[12][3] = {{-kX, 0.0, kZ}, {kX, 0.0, kZ},   {-kX, 0.0, -kZ},
                                        {kX, 0.0, -kZ}, {0.0, kZ, kX},   {0.0, kZ, -kX},
                                        {0.0, -kZ, kX}, {0.0, -kZ, -kX}, {kZ, kX, 0.0},
                                        {-kZ, kX, 0.0}, {kZ, -kX, 0.0},  {-kZ, -kX, 0.0}};
constexpr int32_t kIcoFaces[20][3] = {{0, 4, 1},  {0, 9, 4},  {9, 5, 4},  {4, 5, 8},  {4, 8, 1},
                                      {8, 10, 1}, {8, 3, 10}, {5, 3, 8},  {5, 2, 3},  {2, 7, 3},
                                      {7, 10, 3}, {7, 6, 10}, {7, 11, 6}, {11, 0, 6}, {0, 1, 6},
                                      {6, 1, 10}, {9, 0, 11}, {9, 11, 2}, {9, 2, 5},  {7, 2, 11}};
constexpr int32_t kIcoEdges[30][2] = {
    {0, 1}, {0, 4}, {0, 6}, {0, 9},  {0, 11}, {1, 4},  {1, 6},  {1, 8},  {1, 10}, {2, 3},
    {2, 5}, {2, 7}, {2, 9}, {2, 11}, {3, 5},  {3, 7},  {3, 8},  {3, 10}, {4, 5},  {4, 8},
    {4, 9}, {5, 8}, {5, 9}, {6, 7},  {6, 10}, {6, 11}, {7, 10}, {7, 11}, {8, 10}, {9, 11}};

/// The point a0 + steps12·(a1 − a0)/n + steps23·(a2 − a1)/n projected onto the sphere, computed
/// as SPHARM-PDM computes it.
void subdivision_point(const double* a0, const double* a1, const double* a2, int32_t n,
                       int32_t steps12, int32_t steps23, double* out) {
    double p[3];
    for (int k = 0; k < 3; ++k) {
        const double d12 = (a1[k] - a0[k]) / n, d23 = (a2[k] - a1[k]) / n;
        p[k] = a0[k] + steps12 * d12 + steps23 * d23;
    }
    const double length = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    for (int k = 0; k < 3; ++k) out[k] = p[k] / length;
}

/// Index of the edge {a, b} in kIcoEdges and whether it runs from a to b.
std::pair<int32_t, bool> find_edge(int32_t a, int32_t b) {
    for (int32_t e = 0; e < 30; ++e) {
        if (kIcoEdges[e][0] == a && kIcoEdges[e][1] == b) return {e, true};
        if (kIcoEdges[e][0] == b && kIcoEdges[e][1] == a) return {e, false};
    }
    throw std::logic_error("icosahedron: no edge between two face corners");
}

}  // namespace

std::vector<double> to_spharm_pdm_basis(std::span<const double> coefficients, int32_t degree) {
    return change_basis(coefficients, degree, true);
}

std::vector<double> from_spharm_pdm_basis(std::span<const double> coefficients, int32_t degree) {
    return change_basis(coefficients, degree, false);
}

SpharmPdmAlignment spharm_pdm_alignment(std::span<const double> coefficients, int32_t degree) {
    check_size("SPHARM-PDM alignment", coefficients, degree);
    if (degree < 1)
        throw engine::InvalidInput("SPHARM-PDM alignment needs degree ≥ 1 (the ellipsoid)");
    const NormalizedShape normal =
        normalize_shape(coefficients, degree, ScaleNormalization::none, quadrature_sphere(degree));
    SpharmPdmAlignment out;
    // P = Q·D, D = diag(−1, −1, 1): negate Q's first two columns. In SPHARM-PDM's basis the
    // degree-1 functions of x and y carry −sinθ (Condon–Shortley), so with D the coefficients
    // 2, 3, 1 of the parameter-aligned expansion point along R's rows and E = R.
    out.parameter_rotation = normal.parameter_rotation;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 2; ++c) out.parameter_rotation[static_cast<size_t>(3 * r + c)] *= -1.0;
    out.object_rotation = normal.rotation;
    out.translation = normal.translation;
    const std::array<double, 9> identity{1, 0, 0, 0, 1, 0, 0, 0, 1};
    out.parameter_aligned = transform_expansion(coefficients, degree, identity,
                                                out.parameter_rotation, {0.0, 0.0, 0.0}, 1.0);
    out.ellipsoid_aligned = transform_expansion(coefficients, degree, out.object_rotation,
                                                out.parameter_rotation, out.translation, 1.0);
    return out;
}

SphereMesh spharm_pdm_icosahedron(int32_t n) {
    if (n < 1 || n > 1000)
        throw engine::InvalidInput("subdivision level " + std::to_string(n) +
                                   " is outside [1, 1000]");
    const auto V = static_cast<size_t>(10 * n * n + 2);
    SphereMesh mesh;
    mesh.vertices.reserve(3 * V);
    for (const auto& v : kIcoVertices) mesh.vertices.insert(mesh.vertices.end(), v, v + 3);
    double p[3];
    for (const auto& e : kIcoEdges)
        for (int32_t s = 1; s < n; ++s) {
            subdivision_point(kIcoVertices[e[0]], kIcoVertices[e[1]], kIcoVertices[e[1]], n, s, 0,
                              p);
            mesh.vertices.insert(mesh.vertices.end(), p, p + 3);
        }
    // Inner points of face (A, B, C): A + a·(B − A)/n + b·(C − B)/n, 2 ≤ a ≤ n−1, 1 ≤ b ≤ a−1.
    for (const auto& f : kIcoFaces)
        for (int32_t a = 2; a <= n - 1; ++a)
            for (int32_t b = 1; b < a; ++b) {
                subdivision_point(kIcoVertices[f[0]], kIcoVertices[f[1]], kIcoVertices[f[2]], n, a,
                                  b, p);
                mesh.vertices.insert(mesh.vertices.end(), p, p + 3);
            }
    const int32_t edge_base = 12, face_base = 12 + 30 * (n - 1);
    const int32_t face_points = (n - 2) * (n - 1) / 2;
    // The vertex at (a, b) of face f: barycentric weights (n − a, a − b, b) on (A, B, C).
    auto vertex = [&](int32_t f, int32_t a, int32_t b) -> int32_t {
        const int32_t corner[3] = {kIcoFaces[f][0], kIcoFaces[f][1], kIcoFaces[f][2]};
        const int32_t w[3] = {n - a, a - b, b};
        int32_t zeros = 0;
        for (int32_t x : w) zeros += x == 0;
        if (zeros == 2)
            for (int k = 0; k < 3; ++k)
                if (w[k] == n) return corner[k];
        if (zeros == 1) {
            const int k0 = w[0] == 0 ? 1 : 0, k1 = w[2] == 0 ? 1 : 2;
            const auto [edge, forward] = find_edge(corner[k0], corner[k1]);
            // Along the edge from its first vertex: the weight of its second vertex.
            const int32_t step = forward ? w[k1] : w[k0];
            return edge_base + edge * (n - 1) + (step - 1);
        }
        return face_base + f * face_points + (a - 2) * (a - 1) / 2 + (b - 1);
    };
    if (n == 1) {
        for (const auto& f : kIcoFaces) mesh.triangles.insert(mesh.triangles.end(), f, f + 3);
        return mesh;
    }
    mesh.triangles.reserve(static_cast<size_t>(60 * n * n));
    for (int32_t f = 0; f < 20; ++f)
        for (int32_t a = 1; a <= n; ++a)
            for (int32_t b = 1; b <= a; ++b) {
                mesh.triangles.insert(
                    mesh.triangles.end(),
                    {vertex(f, a, b), vertex(f, a - 1, b - 1), vertex(f, a, b - 1)});
                if (b != a)
                    mesh.triangles.insert(
                        mesh.triangles.end(),
                        {vertex(f, a, b), vertex(f, a - 1, b), vertex(f, a - 1, b - 1)});
            }
    return mesh;
}

std::vector<double> spharm_pdm_evaluation_points(std::span<const double> vertices) {
    std::vector<double> out(vertices.size());
    for (size_t i = 0; i < vertices.size(); ++i) out[i] = -vertices[i];
    return out;
}

SpharmPdmParameterArrays spharm_pdm_parameter_arrays(std::span<const double> vertices) {
    const size_t n = vertices.size() / 3;
    SpharmPdmParameterArrays out;
    out.phi.resize(n), out.phi_half.resize(n), out.theta.resize(n), out.mix.resize(n);
    for (size_t i = 0; i < n; ++i) {
        const double x = vertices[3 * i], y = vertices[3 * i + 1], z = vertices[3 * i + 2];
        const double phi = std::atan2(y, x) + std::numbers::pi;
        const double half = phi > std::numbers::pi ? 2.0 * std::numbers::pi - phi : phi;
        // On the z axis z/0 is ±∞ and atan gives ±π/2, as in SPHARM-PDM.
        const double theta = std::atan(z / std::sqrt(x * x + y * y)) + std::numbers::pi / 2.0;
        out.phi[i] = phi;
        out.phi_half[i] = half;
        out.theta[i] = theta;
        out.mix[i] = theta / std::numbers::pi * (half / std::numbers::pi + 1.0);
    }
    return out;
}

}  // namespace voxsphere::stages
