#pragma once
/// The star-shaped parameterization (thesis §2.1, §3.1, Paper I): the sphere centred at the
/// kernel's barycentre, every surface vertex projected radially onto it, and the coordinate
/// functions interpolated onto a near-uniform grid of directions for the SH fit.
#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace voxsphere::stages {

/// Radial projection u_i = (v_i − c)/‖v_i − c‖ of `vertices` (#V×3, physical) from `centre`:
/// #V×3 unit vectors. It is a bijection of the surface onto the sphere exactly when c is in
/// the kernel of the polyhedron (every face plane has c strictly on its inner side); callers
/// count flips (stages/metrics.h) to check it.
/// \throws engine::NumericalError if a vertex coincides with the centre.
[[nodiscard]] std::vector<double> radial_projection(std::span<const double> vertices,
                                                    const std::array<double, 3>& centre);

/// What repair_flips did.
struct FlipRepair {
    int64_t flips_before = 0;
    int64_t flips_after = 0;
    int32_t rounds = 0;          ///< region growths used
    int64_t moved_vertices = 0;  ///< vertices of the last region
};

/// Untangles the triangles with det[u_a, u_b, u_c] ≤ 0 of the map `sphere` (#V×3, in place):
/// in round r the vertices within r + 1 rings of a flipped triangle are relaxed (Gauss–Seidel,
/// u_v ← normalize(Σ neighbours)) with the rest fixed, until no flip is left or `max_rounds`
/// is reached. Why: the voxel-face surface of a star-shaped object has faces parallel to the
/// axes, and where the smooth surface is oblique to the ray (the flanks of a bump) a face's
/// plane can pass on the wrong side of the centre: radial flips although the centre is in the
/// digital kernel. Deterministic.
[[nodiscard]] FlipRepair repair_flips(std::span<const int32_t> triangles,
                                      std::vector<double>& sphere, int32_t max_rounds = 20);

/// `n` near-uniform unit vectors (spherical Fibonacci lattice: z_i = 1 − (2i+1)/n, longitude
/// advancing by the golden angle; every point represents the area 4π/n): #n×3.
[[nodiscard]] std::vector<double> fibonacci_sphere(int32_t n);

/// Samples of the coordinate functions on the sphere.
struct SphereSamples {
    std::vector<double> points;  ///< #P×3 unit vectors
    std::vector<double> values;  ///< #P×3 surface points
    int64_t interpolated = 0;    ///< of which interpolated at grid directions
    int64_t brute_force = 0;     ///< grid directions whose triangle walk fell back to a scan
};

/// The coordinate functions of the map `sphere` (#V×3 unit vectors, flip-free, of `vertices`
/// #V×3 with `triangles` #F×3, outward) at the unit vectors `directions` (#P×3): each direction
/// is located in its spherical triangle (a walk across triangle edges from a coarse lookup) and
/// the surface point with the same gnomonic barycentric coordinates is returned. For a radial
/// map this is linear interpolation on the flat face along the viewing ray's triangle.
/// \throws engine::InvalidInput on size mismatches, engine::NumericalError if a direction lies
/// in no triangle (the map is not a bijection).
[[nodiscard]] SphereSamples interpolate_on_sphere(std::span<const double> vertices,
                                                  std::span<const int32_t> triangles,
                                                  std::span<const double> sphere,
                                                  std::span<const double> directions);

/// Where the SH fit of the star-shaped path samples the coordinate functions.
enum class Resample {
    none,    ///< at the vertices' sphere positions only (as the other methods)
    sparse,  ///< the vertices plus grid directions in triangles larger than a grid cell (4π/n)
    sphere,  ///< grid directions only (the whole sphere, uniform weight)
};
[[nodiscard]] std::optional<Resample> resample_from_string(const std::string& name);

/// The fit samples for `mode` with a Fibonacci grid of `grid_points` directions.
[[nodiscard]] SphereSamples starshaped_fit_samples(std::span<const double> vertices,
                                                   std::span<const int32_t> triangles,
                                                   std::span<const double> sphere, Resample mode,
                                                   int32_t grid_points);

}  // namespace voxsphere::stages
