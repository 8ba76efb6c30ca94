// Exact k-NN query over a store-layout descriptor matrix (issue 7 target: 1,000,000 × 64 in
// ≤ 0.5 s on this 2-core machine) and FAISS IVF-Flat (target ≤ 10 ms at recall@10 ≥ 0.95).
// Two kinds of data (fixed seed), written once with io::write_descriptor_matrix into the system
// temp folder and removed at exit:
//   0  i.i.d. standard Gaussian coordinates: no structure at all, the worst case of any
//      approximate index (every direction carries the same variance);
//   1  descriptor-like: Gaussian with a decaying variance spectrum λ_j = j^-3.7 (j = 1…dim), the
//      power law fitted to the principal-component spectrum of the real descriptor matrix
//      (1,405 objects of ../shared/data, default config, 30 singular values: λ_j/λ_1 = 1, 0.087,
//      0.037, 0.011, 0.009, …, 3e-6 at j = 30; 87 % of the variance in the first component,
//      99 % in the first five). L2 search and k-means are rotation invariant, so the principal
//      axes are left on the coordinate axes.
//   2  aligned-like (descriptors.kind = aligned, degree 3: 51 dimensions): Gaussian with the
//      variance spectrum λ_j = j^-2, the power law fitted to the principal-component spectrum
//      of the aligned descriptors of 247 objects of ../shared/data (the retrieval benchmark's
//      atlases and copies: λ_j/λ_1 = 1, 0.37, 0.055, 0.026, 0.017, …; fitted exponent −1.97).
//      Searched with the 4 (or 8) sign-pattern queries T_S q, merged (docs/retrieval.md).
// The queries are drawn from the same distribution as the rows (not rows of the matrix).
// Run: query_bench [--benchmark_filter=...]. "hdf5" streams row blocks from the file (the
// `voxsphere query` path; the file is in the page cache after the first repetition), "memory"
// scans a matrix already in RAM (the compute part alone).
#include <benchmark/benchmark.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <unistd.h>
#include <vector>

#include "benchmarks/bench_main.h"
#include "io/ann_index.h"
#include "io/store.h"
#include "stages/descriptor_space.h"
#include "stages/descriptors.h"
#include "stages/search.h"

