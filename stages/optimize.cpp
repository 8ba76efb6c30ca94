#include "stages/optimize.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <limits>
#include <numbers>
#include <numeric>
#include <cstdio>

#include <Eigen/SparseCholesky>
#include <iostream>  // Eigen/MetisSupport uses std::cerr without including it
#include <Eigen/MetisSupport>
#include <Eigen/SparseCore>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "engine/budget_clock.h"
#include "engine/errors.h"
#include "engine/fast_math.h"
#include "engine/memory.h"
#include "engine/vec3.h"
#include "stages/multigrid.h"
#include "stages/metrics.h"

namespace voxsphere::stages {

namespace {

constexpr double kFourPi = 4.0 * std::numbers::pi;
constexpr size_t kGrain = 2048;   // elements per task
constexpr size_t kSumBlock = 4096;  // fixed summation blocks: the sum is thread-count independent
/// From this vertex count the preconditioner's factor is ordered by METIS' nested dissection
/// instead of AMD (measured in session 8 on voxel ellipsoids, L + εI of the triangle graph:
/// entries of L per row AMD / METIS 32 / 27 at 9k vertices, 48 / 36 at 75k, 55 / 39 at 153k;
/// factorization 29 / 45 ms, 560 / 530 ms, 1.94 / 1.31 s).
constexpr int32_t kMetisVertices = 50'000;
/// From this vertex count freed heap pages go back to the kernel (engine::release_free_memory,
/// glibc malloc_trim) inside the preconditioner's setup and between the phases: a large object's
/// freed arrays would otherwise add to the next allocation's peak (session 8 on the 101k
/// ellipsoid: the ordering's workspace, ~440 B per vertex, and the L-BFGS vectors before the
/// final metrics; README). Chosen equal to kMetisVertices, not measured on its own.
constexpr int32_t kTrimVertices = 50'000;

using engine::cross;
using engine::det3;
using engine::dot;
using engine::load;
using engine::Vec3;

/// Loops over fewer elements than this run on the calling thread: a 5k-vertex object's loops
/// (15k coordinates) took longer to split into TBB tasks than to run, and in a batch run the
/// other core works on another object anyway (session 9: ~20 such passes per iteration).
constexpr size_t kSerialElements = 32768;

template <class F>
void parallel_range(size_t n, F&& f) {
    if (n < kSerialElements) {
        for (size_t i = 0; i < n; ++i) f(i);
        return;
    }
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, kGrain),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t i = r.begin(); i != r.end(); ++i) f(i);
                      });
}

/// Σ over fixed blocks of kSumBlock elements of block(begin, end), the blocks in parallel (or
/// on the calling thread when n < serial_below) and then added in order: the result does not
/// depend on the thread count. No per-term array (it was 16–40 B per vertex of the optimizer's
/// peak).
template <class F>
double sum_blocks(size_t n, size_t serial_below, F&& block) {
    const size_t blocks = (n + kSumBlock - 1) / kSumBlock;
    const auto range = [&](size_t b) { return block(b * kSumBlock, std::min(n, (b + 1) * kSumBlock)); };
    double total = 0.0;
    if (n < serial_below) {
        for (size_t b = 0; b < blocks; ++b) total += range(b);
        return total;
    }
    std::vector<double> partial(blocks, 0.0);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, blocks, 1),
                      [&](const tbb::blocked_range<size_t>& r) {
                          for (size_t b = r.begin(); b != r.end(); ++b) partial[b] = range(b);
                      });
    for (const double v : partial) total += v;
    return total;
}

/// Σ_{i<n} term(i), each block summed in order; always split (the terms are the energy's
/// triangles and edges, worth it even for small objects).
template <class F>
double blocked_sum(size_t n, F&& term) {
    return sum_blocks(n, 0, [&](size_t begin, size_t end) {
        double sum = 0.0;
        for (size_t i = begin; i < end; ++i) sum += term(i);
        return sum;
    });
}

/// CSR of vertex → slots: the indices into `elements` (element·arity + position) holding it.
void incidence(std::span<const int32_t> elements, int32_t vertices,
               std::vector<int32_t>& start, std::vector<int32_t>& slots) {
    start.assign(static_cast<size_t>(vertices) + 1, 0);
    for (int32_t v : elements) ++start[static_cast<size_t>(v) + 1];
    for (size_t i = 1; i < start.size(); ++i) start[i] += start[i - 1];
    slots.resize(elements.size());
    std::vector<int32_t> fill(start.begin(), start.end() - 1);
    for (size_t s = 0; s < elements.size(); ++s)
        slots[static_cast<size_t>(fill[static_cast<size_t>(elements[s])]++)] =
            static_cast<int32_t>(s);
}

}  // namespace

const char* to_string(Objective objective) {
    switch (objective) {
        case Objective::area: return "area";
        case Objective::isometric: return "isometric";
        case Objective::combined: return "combined";
    }
    return "?";
}

const char* to_string(Variables variables) {
    return variables == Variables::tangent ? "tangent" : "spherical";
}

bool objective_from_string(const std::string& name, Objective& out) {
    for (Objective o : {Objective::area, Objective::isometric, Objective::combined})
        if (name == to_string(o)) return out = o, true;
    return false;
}

bool variables_from_string(const std::string& name, Variables& out) {
    for (Variables v : {Variables::tangent, Variables::spherical})
        if (name == to_string(v)) return out = v, true;
    return false;
}

OptimizeOptions optimize_options(const engine::Config::Optimize& c) {
    OptimizeOptions o;
    objective_from_string(c.objective, o.objective);  // validated by engine::validate
    variables_from_string(c.variables, o.variables);
    solver_from_string(c.solver, o.solver);
    o.area_weight = c.area_weight;
    o.length_weight = c.length_weight;
    o.preconditioner = c.preconditioner;
    o.flip_margin = c.flip_margin;
    o.constraint_weight = c.constraint_weight;
    o.lbfgs_rank = c.lbfgs_rank;
    o.multigrid_vertices = c.multigrid_vertices;
    o.max_iterations = c.max_iterations;
    o.relative_decrease = c.relative_decrease;
    o.decrease_window = c.decrease_window;
    o.converged_area_distortion = c.converged_area_distortion;
    o.stall_relative_decrease = c.stall_relative_decrease;
    o.gradient_tolerance = c.gradient_tolerance;
    o.target_area_distortion = c.target_area_distortion;
    o.area_bound = c.area_bound;
    o.area_bound_iterations = c.area_bound_iterations;
    o.restart_step_ratio = c.restart_step_ratio;
    o.untangle_reembed = c.untangle_reembed;
    o.equalize_latitude = c.equalize_latitude;
    o.untangle_iterations = c.untangle_iterations;
    o.untangle_rounds = c.untangle_rounds;
    o.free_iterations = c.free_iterations;
    o.free_after = c.free_after;
    o.untangle_weight_growth = c.untangle_weight_growth;
    reembed_weights_from_string(c.untangle_weights.c_str(), o.reembed.weights);
    return o;
}

// ---- energy ---------------------------------------------------------------------------------

MapEnergy::MapEnergy(std::span<const double> vertices, std::span<const int32_t> triangles,
                     const OptimizeOptions& options)
    : triangles_(triangles), vertex_count_(static_cast<int32_t>(vertices.size() / 3)) {
    if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0 || triangles.empty())
        throw engine::InvalidInput("optimize: vertex and triangle arrays must be non-empty #×3");
    for (int32_t v : triangles)
        if (v < 0 || v >= vertex_count_)
            throw engine::InvalidInput("optimize: triangle index " + std::to_string(v) +
                                       " out of range");
    const size_t faces = triangles.size() / 3;
    const double f = static_cast<double>(faces);
    switch (options.objective) {
        case Objective::area: area_weight_ = 1.0; break;
        case Objective::isometric: length_weight_ = 1.0; break;
        case Objective::combined:
            area_weight_ = options.area_weight;
            length_weight_ = options.length_weight;
            break;
    }
    constraint_weight_ = options.constraint_weight;
    margin_ = options.flip_margin;
    barrier_weight_ = options.barrier_weight;
    barrier_margin_ = options.barrier_margin;

    // T_t = 4π·A_t/A from the physical surface (anisotropic spacing gives unequal A_t), or
    // from the given targets.
    if (!options.target_areas.empty() && options.target_areas.size() != faces)
        throw engine::InvalidInput("optimize: " + std::to_string(options.target_areas.size()) +
                                   " target areas for " + std::to_string(faces) + " triangles");
    target_area_.resize(faces);
    double total = 0.0;
    for (size_t t = 0; t < faces; ++t) {
        const Vec3 a = load(&vertices[3 * static_cast<size_t>(triangles[3 * t])]);
        const Vec3 b = load(&vertices[3 * static_cast<size_t>(triangles[3 * t + 1])]);
        const Vec3 c = load(&vertices[3 * static_cast<size_t>(triangles[3 * t + 2])]);
        const Vec3 n = cross({b[0] - a[0], b[1] - a[1], b[2] - a[2]},
                             {c[0] - a[0], c[1] - a[1], c[2] - a[2]});
        target_area_[t] = 0.5 * std::sqrt(dot(n, n));
        total += target_area_[t];
    }
    if (!(total > 0.0)) throw engine::InvalidInput("optimize: the surface has zero area");
    const double mean = kFourPi / f;
    inv_mean_target_ = 1.0 / mean;
    const double surface_total = total;  // the isometric term scales the surface itself
    if (!options.target_areas.empty()) {
        total = 0.0;
        for (size_t t = 0; t < faces; ++t) {
            if (!(options.target_areas[t] >= 0.0))
                throw engine::InvalidInput("optimize: negative or NaN target area");
            target_area_[t] = options.target_areas[t];
            total += target_area_[t];
        }
        if (!(total > 0.0)) throw engine::InvalidInput("optimize: the target areas sum to 0");
    }
    for (double& a : target_area_) a = std::max(kFourPi * a / total, 1e-6 * mean);
    tri_grad_.resize(faces * 2);
    tri_flip_.resize(faces);
    incidence(triangles, vertex_count_, tri_start_, tri_slots_);

    if (length_weight_ > 0.0) {
        std::vector<std::pair<int32_t, int32_t>> e;
        e.reserve(triangles.size());
        for (size_t t = 0; t < faces; ++t)
            for (int k = 0; k < 3; ++k) {
                const int32_t i = triangles[3 * t + static_cast<size_t>(k)];
                const int32_t j = triangles[3 * t + static_cast<size_t>((k + 1) % 3)];
                e.emplace_back(std::min(i, j), std::max(i, j));
            }
        std::sort(e.begin(), e.end());
        e.erase(std::unique(e.begin(), e.end()), e.end());
        edges_.resize(2 * e.size());
        target_length_.resize(e.size());
        const double scale = std::sqrt(kFourPi / surface_total);
        double norm = 0.0;
        for (size_t k = 0; k < e.size(); ++k) {
            edges_[2 * k] = e[k].first;
            edges_[2 * k + 1] = e[k].second;
            const Vec3 a = load(&vertices[3 * static_cast<size_t>(e[k].first)]);
            const Vec3 b = load(&vertices[3 * static_cast<size_t>(e[k].second)]);
            const Vec3 d{a[0] - b[0], a[1] - b[1], a[2] - b[2]};
            target_length_[k] = std::sqrt(dot(d, d)) * scale;
            norm += target_length_[k] * target_length_[k];
        }
        length_norm_ = norm;
        edge_grad_.resize(e.size());
        incidence(edges_, vertex_count_, edge_start_, edge_slots_);
    }
    u_.resize(static_cast<size_t>(vertex_count_) * 3);
    norm_.resize(static_cast<size_t>(vertex_count_));
}

