#include "stages/repair.h"

#include <algorithm>
#include <bit>
#include <cstdlib>
#include <limits>

#include <tbb/parallel_invoke.h>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

// ---- the 3×3×3 neighbourhood: bit b = (dx+1) + 3(dy+1) + 9(dz+1), centre 13 ---------------

constexpr int kCentre = 13;

constexpr int bit_of(int dx, int dy, int dz) { return (dx + 1) + 3 * (dy + 1) + 9 * (dz + 1); }

struct Tables {
    uint32_t adj6[27]{};   // 6-neighbours of each position inside the cube (never the centre)
    uint32_t adj26[27]{};  // 26-neighbours
    uint32_t n6 = 0, n18 = 0, n26 = 0;
    // Cells of the two Euler complexes that contain the centre, as masks of their other voxels:
    // singles (the centre), face pairs, 2×2 squares, 2×2×2 blocks; dim = voxels 1, 2, 4, 8.
    struct Cell {
        uint32_t others;
        int dim;  // 0 single, 1 pair, 2 square, 3 block
    };
    std::vector<Cell> cells;
    // 8 × (the block's share of χ) for each of the 256 configurations of a 2×2×2 block (bit
    // x + 2y + 4z), per complex: each cell of dimension d lies in 2^(3−d) blocks.
    int32_t block_euler8[2][256]{};  // [0]: (6,26), [1]: (26,6)

    Tables() {
        auto coord = [](int b) { return std::array<int, 3>{b % 3 - 1, (b / 3) % 3 - 1, b / 9 - 1}; };
        for (int b = 0; b < 27; ++b) {
            if (b == kCentre) continue;
            const auto p = coord(b);
            const int l1 = std::abs(p[0]) + std::abs(p[1]) + std::abs(p[2]);
            n26 |= 1u << b;
            if (l1 <= 2) n18 |= 1u << b;
            if (l1 == 1) n6 |= 1u << b;
            for (int c = 0; c < 27; ++c) {
                if (c == kCentre || c == b) continue;
                const auto q = coord(c);
                const int d = std::abs(p[0] - q[0]) + std::abs(p[1] - q[1]) + std::abs(p[2] - q[2]);
                const int m = std::max({std::abs(p[0] - q[0]), std::abs(p[1] - q[1]),
                                        std::abs(p[2] - q[2])});
                if (d == 1) adj6[b] |= 1u << c;
                if (m == 1) adj26[b] |= 1u << c;
            }
        }
        // Every axis-aligned box [lo, lo + extent] with extent in {0,1}³ that contains the centre.
        for (int ez = 0; ez <= 1; ++ez)
            for (int ey = 0; ey <= 1; ++ey)
                for (int ex = 0; ex <= 1; ++ex)
                    for (int lz = -ez; lz <= 0; ++lz)
                        for (int ly = -ey; ly <= 0; ++ly)
                            for (int lx = -ex; lx <= 0; ++lx) {
                                uint32_t others = 0;
                                for (int z = lz; z <= lz + ez; ++z)
                                    for (int y = ly; y <= ly + ey; ++y)
                                        for (int x = lx; x <= lx + ex; ++x)
                                            if (x != 0 || y != 0 || z != 0)
                                                others |= 1u << bit_of(x, y, z);
                                cells.push_back({others, ex + ey + ez});
                            }
        for (uint32_t config = 0; config < 256; ++config)
            for (int ez = 0; ez <= 1; ++ez)
                for (int ey = 0; ey <= 1; ++ey)
                    for (int ex = 0; ex <= 1; ++ex)
                        for (int lz = 0; lz + ez <= 1; ++lz)
                            for (int ly = 0; ly + ey <= 1; ++ly)
                                for (int lx = 0; lx + ex <= 1; ++lx) {
                                    uint32_t cell = 0;
                                    for (int z = lz; z <= lz + ez; ++z)
                                        for (int y = ly; y <= ly + ey; ++y)
                                            for (int x = lx; x <= lx + ex; ++x)
                                                cell |= 1u << (x + 2 * y + 4 * z);
                                    const int dim = ex + ey + ez;
                                    const int share = 1 << dim;  // 8 / 2^(3−dim)
                                    if ((config & cell) == cell)
                                        block_euler8[0][config] += (dim % 2 == 0 ? 1 : -1) * share;
                                    if ((config & cell) != 0)
                                        block_euler8[1][config] += (dim % 2 == 1 ? 1 : -1) * share;
                                }
    }
};

const Tables& tables() {
    static const Tables t;  // immutable lookup tables, built once
    return t;
}

/// Components of `set` under `adj`, counting only those meeting `touch`; stops at `limit`.
int count_components(uint32_t set, const uint32_t* adj, uint32_t touch, int limit) {
    int n = 0;
    while (set != 0) {
        uint32_t comp = set & (~set + 1);
        uint32_t frontier = comp;
        while (frontier != 0) {
            uint32_t next = 0;
            for (uint32_t f = frontier; f != 0; f &= f - 1) next |= adj[std::countr_zero(f)];
            next &= set & ~comp;
            comp |= next;
            frontier = next;
        }
        set &= ~comp;
        if ((comp & touch) != 0 && ++n >= limit) return n;
    }
    return n;
}

// ---- the working grid: the mask padded by one voxel, flags per voxel -----------------------

constexpr uint8_t kObject = 1;    // original object
constexpr uint8_t kBall = 2;      // in the growing set
constexpr uint8_t kQueued = 4;
constexpr uint8_t kRejected = 8;  // tested non-simple since its neighbourhood last changed
constexpr uint8_t kCurrent = 16;  // minimal: the object being edited
constexpr uint8_t kSeen = 32;     // flood fills

struct Grid {
    std::array<int64_t, 3> size{};  // padded
    std::vector<uint8_t> flags;
    int64_t off[27]{};

