#include "stages/kernel.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

// Candidates are runs along i grouped in tiles of kTile×kTile rows (j, k); boundary voxels are
// grouped in blocks of kBlock³ voxels and super-blocks of kSuper³ blocks. A half-space is
// tested against a group's bounding box first, so most groups cost one dot product.
constexpr int32_t kTile = 8;
constexpr int32_t kBlock = 8;
constexpr int32_t kSuper = 4;
// Voxel centres on a half-space's plane are inside it (rounding of n·x).
constexpr double kOnPlane = 1e-9;

/// Keeps the voxel centres x with n·x ≥ c.
struct HalfSpace {
    double n[3];
    double c;
};

struct Box {
    double lo[3] = {std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity()};
    double hi[3] = {-std::numeric_limits<double>::infinity(),
                    -std::numeric_limits<double>::infinity(),
                    -std::numeric_limits<double>::infinity()};

    void grow(double x, double y, double z) {
        lo[0] = std::min(lo[0], x), hi[0] = std::max(hi[0], x);
        lo[1] = std::min(lo[1], y), hi[1] = std::max(hi[1], y);
        lo[2] = std::min(lo[2], z), hi[2] = std::max(hi[2], z);
    }
    void grow(const Box& b) {
        grow(b.lo[0], b.lo[1], b.lo[2]);
        grow(b.hi[0], b.hi[1], b.hi[2]);
    }
};

/// min over the box of n·x.
double min_dot(const HalfSpace& h, const Box& b) {
    double s = 0.0;
    for (int a = 0; a < 3; ++a) s += h.n[a] * (h.n[a] >= 0.0 ? b.lo[a] : b.hi[a]);
    return s;
}
/// max over the box of n·x.
double max_dot(const HalfSpace& h, const Box& b) {
    double s = 0.0;
    for (int a = 0; a < 3; ++a) s += h.n[a] * (h.n[a] >= 0.0 ? b.hi[a] : b.lo[a]);
    return s;
}

struct Run {
    int32_t i0, i1, j, k;  ///< voxels i0..i1 of row (j, k), mask indices
};

/// The candidate list L_S of Alg. 2 as runs; removing voxels outside a half-space clips each
/// run to an interval in O(1) because a half-space meets a line in a half-line.
class Candidates {
public:
    explicit Candidates(const engine::VoxelMask& mask) {
        const auto& sz = mask.frame.size;
        const auto ni = static_cast<int32_t>(sz[0]);
        const auto nj = static_cast<int32_t>(sz[1]);
        const auto nk = static_cast<int32_t>(sz[2]);
        for (int32_t tk = 0; tk < nk; tk += kTile)
            for (int32_t tj = 0; tj < nj; tj += kTile) {
                Tile tile;
                tile.begin = static_cast<int32_t>(runs_.size());
                for (int32_t k = tk; k < std::min(nk, tk + kTile); ++k)
                    for (int32_t j = tj; j < std::min(nj, tj + kTile); ++j) {
                        const uint8_t* row =
                            &mask.data[static_cast<size_t>(mask.frame.linear(0, j, k))];
                        for (int32_t i = 0; i < ni;) {
                            if (row[i] == 0) {
                                ++i;
                                continue;
                            }
                            const int32_t start = i;
                            while (i < ni && row[i] != 0) ++i;
                            runs_.push_back({start, i - 1, j, k});
                        }
                    }
                tile.end = static_cast<int32_t>(runs_.size());
                if (tile.end > tile.begin) {
                    refresh(tile);
                    tiles_.push_back(tile);
                }
            }
    }

    [[nodiscard]] bool empty() const { return tiles_.empty(); }