double MapEnergy::evaluate(std::span<const double> x, double* gradient, int64_t* flips) const {
    if (x.size() != u_.size())
        throw engine::InvalidInput("optimize: map has " + std::to_string(x.size() / 3) +
                                   " points for " + std::to_string(vertex_count_) + " vertices");
    parallel_range(norm_.size(), [&](size_t i) {
        const double n = std::sqrt(x[3 * i] * x[3 * i] + x[3 * i + 1] * x[3 * i + 1] +
                                   x[3 * i + 2] * x[3 * i + 2]);
        norm_[i] = n;
        for (int k = 0; k < 3; ++k) u_[3 * i + static_cast<size_t>(k)] = x[3 * i + static_cast<size_t>(k)] / n;
    });
    const double inv_f = 1.0 / static_cast<double>(tri_flip_.size());
    const double wa = area_weight_ * inv_f, wc = constraint_weight_ * inv_f;
    const double wb = barrier_weight_ * inv_f;
    const double it = inv_mean_target_;
    double value = blocked_sum(tri_flip_.size(), [&](size_t t) {
        const Vec3 a = load(&u_[3 * static_cast<size_t>(triangles_[3 * t])]);
        const Vec3 b = load(&u_[3 * static_cast<size_t>(triangles_[3 * t + 1])]);
        const Vec3 c = load(&u_[3 * static_cast<size_t>(triangles_[3 * t + 2])]);
        const double det = engine::orientation(a, b, c);
        const double den = 1.0 + dot(a, b) + dot(b, c) + dot(c, a);
        const double target = target_area_[t];
        double term = 0.0, d_det = 0.0, d_den = 0.0;
        if (wa > 0.0) {
            const double e = 2.0 * engine::fast_atan2(det, den);  // signed spherical area
            const double dev = (e - target) * it;
            term += wa * dev * dev;
            const double d_e = 2.0 * wa * dev * it;
            const double q = 2.0 / (den * den + det * det);
            d_det += d_e * q * den;
            d_den -= d_e * q * det;
        }
        const double s = det / (2.0 * target);
        if (s < margin_) {
            term += wc * (margin_ - s) * (margin_ - s);
            d_det -= wc * (margin_ - s) / target;
        }
        if (barrier_ && s > 0.0 && s < barrier_margin_) {
            // Flip-free phase: β·ln²(s/κ_b) → ∞ as the triangle degenerates (see header).
            const double l = std::log(s / barrier_margin_);
            term += wb * l * l;
            d_det += wb * l / (s * target);
        }
        tri_flip_[t] = !(det > 0.0);  // a NaN determinant is a flip too
        tri_grad_[2 * t] = d_det;
        tri_grad_[2 * t + 1] = d_den;
        if (gauss_newton_) {
            // 2·(∂r/∂(det, den))(∂r/∂(det, den))ᵀ summed over the triangle's residuals.
            double h_dd = 0.0, h_dn = 0.0, h_nn = 0.0;
            if (wa > 0.0) {
                const double q = 2.0 / (den * den + det * det);
                const double k = 2.0 * wa * it * it * q * q;
                h_dd += k * den * den;
                h_dn -= k * den * det;
                h_nn += k * det * det;
            }
            if (s < margin_) h_dd += wc / (2.0 * target * target);
            if (barrier_ && s > 0.0 && s < barrier_margin_) h_dd += 2.0 * wb / (det * det);
            tri_gn_[3 * t] = h_dd;
            tri_gn_[3 * t + 1] = h_dn;
            tri_gn_[3 * t + 2] = h_nn;
        }
        return term;
    });
    if (flips != nullptr) {
        int64_t n = 0;
        for (int8_t f : tri_flip_) n += f;
        *flips = n;
    }
    if (length_weight_ > 0.0) {
        const double wl = length_weight_ / length_norm_;
        value += blocked_sum(target_length_.size(), [&](size_t e) {
            const Vec3 a = load(&u_[3 * static_cast<size_t>(edges_[2 * e])]);
            const Vec3 b = load(&u_[3 * static_cast<size_t>(edges_[2 * e + 1])]);
            const Vec3 ab{a[0] - b[0], a[1] - b[1], a[2] - b[2]};
            const double len = std::sqrt(dot(ab, ab));  // chord, like the surface's edge length
            const double dev = len - target_length_[e];
            const double term = wl * dev * dev;
            // ∂λ/∂a = (a − b)/λ = −∂λ/∂b; coincident points (λ = 0) have no direction to move
            // apart: no gradient.
            edge_grad_[e] = len > 1e-300 ? 2.0 * wl * dev / len : 0.0;
            if (gauss_newton_) edge_gn_[e] = len > 1e-300 ? 2.0 * wl / (len * len) : 0.0;
            return term;
        });
    }
    if (gradient != nullptr) last_gradient(gradient);
    return value;
}

void MapEnergy::last_gradient(double* gradient) const {
    // Each vertex gathers its triangles' and edges' terms from the scalars evaluate() cached
    // (∂F/∂det and ∂F/∂den per triangle, ∂F/∂λ / λ per edge), recomputing the cross products: a
    // rejected line-search trial costs no gradient, and no per-element 9- or 6-vector is stored.
    gather(tri_grad_.data(), edge_grad_.data(), gradient);
}

void MapEnergy::gather(const double* tri, const double* edge, double* out) const {
    const bool with_edges = length_weight_ > 0.0;
    parallel_range(norm_.size(), [&](size_t i) {
        Vec3 g{0.0, 0.0, 0.0};
        const auto add = [&](double s, const Vec3& a, double t, const Vec3& b) {
            for (size_t d = 0; d < 3; ++d) g[d] += s * a[d] + t * b[d];
        };
        for (int32_t q = tri_start_[i]; q < tri_start_[i + 1]; ++q) {
            const auto slot = static_cast<size_t>(tri_slots_[static_cast<size_t>(q)]);
            const size_t t = slot / 3, k = slot % 3;
            // The corner's two others in cyclic order: ∂det/∂u_k = o1 × o2, ∂den/∂u_k = o1 + o2.
            const Vec3 o1 = load(&u_[3 * static_cast<size_t>(triangles_[3 * t + (k + 1) % 3])]);
            const Vec3 o2 = load(&u_[3 * static_cast<size_t>(triangles_[3 * t + (k + 2) % 3])]);
            add(tri[2 * t], cross(o1, o2), tri[2 * t + 1],
                {o1[0] + o2[0], o1[1] + o2[1], o1[2] + o2[2]});
        }
        if (with_edges)
            for (int32_t q = edge_start_[i]; q < edge_start_[i + 1]; ++q) {
                const auto slot = static_cast<size_t>(edge_slots_[static_cast<size_t>(q)]);
                const size_t e = slot / 2;
                const Vec3 o = load(&u_[3 * static_cast<size_t>(edges_[2 * e + 1 - slot % 2])]);
                const Vec3 v = load(&u_[3 * i]);
                const double k = edge[e];
                for (size_t d = 0; d < 3; ++d) g[d] += k * (v[d] - o[d]);
            }
        // d/dx F(x/‖x‖) = (I − u uᵀ) ∂F/∂u / ‖x‖
        const Vec3 u = load(&u_[3 * i]);
        const double r = dot(g, u);
        for (size_t d = 0; d < 3; ++d) out[3 * i + d] = (g[d] - r * u[d]) / norm_[i];
    });
}

void MapEnergy::set_gauss_newton_cache(bool on) const {
    gauss_newton_ = on;
    if (!on) return;
    tri_gn_.resize(3 * tri_flip_.size());
    gn_tri_.resize(2 * tri_flip_.size());
    edge_gn_.resize(target_length_.size());
    gn_edge_.resize(target_length_.size());
}

