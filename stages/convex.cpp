#include "stages/convex.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/vec3.h"
#include "stages/metrics.h"
#include "stages/untangle.h"

namespace voxsphere::stages {
namespace {

// Components of each distance layer: vertices with equal distance joined by an edge.
std::vector<int32_t> layer_components(const engine::Adjacency& graph,
                                      const std::vector<int32_t>& dist, int32_t& count) {
    const int32_t n = graph.vertex_count();
    std::vector<int32_t> comp(static_cast<size_t>(n), -1), queue;
    count = 0;
    for (int32_t s = 0; s < n; ++s) {
        if (comp[s] >= 0) continue;
        comp[s] = count;
        queue.assign(1, s);
        for (size_t q = 0; q < queue.size(); ++q)
            for (const int32_t u : graph.of(queue[q]))
                if (comp[u] < 0 && dist[u] == dist[s]) {
                    comp[u] = count;
                    queue.push_back(u);
                }
        ++count;
    }
    return comp;
}

// Per triangle r_t = (E_t/4π)/(A_t/A) of the map `sphere` (DESIGN §6); NaN where A_t is 0.
std::vector<double> area_ratios(std::span<const double> vertices,
                                std::span<const int32_t> triangles,
                                std::span<const double> sphere) {
    std::vector<double> r = surface_areas(vertices, triangles);
    double total = 0.0;
    for (const double x : r) total += x;
    const auto spherical = spherical_areas(sphere, triangles);
    for (size_t t = 0; t < r.size(); ++t)
        r[t] = r[t] > 0.0 ? (spherical[t] / (4.0 * std::numbers::pi)) / (r[t] / total)
                          : std::numeric_limits<double>::quiet_NaN();
    return r;
}

}  // namespace

ConvexWeights convex_weights(const engine::Adjacency& graph, int32_t north, int32_t south,
                             const ConvexOptions& options) {
    const int32_t n = graph.vertex_count();
    if (north < 0 || north >= n || south < 0 || south >= n || north == south)
        throw engine::InvalidInput("convex: invalid poles " + std::to_string(north) + ", " +
                                   std::to_string(south));
    const auto dist = engine::graph_distance(graph, south, "convex");
    for (const int32_t d : dist)
        if (d < 0) throw engine::InvalidInput("convex: graph is not connected");
    int32_t ncomp = 0;
    const auto comp = layer_components(graph, dist, ncomp);
    // Per component: its layer, whether it leads (upward) to the north pole, and its deepest
    // layer upward; processed from the top layer down.
    std::vector<int32_t> layer(static_cast<size_t>(ncomp), 0);
    for (int32_t v = 0; v < n; ++v) layer[comp[v]] = dist[v];
    std::vector<uint8_t> leads(static_cast<size_t>(ncomp), 0);
    leads[comp[north]] = 1;
    std::vector<int32_t> top(layer);
    std::vector<int32_t> order(static_cast<size_t>(n));
    for (int32_t v = 0; v < n; ++v) order[v] = v;
    std::stable_sort(order.begin(), order.end(),
                     [&](int32_t a, int32_t b) { return dist[a] > dist[b]; });
    for (const int32_t v : order)
        for (const int32_t u : graph.of(v))
            if (dist[u] == dist[v] + 1) {
                leads[comp[v]] = leads[comp[v]] | leads[comp[u]];
                top[comp[v]] = std::max(top[comp[v]], top[comp[u]]);
            }
    // Branch roots: dead-end components with a parent (layer below) that leads to the north.
    ConvexWeights result;
    result.region.assign(static_cast<size_t>(n), -1);
    std::vector<int32_t> branch_of(static_cast<size_t>(ncomp), -1);
    std::vector<int32_t> roots;
    for (int32_t v = 0; v < n; ++v) {
        const int32_t c = comp[v];
        if (leads[c] || branch_of[c] >= 0) continue;
        bool root = false;
        for (const int32_t u : graph.of(v))
            if (dist[u] == dist[v] - 1 && leads[comp[u]]) root = true;
        if (root && top[c] - layer[c] + 1 >= options.min_depth) {
            branch_of[c] = static_cast<int32_t>(roots.size());
            roots.push_back(c);
        }
    }
    // Each branch: its root component and everything above it (all dead ends).
    std::vector<int32_t> member(static_cast<size_t>(n), -1);
    std::vector<std::vector<int32_t>> branches(roots.size());
    for (size_t b = 0; b < roots.size(); ++b) {
        std::vector<int32_t> queue;
        for (int32_t v = 0; v < n; ++v)
            if (comp[v] == roots[b] && member[v] < 0) {
                member[v] = static_cast<int32_t>(b);
                queue.push_back(v);
            }
        for (size_t q = 0; q < queue.size(); ++q)
            for (const int32_t u : graph.of(queue[q]))
                if (member[u] < 0 && dist[u] >= dist[queue[q]] && !leads[comp[u]]) {
                    member[u] = static_cast<int32_t>(b);
                    queue.push_back(u);
                }
        branches[b] = std::move(queue);
        result.branches.push_back(static_cast<int32_t>(branches[b].size()));
    }
    // The cheap test (ours; the thesis is silent): a harmonic function on a tube whose distance
    // rings hold m vertices loses its variation across the tube like exp(−2π/m) per ring (the
    // lowest Fourier mode around a cylinder of circumference m), so the image of a dead end
    // shrinks by exp(−D), D = Σ 2π/m_k along its layer components from the root to a tip (the
    // largest over its forks). A short wide bump (bent_bar's bend) has a small D and is no
    // cluster: its branch is dropped before any weight changes.
    std::vector<int32_t> comp_size(static_cast<size_t>(ncomp), 0);
    for (int32_t v = 0; v < n; ++v) ++comp_size[comp[v]];
    std::vector<double> comp_decay(static_cast<size_t>(ncomp), -1.0);
    std::vector<int32_t> by_layer;
    std::vector<std::vector<int32_t>> kept;
    for (size_t b = 0; b < branches.size(); ++b) {
        by_layer = branches[b];
        std::stable_sort(by_layer.begin(), by_layer.end(),
                         [&](int32_t x, int32_t y) { return dist[x] < dist[y]; });
        double decay = 0.0;
        for (const int32_t v : by_layer) {
            const int32_t c = comp[v];
            if (comp_decay[c] < 0.0) {
                double below = 0.0;  // the root component: nothing below inside the branch
                for (const int32_t u : graph.of(v))
                    if (dist[u] == dist[v] - 1 && member[u] == static_cast<int32_t>(b))
                        below = std::max(below, comp_decay[comp[u]]);
                comp_decay[c] = below + 2.0 * std::numbers::pi / comp_size[c];
            } else {
                for (const int32_t u : graph.of(v))
                    if (dist[u] == dist[v] - 1 && member[u] == static_cast<int32_t>(b))
                        comp_decay[c] = std::max(comp_decay[c], comp_decay[comp[u]] +
                                                                    2.0 * std::numbers::pi /
                                                                        comp_size[c]);
            }
            decay = std::max(decay, comp_decay[c]);
        }
        const double decades = decay / std::numbers::ln10;
        result.branch_decades.push_back(decades);
        if (decades < options.min_decades) {
            for (const int32_t v : branches[b]) member[v] = -2;  // dropped
            continue;
        }
        for (const int32_t v : branches[b]) member[v] = static_cast<int32_t>(kept.size());
        kept.push_back(std::move(branches[b]));
    }
    branches = std::move(kept);
    for (int32_t& m : member)
        if (m == -2) m = -1;

    // Symmetry search and weights per region, by rings of distance from the branch's tip.
    result.branch = member;
    result.weights.assign(graph.neighbors.size(), 1.0);
    std::vector<int32_t> ring(static_cast<size_t>(n), -1);
    for (size_t b = 0; b < branches.size(); ++b) {
        int32_t tip = branches[b].front();
        for (const int32_t v : branches[b])
            if (dist[v] > dist[tip]) tip = v;
        const auto tau = engine::graph_distance(graph, tip, "convex");
        int32_t last = 0;  // rings 0..last are in the region
        for (const int32_t v : branches[b]) last = std::max(last, tau[v]);
        const int32_t branch_last = last;
        if (options.symmetry) {
            // Extend while the next ring is one connected ring of equal south distance (±1).
            std::vector<std::vector<int32_t>> rings;
            for (int32_t v = 0; v < n; ++v) {
                if (tau[v] >= static_cast<int32_t>(rings.size())) rings.resize(tau[v] + 1);
                rings[tau[v]].push_back(v);
            }
            for (auto k = static_cast<size_t>(last) + 1; k < rings.size(); ++k) {
                const auto& r = rings[k];
                const auto [lo, hi] = std::minmax_element(
                    r.begin(), r.end(), [&](int32_t a, int32_t c) { return dist[a] < dist[c]; });
                if (dist[*hi] - dist[*lo] > 1 || dist[*lo] == 0) break;
                // One connected ring (edges inside the ring).
                std::vector<int32_t> queue{r.front()};
                std::vector<uint8_t> seen(static_cast<size_t>(n), 0);
                seen[r.front()] = 1;
                for (size_t q = 0; q < queue.size(); ++q)
                    for (const int32_t u : graph.of(queue[q]))
                        if (!seen[u] && tau[u] == static_cast<int32_t>(k)) {
                            seen[u] = 1;
                            queue.push_back(u);
                        }
                if (queue.size() != r.size()) break;
                last = static_cast<int32_t>(k);
            }
        }
        const auto id = static_cast<int32_t>(result.sizes.size());
        int32_t size = 0;
        for (int32_t v = 0; v < n; ++v)
            if ((member[v] == static_cast<int32_t>(b) || (tau[v] > branch_last && tau[v] <= last)) &&
                result.region[v] < 0 && v != north && v != south) {
                result.region[v] = id;
                ring[v] = tau[v];
                ++size;
            }
        result.sizes.push_back(size);
    }
    for (int32_t v = 0; v < n; ++v) {
        if (result.region[v] < 0) continue;
        for (int32_t k = graph.offsets[v]; k < graph.offsets[v + 1]; ++k) {
            const int32_t u = graph.neighbors[k];
            if (result.region[u] != result.region[v]) continue;
            if (ring[u] == ring[v]) result.weights[k] = options.lateral_weight;
            if (ring[u] < ring[v]) result.weights[k] = options.tipward_weight;
        }
    }
    return result;
}

std::vector<int32_t> regions_on_flips(const ConvexWeights& weights,
                                      std::span<const int32_t> triangles,
                                      std::span<const double> sphere) {
    std::vector<uint8_t> hit(weights.sizes.size(), 0);
    for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
        const double* a = &sphere[3 * static_cast<size_t>(triangles[t])];
        const double* b = &sphere[3 * static_cast<size_t>(triangles[t + 1])];
        const double* c = &sphere[3 * static_cast<size_t>(triangles[t + 2])];
        if (engine::orientation(engine::load(a), engine::load(b), engine::load(c)) > 0.0) continue;
        for (int k = 0; k < 3; ++k) {
            const int32_t r = weights.region[static_cast<size_t>(triangles[t + k])];
            if (r >= 0) hit[static_cast<size_t>(r)] = 1;
        }
    }
    std::vector<int32_t> out;
    for (size_t r = 0; r < hit.size(); ++r)
        if (hit[r]) out.push_back(static_cast<int32_t>(r));
    return out;
}