namespace {

using namespace voxsphere;

enum DataKind : int64_t { kGaussian = 0, kDescriptorLike = 1, kAlignedLike = 2 };

/// Standard deviation of coordinate j (0-based) for the data kind.
float coordinate_scale(int64_t kind, int64_t j) {
    if (kind == kDescriptorLike) return static_cast<float>(std::pow(static_cast<double>(j + 1), -1.85));
    if (kind == kAlignedLike) return 1.0F / static_cast<float>(j + 1);
    return 1.0F;
}

std::vector<float> random_rows(int64_t rows, int64_t dim, int64_t kind, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<float> n;
    std::vector<float> v(static_cast<size_t>(rows * dim));
    for (int64_t r = 0; r < rows; ++r)
        for (int64_t j = 0; j < dim; ++j)
            v[static_cast<size_t>(r * dim + j)] = coordinate_scale(kind, j) * n(rng);
    return v;
}

struct Fixture {
    int64_t rows = 0, dim = 0, kind = -1;
    std::vector<float> data;
    std::filesystem::path file;
    ~Fixture() {
        std::error_code ec;
        if (!file.empty()) std::filesystem::remove(file, ec);
    }
};

Fixture& fixture(int64_t rows, int64_t dim, int64_t kind = kGaussian) {
    static Fixture f;
    if (f.rows != rows || f.dim != dim || f.kind != kind) {
        f.data = random_rows(rows, dim, kind, 42);
        f.rows = rows;
        f.dim = dim;
        f.kind = kind;
        f.file = std::filesystem::temp_directory_path() /
                 ("voxsphere_query_bench_" + std::to_string(::getpid()) + ".h5");
        std::error_code ec;
        std::filesystem::remove(f.file, ec);
        io::write_descriptor_matrix(f.file.string(), f.data, dim);
    }
    return f;
}

std::vector<float> query_vector(int64_t dim, uint64_t seed, int64_t kind = kGaussian) {
    return random_rows(1, dim, kind, seed);
}

stages::RowBlockReader reader_of(const Fixture& f) {
    return [&f](int64_t first, int64_t count, float* out) {
        std::copy_n(f.data.data() + first * f.dim, count * f.dim, out);
    };
}

/// FAISS IVF-Flat (nlist 1024) over the fixture's matrix, built once per matrix (its build time
/// is printed).
const io::ApproximateIndex& index_of(const Fixture& f) {
    static std::unique_ptr<io::ApproximateIndex> index;
    static std::array<int64_t, 3> built{-1, -1, -1};
    if (!index || built != std::array<int64_t, 3>{f.rows, f.dim, f.kind}) {
        const auto start = std::chrono::steady_clock::now();
        io::IvfOptions o;
        o.nlist = 1024;
        o.train_rows = 40 * 1024;
        index = std::make_unique<io::ApproximateIndex>(
            io::ApproximateIndex::build(f.rows, f.dim, reader_of(f), o));
        built = {f.rows, f.dim, f.kind};
        std::fprintf(stderr, "IVF-Flat build (nlist 1024, %lld rows, data kind %lld): %.1f s\n",
                     static_cast<long long>(f.rows), static_cast<long long>(f.kind),
                     std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                         .count());
    }
    return *index;
}

/// recall@10 of `approximate` against `exact` (query → nearest first) over 100 queries drawn
/// from the data kind's distribution.
template <class Exact, class Approximate>
double recall_at_10(int64_t dim, int64_t kind, Exact exact, Approximate approximate) {
    constexpr int kQueries = 100;
    double hits = 0.0;
    for (int q = 0; q < kQueries; ++q) {
        const auto query = query_vector(dim, 1000 + static_cast<uint64_t>(q), kind);
        std::set<int64_t> truth;
        for (const auto& n : exact(query)) truth.insert(n.row);
        for (const auto& n : approximate(query)) hits += static_cast<double>(truth.count(n.row));
    }
    return hits / (10.0 * kQueries);
}

/// k = 10 and the metric of argument 2 (0: l2, 1: cosine).
stages::SearchOptions options_of(const benchmark::State& state) {
    stages::SearchOptions o;
    o.k = 10;
    o.metric = state.range(2) == 0 ? stages::Metric::l2 : stages::Metric::cosine;
    return o;
}

void BM_exact_query_hdf5(benchmark::State& state) {
    const int64_t rows = state.range(0), dim = state.range(1);
    Fixture& f = fixture(rows, dim);
    const stages::SearchOptions o = options_of(state);
    uint64_t seed = 1;
    for (auto _ : state) {
        const io::DescriptorMatrixReader m(f.file.string());
        const auto q = query_vector(dim, seed++);
        auto r = stages::exact_knn(m.rows(), m.dimension(),
                                   [&](int64_t first, int64_t count, float* out) {
                                       m.read(first, count, out);
                                   },
                                   q, o);
        benchmark::DoNotOptimize(r.data());
    }
    state.counters["rows_per_s"] =
        benchmark::Counter(static_cast<double>(rows), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_exact_query_memory(benchmark::State& state) {
    const int64_t rows = state.range(0), dim = state.range(1);
    Fixture& f = fixture(rows, dim);
    const stages::SearchOptions o = options_of(state);
    uint64_t seed = 1;
    for (auto _ : state) {
        const auto q = query_vector(dim, seed++);
        auto r = stages::exact_knn(rows, dim,
                                   [&](int64_t first, int64_t count, float* out) {
                                       std::copy_n(f.data.data() + first * dim, count * dim, out);
                                   },
                                   q, o);
        benchmark::DoNotOptimize(r.data());
    }
}

/// FAISS IVF-Flat over the matrix of data kind argument 3 (nlist 1024, built once per kind: its
/// build time is printed), nprobe = argument 2; recall@10 against the exact search over 100
/// queries of the same distribution.
void BM_approximate_query(benchmark::State& state) {
    const int64_t rows = state.range(0), dim = state.range(1), kind = state.range(3);
    const auto nprobe = static_cast<int32_t>(state.range(2));
    Fixture& f = fixture(rows, dim, kind);
    const stages::RowBlockReader read = reader_of(f);
    const io::ApproximateIndex* index = &index_of(f);
    stages::SearchOptions exact;
    exact.k = 10;
    const double recall = recall_at_10(
        dim, kind, [&](const auto& q) { return stages::exact_knn(rows, dim, read, q, exact); },
        [&](const auto& q) { return index->search(q, 10, nprobe); });
    uint64_t seed = 1;
    for (auto _ : state) {
        const auto q = query_vector(dim, seed++, kind);
        auto r = index->search(q, 10, nprobe);
        benchmark::DoNotOptimize(r.data());
    }
    state.counters["recall_at_10"] = recall;
}

/// Aligned descriptors (data kind 2, degree 3): IVF-Flat searched with the transformed queries
/// of argument 3 sign patterns (4: rotations, 8: with --mirror), merged; recall@10 against the
/// exact minimum over the same patterns (stages::exact_knn_min) over 100 queries.
void BM_approximate_aligned_query(benchmark::State& state) {
    const int64_t rows = state.range(0), dim = state.range(1);
    const auto nprobe = static_cast<int32_t>(state.range(2));
    const bool mirror = state.range(3) == 8;
    stages::DescriptorOptions d;
    d.kind = stages::DescriptorKind::aligned;
    d.aligned_degree = 3;
    if (stages::descriptor_dimension(d) != dim) {
        state.SkipWithError("dim must be the aligned degree-3 dimension (51)");
        return;
    }
    Fixture& f = fixture(rows, dim, kAlignedLike);
    const stages::RowBlockReader read = reader_of(f);
    const io::ApproximateIndex* index = &index_of(f);
    const auto patterns = stages::sign_patterns(d, mirror);
    stages::SearchOptions exact;
    exact.k = 10;
    const double recall = recall_at_10(
        dim, kAlignedLike,
        [&](const auto& q) {
            return stages::exact_knn_min(rows, dim, read,
                                         stages::transformed_queries(q, d, patterns), exact);
        },
        [&](const auto& q) {
            return stages::merge_neighbors(
                index->search_batch(stages::transformed_queries(q, d, patterns), 10, nprobe), 10);
        });
    uint64_t seed = 1;
    for (auto _ : state) {
        const auto q = query_vector(dim, seed++, kAlignedLike);
        const auto t = stages::transformed_queries(q, d, patterns);
        auto r = stages::merge_neighbors(index->search_batch(t, 10, nprobe), 10);
        benchmark::DoNotOptimize(r.data());
    }
    state.counters["recall_at_10"] = recall;
}

}  // namespace

BENCHMARK(BM_approximate_aligned_query)
    ->ArgNames({"rows", "dim", "nprobe", "patterns"})
    ->Args({1'000'000, 51, 4, 4})
    ->Args({1'000'000, 51, 8, 4})
    ->Args({1'000'000, 51, 12, 4})
    ->Args({1'000'000, 51, 16, 4})
    ->Args({1'000'000, 51, 32, 4})
    ->Args({1'000'000, 51, 16, 8})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_approximate_query)
    ->ArgNames({"rows", "dim", "nprobe", "kind"})
    ->Args({1'000'000, 64, 4, kDescriptorLike})
    ->Args({1'000'000, 64, 8, kDescriptorLike})
    ->Args({1'000'000, 64, 16, kDescriptorLike})
    ->Args({1'000'000, 64, 32, kDescriptorLike})
    ->Args({1'000'000, 64, 16, kGaussian})
    ->Args({1'000'000, 64, 64, kGaussian})
    ->Args({1'000'000, 64, 256, kGaussian})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_exact_query_hdf5)
    ->Args({1'000'000, 64, 0})
    ->Args({1'000'000, 64, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);
BENCHMARK(BM_exact_query_memory)
    ->Args({1'000'000, 64, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);
VOXSPHERE_BENCHMARK_MAIN()
