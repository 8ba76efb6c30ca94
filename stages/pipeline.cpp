#include "stages/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include "engine/budget_clock.h"
#include "engine/errors.h"
#include "engine/graph_util.h"
#include "engine/memory.h"
#include "stages/clusters.h"
#include "stages/convex.h"
#include "stages/descriptors.h"
#include "stages/extract.h"
#include "stages/hierarchy.h"
#include "stages/kernel.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "stages/metrics.h"
#include "stages/optimize.h"
#include "stages/poles.h"
#include "stages/reconstruct.h"
#include "stages/relax.h"
#include "stages/repair.h"
#include "stages/sh_fit.h"
#include "stages/starshaped.h"
#include "stages/surface.h"
#include "stages/topology.h"

namespace voxsphere::stages {

namespace {

template <class F>
void timed(engine::ObjectRecord& record, const char* stage, F&& f) {
    record.failed_stage = stage;
    const auto start = std::chrono::steady_clock::now();
    f();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    record.timings.push_back(
        {stage, seconds, record.array_bytes(), engine::peak_rss_bytes()});
}

// Measured (README, benchmarks/harmonic_bench): Eigen's LDLT is faster up to ~100k vertices,
// CHOLMOD's supernodal LLT from ~200k on (2.7× at 400k).
constexpr int32_t kCholmodFromVertices = 200'000;

HarmonicOptions harmonic_options(const engine::Config& config, int32_t vertices) {
    HarmonicOptions o;
    if (config.param.solver == "auto")
        o.solver = vertices >= kCholmodFromVertices ? LinearSolver::cholmod : LinearSolver::cholesky;
    else
        o.solver = linear_solver_from_string(config.param.solver).value_or(LinearSolver::cholesky);
    o.tolerance = config.param.tolerance;
    o.max_iterations = config.param.max_iterations;
    return o;
}

/// theta/phi of the record follow the final map (θ = arccos z, φ = atan2(y, x) in [0, 2π)).
void spherical_from_cartesian(engine::ObjectRecord& record) {
    const size_t n = record.sphere.size() / 3;
    record.theta.resize(n);
    record.phi.resize(n);
    for (size_t i = 0; i < n; ++i) {
        const double* u = &record.sphere[3 * i];
        record.theta[i] = std::acos(std::clamp(u[2], -1.0, 1.0));
        double phi = std::atan2(u[1], u[0]);
        if (phi < 0.0) phi += 2.0 * M_PI;
        record.phi[i] = phi;
    }
}

void require_converged(const engine::SolveReport& report, const char* what) {
    if (!report.converged)
        throw engine::NumericalError(std::string(what) + " solve did not converge (" +
                                     report.solver + ", residual " +
                                     std::to_string(report.residual) + ")");
}

/// SH fit of the star-shaped path on the samples starshaped.resample asks for.
ShFitResult fit_starshaped(const engine::ObjectRecord& record, const engine::Config& config,
                           const ShFitOptions& o) {
    const int32_t grid = config.starshaped.grid_points > 0
                             ? config.starshaped.grid_points
                             : 10 * sh_count(o.degree);
    const auto samples = starshaped_fit_samples(
        record.surface.vertices, record.surface.triangles, record.sphere,
        resample_from_string(config.starshaped.resample).value_or(Resample::sphere), grid);
    return fit_sh(samples.points, samples.values, o);
}

/// Topology repair of the extracted mask (stages/repair.h): a ball stays as it is; otherwise
/// the repaired mask replaces it, the change is recorded, and objects over the budget fail.
void repair_mask(engine::VoxelMask& mask, RepairMode mode, const engine::Config& config,
                 engine::ObjectRecord& record) {
    const auto start = std::chrono::steady_clock::now();
    RepairOptions o;
    o.mode = mode;
    o.connectivity = config.input.connectivity;
    o.alternatives_above = config.repair.alternatives_above;
    o.single_voxel_moves = config.repair.single_voxel_moves;
    RepairResult result = repair_topology(mask, o);
    auto& rep = record.repair;
    rep = result.report;
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!rep.repaired) return;
    record.repair_changes = std::move(result.changes);
    const bool low_dice = rep.dice < config.repair.min_dice;
    if (low_dice || rep.changed_fraction > config.repair.max_changed_fraction) {
        char figures[200];
        if (low_dice)
            std::snprintf(figures, sizeof figures, "Dice %.4f < %.4f; %.2f%% of %lld voxels",
                          rep.dice, config.repair.min_dice, 100.0 * rep.changed_fraction,
                          static_cast<long long>(rep.voxels_before));
        else
            std::snprintf(figures, sizeof figures, "%.2f%% of %lld voxels > %.2f%%; Dice %.4f",
                          100.0 * rep.changed_fraction, static_cast<long long>(rep.voxels_before),
                          100.0 * config.repair.max_changed_fraction, rep.dice);
        throw engine::InvalidInput(
            std::string("topology repair over budget (") +
            (low_dice ? "repair.min_dice" : "repair.max_changed_fraction") +
            "): " + std::to_string(rep.handles_before) + " handles, " +
            std::to_string(rep.cavities_before) + " cavities; " + rep.mode + " adds " +
            std::to_string(rep.voxels_added) + ", removes " + std::to_string(rep.voxels_removed) +
            " voxels (" + figures + ")");
    }
    mask = std::move(result.mask);
    record.repair_runs = mask_runs(mask);
    // The final object is the repaired one (ExtractReport::object_voxels is "of the final
    // object"): its volume is what the reconstructions are compared with.
    auto& e = record.extract;
    e.object_voxels = rep.voxels_before + rep.voxels_added - rep.voxels_removed;
    const auto& sp = mask.frame.spacing;
    e.voxel_volume = static_cast<double>(e.object_voxels) * sp[0] * sp[1] * sp[2];
}

}  // namespace

