#pragma once
/// Paper III (thesis §3.3): cluster regions pre-detected on the surface graph, and
/// convex-combination weights there that keep the initial map from collapsing them. Ours where
/// the thesis is silent: a cheap test that keeps dead ends which a harmonic map does not shrink
/// out of the regions (ConvexOptions::min_decades), and helpers with which the pipeline softens
/// the weights of regions that leave flips or a smaller min area ratio than the harmonic map
/// (regions_on_flips, regions_below, soften_region; config convex.backoff_rounds), and the
/// re-embedding of the flips a weighted map leaves (reembed_flips).
#include <cstdint>
#include <span>
#include <vector>

#include "engine/mesh.h"
#include "engine/object_record.h"

namespace voxsphere::stages {

struct ConvexOptions {
    /// Dead-end branches of fewer distance layers are left harmonic (each layer of a tube shrinks
    /// a harmonic map by ~(2 − √3) ≈ 0.27, Fig. 3.4: 3 layers already lose a factor 50).
    int32_t min_depth = 3;
    /// η: weight of a neighbour in the same distance layer inside a region (across layers: 1).
    double lateral_weight = 0.3;
    /// β: weight of a neighbour in the ring nearer the tip (the ring nearer the root: 1). With
    /// β ≪ 1 each ring nearly copies its rootward neighbours, so a ring's image shrinks by
    /// ~cos(angular offset) per ring instead of the harmonic (2 − √3)-like factor.
    double tipward_weight = 0.3;
    /// The local search for rotational symmetry (Fig. 3.6) that extends each region along its
    /// axis; off: the pre-detected branches alone.
    bool symmetry = true;
    /// The cheap cluster test: a branch is a region only if its predicted length shrink
    /// exp(−Σ 2π/m_k) (m_k: vertices of its distance-layer components, convex.cpp) is at least
    /// this many decades; 0 keeps every branch (Paper IV's pre-detection).
    double min_decades = 0.0;
};

/// Regions and weights. `weights` is aligned with graph.neighbors (w_vu at the entry of u in
/// v's list); `region` is #V (−1 outside); `sizes` per region; `branches` are the pre-detected
/// regions' sizes (before the symmetry search).
struct ConvexWeights {
    std::vector<double> weights;
    std::vector<int32_t> region;
    std::vector<int32_t> sizes;
    std::vector<int32_t> branches;
    std::vector<int32_t> branch;  ///< #V: the pre-detected branch of each vertex (−1 outside)
    /// Per pre-detected branch (aligned with `branches`): its predicted shrink in decades;
    /// branches below ConvexOptions::min_decades are not regions (and not in `branch`).
    std::vector<double> branch_decades;
};

/// The regions (ConvexWeights::region) with a corner of a flipped triangle of `sphere`
/// (#V×3; det ≤ 0 as in count_flips), ascending.
[[nodiscard]] std::vector<int32_t> regions_on_flips(const ConvexWeights& weights,
                                                    std::span<const int32_t> triangles,
                                                    std::span<const double> sphere);

/// The regions with a corner of a triangle whose area ratio r_t = (E_t/4π)/(A_t/A) on `sphere`
/// is below `ratio` (`vertices`: the surface, #V×3), ascending.
[[nodiscard]] std::vector<int32_t> regions_below(const ConvexWeights& weights,
                                                 std::span<const double> vertices,
                                                 std::span<const int32_t> triangles,
                                                 std::span<const double> sphere, double ratio);

/// Weights of `region` moved towards uniform: w ← 1 + t·(w − 1) for t in [0, 1] (t = 0: the
/// region is harmonic again). Rows stay convex combinations (positive weights).
void soften_region(const engine::Adjacency& graph, ConvexWeights& weights, int32_t region,
                   double t);

/// The flips a weighted (θ, φ) map leaves: triangles positively oriented in the (θ, φ) plane
/// whose geodesic triangle on the sphere is not (slivers wide in φ: the great-circle arc between
/// two corners leaves their band of latitude). Measured on the 10 of the 37 clustered objects of
/// ../shared/data whose harmonic map has flips: all 222 flipped triangles were of this kind.
/// Their regions are re-embedded (stages/untangle.h: a patch with a strictly convex gnomonic
/// boundary, the interior a convex combination with the map's own mean-value coordinates, so
/// the patch keeps its area distribution): flip-free on the sphere by Floater's theorem.
/// \returns the triangles of the re-embedded patches.
int64_t reembed_flips(std::span<const double> vertices, std::span<const int32_t> triangles,
                      std::vector<double>& sphere);

/// Pre-detection (thesis §3.3): graph distance to the south pole; the connected components of
/// each distance layer; a component whose layers upward never reach the north pole is a dead
/// end, where a harmonic function of the two poles is almost constant (its image a cluster).
/// Each maximal dead-end branch of ≥ min_depth layers is a region; the symmetry search then
/// walks the rings of graph distance from the branch's tip while they stay rotationally
/// symmetric about the axis (one connected ring whose south distances differ by ≤ 1) and adds
/// them (the rings beyond the branch only: rings nearer the tip than the branch reaches may
/// also pass outside it, where the branch is not a tube). Inside a region, weights follow the distance from the tip (Fig. 3.7): 1 to a neighbour
/// in the ring nearer the root, η in the same ring, β in the ring nearer the tip.
/// \throws engine::InvalidInput for poles out of range or equal.
[[nodiscard]] ConvexWeights convex_weights(const engine::Adjacency& graph, int32_t north,
                                           int32_t south, const ConvexOptions& options = {});

}  // namespace voxsphere::stages
