#include "stages/reconstruct.h"

#include <array>
#include <cmath>
#include <string>
#include <unordered_map>

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include "engine/errors.h"
#include "stages/metrics.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

constexpr int32_t kMaxLevel = 10;  // 10·4^10 + 2 ≈ 10.5M vertices

void normalize(double* p) {
    const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    for (int k = 0; k < 3; ++k) p[k] /= n;
}

}  // namespace

SphereMesh icosphere(int32_t level) {
    if (level < 0 || level > kMaxLevel) {
        throw engine::InvalidInput("icosphere: level " + std::to_string(level) +
                                   " is outside [0, " + std::to_string(kMaxLevel) + "]");
    }
    const double t = (1.0 + std::sqrt(5.0)) / 2.0;
    SphereMesh m;
    m.vertices = {-1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, 0, 0, -1, t, 0, 1, t,
                  0, -1, -t, 0, 1, -t, t, 0, -1, t, 0, 1, -t, 0, -1, -t, 0, 1};
    for (size_t v = 0; v < m.vertices.size(); v += 3) normalize(&m.vertices[v]);
    m.triangles = {0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4,
                   11, 10, 2, 10, 7, 6, 7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8,
                   3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1};
    for (int32_t l = 0; l < level; ++l) {
        std::unordered_map<int64_t, int32_t> midpoint;
        midpoint.reserve(m.triangles.size());
        auto mid = [&](int32_t a, int32_t b) {
            const int64_t key = a < b ? (int64_t{a} << 32) | b : (int64_t{b} << 32) | a;
            const auto [it, inserted] =
                midpoint.try_emplace(key, static_cast<int32_t>(m.vertices.size() / 3));
            if (inserted) {
                std::array<double, 3> p{};
                for (int k = 0; k < 3; ++k)
                    p[static_cast<size_t>(k)] =
                        m.vertices[3 * static_cast<size_t>(a) + k] +
                        m.vertices[3 * static_cast<size_t>(b) + k];
                normalize(p.data());
                m.vertices.insert(m.vertices.end(), p.begin(), p.end());
            }
            return it->second;
        };
        std::vector<int32_t> next;
        next.reserve(4 * m.triangles.size());
        for (size_t f = 0; f < m.triangles.size(); f += 3) {
            const int32_t a = m.triangles[f], b = m.triangles[f + 1], c = m.triangles[f + 2];
            const int32_t ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
            next.insert(next.end(), {a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca});
        }
        m.triangles = std::move(next);
    }
    return m;
}

double mesh_area(std::span<const double> vertices, std::span<const int32_t> triangles) {
    const size_t nf = triangles.size() / 3;
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, nf, 4096), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double acc) {
            for (size_t f = r.begin(); f != r.end(); ++f) {
                const double* a = &vertices[3 * static_cast<size_t>(triangles[3 * f])];
                const double* b = &vertices[3 * static_cast<size_t>(triangles[3 * f + 1])];
                const double* c = &vertices[3 * static_cast<size_t>(triangles[3 * f + 2])];
                const double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
                const double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
                const double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                                     u[0] * v[1] - u[1] * v[0]};
                acc += 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            }
            return acc;
        },
        [](double a, double b) { return a + b; });
}

Reconstruction reconstruct(std::span<const double> coefficients, int32_t coefficient_degree,
                           const SphereMesh& sphere, const ReconstructOptions& options) {
    const int32_t degrees[] = {options.degree};
    return std::move(reconstruct_degrees(coefficients, coefficient_degree, sphere, degrees)[0]);
}

std::vector<Reconstruction> reconstruct_degrees(std::span<const double> coefficients,
                                                int32_t coefficient_degree,
                                                const SphereMesh& sphere,
                                                std::span<const int32_t> degrees) {
    // evaluate_sh_truncations checks the degree range and the coefficient count.
    auto points =
        evaluate_sh_truncations(coefficients, coefficient_degree, degrees, sphere.vertices);
    std::vector<Reconstruction> out(degrees.size());
    for (size_t i = 0; i < degrees.size(); ++i) {
        Reconstruction& r = out[i];
        r.degree = degrees[i];
        r.vertices = std::move(points[i]);
        r.triangles = sphere.triangles;
        r.volume = mesh_volume(r.vertices, r.triangles);
        r.area = mesh_area(r.vertices, r.triangles);
    }
    return out;
}

}  // namespace voxsphere::stages
