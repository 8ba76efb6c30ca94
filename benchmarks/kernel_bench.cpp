// Issue #6 (Paper I): kernel computation and the whole star-shaped path on one thread, for a
// voxel ball (radius 121: a radius-110 ball has 126k face-boundary voxels) and a bumpy star-shaped
// blob (engine::star_blob) with about 150k boundary voxels each (the thesis' largest objects; it
// reports up to two minutes).
//   build/benchmarks/kernel_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <map>

#include "engine/config.h"
#include "engine/memory.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/kernel.h"
#include "stages/pipeline.h"

using namespace voxsphere;

namespace {

struct Case {
    engine::LabelImage image;
    engine::VoxelMask mask;
};

// 0: ball of radius 121, 1: star_blob(radius 116, amplitude 0.3): ~150k boundary voxels each.
const Case& case_for(int64_t which) {
    static std::map<int64_t, Case> cache;
    auto it = cache.find(which);
    if (it != cache.end()) return it->second;
    Case c;
    if (which == 0) {
        const double r = 121.0;
        const int64_t n = 2 * 121 + 7, m = 124;
        c.image = engine::make_binary_image({n, n, n}, [&](auto x, auto y, auto z) {
            const double dx = static_cast<double>(x - m), dy = static_cast<double>(y - m),
                         dz = static_cast<double>(z - m);
            return dx * dx + dy * dy + dz * dz <= r * r;
        });
    } else {
        c.image = engine::star_blob(116.0, 0.3);
    }
    c.mask = stages::extract_object(c.image, 0).mask;
    return cache.emplace(which, std::move(c)).first->second;
}

void BM_kernel(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    stages::KernelOptions o;
    o.early_test = state.range(1) != 0;
    stages::KernelResult k;
    for (auto _ : state) {
        k = stages::compute_kernel(c.mask, o);
        benchmark::DoNotOptimize(k.voxels);
    }
    state.counters["boundary_voxels"] = static_cast<double>(k.boundary_voxels);
    state.counters["kernel_voxels"] = static_cast<double>(k.voxels);
    state.counters["early_removed"] = static_cast<double>(k.early_removed);
    state.counters["applied"] = static_cast<double>(k.applied);
    state.counters["removing"] = static_cast<double>(k.removing);
}

void BM_starshaped_path(benchmark::State& state) {
    const Case& c = case_for(state.range(0));
    engine::Config config;
    config.param.method = "starshaped";
    config.optimize.enabled = false;  // the thesis' path: kernel, projection, fit
    engine::ObjectRecord r;
    for (auto _ : state) {
        r = engine::ObjectRecord{};
        stages::run_pipeline(c.image, 0, config, r);
        benchmark::DoNotOptimize(r.coefficients.data());
    }
    for (const auto& t : r.timings) state.counters[t.stage + "_s"] = t.seconds;
    state.counters["vertices"] = r.surface.vertex_count();
    state.counters["radial_flips"] = static_cast<double>(r.kernel.radial_flips);
    state.counters["flips"] = static_cast<double>(r.metrics.flips);
    state.counters["rms20_voxels"] = r.reconstruction.back().rms_voxels;
    state.counters["peak_rss_MiB"] =
        static_cast<double>(r.timings.back().peak_rss_bytes) / (1024.0 * 1024.0);
}

}  // namespace

BENCHMARK(BM_kernel)->ArgsProduct({{0, 1}, {1, 0}})->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_starshaped_path)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(1);

int main(int argc, char** argv) {
    tbb::global_control one_core(tbb::global_control::max_allowed_parallelism, 1);
    voxsphere::engine::configure_allocator();
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
