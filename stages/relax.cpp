#include "stages/relax.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <tuple>
#include <utility>

#include <Eigen/Dense>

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

/// Orthonormal e1, e2 in the tangent plane at the unit vector x, with e1 × e2 = x
/// (counter-clockwise seen from outside).
std::pair<Vec3, Vec3> tangent_frame(const Vec3& x) {
    const Vec3 seed = std::fabs(x[0]) < 0.6 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    Vec3 e1 = cross(seed, x);
    const double l = std::sqrt(dot(e1, e1));
    for (double& c : e1) c /= l;
    return {e1, cross(x, e1)};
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

double joint_max_min(std::span<const int32_t> free, std::span<const int32_t> touched,
                     std::span<const double> target, std::vector<double>& sphere,
                     int32_t stages) {
    const size_t k = free.size(), m = touched.size() / 3;
    const auto n = static_cast<Eigen::Index>(2 * k + 1);  // (p, s): s is the last variable
    // Each corner's free vertex (or −1: it stays where it is).
    std::vector<int32_t> local(touched.size(), -1);
    for (size_t c = 0; c < touched.size(); ++c)
        if (const auto it = std::find(free.begin(), free.end(), touched[c]); it != free.end())
            local[c] = static_cast<int32_t>(it - free.begin());
    // Coordinates p in the tangent planes at `base`, rebased at every Newton iteration (so a
    // vertex is not held to the hemisphere around its start).
    std::vector<Vec3> base(k), e1(k), e2(k), y(k);
    std::vector<double> norm(k);
    auto rebase = [&](std::span<const Vec3> points) {
        for (size_t i = 0; i < k; ++i) {
            base[i] = points[i];
            std::tie(e1[i], e2[i]) = tangent_frame(base[i]);
        }
    };
    for (size_t i = 0; i < k; ++i) y[i] = at(sphere, free[i]);
    rebase(y);
    Eigen::VectorXd r(static_cast<Eigen::Index>(m));
    // Per triangle the gradient of r_t in its (up to 3) free corners' tangent coordinates.
    std::vector<std::array<double, 6>> grad(m);
    auto evaluate = [&](const Eigen::VectorXd& z, bool gradient) {
        for (size_t i = 0; i < k; ++i) {
            Vec3 q;
            for (int d = 0; d < 3; ++d)
                q[d] = base[i][d] + z[2 * i] * e1[i][d] + z[2 * i + 1] * e2[i][d];
            norm[i] = std::sqrt(dot(q, q));
            for (int d = 0; d < 3; ++d) y[i][d] = q[d] / norm[i];
        }
        for (size_t t = 0; t < m; ++t) {
            std::array<Vec3, 3> u;
            for (int j = 0; j < 3; ++j) {
                const int32_t l = local[3 * t + j];
                u[j] = l >= 0 ? y[l] : at(sphere, touched[3 * t + j]);
            }
            const double det = engine::orientation(u[0], u[1], u[2]);
            const double den = 1.0 + dot(u[0], u[1]) + dot(u[1], u[2]) + dot(u[2], u[0]);
            r[static_cast<Eigen::Index>(t)] = 2.0 * std::atan2(det, den) / target[t];
            if (!gradient) continue;
            // ∂E/∂u_a = 2(den·(u_b × u_c) − det·(u_b + u_c))/(det² + den²), cyclically.
            const double q = 2.0 / ((det * det + den * den) * target[t]);
            for (int j = 0; j < 3; ++j) {
                const int32_t l = local[3 * t + j];
                if (l < 0) {
                    grad[t][2 * j] = grad[t][2 * j + 1] = 0.0;
                    continue;
                }
                const Vec3& b = u[(j + 1) % 3];
                const Vec3& c = u[(j + 2) % 3];
                const Vec3 bc = cross(b, c);
                Vec3 g;
                for (int d = 0; d < 3; ++d) g[d] = q * (den * bc[d] - det * (b[d] + c[d]));
                // Through the projection y = q/|q|: (I − y yᵀ)/|q|, then onto e1, e2.
                const double gy = dot(g, y[l]);
                for (int d = 0; d < 3; ++d) g[d] = (g[d] - gy * y[l][d]) / norm[l];
                grad[t][2 * j] = dot(g, e1[l]);
                grad[t][2 * j + 1] = dot(g, e2[l]);
            }
        }
    };
    Eigen::VectorXd z = Eigen::VectorXd::Zero(n);
    evaluate(z, false);
    const double start = m > 0 ? r.minCoeff() : 0.0;
    if (m == 0 || !std::isfinite(start)) return start;
    const double scale = std::max(1.0, std::fabs(start));
    z[n - 1] = start - 0.1 * scale;
    double mu = 0.1 * scale;
    auto barrier = [&](double s) {  // after evaluate(): −s − μ Σ ln(r_t − s), +∞ if infeasible
        double f = -s;
        for (size_t t = 0; t < m; ++t) {
            const double g = r[static_cast<Eigen::Index>(t)] - s;
            if (!(g > 0.0)) return std::numeric_limits<double>::infinity();
            f -= mu * std::log(g);
        }
        return f;
    };
    Eigen::MatrixXd hessian(n, n);
    Eigen::VectorXd gradient(n), trial(n);
    std::array<Eigen::Index, 7> index;
    std::array<double, 7> row;
    for (int32_t stage = 0; stage < stages; ++stage, mu *= 0.1) {
        for (int iteration = 0; iteration < 60; ++iteration) {
            rebase(y);  // y: the positions at z, which become p = 0
            z.head(n - 1).setZero();
            evaluate(z, true);
            const double f = barrier(z[n - 1]);
            hessian.setZero();
            gradient.setZero();
            gradient[n - 1] = -1.0;
            for (size_t t = 0; t < m; ++t) {
                // a = ∇(r_t − s) (sparse: the free corners' coordinates and s).
                const double g = r[static_cast<Eigen::Index>(t)] - z[n - 1];
                int nz = 0;
                for (int j = 0; j < 3; ++j)
                    if (const int32_t l = local[3 * t + j]; l >= 0)
                        for (int d = 0; d < 2; ++d) {
                            index[nz] = 2 * l + d;
                            row[nz++] = grad[t][2 * j + d];
                        }
                index[nz] = n - 1;
                row[nz++] = -1.0;
                for (int i = 0; i < nz; ++i) {
                    gradient[index[i]] -= mu * row[i] / g;
                    for (int j = 0; j < nz; ++j)
                        hessian(index[i], index[j]) += mu * row[i] * row[j] / (g * g);
                }
            }
            hessian.diagonal().array() += 1e-12 * (hessian.trace() / static_cast<double>(n));
            const Eigen::VectorXd step = hessian.ldlt().solve(-gradient);
            const double decrement = -gradient.dot(step);
            if (!(decrement > 1e-12 * std::max(1.0, std::fabs(f)))) break;
            bool accepted = false;
            for (double t = 1.0; t > 1e-12; t *= 0.5) {
                trial = z + t * step;
                evaluate(trial, false);
                if (barrier(trial[n - 1]) <= f - 1e-4 * t * decrement) {
                    accepted = true;
                    break;
                }
            }
            if (!accepted) {
                evaluate(z, false);  // y back at z
                break;
            }
            z = trial;
        }
    }
    evaluate(z, false);
    for (size_t i = 0; i < k; ++i)
        for (int d = 0; d < 3; ++d) sphere[3 * static_cast<size_t>(free[i]) + d] = y[i][d];
    return r.minCoeff();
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
    auto min_positive_ratio = [&] {  // the min while flips are left
        double low = std::numeric_limits<double>::infinity();
        for (const double r : ratio)
            if (r > 0.0) low = std::min(low, r);
        return low;
    };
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
        const auto [e1, e2] = tangent_frame(x);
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
    double current = report.ratio_before;
    auto sweeps = [&] {  // until `patience` sweeps in a row gained less than min_gain
        int32_t stalled = 0;
        for (int32_t sweep = 0; sweep < options.sweeps; ++sweep) {
            // The selection: corners of triangles below `below` × the min (of the min positive
            // ratio while flips are left), smallest star first.
            const double threshold =
                std::min(min_positive_ratio() * options.below, options.ceiling);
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
    };
    sweeps();

    // Joint moves of the flips left (RelaxOptions::joint_vertices), region by region.
    std::vector<int32_t> region, free, touched_triangles, touched;
    std::vector<double> touched_target, saved, after;
    std::vector<char> in_region(nf, 0), seen(nf, 0);
    auto flipped = [&](size_t t) { return !(ratio[t] > 0.0); };
    auto corner = [&](int32_t t, int j) { return triangles[3 * static_cast<size_t>(t) + j]; };
    auto area_of = [&](int32_t t) {
        return signed_area(at(sphere, corner(t, 0)), at(sphere, corner(t, 1)),
                           at(sphere, corner(t, 2)));
    };
    for (size_t first = 0; options.joint_vertices > 0 && first < nf; ++first) {
        if (!flipped(first) || in_region[first]) continue;
        // The region: flipped triangles connected through shared corners (breadth first).
        region.assign(1, static_cast<int32_t>(first));
        in_region[first] = 1;
        for (size_t i = 0; i < region.size(); ++i)
            for (int j = 0; j < 3; ++j) {
                const int32_t v = corner(region[i], j);
                for (int32_t c = offsets[v]; c < offsets[v + 1]; ++c) {
                    const auto t = static_cast<size_t>(star[c].triangle);
                    if (flipped(t) && !in_region[t]) {
                        in_region[t] = 1;
                        region.push_back(static_cast<int32_t>(t));
                    }
                }
            }
        free.clear();
        for (const int32_t t : region)
            for (int j = 0; j < 3; ++j) free.push_back(corner(t, j));
        const double low = min_positive_ratio();  // the floor: it must not fall
        for (int32_t ring = 0; ring <= options.joint_rings; ++ring) {
            if (ring > 0) {  // one ring more: the neighbours of the free vertices
                const size_t inner = free.size();
                for (size_t i = 0; i < inner; ++i)
                    for (int32_t c = offsets[free[i]]; c < offsets[free[i] + 1]; ++c)
                        free.insert(free.end(), {star[c].a, star[c].b});
            }
            std::sort(free.begin(), free.end());
            free.erase(std::unique(free.begin(), free.end()), free.end());
            if (free.size() > static_cast<size_t>(options.joint_vertices)) break;
            // The triangles they touch (the solver takes those with a target area).
            touched_triangles.clear();
            for (const int32_t v : free)
                for (int32_t c = offsets[v]; c < offsets[v + 1]; ++c)
                    if (const int32_t t = star[c].triangle; !seen[t]) {
                        seen[t] = 1;
                        touched_triangles.push_back(t);
                    }
            touched.clear();
            touched_target.clear();
            for (const int32_t t : touched_triangles) {
                seen[t] = 0;
                if (!(target[t] > 0.0)) continue;
                for (int j = 0; j < 3; ++j) touched.push_back(corner(t, j));
                touched_target.push_back(target[t]);
            }
            saved.clear();
            for (const int32_t v : free) {
                const Vec3 x = at(sphere, v);
                saved.insert(saved.end(), x.begin(), x.end());
            }
            joint_max_min(free, touched, touched_target, sphere);
            // Kept if every touched triangle has positive area and none fell below the floor,
            // to 1e-12 of it: a region that returns to the map's own smallest ratio ties with
            // the floor to the last bits, which the rounding of the build decides (session 22:
            // icosphere swap 11 was rejected at 0.99624307434941339 < ...362 without FMA).
            bool keep = true;
            after.clear();
            const double floor = low * (1.0 - 1e-12);
            for (const int32_t t : touched_triangles) {
                const double e = area_of(t);
                after.push_back(e);
                if (!(e > 0.0) || (target[t] > 0.0 && e / target[t] < floor)) keep = false;
            }
            if (!keep) {
                for (size_t i = 0; i < free.size(); ++i)
                    std::copy_n(&saved[3 * i], 3, &sphere[3 * static_cast<size_t>(free[i])]);
                continue;
            }
            for (size_t i = 0; i < touched_triangles.size(); ++i)
                if (const int32_t t = touched_triangles[i]; target[t] > 0.0)
                    ratio[t] = after[i] / target[t];
            report.moves += static_cast<int64_t>(free.size());
            ++report.joint_moves;
            break;
        }
    }
    if (report.joint_moves > 0) {
        current = min_ratio();
        sweeps();
    }
    report.ratio_after = current;
    return report;
}

}  // namespace voxsphere::stages