    Grid() = default;
    explicit Grid(const engine::VoxelMask& mask) {
        const auto& s = mask.frame.size;
        for (int a = 0; a < 3; ++a) size[a] = s[a] + 2;
        flags.assign(static_cast<size_t>(size[0] * size[1] * size[2]), 0);
        for (int64_t z = 0; z < s[2]; ++z)
            for (int64_t y = 0; y < s[1]; ++y) {
                const uint8_t* src = &mask.data[static_cast<size_t>(mask.frame.linear(0, y, z))];
                uint8_t* dst = &flags[static_cast<size_t>(index(1, y + 1, z + 1))];
                for (int64_t x = 0; x < s[0]; ++x) dst[x] = src[x] != 0 ? kObject : 0;
            }
        for (int b = 0; b < 27; ++b)
            off[b] = (b % 3 - 1) + size[0] * ((b / 3) % 3 - 1 + size[1] * (b / 9 - 1));
    }
    [[nodiscard]] int64_t index(int64_t x, int64_t y, int64_t z) const {
        return x + size[0] * (y + size[1] * z);
    }
    [[nodiscard]] int64_t count() const { return static_cast<int64_t>(flags.size()); }
    /// Distance of voxel v from the grid's outer layer (0: on it; 1: the mask's border).
    [[nodiscard]] int64_t layer(int64_t v) const {
        const int64_t x = v % size[0], y = (v / size[0]) % size[1], z = v / (size[0] * size[1]);
        return std::min({x, y, z, size[0] - 1 - x, size[1] - 1 - y, size[2] - 1 - z});
    }
    /// Bits of the 3×3×3 neighbourhood of v (not on the outer layer) carrying `flag`.
    [[nodiscard]] uint32_t neighbourhood(int64_t v, uint8_t flag) const {
        uint32_t bits = 0;
        for (int b = 0; b < 27; ++b)
            if ((flags[static_cast<size_t>(v + off[b])] & flag) != 0) bits |= 1u << b;
        return bits;
    }
};

/// Offsets bits (of the 27) adjacent to the centre under the connectivity.
uint32_t adjacency_bits(int32_t connectivity) {
    return connectivity == 6 ? tables().n6 : tables().n26;
}

/// Flood over voxels with (flags & mask) == want, marking kSeen; returns the voxel count.
/// Never reaches the grid's outer layer when it is marked seen or does not match (callers
/// make sure of it), so no bounds checks. `out`, if given, receives the voxels in the order
/// they are reached (depth first, voxel by voxel).
int64_t flood_voxels(Grid& g, int64_t start, uint8_t mask, uint8_t want, int32_t connectivity,
                     std::vector<int64_t>& stack, std::vector<int64_t>* out) {
    const uint32_t adj = adjacency_bits(connectivity);
    int64_t n = 0;
    g.flags[static_cast<size_t>(start)] |= kSeen;
    stack.assign(1, start);
    while (!stack.empty()) {
        const int64_t v = stack.back();
        stack.pop_back();
        ++n;
        if (out != nullptr) out->push_back(v);
        for (uint32_t a = adj; a != 0; a &= a - 1) {
            const int64_t w = v + g.off[std::countr_zero(a)];
            uint8_t& f = g.flags[static_cast<size_t>(w)];
            if ((f & kSeen) == 0 && (f & mask) == want) {
                f |= kSeen;
                stack.push_back(w);
            }
        }
    }
    return n;
}

/// flood_voxels without the voxel list, by runs along x: a popped seed is extended to its run,
/// which is marked, and each neighbour row (the four face rows for 6, with the run's x range;
/// all eight rows for 26, the range widened by one) pushes one seed per run beside it. The same
/// voxels are marked; the stack holds seeds of runs, not voxels: a voxel-wise fill of the
/// background holds much of it on its stack at once, 8 bytes a voxel (50 MB at the peak for the
/// 3.8 M-voxel box of label 1 of the CoBrALab cerebellum atlas, brain 1), more than the grid.
int64_t flood(Grid& g, int64_t start, uint8_t mask, uint8_t want, int32_t connectivity,
              std::vector<int64_t>& stack, std::vector<int64_t>* out = nullptr) {
    if (out != nullptr) return flood_voxels(g, start, mask, want, connectivity, stack, out);
    auto& flags = g.flags;
    auto open = [&](int64_t v) {
        const uint8_t f = flags[static_cast<size_t>(v)];
        return (f & kSeen) == 0 && (f & mask) == want;
    };
    const int64_t sx = g.size[0], sxy = g.size[0] * g.size[1];
    const int reach = connectivity == 6 ? 0 : 1;
    int64_t n = 0;
    stack.assign(1, start);
    while (!stack.empty()) {
        const int64_t v = stack.back();
        stack.pop_back();
        if (!open(v)) continue;  // reached from another run meanwhile
        int64_t first = v, last = v;
        while (open(first - 1)) --first;
        while (open(last + 1)) ++last;
        for (int64_t w = first; w <= last; ++w) flags[static_cast<size_t>(w)] |= kSeen;
        n += last - first + 1;
        for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy) {
                if ((dy == 0 && dz == 0) || (reach == 0 && dy != 0 && dz != 0)) continue;
                const int64_t shift = dy * sx + dz * sxy;
                const int64_t hi = last + shift + reach;
                for (int64_t w = first + shift - reach; w <= hi; ++w) {
                    if (!open(w)) continue;
                    stack.push_back(w);
                    while (w + 1 <= hi && open(w + 1)) ++w;
                }
            }
    }
    return n;
}

/// Calls f(v) for every voxel of the grid's outer `layer` (0 = outermost).
template <class F>
void for_layer(const Grid& g, int64_t layer, F&& f) {
    const auto& s = g.size;
    for (int64_t z = layer; z < s[2] - layer; ++z)
        for (int64_t y = layer; y < s[1] - layer; ++y) {
            const bool face = z == layer || z == s[2] - 1 - layer || y == layer ||
                              y == s[1] - 1 - layer;
            const int64_t step = face ? 1 : s[0] - 1 - 2 * layer;
            for (int64_t x = layer; x < s[0] - layer; x += std::max<int64_t>(step, 1))
                f(g.index(x, y, z));
        }
}

void clear_flag(Grid& g, uint8_t flag) {
    const auto keep = static_cast<uint8_t>(~flag);
    for (auto& f : g.flags) f &= keep;
}

