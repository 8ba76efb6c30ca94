#include "stages/surface.h"

#include <algorithm>
#include <array>
#include <bit>
#include <string>
#include <vector>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

// Face directions: 0 +x, 1 −x, 2 +y, 3 −y, 4 +z, 5 −z.
constexpr std::array<std::array<int, 3>, 6> kNormal{
    {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}}};

// Corners of face `dir` of voxel (x,y,z) as lattice offsets, counter-clockwise seen from outside
// (right-handed index frame): e.g. +x uses the (y, z) basis, since y × z = x.
constexpr std::array<std::array<std::array<int, 3>, 4>, 6> kCorner{{
    {{{1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}}},  // +x
    {{{0, 0, 0}, {0, 0, 1}, {0, 1, 1}, {0, 1, 0}}},  // −x
    {{{0, 1, 0}, {0, 1, 1}, {1, 1, 1}, {1, 1, 0}}},  // +y
    {{{0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}}},  // −y
    {{{0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}},  // +z
    {{{0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}}},  // −z
}};

// Axis direction (0..5 as kNormal) of the lattice step from corner a to corner b of a face.
constexpr int step_direction(const std::array<int, 3>& a, const std::array<int, 3>& b) {
    for (int axis = 0; axis < 3; ++axis) {
        const int d = b[axis] - a[axis];
        if (d == 1) return 2 * axis;
        if (d == -1) return 2 * axis + 1;
    }
    return -1;
}

// Components among the eight voxels of a 2×2×2 block (bit b = voxel (b&1, b>>1&1, b>>2&1)),
// for the set bits of `config`, under face adjacency (6) or any adjacency (18/26: every pair of
// voxels in a block shares at least a corner).
constexpr std::array<int8_t, 256> block_components_6() {
    std::array<int8_t, 256> table{};
    for (int config = 0; config < 256; ++config) {
        int seen = 0, count = 0;
        for (int start = 0; start < 8; ++start) {
            if (!(config >> start & 1) || (seen >> start & 1)) continue;
            ++count;
            int stack = 1 << start;
            seen |= stack;
            while (stack != 0) {
                const int v = std::countr_zero(static_cast<unsigned>(stack));
                stack &= stack - 1;
                for (int axis = 0; axis < 3; ++axis) {
                    const int w = v ^ (1 << axis);
                    if ((config >> w & 1) && !(seen >> w & 1)) {
                        seen |= 1 << w;
                        stack |= 1 << w;
                    }
                }
            }
        }
        table[config] = static_cast<int8_t>(count);
    }
    return table;
}
constexpr auto kBlockComponents6 = block_components_6();

struct Incidence {
    int32_t face;      // global face index
    int8_t slot;       // which corner of the face is this lattice point
    int8_t e_next;     // direction to the next corner
    int8_t e_prev;     // direction to the previous corner
    int64_t object;    // object voxel of the face
    int64_t background;
};

}  // namespace

