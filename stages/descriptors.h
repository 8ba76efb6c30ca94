#pragma once
/// Normalized SH coefficients and rotation-invariant shape descriptors (thesis §2.2.3, summary
/// §5: comparing shapes, finding the most similar objects in a database).
#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "engine/config.h"
#include "engine/object_record.h"
#include "stages/reconstruct.h"

namespace voxsphere::stages {

enum class DescriptorKind {
    singular_values,      ///< the 3 singular values of C_l per degree (descending)
    energies,             ///< ‖C_l‖_F per degree (= √(σ1²+σ2²+σ3²))
    normalized_energies,  ///< ln size and ‖C_l‖_F / size (stages/shape_descriptors.h)
    aligned,              ///< ellipsoid-aligned coefficients / size (stages/shape_descriptors.h)
};
enum class ScaleNormalization {
    none,       ///< physical units
    area,       ///< divide by √(A/4π), A = area of the degree-N reconstruction
    ellipsoid,  ///< divide by (a·b·c)^(1/3), a ≥ b ≥ c the semi-axes of the degree-1 ellipsoid
};
[[nodiscard]] std::optional<DescriptorKind> descriptor_kind_from_string(const std::string& s);
[[nodiscard]] const char* descriptor_kind_name(DescriptorKind kind);
[[nodiscard]] std::optional<ScaleNormalization> scale_from_string(const std::string& s);

struct DescriptorOptions {
    int32_t degree = 10;  ///< degrees 1..degree enter the vector (not `aligned`)
    DescriptorKind kind = DescriptorKind::singular_values;
    ScaleNormalization scale = ScaleNormalization::none;
    int32_t aligned_degree = 3;  ///< `aligned`: degrees 1..aligned_degree of the aligned frame
    double shape_weight = 0.75;  ///< `aligned`: weight of the five whole-shape numbers
};

/// The options of the config's `descriptors` section (the one mapping of those keys).
[[nodiscard]] DescriptorOptions descriptor_options(const engine::Config& config);

/// \throws engine::InvalidInput naming `what` unless coefficients is (degree+1)²×3, degree ≥ 0.
void check_expansion(const char* what, std::span<const double> coefficients, int32_t degree);

/// Length of the descriptor vector: 3·degree (singular values), degree (energies), 1 + degree
/// (normalized energies), 6 + 3·((aligned_degree + 1)² − 1) (aligned).
[[nodiscard]] int32_t descriptor_dimension(const DescriptorOptions& options);

/// Icosphere with at least 4·(N+1)² vertices: the mesh on which the degree-N reconstruction's
/// area (scale `area`) and third moments (sign rule) are measured.
[[nodiscard]] SphereMesh quadrature_sphere(int32_t coefficient_degree);

/// Scale factor s of the options (1 for none) of the expansion (coefficients (N+1)²×3).
/// \param quadrature the mesh on which the degree-N reconstruction's area is measured.
/// \throws engine::InvalidInput if the scale is not positive and finite (degenerate shape).
[[nodiscard]] double shape_scale(std::span<const double> coefficients, int32_t coefficient_degree,
                                 ScaleNormalization scale, const SphereMesh& quadrature);

/// Rotation-invariant descriptors: for l = 1..degree, the singular values of the 3×(2l+1) block
/// C_l (columns m = −l..l of rows l²+l+m) or its Frobenius norm, divided by `scale`. They do not
/// change when the object is rotated (C_l → R·C_l), translated (only C_0 changes) or when the
/// sphere map is rotated (C_l → C_l·D_l(Q)ᵀ, D_l orthogonal for real orthonormal SH), nor under
/// reflections. Degrees above the coefficients' degree contribute zeros (nothing was fitted
/// there). \throws engine::InvalidInput if sizes disagree or scale ≤ 0.
[[nodiscard]] std::vector<double> invariant_descriptors(std::span<const double> coefficients,
                                                        int32_t coefficient_degree,
                                                        const DescriptorOptions& options,
                                                        double scale = 1.0);

/// Coefficients in the object's canonical frame (SPHARM-PDM's first-order ellipsoid alignment).
struct NormalizedShape {
    std::vector<double> coefficients;      ///< (N+1)²×3; degree 0 is zero
    std::array<double, 3> translation{};   ///< t = c_00/√(4π): the parameter-space mean of x
    std::array<double, 9> rotation{};      ///< R (row-major), proper: x' = R(x − t)/scale
    std::array<double, 9> parameter_rotation{};  ///< Q (row-major): x'(u') = x(Q u')
    std::array<double, 3> semi_axes{};     ///< a ≥ b ≥ c of the degree-1 ellipsoid (physical)
    double scale = 1.0;
};

/// Translation (degree 0 removed), scale, and orientation by the degree-1 ellipsoid: with
/// x_1(u) = A u (A from C_1) and A = U Σ Vᵀ (SVD), the object is rotated by R = S Uᵀ and the
/// parameter space by Q = V S, so that the normalized degree-1 part is x'_1(u') = Σ u'/scale
/// (major axis along x, minor along z, the ellipsoid's parameterization aligned with its axes,
/// as SPHARM-PDM does). Sign rule (the axes of the ellipsoid have no sign): S = diag(s1, s2,
/// s1·s2) with s_i the sign of the third moment ∫ x_i'³ dA over the degree-N reconstruction's
/// surface (s_i = +1 at 0), and U's third column negated first if det U < 0, so that R is a
/// rotation. The rule is undefined for objects symmetric about a plane normal to axis 1 or 2
/// (moment 0) and for ellipsoids with equal axes (Σ has repeated values): such objects get one
/// of the equivalent frames. \throws engine::InvalidInput for a degenerate degree-1 part
/// (σ3 = 0) or bad sizes.
[[nodiscard]] NormalizedShape normalize_shape(std::span<const double> coefficients,
                                              int32_t coefficient_degree,
                                              ScaleNormalization scale,
                                              const SphereMesh& quadrature);

/// The expansion of x(Q u) − t for a rotation Q (row-major) of parameter space, then
/// x ← R (x − t)/scale: exact up to rounding (a rotation keeps the degree; the coefficients are
/// projections by an exact Gauss–Legendre × equispaced product rule of (N+1)(2N+1) points).
[[nodiscard]] std::vector<double> transform_expansion(std::span<const double> coefficients,
                                                      int32_t coefficient_degree,
                                                      const std::array<double, 9>& object_rotation,
                                                      const std::array<double, 9>& parameter_rotation,
                                                      const std::array<double, 3>& translation,
                                                      double scale);

/// The pipeline's `descriptors` stage on a record with its surface, voxel volume, surface area
/// and coefficients: fills the normalized shape (normalized_coefficients, normalize_*,
/// ellipsoid_axes, shape_scale) and the descriptor row of `options.kind`.
/// \throws engine::InvalidInput for a degenerate shape (see normalize_shape, volume_size).
void describe_object(engine::ObjectRecord& record, const DescriptorOptions& options);

}  // namespace voxsphere::stages
