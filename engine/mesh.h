#pragma once
/// Surface meshes and graphs as flat arrays (libigl-style: V #V×3, F #F×3, CSR adjacency).
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::engine {

/// Compressed sparse rows: the neighbours of vertex v are
/// neighbors[offsets[v] .. offsets[v+1]). For a surface graph they are in counter-clockwise
/// order seen from outside (around the outward normal).
struct Adjacency {
    std::vector<int32_t> offsets;    ///< #V+1
    std::vector<int32_t> neighbors;  ///< offsets.back()

    [[nodiscard]] int32_t vertex_count() const {
        return offsets.empty() ? 0 : static_cast<int32_t>(offsets.size() - 1);
    }
    [[nodiscard]] int32_t degree(int32_t v) const { return offsets[v + 1] - offsets[v]; }
    [[nodiscard]] std::span<const int32_t> of(int32_t v) const {
        return {neighbors.data() + offsets[v], static_cast<size_t>(offsets[v + 1] - offsets[v])};
    }
};

/// The voxel-face surface of one object (thesis §2.2.1, Alg. 1).
struct Surface {
    std::vector<double> vertices;    ///< #V×3, physical coordinates (voxel corners)
    std::vector<int32_t> lattice;    ///< #V×3, corner index in the source image (voxel (i,j,k)
                                     ///< has corners i..i+1); split copies share a lattice point
    std::vector<int32_t> quads;      ///< #Q×4, counter-clockwise seen from outside
    std::vector<int32_t> triangles;  ///< #F×3 = 2#Q, counter-clockwise seen from outside
    /// Alg. 1 rings: per vertex, edge neighbours and face diagonals alternating, ccw from outside,
    /// starting with an edge neighbour (Fig. 2.2: {8,6,0,1,3,5,4,10}, edge neighbours {8,0,3,4}).
    /// Rings stay as above for voxel faces; faces that received a midpoint vertex (below)
    /// contribute all their corners after the vertex, so then `ring_edge` flags which entries
    /// are edge neighbours (empty when every ring alternates edge, diagonal).
    Adjacency ring;
    std::vector<uint8_t> ring_edge;
    /// Vertices added at the midpoint of an edge along which two object voxels meet under
    /// 26-connectivity (the edge would otherwise be shared by two sheets); numbered after the
    /// lattice vertices, carrying the lattice point of the edge's lower end.
    int64_t midpoint_vertices = 0;
    /// Vertices that were split because voxels meet only along an edge or at a corner
    /// (count of extra copies made, for the report).
    int64_t split_vertices = 0;

    [[nodiscard]] int32_t vertex_count() const {
        return static_cast<int32_t>(vertices.size() / 3);
    }
    [[nodiscard]] int32_t triangle_count() const {
        return static_cast<int32_t>(triangles.size() / 3);
    }
    [[nodiscard]] int32_t quad_count() const { return static_cast<int32_t>(quads.size() / 4); }
};

}  // namespace voxsphere::engine
