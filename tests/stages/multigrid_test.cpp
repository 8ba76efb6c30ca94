#include "stages/multigrid.h"

#include <gtest/gtest.h>

#include <Eigen/IterativeLinearSolvers>
#include <random>
#include <string>
#include <vector>

#include "tests/test_meshes.h"

using namespace voxsphere;
using stages::SmoothedAggregationCycle;

namespace {

/// L + εI of a triangle mesh's edge graph (ε = 4π/V, as the optimizer's preconditioner).
SmoothedAggregationCycle::Matrix laplacian(const test::TriMesh& mesh) {
    const auto n = static_cast<int>(mesh.vertices.size() / 3);
    std::vector<Eigen::Triplet<double>> t;
    std::vector<double> degree(static_cast<size_t>(n), 0.0);
    for (size_t f = 0; f < mesh.triangles.size() / 3; ++f)
        for (size_t k = 0; k < 3; ++k) {
            const int i = mesh.triangles[3 * f + k], j = mesh.triangles[3 * f + (k + 1) % 3];
            if (i > j) continue;  // each edge of the closed surface once
            t.emplace_back(i, j, -1.0);
            t.emplace_back(j, i, -1.0);
            degree[static_cast<size_t>(i)] += 1.0;
            degree[static_cast<size_t>(j)] += 1.0;
        }
    for (int i = 0; i < n; ++i) t.emplace_back(i, i, degree[static_cast<size_t>(i)] + 4.0 * M_PI / n);
    SmoothedAggregationCycle::Matrix a(n, n);
    a.setFromTriplets(t.begin(), t.end());
    a.makeCompressed();
    return a;
}

/// The V-cycle as a preconditioner of Eigen's CG.
struct CyclePreconditioner {
    const SmoothedAggregationCycle* cycle = nullptr;
    template <class M>
    CyclePreconditioner& analyzePattern(const M&) { return *this; }
    template <class M>
    CyclePreconditioner& factorize(const M&) { return *this; }
    template <class M>
    CyclePreconditioner& compute(const M&) { return *this; }
    [[nodiscard]] Eigen::VectorXd solve(const Eigen::VectorXd& b) const {
        Eigen::MatrixXd x;
        cycle->apply(b, x);
        return x.col(0);
    }
    [[nodiscard]] Eigen::ComputationInfo info() const { return Eigen::Success; }
};

}  // namespace

TEST(MultigridTest, cycle_is_a_symmetric_positive_definite_operator) {
    const auto a = laplacian(test::icosphere(5));  // 10,242 vertices: two levels and a coarse solve
    const SmoothedAggregationCycle cycle(a, 1, 500);
    ASSERT_GE(cycle.sizes().size(), 3u);
    for (size_t l = 1; l < cycle.sizes().size(); ++l) EXPECT_LT(5 * cycle.sizes()[l], cycle.sizes()[l - 1]);
    std::mt19937_64 rng(3);
    std::normal_distribution<double> g;
    Eigen::MatrixXd b(a.rows(), 3);
    for (Eigen::Index i = 0; i < b.size(); ++i) b.data()[i] = g(rng);
    Eigen::MatrixXd x;
    cycle.apply(b, x);
    ASSERT_EQ(x.rows(), a.rows());
    ASSERT_EQ(x.cols(), 3);
    // uᵀBv = vᵀBu and uᵀBu > 0 for the columns; the three columns are independent solves.
    const Eigen::MatrixXd gram = b.transpose() * x;
    for (int i = 0; i < 3; ++i) {
        EXPECT_GT(gram(i, i), 0.0);
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(gram(i, j), gram(j, i), 1e-10 * std::abs(gram(i, i)));
        Eigen::MatrixXd single;
        cycle.apply(b.col(i), single);
        EXPECT_EQ((single.col(0) - x.col(i)).norm(), 0.0);
    }
}

TEST(MultigridTest, cg_iterations_do_not_grow_with_the_mesh) {
    // CG on L + εI preconditioned by the cycle: the iteration count to 1e-8 stays flat from 2.6k
    // to 164k vertices (unpreconditioned CG grows like √κ ~ √V), and the solution is right.
    std::vector<int> counts;
    for (int level = 4; level <= 7; ++level) {
        SCOPED_TRACE(level);
        const auto a = laplacian(test::icosphere(level));
        SmoothedAggregationCycle cycle(a);
        Eigen::ConjugateGradient<SmoothedAggregationCycle::Matrix, Eigen::Lower | Eigen::Upper,
                                 CyclePreconditioner>
            cg;
        cg.preconditioner().cycle = &cycle;
        cg.setTolerance(1e-8);
        cg.compute(a);
        Eigen::VectorXd truth = Eigen::VectorXd::LinSpaced(a.rows(), -1.0, 1.0).array().sin();
        const Eigen::VectorXd b = a * truth;
        const Eigen::VectorXd x = cg.solve(b);
        EXPECT_EQ(cg.info(), Eigen::Success);
        EXPECT_LT((x - truth).norm(), 1e-5 * truth.norm());
        counts.push_back(static_cast<int>(cg.iterations()));
    }
    std::string list;
    for (const int c : counts) list += std::to_string(c) + " ";
    RecordProperty("cg_iterations", list);
    for (const int c : counts) EXPECT_LE(c, 2 * counts.front()) << list;
    EXPECT_LE(counts.back(), 30);  // measured 14, 14, 19, 20
}
