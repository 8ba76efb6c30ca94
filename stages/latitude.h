#pragma once
#include <cstdint>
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
/// \throws engine::InvalidInput if north == south or out of range.
[[nodiscard]] LatitudeResult solve_latitude(const engine::Adjacency& graph, int32_t north,
                                            int32_t south, const HarmonicOptions& options = {});

}  // namespace voxsphere::stages