bool try_starshaped(const engine::VoxelMask& mask, const engine::Config& config,
                    engine::ObjectRecord& record) {
    KernelResult kernel;
    timed(record, "kernel", [&] {
        KernelOptions o;
        o.seed = static_cast<uint64_t>(config.kernel.seed);
        o.normal_radius = config.kernel.normal_radius;
        o.tolerance = config.kernel.tolerance;
        o.early_test = config.kernel.early_test;
        o.patience = config.kernel.patience;
        kernel = compute_kernel(mask, o);
        auto& k = record.kernel;
        k.computed = true;
        k.star_shaped = kernel.star_shaped;
        k.voxels = kernel.voxels;
        k.boundary_voxels = kernel.boundary_voxels;
        k.half_spaces = kernel.half_spaces;
        k.early_removed = kernel.early_removed;
        k.applied = kernel.applied;
        k.centre_index = kernel.centre_index;
        k.centre = kernel.centre;
        record.kernel_runs = std::move(kernel.runs);
    });
    if (!kernel.star_shaped) return false;
    timed(record, "radial", [&] {
        record.method = "starshaped";
        record.sphere = radial_projection(record.surface.vertices, kernel.centre);
        const FlipRepair repair = repair_flips(record.surface.triangles, record.sphere,
                                               config.starshaped.repair_rounds);
        record.kernel.radial_flips = repair.flips_before;
        record.kernel.repaired_vertices = repair.flips_before > 0 ? repair.moved_vertices : 0;
        spherical_from_cartesian(record);
        record.metrics =
            compute_map_metrics(record.surface.vertices, record.surface.triangles, record.sphere);
    });
    return true;
}

