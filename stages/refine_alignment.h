#pragma once
/// Rotation refinement of two aligned expansions (a re-ranking of a search's top hits): the
/// ellipsoid alignment leaves the frame uncertain by the signs of its axes and, where two
/// semi-axes are close, by a rotation; the refined distance searches a grid of parameter-space
/// rotations around each sign pattern, with the best object rotation for each in closed form
/// (orthogonal Procrustes). docs/retrieval.md has what it earns.
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

struct RefineOptions {
    int32_t degree = 5;       ///< the coefficients of degrees 1..degree are compared
    double max_angle = 0.35;  ///< radians: the grid covers [−max_angle, max_angle] per axis
    int32_t steps = 7;        ///< rotation-vector grid points per axis (odd: includes identity)
};

/// The precomputed part: the parameter rotations Q_g (rotation vectors on a steps³ grid) and
/// their real-SH rotation matrices D_g (n × n, n = (degree+1)²): the coefficients of f(Q_g u)
/// are D_g times those of f (stages::transform_expansion, exact quadrature).
class RotationGrid {
public:
    /// \throws engine::InvalidInput for degree < 1, steps < 1, or a negative or non-finite angle.
    explicit RotationGrid(const RefineOptions& options);
    [[nodiscard]] int32_t degree() const { return degree_; }
    [[nodiscard]] int64_t size() const { return static_cast<int64_t>(matrices_.size() / (n_ * n_)); }
    /// D_g, n × n row-major.
    [[nodiscard]] std::span<const double> matrix(int64_t g) const;

private:
    int32_t degree_ = 0;
    size_t n_ = 0;
    std::vector<double> matrices_;
};

/// min over the sign patterns p (stages/descriptor_space.h), grid rotations Q_g and proper
/// object rotations R of ‖A − R·(T_p B)(Q_g)‖_F, the expansions A, B given as (degree+1)²×3
/// row-major coefficients (degree 0 ignored) in the aligned frame, divided by size. The identity
/// is on the grid (odd steps), so the result is at most the plain sign-pattern distance.
/// \throws engine::InvalidInput if a or b is not (degree+1)²×3 or a pattern is outside 0..7.
[[nodiscard]] double refined_distance(const RotationGrid& grid, std::span<const double> a,
                                      std::span<const double> b,
                                      std::span<const int32_t> patterns);

}  // namespace voxsphere::stages