/// A 2×2×2 block configuration (bit x + 2y + 4z) that the surface cannot make manifold.
bool is_pinch(uint32_t config, int32_t k) {
    const uint32_t pair = k == 6 ? (~config & 0xFFu) : config;
    return pair == 0x81u || pair == 0x42u || pair == 0x24u || pair == 0x18u;
}

/// Betti numbers of the voxels carrying `flag` in the grid (outer layer background), and its
/// surface pinches.
VoxelTopology topology_of(Grid& g, uint8_t flag, int32_t connectivity) {
    VoxelTopology t;
    const int32_t other = connectivity == 6 ? 26 : 6;
    std::vector<int64_t> stack;
    // χ = Σ over the 2×2×2 blocks of their share (table); blocks with a corner outside the
    // grid hold no object voxel (the outer layer is background).
    const int32_t* share = tables().block_euler8[connectivity == 6 ? 0 : 1];
    const auto& s = g.size;
    int64_t euler8 = 0;
    for (int64_t z = 0; z + 1 < s[2]; ++z)
        for (int64_t y = 0; y + 1 < s[1]; ++y) {
            const uint8_t* r[4] = {&g.flags[static_cast<size_t>(g.index(0, y, z))],
                                   &g.flags[static_cast<size_t>(g.index(0, y + 1, z))],
                                   &g.flags[static_cast<size_t>(g.index(0, y, z + 1))],
                                   &g.flags[static_cast<size_t>(g.index(0, y + 1, z + 1))]};
            // Column bits at x: rows (y, z), (y+1, z), (y, z+1), (y+1, z+1).
            auto column = [&](int64_t x) {
                return ((r[0][x] & flag) != 0 ? 1u : 0u) | ((r[1][x] & flag) != 0 ? 4u : 0u) |
                       ((r[2][x] & flag) != 0 ? 16u : 0u) | ((r[3][x] & flag) != 0 ? 64u : 0u);
            };
            uint32_t left = column(0);
            for (int64_t x = 0; x + 1 < s[0]; ++x) {
                const uint32_t right = column(x + 1);
                const uint32_t config = left | (right << 1);
                if (config != 0) {
                    euler8 += share[config];
                    t.pinches += is_pinch(config, connectivity) ? 1 : 0;
                }
                left = right;
            }
        }
    t.euler = euler8 / 8;
    for (const uint8_t f : g.flags) t.voxels += (f & flag) != 0 ? 1 : 0;
    for (int64_t v = 0; v < g.count(); ++v) {
        const uint8_t f = g.flags[static_cast<size_t>(v)];
        if ((f & flag) != 0 && (f & kSeen) == 0) {
            flood(g, v, flag, flag, connectivity, stack);
            ++t.components;
        }
    }
    // The outside: the outer layer (padding) and everything reached from the mask's border,
    // which is background.
    for_layer(g, 0, [&](int64_t v) { g.flags[static_cast<size_t>(v)] |= kSeen; });
    flood(g, g.index(1, 1, 1), flag, 0, other, stack);
    for (int64_t v = 0; v < g.count(); ++v) {
        const uint8_t f = g.flags[static_cast<size_t>(v)];
        if ((f & flag) == 0 && (f & kSeen) == 0) {
            flood(g, v, flag, 0, other, stack);
            ++t.cavities;
        }
    }
    clear_flag(g, kSeen);
    t.handles = t.components + t.cavities - t.euler;
    return t;
}

/// Chamfer 3-4-5 distance of every voxel to the nearest voxel of the other class (object vs
/// background, by `flag`); the grid's outer layer is left at the maximum. One array for both
/// classes (2 bytes a voxel, not 4): the passes of a class change only its own voxels and read
/// the other class's voxels as 0 (their distance to the other class).
std::vector<uint16_t> chamfer_distance(const Grid& g, uint8_t flag) {
    constexpr uint16_t kFar = std::numeric_limits<uint16_t>::max();
    const auto n = static_cast<size_t>(g.count());
    std::vector<uint16_t> d(n, kFar);
    int weight[27];
    for (int b = 0; b < 27; ++b) {
        const int l1 = std::abs(b % 3 - 1) + std::abs((b / 3) % 3 - 1) + std::abs(b / 9 - 1);
        weight[b] = l1 == 1 ? 3 : l1 == 2 ? 4 : 5;
    }
    const auto& s = g.size;
    auto pass = [&](bool object, int b_lo, int b_hi, bool forward) {
        auto mine = [&](int64_t v) {
            return ((g.flags[static_cast<size_t>(v)] & flag) != 0) == object;
        };
        auto relax = [&](int64_t v) {
            if (!mine(v)) return;
            uint32_t best = d[static_cast<size_t>(v)];
            for (int b = b_lo; b < b_hi; ++b) {
                const int64_t w = v + g.off[b];
                const uint32_t dw = mine(w) ? d[static_cast<size_t>(w)] : 0;
                best = std::min<uint32_t>(best, dw + weight[b]);
            }
            d[static_cast<size_t>(v)] = static_cast<uint16_t>(std::min<uint32_t>(best, kFar));
        };
        if (forward) {
            for (int64_t z = 1; z < s[2] - 1; ++z)
                for (int64_t y = 1; y < s[1] - 1; ++y)
                    for (int64_t x = 1; x < s[0] - 1; ++x) relax(g.index(x, y, z));
        } else {
            for (int64_t z = s[2] - 2; z >= 1; --z)
                for (int64_t y = s[1] - 2; y >= 1; --y)
                    for (int64_t x = s[0] - 2; x >= 1; --x) relax(g.index(x, y, z));
        }
    };
    for (const bool object : {true, false}) {
        pass(object, 0, kCentre, true);
        pass(object, kCentre + 1, 27, false);
    }
    for (auto& v : d)
        if (v == kFar) v = 0;  // the outer layer, never queued
    return d;
}

