#include "stages/multigrid.h"

#include <algorithm>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

constexpr double kJacobi = 2.0 / 3.0;  ///< damping of the smoother and of the prolongation
constexpr size_t kMaxLevels = 12;

/// Aggregate of each row (Vaněk et al.'s first two passes, and singletons for what is left).
std::vector<int> aggregate(const SmoothedAggregationCycle::Matrix& a, int& count) {
    using Matrix = SmoothedAggregationCycle::Matrix;
    const auto n = static_cast<size_t>(a.rows());
    std::vector<int> agg(n, -1);
    count = 0;
    // 1: a row whose neighbours are all free seeds an aggregate with them.
    for (Eigen::Index i = 0; i < a.rows(); ++i) {
        if (agg[static_cast<size_t>(i)] >= 0) continue;
        bool free = true;
        for (Matrix::InnerIterator it(a, i); it && free; ++it)
            free = agg[static_cast<size_t>(it.row())] < 0;
        if (!free) continue;
        for (Matrix::InnerIterator it(a, i); it; ++it) agg[static_cast<size_t>(it.row())] = count;
        agg[static_cast<size_t>(i)] = count++;
    }
    // 2: the rest join the aggregate of their strongest (most negative) aggregated neighbour;
    // 3: rows with none become aggregates of their own.
    std::vector<int> joined = agg;
    for (Eigen::Index i = 0; i < a.rows(); ++i) {
        if (agg[static_cast<size_t>(i)] >= 0) continue;
        double strongest = 0.0;
        for (Matrix::InnerIterator it(a, i); it; ++it)
            if (it.row() != i && agg[static_cast<size_t>(it.row())] >= 0 && -it.value() > strongest) {
                strongest = -it.value();
                joined[static_cast<size_t>(i)] = agg[static_cast<size_t>(it.row())];
            }
    }
    for (int& g : joined)
        if (g < 0) g = count++;
    return joined;
}

}  // namespace

SmoothedAggregationCycle::SmoothedAggregationCycle(const Matrix& a, int32_t smoothing,
                                                   Eigen::Index coarse_size)
    : smoothing_(std::max<int32_t>(1, smoothing)) {
    Matrix current = a;
    while (current.rows() > std::max<Eigen::Index>(coarse_size, 1) && levels_.size() < kMaxLevels) {
        Level level;
        level.inverse_diagonal = current.diagonal().cwiseInverse();
        int count = 0;
        const std::vector<int> agg = aggregate(current, count);
        if (count >= current.rows()) break;  // no coarsening possible: solve exactly here
        Matrix tentative(current.rows(), count);
        std::vector<Eigen::Triplet<double>> ones;
        ones.reserve(agg.size());
        for (size_t i = 0; i < agg.size(); ++i)
            ones.emplace_back(static_cast<int>(i), agg[i], 1.0);
        tentative.setFromTriplets(ones.begin(), ones.end());
        const Matrix scaled = level.inverse_diagonal.asDiagonal() * current;
        level.p = tentative - kJacobi * (scaled * tentative);
        level.p.prune(0.0);
        level.pt = level.p.transpose();
        Matrix coarse = level.pt * (current * level.p);
        coarse.prune(0.0);
        level.a = std::move(current);
        current = std::move(coarse);
        levels_.push_back(std::move(level));
    }
    coarse_.compute(current);
    if (coarse_.info() != Eigen::Success)
        throw engine::NumericalError("multigrid: the coarse system's factorization failed (" +
                                     std::to_string(current.rows()) + " unknowns)");
    coarse_rows_ = current.rows();
}

void SmoothedAggregationCycle::apply(const Eigen::MatrixXd& b, Eigen::MatrixXd& x) const {
    cycle(0, b, x);
}

void SmoothedAggregationCycle::cycle(size_t level, const Eigen::MatrixXd& b,
                                     Eigen::MatrixXd& x) const {
    if (level == levels_.size()) {
        x = coarse_.solve(b);
        return;
    }
    const Level& l = levels_[level];
    const auto jacobi = l.inverse_diagonal.asDiagonal();
    x = kJacobi * (jacobi * b);  // the first sweep from x = 0
    for (int32_t k = 1; k < smoothing_; ++k) x += kJacobi * (jacobi * (b - l.a * x));
    const Eigen::MatrixXd residual = l.pt * (b - l.a * x);
    Eigen::MatrixXd correction;
    cycle(level + 1, residual, correction);
    x += l.p * correction;
    for (int32_t k = 0; k < smoothing_; ++k) x += kJacobi * (jacobi * (b - l.a * x));
}

std::vector<Eigen::Index> SmoothedAggregationCycle::sizes() const {
    std::vector<Eigen::Index> s;
    for (const Level& l : levels_) s.push_back(l.a.rows());
    s.push_back(coarse_rows_);
    return s;
}

}  // namespace voxsphere::stages
