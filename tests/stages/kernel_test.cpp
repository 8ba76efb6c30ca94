#include "stages/kernel.h"

#include <gtest/gtest.h>

#include <set>

#include "engine/errors.h"
#include "engine/phantoms.h"
#include "tests/helpers.h"
#include "tests/star_shapes.h"

using namespace voxsphere;
namespace vt = voxsphere::testing;
using vt::mask_from;

namespace {

using Voxel = std::array<int32_t, 3>;

std::set<Voxel> kernel_set(const stages::KernelResult& k) {
    std::set<Voxel> out;
    const auto list = stages::kernel_voxel_list(k.runs);
    for (size_t i = 0; i < list.size(); i += 3) out.insert({list[i], list[i + 1], list[i + 2]});
    return out;
}

bool in_mask(const engine::VoxelMask& m, int64_t x, int64_t y, int64_t z) {
    const auto& s = m.frame.size;
    return x >= 0 && y >= 0 && z >= 0 && x < s[0] && y < s[1] && z < s[2] &&
           m.data[static_cast<size_t>(m.frame.linear(x, y, z))] != 0;
}

bool is_boundary(const engine::VoxelMask& m, int64_t x, int64_t y, int64_t z) {
    return !in_mask(m, x - 1, y, z) || !in_mask(m, x + 1, y, z) || !in_mask(m, x, y - 1, z) ||
           !in_mask(m, x, y + 1, z) || !in_mask(m, x, y, z - 1) || !in_mask(m, x, y, z + 1);
}

/// Within one voxel of the analytic kernel K: every kernel voxel is in S and within Chebyshev
/// distance 1 of K, and every voxel of K whose 26-neighbourhood lies in K is in the kernel.
template <class Shape>
void expect_kernel_within_one_voxel(const Shape& shape, const stages::KernelResult& k) {
    const auto got = kernel_set(k);
    const auto size = shape.size();
    auto near_k = [&](const Voxel& v, bool all) {
        for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const bool in = shape.in_kernel(v[0] + dx, v[1] + dy, v[2] + dz);
                    if (all && !in) return false;
                    if (!all && in) return true;
                }
        return all;
    };
    int64_t outside = 0, missing = 0;
    for (const Voxel& v : got) {
        EXPECT_TRUE(shape(v[0], v[1], v[2]));
        if (!near_k(v, false)) ++outside;
    }
    for (int32_t z = 0; z < size[2]; ++z)
        for (int32_t y = 0; y < size[1]; ++y)
            for (int32_t x = 0; x < size[0]; ++x)
                if (shape.in_kernel(x, y, z) && near_k({x, y, z}, true) && !got.count({x, y, z}))
                    ++missing;
    EXPECT_EQ(outside, 0) << "kernel voxels farther than one voxel from the analytic kernel";
    EXPECT_EQ(missing, 0) << "analytic kernel voxels (deeper than one voxel) not found";
}

}  // namespace

/// A convex shape: the kernel holds every interior voxel (no face neighbour in the background)
/// and nothing outside the shape; only boundary voxels may be missing.
template <class Shape>
void expect_convex_kernel(const Shape& shape, const engine::VoxelMask& mask,
                          const stages::KernelResult& k) {
    ASSERT_TRUE(k.star_shaped);
    const auto got = kernel_set(k);
    int64_t interior = 0, interior_missing = 0, object = 0;
    const auto s = shape.size();
    for (int32_t z = 0; z < s[2]; ++z)
        for (int32_t y = 0; y < s[1]; ++y)
            for (int32_t x = 0; x < s[0]; ++x) {
                if (!shape(x, y, z)) {
                    EXPECT_FALSE(got.count({x, y, z}));
                    continue;
                }
                ++object;
                if (is_boundary(mask, x, y, z)) continue;
                ++interior;
                if (!got.count({x, y, z})) ++interior_missing;
            }
    EXPECT_EQ(interior_missing, 0) << "of " << interior << " interior voxels";
    EXPECT_EQ(k.boundary_voxels + interior, object);
    EXPECT_GE(k.voxels, interior);
}

TEST(KernelTest, ball_kernel_is_the_ball_minus_at_most_its_boundary_layer) {
    for (double r : {6.0, 12.0, 20.0}) {
        SCOPED_TRACE(r);
        const vt::Ball ball{r};
        const auto mask = mask_from(ball.size(), ball);
        stages::KernelOptions o;
        o.early_test = true;
        const auto k = stages::compute_kernel(mask, o);
        expect_convex_kernel(ball, mask, k);
        // The barycentre of a symmetric kernel is the centre.
        for (int a = 0; a < 3; ++a)
            EXPECT_NEAR(k.centre_index[a], static_cast<double>(ball.c()), 1e-9);
        EXPECT_GT(k.early_removed, 0);  // the early test drops most tangent planes of a ball
    }
}

TEST(KernelTest, box_kernel_is_the_box_minus_at_most_its_boundary_layer) {
    const vt::Box box{20, 14, 9};
    const auto mask = mask_from(box.size(), box);
    const auto k = stages::compute_kernel(mask);
    expect_convex_kernel(box, mask, k);
    EXPECT_NEAR(k.centre_index[0], 2 + 9.5, 1e-9);
    EXPECT_NEAR(k.centre_index[1], 2 + 6.5, 1e-9);
    EXPECT_NEAR(k.centre_index[2], 2 + 4.0, 1e-9);
}

