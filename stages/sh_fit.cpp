#include "stages/sh_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "engine/errors.h"

namespace voxsphere::stages {

namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Eigen::Index;
using Eigen::MatrixXd;

/// Rows of the design matrix filled and accumulated at a time (#rows × (L+1)² doubles of scratch).
constexpr Index kBlockRows = 1024;
/// Rows absorbed per TSQR step ([R; block] has (L+1)²+3 + this many rows).
constexpr Index kTsqrBlockRows = 1024;
/// Leaf tasks of the deterministic reductions: at least kMinBlocksPerTask blocks each and at
/// most kMaxTasks of them, which bounds the k×k partial sums alive (depends on #P only, not on
/// the thread count, so results are reproducible on any machine).
constexpr size_t kMinBlocksPerTask = 2;
constexpr size_t kMaxTasks = 16;
/// TSQR partial results are (k+3)×(k+3+kTsqrBlockRows): fewer of them.
constexpr size_t kMaxTsqrTasks = 8;
/// Above this condition of W the normal equations lose too many digits (κ(WᵀW) = κ(W)² ≳ 1e12).
constexpr double kNormalEquationsMaxCondition = 1e6;

/// Fill rows [begin, end) of the design matrix and the values into W (rows × k) and X (rows × 3).
void fill_block(const ShBasis& basis, std::span<const double> points,
                std::span<const double> values, Index begin, Index end, RowMatrix& w,
                RowMatrix& x) {
    const Index rows = end - begin;
    w.resize(rows, basis.size());
    x.resize(rows, 3);
    for (Index r = 0; r < rows; ++r) {
        basis.evaluate(points.data() + 3 * (begin + r), w.row(r).data());
        for (Index c = 0; c < 3; ++c) x(r, c) = values[static_cast<size_t>(3 * (begin + r) + c)];
    }
}

/// Normal equations WᵀW (lower triangle) and WᵀX, summed block by block.
struct NormalEquationsBody {
    const ShBasis* basis;
    std::span<const double> points;
    std::span<const double> values;
    Index point_count;
    MatrixXd gram;  ///< k×k, lower triangle valid; empty until the first block
    MatrixXd rhs;   ///< k×3

    NormalEquationsBody(const ShBasis& b, std::span<const double> p, std::span<const double> v,
                        Index n)
        : basis(&b), points(p), values(v), point_count(n) {}
    NormalEquationsBody(NormalEquationsBody& other, tbb::split)
        : basis(other.basis), points(other.points), values(other.values),
          point_count(other.point_count) {}

    void ensure() {
        if (gram.size() == 0) {
            const Index k = basis->size();
            gram = MatrixXd::Zero(k, k);
            rhs = MatrixXd::Zero(k, 3);
        }
    }

    void operator()(const tbb::blocked_range<size_t>& blocks) {
        ensure();
        RowMatrix w;
        RowMatrix x;
        for (size_t b = blocks.begin(); b != blocks.end(); ++b) {
            const Index begin = static_cast<Index>(b) * kBlockRows;
            const Index end = std::min(point_count, begin + kBlockRows);
            fill_block(*basis, points, values, begin, end, w, x);
            gram.selfadjointView<Eigen::Lower>().rankUpdate(w.transpose());
            rhs.noalias() += w.transpose() * x;
        }
    }

    void join(NormalEquationsBody& other) {
        if (other.gram.size() == 0) return;
        ensure();
        gram.triangularView<Eigen::Lower>() += other.gram;
        rhs += other.rhs;
    }
};

/// R factor of the QR decomposition of the augmented matrix [W X] ((k+3)×(k+3), upper
/// triangular), by blocked Householder QR of [R; next block] (TSQR): memory of one block.
struct TsqrBody {
    const ShBasis* basis;
    std::span<const double> points;
    std::span<const double> values;
    Index point_count;
    /// Rows [0, k+3): the current R (zero before the first block, which changes nothing);
    /// below it the rows to absorb. Empty until the body gets work.
    MatrixXd stack;

    TsqrBody(const ShBasis& b, std::span<const double> p, std::span<const double> v, Index n)
        : basis(&b), points(p), values(v), point_count(n) {}
    TsqrBody(TsqrBody& other, tbb::split)
        : basis(other.basis), points(other.points), values(other.values),
          point_count(other.point_count) {}

    [[nodiscard]] Index width() const { return basis->size() + 3; }

