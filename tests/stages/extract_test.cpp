#include "stages/extract.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <vector>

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

// A small object in a large, mostly empty image: what the engine keeps of the image for the
// object (crop_label) is one bit per voxel of the object's box, and extract_object reads the
// object from those bits alone (the image it is given has its frame and no labels), with the
// mask it extracts from the whole image: the box and its margin, bit for bit.
TEST(ExtractTest, object_needs_its_box_not_the_image) {
    engine::LabelImage image;
    image.frame.size = {300, 260, 240};  // 18.7 M voxels, 75 MB of labels
    image.frame.spacing = {0.3, 0.5, 0.7};
    image.frame.origin = {-12.5, 3.25, 40.0};
    image.frame.direction = {0, 1, 0, -1, 0, 0, 0, 0, 1};
    image.labels.assign(static_cast<size_t>(image.frame.voxel_count()), 0);
    auto set = [&](int64_t x, int64_t y, int64_t z, int32_t v) {
        image.labels[static_cast<size_t>(image.frame.linear(x, y, z))] = v;
    };
    // Label 3: a hollow ball (a cavity to fill) of radius 7 at (250, 30, 200) and a stray voxel
    // (a component to drop) in its box; label 4: a voxel elsewhere.
    for (int64_t z = 190; z <= 210; ++z)
        for (int64_t y = 20; y <= 40; ++y)
            for (int64_t x = 240; x <= 260; ++x) {
                const int64_t dx = x - 250, dy = y - 30, dz = z - 200;
                const int64_t r2 = dx * dx + dy * dy + dz * dz;
                if (r2 <= 49 && r2 > 4) set(x, y, z, 3);
            }
    set(258, 38, 208, 3);
    set(10, 10, 10, 4);
    const auto boxes = stages::label_boxes(image);
    ASSERT_EQ(boxes.size(), 2u);
    const stages::LabelBox& box = boxes[0];
    ASSERT_EQ(box.label, 3);
    const int64_t box_voxels = (box.hi[0] - box.lo[0] + 1) * (box.hi[1] - box.lo[1] + 1) *
                               (box.hi[2] - box.lo[2] + 1);
    EXPECT_EQ(box_voxels, 16 * 16 * 16);  // the ball 243..257 and the stray voxel at 258
    const auto bits = stages::crop_label(image, 3, box);
    EXPECT_EQ(bits.size(), stages::crop_words(box));
    EXPECT_EQ(bits.size(), static_cast<size_t>((box_voxels + 63) / 64));

    for (const int32_t connectivity : {6, 26}) {
        stages::ExtractOptions o;
        o.connectivity = connectivity;
        engine::LabelImage frame_only;
        frame_only.frame = image.frame;
        stages::LabelBox cropped = box;
        cropped.selected = bits;
        const auto from_bits = stages::extract_object(frame_only, 3, o, &cropped);
        const auto from_image = stages::extract_object(image, 3, o);
        EXPECT_EQ(from_bits.mask.frame.size, (std::array<int64_t, 3>{18, 18, 18}));
        EXPECT_EQ(from_bits.mask.data.size(), static_cast<size_t>(18 * 18 * 18));
        EXPECT_EQ(from_bits.mask.data, from_image.mask.data);
        EXPECT_EQ(from_bits.mask.index_offset, from_image.mask.index_offset);
        EXPECT_EQ(from_bits.mask.frame.origin, from_image.mask.frame.origin);
        EXPECT_EQ(from_bits.report.components, from_image.report.components);
        EXPECT_EQ(from_bits.report.removed_voxels, 1);
        EXPECT_EQ(from_bits.report.cavities, 1);
        EXPECT_EQ(from_bits.report.filled_voxels, from_image.report.filled_voxels);
        EXPECT_GT(from_bits.report.filled_voxels, 0);
        EXPECT_EQ(from_bits.report.object_voxels, from_image.report.object_voxels);
    }
    // --binary (label 0) over the union box.
    stages::LabelBox all = box;
    for (int a = 0; a < 3; ++a) {
        all.lo[a] = std::min(boxes[0].lo[a], boxes[1].lo[a]);
        all.hi[a] = std::max(boxes[0].hi[a], boxes[1].hi[a]);
    }
    const auto all_bits = stages::crop_label(image, 0, all);
    all.selected = all_bits;
    engine::LabelImage frame_only;
    frame_only.frame = image.frame;
    EXPECT_EQ(stages::extract_object(frame_only, 0, {}, &all).mask.data,
              stages::extract_object(image, 0).mask.data);
}

