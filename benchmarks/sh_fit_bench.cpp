// SH fit and map metrics at pipeline sizes (DESIGN §7: 100k vertices, degree 20, seconds).
// Run: sh_fit_bench [--benchmark_filter=...]; medians of a few repetitions are reported, and
// the counter peak_rss_MB is the process's peak resident set size after the benchmark.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "benchmarks/bench_main.h"
#include "stages/metrics.h"
#include "stages/sh_fit.h"

namespace {

using namespace voxsphere::stages;

double peak_rss_mb() {
    std::ifstream status("/proc/self/status");
    std::string line;
    while (std::getline(status, line)) {
        if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
    }
    return 0.0;
}

std::vector<double> random_sphere_points(size_t n, uint64_t seed, double zmin = -1.0) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    std::vector<double> p(3 * n);
    for (size_t i = 0; i < n; ++i) {
        const double z = zmin + (1.0 - zmin) * uni(rng);
        const double phi = 2.0 * std::numbers::pi * uni(rng);
        const double s = std::sqrt(1.0 - z * z);
        p[3 * i] = s * std::cos(phi);
        p[3 * i + 1] = s * std::sin(phi);
        p[3 * i + 2] = z;
    }
    return p;
}

/// Smooth shape values at the points (an ellipsoid with a bump).
std::vector<double> shape_values(const std::vector<double>& p) {
    std::vector<double> v(p.size());
    for (size_t i = 0; i < p.size() / 3; ++i) {
        const double bump = 1.0 + 0.2 * std::exp(-4.0 * (1.0 - p[3 * i + 2]));
        v[3 * i] = 30.0 * bump * p[3 * i];
        v[3 * i + 1] = 20.0 * bump * p[3 * i + 1];
        v[3 * i + 2] = 10.0 * bump * p[3 * i + 2];
    }
    return v;
}

void run_fit(benchmark::State& state, double zmin) {
    const auto degree = static_cast<int32_t>(state.range(0));
    const auto n = static_cast<size_t>(state.range(1));
    const auto points = random_sphere_points(n, 42, zmin);
    const auto values = shape_values(points);
    ShFitResult fit;
    for (auto _ : state) {
        fit = fit_sh(points, values, {.degree = degree});
        benchmark::DoNotOptimize(fit.coefficients.data());
    }
    state.counters["condition"] = fit.condition_estimate;
    state.counters["residual"] = fit.residual_rms;
    state.counters["peak_rss_MB"] = peak_rss_mb();
}

void BM_fit_sh(benchmark::State& state) { run_fit(state, -1.0); }
/// Points only on z ≥ −0.5: κ(W) ≈ 1e9, the TSQR fallback after the normal equations.
void BM_fit_sh_ill_conditioned(benchmark::State& state) { run_fit(state, -0.5); }

/// Geodesic icosphere of frequency f: 10f² + 2 vertices (f = 100: 100 002), 20f² triangles.
void geodesic_sphere(int f, std::vector<double>& vertices, std::vector<int32_t>& triangles) {
    const double g = (1.0 + std::sqrt(5.0)) / 2.0;
    const double corner[12][3] = {{-1, g, 0}, {1, g, 0},  {-1, -g, 0}, {1, -g, 0},
                                  {0, -1, g}, {0, 1, g},  {0, -1, -g}, {0, 1, -g},
                                  {g, 0, -1}, {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
    const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                              {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                              {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                              {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    vertices.clear();
    triangles.clear();
    // Vertex ids keyed by the barycentric position relative to sorted corner ids, so points on
    // shared edges/corners get one id.
    std::map<std::tuple<int, int, int, int, int, int>, int32_t> ids;
    auto vertex = [&](const int* face, int i, int j) {
        const int w[3] = {f - i - j, i, j};
        // (corner, weight) pairs with non-zero weight, sorted by corner id, padded with (−1, 0).
        std::pair<int, int> cw[3] = {{-1, 0}, {-1, 0}, {-1, 0}};
        int used = 0;
        for (int x = 0; x < 3; ++x) {
            if (w[x] != 0) cw[used++] = {face[x], w[x]};
        }
        for (int x = 1; x < used; ++x) {  // insertion sort of ≤ 3 pairs
            for (int y = x; y > 0 && cw[y] < cw[y - 1]; --y) std::swap(cw[y], cw[y - 1]);
        }
        const int a[3] = {cw[0].first, cw[1].first, cw[2].first};
        const int b[3] = {cw[0].second, cw[1].second, cw[2].second};
        const auto key = std::make_tuple(a[0], a[1], a[2], b[0], b[1], b[2]);
        const auto it = ids.find(key);
        if (it != ids.end()) return it->second;
        double p[3] = {0, 0, 0};
        for (int x = 0; x < 3; ++x) {
            for (int c = 0; c < 3; ++c) p[c] += w[x] * corner[face[x]][c];
        }
        const double r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        const auto id = static_cast<int32_t>(vertices.size() / 3);
        vertices.insert(vertices.end(), {p[0] / r, p[1] / r, p[2] / r});
        ids.emplace(key, id);
        return id;
    };
    for (const auto& face : faces) {
        for (int i = 0; i < f; ++i) {
            for (int j = 0; i + j < f; ++j) {
                const int32_t a = vertex(face, i, j);
                const int32_t b = vertex(face, i + 1, j);
                const int32_t c = vertex(face, i, j + 1);
                triangles.insert(triangles.end(), {a, b, c});
                if (i + j + 1 < f) {
                    const int32_t d = vertex(face, i + 1, j + 1);
                    triangles.insert(triangles.end(), {b, d, c});
                }
            }
        }
    }
}

void BM_compute_map_metrics(benchmark::State& state) {
    std::vector<double> sphere;
    std::vector<int32_t> triangles;
    geodesic_sphere(static_cast<int>(state.range(0)), sphere, triangles);
    // A surface that is not the sphere (ellipsoid), so every metric has work to do.
    std::vector<double> vertices = sphere;
    for (size_t i = 0; i < vertices.size() / 3; ++i) {
        vertices[3 * i] *= 3.0;
        vertices[3 * i + 1] *= 2.0;
    }
    voxsphere::engine::MapMetrics m;
    for (auto _ : state) {
        m = compute_map_metrics(vertices, triangles, sphere);
        benchmark::ClobberMemory();
    }
    state.counters["vertices"] = static_cast<double>(vertices.size() / 3);
    state.counters["flips"] = static_cast<double>(m.flips);
    state.counters["area_sum"] = m.spherical_area_sum;
    state.counters["D_A"] = m.area_distortion;
    state.counters["D_L"] = m.length_distortion;
}

}  // namespace

BENCHMARK(BM_fit_sh)
    ->Args({15, 5'000})  // the batch target's objects (issue #8: ~5k vertices, degree 15)
    ->Args({20, 10'000})
    ->Args({20, 50'000})
    ->Args({20, 100'000})
    ->Iterations(1)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_fit_sh)
    ->Args({30, 100'000})
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_fit_sh_ill_conditioned)
    ->Args({20, 100'000})
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_compute_map_metrics)
    ->Arg(100)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

VOXSPHERE_BENCHMARK_MAIN()
