#include "stages/untangle.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numbers>

#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/vec3.h"

namespace voxsphere::stages {

namespace {

using engine::cross;
using engine::dot;
using engine::load;
using engine::norm;
using engine::signed_spherical_area;
using engine::sub;
using engine::Vec3;

/// One region's patch: its triangles, and scratch indexed by vertex or triangle (reset after
/// each use).
class Patch {
public:
    Patch(std::span<const int32_t> tri, const engine::TriangleAdjacency& adj, int32_t nv)
        : tri_(tri), adj_(adj), in_(tri.size() / 3, 0), out_count_(nv, 0), next_(nv, -1),
          local_(nv, -1), component_(tri.size() / 3, -1) {}

    void clear() {
        for (const int64_t t : list_) in_[t] = 0;
        list_.clear();
    }
    void add(int64_t t) {
        if (in_[t] == 0) {
            in_[t] = 1;
            list_.push_back(t);
        }
    }
    void add_fan(int32_t v) {
        for (int64_t s = adj_.start[v]; s < adj_.start[v + 1]; ++s) add(adj_.fan[s]);
    }
    [[nodiscard]] bool contains(int64_t t) const { return in_[t] != 0; }
    [[nodiscard]] const std::vector<int64_t>& triangles() const { return list_; }

    /// The boundary's directed edges (patch on their left). Returns the pinched vertices (two or
    /// more outgoing boundary edges); fills `loop` with the loop through the first boundary
    /// vertex and `boundary_vertices` with their number.
    std::vector<int32_t> boundary(std::vector<int32_t>& loop, int64_t& boundary_vertices) {
        std::vector<int32_t> touched, pinched;
        for (const int64_t t : list_)
            for (int k = 0; k < 3; ++k) {
                const int64_t o = adj_.across[3 * t + k];
                if (o >= 0 && in_[o] != 0) continue;
                const int32_t a = tri_[3 * t + k];
                if (out_count_[a]++ == 0) touched.push_back(a);
                else if (out_count_[a] == 2) pinched.push_back(a);
                next_[a] = tri_[3 * t + (k + 1) % 3];
            }
        loop.clear();
        boundary_vertices = static_cast<int64_t>(touched.size());
        if (pinched.empty() && !touched.empty()) {
            int32_t v = touched.front();
            do {
                loop.push_back(v);
                v = next_[v];
            } while (v != touched.front() && out_count_[v] == 1 &&
                     static_cast<int64_t>(loop.size()) <= boundary_vertices);
            if (v != touched.front()) loop.clear();  // an open chain: not a manifold boundary
        }
        for (const int32_t v : touched) {
            out_count_[v] = 0;
            next_[v] = -1;
        }
        return pinched;
    }

