#include "stages/relax.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "engine/errors.h"
#include "engine/vec3.h"
#include "stages/metrics.h"

namespace voxsphere::stages {
namespace {

using engine::cross;
using engine::det3;
using engine::dot;
using engine::Vec3;

Vec3 at(std::span<const double> x, int32_t v) {
    return engine::load(&x[3 * static_cast<size_t>(v)]);
}


/// Signed spherical area of the geodesic triangle (a, b, c): negative when det[a, b, c] ≤ 0 (a
/// flip of DESIGN §6; a degenerate triangle counts as flipped, as in count_flips).
double signed_area(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double e = engine::signed_spherical_area(a, b, c);
    return e > 0.0 ? e : std::min(e, -std::numeric_limits<double>::min());
}

/// The star of a vertex: its triangles as (triangle, a, b) with (v, a, b) counter-clockwise.
struct Corner {
    int32_t triangle, a, b;
};

}  // namespace

bool max_min_position(std::span<const std::array<double, 4>> rows, double& p1, double& p2,
                      double& s) {
    // rows: {g1, g2, c, w}: constraint g1 p1 + g2 p2 − w s ≥ −c.
    const size_t n = rows.size();
    bool found = false;
    double best = -std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < n; ++i)
        for (size_t j = i + 1; j < n; ++j)
            for (size_t k = j + 1; k < n; ++k) {
                // Columns (p1, p2, s): coefficients (g1, g2, −w), right-hand side −c (Cramer).
                const std::array<Vec3, 3> m = {Vec3{rows[i][0], rows[j][0], rows[k][0]},
                                               Vec3{rows[i][1], rows[j][1], rows[k][1]},
                                               Vec3{-rows[i][3], -rows[j][3], -rows[k][3]}};
                const Vec3 rhs = {-rows[i][2], -rows[j][2], -rows[k][2]};
                const double det = det3(m[0], m[1], m[2]);
                if (!(std::fabs(det) > 1e-300)) continue;
                const double x = det3(rhs, m[1], m[2]) / det;
                const double y = det3(m[0], rhs, m[2]) / det;
                const double z = det3(m[0], m[1], rhs) / det;
                if (!(z > best) || !std::isfinite(x) || !std::isfinite(y)) continue;
                bool feasible = true;
                for (const auto& r : rows) {
                    const double lhs = r[0] * x + r[1] * y + r[2];
                    const double bound = r[3] * z;
                    if (lhs <
                        bound - 1e-12 * (std::fabs(lhs) + std::fabs(bound) + std::fabs(r[2]))) {
                        feasible = false;
                        break;
                    }
                }
                if (!feasible) continue;
                best = z;
                p1 = x;
                p2 = y;
                found = true;
            }
    s = best;
    return found;
}

