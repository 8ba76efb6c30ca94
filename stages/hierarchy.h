#pragma once
/// Paper IV (thesis §3.4): a coarse-to-fine hierarchy of triangulated sphere graphs
/// M0 ⊂ M1 ⊂ … ⊂ MN = M. M is decimated level by level: each level removes an independent set of
/// vertices (pre-detected cluster vertices first, then vertices of low degree) and
/// re-triangulates each removed vertex's crown by splitting the polygon recursively with new
/// edges until all pieces are triangles. The safeguards refuse a new edge that is already an
/// edge of the graph (a duplicate edge: the graph would stop being a simplicial sphere) or that
/// would close a separating triangle with an existing vertex (three edges around no face); a
/// vertex whose crown cannot be split under them stays. Consecutive steps are grouped into
/// levels so that each level adds at least `level_fraction` of its vertices (a step of a few
/// remaining cluster vertices does not cost an optimization of its own).
///
/// M0 is mapped harmonically and optimized for area; then level by level the removed vertices
/// come back at the normalized barycentre of their crown on the sphere, and all vertices are
/// re-optimized for area (triangles that come back flipped are pulled back by the optimizer's
/// orientation constraints); on M itself the final objective is the isometric one.
///
/// Area targets (ours, beyond the thesis): a coarse triangle stands for the surface area of the
/// fine triangles it replaced. When a vertex is removed, the targets of its fan are summed and
/// shared by the new triangles in proportion to their own surface areas, so every level carries
/// the whole surface area A and the optimized coarse map already gives a collapsed protrusion
/// the sphere area it will need. (With each coarse triangle's own area the protrusion's share
/// would have to grow level by level from almost nothing.)
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "engine/object_record.h"
#include "stages/harmonic.h"
#include "stages/optimize.h"

namespace voxsphere::stages {

struct HierarchyOptions {
    /// Vertices that are not cluster vertices are removed while a level has more than this
    /// many (cluster vertices always are); ≥ #V keeps Paper IV's M0 = M without the clusters.
    int32_t base_vertices = 1000;
    /// Going one level coarser removes at least this fraction of the level's vertices (one
    /// step removes at most this fraction).
    double level_fraction = 0.3;
    int32_t max_degree = 12;  ///< vertices with larger crowns are not removed
    int32_t max_levels = 200;
};

/// One step: an independent set of removed vertices and what goes back in.
struct HierarchyStep {
    std::vector<int32_t> removed;        ///< the vertices reinserted (indices of M)
    std::vector<int32_t> crown_offsets;  ///< #removed + 1, into crowns
    std::vector<int32_t> crowns;         ///< each removed vertex's neighbours, counter-clockwise
    std::vector<double> fan_targets;     ///< targets of the fan triangles (v, c_i, c_i+1), as crowns
    std::vector<int32_t> added;          ///< #×3: the triangles of the split crowns (d − 2 each)
};

/// A triangulation of some of M's vertices with per-triangle area targets (surface units²).
struct LevelMesh {
    std::vector<int32_t> triangles;  ///< #F×3, indices of M, counter-clockwise from outside
    std::vector<double> targets;     ///< #F
};

struct Hierarchy {
    int32_t vertex_count = 0;            ///< of M
    LevelMesh base;                      ///< M0
    std::vector<HierarchyStep> steps;    ///< in reinsertion order: steps[0] is M0's first
    /// Level k (M_k → M_k+1) reinserts steps[level_steps[k] .. level_steps[k+1]); N + 1 entries
    /// for N levels above M0 (just {0} when M0 = M).
    std::vector<int32_t> level_steps{0};
    [[nodiscard]] int32_t level_count() const {  ///< N + 1
        return static_cast<int32_t>(level_steps.size());
    }
    int32_t cluster_vertices = 0;        ///< pre-detected
    int32_t clusters_left = 0;           ///< cluster vertices still in M0 (no removable crown)
    int32_t refused = 0;                 ///< removals refused by the safeguards
};

/// Paper IV's cluster vertices (thesis §3.4): Paper III's pre-detected dead-end branches of
/// ≥ min_depth graph-distance layers to the south pole, without the symmetry step; #V flags.
[[nodiscard]] std::vector<uint8_t> detect_cluster_vertices(const engine::Adjacency& graph,
                                                           int32_t north, int32_t south,
                                                           int32_t min_depth);

/// Builds the hierarchy of the closed genus-0 `triangles` (#F×3) over `vertices` (#V×3).
/// \param cluster #V flags (or empty): vertices to remove first and always; `keep` (may be
///        empty) lists vertices never removed (the poles).
/// \throws engine::InvalidInput for mismatched sizes, engine::TopologyError for a vertex whose
///         triangles do not form one fan.
[[nodiscard]] Hierarchy build_hierarchy(std::span<const double> vertices,
                                        std::span<const int32_t> triangles,
                                        std::span<const uint8_t> cluster,
                                        std::span<const int32_t> keep,
                                        const HierarchyOptions& options = {});

/// The mesh after one step: `coarse` without the step's added triangles, plus the fans of its
/// removed vertices. \throws std::logic_error when an added triangle is missing from `coarse`.
[[nodiscard]] LevelMesh reinsert(const LevelMesh& coarse, const HierarchyStep& step);

/// The vertices (indices of M) a level mesh uses, ascending, and its triangles renumbered to
/// positions in that list.
struct CompactMesh {
    std::vector<int32_t> vertices;
    std::vector<int32_t> triangles;
};
[[nodiscard]] CompactMesh compact(std::span<const int32_t> triangles, int32_t vertex_count);

struct HierarchyMapOptions {
    HarmonicOptions harmonic;  ///< M0's latitude and longitude systems
    OptimizeOptions level;     ///< M0 … MN−1 (its objective is used; targets are set per level)
    /// MN = M; when the reinsertion left flips, `level` runs on M first (the isometric term
    /// alone untangles poorly: measured on the bar phantom).
    OptimizeOptions final;
    /// CPU seconds for M0 … MN−1 together (M has final.time_budget); infinity, the default:
    /// none, the levels' iterations bound the work.
    double time_budget = std::numeric_limits<double>::infinity();
    /// Before a level is optimized, the triangles it has flipped (the reinsertion's, M0's
    /// harmonic map's) are re-embedded locally (stages/untangle.h, `level.reembed`); the
    /// optimizer's orientation constraints take what is left.
    bool reembed_inserted = true;
};

/// The sphere map of M through the hierarchy (#V×3 unit vectors in `sphere`). `north`/`south`
/// are vertices of M0 (pass them as `keep`). The report's `optimize` is the final level's.
/// Never throws for a tangled result: the report says so.
void map_hierarchy(std::span<const double> vertices, std::span<const int32_t> triangles,
                   const Hierarchy& hierarchy, int32_t north, int32_t south,
                   const HierarchyMapOptions& options, std::vector<double>& sphere,
                   engine::HierarchyReport& report, engine::OptimizeReport& final_report);

}  // namespace voxsphere::stages
