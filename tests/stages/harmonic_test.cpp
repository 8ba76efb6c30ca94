#include "stages/harmonic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "tests/test_meshes.h"

namespace voxsphere::stages {
namespace {

engine::Adjacency graph_from_edges(int32_t n,
                                   const std::vector<std::pair<int32_t, int32_t>>& edges) {
    std::vector<std::vector<int32_t>> lists(static_cast<size_t>(n));
    for (const auto& [a, b] : edges) {
        lists[a].push_back(b);
        lists[b].push_back(a);
    }
    engine::Adjacency g;
    g.offsets.push_back(0);
    for (const auto& l : lists) {
        g.neighbors.insert(g.neighbors.end(), l.begin(), l.end());
        g.offsets.push_back(static_cast<int32_t>(g.neighbors.size()));
    }
    return g;
}

// Paper II, Fig. 3.4: squares k = 0..n−1, corner c of square k is vertex 4k + c with corners
// (+,+), (−,+), (−,−), (+,−); a centre vertex 4n joined to the corners of square n−1.
struct NestedSquares {
    engine::Adjacency graph;
    std::vector<int32_t> fixed{0, 1, 2, 3};
    std::vector<double> x0{1, -1, -1, 1};
    std::vector<double> y0{1, 1, -1, -1};
};

NestedSquares nested_squares(int32_t n) {
    std::vector<std::pair<int32_t, int32_t>> edges;
    for (int32_t k = 0; k < n; ++k) {
        for (int32_t c = 0; c < 4; ++c) {
            edges.emplace_back(4 * k + c, 4 * k + (c + 1) % 4);
            edges.emplace_back(4 * k + c, k + 1 < n ? 4 * (k + 1) + c : 4 * n);
        }
    }
    NestedSquares s;
    s.graph = graph_from_edges(4 * n + 1, edges);
    return s;
}

// x_k = ((2+√3)^{n−k} − (2−√3)^{n−k}) / ((2+√3)^n − (2−√3)^n).
double closed_form(int32_t n, int32_t k) {
    const double a = 2.0 + std::sqrt(3.0);
    const double b = 2.0 - std::sqrt(3.0);
    return (std::pow(a, n - k) - std::pow(b, n - k)) / (std::pow(a, n) - std::pow(b, n));
}

struct SquaresError {
    std::vector<double> relative;  ///< per square k, max over corners and both coordinates
    double absolute = 0.0;         ///< max over all vertices
    double inner_absolute = 0.0;   ///< max over squares k ≥ 10 and the centre
};

SquaresError nested_squares_error(int32_t n, const HarmonicOptions& options) {
    const NestedSquares s = nested_squares(n);
    SquaresError e;
    e.relative.assign(static_cast<size_t>(n), 0.0);
    for (const auto* boundary : {&s.x0, &s.y0}) {
        engine::SolveReport report;
        const auto f = solve_harmonic(s.graph, s.fixed, *boundary, options, &report);
        EXPECT_EQ(f.size(), static_cast<size_t>(4 * n + 1));
        EXPECT_TRUE(report.converged);
        for (int32_t k = 0; k < n; ++k) {
            for (int32_t c = 0; c < 4; ++c) {
                const double expected = (*boundary)[c] * closed_form(n, k);
                const double err = std::abs(f[4 * k + c] - expected);
                e.absolute = std::max(e.absolute, err);
                if (k >= 10) e.inner_absolute = std::max(e.inner_absolute, err);
                e.relative[k] = std::max(e.relative[k], err / std::abs(expected));
            }
        }
        // The centre is 0 by symmetry.
        e.absolute = std::max(e.absolute, std::abs(f[4 * n]));
        e.inner_absolute = std::max(e.inner_absolute, std::abs(f[4 * n]));
    }
    return e;
}

// The two direct solvers, which must both meet the accuracy of a backward-stable solve.
constexpr LinearSolver kDirectSolvers[] = {LinearSolver::cholesky, LinearSolver::cholmod};
constexpr LinearSolver kAllSolvers[] = {LinearSolver::cholesky, LinearSolver::cholmod,
                                        LinearSolver::cg};

HarmonicOptions options_for(LinearSolver solver) {
    HarmonicOptions o;
    o.solver = solver;
    return o;
}

// The corners' x (and y) values have mixed signs, and the tiny inner values exist only because
// the four corners cancel. Any backward-stable solver leaves a rounding error of ~1e-16·|x_1| in
// the symmetric mode of square 1, and that mode decays only linearly inwards (x_{k±1} − 2x_k
// recurrence), so no double-precision solve can give x_39 ≈ 1e-22 a correct digit: the
// componentwise condition number there is ~1e20. What a direct solve does give is an absolute
// error at the rounding level (≤ 1.1e-16 overall, 1e-17 inside, measured) and hence 1e-9 relative
// accuracy down to x_k ≈ 1e-7; CG to a relative residual of 1e-12 is ~4 orders worse (5e-14).
TEST(HarmonicTest, nested_squares_direct_solvers_match_closed_form) {
    for (const LinearSolver solver : kDirectSolvers) {
        SCOPED_TRACE(to_string(solver));
        const SquaresError e10 = nested_squares_error(10, options_for(solver));
        for (int32_t k = 0; k < 10; ++k) EXPECT_LE(e10.relative[k], 1e-9) << "n = 10, k = " << k;
        const SquaresError e40 = nested_squares_error(40, options_for(solver));
        for (int32_t k = 0; k < 40; ++k) {
            if (closed_form(40, k) >= 1e-7) {
                EXPECT_LE(e40.relative[k], 1e-9) << "n = 40, k = " << k;
            }
        }
        EXPECT_LE(e40.absolute, 4e-16);
        EXPECT_LE(e40.inner_absolute, 1e-16);
    }
    // The innermost values really are tiny: x_39 ≈ 1e-22 for n = 40.
    EXPECT_LT(closed_form(40, 39), 1e-21);
    EXPECT_GT(closed_form(40, 39), 1e-23);
}

TEST(HarmonicTest, nested_squares_cg_is_much_less_accurate) {
    // Why cholesky is the default: CG stops at a relative residual of 1e-12, which bounds the
    // absolute error only to ~1e-13 and says nothing about values of 1e-12 and below.
    HarmonicOptions cg;
    cg.solver = LinearSolver::cg;
    cg.tolerance = 1e-12;
    const SquaresError iterative = nested_squares_error(40, cg);
    // x_20 ≈ 2.7e-12: the direct solvers keep ~5 digits, CG at most 2.
    for (const LinearSolver solver : kDirectSolvers) {
        SCOPED_TRACE(to_string(solver));
        const SquaresError direct = nested_squares_error(40, options_for(solver));
        EXPECT_LE(direct.relative[20], 1e-4);
        EXPECT_LE(direct.inner_absolute, 1e-16);
    }
    EXPECT_GT(iterative.relative[20], 1e-3);
    EXPECT_GT(iterative.inner_absolute, 1e-15);
    EXPECT_GT(iterative.relative[39], 1.0);  // no correct digit in the innermost square
}

// The quadrant of Fig. 3.4 with non-negative data: a chain v_0..v_n (v_0 = 1, v_n = 0) where
// every inner v_k also has two neighbours fixed at 0 (they stand for the two square neighbours
// of a corner, whose x values ±x_k cancel). Same recurrence, same closed form, but b ≥ 0 and an
// M-matrix: the direct solve has no cancellation and is componentwise accurate down to 1e-22.
TEST(HarmonicTest, grounded_chain_direct_solvers_are_componentwise_accurate) {
    for (const auto& [solver, n] : {std::pair{LinearSolver::cholesky, 10},
                                    std::pair{LinearSolver::cholesky, 40},
                                    std::pair{LinearSolver::cholmod, 10},
                                    std::pair{LinearSolver::cholmod, 40}}) {
        SCOPED_TRACE(to_string(solver));
        // Vertices: 0..n chain, n+1 and n+2 the two grounds.
        std::vector<std::pair<int32_t, int32_t>> edges;
        for (int32_t k = 0; k < n; ++k) edges.emplace_back(k, k + 1);
        for (int32_t k = 1; k < n; ++k) {
            edges.emplace_back(k, n + 1);
            edges.emplace_back(k, n + 2);
        }
        const auto g = graph_from_edges(n + 3, edges);
        const std::vector<int32_t> fixed{0, n, n + 1, n + 2};
        const std::vector<double> values{1.0, 0.0, 0.0, 0.0};
        const auto f = solve_harmonic(g, fixed, values, options_for(solver));
        for (int32_t k = 0; k < n; ++k) {
            EXPECT_LE(std::abs(f[k] - closed_form(n, k)) / closed_form(n, k), 1e-12)
                << "n = " << n << ", k = " << k;
        }
    }
}

TEST(HarmonicTest, report_is_filled) {
    const NestedSquares s = nested_squares(10);
    engine::SolveReport report;
    (void)solve_harmonic(s.graph, s.fixed, s.x0, {}, &report);
    EXPECT_EQ(report.solver, "cholesky");
    EXPECT_EQ(report.iterations, 1);
    EXPECT_TRUE(report.converged);
    EXPECT_LE(report.residual, 1e-14);

    report = {};
    (void)solve_harmonic(s.graph, s.fixed, s.x0, options_for(LinearSolver::cholmod), &report);
    EXPECT_EQ(report.solver, "cholmod");
    EXPECT_EQ(report.iterations, 1);
    EXPECT_TRUE(report.converged);
    EXPECT_GT(report.residual, 0.0);  // computed after the solve, not left at a default
    EXPECT_LE(report.residual, 1e-14);

    HarmonicOptions cg;
    cg.solver = LinearSolver::cg;
    (void)solve_harmonic(s.graph, s.fixed, s.x0, cg, &report);
    EXPECT_EQ(report.solver, "cg");
    EXPECT_GT(report.iterations, 0);
    EXPECT_TRUE(report.converged);
    EXPECT_LE(report.residual, 1e-11);

    // Too few iterations: reported, not thrown.
    cg.max_iterations = 1;
    cg.tolerance = 1e-15;
    const auto mesh = test::icosphere(3);
    const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
    const std::vector<int32_t> fixed{0, 11};
    const std::vector<double> values{0.0, 1.0};
    (void)solve_harmonic(g, fixed, values, cg, &report);
    EXPECT_FALSE(report.converged);
    EXPECT_EQ(report.iterations, 1);
    EXPECT_GT(report.residual, 1e-6);
}

TEST(HarmonicTest, constant_boundary_gives_constant) {
    std::mt19937 rng(1234);
    for (const int32_t level : {1, 2, 3}) {
        const auto mesh = test::icosphere(level);
        const auto g = engine::adjacency_from_triangles(mesh.triangles, mesh.vertex_count());
        std::uniform_int_distribution<int32_t> pick(0, mesh.vertex_count() - 1);
        std::vector<int32_t> fixed;
        for (int k = 0; k < 5; ++k) fixed.push_back(pick(rng));
        std::sort(fixed.begin(), fixed.end());
        fixed.erase(std::unique(fixed.begin(), fixed.end()), fixed.end());
        const std::vector<double> values(fixed.size(), 3.25);
        for (const auto solver : kAllSolvers) {
            HarmonicOptions options;
            options.solver = solver;
            const auto f = solve_harmonic(g, fixed, values, options);
            for (const double v : f) EXPECT_NEAR(v, 3.25, 1e-10);
        }
    }
}

TEST(HarmonicTest, linear_function_on_grid_is_reproduced) {
    const int32_t w = 23, h = 17;
    auto id = [&](int32_t i, int32_t j) { return j * w + i; };
    std::vector<std::pair<int32_t, int32_t>> edges;
    for (int32_t j = 0; j < h; ++j) {
        for (int32_t i = 0; i < w; ++i) {
            if (i + 1 < w) edges.emplace_back(id(i, j), id(i + 1, j));
            if (j + 1 < h) edges.emplace_back(id(i, j), id(i, j + 1));
        }
    }
    const auto g = graph_from_edges(w * h, edges);
    auto linear = [](int32_t i, int32_t j) { return 0.3 * i - 1.7 * j + 2.5; };
    std::vector<int32_t> fixed;
    std::vector<double> values;
    for (int32_t j = 0; j < h; ++j) {
        for (int32_t i = 0; i < w; ++i) {
            if (i == 0 || j == 0 || i == w - 1 || j == h - 1) {
                fixed.push_back(id(i, j));
                values.push_back(linear(i, j));
            }
        }
    }
    for (const auto solver : kAllSolvers) {
        HarmonicOptions options;
        options.solver = solver;
        const auto f = solve_harmonic(g, fixed, values, options);
        for (int32_t j = 0; j < h; ++j)
            for (int32_t i = 0; i < w; ++i) EXPECT_NEAR(f[id(i, j)], linear(i, j), 1e-10);
    }
}

TEST(HarmonicTest, removed_vertices_and_rhs) {
    // Path 0-1-2-3-4, vertex 4 removed, 0 fixed to 0, rhs 1 at vertex 3:
    // f1 = f2/2, 2f2 = f1 + f3, f3 = f2 + 1 (degree 1 without vertex 4) → f = 0, 1, 2, 3.
    const auto g = graph_from_edges(5, {{0, 1}, {1, 2}, {2, 3}, {3, 4}});
    const std::vector<int32_t> fixed{0};
    const std::vector<double> values{0.0};
    const std::vector<uint8_t> removed{0, 0, 0, 0, 1};
    const std::vector<double> rhs{0, 0, 0, 1, 0};
    for (const LinearSolver solver : kDirectSolvers) {
        SCOPED_TRACE(to_string(solver));
        const auto f = solve_laplace_system(g, fixed, values, removed, rhs, options_for(solver));
        EXPECT_NEAR(f[1], 1.0, 1e-14);
        EXPECT_NEAR(f[2], 2.0, 1e-14);
        EXPECT_NEAR(f[3], 3.0, 1e-14);
        EXPECT_EQ(f[4], 0.0);
    }
}

TEST(HarmonicTest, solver_names_round_trip) {
    for (const auto solver : kAllSolvers)
        EXPECT_EQ(linear_solver_from_string(to_string(solver)), solver);
    EXPECT_EQ(std::string(to_string(LinearSolver::cholmod)), "cholmod");
    EXPECT_FALSE(linear_solver_from_string("ldlt").has_value());
    EXPECT_FALSE(linear_solver_from_string("").has_value());
}

TEST(HarmonicTest, invalid_input_throws) {
    // Two components, the second without a fixed vertex.
    const auto g = graph_from_edges(4, {{0, 1}, {2, 3}});
    const std::vector<int32_t> fixed{0};
    const std::vector<double> values{1.0};
    EXPECT_THROW((void)solve_harmonic(g, fixed, values, {}), engine::InvalidInput);
    const std::vector<double> two{1.0, 2.0};
    EXPECT_THROW((void)solve_harmonic(g, fixed, two, {}), engine::InvalidInput);
    const std::vector<int32_t> out{7};
    EXPECT_THROW((void)solve_harmonic(g, out, values, {}), engine::InvalidInput);
}

}  // namespace
}  // namespace voxsphere::stages