void MapEnergy::gauss_newton_product(std::span<const double> v, std::span<double> out) const {
    parallel_range(tri_flip_.size(), [&](size_t t) {
        const size_t ia = 3 * static_cast<size_t>(triangles_[3 * t]);
        const size_t ib = 3 * static_cast<size_t>(triangles_[3 * t + 1]);
        const size_t ic = 3 * static_cast<size_t>(triangles_[3 * t + 2]);
        const Vec3 a = load(&u_[ia]), b = load(&u_[ib]), c = load(&u_[ic]);
        const Vec3 va = load(&v[ia]), vb = load(&v[ib]), vc = load(&v[ic]);
        // d det[v] = (b×c)·v_a + (c×a)·v_b + (a×b)·v_c,
        // d den[v] = (b+c)·v_a + (c+a)·v_b + (a+b)·v_c
        const double w_det = dot(cross(b, c), va) + dot(cross(c, a), vb) + dot(cross(a, b), vc);
        double w_den = 0.0;
        for (size_t d = 0; d < 3; ++d)
            w_den += (b[d] + c[d]) * va[d] + (c[d] + a[d]) * vb[d] + (a[d] + b[d]) * vc[d];
        const double* h = &tri_gn_[3 * t];
        gn_tri_[2 * t] = h[0] * w_det + h[1] * w_den;
        gn_tri_[2 * t + 1] = h[1] * w_det + h[2] * w_den;
    });
    if (length_weight_ > 0.0)
        parallel_range(target_length_.size(), [&](size_t e) {
            const size_t ia = 3 * static_cast<size_t>(edges_[2 * e]);
            const size_t ib = 3 * static_cast<size_t>(edges_[2 * e + 1]);
            double w = 0.0;
            for (size_t d = 0; d < 3; ++d) w += (u_[ia + d] - u_[ib + d]) * (v[ia + d] - v[ib + d]);
            gn_edge_[e] = edge_gn_[e] * w;
        });
    gather(gn_tri_.data(), gn_edge_.data(), out.data());
}

int64_t MapEnergy::count_flips(std::span<const double> x) const {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, tri_flip_.size(), kSumBlock), int64_t{0},
        [&](const tbb::blocked_range<size_t>& r, int64_t n) {
            for (size_t t = r.begin(); t != r.end(); ++t) {
                const Vec3 a = load(&x[3 * static_cast<size_t>(triangles_[3 * t])]);
                const Vec3 b = load(&x[3 * static_cast<size_t>(triangles_[3 * t + 1])]);
                const Vec3 c = load(&x[3 * static_cast<size_t>(triangles_[3 * t + 2])]);
                n += !(engine::orientation(a, b, c) > 0.0);  // NaN: flip
            }
            return n;
        },
        [](int64_t a, int64_t b) { return a + b; });
}

double MapEnergy::area_distortion(std::span<const double> x) const {
    return blocked_sum(tri_flip_.size(), [&](size_t t) {
        const auto at = [&](int k) {
            const double* p = &x[3 * static_cast<size_t>(triangles_[3 * t + static_cast<size_t>(k)])];
            const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
            return Vec3{p[0] / n, p[1] / n, p[2] / n};
        };
        const Vec3 a = at(0), b = at(1), c = at(2);
        const double det = engine::orientation(a, b, c);
        const double e = 2.0 * engine::fast_atan2(det, 1.0 + dot(a, b) + dot(b, c) + dot(c, a));
        return det > 0.0 ? target_area_[t] / kFourPi * std::abs(std::log(e / target_area_[t]))
                         : std::numeric_limits<double>::infinity();
    });
}

namespace {

/// First t ∈ (0, cap] with p(t) = c0 + c1·t + c2·t² + c3·t³ ≤ 0, for p(0) = c0 > 0; cap if none.
/// p is monotone between its critical points, so a sign change is found exactly, then bisected.
double first_root(double c0, double c1, double c2, double c3, double cap) {
    // No root in (0, cap] when even the negative terms at their largest cannot reach c0:
    // p(t) ≥ c0 + min(c1,0)·cap + min(c2,0)·cap² + min(c3,0)·cap³ for t ∈ [0, cap]. Most
    // triangles of a step pass this test; it halved the cost of the flip bound (README).
    if (c0 + ((std::min(c3, 0.0) * cap + std::min(c2, 0.0)) * cap + std::min(c1, 0.0)) * cap > 0.0)
        return cap;
    const auto p = [&](double t) { return ((c3 * t + c2) * t + c1) * t + c0; };
    double knots[2];
    int n = 0;
    const double qa = 3.0 * c3, qb = 2.0 * c2, qc = c1;
    if (std::abs(qa) > 1e-300) {
        const double disc = qb * qb - 4.0 * qa * qc;
        if (disc >= 0.0) {
            const double r = std::sqrt(disc);
            const double q = -0.5 * (qb + (qb >= 0.0 ? r : -r));  // stable quadratic roots
            knots[n++] = q / qa;
            if (q != 0.0) knots[n++] = qc / q;
        }
    } else if (std::abs(qb) > 1e-300) {
        knots[n++] = -qc / qb;
    }
    if (n == 2 && knots[0] > knots[1]) std::swap(knots[0], knots[1]);
    double lo = 0.0;
    const auto bracket = [&](double hi) {
        for (int k = 0; k < 80 && hi - lo > 1e-15 * hi; ++k) {
            const double mid = 0.5 * (lo + hi);
            (p(mid) > 0.0 ? lo : hi) = mid;
        }
        return lo;
    };
    for (int k = 0; k < n; ++k) {
        if (knots[k] <= lo || knots[k] >= cap) continue;
        if (p(knots[k]) <= 0.0) return bracket(knots[k]);
        lo = knots[k];
    }
    return p(cap) <= 0.0 ? bracket(cap) : cap;
}

/// Coefficients c0..c3 of det(a + t·da, b + t·db, c + t·dc) for triangle t of x moving along d.
std::array<double, 4> flip_cubic(std::span<const int32_t> triangles, std::span<const double> x,
                                 std::span<const double> d, size_t t) {
    const size_t ia = 3 * static_cast<size_t>(triangles[3 * t]);
    const size_t ib = 3 * static_cast<size_t>(triangles[3 * t + 1]);
    const size_t ic = 3 * static_cast<size_t>(triangles[3 * t + 2]);
    const Vec3 a = load(&x[ia]), b = load(&x[ib]), c = load(&x[ic]);
    const Vec3 da = load(&d[ia]), db = load(&d[ib]), dc = load(&d[ic]);
    return {engine::orientation(a, b, c), det3(da, b, c) + det3(a, db, c) + det3(a, b, dc),
            det3(da, db, c) + det3(da, b, dc) + det3(a, db, dc), det3(da, db, dc)};
}

}  // namespace

double MapEnergy::max_feasible_step(std::span<const double> x, std::span<const double> d,
                                    double cap) const {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, tri_flip_.size(), kSumBlock), cap,
        [&](const tbb::blocked_range<size_t>& r, double best) {
            for (size_t t = r.begin(); t != r.end(); ++t) {
                const auto c = flip_cubic(triangles_, x, d, t);
                if (c[0] <= 0.0) return 0.0;  // already flipped: no feasible step
                best = std::min(best, first_root(c[0], c[1], c[2], c[3], best));
            }
            return best;
        },
        [](double a, double b) { return std::min(a, b); });
}

int64_t MapEnergy::freeze_blocking(std::span<const double> x, std::span<double> d,
                                   double step) const {
    parallel_range(tri_flip_.size(), [&](size_t t) {
        const auto c = flip_cubic(triangles_, x, d, t);
        tri_flip_[t] = c[0] <= 0.0 || first_root(c[0], c[1], c[2], c[3], step) < step;
    });
    int64_t frozen = 0;
    for (size_t t = 0; t < tri_flip_.size(); ++t) {
        if (!tri_flip_[t]) continue;
        for (size_t k = 0; k < 3; ++k) {
            double* v = &d[3 * static_cast<size_t>(triangles_[3 * t + k])];
            frozen += v[0] != 0.0 || v[1] != 0.0 || v[2] != 0.0;
            v[0] = v[1] = v[2] = 0.0;
        }
    }
    return frozen;
}

const char* to_string(Solver solver) {
    switch (solver) {
        case Solver::lbfgs: return "lbfgs";
        case Solver::gauss_newton: return "gauss_newton";
        case Solver::automatic: return "auto";
    }
    return "?";
}

bool solver_from_string(const std::string& name, Solver& out) {
    for (Solver v : {Solver::lbfgs, Solver::gauss_newton, Solver::automatic})
        if (name == to_string(v)) return out = v, true;
    return false;
}

// ---- variables ------------------------------------------------------------------------------

namespace {

/// The optimization variables p and their relation to the map: evaluation, retraction
/// p ⊕ t·d, tangent projection and the flip-free step bound.
class Space {
public:
    Space(const MapEnergy& energy, Variables variables)
        : energy_(energy), variables_(variables),
          n_(static_cast<size_t>(energy.vertex_count())) {
        if (variables == Variables::spherical) {  // unit-vector scratch for (θ, φ) only
            x_.resize(3 * n_);
            g3_.resize(3 * n_);
        }
    }

    [[nodiscard]] size_t size() const {
        return variables_ == Variables::tangent ? 3 * n_ : 2 * n_;
    }

    /// F(p) and its gradient (tangent for unit vectors) when `gradient` is non-null; flips of
    /// the map.
    double evaluate(std::span<const double> p, double* gradient, int64_t& flips) {
        if (variables_ == Variables::tangent) return energy_.evaluate(p, gradient, &flips);
        to_unit(p, x_.data());
        const double f = energy_.evaluate(x_, nullptr, &flips);
        if (gradient != nullptr) last_gradient(p, gradient);
        return f;
    }

    /// The gradient at p, which must be the point of the last evaluate() call.
    void last_gradient(std::span<const double> p, double* gradient) {
        if (variables_ == Variables::tangent) return energy_.last_gradient(gradient);
        energy_.last_gradient(g3_.data());
        parallel_range(n_, [&](size_t i) {
            const double st = std::sin(p[2 * i]), ct = std::cos(p[2 * i]);
            const double sp = std::sin(p[2 * i + 1]), cp = std::cos(p[2 * i + 1]);
            const double* g = &g3_[3 * i];
            gradient[2 * i] = g[0] * ct * cp + g[1] * ct * sp - g[2] * st;
            gradient[2 * i + 1] = -g[0] * st * sp + g[1] * st * cp;
        });
    }

    /// out = p ⊕ t·d: a step and re-projection (unit vectors) or a plain step (θ, φ).
    void retract(std::span<const double> p, std::span<const double> d, double t,
                 std::vector<double>& out) const {
        out.resize(p.size());
        if (variables_ == Variables::tangent) {
            parallel_range(n_, [&](size_t i) {
                double y[3], nn = 0.0;
                for (size_t k = 0; k < 3; ++k) {
                    y[k] = p[3 * i + k] + t * d[3 * i + k];
                    nn += y[k] * y[k];
                }
                const double inv = 1.0 / std::sqrt(nn);
                for (size_t k = 0; k < 3; ++k) out[3 * i + k] = y[k] * inv;
            });
        } else {
            parallel_range(p.size(), [&](size_t k) { out[k] = p[k] + t * d[k]; });
        }
    }