    /// Adds every triangle of the complement's components other than the largest (by triangle
    /// count; on ties the one holding the lowest triangle index, the first a scan of 0..#F
    /// finds): the patch's holes. The mesh is one closed surface, so every component has a
    /// triangle across the patch's boundary: a flood starts from each, floods that meet are
    /// merged into one component, and the components take one triangle each in turn. Once all
    /// but one are complete, the last is the largest as soon as it outgrows each of them and is
    /// flooded no further: the cost follows the patch's boundary and its holes, not the mesh.
    void fill_holes() {
        size_t count = 0;
        for (const int64_t t : list_)
            for (int k = 0; k < 3; ++k) {
                const int64_t o = adj_.across[3 * t + k];
                if (o < 0 || in_[o] != 0 || component_[o] >= 0) continue;
                if (floods_.size() == count) floods_.emplace_back();
                const auto id = static_cast<int32_t>(count++);
                Flood& f = floods_[id];
                f.queue.assign(1, o);
                f.head = 0;
                f.root = f.current = f.last = id;
                f.next = -1;
                f.size = 1;
                f.lowest = o;
                component_[o] = id;
            }
        const auto root_of = [&](int32_t id) {
            while (floods_[id].root != id) id = floods_[id].root = floods_[floods_[id].root].root;
            return id;
        };
        // One triangle per component and turn, taken from its floods in the order they joined.
        const auto step = [&](int32_t r) {
            Flood& c = floods_[r];
            Flood& f = floods_[c.current];
            const int64_t t = f.queue[f.head++];
            for (int k = 0; k < 3; ++k) {
                const int64_t o = adj_.across[3 * t + k];
                if (o < 0 || in_[o] != 0) continue;
                if (component_[o] < 0) {
                    component_[o] = c.current;
                    f.queue.push_back(o);
                    ++c.size;
                    c.lowest = std::min(c.lowest, o);
                } else if (const int32_t s = root_of(component_[o]); s != r) {
                    Flood& m = floods_[s];  // another flood of the same component: merge it
                    m.root = r;
                    floods_[c.last].next = s;
                    c.last = m.last;
                    c.size += m.size;
                    c.lowest = std::min(c.lowest, m.lowest);
                }
            }
            while (c.current >= 0 && floods_[c.current].head == floods_[c.current].queue.size())
                c.current = floods_[c.current].next;
            return c.current >= 0;  // false: the component is complete
        };
        live_.resize(count);
        for (size_t i = 0; i < count; ++i) live_[i] = static_cast<int32_t>(i);
        int64_t complete_max = 0;  // the largest complete component's size
        while (live_.size() > 1 || (live_.size() == 1 && floods_[live_[0]].size <= complete_max)) {
            size_t kept = 0;
            for (size_t i = 0; i < live_.size(); ++i) {
                const int32_t r = live_[i];
                if (floods_[r].root != r) continue;  // merged into another
                if (step(r)) live_[kept++] = r;
                else complete_max = std::max(complete_max, floods_[r].size);
            }
            live_.resize(kept);
            // A component merged after its turn in this round left its entry behind.
            live_.erase(std::remove_if(live_.begin(), live_.end(),
                                       [&](int32_t r) { return floods_[r].root != r; }),
                        live_.end());
        }
        int32_t keep = -1;
        if (!live_.empty()) {
            keep = live_[0];
        } else {
            for (size_t i = 0; i < count; ++i) {
                const auto r = static_cast<int32_t>(i);
                if (floods_[r].root != r) continue;
                if (keep < 0 || floods_[r].size > floods_[keep].size ||
                    (floods_[r].size == floods_[keep].size &&
                     floods_[r].lowest < floods_[keep].lowest))
                    keep = r;
            }
        }
        // Added in increasing index order, as a scan of all triangles would (the order of the
        // patch's list decides its boundary loop's start and its interior's numbering).
        holes_.clear();
        for (size_t i = 0; i < count; ++i) {
            const std::vector<int64_t>& queue = floods_[i].queue;
            for (const int64_t t : queue) component_[t] = -1;
            if (root_of(static_cast<int32_t>(i)) != keep)
                holes_.insert(holes_.end(), queue.begin(), queue.end());
        }
        std::sort(holes_.begin(), holes_.end());
        for (const int64_t t : holes_) add(t);
    }

