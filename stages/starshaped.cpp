#include "stages/starshaped.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/vec3.h"
#include "stages/metrics.h"

namespace voxsphere::stages {

namespace {

double det3(const double* a, const double* b, const double* c) {
    return a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
           a[2] * (b[0] * c[1] - b[1] * c[0]);
}

/// Cells of a G³ grid over [−1, 1]³ holding one triangle each, to start the walks nearby.
constexpr int32_t kLookup = 48;

int32_t lookup_cell(const double* u) {
    int32_t c[3];
    for (int a = 0; a < 3; ++a)
        c[a] = std::clamp(static_cast<int32_t>((u[a] + 1.0) * 0.5 * kLookup), 0, kLookup - 1);
    return c[0] + kLookup * (c[1] + kLookup * c[2]);
}

/// Point location on a flip-free spherical triangulation.
class Locator {
public:
    Locator(std::span<const int32_t> triangles, std::span<const double> sphere)
        : tri_(triangles),
          u_(sphere),
          across_(engine::triangle_adjacency(triangles, static_cast<int32_t>(sphere.size() / 3))
                      .across) {
        const auto nf = static_cast<int32_t>(triangles.size() / 3);
        cells_.assign(static_cast<size_t>(kLookup) * kLookup * kLookup, -1);
        for (int32_t t = 0; t < nf; ++t) {
            double m[3];
            for (int a = 0; a < 3; ++a)
                m[a] = u_[3 * tri_[3 * t] + a] + u_[3 * tri_[3 * t + 1] + a] +
                       u_[3 * tri_[3 * t + 2] + a];
            const double len = std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
            if (len == 0.0) continue;
            for (double& x : m) x /= len;
            cells_[lookup_cell(m)] = t;
        }
    }

    /// The triangle containing g (all three edge determinants ≥ 0), brute force if the walk
    /// does not arrive; −1 if none contains it.
    int32_t locate(const double* g, bool& brute_force) {
        brute_force = false;
        int32_t t = start(g);
        const auto nf = static_cast<int64_t>(tri_.size() / 3);
        const int64_t max_steps = 64 + 8 * static_cast<int64_t>(std::sqrt(static_cast<double>(nf)));
        for (int64_t step = 0; t >= 0 && step < max_steps; ++step) {
            // Stochastic visibility walk: the edge to test first rotates, so the walk cannot
            // cycle on a non-Delaunay triangulation.
            state_ = state_ * 6364136223846793005ULL + 1442695040888963407ULL;
            const int first = static_cast<int>((state_ >> 33) % 3);
            int next = -1;
            for (int q = 0; q < 3 && next < 0; ++q) {
                const int e = (first + q) % 3;
                if (det3(vertex(t, e), vertex(t, (e + 1) % 3), g) < 0.0) next = e;
            }
            if (next < 0) return t;
            t = across_[3 * t + next];
        }
        brute_force = true;
        for (int32_t s = 0; s < nf; ++s)
            if (contains(s, g)) return s;
        return -1;
    }

    [[nodiscard]] const double* vertex(int32_t t, int e) const {
        return &u_[3 * static_cast<size_t>(tri_[3 * t + e])];
    }

private:
    [[nodiscard]] bool contains(int32_t t, const double* g) const {
        const double* a = vertex(t, 0);
        const double* b = vertex(t, 1);
        const double* c = vertex(t, 2);
        return det3(a, b, g) >= 0.0 && det3(b, c, g) >= 0.0 && det3(c, a, g) >= 0.0 &&
               g[0] * (a[0] + b[0] + c[0]) + g[1] * (a[1] + b[1] + c[1]) +
                       g[2] * (a[2] + b[2] + c[2]) >
                   0.0;
    }

    int32_t start(const double* g) const {
        const int32_t cell = lookup_cell(g);
        if (cells_[cell] >= 0) return cells_[cell];
        int32_t c[3] = {cell % kLookup, (cell / kLookup) % kLookup, cell / (kLookup * kLookup)};
        for (int32_t radius = 1; radius < kLookup; ++radius)
            for (int32_t dz = -radius; dz <= radius; ++dz)
                for (int32_t dy = -radius; dy <= radius; ++dy)
                    for (int32_t dx = -radius; dx <= radius; ++dx) {
                        const int32_t x = c[0] + dx, y = c[1] + dy, z = c[2] + dz;
                        if (x < 0 || y < 0 || z < 0 || x >= kLookup || y >= kLookup || z >= kLookup)
                            continue;
                        const int32_t t = cells_[x + kLookup * (y + kLookup * z)];
                        if (t >= 0) return t;
                    }
        return tri_.empty() ? -1 : 0;
    }