    /// Removes the candidates outside h; true if any was removed.
    bool apply(const HalfSpace& h) {
        const double c = h.c - kOnPlane;
        bool removed_any = false;
        for (size_t t = 0; t < tiles_.size();) {
            Tile& tile = tiles_[t];
            if (min_dot(h, tile.box) >= c) {  // every centre of the tile is inside
                ++t;
                continue;
            }
            bool removed = true;
            if (max_dot(h, tile.box) < c)
                tile.end = tile.begin;  // every centre is outside
            else
                removed = clip_tile(tile, h, c);
            if (!removed) {
                ++t;
                continue;
            }
            removed_any = true;
            if (tile.end == tile.begin) {
                tiles_[t] = tiles_.back();  // the order of tiles does not matter
                tiles_.pop_back();
            } else {
                refresh(tile);
                ++t;
            }
        }
        return removed_any;
    }

    /// Live runs, in mask indices.
    [[nodiscard]] std::vector<Run> runs() const {
        std::vector<Run> out;
        for (const Tile& t : tiles_)
            out.insert(out.end(), runs_.begin() + t.begin, runs_.begin() + t.end);
        return out;
    }

private:
    struct Tile {
        int32_t begin = 0, end = 0;  ///< live runs runs_[begin, end)
        Box box;
    };

    void refresh(Tile& tile) const {
        tile.box = Box{};
        for (int32_t r = tile.begin; r < tile.end; ++r) {
            const Run& run = runs_[static_cast<size_t>(r)];
            tile.box.grow(run.i0, run.j, run.k);
            tile.box.grow(run.i1, run.j, run.k);
        }
    }

    /// Clips the tile's runs to n·x ≥ c; true if a voxel was removed.
    bool clip_tile(Tile& tile, const HalfSpace& h, double c) {
        bool removed = false;
        for (int32_t r = tile.begin; r < tile.end;) {
            Run& run = runs_[static_cast<size_t>(r)];
            // n0·i ≥ rhs on the row (j, k)
            const double rhs = c - h.n[1] * run.j - h.n[2] * run.k;
            bool dead = false;
            if (h.n[0] > 0.0) {
                const double lo = rhs / h.n[0];
                if (lo > run.i1) {
                    dead = true;
                } else if (lo > run.i0) {
                    run.i0 = static_cast<int32_t>(std::ceil(lo));
                    removed = true;
                }
            } else if (h.n[0] < 0.0) {
                const double hi = rhs / h.n[0];
                if (hi < run.i0) {
                    dead = true;
                } else if (hi < run.i1) {
                    run.i1 = static_cast<int32_t>(std::floor(hi));
                    removed = true;
                }
            } else {
                dead = rhs > 0.0;
            }
            if (dead) {
                runs_[static_cast<size_t>(r)] = runs_[static_cast<size_t>(tile.end - 1)];
                --tile.end;
                removed = true;
            } else {
                ++r;
            }
        }
        return removed;
    }

    std::vector<Run> runs_;
    std::vector<Tile> tiles_;
};

/// ∂S in blocks and super-blocks with bounding boxes, for the early test "does h contain every
/// boundary voxel?" (exits at the first voxel outside).
class BoundaryIndex {
public:
    BoundaryIndex(const std::vector<std::array<int32_t, 3>>& voxels) {
        struct Keyed {
            int64_t super, block;
            std::array<int32_t, 3> v;
        };
        std::vector<Keyed> keyed;
        keyed.reserve(voxels.size());
        const int32_t sb = kBlock * kSuper;
        for (const auto& v : voxels) {
            const int64_t super = key(v[0] / sb, v[1] / sb, v[2] / sb);
            const int64_t block = key(v[0] / kBlock, v[1] / kBlock, v[2] / kBlock);
            keyed.push_back({super, block, v});
        }
        std::sort(keyed.begin(), keyed.end(), [](const Keyed& a, const Keyed& b) {
            return a.super != b.super ? a.super < b.super : a.block < b.block;
        });
        for (size_t p = 0; p < keyed.size(); ++p) {
            const auto& q = keyed[p];
            if (p == 0 || q.super != keyed[p - 1].super) {
                supers_.push_back({static_cast<int32_t>(blocks_.size()), 0, Box{}});
            }
            if (p == 0 || q.block != keyed[p - 1].block || q.super != keyed[p - 1].super) {
                blocks_.push_back({static_cast<int32_t>(p), 0, Box{}});
            }
            blocks_.back().end = static_cast<int32_t>(p + 1);
            blocks_.back().box.grow(q.v[0], q.v[1], q.v[2]);
            supers_.back().end = static_cast<int32_t>(blocks_.size());
            supers_.back().box.grow(q.v[0], q.v[1], q.v[2]);
            x_.push_back(q.v[0]);
            y_.push_back(q.v[1]);
            z_.push_back(q.v[2]);
        }
    }

