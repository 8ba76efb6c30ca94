#include "stages/clusters.h"

#include <algorithm>
#include <limits>
#include <cmath>
#include <numbers>
#include <numeric>
#include <string>

#include "engine/errors.h"
#include "stages/metrics.h"

namespace voxsphere::stages {
namespace {

double angle(const double* a, const double* b) {
    // atan2(|a×b|, a·b): accurate for the tiny angles inside a cluster (acos is not).
    const double cx = a[1] * b[2] - a[2] * b[1], cy = a[2] * b[0] - a[0] * b[2],
                 cz = a[0] * b[1] - a[1] * b[0];
    return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz),
                      a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

struct Geometry {
    double centre[3];    ///< c: normalized mean of the cluster's points
    double radius;       ///< R: largest angle from c to a cluster point
    double edge;         ///< ℓ_c: geometric mean of the short edges inside the cluster
};

// Shift a of v = a·c (thesis §3.2: "the position of v depends on d_u and the density of the
// cluster"). T_v with a = 1 − ε magnifies lengths at c by 1/ε, so ε = ℓ_c/d_u spreads the
// cluster's edges to the uniform length. It maps the cap of angle ρ around c to the cap of angle
// ψ with tan ψ = sin ρ/(cos ρ − a); capping ψ(R) at the cap of the cluster's fair share of the
// sphere (fair_share·4π·n_c/V) keeps a wide cluster from taking the whole sphere.
double shift(const Geometry& g, double d_u, int32_t size, int64_t vertices,
             double fair_share) {
    const double from_density = 1.0 - std::min(1.0, g.edge / d_u);
    const double share = std::min(0.5, fair_share * size / static_cast<double>(vertices));
    const double psi = std::acos(1.0 - 2.0 * share);  // 2π(1 − cos ψ) = 4π·share
    const double from_share = std::cos(g.radius) - std::sin(g.radius) / std::tan(psi);
    return std::clamp(std::min(from_density, from_share), 0.0, 1.0 - 1e-15);
}

// T_v keeps triangle t's orientation iff det[a−v, b−v, c−v] > 0, i.e. iff v stays on the
// origin's side of the plane through t's corners: n·v < n·a with n = (b−a)×(c−a). Along v = a·c
// this holds for a < a_max = min over triangles with n·c > 0 of (n·a)/(n·c) (the kernel of the
// map's polyhedron along c).
double max_shift(std::span<const double> sphere, std::span<const int32_t> triangles,
                 const double c[3]) {
    double best = 1.0;
    for (size_t t = 0; t < triangles.size(); t += 3) {
        const double* a = &sphere[3 * static_cast<size_t>(triangles[t])];
        const double* b = &sphere[3 * static_cast<size_t>(triangles[t + 1])];
        const double* d = &sphere[3 * static_cast<size_t>(triangles[t + 2])];
        const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        const double e2[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                             e1[0] * e2[1] - e1[1] * e2[0]};
        const double nc = n[0] * c[0] + n[1] * c[1] + n[2] * c[2];
        const double h = n[0] * a[0] + n[1] * a[1] + n[2] * a[2];
        if (!(nc > 0.0) || !(h > 0.0)) continue;  // flipped already: the flip count guards it
        const double q = h / nc;
        best = std::min(best, q);
    }
    return std::max(best, 0.0);
}

}  // namespace

double uniform_edge_length(int64_t vertices) {
    if (vertices < 2)
        throw engine::InvalidInput("uniform_edge_length: " + std::to_string(vertices) +
                                   " vertices (need at least 2)");
    const double n = static_cast<double>(vertices - 1);
    return std::sqrt(std::numbers::pi) * std::exp(std::lgamma(n + 0.5) - std::lgamma(n + 1.0));
}

double cluster_edge_length(int64_t vertices, double probability) {
    if (vertices < 2)
        throw engine::InvalidInput("cluster_edge_length: " + std::to_string(vertices) +
                                   " vertices (need at least 2)");
    if (!(probability > 0.0 && probability < 1.0))
        throw engine::InvalidInput("cluster_edge_length: probability must be in (0, 1)");
    const double n = static_cast<double>(vertices - 1);
    // (1 − p)^(1/2n) via log1p: p/(2n) is far below double's epsilon relative to 1 otherwise.
    return 2.0 * std::acos(std::exp(std::log1p(-probability) / (2.0 * n)));
}

Clusters detect_clusters(const engine::Adjacency& graph, std::span<const double> sphere,
                         double edge_length, int32_t min_size) {
    const int32_t n = graph.vertex_count();
    if (sphere.size() != 3 * static_cast<size_t>(n))
        throw engine::InvalidInput("detect_clusters: " + std::to_string(sphere.size() / 3) +
                                   " points for " + std::to_string(n) + " vertices");
    std::vector<uint8_t> member(static_cast<size_t>(n), 0);
    for (int32_t v = 0; v < n; ++v)
        for (const int32_t u : graph.of(v))
            if (u > v && angle(&sphere[3 * v], &sphere[3 * u]) < edge_length)
                member[v] = member[u] = 1;
    // Maximal edge-connected sets of cluster vertices (breadth first).
    Clusters c;
    c.label.assign(static_cast<size_t>(n), -1);
    std::vector<int32_t> raw(static_cast<size_t>(n), -1), queue, sizes;
    for (int32_t s = 0; s < n; ++s) {
        if (!member[s] || raw[s] >= 0) continue;
        const auto id = static_cast<int32_t>(sizes.size());
        queue.assign(1, s);
        raw[s] = id;
        for (size_t q = 0; q < queue.size(); ++q)
            for (const int32_t u : graph.of(queue[q]))
                if (member[u] && raw[u] < 0) {
                    raw[u] = id;
                    queue.push_back(u);
                }
        sizes.push_back(static_cast<int32_t>(queue.size()));
    }
    std::vector<int32_t> order(sizes.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int32_t a, int32_t b) { return sizes[a] > sizes[b]; });
    std::vector<int32_t> rank(sizes.size(), -1);
    for (const int32_t k : order)
        if (sizes[k] >= min_size) {
            rank[k] = static_cast<int32_t>(c.sizes.size());
            c.sizes.push_back(sizes[k]);
        }
    for (int32_t v = 0; v < n; ++v)
        if (raw[v] >= 0) c.label[v] = rank[raw[v]];
    return c;
}

