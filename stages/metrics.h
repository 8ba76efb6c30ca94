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

/// Flips, D_A, r_t range and outside fraction, D_L, Σ E_t, A for a map of `vertices` (#V×3,
/// physical) with `triangles` (#F×3, outward) onto `sphere` (#V×3).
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
/// the volume is that of the reconstruction with the surface's triangles.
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
