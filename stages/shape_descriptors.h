#pragma once
/// Scale-free shape descriptors for retrieval: the ellipsoid-aligned coefficients (SPHARM-PDM's
/// ellalign frame) and the per-degree energies, each with the object's size as its own feature
/// (docs/retrieval.md has what they find on real anatomy).
#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

/// Weight of ln(size) in the aligned and normalized-energy descriptors: a difference of 25 % in
/// size weighs as much as a unit difference of the size-normalized coefficients.
inline constexpr double kSizeWeight = 4.0;

/// The radius of the ball of volume V, (3V/4π)^(1/3): the object's size. Volume, not the voxel
/// surface's area, which grows with the staircase of a rotated or resampled copy (up to ~1.5×).
/// \throws engine::InvalidInput if V is not positive and finite.
[[nodiscard]] double volume_size(double volume);

/// Five whole-shape numbers, invariant under rotations and reflections: ln V, ln A and the
/// logarithms of the 3 eigenvalues (ascending) of the covariance of the surface's vertices.
/// \param vertices #V×3 (physical), \param volume V, \param area A of the surface.
/// \throws engine::InvalidInput for fewer than 4 vertices or a non-positive V or A.
[[nodiscard]] std::array<double, 5> whole_shape_numbers(std::span<const double> vertices,
                                                        double volume, double area);

/// The `aligned` descriptor, 6 + 3·((L+1)² − 1) numbers:
///   [0]      kSizeWeight · ln size;
///   [1..5]   shape_weight · whole_shape_numbers;
///   [6 + 3·(l² + l + m − 1) + k]  N_lm,k · scale / size for l = 1..L, m = −l..l, k = x, y, z,
/// with N the normalized coefficients ((N+1)²×3, stages/descriptors.h normalize_shape, divided by
/// `scale`). Degrees above the coefficients' are zeros. The frame is defined up to the signs of
/// its axes: compare with the sign patterns of stages/descriptor_space.h.
/// \throws engine::InvalidInput for bad sizes, L < 1 or size ≤ 0.
[[nodiscard]] std::vector<double> aligned_descriptor(std::span<const double> normalized,
                                                     int32_t coefficient_degree, int32_t degree,
                                                     double scale, double size,
                                                     const std::array<double, 5>& whole_shape,
                                                     double shape_weight);

/// The `normalized_energies` descriptor, 1 + L numbers: kSizeWeight · ln size, then ‖C_l‖_F / size
/// for l = 1..L (zeros above the coefficients' degree): invariant under rotations of the object
/// and of its parameter space and under reflections, dimensionless apart from the size feature.
/// \throws engine::InvalidInput for bad sizes or size ≤ 0.
[[nodiscard]] std::vector<double> normalized_energies(std::span<const double> coefficients,
                                                      int32_t coefficient_degree, int32_t degree,
                                                      double size);

}  // namespace voxsphere::stages
