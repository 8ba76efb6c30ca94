#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "engine/mesh.h"
#include "engine/object_record.h"
#include "stages/harmonic.h"

namespace voxsphere::stages {

struct LatitudeResult {
    std::vector<double> theta;  ///< #V, θ(north) = 0, θ(south) = π
    engine::SolveReport report;
};

/// Discrete harmonic latitude (thesis §2.2.2): θ(n)=0, θ(s)=π, θ(v) = mean over neighbours.
/// With `weights` (aligned with graph.neighbors, Paper III) θ(v) is the convex combination
/// Σ λ_vu θ(u) instead (solve_convex_system).
/// \throws engine::InvalidInput if north == south or out of range.
[[nodiscard]] LatitudeResult solve_latitude(const engine::Adjacency& graph, int32_t north,
                                            int32_t south, const HarmonicOptions& options = {},
                                            std::span<const double> weights = {});

}  // namespace voxsphere::stages
