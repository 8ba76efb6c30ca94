#include "stages/poles.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "tests/test_meshes.h"

namespace voxsphere::stages {
namespace {

engine::Adjacency path_graph(int32_t n) {
    engine::Adjacency g;
    g.offsets.push_back(0);
    for (int32_t v = 0; v < n; ++v) {
        if (v > 0) g.neighbors.push_back(v - 1);
        if (v + 1 < n) g.neighbors.push_back(v + 1);
        g.offsets.push_back(static_cast<int32_t>(g.neighbors.size()));
    }
    return g;
}

TEST(PolesTest, capsule_poles_are_the_apexes) {
    const int32_t rings = 25, segments = 10;
    const auto mesh = test::capsule(rings, segments);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    for (const int32_t start : {0, 1, 2, 2 + 12 * segments + 3, mesh.vertex_count() - 1}) {
        const Poles p = find_poles(g, start);
        EXPECT_EQ(std::min(p.north, p.south), 0) << "start " << start;
        EXPECT_EQ(std::max(p.north, p.south), 1) << "start " << start;
        EXPECT_EQ(p.graph_distance, rings + 1);
    }
    // From the bottom apex the farthest vertex is the top apex, and back.
    const Poles p = find_poles(g, 0);
    EXPECT_EQ(p.north, 1);
    EXPECT_EQ(p.south, 0);
}

TEST(PolesTest, path_exact_distance_and_ties) {
    const auto g = path_graph(9);
    // From the middle both ends are at distance 4: the smaller index wins.
    Poles p = find_poles(g, 4);
    EXPECT_EQ(p.north, 0);
    EXPECT_EQ(p.south, 8);
    EXPECT_EQ(p.graph_distance, 8);
    p = find_poles(g, 2);
    EXPECT_EQ(p.north, 8);
    EXPECT_EQ(p.south, 0);
    EXPECT_EQ(p.graph_distance, 8);
}

TEST(PolesTest, icosphere_poles_are_antipodal) {
    const auto mesh = test::icosphere(3);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    const Poles p = find_poles(g, 0);
    const double* a = &mesh.vertices[3 * static_cast<size_t>(p.north)];
    const double* b = &mesh.vertices[3 * static_cast<size_t>(p.south)];
    EXPECT_LT(a[0] * b[0] + a[1] * b[1] + a[2] * b[2], -0.95);
    // Vertex 0 (+z) to its antipode 11 (−z): 3 icosahedron edges of 8 segments each.
    EXPECT_EQ(p.graph_distance, 24);
}

TEST(PolesTest, invalid_graphs_throw) {
    EXPECT_THROW((void)find_poles(path_graph(1)), engine::InvalidInput);
    EXPECT_THROW((void)find_poles(path_graph(4), 4), engine::InvalidInput);
    engine::Adjacency two;  // two isolated vertices
    two.offsets = {0, 0, 0};
    EXPECT_THROW((void)find_poles(two), engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