TEST(KernelTest, l_shape_kernel_is_the_corner_square) {
    const vt::LShape l;
    const auto k = stages::compute_kernel(mask_from(l.size(), l));
    ASSERT_TRUE(k.star_shaped);
    expect_kernel_within_one_voxel(l, k);
}

TEST(KernelTest, notched_cube_kernel_is_the_opposite_corner_cube) {
    const vt::NotchedCube cube;
    const auto k = stages::compute_kernel(mask_from(cube.size(), cube));
    ASSERT_TRUE(k.star_shaped);
    expect_kernel_within_one_voxel(cube, k);
}

TEST(KernelTest, u_shape_and_spiral_are_not_star_shaped) {
    {
        const vt::UShape u;
        const auto k = stages::compute_kernel(mask_from(u.size(), u));
        EXPECT_FALSE(k.star_shaped);
        EXPECT_EQ(k.voxels, 0);
        EXPECT_TRUE(k.runs.empty());
        EXPECT_TRUE(std::isnan(k.centre[0]));
    }
    {
        const vt::Spiral s;
        const auto k = stages::compute_kernel(mask_from(s.size(), s));
        EXPECT_FALSE(k.star_shaped);
        EXPECT_EQ(k.voxels, 0);
    }
}

TEST(KernelTest, cube_with_a_pit_in_a_face_is_not_star_shaped) {
    // The demo's cube_concavity has a cubic pit in its +z face: the pit's opposite walls give
    // the half-spaces x ≤ 12 and x ≥ 28 (Theorem 1), whose intersection is empty.
    const auto image = engine::demo_phantom("cube_concavity").image;
    engine::VoxelMask mask;
    mask.frame = image.frame;
    mask.data.assign(image.labels.begin(), image.labels.end());
    EXPECT_FALSE(stages::compute_kernel(mask).star_shaped);
}

TEST(KernelTest, kernel_does_not_depend_on_seed_or_early_test_and_repeats_exactly) {
    const auto image = engine::star_blob(14.0, 0.3);
    engine::VoxelMask mask;
    mask.frame = image.frame;
    mask.data.assign(image.labels.begin(), image.labels.end());
    const auto a = stages::compute_kernel(mask);
    ASSERT_TRUE(a.star_shaped);
    const auto again = stages::compute_kernel(mask);
    EXPECT_EQ(again.runs, a.runs);
    EXPECT_EQ(again.early_removed, a.early_removed);
    EXPECT_EQ(again.removing, a.removing);
    stages::KernelOptions o;
    o.seed = 12345;
    const auto b = stages::compute_kernel(mask, o);  // an intersection: order-free
    EXPECT_EQ(b.runs, a.runs);
    EXPECT_EQ(b.early_removed, 0);
    EXPECT_EQ(b.applied, b.half_spaces);
    o.early_test = true;
    const auto c = stages::compute_kernel(mask, o);
    EXPECT_EQ(c.runs, a.runs);
    EXPECT_GT(c.early_removed, 0);
    EXPECT_EQ(c.applied + c.early_removed, c.half_spaces);
    EXPECT_LT(a.voxels, std::count(mask.data.begin(), mask.data.end(), 1));
}

TEST(KernelTest, patience_stops_early_with_a_superset_of_the_kernel) {
    const vt::LShape l;
    const auto mask = mask_from(l.size(), l);
    const auto exact = stages::compute_kernel(mask);
    stages::KernelOptions o;
    o.patience = 50;
    const auto early = stages::compute_kernel(mask, o);
    EXPECT_TRUE(early.stopped_by_patience);
    EXPECT_LT(early.applied + early.early_removed, early.half_spaces);
    const auto e = kernel_set(early);
    for (const auto& v : kernel_set(exact)) EXPECT_TRUE(e.count(v));
}

TEST(KernelTest, runs_are_in_source_indices) {
    const vt::Box box{7, 6, 5};
    auto mask = mask_from(box.size(), box);
    const auto local = stages::compute_kernel(mask);
    mask.index_offset = {100, 200, 300};
    const auto k = stages::compute_kernel(mask);
    ASSERT_EQ(k.runs.size(), local.runs.size());
    ASSERT_FALSE(k.runs.empty());
    for (size_t r = 0; r < k.runs.size(); r += 4) {
        EXPECT_EQ(k.runs[r], local.runs[r] + 100);
        EXPECT_EQ(k.runs[r + 1], local.runs[r + 1] + 100);
        EXPECT_EQ(k.runs[r + 2], local.runs[r + 2] + 200);
        EXPECT_EQ(k.runs[r + 3], local.runs[r + 3] + 300);
        EXPECT_LE(k.runs[r], k.runs[r + 1]);
    }
    for (int a = 0; a < 3; ++a)
        EXPECT_NEAR(k.centre_index[a], local.centre_index[a] + 100.0 * (a + 1), 1e-9);
    EXPECT_EQ(stages::kernel_voxel_list(k.runs).size(), 3u * static_cast<size_t>(k.voxels));
}

TEST(KernelTest, bad_input_is_rejected) {
    engine::VoxelMask empty;
    empty.frame.size = {4, 4, 4};
    empty.data.assign(64, 0);
    EXPECT_THROW((void)stages::compute_kernel(empty), engine::InvalidInput);
    empty.data.resize(10);
    EXPECT_THROW((void)stages::compute_kernel(empty), engine::InvalidInput);
    const std::vector<int32_t> bad_runs(5, 0);
    EXPECT_THROW((void)stages::kernel_voxel_list(bad_runs), engine::InvalidInput);
}