/// Bucket queue, highest priority first, FIFO within a priority. A bucket that runs empty gives
/// its memory back when it held more than kKeptEntries: a growth pushes nearly every voxel of
/// its domain once, so buckets that kept their capacity would hold 4 bytes per voxel of the box
/// (21 MB of a box of 3.8 M voxels) instead of the front.
class BucketQueue {
public:
    explicit BucketQueue(size_t levels) : buckets_(levels), heads_(levels, 0) {}
    void push(uint32_t v, uint16_t priority) {
        buckets_[priority].push_back(v);
        top_ = std::max<int64_t>(top_, priority);
    }
    /// The element pop() returns next if no push comes first, or false.
    [[nodiscard]] bool peek(uint32_t& v) const {
        for (int64_t t = top_; t >= 0; --t) {
            const auto& b = buckets_[static_cast<size_t>(t)];
            const size_t h = heads_[static_cast<size_t>(t)];
            if (h < b.size()) {
                v = b[h];
                return true;
            }
            if (t < top_ - 1) return false;  // do not scan far: a hint only
        }
        return false;
    }
    bool pop(uint32_t& v) {
        while (top_ >= 0) {
            auto& b = buckets_[static_cast<size_t>(top_)];
            size_t& h = heads_[static_cast<size_t>(top_)];
            if (h < b.size()) {
                v = b[h++];
                return true;
            }
            if (b.capacity() > kKeptEntries)
                std::vector<uint32_t>().swap(b);
            else
                b.clear();
            h = 0;
            --top_;
        }
        return false;
    }

private:
    static constexpr size_t kKeptEntries = 1024;
    std::vector<std::vector<uint32_t>> buckets_;
    std::vector<size_t> heads_;
    int64_t top_ = -1;
};

/// Grows the set of voxels carrying kBall by simple points into the domain (voxels with
/// (flags & domain_mask) == domain_want), highest `priority` first. Voxels already in the
/// ball are the seeds; `candidates` are pushed first. The set's connectivity is `connectivity`.
void grow(Grid& g, const std::vector<uint16_t>& priority, uint8_t domain_mask,
          uint8_t domain_want, int32_t connectivity, const std::vector<int64_t>& candidates) {
    const uint16_t max_priority = *std::max_element(priority.begin(), priority.end());
    BucketQueue queue(static_cast<size_t>(max_priority) + 1);
    auto& flags = g.flags;
    auto in_domain = [&](uint8_t f) {
        return (f & kBall) == 0 && (f & domain_mask) == domain_want;
    };
    for (const int64_t v : candidates) {
        uint8_t& f = flags[static_cast<size_t>(v)];
        if (!in_domain(f) || (f & kQueued) != 0) continue;
        f |= kQueued;
        queue.push(static_cast<uint32_t>(v), priority[static_cast<size_t>(v)]);
    }
    const uint32_t contact = adjacency_bits(connectivity);
    uint32_t u = 0;
    while (queue.pop(u)) {
        const auto v = static_cast<int64_t>(u);
        // The growth is memory-bound (the front is spread over the grid): fetch the next
        // voxel's neighbourhood rows and distances while this one is tested.
        if (uint32_t next = 0; queue.peek(next))
            for (int row = 0; row < 27; row += 3) {
                const auto w = static_cast<size_t>(static_cast<int64_t>(next) + g.off[row]);
                __builtin_prefetch(&flags[w]);
                __builtin_prefetch(&priority[w]);
            }
        uint8_t& f = flags[static_cast<size_t>(v)];
        f &= static_cast<uint8_t>(~kQueued);
        if (!is_simple(g.neighbourhood(v, kBall), connectivity)) {
            f |= kRejected;
            continue;
        }
        f |= kBall;
        for (int b = 0; b < 27; ++b) {
            if (b == kCentre) continue;
            const int64_t w = v + g.off[b];
            uint8_t& fw = flags[static_cast<size_t>(w)];
            if (!in_domain(fw) || (fw & kQueued) != 0) continue;
            // A rejected voxel is tested again when its neighbourhood changes; a fresh one
            // only when it touches the ball (else it cannot be simple).
            if ((fw & kRejected) == 0 && (contact & (1u << b)) == 0) continue;
            fw = static_cast<uint8_t>((fw & ~kRejected) | kQueued);
            queue.push(static_cast<uint32_t>(w), priority[static_cast<size_t>(w)]);
        }
    }
    clear_flag(g, kRejected);
}

/// `cut` on the voxels carrying `object`: leaves kBall on the grown ball (a subset).
void grow_object_ball(Grid& g, uint8_t object, int32_t connectivity,
                      const std::vector<uint16_t>& depth) {
    int64_t seed = -1;
    for (int64_t v = 0; v < g.count(); ++v)
        if ((g.flags[static_cast<size_t>(v)] & object) != 0 &&
            (seed < 0 || depth[static_cast<size_t>(v)] > depth[static_cast<size_t>(seed)]))
            seed = v;
    if (seed < 0) return;  // no object voxel: the ball stays empty
    g.flags[static_cast<size_t>(seed)] |= kBall;
    std::vector<int64_t> candidates;
    for (int b = 0; b < 27; ++b)
        if (b != kCentre) candidates.push_back(seed + g.off[b]);
    grow(g, depth, object, object, connectivity, candidates);
}

/// `fill` around the voxels carrying `object`: kBall on the grown background ball, which starts
/// as the grid's two outer layers (the mask's border stays background).
void grow_background_ball(Grid& g, uint8_t object, int32_t connectivity,
                          const std::vector<uint16_t>& distance) {
    std::vector<int64_t> candidates;
    for (int64_t layer = 0; layer <= 1; ++layer)
        for_layer(g, layer, [&](int64_t v) { g.flags[static_cast<size_t>(v)] |= kBall; });
    for_layer(g, 2, [&](int64_t v) { candidates.push_back(v); });
    grow(g, distance, object, 0, connectivity == 6 ? 26 : 6, candidates);
}

struct Piece {
    std::vector<int64_t> voxels;
    bool add = false;  // fill piece (else cut)
};

/// 26-connected pieces of the voxels with (flags & mask) == want.
void collect_pieces(Grid& g, uint8_t mask, uint8_t want, bool add, std::vector<Piece>& pieces) {
    std::vector<int64_t> stack;
    for (int64_t v = 0; v < g.count(); ++v) {
        const uint8_t f = g.flags[static_cast<size_t>(v)];
        if ((f & kSeen) != 0 || (f & mask) != want) continue;
        Piece p;
        p.add = add;
        flood(g, v, mask, want, 26, stack, &p.voxels);
        pieces.push_back(std::move(p));
    }
}