    void ensure() {
        if (stack.size() == 0) {
            const Index n = width();
            stack = MatrixXd::Zero(n + std::max(kTsqrBlockRows, n), n);
        }
    }

    /// R ← R factor of [R; the `rows` rows below it].
    void absorb(Index rows) {
        const Index n = width();
        Eigen::Ref<MatrixXd> active = stack.topRows(n + rows);
        const Eigen::HouseholderQR<Eigen::Ref<MatrixXd>> qr(active);
        // The Householder vectors below the diagonal are not needed: keep R only.
        stack.topRows(n).triangularView<Eigen::StrictlyLower>().setZero();
    }

    void operator()(const tbb::blocked_range<size_t>& blocks) {
        ensure();
        const Index n = width();
        const Index k = n - 3;
        std::vector<double> row(static_cast<size_t>(k));
        for (size_t b = blocks.begin(); b != blocks.end(); ++b) {
            const Index begin = static_cast<Index>(b) * kTsqrBlockRows;
            const Index end = std::min(point_count, begin + kTsqrBlockRows);
            // Straight into the stack below R (no separate block of W to keep).
            for (Index p = begin; p < end; ++p) {
                basis->evaluate(points.data() + 3 * p, row.data());
                const Index r = n + p - begin;
                for (Index c = 0; c < k; ++c) stack(r, c) = row[static_cast<size_t>(c)];
                for (Index c = 0; c < 3; ++c) {
                    stack(r, k + c) = values[static_cast<size_t>(3 * p + c)];
                }
            }
            absorb(end - begin);
        }
    }

    void join(TsqrBody& other) {
        if (other.stack.size() == 0) return;
        ensure();
        const Index n = width();
        stack.middleRows(n, n) = other.stack.topRows(n);
        absorb(n);
    }

    [[nodiscard]] MatrixXd r() const { return stack.topRows(width()); }
};

size_t block_count(Index n, Index rows) { return static_cast<size_t>((n + rows - 1) / rows); }

tbb::blocked_range<size_t> block_range(Index n, Index rows, size_t max_tasks) {
    const size_t blocks = block_count(n, rows);
    const size_t grain = std::max(kMinBlocksPerTask, (blocks + max_tasks - 1) / max_tasks);
    return {0, blocks, grain};
}

struct Solution {
    MatrixXd coefficients;  ///< k×3; empty if the solver declined
    double condition = std::numeric_limits<double>::infinity();  ///< κ(W)
};

/// Normal equations WᵀW c = WᵀX by Cholesky; κ(W) = √(λmax/λmin) of WᵀW. Declines (empty
/// coefficients) above `max_condition` or when the factorization fails.
/// P·λ/(4π)·(l(l+1))² for each basis function: the penalty's diagonal in the P-scaled normal
/// equations (all zero for λ = 0).
Eigen::VectorXd penalty_diagonal(int32_t degree, Index points, double lambda) {
    Eigen::VectorXd d(sh_count(degree));
    const double scale = static_cast<double>(points) * lambda / (4.0 * std::numbers::pi);
    for (int32_t l = 0; l <= degree; ++l) {
        const double w = static_cast<double>(l) * (l + 1);
        for (int32_t m = -l; m <= l; ++m) d(sh_index(l, m)) = scale * w * w;
    }
    return d;
}

Solution solve_normal_equations(int32_t degree, std::span<const double> points,
                                std::span<const double> values, double lambda,
                                double max_condition) {
    const Index n = static_cast<Index>(points.size() / 3);
    const Index k = sh_count(degree);
    const ShBasis basis(degree);
    NormalEquationsBody body(basis, points, values, n);
    tbb::parallel_deterministic_reduce(block_range(n, kBlockRows, kMaxTasks), body);
    if (lambda > 0.0) body.gram.diagonal() += penalty_diagonal(degree, n, lambda);
    // Both the eigenvalue solver and LLT<·, Lower> read only the lower triangle.
    const MatrixXd& gram = body.gram;
    const Eigen::SelfAdjointEigenSolver<MatrixXd> eig(gram, Eigen::EigenvaluesOnly);
    const double lmin = eig.eigenvalues()(0);
    const double lmax = eig.eigenvalues()(k - 1);
    Solution out;
    if (lmin > 0.0 && lmax > 0.0) out.condition = std::sqrt(lmax / lmin);
    if (out.condition <= max_condition) {
        const Eigen::LLT<MatrixXd> llt(gram);
        if (llt.info() == Eigen::Success) {
            MatrixXd c = llt.solve(body.rhs);
            if (c.allFinite()) out.coefficients = std::move(c);
        }
    }
    return out;
}

/// Least squares by TSQR of [W X]: R c = Qᵀx by back substitution, or the minimum-norm
/// solution from the SVD of R when R is numerically singular (coefficients stay finite).
/// κ(W) = σmax/σmin of R, accurate to 1e16 (the eigenvalues of WᵀW only to ~1e8).
Solution solve_tsqr(int32_t degree, std::span<const double> points,
                    std::span<const double> values, double lambda) {
    const Index n = static_cast<Index>(points.size() / 3);
    const Index k = sh_count(degree);
    const ShBasis basis(degree);
    TsqrBody body(basis, points, values, n);
    tbb::parallel_deterministic_reduce(block_range(n, kTsqrBlockRows, kMaxTsqrTasks), body);
    if (lambda > 0.0) {
        // The penalty as k more rows [√d_a·e_a | 0] of the augmented matrix.
        const Eigen::VectorXd d = penalty_diagonal(degree, n, lambda);
        const Index w = body.width();
        body.stack.middleRows(w, k).setZero();
        for (Index a = 0; a < k; ++a) body.stack(w + a, a) = std::sqrt(d(a));
        body.absorb(k);
    }
    const MatrixXd raug = body.r();
    body.stack.resize(0, 0);
    const MatrixXd r = raug.topLeftCorner(k, k);
    const MatrixXd qtx = raug.topRightCorner(k, 3);
    const double eps_k = std::numeric_limits<double>::epsilon() * static_cast<double>(k);
    Solution out;
    const Eigen::BDCSVD<MatrixXd> values_only(r);
    const auto& s = values_only.singularValues();
    if (s(k - 1) > 0.0) out.condition = s(0) / s(k - 1);
    if (s(k - 1) > eps_k * s(0)) {
        out.coefficients = r.triangularView<Eigen::Upper>().solve(qtx);
    } else {
        Eigen::BDCSVD<MatrixXd> svd(r, Eigen::ComputeThinU | Eigen::ComputeThinV);
        svd.setThreshold(eps_k);
        out.coefficients = svd.solve(qtx);
    }
    return out;
}

}  // namespace