void transform_sphere(std::span<double> sphere, const double v[3]) {
    for (size_t i = 0; i < sphere.size(); i += 3) {
        const double x = sphere[i] - v[0], y = sphere[i + 1] - v[1], z = sphere[i + 2] - v[2];
        const double r = std::sqrt(x * x + y * y + z * z);
        sphere[i] = x / r;
        sphere[i + 1] = y / r;
        sphere[i + 2] = z / r;
    }
}

engine::ClusterReport resolve_clusters(const engine::Adjacency& graph,
                                       std::span<const double> vertices,
                                       std::span<const int32_t> triangles,
                                       std::vector<double>& sphere,
                                       const ClusterOptions& options) {
    const int32_t n = graph.vertex_count();
    if (sphere.size() != 3 * static_cast<size_t>(n) || vertices.size() != sphere.size())
        throw engine::InvalidInput("resolve_clusters: " + std::to_string(sphere.size() / 3) +
                                   " points, " + std::to_string(vertices.size() / 3) +
                                   " vertices, graph of " + std::to_string(n));
    engine::ClusterReport report;
    report.ran = true;
    report.method = "cluster_resolve";
    report.uniform_edge_length = uniform_edge_length(n);
    report.cluster_edge_length = cluster_edge_length(n, options.probability);
    const auto before = compute_map_metrics(vertices, triangles, sphere);
    report.flips_before = before.flips;
    report.area_ratio_min_before = before.area_ratio_min;
    report.area_ratio_max_before = before.area_ratio_max;

    // Per-triangle area ratios r_t = (E_t/4π)/(A_t/A): the global minimum is what a transform
    // must raise (issue #4 measures it), so clusters are taken in order of their smallest r_t.
    const size_t nf = triangles.size() / 3;
    std::vector<double> surface_share = surface_areas(vertices, triangles);
    {
        double total = 0.0;
        for (const double x : surface_share) total += x;
        for (double& x : surface_share) x /= total;
    }
    auto ratios = [&](std::span<const double> map) {
        auto r = spherical_areas(map, triangles);
        for (size_t t = 0; t < nf; ++t)
            r[t] = surface_share[t] > 0.0
                       ? std::max(r[t], 1e-300) / (4.0 * std::numbers::pi * surface_share[t])
                       : std::numeric_limits<double>::infinity();
        return r;
    };
    auto min_of = [](const std::vector<double>& r) {
        return r.empty() ? 1.0 : *std::min_element(r.begin(), r.end());
    };

    int64_t flips = before.flips;
    std::vector<double> trial, best;
    std::vector<double> ratio = ratios(sphere);
    double current_min = min_of(ratio);
    // The map of the best global min ratio seen after a round (a round may lower it when one
    // cluster's transform shrinks another's and that one's is then rejected).
    std::vector<double> kept = sphere;
    double kept_min = current_min;
    int64_t kept_flips = flips;
    int32_t stalled = 0;
    for (int32_t round = 0; round < options.max_rounds; ++round) {
        const Clusters c =
            detect_clusters(graph, sphere, report.cluster_edge_length, options.min_size);
        if (round == 0) {
            report.clusters = static_cast<int32_t>(c.sizes.size());
            report.sizes = c.sizes;
        }
        report.clusters_after = static_cast<int32_t>(c.sizes.size());
        if (c.sizes.empty()) break;
        ++report.rounds;
        // Members per cluster and each cluster's smallest ratio (triangles with a corner in it).
        std::vector<std::vector<int32_t>> members(c.sizes.size());
        for (int32_t v = 0; v < n; ++v)
            if (c.label[v] >= 0) members[c.label[v]].push_back(v);
        std::vector<double> cluster_min(c.sizes.size(), std::numeric_limits<double>::infinity());
        std::vector<std::vector<int64_t>> touching(c.sizes.size());  // triangles with a corner in k
        for (size_t t = 0; t < nf; ++t)
            for (int k = 0; k < 3; ++k) {
                const int32_t l = c.label[static_cast<size_t>(triangles[3 * t + k])];
                if (l < 0) continue;
                if (touching[l].empty() || touching[l].back() != static_cast<int64_t>(t))
                    touching[l].push_back(static_cast<int64_t>(t));
                cluster_min[l] = std::min(cluster_min[l], ratio[t]);
            }
        std::vector<int32_t> order(c.sizes.size());
        std::iota(order.begin(), order.end(), 0);
        std::stable_sort(order.begin(), order.end(),
                         [&](int32_t a, int32_t b) { return cluster_min[a] < cluster_min[b]; });
        int32_t accepted = 0;
        for (const int32_t k : order) {
            double log_sum = 0.0;
            int64_t edges = 0;
            for (const int32_t v : members[k])
                for (const int32_t u : graph.of(v)) {
                    if (u < v || c.label[u] != k) continue;
                    const double l = angle(&sphere[3 * v], &sphere[3 * u]);
                    if (l < report.cluster_edge_length && l > 0.0) {
                        log_sum += std::log(l);
                        ++edges;
                    }
                }
            if (edges == 0) continue;
            // v along the cluster's mean direction (the thesis). The centroid of the cluster's
            // smallest triangle (an exponential cluster's densest point) was tried as a second
            // candidate: the same min ratios on the 37 clustered objects of ../shared/data.
            double dir[3] = {0, 0, 0};
            for (const int32_t v : members[k])
                for (int d = 0; d < 3; ++d) dir[d] += sphere[3 * v + d];
            // A transform must raise the cluster's own smallest ratio (it shrinks the far side
            // of the sphere by up to 4×, which may hold another cluster's: that one comes next).
            auto own_min = [&](std::span<const double> map) {
                double m = std::numeric_limits<double>::infinity();
                for (const int64_t t : touching[k]) {
                    const auto i = static_cast<size_t>(t);
                    const double e = spherical_triangle_area(
                        &map[3 * static_cast<size_t>(triangles[3 * i])],
                        &map[3 * static_cast<size_t>(triangles[3 * i + 1])],
                        &map[3 * static_cast<size_t>(triangles[3 * i + 2])]);
                    m = std::min(m, surface_share[i] > 0.0
                                        ? std::max(e, 1e-300) /
                                              (4.0 * std::numbers::pi * surface_share[i])
                                        : std::numeric_limits<double>::infinity());
                }
                return m;
            };
            const double len = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
            if (!(len > 0.0)) continue;
            Geometry g{};
            for (int d = 0; d < 3; ++d) g.centre[d] = dir[d] / len;
            g.radius = 0.0;
            for (const int32_t v : members[k])
                g.radius = std::max(g.radius, angle(g.centre, &sphere[3 * v]));
            g.edge = std::exp(log_sum / static_cast<double>(edges));
            // Just inside the kernel of the map's polyhedron along c: no triangle flips.
            const double limit = max_shift(sphere, triangles, g.centre);
            double a = std::min(
                shift(g, report.uniform_edge_length, c.sizes[k], n, options.fair_share),
                1.0 - 1.1 * (1.0 - limit));
            // Rejected (flips, or the cluster's smallest ratio does not rise): a smaller |v|
            // (1 − a tenfold).
            bool found = false;
            int64_t found_flips = flips;
            for (int attempt = 0; attempt < 6 && a > 0.0;
                 ++attempt, a = std::max(0.0, 1.0 - 10.0 * (1.0 - a))) {
                trial = sphere;
                const double v[3] = {a * g.centre[0], a * g.centre[1], a * g.centre[2]};
                transform_sphere(trial, v);
                const int64_t f = count_flips(trial, triangles);
                if (f <= flips && own_min(trial) > cluster_min[k]) {
                    best.swap(trial);
                    found_flips = f;
                    found = true;
                    break;
                }
                ++report.rejected;
            }
            if (!found) continue;
            sphere.swap(best);
            flips = found_flips;
            ratio = ratios(sphere);
            current_min = min_of(ratio);
            ++report.transforms;
            ++accepted;
        }
        const double previous_best = kept_min;
        if (current_min > kept_min) {
            kept = sphere;
            kept_min = current_min;
            kept_flips = flips;
        }
        if (accepted == 0) break;
        // Stopping rule: `patience` rounds in a row that raised the best global min ratio by
        // less than min_gain (a round may lower it: one cluster's T_v shrinks the far side).
        stalled = kept_min >= options.min_gain * previous_best ? 0 : stalled + 1;
        if (stalled >= options.patience || round + 1 == options.max_rounds) {
            report.clusters_after = static_cast<int32_t>(
                detect_clusters(graph, sphere, report.cluster_edge_length, options.min_size)
                    .sizes.size());
            break;
        }
    }
    if (current_min < kept_min && kept_flips <= flips) sphere.swap(kept);
    const auto after = compute_map_metrics(vertices, triangles, sphere);
    report.flips_after = after.flips;
    report.area_ratio_min_after = after.area_ratio_min;
    report.area_ratio_max_after = after.area_ratio_max;
    return report;
}

}  // namespace voxsphere::stages
