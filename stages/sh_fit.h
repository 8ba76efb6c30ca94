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

struct ShFitOptions {
    int32_t degree = 20;
};

struct ShFitResult {
    int32_t degree = 0;
    std::vector<double> coefficients;  ///< sh_count(degree) × 3, row-major (x, y, z columns)
    double residual_rms = 0.0;         ///< RMS over points of ‖fit − value‖
    double condition_estimate = 0.0;   ///< of the least-squares problem
};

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

}  // namespace voxsphere::stages
