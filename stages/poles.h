#pragma once
#include <cstdint>

#include "engine/mesh.h"

namespace voxsphere::stages {

struct Poles {
    int32_t north = -1;
    int32_t south = -1;
    int32_t graph_distance = 0;  ///< edges on a shortest path north → south
};

/// North and south poles far apart in graph distance (thesis §2.2.2): BFS from `start`, north =
/// a farthest vertex from it, south = a farthest vertex from north (ties: smallest index).
/// \throws engine::InvalidInput if the graph has fewer than 2 vertices or is disconnected.
[[nodiscard]] Poles find_poles(const engine::Adjacency& graph, int32_t start = 0);

}  // namespace voxsphere::stages