namespace {

/// No CPU-time limit: every default limit counts work (iterations, rounds); auto.time_budget is
/// the opt-in exception (AutoBudget).
constexpr double kNoTimeLimit = std::numeric_limits<double>::infinity();

ConvexOptions convex_options(const engine::Config& config, bool symmetry) {
    ConvexOptions o;
    o.min_depth = config.convex.min_depth;
    o.lateral_weight = config.convex.lateral_weight;
    o.tipward_weight = config.convex.tipward_weight;
    o.symmetry = symmetry;
    o.min_decades = config.convex.min_decades;
    return o;
}

void find_record_poles(const engine::Adjacency& graph, engine::ObjectRecord& record) {
    timed(record, "poles", [&] {
        const Poles poles = find_poles(graph);
        record.north = poles.north;
        record.south = poles.south;
    });
}

ClusterOptions cluster_options(const engine::Config& config) {
    ClusterOptions o;
    o.probability = config.clusters.probability;
    o.min_size = config.clusters.min_size;
    o.max_rounds = config.clusters.max_rounds;
    o.fair_share = config.clusters.fair_share;
    o.min_gain = config.clusters.min_gain;
    o.patience = config.clusters.patience;
    return o;
}

/// Paper II's rounds (clusters.*) on the record's map with the triangles' edge graph (the
/// harmonic systems' graph `graph` unless param.graph=quads). \returns the report.
engine::ClusterReport resolve_on_triangles(const engine::Adjacency& graph,
                                           const engine::Config& config,
                                           engine::ObjectRecord& record) {
    const auto& surface = record.surface;
    engine::Adjacency triangle_graph;
    if (config.param.graph != "triangles")
        triangle_graph = engine::adjacency_from_triangles(surface.triangles, surface.vertex_count());
    const engine::Adjacency& edges = config.param.graph == "triangles" ? graph : triangle_graph;
    return resolve_clusters(edges, surface.vertices, surface.triangles, record.sphere,
                            cluster_options(config));
}

/// The max-min relaxation (stages/relax.h, relax.*) of the record's Paper II or Paper III map
/// while its min area ratio (the cluster report's, after the method) is below relax.trigger;
/// the report's figures are then the relaxed map's. \returns whether a vertex moved.
bool relax_record_map(const engine::Config& config, engine::ObjectRecord& record) {
    auto& c = record.clusters;
    if (!config.relax.enabled || !(c.area_ratio_min_after < config.relax.trigger)) return false;
    RelaxOptions o;
    o.sweeps = config.relax.sweeps;
    o.below = config.relax.below;
    o.ceiling = config.relax.ceiling;
    o.min_gain = config.relax.min_gain;
    o.patience = config.relax.patience;
    o.joint_vertices = config.relax.joint_vertices;
    o.joint_rings = config.relax.joint_rings;
    const auto& surface = record.surface;
    c.relaxed = relax_min_area_ratio(surface.vertices, surface.triangles, record.sphere, o).moves;
    if (c.relaxed == 0) return false;
    const auto m = compute_map_metrics(surface.vertices, surface.triangles, record.sphere);
    c.flips_after = m.flips;
    c.area_ratio_min_after = m.area_ratio_min;
    c.area_ratio_max_after = m.area_ratio_max;
    return true;
}

/// Paper II on the record's map (stages/clusters.h), then the relaxation.
void resolve_record_clusters(const engine::Adjacency& graph, const engine::Config& config,
                             engine::ObjectRecord& record) {
    timed(record, "clusters", [&] {
        record.clusters = resolve_on_triangles(graph, config, record);
        relax_record_map(config, record);
        spherical_from_cartesian(record);
    });
}

/// The initial map of the non-star-shaped methods after the poles: (Paper III weights),
/// latitude, longitude, (Paper II cluster resolving). `convex` may hold the weights already and
/// `harmonic` the figures of the harmonic map the weights replace (param.method=auto computed
/// both); else they are computed here.
void initial_map(const engine::Adjacency& graph, const engine::Config& config,
                 const std::string& method, engine::ObjectRecord& record,
                 ConvexWeights convex = {}, const engine::MapMetrics* harmonic = nullptr) {
    const auto& surface = record.surface;
    record.method = method;
    const HarmonicOptions solve = harmonic_options(config, surface.vertex_count());
    if (record.method == "convex") {
        timed(record, "clusters", [&] {
            if (convex.weights.empty())
                convex = convex_weights(graph, record.north, record.south,
                                        convex_options(config, config.convex.symmetry));
            auto& c = record.clusters;
            c.ran = true;
            c.method = "convex";
            c.clusters = static_cast<int32_t>(convex.sizes.size());
            c.sizes = convex.sizes;
            // "before": the harmonic map the weights replace (for the comparison and the
            // softening rounds).
            engine::MapMetrics m;
            if (harmonic != nullptr) {
                m = *harmonic;
            } else {
                auto lat = solve_latitude(graph, record.north, record.south, solve);
                auto lon = solve_longitude(graph, lat.theta, record.north, record.south, solve);
                m = compute_map_metrics(surface.vertices, surface.triangles,
                                        spherical_to_cartesian(lat.theta, lon.phi));
            }
            c.flips_before = m.flips;
            c.area_ratio_min_before = m.area_ratio_min;
            c.area_ratio_max_before = m.area_ratio_max;
        });
    }
    timed(record, "latitude", [&] {
        auto lat = solve_latitude(graph, record.north, record.south, solve, convex.weights);
        record.theta = std::move(lat.theta);
        record.latitude_report = lat.report;
        require_converged(lat.report, "latitude");
    });
    timed(record, "longitude", [&] {
        auto lon = solve_longitude(graph, record.theta, record.north, record.south, solve,
                                   convex.weights);
        record.phi = std::move(lon.phi);
        record.longitude_report = lon.report;
        require_converged(lon.report, "longitude");
        record.sphere = spherical_to_cartesian(record.theta, record.phi);
    });
    if (record.method == "convex") {
        timed(record, "clusters", [&] {
            // Regions whose weights made a map with more flips than the harmonic one, or a
            // smaller min area ratio (weights on a dead end that is no cluster), are softened
            // towards uniform: the change halves per round, the last round makes them harmonic.
            const auto original = convex.weights;
            std::vector<double> strength(convex.sizes.size(), 1.0);
            const auto& c = record.clusters;
            auto score = [&](std::span<const double> map) {
                const auto m = compute_map_metrics(surface.vertices, surface.triangles, map);
                return std::pair<int64_t, double>{m.flips, m.area_ratio_min};
            };
            auto [flips, ratio] = score(record.sphere);
            for (int32_t round = 0; round < config.convex.backoff_rounds &&
                                    (flips > c.flips_before || ratio < c.area_ratio_min_before);
                 ++round) {
                const auto hit =
                    flips > c.flips_before
                        ? regions_on_flips(convex, surface.triangles, record.sphere)
                        : regions_below(convex, surface.vertices, surface.triangles,
                                        record.sphere, c.area_ratio_min_before);
                if (hit.empty()) break;  // outside every region
                for (const int32_t r : hit)
                    strength[r] = round + 1 == config.convex.backoff_rounds ? 0.0
                                                                            : 0.5 * strength[r];
                auto trial = convex;
                trial.weights = original;
                for (size_t r = 0; r < strength.size(); ++r)
                    soften_region(graph, trial, static_cast<int32_t>(r), strength[r]);
                auto lat = solve_latitude(graph, record.north, record.south, solve, trial.weights);
                require_converged(lat.report, "latitude");
                auto lon = solve_longitude(graph, lat.theta, record.north, record.south, solve,
                                           trial.weights);
                require_converged(lon.report, "longitude");
                auto sphere = spherical_to_cartesian(lat.theta, lon.phi);
                const auto [f, r] = score(sphere);
                ++record.clusters.rounds;  // softening rounds (Paper II: detect rounds)
                if (f > flips || (f == flips && !(r > ratio))) continue;  // soften further
                flips = f;
                ratio = r;
                convex = std::move(trial);
                record.theta = std::move(lat.theta);
                record.phi = std::move(lon.phi);
                record.latitude_report = lat.report;
                record.longitude_report = lon.report;
                record.sphere = std::move(sphere);
            }
            // Flips left (geodesic slivers of a valid (θ, φ) map) are re-embedded
            // (convex.reembed; stages::reembed_flips).
            int64_t reembedded = 0;
            if (flips > 0 && config.convex.reembed)
                reembedded = reembed_flips(surface.vertices, surface.triangles, record.sphere);
            record.clusters.reembedded = reembedded;
            // The figures of the map the weights gave (after the re-embedding). No Paper II T_v
            // rounds follow: the optimizer opens the clusters (README "The hard path").
            const auto m = compute_map_metrics(surface.vertices, surface.triangles, record.sphere);
            record.clusters.flips_after = m.flips;
            record.clusters.area_ratio_min_after = m.area_ratio_min;
            record.clusters.area_ratio_max_after = m.area_ratio_max;
            // The last slivers and dense spots: single vertices moved to the max-min of their
            // stars' area ratios (relax.*; ours: README "Clusters").
            const bool relaxed = relax_record_map(config, record);
            if (reembedded > 0 || relaxed)
                spherical_from_cartesian(record);  // θ, φ of the sphere map
        });
    }
    if (record.method == "cluster_resolve") resolve_record_clusters(graph, config, record);
}

/// The optimizer on the record's map; `seconds`: its CPU seconds (auto.time_budget's later
/// candidates; else its iterations alone bound it).
void optimize_stage(const engine::Config& config, engine::ObjectRecord& record,
                    double seconds = kNoTimeLimit) {
    if (!config.optimize.enabled) return;
    timed(record, "optimize", [&] {
        OptimizeOptions o = optimize_options(config.optimize);
        o.time_budget = seconds;
        record.optimize =
            optimize_map(record.surface.vertices, record.surface.triangles, record.sphere, o);
        spherical_from_cartesian(record);
    });
}

/// Paper IV: pre-detected cluster vertices (no symmetry step), the hierarchy, its map.
/// `seconds`: CPU seconds of its levels and of each optimizer run (auto.time_budget's later
/// candidates; else their iterations alone bound them).
void hierarchy_map(const engine::Adjacency& graph, const engine::Config& config,
                   engine::ObjectRecord& record, double seconds = kNoTimeLimit) {
    const auto& surface = record.surface;
    const auto& hc = config.hierarchy;
    record.method = "hierarchy";
    Hierarchy hierarchy;
    record.hierarchy = {};
    timed(record, "hierarchy", [&] {
        const auto start = std::chrono::steady_clock::now();
        const auto cluster =
            hc.clusters ? detect_cluster_vertices(graph, record.north, record.south,
                                                  config.convex.min_depth)
                        : std::vector<uint8_t>{};
        HierarchyOptions o;
        o.base_vertices = hc.base_vertices;
        o.level_fraction = hc.level_fraction;
        o.max_degree = hc.max_degree;
        o.max_levels = hc.max_levels;
        const std::array<int32_t, 2> poles{record.north, record.south};
        hierarchy = build_hierarchy(surface.vertices, surface.triangles, cluster, poles, o);
        record.hierarchy.build_seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    });
    timed(record, "hierarchy_map", [&] {
        HierarchyMapOptions o;
        o.harmonic = harmonic_options(config, surface.vertex_count());
        o.level = optimize_options(config.optimize);
        objective_from_string(hc.level_objective, o.level.objective);
        o.level.max_iterations = hc.level_iterations;
        o.level.target_area_distortion = hc.level_target_area_distortion;
        o.level.area_bound = 0.0;  // levels: the level objective alone
        o.final = optimize_options(config.optimize);
        objective_from_string(hc.final_objective, o.final.objective);
        o.level.time_budget = seconds;
        o.final.time_budget = seconds;
        o.time_budget = seconds;
        o.reembed_inserted = hc.reembed_inserted;
        const double build = record.hierarchy.build_seconds;
        map_hierarchy(surface.vertices, surface.triangles, hierarchy, record.north, record.south,
                      o, record.sphere, record.hierarchy, record.optimize);
        record.hierarchy.build_seconds = build;
        spherical_from_cartesian(record);
    });
}

/// The figures a result is judged by: the optimized map's, else the map's own.
engine::MapMetrics result_metrics(const engine::ObjectRecord& record) {
    if (record.optimize.ran) return record.optimize.after;
    return compute_map_metrics(record.surface.vertices, record.surface.triangles, record.sphere);
}

std::string short_number(double x) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.3g", x);
    return buffer;
}

