#pragma once
/// Graph helpers shared by the stages (built from oriented triangles).
#include <cstdint>
#include <span>
#include <vector>

#include "engine/mesh.h"

namespace voxsphere::engine {

/// Vertex adjacency of a closed, oriented, manifold triangle mesh, each vertex's neighbours in
/// counter-clockwise order around the outward normal (the triangles' orientation).
/// \param triangles #F×3, \param vertex_count #V.
/// \throws TopologyError if a vertex's triangles do not form one closed fan.
[[nodiscard]] Adjacency adjacency_from_triangles(std::span<const int32_t> triangles,
                                                 int32_t vertex_count);

/// Breadth-first graph distance (edges) from `source` to every vertex (−1 if unreachable).
/// \throws InvalidInput naming `what` if `source` or a neighbour is out of range.
[[nodiscard]] std::vector<int32_t> graph_distance(const Adjacency& graph, int32_t source,
                                                  const char* what = "graph_distance");

/// Edge-neighbour adjacency of a voxel surface from its rings: the entries flagged in
/// `ring_edge`, or every other entry starting with the first when `ring_edge` is empty.
[[nodiscard]] Adjacency edge_adjacency_from_ring(const Adjacency& ring,
                                                 std::span<const uint8_t> ring_edge = {});

}  // namespace voxsphere::engine
