// Timings of the first path (issue #2): surface build, latitude and longitude solves and the
// SH fit on voxel ellipsoids with about 10k, 50k and 100k surface vertices.
//   build/pipeline_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>

#include "benchmarks/bench_main.h"
#include "engine/config.h"
#include "engine/graph_util.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/poles.h"
#include "stages/sh_fit.h"
#include "stages/surface.h"

using namespace voxsphere;

namespace {

engine::LabelImage ellipsoid(double a) {
    const double b = 0.8 * a, c = 0.6 * a;
    const auto n = static_cast<int64_t>(2 * a + 6);
    const double m = static_cast<double>(n) / 2.0;
    return engine::make_binary_image({n, n, n}, [&](auto x, auto y, auto z) {
        const double dx = (static_cast<double>(x) - m) / a, dy = (static_cast<double>(y) - m) / b,
                     dz = (static_cast<double>(z) - m) / c;
        return dx * dx + dy * dy + dz * dz <= 1.0;
    });
}

// A voxel ellipsoid whose surface has about `vertices` vertices (semi-axis found by bisection,
// since the count grows with the area: ~ a²).
struct Case {
    engine::LabelImage image;
    engine::VoxelMask mask;
    engine::Surface surface;
    engine::Adjacency graph;
    stages::Poles poles;
    std::vector<double> theta, sphere;
};

const Case& case_for(int64_t vertices) {
    static std::map<int64_t, Case> cache;
    auto it = cache.find(vertices);
    if (it != cache.end()) return it->second;
    double lo = 5, hi = 200;
    Case c;
    for (int iter = 0; iter < 30; ++iter) {
        const double a = 0.5 * (lo + hi);
        c.image = ellipsoid(a);
        c.mask = stages::extract_object(c.image, 0).mask;
        c.surface = stages::build_surface(c.mask);
        const double ratio = static_cast<double>(c.surface.vertex_count()) /
                             static_cast<double>(vertices);
        if (std::abs(ratio - 1.0) < 0.02) break;
        (ratio > 1.0 ? hi : lo) = a;
    }
    c.graph = engine::adjacency_from_triangles(c.surface.triangles, c.surface.vertex_count());
    c.poles = stages::find_poles(c.graph);
    c.theta = stages::solve_latitude(c.graph, c.poles.north, c.poles.south).theta;
    const auto lon = stages::solve_longitude(c.graph, c.theta, c.poles.north, c.poles.south);
    c.sphere = stages::spherical_to_cartesian(c.theta, lon.phi);
    return cache.emplace(vertices, std::move(c)).first->second;
}

void set_counters(benchmark::State& state, const Case& c) {
    state.counters["vertices"] = static_cast<double>(c.surface.vertex_count());
}

void BM_surface(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    for (auto _ : state) benchmark::DoNotOptimize(stages::build_surface(c.mask));
    set_counters(state, c);
}

void BM_latitude(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    stages::HarmonicOptions o;
    o.solver = state.range(1) == 0 ? stages::LinearSolver::cholesky : stages::LinearSolver::cg;
    for (auto _ : state)
        benchmark::DoNotOptimize(stages::solve_latitude(c.graph, c.poles.north, c.poles.south, o));
    set_counters(state, c);
    state.SetLabel(state.range(1) == 0 ? "cholesky" : "cg");
}

void BM_longitude(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    stages::HarmonicOptions o;
    o.solver = state.range(1) == 0 ? stages::LinearSolver::cholesky : stages::LinearSolver::cg;
    for (auto _ : state)
        benchmark::DoNotOptimize(
            stages::solve_longitude(c.graph, c.theta, c.poles.north, c.poles.south, o));
    set_counters(state, c);
    state.SetLabel(state.range(1) == 0 ? "cholesky" : "cg");
}

void BM_sh_fit_degree20(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    stages::ShFitOptions o;
    o.degree = 20;
    for (auto _ : state) benchmark::DoNotOptimize(stages::fit_sh(c.sphere, c.surface.vertices, o));
    set_counters(state, c);
}

void BM_pipeline(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    const engine::Config config;
    for (auto _ : state) {
        engine::ObjectRecord record;
        stages::run_pipeline(c.image, 0, config, record);
        benchmark::DoNotOptimize(record);
    }
    set_counters(state, c);
}

}  // namespace

BENCHMARK(BM_surface)->Arg(10'000)->Arg(50'000)->Arg(100'000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_latitude)
    ->ArgsProduct({{10'000, 50'000, 100'000}, {0, 1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_longitude)
    ->ArgsProduct({{10'000, 50'000, 100'000}, {0, 1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_sh_fit_degree20)->Arg(10'000)->Arg(50'000)->Arg(100'000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_pipeline)->Arg(10'000)->Arg(50'000)->Arg(100'000)->Unit(benchmark::kMillisecond);
VOXSPHERE_BENCHMARK_MAIN()
