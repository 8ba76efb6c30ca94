#include "stages/topology.h"

#include <algorithm>
#include <string>
#include <vector>

#include "engine/errors.h"

namespace voxsphere::stages {

TopologyReport analyze_topology(std::span<const int32_t> triangles, int32_t vertex_count) {
    TopologyReport r;
    r.vertices = vertex_count;
    r.faces = static_cast<int64_t>(triangles.size() / 3);
    // Directed edges sorted by (min, max, direction): pairs must be (a→b, b→a).
    struct Directed {
        int32_t lo, hi;
        int8_t forward;  // 1 if lo → hi
        bool operator<(const Directed& o) const {
            return lo != o.lo ? lo < o.lo : hi != o.hi ? hi < o.hi : forward < o.forward;
        }
    };
    std::vector<Directed> edges;
    edges.reserve(triangles.size());
    for (int64_t t = 0; t < r.faces; ++t)
        for (int k = 0; k < 3; ++k) {
            const int32_t a = triangles[3 * t + k], b = triangles[3 * t + (k + 1) % 3];
            edges.push_back({std::min(a, b), std::max(a, b), static_cast<int8_t>(a < b)});
        }
    std::sort(edges.begin(), edges.end());
    for (size_t i = 0; i < edges.size();) {
        size_t j = i;
        int forward = 0;
        while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) {
            forward += edges[j].forward;
            ++j;
        }
        const auto n = static_cast<int64_t>(j - i);
        ++r.edges;
        if (n == 1) ++r.boundary_edges;
        else if (n > 2) ++r.nonmanifold_edges;
        else if (forward != 1) ++r.misoriented_edges;
        i = j;
    }
    r.euler = r.vertices - r.edges + r.faces;

    // Union-find over triangle vertices for components; fans for vertex manifoldness.
    std::vector<int32_t> parent(static_cast<size_t>(vertex_count));
    for (int32_t v = 0; v < vertex_count; ++v) parent[v] = v;
    auto find = [&](int32_t v) {
        while (parent[v] != v) v = parent[v] = parent[parent[v]];
        return v;
    };
    std::vector<int32_t> used(static_cast<size_t>(vertex_count), 0);
    for (int64_t t = 0; t < r.faces; ++t)
        for (int k = 0; k < 3; ++k) {
            const int32_t a = find(triangles[3 * t + k]);
            const int32_t b = find(triangles[3 * t + (k + 1) % 3]);
            used[triangles[3 * t + k]] = 1;
            if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
    for (int32_t v = 0; v < vertex_count; ++v)
        if (find(v) == v) ++r.components;  // isolated vertices count as components

    // A vertex is manifold when its triangles' opposite edges form one cycle: count the cycles
    // of the map next→prev over each vertex's corners (only where the edges are manifold).
    if (r.boundary_edges == 0 && r.nonmanifold_edges == 0 && r.misoriented_edges == 0) {
        std::vector<int32_t> offsets(static_cast<size_t>(vertex_count) + 1, 0);
        for (size_t i = 0; i < triangles.size(); ++i) ++offsets[triangles[i] + 1];
        for (int32_t v = 0; v < vertex_count; ++v) offsets[v + 1] += offsets[v];
        std::vector<int32_t> fill(offsets.begin(), offsets.end() - 1);
        std::vector<int32_t> nxt(triangles.size()), prv(triangles.size());
        for (int64_t t = 0; t < r.faces; ++t)
            for (int k = 0; k < 3; ++k) {
                const int32_t v = triangles[3 * t + k];
                nxt[fill[v]] = triangles[3 * t + (k + 1) % 3];
                prv[fill[v]++] = triangles[3 * t + (k + 2) % 3];
            }
        std::vector<char> seen(triangles.size(), 0);
        for (int32_t v = 0; v < vertex_count; ++v) {
            int cycles = 0;
            for (int32_t s = offsets[v]; s < offsets[v + 1]; ++s) {
                if (seen[s]) continue;
                ++cycles;
                int32_t cur = s;
                while (!seen[cur]) {
                    seen[cur] = 1;
                    for (int32_t g = offsets[v]; g < offsets[v + 1]; ++g)
                        if (nxt[g] == prv[cur]) {
                            cur = g;
                            break;
                        }
                }
            }
            if (cycles > 1) ++r.nonmanifold_vertices;
        }
    }
    return r;
}

TopologyReport check_sphere_topology(std::span<const int32_t> triangles, int32_t vertex_count) {
    const TopologyReport r = analyze_topology(triangles, vertex_count);
    auto fail = [](const std::string& why) { throw engine::TopologyError(why); };
    if (r.faces == 0) fail("empty surface");
    if (r.boundary_edges > 0)
        fail("surface not closed: " + std::to_string(r.boundary_edges) + " boundary edges");
    if (r.nonmanifold_edges > 0)
        fail("not a 2-manifold: " + std::to_string(r.nonmanifold_edges) +
             " edges in more than two triangles");
    if (r.misoriented_edges > 0)
        fail("not orientable or inconsistently oriented: " +
             std::to_string(r.misoriented_edges) + " edges");
    if (r.nonmanifold_vertices > 0)
        fail("not a 2-manifold: " + std::to_string(r.nonmanifold_vertices) +
             " vertices with more than one fan");
    if (r.components != 1)
        fail("surface has " + std::to_string(r.components) + " connected components");
    if (r.euler != 2) {
        const int64_t genus = (2 - r.euler) / 2;
        fail("not genus 0: Euler characteristic " + std::to_string(r.euler) + " (genus " +
             std::to_string(genus) + ")");
    }
    return r;
}

}  // namespace voxsphere::stages
