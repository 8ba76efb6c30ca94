#include "stages/extract.h"

#include <algorithm>
#include <array>
#include <map>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

std::vector<std::array<int, 3>> neighbourhood(int32_t connectivity) {
    std::vector<std::array<int, 3>> offsets;
    for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                const int n = std::abs(dx) + std::abs(dy) + std::abs(dz);
                if (n == 0) continue;
                if (connectivity == 6 && n > 1) continue;
                if (connectivity == 18 && n > 2) continue;
                offsets.push_back({dx, dy, dz});
            }
    return offsets;
}

// Flood fill from `start` over voxels whose value is `from`, setting them to `to`; returns the
// number of voxels changed. In place on the mask (marks instead of a component map: the int32
// map per voxel would cost more than the mask itself).
int64_t flood(const engine::ImageFrame& frame, std::vector<uint8_t>& mask, int64_t start,
              uint8_t from, uint8_t to, const std::vector<std::array<int, 3>>& offsets,
              std::vector<int64_t>& stack) {
    const auto& s = frame.size;
    int64_t count = 0;
    mask[start] = to;
    stack.assign(1, start);
    while (!stack.empty()) {
        const int64_t v = stack.back();
        stack.pop_back();
        ++count;
        const int64_t x = v % s[0], y = (v / s[0]) % s[1], z = v / (s[0] * s[1]);
        for (const auto& o : offsets) {
            const int64_t nx = x + o[0], ny = y + o[1], nz = z + o[2];
            if (nx < 0 || ny < 0 || nz < 0 || nx >= s[0] || ny >= s[1] || nz >= s[2]) continue;
            const int64_t w = frame.linear(nx, ny, nz);
            if (mask[w] == from) {
                mask[w] = to;
                stack.push_back(w);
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

ExtractResult extract_object(const engine::LabelImage& image, int64_t label,
                             const ExtractOptions& options, const LabelBox* box) {
    const auto& f = image.frame;
    std::array<int64_t, 3> lo{f.size[0], f.size[1], f.size[2]}, hi{-1, -1, -1};
    int64_t count = 0;
    auto selected = [&](int32_t v) { return label == 0 ? v != 0 : v == label; };
    std::array<int64_t, 3> scan_lo{0, 0, 0}, scan_hi{f.size[0] - 1, f.size[1] - 1, f.size[2] - 1};
    if (box != nullptr) {
        for (int a = 0; a < 3; ++a) {
            scan_lo[a] = std::max<int64_t>(0, box->lo[a]);
            scan_hi[a] = std::min<int64_t>(f.size[a] - 1, box->hi[a]);
        }
    }
    for (int64_t z = scan_lo[2]; z <= scan_hi[2]; ++z)
        for (int64_t y = scan_lo[1]; y <= scan_hi[1]; ++y)
            for (int64_t x = scan_lo[0]; x <= scan_hi[0]; ++x) {
                if (!selected(image.labels[f.linear(x, y, z)])) continue;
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
                if (selected(image.labels[f.linear(x, y, z)]))
                    mask.data[mask.frame.linear(x - lo[0] + 1, y - lo[1] + 1, z - lo[2] + 1)] = 1;

    // Object components: mark each 1 → 2 while measuring it; the largest (first of equal size)
    // is re-marked 2 → 3 and kept, every other voxel still at 2 is removed.
    constexpr uint8_t kSeen = 2, kKeep = 3, kOutside = 4, kCavity = 5;
    auto& data = mask.data;
    std::vector<int64_t> stack;
    const auto object_offsets = neighbourhood(options.connectivity);
    int64_t best_start = -1, best_size = 0;
    for (int64_t v = 0; v < static_cast<int64_t>(data.size()); ++v) {
        if (data[v] != 1) continue;
        const int64_t size = flood(mask.frame, data, v, 1, kSeen, object_offsets, stack);
        ++rep.components;
        if (size > best_size) best_size = size, best_start = v;
    }
    if (options.largest_component)
        flood(mask.frame, data, best_start, kSeen, kKeep, object_offsets, stack);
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
        const auto background_offsets = neighbourhood(options.connectivity == 6 ? 26 : 6);
        flood(mask.frame, data, 0, 0, kOutside, background_offsets, stack);
        for (int64_t v = 0; v < static_cast<int64_t>(data.size()); ++v) {
            if (data[v] != 0) continue;
            rep.filled_voxels += flood(mask.frame, data, v, 0, kCavity, background_offsets, stack);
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
