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

/// Triangles around each vertex and across each directed edge of an oriented triangle mesh.
struct TriangleAdjacency {
    /// #V+1 CSR offsets: the triangles with a corner at v are fan[start[v] .. start[v+1]).
    std::vector<int32_t> start;
    /// #F×3 triangle indices, each vertex's in increasing order.
    std::vector<int32_t> fan;
    /// #F×3: slot 3t + k holds the triangle on the other side of t's directed edge a → b
    /// (corner k → k+1), i.e. the first of b's triangles in `fan` with the edge b → a; −1 if
    /// none (a boundary edge, or one whose neighbour is oriented the other way).
    std::vector<int32_t> across;
};

/// The vertex → triangles CSR and the triangle across each directed edge (libigl's
/// `triangle_triangle_adjacency` TT, edge k = corners k, k+1, but matched only to the opposite
/// direction). The mesh need not be closed or manifold.
/// \param triangles #F×3, \param vertex_count #V.
/// \throws InvalidInput if a vertex index is out of range or #F×3 does not fit in int32_t.
[[nodiscard]] TriangleAdjacency triangle_adjacency(std::span<const int32_t> triangles,
                                                   int32_t vertex_count);

/// Edge-neighbour adjacency of a voxel surface from its rings: the entries flagged in
/// `ring_edge`, or every other entry starting with the first when `ring_edge` is empty.
[[nodiscard]] Adjacency edge_adjacency_from_ring(const Adjacency& ring,
                                                 std::span<const uint8_t> ring_edge = {});

}  // namespace voxsphere::engine