    /// Removes the radial part of v (unit vectors); nothing for (θ, φ).
    void project(std::span<const double> p, std::span<double> v) const {
        if (variables_ != Variables::tangent) return;
        parallel_range(n_, [&](size_t i) {
            const double r = p[3 * i] * v[3 * i] + p[3 * i + 1] * v[3 * i + 1] +
                             p[3 * i + 2] * v[3 * i + 2];
            for (size_t k = 0; k < 3; ++k) v[3 * i + k] -= r * p[3 * i + k];
        });
    }

    /// Largest flip-free step ≤ cap along d (exact for unit vectors; for (θ, φ) the path is not
    /// linear in R³, so the line search's flip test alone decides).
    double max_step(std::span<const double> p, std::span<const double> d, double cap) const {
        return variables_ == Variables::tangent ? energy_.max_feasible_step(p, d, cap) : cap;
    }

    /// Zeroes d at the vertices of triangles that flip before `step` (unit vectors only).
    int64_t freeze_blocking(std::span<const double> p, std::span<double> d, double step) const {
        return variables_ == Variables::tangent ? energy_.freeze_blocking(p, d, step) : 0;
    }

    /// The map's unit vectors for p.
    std::span<const double> positions(std::span<const double> p) {
        if (variables_ == Variables::tangent) return p;
        to_unit(p, x_.data());
        return x_;
    }

    void to_unit(std::span<const double> p, double* x) const {
        parallel_range(n_, [&](size_t i) {
            const double st = std::sin(p[2 * i]);
            x[3 * i] = st * std::cos(p[2 * i + 1]);
            x[3 * i + 1] = st * std::sin(p[2 * i + 1]);
            x[3 * i + 2] = std::cos(p[2 * i]);
        });
    }

    const MapEnergy& energy() const { return energy_; }

private:
    const MapEnergy& energy_;
    Variables variables_;
    size_t n_;
    std::vector<double> x_, g3_;
};

/// a·b with four interleaved partial sums per block (one chain of dependent additions was 5.5 %
/// of a batch run's time, session 9), blocks as in sum_blocks.
double pdot(std::span<const double> a, std::span<const double> b) {
    return sum_blocks(a.size(), kSerialElements, [&](size_t begin, size_t end) {
        double s[4] = {0.0, 0.0, 0.0, 0.0};
        size_t i = begin;
        for (; i + 4 <= end; i += 4)
            for (size_t k = 0; k < 4; ++k) s[k] += a[i + k] * b[i + k];
        for (; i < end; ++i) s[0] += a[i] * b[i];
        return (s[0] + s[1]) + (s[2] + s[3]);
    });
}

void paxpy(double alpha, std::span<const double> x, std::span<double> y) {
    parallel_range(x.size(), [&](size_t i) { y[i] += alpha * x[i]; });
}

/// max_i |v_i| (exact in any order).
double max_abs(std::span<const double> v) {
    double m[4] = {0.0, 0.0, 0.0, 0.0};
    size_t i = 0;
    for (; i + 4 <= v.size(); i += 4)
        for (size_t k = 0; k < 4; ++k) m[k] = std::max(m[k], std::abs(v[i + k]));
    for (; i < v.size(); ++i) m[0] = std::max(m[0], std::abs(v[i]));
    return std::max(std::max(m[0], m[1]), std::max(m[2], m[3]));
}

/// H0 = γ·M⁻¹ for L-BFGS with M = L + ε·I, L the graph Laplacian of the triangles applied to
/// each coordinate (a Sobolev / quadratic-proxy preconditioner: the area and length energies
/// are second-order in the vertex positions like L, so M⁻¹ removes the growth of their
/// condition number with the vertex count that makes plain L-BFGS need O(V) iterations).
/// M⁻¹ is applied by M's exact sparse factor below `multigrid_vertices` and by one
/// smoothed-aggregation V-cycle (stages/multigrid.h, O(V)) from there.
class LaplacianPreconditioner {
public:
    LaplacianPreconditioner(std::span<const int32_t> triangles, int32_t vertices,
                            int32_t multigrid_vertices)
        : n_(vertices), eps_(4.0 * std::numbers::pi / vertices), triangles_(triangles) {
        // Each edge of the closed oriented surface once: as the directed edge with i < j.
        std::vector<int32_t> edges;
        edges.reserve(triangles.size());
        for (size_t f = 0; f < triangles.size() / 3; ++f)
            for (size_t k = 0; k < 3; ++k) {
                const int32_t i = triangles[3 * f + k], j = triangles[3 * f + (k + 1) % 3];
                if (i < j) edges.insert(edges.end(), {i, j});
            }
        const auto n = static_cast<size_t>(vertices);
        if (vertices >= multigrid_vertices) {
            build_multigrid(edges);
            return;
        }
        // The lower triangle of M column by column, written in place (a triplet list and
        // setFromTriplets' transposed copy were 2.5× the matrix at the factorization's peak).
        std::vector<int32_t> degree(n, 0), below(n + 1, 0);
        for (size_t e = 0; e < edges.size(); e += 2) {
            ++degree[static_cast<size_t>(edges[e])];
            ++degree[static_cast<size_t>(edges[e + 1])];
            ++below[static_cast<size_t>(edges[e]) + 1];  // entry (max, min) in column min
        }
        for (size_t k = 0; k < n; ++k) below[k + 1] += below[k];
        std::vector<int32_t> rows(static_cast<size_t>(below[n]));
        {
            std::vector<int32_t> fill(below.begin(), below.end() - 1);
            for (size_t e = 0; e < edges.size(); e += 2)
                rows[static_cast<size_t>(fill[static_cast<size_t>(edges[e])]++)] = edges[e + 1];
        }
        Eigen::SparseMatrix<float> m(vertices, vertices);  // only the factor is kept
        Eigen::VectorXi sizes(vertices);
        for (size_t k = 0; k < n; ++k) sizes[static_cast<Eigen::Index>(k)] = 1 + below[k + 1] - below[k];
        m.reserve(sizes);
        for (size_t k = 0; k < n; ++k) {
            const auto col = static_cast<int>(k);
            m.insert(col, col) = static_cast<float>(degree[k] + eps_);
            std::sort(rows.begin() + below[k], rows.begin() + below[k + 1]);
            for (int32_t q = below[k]; q < below[k + 1]; ++q)
                m.insert(rows[static_cast<size_t>(q)], col) = -1.0f;
        }
        m.makeCompressed();
        degree = {};
        below = {};
        rows = {};
        edges = {};
        if (vertices >= kMetisVertices)
            factor<Eigen::MetisOrdering<int>>(m);
        else
            factor<Eigen::AMDOrdering<int>>(m);
        m = {};
        if (vertices >= kTrimVertices) engine::release_free_memory();
    }
    /// v ← M⁻¹ v per coordinate (v is #V×3, row-major; the cycle's approximation of it from
    /// multigrid_vertices). By hand on Eigen's factor: Eigen's
    /// solve runs the sparse triangular solves once per right-hand side column (3 passes over L
    /// each way, strided); this one sweeps L once each way for the three coordinates together.
    void solve(std::span<double> v) {
        if (multigrid_) {
            const auto n = static_cast<Eigen::Index>(n_);
            b_.resize(n, 3);
            for (Eigen::Index i = 0; i < n; ++i)
                for (Eigen::Index k = 0; k < 3; ++k) b_(i, k) = v[static_cast<size_t>(3 * i + k)];
            multigrid_->apply(b_, x_);
            for (Eigen::Index i = 0; i < n; ++i)
                for (Eigen::Index k = 0; k < 3; ++k) v[static_cast<size_t>(3 * i + k)] = x_(i, k);
            return;
        }
        const auto& l = ldlt_->matrixL().nestedExpression();  // strictly lower, unit diagonal
        const int* start = l.outerIndexPtr();
        const int* row = l.innerIndexPtr();
        const float* value = l.valuePtr();
        const auto& perm = p_.indices();
        const auto& diag = ldlt_->vectorD();
        const auto n = static_cast<size_t>(n_);
        y_.resize(3 * n);
        for (size_t i = 0; i < n; ++i)  // y = P v
            for (size_t k = 0; k < 3; ++k)
                y_[3 * static_cast<size_t>(perm[static_cast<Eigen::Index>(i)]) + k] = v[3 * i + k];
        for (size_t j = 0; j < n; ++j) {  // L y' = y
            const double a = y_[3 * j], b = y_[3 * j + 1], c = y_[3 * j + 2];
            for (int q = start[j]; q < start[j + 1]; ++q) {
                const auto i = static_cast<size_t>(row[q]);
                if (i <= j) continue;
                const double lij = value[q];
                y_[3 * i] -= lij * a;
                y_[3 * i + 1] -= lij * b;
                y_[3 * i + 2] -= lij * c;
            }
        }
        for (size_t j = 0; j < n; ++j) {
            const double inv = 1.0 / static_cast<double>(diag[static_cast<Eigen::Index>(j)]);
            for (size_t k = 0; k < 3; ++k) y_[3 * j + k] *= inv;
        }
        for (size_t j = n; j-- > 0;) {  // Lᵀ y'' = y'
            double a = y_[3 * j], b = y_[3 * j + 1], c = y_[3 * j + 2];
            for (int q = start[j]; q < start[j + 1]; ++q) {
                const auto i = static_cast<size_t>(row[q]);
                if (i <= j) continue;
                const double lij = value[q];
                a -= lij * y_[3 * i];
                b -= lij * y_[3 * i + 1];
                c -= lij * y_[3 * i + 2];
            }
            y_[3 * j] = a, y_[3 * j + 1] = b, y_[3 * j + 2] = c;
        }
        for (size_t i = 0; i < n; ++i)  // v = Pᵀ y''
            for (size_t k = 0; k < 3; ++k)
                v[3 * i + k] = y_[3 * static_cast<size_t>(perm[static_cast<Eigen::Index>(i)]) + k];
    }
    /// out = M v (#V×3), the same edges as quadratic_form.
    void multiply(std::span<const double> v, std::span<double> out) const {
        for (size_t k = 0; k < v.size(); ++k) out[k] = eps_ * v[k];
        for (size_t f = 0; f < triangles_.size() / 3; ++f)
            for (size_t k = 0; k < 3; ++k) {
                const size_t i = 3 * static_cast<size_t>(triangles_[3 * f + k]);
                const size_t j = 3 * static_cast<size_t>(triangles_[3 * f + (k + 1) % 3]);
                for (size_t c = 0; c < 3; ++c) {
                    const double d = 0.5 * (v[i + c] - v[j + c]);
                    out[i + c] += d;
                    out[j + c] -= d;
                }
            }
    }
    /// sᵀ M s = Σ_edges ‖s_i − s_j‖² + ε‖s‖² (s is #V×3), the edges from the triangles (each
    /// edge of the closed surface is in two).
    [[nodiscard]] double quadratic_form(std::span<const double> s) const {
        double sum = 0.0;
        for (size_t f = 0; f < triangles_.size() / 3; ++f)
            for (size_t k = 0; k < 3; ++k) {
                const double* a = &s[3 * static_cast<size_t>(triangles_[3 * f + k])];
                const double* b = &s[3 * static_cast<size_t>(triangles_[3 * f + (k + 1) % 3])];
                for (int c = 0; c < 3; ++c) sum += (a[c] - b[c]) * (a[c] - b[c]);
            }
        double norm2 = 0.0;
        for (const double v : s) norm2 += v * v;
        return 0.5 * sum + eps_ * norm2;
    }

private:
    /// M with both triangles in double (`edges`: i < j pairs) and its multigrid cycle. Measured
    /// (session 12, optimizer benchmark, one thread, README "Benchmarks"): the 200k-vertex
    /// sphere 4.31 s → 1.74 s for 5 instead of 4 iterations, the 101k ellipsoid from its convex
    /// map 3.05 s → 1.51 s (23 instead of 24 iterations); on 8 ~5k phantoms (every size forced
    /// to the cycle) 527 against 519 iterations, so the factor stays below multigrid_vertices.
    void build_multigrid(const std::vector<int32_t>& edges) {
        const auto n = static_cast<size_t>(n_);
        std::vector<int32_t> start(n + 2, 0);
        for (const int32_t v : edges) ++start[static_cast<size_t>(v) + 2];
        for (size_t k = 0; k < n; ++k) start[k + 2] += start[k + 1];
        std::vector<int32_t> adjacent(edges.size());
        for (size_t e = 0; e < edges.size(); e += 2) {
            const auto i = static_cast<size_t>(edges[e]), j = static_cast<size_t>(edges[e + 1]);
            adjacent[static_cast<size_t>(start[i + 1]++)] = edges[e + 1];
            adjacent[static_cast<size_t>(start[j + 1]++)] = edges[e];
        }
        Eigen::SparseMatrix<double> m(n_, n_);
        Eigen::VectorXi sizes(n_);
        for (size_t k = 0; k < n; ++k)
            sizes[static_cast<Eigen::Index>(k)] = 1 + start[k + 1] - start[k];
        m.reserve(sizes);
        std::vector<int32_t> column;
        for (size_t k = 0; k < n; ++k) {
            column.assign(adjacent.begin() + start[k], adjacent.begin() + start[k + 1]);
            const auto degree = static_cast<double>(column.size());
            column.push_back(static_cast<int32_t>(k));
            std::sort(column.begin(), column.end());
            for (const int32_t r : column)
                m.insert(r, static_cast<int>(k)) = r == static_cast<int32_t>(k) ? degree + eps_ : -1.0;
        }
        m.makeCompressed();
        multigrid_ = std::make_unique<SmoothedAggregationCycle>(m);
    }