/// Rounds of `minimal` (pieces recomputed on the result of the previous round) before `cut`
/// finishes what is left. Measured on the 626 non-genus-0 atlas labels (README): with one
/// round 155 needed the `cut` finish, with three 10.
constexpr int kMinimalRounds = 3;

/// One round of `minimal` on the voxels carrying kCurrent (topology `now`): both balls (in
/// parallel, one grid each), the 26-connected pieces of what each leaves out, and the greedy
/// choice, smallest piece first, by the exact Euler change of applying it.
void minimal_round(Grid& g, int32_t k, const VoxelTopology& now) {
    const auto distance = chamfer_distance(g, kCurrent);
    Grid background = g;
    tbb::parallel_invoke([&] { grow_object_ball(g, kCurrent, k, distance); },
                         [&] { grow_background_ball(background, kCurrent, k, distance); });
    std::vector<Piece> pieces;
    collect_pieces(g, kCurrent | kBall, kCurrent, false, pieces);  // object, not in its ball
    collect_pieces(background, kCurrent | kBall, 0, true, pieces);  // background, not in its ball
    background = Grid{};
    clear_flag(g, kSeen);
    clear_flag(g, kBall);
    std::stable_sort(pieces.begin(), pieces.end(), [](const Piece& a, const Piece& b) {
        return a.voxels.size() < b.voxels.size();
    });
    int64_t handles = now.handles, cavities = now.cavities;
    for (const Piece& p : pieces) {
        if (handles == 0 && cavities == 0) break;
        int64_t delta = 0;
        for (const int64_t v : p.voxels) {
            const int32_t d = euler_change(g.neighbourhood(v, kCurrent), k);
            delta += p.add ? d : -d;
            g.flags[static_cast<size_t>(v)] ^= kCurrent;
        }
        if (delta > 0 && delta <= handles) {
            handles -= delta;
        } else if (delta < 0 && -delta <= cavities) {
            cavities += delta;
        } else {
            for (const int64_t v : p.voxels) g.flags[static_cast<size_t>(v)] ^= kCurrent;
        }
    }
}

/// After voxel v of the grid changed side: are the voxels of the side it left (kCurrent set if
/// it was removed, clear if it was added) that were adjacent to it (under that side's
/// connectivity) still one component? A breadth-first search from one of them until all are
/// reached (the mask's border layer is background, so the grid's outer layer is not needed).
bool neighbours_still_connected(Grid& g, int64_t v, int32_t k, std::vector<int64_t>& queue) {
    const bool object_side = (g.flags[static_cast<size_t>(v)] & kCurrent) == 0;  // v removed
    const uint8_t want = object_side ? kCurrent : 0;
    const uint32_t adj = adjacency_bits(object_side ? k : (k == 6 ? 26 : 6));
    int64_t targets = 0;
    int64_t first = -1;
    for (uint32_t a = adj; a != 0; a &= a - 1) {
        const int64_t w = v + g.off[std::countr_zero(a)];
        if ((g.flags[static_cast<size_t>(w)] & kCurrent) == want) {
            g.flags[static_cast<size_t>(w)] |= kQueued;  // a target
            ++targets;
            if (first < 0) first = w;
        }
    }
    if (targets <= 1) {
        if (first >= 0) g.flags[static_cast<size_t>(first)] &= static_cast<uint8_t>(~kQueued);
        return true;
    }
    queue.assign(1, first);
    g.flags[static_cast<size_t>(first)] |= kSeen;
    int64_t found = 1;
    for (size_t q = 0; q < queue.size() && found < targets; ++q)
        for (uint32_t a = adj; a != 0; a &= a - 1) {
            const int64_t w = queue[q] + g.off[std::countr_zero(a)];
            uint8_t& f = g.flags[static_cast<size_t>(w)];
            if ((f & kSeen) != 0 || (f & kCurrent) != want || g.layer(w) == 0) continue;
            f |= kSeen;
            found += (f & kQueued) != 0 ? 1 : 0;
            queue.push_back(w);
        }
    for (const int64_t w : queue) g.flags[static_cast<size_t>(w)] &= static_cast<uint8_t>(~kSeen);
    for (uint32_t a = adj; a != 0; a &= a - 1)
        g.flags[static_cast<size_t>(v + g.off[std::countr_zero(a)])] &=
            static_cast<uint8_t>(~kQueued);
    return found == targets;
}

/// Single-voxel moves (ours, session 10): a voxel whose change removes handles by itself — a
/// junction of a lace-like object (removing it cuts its k arms: up to k − 1 loops), a voxel of
/// a one-voxel-thick loop, or a background voxel where tunnels meet (adding it plugs them).
/// The distance-ordered growths of `cut` and `fill` change about one voxel per handle and more
/// on thin structures, where fronts meeting at a junction leave a whole arm out (a wire-frame
/// cube: 19 voxels for 5 handles, the test); on the thin lace-like atlas labels that is more
/// than the Dice bound allows (README "Topology repair"). Greedy: the voxels whose exact local
/// Euler change says they remove at least `min_gain` handles (χ rises by that much), most
/// first (additions before removals on ties: a higher Dice), each kept only if the voxels it
/// touched on the side it left are still connected (no new component, no new cavity: then the
/// handles fall by the Euler change); repeated until none is left. `min_gain` 2 first, then 1.
/// Returns the handles removed; `now` is recomputed.
int64_t single_voxel_moves(Grid& g, int32_t k, int32_t min_gain, VoxelTopology& now) {
    auto inner = [&](int64_t v) { return g.layer(v) >= 2; };
    constexpr uint32_t kCentreBit = 1u << kCentre;
    const uint32_t others_all = ((1u << 27) - 1u) & ~kCentreBit;
    const uint32_t side_adj = adjacency_bits(k);
    // Handles removed by flipping v (0 if it would make a component or a cavity locally).
    auto gain = [&](int64_t v) {
        const uint32_t nb = g.neighbourhood(v, kCurrent);
        const uint32_t others = nb & ~kCentreBit;
        if (others == 0 || others == others_all) return 0;
        const bool in = (nb & kCentreBit) != 0;
        if (!in && (others & side_adj) == 0) return 0;  // an added voxel must touch the object
        const int32_t delta = euler_change(others, k);  // χ change of adding v
        return in ? -delta : delta;
    };
    const int64_t before = now.handles;
    std::vector<std::tuple<int32_t, int, int64_t>> candidates;  // gain, removal?, voxel
    std::vector<int64_t> queue;
    for (bool again = now.handles > 0; again;) {
        again = false;
        candidates.clear();
        for (int64_t v = 0; v < g.count(); ++v)
            if (const int32_t h = inner(v) ? gain(v) : 0; h >= min_gain)
                candidates.push_back({-h, (g.flags[static_cast<size_t>(v)] & kCurrent) != 0, v});
        std::sort(candidates.begin(), candidates.end());
        int64_t left = now.handles;
        for (const auto& [negative_gain, removal, v] : candidates) {
            const int32_t h = gain(v);  // earlier moves may have changed it
            if (h < min_gain || h > left) continue;
            g.flags[static_cast<size_t>(v)] ^= kCurrent;
            if (neighbours_still_connected(g, v, k, queue)) {
                left -= h;
                again = true;
            } else {
                g.flags[static_cast<size_t>(v)] ^= kCurrent;
            }
        }
        now = topology_of(g, kCurrent, k);
        again = again && now.handles > 0;
    }
    return before - now.handles;
}

