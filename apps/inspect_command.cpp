#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/row_json.h"
#include "io/run_store.h"
#include "io/store.h"

namespace voxsphere::apps {

nlohmann::json json_number(double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
}

void put_map_metrics(nlohmann::json& j, const engine::MapMetrics& m) {
    j["flips"] = m.flips;
    j["spherical_area_sum"] = json_number(m.spherical_area_sum);
    j["area_distortion"] = json_number(m.area_distortion);
    j["area_ratio_min"] = json_number(m.area_ratio_min);
    j["area_ratio_max"] = json_number(m.area_ratio_max);
    j["area_ratio_outside"] = json_number(m.area_ratio_outside);
    j["length_distortion"] = json_number(m.length_distortion);
    j["surface_area"] = json_number(m.surface_area);
    // null in stores written before the stretch was measured (format version < 10)
    j["stretch_l2"] = json_number(m.stretch_l2);
    j["stretch_linf"] = json_number(m.stretch_linf);
}

nlohmann::json row_json(const io::IndexRow& r,
                        const std::vector<engine::StageTiming>& timings) {
    nlohmann::json j;
    j["id"] = r.id;
    j["source"] = r.source;
    j["label"] = r.label;
    j["status"] = r.status;
    j["reason"] = r.reason;
    j["failed_stage"] = r.failed_stage;
    j["method"] = r.method;
    // Provenance (issue #8): the manifest row's other columns, the MPI rank and host.
    j["metadata"] = nlohmann::json::object();
    if (!r.metadata.empty()) {
        j["metadata"] = nlohmann::json::parse(r.metadata, nullptr, /*allow_exceptions=*/false);
        if (j["metadata"].is_discarded()) j["metadata"] = r.metadata;
    }
    j["rank"] = r.rank;
    j["host"] = r.host;
    j["vertices"] = r.vertices;
    j["triangles"] = r.triangles;
    j["sh_degree"] = r.sh_degree;
    put_map_metrics(j, r.metrics);
    const auto& o = r.optimize;
    j["optimized"] = o.ran;
    if (o.ran) {
        j["optimize_objective"] = o.objective;
        j["optimize_variables"] = o.variables;
        j["optimize_solver"] = o.solver;
        j["optimize_termination"] = o.termination;
        j["optimize_iterations"] = o.iterations;
        j["optimize_free_iterations"] = o.free_iterations;
        j["optimize_cg_iterations"] = o.cg_iterations;
        j["optimize_untangle_iterations"] = o.untangle_iterations;
        j["optimize_area_bound_iterations"] = o.area_bound_iterations;
        j["optimize_seconds"] = json_number(o.seconds);
        j["initial_flips"] = o.before.flips;
        j["initial_area_distortion"] = json_number(o.before.area_distortion);
        j["initial_area_ratio_min"] = json_number(o.before.area_ratio_min);
        j["initial_area_ratio_max"] = json_number(o.before.area_ratio_max);
        j["initial_length_distortion"] = json_number(o.before.length_distortion);
    }
    const auto& c = r.clusters;
    if (c.ran) {
        j["cluster_method"] = c.method;
        j["clusters"] = c.clusters;
        j["cluster_sizes"] = r.cluster_sizes;
        j["clusters_after"] = c.clusters_after;
        j["cluster_rounds"] = c.rounds;
        j["cluster_transforms"] = c.transforms;
        j["cluster_rejected"] = c.rejected;
        j["cluster_flips_before"] = c.flips_before;
        j["cluster_flips_after"] = c.flips_after;
        j["cluster_reembedded"] = c.reembedded;
        j["cluster_resolved"] = c.resolved;
        j["cluster_relaxed"] = c.relaxed;
        j["cluster_area_ratio_min_before"] = json_number(c.area_ratio_min_before);
        j["cluster_area_ratio_min_after"] = json_number(c.area_ratio_min_after);
        j["cluster_area_ratio_max_before"] = json_number(c.area_ratio_max_before);
        j["cluster_area_ratio_max_after"] = json_number(c.area_ratio_max_after);
        j["cluster_uniform_edge_length"] = json_number(c.uniform_edge_length);
        j["cluster_edge_length"] = json_number(c.cluster_edge_length);
    }
    if (!r.method_reason.empty()) j["method_reason"] = r.method_reason;
    const auto& h = r.hierarchy;
    if (h.ran) {
        j["hierarchy_levels"] = h.levels;
        j["hierarchy_cluster_vertices"] = h.cluster_vertices;
        j["hierarchy_clusters_left"] = h.clusters_left;
        j["hierarchy_refused"] = h.refused;
        j["hierarchy_build_seconds"] = json_number(h.build_seconds);
        j["hierarchy_vertices"] = r.hierarchy_vertices;
        j["hierarchy_flips_inserted"] = r.hierarchy_flips_inserted;
        j["hierarchy_flips"] = r.hierarchy_flips;
        j["hierarchy_area_distortion"] = r.hierarchy_area_distortion;
        j["hierarchy_iterations"] = r.hierarchy_iterations;
        j["hierarchy_seconds"] = r.hierarchy_seconds;
    }
    const auto& e = r.extract;
    j["voxels"] = e.object_voxels;
    j["voxel_volume"] = json_number(e.voxel_volume);
    j["components"] = e.components;
    j["removed_voxels"] = e.removed_voxels;
    j["cavities"] = e.cavities;
    j["filled_voxels"] = e.filled_voxels;
    j["seconds"] = json_number(r.total_seconds);
    j["north"] = r.north;
    j["south"] = r.south;
    j["split_vertices"] = r.split_vertices;
    j["midpoint_vertices"] = r.midpoint_vertices;
    if (const auto& k = r.kernel; k.computed) {  // param.method=starshaped
        j["star_shaped"] = k.star_shaped;
        j["kernel_voxels"] = k.voxels;
        j["kernel_boundary_voxels"] = k.boundary_voxels;
        j["kernel_half_spaces"] = k.half_spaces;
        j["kernel_applied"] = k.applied;
        j["kernel_early_removed"] = k.early_removed;
        j["radial_flips"] = k.radial_flips;
        j["radial_repaired_vertices"] = k.repaired_vertices;
        j["kernel_centre"] = {json_number(k.centre[0]), json_number(k.centre[1]), json_number(k.centre[2])};
        j["kernel_centre_index"] = {json_number(k.centre_index[0]), json_number(k.centre_index[1]),
                                    json_number(k.centre_index[2])};
    }
    if (const auto& p = r.repair; p.ran) {  // topology repair (issue #9)
        j["repair_mode"] = p.mode;
        j["repaired"] = p.repaired;
        j["repair_euler_before"] = p.euler_before;
        j["repair_handles_before"] = p.handles_before;
        j["repair_cavities_before"] = p.cavities_before;
        j["repair_voxels_before"] = p.voxels_before;
        j["repair_voxels_added"] = p.voxels_added;
        j["repair_voxels_removed"] = p.voxels_removed;
        j["repair_pieces"] = p.pieces;
        j["repair_pinches_left"] = p.pinches_left;
        j["repair_dice"] = json_number(p.dice);
        j["repair_changed_fraction"] = json_number(p.changed_fraction);
        j["repair_seconds"] = json_number(p.seconds);
    }
    for (const auto& rec : r.reconstruction) {
        const std::string d = std::to_string(rec.degree);
        j["reconstruction_rms_L" + d] = json_number(rec.rms);
        j["reconstruction_max_L" + d] = json_number(rec.max);
        j["reconstruction_rms_voxels_L" + d] = json_number(rec.rms_voxels);
        j["reconstruction_max_voxels_L" + d] = json_number(rec.max_voxels);
        j["volume_rel_error_L" + d] = json_number(rec.volume_rel_error);
        j["mesh_volume_L" + d] = json_number(rec.mesh_volume);
        j["mesh_area_L" + d] = json_number(rec.mesh_area);
        j["mesh_volume_rel_error_L" + d] = json_number(rec.mesh_volume_rel_error);
        j["heldback_rms_L" + d] = json_number(rec.heldback_rms);
        j["heldback_max_L" + d] = json_number(rec.heldback_max);
        j["heldback_rms_voxels_L" + d] = json_number(rec.heldback_rms_voxels);
        j["heldback_max_voxels_L" + d] = json_number(rec.heldback_max_voxels);
    }
    nlohmann::json stage_seconds = nlohmann::json::object();
    // A stage that ran more than once (auto's candidates, its retry) counts with its sum.
    for (const auto& t : timings)
        stage_seconds[t.stage] = stage_seconds.value(t.stage, 0.0) + t.seconds;
    j["stage_seconds"] = stage_seconds;
    j["peak_rss_bytes"] = timings.empty() ? 0 : timings.back().peak_rss_bytes;
    for (const auto* rep : {&r.latitude_report, &r.longitude_report}) {
        const std::string name = rep == &r.latitude_report ? "latitude" : "longitude";
        j[name + "_solver"] = rep->solver;
        j[name + "_iterations"] = rep->iterations;
        j[name + "_residual"] = json_number(rep->residual);
    }
    return j;
}

namespace {

std::string fmt(double v, const char* f = "%.3g") {
    if (!std::isfinite(v)) return "-";
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}


void print_table(const io::StoreReader& store) {
    std::printf("%-24s %-7s %-9s %8s %8s %6s %8s %9s %9s %8s %8s %10s %10s %8s\n", "id",
                "status", "method", "vertices", "triangles", "flips", "D_A", "r_min", "r_max",
                "D_L", "stretch", "rms_vox", "held_vox", "seconds");
    for (const auto& r : store.index()) {
        if (r.status != "done") {
            std::printf("%-24s %-7s %s: %s\n", r.id.c_str(), r.status.c_str(),
                        r.failed_stage.c_str(), r.reason.c_str());
            continue;
        }
        const bool errors = !r.reconstruction.empty();
        const double rms = errors ? r.reconstruction.back().rms_voxels : engine::kNaN;
        const double held = errors ? r.reconstruction.back().heldback_rms_voxels : engine::kNaN;
        const auto& m = r.metrics;
        std::printf("%-24s %-7s %-9s %8lld %8lld %6lld %8s %9s %9s %8s %8s %10s %10s %8s\n",
                    r.id.c_str(), r.status.c_str(), r.method.c_str(),
                    static_cast<long long>(r.vertices), static_cast<long long>(r.triangles),
                    static_cast<long long>(m.flips), fmt(m.area_distortion).c_str(),
                    fmt(m.area_ratio_min).c_str(), fmt(m.area_ratio_max).c_str(),
                    fmt(m.length_distortion).c_str(), fmt(m.stretch_l2, "%.4g").c_str(),
                    fmt(rms).c_str(), fmt(held).c_str(), fmt(r.total_seconds, "%.3f").c_str());
    }
    std::printf("(D_A area distortion, r = area ratios, D_L length distortion, stretch = L2 "
                "stretch (1: isometric up to scale), rms_vox / held_vox = reconstruction RMS in "
                "voxels at the vertices / at the held-back triangle centroids, highest error "
                "degree; - = not in the store)\n");
}

}  // namespace

void print_metrics_table(const std::string& path) { print_table(io::StoreReader(path)); }

int inspect_command(const std::string& path, const std::string& id, bool json) {
    try {
        io::StoreReader store(path);
        // Objects an interrupted run committed but did not merge yet (io/run_store.h).
        if (const auto parts = io::pending_parts(path, store.generation()); !parts.empty())
            std::fprintf(stderr,
                         "voxsphere: %s: %zu more objects are committed in %s but not merged "
                         "yet: run the same command again, or voxsphere compact %s\n",
                         path.c_str(), parts.size(), io::parts_folder(path).c_str(),
                         path.c_str());
        if (!json && id.empty()) {
            std::printf("store %s: format %d, voxsphere %s, %zu objects\n", path.c_str(),
                        store.format_version(), store.software_version().c_str(),
                        store.index().size());
            const auto names = io::experiments(path);
            if (!names.empty()) {
                std::printf("experiments:");
                for (const auto& n : names)
                    std::printf(" %s (%s)", n.c_str(), io::experiment_path(path, n).c_str());
                std::printf("\n");
            }
            print_table(store);
            return kExitOk;
        }
        bool found = false;
        for (const auto& r : store.index()) {
            if (!id.empty() && r.id != id) continue;
            found = true;
            // Everything but the stage timings is in the index row.
            const auto j = row_json(r, store.read_object(r.id, /*with_arrays=*/false).timings);
            std::printf("%s\n", json ? j.dump().c_str() : j.dump(2).c_str());
        }
        if (!found) {
            std::fprintf(stderr, "voxsphere: %s: no object '%s'\n", path.c_str(), id.c_str());
            return kExitError;
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
