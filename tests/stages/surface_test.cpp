#include "stages/surface.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/metrics.h"
#include "stages/topology.h"
#include "tests/helpers.h"

using namespace voxsphere;
using voxsphere::testing::mask_of;

namespace {

double distance(const engine::Surface& s, int32_t a, int32_t b) {
    double d = 0;
    for (int k = 0; k < 3; ++k) {
        const double t = s.vertices[3 * a + k] - s.vertices[3 * b + k];
        d += t * t;
    }
    return std::sqrt(d);
}

// Every ring is edge, diagonal, edge, …; consecutive (edge, diagonal, edge) with the vertex form
// one of the surface's quads in its counter-clockwise order.
void expect_rings_consistent(const engine::Surface& s, double edge_length = 1.0) {
    std::set<std::array<int32_t, 4>> quads;
    for (int32_t q = 0; q < s.quad_count(); ++q) {
        std::array<int32_t, 4> c{s.quads[4 * q], s.quads[4 * q + 1], s.quads[4 * q + 2],
                                 s.quads[4 * q + 3]};
        for (int r = 0; r < 4; ++r) {
            quads.insert(c);
            std::rotate(c.begin(), c.begin() + 1, c.end());
        }
    }
    for (int32_t v = 0; v < s.vertex_count(); ++v) {
        const auto ring = s.ring.of(v);
        ASSERT_EQ(ring.size() % 2, 0u);
        ASSERT_GE(ring.size(), 6u);
        for (size_t k = 0; k < ring.size(); k += 2) {
            EXPECT_NEAR(distance(s, v, ring[k]), edge_length, 1e-12);
            EXPECT_NEAR(distance(s, v, ring[k + 1]), edge_length * std::sqrt(2.0), 1e-12);
            const std::array<int32_t, 4> quad{v, ring[k], ring[k + 1],
                                              ring[(k + 2) % ring.size()]};
            EXPECT_TRUE(quads.count(quad)) << "vertex " << v << " ring entry " << k;
        }
    }
}

double voxel_count(const engine::VoxelMask& m) {
    return static_cast<double>(std::count(m.data.begin(), m.data.end(), 1));
}

}  // namespace

TEST(SurfaceTest, one_voxel_is_a_cube) {
    const auto s = stages::build_surface(mask_of({3, 3, 3}, {{1, 1, 1}}));
    EXPECT_EQ(s.vertex_count(), 8);
    EXPECT_EQ(s.quad_count(), 6);
    EXPECT_EQ(s.triangle_count(), 12);
    const auto topo = stages::check_sphere_topology(s.triangles, s.vertex_count());
    EXPECT_EQ(topo.euler, 2);
    EXPECT_EQ(topo.edges, 18);
    for (int32_t v = 0; v < 8; ++v) EXPECT_EQ(s.ring.degree(v), 6);
    expect_rings_consistent(s);
    EXPECT_NEAR(stages::mesh_volume(s.vertices, s.triangles), 1.0, 1e-12);
}

TEST(SurfaceTest, two_voxels_of_fig_2_2) {
    const auto s = stages::build_surface(mask_of({4, 3, 3}, {{1, 1, 1}, {2, 1, 1}}));
    EXPECT_EQ(s.vertex_count(), 12);
    EXPECT_EQ(s.quad_count(), 10);
    EXPECT_EQ(stages::check_sphere_topology(s.triangles, s.vertex_count()).euler, 2);
    // The four vertices on the shared face's rim have 8 ring neighbours, 4 of them edge
    // neighbours (vertex 2 of Fig. 2.2); the eight outer corners have 6 and 3.
    int eight = 0, six = 0;
    for (int32_t v = 0; v < s.vertex_count(); ++v) {
        if (s.ring.degree(v) == 8) ++eight;
        if (s.ring.degree(v) == 6) ++six;
    }
    EXPECT_EQ(eight, 4);
    EXPECT_EQ(six, 8);
    const auto edges = engine::edge_adjacency_from_ring(s.ring);
    for (int32_t v = 0; v < s.vertex_count(); ++v)
        EXPECT_EQ(edges.degree(v), s.ring.degree(v) / 2);
    expect_rings_consistent(s);
    EXPECT_NEAR(stages::mesh_volume(s.vertices, s.triangles), 2.0, 1e-12);
}

