#include "stages/harmonic.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/CholmodSupport>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <algorithm>
#include <cmath>
#include <deque>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {
namespace {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
using Vector = Eigen::VectorXd;

constexpr int32_t kRemoved = -2;
constexpr int32_t kFixed = -1;

// Loops over vertices run in parallel above this size (below it TBB's overhead dominates).
constexpr int32_t kParallelGrain = 4096;

template <typename Body>
void for_vertices(int32_t n, Body&& body) {
    if (n < kParallelGrain) {
        for (int32_t v = 0; v < n; ++v) body(v);
        return;
    }
    tbb::parallel_for(tbb::blocked_range<int32_t>(0, n, kParallelGrain),
                      [&](const tbb::blocked_range<int32_t>& r) {
                          for (int32_t v = r.begin(); v != r.end(); ++v) body(v);
                      });
}

// Every free vertex must reach a fixed vertex through non-removed vertices, otherwise the
// reduced Laplacian is singular on that component.
void check_components(const engine::Adjacency& graph, const std::vector<int32_t>& index) {
    const int32_t n = graph.vertex_count();
    std::vector<uint8_t> seen(static_cast<size_t>(n), 0);
    std::deque<int32_t> queue;
    for (int32_t v = 0; v < n; ++v) {
        if (index[v] == kFixed) {
            seen[v] = 1;
            queue.push_back(v);
        }
    }
    while (!queue.empty()) {
        const int32_t v = queue.front();
        queue.pop_front();
        for (const int32_t u : graph.of(v)) {
            if (seen[u] || index[u] == kRemoved) continue;
            seen[u] = 1;
            queue.push_back(u);
        }
    }
    for (int32_t v = 0; v < n; ++v) {
        if (index[v] >= 0 && !seen[v]) {
            throw engine::InvalidInput("harmonic: vertex " + std::to_string(v) +
                                       " lies in a component without a fixed vertex");
        }
    }
}

template <class Matrix>
double relative_residual(const Matrix& a, const Vector& x, const Vector& b) {
    const double nb = b.norm();
    const double nr = (b - a * x).norm();
    return nb > 0.0 ? nr / nb : nr;
}

template <typename Cg>
void run_cg(Cg& cg, const SparseMatrix& a, const Vector& b, const HarmonicOptions& options,
            Vector& x, engine::SolveReport& report) {
    cg.setTolerance(options.tolerance);
    cg.setMaxIterations(options.max_iterations);
    cg.compute(a);
    if (cg.preconditioner().info() != Eigen::Success) return;
    x = cg.solve(b);
    report.iterations = static_cast<int32_t>(cg.iterations());
    report.converged = cg.info() == Eigen::Success;
}

// The unknowns of a Dirichlet problem: values (fixed ones set), per-vertex unknown number or
// kFixed / kRemoved, the free vertices in order. Validates sizes, ids and components.
struct Unknowns {
    std::vector<double> f;
    std::vector<int32_t> index;
    std::vector<int32_t> free_vertices;
    int32_t nf = 0;
};

Unknowns prepare_unknowns(const engine::Adjacency& graph, std::span<const int32_t> fixed,
                          std::span<const double> values, std::span<const uint8_t> removed,
                          std::span<const double> rhs) {
    const int32_t n = graph.vertex_count();
    if (fixed.size() != values.size()) {
        throw engine::InvalidInput("harmonic: " + std::to_string(fixed.size()) +
                                   " fixed vertices but " + std::to_string(values.size()) +
                                   " values");
    }
    if (!removed.empty() && removed.size() != static_cast<size_t>(n))
        throw engine::InvalidInput("harmonic: removed flags must have one entry per vertex");
    if (!rhs.empty() && rhs.size() != static_cast<size_t>(n))
        throw engine::InvalidInput("harmonic: right-hand side must have one entry per vertex");

    std::vector<double> f(static_cast<size_t>(n), 0.0);
    // index[v]: free-unknown number, or kFixed / kRemoved.
    std::vector<int32_t> index(static_cast<size_t>(n), 0);
    if (!removed.empty()) {
        for (int32_t v = 0; v < n; ++v)
            if (removed[v]) index[v] = kRemoved;
    }
    for (size_t k = 0; k < fixed.size(); ++k) {
        const int32_t v = fixed[k];
        if (v < 0 || v >= n)
            throw engine::InvalidInput("harmonic: fixed vertex " + std::to_string(v) +
                                       " out of range");
        if (index[v] == kRemoved)
            throw engine::InvalidInput("harmonic: vertex " + std::to_string(v) +
                                       " is both fixed and removed");
        if (index[v] == kFixed && f[v] != values[k])
            throw engine::InvalidInput("harmonic: vertex " + std::to_string(v) +
                                       " fixed twice with different values");
        index[v] = kFixed;
        f[v] = values[k];
    }
    int32_t nf = 0;
    std::vector<int32_t> free_vertices;
    free_vertices.reserve(static_cast<size_t>(n));
    for (int32_t v = 0; v < n; ++v) {
        if (index[v] == 0) {
            index[v] = nf++;
            free_vertices.push_back(v);
        }
    }
    if (nf > 0) check_components(graph, index);
    return {std::move(f), std::move(index), std::move(free_vertices), nf};
}

}  // namespace

