#pragma once
/// `extract` (thesis §2.2.1): one object's voxels from a label image, its largest connected
/// component, cavities filled, cropped to its bounding box with a one-voxel background margin.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "engine/image.h"
#include "engine/object_record.h"

namespace voxsphere::stages {

struct ExtractOptions {
    int32_t connectivity = 6;        ///< object connectivity; the background uses the other one
    bool largest_component = true;   ///< drop all but the largest component
    bool fill_cavities = true;       ///< fill background components not reaching the border
};

struct ExtractResult {
    engine::VoxelMask mask;          ///< cropped, margin of one background voxel on every side
    engine::ExtractReport report;
};

/// Where a label is in an image: its voxel count and bounding box (inclusive index ranges), and
/// optionally the label's voxels in the box (crop_label), so that the image itself is not needed.
struct LabelBox {
    int64_t label = 0;
    int64_t voxels = 0;
    std::array<int64_t, 3> lo{0, 0, 0}, hi{-1, -1, -1};
    /// Empty, or crop_label's bits of this box (not owned: the words must outlive the box's
    /// use). When set, extract_object reads the object from them and uses only the image's
    /// frame: the image's labels may be empty.
    std::span<const uint64_t> selected;
};

/// Non-zero labels of the image with their voxel counts and bounding boxes, ascending by label;
/// one pass over the image, so that extracting each of many labels scans only its box.
[[nodiscard]] std::vector<LabelBox> label_boxes(const engine::LabelImage& image);

/// Number of 64-bit words of crop_label's bits for `box`: one bit per voxel of the box.
[[nodiscard]] size_t crop_words(const LabelBox& box);

/// The voxels of `box` that extract_object selects for `label` (equal to it; label 0: every
/// non-zero voxel), one bit per voxel of the box: voxel (x, y, z) of the image is bit i % 64 of
/// word i / 64, i = (x − lo) + nx ((y − lo) + ny (z − lo)), n = hi − lo + 1. What an object
/// needs of its image, in 1/32 of the image's bytes per box voxel: the engine keeps these and
/// not the image while the object is in flight.
/// \pre the box lies inside the image and holds every voxel of the label (from label_boxes).
[[nodiscard]] std::vector<uint64_t> crop_label(const engine::LabelImage& image, int64_t label,
                                               const LabelBox& box);

/// The voxels of `image` equal to `label` (label 0: every non-zero voxel, i.e. `--binary`).
/// `box`, if given, must contain every voxel of the label (from label_boxes); only it is scanned,
/// in `box->selected` when set (crop_label of the same image and label), else in the image.
/// The result does not depend on which of the three is scanned.
/// Components: 6-connectivity = face neighbours, 26 = face, edge and corner neighbours; the
/// background of a 6-object is 26-connected and vice versa. Ties between equally large
/// components go to the one with the lowest first voxel (x fastest order).
/// \throws engine::InvalidInput "label L: empty mask" if no voxel carries the label.
[[nodiscard]] ExtractResult extract_object(const engine::LabelImage& image, int64_t label,
                                           const ExtractOptions& options = {},
                                           const LabelBox* box = nullptr);


}  // namespace voxsphere::stages