/// "N flips" for a map with flips, else "D_A x" (method_reason's outcome of a candidate).
std::string outcome_of(const engine::MapMetrics& m) {
    return m.flips > 0 ? std::to_string(m.flips) + " flips"
                       : "D_A " + short_number(m.area_distortion);
}

/// Whether `b` is a better result than `a`: fewer flips, or as many and a lower D_A.
bool fewer_flips_or_lower_area_distortion(const engine::MapMetrics& b,
                                          const engine::MapMetrics& a) {
    return b.flips < a.flips || (b.flips == a.flips && b.area_distortion < a.area_distortion);
}

/// The map of a record and the reports that describe it, kept while auto_map tries another
/// candidate and put back when that one does worse.
struct MapSnapshot {
    std::string method;
    std::vector<double> sphere;
    engine::OptimizeReport optimize;
    engine::ClusterReport clusters;
    engine::SolveReport latitude, longitude;

    explicit MapSnapshot(const engine::ObjectRecord& r)
        : method(r.method), sphere(r.sphere), optimize(r.optimize), clusters(r.clusters),
          latitude(r.latitude_report), longitude(r.longitude_report) {}

    void restore(engine::ObjectRecord& r) && {
        r.method = std::move(method);
        r.sphere = std::move(sphere);
        r.optimize = std::move(optimize);
        r.clusters = std::move(clusters);
        r.latitude_report = latitude;
        r.longitude_report = longitude;
        spherical_from_cartesian(r);
    }
};