    /// Sparse LDLᵀ of M in single precision (a preconditioner needs no more digits; κ(M) ≈
    /// 3V/π, so ~1e-3 relative at 100k vertices; BM_optimize_small: 539 iterations, 963
    /// evaluations, as in double): 8 instead of 12 bytes per entry of L. For a large object
    /// the ordering runs on its own first and its workspace (METIS': ~440 B per vertex at 100k)
    /// is returned to the kernel before the factor is allocated; then P·M·Pᵀ is factored in
    /// natural order. The optimizer's peak memory on the 101k-vertex ellipsoid (README
    /// "Benchmarks"): 1.42 KiB per vertex with SimplicialLDLT's own AMD ordering and a double
    /// factor, 1.24 with METIS and the matrix built without triplets, 968 B like this.
    template <class Ordering>
    void factor(const Eigen::SparseMatrix<float>& m) {
        using Permutation = Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int>;
        {
            Eigen::SparseMatrix<float> full;
            full = m.selfadjointView<Eigen::Lower>();
            Permutation pinv;
            Ordering()(full, pinv);
            p_ = pinv.inverse();
        }
        if (n_ >= kTrimVertices) engine::release_free_memory();
        Eigen::SparseMatrix<float> pm(m.rows(), m.cols());
        pm.selfadjointView<Eigen::Lower>() = m.selfadjointView<Eigen::Lower>().twistedBy(p_);
        ldlt_ = std::make_unique<Factor>();
        ldlt_->compute(pm);
        if (ldlt_->info() != Eigen::Success || !ldlt_->matrixL().nestedExpression().isCompressed())
            throw engine::NumericalError("optimize: preconditioner factorization failed");
        if (static_cast<size_t>(p_.indices().size()) != static_cast<size_t>(n_))
            throw engine::NumericalError("optimize: preconditioner without its ordering");
    }

