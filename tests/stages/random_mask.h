#pragma once
/// Random small masks (≤ 16³, seeded) and an independent check of a pipeline result
/// (tests/stages/random_mask_test.cpp, random_mask_slow_test.cpp; issue #11).
/// The check does not use stages/topology: it counts V − E + F, the triangles of every
/// undirected edge and their directions, the fan of every vertex and the components itself, and
/// recomputes the signed spherical areas (Van Oosterom–Strackee) of the map.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "engine/config.h"
#include "engine/errors.h"
#include "engine/image.h"
#include "engine/object_record.h"
#include "stages/pipeline.h"

namespace voxsphere::testing {

/// Mask number `index` of the family `seed`: a random field on a random box of 1…16 voxels per
/// axis, smoothed 0–3 times with a 3×3×3 box filter and thresholded at a random density, so that
/// the family holds balls, blobs with handles and cavities, and many-component dust.
inline engine::LabelImage random_mask(uint64_t seed, uint64_t index) {
    std::mt19937_64 rng(seed * 1'000'003 + index);
    std::uniform_int_distribution<int64_t> side(1, 16);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    const std::array<int64_t, 3> n{side(rng), side(rng), side(rng)};
    const int smoothing = static_cast<int>(rng() % 4);
    const double density = 0.15 + 0.7 * unit(rng);
    std::vector<double> f(static_cast<size_t>(n[0] * n[1] * n[2]));
    for (double& v : f) v = unit(rng);
    auto at = [&](int64_t x, int64_t y, int64_t z) {
        return static_cast<size_t>(x + n[0] * (y + n[1] * z));
    };
    for (int s = 0; s < smoothing; ++s) {
        std::vector<double> g(f.size());
        for (int64_t z = 0; z < n[2]; ++z)
            for (int64_t y = 0; y < n[1]; ++y)
                for (int64_t x = 0; x < n[0]; ++x) {
                    double sum = 0;
                    int count = 0;
                    for (int64_t dz = -1; dz <= 1; ++dz)
                        for (int64_t dy = -1; dy <= 1; ++dy)
                            for (int64_t dx = -1; dx <= 1; ++dx) {
                                const int64_t a = x + dx, b = y + dy, c = z + dz;
                                if (a < 0 || b < 0 || c < 0 || a >= n[0] || b >= n[1] || c >= n[2])
                                    continue;
                                sum += f[at(a, b, c)];
                                ++count;
                            }
                    g[at(x, y, z)] = sum / count;
                }
        f.swap(g);
    }
    // Threshold at the density quantile so that the fraction of object voxels is `density`.
    std::vector<double> sorted = f;
    std::sort(sorted.begin(), sorted.end());
    const double cut = sorted[static_cast<size_t>((1.0 - density) * static_cast<double>(sorted.size() - 1))];
    engine::LabelImage im;
    im.frame.size = n;
    im.labels.assign(f.size(), 0);
    for (size_t i = 0; i < f.size(); ++i) im.labels[i] = f[i] >= cut ? 1 : 0;
    // Half the masks touch the image border (the pipeline pads), half get a margin.
    if (rng() % 2 == 0) {
        engine::LabelImage padded;
        padded.frame.size = {n[0] + 2, n[1] + 2, n[2] + 2};
        padded.labels.assign(static_cast<size_t>(padded.frame.voxel_count()), 0);
        for (int64_t z = 0; z < n[2]; ++z)
            for (int64_t y = 0; y < n[1]; ++y)
                for (int64_t x = 0; x < n[0]; ++x)
                    padded.labels[static_cast<size_t>(padded.frame.linear(x + 1, y + 1, z + 1))] =
                        im.labels[at(x, y, z)];
        return padded;
    }
    return im;
}

/// The configuration of the property tests: harmonic map (optimizer on or off), degree-2 fit.
inline engine::Config random_mask_config(const std::string& repair, bool optimize) {
    engine::Config c;
    c.repair.mode = repair;
    c.repair.max_changed_fraction = 1.0;  // dust may need large repairs; the map is the point
    c.param.method = "harmonic";
    c.optimize.enabled = optimize;
    c.optimize.max_iterations = 200;
    c.sh.degree = 2;
    c.sh.error_degrees = {2};
    c.sh.reconstruction_level = 1;
    c.descriptors.enabled = false;
    return c;
}

/// Checks a `done` record independently; returns "" or the first violation.
inline std::string check_done_record(const engine::ObjectRecord& r) {
    const auto& tri = r.surface.triangles;
    const auto& pos = r.surface.vertices;
    const int64_t nv = static_cast<int64_t>(pos.size() / 3), nf = static_cast<int64_t>(tri.size() / 3);
    if (nv < 4 || nf < 4 || pos.size() % 3 != 0 || tri.size() % 3 != 0) return "too small a mesh";
    if (r.sphere.size() != pos.size()) return "sphere and surface differ in size";
    for (int32_t v : tri)
        if (v < 0 || v >= nv) return "triangle index out of range";
    // Directed edges: each must occur once, and its reverse once.
    std::map<std::pair<int32_t, int32_t>, int> directed;
    for (int64_t f = 0; f < nf; ++f)
        for (int k = 0; k < 3; ++k) {
            const int32_t a = tri[3 * f + k], b = tri[3 * f + (k + 1) % 3];
            if (a == b) return "degenerate triangle";
            if (++directed[{a, b}] > 1) return "edge twice in one direction (orientation)";
        }
    for (const auto& [e, count] : directed)
        if (!directed.count({e.second, e.first})) return "boundary edge (not closed)";
    const int64_t edges = static_cast<int64_t>(directed.size()) / 2;
    if (nv - edges + nf != 2)
        return "Euler characteristic " + std::to_string(nv - edges + nf) + " != 2";
    // Each vertex: one closed fan (the opposite edges of its triangles form a single cycle).
    std::vector<std::vector<std::pair<int32_t, int32_t>>> link(static_cast<size_t>(nv));
    for (int64_t f = 0; f < nf; ++f)
        for (int k = 0; k < 3; ++k)
            link[static_cast<size_t>(tri[3 * f + k])].push_back(
                {tri[3 * f + (k + 1) % 3], tri[3 * f + (k + 2) % 3]});
    for (int64_t v = 0; v < nv; ++v) {
        const auto& l = link[static_cast<size_t>(v)];
        if (l.empty()) return "unused vertex " + std::to_string(v);
        std::map<int32_t, int32_t> next;
        for (const auto& [a, b] : l) next[a] = b;
        int32_t at = l[0].first;
        size_t steps = 0;
        do {
            at = next[at];
            ++steps;
        } while (at != l[0].first && steps <= l.size());
        if (steps != l.size()) return "vertex " + std::to_string(v) + " has more than one fan";
    }
    // One component.
    std::vector<int32_t> parent(static_cast<size_t>(nv));
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&](int32_t x) {
        while (parent[static_cast<size_t>(x)] != x)
            x = parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
        return x;
    };
    for (const auto& [e, count] : directed) parent[static_cast<size_t>(find(e.first))] = find(e.second);
    for (int64_t v = 0; v < nv; ++v)
        if (find(static_cast<int32_t>(v)) != find(0)) return "more than one component";
    // The map: unit vectors, every triangle positively oriented, areas summing to 4π.
    const auto& u = r.sphere;
    for (int64_t v = 0; v < nv; ++v) {
        const double len = std::sqrt(u[3 * v] * u[3 * v] + u[3 * v + 1] * u[3 * v + 1] +
                                     u[3 * v + 2] * u[3 * v + 2]);
        if (!std::isfinite(len) || std::abs(len - 1.0) > 1e-9) return "sphere point not unit length";
    }
    double area = 0.0;
    for (int64_t f = 0; f < nf; ++f) {
        const double* a = &u[3 * tri[3 * f]];
        const double* b = &u[3 * tri[3 * f + 1]];
        const double* c = &u[3 * tri[3 * f + 2]];
        const double det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
                           a[2] * (b[0] * c[1] - b[1] * c[0]);
        if (!(det > 0.0)) return "flipped triangle " + std::to_string(f);
        const double ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        const double bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2];
        const double ca = c[0] * a[0] + c[1] * a[1] + c[2] * a[2];
        area += 2.0 * std::atan2(det, 1.0 + ab + bc + ca);
    }
    if (std::abs(area - 4.0 * M_PI) > 1e-6) return "spherical areas sum to " + std::to_string(area);
    if (r.metrics.flips != 0) return "record says flips";
    if (!std::isfinite(r.metrics.area_distortion) || !std::isfinite(r.metrics.length_distortion))
        return "non-finite metrics";
    if (r.coefficients.empty()) return "no coefficients";
    for (double c : r.coefficients)
        if (!std::isfinite(c)) return "non-finite coefficient";
    return "";
}