TEST(SurfaceTest, phantoms_are_spheres_enclosing_their_voxels) {
    for (const auto& phantom : engine::demo_phantoms()) {
        SCOPED_TRACE(phantom.id);
        const auto ex = stages::extract_object(phantom.image, 0);
        EXPECT_EQ(ex.report.components, 1);
        EXPECT_EQ(ex.report.filled_voxels, 0);
        const auto s = stages::build_surface(ex.mask);
        EXPECT_EQ(s.split_vertices, 0);
        const auto topo = stages::check_sphere_topology(s.triangles, s.vertex_count());
        EXPECT_EQ(topo.euler, 2);
        EXPECT_EQ(topo.faces, 2 * s.quad_count());
        expect_rings_consistent(s);
        // The voxel-face surface encloses exactly the voxels, outward oriented.
        EXPECT_NEAR(stages::mesh_volume(s.vertices, s.triangles), voxel_count(ex.mask), 1e-6);
        // Ring adjacency (edges) and triangle adjacency agree on the edge neighbours.
        const auto tri = engine::adjacency_from_triangles(s.triangles, s.vertex_count());
        const auto edges = engine::edge_adjacency_from_ring(s.ring);
        for (int32_t v = 0; v < s.vertex_count(); ++v) {
            std::set<int32_t> t(tri.of(v).begin(), tri.of(v).end());
            for (int32_t e : edges.of(v)) EXPECT_TRUE(t.count(e));
        }
    }
}

TEST(SurfaceTest, anisotropic_mirrored_frame_stays_outward) {
    auto mask = voxsphere::testing::mask_from({8, 7, 6}, [](auto x, auto y, auto z) {
        return x >= 1 && x <= 6 && y >= 1 && y <= 5 && z >= 1 && z <= 4 && !(x > 4 && y > 3);
    });
    mask.frame.spacing = {0.5, 1.5, 2.0};
    mask.frame.direction = {1, 0, 0, 0, 1, 0, 0, 0, -1};   // mirrored: determinant −1
    ASSERT_LT(mask.frame.direction_determinant(), 0.0);
    for (auto diagonal : {stages::Diagonal::parallel, stages::Diagonal::alternate}) {
        stages::SurfaceOptions o;
        o.diagonal = diagonal;
        const auto s = stages::build_surface(mask, o);
        stages::check_sphere_topology(s.triangles, s.vertex_count());
        EXPECT_NEAR(stages::mesh_volume(s.vertices, s.triangles), voxel_count(mask) * 1.5,
                    1e-9);
        // Rings are counter-clockwise around the outward normal in physical space: each
        // (v, ring[k], ring[k+2]) turn has a positive component along the quad's normal,
        // i.e. agrees with the triangles' orientation.
        const auto tri = engine::adjacency_from_triangles(s.triangles, s.vertex_count());
        for (int32_t v = 0; v < s.vertex_count(); ++v) {
            const auto ring = s.ring.of(v);
            const auto t = tri.of(v);
            // The triangle fan's cyclic order must be a sub-sequence of the ring's order.
            std::vector<int32_t> in_ring;
            for (int32_t n : ring)
                if (std::find(t.begin(), t.end(), n) != t.end()) in_ring.push_back(n);
            ASSERT_EQ(in_ring.size(), t.size());
            const auto start = std::find(in_ring.begin(), in_ring.end(), t[0]);
            std::rotate(in_ring.begin(), start, in_ring.end());
            EXPECT_TRUE(std::equal(in_ring.begin(), in_ring.end(), t.begin())) << "vertex " << v;
        }
    }
}

TEST(SurfaceTest, edge_contact_splits_under_6_and_bridges_under_26) {
    const auto mask = mask_of({4, 4, 3}, {{1, 1, 1}, {2, 2, 1}});
    stages::SurfaceOptions six;
    const auto s6 = stages::build_surface(mask, six);
    EXPECT_EQ(s6.vertex_count(), 16);  // two cubes, the shared edge's 2 corners split
    EXPECT_EQ(s6.split_vertices, 2);
    EXPECT_EQ(stages::analyze_topology(s6.triangles, s6.vertex_count()).components, 2);
    EXPECT_THROW(stages::check_sphere_topology(s6.triangles, s6.vertex_count()),
                 engine::TopologyError);

    // Under 26 the faces are paired across the edge (the voxels are joined): the edge's ends are
    // not split, so two sheets would share the edge; one of them gets a midpoint vertex.
    stages::SurfaceOptions o26;
    o26.connectivity = 26;
    const auto s26 = stages::build_surface(mask, o26);
    EXPECT_EQ(s26.vertex_count(), 15);
    EXPECT_EQ(s26.split_vertices, 0);
    EXPECT_EQ(s26.midpoint_vertices, 1);
    EXPECT_EQ(s26.triangle_count(), 26);  // 12 quads: 10 as two triangles, 2 pentagons as three
    const auto topo = stages::check_sphere_topology(s26.triangles, s26.vertex_count());
    EXPECT_EQ(topo.euler, 2);
    EXPECT_NEAR(stages::mesh_volume(s26.vertices, s26.triangles), 2.0, 1e-12);
    // The rings agree with the triangle fans, and the midpoint has the two edge ends as edge
    // neighbours.
    const auto tri = engine::adjacency_from_triangles(s26.triangles, s26.vertex_count());
    const auto edges = engine::edge_adjacency_from_ring(s26.ring, s26.ring_edge);
    for (int32_t v = 0; v < s26.vertex_count(); ++v) {
        std::set<int32_t> t(tri.of(v).begin(), tri.of(v).end());
        for (int32_t e : edges.of(v)) EXPECT_TRUE(t.count(e)) << v << " " << e;
        const auto r = s26.ring.of(v);
        for (int32_t n : t) EXPECT_NE(std::find(r.begin(), r.end(), n), r.end()) << v << " " << n;
    }
    EXPECT_EQ(edges.degree(14), 2);
    const auto fan = tri.of(14);
    EXPECT_EQ(fan.size(), 6u);
}

