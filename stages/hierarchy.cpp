#include "stages/hierarchy.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "engine/budget_clock.h"
#include "engine/errors.h"
#include "engine/graph_util.h"
#include "stages/convex.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "stages/metrics.h"
#include "stages/topology.h"
#include "stages/untangle.h"

namespace voxsphere::stages {
namespace {

using Tri = std::array<int32_t, 3>;

/// The rotation of (a, b, c) that starts with the smallest index (orientation kept).
Tri canonical(int32_t a, int32_t b, int32_t c) {
    if (a < b && a < c) return {a, b, c};
    if (b < c) return {b, c, a};
    return {c, a, b};
}

double surface_area(std::span<const double> v, int32_t a, int32_t b, int32_t c) {
    const double* p = &v[3 * static_cast<size_t>(a)];
    const double* q = &v[3 * static_cast<size_t>(b)];
    const double* r = &v[3 * static_cast<size_t>(c)];
    const double e[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
    const double f[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
    const double n[3] = {e[1] * f[2] - e[2] * f[1], e[2] * f[0] - e[0] * f[2],
                         e[0] * f[1] - e[1] * f[0]};
    return 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
}

double distance(std::span<const double> v, int32_t a, int32_t b) {
    double s = 0.0;
    for (size_t k = 0; k < 3; ++k) {
        const double d = v[3 * static_cast<size_t>(a) + k] - v[3 * static_cast<size_t>(b) + k];
        s += d * d;
    }
    return std::sqrt(s);
}

/// The triangulation while it is decimated: faces (dead ones stay in the arrays) and, per
/// vertex, its live faces.
class Decimator {
public:
    Decimator(std::span<const double> vertices, std::span<const int32_t> triangles)
        : vertices_(vertices),
          vface_(vertices.size() / 3) {
        const size_t faces = triangles.size() / 3;
        faces_.reserve(faces * 2);
        targets_.reserve(faces * 2);
        for (size_t t = 0; t < faces; ++t) {
            const Tri f{triangles[3 * t], triangles[3 * t + 1], triangles[3 * t + 2]};
            add_face(f, surface_area(vertices, f[0], f[1], f[2]));
        }
    }

    [[nodiscard]] int32_t degree(int32_t v) const {
        return static_cast<int32_t>(vface_[v].size());
    }

    /// v's neighbours counter-clockwise and the targets of the fan triangles (v, c_i, c_i+1).
    void crown(int32_t v, std::vector<int32_t>& ring, std::vector<double>& fan) const {
        const auto& fs = vface_[v];
        // (x → y) for each face (v, x, y).
        std::vector<std::array<int32_t, 2>> next;
        std::vector<double> target;
        for (const int32_t f : fs) {
            const Tri& t = faces_[f];
            const int k = t[0] == v ? 0 : t[1] == v ? 1 : 2;
            next.push_back({t[(k + 1) % 3], t[(k + 2) % 3]});
            target.push_back(targets_[f]);
        }
        ring.clear();
        fan.clear();
        size_t at = 0;
        for (size_t step = 0; step < next.size(); ++step) {
            ring.push_back(next[at][0]);
            fan.push_back(target[at]);
            const int32_t y = next[at][1];
            size_t found = next.size();
            for (size_t j = 0; j < next.size(); ++j)
                if (next[j][0] == y) found = j;
            if (found == next.size() || (found == 0) != (step + 1 == next.size()))
                throw engine::TopologyError("hierarchy: the triangles of vertex " +
                                            std::to_string(v) + " do not form one fan");
            at = found;
        }
    }

    /// Splits the crown polygon of `v` into triangles under the safeguards; false if it cannot.
    bool split(int32_t v, const std::vector<int32_t>& ring, std::vector<Tri>& out) {
        out.clear();
        if (ring.size() == 3) {
            // The one triangle must not exist already (only in a tetrahedron).
            for (const int32_t f : vface_[ring[0]])
                if (has(faces_[f], ring[1]) && has(faces_[f], ring[2])) return false;
            out.push_back({ring[0], ring[1], ring[2]});
            return true;
        }
        mark_neighbors(ring, v);
        return split_polygon(ring, v, ring, out);
    }

    /// Removes v: its fan is replaced by `tris`, which share the fan's targets by their areas.
    void remove(int32_t v, const std::vector<Tri>& tris) {
        double total = 0.0;
        for (const int32_t f : vface_[v]) {
            total += targets_[f];
            for (const int32_t u : faces_[f])
                if (u != v) erase(vface_[u], f);
        }
        vface_[v].clear();
        std::vector<double> area(tris.size());
        double sum = 0.0;
        for (size_t k = 0; k < tris.size(); ++k) {
            area[k] = surface_area(vertices_, tris[k][0], tris[k][1], tris[k][2]);
            sum += area[k];
        }
        for (size_t k = 0; k < tris.size(); ++k)
            add_face(tris[k], sum > 0.0 ? total * area[k] / sum
                                        : total / static_cast<double>(tris.size()));
    }

    /// The live faces.
    [[nodiscard]] LevelMesh mesh() const {
        LevelMesh m;
        std::vector<uint8_t> seen(faces_.size(), 0);
        for (const auto& fs : vface_)
            for (const int32_t f : fs) seen[f] = 1;
        for (size_t f = 0; f < faces_.size(); ++f)
            if (seen[f]) {
                m.triangles.insert(m.triangles.end(), faces_[f].begin(), faces_[f].end());
                m.targets.push_back(targets_[f]);
            }
        return m;
    }

private:
    static bool has(const Tri& t, int32_t v) { return t[0] == v || t[1] == v || t[2] == v; }
    static void erase(std::vector<int32_t>& list, int32_t f) {
        const auto it = std::find(list.begin(), list.end(), f);
        if (it != list.end()) {
            *it = list.back();
            list.pop_back();
        }
    }

    void add_face(const Tri& f, double target) {
        const auto id = static_cast<int32_t>(faces_.size());
        faces_.push_back(f);
        targets_.push_back(target);
        for (const int32_t u : f) vface_[u].push_back(id);
    }

    /// neighbors_[i]: the neighbours of ring[i] other than v (current graph, sorted).
    void mark_neighbors(const std::vector<int32_t>& ring, int32_t v) {
        neighbors_.resize(ring.size());
        for (size_t i = 0; i < ring.size(); ++i) {
            auto& n = neighbors_[i];
            n.clear();
            for (const int32_t f : vface_[ring[i]])
                for (const int32_t u : faces_[f])
                    if (u != ring[i] && u != v) n.push_back(u);
            std::sort(n.begin(), n.end());
            n.erase(std::unique(n.begin(), n.end()), n.end());
        }
    }

    /// A new edge (ring[i], ring[j]) is refused when it exists already or when the two have a
    /// common neighbour w other than v that is not the ear vertex between them on the crown
    /// (the edge would close a separating triangle a–b–w).
    bool valid_chord(const std::vector<int32_t>& ring, size_t i, size_t j) const {
        const size_t n = ring.size();
        const int32_t b = ring[j];
        const auto& ni = neighbors_[i];
        const auto& nj = neighbors_[j];
        if (std::binary_search(ni.begin(), ni.end(), b)) return false;
        const bool ear_ij = (i + 2) % n == j;  // ring[i+1] lies between them
        const bool ear_ji = (j + 2) % n == i;
        size_t p = 0, q = 0;
        while (p < ni.size() && q < nj.size()) {
            if (ni[p] < nj[q]) {
                ++p;
            } else if (nj[q] < ni[p]) {
                ++q;
            } else {
                const int32_t w = ni[p];
                const bool ear = (ear_ij && w == ring[(i + 1) % n]) ||
                                 (ear_ji && w == ring[(j + 1) % n]);
                if (!ear) return false;
                ++p;
                ++q;
            }
        }
        return true;
    }

    /// Recursive split of `poly` (a sub-polygon of `ring`, in ring order): the shortest
    /// admissible chord, then both halves.
    bool split_polygon(const std::vector<int32_t>& poly, int32_t v,
                       const std::vector<int32_t>& ring, std::vector<Tri>& out) {
        const size_t n = poly.size();
        if (n == 3) {
            out.push_back({poly[0], poly[1], poly[2]});
            return true;
        }
        const auto index = [&](int32_t u) {
            return static_cast<size_t>(std::find(ring.begin(), ring.end(), u) - ring.begin());
        };
        double best = std::numeric_limits<double>::infinity();
        size_t bi = 0, bj = 0;
        for (size_t i = 0; i < n; ++i)
            for (size_t j = i + 2; j < n; ++j) {
                if (i == 0 && j == n - 1) continue;
                if (!valid_chord(ring, index(poly[i]), index(poly[j]))) continue;
                const double d = distance(vertices_, poly[i], poly[j]);
                if (d < best) {
                    best = d;
                    bi = i;
                    bj = j;
                }
            }
        if (!std::isfinite(best)) return false;
        std::vector<int32_t> a(poly.begin() + static_cast<std::ptrdiff_t>(bi),
                               poly.begin() + static_cast<std::ptrdiff_t>(bj) + 1);
        std::vector<int32_t> b(poly.begin() + static_cast<std::ptrdiff_t>(bj), poly.end());
        b.insert(b.end(), poly.begin(), poly.begin() + static_cast<std::ptrdiff_t>(bi) + 1);
        return split_polygon(a, v, ring, out) && split_polygon(b, v, ring, out);
    }

    std::span<const double> vertices_;
    std::vector<Tri> faces_;
    std::vector<double> targets_;
    std::vector<std::vector<int32_t>> vface_;
    std::vector<std::vector<int32_t>> neighbors_;
};

#ifndef NDEBUG
void check_level(const LevelMesh& mesh, int32_t vertex_count) {
    const CompactMesh c = compact(mesh.triangles, vertex_count);
    check_sphere_topology(c.triangles, static_cast<int32_t>(c.vertices.size()));
}
#endif

}  // namespace

std::vector<uint8_t> detect_cluster_vertices(const engine::Adjacency& graph, int32_t north,
                                             int32_t south, int32_t min_depth) {
    ConvexOptions o;
    o.min_depth = min_depth;
    o.symmetry = false;
    const ConvexWeights w = convex_weights(graph, north, south, o);
    std::vector<uint8_t> flags(w.branch.size());
    for (size_t v = 0; v < flags.size(); ++v) flags[v] = w.branch[v] >= 0 ? 1 : 0;
    return flags;
}

Hierarchy build_hierarchy(std::span<const double> vertices, std::span<const int32_t> triangles,
                          std::span<const uint8_t> cluster, std::span<const int32_t> keep,
                          const HierarchyOptions& options) {
    const auto n = static_cast<int32_t>(vertices.size() / 3);
    if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0 || triangles.empty())
        throw engine::InvalidInput("hierarchy: vertex and triangle arrays must be non-empty #×3");
    if (!cluster.empty() && cluster.size() != static_cast<size_t>(n))
        throw engine::InvalidInput("hierarchy: " + std::to_string(cluster.size()) +
                                   " cluster flags for " + std::to_string(n) + " vertices");
    for (const int32_t v : triangles)
        if (v < 0 || v >= n)
            throw engine::InvalidInput("hierarchy: triangle index " + std::to_string(v) +
                                       " out of range");
    Hierarchy h;
    h.vertex_count = n;
    std::vector<uint8_t> is_cluster(static_cast<size_t>(n), 0), kept(static_cast<size_t>(n), 0);
    for (int32_t v = 0; v < n && !cluster.empty(); ++v) is_cluster[v] = cluster[v] ? 1 : 0;
    for (const int32_t v : keep)
        if (v >= 0 && v < n) kept[v] = 1;
    for (int32_t v = 0; v < n; ++v) {
        if (kept[v]) is_cluster[v] = 0;
        h.cluster_vertices += is_cluster[v];
    }

    Decimator mesh(vertices, triangles);
    std::vector<uint8_t> alive(static_cast<size_t>(n), 1);
    std::vector<int32_t> blocked(static_cast<size_t>(n), -1);
    int32_t alive_count = n, clusters_left = h.cluster_vertices;
    constexpr int32_t kMinVertices = 8;  // a level never shrinks below an octahedron + 2
    std::vector<HierarchyStep> fine_to_coarse;
    std::vector<int32_t> candidates, ring;
    std::vector<double> fan;
    std::vector<Tri> tris;
    for (int32_t level = 0; level < options.max_levels; ++level) {
        const bool decimate = alive_count > std::max(options.base_vertices, kMinVertices);
        if (clusters_left == 0 && !decimate) break;
        const int32_t limit = std::max<int32_t>(
            1, static_cast<int32_t>(options.level_fraction * static_cast<double>(alive_count)));
        candidates.clear();
        for (int32_t v = 0; v < n; ++v)
            if (alive[v] && !kept[v] && (decimate || is_cluster[v]) &&
                mesh.degree(v) <= options.max_degree)
                candidates.push_back(v);
        // Cluster vertices first, then low degree (small crowns), then index.
        std::sort(candidates.begin(), candidates.end(), [&](int32_t a, int32_t b) {
            if (is_cluster[a] != is_cluster[b]) return is_cluster[a] > is_cluster[b];
            if (mesh.degree(a) != mesh.degree(b)) return mesh.degree(a) < mesh.degree(b);
            return a < b;
        });
        HierarchyStep out;
        out.crown_offsets.push_back(0);
        for (const int32_t v : candidates) {
            if (static_cast<int32_t>(out.removed.size()) >= limit ||
                alive_count - static_cast<int32_t>(out.removed.size()) <= kMinVertices)
                break;
            if (blocked[v] == level) continue;
            mesh.crown(v, ring, fan);
            if (!mesh.split(v, ring, tris)) {
                ++h.refused;
                continue;
            }
            mesh.remove(v, tris);
            alive[v] = 0;
            clusters_left -= is_cluster[v];
            for (const int32_t u : ring) blocked[u] = level;
            out.removed.push_back(v);
            out.crowns.insert(out.crowns.end(), ring.begin(), ring.end());
            out.fan_targets.insert(out.fan_targets.end(), fan.begin(), fan.end());
            out.crown_offsets.push_back(static_cast<int32_t>(out.crowns.size()));
            for (const Tri& t : tris) out.added.insert(out.added.end(), t.begin(), t.end());
        }
        if (out.removed.empty()) break;
        alive_count -= static_cast<int32_t>(out.removed.size());
        fine_to_coarse.push_back(std::move(out));
#ifndef NDEBUG
        check_level(mesh.mesh(), n);
#endif
    }
    h.clusters_left = clusters_left;
    h.base = mesh.mesh();
    // Levels from the fine end: a level closes once its steps removed level_fraction of it.
    std::vector<int32_t> ends;  // fine-to-coarse step index one past each level's last step
    int64_t level_vertices = n, removed = 0;
    for (size_t i = 0; i < fine_to_coarse.size(); ++i) {
        removed += static_cast<int64_t>(fine_to_coarse[i].removed.size());
        if (static_cast<double>(removed) >=
                options.level_fraction * static_cast<double>(level_vertices) ||
            i + 1 == fine_to_coarse.size()) {
            ends.push_back(static_cast<int32_t>(i + 1));
            level_vertices -= removed;
            removed = 0;
        }
    }
    const auto steps = static_cast<int32_t>(fine_to_coarse.size());
    h.steps.assign(std::make_move_iterator(fine_to_coarse.rbegin()),
                   std::make_move_iterator(fine_to_coarse.rend()));
    h.level_steps.assign(1, 0);
    for (auto it = ends.rbegin(); it != ends.rend(); ++it)
        if (*it != steps) h.level_steps.push_back(steps - *it);
    if (steps > 0) h.level_steps.push_back(steps);
    return h;
}

LevelMesh reinsert(const LevelMesh& coarse, const HierarchyStep& level) {
    std::vector<Tri> added;
    added.reserve(level.added.size() / 3);
    for (size_t k = 0; k < level.added.size(); k += 3)
        added.push_back(canonical(level.added[k], level.added[k + 1], level.added[k + 2]));
    std::sort(added.begin(), added.end());
    std::vector<uint8_t> used(added.size(), 0);
    LevelMesh fine;
    const size_t faces = coarse.triangles.size() / 3;
    fine.triangles.reserve(coarse.triangles.size() + 6 * level.removed.size());
    fine.targets.reserve(faces + 2 * level.removed.size());
    size_t dropped = 0;
    for (size_t t = 0; t < faces; ++t) {
        const Tri c = canonical(coarse.triangles[3 * t], coarse.triangles[3 * t + 1],
                                coarse.triangles[3 * t + 2]);
        const auto it = std::lower_bound(added.begin(), added.end(), c);
        if (it != added.end() && *it == c && !used[static_cast<size_t>(it - added.begin())]) {
            used[static_cast<size_t>(it - added.begin())] = 1;
            ++dropped;
            continue;
        }
        fine.triangles.insert(fine.triangles.end(), coarse.triangles.begin() + 3 * t,
                              coarse.triangles.begin() + 3 * t + 3);
        fine.targets.push_back(coarse.targets[t]);
    }
    if (dropped != added.size())
        throw std::logic_error("hierarchy: " + std::to_string(added.size() - dropped) +
                               " triangles of a level are missing from the coarser level");
    for (size_t r = 0; r < level.removed.size(); ++r) {
        const int32_t v = level.removed[r];
        const auto begin = static_cast<size_t>(level.crown_offsets[r]);
        const auto end = static_cast<size_t>(level.crown_offsets[r + 1]);
        for (size_t i = begin; i < end; ++i) {
            const int32_t next = level.crowns[i + 1 < end ? i + 1 : begin];
            fine.triangles.insert(fine.triangles.end(), {v, level.crowns[i], next});
            fine.targets.push_back(level.fan_targets[i]);
        }
    }
    return fine;
}

CompactMesh compact(std::span<const int32_t> triangles, int32_t vertex_count) {
    CompactMesh c;
    std::vector<int32_t> local(static_cast<size_t>(vertex_count), -1);
    for (const int32_t v : triangles) local[v] = 0;
    for (int32_t v = 0; v < vertex_count; ++v)
        if (local[v] == 0) {
            local[v] = static_cast<int32_t>(c.vertices.size());
            c.vertices.push_back(v);
        }
    c.triangles.resize(triangles.size());
    for (size_t k = 0; k < triangles.size(); ++k) c.triangles[k] = local[triangles[k]];
    return c;
}

namespace {

/// D_A of a map against per-triangle targets (any scale): Σ (T_t/ΣT)|ln(E_t/T'_t)| with
/// T'_t = 4π T_t/ΣT; +∞ when a triangle is flipped.
double target_area_distortion(std::span<const double> sphere, std::span<const int32_t> triangles,
                              std::span<const double> targets) {
    const auto e = spherical_areas(sphere, triangles);
    double total = 0.0;
    for (const double t : targets) total += t;
    double d = 0.0;
    for (size_t t = 0; t < e.size(); ++t) {
        if (!(e[t] > 0.0)) return std::numeric_limits<double>::infinity();
        const double w = targets[t] / total;
        if (w > 0.0) d += w * std::abs(std::log(e[t] / (4.0 * M_PI * w)));
    }
    return d;
}

}  // namespace

void map_hierarchy(std::span<const double> vertices, std::span<const int32_t> triangles,
                   const Hierarchy& hierarchy, int32_t north, int32_t south,
                   const HierarchyMapOptions& options, std::vector<double>& sphere,
                   engine::HierarchyReport& report, engine::OptimizeReport& final_report) {
    const int32_t n = hierarchy.vertex_count;
    if (vertices.size() != static_cast<size_t>(n) * 3)
        throw engine::InvalidInput("hierarchy: the hierarchy is of another surface");
    const auto start = std::chrono::steady_clock::now();
    const auto elapsed = [&] {  // wall time: the report's level seconds
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    };
    const engine::BudgetTimer budget;  // options.time_budget: CPU time (engine/budget_clock.h)
    report.ran = true;
    report.levels = hierarchy.level_count();
    const auto levels = static_cast<size_t>(hierarchy.level_count() - 1);  // above M0
    report.cluster_vertices = hierarchy.cluster_vertices;
    report.clusters_left = hierarchy.clusters_left;
    report.refused = hierarchy.refused;
    sphere.assign(static_cast<size_t>(n) * 3, 0.0);

    // One level: gather, optimize, scatter, report.
    std::vector<double> local_vertices, local_sphere;
    const auto optimize_level = [&](const LevelMesh& mesh, const CompactMesh& c, bool last,
                                    double level_start) {
        const size_t m = c.vertices.size();
        local_vertices.resize(3 * m);
        local_sphere.resize(3 * m);
        for (size_t i = 0; i < m; ++i)
            for (size_t k = 0; k < 3; ++k) {
                local_vertices[3 * i + k] = vertices[3 * static_cast<size_t>(c.vertices[i]) + k];
                local_sphere[3 * i + k] = sphere[3 * static_cast<size_t>(c.vertices[i]) + k];
            }
        report.vertices.push_back(static_cast<int32_t>(m));
        int64_t flips = count_flips(local_sphere, c.triangles);
        report.flips_inserted.push_back(flips);
        // The fans that came back flipped, re-embedded locally first (convex-combination maps
        // of disk patches; the vertices outside them stay). Measured on the ellipsoids of
        // hierarchy_bench (session 11): a few inserted flips made the constraints stall (the
        // 51k level of the 101k ellipsoid: 4 flips, 104 iterations instead of 20) until the
        // optimizer's own re-embedding took them; on the stress set and two torso labels the
        // work changes by −11 % to +62 % (README "Hierarchy").
        if (flips > 0 && options.reembed_inserted)
            flips = reembed_tangled_regions(local_vertices, c.triangles, local_sphere,
                                            options.level.reembed)
                        .flips_after;
        OptimizeOptions o = options.level;
        o.time_budget =
            std::min(o.time_budget, std::max(0.0, options.time_budget - budget.seconds()));
        int32_t iterations = 0;
        if (last) {
            if (flips > 0 && o.time_budget > 0.0) {
                iterations = optimize_map(local_vertices, c.triangles, local_sphere, o).iterations;
            }
            o = options.final;
        } else {
            o.target_areas = mesh.targets;
        }
        engine::OptimizeReport r = o.time_budget > 0.0
                                       ? optimize_map(local_vertices, c.triangles, local_sphere, o)
                                       : engine::OptimizeReport{};
        if (!r.ran) r.after = compute_map_metrics(local_vertices, c.triangles, local_sphere);
        for (size_t i = 0; i < m; ++i)
            for (size_t k = 0; k < 3; ++k)
                sphere[3 * static_cast<size_t>(c.vertices[i]) + k] = local_sphere[3 * i + k];
        report.flips.push_back(r.after.flips);
        report.area_distortion.push_back(
            last ? r.after.area_distortion
                 : target_area_distortion(local_sphere, c.triangles, mesh.targets));
        report.iterations.push_back(iterations + r.iterations);
        report.seconds.push_back(elapsed() - level_start);
        if (last) final_report = std::move(r);
    };

    // M0: harmonic map and area optimization.
    LevelMesh mesh = hierarchy.base;
    {
        const double level_start = elapsed();
        const CompactMesh c = compact(mesh.triangles, n);
        const auto local = [&](int32_t v) {
            const auto it = std::lower_bound(c.vertices.begin(), c.vertices.end(), v);
            if (it == c.vertices.end() || *it != v)
                throw engine::InvalidInput("hierarchy: pole " + std::to_string(v) +
                                           " is not a vertex of M0");
            return static_cast<int32_t>(it - c.vertices.begin());
        };
        const auto graph =
            engine::adjacency_from_triangles(c.triangles, static_cast<int32_t>(c.vertices.size()));
        const int32_t ln = local(north), ls = local(south);
        const auto lat = solve_latitude(graph, ln, ls, options.harmonic);
        const auto lon = solve_longitude(graph, lat.theta, ln, ls, options.harmonic);
        const auto u = spherical_to_cartesian(lat.theta, lon.phi);
        for (size_t i = 0; i < c.vertices.size(); ++i)
            for (size_t k = 0; k < 3; ++k)
                sphere[3 * static_cast<size_t>(c.vertices[i]) + k] = u[3 * i + k];
        const bool last = levels == 0;
        optimize_level(mesh, last ? compact(triangles, n) : c, last, level_start);
    }
    // Reinsertion, level by level; within a level step by step.
    for (size_t k = 0; k < levels; ++k) {
        const double level_start = elapsed();
        for (auto st = static_cast<size_t>(hierarchy.level_steps[k]);
             st < static_cast<size_t>(hierarchy.level_steps[k + 1]); ++st) {
            const HierarchyStep& step = hierarchy.steps[st];
            mesh = reinsert(mesh, step);
            for (size_t r = 0; r < step.removed.size(); ++r) {
                const auto begin = static_cast<size_t>(step.crown_offsets[r]);
                const auto end = static_cast<size_t>(step.crown_offsets[r + 1]);
                double b[3] = {0.0, 0.0, 0.0};
                for (size_t i = begin; i < end; ++i)
                    for (size_t d = 0; d < 3; ++d)
                        b[d] += sphere[3 * static_cast<size_t>(step.crowns[i]) + d];
                double norm = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
                if (!(norm > 1e-12)) {  // a crown around a great circle: its first vertex
                    for (size_t d = 0; d < 3; ++d)
                        b[d] = sphere[3 * static_cast<size_t>(step.crowns[begin]) + d];
                    norm = 1.0;
                }
                for (size_t d = 0; d < 3; ++d)
                    sphere[3 * static_cast<size_t>(step.removed[r]) + d] = b[d] / norm;
            }
        }
        const bool last = k + 1 == levels;
        // M itself is optimized with the surface's own triangles (the same set, tests).
        const CompactMesh c = compact(last ? triangles : std::span<const int32_t>(mesh.triangles), n);
        optimize_level(mesh, c, last, level_start);
    }
}

}  // namespace voxsphere::stages
