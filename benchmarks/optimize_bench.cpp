// Optimization of the harmonic map (issue #3): voxel spheres and ellipsoids (semi-axes a, 0.8a,
// 0.6a) of about 10k, 50k, 100k and 200k surface vertices, 1 and 2 threads: time from the
// harmonic map to D_A ≤ 0.05 (area objective, checked every 10 iterations) and the optimizer's
// peak memory per vertex (peak RSS reset before the call: /proc/self/clear_refs).
//   scripts/bench_optimize.sh runs every case in its own process and fits the exponent.
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <tbb/global_control.h>

#include <cmath>
#include <fstream>
#include <map>

#include "engine/config.h"
#include "engine/memory.h"
#include "engine/phantoms.h"
#include "stages/optimize.h"
#include "stages/pipeline.h"

using namespace voxsphere;

namespace {

engine::LabelImage voxel_ellipsoid(double a, double rb, double rc) {
    const auto n = static_cast<int64_t>(2 * a + 6);
    const double m = static_cast<double>(n) / 2.0;
    return engine::make_binary_image({n, n, n}, [&](auto x, auto y, auto z) {
        const double dx = (static_cast<double>(x) - m) / a,
                     dy = (static_cast<double>(y) - m) / (rb * a),
                     dz = (static_cast<double>(z) - m) / (rc * a);
        return dx * dx + dy * dy + dz * dz <= 1.0;
    });
}

/// Harmonic map (no optimization) of a shape with about `vertices` surface vertices; the vertex
/// count grows like a², so a ≈ a₀·sqrt(V/V₀) after one trial.
engine::ObjectRecord harmonic_case(bool sphere, int64_t vertices) {
    engine::Config config;
    config.optimize.enabled = false;
    config.sh.degree = 0;
    config.descriptors.enabled = false;  // needs degree 1
    config.sh.error_degrees = {};
    const double rb = sphere ? 1.0 : 0.8, rc = sphere ? 1.0 : 0.6;
    double a = 20.0;
    engine::ObjectRecord r;
    for (int k = 0; k < 3; ++k) {
        r = {};
        stages::run_pipeline(voxel_ellipsoid(a, rb, rc), 0, config, r);
        const double ratio = static_cast<double>(r.surface.vertex_count()) /
                             static_cast<double>(vertices);
        if (std::abs(ratio - 1.0) < 0.03) break;
        a /= std::sqrt(ratio);
    }
    return r;
}

void reset_peak_rss() {
    malloc_trim(0);
    std::ofstream("/proc/self/clear_refs") << "5";
}

void BM_optimize(benchmark::State& state) {
    const bool sphere = state.range(0) == 0;
    const int64_t target_vertices = state.range(1);
    const auto threads = static_cast<int>(state.range(2));
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                              static_cast<size_t>(threads));
    const engine::ObjectRecord r = harmonic_case(sphere, target_vertices);
    stages::OptimizeOptions o;
    o.objective = stages::Objective::area;
    o.target_area_distortion = 0.05;
    o.max_iterations = 100000;
    o.time_budget = 600.0;
    stages::OptimizeReport rep;
    int64_t rss0 = 0, peak = 0;
    for (auto _ : state) {
        state.PauseTiming();
        std::vector<double> map = r.sphere;
        reset_peak_rss();
        rss0 = engine::current_rss_bytes();
        state.ResumeTiming();
        rep = stages::optimize_map(r.surface.vertices, r.surface.triangles, map, o);
        peak = engine::peak_rss_bytes();
    }
    const double nv = static_cast<double>(r.surface.vertex_count());
    state.counters["vertices"] = nv;
    state.counters["iterations"] = rep.iterations;
    state.counters["D_A_before"] = rep.before.area_distortion;
    state.counters["D_A"] = rep.after.area_distortion;
    state.counters["flips"] = static_cast<double>(rep.after.flips);
    state.counters["bytes_per_vertex"] = static_cast<double>(peak - rss0) / nv;
    state.SetLabel(std::string(sphere ? "sphere" : "ellipsoid") + " threads=" +
                   std::to_string(threads) + " | " + rep.termination);
}

}  // namespace

BENCHMARK(BM_optimize)
    ->ArgsProduct({{0, 1}, {10'000, 50'000, 100'000, 200'000}, {1, 2}})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

BENCHMARK_MAIN();