/// auto.time_budget of one object (opt-in; 0, the default: none): the clock auto's later
/// candidates are started against (CPU seconds of the object's thread, engine/budget_clock.h).
/// A candidate starts only while time is left, and its optimizer and hierarchy get at most what
/// is left; the first candidate always runs in full (no map otherwise).
class AutoBudget {
public:
    explicit AutoBudget(double seconds) : seconds_(seconds) {}

    double left() const {
        if (!(seconds_ > 0.0)) return kNoTimeLimit;
        return seconds_ - timer_.seconds();
    }
    bool spent() const { return !(left() > 0.0); }
    /// The CPU seconds a later candidate's stages may take: what is left (> 0: a stage given 0
    /// would do nothing), or kNoTimeLimit.
    double limit() const {
        const double l = left();
        return std::isfinite(l) ? std::max(l, 1e-3) : l;
    }
    /// The reason's words for a candidate left out.
    std::string skipped(const std::string& candidate) const {
        return "auto.time_budget (" + short_number(seconds_) + " s) spent: " + candidate +
               " not tried";
    }

private:
    double seconds_;
    engine::BudgetTimer timer_;  // CPU time of the object's thread
};

/// The last step of param.method=auto: the best result, flip-free but still above
/// auto.area_bound after every candidate, gets the area objective alone for up to
/// auto.finish_iterations more iterations, until D_A ≤ optimize.area_bound (flip-free steps:
/// the map stays an embedding); kept if its D_A is lower, the optimizer's report extended.
/// Measured (session 10): the optimizer's area-bound finish (500 iterations) leaves CoBrALab
/// cerebellum brain1 label 10 (34,775 vertices, a large block and a lobe behind a narrow
/// part, compressed 2×) at D_A 0.21 after the hierarchy; 3,000 take it to 0.048.
void area_finish(const engine::Config& config, const AutoBudget& budget,
                 engine::ObjectRecord& record, std::string& reason) {
    const engine::MapMetrics kept = result_metrics(record);
    if (!config.optimize.enabled || config.automatic.finish_iterations <= 0 || kept.flips > 0 ||
        !(kept.area_distortion > config.automatic.area_bound))
        return;
    if (budget.spent()) {
        reason += "; " + budget.skipped("area finish");
        return;
    }
    OptimizeOptions o = optimize_options(config.optimize);
    o.time_budget = budget.limit();
    o.objective = Objective::area;
    o.max_iterations = config.automatic.finish_iterations;
    o.area_bound = 0.0;
    o.target_area_distortion =
        config.optimize.area_bound > 0.0 ? config.optimize.area_bound : config.automatic.area_bound;
    MapSnapshot before(record);
    engine::OptimizeReport finish;
    timed(record, "optimize", [&] {
        finish = optimize_map(record.surface.vertices, record.surface.triangles, record.sphere, o);
        spherical_from_cartesian(record);
    });
    reason += "; area finish: D_A " + short_number(finish.after.area_distortion) + " in " +
              std::to_string(finish.iterations) + " iterations";
    if (finish.after.flips > 0 || !(finish.after.area_distortion < kept.area_distortion)) {
        reason += " (kept the map before)";
        std::move(before).restore(record);
        return;
    }
    auto& r = record.optimize;  // ran: optimize.enabled, so every candidate ran the optimizer
    r.termination += "; auto finish: " + finish.termination;
    r.iterations += finish.iterations;
    r.area_bound_iterations += finish.iterations;
    r.evaluations += finish.evaluations;
    r.cg_iterations += finish.cg_iterations;
    r.objective_after = finish.objective_after;
    r.after = finish.after;
    r.seconds += finish.seconds;
}

