#pragma once
/// Run configuration (TOML, configs/default.toml), with `--set key=value` overrides.
#include <cstdint>
#include <string>
#include <vector>

namespace voxsphere::engine {

struct Config {
    struct Input {
        int32_t connectivity = 6;       ///< 6 (thesis, background 26) or 26 (SPHARM-PDM)
        bool binary = false;            ///< all non-zero voxels form one object
        std::vector<int64_t> labels;    ///< empty = every non-zero label
        int64_t max_voxels = 1'000'000'000;  ///< refuse larger images before allocating
    } input;
    struct Extract {
        bool largest_component = true;  ///< keep only the largest component
        bool fill_cavities = true;      ///< fill background not connected to the border
    } extract;
    /// Topology repair of the voxel mask before the surface (stages/repair.h, issue #9).
    struct Repair {
        std::string mode = "minimal";        ///< off (strict) | fill | cut | minimal
        /// The budget: objects whose repaired mask has a lower Dice against the original fail.
        double min_dice = 0.97;
        /// A second budget, by the fraction of voxels changed (1: none but the Dice).
        double max_changed_fraction = 1.0;
        /// When `minimal` changes more than this fraction, `fill`, `cut` and (with
        /// single_voxel_moves) `minimal` after single-voxel moves are tried too; the fewest
        /// changes win.
        double alternatives_above = 0.05;
        bool single_voxel_moves = true;
    } repair;
    struct SurfaceCfg {
        /// "parallel" (one direction per plane) or "alternate" (through the even lattice corners)
        std::string diagonal = "parallel";
        int64_t max_vertices = 2'000'000;    ///< objects with more surface vertices fail
    } surface;
    struct Param {
        /// auto | harmonic | cluster_resolve | convex | hierarchy | starshaped
        std::string method = "auto";
        std::string graph = "triangles";    ///< neighbours of the harmonic map: triangles | quads
        /// auto (cholesky below 200k vertices, cholmod above: measured crossover) | cholesky
        /// (Eigen sparse LDLT) | cholmod (CHOLMOD supernodal LLT) | cg
        std::string solver = "auto";
        double tolerance = 1e-12;           ///< CG relative residual
        int32_t max_iterations = 20000;     ///< CG iterations
    } param;
    /// Cluster detection and resolving of the initial map (stages/clusters.h; Paper II, §3.2).
    struct Clusters {
        double probability = 0.01;  ///< cluster edges: shorter than a uniform map has with this p
        int32_t min_size = 4;       ///< smaller groups are not clusters
        int32_t max_rounds = 100;   ///< detect → resolve rounds
        double fair_share = 1.0;    ///< a cluster's image is at most this × its uniform share
        double min_gain = 1.1;      ///< rounds stop once `patience` rounds in a row raised the
        int32_t patience = 3;       ///< best min area ratio by less than this factor
    } clusters;
    /// Convex-combination weights in pre-detected cluster regions (stages/convex.h; Paper III).
    struct Convex {
        int32_t min_depth = 3;         ///< dead-end branches with fewer distance layers stay harmonic
        double lateral_weight = 0.3;   ///< η: weight of a same-ring neighbour inside a region
        double tipward_weight = 0.3;   ///< β: weight of a neighbour nearer the region's tip
        bool symmetry = true;          ///< the rotational-symmetry search (Fig. 3.6)
        double min_decades = 1.0;      ///< branches predicted to shrink less (decades) are no regions
        int32_t backoff_rounds = 0;    ///< softening rounds of regions on flips (0: off)
        /// flips left in the final map: its tangled regions re-embedded (stages/untangle.h)
        bool reembed = true;
    } convex;
    /// Max-min relaxation of the smallest area ratios of the Paper II and Paper III initial
    /// maps whose min area ratio is below `trigger` (stages/relax.h; ours, session 17)
    struct Relax {
        bool enabled = true;
        double trigger = 1e-2;
        int32_t sweeps = 100;   ///< Gauss–Seidel sweeps (stages::RelaxOptions)
        double below = 100.0;   ///< corners of triangles within this × the min ratio move
        double ceiling = 1e-2;  ///< … and below this ratio
        double min_gain = 1.1;  ///< stop after `patience` sweeps raising the min by less
        int32_t patience = 3;   ///< (1 in session 17; 3 since 18: README "Clusters")
        int32_t joint_vertices = 24;  ///< joint moves of the flips left (0: off; session 20)
        int32_t joint_rings = 1;      ///< … the flips' corners and up to this many rings more
    } relax;
    /// Coarse-to-fine hierarchy of Paper IV (stages/hierarchy.h; thesis §3.4).
    struct HierarchyCfg {
        bool clusters = true;              ///< pre-detected cluster vertices are removed first
        int32_t base_vertices = 1000;      ///< other vertices are removed while a level is larger
        /// a step removes at most this fraction of a level; a level closes once it is removed
        double level_fraction = 0.3;
        int32_t max_degree = 12;           ///< vertices with larger crowns stay
        int32_t max_levels = 200;
        std::string level_objective = "area";     ///< objective of M0 … MN−1
        int32_t level_iterations = 300;           ///< optimizer iterations per level
        double level_target_area_distortion = 0.05;  ///< a level stops once D_A ≤ this (0 = off)
        /// flipped triangles after a reinsertion are re-embedded locally before the optimizer
        bool reembed_inserted = true;
        /// objective on M (optimize.* otherwise); combined: measured 3–9× faster than isometric
        /// on the stress set with D_A 0.02–0.05 instead of 0.05–0.1 (README)
        std::string final_objective = "combined";
    } hierarchy;
    /// param.method=auto: predictors and the bound that sends an object to the hierarchy.
    struct Auto {
        /// A harmonic map with min area ratio at least this gets the cheap path first (harmonic +
        /// optimize, kept at 0 flips and D_A ≤ area_bound); a flip-free one below it without a
        /// pre-detected region gets Paper II cluster resolving before the optimizer. 1e-8:
        /// measured on the repair sample and the 37 clustered objects, the cheap path succeeds
        /// on 20 and 24 of them more than at 1e-6, none with D_A worse by 0.005 (README "auto").
        double cluster_ratio = 1e-8;
        double area_bound = 0.1;       ///< a result with D_A above this goes to the hierarchy
        bool starshaped = false;       ///< try the star-shaped path first (needs the kernel)
        /// The best flip-free result still above area_bound after every candidate: the area
        /// objective alone for up to this many more iterations (0: off; README "auto").
        int32_t finish_iterations = 3000;
        /// Flips left after every candidate: auto once more with optimize.untangle_rounds and
        /// max_iterations raised to these (0: off; README "auto"), the better result kept.
        int32_t retry_untangle_rounds = 10;
        int32_t retry_max_iterations = 3000;
        /// Opt-in safety valve, CPU seconds per object (0, the default: none; every other limit
        /// counts work): once spent, auto starts no candidate after the first, and a later
        /// candidate's hierarchy and optimizer stop when it runs out. A result it
        /// shaped depends on the machine's speed and load; its record says so (method_reason,
        /// the optimizer's termination).
        double time_budget = 0.0;
    } automatic;
    /// Optimization of the sphere map (stages/optimize.h; thesis §2.2.3, §3.2, §3.4).
    struct Optimize {
        bool enabled = true;
        std::string objective = "combined";  ///< area | isometric | combined
        double area_weight = 1.0;            ///< combined: weight of the area term
        double length_weight = 0.1;          ///< combined: weight of the isometric term
        std::string variables = "tangent";   ///< tangent (unit vectors) | spherical (θ, φ)
        /// auto: L-BFGS up to the free start, Gauss–Newton from there | lbfgs | gauss_newton
        std::string solver = "auto";
        bool preconditioner = true;          ///< Laplacian-preconditioned L-BFGS
        /// From this many vertices the preconditioner is a smoothed-aggregation multigrid cycle
        /// (stages/multigrid.h) instead of the exact sparse factor of L + εI (README).
        int32_t multigrid_vertices = 50'000;
        /// Before L-BFGS, a flip-free start's z remapped monotonically so that the surface area
        /// above each vertex equals the sphere's (stages/optimize.h equalize_latitude); kept only
        /// when it lowers D_A without a flip. README "The optimizer".
        bool equalize_latitude = true;
        double flip_margin = 0.1;            ///< κ of the orientation constraint
        double constraint_weight = 10.0;     ///< μ of the orientation constraint
        int32_t lbfgs_rank = 8;
        double restart_step_ratio = 0.1;     ///< drop the memory when a step is cut below this
        /// Untangle phase in rounds of untangle_iterations L-BFGS iterations (up to
        /// untangle_rounds; then the rest of the budget); after a round with flips left the
        /// constraint weight grows by untangle_weight_growth and, with untangle_reembed, the
        /// tangled regions are re-embedded (stages/untangle.h). README "The optimizer".
        int32_t untangle_rounds = 3;
        int32_t untangle_iterations = 100;
        double untangle_weight_growth = 10.0;
        bool untangle_reembed = true;
        std::string untangle_weights = "mean_value";  ///< mean_value | uniform
        /// Free start: when the flip-free phase is still above converged_area_distortion after
        /// free_after iterations, up to free_iterations L-BFGS iterations without the
        /// feasibility test follow (flips allowed on the way, untangled after; 0 = off). README
        /// "The optimizer", Free start.
        int32_t free_iterations = 100;
        int32_t free_after = 100;
        int32_t max_iterations = 1000;
        double relative_decrease = 1e-3;     ///< stop when decrease_window iterations gain less (relative)
        int32_t decrease_window = 10;
        double converged_area_distortion = 0.05;   ///< ... and D_A at most this (0: any)
        double stall_relative_decrease = 1e-6;     ///< any phase: per iteration, 5 in a row
        double gradient_tolerance = 0.0;     ///< stop at this max |gradient| (0 = off)
        double target_area_distortion = 0.0; ///< stop once D_A ≤ this (0 = off)
        double area_bound = 0.05;            ///< area objective after combined while D_A > this
        int32_t area_bound_iterations = 500;
    } optimize;
    /// Kernel of the object for param.method=starshaped (stages/kernel.h; thesis §3.1, Alg. 2).
    struct Kernel {
        int64_t seed = 1;                    ///< random order of the half-spaces
        int32_t normal_radius = 3;           ///< ball radius (voxels) of the normal estimator
        double tolerance = 0.5;              ///< half-spaces keep n·(x − s) ≥ −tolerance (voxels)
        bool early_test = false;             ///< drop half-spaces containing every boundary voxel
        int64_t patience = 0;                ///< stop after this many idle half-spaces (0 = all)
    } kernel;
    /// Radial map and SH samples of the star-shaped path (stages/starshaped.h; thesis §3.1).
    struct Starshaped {
        std::string resample = "sphere";     ///< none | sparse | sphere (grid for the SH fit)
        int32_t grid_points = 0;             ///< Fibonacci grid size; 0 = 10 × (sh.degree + 1)²
        int32_t repair_rounds = 20;          ///< untangling rounds for radial flips (0 = off)
    } starshaped;
    struct Sh {
        int32_t degree = 20;                ///< fitted degree N
        /// reconstruction errors reported (degrees above the fitted one are skipped)
        std::vector<int64_t> error_degrees{5, 10, 20};
        int32_t reconstruction_level = 5;   ///< icosphere level of reconstruction meshes
        double regularization = 1e-7;        ///< λ of the fit's roughness penalty (stages/sh_fit.h)
    } sh;
    /// Shape descriptors (stages/descriptors.h; thesis §2.2.3, summary §5).
    struct Descriptors {
        bool enabled = true;
        int32_t degree = 10;  ///< degrees 1..degree enter the descriptor vector (not aligned)
        /// aligned (ellipsoid-aligned coefficients / size, searched over sign patterns) |
        /// normalized_energies (ln size, ‖C_l‖/size) | singular_values (3 per degree) |
        /// energies (‖C_l‖ per degree); docs/retrieval.md measures them
        std::string kind = "aligned";
        std::string scale = "none";         ///< none | area | ellipsoid
        int32_t aligned_degree = 3;         ///< aligned: degrees 1..aligned_degree
        double shape_weight = 0.75;         ///< aligned: weight of the five whole-shape numbers
    } descriptors;
    struct Run {
        int32_t threads = 0;                ///< 0 = all cores
        int32_t max_in_flight = 0;          ///< objects in flight; 0 = 2 × threads
        bool progress = true;
        /// Memory budget of the objects in flight (MiB, estimated per object from its voxel
        /// box; engine/run_graph.h); 0 = no budget beyond max_in_flight.
        int64_t memory_limit_mib = 0;
        bool fsync = true;                  ///< each committed object reaches the disk (fsync)
        /// `voxsphere experiment`: the experiment and the variant a store belongs to (kept in
        /// the stored config; outside the config hash like the rest of [run]). Empty otherwise.
        std::string experiment;
        std::string variant;
    } run;
};

/// Reads a TOML config file on top of the defaults. Unknown keys and wrong types are errors.
/// \throws ConfigError naming the file, the key and the reason.
[[nodiscard]] Config load_config(const std::string& path);

/// Parses TOML text (e.g. the config stored in a store) on top of the defaults; `where`
/// names the text's origin in errors. \throws ConfigError.
[[nodiscard]] Config parse_config(const std::string& toml_text, const std::string& where);

/// Applies one `key=value` override (`param.method=harmonic`, `sh.error_degrees=[5,10]`);
/// the value is parsed as a TOML value, bare words as strings.
/// \throws ConfigError for unknown keys, wrong types or out-of-range values.
void apply_override(Config& config, const std::string& assignment);  // unchanged if it throws

/// Applies `key` = `value`, where `value` is a TOML value as text (`0.5`, `"area"`, `[5, 10]`,
/// `true`); errors name `where` (a file, `--set …`) and the key ("<where>: <key>: unknown key").
/// \throws ConfigError for unknown keys, wrong types or out-of-range values (validate's message,
/// "config: <key>: …"); the config is unchanged if it throws.
void apply_setting(Config& config, const std::string& key, const std::string& value,
                   const std::string& where);

/// True if `key` ("section.name") is a key of the config table.
[[nodiscard]] bool is_config_key(const std::string& key);

/// Checks ranges and combinations. \throws ConfigError.
void validate(const Config& config);

/// The effective config as TOML text (stored in the store).
[[nodiscard]] std::string to_toml(const Config& config);

}  // namespace voxsphere::engine
