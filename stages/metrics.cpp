#include "stages/metrics.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include "engine/errors.h"
#include "engine/vec3.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

/// Floor for E_t and for edge lengths on the sphere: a collapsed triangle/edge gives a huge but
/// finite |ln r_t| (≈ 690) instead of a silent inf/NaN in D_A and D_L.
constexpr double kTinyFloor = 1e-300;
constexpr size_t kGrain = 4096;

using engine::cross;
using engine::det3;
using engine::dot;
using engine::norm;
using engine::orientation;
using engine::sub;
using engine::Vec3;

Vec3 at(std::span<const double> a, int64_t i) {
    return engine::load(a.data() + static_cast<size_t>(3 * i));
}

void check_mesh(const char* what, std::span<const double> vertices,
                std::span<const int32_t> triangles) {
    if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0) {
        throw engine::InvalidInput(std::string(what) + ": vertices (" +
                                   std::to_string(vertices.size()) + ") and triangles (" +
                                   std::to_string(triangles.size()) + ") must be #V×3 and #F×3");
    }
    const auto nv = static_cast<int64_t>(vertices.size() / 3);
    const bool ok = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, triangles.size(), kGrain), true,
        [&](const tbb::blocked_range<size_t>& r, bool acc) {
            for (size_t i = r.begin(); i != r.end() && acc; ++i) {
                acc = triangles[i] >= 0 && triangles[i] < nv;
            }
            return acc;
        },
        [](bool a, bool b) { return a && b; });
    if (!ok) {
        throw engine::InvalidInput(std::string(what) + ": a triangle index is outside [0, " +
                                   std::to_string(nv) + ")");
    }
}

/// Deterministic sum over [0, n) of f(i) (fixed split tree, fixed combination order).
template <typename F>
double deterministic_sum(size_t n, F&& f) {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, n, kGrain), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double acc) {
            for (size_t i = r.begin(); i != r.end(); ++i) acc += f(i);
            return acc;
        },
        [](double a, double b) { return a + b; });
}

}  // namespace

double spherical_triangle_area(const double* a, const double* b, const double* c) {
    const Vec3 va = engine::load(a), vb = engine::load(b), vc = engine::load(c);
    const double numerator = std::abs(orientation(va, vb, vc));
    const double denominator = 1.0 + dot(va, vb) + dot(vb, vc) + dot(vc, va);
    // atan2 keeps E/2 in [0, π) when the denominator is ≤ 0 (triangles larger than a hemisphere's
    // worth of angle), where atan(num/den) would give the wrong branch.
    return 2.0 * std::atan2(numerator, denominator);
}

std::vector<double> spherical_areas(std::span<const double> sphere,
                                    std::span<const int32_t> triangles) {
    check_mesh("spherical_areas", sphere, triangles);
    const size_t nf = triangles.size() / 3;
    std::vector<double> areas(nf);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nf, kGrain),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t t = r.begin(); t != r.end(); ++t) {
                              areas[t] = spherical_triangle_area(
                                  sphere.data() + 3 * triangles[3 * t],
                                  sphere.data() + 3 * triangles[3 * t + 1],
                                  sphere.data() + 3 * triangles[3 * t + 2]);
                          }
                      });
    return areas;
}

std::vector<double> surface_areas(std::span<const double> vertices,
                                  std::span<const int32_t> triangles) {
    check_mesh("surface_areas", vertices, triangles);
    const size_t nf = triangles.size() / 3;
    std::vector<double> areas(nf);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nf, kGrain),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t t = r.begin(); t != r.end(); ++t) {
                              const Vec3 a = at(vertices, triangles[3 * t]);
                              const Vec3 b = at(vertices, triangles[3 * t + 1]);
                              const Vec3 c = at(vertices, triangles[3 * t + 2]);
                              areas[t] = 0.5 * norm(cross(sub(b, a), sub(c, a)));
                          }
                      });
    return areas;
}

int64_t count_flips(std::span<const double> sphere, std::span<const int32_t> triangles) {
    return tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, triangles.size() / 3, kGrain), int64_t{0},
        [&](const tbb::blocked_range<size_t>& r, int64_t n) {
            for (size_t t = r.begin(); t != r.end(); ++t)
                // !(det > 0): a NaN determinant (a non-finite point) is a flip too.
                n += !(orientation(at(sphere, triangles[3 * t]), at(sphere, triangles[3 * t + 1]),
                                   at(sphere, triangles[3 * t + 2])) > 0.0)
                         ? 1
                         : 0;
            return n;
        },
        std::plus<>());
}