/// param.method=auto, selection by need. The cheap path first: the harmonic map, and when its min
/// area ratio is at least auto.cluster_ratio (no cluster; flipped triangles are the optimizer's
/// to untangle), the optimizer from it; a result with 0 flips and D_A ≤ auto.area_bound is kept.
/// Otherwise the pre-detection of cluster regions decides the start: Paper III weights
/// when it finds regions, Paper II cluster resolving when the harmonic map has clusters anyway,
/// the harmonic map otherwise; each optimized, and redone with the hierarchy when the result
/// has flips or D_A above auto.area_bound (the better of the two is kept); the area finish
/// follows. Candidates after the first start only within auto.time_budget
/// (`budget`); `first_seconds` bounds the first one's optimizer (auto's retry: what is left).
///
/// The pre-detection reads only the graph (dead-end branches of the distance layers from the
/// south pole), so it also fires on blobs whose harmonic map is fine: flat, anisotropically
/// sampled or lobed convex shapes. Their Paper III start costs its solves and the optimizer's
/// iterations from a worse start for no better map; the harmonic map's own figures say whether
/// it is needed.
void auto_map(const engine::Adjacency& graph, const engine::Config& config,
              const AutoBudget& budget, engine::ObjectRecord& record,
              double first_seconds = kNoTimeLimit) {
    const auto& surface = record.surface;
    initial_map(graph, config, "harmonic", record);
    const auto harmonic = compute_map_metrics(surface.vertices, surface.triangles, record.sphere);
    std::string reason =
        "harmonic " +
        (harmonic.flips > 0 ? std::to_string(harmonic.flips) + " flips, " : std::string()) +
        "min area ratio " + short_number(harmonic.area_ratio_min);
    // optimize.enabled = false asks for the initial map itself: the pre-detection chooses it.
    // Flipped triangles without a cluster are the optimizer's to untangle.
    const bool cheap =
        config.optimize.enabled && harmonic.area_ratio_min >= config.automatic.cluster_ratio;
    std::vector<double> harmonic_sphere;
    if (cheap) {
        harmonic_sphere = record.sphere;
        optimize_stage(config, record, first_seconds);
        const engine::MapMetrics m = result_metrics(record);
        if (m.flips == 0 && m.area_distortion <= config.automatic.area_bound) {
            record.method_reason = reason + ": harmonic";
            return;
        }
    }
    ConvexWeights regions;
    timed(record, "predict", [&] {
        regions = convex_weights(graph, record.north, record.south,
                                 convex_options(config, config.convex.symmetry));
    });
    // The cheap path's result is the first candidate where no region is pre-detected (the same
    // start and optimizer would follow); before a Paper III start it is dropped.
    const bool cheap_is_first = cheap && regions.sizes.empty();
    if (cheap && !cheap_is_first) {
        reason += ": harmonic + optimize gave " + outcome_of(result_metrics(record));
        record.optimize = {};
        record.sphere = std::move(harmonic_sphere);
        spherical_from_cartesian(record);
    }
    reason += cheap_is_first ? ", " : "; ";
    if (cheap_is_first) {
        reason += "no cluster region pre-detected: harmonic";
    } else if (!regions.sizes.empty()) {
        reason += std::to_string(regions.sizes.size()) + " cluster region" +
                  (regions.sizes.size() == 1 ? "" : "s") + " pre-detected: convex";
        try {
            initial_map(graph, config, "convex", record, std::move(regions), &harmonic);
        } catch (const std::runtime_error& e) {
            // e.g. the weighted latitude left no θ-increasing date line (measured on one
            // ../shared/data object): the harmonic map instead.
            reason += std::string(" failed (") + e.what() + "): harmonic";
            record.clusters = {};
            initial_map(graph, config, "harmonic", record);
        }
    } else if (harmonic.flips == 0 && harmonic.area_ratio_min < config.automatic.cluster_ratio) {
        // A map with flipped triangles is the optimizer's to untangle, not Paper II's.
        reason += "no cluster region pre-detected: cluster_resolve";
        record.method = "cluster_resolve";  // on the harmonic map just computed
        resolve_record_clusters(graph, config, record);
    } else {
        reason += "no cluster region pre-detected: harmonic";
    }
    if (!cheap_is_first) optimize_stage(config, record, first_seconds);
    const engine::MapMetrics first = result_metrics(record);
    // optimize.enabled = false asks for the initial map itself: no hierarchy then.
    if (!config.optimize.enabled ||
        (first.flips == 0 && first.area_distortion <= config.automatic.area_bound)) {
        record.method_reason = reason;
        return;
    }
    reason += " + optimize gave " + outcome_of(first);
    if (budget.spent()) {
        record.method_reason = reason + "; " + budget.skipped("hierarchy");
        return;
    }
    reason += ": hierarchy";
    // Keep the first result in case the hierarchy does worse.
    const std::string first_method = record.method;
    MapSnapshot first_map(record);
    bool better = false;
    std::string outcome;
    try {
        hierarchy_map(graph, config, record, budget.limit());
        const engine::MapMetrics second = result_metrics(record);
        better = second.flips < first.flips ||
                 (second.flips == first.flips && second.area_distortion <= first.area_distortion);
        outcome = "D_A " + short_number(second.area_distortion) + ", " +
                  std::to_string(second.flips) + " flips";
    } catch (const std::runtime_error& e) {
        outcome = std::string("failed: ") + e.what();
    }
    if (!better) {
        reason += " (" + outcome + ": kept " + first_method + ")";
        std::move(first_map).restore(record);
    }
    // No third candidate (Paper II's cluster resolving of the harmonic map + optimize): on the
    // hard objects of bench_hard.sh's repair97 and clustered37 it was kept on 2 of 39, both
    // above D_A 0.1, and without it the area finish took one of them from the convex result to
    // 0.049 (README "The hard path").
    area_finish(config, budget, record, reason);
    record.method_reason = reason;
}

