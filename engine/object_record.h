#pragma once
/// The record of one object as it flows through the pipeline and into the store: flat arrays and
/// plain numbers only (structure of arrays, DESIGN §3).
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/mesh.h"

namespace voxsphere::engine {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

enum class ObjectStatus : int8_t { pending = 0, done = 1, failed = 2 };

/// What `extract` changed (thesis §2.2.1).
struct ExtractReport {
    int64_t input_voxels = 0;        ///< voxels carrying the label
    int64_t components = 0;          ///< connected components under the chosen connectivity
    int64_t removed_voxels = 0;      ///< voxels outside the largest component
    int64_t cavities = 0;            ///< background components not connected to the border
    int64_t filled_voxels = 0;       ///< voxels added by filling them
    int64_t object_voxels = 0;       ///< voxels of the final object
    double voxel_volume = kNaN;      ///< object_voxels × voxel volume (physical units³)
};

/// Quality of a sphere map (DESIGN §6, exact definitions there).
struct MapMetrics {
    int64_t flips = 0;                      ///< triangles with det[u_a,u_b,u_c] ≤ 0
    double spherical_area_sum = kNaN;       ///< Σ E_t (4π for a bijective map)
    double area_distortion = kNaN;          ///< D_A = Σ (A_t/A)|ln r_t|
    double area_ratio_min = kNaN;           ///< min r_t
    double area_ratio_max = kNaN;           ///< max r_t
    double area_ratio_outside = kNaN;       ///< fraction of triangles with r_t ∉ [1/2, 2]
    double length_distortion = kNaN;        ///< D_L = mean |ln(ℓ_sphere/ℓ_surface')|
    double surface_area = kNaN;             ///< A (physical units²)
    /// Sander et al. 2001 stretch of the parametrization (sphere chord triangle → surface
    /// triangle, surface scaled to area 4π): L2 = sqrt(Σ A_t (Γ_t²+γ_t²)/2 / Σ A_t), L∞ = max Γ_t
    /// (1 for an isometry up to scale; stages::triangle_stretch).
    double stretch_l2 = kNaN;
    double stretch_linf = kNaN;
};

/// Reconstruction error of the degree-L truncation of the SH expansion (DESIGN §6).
struct ReconstructionError {
    int32_t degree = 0;
    double rms = kNaN;                ///< physical units
    double max = kNaN;                ///< physical units
    double rms_voxels = kNaN;         ///< in voxels (divided by the geometric mean spacing)
    double max_voxels = kNaN;
    double volume = kNaN;             ///< volume of the reconstruction (same triangles)
    double volume_rel_error = kNaN;   ///< (volume − voxel volume) / voxel volume
    // The reconstruction evaluated on an icosphere (stages/reconstruct.h, sh.reconstruction_level).
    double mesh_volume = kNaN;            ///< its volume (divergence theorem)
    double mesh_area = kNaN;              ///< its surface area
    double mesh_volume_rel_error = kNaN;  ///< (mesh_volume − voxel volume) / voxel volume
    // Held-back points: the expansion fitted on the vertices, evaluated at each triangle
    // centroid's image normalize(u_a + u_b + u_c) and compared with the surface centroid
    // (v_a + v_b + v_c)/3, points the fit never saw: overfitting between vertices shows here.
    double heldback_rms = kNaN;          ///< physical units
    double heldback_max = kNaN;          ///< physical units
    double heldback_rms_voxels = kNaN;   ///< in voxels
    double heldback_max_voxels = kNaN;
};

/// Wall time and memory of one stage of one object.
struct StageTiming {
    std::string stage;
    double seconds = 0.0;
    int64_t record_bytes = 0;     ///< bytes held by the object's arrays after the stage
    int64_t peak_rss_bytes = 0;   ///< process peak resident set size at the end of the stage
};

/// How a linear or non-linear solve went (Eigen-style report, no throw on non-convergence).
struct SolveReport {
    std::string solver;
    int32_t iterations = 0;
    double residual = kNaN;
    bool converged = false;
};

/// What the optimization of the sphere map did (stages/optimize.h).
struct OptimizeReport {
    bool ran = false;
    std::string objective;            ///< area | isometric | combined
    std::string variables;            ///< tangent | spherical
    std::string solver;               ///< lbfgs | ceres
    std::string termination;          ///< why each phase stopped
    int32_t iterations = 0;           ///< both phases
    int32_t free_iterations = 0;      ///< free start (0 when not taken)
    int32_t untangle_iterations = 0;  ///< untangling (0 when nothing was ever flipped)
    int32_t area_bound_iterations = 0;  ///< area-bound finish (0 when not needed or off)
    int64_t evaluations = 0;          ///< objective + gradient evaluations
    int64_t cg_iterations = 0;        ///< gauss_newton: conjugate-gradient iterations
    double objective_before = kNaN;
    double objective_after = kNaN;
    MapMetrics before;                ///< the starting map
    MapMetrics after;                 ///< the result
    double seconds = 0.0;
};

/// What cluster resolving (Paper II) or the convex-combination weights (Paper III) did.
struct ClusterReport {
    bool ran = false;
    std::string method;                 ///< cluster_resolve | convex
    double uniform_edge_length = kNaN;  ///< d_u
    double cluster_edge_length = kNaN;  ///< edges shorter than this are cluster edges
    int32_t clusters = 0;               ///< clusters of the initial map (Paper III: regions)
    std::vector<int32_t> sizes;         ///< their vertex counts, largest first
    int32_t clusters_after = 0;         ///< clusters left in the final map
    int32_t rounds = 0;                 ///< detect → resolve rounds
    int32_t transforms = 0;             ///< T_v applied
    int32_t rejected = 0;               ///< T_v rejected because it created flips
    int64_t reembedded = 0;             ///< Paper III: triangles of re-embedded flipped regions
    int32_t resolved = 0;               ///< 0 (stores before: Paper II's T_v after Paper III)
    int64_t relaxed = 0;                ///< vertex moves of the max-min relaxation (relax.*)
    int64_t flips_before = 0;
    int64_t flips_after = 0;
    double area_ratio_min_before = kNaN;
    double area_ratio_min_after = kNaN;
    double area_ratio_max_before = kNaN;
    double area_ratio_max_after = kNaN;
};

/// The coarse-to-fine hierarchy of Paper IV (stages/hierarchy.h, param.method=hierarchy).
/// Per-level vectors run from M0 to M; D_A of a coarse level is measured against the surface
/// area its triangles stand for.
struct HierarchyReport {
    bool ran = false;
    int32_t levels = 0;                  ///< N + 1 (M0 … MN)
    int32_t cluster_vertices = 0;        ///< pre-detected (distance layers, no symmetry step)
    int32_t clusters_left = 0;           ///< of them still in M0
    int32_t refused = 0;                 ///< removals refused by the planarity safeguards
    double build_seconds = 0.0;          ///< decimation
    std::vector<int32_t> vertices;       ///< per level
    std::vector<int64_t> flips_inserted; ///< after reinsertion, before optimization (M0: harmonic)
    std::vector<int64_t> flips;          ///< after the level's optimization
    std::vector<double> area_distortion; ///< D_A after the level's optimization
    std::vector<int32_t> iterations;     ///< optimizer iterations per level
    std::vector<double> seconds;         ///< per level (map or reinsertion + optimization)
};

/// The kernel of the object and its radial map (stages/kernel.h, param.method=starshaped).
struct KernelReport {
    bool computed = false;           ///< the kernel stage ran
    bool star_shaped = false;        ///< the kernel is not empty
    int64_t voxels = 0;              ///< kernel voxels
    int64_t boundary_voxels = 0;     ///< |∂S|
    int64_t half_spaces = 0;         ///< |H|
    int64_t early_removed = 0;       ///< half-spaces dropped by the early test
    int64_t applied = 0;             ///< half-spaces applied to the candidates
    int64_t radial_flips = -1;       ///< flips of the radial map (−1: not projected)
    int64_t repaired_vertices = 0;   ///< vertices moved off their ray to untangle those flips
    std::array<double, 3> centre_index{kNaN, kNaN, kNaN};  ///< barycentre, source voxel index
    std::array<double, 3> centre{kNaN, kNaN, kNaN};        ///< barycentre, physical
};

/// What topology repair did (stages/repair.h, issue #9; repair.mode).
struct RepairReport {
    bool ran = false;                ///< repair.mode was not off
    bool repaired = false;           ///< the mask was changed
    std::string mode;                ///< fill | cut | minimal | minimal+cut | single-voxel+minimal[+cut];
                                     ///< "none" if a ball; "pinch": a ball whose pinches were removed
    int64_t euler_before = 0;        ///< χ of the voxel object (1 for a ball)
    int64_t components_before = 0;
    int64_t handles_before = 0;      ///< first Betti number
    int64_t cavities_before = 0;     ///< background components inside
    int64_t voxels_before = 0;
    int64_t voxels_added = 0;
    int64_t voxels_removed = 0;
    int64_t pieces = 0;              ///< 26-connected pieces of changed voxels
    int64_t pinches_left = 0;        ///< surface pinches no simple point could remove
    double dice = kNaN;              ///< 2|A∩B|/(|A|+|B|), original A, repaired B
    double changed_fraction = kNaN;  ///< (added + removed) / voxels_before
    double seconds = 0.0;
};

/// One object: identity, status, and every array the pipeline produced.
struct ObjectRecord {
    // identity (DESIGN §5)
    std::string id;
    std::string source;
    int64_t label = 0;
    ObjectStatus status = ObjectStatus::pending;
    std::string reason;         ///< one line, for failures
    std::string failed_stage;   ///< stage that failed
    std::string method;         ///< parameterization method used
    int64_t sequence = -1;      ///< number in the run's input order (names its part; not stored)

