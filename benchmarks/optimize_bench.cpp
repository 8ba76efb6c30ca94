// Optimization of the harmonic map (issue #3): voxel spheres and ellipsoids (semi-axes a, 0.8a,
// 0.6a) of about 10k, 50k, 100k and 200k surface vertices, 1 and 2 threads: time from the
// harmonic map to D_A ≤ 0.05 (area objective, checked every 10 iterations) and the optimizer's
// peak memory per vertex (peak RSS reset before the call: /proc/self/clear_refs).
//   scripts/bench_optimize.sh runs every case in its own process and fits the exponent.
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <tbb/global_control.h>

#include <cmath>
#include <algorithm>
#include <fstream>
#include <map>

#include "benchmarks/bench_main.h"
#include "engine/config.h"
#include "engine/errors.h"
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

/// Initial map of `method` (no optimization) of a shape with about `vertices` surface vertices;
/// the vertex count grows like a², so a ≈ a₀·sqrt(V/V₀) after one trial. The table's cases use
/// the harmonic map: `auto` (the default) gives the 101k ellipsoid Paper III's convex map since
/// session 4 (one cluster region pre-detected), a start of its own (shape 2 below).
engine::ObjectRecord initial_case(bool sphere, int64_t vertices, const char* method) {
    engine::Config config;
    config.optimize.enabled = false;
    config.sh.degree = 0;
    config.descriptors.enabled = false;  // needs degree 1
    config.sh.error_degrees = {};
    config.param.method = method;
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
    const bool auto_map = state.range(0) == 2;  // ellipsoid, auto's initial map
    const int64_t target_vertices = state.range(1);
    const auto threads = static_cast<int>(state.range(2));
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                              static_cast<size_t>(threads));
    const engine::ObjectRecord r =
        initial_case(sphere, target_vertices, auto_map ? "auto" : "harmonic");
    stages::OptimizeOptions o;
    o.objective = stages::Objective::area;
    o.target_area_distortion = 0.05;
    o.target_check_interval = 1;  // the time to D_A ≤ 0.05, not to the next tenth iteration
    o.equalize_latitude = engine::Config{}.optimize.equalize_latitude;  // the default start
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
    state.counters["r_min_before"] = rep.before.area_ratio_min;
    state.counters["r_max_before"] = rep.before.area_ratio_max;
    state.counters["evaluations"] = static_cast<double>(rep.evaluations);
    state.counters["flips"] = static_cast<double>(rep.after.flips);
    state.counters["bytes_per_vertex"] = static_cast<double>(peak - rss0) / nv;
    state.SetLabel(std::string(sphere ? "sphere" : auto_map ? "ellipsoid-" + r.method : "ellipsoid") +
                   " threads=" + std::to_string(threads) + " | " + rep.termination);
}

/// Issue #8's objects: 8 generated phantoms (demo --generate's shapes, seed 1) of 4.5k–5.5k
/// vertices, auto's initial map, the default config's optimizer (combined objective, stopping
/// rule, area-bound finish); one thread. Time per object and per iteration.
void BM_optimize_small(benchmark::State& state) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    engine::Config config;
    config.optimize.enabled = false;  // the initial map (auto: no hierarchy without it)
    config.sh.degree = 0;
    config.descriptors.enabled = false;
    config.sh.error_degrees = {};
    constexpr int kObjects = 8;
    std::vector<engine::ObjectRecord> records(kObjects);
    for (int i = 0; i < kObjects; ++i) {
        std::string shape;
        const engine::Phantom p = engine::generated_phantom(i, 1, shape, 4500, 5500);
        auto& r = records[static_cast<size_t>(i)];
        try {
            stages::run_pipeline(p.image, 0, config, r);
        } catch (const engine::NumericalError&) {
            // An initial map with flips fails the metrics stage without the optimizer; the map
            // itself is there, and the optimizer untangles it.
            if (r.failed_stage != std::string("metrics")) throw;
        }
    }
    const stages::OptimizeOptions o = stages::optimize_options(engine::Config{}.optimize);
    int64_t iterations = 0, evaluations = 0, vertices = 0;
    double worst = 0.0;
    for (auto _ : state) {
        iterations = evaluations = vertices = 0;
        worst = 0.0;
        for (const auto& r : records) {
            std::vector<double> map = r.sphere;
            const auto rep = stages::optimize_map(r.surface.vertices, r.surface.triangles, map, o);
            iterations += rep.iterations;
            evaluations += rep.evaluations;
            vertices += r.surface.vertex_count();
            worst = std::max(worst, rep.after.flips > 0 ? 1e9 : rep.after.area_distortion);
        }
    }
    state.counters["objects"] = kObjects;
    state.counters["vertices"] = static_cast<double>(vertices) / kObjects;
    state.counters["iterations"] = static_cast<double>(iterations);
    state.counters["evaluations"] = static_cast<double>(evaluations);
    state.counters["D_A_max"] = worst;
}

}  // namespace

BENCHMARK(BM_optimize_small)->Unit(benchmark::kMillisecond)->Iterations(3);

BENCHMARK(BM_optimize)
    ->ArgsProduct({{0, 1}, {10'000, 50'000, 100'000, 200'000}, {1, 2}})
    ->Args({2, 100'000, 1})
    ->Args({2, 100'000, 2})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

VOXSPHERE_BENCHMARK_MAIN()
