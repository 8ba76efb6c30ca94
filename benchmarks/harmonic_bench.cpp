// Latitude and longitude solves (thesis §2.2.2) with the three linear solvers, on geodesic
// spheres of about 10k, 50k, 100k and 400k vertices (10·f² + 2 vertices for frequency f). The
// spheres are too regular to show clustering, but fine for timing. Also the direct factorizations
// of the latitude system alone: Eigen LDLT, Eigen LLT, CHOLMOD supernodal LLT.
// CPU time is the process's (all threads: TBB assembly, any BLAS threads), so CPU/wall > 1 shows
// parallelism. Run e.g. --benchmark_filter='/(32|71|100)/[02]' for the two direct solvers.
#include <benchmark/benchmark.h>

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <map>
#include <memory>
#include <numbers>
#include <vector>

#include "benchmarks/bench_main.h"
#include "engine/graph_util.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "tests/test_meshes.h"

namespace {

using namespace voxsphere;

struct Case {
    test::TriMesh mesh;
    engine::Adjacency graph;
    std::vector<double> theta;  // cholesky latitude, input of the longitude benchmark
};

const Case& get_case(int32_t frequency) {
    static std::map<int32_t, std::unique_ptr<Case>> cache;
    auto& c = cache[frequency];
    if (!c) {
        c = std::make_unique<Case>();
        c->mesh = test::geodesic_sphere(frequency);
        c->graph = engine::adjacency_from_triangles(c->mesh.triangles, c->mesh.vertex_count());
        c->theta = stages::solve_latitude(c->graph, 0, 11).theta;
    }
    return *c;
}

// Second benchmark argument: 0 cholesky (Eigen LDLT), 1 cg, 2 cholmod.
stages::HarmonicOptions options_for(int64_t solver) {
    stages::HarmonicOptions o;
    o.solver = solver == 0   ? stages::LinearSolver::cholesky
               : solver == 1 ? stages::LinearSolver::cg
                             : stages::LinearSolver::cholmod;
    return o;
}

void BM_latitude(benchmark::State& state) {
    const Case& c = get_case(static_cast<int32_t>(state.range(0)));
    const auto options = options_for(state.range(1));
    stages::LatitudeResult r;
    for (auto _ : state) {
        r = stages::solve_latitude(c.graph, 0, 11, options);
        benchmark::DoNotOptimize(r.theta.data());
    }
    state.counters["vertices"] = c.mesh.vertex_count();
    state.counters["iterations"] = r.report.iterations;
    state.counters["residual"] = r.report.residual;
    state.SetLabel(r.report.solver);
}

void BM_longitude(benchmark::State& state) {
    const Case& c = get_case(static_cast<int32_t>(state.range(0)));
    const auto options = options_for(state.range(1));
    stages::LongitudeResult r;
    for (auto _ : state) {
        r = stages::solve_longitude(c.graph, c.theta, 0, 11, options);
        benchmark::DoNotOptimize(r.phi.data());
    }
    state.counters["vertices"] = c.mesh.vertex_count();
    state.counters["iterations"] = r.report.iterations;
    state.counters["residual"] = r.report.residual;
    state.SetLabel(r.report.solver);
}

// The reduced latitude Laplacian, factorized by Eigen's LDLT (range(1) = 0) or LLT (1), both
// AMD ordering, or CHOLMOD's supernodal LLT (2).
void BM_factorization(benchmark::State& state) {
    const Case& c = get_case(static_cast<int32_t>(state.range(0)));
    const auto& g = c.graph;
    const int32_t n = g.vertex_count();
    // Free vertices: all but 0 and 11 (renumbered by skipping them).
    auto index = [](int32_t v) { return v < 11 ? v - 1 : v - 2; };
    std::vector<Eigen::Triplet<double>> t;
    Eigen::VectorXd b = Eigen::VectorXd::Zero(n - 2);
    for (int32_t v = 0; v < n; ++v) {
        if (v == 0 || v == 11) continue;
        t.emplace_back(index(v), index(v), g.degree(v));
        for (const int32_t u : g.of(v)) {
            if (u == 11) b[index(v)] += std::numbers::pi;
            else if (u != 0) t.emplace_back(index(v), index(u), -1.0);
        }
    }
    Eigen::SparseMatrix<double> a(n - 2, n - 2);
    a.setFromTriplets(t.begin(), t.end());
    for (auto _ : state) {
        if (state.range(1) == 0) {
            Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> s(a);
            Eigen::VectorXd x = s.solve(b);
            benchmark::DoNotOptimize(x.data());
        } else if (state.range(1) == 1) {
            Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> s(a);
            Eigen::VectorXd x = s.solve(b);
            benchmark::DoNotOptimize(x.data());
        } else {
            // Same settings as stages/harmonic.cpp: AMD ordering only.
            Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> s;
            s.cholmod().nmethods = 1;
            s.cholmod().method[0].ordering = CHOLMOD_AMD;
            s.compute(a);
            Eigen::VectorXd x = s.solve(b);
            benchmark::DoNotOptimize(x.data());
        }
    }
    state.SetLabel(state.range(1) == 0 ? "ldlt" : state.range(1) == 1 ? "llt" : "cholmod");
}

// Frequencies 32, 71, 100, 200: 10'242, 50'412, 100'002, 400'002 vertices. Second argument:
// 0 cholesky, 1 cg, 2 cholmod (in BM_factorization: 0 ldlt, 1 llt, 2 cholmod).
void sizes(benchmark::internal::Benchmark* b) {
    for (const int64_t f : {32, 71, 100, 200})
        for (const int64_t s : {0, 1, 2}) b->Args({f, s});
    b->Unit(benchmark::kMillisecond)->Repetitions(5)->ReportAggregatesOnly(true);
    b->MeasureProcessCPUTime()->UseRealTime();
}

BENCHMARK(BM_latitude)->Apply(sizes);
BENCHMARK(BM_longitude)->Apply(sizes);
BENCHMARK(BM_factorization)->Apply(sizes);

}  // namespace

VOXSPHERE_BENCHMARK_MAIN()
