#pragma once
/// Paper II (thesis §3.2): dense clusters of the initial map, detected from the geodesic edge
/// lengths a uniform distribution of the vertices would give, and resolved by the bijections
/// T_v(x) = (x − v)/‖x − v‖ of the sphere.
#include <cstdint>
#include <span>
#include <vector>

#include "engine/mesh.h"
#include "engine/object_record.h"

namespace voxsphere::stages {

/// d_u: the expected geodesic distance from a vertex to its nearest neighbour when V points are
/// independent and uniform on S². A cap of angular radius r holds the fraction (1 − cos r)/2 of
/// the sphere, so P(nearest > r) = ((1 + cos r)/2)^(V−1) = cos^(2(V−1))(r/2) and
/// E = ∫₀^π cos^(2n)(r/2) dr = 2∫₀^{π/2} cos^(2n)s ds = √π·Γ(n+½)/Γ(n+1), n = V − 1 (Wallis;
/// ≈ √(π/n)). \throws engine::InvalidInput for V < 2.
[[nodiscard]] double uniform_edge_length(int64_t vertices);

/// The nearest-neighbour distance that a vertex of a uniform distribution undercuts with
/// probability p: P(nearest ≤ r) = 1 − cos^(2n)(r/2) = p  ⇒  r = 2·arccos((1 − p)^(1/(2n))).
/// An edge shorter than this is a sign of clustering at confidence 1 − p (d_u itself is
/// undercut by ~30% of a harmonic map's edges even on a ball, README).
[[nodiscard]] double cluster_edge_length(int64_t vertices, double probability);

struct ClusterOptions {
    double probability = 0.01;  ///< p of cluster_edge_length: edges shorter are cluster edges
    int32_t min_size = 4;       ///< smaller groups of cluster vertices are left alone
    int32_t max_rounds = 100;   ///< detect → resolve rounds (a resolved cluster may reveal another)
    /// The cap holding a cluster is mapped to at most fair_share × the area its vertices would
    /// cover if uniform (4π·n_c/V): bounds the distortion T_v brings to the rest of the map.
    double fair_share = 1.0;
    /// Stopping rule: rounds stop once the best min area ratio of the map rose by less than
    /// this factor per round (or no cluster is left, or max_rounds) …
    double min_gain = 1.1;
    int32_t patience = 3;  ///< … in this many consecutive rounds
};

/// Cluster vertices (endpoints of edges shorter than `edge_length` on the sphere) grouped into
/// maximal edge-connected sets. \returns #V labels (−1: not in a cluster of ≥ min_size) and the
/// sizes, largest first (label k has size sizes[k]).
struct Clusters {
    std::vector<int32_t> label;
    std::vector<int32_t> sizes;
};
[[nodiscard]] Clusters detect_clusters(const engine::Adjacency& graph,
                                       std::span<const double> sphere, double edge_length,
                                       int32_t min_size);

/// T_v applied to every point: u ← (u − v)/‖u − v‖ (#V×3 unit vectors), ‖v‖ < 1.
void transform_sphere(std::span<double> sphere, const double v[3]);

/// Paper II on a map (#V×3 unit vectors, modified in place): rounds of detection (re-detected
/// each round, so the dense core left inside a resolved cluster is the next round's cluster)
/// and one T_v per cluster, clusters taken in order of their smallest area ratio (the global
/// minimum first). v = a·d with d the cluster's mean direction or the centroid of its smallest
/// triangle (whichever raises the cluster's smallest ratio more) and a chosen from d_u and the
/// cluster's density, kept inside the kernel of the map's polyhedron along d (clusters.cpp); a
/// transform that creates flips or does not raise the cluster's smallest ratio is retried with
/// a smaller |v| and else rejected, so an embedding stays an embedding. Rounds stop when no
/// cluster is left, no transform is accepted, `patience` rounds in a row raised the best min
/// ratio by less than `min_gain`, or after max_rounds; the map of the best min ratio after a
/// round is returned. \param graph the surface's edge graph, \param vertices #V×3 and
/// \param triangles #F×3 of the surface (for the area ratios).
[[nodiscard]] engine::ClusterReport resolve_clusters(const engine::Adjacency& graph,
                                                     std::span<const double> vertices,
                                                     std::span<const int32_t> triangles,
                                                     std::vector<double>& sphere,
                                                     const ClusterOptions& options = {});

}  // namespace voxsphere::stages