std::vector<int32_t> regions_below(const ConvexWeights& weights, std::span<const double> vertices,
                                   std::span<const int32_t> triangles,
                                   std::span<const double> sphere, double ratio) {
    const auto r = area_ratios(vertices, triangles, sphere);
    std::vector<uint8_t> hit(weights.sizes.size(), 0);
    for (size_t t = 0; t < r.size(); ++t) {
        if (!(r[t] < ratio)) continue;  // also a triangle without surface area (NaN)
        for (int k = 0; k < 3; ++k) {
            const int32_t g = weights.region[static_cast<size_t>(triangles[3 * t + k])];
            if (g >= 0) hit[static_cast<size_t>(g)] = 1;
        }
    }
    std::vector<int32_t> out;
    for (size_t g = 0; g < hit.size(); ++g)
        if (hit[g]) out.push_back(static_cast<int32_t>(g));
    return out;
}

void soften_region(const engine::Adjacency& graph, ConvexWeights& weights, int32_t region,
                   double t) {
    if (!(t >= 0.0 && t <= 1.0))
        throw engine::InvalidInput("soften_region: t must be in [0, 1]");
    const int32_t n = graph.vertex_count();
    for (int32_t v = 0; v < n; ++v) {
        if (weights.region[v] != region) continue;
        for (int32_t k = graph.offsets[v]; k < graph.offsets[v + 1]; ++k)
            weights.weights[k] = 1.0 + t * (weights.weights[k] - 1.0);
    }
}

int64_t reembed_flips(std::span<const double> vertices, std::span<const int32_t> triangles,
                      std::vector<double>& sphere) {
    ReembedOptions o;
    o.weights = ReembedWeights::layout;
    return reembed_tangled_regions(vertices, triangles, sphere, o).patch_triangles;
}

}  // namespace voxsphere::stages