const char* to_string(LinearSolver solver) {
    switch (solver) {
        case LinearSolver::cholesky: return "cholesky";
        case LinearSolver::cholmod: return "cholmod";
        case LinearSolver::cg: return "cg";
    }
    return "unknown";
}

std::optional<LinearSolver> linear_solver_from_string(std::string_view name) {
    for (const auto s : {LinearSolver::cholesky, LinearSolver::cholmod, LinearSolver::cg})
        if (name == to_string(s)) return s;
    return std::nullopt;
}

std::vector<double> solve_laplace_system(const engine::Adjacency& graph,
                                         std::span<const int32_t> fixed,
                                         std::span<const double> values,
                                         std::span<const uint8_t> removed,
                                         std::span<const double> rhs,
                                         const HarmonicOptions& options,
                                         engine::SolveReport* report) {
    // Named references, not a structured binding: clang 14 (the fuzz build) cannot capture
    // structured bindings in lambdas.
    Unknowns unknowns = prepare_unknowns(graph, fixed, values, removed, rhs);
    auto& f = unknowns.f;
    auto& index = unknowns.index;
    auto& free_vertices = unknowns.free_vertices;
    const int32_t nf = unknowns.nf;
    engine::SolveReport local;
    local.solver = to_string(options.solver);
    if (nf == 0) {
        local.residual = 0.0;
        local.converged = true;
        if (report) *report = local;
        return std::move(f);
    }

    // Assemble L_ff column by column (it is symmetric, so columns are rows) in compressed form,
    // and b = rhs + Σ fixed neighbour values.
    std::vector<int> col_start(static_cast<size_t>(nf) + 1, 0);
    for_vertices(nf, [&](int32_t i) {
        int count = 1;
        for (const int32_t u : graph.of(free_vertices[i])) count += index[u] >= 0 ? 1 : 0;
        col_start[i + 1] = count;
    });
    for (int32_t i = 0; i < nf; ++i) col_start[i + 1] += col_start[i];
    SparseMatrix a(nf, nf);
    a.resizeNonZeros(col_start.back());
    std::copy(col_start.begin(), col_start.end(), a.outerIndexPtr());
    int* inner = a.innerIndexPtr();
    double* val = a.valuePtr();
    Vector b(nf);
    for_vertices(nf, [&](int32_t i) {
        const int32_t v = free_vertices[i];
        int pos = col_start[i];
        int deg = 0;
        double bi = rhs.empty() ? 0.0 : rhs[v];
        for (const int32_t u : graph.of(v)) {
            const int32_t j = index[u];
            if (j == kRemoved) continue;
            ++deg;
            if (j == kFixed) {
                bi += f[u];
            } else {
                inner[pos] = j;
                val[pos] = -1.0;
                ++pos;
            }
        }
        inner[pos] = i;
        val[pos] = static_cast<double>(deg);
        // Eigen requires sorted inner indices; a column is a vertex's ring (a few entries).
        const int begin = col_start[i];
        const int end = col_start[i + 1];
        for (int p = begin + 1; p < end; ++p) {
            const int key = inner[p];
            const double kv = val[p];
            int q = p - 1;
            while (q >= begin && inner[q] > key) {
                inner[q + 1] = inner[q];
                val[q + 1] = val[q];
                --q;
            }
            inner[q + 1] = key;
            val[q + 1] = kv;
        }
        for (int p = begin + 1; p < end; ++p) {
            if (inner[p] == inner[p - 1]) {
                throw engine::InvalidInput("harmonic: vertex " + std::to_string(v) +
                                           " lists a neighbour twice");
            }
        }
        b[i] = bi;
    });

    Vector x;
    if (options.solver == LinearSolver::cholesky) {
        // A direct solve of this M-matrix keeps the tiny values of collapsing harmonic maps to
        // componentwise relative accuracy (Paper II); CG to a relative residual does not.
        Eigen::SimplicialLDLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt;
        ldlt.compute(a);
        if (ldlt.info() != Eigen::Success)
            throw engine::NumericalError("harmonic: sparse LDLT factorization failed");
        x = ldlt.solve(b);
        local.iterations = 1;
        local.converged = ldlt.info() == Eigen::Success;
    } else if (options.solver == LinearSolver::cholmod) {
        // Supernodal LLT: dense BLAS kernels on the supernodes of the same kind of factor.
        Eigen::CholmodSupernodalLLT<SparseMatrix, Eigen::Lower> llt;
        llt.cholmod().print = 0;  // failures become NumericalError below, not stdout noise
        // AMD only: CHOLMOD's default also tries METIS when AMD's fill is high (≥ ~300k rows
        // here), which costs more analysis time (2 s at 400k) than it saves in the one solve.
        llt.cholmod().nmethods = 1;
        llt.cholmod().method[0].ordering = CHOLMOD_AMD;
        llt.compute(a);
        if (llt.info() != Eigen::Success)
            throw engine::NumericalError("harmonic: CHOLMOD supernodal factorization failed");
        x = llt.solve(b);
        local.iterations = 1;
        local.converged = llt.info() == Eigen::Success;
    } else {
        Eigen::ConjugateGradient<SparseMatrix, Eigen::Lower | Eigen::Upper,
                                 Eigen::IncompleteCholesky<double, Eigen::Lower,
                                                           Eigen::AMDOrdering<int>>>
            cg;
        run_cg(cg, a, b, options, x, local);
        if (cg.preconditioner().info() != Eigen::Success) {
            // Incomplete factorization broke down: fall back to the Jacobi preconditioner.
            Eigen::ConjugateGradient<SparseMatrix, Eigen::Lower | Eigen::Upper> jacobi;
            run_cg(jacobi, a, b, options, x, local);
            local.solver = "cg_jacobi";
        }
    }
    local.residual = relative_residual(a, x, b);
    if (!std::isfinite(local.residual)) local.converged = false;
    for_vertices(nf, [&](int32_t i) { f[free_vertices[i]] = x[i]; });
    if (report) *report = local;
    return std::move(f);
}