void evaluate_sh(int32_t degree, const double* u, double* out) { ShBasis(degree).evaluate(u, out); }

// Fully normalized Legendre functions P̄_lm = √((2l+1)(l−m)!/(l+m)!) P_l^m (∫₋₁¹ P̄² = 2), so that
// N_lm P_l^m = P̄_lm/√(4π). The recurrences are the normalized forms of (2.5)–(2.7); they involve
// no factorials and stay in range far beyond degree 60 (sin^m θ only underflows to 0 near the
// poles, where the true value is below 1e-300 anyway).
ShBasis::ShBasis(int32_t degree) : degree_(degree) {
    if (degree < 0)
        throw engine::InvalidInput("ShBasis: degree " + std::to_string(degree) + " is negative");
    const auto k = static_cast<size_t>(sh_count(degree));
    a_.assign(k, 0.0);
    b_.assign(k, 0.0);
    diag_.assign(static_cast<size_t>(degree) + 1, 0.0);
    first_.assign(static_cast<size_t>(degree) + 1, 0.0);
    for (int32_t m = 0; m <= degree; ++m) {
        const double dm = m;
        if (m > 0) diag_[static_cast<size_t>(m)] = std::sqrt((2.0 * dm + 1.0) / (2.0 * dm));
        first_[static_cast<size_t>(m)] = std::sqrt(2.0 * m + 3.0);
        const double m2 = static_cast<double>(m) * m;
        for (int32_t l = m + 2; l <= degree; ++l) {
            const double dl = l;
            const double l2 = dl * dl;
            const auto i = static_cast<size_t>(sh_index(l, m));
            a_[i] = std::sqrt((4.0 * l2 - 1.0) / (l2 - m2));
            b_[i] = std::sqrt(((dl - 1.0) * (dl - 1.0) - m2) * (2.0 * dl + 1.0) /
                              ((2.0 * dl - 3.0) * (l2 - m2)));
        }
    }
}