engine::MapMetrics compute_map_metrics(std::span<const double> vertices,
                                       std::span<const int32_t> triangles,
                                       std::span<const double> sphere) {
    check_mesh("compute_map_metrics", vertices, triangles);
    if (sphere.size() != vertices.size()) {
        throw engine::InvalidInput("compute_map_metrics: sphere map has " +
                                   std::to_string(sphere.size() / 3) + " points for " +
                                   std::to_string(vertices.size() / 3) + " vertices");
    }
    engine::MapMetrics m;
    const size_t nf = triangles.size() / 3;
    if (nf == 0) {
        m.flips = 0;
        m.spherical_area_sum = 0.0;
        m.surface_area = 0.0;
        return m;
    }

    // Pass 1: per-triangle surface area A_t, spherical area E_t and orientation.
    std::vector<double> surface_area(nf);
    std::vector<double> sphere_area(nf);
    std::vector<uint8_t> flipped(nf);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nf, kGrain),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t t = r.begin(); t != r.end(); ++t) {
                              const int32_t ia = triangles[3 * t];
                              const int32_t ib = triangles[3 * t + 1];
                              const int32_t ic = triangles[3 * t + 2];
                              const Vec3 a = at(vertices, ia);
                              const Vec3 b = at(vertices, ib);
                              const Vec3 c = at(vertices, ic);
                              surface_area[t] = 0.5 * norm(cross(sub(b, a), sub(c, a)));
                              const Vec3 ua = at(sphere, ia);
                              const Vec3 ub = at(sphere, ib);
                              const Vec3 uc = at(sphere, ic);
                              flipped[t] = !(orientation(ua, ub, uc) > 0.0) ? 1 : 0;  // NaN: flip
                              sphere_area[t] = spherical_triangle_area(
                                  sphere.data() + 3 * ia, sphere.data() + 3 * ib,
                                  sphere.data() + 3 * ic);
                          }
                      });
    const double area = deterministic_sum(nf, [&](size_t t) { return surface_area[t]; });
    m.spherical_area_sum = deterministic_sum(nf, [&](size_t t) { return sphere_area[t]; });
    m.surface_area = area;
    m.flips = static_cast<int64_t>(
        deterministic_sum(nf, [&](size_t t) { return static_cast<double>(flipped[t]); }));

    // Pass 2: area ratios. r_t = (E_t/4π)/(A_t/A) with E_t floored at kTinyFloor; a triangle of
    // zero surface area has r_t = +inf (counted in max and outside) and weight A_t/A = 0 in D_A.
    const double four_pi = 4.0 * std::numbers::pi;
    auto ratio = [&](size_t t) {
        const double e = std::max(sphere_area[t], kTinyFloor);
        return surface_area[t] > 0.0 ? (e / four_pi) * (area / surface_area[t])
                                     : std::numeric_limits<double>::infinity();
    };
    m.area_distortion = deterministic_sum(nf, [&](size_t t) {
        if (!(surface_area[t] > 0.0)) return 0.0;
        return (surface_area[t] / area) * std::abs(std::log(ratio(t)));
    });
    m.area_ratio_outside =
        deterministic_sum(nf,
                          [&](size_t t) {
                              const double r = ratio(t);
                              return (r < 0.5 || r > 2.0) ? 1.0 : 0.0;
                          }) /
        static_cast<double>(nf);
    using MinMax = std::pair<double, double>;
    const MinMax range = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, nf, kGrain),
        MinMax{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()},
        [&](const tbb::blocked_range<size_t>& r, MinMax acc) {
            for (size_t t = r.begin(); t != r.end(); ++t) {
                const double v = ratio(t);
                acc.first = std::min(acc.first, v);
                acc.second = std::max(acc.second, v);
            }
            return acc;
        },
        [](MinMax a, MinMax b) {
            return MinMax{std::min(a.first, b.first), std::max(a.second, b.second)};
        });
    m.area_ratio_min = range.first;
    m.area_ratio_max = range.second;
    surface_area = {};
    sphere_area = {};
    flipped = {};

    // Pass 3: unique undirected edges (sorted (min, max) keys, so also meshes with inconsistent
    // orientation count each edge once).
    std::vector<uint64_t> edges(3 * nf);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nf, kGrain),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t t = r.begin(); t != r.end(); ++t) {
                              for (size_t e = 0; e < 3; ++e) {
                                  const auto i = static_cast<uint32_t>(triangles[3 * t + e]);
                                  const auto j =
                                      static_cast<uint32_t>(triangles[3 * t + (e + 1) % 3]);
                                  edges[3 * t + e] = (static_cast<uint64_t>(std::min(i, j)) << 32) |
                                                     std::max(i, j);
                              }
                          }
                      });
    tbb::parallel_sort(edges.begin(), edges.end());
    edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
    const double length_scale = area > 0.0 ? std::sqrt(four_pi / area) : 0.0;
    const double dl_sum = deterministic_sum(edges.size(), [&](size_t e) {
        const auto i = static_cast<int64_t>(edges[e] >> 32);
        const auto j = static_cast<int64_t>(edges[e] & 0xffffffffU);
        const Vec3 ui = at(sphere, i);
        const Vec3 uj = at(sphere, j);
        // atan2(|u_i×u_j|, u_i·u_j) = arccos(u_i·u_j) without arccos's loss near 0 and π.
        const double l_sphere = std::max(std::atan2(norm(cross(ui, uj)), dot(ui, uj)), kTinyFloor);
        const double l_surface =
            std::max(norm(sub(at(vertices, i), at(vertices, j))) * length_scale, kTinyFloor);
        return std::abs(std::log(l_sphere / l_surface));
    });
    m.length_distortion = edges.empty() ? 0.0 : dl_sum / static_cast<double>(edges.size());
    return m;
}

