#include "stages/poles.h"

#include <algorithm>
#include <string>
#include <vector>

#include "engine/errors.h"
#include "engine/graph_util.h"

namespace voxsphere::stages {
namespace {

// BFS distances from `source`; returns the farthest vertex (smallest index on ties) and its
// distance. Throws if some vertex is unreachable.
std::pair<int32_t, int32_t> farthest_from(const engine::Adjacency& graph, int32_t source) {
    const int32_t n = graph.vertex_count();
    const auto dist = engine::graph_distance(graph, source, "poles");
    const auto unreachable = std::count(dist.begin(), dist.end(), -1);
    if (unreachable > 0)
        throw engine::InvalidInput("poles: graph is disconnected (" +
                                   std::to_string(unreachable) +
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
