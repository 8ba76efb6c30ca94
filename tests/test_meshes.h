#pragma once
/// Procedural closed triangle meshes for tests and benchmarks: vertices #V×3, triangles #F×3,
/// outward and counter-clockwise seen from outside.
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <tuple>
#include <vector>

namespace voxsphere::test {

struct TriMesh {
    std::vector<double> vertices;    ///< #V×3
    std::vector<int32_t> triangles;  ///< #F×3, outward ccw

    [[nodiscard]] int32_t vertex_count() const {
        return static_cast<int32_t>(vertices.size() / 3);
    }
    [[nodiscard]] int32_t triangle_count() const {
        return static_cast<int32_t>(triangles.size() / 3);
    }
};

namespace detail {

/// Flips triangles whose normal points towards `centre` (only valid for star-shaped meshes
/// around the centre, used for the convex base solids).
inline void orient_outward(TriMesh& mesh, const std::array<double, 3>& centre) {
    const auto& v = mesh.vertices;
    for (int32_t t = 0; t < mesh.triangle_count(); ++t) {
        int32_t* tri = &mesh.triangles[3 * static_cast<size_t>(t)];
        double e1[3], e2[3], c[3];
        for (int k = 0; k < 3; ++k) {
            e1[k] = v[3 * tri[1] + k] - v[3 * tri[0] + k];
            e2[k] = v[3 * tri[2] + k] - v[3 * tri[0] + k];
            c[k] = (v[3 * tri[0] + k] + v[3 * tri[1] + k] + v[3 * tri[2] + k]) / 3.0 - centre[k];
        }
        const double nx = e1[1] * e2[2] - e1[2] * e2[1];
        const double ny = e1[2] * e2[0] - e1[0] * e2[2];
        const double nz = e1[0] * e2[1] - e1[1] * e2[0];
        if (nx * c[0] + ny * c[1] + nz * c[2] < 0.0) std::swap(tri[1], tri[2]);
    }
}

}  // namespace detail

/// Regular octahedron, vertices ±x, ±y, ±z (6 vertices, 8 triangles); vertex 4 = +z, 5 = −z.
inline TriMesh octahedron() {
    TriMesh m;
    m.vertices = {1, 0, 0, 0, 1, 0, -1, 0, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
    for (int32_t k = 0; k < 4; ++k) {
        const int32_t a = k;
        const int32_t b = (k + 1) % 4;
        m.triangles.insert(m.triangles.end(), {a, b, 4});
        m.triangles.insert(m.triangles.end(), {b, a, 5});
    }
    detail::orient_outward(m, {0, 0, 0});
    return m;
}

/// Icosahedron with vertex 0 at +z and vertex 11 at −z (12 vertices, 20 triangles).
inline TriMesh icosahedron() {
    TriMesh m;
    const double h = 1.0 / std::sqrt(5.0);
    const double r = 2.0 / std::sqrt(5.0);
    m.vertices = {0, 0, 1};
    for (int k = 0; k < 5; ++k) {
        const double a = 2.0 * std::numbers::pi * k / 5.0;
        m.vertices.insert(m.vertices.end(), {r * std::cos(a), r * std::sin(a), h});
    }
    for (int k = 0; k < 5; ++k) {
        const double a = 2.0 * std::numbers::pi * (k + 0.5) / 5.0;
        m.vertices.insert(m.vertices.end(), {r * std::cos(a), r * std::sin(a), -h});
    }
    m.vertices.insert(m.vertices.end(), {0, 0, -1});
    for (int32_t k = 0; k < 5; ++k) {
        const int32_t u0 = 1 + k, u1 = 1 + (k + 1) % 5;
        const int32_t l0 = 6 + k, l1 = 6 + (k + 1) % 5;
        m.triangles.insert(m.triangles.end(), {0, u0, u1});
        m.triangles.insert(m.triangles.end(), {u0, l0, u1});
        m.triangles.insert(m.triangles.end(), {u1, l0, l1});
        m.triangles.insert(m.triangles.end(), {11, l1, l0});
    }
    detail::orient_outward(m, {0, 0, 0});
    return m;
}

/// Geodesic sphere: every icosahedron face split into frequency² triangles, projected to the
/// unit sphere. #V = 10·frequency² + 2; vertex 0 is +z, vertex 11 is −z.
inline TriMesh geodesic_sphere(int32_t frequency) {
    const TriMesh base = icosahedron();
    const int32_t f = frequency;
    TriMesh m;
    m.vertices = base.vertices;
    std::map<std::tuple<int32_t, int32_t, int32_t>, int32_t> edge_points;
    auto add_point = [&](const double* a, const double* b, const double* c, int32_t i,
                         int32_t j) {
        const double wa = static_cast<double>(f - i - j) / f;
        const double wb = static_cast<double>(i) / f;
        const double wc = static_cast<double>(j) / f;
        for (int k = 0; k < 3; ++k) m.vertices.push_back(wa * a[k] + wb * b[k] + wc * c[k]);
        return static_cast<int32_t>(m.vertices.size() / 3 - 1);
    };
    // Point k of f steps from corner a towards corner b, shared by the two faces of the edge.
    auto edge_point = [&](int32_t a, int32_t b, int32_t k) -> int32_t {
        if (k == 0) return a;
        if (k == f) return b;
        if (a > b) {
            std::swap(a, b);
            k = f - k;
        }
        const auto key = std::make_tuple(a, b, k);
        const auto it = edge_points.find(key);
        if (it != edge_points.end()) return it->second;
        const double* pa = &base.vertices[3 * static_cast<size_t>(a)];
        const double* pb = &base.vertices[3 * static_cast<size_t>(b)];
        const int32_t id = add_point(pa, pb, pb, k, 0);
        edge_points.emplace(key, id);
        return id;
    };
    for (int32_t t = 0; t < base.triangle_count(); ++t) {
        const int32_t A = base.triangles[3 * t], B = base.triangles[3 * t + 1],
                      C = base.triangles[3 * t + 2];
        const double* pa = &base.vertices[3 * static_cast<size_t>(A)];
        const double* pb = &base.vertices[3 * static_cast<size_t>(B)];
        const double* pc = &base.vertices[3 * static_cast<size_t>(C)];
        // Grid (i, j) = A + i/f (B − A) + j/f (C − A), i + j ≤ f.
        std::vector<int32_t> id(static_cast<size_t>((f + 1) * (f + 1)), -1);
        auto at = [&](int32_t i, int32_t j) -> int32_t& {
            return id[static_cast<size_t>(i * (f + 1) + j)];
        };
        for (int32_t i = 0; i <= f; ++i) {
            for (int32_t j = 0; i + j <= f; ++j) {
                if (j == 0) at(i, j) = edge_point(A, B, i);
                else if (i == 0) at(i, j) = edge_point(A, C, j);
                else if (i + j == f) at(i, j) = edge_point(B, C, j);
                else at(i, j) = add_point(pa, pb, pc, i, j);
            }
        }
        for (int32_t i = 0; i < f; ++i) {
            for (int32_t j = 0; i + j < f; ++j) {
                m.triangles.insert(m.triangles.end(), {at(i, j), at(i + 1, j), at(i, j + 1)});
                if (i + j + 2 <= f) {
                    m.triangles.insert(m.triangles.end(),
                                       {at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
                }
            }
        }
    }
    for (size_t v = 0; v < m.vertices.size(); v += 3) {
        const double len = std::sqrt(m.vertices[v] * m.vertices[v] +
                                     m.vertices[v + 1] * m.vertices[v + 1] +
                                     m.vertices[v + 2] * m.vertices[v + 2]);
        for (int k = 0; k < 3; ++k) m.vertices[v + k] /= len;
    }
    return m;
}

/// Subdivided icosphere: `level` midpoint subdivisions of the icosahedron (#V = 10·4^level + 2);
/// vertex 0 is +z, vertex 11 is −z.
inline TriMesh icosphere(int32_t level) { return geodesic_sphere(int32_t{1} << level); }

/// Closed tube ("capsule"): `rings` rings of `segments` vertices on a cylinder of radius 1 with
/// ring spacing `spacing` along z, closed by one apex vertex at each end. Vertex 0 is the bottom
/// apex (z = −spacing), vertex 1 the top apex; ring r, segment s is vertex 2 + r·segments + s.
/// Consecutive rings are joined by quads split along one diagonal. Graph distance between the
/// apexes: rings + 1.
inline TriMesh capsule(int32_t rings, int32_t segments, double spacing = 1.0) {
    TriMesh m;
    m.vertices = {0, 0, -spacing, 0, 0, spacing * rings};
    for (int32_t r = 0; r < rings; ++r) {
        for (int32_t s = 0; s < segments; ++s) {
            const double a = 2.0 * std::numbers::pi * s / segments;
            m.vertices.insert(m.vertices.end(), {std::cos(a), std::sin(a), spacing * r});
        }
    }
    auto vid = [&](int32_t r, int32_t s) { return 2 + r * segments + (s % segments); };
    for (int32_t s = 0; s < segments; ++s) {
        // Seen from outside, ccw: angle increases ccw around +z.
        m.triangles.insert(m.triangles.end(), {0, vid(0, s + 1), vid(0, s)});
        m.triangles.insert(m.triangles.end(),
                           {1, vid(rings - 1, s), vid(rings - 1, s + 1)});
    }
    for (int32_t r = 0; r + 1 < rings; ++r) {
        for (int32_t s = 0; s < segments; ++s) {
            m.triangles.insert(m.triangles.end(), {vid(r, s), vid(r, s + 1), vid(r + 1, s + 1)});
            m.triangles.insert(m.triangles.end(), {vid(r, s), vid(r + 1, s + 1), vid(r + 1, s)});
        }
    }
    return m;
}

}  // namespace voxsphere::test
