// Paper IV hierarchy (issue #5): build + map of voxel ellipsoids (semi-axes a, 0.8a, 0.6a) of
// about 25k, 50k, 100k and 200k surface vertices on one thread (target: 100k in <= 30 s,
// near-linear), from the surface to the final map (final objective as configured: combined by
// default).
//   build/benchmarks/hierarchy_bench [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <cmath>
#include <cstdio>

#include "benchmarks/bench_main.h"
#include "engine/config.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/surface.h"

using namespace voxsphere;

namespace {

engine::LabelImage ellipsoid(double a) {
    const auto n = static_cast<int64_t>(2 * a + 6);
    const double m = static_cast<double>(n) / 2.0;
    return engine::make_binary_image({n, n, n}, [&](auto x, auto y, auto z) {
        const double dx = (static_cast<double>(x) - m) / a,
                     dy = (static_cast<double>(y) - m) / (0.8 * a),
                     dz = (static_cast<double>(z) - m) / (0.6 * a);
        return dx * dx + dy * dy + dz * dz <= 1.0;
    });
}

/// The semi-axis a giving about `vertices` surface vertices (V grows like a²).
double semi_axis(int64_t vertices) {
    double a = 20.0;
    for (int k = 0; k < 4; ++k) {
        const auto s = stages::build_surface(stages::extract_object(ellipsoid(a), 0).mask, {});
        const double ratio =
            static_cast<double>(s.vertex_count()) / static_cast<double>(vertices);
        if (std::abs(ratio - 1.0) < 0.03) break;
        a /= std::sqrt(ratio);
    }
    return a;
}

/// Seconds of the record's stages named `a` or `b`.
double stage_seconds(const engine::ObjectRecord& r, const char* a, const char* b) {
    double s = 0.0;
    for (const auto& t : r.timings)
        if (t.stage == a || t.stage == b) s += t.seconds;
    return s;
}

void BM_Hierarchy(benchmark::State& state) {
    tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 1);
    const auto image = ellipsoid(semi_axis(state.range(0)));
    engine::Config config;
    config.param.method = "hierarchy";
    config.sh.degree = 0;
    config.sh.error_degrees = {};
    config.descriptors.enabled = false;
    for (auto _ : state) {
        engine::ObjectRecord r;
        stages::run_pipeline(image, 0, config, r);
        // The time of the method itself: pre-detection + decimation and the level maps.
        state.SetIterationTime(stage_seconds(r, "hierarchy", "hierarchy_map"));
        state.counters["vertices"] = r.surface.vertex_count();
        state.counters["levels"] = r.hierarchy.levels;
        state.counters["flips"] = static_cast<double>(r.metrics.flips);
        state.counters["D_A"] = r.metrics.area_distortion;
        state.counters["D_L"] = r.metrics.length_distortion;
        state.counters["final_its"] = r.optimize.iterations;
        state.counters["final_s"] = r.optimize.seconds;
        // Per level (vertices, flips after reinsertion, iterations, seconds, D_A), to see where
        // the time grows.
        const auto& h = r.hierarchy;
        std::fprintf(stderr, "levels of %d vertices:", r.surface.vertex_count());
        for (size_t l = 0; l < h.vertices.size(); ++l)
            std::fprintf(stderr, " [%d v, %lld in, %d it, %.2f s, D_A %.3f]", h.vertices[l],
                         static_cast<long long>(
                             l < h.flips_inserted.size() ? h.flips_inserted[l] : -1),
                         l < h.iterations.size() ? h.iterations[l] : -1,
                         l < h.seconds.size() ? h.seconds[l] : -1.0,
                         l < h.area_distortion.size() ? h.area_distortion[l] : -1.0);
        std::fprintf(stderr, "\n");
    }
}
BENCHMARK(BM_Hierarchy)->Arg(25'000)->Arg(50'000)->Arg(100'000)->Arg(200'000)
    ->Unit(benchmark::kSecond)
    ->UseManualTime()->Iterations(1);

}  // namespace

VOXSPHERE_BENCHMARK_MAIN()
