#include "stages/poles.h"

#include <string>
#include <vector>

#include "engine/errors.h"

namespace voxsphere::stages {
namespace {

// BFS distances from `source`; returns the farthest vertex (smallest index on ties) and its
// distance. Throws if some vertex is unreachable.
std::pair<int32_t, int32_t> farthest_from(const engine::Adjacency& graph, int32_t source) {
    const int32_t n = graph.vertex_count();
    std::vector<int32_t> dist(static_cast<size_t>(n), -1);
    std::vector<int32_t> queue;
    queue.reserve(static_cast<size_t>(n));
    dist[source] = 0;
    queue.push_back(source);
    for (size_t head = 0; head < queue.size(); ++head) {
        const int32_t v = queue[head];
        for (const int32_t u : graph.of(v)) {
            if (u < 0 || u >= n)
                throw engine::InvalidInput("poles: neighbour " + std::to_string(u) +
                                           " of vertex " + std::to_string(v) + " out of range");
            if (dist[u] >= 0) continue;
            dist[u] = dist[v] + 1;
            queue.push_back(u);
        }
    }
    if (queue.size() != static_cast<size_t>(n))
        throw engine::InvalidInput("poles: graph is disconnected (" +
                                   std::to_string(n - static_cast<int32_t>(queue.size())) +
                                   " vertices unreachable from vertex " +
                                   std::to_string(source) + ")");
    int32_t best = source;
    for (int32_t v = 0; v < n; ++v)
        if (dist[v] > dist[best] || (dist[v] == dist[best] && v < best)) best = v;
    return {best, dist[best]};
}

}  // namespace

Poles find_poles(const engine::Adjacency& graph, int32_t start) {
    const int32_t n = graph.vertex_count();
    if (n < 2)
        throw engine::InvalidInput("poles: graph has " + std::to_string(n) +
                                   " vertices, need at least 2");
    if (start < 0 || start >= n)
        throw engine::InvalidInput("poles: start vertex " + std::to_string(start) +
                                   " out of range");
    Poles poles;
    poles.north = farthest_from(graph, start).first;
    const auto [south, distance] = farthest_from(graph, poles.north);
    poles.south = south;
    poles.graph_distance = distance;
    return poles;
}

}  // namespace voxsphere::stages