    using Factor =
        Eigen::SimplicialLDLT<Eigen::SparseMatrix<float>, Eigen::Lower, Eigen::NaturalOrdering<int>>;
    int32_t n_;
    double eps_;                  ///< ε of M = L + εI
    std::span<const int32_t> triangles_;  ///< not owned (the caller's, outlives this)
    std::unique_ptr<Factor> ldlt_;  ///< of P·M·Pᵀ
    std::unique_ptr<SmoothedAggregationCycle> multigrid_;  ///< instead, from multigrid_vertices
    Eigen::MatrixXd b_, x_;       ///< the cycle's right-hand sides and result (#V×3, column-major)
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p_;  ///< the ordering P
    std::vector<double> y_;       ///< solve's scratch (#V×3)
};

/// Gauss–Newton's decrease test: one iteration, against kNewtonDecrease × relative_decrease.
/// An iteration (its ~45 conjugate-gradient steps, each ~0.4 of an L-BFGS iteration's cost on
/// torsoLabel label 2) costs about as much as 20 L-BFGS iterations, so it is asked to gain what
/// L-BFGS's window of decrease_window = 10 would, twice over.
constexpr int32_t kNewtonWindow = 1;
constexpr double kNewtonDecrease = 2.0;

struct PhaseResult {
    int32_t iterations = 0;
    int64_t evaluations = 0;
    int64_t cg_iterations = 0;  ///< Gauss–Newton: conjugate-gradient iterations of the directions
    bool stalled = false;       ///< ended by the stall rule or a failed line search
    std::string message;
};

struct PhaseLimits {
    bool untangle = false;  ///< stop at the first flip-free iterate; no feasibility test
    /// Free start (with `untangle`): no feasibility test either, but the phase runs on through
    /// flip-free iterates; it stops at the first one with D_A ≤ converged_area_distortion (or
    /// by the limits and the stall rule).
    bool free_start = false;
    /// The area-bound finish follows: a plateau above converged_area_distortion ends the phase
    /// (the finish's area objective takes it on) instead of waiting for the stall rule.
    bool plateau_exit = false;
    int32_t max_iterations = 0;
    double seconds = 0.0;
};

/// Levenberg–Marquardt direction of the Gauss–Newton model: d solves (H + λM) d = −g on the
/// tangent space by conjugate gradients preconditioned with M⁻¹ (M = L + εI, the optimizer's
/// preconditioner; H = 2JᵀJ is second order in the vertex positions like L, so the iterations
/// do not grow with the vertex count). At most `max_iterations`, stopping when the residual's
/// M⁻¹-norm is below `tolerance` times the first. Returns the CG iterations; `dhd` = dᵀHd.
int32_t newton_direction(const MapEnergy& energy, Space& space, std::span<const double> p,
                         std::span<const double> g, LaplacianPreconditioner& pre, double lambda,
                         int32_t max_iterations, double tolerance, std::vector<double>& d,
                         double& dhd) {
    const size_t n = g.size();
    std::vector<double> r(n), z(n), q(n), mq(n), s(n);
    d.assign(n, 0.0);
    for (size_t k = 0; k < n; ++k) r[k] = -g[k];
    const auto precondition = [&](std::span<const double> in, std::vector<double>& out) {
        out.assign(in.begin(), in.end());
        pre.solve(out);
        space.project(p, out);
    };
    const auto apply = [&](std::span<const double> v, std::vector<double>& out) {
        energy.gauss_newton_product(v, out);
        pre.multiply(v, mq);
        space.project(p, mq);
        for (size_t k = 0; k < n; ++k) out[k] += lambda * mq[k];
    };
    precondition(r, z);
    s = z;
    double rz = pdot(r, z);
    const double rz0 = rz;
    int32_t it = 0;
    while (it < max_iterations && rz > tolerance * tolerance * rz0) {
        apply(s, q);
        const double sq = pdot(s, q);
        if (!(sq > 0.0)) break;
        const double alpha = rz / sq;
        paxpy(alpha, s, d);
        paxpy(-alpha, q, r);
        ++it;
        precondition(r, z);
        const double rz_next = pdot(r, z);
        const double beta = rz_next / rz;
        rz = rz_next;
        for (size_t k = 0; k < n; ++k) s[k] = z[k] + beta * s[k];
    }
    if (it == 0) {  // no curvature information: the preconditioned gradient
        d = z;
        for (double& v : d) v *= 1e-2 / std::max(max_abs(d), 1e-300);
    }
    energy.gauss_newton_product(d, q);
    dhd = pdot(d, q);
    return it;
}

/// L-BFGS (two-loop recursion, Nocedal & Wright Alg. 7.4) with backtracking Armijo steps. In the
/// flip-free phase the first trial step is 0.8 × the first flip along the direction and a trial
/// with any flipped triangle is rejected, so every accepted iterate stays a bijection.
PhaseResult lbfgs(Space& space, std::vector<double>& p, const OptimizeOptions& o,
                  const PhaseLimits& limits, LaplacianPreconditioner* pre) {
    const engine::BudgetTimer budget;  // limits.seconds: CPU time (engine/budget_clock.h)
    const size_t n = space.size();
    // Gauss–Newton directions instead of L-BFGS's (unit vectors with the preconditioner only).
    const bool newton = o.solver == Solver::gauss_newton && pre != nullptr;
    const auto m = static_cast<size_t>(std::max(1, o.lbfgs_rank));
    // The L-BFGS pairs (none for Gauss–Newton: the history is 2m vectors of #V×3).
    std::vector<std::vector<double>> s_hist(m, std::vector<double>(newton ? 0 : n)),
        y_hist(m, std::vector<double>(newton ? 0 : n));
    std::vector<double> rho(m), alpha(m);
    double gamma = 1.0;
    size_t stored = 0, head = 0;  // ring buffer
    std::vector<double> g(n), d(n), trial, g_trial(n);
    PhaseResult r;
    int64_t flips = 0;
    // Before the first evaluation: the first direction needs the curvature at p too.
    if (newton) space.energy().set_gauss_newton_cache(true);
    double f = space.evaluate(p, g.data(), flips);
    ++r.evaluations;
    if (limits.untangle && !limits.free_start && flips == 0)
        return r.message = "untangled: no flipped triangle", r;
    constexpr double kArmijo = 1e-4;
    constexpr int kPatience = 5;
    int small_steps = 0;
    // f after each of the last `window` iterations (ring), for the windowed decrease test.
    const auto window = static_cast<size_t>(
        std::max(1, newton ? std::min(o.decrease_window, kNewtonWindow) : o.decrease_window));
    std::vector<double> recent(window + 1, f);
    const double decrease_tolerance = (newton ? kNewtonDecrease : 1.0) * o.relative_decrease;
    double lambda = 0.0;
    int newton_failures = 0;
    for (;;) {
        if (r.iterations >= limits.max_iterations) return r.message = "maximum iterations", r;
        if (budget.seconds() >= limits.seconds) return r.message = "time budget", r;
        if (max_abs(g) <= o.gradient_tolerance) return r.message = "gradient tolerance", r;
        if (!limits.untangle && o.target_area_distortion > 0.0 &&
            (newton || r.iterations % std::max(1, o.target_check_interval) == 0) &&
            space.energy().area_distortion(space.positions(p)) <= o.target_area_distortion)
            return r.message = "target area distortion reached", r;

        double dhd = 0.0;
        if (newton) {
            if (!(lambda > 0.0)) {  // λ·M starts at 1 % of H along the preconditioned gradient
                std::vector<double> z(g.begin(), g.end()), hz(n), mz(n);
                pre->solve(z);
                space.project(p, z);
                space.energy().gauss_newton_product(z, hz);
                pre->multiply(z, mz);
                const double zmz = pdot(z, mz);
                lambda = zmz > 0.0 ? std::max(1e-2 * pdot(z, hz) / zmz, 1e-12) : 1.0;
            }
            r.cg_iterations += newton_direction(space.energy(), space, p, g, *pre, lambda,
                                                o.newton_cg_iterations, o.newton_cg_tolerance,
                                                d, dhd);
        } else {  // d = −H·g, the two-loop recursion
            for (size_t k = 0; k < n; ++k) d[k] = -g[k];
            for (size_t j = 0; j < stored; ++j) {
                const size_t i = (head + m - 1 - j) % m;
                alpha[i] = rho[i] * pdot(s_hist[i], d);
                paxpy(-alpha[i], y_hist[i], d);
            }
            if (pre != nullptr) pre->solve(d);
            if (stored > 0)
                for (double& v : d) v *= gamma;
            for (size_t j = stored; j-- > 0;) {
                const size_t i = (head + m - 1 - j) % m;
                const double beta = rho[i] * pdot(y_hist[i], d);
                paxpy(alpha[i] - beta, s_hist[i], d);
            }
        }
        space.project(p, d);
        double slope = pdot(g, d);
        if (!(slope < 0.0)) {  // not a descent direction: restart from steepest descent
            stored = 0;
            for (size_t k = 0; k < n; ++k) d[k] = -g[k];
            if (pre != nullptr) {
                pre->solve(d);
                space.project(p, d);
            }
            slope = pdot(g, d);
        }
        // First step: 1 for a quasi-Newton direction; a small rotation for steepest descent.
        // (Measured in session 8 and dropped: Nocedal & Wright's (3.60) t = 2(f_{k−1} − f_k)/φ'(0),
        // capped at 1, cut the evaluations of BM_optimize_small from 961 to 598 but left the
        // 101k ellipsoid on short steps: 7,150 iterations instead of 40; doubling the last
        // accepted step was worse still. A rejected trial costs only a value pass.)
        double t = stored > 0 || newton ? 1.0 : std::min(1.0, 1e-2 / std::max(max_abs(d), 1e-300));
        if (!limits.untangle) {
            // Vertices of triangles that would flip within a small fraction of the step are
            // held still for this step (active constraints); the rest moves.
            const double wanted = t;
            for (int pass = 0; pass < 4; ++pass) {
                const double room = space.max_step(p, d, t / 0.8);
                t = std::min(t, 0.8 * room);
                if (t >= 0.1 * wanted || !space.freeze_blocking(p, d, 0.1 * wanted / 0.8)) break;
                slope = pdot(g, d);
                if (!(slope < 0.0)) break;
                t = wanted;
            }
            if (!(slope < 0.0)) {
                stored = 0;
                for (size_t k = 0; k < n; ++k) d[k] = -g[k];
                slope = pdot(g, d);
                t = std::min(1e-2 / std::max(max_abs(d), 1e-300), 0.8 * space.max_step(p, d, 1.0));
            }
        }
        const double first_trial = t;
        bool accepted = false;
        double f_trial = f;
        for (int k = 0; k < 40 && t > 0.0; ++k) {
            space.retract(p, d, t, trial);
            int64_t trial_flips = 0;
            f_trial = space.evaluate(trial, nullptr, trial_flips);  // the value decides
            ++r.evaluations;
            if (std::isfinite(f_trial) && (limits.untangle || trial_flips == 0) &&
                f_trial <= f + kArmijo * t * slope) {
                accepted = true;
                flips = trial_flips;
                space.last_gradient(trial, g_trial.data());
                break;
            }
            // Quadratic interpolation of f along d, kept within [0.1 t, 0.5 t].
            double next = 0.5 * t;
            if (std::isfinite(f_trial)) {
                const double denom = 2.0 * (f_trial - f - slope * t);
                if (denom > 0.0) next = std::clamp(-slope * t * t / denom, 0.1 * t, 0.5 * t);
            }
            t = next;
        }
        if (newton) {
            // Marquardt's rule on the ratio of the actual to the model's decrease.
            const double predicted = -(t * slope + 0.5 * t * t * dhd);
            const double ratio = accepted && predicted > 0.0 ? (f - f_trial) / predicted : 0.0;
            if (!accepted || ratio < 0.25) lambda *= 4.0;
            else if (ratio > 0.75 && t == first_trial) lambda = std::max(lambda / 4.0, 1e-12);
            if (!accepted && ++newton_failures < 8) continue;
            if (accepted) newton_failures = 0;
        }
        if (!accepted) {
            if (stored > 0) {  // retry once from steepest descent
                stored = 0;
                continue;
            }
            r.stalled = true;
            return r.message = "line search found no decrease", r;
        }
        ++r.iterations;
        // The quasi-Newton model was far off when the line search had to cut the first trial
        // by more than restart_step_ratio: its memory is dropped after this pair (README,
        // "Restart").
        const bool restart = o.restart_step_ratio > 0.0 && stored > 0 &&
                             t < o.restart_step_ratio * first_trial;
        if (!newton) {
            // s = p_new − p (tangent at p_new), y = g_new − g.
            std::vector<double>& s = s_hist[head];
            std::vector<double>& y = y_hist[head];
            for (size_t k = 0; k < n; ++k) {
                s[k] = trial[k] - p[k];
                y[k] = g_trial[k] - g[k];
            }
            space.project(trial, s);
            const double sy = pdot(s, y);
            if (sy > 1e-12 * std::sqrt(pdot(s, s) * pdot(y, y))) {
                rho[head] = 1.0 / sy;
                // H0 = γ·M⁻¹ of the newest pair. Preconditioned: γ = sᵀMs / sᵀy
                // (Barzilai–Borwein's long step in M's metric). Measured (README "The optimizer",
                // Step scaling): it overshoots 3–10× on many flip-free iterations of easy shapes
                // (1.8 evaluations per iteration); sᵀy/yᵀM⁻¹y stalled on clustered maps and the
                // geometric mean of the two took 590 iterations instead of 50 on the 101k-vertex
                // ellipsoid benchmark, so this one stays. Plain: γ = sᵀy / yᵀy, Nocedal &
                // Wright's (7.20).
                if (pre != nullptr) {
                    const double sms = pre->quadratic_form(s);
                    if (sms > 0.0) gamma = sms / sy;
                } else {
                    const double yy = pdot(y, y);
                    if (yy > 0.0) gamma = sy / yy;
                }
                head = (head + 1) % m;
                stored = std::min(stored + 1, m);
            }
        }
        if (restart) stored = 0;
        const double decrease = f - f_trial;
        p.swap(trial);
        g.swap(g_trial);
        f = f_trial;
        if (limits.untangle && !limits.free_start && flips == 0)
            return r.message = "untangled: no flipped triangle", r;
        const auto k = static_cast<size_t>(r.iterations);
        recent[k % (window + 1)] = f;
        // The free start hands over at its first flip-free iterate within the converged area
        // distortion: the flip-free phase finishes from there (without this, easy objects spent
        // all free_iterations: the 1:20 bar 101 iterations instead of 30).
        if (limits.free_start && flips == 0 && o.converged_area_distortion > 0.0 &&
            space.energy().area_distortion(space.positions(p)) <= o.converged_area_distortion)
            return r.message = "flip-free within the converged area distortion", r;
        // Stall (any phase): 5 iterations in a row each gained less than stall_relative_decrease
        // (a step cut short by a nearly flipping triangle can gain little once).
        small_steps =
            decrease < o.stall_relative_decrease * std::abs(f + decrease) ? small_steps + 1 : 0;
        if (small_steps >= kPatience) {
            r.stalled = true;
            return r.message = "relative decrease below tolerance", r;
        }
        // Gauss–Newton while flips are allowed: a plateau of the windowed decrease ends the
        // phase (what is flipped there is the untangling rounds' to re-embed).
        if (newton && limits.untangle && k >= window &&
            recent[(k - window) % (window + 1)] - f < decrease_tolerance * std::abs(f))
            return r.message = "plateau: relative decrease below tolerance", r;
        if (!limits.untangle) {
            // Converged (flip-free phase): the last `window` iterations together gained less than
            // relative_decrease and D_A is within converged_area_distortion. The per-iteration
            // stall tolerance kept easy objects iterating long after D_A, D_L and the fit had
            // stopped changing; the D_A condition keeps a clustered map, whose steps stay short
            // for a while before its clusters open, from stopping on that plateau (README,
            // "Stopping rule").
            if (k >= window &&
                recent[(k - window) % (window + 1)] - f < decrease_tolerance * std::abs(f)) {
                const double da = o.converged_area_distortion <= 0.0
                                      ? 0.0
                                      : space.energy().area_distortion(space.positions(p));
                if (da <= o.converged_area_distortion)
                    return r.message = "converged: relative decrease below tolerance", r;
                // A plateau just above the bound: the length term holds D_A up (a bent bar: D_A
                // 0.079 from iteration 40 to the stall rule at 741; the area finish then took
                // 10). Far above it (more than 5×) the map is still clustered and this phase
                // opens the clusters later (colin27 hires label 9 from Paper III's map: D_A 1.07
                // after the finish when its plateau at D_A > 1 ended the phase, 0.049 without;
                // with 2× three of five bent bars of the batch benchmark still ran 340–550
                // iterations).
                if (limits.plateau_exit && da <= 5.0 * o.converged_area_distortion)
                    return r.message = "plateau above the converged area distortion", r;
            }
        }
    }
}

// ---- spherical coordinates: pole placement --------------------------------------------------

using Matrix3 = std::array<double, 9>;  // row-major

/// Rotation R with R·c = ẑ for the unit vector c.
Matrix3 rotation_to_z(const Vec3& c) {
    const Vec3 helper = std::abs(c[0]) < 0.9 ? Vec3{1.0, 0.0, 0.0} : Vec3{0.0, 1.0, 0.0};
    Vec3 e1 = cross(helper, c);
    const double n1 = std::sqrt(dot(e1, e1));
    for (double& v : e1) v /= n1;
    const Vec3 e2 = cross(c, e1);
    return {e1[0], e1[1], e1[2], e2[0], e2[1], e2[2], c[0], c[1], c[2]};
}

void rotate(std::vector<double>& u, const Matrix3& r, bool transpose) {
    parallel_range(u.size() / 3, [&](size_t i) {
        const Vec3 p = load(&u[3 * i]);
        for (size_t k = 0; k < 3; ++k)
            u[3 * i + k] = transpose ? r[k] * p[0] + r[3 + k] * p[1] + r[6 + k] * p[2]
                                     : r[3 * k] * p[0] + r[3 * k + 1] * p[1] + r[3 * k + 2] * p[2];
    });
}

/// The (θ, φ) poles go where no vertex is near: among the centroids c of the 32 largest
/// spherical triangles, the one whose ±c are farthest from every vertex.
Vec3 spherical_axis(std::span<const double> u, std::span<const int32_t> triangles) {
    const std::vector<double> area = spherical_areas(u, triangles);
    std::vector<size_t> order(area.size());
    for (size_t t = 0; t < order.size(); ++t) order[t] = t;
    const size_t k = std::min<size_t>(32, order.size());
    std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(k), order.end(),
                      [&](size_t a, size_t b) { return area[a] > area[b]; });
    Vec3 best{0.0, 0.0, 1.0};
    double best_gap = -1.0;
    for (size_t j = 0; j < k; ++j) {
        const size_t t = order[j];
        Vec3 c{0.0, 0.0, 0.0};
        for (size_t v = 0; v < 3; ++v)
            for (size_t q = 0; q < 3; ++q)
                c[q] += u[3 * static_cast<size_t>(triangles[3 * t + v]) + q];
        const double norm = std::sqrt(dot(c, c));
        if (!(norm > 0.0)) continue;
        for (double& v : c) v /= norm;
        double max_abs_cos = 0.0;  // the vertex nearest to c or −c
        for (size_t i = 0; i < u.size() / 3; ++i)
            max_abs_cos = std::max(max_abs_cos, std::abs(dot(c, load(&u[3 * i]))));
        if (1.0 - max_abs_cos > best_gap) best_gap = 1.0 - max_abs_cos, best = c;
    }
    return best;
}

}  // namespace

