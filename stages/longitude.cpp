#include "stages/longitude.h"

#include <array>
#include <cmath>
#include <numbers>
#include <string>

#include "engine/errors.h"

namespace voxsphere::stages {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Greedy date line: from each d_i step to the neighbour with the largest θ. Such a path has no
// chords (a chord would have been the larger step), and it exists for a harmonic θ because a
// free vertex always has a neighbour with larger θ.
std::vector<int32_t> date_line(const engine::Adjacency& graph, std::span<const double> theta,
                               int32_t north, int32_t south) {
    const int32_t n = graph.vertex_count();
    std::vector<int32_t> line{north};
    int32_t current = north;
    while (current != south) {
        int32_t best = -1;
        for (const int32_t u : graph.of(current))
            if (best < 0 || theta[u] > theta[best]) best = u;
        if (best < 0 || !(theta[best] > theta[current])) {
            throw engine::NumericalError(
                "longitude: no θ-increasing date line, stuck at vertex " +
                std::to_string(current) + " (θ = " + std::to_string(theta[current]) + ")");
        }
        current = best;
        line.push_back(current);
        if (static_cast<int32_t>(line.size()) > n)
            throw engine::NumericalError("longitude: date line does not reach the south pole");
    }
    return line;
}

// w_uv: the weight at v's entry in u's neighbour list.
double weight_of(const engine::Adjacency& graph, std::span<const double> weights, int32_t u,
                 int32_t v) {
    for (int32_t k = graph.offsets[u]; k < graph.offsets[u + 1]; ++k)
        if (graph.neighbors[k] == v) return weights[k];
    throw engine::InvalidInput("longitude: graph is not symmetric at vertex " + std::to_string(u));
}

}  // namespace

LongitudeResult solve_longitude(const engine::Adjacency& graph, std::span<const double> theta,
                                int32_t north, int32_t south, const HarmonicOptions& options,
                                std::span<const double> weights) {
    const int32_t n = graph.vertex_count();
    if (theta.size() != static_cast<size_t>(n))
        throw engine::InvalidInput("longitude: θ has " + std::to_string(theta.size()) +
                                   " values for " + std::to_string(n) + " vertices");
    if (north < 0 || north >= n || south < 0 || south >= n || north == south)
        throw engine::InvalidInput("longitude: invalid poles " + std::to_string(north) + ", " +
                                   std::to_string(south));
    if (!weights.empty() && weights.size() != graph.neighbors.size())
        throw engine::InvalidInput("longitude: " + std::to_string(weights.size()) +
                                   " weights for " + std::to_string(graph.neighbors.size()) +
                                   " adjacency entries");
    LongitudeResult result;
    result.date_line = date_line(graph, theta, north, south);
    const auto& line = result.date_line;
    const auto m = static_cast<int32_t>(line.size());
    if (m < 3)
        throw engine::InvalidInput("longitude: north " + std::to_string(north) + " and south " +
                                   std::to_string(south) + " are adjacent, no date line");

    std::vector<int32_t> position(static_cast<size_t>(n), -1);
    for (int32_t i = 0; i < m; ++i) position[line[i]] = i;
    std::vector<uint8_t> removed(static_cast<size_t>(n), 0);
    removed[north] = 1;
    removed[south] = 1;

    // Thesis §2.2.2 with the knowns on the right-hand side: an edge from a date-line vertex d to
    // one of its east neighbours u crosses the cut, φ(u) + 2π is what d sees and φ(d) − 2π what
    // u sees. West neighbours are met walking counter-clockwise (around the outward normal) in
    // the ring of d_i from d_{i−1} to d_{i+1}; with φ increasing eastward this makes
    // (sin θ cos φ, sin θ sin φ, cos θ) orientation-preserving.
    std::vector<double> rhs(static_cast<size_t>(n), 0.0);
    for (int32_t i = 1; i + 1 < m; ++i) {
        const int32_t d = line[i];
        const auto ring = graph.of(d);
        const auto deg = static_cast<int32_t>(ring.size());
        int32_t from = -1;
        int32_t to = -1;
        for (int32_t k = 0; k < deg; ++k) {
            if (ring[k] == line[i - 1]) from = k;
            if (ring[k] == line[i + 1]) to = k;
        }
        if (from < 0 || to < 0)
            throw engine::InvalidInput("longitude: graph is not symmetric at vertex " +
                                       std::to_string(d));
        // East: from d_{i+1} on, counter-clockwise, back to d_{i−1}. Row d sees φ(u) + 2π with
        // weight w_du, row u sees φ(d) − 2π with weight w_ud (1 without weights).
        for (int32_t k = (to + 1) % deg; k != from; k = (k + 1) % deg) {
            const int32_t u = ring[k];
            if (position[u] >= 0) continue;
            rhs[d] += kTwoPi * (weights.empty() ? 1.0 : weights[graph.offsets[d] + k]);
            rhs[u] -= kTwoPi * (weights.empty() ? 1.0 : weight_of(graph, weights, u, d));
        }
    }
    const std::array<int32_t, 1> fixed{line[1]};
    const std::array<double, 1> values{0.0};
    result.phi =
        weights.empty()
            ? solve_laplace_system(graph, fixed, values, removed, rhs, options, &result.report)
            : solve_convex_system(graph, weights, fixed, values, removed, rhs, options,
                                  &result.report);
    for (double& p : result.phi) {
        p = std::fmod(p, kTwoPi);
        if (p < 0.0) p += kTwoPi;
        if (p >= kTwoPi) p = 0.0;
    }
    result.phi[north] = 0.0;
    result.phi[south] = 0.0;
    return result;
}

std::vector<double> spherical_to_cartesian(std::span<const double> theta,
                                           std::span<const double> phi) {
    if (theta.size() != phi.size())
        throw engine::InvalidInput("spherical_to_cartesian: " + std::to_string(theta.size()) +
                                   " latitudes but " + std::to_string(phi.size()) +
                                   " longitudes");
    std::vector<double> u(theta.size() * 3);
    for (size_t i = 0; i < theta.size(); ++i) {
        const double st = std::sin(theta[i]);
        u[3 * i + 0] = st * std::cos(phi[i]);
        u[3 * i + 1] = st * std::sin(phi[i]);
        u[3 * i + 2] = std::cos(theta[i]);
    }
    return u;
}

}  // namespace voxsphere::stages
