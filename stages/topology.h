#pragma once
/// `topology` (thesis §1, §2.2.1): the surface must be a closed, connected, orientable
/// 2-manifold with V − E + F = 2 before it can be mapped to the sphere.
#include <cstdint>
#include <span>

#include "engine/mesh.h"

namespace voxsphere::stages {

struct TopologyReport {
    int64_t vertices = 0, edges = 0, faces = 0;
    int64_t euler = 0;        ///< V − E + F
    int64_t components = 0;   ///< connected components of the triangle graph
    int64_t boundary_edges = 0, nonmanifold_edges = 0, misoriented_edges = 0;
    int64_t nonmanifold_vertices = 0;
    [[nodiscard]] bool is_sphere() const {
        return components == 1 && boundary_edges == 0 && nonmanifold_edges == 0 &&
               misoriented_edges == 0 && nonmanifold_vertices == 0 && euler == 2;
    }
};

/// Counts everything needed to decide whether `triangles` (#F×3) over `vertex_count` vertices
/// form a topological sphere: each undirected edge in exactly two triangles with opposite
/// directions, each vertex with one closed fan, one component, Euler characteristic 2.
[[nodiscard]] TopologyReport analyze_topology(std::span<const int32_t> triangles,
                                              int32_t vertex_count);

/// analyze_topology and throw if the surface is not a sphere.
/// \throws engine::TopologyError with the first reason found, e.g.
///         "not genus 0: Euler characteristic −2 (genus 2)".
TopologyReport check_sphere_topology(std::span<const int32_t> triangles, int32_t vertex_count);

}  // namespace voxsphere::stages
