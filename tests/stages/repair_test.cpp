#include "stages/repair.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "engine/errors.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/surface.h"
#include "stages/topology.h"
#include "tests/helpers.h"

namespace voxsphere {
namespace {

using stages::RepairMode;
using testing::mask_from;

constexpr uint32_t bit(int dx, int dy, int dz) { return 1u << ((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1)); }

// A solid square ring in the plane z ∈ [z0, z1]: outer box [lo, hi]², hole [hlo, hhi]².
engine::VoxelMask ring(int64_t n, int64_t lo, int64_t hi, int64_t hlo, int64_t hhi, int64_t z0,
                       int64_t z1) {
    return mask_from({n, n, n}, [=](int64_t x, int64_t y, int64_t z) {
        const bool in = x >= lo && x <= hi && y >= lo && y <= hi && z >= z0 && z <= z1;
        const bool hole = x >= hlo && x <= hhi && y >= hlo && y <= hhi;
        return in && !hole;
    });
}

TEST(RepairTest, simple_points_basic_configurations) {
    for (const int32_t k : {6, 26}) {
        EXPECT_FALSE(stages::is_simple(0, k)) << k;              // isolated: a new component
        EXPECT_TRUE(stages::is_simple(bit(1, 0, 0), k)) << k;    // one face neighbour
        EXPECT_EQ(stages::euler_change(0, k), 1) << k;
        EXPECT_EQ(stages::euler_change(bit(1, 0, 0), k), 0) << k;
        // Two opposite face neighbours: the centre joins two components.
        EXPECT_FALSE(stages::is_simple(bit(1, 0, 0) | bit(-1, 0, 0), k)) << k;
        EXPECT_EQ(stages::euler_change(bit(1, 0, 0) | bit(-1, 0, 0), k), -1) << k;
        // All 26 neighbours: filling the centre closes a cavity.
        EXPECT_FALSE(stages::is_simple(~0u & ~bit(0, 0, 0), k)) << k;
        EXPECT_EQ(stages::euler_change(~0u & ~bit(0, 0, 0), k), -1) << k;
    }
    // A corner neighbour only: 26-adjacent (simple for 26), not 6-adjacent (T6 = 0).
    EXPECT_TRUE(stages::is_simple(bit(1, 1, 1), 26));
    EXPECT_FALSE(stages::is_simple(bit(1, 1, 1), 6));
    EXPECT_EQ(stages::euler_change(bit(1, 1, 1), 26), 0);
    EXPECT_EQ(stages::euler_change(bit(1, 1, 1), 6), 1);
    // The 8 voxels of a ring around the centre in z = 0 (a 3×3 square minus the centre): adding
    // the centre fills the hole of a 6-ring (χ +1: a handle less) and is not simple.
    uint32_t square = 0;
    for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
            if (dx != 0 || dy != 0) square |= bit(dx, dy, 0);
    for (const int32_t k : {6, 26}) {
        EXPECT_FALSE(stages::is_simple(square, k)) << k;
        EXPECT_EQ(stages::euler_change(square, k), 1) << k;
    }
}

TEST(RepairTest, voxel_topology_of_ball_torus_cavity) {
    const auto ball = mask_from({11, 11, 11}, [](auto x, auto y, auto z) {
        return (x - 5) * (x - 5) + (y - 5) * (y - 5) + (z - 5) * (z - 5) <= 16;
    });
    for (const int32_t k : {6, 26}) {
        const auto t = stages::voxel_topology(ball, k);
        EXPECT_EQ(t.euler, 1);
        EXPECT_TRUE(t.is_ball());
        const auto torus = stages::voxel_topology(ring(12, 1, 10, 4, 7, 1, 3), k);
        EXPECT_EQ(torus.components, 1);
        EXPECT_EQ(torus.handles, 1);
        EXPECT_EQ(torus.cavities, 0);
        EXPECT_EQ(torus.euler, 0);
        auto hollow = ball;
        hollow.data[static_cast<size_t>(hollow.frame.linear(5, 5, 5))] = 0;
        const auto h = stages::voxel_topology(hollow, k);
        EXPECT_EQ(h.cavities, 1);
        EXPECT_EQ(h.handles, 0);
        EXPECT_EQ(h.euler, 2);
    }
}

// Two independent counts of χ agree on random masks: the 2×2×2 block table of voxel_topology
// and the sum of the 3×3×3 Euler changes of adding the voxels one by one in raster order.
TEST(RepairTest, euler_number_by_blocks_equals_sum_of_local_changes) {
    std::mt19937 rng(7);
    for (int trial = 0; trial < 20; ++trial) {
        const double p = 0.2 + 0.03 * trial;
        auto m = mask_from({9, 8, 7}, [&](auto x, auto y, auto z) {
            return x > 0 && y > 0 && z > 0 && x < 8 && y < 7 && z < 6 &&
                   std::uniform_real_distribution<double>(0, 1)(rng) < p;
        });
        for (const int32_t k : {6, 26}) {
            int64_t euler = 0;
            engine::VoxelMask partial = m;
            std::fill(partial.data.begin(), partial.data.end(), 0);
            for (int64_t z = 1; z < 6; ++z)
                for (int64_t y = 1; y < 7; ++y)
                    for (int64_t x = 1; x < 8; ++x) {
                        if (m.data[static_cast<size_t>(m.frame.linear(x, y, z))] == 0) continue;
                        uint32_t nb = 0;
                        for (int b = 0; b < 27; ++b)
                            if (partial.data[static_cast<size_t>(partial.frame.linear(
                                    x + b % 3 - 1, y + (b / 3) % 3 - 1, z + b / 9 - 1))] != 0)
                                nb |= 1u << b;
                        euler += stages::euler_change(nb, k);
                        partial.data[static_cast<size_t>(partial.frame.linear(x, y, z))] = 1;
                    }
            const auto t = stages::voxel_topology(m, k);
            EXPECT_EQ(t.euler, euler) << "trial " << trial << " k " << k;
            EXPECT_EQ(t.handles, t.components + t.cavities - t.euler);
            EXPECT_GE(t.handles, 0);
            // The pinches counted on the way equal the standalone count.
            EXPECT_EQ(t.pinches, stages::surface_pinches(m, k)) << "trial " << trial;
        }
    }
}

void expect_ball(const engine::VoxelMask& m, int32_t k) {
    const auto t = stages::voxel_topology(m, k);
    EXPECT_TRUE(t.is_ball()) << "components " << t.components << " handles " << t.handles
                             << " cavities " << t.cavities;
}

// The test shapes (index predicates, so that they serve as masks and as label images).
bool torus(int64_t x, int64_t y, int64_t z) {  // square ring: section 3×3, hole 4×4
    const bool in = x >= 2 && x <= 11 && y >= 2 && y <= 11 && z >= 2 && z <= 4;
    return in && !(x >= 5 && x <= 8 && y >= 5 && y <= 8);
}
bool two_tunnels(int64_t x, int64_t y, int64_t z) {  // 14×10×10 box, two 2×2 tunnels along z
    const bool box = x >= 1 && x <= 14 && y >= 1 && y <= 10 && z >= 1 && z <= 10;
    const bool t1 = x >= 4 && x <= 5 && y >= 5 && y <= 6;
    const bool t2 = x >= 10 && x <= 11 && y >= 5 && y <= 6;
    return box && !t1 && !t2;
}
bool hollow_ball(int64_t x, int64_t y, int64_t z) {  // radius 4, one-voxel cavity
    const int64_t r2 = (x - 5) * (x - 5) + (y - 5) * (y - 5) + (z - 5) * (z - 5);
    return r2 <= 16 && r2 != 0;
}
bool bridged_balls(int64_t x, int64_t y, int64_t z) {  // radius 5, two one-voxel bridges
    auto ball = [&](int64_t cx) {
        return (x - cx) * (x - cx) + (y - 7) * (y - 7) + (z - 7) * (z - 7) <= 25;
    };
    const bool bridge = (y == 5 || y == 9) && z == 7 && x >= 8 && x <= 22;
    return ball(7) || ball(22) || bridge;
}

struct Shape {
    const char* name;
    std::array<int64_t, 3> size;
    bool (*inside)(int64_t, int64_t, int64_t);
};
const Shape kShapes[] = {{"torus", {14, 14, 7}, torus},
                         {"two_tunnels", {16, 12, 12}, two_tunnels},
                         {"hollow_ball", {11, 11, 11}, hollow_ball},
                         {"bridged_balls", {30, 14, 14}, bridged_balls}};

engine::VoxelMask mask_of(const Shape& s) { return mask_from(s.size, s.inside); }

stages::RepairResult repair(const engine::VoxelMask& m, RepairMode mode, int32_t k) {
    stages::RepairOptions o;
    o.mode = mode;
    o.connectivity = k;
    return stages::repair_topology(m, o);
}

TEST(RepairTest, defects_counted_before) {
    for (const int32_t k : {6, 26}) {
        const auto t = stages::voxel_topology(mask_of(kShapes[0]), k);
        EXPECT_EQ(t.handles, 1);
        EXPECT_EQ(stages::voxel_topology(mask_of(kShapes[1]), k).handles, 2);
        const auto h = stages::voxel_topology(mask_of(kShapes[2]), k);
        EXPECT_EQ(h.cavities, 1);
        EXPECT_EQ(h.handles, 0);
        EXPECT_EQ(stages::voxel_topology(mask_of(kShapes[3]), k).handles, 1);
    }
}

// Exact expectations. Lower bounds by disjoint paths (Menger): a cut must meet each of the
// disjoint object loops, a fill each of the disjoint background paths through the tunnel.
TEST(RepairTest, torus_cut_is_one_cross_section_fill_is_the_hole) {
    const auto m = mask_of(kShapes[0]);
    for (const int32_t k : {6, 26}) {
        const auto fill = repair(m, RepairMode::fill, k);
        EXPECT_EQ(fill.report.voxels_added, 16) << k;  // the 4×4 hole, once: 16 columns
        EXPECT_EQ(fill.report.voxels_removed, 0) << k;
        expect_ball(fill.mask, k);
        const auto cut = repair(m, RepairMode::cut, k);
        EXPECT_EQ(cut.report.voxels_added, 0) << k;
        // 9 disjoint loops (3×3 section) need 9 voxels; the (6,26) cut is one cross-section;
        // the (26,6) one is not (the fronts meet on a staggered section: measured 12).
        if (k == 6) EXPECT_EQ(cut.report.voxels_removed, 9);
        else EXPECT_GE(cut.report.voxels_removed, 9);
        expect_ball(cut.mask, k);
        const auto minimal = repair(m, RepairMode::minimal, k);
        EXPECT_EQ(minimal.report.voxels_added, 0) << k;
        EXPECT_EQ(minimal.report.voxels_removed, cut.report.voxels_removed) << k;
        EXPECT_EQ(minimal.report.mode, "minimal");
        EXPECT_EQ(minimal.report.pieces, 1);
        expect_ball(minimal.mask, k);
    }
}

TEST(RepairTest, two_tunnels_are_plugged_with_one_section_each) {
    const auto m = mask_of(kShapes[1]);
    const int64_t voxels = 14 * 10 * 10 - 2 * 4 * 10;
    for (const int32_t k : {6, 26}) {
        const auto fill = repair(m, RepairMode::fill, k);
        EXPECT_EQ(fill.report.voxels_added, 8) << k;  // 2×2 per tunnel
        EXPECT_EQ(fill.report.pieces, 2) << k;
        EXPECT_EQ(fill.report.voxels_before, voxels);
        EXPECT_DOUBLE_EQ(fill.report.dice, 2.0 * voxels / (2.0 * voxels + 8.0));
        const auto minimal = repair(m, RepairMode::minimal, k);
        EXPECT_EQ(minimal.report.voxels_added, 8) << k;
        EXPECT_EQ(minimal.report.voxels_removed, 0) << k;
        EXPECT_EQ(minimal.mask.data, fill.mask.data) << k;
        const auto cut = repair(m, RepairMode::cut, k);
        EXPECT_EQ(cut.report.voxels_added, 0);
        EXPECT_GT(cut.report.voxels_removed, 8);  // a slit along each tunnel
        expect_ball(cut.mask, k);
    }
}

TEST(RepairTest, cavity_is_filled_or_opened) {
    const auto m = mask_of(kShapes[2]);
    for (const int32_t k : {6, 26}) {
        const auto fill = repair(m, RepairMode::fill, k);
        EXPECT_EQ(fill.report.voxels_added, 1) << k;
        EXPECT_EQ(fill.report.voxels_removed, 0) << k;
        EXPECT_EQ(fill.report.cavities_before, 1);
        const auto minimal = repair(m, RepairMode::minimal, k);
        EXPECT_EQ(minimal.report.voxels_added, 1) << k;
        EXPECT_EQ(minimal.report.voxels_removed, 0) << k;
        const auto cut = repair(m, RepairMode::cut, k);
        // A channel to the outside: ≥ 2 voxels for a 26-background (to (8,8,8)), ≥ 4 for a
        // 6-background (to (5,5,10)).
        EXPECT_GE(cut.report.voxels_removed, k == 6 ? 2 : 4);
        EXPECT_EQ(cut.report.voxels_added, 0);
        expect_ball(cut.mask, k);
    }
}

TEST(RepairTest, bridged_balls_lose_one_bridge_voxel) {
    const auto m = mask_of(kShapes[3]);
    for (const int32_t k : {6, 26}) {
        for (const auto mode : {RepairMode::cut, RepairMode::minimal}) {
            const auto r = repair(m, mode, k);
            EXPECT_EQ(r.report.voxels_removed, 1) << k;
            EXPECT_EQ(r.report.voxels_added, 0) << k;
            ASSERT_EQ(r.changes.size(), 4u);
            EXPECT_EQ(r.changes[3], -1);
            EXPECT_EQ(r.changes[2], 7);  // on a bridge
            EXPECT_TRUE(r.changes[1] == 5 || r.changes[1] == 9);
            expect_ball(r.mask, k);
        }
        const auto fill = repair(m, RepairMode::fill, k);
        EXPECT_EQ(fill.report.voxels_removed, 0);
        EXPECT_GT(fill.report.voxels_added, 1);  // a membrane between the bridges
        expect_ball(fill.mask, k);
    }
}

// fill, cut and minimal are inclusion-minimal: giving back any one changed voxel makes a defect
// (or a surface pinch), and the result has no pinch.
TEST(RepairTest, every_changed_voxel_is_needed) {
    for (const auto& s : kShapes)
        for (const int32_t k : {6, 26})
            for (const auto mode : {RepairMode::fill, RepairMode::cut, RepairMode::minimal}) {
                const auto m = mask_of(s);
                const auto r = repair(m, mode, k);
                ASSERT_GT(r.changes.size(), 0u);
                EXPECT_EQ(stages::surface_pinches(r.mask, k), 0);
                EXPECT_EQ(r.report.pinches_left, 0);
                for (size_t c = 0; c < r.changes.size(); c += 4) {
                    auto back = r.mask;
                    const auto v = static_cast<size_t>(back.frame.linear(
                        r.changes[c], r.changes[c + 1], r.changes[c + 2]));
                    back.data[v] ^= 1;
                    EXPECT_EQ(back.data[v], m.data[v]);
                    // A defect again, or a pinch of the surface (removed after the growth).
                    EXPECT_TRUE(!stages::voxel_topology(back, k).is_ball() ||
                                stages::surface_pinches(back, k) > 0)
                        << s.name << " k=" << k << " " << stages::to_string(mode);
                }
            }
}

// The give-back after minimal (and the fill/cut alternatives above the threshold): on porous
// cubes (a 10³ cube with random voxels removed: many cavities and handles, as in the lace-like
// atlas labels) the result stays a ball, changes no more voxels than without the give-back,
// and every changed voxel is needed (giving one back makes a defect or a pinch again).
TEST(RepairTest, give_back_leaves_only_needed_voxels) {
    std::mt19937 rng(9);
    int64_t with = 0, without = 0, objects = 0;
    for (int trial = 0; trial < 12; ++trial) {
        std::bernoulli_distribution hole(0.12 + 0.01 * trial);
        std::vector<uint8_t> keep(14 * 14 * 14);
        for (auto& b : keep) b = hole(rng) ? 0 : 1;
        const auto m = mask_from({14, 14, 14}, [&](int64_t x, int64_t y, int64_t z) {
            return x >= 2 && x <= 11 && y >= 2 && y <= 11 && z >= 2 && z <= 11 &&
                   keep[static_cast<size_t>(x + 14 * (y + 14 * z))] != 0;
        });
        for (const int32_t k : {6, 26}) {
            const auto t = stages::voxel_topology(m, k);
            if (t.components != 1 || t.is_ball()) continue;
            ++objects;
            stages::RepairOptions o;
            o.connectivity = k;
            o.alternatives_above = 1.0;  // minimal alone
            o.give_back = false;
            const auto plain = stages::repair_topology(m, o);
            o.give_back = true;
            const auto r = stages::repair_topology(m, o);
            expect_ball(r.mask, k);
            const auto n = [](const auto& x) { return x.report.voxels_added + x.report.voxels_removed; };
            EXPECT_LE(n(r), n(plain)) << trial << " k=" << k;
            with += n(r);
            without += n(plain);
            for (size_t c = 0; c < r.changes.size(); c += 4) {
                auto back = r.mask;
                const auto v = static_cast<size_t>(
                    back.frame.linear(r.changes[c], r.changes[c + 1], r.changes[c + 2]));
                back.data[v] ^= 1;
                EXPECT_TRUE(!stages::voxel_topology(back, k).is_ball() ||
                            stages::surface_pinches(back, k) > stages::surface_pinches(r.mask, k))
                    << trial << " k=" << k;
            }
            // Above the threshold: the alternatives can only lower the number of changes.
            o.alternatives_above = 0.0;
            const auto best = stages::repair_topology(m, o);
            expect_ball(best.mask, k);
            EXPECT_LE(n(best), n(r)) << trial << " k=" << k;
        }
    }
    std::printf("%lld porous objects: minimal changes %lld voxels, %lld with the give-back\n",
                static_cast<long long>(objects), static_cast<long long>(without),
                static_cast<long long>(with));
    EXPECT_GE(objects, 12);
    EXPECT_LT(with, without);  // the give-back does give voxels back on such objects
}

TEST(RepairTest, genus_zero_objects_are_bit_identical) {
    std::vector<engine::VoxelMask> balls;
    balls.push_back(mask_from({11, 11, 11}, [](auto x, auto y, auto z) {
        return (x - 5) * (x - 5) + (y - 5) * (y - 5) + (z - 5) * (z - 5) <= 16;
    }));
    for (const char* id : {"cube_concavity", "bent_bar", "protrusions", "ellipsoid"}) {
        stages::ExtractOptions o;
        balls.push_back(stages::extract_object(engine::demo_phantom(id).image, 0, o).mask);
    }
    for (const auto& b : balls)
        for (const auto mode : {RepairMode::fill, RepairMode::cut, RepairMode::minimal}) {
            const auto r = repair(b, mode, 6);
            EXPECT_EQ(r.mask.data, b.data);
            EXPECT_FALSE(r.report.repaired);
            EXPECT_EQ(r.report.mode, "none");
            EXPECT_TRUE(r.changes.empty());
        }
}

// A ball whose voxel-face surface would have a pinch: under (6,26) a one-voxel background
// pocket that reaches the outside only through a corner (the cube [2, 8]³ without its corner
// voxel (2,2,2) and without (3,3,3)); under (26,6) two cubes meeting at a corner. Both are
// genus 0 (χ = 1, one component) and the surface stage refuses them; the repair removes the
// pinch with the fewest changes (mode "pinch") and the object then parameterizes.
bool pocket(int64_t x, int64_t y, int64_t z) {
    const bool cube = x >= 2 && x <= 8 && y >= 2 && y <= 8 && z >= 2 && z <= 8;
    return cube && !(x == 2 && y == 2 && z == 2) && !(x == 3 && y == 3 && z == 3);
}
bool corner_cubes(int64_t x, int64_t y, int64_t z) {
    auto in = [](int64_t v, int64_t lo) { return v >= lo && v <= lo + 3; };
    return (in(x, 2) && in(y, 2) && in(z, 2)) || (in(x, 6) && in(y, 6) && in(z, 6));
}

TEST(RepairTest, pinched_balls_lose_only_the_pinch) {
    struct Case {
        bool (*inside)(int64_t, int64_t, int64_t);
        int32_t k;
    };
    for (const Case c : {Case{pocket, 6}, Case{corner_cubes, 26}}) {
        SCOPED_TRACE(c.k);
        const auto m = mask_from({11, 11, 11}, c.inside);
        const auto before = stages::voxel_topology(m, c.k);
        ASSERT_TRUE(before.is_ball());
        ASSERT_EQ(stages::surface_pinches(m, c.k), 1);
        EXPECT_EQ(before.pinches, 1);
        // The surface refuses it as it is.
        stages::SurfaceOptions so;
        so.connectivity = c.k;
        EXPECT_THROW((void)stages::build_surface(m, so), engine::TopologyError);
        for (const auto mode : {RepairMode::fill, RepairMode::cut, RepairMode::minimal}) {
            SCOPED_TRACE(stages::to_string(mode));
            const auto r = repair(m, mode, c.k);
            expect_ball(r.mask, c.k);
            EXPECT_EQ(r.report.mode, "pinch");
            if (c.k == 26 && mode == RepairMode::cut) {
                // The corner is the cubes' only connection: no removal is a simple point.
                EXPECT_FALSE(r.report.repaired);
                EXPECT_EQ(r.report.pinches_left, 1);
                EXPECT_EQ(r.mask.data, m.data);
                continue;
            }
            EXPECT_EQ(stages::surface_pinches(r.mask, c.k), 0);
            EXPECT_TRUE(r.report.repaired);
            EXPECT_EQ(r.report.pinches_left, 0);
            EXPECT_EQ(r.report.voxels_added + r.report.voxels_removed, 1);
            if (mode == RepairMode::fill) {
                EXPECT_EQ(r.report.voxels_removed, 0);
            }
            if (mode == RepairMode::cut) {
                EXPECT_EQ(r.report.voxels_added, 0);
            }
            if (mode == RepairMode::minimal && c.k == 6) {
                // the pocket voxel is the one change (one voxel restores the block)
                ASSERT_EQ(r.changes.size(), 4u);
                EXPECT_EQ(r.changes[0], 3);
                EXPECT_EQ(r.changes[1], 3);
                EXPECT_EQ(r.changes[2], 3);
                EXPECT_EQ(r.changes[3], 1);
            }
        }
        // Through the pipeline (default repair.mode = minimal): parameterized, 0 flips; with
        // repair.mode = off the strict behaviour, the surface's corner reason.
        engine::Config config;
        config.param.method = "harmonic";
        config.input.connectivity = c.k;
        config.descriptors.enabled = false;
        const auto image = engine::make_binary_image({11, 11, 11}, c.inside);
        engine::ObjectRecord r;
        ASSERT_NO_THROW(stages::run_pipeline(image, 0, config, r));
        EXPECT_EQ(r.metrics.flips, 0);
        EXPECT_EQ(r.repair.mode, "pinch");
        config.repair.mode = "off";
        engine::ObjectRecord strict;
        try {
            stages::run_pipeline(image, 0, config, strict);
            ADD_FAILURE() << "no throw";
        } catch (const engine::TopologyError& e) {
            EXPECT_NE(std::string(e.what()).find("only at a corner"), std::string::npos)
                << e.what();
        }
    }
}

// The edges of a cube, one voxel thick (a wire frame: 8 corners, 12 edges, 5 handles). The
// growths remove 19 voxels: their fronts, equally deep everywhere, meet at three corners at
// once, and the arms behind those corners are never reached (one corner and its three edges
// go); a corner (three arms) removes two handles at once, so the single-voxel moves need 3:
// two corners that keep the frame connected, then one voxel of the last loop.
bool wire_cube(int64_t x, int64_t y, int64_t z) {
    auto end = [](int64_t v) { return v == 2 || v == 8; };
    auto in = [](int64_t v) { return v >= 2 && v <= 8; };
    if (!in(x) || !in(y) || !in(z)) return false;
    return (end(x) ? 1 : 0) + (end(y) ? 1 : 0) + (end(z) ? 1 : 0) >= 2;
}

TEST(RepairTest, junction_moves_remove_several_handles_per_voxel) {
    const auto m = mask_from({11, 11, 11}, wire_cube);
    const auto t = stages::voxel_topology(m, 6);
    ASSERT_EQ(t.voxels, 68);
    ASSERT_EQ(t.handles, 5);
    stages::RepairOptions o;
    o.connectivity = 6;
    o.single_voxel_moves = false;
    const auto plain = stages::repair_topology(m, o);
    o.single_voxel_moves = true;
    const auto junctions = stages::repair_topology(m, o);
    expect_ball(plain.mask, 6);
    expect_ball(junctions.mask, 6);
    const auto changed = [](const stages::RepairResult& r) {
        return r.report.voxels_added + r.report.voxels_removed;
    };
    EXPECT_EQ(changed(plain), 19);
    EXPECT_EQ(junctions.report.mode, "single-voxel+minimal");
    EXPECT_EQ(changed(junctions), 3);
    EXPECT_EQ(junctions.report.voxels_added, 0);
    // Two of the three removed voxels are corners of the frame.
    int corners = 0;
    for (size_t i = 0; i < junctions.changes.size(); i += 4) {
        int ends = 0;
        for (int a = 0; a < 3; ++a)
            ends += junctions.changes[i + a] == 2 || junctions.changes[i + a] == 8 ? 1 : 0;
        corners += ends == 3 ? 1 : 0;
    }
    EXPECT_EQ(corners, 2);
    // Below the alternatives' threshold (19 of 68 voxels < 50 %) the first result is kept.
    o.alternatives_above = 0.5;
    EXPECT_EQ(changed(stages::repair_topology(m, o)), 19);
}

TEST(RepairTest, bad_masks_are_refused) {
    auto m = mask_from({5, 5, 5}, [](auto x, auto, auto) { return x <= 2; });  // on the border
    EXPECT_THROW((void)repair(m, RepairMode::minimal, 6), engine::InvalidInput);
    auto two = mask_from({9, 5, 5}, [](auto x, auto y, auto z) {
        return (x == 2 || x == 6) && y == 2 && z == 2;
    });
    two.data[static_cast<size_t>(two.frame.linear(4, 2, 2))] = 0;
    EXPECT_THROW((void)repair(two, RepairMode::minimal, 6), engine::InvalidInput);
}

// The repaired objects go through surface → topology → harmonic map + optimization: 0 flips.
TEST(RepairTest, repaired_objects_parameterize_without_flips) {
    for (const auto& s : kShapes)
        for (const int32_t k : {6, 26}) {
            engine::Config config;
            config.param.method = "harmonic";
            config.input.connectivity = k;
            config.extract.fill_cavities = false;  // let repair see the cavity
            config.descriptors.enabled = false;
            const auto image = engine::make_binary_image(s.size, s.inside);
            engine::ObjectRecord r;
            ASSERT_NO_THROW(stages::run_pipeline(image, 0, config, r)) << s.name << " " << k;
            EXPECT_EQ(r.metrics.flips, 0);
            EXPECT_TRUE(r.repair.repaired);
            EXPECT_EQ(r.repair.mode, "minimal");
            EXPECT_EQ(static_cast<int64_t>(r.repair_changes.size()) / 4,
                      r.repair.voxels_added + r.repair.voxels_removed);
            EXPECT_EQ(r.extract.object_voxels,
                      r.repair.voxels_before + r.repair.voxels_added - r.repair.voxels_removed);
            int64_t run_voxels = 0;
            for (size_t i = 0; i < r.repair_runs.size(); i += 4)
                run_voxels += r.repair_runs[i + 1] - r.repair_runs[i] + 1;
            EXPECT_EQ(run_voxels, r.extract.object_voxels);
            // The strict behaviour: the same object fails in topology.
            config.repair.mode = "off";
            engine::ObjectRecord strict;
            EXPECT_THROW(stages::run_pipeline(image, 0, config, strict), engine::TopologyError);
            EXPECT_FALSE(strict.repair.ran);
        }
}

/// The torus through the pipeline: the engine::InvalidInput message it fails with (empty when
/// it does not fail so).
std::string torus_failure(const engine::Config& config, engine::ObjectRecord& r) {
    try {
        stages::run_pipeline(engine::make_binary_image({14, 14, 7}, torus), 0, config, r);
    } catch (const engine::InvalidInput& e) {
        return e.what();
    }
    return {};
}

TEST(RepairTest, over_budget_fails_with_the_figures) {
    engine::Config config;
    config.param.method = "harmonic";
    config.repair.max_changed_fraction = 0.01;  // the torus needs 9 of 252 voxels
    engine::ObjectRecord r;
    const std::string what = torus_failure(config, r);
    EXPECT_FALSE(what.empty()) << "no throw";
    EXPECT_NE(what.find("over budget (repair.max_changed_fraction)"), std::string::npos) << what;
    EXPECT_NE(what.find("1 handles"), std::string::npos) << what;
    EXPECT_NE(what.find("removes 9 voxels"), std::string::npos) << what;
    EXPECT_EQ(r.failed_stage, "repair");
    EXPECT_EQ(r.repair.voxels_removed, 9);
    EXPECT_EQ(r.repair_changes.size(), 36u);
}

TEST(RepairTest, dice_budget_fails_with_the_figures) {
    engine::Config config;
    config.param.method = "harmonic";
    ASSERT_EQ(config.repair.min_dice, 0.97);  // the default budget
    ASSERT_EQ(config.repair.max_changed_fraction, 1.0);
    // The torus loses 9 of 252 voxels: Dice 2 * 243 / 495 = 0.9818.
    config.repair.min_dice = 0.99;
    engine::ObjectRecord r;
    const std::string what = torus_failure(config, r);
    EXPECT_FALSE(what.empty()) << "no throw";
    EXPECT_NE(what.find("over budget (repair.min_dice)"), std::string::npos) << what;
    EXPECT_NE(what.find("Dice 0.9818 < 0.9900"), std::string::npos) << what;
    EXPECT_EQ(r.failed_stage, "repair");
    config.repair.min_dice = 0.98;  // within it
    engine::ObjectRecord ok;
    EXPECT_EQ(torus_failure(config, ok), "");
    EXPECT_TRUE(ok.failed_stage.empty()) << ok.failed_stage;
    EXPECT_NEAR(ok.repair.dice, 2.0 * 243 / 495, 1e-12);
}

}  // namespace
}  // namespace voxsphere