/// The current configuration (bit x + 2y + 4z set for object) of the 2×2×2 block whose lowest
/// corner is `low`; its eight voxel indices in `corner`.
uint32_t block_config(const Grid& g, int64_t low, int64_t (&corner)[8]) {
    uint32_t config = 0;
    for (int b = 0; b < 8; ++b) {
        corner[b] = low + g.index(b & 1, b >> 1 & 1, b >> 2);
        if ((g.flags[static_cast<size_t>(corner[b])] & kCurrent) != 0) config |= 1u << b;
    }
    return config;
}

/// The voxel-face surface (stages/surface.cpp) cannot be a manifold where, in a 2×2×2 block,
/// the background of a 6-object (or a 26-object itself) is exactly two voxels at opposite
/// corners: they are connected through the corner only. Such pinches of the repaired object are
/// removed by simple points (so it stays a ball): under (6,26) one of the two background voxels
/// is added or one of the six object voxels removed, under (26,6) one of the six background
/// voxels is added or one of the two object voxels removed, as `add`/`remove` allow.
/// \returns the pinches left (none could be removed by a simple point).
int64_t remove_pinches(Grid& g, int32_t k, bool add, bool remove) {
    const auto& s = g.size;
    auto pinched = [&](uint32_t config) { return is_pinch(config, k); };
    // Candidates inside the mask's border (grid layer ≥ 2): the border stays background.
    auto inner = [&](int64_t v) { return g.layer(v) >= 2; };
    int64_t left = 0;
    for (int pass = 0; pass < 8; ++pass) {
        left = 0;
        bool changed = false;
        for (int64_t z = 0; z + 1 < s[2]; ++z)
            for (int64_t y = 0; y + 1 < s[1]; ++y)
                for (int64_t x = 0; x + 1 < s[0]; ++x) {
                    int64_t corner[8];
                    const uint32_t config = block_config(g, g.index(x, y, z), corner);
                    if (!pinched(config)) continue;
                    // The pair first (one voxel restores the block), then the other six.
                    bool fixed = false;
                    for (const bool pair : {true, false}) {
                        for (int b = 0; b < 8 && !fixed; ++b) {
                            const bool in = (config >> b & 1) != 0;
                            const bool of_pair = k == 6 ? !in : in;
                            if (of_pair != pair || (in ? !remove : !add)) continue;
                            const int64_t v = corner[b];
                            if (inner(v) && is_simple(g.neighbourhood(v, kCurrent), k)) {
                                g.flags[static_cast<size_t>(v)] ^= kCurrent;
                                fixed = true;
                            }
                        }
                    }
                    if (fixed)
                        changed = true;
                    else
                        ++left;
                }
        if (!changed) break;
    }
    return left;
}

/// Pinched 2×2×2 blocks among the eight that contain voxel v (not on the grid's outer layer).
int pinches_around(const Grid& g, int64_t v, int32_t k) {
    int n = 0;
    for (int c = 0; c < 8; ++c) {
        // The block whose corner c is v: its lowest corner is v − c.
        int64_t corner[8];
        n += is_pinch(block_config(g, v - g.index(c & 1, c >> 1 & 1, c >> 2), corner), k) ? 1 : 0;
    }
    return n;
}

/// Gives back changed voxels that are not needed: a voxel whose change (kObject ≠ kCurrent) can
/// be undone by a simple point (so the result stays a ball) without a new surface pinch is
/// given back; passes over the changed voxels, in increasing linear order, until one gives
/// nothing back. After `minimal` the pieces of the two growths overlap in what they achieve (a
/// fill piece can make part of a cut piece unnecessary, the `cut` finish removes voxels the
/// earlier pieces made redundant): measured on the atlas labels (README).
/// \returns the voxels given back.
int64_t give_back(Grid& g, int32_t k) {
    std::vector<int64_t> changed;
    for (int64_t v = 0; v < g.count(); ++v) {
        const uint8_t f = g.flags[static_cast<size_t>(v)];
        if (((f & kObject) != 0) != ((f & kCurrent) != 0)) changed.push_back(v);
    }
    int64_t given = 0;
    for (bool again = true; again;) {
        again = false;
        for (const int64_t v : changed) {
            uint8_t& f = g.flags[static_cast<size_t>(v)];
            if (((f & kObject) != 0) == ((f & kCurrent) != 0)) continue;  // given back
            if (!is_simple(g.neighbourhood(v, kCurrent), k)) continue;
            const int before = pinches_around(g, v, k);
            f ^= kCurrent;
            if (pinches_around(g, v, k) > before) {
                f ^= kCurrent;
                continue;
            }
            ++given;
            again = true;
        }
    }
    return given;
}