/// Flips left after every candidate of auto: auto once more with the optimizer's untangling
/// allowed more rounds (optimize.untangle_rounds, each growing the constraint weight and
/// re-embedding the tangled regions) and iterations; the result with fewer flips is kept.
/// Measured (session 11) on the 7 repaired lace-like atlas labels (85–700 voxels) that kept
/// 61–3,073 flips with the defaults: 5 map with 0 flips with 10 rounds and 3,000 iterations.
void auto_retry(const engine::Adjacency& graph, const engine::Config& config,
                const AutoBudget& budget, engine::ObjectRecord& record) {
    const auto& a = config.automatic;
    if (!config.optimize.enabled || a.retry_untangle_rounds <= config.optimize.untangle_rounds)
        return;
    const engine::MapMetrics first = result_metrics(record);
    if (first.flips == 0) return;
    if (budget.spent()) {
        record.method_reason += "; " + std::to_string(first.flips) + " flips left; " +
                                budget.skipped("auto again");
        return;
    }
    // The retry's candidates are all later ones: the first too gets only what is left.
    engine::Config stronger = config;
    stronger.optimize.untangle_rounds = a.retry_untangle_rounds;
    stronger.optimize.max_iterations =
        std::max(config.optimize.max_iterations, a.retry_max_iterations);
    const std::string reason = record.method_reason;
    const engine::HierarchyReport hierarchy = record.hierarchy;
    MapSnapshot kept(record);
    bool better = false;
    std::string outcome;
    try {
        auto_map(graph, stronger, budget, record, budget.limit());
        const engine::MapMetrics second = result_metrics(record);
        better = fewer_flips_or_lower_area_distortion(second, first);
        outcome = outcome_of(second);
    } catch (const std::runtime_error& e) {
        outcome = std::string("failed: ") + e.what();
    }
    const std::string again = reason + "; " + std::to_string(first.flips) +
                              " flips left: auto again with optimize.untangle_rounds " +
                              std::to_string(stronger.optimize.untangle_rounds) +
                              ", max_iterations " +
                              std::to_string(stronger.optimize.max_iterations) + ": ";
    if (better) {
        record.method_reason = again + record.method_reason;
    } else {
        std::move(kept).restore(record);
        record.hierarchy = hierarchy;
        record.method_reason = again + outcome + " (kept the first)";
    }
}

}  // namespace

