#include "stages/surface.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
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

    // Faces: per voxel, a 6-bit set of boundary directions; faces are numbered in voxel order,
    // and the index of the first face of every kFaceBlock-th voxel is kept (1.5 bytes a voxel of
    // the box in all; an index per voxel would take 5).
    constexpr int64_t kFaceBlock = 8;  // the bytes of one uint64_t: one popcount per block
    std::vector<uint8_t> face_bits((m.size() + kFaceBlock - 1) / kFaceBlock * kFaceBlock, 0);
    std::vector<int32_t> block_first((m.size() + kFaceBlock - 1) / kFaceBlock, 0);
    std::vector<int64_t> face_voxel;
    std::vector<int8_t> face_dir;
    int64_t face_count = 0;
    for (int64_t z = 0; z < nz; ++z)
        for (int64_t y = 0; y < ny; ++y)
            for (int64_t x = 0; x < nx; ++x) {
                const int64_t v = frame.linear(x, y, z);
                if (v % kFaceBlock == 0)
                    block_first[static_cast<size_t>(v / kFaceBlock)] =
                        static_cast<int32_t>(face_count);
                if (m[v] == 0) continue;
                if (x == 0 || y == 0 || z == 0 || x == nx - 1 || y == ny - 1 || z == nz - 1)
                    throw engine::InvalidInput("surface: object touches the mask border "
                                               "(a background margin is required)");
                uint8_t bits = 0;
                for (int d = 0; d < 6; ++d)
                    if (!at(x + kNormal[d][0], y + kNormal[d][1], z + kNormal[d][2]))
                        bits = static_cast<uint8_t>(bits | (1u << d));
                face_bits[v] = bits;
                for (int d = 0; d < 6; ++d)
                    if (bits >> d & 1) {
                        face_voxel.push_back(v);
                        face_dir.push_back(static_cast<int8_t>(d));
                    }
                face_count += std::popcount(static_cast<unsigned>(bits));
                if (face_count > INT32_MAX / 4)
                    throw engine::InvalidInput("surface: too many faces");
            }
    auto face_index = [&](int64_t voxel, int dir) {
        const int64_t block = voxel / kFaceBlock, before = voxel % kFaceBlock;
        uint64_t word = 0;  // the block's bytes, those of the voxels before `voxel` kept
        std::memcpy(&word, &face_bits[static_cast<size_t>(block * kFaceBlock)], sizeof word);
        if (before == 0)
            word = 0;
        else if constexpr (std::endian::native == std::endian::little)
            word &= (uint64_t{1} << (8 * before)) - 1;
        else
            word &= ~uint64_t{0} << (8 * (kFaceBlock - before));
        return block_first[static_cast<size_t>(block)] + std::popcount(word) +
               std::popcount(static_cast<unsigned>(face_bits[voxel] & ((1u << dir) - 1u)));
    };

    // Vertices: one per cycle of faces around each lattice point (Alg. 1, with splitting).
    std::vector<int32_t> corner_vertex(static_cast<size_t>(face_count) * 4, -1);
    std::vector<int32_t> fan_offsets{0};  // per vertex, its (face*4 + slot) entries ccw
    std::vector<int32_t> fan;
    std::vector<int32_t> lattice;
    fan.reserve(static_cast<size_t>(face_count) * 4);
    int64_t split_extra = 0, inconsistent = 0;
    bool critical_edges = false;  // an edge shared by four boundary faces was seen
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
                        if (candidates > 1) critical_edges = true;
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
            ": a tunnel through the object, or a background pocket pinched at a corner (neither "
            "under --connectivity 26)");
    }

    // Where two object voxels meet only along an edge and neither end of the edge was split, the
    // two sheets through the edge join the same two vertices (a doubled edge: a 2-manifold, but
    // not a simplicial one). One sheet gets a new vertex at the edge's midpoint, so that every
    // edge of the triangulation is shared by exactly two triangles; the Euler characteristic
    // then decides the genus.
    struct Insert {
        int32_t face, slot, vertex;  // `vertex` goes between corners slot and slot+1 of face
    };
    std::vector<Insert> inserts;
    std::vector<std::array<int32_t, 2>> midpoint_ends;
    const auto nv0 = static_cast<int32_t>(fan_offsets.size() - 1);
    if (critical_edges) {
        struct EdgeUse {
            int32_t lo, hi, face, slot;
        };
        std::vector<EdgeUse> uses;
        uses.reserve(static_cast<size_t>(face_count) * 4);
        for (int32_t f = 0; f < static_cast<int32_t>(face_count); ++f)
            for (int32_t sl = 0; sl < 4; ++sl) {
                const int32_t a = corner_vertex[4 * f + sl], b = corner_vertex[4 * f + (sl + 1) % 4];
                uses.push_back({std::min(a, b), std::max(a, b), f, sl});
            }
        std::sort(uses.begin(), uses.end(), [](const EdgeUse& x, const EdgeUse& y) {
            return x.lo != y.lo ? x.lo < y.lo : x.hi != y.hi ? x.hi < y.hi : x.face < y.face;
        });
        auto sheet_of = [&](int32_t f) {
            const int64_t v = face_voxel[f];
            if (!object26) return v;
            const int d = face_dir[f];
            const int64_t x = v % nx, y = (v / nx) % ny, z = v / (nx * ny);
            return frame.linear(x + kNormal[d][0], y + kNormal[d][1], z + kNormal[d][2]);
        };
        for (size_t i = 0; i < uses.size();) {
            size_t j = i;
            while (j < uses.size() && uses[j].lo == uses[i].lo && uses[j].hi == uses[i].hi) ++j;
            if (j - i == 4) {
                // The sheet wrapping the voxel with the lower index gets the midpoint: under 26 a
                // sheet is the two faces of one background voxel, under 6 of one object voxel.
                int64_t key = INT64_MAX;
                for (size_t u = i; u < j; ++u) key = std::min(key, sheet_of(uses[u].face));
                const int32_t mid = nv0 + static_cast<int32_t>(midpoint_ends.size());
                midpoint_ends.push_back({uses[i].lo, uses[i].hi});
                for (size_t u = i; u < j; ++u)
                    if (sheet_of(uses[u].face) == key)
                        inserts.push_back({uses[u].face, uses[u].slot, mid});
            }
            i = j;
        }
        std::sort(inserts.begin(), inserts.end(), [](const Insert& x, const Insert& y) {
            return x.face != y.face ? x.face < y.face : x.slot < y.slot;
        });
    }
    std::vector<int32_t> insert_first(static_cast<size_t>(face_count) + 1, 0);
    for (const auto& ins : inserts) ++insert_first[static_cast<size_t>(ins.face) + 1];
    for (int64_t f = 0; f < face_count; ++f) insert_first[f + 1] += insert_first[f];

    const bool mirrored = frame.direction_determinant() < 0.0;
    // Corners of face f counter-clockwise in physical space, midpoints included.
    auto polygon = [&](int64_t f, std::array<int32_t, 8>& out) {
        int n = 0;
        int32_t k = insert_first[f];
        for (int32_t sl = 0; sl < 4; ++sl) {
            out[n++] = corner_vertex[4 * f + sl];
            for (; k < insert_first[f + 1] && inserts[k].slot == sl; ++k) out[n++] = inserts[k].vertex;
        }
        if (mirrored) std::reverse(out.begin() + 1, out.begin() + n);
        return n;
    };

    engine::Surface surface;
    const auto nv = nv0 + static_cast<int32_t>(midpoint_ends.size());
    surface.split_vertices = split_extra;
    surface.midpoint_vertices = static_cast<int64_t>(midpoint_ends.size());
    surface.lattice = std::move(lattice);
    for (const auto& ends : midpoint_ends)  // a midpoint carries its lower end's lattice point
        for (int a = 0; a < 3; ++a) surface.lattice.push_back(surface.lattice[3 * ends[0] + a]);
    surface.vertices.resize(static_cast<size_t>(nv) * 3);
    for (int32_t v = 0; v < nv0; ++v) {
        const auto p = frame.to_physical(
            static_cast<double>(surface.lattice[3 * v] - mask.index_offset[0]) - 0.5,
            static_cast<double>(surface.lattice[3 * v + 1] - mask.index_offset[1]) - 0.5,
            static_cast<double>(surface.lattice[3 * v + 2] - mask.index_offset[2]) - 0.5);
        for (int a = 0; a < 3; ++a) surface.vertices[3 * static_cast<size_t>(v) + a] = p[a];
    }
    for (size_t i = 0; i < midpoint_ends.size(); ++i)
        for (int a = 0; a < 3; ++a)
            surface.vertices[3 * (nv0 + i) + a] =
                0.5 * (surface.vertices[3 * static_cast<size_t>(midpoint_ends[i][0]) + a] +
                       surface.vertices[3 * static_cast<size_t>(midpoint_ends[i][1]) + a]);

    surface.quads.resize(static_cast<size_t>(face_count) * 4);
    surface.triangles.reserve(static_cast<size_t>(face_count) * 6 + inserts.size() * 3);
    std::array<int32_t, 8> poly{};
    for (int64_t f = 0; f < face_count; ++f) {
        std::array<int32_t, 4> q{corner_vertex[4 * f], corner_vertex[4 * f + 1],
                                 corner_vertex[4 * f + 2], corner_vertex[4 * f + 3]};
        if (mirrored) q = {q[0], q[3], q[2], q[1]};  // keeps q[0] and the diagonal q[0]–q[2]
        for (int c = 0; c < 4; ++c) surface.quads[4 * f + c] = q[c];
        auto& t = surface.triangles;
        if (insert_first[f] == insert_first[f + 1]) {
            bool through_first = true;
            if (options.diagonal == Diagonal::alternate) {
                const int32_t* l = &surface.lattice[3 * static_cast<size_t>(q[0])];
                through_first = ((l[0] + l[1] + l[2]) & 1) == 0;
            }
            if (through_first) t.insert(t.end(), {q[0], q[1], q[2], q[0], q[2], q[3]});
            else t.insert(t.end(), {q[0], q[1], q[3], q[1], q[2], q[3]});
            continue;
        }
        // A face with midpoints: a fan from its first midpoint (no midpoint is collinear with
        // two consecutive corners other than its own edge's ends, so no triangle is degenerate).
        const int n = polygon(f, poly);
        int first = 0;
        while (poly[first] < nv0) ++first;
        for (int k = 1; k + 1 < n; ++k)
            t.insert(t.end(), {poly[first], poly[(first + k) % n], poly[(first + k + 1) % n]});
    }

    // Rings: for each face around the vertex (ccw), the face's corners after the vertex up to,
    // not including, its previous corner (which is the next face's first entry). For a quad
    // that is its next corner (an edge neighbour) and its opposite corner (a diagonal).
    std::vector<std::vector<int32_t>> midpoint_fans(midpoint_ends.size());
    for (const auto& ins : inserts) midpoint_fans[ins.vertex - nv0].push_back(ins.face);
    auto& ring = surface.ring;
    ring.offsets.assign(1, 0);
    ring.neighbors.reserve(fan.size() * 2 + inserts.size() * 4);
    surface.ring_edge.reserve(ring.neighbors.capacity());
    std::vector<int32_t> faces_here;
    for (int32_t v = 0; v < nv; ++v) {
        faces_here.clear();
        if (v < nv0) {
            for (int32_t p = fan_offsets[v]; p < fan_offsets[v + 1]; ++p)
                faces_here.push_back(fan[p] / 4);
            // Counter-clockwise in physical space: a mirrored frame reverses the fan (polygon()
            // reverses each face), which keeps the first entry an edge neighbour.
            if (mirrored) std::reverse(faces_here.begin(), faces_here.end());
        } else {
            // The two faces of the sheet: they share both of the midpoint's edges, so either
            // order is the same cycle around it.
            faces_here = midpoint_fans[v - nv0];
        }
        for (int32_t face : faces_here) {
            const int n = polygon(face, poly);
            int pos = 0;
            while (poly[pos] != v) ++pos;
            for (int k = 1; k + 1 < n; ++k) {
                ring.neighbors.push_back(poly[(pos + k) % n]);
                surface.ring_edge.push_back(k == 1 ? 1 : 0);
            }
        }
        ring.offsets.push_back(static_cast<int32_t>(ring.neighbors.size()));
    }
    if (inserts.empty())
        surface.ring_edge.clear();  // plain voxel surface: rings alternate edge, diagonal
    return surface;
}

}  // namespace voxsphere::stages