// The components, cavities and volumes of random masks under 6 and 26 agree with a
// voxel-by-voxel breadth-first labelling written here.
TEST(ExtractTest, components_and_cavities_match_a_reference_labelling) {
    struct Counts {
        int64_t components = 0, largest = 0, cavities = 0, cavity_voxels = 0;
    };
    auto reference = [](const engine::LabelImage& image, int32_t k) {
        const auto& s = image.frame.size;
        auto offsets = [](int32_t c) {
            std::vector<std::array<int64_t, 3>> o;
            for (int64_t dz = -1; dz <= 1; ++dz)
                for (int64_t dy = -1; dy <= 1; ++dy)
                    for (int64_t dx = -1; dx <= 1; ++dx) {
                        const int64_t n = std::abs(dx) + std::abs(dy) + std::abs(dz);
                        if (n == 0 || (c == 6 && n > 1) || (c == 18 && n > 2)) continue;
                        o.push_back({dx, dy, dz});
                    }
            return o;
        };
        // Components of voxels with `value`, over the image padded by one background voxel.
        auto label = [&](bool value, int32_t c, std::vector<int64_t>& sizes,
                         bool& first_outside) {
            const std::array<int64_t, 3> p{s[0] + 2, s[1] + 2, s[2] + 2};
            auto inside = [&](int64_t x, int64_t y, int64_t z) {
                if (x < 1 || y < 1 || z < 1 || x > s[0] || y > s[1] || z > s[2]) return false;
                const int64_t v = image.frame.linear(x - 1, y - 1, z - 1);
                return image.labels[static_cast<size_t>(v)] != 0;
            };
            std::vector<char> seen(static_cast<size_t>(p[0] * p[1] * p[2]), 0);
            const auto o = offsets(c);
            for (int64_t v = 0; v < p[0] * p[1] * p[2]; ++v) {
                const int64_t x = v % p[0], y = (v / p[0]) % p[1], z = v / (p[0] * p[1]);
                if (seen[static_cast<size_t>(v)] || inside(x, y, z) != value) continue;
                std::vector<int64_t> queue{v};
                seen[static_cast<size_t>(v)] = 1;
                for (size_t q = 0; q < queue.size(); ++q) {
                    const int64_t w = queue[q];
                    const int64_t wx = w % p[0], wy = (w / p[0]) % p[1], wz = w / (p[0] * p[1]);
                    for (const auto& d : o) {
                        const int64_t nx = wx + d[0], ny = wy + d[1], nz = wz + d[2];
                        if (nx < 0 || ny < 0 || nz < 0 || nx >= p[0] || ny >= p[1] || nz >= p[2])
                            continue;
                        const int64_t u = nx + p[0] * (ny + p[1] * nz);
                        if (seen[static_cast<size_t>(u)] || inside(nx, ny, nz) != value) continue;
                        seen[static_cast<size_t>(u)] = 1;
                        queue.push_back(u);
                    }
                }
                if (sizes.empty()) first_outside = v == 0;
                sizes.push_back(static_cast<int64_t>(queue.size()));
            }
        };
        Counts c;
        std::vector<int64_t> objects, background;
        bool unused = false, outside_first = false;
        label(true, k, objects, unused);
        label(false, k == 6 ? 26 : 6, background, outside_first);
        c.components = static_cast<int64_t>(objects.size());
        for (const int64_t n : objects) c.largest = std::max(c.largest, n);
        EXPECT_TRUE(outside_first);  // the padding's corner starts the outside component
        c.cavities = static_cast<int64_t>(background.size()) - 1;
        for (size_t i = 1; i < background.size(); ++i) c.cavity_voxels += background[i];
        return c;
    };
    uint64_t state = 12345;
    auto next = [&] {
        state = state * 6364136223846793005ull + 1442695040888963407ull;
        return state >> 33;
    };
    for (int trial = 0; trial < 12; ++trial) {
        const double density = 0.2 + 0.05 * (trial % 6);
        auto image = engine::make_binary_image({18, 15, 13}, [&](auto, auto, auto) {
            return static_cast<double>(next() % 1000) < 1000.0 * density;
        });
        for (const int32_t k : {6, 26}) {
            stages::ExtractOptions o;
            o.connectivity = k;
            o.largest_component = false;  // components counted, nothing removed
            const auto r = stages::extract_object(image, 0, o);
            const Counts c = reference(image, k);
            EXPECT_EQ(r.report.components, c.components) << trial << " " << k;
            // Cavities of the whole object (all components kept), as the reference counts them.
            EXPECT_EQ(r.report.cavities, c.cavities) << trial << " " << k;
            EXPECT_EQ(r.report.filled_voxels, c.cavity_voxels) << trial << " " << k;
            o.largest_component = true;
            o.fill_cavities = false;
            const auto largest = stages::extract_object(image, 0, o);
            EXPECT_EQ(largest.report.object_voxels, c.largest) << trial << " " << k;
        }
    }
}
