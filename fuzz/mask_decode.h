#pragma once
/// Decoding of fuzz bytes into a small voxel mask and stage options, and the property the mask
/// target checks (fuzz/mask_topology_fuzz.cpp;
/// tests/stages/fuzz_regression_test.cpp replays findings with it).
///
/// Layout: byte 0 = options (bit 0: connectivity 26, bits 1-2: repair mode off|fill|cut|minimal,
/// bit 3: alternate diagonals, bit 4: fill cavities), bytes 1-3 = size − 1 of each axis modulo 16
/// (so 1…16), then one bit per voxel, x fastest (missing bytes are background). The mask gets the
/// one-voxel background margin the stages expect, so it is at most 18³ with at most 16³ inside.
#include <array>
#include <cstddef>
#include <cstdint>

#include <exception>
#include <string>

#include "engine/image.h"
#include "stages/extract.h"
#include "stages/repair.h"
#include "stages/surface.h"
#include "stages/topology.h"

namespace voxsphere::fuzz {

struct DecodedMask {
    engine::LabelImage image;  ///< the voxels as label 1 in an image with the margin
    int32_t connectivity = 6;
    stages::RepairMode repair = stages::RepairMode::off;
    stages::Diagonal diagonal = stages::Diagonal::parallel;
    bool fill_cavities = false;
};

inline DecodedMask decode_mask(const uint8_t* data, size_t size) {
    DecodedMask d;
    const uint8_t flags = size > 0 ? data[0] : 0;
    d.connectivity = (flags & 1) ? 26 : 6;
    constexpr std::array<stages::RepairMode, 4> modes{stages::RepairMode::off, stages::RepairMode::fill,
                                                      stages::RepairMode::cut,
                                                      stages::RepairMode::minimal};
    d.repair = modes[(flags >> 1) & 3];
    d.diagonal = (flags & 8) ? stages::Diagonal::alternate : stages::Diagonal::parallel;
    d.fill_cavities = (flags & 16) != 0;
    std::array<int64_t, 3> n{1, 1, 1};
    for (size_t a = 0; a < 3; ++a) n[a] = 1 + (size > 1 + a ? data[1 + a] % 16 : 0);
    auto& im = d.image;
    im.frame.size = {n[0] + 2, n[1] + 2, n[2] + 2};
    im.labels.assign(static_cast<size_t>(im.frame.voxel_count()), 0);
    size_t bit = 0;
    for (int64_t z = 0; z < n[2]; ++z)
        for (int64_t y = 0; y < n[1]; ++y)
            for (int64_t x = 0; x < n[0]; ++x, ++bit) {
                const size_t byte = 4 + bit / 8;
                if (byte < size && ((data[byte] >> (bit % 8)) & 1))
                    im.labels[static_cast<size_t>(im.frame.linear(x + 1, y + 1, z + 1))] = 1;
            }
    return d;
}

/// The property of fuzz/mask_topology_fuzz.cpp: extract → repair (unless off) → surface →
/// topology never crashes, throws only with a message, repair gives a ball, every triangle index
/// is a vertex, and the surface is a sphere exactly when the voxel object is a ball without
/// surface pinches. \returns "" when it holds, else what failed.
inline std::string mask_property(const uint8_t* data, size_t size) {
    const DecodedMask d = decode_mask(data, size);
    engine::VoxelMask mask;
    try {
        stages::ExtractOptions eo;
        eo.connectivity = d.connectivity;
        eo.fill_cavities = d.fill_cavities;
        mask = stages::extract_object(d.image, 1, eo).mask;
    } catch (const std::exception& e) {
        return std::string(e.what()).empty() ? "extract: empty message" : "";
    }
    if (d.repair != stages::RepairMode::off) {
        stages::RepairOptions ro;
        ro.mode = d.repair;
        ro.connectivity = d.connectivity;
        try {
            mask = stages::repair_topology(mask, ro).mask;
        } catch (const std::exception& e) {
            return std::string(e.what()).empty() ? "repair: empty message" : "";
        }
        if (!stages::voxel_topology(mask, d.connectivity).is_ball()) return "repair gave no ball";
    }
    const bool ball = stages::voxel_topology(mask, d.connectivity).is_ball() &&
                      stages::surface_pinches(mask, d.connectivity) == 0;
    stages::SurfaceOptions so;
    so.connectivity = d.connectivity;
    so.diagonal = d.diagonal;
    engine::Surface surface;
    try {
        surface = stages::build_surface(mask, so);
    } catch (const std::exception& e) {
        return ball ? std::string("surface of a ball refused: ") + e.what() : "";
    }
    for (const int32_t v : surface.triangles)
        if (v < 0 || v >= surface.vertex_count()) return "triangle index out of range";
    const auto report = stages::analyze_topology(surface.triangles, surface.vertex_count());
    if (report.is_sphere() != ball)
        return std::string("surface is ") + (report.is_sphere() ? "" : "not ") +
               "a sphere, voxel object is " + (ball ? "" : "not ") + "a ball without pinches";
    return "";
}

}  // namespace voxsphere::fuzz