double mesh_volume(std::span<const double> vertices, std::span<const int32_t> triangles) {
    check_mesh("mesh_volume", vertices, triangles);
    const size_t nv = vertices.size() / 3;
    if (nv == 0) return 0.0;
    // Relative to the centroid (same value for a closed mesh, without the cancellation of
    // det[a,b,c] far from the origin).
    Vec3 o{0.0, 0.0, 0.0};
    for (size_t k = 0; k < 3; ++k)
        o[k] = deterministic_sum(nv, [&](size_t i) { return vertices[3 * i + k]; }) /
               static_cast<double>(nv);
    return deterministic_sum(triangles.size() / 3, [&](size_t t) {
               const Vec3 a = sub(at(vertices, triangles[3 * t]), o);
               const Vec3 b = sub(at(vertices, triangles[3 * t + 1]), o);
               const Vec3 c = sub(at(vertices, triangles[3 * t + 2]), o);
               return det3(a, b, c);
           }) /
           6.0;
}

engine::ReconstructionError reconstruction_error(
    std::span<const double> vertices, std::span<const int32_t> triangles,
    std::span<const double> sphere, std::span<const double> coefficients,
    int32_t coefficient_degree, int32_t degree, double voxel_size, double voxel_volume) {
    const int32_t degrees[] = {degree};
    return reconstruction_errors(vertices, triangles, sphere, coefficients, coefficient_degree,
                                 degrees, voxel_size, voxel_volume)[0];
}

std::vector<engine::ReconstructionError> reconstruction_errors(
    std::span<const double> vertices, std::span<const int32_t> triangles,
    std::span<const double> sphere, std::span<const double> coefficients,
    int32_t coefficient_degree, std::span<const int32_t> degrees, double voxel_size,
    double voxel_volume) {
    check_mesh("reconstruction_error", vertices, triangles);
    if (sphere.size() != vertices.size()) {
        throw engine::InvalidInput("reconstruction_error: sphere map has " +
                                   std::to_string(sphere.size() / 3) + " points for " +
                                   std::to_string(vertices.size() / 3) + " vertices");
    }
    if (!(voxel_size > 0.0)) {
        throw engine::InvalidInput("reconstruction_error: voxel size " +
                                   std::to_string(voxel_size) + " is not positive");
    }
    const std::vector<std::vector<double>> recs =
        evaluate_sh_truncations(coefficients, coefficient_degree, degrees, sphere);
    const size_t nv = vertices.size() / 3;
    std::vector<engine::ReconstructionError> out(degrees.size());
    for (size_t k = 0; k < degrees.size(); ++k) {
        const std::vector<double>& rec = recs[k];
        engine::ReconstructionError& e = out[k];
        e.degree = degrees[k];
        auto dist = [&](size_t i) {
            return norm(sub(at(std::span<const double>(rec), static_cast<int64_t>(i)),
                            at(vertices, static_cast<int64_t>(i))));
        };
        if (nv > 0) {
            const double sq = deterministic_sum(nv, [&](size_t i) {
                const double d = dist(i);
                return d * d;
            });
            e.rms = std::sqrt(sq / static_cast<double>(nv));
            e.max = tbb::parallel_reduce(
                tbb::blocked_range<size_t>(0, nv, kGrain), 0.0,
                [&](const tbb::blocked_range<size_t>& r, double acc) {
                    for (size_t i = r.begin(); i != r.end(); ++i) acc = std::max(acc, dist(i));
                    return acc;
                },
                [](double a, double b) { return std::max(a, b); });
            e.rms_voxels = e.rms / voxel_size;
            e.max_voxels = e.max / voxel_size;
        }
        e.volume = mesh_volume(rec, triangles);
        e.volume_rel_error = (e.volume - voxel_volume) / voxel_volume;
    }
    return out;
}

}  // namespace voxsphere::stages
