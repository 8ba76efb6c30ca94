#include "stages/latitude.h"

#include <algorithm>
#include <array>
#include <numbers>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {

LatitudeResult solve_latitude(const engine::Adjacency& graph, int32_t north, int32_t south,
                              const HarmonicOptions& options, std::span<const double> weights) {
    const int32_t n = graph.vertex_count();
    if (north < 0 || north >= n || south < 0 || south >= n)
        throw engine::InvalidInput("latitude: pole " + std::to_string(north) + " or " +
                                   std::to_string(south) + " out of range for " +
                                   std::to_string(n) + " vertices");
    if (north == south)
        throw engine::InvalidInput("latitude: north and south are the same vertex " +
                                   std::to_string(north));
    const std::array<int32_t, 2> fixed{north, south};
    const std::array<double, 2> values{0.0, std::numbers::pi};
    LatitudeResult result;
    result.theta = weights.empty()
                       ? solve_harmonic(graph, fixed, values, options, &result.report)
                       : solve_convex_system(graph, weights, fixed, values, {}, {}, options,
                                             &result.report);
    // The maximum principle puts θ in [0, π]; clip the rounding.
    for (double& t : result.theta) t = std::clamp(t, 0.0, std::numbers::pi);
    return result;
}

}  // namespace voxsphere::stages
