#pragma once
/// Local re-embedding of the tangled regions of a sphere map (the optimizer's untangling phase,
/// stages/optimize): each connected set of flipped triangles (det[u_a,u_b,u_c] ≤ 0) is grown into
/// a disk patch whose boundary, projected gnomonically onto the tangent plane at the mean
/// direction of the boundary, is a strictly convex polygon; the patch interior is replaced by a
/// convex-combination (Tutte / Floater) embedding with that boundary fixed and projected back.
/// Tutte (1963) and Floater (2003): with a strictly convex boundary and positive weights the
/// planar embedding is one-to-one, so every patch triangle has positive orientation in the plane;
/// the gnomonic projection maps the plane's straight edges to great-circle arcs and keeps the sign
/// of det (det[c + p_a, c + p_b, c + p_c] is twice the planar signed area), so the patch is
/// flip-free on the sphere. Vertices outside the patches do not move.
///
/// Growth: the fans of reflex (or flat) boundary vertices and of pinched boundary vertices join
/// the patch; holes (parts of the complement other than the largest) are filled; a patch larger
/// than a hemisphere (a boundary vertex within `min_boundary_dot` of the tangent plane, or more
/// than half of the triangles) is given up. Each accepted patch is verified (every patch triangle
/// with det > 0 after, the patch's signed spherical area unchanged, so the map's degree is kept).
/// Sequential in a fixed order: deterministic, no shared state (parallel-safe across objects).
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

/// Weights of the convex combination: uniform (Tutte), Floater's mean-value weights of the
/// surface (the triangles' angles on `vertices`), both positive, or layout: the mean-value
/// coordinates of each interior vertex's own (gnomonic) position in the map among its
/// neighbours' (positive where the vertex lies inside its ring's kernel; vertices that do not,
/// the tangle itself, take the surface's mean-value weights). Layout reproduces the map where it
/// is an embedding (linear precision of Floater's coordinates), so a patch keeps the area
/// distribution it had apart from the tangle (the initial maps' resolved clusters stay so).
enum class ReembedWeights { uniform, mean_value, layout };

[[nodiscard]] const char* to_string(ReembedWeights weights);
/// Name ↔ enum; false for an unknown name.
bool reembed_weights_from_string(const char* name, ReembedWeights& out);

struct ReembedOptions {
    ReembedWeights weights = ReembedWeights::mean_value;
    /// Growth steps per region before it is given up.
    int32_t max_growth_steps = 200;
    /// Give up when a boundary vertex u has u·c below this (c the patch's mean boundary
    /// direction): the patch reaches past (nearly) a hemisphere and the gnomonic projection fails.
    double min_boundary_dot = 0.1;
    /// Also try the embedding when the boundary has reflex corners (no guarantee; the check
    /// after the solve decides), each time the patch has grown by a quarter.
    bool try_nonconvex = true;
};

struct ReembedReport {
    int64_t flips_before = 0;
    int64_t flips_after = 0;
    int32_t regions = 0;            ///< connected sets of flipped triangles found
    int32_t patches = 0;            ///< patches re-embedded
    int32_t given_up = 0;           ///< regions whose growth failed
    int64_t moved_vertices = 0;     ///< interior vertices of the re-embedded patches
    int64_t patch_triangles = 0;    ///< triangles of the re-embedded patches
};

/// Re-embeds the tangled regions of `sphere` (#V×3 unit vectors, a map of the closed genus-0
/// manifold `triangles` #F×3 with outward orientation) in place. `vertices` (#V×3, the surface)
/// gives the mean-value weights. A region that cannot be grown into a convex patch is left as
/// it is (the report counts it): the result never has more flipped triangles than the input.
ReembedReport reembed_tangled_regions(std::span<const double> vertices,
                                      std::span<const int32_t> triangles,
                                      std::vector<double>& sphere, const ReembedOptions& options);

}  // namespace voxsphere::stages
