// engine::triangle_adjacency on small meshes built by hand: the triangle across each directed
// edge against a brute-force search, the involution on directed edges, −1 where the other side
// is missing (a removed triangle) or oriented the other way (a reversed triangle).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "engine/errors.h"
#include "engine/graph_util.h"

namespace voxsphere {
namespace {

/// The octahedron on ±x (0, 1), ±y (2, 3), ±z (4, 5), counter-clockwise seen from outside.
std::vector<int32_t> octahedron() {
    std::vector<int32_t> tri;
    for (int sx = 0; sx < 2; ++sx)
        for (int sy = 0; sy < 2; ++sy)
            for (int sz = 0; sz < 2; ++sz) {
                const int32_t x = sx, y = 2 + sy, z = 4 + sz;
                // (x, y, z) is outward in the octant (+, +, +); each minus sign reverses it.
                if ((sx + sy + sz) % 2 == 0) tri.insert(tri.end(), {x, y, z});
                else tri.insert(tri.end(), {x, z, y});
            }
    return tri;
}

std::vector<int32_t> tetrahedron() { return {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3}; }

/// The slot (3o + j) of triangle o holding the directed edge a → b, or −1.
int32_t slot_of(const std::vector<int32_t>& tri, int32_t o, int32_t a, int32_t b) {
    for (int j = 0; j < 3; ++j)
        if (tri[3 * o + j] == a && tri[3 * o + (j + 1) % 3] == b) return 3 * o + j;
    return -1;
}

/// Brute force: the one triangle other than t holding b → a (−1 if none; fails if several).
int32_t twin_by_search(const std::vector<int32_t>& tri, int32_t t, int32_t a, int32_t b) {
    int32_t found = -1;
    for (int32_t o = 0; o < static_cast<int32_t>(tri.size() / 3); ++o)
        if (o != t && slot_of(tri, o, b, a) >= 0) {
            EXPECT_EQ(found, -1) << "edge " << b << "→" << a << " in two triangles";
            found = o;
        }
    return found;
}

/// Checks `adj` on `tri` (#V = vertex_count): the fans, each across entry against the search,
/// and across ∘ across = identity on the directed edges that have a twin. Returns the slots
/// whose across is −1.
std::vector<int32_t> check(const std::vector<int32_t>& tri, int32_t vertex_count) {
    const engine::TriangleAdjacency adj = engine::triangle_adjacency(tri, vertex_count);
    const auto nf = static_cast<int32_t>(tri.size() / 3);
    EXPECT_EQ(adj.start.size(), static_cast<size_t>(vertex_count) + 1);
    EXPECT_EQ(adj.fan.size(), tri.size());
    EXPECT_EQ(adj.across.size(), tri.size());
    for (int32_t v = 0; v < vertex_count; ++v) {
        std::vector<int32_t> expected;
        for (int32_t t = 0; t < nf; ++t)
            if (tri[3 * t] == v || tri[3 * t + 1] == v || tri[3 * t + 2] == v)
                expected.push_back(t);
        const std::vector<int32_t> fan(adj.fan.begin() + adj.start[v],
                                       adj.fan.begin() + adj.start[v + 1]);
        EXPECT_EQ(fan, expected) << "vertex " << v;
    }
    std::vector<int32_t> open;
    for (int32_t t = 0; t < nf; ++t)
        for (int k = 0; k < 3; ++k) {
            const int32_t a = tri[3 * t + k], b = tri[3 * t + (k + 1) % 3];
            const int32_t o = adj.across[3 * t + k];
            EXPECT_EQ(o, twin_by_search(tri, t, a, b)) << "triangle " << t << " edge " << k;
            if (o < 0) {
                open.push_back(3 * t + k);
                continue;
            }
            const int32_t back = slot_of(tri, o, b, a);
            EXPECT_GE(back, 0) << "triangle " << o << " does not hold " << b << "→" << a;
            if (back >= 0) {
                EXPECT_EQ(adj.across[back], t) << "not an involution at slot " << 3 * t + k;
            }
        }
    return open;
}

TEST(GraphUtilTest, triangle_adjacency_of_closed_meshes) {
    for (const auto& [tri, nv] : {std::pair{octahedron(), 6}, std::pair{tetrahedron(), 4}}) {
        const std::vector<int32_t> open = check(tri, nv);
        EXPECT_TRUE(open.empty()) << open.size() << " edges without a twin on a closed mesh";
    }
}

TEST(GraphUtilTest, triangle_adjacency_is_minus_one_on_the_boundary) {
    const std::vector<int32_t> full = octahedron();
    for (int32_t removed = 0; removed < 8; ++removed) {
        std::vector<int32_t> tri = full;
        tri.erase(tri.begin() + 3 * removed, tri.begin() + 3 * removed + 3);
        // The boundary: the twins b → a of the removed triangle's edges a → b.
        std::vector<int32_t> boundary;
        for (int k = 0; k < 3; ++k) {
            const int32_t a = full[3 * removed + k], b = full[3 * removed + (k + 1) % 3];
            for (int32_t o = 0; o < 7; ++o)
                if (const int32_t s = slot_of(tri, o, b, a); s >= 0) boundary.push_back(s);
        }
        std::sort(boundary.begin(), boundary.end());
        ASSERT_EQ(boundary.size(), 3u);
        EXPECT_EQ(check(tri, 6), boundary) << "triangle " << removed << " removed";
    }
}

TEST(GraphUtilTest, triangle_adjacency_is_minus_one_across_a_reversed_triangle) {
    std::vector<int32_t> tri = octahedron();
    std::swap(tri[3 * 5 + 1], tri[3 * 5 + 2]);
    // Its three edges and their three neighbours' edges to it have no opposite twin.
    const std::vector<int32_t> open = check(tri, 6);
    EXPECT_EQ(open.size(), 6u);
    EXPECT_EQ(std::count_if(open.begin(), open.end(), [](int32_t s) { return s / 3 == 5; }), 3);
}

TEST(GraphUtilTest, triangle_adjacency_rejects_out_of_range_vertices) {
    const std::vector<int32_t> tri = {0, 1, 2, 0, 2, 3};
    EXPECT_THROW((void)engine::triangle_adjacency(tri, 3), engine::InvalidInput);
    const std::vector<int32_t> negative = {0, 1, -1};
    EXPECT_THROW((void)engine::triangle_adjacency(negative, 3), engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere
