#pragma once
/// Quality metrics of DESIGN §6.
#include <cstdint>
#include <span>
#include <vector>

#include "engine/object_record.h"

namespace voxsphere::stages {

/// Spherical triangle area by Van Oosterom–Strackee: tan(E/2) = |a·(b×c)| / (1 + a·b + b·c + c·a).
[[nodiscard]] double spherical_triangle_area(const double* a, const double* b, const double* c);

/// Per-triangle spherical areas E_t (#F) of the map `sphere` (#V×3 unit vectors).
[[nodiscard]] std::vector<double> spherical_areas(std::span<const double> sphere,
                                                  std::span<const int32_t> triangles);

/// Per-triangle surface areas A_t = ½‖(b − a) × (c − a)‖ (#F) of the mesh `vertices` (#V×3).
[[nodiscard]] std::vector<double> surface_areas(std::span<const double> vertices,
                                                std::span<const int32_t> triangles);

/// Singular values of the affine map from one sphere triangle to its surface triangle.
struct TriangleStretch {
    double largest = 0.0;      ///< Γ
    double smallest = 0.0;     ///< γ
    double mean_square = 0.0;  ///< (Γ² + γ²)/2, the squared L2 stretch of the triangle
};

/// Stretch of one triangle of a parametrization (Sander, Snyder, Gortler, Hoppe 2001, "Texture
/// mapping progressive meshes", §3): the singular values of the Jacobian of the affine map from
/// the sphere's chord triangle (ua, ub, uc), in its own plane, onto the surface triangle
/// (qa, qb, qc) scaled by `scale`. The chord triangle, not a tangent-plane projection: it is
/// the triangle the map's mesh has (linear interpolation of the vertex images, what `export
/// --what sphere` writes and what the held-back points are measured on), it needs no choice of
/// projection point, and it differs from the spherical triangle by O(h²), the order at which
/// the flat surface triangles differ from the shape they sample. The direction is Sander's (and
/// Praun & Hoppe 2003's): domain → surface, so Γ is large where much surface is squeezed into a
/// small part of the sphere, which a fixed SH degree (uniform resolution on the sphere) cannot
/// follow. A domain triangle of zero area has infinite stretch; orientation is ignored (flips
/// are counted apart).
[[nodiscard]] TriangleStretch triangle_stretch(const double* ua, const double* ub,
                                               const double* uc, const double* qa,
                                               const double* qb, const double* qc,
                                               double scale);

/// Flips, D_A, r_t range and outside fraction, D_L, Σ E_t, A and the stretch for a map of
/// `vertices` (#V×3, physical) with `triangles` (#F×3, outward) onto `sphere` (#V×3). The
/// stretch (L2 weighted by the surface areas A_t, L∞ = max Γ_t, triangle_stretch) is measured
/// with the surface scaled to area 4π, as Praun & Hoppe 2003 do for spherical parametrizations:
/// an isometry up to scale has L2 = L∞ = 1 (up to the chord triangles' area deficit, which
/// vanishes as h²).
[[nodiscard]] engine::MapMetrics compute_map_metrics(std::span<const double> vertices,
                                                     std::span<const int32_t> triangles,
                                                     std::span<const double> sphere);

/// Triangles of `triangles` (#F×3) with det[u_a,u_b,u_c] ≤ 0 on `sphere` (#V×3): the flips of
/// DESIGN §6 alone.
[[nodiscard]] int64_t count_flips(std::span<const double> sphere,
                                  std::span<const int32_t> triangles);

/// Volume enclosed by a closed outward-oriented triangle mesh (divergence theorem).
[[nodiscard]] double mesh_volume(std::span<const double> vertices,
                                 std::span<const int32_t> triangles);

/// Reconstruction error of the degree-L truncation at the map's points against the vertices;
/// the volume is that of the reconstruction with the surface's triangles. The held-back error
/// (ReconstructionError::heldback_*) evaluates the same expansion at the #F points the fit did
/// not see: each triangle's centroid image normalize(u_a + u_b + u_c) against its surface
/// centroid (v_a + v_b + v_c)/3. A fit that oscillates between its samples (a high degree with
/// little regularization on a coarse mesh) has a held-back error well above the vertex error.
/// \param voxel_size length that converts physical units to voxels (geometric mean spacing).
[[nodiscard]] engine::ReconstructionError reconstruction_error(
    std::span<const double> vertices, std::span<const int32_t> triangles,
    std::span<const double> sphere, std::span<const double> coefficients,
    int32_t coefficient_degree, int32_t degree, double voxel_size, double voxel_volume);

/// reconstruction_error at each of `degrees` (same results), the basis evaluated once per point.
[[nodiscard]] std::vector<engine::ReconstructionError> reconstruction_errors(
    std::span<const double> vertices, std::span<const int32_t> triangles,
    std::span<const double> sphere, std::span<const double> coefficients,
    int32_t coefficient_degree, std::span<const int32_t> degrees, double voxel_size,
    double voxel_volume);

}  // namespace voxsphere::stages
