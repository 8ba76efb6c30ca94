#include "engine/graph_util.h"

#include <algorithm>
#include <limits>
#include <string>

#include "engine/errors.h"

namespace voxsphere::engine {

Adjacency adjacency_from_triangles(std::span<const int32_t> triangles, int32_t vertex_count) {
    const auto nt = static_cast<int64_t>(triangles.size() / 3);
    // Per vertex, the corners it appears in; each corner gives the directed pair (next, prev),
    // i.e. the fan triangle (v, next, prev) sweeps counter-clockwise from next to prev.
    std::vector<int32_t> count(static_cast<size_t>(vertex_count) + 1, 0);
    for (int64_t i = 0; i < nt * 3; ++i) {
        const int32_t v = triangles[i];
        if (v < 0 || v >= vertex_count)
            throw InvalidInput("triangle index " + std::to_string(v) + " out of range");
        ++count[static_cast<size_t>(v) + 1];
    }
    for (int32_t v = 0; v < vertex_count; ++v) count[v + 1] += count[v];
    std::vector<int32_t> next(static_cast<size_t>(nt) * 3), prev(next.size());
    std::vector<int32_t> fill(count.begin(), count.end() - 1);
    for (int64_t t = 0; t < nt; ++t) {
        for (int k = 0; k < 3; ++k) {
            const int32_t v = triangles[t * 3 + k];
            const int32_t pos = fill[v]++;
            next[pos] = triangles[t * 3 + (k + 1) % 3];
            prev[pos] = triangles[t * 3 + (k + 2) % 3];
        }
    }
    Adjacency adj;
    adj.offsets = count;
    adj.neighbors.resize(static_cast<size_t>(count.back()));
    for (int32_t v = 0; v < vertex_count; ++v) {
        const int32_t b = count[v], e = count[v + 1];
        const int32_t deg = e - b;
        if (deg == 0) continue;
        // Walk the fan: after the corner (next=a, prev=b) comes the corner whose next is b.
        int32_t current = b;
        for (int32_t k = 0; k < deg; ++k) {
            adj.neighbors[b + k] = next[current];
            const int32_t want = prev[current];
            int32_t found = -1;
            for (int32_t j = b; j < e; ++j) {
                if (next[j] == want) {
                    if (found >= 0) {
                        throw TopologyError("vertex " + std::to_string(v) +
                                            " is not a manifold vertex (edge to " +
                                            std::to_string(want) + " used twice)");
                    }
                    found = j;
                }
            }
            if (found < 0)
                throw TopologyError("vertex " + std::to_string(v) +
                                    " is on a boundary or non-orientable edge");
            current = found;
            if (current == b && k + 1 < deg)
                throw TopologyError("vertex " + std::to_string(v) +
                                    " has more than one triangle fan (non-manifold vertex)");
        }
        if (current != b)
            throw TopologyError("vertex " + std::to_string(v) + " fan does not close");
    }
    return adj;
}

TriangleAdjacency triangle_adjacency(std::span<const int32_t> triangles, int32_t vertex_count) {
    if (triangles.size() > static_cast<size_t>(std::numeric_limits<int32_t>::max()))
        throw InvalidInput("triangle_adjacency: " + std::to_string(triangles.size() / 3) +
                           " triangles do not fit in int32_t slots");
    const auto nf = static_cast<int32_t>(triangles.size() / 3);
    triangles = triangles.first(3 * static_cast<size_t>(nf));
    TriangleAdjacency adj;
    adj.start.assign(static_cast<size_t>(vertex_count) + 1, 0);
    for (const int32_t v : triangles) {
        if (v < 0 || v >= vertex_count)
            throw InvalidInput("triangle_adjacency: vertex index " + std::to_string(v) +
                               " out of range");
        ++adj.start[static_cast<size_t>(v) + 1];
    }
    for (size_t v = 0; v < static_cast<size_t>(vertex_count); ++v)
        adj.start[v + 1] += adj.start[v];
    adj.fan.resize(static_cast<size_t>(adj.start.back()));
    std::vector<int32_t> fill(adj.start.begin(), adj.start.end() - 1);
    for (int32_t t = 0; t < nf; ++t)
        for (int k = 0; k < 3; ++k) adj.fan[fill[triangles[3 * t + k]]++] = t;
    // The twin b → a of the edge a → b is in one of b's triangles.
    adj.across.assign(static_cast<size_t>(nf) * 3, -1);
    for (int32_t t = 0; t < nf; ++t)
        for (int k = 0; k < 3; ++k) {
            const int32_t a = triangles[3 * t + k], b = triangles[3 * t + (k + 1) % 3];
            int32_t& out = adj.across[3 * static_cast<size_t>(t) + k];
            for (int32_t s = adj.start[b]; s < adj.start[b + 1] && out < 0; ++s) {
                const int32_t o = adj.fan[s];
                for (int j = 0; j < 3; ++j)
                    if (triangles[3 * o + j] == b && triangles[3 * o + (j + 1) % 3] == a) {
                        out = o;
                        break;
                    }
            }
        }
    return adj;
}

Adjacency edge_adjacency_from_ring(const Adjacency& ring, std::span<const uint8_t> ring_edge) {
    Adjacency adj;
    const int32_t n = ring.vertex_count();
    adj.offsets.assign(1, 0);
    adj.neighbors.reserve(ring.neighbors.size() / 2 + 1);
    for (int32_t v = 0; v < n; ++v) {
        for (int32_t k = ring.offsets[v]; k < ring.offsets[v + 1]; ++k) {
            const bool edge = ring_edge.empty() ? (k - ring.offsets[v]) % 2 == 0 : ring_edge[k] != 0;
            if (edge) adj.neighbors.push_back(ring.neighbors[k]);
        }
        adj.offsets.push_back(static_cast<int32_t>(adj.neighbors.size()));
    }
    return adj;
}

std::vector<int32_t> graph_distance(const Adjacency& graph, int32_t source, const char* what) {
    const int32_t n = graph.vertex_count();
    if (source < 0 || source >= n)
        throw InvalidInput(std::string(what) + ": source " + std::to_string(source) +
                           " out of range");
    std::vector<int32_t> dist(static_cast<size_t>(n), -1);
    std::vector<int32_t> queue;
    queue.reserve(static_cast<size_t>(n));
    dist[source] = 0;
    queue.push_back(source);
    for (size_t head = 0; head < queue.size(); ++head) {
        const int32_t v = queue[head];
        for (const int32_t u : graph.of(v)) {
            if (u < 0 || u >= n)
                throw InvalidInput(std::string(what) + ": neighbour " + std::to_string(u) +
                                   " of vertex " + std::to_string(v) + " out of range");
            if (dist[u] >= 0) continue;
            dist[u] = dist[v] + 1;
            queue.push_back(u);
        }
    }
    return dist;
}

}  // namespace voxsphere::engine
