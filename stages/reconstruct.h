#pragma once
/// Reconstructions of the SH expansion on a sphere mesh: a closed triangle mesh of the truncated
/// expansion, its volume and surface area (thesis §2.2.3, summary §5: volumes of reconstructions).
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

/// A closed triangle mesh on the unit sphere (vertices #V×3 unit vectors, triangles #F×3
/// counter-clockwise seen from outside).
struct SphereMesh {
    std::vector<double> vertices;
    std::vector<int32_t> triangles;
};

/// The icosahedron subdivided `level` times (every edge split at its midpoint, new vertices
/// projected onto the sphere): #V = 10·4^level + 2, #F = 20·4^level.
/// \throws engine::InvalidInput if level is outside [0, 10].
[[nodiscard]] SphereMesh icosphere(int32_t level);

/// Surface area of a triangle mesh (#V×3, #F×3).
[[nodiscard]] double mesh_area(std::span<const double> vertices,
                               std::span<const int32_t> triangles);

struct ReconstructOptions {
    int32_t degree = 0;  ///< truncation degree L ≤ the coefficients' degree
};

struct Reconstruction {
    int32_t degree = 0;
    std::vector<double> vertices;    ///< #V×3: x̂_L at the sphere mesh's vertices
    std::vector<int32_t> triangles;  ///< the sphere mesh's triangles (outward if the map is)
    double volume = 0.0;             ///< divergence theorem over the triangles
    double area = 0.0;
};

/// The expansion (coefficients (N+1)²×3, row l²+l+m) truncated at `options.degree` evaluated
/// at the vertices of `sphere`, with the sphere's triangles: a closed mesh.
/// \throws engine::InvalidInput if the degree is outside [0, N] or the sizes disagree.
[[nodiscard]] Reconstruction reconstruct(std::span<const double> coefficients,
                                         int32_t coefficient_degree, const SphereMesh& sphere,
                                         const ReconstructOptions& options);

/// reconstruct() at each of `degrees` (same results), the basis evaluated once per vertex.
[[nodiscard]] std::vector<Reconstruction> reconstruct_degrees(std::span<const double> coefficients,
                                                              int32_t coefficient_degree,
                                                              const SphereMesh& sphere,
                                                              std::span<const int32_t> degrees);

}  // namespace voxsphere::stages
