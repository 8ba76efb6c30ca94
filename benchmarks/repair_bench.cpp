// Issue #9: topology repair of a 256³ label with 50 handles (target ≤ 5 s on this machine): a
// 240³ solid box (13.8M voxels) pierced by 50 tunnels of radius 3 along z (a 5 × 10 grid), i.e.
// genus 50; repair by each mode, one thread (the stage is serial).
//   build/benchmarks/repair_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include "benchmarks/bench_main.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/repair.h"

using namespace voxsphere;

namespace {

const engine::VoxelMask& pierced_box() {
    static const engine::VoxelMask mask = [] {
        const auto image = engine::make_binary_image({256, 256, 256}, [](auto x, auto y, auto z) {
            if (x < 8 || y < 8 || z < 8 || x >= 248 || y >= 248 || z >= 248) return false;
            for (int i = 0; i < 5; ++i)
                for (int j = 0; j < 10; ++j) {
                    const int64_t cx = 32 + 48 * i, cy = 18 + 24 * j;
                    if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= 9) return false;
                }
            return true;
        });
        stages::ExtractOptions o;
        return stages::extract_object(image, 0, o).mask;
    }();
    return mask;
}

void BM_repair(benchmark::State& state) {
    const auto& mask = pierced_box();
    stages::RepairOptions o;
    o.mode = static_cast<stages::RepairMode>(state.range(0));
    stages::RepairResult r;
    for (auto _ : state) {
        r = stages::repair_topology(mask, o);
        benchmark::DoNotOptimize(r.mask.data.data());
    }
    state.counters["handles"] = static_cast<double>(r.report.handles_before);
    state.counters["added"] = static_cast<double>(r.report.voxels_added);
    state.counters["removed"] = static_cast<double>(r.report.voxels_removed);
    state.counters["voxels"] = static_cast<double>(r.report.voxels_before);
    state.SetLabel(r.report.mode);
}

void BM_voxel_topology(benchmark::State& state) {
    const auto& mask = pierced_box();
    for (auto _ : state) benchmark::DoNotOptimize(stages::voxel_topology(mask, 6));
}

}  // namespace

BENCHMARK(BM_repair)
    ->ArgName("mode")
    ->Arg(static_cast<int>(stages::RepairMode::fill))
    ->Arg(static_cast<int>(stages::RepairMode::cut))
    ->Arg(static_cast<int>(stages::RepairMode::minimal))
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK(BM_voxel_topology)->Unit(benchmark::kMillisecond)->Iterations(1);
VOXSPHERE_BENCHMARK_MAIN()