RelaxReport relax_min_area_ratio(std::span<const double> vertices,
                                 std::span<const int32_t> triangles, std::vector<double>& sphere,
                                 const RelaxOptions& options) {
    if (vertices.size() % 3 != 0 || sphere.size() != vertices.size() || triangles.size() % 3 != 0)
        throw engine::InvalidInput("relax: " + std::to_string(sphere.size()) +
                                   " sphere coordinates for " + std::to_string(vertices.size()) +
                                   " vertex coordinates");
    const auto nv = static_cast<int32_t>(vertices.size() / 3);
    const size_t nf = triangles.size() / 3;
    for (const int32_t v : triangles)
        if (v < 0 || v >= nv) throw engine::InvalidInput("relax: triangle corner out of range");
    RelaxReport report;
    // Targets: 4π A_t / A, so that r_t = E_t / target_t.
    auto target = surface_areas(vertices, triangles);
    double total = 0.0;
    for (const double a : target) total += a;
    if (!(total > 0.0)) return report;
    for (double& a : target) a *= 4.0 * std::numbers::pi / total;
    std::vector<double> ratio(nf);
    for (size_t t = 0; t < nf; ++t) {
        const double e = signed_area(at(sphere, triangles[3 * t]), at(sphere, triangles[3 * t + 1]),
                                     at(sphere, triangles[3 * t + 2]));
        ratio[t] = target[t] > 0.0 ? e / target[t] : std::numeric_limits<double>::infinity();
    }
    auto min_ratio = [&] { return *std::min_element(ratio.begin(), ratio.end()); };
    report.ratio_before = report.ratio_after = nf > 0 ? min_ratio() : 0.0;
    if (options.sweeps <= 0 || nf == 0) return report;

    // Stars (CSR): every corner's triangles with the other two corners counter-clockwise.
    std::vector<int32_t> offsets(static_cast<size_t>(nv) + 1, 0);
    for (const int32_t v : triangles) ++offsets[static_cast<size_t>(v) + 1];
    for (int32_t v = 0; v < nv; ++v) offsets[v + 1] += offsets[v];
    std::vector<Corner> star(triangles.size());
    {
        auto fill = offsets;
        for (size_t t = 0; t < nf; ++t)
            for (int k = 0; k < 3; ++k) {
                const int32_t v = triangles[3 * t + k];
                star[fill[v]++] = {static_cast<int32_t>(t), triangles[3 * t + (k + 1) % 3],
                                   triangles[3 * t + (k + 2) % 3]};
            }
    }
    auto star_min = [&](int32_t v) {
        double m = std::numeric_limits<double>::infinity();
        for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i)
            m = std::min(m, ratio[star[i].triangle]);
        return m;
    };

    std::vector<std::array<double, 4>> rows;
    std::vector<double> trial;
    // One vertex: the LP in the gnomonic plane at its position, then the move checked on the
    // sphere (halved up to 3 times towards the old position if the true ratios do not rise).
    auto relax_vertex = [&](int32_t v) -> bool {
        const Vec3 x = at(sphere, v);
        // Orthonormal e1, e2 with e1 × e2 = x (counter-clockwise seen from outside).
        const Vec3 seed = std::fabs(x[0]) < 0.6 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
        Vec3 e1 = cross(seed, x);
        const double l1 = std::sqrt(dot(e1, e1));
        for (double& c : e1) c /= l1;
        const Vec3 e2 = cross(x, e1);
        rows.clear();
        const double before = star_min(v);
        for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i) {
            const auto& c = star[i];
            const Vec3 qa = at(sphere, c.a), qb = at(sphere, c.b);
            const double da = dot(qa, x), db = dot(qb, x);
            if (!(da > 1e-3) || !(db > 1e-3)) return false;  // a neighbour far from v's hemisphere
            const double a1 = dot(qa, e1) / da, a2 = dot(qa, e2) / da;
            const double b1 = dot(qb, e1) / db, b2 = dot(qb, e2) / db;
            // Planar area of (p, a, b) = c0 + g·p; the area element of the gnomonic plane is
            // (1 + |y|²)^{3/2} times the sphere's, taken at the triangle's far corners' midpoint.
            const double m1 = 0.5 * (a1 + b1), m2 = 0.5 * (a2 + b2);
            const double kappa = std::pow(1.0 + m1 * m1 + m2 * m2, 1.5);
            const double w = target[c.triangle] * kappa;
            if (!(w > 0.0)) return false;
            rows.push_back({-0.5 * (b2 - a2), 0.5 * (b1 - a1), 0.5 * (a1 * b2 - a2 * b1), w});
        }
        if (rows.size() < 3) return false;
        double p1 = 0.0, p2 = 0.0, s = 0.0;
        if (!max_min_position(rows, p1, p2, s) || !(s > 0.0)) return false;
        trial.resize(3 * static_cast<size_t>(offsets[v + 1] - offsets[v]));
        for (int halving = 0; halving < 4; ++halving) {
            const double f = std::ldexp(1.0, -halving);
            Vec3 y = {x[0] + f * (p1 * e1[0] + p2 * e2[0]), x[1] + f * (p1 * e1[1] + p2 * e2[1]),
                      x[2] + f * (p1 * e1[2] + p2 * e2[2])};
            const double ly = std::sqrt(dot(y, y));
            for (double& c : y) c /= ly;
            double after = std::numeric_limits<double>::infinity();
            size_t j = 0;
            for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i, ++j) {
                const auto& c = star[i];
                const double e = signed_area(y, at(sphere, c.a), at(sphere, c.b));
                trial[j] = e / target[c.triangle];
                after = std::min(after, trial[j]);
            }
            if (after > before && after > 0.0) {
                for (int d = 0; d < 3; ++d) sphere[3 * static_cast<size_t>(v) + d] = y[d];
                j = 0;
                for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i, ++j)
                    ratio[star[i].triangle] = trial[j];
                return true;
            }
        }
        return false;
    };

    std::vector<std::pair<double, int32_t>> order;
    std::vector<char> picked(static_cast<size_t>(nv));
    int32_t stalled = 0;
    double current = report.ratio_before;
    for (int32_t sweep = 0; sweep < options.sweeps; ++sweep) {
        // The selection: corners of triangles below `below` × the min (of the min positive
        // ratio while flips are left), smallest star first.
        double low = std::numeric_limits<double>::infinity();
        for (const double r : ratio)
            if (r > 0.0) low = std::min(low, r);
        const double threshold = std::min(low * options.below, options.ceiling);
        order.clear();
        std::fill(picked.begin(), picked.end(), 0);
        for (size_t t = 0; t < nf; ++t)
            if (ratio[t] < threshold)
                for (int k = 0; k < 3; ++k) {
                    const int32_t v = triangles[3 * t + k];
                    if (!picked[v]) {
                        picked[v] = 1;
                        order.emplace_back(star_min(v), v);
                    }
                }
        if (order.empty()) break;
        std::sort(order.begin(), order.end());
        int64_t moves = 0;
        for (const auto& [m, v] : order) moves += relax_vertex(v) ? 1 : 0;
        report.moves += moves;
        ++report.sweeps;
        const double next = min_ratio();
        const bool gained = current > 0.0 ? next >= current * options.min_gain : next > current;
        current = next;
        if (moves == 0) break;
        stalled = gained ? 0 : stalled + 1;
        if (stalled >= options.patience) break;
    }
    report.ratio_after = current;
    return report;
}

}  // namespace voxsphere::stages