void check_margin(const engine::VoxelMask& mask) {
    const auto& s = mask.frame.size;
    if (s[0] < 3 || s[1] < 3 || s[2] < 3 ||
        static_cast<int64_t>(mask.data.size()) != mask.frame.voxel_count())
        throw engine::InvalidInput("repair: mask smaller than 3×3×3 or data of the wrong size");
    for (int64_t z = 0; z < s[2]; ++z)
        for (int64_t y = 0; y < s[1]; ++y)
            for (int64_t x = 0; x < s[0]; ++x) {
                const bool border = x == 0 || y == 0 || z == 0 || x == s[0] - 1 ||
                                    y == s[1] - 1 || z == s[2] - 1;
                if (border && mask.data[static_cast<size_t>(mask.frame.linear(x, y, z))] != 0)
                    throw engine::InvalidInput(
                        "repair: object voxel on the mask's border (needs a background margin)");
                if (!border && z > 0 && z < s[2] - 1 && y > 0 && y < s[1] - 1) x = s[0] - 2;
            }
}

}  // namespace

std::optional<RepairMode> repair_mode_from_string(std::string_view s) {
    if (s == "off") return RepairMode::off;
    if (s == "fill") return RepairMode::fill;
    if (s == "cut") return RepairMode::cut;
    if (s == "minimal") return RepairMode::minimal;
    return std::nullopt;
}

const char* to_string(RepairMode mode) {
    switch (mode) {
        case RepairMode::off: return "off";
        case RepairMode::fill: return "fill";
        case RepairMode::cut: return "cut";
        case RepairMode::minimal: return "minimal";
    }
    return "unknown";
}

bool is_simple(uint32_t neighbourhood, int32_t connectivity) {
    const Tables& t = tables();
    const uint32_t in = neighbourhood & t.n26;
    const uint32_t out = ~neighbourhood & t.n26;
    if (connectivity == 26) {
        // T26(x, X) = 1 and T̄6(x, X̄) = 1 (6-components of X̄ ∩ N18 that are 6-adjacent to x).
        return count_components(in, t.adj26, t.n26, 2) == 1 &&
               count_components(out & t.n18, t.adj6, t.n6, 2) == 1;
    }
    // T6(x, X) = 1 (6-components of X ∩ N18 6-adjacent to x) and T̄26(x, X̄) = 1.
    return count_components(in & t.n18, t.adj6, t.n6, 2) == 1 &&
           count_components(out, t.adj26, t.n26, 2) == 1;
}

int32_t euler_change(uint32_t neighbourhood, int32_t connectivity) {
    // (6,26): the complex of voxel centres, face pairs, full 2×2 squares and 2×2×2 blocks; a
    // cell is present when all its voxels are. (26,6): the union of closed voxel cubes; its
    // vertices, edges, faces and cubes correspond to blocks, squares, pairs and single voxels
    // containing at least one object voxel.
    int32_t delta = 0;
    for (const auto& c : tables().cells) {
        if (connectivity == 6) {
            if ((neighbourhood & c.others) == c.others) delta += (c.dim % 2 == 0) ? 1 : -1;
        } else {
            if ((neighbourhood & c.others) == 0) delta += (c.dim % 2 == 1) ? 1 : -1;
        }
    }
    return delta;
}

VoxelTopology voxel_topology(const engine::VoxelMask& mask, int32_t connectivity) {
    check_margin(mask);
    Grid g(mask);
    return topology_of(g, kObject, connectivity);
}

int64_t surface_pinches(const engine::VoxelMask& mask, int32_t connectivity) {
    const auto& s = mask.frame.size;
    auto at = [&](int64_t x, int64_t y, int64_t z) -> uint32_t {
        if (x < 0 || y < 0 || z < 0 || x >= s[0] || y >= s[1] || z >= s[2]) return 0;
        return mask.data[static_cast<size_t>(mask.frame.linear(x, y, z))] != 0 ? 1u : 0u;
    };
    int64_t n = 0;
    for (int64_t z = -1; z < s[2]; ++z)
        for (int64_t y = -1; y < s[1]; ++y)
            for (int64_t x = -1; x < s[0]; ++x) {
                uint32_t config = 0;
                for (int b = 0; b < 8; ++b)
                    config |= at(x + (b & 1), y + (b >> 1 & 1), z + (b >> 2)) << b;
                if (config != 0 && is_pinch(config, connectivity)) ++n;
            }
    return n;
}

std::vector<int32_t> mask_runs(const engine::VoxelMask& mask) {
    std::vector<int32_t> runs;
    const auto& s = mask.frame.size;
    const auto& o = mask.index_offset;
    for (int64_t z = 0; z < s[2]; ++z)
        for (int64_t y = 0; y < s[1]; ++y) {
            const uint8_t* row = &mask.data[static_cast<size_t>(mask.frame.linear(0, y, z))];
            for (int64_t x = 0; x < s[0]; ++x) {
                if (row[x] == 0) continue;
                int64_t end = x;
                while (end + 1 < s[0] && row[end + 1] != 0) ++end;
                runs.insert(runs.end(), {static_cast<int32_t>(x + o[0]),
                                         static_cast<int32_t>(end + o[0]),
                                         static_cast<int32_t>(y + o[1]),
                                         static_cast<int32_t>(z + o[2])});
                x = end;
            }
        }
    return runs;
}