std::vector<double> solve_convex_system(const engine::Adjacency& graph,
                                        std::span<const double> weights,
                                        std::span<const int32_t> fixed,
                                        std::span<const double> values,
                                        std::span<const uint8_t> removed,
                                        std::span<const double> rhs, const HarmonicOptions& options,
                                        engine::SolveReport* report) {
    if (weights.size() != graph.neighbors.size())
        throw engine::InvalidInput("convex: " + std::to_string(weights.size()) + " weights for " +
                                   std::to_string(graph.neighbors.size()) + " adjacency entries");
    for (const double w : weights)
        if (!(w > 0.0 && std::isfinite(w)))
            throw engine::InvalidInput("convex: weights must be positive and finite");
    // Named references, not a structured binding: clang 14 (the fuzz build) cannot capture
    // structured bindings in lambdas.
    Unknowns unknowns = prepare_unknowns(graph, fixed, values, removed, rhs);
    auto& f = unknowns.f;
    auto& index = unknowns.index;
    auto& free_vertices = unknowns.free_vertices;
    const int32_t nf = unknowns.nf;
    engine::SolveReport local;
    local.solver = "bicgstab_ilut";
    if (nf == 0) {
        local.residual = 0.0;
        local.converged = true;
        if (report) *report = local;
        return std::move(f);
    }
    // Row v: Σ_u w_vu (f_v − f_u) = rhs_v: a non-symmetric, diagonally dominant M-matrix
    // (Paper III: positive definite in the sense xᵀAx > 0, not symmetric).
    using RowMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;
    std::vector<Eigen::Triplet<double, int>> triplets;
    triplets.reserve(graph.neighbors.size() + static_cast<size_t>(nf));
    Vector b(nf);
    for (int32_t i = 0; i < nf; ++i) {
        const int32_t v = free_vertices[i];
        double diagonal = 0.0;
        double bi = rhs.empty() ? 0.0 : rhs[v];
        for (int32_t k = graph.offsets[v]; k < graph.offsets[v + 1]; ++k) {
            const int32_t u = graph.neighbors[k];
            const int32_t j = index[u];
            if (j == kRemoved) continue;
            const double w = weights[k];
            diagonal += w;
            if (j == kFixed)
                bi += w * f[u];
            else
                triplets.emplace_back(i, j, -w);
        }
        triplets.emplace_back(i, i, diagonal);
        b[i] = bi;
    }
    RowMatrix a(nf, nf);
    a.setFromTriplets(triplets.begin(), triplets.end());
    Vector x;
    Eigen::BiCGSTAB<RowMatrix, Eigen::IncompleteLUT<double, int>> bicg;
    bicg.preconditioner().setDroptol(1e-4);
    bicg.preconditioner().setFillfactor(10);
    bicg.setTolerance(options.tolerance);
    // Converging solves take 1-33 iterations (the final solves of the 37 clustered objects and
    // of 278 repaired atlas labels, session 14); one that has not converged by
    // kBicgstabIterations stagnates (rows whose weights span many decades) and goes to the
    // sparse LU below at once (param.max_iterations, 20,000, is meant for CG: solves of the
    // repaired CoBrALab HistThal-1mm label 2 sat in such stagnation).
    constexpr int32_t kBicgstabIterations = 300;
    bicg.setMaxIterations(std::min(options.max_iterations, kBicgstabIterations));
    bicg.compute(a);
    if (bicg.info() == Eigen::Success) {
        x = bicg.solve(b);
        local.iterations = static_cast<int32_t>(bicg.iterations());
        local.converged = bicg.info() == Eigen::Success;
    }
    if (!local.converged) {
        // BiCGSTAB can stagnate on badly scaled rows: a sparse LU solves the same system.
        Eigen::SparseLU<Eigen::SparseMatrix<double, Eigen::ColMajor, int>> lu;
        lu.compute(Eigen::SparseMatrix<double, Eigen::ColMajor, int>(a));
        if (lu.info() != Eigen::Success)
            throw engine::NumericalError("convex: sparse LU factorization failed");
        x = lu.solve(b);
        local.solver = "sparse_lu";
        local.iterations = 1;
        local.converged = lu.info() == Eigen::Success;
    }
    local.residual = relative_residual(a, x, b);
    if (!std::isfinite(local.residual)) local.converged = false;
    for (int32_t i = 0; i < nf; ++i) f[free_vertices[i]] = x[i];
    if (report) *report = local;
    return std::move(f);
}

std::vector<double> solve_harmonic(const engine::Adjacency& graph, std::span<const int32_t> fixed,
                                   std::span<const double> values, const HarmonicOptions& options,
                                   engine::SolveReport* report) {
    return solve_laplace_system(graph, fixed, values, {}, {}, options, report);
}

}  // namespace voxsphere::stages