void ShBasis::evaluate(const double* u, double* out) const {
    const int32_t degree = degree_;
    const double norm = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    const double inv = norm > 0.0 ? 1.0 / norm : 0.0;
    const double x = u[0] * inv;
    const double y = u[1] * inv;
    const double ct = norm > 0.0 ? std::clamp(u[2] * inv, -1.0, 1.0) : 1.0;
    const double st = std::hypot(x, y);
    // φ = atan2(y, x); at the poles (st = 0) every m > 0 term vanishes, φ = 0 is arbitrary.
    const double cp = st > 0.0 ? x / st : 1.0;
    const double sp = st > 0.0 ? y / st : 0.0;

    const double inv_sqrt_4pi = 0.5 / std::sqrt(std::numbers::pi);
    const double sqrt2 = std::numbers::sqrt2;

    double pmm = 1.0;  // P̄_mm
    double cm = 1.0;   // cos(mφ)
    double sm = 0.0;   // sin(mφ)
    for (int32_t m = 0; m <= degree; ++m) {
        if (m > 0) {
            pmm *= diag_[static_cast<size_t>(m)] * st;
            // Angle addition: cos((m)φ), sin((m)φ) from m−1 (no drift to speak of at m ≤ 100s).
            const double c_next = cm * cp - sm * sp;
            const double s_next = sm * cp + cm * sp;
            cm = c_next;
            sm = s_next;
        }
        const double scale = (m == 0 ? 1.0 : sqrt2) * inv_sqrt_4pi;
        const double fc = scale * cm;
        const double fs = scale * sm;
        auto store = [&](int32_t l, double p) {
            if (m == 0) {
                out[sh_index(l, 0)] = scale * p;
            } else {
                out[sh_index(l, m)] = fc * p;
                out[sh_index(l, -m)] = fs * p;
            }
        };
        store(m, pmm);
        if (m == degree) break;
        double p_prev = pmm;                                          // P̄_{l−2,m}
        double p_curr = first_[static_cast<size_t>(m)] * ct * pmm;    // P̄_{m+1,m}
        store(m + 1, p_curr);
        for (int32_t l = m + 2; l <= degree; ++l) {
            const auto i = static_cast<size_t>(sh_index(l, m));
            const double p_next = a_[i] * ct * p_curr - b_[i] * p_prev;
            p_prev = p_curr;
            p_curr = p_next;
            store(l, p_curr);
        }
    }
}

int32_t fit_degree(int64_t points, int32_t wanted) {
    const auto max_degree =
        static_cast<int32_t>(std::floor(std::sqrt(static_cast<double>(points)))) - 1;
    return std::max(0, std::min(wanted, max_degree));
}

ShFitResult fit_sh(std::span<const double> points, std::span<const double> values,
                   const ShFitOptions& options) {
    const int32_t degree = options.degree;
    if (degree < 0) {
        throw engine::InvalidInput("fit_sh: degree " + std::to_string(degree) + " is negative");
    }
    if (points.size() % 3 != 0 || values.size() != points.size()) {
        throw engine::InvalidInput("fit_sh: points (" + std::to_string(points.size()) +
                                   " values) and values (" + std::to_string(values.size()) +
                                   ") must both be #P×3");
    }
    const Index n = static_cast<Index>(points.size() / 3);
    const Index k = sh_count(degree);
    if (n < k) {
        throw engine::InvalidInput("fit_sh: " + std::to_string(n) + " points are fewer than the " +
                                   std::to_string(k) + " basis functions of degree " +
                                   std::to_string(degree));
    }
    // Solver choice, measured on this 2-core machine (single thread CPU time, 50k random points,
    // degree 20): normal equations (SYRK accumulation + eigenvalues + Cholesky) 0.6–0.7 s,
    // TSQR 1.7–2.0 s (2.7–2.9×; wall-time ratios on 2 threads were 1.8–4×, noisy). TSQR is not
    // within 2×, so the normal equations are the default and TSQR the fallback when
    // κ(W) > kNormalEquationsMaxCondition or the Cholesky factorization fails. The normal
    // equations lose κ(W)²·ε: at κ = 6e4 the coefficients were off by 5e-7 (TSQR: 6e-12), at the
    // threshold 1e6 by up to ~1e-4 relative — far below the voxel-scale shape errors. Both
    // passes hold one block of rows per running task plus k×k partial sums (no #P×k matrix);
    // parallel_deterministic_reduce splits the range the same way on every run, so the sums
    // (and the result) are reproducible.
    const double lambda = options.regularization;
    if (!(lambda >= 0.0) || !std::isfinite(lambda))
        throw engine::InvalidInput("fit_sh: regularization " + std::to_string(lambda) +
                                   " is not a finite number >= 0");
    Solution solution =
        solve_normal_equations(degree, points, values, lambda, kNormalEquationsMaxCondition);
    if (solution.coefficients.size() == 0) solution = solve_tsqr(degree, points, values, lambda);

    ShFitResult result;
    result.degree = degree;
    result.condition_estimate = solution.condition;
    result.coefficients.resize(static_cast<size_t>(k * 3));
    for (Index i = 0; i < k; ++i) {
        for (Index c = 0; c < 3; ++c) result.coefficients[static_cast<size_t>(3 * i + c)] =
                solution.coefficients(i, c);
    }

    // Residual by re-evaluation (the normal-equation identity ‖x‖² − cᵀWᵀx cancels to √eps).
    const std::vector<double> fitted =
        evaluate_sh_expansion(result.coefficients, degree, degree, points);
    const double sum_sq = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, static_cast<size_t>(n), 4096), 0.0,
        [&](const tbb::blocked_range<size_t>& range, double acc) {
            for (size_t i = range.begin(); i != range.end(); ++i) {
                for (size_t c = 0; c < 3; ++c) {
                    const double d = fitted[3 * i + c] - values[3 * i + c];
                    acc += d * d;
                }
            }
            return acc;
        },
        [](double a, double b) { return a + b; });
    result.residual_rms = std::sqrt(sum_sq / static_cast<double>(n));
    return result;
}

