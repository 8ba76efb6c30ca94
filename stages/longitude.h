#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "engine/mesh.h"
#include "engine/object_record.h"
#include "stages/harmonic.h"

namespace voxsphere::stages {

struct LongitudeResult {
    std::vector<double> phi;         ///< #V in [0, 2π); 0 at the poles (undefined there)
    std::vector<int32_t> date_line;  ///< d1 = north, ..., dm = south, θ increasing
    engine::SolveReport report;
};

/// Discrete harmonic longitude with the 2π jump across the date line (thesis §2.2.2,
/// Brechbühler et al. 1995). `graph` must have neighbours in counter-clockwise order seen from
/// outside (west/east neighbours of the date line come from that orientation).
/// \param theta the latitude of solve_latitude.
/// \throws engine::NumericalError if no θ-increasing date line exists.
/// With `weights` (aligned with graph.neighbors, Paper III) φ is the convex-combination
/// solution (solve_convex_system); the 2π jump enters each row with that row's weight.
[[nodiscard]] LongitudeResult solve_longitude(const engine::Adjacency& graph,
                                              std::span<const double> theta, int32_t north,
                                              int32_t south, const HarmonicOptions& options = {},
                                              std::span<const double> weights = {});

/// Unit vectors from spherical coordinates: (sin θ cos φ, sin θ sin φ, cos θ), #V×3.
[[nodiscard]] std::vector<double> spherical_to_cartesian(std::span<const double> theta,
                                                         std::span<const double> phi);

}  // namespace voxsphere::stages