void equalize_latitude(std::span<const int32_t> triangles, std::span<const double> target_areas,
                       std::vector<double>& sphere) {
    const size_t n = sphere.size() / 3, faces = triangles.size() / 3;
    if (sphere.size() != 3 * n || triangles.size() != 3 * faces || target_areas.size() != faces)
        throw engine::InvalidInput("equalize_latitude: " + std::to_string(sphere.size()) +
                                   " map coordinates, " + std::to_string(triangles.size()) +
                                   " triangle corners, " + std::to_string(target_areas.size()) +
                                   " target areas");
    std::vector<double> share(n, 0.0);
    double total = 0.0;
    for (size_t t = 0; t < faces; ++t) {
        if (!(target_areas[t] > 0.0))
            throw engine::InvalidInput("equalize_latitude: target area of triangle " +
                                       std::to_string(t) + " is not positive");
        for (size_t k = 0; k < 3; ++k) {
            const auto v = static_cast<size_t>(triangles[3 * t + k]);
            if (v >= n)
                throw engine::InvalidInput("equalize_latitude: vertex " + std::to_string(v) +
                                           " of triangle " + std::to_string(t) + " out of range");
            share[v] += target_areas[t] / 3.0;
        }
        total += target_areas[t];
    }
    std::vector<int32_t> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
        const double za = sphere[3 * static_cast<size_t>(a) + 2], zb = sphere[3 * static_cast<size_t>(b) + 2];
        return za > zb || (za == zb && a < b);
    });
    double above = 0.0;  // target area of the vertices before this one
    for (const int32_t v : order) {
        double* u = &sphere[3 * static_cast<size_t>(v)];
        const double mid = above + 0.5 * share[static_cast<size_t>(v)];
        above += share[static_cast<size_t>(v)];
        const double rho = std::hypot(u[0], u[1]);
        if (!(rho > 0.0)) continue;  // on the axis (a pole): no azimuth to keep
        // Cap {z' ≥ z} has area 2π(1 − z) of 4π: the fraction mid/total.
        const double z = std::clamp(1.0 - 2.0 * mid / total, -1.0, 1.0);
        const double scale = std::sqrt(std::max(0.0, 1.0 - z * z)) / rho;
        u[0] *= scale;
        u[1] *= scale;
        u[2] = z;
    }
}