TEST(SurfaceTest, corner_contact_splits_under_6_and_fails_under_26) {
    const auto mask = mask_of({4, 4, 4}, {{1, 1, 1}, {2, 2, 2}});
    const auto s6 = stages::build_surface(mask);
    EXPECT_EQ(s6.vertex_count(), 16);
    EXPECT_EQ(s6.split_vertices, 1);
    stages::SurfaceOptions o26;
    o26.connectivity = 26;
    try {
        (void)stages::build_surface(mask, o26);
        FAIL() << "expected a TopologyError";
    } catch (const engine::TopologyError& e) {
        EXPECT_NE(std::string(e.what()).find("only at a corner"), std::string::npos) << e.what();
    }
}

TEST(SurfaceTest, background_corner_contact_is_a_tunnel_under_6) {
    // A 4³ block with two interior voxels removed that meet only at a corner: under 6 the
    // background is 26-connected through that corner (fails), under 26 it splits cleanly.
    auto mask = voxsphere::testing::mask_from({6, 6, 6}, [](auto x, auto y, auto z) {
        const bool block = x >= 1 && x <= 4 && y >= 1 && y <= 4 && z >= 1 && z <= 4;
        const bool hole = (x == 2 && y == 2 && z == 2) || (x == 3 && y == 3 && z == 3);
        return block && !hole;
    });
    try {
        (void)stages::build_surface(mask);
        FAIL() << "expected a TopologyError";
    } catch (const engine::TopologyError& e) {
        EXPECT_NE(std::string(e.what()).find("background voxels meet only at a corner"),
                  std::string::npos)
            << e.what();
    }
    stages::SurfaceOptions o26;
    o26.connectivity = 26;
    const auto s = stages::build_surface(mask, o26);
    EXPECT_EQ(s.split_vertices, 1);
    EXPECT_EQ(stages::analyze_topology(s.triangles, s.vertex_count()).components, 3);
}

TEST(SurfaceTest, handle_is_genus_one) {
    // A square ring of voxels: genus 1, Euler characteristic 0.
    auto mask = voxsphere::testing::mask_from({7, 7, 3}, [](auto x, auto y, auto z) {
        return z == 1 && x >= 1 && x <= 5 && y >= 1 && y <= 5 && !(x >= 2 && x <= 4 && y >= 2 && y <= 4);
    });
    const auto s = stages::build_surface(mask);
    const auto topo = stages::analyze_topology(s.triangles, s.vertex_count());
    EXPECT_EQ(topo.euler, 0);
    try {
        stages::check_sphere_topology(s.triangles, s.vertex_count());
        FAIL();
    } catch (const engine::TopologyError& e) {
        EXPECT_NE(std::string(e.what()).find("genus 1"), std::string::npos) << e.what();
    }
}

TEST(SurfaceTest, vertex_limit_is_enforced) {
    stages::SurfaceOptions o;
    o.max_vertices = 10;
    EXPECT_THROW((void)stages::build_surface(mask_of({4, 3, 3}, {{1, 1, 1}, {2, 1, 1}}), o),
                 engine::InvalidInput);
}