    std::span<const int32_t> tri_;
    std::span<const double> u_;
    std::vector<int32_t> across_;  ///< #F×3, the triangle across edge e (v_e → v_e+1)
    std::vector<int32_t> cells_;
    uint64_t state_ = 0x853c49e6748fea9bULL;
};

/// Appends the interpolated sample at g located in triangle t.
void append_sample(const Locator& locator, std::span<const int32_t> triangles,
                   std::span<const double> vertices, int32_t t, const double* g,
                   SphereSamples& out) {
    const double* a = locator.vertex(t, 0);
    const double* b = locator.vertex(t, 1);
    const double* c = locator.vertex(t, 2);
    // g ∝ α a + β b + γ c (gnomonic barycentric coordinates)
    double w[3] = {det3(g, b, c), det3(a, g, c), det3(a, b, g)};
    const double sum = w[0] + w[1] + w[2];
    for (double& x : w) x /= sum;
    double value[3] = {0.0, 0.0, 0.0};
    for (int e = 0; e < 3; ++e) {
        const double* v = &vertices[3 * static_cast<size_t>(triangles[3 * t + e])];
        for (int k = 0; k < 3; ++k) value[k] += w[e] * v[k];
    }
    out.points.insert(out.points.end(), g, g + 3);
    out.values.insert(out.values.end(), value, value + 3);
    ++out.interpolated;
}

void check_sizes(std::span<const double> vertices, std::span<const int32_t> triangles,
                 std::span<const double> sphere) {
    if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0 || sphere.size() != vertices.size())
        throw engine::InvalidInput("interpolate_on_sphere: sizes disagree (vertices " +
                                   std::to_string(vertices.size()) + ", sphere " +
                                   std::to_string(sphere.size()) + ", triangles " +
                                   std::to_string(triangles.size()) + ")");
}

[[noreturn]] void no_triangle() {
    throw engine::NumericalError(
        "interpolation: a grid direction lies in no spherical triangle (the map is not a "
        "bijection)");
}

}  // namespace

std::vector<double> radial_projection(std::span<const double> vertices,
                                      const std::array<double, 3>& centre) {
    std::vector<double> u(vertices.size());
    for (size_t i = 0; i + 2 < vertices.size(); i += 3) {
        const double d[3] = {vertices[i] - centre[0], vertices[i + 1] - centre[1],
                             vertices[i + 2] - centre[2]};
        const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (!(len > 0.0))
            throw engine::NumericalError("radial projection: vertex " + std::to_string(i / 3) +
                                         " coincides with the centre");
        for (int a = 0; a < 3; ++a) u[i + a] = d[a] / len;
    }
    return u;
}

namespace {

std::vector<uint8_t> flipped(std::span<const int32_t> triangles, const std::vector<double>& u,
                             int64_t& count) {
    const size_t nf = triangles.size() / 3;
    std::vector<uint8_t> out(nf, 0);
    count = 0;
    for (size_t t = 0; t < nf; ++t) {
        const double* a = &u[3 * static_cast<size_t>(triangles[3 * t])];
        const double* b = &u[3 * static_cast<size_t>(triangles[3 * t + 1])];
        const double* c = &u[3 * static_cast<size_t>(triangles[3 * t + 2])];
        if (!(engine::orientation(engine::load(a), engine::load(b), engine::load(c)) > 0.0))
            out[t] = 1, ++count;
    }
    return out;
}

}  // namespace

