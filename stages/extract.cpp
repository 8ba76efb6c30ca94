#include "stages/extract.h"

#include <algorithm>
#include <array>
#include <cstdlib>
#include <map>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

// The rows next to a voxel's row (dy, dz ≠ 0, 0) under a connectivity, each with how far its
// neighbours reach along x: a voxel (x, y, z) has the neighbours x − reach … x + reach in row
// (y + dy, z + dz). 6: the four face rows, reach 0; 18: those with reach 1 and the four edge
// rows with reach 0; 26: all eight rows, reach 1.
struct Row {
    int dy, dz, reach;
};

std::vector<Row> neighbour_rows(int32_t connectivity) {
    std::vector<Row> rows;
    for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy) {
            const int n = std::abs(dy) + std::abs(dz);
            if (n == 0) continue;
            if (connectivity == 6 && n > 1) continue;
            const int reach = connectivity == 6 ? 0 : connectivity == 18 ? (n == 1 ? 1 : 0) : 1;
            rows.push_back({dy, dz, reach});
        }
    return rows;
}

// Flood fill from `start` over voxels whose value is `from`, setting them to `to`; returns the
// number of voxels changed. In place on the mask (marks instead of a component map: the int32
// map per voxel would cost more than the mask itself). By runs along x: a popped seed is
// extended to its whole run, which is marked, and each neighbour row pushes one seed per run
// of `from` voxels it has beside it. The stack holds seeds of runs, not voxels: a voxel-wise
// fill of a large background region keeps a good part of the region on its stack (8 bytes a
// voxel), more than the mask.
int64_t flood(const engine::ImageFrame& frame, std::vector<uint8_t>& mask, int64_t start,
              uint8_t from, uint8_t to, const std::vector<Row>& rows,
              std::vector<int64_t>& stack) {
    const auto& s = frame.size;
    int64_t count = 0;
    stack.assign(1, start);
    while (!stack.empty()) {
        const int64_t v = stack.back();
        stack.pop_back();
        if (mask[v] != from) continue;  // reached from another run meanwhile
        const int64_t x = v % s[0], y = (v / s[0]) % s[1], z = v / (s[0] * s[1]);
        const int64_t row = v - x;
        int64_t x0 = x, x1 = x;
        while (x0 > 0 && mask[row + x0 - 1] == from) --x0;
        while (x1 + 1 < s[0] && mask[row + x1 + 1] == from) ++x1;
        for (int64_t i = x0; i <= x1; ++i) mask[row + i] = to;
        count += x1 - x0 + 1;
        for (const Row& r : rows) {
            const int64_t ny = y + r.dy, nz = z + r.dz;
            if (ny < 0 || nz < 0 || ny >= s[1] || nz >= s[2]) continue;
            const int64_t other = frame.linear(0, ny, nz);
            const int64_t lo = std::max<int64_t>(0, x0 - r.reach);
            const int64_t hi = std::min<int64_t>(s[0] - 1, x1 + r.reach);
            for (int64_t i = lo; i <= hi; ++i) {
                if (mask[other + i] != from) continue;
                stack.push_back(other + i);
                while (i + 1 <= hi && mask[other + i + 1] == from) ++i;
            }
        }
    }
    return count;
}

}  // namespace

std::vector<LabelBox> label_boxes(const engine::LabelImage& image) {
    std::map<int64_t, LabelBox> boxes;
    const auto& f = image.frame;
    LabelBox* last = nullptr;  // runs of one label are common: skip the map lookup
    for (int64_t z = 0; z < f.size[2]; ++z)
        for (int64_t y = 0; y < f.size[1]; ++y)
            for (int64_t x = 0; x < f.size[0]; ++x) {
                const int32_t v = image.labels[f.linear(x, y, z)];
                if (v == 0) continue;
                if (last == nullptr || last->label != v) {
                    auto [it, fresh] = boxes.try_emplace(v);
                    last = &it->second;
                    if (fresh) {
                        last->label = v;
                        last->lo = {x, y, z};
                        last->hi = {x, y, z};
                    }
                }
                ++last->voxels;
                last->lo = {std::min(last->lo[0], x), std::min(last->lo[1], y),
                            std::min(last->lo[2], z)};
                last->hi = {std::max(last->hi[0], x), std::max(last->hi[1], y),
                            std::max(last->hi[2], z)};
            }
    std::vector<LabelBox> out;
    out.reserve(boxes.size());
    for (auto& [label, box] : boxes) out.push_back(box);
    return out;
}

namespace {
/// Whether a voxel of value `v` belongs to the object of `label` (label 0: every non-zero voxel).
bool of_label(int32_t v, int64_t label) { return label == 0 ? v != 0 : v == label; }
}  // namespace

size_t crop_words(const LabelBox& box) {
    int64_t n = 1;
    for (int a = 0; a < 3; ++a) n *= std::max<int64_t>(0, box.hi[a] - box.lo[a] + 1);
    return static_cast<size_t>((n + 63) / 64);
}

std::vector<uint64_t> crop_label(const engine::LabelImage& image, int64_t label,
                                 const LabelBox& box) {
    const auto& f = image.frame;
    std::vector<uint64_t> bits(crop_words(box), 0);
    int64_t i = 0;
    for (int64_t z = box.lo[2]; z <= box.hi[2]; ++z)
        for (int64_t y = box.lo[1]; y <= box.hi[1]; ++y) {
            const int32_t* row = &image.labels[static_cast<size_t>(f.linear(0, y, z))];
            for (int64_t x = box.lo[0]; x <= box.hi[0]; ++x, ++i) {
                if (of_label(row[x], label))
                    bits[static_cast<size_t>(i >> 6)] |= uint64_t{1} << (i & 63);
            }
        }
    return bits;
}

