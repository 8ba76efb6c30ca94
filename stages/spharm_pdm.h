#pragma once
/// SPHARM-PDM's coefficient convention (NIRALUser/SPHARM-PDM, ParaToSPHARMMesh): its basis, order
/// and normalization, its first-order ellipsoid alignment of the parameter space and of the
/// object, and the subdivided icosahedron on which it reconstructs (its `subdivLevel`).
///
/// Their expansion of one coordinate at the unit vector u, θ = acos(u_z), φ = atan2(u_y, u_x):
///   x(u) = Σ_l [ c[l²] N_l0 P_l(cosθ)
///               + Σ_{m=1..l} N_lm P_l^m(cosθ) (c[l²+2m−1] cos mφ + c[l²+2m] sin mφ) ],
///   N_lm = √((2l+1)/(4π) · (l−m)!/(l+m)!),  P_l^m with the Condon–Shortley phase (−1)^m.
/// The m > 0 functions have norm² 1/2 (not orthonormal). With our real orthonormal Y_lm
/// (stages/sh_fit.h: no Condon–Shortley phase, √2 for m ≠ 0) the same expansion has
///   c[l²] = a_l0,  c[l²+2m−1] = √2 (−1)^m a_lm,  c[l²+2m] = √2 (−1)^m a_l,−m.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "stages/reconstruct.h"

namespace voxsphere::stages {

/// Our coefficients ((N+1)²×3, row l²+l+m) in SPHARM-PDM's basis and order ((N+1)²×3, row
/// l², l²+2m−1, l²+2m as above). \throws engine::InvalidInput for bad sizes.
[[nodiscard]] std::vector<double> to_spharm_pdm_basis(std::span<const double> coefficients,
                                                      int32_t degree);
/// The inverse of to_spharm_pdm_basis. \throws engine::InvalidInput for bad sizes.
[[nodiscard]] std::vector<double> from_spharm_pdm_basis(std::span<const double> coefficients,
                                                        int32_t degree);

/// An expansion after SPHARM-PDM's two first-order ellipsoid alignments, in our basis.
struct SpharmPdmAlignment {
    /// ParaToSPHARMMesh's default (`_SPHARM.coef`): the parameter space rotated so that the
    /// degree-1 ellipsoid's major, middle and minor axes lie along the parameter's x, y and z
    /// axes, with the axes right-handed in the object: x_pa(u) = x(P u). The object is unchanged.
    std::vector<double> parameter_aligned;
    /// `_SPHARM_ellalign.coef`: then the object translated (degree 0 set to zero) and rotated by
    /// E whose rows are the directions of SPHARM-PDM's coefficients 2, 3 and 1 (cos and sin of
    /// (1,1), then (1,0)): x_ea(u) = E (x_pa(u) − t). No scaling.
    std::vector<double> ellipsoid_aligned;
    std::array<double, 9> parameter_rotation{};  ///< P (row-major), x_pa(u) = x(P u)
    std::array<double, 9> object_rotation{};     ///< E (row-major), proper
    std::array<double, 3> translation{};         ///< t = a_00/√(4π)
};

/// SPHARM-PDM's alignments of our expansion ((N+1)²×3, our basis). SPHARM-PDM takes P from the
/// eigenvectors of AᵀA (x_1(u) = A u), which fixes it up to the signs of the axes: the four
/// right-handed choices differ by half turns about the ellipsoid's axes. We take P = Q·D with
/// Q from normalize_shape (stages/descriptors.h; its sign rule by third moments) and
/// D = diag(−1, −1, 1), the half turn that makes E = normalize_shape's R; SPHARM-PDM's choice
/// follows its eigen-solver's signs (and its flipTemplate). exact up to rounding
/// (transform_expansion). \throws engine::InvalidInput for bad sizes or a degenerate degree-1
/// ellipsoid.
[[nodiscard]] SpharmPdmAlignment spharm_pdm_alignment(std::span<const double> coefficients,
                                                      int32_t degree);

/// SPHARM-PDM's subdivided icosahedron (SphericalHarmonicMeshSource, `subdivLevel` n ≥ 1):
/// each of the 30 edges of its icosahedron split into n equal parts and each face into n²
/// triangles, points projected onto the sphere; 10n²+2 vertices, 20n² triangles, in its vertex
/// order (12 icosahedron vertices, then the inner points of each edge, then of each face) and
/// with its triangles (clockwise seen from outside the sphere).
/// \throws engine::InvalidInput if n < 1 or n > 1000.
[[nodiscard]] SphereMesh spharm_pdm_icosahedron(int32_t subdivisions);

/// The parameter points at which SPHARM-PDM's mesh source evaluates the expansion for the
/// vertices of `sphere`: it takes φ = atan2(y, x) + π and θ = atan(z/√(x²+y²)) + π/2, the
/// angles of the antipode, so vertex i of its `_SPHARM.vtk` is x(−v_i). Returns −v (#V×3).
[[nodiscard]] std::vector<double> spharm_pdm_evaluation_points(std::span<const double> vertices);

/// The angles ParaToSPHARMMesh attaches to its `_SPHARM` meshes as point arrays (its `paraOut`,
/// on by default; Shape Population Viewer colours by them), for each vertex v of the
/// icosahedron: `_paraPhi` φ = atan2(v_y, v_x) + π, `_paraPhiHalf` φ folded to [0, π] (2π − φ
/// above π), `_paraTheta` θ = atan(v_z/√(v_x²+v_y²)) + π/2, `_paraMix` θ/π·(φ_half/π + 1).
struct SpharmPdmParameterArrays {
    std::vector<double> phi, phi_half, theta, mix;  ///< #V each
};
[[nodiscard]] SpharmPdmParameterArrays spharm_pdm_parameter_arrays(
    std::span<const double> vertices);

}  // namespace voxsphere::stages
