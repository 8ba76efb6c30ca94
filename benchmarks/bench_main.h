#pragma once
/// main() of every benchmark program: the executable's allocator settings
/// (engine::configure_allocator), then Google Benchmark's usual main.
#include <benchmark/benchmark.h>

#include "engine/memory.h"

#define VOXSPHERE_BENCHMARK_MAIN()                                  \
    int main(int argc, char** argv) {                               \
        voxsphere::engine::configure_allocator();                   \
        benchmark::Initialize(&argc, argv);                         \
        if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1; \
        benchmark::RunSpecifiedBenchmarks();                        \
        benchmark::Shutdown();                                      \
        return 0;                                                   \
    }
