// `voxsphere report STORE --out DIR`: the HTML report of a run (issue #10). The C++ side reads
// the store, evaluates what only it can (the SH reconstructions at three degrees with
// stages/reconstruct, the harmonic initial map with the latitude/longitude stages) into
// DIR/meshes/, writes the manifest DIR/report.json (the `inspect --json` rows plus those files)
// and runs scripts/report.py (matplotlib) which draws the pictures and writes DIR/index.html.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "apps/commands.h"
#include "apps/compare.h"
#include "apps/python_script.h"
#include "apps/row_json.h"
#include "engine/errors.h"
#include "engine/graph_util.h"
#include "io/mesh_io.h"
#include "io/store.h"
#include "stages/latitude.h"
#include "stages/longitude.h"
#include "stages/metrics.h"
#include "stages/poles.h"
#include "stages/reconstruct.h"
#include "stages/sh_fit.h"

namespace voxsphere::apps {

namespace fs = std::filesystem;

std::vector<int32_t> report_degrees(int32_t fitted) {
    if (fitted < 0) return {};
    std::vector<int32_t> d;
    if (fitted >= 20)
        d = {5, 10, 20};
    else
        d = {std::max(1, fitted / 4), std::max(1, fitted / 2), fitted};
    for (auto& L : d) L = std::min(L, fitted);
    d.erase(std::unique(d.begin(), d.end()), d.end());
    return d;
}

namespace {

/// A file-name prefix for an object id (ids may hold any character).
std::string file_safe(const std::string& id) {
    std::string s = id;
    for (char& c : s)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.'))
            c = '_';
    return s.empty() || s[0] == '.' ? "_" + s : s;
}

/// three.js's classic-script build for the optional 3D view: $VOXSPHERE_THREE_JS, or the copy
/// scripts/setup.sh installed with npm (the path CMake was given); empty when neither exists.
fs::path find_three_js() {
    std::error_code ec;
    for (const char* p : {static_cast<const char*>(std::getenv("VOXSPHERE_THREE_JS")),
                          static_cast<const char*>(VOXSPHERE_THREE_JS)})
        if (p != nullptr && *p != '\0' && fs::is_regular_file(p, ec)) return p;
    return {};
}

/// The harmonic initial map (thesis §2.2.2) of a stored surface, from the stored poles, with
/// the store's graph choice: the map the optimizer (or cluster resolving) started from is not
/// kept in the store, so it is computed again for the pictures.
std::vector<double> harmonic_map(const engine::ObjectRecord& record,
                                 const engine::Config& config) {
    const auto& s = record.surface;
    const engine::Adjacency graph =
        config.param.graph == "quads"
            ? engine::edge_adjacency_from_ring(s.ring, s.ring_edge)
            : engine::adjacency_from_triangles(s.triangles, s.vertex_count());
    int32_t north = record.north, south = record.south;
    if (north < 0 || south < 0 || north == south) {
        const auto poles = stages::find_poles(graph);
        north = poles.north;
        south = poles.south;
    }
    stages::HarmonicOptions o;
    o.solver = s.vertex_count() >= 200'000 ? stages::LinearSolver::cholmod
                                           : stages::LinearSolver::cholesky;
    const auto lat = stages::solve_latitude(graph, north, south, o);
    const auto lon = stages::solve_longitude(graph, lat.theta, north, south, o);
    return stages::spherical_to_cartesian(lat.theta, lon.phi);
}

/// The figures of another map of a stored object under inspect --json's names, for the
/// per-object trade-off picture: D_A, D_L, stretch, and the fit (the stored degree and
/// regularization) with its vertex and held-back errors at the stored error degrees.
nlohmann::json map_figures(const engine::ObjectRecord& record, const std::vector<double>& map,
                           const engine::Config& config) {
    const auto& s = record.surface;
    nlohmann::json j;
    put_map_metrics(j, stages::compute_map_metrics(s.vertices, s.triangles, map));
    if (record.sh_degree < 0 || record.reconstruction.empty()) return j;
    stages::ShFitOptions o;
    o.degree = record.sh_degree;
    o.regularization = config.sh.regularization;
    const auto fit = stages::fit_sh(map, s.vertices, o);
    std::vector<int32_t> degrees;
    for (const auto& e : record.reconstruction) degrees.push_back(e.degree);
    const auto& sp = record.frame.spacing;
    const auto errors = stages::reconstruction_errors(
        s.vertices, s.triangles, map, fit.coefficients, fit.degree, degrees,
        std::cbrt(sp[0] * sp[1] * sp[2]), record.extract.voxel_volume);
    for (const auto& e : errors) {
        const std::string d = std::to_string(e.degree);
        j["reconstruction_rms_voxels_L" + d] = json_number(e.rms_voxels);
        j["heldback_rms_voxels_L" + d] = json_number(e.heldback_rms_voxels);
    }
    return j;
}

}  // namespace

int report_command(const ReportRequest& request) {
    const auto start = std::chrono::steady_clock::now();
    try {
        const io::StoreReader store(request.store);
        const engine::Config config =
            engine::parse_config(store.config_toml(), request.store + ": config");
        const auto& index = store.index();
        std::set<std::string> wanted(request.ids.begin(), request.ids.end());
        for (const auto& id : wanted)
            if (store.find(id) < 0)
                throw engine::InvalidInput(request.store + ": no object '" + id + "'");

        const fs::path out(request.out_dir);
        std::error_code ec;
        // img/ and meshes/ are the report's own: no pictures of an earlier report stay behind.
        fs::remove_all(out / "img", ec);
        fs::remove_all(out / "meshes", ec);
        fs::remove_all(out / "compare", ec);
        fs::create_directories(out / "meshes", ec);
        if (ec)
            throw engine::IoError(request.out_dir + ": cannot create folder (" + ec.message() +
                                  ")");
        const stages::SphereMesh sphere = stages::icosphere(request.level);

        nlohmann::json manifest;
        manifest["store"] = fs::absolute(request.store).string();
        manifest["software_version"] = store.software_version();
        manifest["store_created"] = store.created();
        manifest["icosphere_level"] = request.level;
        manifest["objects"] = nlohmann::json::array();
        fs::remove(out / "three.min.js", ec);
        if (request.view3d) {
            if (const fs::path three = find_three_js(); !three.empty()) {
                fs::copy_file(three, out / "three.min.js", ec);
                if (ec)
                    throw engine::IoError((out / "three.min.js").string() + ": cannot copy " +
                                          three.string() + " (" + ec.message() + ")");
                manifest["three_js"] = "three.min.js";
            } else if (!request.quiet) {
                std::fprintf(stderr, "voxsphere: report: no three.min.js (scripts/setup.sh "
                                     "installs it with npm): no interactive 3D view\n");
            }
        }
        std::set<std::string> prefixes;
        for (size_t i = 0; i < index.size(); ++i) {
            const auto& r = index[i];
            if (!wanted.empty() && !wanted.count(r.id)) continue;
            const bool done = r.status == "done";
            const engine::ObjectRecord record = store.read_object(r.id, done);
            nlohmann::json o;
            o["index"] = i;
            o["row"] = row_json(r, record.timings);
            std::string prefix = file_safe(r.id);
            if (!prefixes.insert(prefix).second) prefixes.insert(prefix += "_" + std::to_string(i));
            o["prefix"] = prefix;
            o["reconstructions"] = nlohmann::json::array();
            if (done && record.sh_degree >= 0) {
                for (const int32_t L : report_degrees(record.sh_degree)) {
                    const auto rec =
                        stages::reconstruct(record.coefficients, record.sh_degree, sphere, {L});
                    const std::string file =
                        "meshes/" + prefix + ".reconstruction_L" + std::to_string(L) + ".ply";
                    io::write_mesh((out / file).string(), io::MeshFormat::ply, rec.vertices,
                                   rec.triangles);
                    o["reconstructions"].push_back({{"degree", L}, {"file", file}});
                }
            }
            // The harmonic map, unless the stored map is that map.
            const bool stored_is_harmonic = r.method == "harmonic" && !r.optimize.ran;
            if (done && request.initial_map && !stored_is_harmonic) {
                try {
                    const auto u = harmonic_map(record, config);
                    const std::string file = "meshes/" + prefix + ".harmonic.sphere.ply";
                    io::write_mesh((out / file).string(), io::MeshFormat::ply, u,
                                   record.surface.triangles);
                    o["harmonic_map"] = file;
                    try {
                        o["harmonic_figures"] = map_figures(record, u, config);
                    } catch (const std::exception& e) {  // the picture of the map still shows
                        o["harmonic_figures_error"] = e.what();
                    }
                } catch (const std::exception& e) {
                    o["harmonic_map_error"] = e.what();
                }
            }
            manifest["objects"].push_back(std::move(o));
        }
        if (!request.compare.empty()) {
            std::vector<std::string> stores{request.store};
            stores.insert(stores.end(), request.compare.begin(), request.compare.end());
            const std::string baseline = request.baseline.empty() ? request.store : request.baseline;
            if (!write_comparison(compare_stores(stores, baseline, {}), (out / "compare").string()))
                return kExitError;
            manifest["comparison"] = {{"json", "compare/compare.json"},
                                      {"pictures", "compare/pictures.json"}};
        }
        const fs::path manifest_path = out / "report.json";
        {
            std::ofstream f(manifest_path);
            f << manifest.dump(1) << '\n';
            f.close();
            if (!f) throw engine::IoError(manifest_path.string() + ": write failed");
        }
        if (!run_script("report.py", manifest_path.string(), "report")) return kExitError;
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (!request.quiet)
            std::fprintf(stderr, "voxsphere: report of %zu objects in %.1f s\n",
                         manifest["objects"].size(), seconds);
        std::printf("report: %s\n", (out / "index.html").string().c_str());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