/// Counts of one property run.
struct PropertyCounts {
    int64_t done = 0, failed = 0;
    std::map<std::string, int64_t> failed_stages;
};

/// Runs `count` masks of family `seed` through the pipeline with both repair modes and checks
/// every result (done: check_done_record; failed: a stage and a non-empty reason).
inline PropertyCounts run_random_masks(uint64_t seed, int64_t count, bool optimize) {
    PropertyCounts counts;
    for (int64_t i = 0; i < count; ++i) {
        const engine::LabelImage image = random_mask(seed, static_cast<uint64_t>(i));
        for (const char* repair : {"off", "minimal"}) {
            const engine::Config config = random_mask_config(repair, optimize);
            engine::ObjectRecord record;
            std::string reason;
            try {
                stages::run_pipeline(image, 1, config, record);
            } catch (const std::exception& e) {
                reason = e.what();
                if (reason.empty()) reason = "(empty)";
                EXPECT_FALSE(std::string(e.what()).empty()) << "seed " << seed << " mask " << i;
                EXPECT_FALSE(record.failed_stage.empty()) << "seed " << seed << " mask " << i;
                ++counts.failed;
                ++counts.failed_stages[record.failed_stage];
                continue;
            }
            const std::string bad = check_done_record(record);
            EXPECT_EQ(bad, "") << "seed " << seed << " mask " << i << " repair " << repair;
            ++counts.done;
        }
    }
    return counts;
}

}  // namespace voxsphere::testing