    std::vector<int32_t>& local() { return local_; }

private:
    std::span<const int32_t> tri_;
    const engine::TriangleAdjacency& adj_;
    std::vector<int8_t> in_;
    std::vector<int64_t> list_;
    std::vector<int32_t> out_count_, next_, local_;
    /// fill_holes: a flood of the complement from one triangle across the patch's boundary
    /// (its queue and next to take); the floods of one component form a list (next, from the
    /// root, which holds the list's last, the flood it takes from, size and lowest triangle).
    struct Flood {
        std::vector<int64_t> queue;
        size_t head = 0;
        int32_t root = 0, next = -1, last = 0, current = 0;
        int64_t size = 0, lowest = 0;
    };
    std::vector<int32_t> component_;  ///< per triangle, its flood (−1: none; reset after use)
    std::vector<Flood> floods_;
    std::vector<int32_t> live_;
    std::vector<int64_t> holes_;
};

/// convex: a strictly convex polygon (Tutte/Floater apply); reflex: reflex or flat corners but
/// turning number 1; wound: any other turning; too_wide: past the hemisphere limit.
enum class Convexity { convex, reflex, wound, too_wide };

/// Gnomonic projection of the boundary loop onto the tangent plane at its mean direction c
/// (frame e1, e2, c right-handed); the reflex or flat corners go to `reflex`, or (too_wide) the
/// vertices with u·c < min_dot.
Convexity project_boundary(std::span<const double> u, const std::vector<int32_t>& loop,
                           double min_dot, std::array<Vec3, 3>& frame,
                           std::vector<std::array<double, 2>>& q, std::vector<int32_t>& reflex) {
    Vec3 c{0.0, 0.0, 0.0};
    for (const int32_t v : loop)
        for (int k = 0; k < 3; ++k) c[k] += u[3 * static_cast<size_t>(v) + k];
    const double cn = norm(c);
    if (!(cn > 0.0)) return Convexity::too_wide;
    for (double& x : c) x /= cn;
    const Vec3 axis = std::abs(c[0]) < 0.6 ? Vec3{1.0, 0.0, 0.0} : Vec3{0.0, 1.0, 0.0};
    Vec3 e1 = cross(axis, c);
    const double e1n = norm(e1);
    for (double& x : e1) x /= e1n;
    const Vec3 e2 = cross(c, e1);
    frame = {e1, e2, c};
    q.resize(loop.size());
    reflex.clear();
    for (size_t i = 0; i < loop.size(); ++i) {
        const Vec3 p = load(&u[3 * static_cast<size_t>(loop[i])]);
        const double h = dot(p, c);
        if (!(h >= min_dot)) reflex.push_back(loop[i]);
        q[i] = {dot(p, e1) / h, dot(p, e2) / h};
    }
    if (!reflex.empty()) return Convexity::too_wide;
    double turning = 0.0;
    const size_t n = loop.size();
    for (size_t i = 0; i < n; ++i) {
        const auto& a = q[(i + n - 1) % n];
        const auto& b = q[i];
        const auto& d = q[(i + 1) % n];
        const double x0 = b[0] - a[0], y0 = b[1] - a[1], x1 = d[0] - b[0], y1 = d[1] - b[1];
        const double cr = x0 * y1 - y0 * x1, dt = x0 * x1 + y0 * y1;
        if (!(cr > 1e-12 * std::hypot(x0, y0) * std::hypot(x1, y1))) reflex.push_back(loop[i]);
        turning += std::atan2(cr, dt);
    }
    if (std::abs(turning - 2.0 * std::numbers::pi) > 1e-6) return Convexity::wound;
    return reflex.empty() ? Convexity::convex : Convexity::reflex;
}

/// Convex-combination weight of the corner (i; j, k) of a surface triangle for its edges i–j and
/// i–k: 1/2 each (uniform: an interior edge has two triangles) or tan(θ_i/2)/|ij| and
/// tan(θ_i/2)/|ik| (Floater's mean-value weights).
std::array<double, 2> corner_weights(std::span<const double> vertices, int32_t i, int32_t j,
                                     int32_t k, ReembedWeights weights) {
    if (weights == ReembedWeights::uniform || vertices.empty()) return {0.5, 0.5};
    const Vec3 p = load(&vertices[3 * static_cast<size_t>(i)]);
    const Vec3 a = sub(load(&vertices[3 * static_cast<size_t>(j)]), p);
    const Vec3 b = sub(load(&vertices[3 * static_cast<size_t>(k)]), p);
    const double la = norm(a), lb = norm(b);
    const double half_tan = norm(cross(a, b)) / (la * lb + dot(a, b));  // tan(θ/2)
    if (!(la > 0.0 && lb > 0.0 && std::isfinite(half_tan) && half_tan > 0.0)) return {0.5, 0.5};
    return {half_tan / la, half_tan / lb};
}

/// Solves the convex-combination embedding of the patch interior with the boundary loop fixed at
/// `q` in the plane of `frame`, writes the projection back into `u` (interior only) and returns
/// whether every patch triangle then has det > 0 and the patch's signed area is unchanged;
/// restores `u` otherwise. `moved` receives the interior vertex count.
bool embed(std::span<const double> vertices, std::span<const int32_t> tri, Patch& patch,
           const std::vector<int32_t>& loop, const std::array<Vec3, 3>& frame,
           const std::vector<std::array<double, 2>>& q, ReembedWeights weights,
           std::vector<double>& u, int64_t& moved) {
    std::vector<int32_t>& local = patch.local();
    // Boundary vertices: −2 − (loop index); interior: 0, 1, ...
    for (size_t i = 0; i < loop.size(); ++i) local[loop[i]] = -2 - static_cast<int32_t>(i);
    std::vector<int32_t> interior;
    for (const int64_t t : patch.triangles())
        for (int k = 0; k < 3; ++k) {
            const int32_t v = tri[3 * t + k];
            if (local[v] == -1) {
                local[v] = static_cast<int32_t>(interior.size());
                interior.push_back(v);
            }
        }
    const auto reset = [&] {
        for (const int32_t v : loop) local[v] = -1;
        for (const int32_t v : interior) local[v] = -1;
    };
    moved = static_cast<int64_t>(interior.size());
    if (interior.empty()) {
        reset();
        return false;
    }
    const auto n = static_cast<Eigen::Index>(interior.size());
    const auto& [e1, e2, c] = frame;
    // layout: the map's own planar (gnomonic) positions, q for the boundary loop, computed once
    // here for the interior; rows whose vertex lies outside its ring's kernel in the map (a
    // corner with angle ≤ 0, or a corner without a gnomonic position: the tangle itself) take
    // the surface's mean-value weights.
    std::vector<std::array<double, 2>> at;
    std::vector<char> placed, tangled;
    const auto position = [&](int32_t v) -> const std::array<double, 2>& {
        const int32_t s = local[v];
        return s >= 0 ? at[static_cast<size_t>(s)] : q[static_cast<size_t>(-2 - s)];
    };
    const auto is_placed = [&](int32_t v) { return local[v] < 0 || placed[local[v]]; };
    if (weights == ReembedWeights::layout) {
        at.resize(interior.size());
        placed.assign(interior.size(), 0);
        tangled.assign(interior.size(), 0);
        for (size_t r = 0; r < interior.size(); ++r) {
            const Vec3 x = load(&u[3 * static_cast<size_t>(interior[r])]);
            const double h = dot(x, c);
            if (!(h > 0.0)) continue;
            at[r] = {dot(x, e1) / h, dot(x, e2) / h};
            placed[r] = 1;
        }
        for (const int64_t t : patch.triangles())
            for (int k = 0; k < 3; ++k) {
                const int32_t i = tri[3 * t + k], j = tri[3 * t + (k + 1) % 3],
                              l = tri[3 * t + (k + 2) % 3];
                if (local[i] < 0) continue;
                bool ok = is_placed(i) && is_placed(j) && is_placed(l);
                if (ok) {
                    const auto &pi = position(i), &pj = position(j), &pl = position(l);
                    ok = (pj[0] - pi[0]) * (pl[1] - pi[1]) - (pj[1] - pi[1]) * (pl[0] - pi[0]) >
                         0.0;
                }
                if (!ok) tangled[local[i]] = 1;
            }
    }
    std::vector<Eigen::Triplet<double>> entries;
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, 2);
    for (const int64_t t : patch.triangles())
        for (int k = 0; k < 3; ++k) {
            const int32_t i = tri[3 * t + k], j = tri[3 * t + (k + 1) % 3],
                          l = tri[3 * t + (k + 2) % 3];
            const int32_t row = local[i];
            if (row < 0) continue;
            std::array<double, 2> w{};
            if (weights == ReembedWeights::layout && !tangled[row]) {
                // Floater's mean-value coordinates of the map's own position: tan(α/2)/|ij|
                // with α the corner angle (all positive in this row).
                const auto &pi = position(i), &pj = position(j), &pl = position(l);
                const double ax = pj[0] - pi[0], ay = pj[1] - pi[1];
                const double bx = pl[0] - pi[0], by = pl[1] - pi[1];
                const double la = std::hypot(ax, ay), lb = std::hypot(bx, by);
                const double half_tan =
                    (ax * by - ay * bx) / (la * lb + ax * bx + ay * by);  // tan(α/2)
                if (la > 0.0 && lb > 0.0 && std::isfinite(half_tan) && half_tan > 0.0)
                    w = {half_tan / la, half_tan / lb};
                else
                    w = corner_weights(vertices, i, j, l, ReembedWeights::mean_value);
            } else {
                w = corner_weights(vertices, i, j, l,
                                   weights == ReembedWeights::layout ? ReembedWeights::mean_value
                                                                     : weights);
            }
            const std::array<int32_t, 2> others{j, l};
            for (int e = 0; e < 2; ++e) {
                entries.emplace_back(row, row, w[e]);
                const int32_t col = local[others[e]];
                if (col >= 0) {
                    entries.emplace_back(row, col, -w[e]);
                } else {
                    const auto& p = q[static_cast<size_t>(-2 - col)];
                    rhs(row, 0) += w[e] * p[0];
                    rhs(row, 1) += w[e] * p[1];
                }
            }
        }
    Eigen::SparseMatrix<double> a(n, n);
    a.setFromTriplets(entries.begin(), entries.end());
    Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu;
    lu.compute(a);
    bool ok = lu.info() == Eigen::Success;
    Eigen::MatrixXd xy;
    if (ok) {
        xy = lu.solve(rhs);
        ok = lu.info() == Eigen::Success && xy.allFinite();
    }
    if (!ok) {
        reset();
        return false;
    }
    const auto area_of = [&](const std::vector<double>& pos) {
        double sum = 0.0;
        for (const int64_t t : patch.triangles())
            sum += signed_spherical_area(load(&pos[3 * static_cast<size_t>(tri[3 * t])]),
                                         load(&pos[3 * static_cast<size_t>(tri[3 * t + 1])]),
                                         load(&pos[3 * static_cast<size_t>(tri[3 * t + 2])]));
        return sum;
    };
    const double area_before = area_of(u);
    std::vector<double> old(3 * interior.size());
    for (size_t r = 0; r < interior.size(); ++r) {
        double* p = &u[3 * static_cast<size_t>(interior[r])];
        std::memcpy(&old[3 * r], p, 3 * sizeof(double));
        const auto ri = static_cast<Eigen::Index>(r);
        Vec3 x;
        for (int k = 0; k < 3; ++k) x[k] = c[k] + xy(ri, 0) * e1[k] + xy(ri, 1) * e2[k];
        const double xn = norm(x);
        for (int k = 0; k < 3; ++k) p[k] = x[k] / xn;
    }
    ok = true;
    for (const int64_t t : patch.triangles()) {
        const Vec3 a0 = load(&u[3 * static_cast<size_t>(tri[3 * t])]);
        const Vec3 b0 = load(&u[3 * static_cast<size_t>(tri[3 * t + 1])]);
        const Vec3 c0 = load(&u[3 * static_cast<size_t>(tri[3 * t + 2])]);
        if (!(engine::orientation(a0, b0, c0) > 0.0)) {
            ok = false;
            break;
        }
    }
    // The patch's signed area changes by a multiple of 4π at most; a change would change the
    // map's degree (the old patch wrapped around the sphere).
    if (ok) ok = std::abs(area_of(u) - area_before) < 2.0 * std::numbers::pi;
    if (!ok)
        for (size_t r = 0; r < interior.size(); ++r)
            std::memcpy(&u[3 * static_cast<size_t>(interior[r])], &old[3 * r], 3 * sizeof(double));
    reset();
    return ok;
}

bool flipped(std::span<const int32_t> tri, const std::vector<double>& u, int64_t t) {
    const Vec3 a = load(&u[3 * static_cast<size_t>(tri[3 * t])]);
    const Vec3 b = load(&u[3 * static_cast<size_t>(tri[3 * t + 1])]);
    const Vec3 c = load(&u[3 * static_cast<size_t>(tri[3 * t + 2])]);
    return !(engine::orientation(a, b, c) > 0.0);
}

}  // namespace