void run_pipeline(const engine::LabelImage& image, int64_t label, const engine::Config& config,
                  engine::ObjectRecord& record, const LabelBox* box) {
    record.frame = image.frame;
    engine::VoxelMask mask;
    timed(record, "extract", [&] {
        ExtractOptions o;
        o.connectivity = config.input.connectivity;
        o.largest_component = config.extract.largest_component;
        o.fill_cavities = config.extract.fill_cavities;
        auto result = extract_object(image, label, o, box);
        mask = std::move(result.mask);
        record.extract = result.report;
    });
    if (const RepairMode mode = repair_mode_from_string(config.repair.mode).value_or(RepairMode::off);
        mode != RepairMode::off) {
        timed(record, "repair", [&] { repair_mask(mask, mode, config, record); });
    }
    timed(record, "surface", [&] {
        SurfaceOptions o;
        o.connectivity = config.input.connectivity;
        o.diagonal = config.surface.diagonal == "alternate" ? Diagonal::alternate
                                                            : Diagonal::parallel;
        o.max_vertices = config.surface.max_vertices;
        record.surface = build_surface(mask, o);
        const bool kernel = config.param.method == "starshaped" ||
                            (config.param.method == "auto" && config.automatic.starshaped);
        if (!kernel) mask = {};  // the kernel needs it
    });
    const auto& surface = record.surface;
    engine::Adjacency graph;
    timed(record, "topology", [&] {
        check_sphere_topology(surface.triangles, surface.vertex_count());
        graph = config.param.graph == "quads"
                    ? engine::edge_adjacency_from_ring(surface.ring, surface.ring_edge)
                    : engine::adjacency_from_triangles(surface.triangles, surface.vertex_count());
    });
    // auto with auto.starshaped: the star-shaped path when the kernel is not empty.
    const bool auto_starshaped = config.param.method == "auto" && config.automatic.starshaped &&
                                 try_starshaped(mask, config, record);
    if (auto_starshaped)
        record.method_reason = "star-shaped: kernel of " + std::to_string(record.kernel.voxels) +
                               " voxels";
    const bool starshaped = config.param.method == "starshaped" || auto_starshaped;
    if (starshaped) {
        if (!auto_starshaped && !try_starshaped(mask, config, record))
            throw engine::InvalidInput(
                "not star-shaped: the kernel is empty (" + std::to_string(record.kernel.applied) +
                " of " + std::to_string(record.kernel.half_spaces) +
                " half-spaces applied, kernel.tolerance " +
                std::to_string(config.kernel.tolerance) + ")");
        mask = {};
        optimize_stage(config, record);
    } else {
        mask = {};
        find_record_poles(graph, record);
        const std::string& method = config.param.method;
        if (method == "auto") {
            const AutoBudget budget(config.automatic.time_budget);
            auto_map(graph, config, budget, record);
            auto_retry(graph, config, budget, record);
        } else if (method == "hierarchy") {
            hierarchy_map(graph, config, record);
        } else {
            initial_map(graph, config, method, record);
            optimize_stage(config, record);
        }
    }
    timed(record, "metrics", [&] {
        // optimize_map already measured its result; the harmonic map is measured here.
        // The radial map was measured by try_starshaped.
        if (record.optimize.ran)
            record.metrics = record.optimize.after;
        else if (!starshaped)
            record.metrics =
                compute_map_metrics(surface.vertices, surface.triangles, record.sphere);
        // A map with a flipped triangle is not a bijection: never a success.
        if (record.metrics.flips > 0)
            throw engine::NumericalError(
                "sphere map has " + std::to_string(record.metrics.flips) + " flipped triangles" +
                (record.optimize.ran ? " after optimization (" + record.optimize.termination + ")"
                                     : " (optimization off)"));
    });
    timed(record, "sh_fit", [&] {
        ShFitOptions o;
        o.degree = fit_degree(surface.vertex_count(), config.sh.degree);
        o.regularization = config.sh.regularization;
        auto fit = starshaped ? fit_starshaped(record, config, o)
                              : fit_sh(record.sphere, surface.vertices, o);
        record.sh_degree = fit.degree;
        record.coefficients = std::move(fit.coefficients);
    });
    timed(record, "reconstruction", [&] {
        const auto& sp = image.frame.spacing;
        const double voxel_size = std::cbrt(sp[0] * sp[1] * sp[2]);
        const SphereMesh mesh = icosphere(config.sh.reconstruction_level);
        std::vector<int32_t> degrees;
        for (int64_t d : config.sh.error_degrees)  // an object fitted at a lower degree skips some
            if (d <= record.sh_degree) degrees.push_back(static_cast<int32_t>(d));
        auto errors = reconstruction_errors(surface.vertices, surface.triangles, record.sphere,
                                            record.coefficients, record.sh_degree, degrees,
                                            voxel_size, record.extract.voxel_volume);
        const auto meshes = reconstruct_degrees(record.coefficients, record.sh_degree, mesh, degrees);
        for (size_t k = 0; k < degrees.size(); ++k) {
            auto& e = errors[k];
            e.mesh_volume = meshes[k].volume;
            e.mesh_area = meshes[k].area;
            e.mesh_volume_rel_error =
                (meshes[k].volume - record.extract.voxel_volume) / record.extract.voxel_volume;
            record.reconstruction.push_back(e);
        }
    });
    if (config.descriptors.enabled)
        timed(record, "descriptors", [&] { describe_object(record, descriptor_options(config)); });
    record.failed_stage = "check";
    check_record_finite(record);
    record.failed_stage.clear();
}

void check_record_finite(const engine::ObjectRecord& record) {
    auto fail = [](const std::string& what) {
        throw engine::NumericalError("non-finite result refused: " + what);
    };
    auto all_finite = [&](const auto& v, const char* name) {
        for (size_t i = 0; i < v.size(); ++i)
            if (!std::isfinite(v[i])) fail(std::string(name) + "[" + std::to_string(i) + "] = " +
                                           std::to_string(v[i]));
    };
    const auto& u = record.sphere;
    if (u.size() != record.surface.vertices.size() || u.empty())
        fail("sphere has " + std::to_string(u.size() / 3) + " points for " +
             std::to_string(record.surface.vertex_count()) + " vertices");
    all_finite(u, "sphere");
    for (size_t i = 0; i + 2 < u.size(); i += 3) {
        const double len = std::sqrt(u[i] * u[i] + u[i + 1] * u[i + 1] + u[i + 2] * u[i + 2]);
        if (std::abs(len - 1.0) > 1e-6)
            fail("sphere point " + std::to_string(i / 3) + " has length " + std::to_string(len));
    }
    all_finite(record.theta, "theta");
    all_finite(record.phi, "phi");
    all_finite(record.coefficients, "coefficients");
    all_finite(record.normalized_coefficients, "normalized_coefficients");
    all_finite(record.descriptors, "descriptors");
    const auto& m = record.metrics;
    for (const auto& [name, value] :
         {std::pair<const char*, double>{"spherical_area_sum", m.spherical_area_sum},
          {"area_distortion", m.area_distortion},
          {"area_ratio_min", m.area_ratio_min},
          {"area_ratio_max", m.area_ratio_max},
          {"length_distortion", m.length_distortion},
          {"surface_area", m.surface_area}})
        if (!std::isfinite(value)) fail(std::string("metrics.") + name + " = " + std::to_string(value));
    for (const auto& e : record.reconstruction)
        if (!std::isfinite(e.rms) || !std::isfinite(e.max))
            fail("reconstruction error at degree " + std::to_string(e.degree));
}

}  // namespace voxsphere::stages
