#pragma once
/// Real orthonormal spherical harmonics and least-squares fits of the coordinate functions
/// (thesis §2.2.3, recurrences (2.5)–(2.7)).
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

/// Number of basis functions up to degree L: (L+1)².
[[nodiscard]] constexpr int32_t sh_count(int32_t degree) { return (degree + 1) * (degree + 1); }
/// Index of Y_lm (real, m = −l..l) in a basis vector: l² + l + m.
[[nodiscard]] constexpr int32_t sh_index(int32_t l, int32_t m) { return l * l + l + m; }

/// Real orthonormal SH (∫ Y_i Y_j dS = δ_ij over S²) at the unit vector u, all degrees ≤ L, into
/// out[sh_count(L)]. Y_l0 = N_l0 P_l(cosθ); Y_lm = √2 N_lm P_l^m(cosθ) cos(mφ) (m>0),
/// Y_l,−m = √2 N_lm P_l^m(cosθ) sin(mφ); normalized Legendre recurrences, stable for L ≥ 30.
/// No Condon–Shortley phase.
void evaluate_sh(int32_t degree, const double* u, double* out);

/// The same basis with the recurrence factors of all (l, m) ≤ L computed once: evaluating it
/// at a point then costs no square root or division per function (evaluate_sh recomputes
/// them, two square roots per function — the largest part of every fit and reconstruction).
/// Results are bit-identical to evaluate_sh (same expressions, same rounding).
class ShBasis {
public:
    explicit ShBasis(int32_t degree);
    [[nodiscard]] int32_t degree() const { return degree_; }
    [[nodiscard]] int32_t size() const { return sh_count(degree_); }
    /// out[sh_count(degree)] at the unit vector u (normalized here, as evaluate_sh does).
    void evaluate(const double* u, double* out) const;

private:
    int32_t degree_;
    std::vector<double> a_, b_;    ///< P̄_lm = a·cosθ·P̄_{l−1,m} − b·P̄_{l−2,m}, at sh_index(l, m)
    std::vector<double> diag_;     ///< P̄_mm = diag_[m]·sinθ·P̄_{m−1,m−1}
    std::vector<double> first_;    ///< P̄_{m+1,m} = first_[m]·cosθ·P̄_mm
};

struct ShFitOptions {
    int32_t degree = 20;
    /// λ ≥ 0 of the roughness penalty: the fit minimizes
    ///   (1/P) Σ_p ‖x̂(u_p) − x_p‖² + λ·(1/4π) ∫ ‖Δx̂‖² dS,   ∫ ‖Δx̂‖² = Σ_lm (l(l+1))² ‖c_lm‖²
    /// (Tikhonov with the biharmonic energy of the expansion; λ is dimensionless). 0: plain least
    /// squares. A small λ leaves well-sampled fits unchanged and damps the oscillations of a
    /// degree-N fit where the map leaves parts of the sphere without samples (README, "The fit").
    double regularization = 0.0;
};

struct ShFitResult {
    int32_t degree = 0;
    std::vector<double> coefficients;  ///< sh_count(degree) × 3, row-major (x, y, z columns)
    double residual_rms = 0.0;         ///< RMS over points of ‖fit − value‖
    double condition_estimate = 0.0;   ///< of the least-squares problem
};

/// The degree a fit of `points` samples gets when `wanted` is asked for: at most ⌊√P⌋ − 1, so that
/// the (N+1)² unknowns do not outnumber the samples (a small object gets a lower degree); ≥ 0.
[[nodiscard]] int32_t fit_degree(int64_t points, int32_t wanted);

/// Least-squares fit of `values` (#P×3) at the unit vectors `points` (#P×3).
/// \throws engine::InvalidInput if #P < sh_count(degree) or sizes disagree.
[[nodiscard]] ShFitResult fit_sh(std::span<const double> points, std::span<const double> values,
                                 const ShFitOptions& options = {});

/// The expansion truncated at `degree` (≤ the coefficients' degree) at the unit vectors `points`:
/// #P×3. \param coefficient_degree the degree the coefficient array was fitted with.
[[nodiscard]] std::vector<double> evaluate_sh_expansion(std::span<const double> coefficients,
                                                        int32_t coefficient_degree,
                                                        int32_t degree,
                                                        std::span<const double> points);

/// The expansion truncated at each of `degrees` (each in [0, coefficient_degree]) at the points,
/// one #P×3 array per degree in the order given: the basis is evaluated once per point, at the
/// largest degree (P̄_lm does not depend on the degree it is evaluated to, so each array is
/// bit-identical to evaluate_sh_expansion at its degree).
[[nodiscard]] std::vector<std::vector<double>> evaluate_sh_truncations(
    std::span<const double> coefficients, int32_t coefficient_degree,
    std::span<const int32_t> degrees, std::span<const double> points);

}  // namespace voxsphere::stages