const char* to_string(ReembedWeights weights) {
    if (weights == ReembedWeights::layout) return "layout";
    return weights == ReembedWeights::uniform ? "uniform" : "mean_value";
}

bool reembed_weights_from_string(const char* name, ReembedWeights& out) {
    if (std::strcmp(name, "uniform") == 0) return out = ReembedWeights::uniform, true;
    if (std::strcmp(name, "mean_value") == 0) return out = ReembedWeights::mean_value, true;
    if (std::strcmp(name, "layout") == 0) return out = ReembedWeights::layout, true;
    return false;
}

ReembedReport reembed_tangled_regions(std::span<const double> vertices,
                                      std::span<const int32_t> triangles,
                                      std::vector<double>& sphere, const ReembedOptions& options) {
    if (triangles.size() % 3 != 0 || sphere.size() % 3 != 0 ||
        (!vertices.empty() && vertices.size() != sphere.size()))
        throw engine::InvalidInput("reembed: mismatched sizes");
    const auto nv = static_cast<int32_t>(sphere.size() / 3);
    const auto nf = static_cast<int64_t>(triangles.size() / 3);
    for (const int32_t v : triangles)
        if (v < 0 || v >= nv) throw engine::InvalidInput("reembed: vertex index out of range");
    ReembedReport report;
    std::vector<int8_t> flip(static_cast<size_t>(nf), 0);
    for (int64_t t = 0; t < nf; ++t) {
        flip[t] = flipped(triangles, sphere, t) ? 1 : 0;
        report.flips_before += flip[t];
    }
    report.flips_after = report.flips_before;
    if (report.flips_before == 0) return report;

    const engine::TriangleAdjacency adj = engine::triangle_adjacency(triangles, nv);
    Patch patch(triangles, adj, nv);
    std::vector<int8_t> seen(static_cast<size_t>(nf), 0);
    std::vector<int32_t> loop, reflex;
    std::vector<int64_t> region;
    std::vector<std::array<double, 2>> q;
    std::array<Vec3, 3> frame{};
    for (int64_t seed = 0; seed < nf; ++seed) {
        if (flip[seed] == 0 || seen[seed] != 0) continue;
        // The region: flipped triangles connected through shared vertices.
        ++report.regions;
        region.assign(1, seed);
        seen[seed] = 1;
        for (size_t r = 0; r < region.size(); ++r)
            for (int k = 0; k < 3; ++k) {
                const int32_t v = triangles[3 * region[r] + k];
                for (int64_t s = adj.start[v]; s < adj.start[v + 1]; ++s) {
                    const int64_t o = adj.fan[s];
                    if (flip[o] != 0 && seen[o] == 0) {
                        seen[o] = 1;
                        region.push_back(o);
                    }
                }
            }
        patch.clear();
        for (const int64_t t : region)
            for (int k = 0; k < 3; ++k) patch.add_fan(triangles[3 * t + k]);
        bool done = false;
        int64_t last_attempt = 0;
        for (int32_t step = 0; step < options.max_growth_steps && !done; ++step) {
            if (static_cast<int64_t>(patch.triangles().size()) > nf / 2) break;
            int64_t boundary_vertices = 0;
            const std::vector<int32_t> pinched = patch.boundary(loop, boundary_vertices);
            if (!pinched.empty()) {
                for (const int32_t v : pinched) patch.add_fan(v);
                continue;
            }
            if (boundary_vertices == 0) break;  // the whole sphere
            if (static_cast<int64_t>(loop.size()) != boundary_vertices) {
                patch.fill_holes();  // several boundary loops: an annulus or more
                continue;
            }
            const Convexity shape =
                project_boundary(sphere, loop, options.min_boundary_dot, frame, q, reflex);
            if (shape == Convexity::too_wide) {
                // Boundary vertices far from the mean direction (a tangled map flings vertices
                // across the sphere): they join the interior; none (c undefined): give up.
                if (reflex.empty()) break;
                for (const int32_t v : reflex) patch.add_fan(v);
                continue;
            }
            // A boundary with reflex corners carries no guarantee, but the embedding is tried
            // too (the check after it decides) each time the patch has grown by a quarter since
            // the last try: on the clustered maps of thin objects the growth towards a convex
            // boundary reaches the hemisphere first (README).
            const auto size = static_cast<int64_t>(patch.triangles().size());
            const bool attempt = shape == Convexity::convex ||
                                 (shape == Convexity::reflex && options.try_nonconvex &&
                                  4 * size >= 5 * last_attempt);
            int64_t moved = 0;
            if (attempt) {
                last_attempt = size;
                if (embed(vertices, triangles, patch, loop, frame, q, options.weights, sphere,
                          moved)) {
                    done = true;
                    ++report.patches;
                    report.moved_vertices += moved;
                    report.patch_triangles += size;
                    for (const int64_t t : patch.triangles()) {
                        report.flips_after -= flip[t];
                        flip[t] = 0;
                    }
                    break;
                }
            }
            if (shape == Convexity::reflex) {
                for (const int32_t v : reflex) patch.add_fan(v);
                continue;
            }
            for (const int32_t v : loop) patch.add_fan(v);  // wound, or the check failed
        }
        if (!done) ++report.given_up;
    }
    patch.clear();
    return report;
}

}  // namespace voxsphere::stages
