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
                                                   std::span<const double> sphere,
                                                   Resample mode, int32_t grid_points);

}  // namespace voxsphere::stages