namespace {

RepairResult repair_once(const engine::VoxelMask& mask, const RepairOptions& options) {
    const int32_t k = options.connectivity;
    if (k != 6 && k != 26)
        throw engine::InvalidInput("repair: connectivity must be 6 or 26, not " +
                                   std::to_string(k));
    check_margin(mask);
    const auto& s = mask.frame.size;
    RepairResult result;
    auto& rep = result.report;
    rep.ran = true;
    Grid g(mask);
    const VoxelTopology before = topology_of(g, kObject, k);
    rep.euler_before = before.euler;
    rep.components_before = before.components;
    rep.handles_before = before.handles;
    rep.cavities_before = before.cavities;
    rep.voxels_before = before.voxels;
    if (before.voxels == 0) throw engine::InvalidInput("repair: empty mask");
    // A ball is left as it is unless its voxel-face surface has a pinch (a background pocket
    // that reaches the outside only through a corner under (6,26), object voxels meeting only
    // at a corner under (26,6)): a ball without a manifold voxel-face surface, which the
    // surface stage would refuse. Then only the pinches are removed (mode "pinch").
    const bool pinched_ball =
        before.is_ball() && options.mode != RepairMode::off && before.pinches > 0;
    if ((before.is_ball() && !pinched_ball) || options.mode == RepairMode::off) {
        rep.mode = before.is_ball() ? "none" : "off";
        rep.dice = 1.0;
        rep.changed_fraction = 0.0;
        result.mask = mask;
        return result;
    }
    if (before.components != 1)
        throw engine::InvalidInput("repair: the object has " + std::to_string(before.components) +
                                   " components (repair needs one: extract.largest_component)");

    // Final object: kCurrent.
    if (pinched_ball) {
        for (auto& f : g.flags)
            if ((f & kObject) != 0) f |= kCurrent;
        rep.mode = "pinch";
    } else if (options.mode == RepairMode::cut) {
        grow_object_ball(g, kObject, k, chamfer_distance(g, kObject));
        for (auto& f : g.flags)
            if ((f & kBall) != 0) f |= kCurrent;
        rep.mode = "cut";
    } else if (options.mode == RepairMode::fill) {
        grow_background_ball(g, kObject, k, chamfer_distance(g, kObject));
        for (auto& f : g.flags)
            if ((f & kBall) == 0) f |= kCurrent;
        rep.mode = "fill";
    } else {
        for (auto& f : g.flags)
            if ((f & kObject) != 0) f |= kCurrent;
        VoxelTopology now = before;
        if (options.single_voxel_moves) {
            for (const int32_t min_gain : {2, 1}) single_voxel_moves(g, k, min_gain, now);
        }
        for (int round = 0; round < kMinimalRounds && !now.is_ball(); ++round) {
            minimal_round(g, k, now);
            now = topology_of(g, kCurrent, k);
        }
        rep.mode = options.single_voxel_moves ? "single-voxel+minimal" : "minimal";
        if (!now.is_ball()) {
            // The greedy rounds left a defect (pieces that were not one defect each): cut the
            // result, which always gives a ball.
            grow_object_ball(g, kCurrent, k, chamfer_distance(g, kCurrent));
            for (auto& f : g.flags)
                f = (f & kBall) != 0 ? (f | kCurrent) : (f & static_cast<uint8_t>(~kCurrent));
            rep.mode += "+cut";
        }
    }

    rep.pinches_left =
        remove_pinches(g, k, options.mode != RepairMode::cut, options.mode != RepairMode::fill);
    if (options.give_back) give_back(g, k);

    // Result mask, changes, figures.
    result.mask.frame = mask.frame;
    result.mask.index_offset = mask.index_offset;
    result.mask.data.assign(mask.data.size(), 0);
    for (int64_t z = 0; z < s[2]; ++z)
        for (int64_t y = 0; y < s[1]; ++y)
            for (int64_t x = 0; x < s[0]; ++x) {
                const uint8_t f = g.flags[static_cast<size_t>(g.index(x + 1, y + 1, z + 1))];
                const bool now = (f & kCurrent) != 0, was = (f & kObject) != 0;
                result.mask.data[static_cast<size_t>(mask.frame.linear(x, y, z))] = now ? 1 : 0;
                if (now == was) continue;
                (now ? rep.voxels_added : rep.voxels_removed) += 1;
                result.changes.insert(
                    result.changes.end(),
                    {static_cast<int32_t>(x + mask.index_offset[0]),
                     static_cast<int32_t>(y + mask.index_offset[1]),
                     static_cast<int32_t>(z + mask.index_offset[2]), now ? 1 : -1});
            }
    // Pieces of the final change (26-connected, added and removed apart).
    clear_flag(g, kSeen);
    std::vector<Piece> changed;
    collect_pieces(g, kObject | kCurrent, kCurrent, true, changed);
    collect_pieces(g, kObject | kCurrent, kObject, false, changed);
    rep.pieces = static_cast<int64_t>(changed.size());
    rep.repaired = rep.voxels_added + rep.voxels_removed > 0;
    const auto a = static_cast<double>(before.voxels);
    const auto b = static_cast<double>(before.voxels - rep.voxels_removed + rep.voxels_added);
    rep.dice = 2.0 * static_cast<double>(before.voxels - rep.voxels_removed) / (a + b);
    rep.changed_fraction = static_cast<double>(rep.voxels_added + rep.voxels_removed) / a;
    return result;
}

}  // namespace

RepairResult repair_topology(const engine::VoxelMask& mask, const RepairOptions& options) {
    RepairOptions first = options;
    first.single_voxel_moves = false;  // the single-voxel moves are one of the alternatives
    RepairResult best = repair_once(mask, first);
    if (options.mode != RepairMode::minimal || !best.report.repaired ||
        !(best.report.changed_fraction > options.alternatives_above))
        return best;
    // Over the threshold: `fill` and `cut` alone (each with the give-back) and `minimal` after
    // the single-voxel moves too, and the one that changes the fewest voxels is kept (ties:
    // the higher Dice, then the earlier).
    // Measured on the atlas labels whose minimal repair is over the 5 % budget (README): on 16
    // of 65 one of them changes fewer voxels or reaches a higher Dice (a fill where the greedy
    // rounds ended in the `cut` finish: 15 voxels instead of 88).
    auto cost = [](const engine::RepairReport& r) { return r.voxels_added + r.voxels_removed; };
    for (const RepairMode mode : {RepairMode::fill, RepairMode::cut, RepairMode::minimal}) {
        RepairOptions o = options;
        o.mode = mode;
        if (mode == RepairMode::minimal) {
            if (!options.single_voxel_moves) continue;
        } else {
            o.single_voxel_moves = false;
        }
        RepairResult other = repair_once(mask, o);
        if (cost(other.report) < cost(best.report) ||
            (cost(other.report) == cost(best.report) && other.report.dice > best.report.dice))
            best = std::move(other);
    }
    return best;
}

}  // namespace voxsphere::stages
