#pragma once
/// Discrete harmonic functions on graphs with Dirichlet values (thesis §2.2.2, Paper II Fig. 3.4).
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "engine/mesh.h"
#include "engine/object_record.h"

namespace voxsphere::stages {

/// cholesky: Eigen's SimplicialLDLT with AMD ordering; cholmod: CHOLMOD's supernodal LLT
/// (SuiteSparse, its own AMD/METIS ordering choice); cg: CG with incomplete Cholesky.
enum class LinearSolver { cholesky, cholmod, cg };

struct HarmonicOptions {
    LinearSolver solver = LinearSolver::cholesky;
    double tolerance = 1e-12;      ///< relative residual for CG
    int32_t max_iterations = 20000;
};

/// f(v) = mean of f over the neighbours of v for every free v; f fixed on `fixed`.
/// The free-vertex system is the SPD graph Laplacian restricted to the free vertices.
/// \param graph symmetric adjacency, \param fixed vertex ids, \param values one per fixed vertex.
/// \returns #V values (fixed ones copied); the report tells how the solve went.
/// \throws engine::InvalidInput if a free component has no fixed vertex.
[[nodiscard]] std::vector<double> solve_harmonic(const engine::Adjacency& graph,
                                                 std::span<const int32_t> fixed,
                                                 std::span<const double> values,
                                                 const HarmonicOptions& options,
                                                 engine::SolveReport* report = nullptr);

/// The Dirichlet problem behind solve_harmonic, with removed vertices and an extra right-hand
/// side (shared by latitude and longitude, thesis §2.2.2). For every vertex v that is neither
/// fixed nor removed:  deg'(v) f(v) − Σ_{u ∈ N'(v)} f(u) = rhs[v], where N'(v) are the
/// neighbours of v that are not removed and deg'(v) = |N'(v)| (removed vertices lose their edges).
/// Fixed neighbours move to the right-hand side; the free system is the SPD reduced Laplacian.
/// \param graph symmetric adjacency, \param fixed vertex ids, \param values one per fixed vertex,
/// \param removed #V flags (non-zero = removed) or empty, \param rhs #V or empty (zeros).
/// \returns #V values: fixed ones copied, removed ones 0.
/// \throws engine::InvalidInput on bad sizes/ids or if a free component has no fixed vertex;
/// engine::NumericalError if the direct factorization fails.
[[nodiscard]] std::vector<double> solve_laplace_system(const engine::Adjacency& graph,
                                                       std::span<const int32_t> fixed,
                                                       std::span<const double> values,
                                                       std::span<const uint8_t> removed,
                                                       std::span<const double> rhs,
                                                       const HarmonicOptions& options,
                                                       engine::SolveReport* report = nullptr);

/// Convex-combination version of solve_laplace_system (Paper III, thesis §3.3): for every free v,
/// Σ_{u ∈ N'(v)} w_vu (f(v) − f(u)) = rhs[v], i.e. f(v) = Σ λ_vu f(u) + rhs[v]/Σw with
/// λ_vu = w_vu/Σ_u w_vu. `weights` are aligned with graph.neighbors (w_vu at the entry of u in
/// v's list) and positive; w_vu ≠ w_uv in general, so the system is not symmetric: BiCGSTAB with
/// an incomplete-LU preconditioner (options.tolerance, options.max_iterations), falling back to
/// a sparse LU when it does not converge. Uniform weights give solve_laplace_system's solution.
/// 	hrows engine::InvalidInput on bad sizes, ids, non-positive weights, or a free component
/// without a fixed vertex; engine::NumericalError if the LU fallback fails.
[[nodiscard]] std::vector<double> solve_convex_system(const engine::Adjacency& graph,
                                                      std::span<const double> weights,
                                                      std::span<const int32_t> fixed,
                                                      std::span<const double> values,
                                                      std::span<const uint8_t> removed,
                                                      std::span<const double> rhs,
                                                      const HarmonicOptions& options,
                                                      engine::SolveReport* report = nullptr);

/// Name of a solver as written into SolveReport::solver ("cholesky", "cholmod", "cg").
[[nodiscard]] const char* to_string(LinearSolver solver);

/// Inverse of to_string: "cholesky", "cholmod" or "cg" (the values of param.solver);
/// std::nullopt for any other name.
[[nodiscard]] std::optional<LinearSolver> linear_solver_from_string(std::string_view name);

}  // namespace voxsphere::stages
