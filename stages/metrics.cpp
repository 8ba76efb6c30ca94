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
/// Triangle centroids evaluated at a time by the held-back error (bounds its scratch to
/// kHeldbackBlock × 3 doubles per error degree, whatever the mesh's size).
constexpr size_t kHeldbackBlock = size_t{1} << 15;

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

TriangleStretch triangle_stretch(const double* ua, const double* ub, const double* uc,
                                 const double* qa, const double* qb, const double* qc,
                                 double scale) {
    const Vec3 a = engine::load(ua);
    const Vec3 d1 = sub(engine::load(ub), a);
    const Vec3 d2 = sub(engine::load(uc), a);
    const Vec3 q = engine::load(qa);
    const Vec3 e1 = sub(engine::load(qb), q);
    const Vec3 e2 = sub(engine::load(qc), q);
    // The domain triangle in an orthonormal frame of its plane: p_a = (0, 0), p_b = (s2, 0),
    // p_c = (s3, t3). The Jacobian's columns are S_s = e1/s2 and S_t = (e2 − (s3/s2)·e1)/t3
    // (Sander et al. 2001, §3), whose Gram matrix [a b; b c] has eigenvalues Γ², γ².
    const double s2 = norm(d1);
    const double t3 = s2 > 0.0 ? norm(cross(d1, d2)) / s2 : 0.0;
    TriangleStretch out;
    if (!(s2 > 0.0) || !(t3 > 0.0)) {
        out.largest = out.mean_square = std::numeric_limits<double>::infinity();
        return out;
    }
    const double s3 = dot(d2, d1) / s2;
    Vec3 ss{}, st{};
    for (size_t k = 0; k < 3; ++k) {
        ss[k] = scale * e1[k] / s2;
        st[k] = scale * (e2[k] - (s3 / s2) * e1[k]) / t3;
    }
    const double gss = dot(ss, ss), gst = dot(ss, st), gtt = dot(st, st);
    // Γ² = (a + c)/2 + sqrt(((a − c)/2)² + b²) for the Gram matrix [a b; b c] of S_s, S_t: a
    // sum of squares under the root, exact near a conformal triangle (Γ = γ), where the form
    // sqrt((Γ² + γ²)²/4 − Γ²γ²) cancels to √ε.
    out.largest = std::sqrt(0.5 * (gss + gtt) + std::hypot(0.5 * (gss - gtt), gst));
    const double product = norm(cross(ss, st));  // Γγ (the area ratio)
    out.smallest = out.largest > 0.0 ? product / out.largest : 0.0;
    out.mean_square = 0.5 * (gss + gtt);
    return out;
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

    // Stretch with the surface scaled to area 4π: Σ A_t (Γ_t² + γ_t²)/2 in the deterministic
    // order, max Γ_t (order-free), one pass.
    const double stretch_scale = area > 0.0 ? std::sqrt(four_pi / area) : 0.0;
    using SumMax = std::pair<double, double>;
    const SumMax stretch = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, nf, kGrain), SumMax{0.0, 0.0},
        [&](const tbb::blocked_range<size_t>& r, SumMax acc) {
            for (size_t t = r.begin(); t != r.end(); ++t) {
                const double* u = sphere.data();
                const double* v = vertices.data();
                const auto ia = static_cast<size_t>(3 * triangles[3 * t]);
                const auto ib = static_cast<size_t>(3 * triangles[3 * t + 1]);
                const auto ic = static_cast<size_t>(3 * triangles[3 * t + 2]);
                const TriangleStretch st = triangle_stretch(u + ia, u + ib, u + ic, v + ia,
                                                            v + ib, v + ic, stretch_scale);
                if (surface_area[t] > 0.0) acc.first += surface_area[t] * st.mean_square;
                acc.second = std::max(acc.second, st.largest);
            }
            return acc;
        },
        [](SumMax a, SumMax b) {
            return SumMax{a.first + b.first, std::max(a.second, b.second)};
        });
    m.stretch_l2 = area > 0.0 ? std::sqrt(stretch.first / area) : engine::kNaN;
    m.stretch_linf = area > 0.0 ? stretch.second : engine::kNaN;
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

namespace {

/// The held-back fields of `out` (one entry per degree): the expansion at every triangle's
/// centroid image normalize(u_a + u_b + u_c) against its surface centroid (v_a + v_b + v_c)/3,
/// block by block in triangle order (deterministic sums within and across blocks).
void heldback_errors(std::span<const double> vertices, std::span<const int32_t> triangles,
                     std::span<const double> sphere, std::span<const double> coefficients,
                     int32_t coefficient_degree, std::span<const int32_t> degrees,
                     double voxel_size, std::vector<engine::ReconstructionError>& out) {
    const size_t nf = triangles.size() / 3;
    if (nf == 0 || degrees.empty()) return;
    std::vector<double> sum_sq(degrees.size(), 0.0), max(degrees.size(), 0.0);
    std::vector<double> points, targets;
    for (size_t first = 0; first < nf; first += kHeldbackBlock) {
        const size_t n = std::min(kHeldbackBlock, nf - first);
        points.resize(3 * n);
        targets.resize(3 * n);
        tbb::parallel_for(tbb::blocked_range<size_t>(0, n, kGrain),
                          [&](const tbb::blocked_range<size_t>& r) {
                              for (size_t i = r.begin(); i != r.end(); ++i) {
                                  const size_t t = first + i;
                                  Vec3 u{0.0, 0.0, 0.0}, v{0.0, 0.0, 0.0};
                                  for (size_t c = 0; c < 3; ++c) {
                                      const int64_t k = triangles[3 * t + c];
                                      const Vec3 uk = at(sphere, k), vk = at(vertices, k);
                                      for (size_t d = 0; d < 3; ++d) {
                                          u[d] += uk[d];
                                          v[d] += vk[d];
                                      }
                                  }
                                  // ShBasis::evaluate normalizes the point itself.
                                  for (size_t d = 0; d < 3; ++d) {
                                      points[3 * i + d] = u[d];
                                      targets[3 * i + d] = v[d] / 3.0;
                                  }
                              }
                          });
        const auto recs =
            evaluate_sh_truncations(coefficients, coefficient_degree, degrees, points);
        for (size_t k = 0; k < degrees.size(); ++k) {
            const std::span<const double> rec(recs[k]), target(targets);
            auto dist = [&](size_t i) {
                const auto j = static_cast<int64_t>(i);
                return norm(sub(at(rec, j), at(target, j)));
            };
            sum_sq[k] += deterministic_sum(n, [&](size_t i) {
                const double d = dist(i);
                return d * d;
            });
            max[k] = std::max(max[k], tbb::parallel_reduce(
                                          tbb::blocked_range<size_t>(0, n, kGrain), 0.0,
                                          [&](const tbb::blocked_range<size_t>& r, double acc) {
                                              for (size_t i = r.begin(); i != r.end(); ++i)
                                                  acc = std::max(acc, dist(i));
                                              return acc;
                                          },
                                          [](double a, double b) { return std::max(a, b); }));
        }
    }
    for (size_t k = 0; k < degrees.size(); ++k) {
        auto& e = out[k];
        e.heldback_rms = std::sqrt(sum_sq[k] / static_cast<double>(nf));
        e.heldback_max = max[k];
        e.heldback_rms_voxels = e.heldback_rms / voxel_size;
        e.heldback_max_voxels = e.heldback_max / voxel_size;
    }
}

}  // namespace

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
    heldback_errors(vertices, triangles, sphere, coefficients, coefficient_degree, degrees,
                    voxel_size, out);
    return out;
}

}  // namespace voxsphere::stages