ExtractResult extract_object(const engine::LabelImage& image, int64_t label,
                             const ExtractOptions& options, const LabelBox* box) {
    const auto& f = image.frame;
    std::array<int64_t, 3> lo{f.size[0], f.size[1], f.size[2]}, hi{-1, -1, -1};
    int64_t count = 0;
    std::array<int64_t, 3> scan_lo{0, 0, 0}, scan_hi{f.size[0] - 1, f.size[1] - 1, f.size[2] - 1};
    if (box != nullptr) {
        for (int a = 0; a < 3; ++a) {
            scan_lo[a] = std::max<int64_t>(0, box->lo[a]);
            scan_hi[a] = std::min<int64_t>(f.size[a] - 1, box->hi[a]);
        }
    }
    const bool cropped = box != nullptr && !box->selected.empty();
    if (cropped && box->selected.size() != crop_words(*box))
        throw engine::InvalidInput("extract: the box's bits do not match its size");
    // Whether image voxel (x, y, z), inside the scanned range, belongs to the object.
    std::array<int64_t, 2> crop_n{0, 0};
    if (cropped) crop_n = {box->hi[0] - box->lo[0] + 1, box->hi[1] - box->lo[1] + 1};
    auto selected = [&](int64_t x, int64_t y, int64_t z) {
        if (cropped) {
            const int64_t i = (x - box->lo[0]) + crop_n[0] * ((y - box->lo[1]) +
                                                              crop_n[1] * (z - box->lo[2]));
            return (box->selected[static_cast<size_t>(i >> 6)] >> (i & 63) & 1) != 0;
        }
        return of_label(image.labels[static_cast<size_t>(f.linear(x, y, z))], label);
    };
    for (int64_t z = scan_lo[2]; z <= scan_hi[2]; ++z)
        for (int64_t y = scan_lo[1]; y <= scan_hi[1]; ++y)
            for (int64_t x = scan_lo[0]; x <= scan_hi[0]; ++x) {
                if (!selected(x, y, z)) continue;
                ++count;
                lo = {std::min(lo[0], x), std::min(lo[1], y), std::min(lo[2], z)};
                hi = {std::max(hi[0], x), std::max(hi[1], y), std::max(hi[2], z)};
            }
    const std::string what = label == 0 ? std::string("non-zero voxels")
                                        : "label " + std::to_string(label);
    if (count == 0) throw engine::InvalidInput(what + ": empty mask");

    ExtractResult result;
    auto& mask = result.mask;
    auto& rep = result.report;
    rep.input_voxels = count;
    // Crop with a margin of one background voxel so that the surface closes at the border.
    for (int a = 0; a < 3; ++a) {
        mask.index_offset[a] = lo[a] - 1;
        mask.frame.size[a] = hi[a] - lo[a] + 3;
    }
    mask.frame.spacing = f.spacing;
    mask.frame.direction = f.direction;
    mask.frame.origin = f.to_physical(static_cast<double>(mask.index_offset[0]),
                                      static_cast<double>(mask.index_offset[1]),
                                      static_cast<double>(mask.index_offset[2]));
    mask.data.assign(static_cast<size_t>(mask.frame.voxel_count()), 0);
    for (int64_t z = lo[2]; z <= hi[2]; ++z)
        for (int64_t y = lo[1]; y <= hi[1]; ++y)
            for (int64_t x = lo[0]; x <= hi[0]; ++x)
                if (selected(x, y, z))
                    mask.data[mask.frame.linear(x - lo[0] + 1, y - lo[1] + 1, z - lo[2] + 1)] = 1;

    // Object components: mark each 1 → 2 while measuring it; the largest (first of equal size)
    // is re-marked 2 → 3 and kept, every other voxel still at 2 is removed.
    constexpr uint8_t kSeen = 2, kKeep = 3, kOutside = 4, kCavity = 5;
    auto& data = mask.data;
    std::vector<int64_t> stack;
    const auto object_rows = neighbour_rows(options.connectivity);
    int64_t best_start = -1, best_size = 0;
    for (int64_t v = 0; v < static_cast<int64_t>(data.size()); ++v) {
        if (data[v] != 1) continue;
        const int64_t size = flood(mask.frame, data, v, 1, kSeen, object_rows, stack);
        ++rep.components;
        if (size > best_size) best_size = size, best_start = v;
    }
    if (options.largest_component)
        flood(mask.frame, data, best_start, kSeen, kKeep, object_rows, stack);
    for (auto& d : data) {
        if (d == kSeen && options.largest_component) {
            d = 0;
            ++rep.removed_voxels;
        } else if (d == kSeen || d == kKeep) {
            d = 1;
        }
    }
    if (options.fill_cavities) {
        // The margin makes voxel 0 background and on the border: its component is the outside.
        const auto background_rows = neighbour_rows(options.connectivity == 6 ? 26 : 6);
        flood(mask.frame, data, 0, 0, kOutside, background_rows, stack);
        for (int64_t v = 0; v < static_cast<int64_t>(data.size()); ++v) {
            if (data[v] != 0) continue;
            rep.filled_voxels += flood(mask.frame, data, v, 0, kCavity, background_rows, stack);
            ++rep.cavities;
        }
        for (auto& d : data) d = d == kOutside ? 0 : 1;
    }
    rep.object_voxels = rep.input_voxels - rep.removed_voxels + rep.filled_voxels;
    rep.voxel_volume = static_cast<double>(rep.object_voxels) * f.spacing[0] * f.spacing[1] *
                       f.spacing[2];
    // After largest_component=false the mask may hold several components; the bounding box is
    // kept as is (not re-cropped) so that index_offset stays meaningful.
    return result;
}

}  // namespace voxsphere::stages
