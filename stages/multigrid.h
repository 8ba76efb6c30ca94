#pragma once
/// Smoothed-aggregation algebraic multigrid for sparse SPD M-matrices (graph Laplacians + εI).
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <cstdint>
#include <string>
#include <vector>

namespace voxsphere::stages {

/// One symmetric V-cycle of smoothed-aggregation multigrid (Vaněk, Mandel & Brezina, Computing
/// 56, 1996) as a fixed SPD approximation of A⁻¹: aggregates of a vertex and its free
/// neighbours (the rest join their strongest aggregated neighbour), tentative prolongation P₀
/// (one per aggregate), smoothed P = (I − ω D⁻¹A) P₀ with ω = 2/3, Galerkin A_c = Pᵀ A P, down
/// to `coarse_size` unknowns, which are factored exactly (sparse LDLᵀ). The cycle: `smoothing`
/// damped-Jacobi sweeps (ω = 2/3) before and after the coarse correction, so it is symmetric,
/// and positive definite for an SPD M-matrix (ρ(D⁻¹A) ≤ 2).
/// Written here because Eigen has no multigrid and Debian's hypre (BoomerAMG) needs MPI for a
/// solve of three right-hand sides; the exact factor it replaces in the optimizer grows as
/// V^1.46 over 10k–200k vertices (README "Benchmarks"), this cycle's setup and apply are O(V).
/// Serial, so results do not depend on the thread count.
class SmoothedAggregationCycle {
public:
    using Matrix = Eigen::SparseMatrix<double>;

    /// \param a symmetric positive definite, both triangles stored (column-major, compressed),
    /// \param smoothing Jacobi sweeps before and after (≥ 1), \param coarse_size exact below.
    /// \throws NumericalError if the coarse factorization fails.
    explicit SmoothedAggregationCycle(const Matrix& a, int32_t smoothing = 1,
                                      Eigen::Index coarse_size = 2000);

    /// x ← V-cycle applied to the columns of b (x = B b with B ≈ A⁻¹, SPD).
    void apply(const Eigen::MatrixXd& b, Eigen::MatrixXd& x) const;

    /// Unknowns per level, finest first, then the coarse system's.
    [[nodiscard]] std::vector<Eigen::Index> sizes() const;

private:
    struct Level {
        Matrix a, p, pt;
        Eigen::VectorXd inverse_diagonal;
    };
    void cycle(size_t level, const Eigen::MatrixXd& b, Eigen::MatrixXd& x) const;

    int32_t smoothing_;
    std::vector<Level> levels_;
    Eigen::SimplicialLDLT<Matrix> coarse_;
    Eigen::Index coarse_rows_ = 0;
};

}  // namespace voxsphere::stages