    ImageFrame frame;           ///< frame of the source image
    ExtractReport extract;
    Surface surface;

    // sphere map
    int32_t north = -1;
    int32_t south = -1;
    std::vector<double> sphere;       ///< #V×3 unit vectors
    std::vector<double> theta;        ///< #V latitude
    std::vector<double> phi;          ///< #V longitude
    SolveReport latitude_report;
    SolveReport longitude_report;
    MapMetrics metrics;               ///< of the final map
    ClusterReport clusters;           ///< Paper II / III figures when they ran
    OptimizeReport optimize;          ///< before/after figures when the map was optimized
    HierarchyReport hierarchy;        ///< Paper IV levels when the hierarchy ran
    std::string method_reason;        ///< why param.method=auto chose `method`

    // spherical harmonics: (degree+1)² rows × 3 columns (x, y, z), row index l² + l + m
    int32_t sh_degree = -1;
    std::vector<double> coefficients;
    std::vector<ReconstructionError> reconstruction;

    // descriptors (stages/descriptors.h; empty/NaN when descriptors.enabled is false)
    std::vector<float> descriptors;                ///< rotation-invariant vector (store matrix row)
    std::vector<double> normalized_coefficients;  ///< (sh_degree+1)²×3, canonical frame
    std::array<double, 3> normalize_translation{kNaN, kNaN, kNaN};  ///< t removed
    std::array<double, 9> normalize_rotation{};            ///< R, row-major: x' = R(x − t)/s
    std::array<double, 9> normalize_parameter_rotation{};  ///< Q, row-major: x'(u') = x(Q u')
    std::array<double, 3> ellipsoid_axes{kNaN, kNaN, kNaN};  ///< degree-1 semi-axes a ≥ b ≥ c
    double shape_scale = kNaN;                     ///< s (descriptors.scale; 1 for none)

    std::vector<StageTiming> timings;

    // kernel (star-shaped path): runs #R×4 (i_first, i_last, j, k) of source voxel indices
    KernelReport kernel;
    std::vector<int32_t> kernel_runs;

    // topology repair: changed voxels #C×4 (i, j, k, +1 added | −1 removed) and the repaired
    // mask as runs #R×4 (i_first, i_last, j, k), source voxel indices; empty when unchanged
    RepairReport repair;
    std::vector<int32_t> repair_changes;
    std::vector<int32_t> repair_runs;

    // provenance of the run (issue #8): free metadata columns of the manifest row as a JSON
    // object ("{}" or empty when none), the MPI rank and host that computed the object
    std::string metadata;
    int32_t rank = 0;
    std::string host;

    /// Bytes held by the record's arrays (for the per-stage memory figure).
    [[nodiscard]] int64_t array_bytes() const;
};

[[nodiscard]] const char* to_string(ObjectStatus status);

}  // namespace voxsphere::engine