    [[nodiscard]] bool contains_all(const HalfSpace& h) const {
        const double c = h.c - kOnPlane;
        for (const Group& s : supers_) {
            if (min_dot(h, s.box) >= c) continue;
            for (int32_t b = s.begin; b < s.end; ++b) {
                const Group& block = blocks_[static_cast<size_t>(b)];
                if (min_dot(h, block.box) >= c) continue;
                for (int32_t p = block.begin; p < block.end; ++p) {
                    const auto q = static_cast<size_t>(p);
                    if (h.n[0] * x_[q] + h.n[1] * y_[q] + h.n[2] * z_[q] < c) return false;
                }
            }
        }
        return true;
    }

private:
    struct Group {
        int32_t begin, end;  ///< blocks (of a super-block) or voxels (of a block)
        Box box;
    };
    static int64_t key(int64_t a, int64_t b, int64_t c) { return (c << 40) | (b << 20) | a; }

    std::vector<Group> supers_, blocks_;
    std::vector<double> x_, y_, z_;
};

}  // namespace

KernelResult compute_kernel(const engine::VoxelMask& mask, const KernelOptions& options) {
    const auto& frame = mask.frame;
    if (mask.data.size() != static_cast<size_t>(frame.voxel_count()))
        throw engine::InvalidInput("kernel: mask has " + std::to_string(mask.data.size()) +
                                   " voxels, its frame " + std::to_string(frame.voxel_count()));
    if (options.normal_radius < 1) throw engine::InvalidInput("kernel: normal_radius must be >= 1");
    const auto& sz = frame.size;
    auto inside = [&](int64_t i, int64_t j, int64_t k) {
        return i >= 0 && j >= 0 && k >= 0 && i < sz[0] && j < sz[1] && k < sz[2] &&
               mask.data[static_cast<size_t>(frame.linear(i, j, k))] != 0;
    };

    // ∂S: object voxels with a face neighbour in the background (the mask border counts as
    // background).
    std::vector<std::array<int32_t, 3>> boundary;
    bool any = false;
    for (int64_t k = 0; k < sz[2]; ++k)
        for (int64_t j = 0; j < sz[1]; ++j)
            for (int64_t i = 0; i < sz[0]; ++i) {
                if (mask.data[static_cast<size_t>(frame.linear(i, j, k))] == 0) continue;
                any = true;
                if (!inside(i - 1, j, k) || !inside(i + 1, j, k) || !inside(i, j - 1, k) ||
                    !inside(i, j + 1, k) || !inside(i, j, k - 1) || !inside(i, j, k + 1))
                    boundary.push_back({static_cast<int32_t>(i), static_cast<int32_t>(j),
                                        static_cast<int32_t>(k)});
            }
    if (!any) throw engine::InvalidInput("kernel: the object has no voxels");

    KernelResult result;
    result.boundary_voxels = static_cast<int64_t>(boundary.size());

    // Inward normals: first moment of the object in a ball around each boundary voxel.
    const int32_t r = options.normal_radius;
    std::vector<std::array<int32_t, 3>> ball;
    for (int32_t dk = -r; dk <= r; ++dk)
        for (int32_t dj = -r; dj <= r; ++dj)
            for (int32_t di = -r; di <= r; ++di)
                if (di * di + dj * dj + dk * dk <= r * r && (di | dj | dk) != 0)
                    ball.push_back({di, dj, dk});
    std::vector<HalfSpace> half_spaces;
    half_spaces.reserve(boundary.size());
    for (const auto& s : boundary) {
        int64_t m[3] = {0, 0, 0};
        for (const auto& d : ball) {
            if (!inside(s[0] + d[0], s[1] + d[1], s[2] + d[2])) continue;
            m[0] += d[0], m[1] += d[1], m[2] += d[2];
        }
        const double len = std::sqrt(static_cast<double>(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]));
        if (len == 0.0) {
            ++result.zero_normals;  // symmetric neighbourhood (a one-voxel sheet or spike)
            continue;
        }
        HalfSpace h{{static_cast<double>(m[0]) / len, static_cast<double>(m[1]) / len,
                     static_cast<double>(m[2]) / len},
                    0.0};
        h.c = h.n[0] * s[0] + h.n[1] * s[1] + h.n[2] * s[2] - options.tolerance;
        half_spaces.push_back(h);
    }
    result.half_spaces = static_cast<int64_t>(half_spaces.size());
    std::mt19937_64 rng(options.seed);
    std::shuffle(half_spaces.begin(), half_spaces.end(), rng);

    // Alg. 2 first drops the half-spaces containing ∂S, then applies the rest. Since S lies in
    // the convex hull of ∂S, a dropped half-space would remove nothing: interleaving the test
    // with the removal gives the same kernel and lets an exhausted candidate list (not
    // star-shaped) end the loop before the remaining tests.
    const BoundaryIndex index(boundary);
    Candidates candidates(mask);
    int64_t quiet = 0;
    for (const HalfSpace& h : half_spaces) {
        if (candidates.empty()) break;
        bool removed = false;
        if (options.early_test && index.contains_all(h)) {
            ++result.early_removed;
        } else {
            ++result.applied;
            removed = candidates.apply(h);
            if (removed) ++result.removing;
        }
        quiet = removed ? 0 : quiet + 1;
        if (options.patience > 0 && quiet >= options.patience) {
            result.stopped_by_patience = true;
            break;
        }
    }

    auto runs = candidates.runs();
    std::sort(runs.begin(), runs.end(), [](const Run& a, const Run& b) {
        return a.k != b.k ? a.k < b.k : a.j != b.j ? a.j < b.j : a.i0 < b.i0;
    });
    double sum[3] = {0.0, 0.0, 0.0};
    const auto& off = mask.index_offset;
    result.runs.reserve(runs.size() * 4);
    for (const Run& run : runs) {
        const int64_t n = run.i1 - run.i0 + 1;
        result.voxels += n;
        sum[0] += 0.5 * static_cast<double>(run.i0 + run.i1) * static_cast<double>(n);
        sum[1] += static_cast<double>(run.j) * static_cast<double>(n);
        sum[2] += static_cast<double>(run.k) * static_cast<double>(n);
        result.runs.insert(
            result.runs.end(),
            {static_cast<int32_t>(run.i0 + off[0]), static_cast<int32_t>(run.i1 + off[0]),
             static_cast<int32_t>(run.j + off[1]), static_cast<int32_t>(run.k + off[2])});
    }
    result.star_shaped = result.voxels > 0;
    if (result.star_shaped) {
        const double n = static_cast<double>(result.voxels);
        const double c[3] = {sum[0] / n, sum[1] / n, sum[2] / n};
        result.centre = frame.to_physical(c[0], c[1], c[2]);
        for (int a = 0; a < 3; ++a) result.centre_index[a] = c[a] + static_cast<double>(off[a]);
    } else {
        result.centre_index = {std::nan(""), std::nan(""), std::nan("")};
        result.centre = result.centre_index;
    }
    return result;
}

std::vector<int32_t> kernel_voxel_list(std::span<const int32_t> runs) {
    if (runs.size() % 4 != 0)
        throw engine::InvalidInput("kernel runs: " + std::to_string(runs.size()) +
                                   " values, not a multiple of 4");
    std::vector<int32_t> out;
    for (size_t r = 0; r < runs.size(); r += 4)
        for (int32_t i = runs[r]; i <= runs[r + 1]; ++i)
            out.insert(out.end(), {i, runs[r + 2], runs[r + 3]});
    return out;
}

}  // namespace voxsphere::stages
