#include "stages/extract.h"

#include <gtest/gtest.h>

#include "engine/errors.h"
#include "engine/phantoms.h"

using namespace voxsphere;

namespace {

// A 6³ block of label 2 with a hollow 2³ cavity, a separate single voxel of label 2 touching the
// block only at an edge, and a 3-voxel object of label 5.
engine::LabelImage fixture() {
    auto image = engine::make_binary_image({14, 12, 12}, [](auto x, auto y, auto z) {
        return x >= 2 && x < 8 && y >= 2 && y < 8 && z >= 2 && z < 8;
    });
    for (auto& v : image.labels) v *= 2;
    auto set = [&](int64_t x, int64_t y, int64_t z, int32_t value) {
        image.labels[image.frame.linear(x, y, z)] = value;
    };
    for (int64_t z = 4; z < 6; ++z)
        for (int64_t y = 4; y < 6; ++y)
            for (int64_t x = 4; x < 6; ++x) set(x, y, z, 0);
    set(8, 8, 4, 2);  // edge contact with (7,7,4)
    set(11, 2, 2, 5);
    set(11, 3, 2, 5);
    set(11, 4, 2, 5);
    image.frame.spacing = {0.5, 1.0, 2.0};
    return image;
}

}  // namespace

TEST(ExtractTest, largest_component_and_cavities_under_6) {
    const auto image = fixture();
    const auto r = stages::extract_object(image, 2);
    EXPECT_EQ(r.report.input_voxels, 216 - 8 + 1);
    EXPECT_EQ(r.report.components, 2);
    EXPECT_EQ(r.report.removed_voxels, 1);
    EXPECT_EQ(r.report.cavities, 1);
    EXPECT_EQ(r.report.filled_voxels, 8);
    EXPECT_EQ(r.report.object_voxels, 216);
    EXPECT_DOUBLE_EQ(r.report.voxel_volume, 216 * 1.0);
    // Cropped to the bounding box of the label (including the removed voxel) plus a margin.
    EXPECT_EQ(r.mask.index_offset[0], 1);
    EXPECT_EQ(r.mask.frame.size[0], 7 + 2);  // x from 2 to 8, one margin voxel each side
    // Physical frame agrees with the source: mask voxel (1,1,1) is source voxel (2,2,2).
    const auto p = r.mask.frame.to_physical(1, 1, 1);
    const auto q = image.frame.to_physical(2, 2, 2);
    for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(p[a], q[a]);
}

TEST(ExtractTest, edge_contact_joins_under_26) {
    stages::ExtractOptions o;
    o.connectivity = 26;
    const auto r = stages::extract_object(fixture(), 2, o);
    EXPECT_EQ(r.report.components, 1);
    EXPECT_EQ(r.report.removed_voxels, 0);
    EXPECT_EQ(r.report.object_voxels, 217);
}

TEST(ExtractTest, options_can_keep_everything) {
    stages::ExtractOptions o;
    o.largest_component = false;
    o.fill_cavities = false;
    const auto r = stages::extract_object(fixture(), 2, o);
    EXPECT_EQ(r.report.removed_voxels, 0);
    EXPECT_EQ(r.report.filled_voxels, 0);
    EXPECT_EQ(r.report.object_voxels, 209);
}

TEST(ExtractTest, labels_and_binary) {
    const auto image = fixture();
    const auto boxes = stages::label_boxes(image);
    ASSERT_EQ(boxes.size(), 2u);
    EXPECT_EQ(boxes[0].label, 2);
    EXPECT_EQ(boxes[0].voxels, 209);
    EXPECT_EQ(boxes[0].lo, (std::array<int64_t, 3>{2, 2, 2}));
    EXPECT_EQ(boxes[0].hi, (std::array<int64_t, 3>{8, 8, 7}));
    EXPECT_EQ(boxes[1].label, 5);
    EXPECT_EQ(boxes[1].voxels, 3);
    EXPECT_EQ(boxes[1].lo, (std::array<int64_t, 3>{11, 2, 2}));
    EXPECT_EQ(boxes[1].hi, (std::array<int64_t, 3>{11, 4, 2}));
    // With the box hint, extract scans only the box and gives the same result.
    const auto hinted = stages::extract_object(image, 2, {}, &boxes[0]);
    const auto full = stages::extract_object(image, 2);
    EXPECT_EQ(hinted.mask.data, full.mask.data);
    EXPECT_EQ(hinted.mask.index_offset, full.mask.index_offset);
    const auto all = stages::extract_object(image, 0);  // --binary: every non-zero voxel
    EXPECT_EQ(all.report.input_voxels, 212);
    EXPECT_EQ(stages::extract_object(image, 5).report.object_voxels, 3);
}

TEST(ExtractTest, empty_label_is_a_clear_error) {
    try {
        (void)stages::extract_object(fixture(), 7);
        FAIL();
    } catch (const engine::InvalidInput& e) {
        EXPECT_STREQ(e.what(), "label 7: empty mask");
    }
}