OptimizeReport optimize_map(std::span<const double> vertices, std::span<const int32_t> triangles,
                            std::vector<double>& sphere, const OptimizeOptions& options) {
    if (sphere.size() != vertices.size())
        throw engine::InvalidInput("optimize: " + std::to_string(sphere.size() / 3) +
                                   " map points for " + std::to_string(vertices.size() / 3) +
                                   " vertices");
    // A non-finite start makes every objective value and gradient NaN: refuse it (issue #11).
    for (size_t i = 0; i < sphere.size(); ++i)
        if (!std::isfinite(sphere[i]))
            throw engine::NumericalError("optimize: the starting map has a non-finite point (vertex " +
                                         std::to_string(i / 3) + ")");
    const auto start = std::chrono::steady_clock::now();
    const auto elapsed = [&] {  // wall time: the report's seconds
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    };
    const engine::BudgetTimer budget;  // options.time_budget: CPU time (engine/budget_clock.h)
    OptimizeReport report;
    report.ran = true;
    report.objective = to_string(options.objective);
    report.variables = to_string(options.variables);
    report.solver = to_string(options.solver);
    report.before = compute_map_metrics(vertices, triangles, sphere);

    MapEnergy energy(vertices, triangles, options);
    Space space(energy, options.variables);
    // Equalized start (README "The optimizer"): from the harmonic map of a 200k-vertex voxel
    // sphere, L-BFGS spent 21 iterations to D_A ≤ 0.05, from the 9th on with steps cut to 0.1–0.5
    // by triangles of the pole caps (area ratios up to 2,000, moved 10–20 edge lengths); from the
    // equalized map (D_A 1.32 → 0.48) it takes 4.
    if (options.equalize_latitude && report.before.flips == 0) {
        std::vector<double> u = sphere;
        equalize_latitude(triangles, energy.target_areas(), u);
        // D_A against the energy's targets (the hierarchy's coarse levels pass their own); it is
        // +∞ with any flipped triangle, so a lower value also means no flip.
        const double da0 = energy.area_distortion(sphere), da = energy.area_distortion(u);
        if (da < da0) {
            sphere.swap(u);
            char note[96];
            std::snprintf(note, sizeof note, "equalized latitude: D_A %.4g -> %.4g", da0, da);
            report.termination = note;
        }
    }
    // Factored once for both phases (unit vectors only: M acts on R³ coordinates).
    std::unique_ptr<LaplacianPreconditioner> pre;
    if ((options.preconditioner || options.solver == Solver::gauss_newton ||
         options.solver == Solver::automatic) &&
        options.variables == Variables::tangent)
        pre = std::make_unique<LaplacianPreconditioner>(triangles, energy.vertex_count(),
                                                        options.multigrid_vertices);

    std::vector<double> p;
    Matrix3 rotation{};
    if (options.variables == Variables::tangent) {
        p = sphere;
    } else {
        rotation = rotation_to_z(spherical_axis(sphere, triangles));
        std::vector<double> u = sphere;
        rotate(u, rotation, false);
        p.resize(u.size() / 3 * 2);
        for (size_t i = 0; i < u.size() / 3; ++i) {
            p[2 * i] = std::acos(std::clamp(u[3 * i + 2], -1.0, 1.0));
            p[2 * i + 1] = std::atan2(u[3 * i + 1], u[3 * i]);
        }
    }
    int64_t flips = 0;
    report.objective_before = space.evaluate(p, nullptr, flips);

    // auto: L-BFGS while it converges, Gauss–Newton from where it crawls (the free start).
    OptimizeOptions newton_options = options;
    newton_options.solver = Solver::gauss_newton;
    bool newton_now = options.solver == Solver::gauss_newton;
    // Gauss–Newton's conjugate gradients always use the factor; L-BFGS as configured.
    const auto preconditioner_for = [&](const OptimizeOptions& po) {
        return po.solver == Solver::gauss_newton || options.preconditioner ? pre.get() : nullptr;
    };
    const auto run_phase = [&](MapEnergy& en, Space& sp, bool untangle, int32_t iteration_cap,
                               bool free_start = false) {
        const OptimizeOptions& po = newton_now ? newton_options : options;
        PhaseLimits limits;
        limits.untangle = untangle;
        limits.free_start = free_start;
        limits.plateau_exit = !untangle && options.area_bound > 0.0 &&
                              options.objective != Objective::area;
        en.set_barrier(!untangle && options.barrier_weight > 0.0);
        limits.max_iterations = std::min(iteration_cap, options.max_iterations - report.iterations);
        limits.seconds = options.time_budget - budget.seconds();
        if (limits.max_iterations <= 0 || limits.seconds <= 0.0) return PhaseResult{};
        const PhaseResult r = lbfgs(sp, p, po, limits, preconditioner_for(po));
        report.iterations += r.iterations;
        report.evaluations += r.evaluations;
        report.cg_iterations += r.cg_iterations;
        if (free_start) report.free_iterations += r.iterations;
        else if (untangle) report.untangle_iterations += r.iterations;
        const char* phase = free_start ? "free start: " : untangle ? "untangle: " : "optimize: ";
        report.termination +=
            std::string(report.termination.empty() ? "" : "; ") + phase + r.message;
        return r;
    };
    // Untangling (README "The optimizer"): L-BFGS on the constraint-pulled objective, in rounds
    // of at most `untangle_iterations`; after a round with flips left, the regions still tangled
    // are re-embedded (`untangle_reembed`, stages/untangle.h) and the constraint weight μ of the
    // next round is `untangle_weight_growth` times larger (continuation: the area term had
    // balanced the pull); after `untangle_rounds` rounds the last one runs on the rest of the
    // budget. The flip-free phase has the configured μ again.
    const auto reembed_now = [&](Space& sp) {
        std::vector<double> u(sp.positions(p).begin(), sp.positions(p).end());
        const ReembedReport re = reembed_tangled_regions(vertices, triangles, u, options.reembed);
        if (options.variables == Variables::tangent) {
            p = u;
        } else {
            for (size_t i = 0; i < u.size() / 3; ++i) {
                p[2 * i] = std::acos(std::clamp(u[3 * i + 2], -1.0, 1.0));
                p[2 * i + 1] = std::atan2(u[3 * i + 1], u[3 * i]);
            }
        }
        flips = energy.count_flips(sp.positions(p));
        report.termination += "; re-embedded " + std::to_string(re.patches) + " of " +
                              std::to_string(re.regions) + " tangled regions (" +
                              std::to_string(re.moved_vertices) + " vertices): " +
                              std::to_string(flips) + " flips left";
    };
    constexpr int32_t kAll = std::numeric_limits<int32_t>::max();
    // Untangling rounds (above); `capped`: the last round too stops at untangle_iterations.
    const auto run_untangling = [&](bool capped) {
        OptimizeOptions pull = options;
        std::unique_ptr<MapEnergy> pull_energy;  // only once μ has grown (a copy of the scratch)
        std::unique_ptr<Space> pull_space;
        for (int32_t round = 0; flips > 0; ++round) {
            const bool more = round < options.untangle_rounds;
            if (pull.constraint_weight != options.constraint_weight) {
                pull_space.reset();
                pull_energy = std::make_unique<MapEnergy>(vertices, triangles, pull);
                pull_space = std::make_unique<Space>(*pull_energy, options.variables);
            }
            MapEnergy& pull_en = pull_energy ? *pull_energy : energy;
            Space& pull_sp = pull_space ? *pull_space : space;
            run_phase(pull_en, pull_sp, true,
                      more || capped ? options.untangle_iterations : kAll);
            flips = energy.count_flips(space.positions(p));
            if (flips == 0 || !more || report.iterations >= options.max_iterations ||
                budget.seconds() >= options.time_budget)
                break;
            if (options.untangle_reembed) reembed_now(pull_sp);
            pull.constraint_weight *= options.untangle_weight_growth;
        }
    };
    run_untangling(false);
    // Free start (ours, README "The optimizer", Free start): a flip-free phase (from a flip-free
    // start or after untangling) still above converged_area_distortion after `free_after`
    // iterations gets at most `free_iterations` of L-BFGS without the feasibility test and the
    // barrier — the orientation constraint term alone holds triangles back, so the map may pass
    // through transient flips on its way; what is flipped at its end is untangled in rounds
    // again (the last capped at untangle_iterations too). The flip-free phase alone crawls from
    // strongly non-uniform maps: its line search stops at the first flip along every
    // direction, and its L-BFGS memory keeps being dropped (issue #4's misses: hippocampus-
    // whitematter brain2 label 33 from Paper III's map, D_A 0.92 → 0.43 in 1,500 iterations).
    // Not from the first iteration: on easy maps the detour through flips costs more than it
    // gains (the 1:20 bar: 101 iterations instead of 30). Tangled at the end anyway: back to
    // where the free start began, and the flip-free phase goes on from there as without it.
    bool flip_free_done = false;
    if (flips == 0 && options.free_iterations > 0) {
        const PhaseResult r = run_phase(energy, space, false, options.free_after);
        // Stopped by its own rule or budget; under auto a stall (not convergence, not the
        // plateau the area finish takes on) above the converged area distortion goes on to the
        // free start, Gauss–Newton's, too.
        flip_free_done = r.iterations < options.free_after &&
                         (options.solver != Solver::automatic || !r.stalled ||
                          energy.area_distortion(space.positions(p)) <=
                              options.converged_area_distortion);
        if (!flip_free_done &&
            energy.area_distortion(space.positions(p)) > options.converged_area_distortion) {
            std::vector<double> start_point = p;
            // auto switches here when there is work left for the free start (with the budget
            // spent, the area finish stays L-BFGS's: a random mask's map with a triangle at
            // area ratio 1e-21 from L-BFGS's phases, which L-BFGS's finish opens to 4e-14 and
            // Gauss–Newton's finish does not, RandomMaskSlowTest).
            if (options.solver == Solver::automatic && report.iterations < options.max_iterations)
                newton_now = true;
            run_phase(energy, space, true, options.free_iterations, true);
            flips = energy.count_flips(space.positions(p));
            run_untangling(true);
            if (flips > 0) {
                p.swap(start_point);
                report.termination += "; " + std::to_string(flips) +
                                      " flips left after the free start: back to where it began";
                flips = 0;
            }
        }
    }
    if (flips == 0 && !flip_free_done) run_phase(energy, space, false, kAll);
    if (report.termination.empty()) report.termination = "no iteration budget";
    // A large object's L-BFGS vectors go back to the kernel before the metrics allocate theirs
    // (heap fragments of #V×3 doubles do not fit #E-sized arrays: the peak grew by 90 B per
    // vertex at 101k).
    const bool large = energy.vertex_count() >= kTrimVertices;
    if (large) engine::release_free_memory();

    // Area-bound finish: the area objective alone, from the flip-free result, until D_A ≤ bound.
    if (flips == 0 && options.area_bound > 0.0 && options.objective != Objective::area &&
        energy.area_distortion(space.positions(p)) > options.area_bound) {
        OptimizeOptions area = options;
        area.objective = Objective::area;
        area.target_area_distortion = options.area_bound;
        if (newton_now) area.solver = Solver::gauss_newton;
        MapEnergy area_energy(vertices, triangles, area);
        area_energy.set_barrier(area.barrier_weight > 0.0);
        Space area_space(area_energy, options.variables);
        PhaseLimits limits;
        limits.max_iterations = options.area_bound_iterations;
        limits.seconds = options.time_budget - budget.seconds();
        if (limits.max_iterations > 0 && limits.seconds > 0.0) {
            const PhaseResult r =
                lbfgs(area_space, p, area, limits, preconditioner_for(area));
            report.iterations += r.iterations;
            report.evaluations += r.evaluations;
            report.cg_iterations += r.cg_iterations;
            report.area_bound_iterations = r.iterations;
            report.termination += "; area bound: " + r.message;
            if (large) engine::release_free_memory();
        }
    }

    // Back to unit vectors in the original frame.
    const auto u = space.positions(p);
    for (size_t i = 0; i < sphere.size() / 3; ++i) {
        const double n = std::sqrt(u[3 * i] * u[3 * i] + u[3 * i + 1] * u[3 * i + 1] +
                                   u[3 * i + 2] * u[3 * i + 2]);
        for (size_t k = 0; k < 3; ++k) sphere[3 * i + k] = u[3 * i + k] / n;
    }
    if (options.variables == Variables::spherical) rotate(sphere, rotation, true);
    int64_t unused = 0;
    report.objective_after = space.evaluate(p, nullptr, unused);
    report.after = compute_map_metrics(vertices, triangles, sphere);
    report.seconds = elapsed();
    return report;
}

}  // namespace voxsphere::stages