// The (6,26) Euler number of the voxel-centre complex: voxels − face-adjacent pairs + full 2×2
// squares − full 2×2×2 cubes (STATS.tsv's chi6); the surface of a connected object without
// cavities has Euler characteristic 2·chi6.
int64_t chi6(const engine::VoxelMask& m) {
    const auto& s = m.frame.size;
    auto at = [&](int64_t x, int64_t y, int64_t z) {
        return x >= 0 && y >= 0 && z >= 0 && x < s[0] && y < s[1] && z < s[2] &&
               m.data[m.frame.linear(x, y, z)] != 0;
    };
    int64_t v = 0, e = 0, f = 0, c = 0;
    for (int64_t z = 0; z < s[2]; ++z)
        for (int64_t y = 0; y < s[1]; ++y)
            for (int64_t x = 0; x < s[0]; ++x) {
                if (!at(x, y, z)) continue;
                ++v;
                e += at(x + 1, y, z) + at(x, y + 1, z) + at(x, y, z + 1);
                f += (at(x + 1, y, z) && at(x, y + 1, z) && at(x + 1, y + 1, z)) +
                     (at(x + 1, y, z) && at(x, y, z + 1) && at(x + 1, y, z + 1)) +
                     (at(x, y + 1, z) && at(x, y, z + 1) && at(x, y + 1, z + 1));
                c += at(x + 1, y, z) && at(x, y + 1, z) && at(x, y, z + 1) &&
                     at(x + 1, y + 1, z) && at(x + 1, y, z + 1) && at(x, y + 1, z + 1) &&
                     at(x + 1, y + 1, z + 1);
            }
    return v - e + f - c;
}

TEST(SurfaceTest, edge_contact_joined_on_both_sides_gets_a_midpoint_under_6) {
    // Two voxels meeting along a z edge, joined through the layers below and above it: under 6
    // neither end of the edge is split, so one of the two sheets gets a midpoint vertex.
    const auto mask = mask_of({5, 5, 5}, {{1, 1, 2}, {2, 2, 2},              // the edge contact
                                          {1, 1, 1}, {2, 1, 1}, {2, 2, 1},   // below
                                          {1, 1, 3}, {2, 1, 3}, {2, 2, 3}});  // above
    const auto s = stages::build_surface(mask);
    EXPECT_EQ(s.midpoint_vertices, 1);
    const auto topo = stages::analyze_topology(s.triangles, s.vertex_count());
    EXPECT_EQ(topo.nonmanifold_edges, 0);
    EXPECT_EQ(topo.nonmanifold_vertices, 0);
    EXPECT_EQ(topo.components, 1);
    EXPECT_EQ(topo.euler, 2 * chi6(mask));
}

// Property over random objects: whenever the surface stage accepts an object, its surface is a
// closed manifold whose Euler characteristic is 2·chi6; every object it rejects has chi6 ≠ 1
// (no genus-0 object is refused), under 6-connectivity.
TEST(SurfaceTest, random_objects_match_the_voxel_euler_number) {
    std::mt19937 rng(12345);
    int accepted = 0, rejected = 0, with_midpoints = 0, with_splits = 0;
    for (int trial = 0; trial < 3000; ++trial) {
        const double density = 0.35 + 0.4 * std::uniform_real_distribution<double>(0, 1)(rng);
        auto image = engine::make_binary_image({8, 8, 8}, [&](auto x, auto y, auto z) {
            const bool inner = x >= 1 && y >= 1 && z >= 1 && x <= 6 && y <= 6 && z <= 6;
            return inner && std::uniform_real_distribution<double>(0, 1)(rng) < density;
        });
        if (stages::label_boxes(image).empty()) continue;
        const auto ex = stages::extract_object(image, 0);
        const int64_t expected = chi6(ex.mask);
        try {
            const auto s = stages::build_surface(ex.mask);
            const auto topo = stages::analyze_topology(s.triangles, s.vertex_count());
            ASSERT_EQ(topo.boundary_edges + topo.nonmanifold_edges + topo.misoriented_edges +
                          topo.nonmanifold_vertices,
                      0)
                << "trial " << trial;
            ASSERT_EQ(topo.components, 1) << "trial " << trial;
            ASSERT_EQ(topo.euler, 2 * expected) << "trial " << trial;
            ASSERT_NEAR(stages::mesh_volume(s.vertices, s.triangles),
                        static_cast<double>(ex.report.object_voxels), 1e-9);
            ++accepted;
            with_midpoints += s.midpoint_vertices > 0;
            with_splits += s.split_vertices > 0;
        } catch (const engine::TopologyError& e) {
            ASSERT_NE(expected, 1) << "trial " << trial << ": " << e.what();
            ++rejected;
        }
    }
    // The sample must exercise every branch.
    EXPECT_GT(accepted, 100);
    EXPECT_GT(rejected, 100);
    EXPECT_GT(with_midpoints, 10);
    EXPECT_GT(with_splits, 10);
}