std::vector<double> evaluate_sh_expansion(std::span<const double> coefficients,
                                          int32_t coefficient_degree, int32_t degree,
                                          std::span<const double> points) {
    const int32_t degrees[] = {degree};
    return std::move(evaluate_sh_truncations(coefficients, coefficient_degree, degrees, points)[0]);
}

std::vector<std::vector<double>> evaluate_sh_truncations(std::span<const double> coefficients,
                                                         int32_t coefficient_degree,
                                                         std::span<const int32_t> degrees,
                                                         std::span<const double> points) {
    if (coefficient_degree < 0 ||
        coefficients.size() != static_cast<size_t>(sh_count(coefficient_degree)) * 3) {
        throw engine::InvalidInput("evaluate_sh_expansion: " + std::to_string(coefficients.size()) +
                                   " coefficients do not form (L+1)²×3 for L = " +
                                   std::to_string(coefficient_degree));
    }
    int32_t top = 0;
    for (const int32_t degree : degrees) {
        if (degree < 0 || degree > coefficient_degree) {
            throw engine::InvalidInput("evaluate_sh_expansion: degree " + std::to_string(degree) +
                                       " is outside [0, " + std::to_string(coefficient_degree) +
                                       "]");
        }
        top = std::max(top, degree);
    }
    if (points.size() % 3 != 0) {
        throw engine::InvalidInput("evaluate_sh_expansion: points (" +
                                   std::to_string(points.size()) + " values) are not #P×3");
    }
    const size_t n = points.size() / 3;
    if (degrees.empty()) return {};  // no basis to evaluate
    // The requested degrees in increasing order: one running sum, read off at each (l+1)².
    std::vector<size_t> order(degrees.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](size_t a, size_t b) { return degrees[a] < degrees[b]; });
    std::vector<std::vector<double>> out(degrees.size(), std::vector<double>(3 * n));
    const ShBasis sh(top);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024),
                      [&](const tbb::blocked_range<size_t>& range) {
                          std::vector<double> basis(static_cast<size_t>(sh.size()));
                          for (size_t i = range.begin(); i != range.end(); ++i) {
                              sh.evaluate(points.data() + 3 * i, basis.data());
                              double sx = 0.0;
                              double sy = 0.0;
                              double sz = 0.0;
                              size_t j = 0;
                              for (const size_t o : order) {
                                  const auto k = static_cast<size_t>(sh_count(degrees[o]));
                                  for (; j < k; ++j) {
                                      sx += basis[j] * coefficients[3 * j];
                                      sy += basis[j] * coefficients[3 * j + 1];
                                      sz += basis[j] * coefficients[3 * j + 2];
                                  }
                                  double* x = &out[o][3 * i];
                                  x[0] = sx;
                                  x[1] = sy;
                                  x[2] = sz;
                              }
                          }
                      });
    return out;
}

}  // namespace voxsphere::stages