engine::Surface build_surface(const engine::VoxelMask& mask, const SurfaceOptions& options) {
    const auto& frame = mask.frame;
    const int64_t nx = frame.size[0], ny = frame.size[1], nz = frame.size[2];
    const auto& m = mask.data;
    auto at = [&](int64_t x, int64_t y, int64_t z) -> bool {
        return x >= 0 && y >= 0 && z >= 0 && x < nx && y < ny && z < nz &&
               m[frame.linear(x, y, z)] != 0;
    };

    // Faces: per voxel, a 6-bit set of boundary directions and the index of its first face.
    std::vector<uint8_t> face_bits(m.size(), 0);
    std::vector<int32_t> face_first(m.size(), 0);
    int64_t face_count = 0;
    for (int64_t z = 0; z < nz; ++z)
        for (int64_t y = 0; y < ny; ++y)
            for (int64_t x = 0; x < nx; ++x) {
                const int64_t v = frame.linear(x, y, z);
                if (m[v] == 0) continue;
                if (x == 0 || y == 0 || z == 0 || x == nx - 1 || y == ny - 1 || z == nz - 1)
                    throw engine::InvalidInput("surface: object touches the mask border "
                                               "(a background margin is required)");
                uint8_t bits = 0;
                for (int d = 0; d < 6; ++d)
                    if (!at(x + kNormal[d][0], y + kNormal[d][1], z + kNormal[d][2]))
                        bits = static_cast<uint8_t>(bits | (1u << d));
                face_bits[v] = bits;
                face_first[v] = static_cast<int32_t>(face_count);
                face_count += std::popcount(static_cast<unsigned>(bits));
                if (face_count > INT32_MAX / 4)
                    throw engine::InvalidInput("surface: too many faces");
            }
    auto face_index = [&](int64_t voxel, int dir) {
        return face_first[voxel] +
               std::popcount(static_cast<unsigned>(face_bits[voxel] & ((1u << dir) - 1u)));
    };

    // Vertices: one per cycle of faces around each lattice point (Alg. 1, with splitting).
    std::vector<int32_t> corner_vertex(static_cast<size_t>(face_count) * 4, -1);
    std::vector<int32_t> fan_offsets{0};  // per vertex, its (face*4 + slot) entries ccw
    std::vector<int32_t> fan;
    std::vector<int32_t> lattice;
    fan.reserve(static_cast<size_t>(face_count) * 4);
    int64_t split_extra = 0, inconsistent = 0;
    std::array<int64_t, 3> first_inconsistent{0, 0, 0};
    const bool object26 = options.connectivity == 26;

    std::vector<Incidence> inc;
    std::vector<char> used;
    for (int64_t k = 0; k <= nz; ++k)
        for (int64_t j = 0; j <= ny; ++j)
            for (int64_t i = 0; i <= nx; ++i) {
                int config = 0;
                for (int b = 0; b < 8; ++b)
                    if (at(i - 1 + (b & 1), j - 1 + (b >> 1 & 1), k - 1 + (b >> 2 & 1)))
                        config |= 1 << b;
                if (config == 0 || config == 255) continue;
                inc.clear();
                for (int d = 0; d < 6; ++d)
                    for (int s = 0; s < 4; ++s) {
                        const auto& c = kCorner[d][s];
                        const int64_t x = i - c[0], y = j - c[1], z = k - c[2];
                        if (!at(x, y, z)) continue;
                        const int64_t v = frame.linear(x, y, z);
                        if (!(face_bits[v] >> d & 1)) continue;
                        const auto& cn = kCorner[d][(s + 1) % 4];
                        const auto& cp = kCorner[d][(s + 3) % 4];
                        inc.push_back({face_index(v, d), static_cast<int8_t>(s),
                                       static_cast<int8_t>(step_direction(c, cn)),
                                       static_cast<int8_t>(step_direction(c, cp)), v,
                                       frame.linear(x + kNormal[d][0], y + kNormal[d][1],
                                                    z + kNormal[d][2])});
                    }
                used.assign(inc.size(), 0);
                int cycles = 0;
                for (size_t start = 0; start < inc.size(); ++start) {
                    if (used[start]) continue;
                    const auto vertex = static_cast<int32_t>(fan_offsets.size() - 1);
                    ++cycles;
                    size_t cur = start;
                    do {
                        used[cur] = 1;
                        corner_vertex[static_cast<size_t>(inc[cur].face) * 4 + inc[cur].slot] =
                            vertex;
                        fan.push_back(inc[cur].face * 4 + inc[cur].slot);
                        // The next face counter-clockwise shares the edge to our previous corner.
                        size_t next = inc.size();
                        int candidates = 0;
                        for (size_t g = 0; g < inc.size(); ++g) {
                            if (inc[g].e_next != inc[cur].e_prev) continue;
                            ++candidates;
                            const bool same = object26 ? inc[g].background == inc[cur].background
                                                       : inc[g].object == inc[cur].object;
                            if (next == inc.size() || same) next = g;
                        }
                        if (candidates == 0 || next == inc.size())
                            throw engine::TopologyError("surface: open edge at lattice point (" +
                                                        std::to_string(i) + "," +
                                                        std::to_string(j) + "," +
                                                        std::to_string(k) + ")");
                        cur = next;
                    } while (cur != start);
                    fan_offsets.push_back(static_cast<int32_t>(fan.size()));
                    lattice.push_back(static_cast<int32_t>(i + mask.index_offset[0]));
                    lattice.push_back(static_cast<int32_t>(j + mask.index_offset[1]));
                    lattice.push_back(static_cast<int32_t>(k + mask.index_offset[2]));
                }
                split_extra += cycles - 1;
                const int objects = object26 ? 1 : kBlockComponents6[config];
                const int backgrounds = object26 ? kBlockComponents6[255 ^ config] : 1;
                if (cycles != objects + backgrounds - 1) {
                    if (inconsistent == 0)
                        first_inconsistent = {i + mask.index_offset[0], j + mask.index_offset[1],
                                              k + mask.index_offset[2]};
                    ++inconsistent;
                }
                if (static_cast<int64_t>(fan_offsets.size()) - 1 > options.max_vertices)
                    throw engine::InvalidInput(
                        "surface: more than surface.max_vertices = " +
                        std::to_string(options.max_vertices) + " vertices");
            }
    if (inconsistent > 0) {
        std::string where = "(";  // built in steps: GCC 12 -Wrestrict false positive
        where += std::to_string(first_inconsistent[0]) + ",";
        where += std::to_string(first_inconsistent[1]) + ",";
        where += std::to_string(first_inconsistent[2]) + ")";
        if (object26)
            throw engine::TopologyError(
                "not a 2-manifold under 26-connectivity: object voxels meet only at a corner at " +
                std::to_string(inconsistent) + " lattice point(s), first at corner " + where +
                " (pinch)");
        throw engine::TopologyError(
            "not genus 0 under 6-connectivity: background voxels meet only at a corner at " +
            std::to_string(inconsistent) + " lattice point(s), first at corner " + where +
            " (tunnels through the object; --connectivity 26 closes them)");
    }

    engine::Surface surface;
    const auto nv = static_cast<int32_t>(fan_offsets.size() - 1);
    surface.split_vertices = split_extra;
    surface.lattice = std::move(lattice);
    surface.vertices.resize(static_cast<size_t>(nv) * 3);
    for (int32_t v = 0; v < nv; ++v) {
        const auto p = frame.to_physical(
            static_cast<double>(surface.lattice[3 * v] - mask.index_offset[0]) - 0.5,
            static_cast<double>(surface.lattice[3 * v + 1] - mask.index_offset[1]) - 0.5,
            static_cast<double>(surface.lattice[3 * v + 2] - mask.index_offset[2]) - 0.5);
        for (int a = 0; a < 3; ++a) surface.vertices[3 * static_cast<size_t>(v) + a] = p[a];
    }
    const bool mirrored = frame.direction_determinant() < 0.0;

    surface.quads.resize(static_cast<size_t>(face_count) * 4);
    surface.triangles.resize(static_cast<size_t>(face_count) * 6);
    for (int64_t f = 0; f < face_count; ++f) {
        std::array<int32_t, 4> q{corner_vertex[4 * f], corner_vertex[4 * f + 1],
                                 corner_vertex[4 * f + 2], corner_vertex[4 * f + 3]};
        bool through_first = true;
        if (options.diagonal == Diagonal::alternate) {
            const int32_t* l = &surface.lattice[3 * static_cast<size_t>(q[0])];
            through_first = ((l[0] + l[1] + l[2]) & 1) == 0;
        }
        if (mirrored) q = {q[0], q[3], q[2], q[1]};  // keeps q[0] and the diagonal q[0]–q[2]
        for (int c = 0; c < 4; ++c) surface.quads[4 * f + c] = q[c];
        int32_t* t = &surface.triangles[6 * f];
        if (through_first) {
            t[0] = q[0], t[1] = q[1], t[2] = q[2], t[3] = q[0], t[4] = q[2], t[5] = q[3];
        } else {
            t[0] = q[0], t[1] = q[1], t[2] = q[3], t[3] = q[1], t[4] = q[2], t[5] = q[3];
        }
    }

    // Rings: for each face around the vertex (ccw), its next corner (edge) and opposite corner
    // (diagonal); the next face's edge neighbour is this face's previous corner.
    auto& ring = surface.ring;
    ring.offsets.resize(static_cast<size_t>(nv) + 1);
    ring.neighbors.resize(fan.size() * 2);
    for (int32_t v = 0; v <= nv; ++v) ring.offsets[v] = 2 * fan_offsets[v];
    for (int32_t v = 0; v < nv; ++v) {
        int32_t* out = &ring.neighbors[static_cast<size_t>(ring.offsets[v])];
        const int32_t b = fan_offsets[v], e = fan_offsets[v + 1];
        for (int32_t p = b; p < e; ++p) {
            const int32_t face = fan[p] / 4, slot = fan[p] % 4;
            out[2 * (p - b)] = corner_vertex[4 * face + (slot + 1) % 4];
            out[2 * (p - b) + 1] = corner_vertex[4 * face + (slot + 2) % 4];
        }
        if (mirrored) {  // counter-clockwise in physical space: reverse, keep the first entry
            std::reverse(out + 1, out + 2 * (e - b));
        }
    }
    return surface;
}

}  // namespace voxsphere::stages