FlipRepair repair_flips(std::span<const int32_t> triangles, std::vector<double>& sphere,
                        int32_t max_rounds) {
    FlipRepair report;
    auto bad = flipped(triangles, sphere, report.flips_before);
    report.flips_after = report.flips_before;
    if (report.flips_before == 0) return report;
    const auto nv = static_cast<int32_t>(sphere.size() / 3);
    const engine::Adjacency graph = engine::adjacency_from_triangles(triangles, nv);
    std::vector<int32_t> depth(static_cast<size_t>(nv));
    for (int32_t round = 0; round < max_rounds && report.flips_after > 0; ++round) {
        report.rounds = round + 1;
        // region: BFS of depth round + 1 from the vertices of flipped triangles
        std::fill(depth.begin(), depth.end(), -1);
        std::vector<int32_t> region;
        for (size_t t = 0; t < bad.size(); ++t)
            if (bad[t] != 0)
                for (int e = 0; e < 3; ++e) {
                    const int32_t v = triangles[3 * t + e];
                    if (depth[v] < 0) depth[v] = 0, region.push_back(v);
                }
        for (size_t head = 0; head < region.size(); ++head) {
            const int32_t v = region[head];
            if (depth[v] > round) continue;
            for (int32_t w : graph.of(v))
                if (depth[w] < 0) depth[w] = depth[v] + 1, region.push_back(w);
        }
        // the outermost ring stays fixed: it frames the relaxed region
        std::erase_if(region, [&](int32_t v) { return depth[v] > round; });
        std::sort(region.begin(), region.end());
        report.moved_vertices = static_cast<int64_t>(region.size());
        for (int sweep = 0; sweep < 200; ++sweep)
            for (int32_t v : region) {
                double m[3] = {0.0, 0.0, 0.0};
                for (int32_t w : graph.of(v))
                    for (int a = 0; a < 3; ++a) m[a] += sphere[3 * static_cast<size_t>(w) + a];
                const double len = std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
                if (len == 0.0) continue;
                for (int a = 0; a < 3; ++a) sphere[3 * static_cast<size_t>(v) + a] = m[a] / len;
            }
        bad = flipped(triangles, sphere, report.flips_after);
    }
    return report;
}

std::vector<double> fibonacci_sphere(int32_t n) {
    if (n < 1) throw engine::InvalidInput("fibonacci_sphere: n must be >= 1");
    std::vector<double> p(3 * static_cast<size_t>(n));
    const double golden = M_PI * (3.0 - std::sqrt(5.0));
    for (int32_t i = 0; i < n; ++i) {
        const double z = 1.0 - (2.0 * i + 1.0) / n;
        const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
        const double phi = golden * i;
        p[3 * i] = r * std::cos(phi);
        p[3 * i + 1] = r * std::sin(phi);
        p[3 * i + 2] = z;
    }
    return p;
}

SphereSamples interpolate_on_sphere(std::span<const double> vertices,
                                    std::span<const int32_t> triangles,
                                    std::span<const double> sphere,
                                    std::span<const double> directions) {
    check_sizes(vertices, triangles, sphere);
    Locator locator(triangles, sphere);
    SphereSamples out;
    out.points.reserve(directions.size());
    out.values.reserve(directions.size());
    for (size_t p = 0; p + 2 < directions.size(); p += 3) {
        bool brute = false;
        const int32_t t = locator.locate(&directions[p], brute);
        out.brute_force += brute ? 1 : 0;
        if (t < 0) no_triangle();
        append_sample(locator, triangles, vertices, t, &directions[p], out);
    }
    return out;
}

std::optional<Resample> resample_from_string(const std::string& name) {
    if (name == "none") return Resample::none;
    if (name == "sparse") return Resample::sparse;
    if (name == "sphere") return Resample::sphere;
    return std::nullopt;
}

SphereSamples starshaped_fit_samples(std::span<const double> vertices,
                                     std::span<const int32_t> triangles,
                                     std::span<const double> sphere, Resample mode,
                                     int32_t grid_points) {
    check_sizes(vertices, triangles, sphere);
    if (mode == Resample::sphere)
        return interpolate_on_sphere(vertices, triangles, sphere, fibonacci_sphere(grid_points));
    SphereSamples out;
    out.points.assign(sphere.begin(), sphere.end());
    out.values.assign(vertices.begin(), vertices.end());
    if (mode == Resample::none) return out;
    // sparse: grid directions where the map is coarser than the grid
    const auto grid = fibonacci_sphere(grid_points);
    const double cell = 4.0 * M_PI / grid_points;
    Locator locator(triangles, sphere);
    for (size_t p = 0; p < grid.size(); p += 3) {
        bool brute = false;
        const int32_t t = locator.locate(&grid[p], brute);
        out.brute_force += brute ? 1 : 0;
        if (t < 0) no_triangle();
        if (spherical_triangle_area(locator.vertex(t, 0), locator.vertex(t, 1),
                                    locator.vertex(t, 2)) > cell)
            append_sample(locator, triangles, vertices, t, &grid[p], out);
    }
    return out;
}

}  // namespace voxsphere::stages
