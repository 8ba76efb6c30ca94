// `voxsphere evaluate SURFACE SPHERE`: the metrics of a sphere map made by any tool (SPHARM-PDM's
// _surf.vtk + _para.vtk, or any pair of meshes with the same vertices), computed by the same
// functions as the store's (stages/metrics.h, stages/sh_fit.h).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/commands.h"
#include "apps/row_json.h"
#include "engine/config.h"
#include "engine/errors.h"
#include "io/mesh_io.h"
#include "stages/metrics.h"
#include "stages/sh_fit.h"
#include "stages/topology.h"

namespace voxsphere::apps {

MapEvaluation evaluate_map(const std::string& surface_path, const std::string& sphere_path,
                           int32_t degree) {
    MapEvaluation e;
    io::MeshData surface = io::read_mesh(surface_path);
    const io::MeshData sphere = io::read_mesh(sphere_path);
    const size_t nv = surface.vertices.size() / 3;
    if (sphere.vertices.size() != surface.vertices.size())
        throw engine::InvalidInput(sphere_path + ": " + std::to_string(sphere.vertices.size() / 3) +
                                   " points for the surface's " + std::to_string(nv) + " (" +
                                   surface_path + ")");
    if (!sphere.triangles.empty() && sphere.triangles != surface.triangles)
        throw engine::InvalidInput(sphere_path + ": its cells differ from the surface's (" +
                                   surface_path + "): not a map of that mesh");
    e.vertices = static_cast<int64_t>(nv);
    e.triangles = static_cast<int64_t>(surface.triangles.size() / 3);
    for (const double v : surface.vertices)
        if (!std::isfinite(v)) throw engine::InvalidInput(surface_path + ": a non-finite point");
    try {
        (void)stages::check_sphere_topology(surface.triangles, static_cast<int32_t>(nv));
    } catch (const engine::TopologyError& t) {
        throw engine::TopologyError(surface_path + ": " + t.what());
    }
    // The map's points as unit vectors; how far the file's points were from the sphere.
    std::vector<double> unit = sphere.vertices;
    for (size_t i = 0; i < nv; ++i) {
        double* u = &unit[3 * i];
        const double n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        if (!(n > 0.0) || !std::isfinite(n))
            throw engine::InvalidInput(sphere_path + ": point " + std::to_string(i) +
                                       " is zero or not finite: not a sphere map");
        e.max_radius_deviation = std::max(e.max_radius_deviation, std::abs(n - 1.0));
        for (size_t k = 0; k < 3; ++k) u[k] /= n;
    }
    // Our metrics count a flip against outward triangles: inward ones (a negative volume) are
    // reversed in both meshes, which share them.
    e.volume = stages::mesh_volume(surface.vertices, surface.triangles);
    if (e.volume < 0.0) {
        e.reversed = true;
        e.volume = -e.volume;
        for (size_t t = 0; t < surface.triangles.size(); t += 3)
            std::swap(surface.triangles[t + 1], surface.triangles[t + 2]);
    }
    e.metrics = stages::compute_map_metrics(surface.vertices, surface.triangles, unit);
    // The fit as the pipeline's sh_fit stage makes it: its degree cap, the default regularization.
    stages::ShFitOptions o;
    o.degree = stages::fit_degree(static_cast<int64_t>(nv),
                                  degree < 0 ? engine::Config{}.sh.degree : degree);
    o.regularization = engine::Config{}.sh.regularization;
    const auto fit = stages::fit_sh(unit, surface.vertices, o);
    e.degree = fit.degree;
    e.error = stages::reconstruction_error(surface.vertices, surface.triangles, unit,
                                           fit.coefficients, fit.degree, fit.degree, 1.0, e.volume);
    return e;
}

int evaluate_command(const std::string& surface_path, const std::string& sphere_path,
                     int32_t degree, bool json) {
    const MapEvaluation e = evaluate_map(surface_path, sphere_path, degree);
    const auto& m = e.metrics;
    if (json) {
        nlohmann::json j;
        j["surface"] = surface_path;
        j["sphere"] = sphere_path;
        j["vertices"] = e.vertices;
        j["triangles"] = e.triangles;
        j["triangles_reversed"] = e.reversed;
        j["max_radius_deviation"] = json_number(e.max_radius_deviation);
        put_map_metrics(j, m);
        j["volume"] = json_number(e.volume);
        j["sh_degree"] = e.degree;
        j["sh_rms"] = json_number(e.error.rms);
        j["sh_max"] = json_number(e.error.max);
        j["sh_volume_rel_error"] = json_number(e.error.volume_rel_error);
        j["sh_heldback_rms"] = json_number(e.error.heldback_rms);
        j["sh_heldback_max"] = json_number(e.error.heldback_max);
        std::printf("%s\n", j.dump().c_str());
        return kExitOk;
    }
    std::printf("%s + %s: %lld vertices, %lld triangles%s\n", surface_path.c_str(),
                sphere_path.c_str(), static_cast<long long>(e.vertices),
                static_cast<long long>(e.triangles),
                e.reversed ? " (inward: reversed to outward)" : "");
    std::printf("  sphere points: max | |u| - 1 | %.3g (normalized)\n", e.max_radius_deviation);
    std::printf("  flips %lld, sum of spherical areas %.6f (4 pi = %.6f)\n",
                static_cast<long long>(m.flips), m.spherical_area_sum, 4.0 * M_PI);
    std::printf("  D_A %.4f, area ratio %.3g .. %.3g, outside [1/2, 2] %.2f %%, D_L %.4f\n",
                m.area_distortion, m.area_ratio_min, m.area_ratio_max,
                100.0 * m.area_ratio_outside, m.length_distortion);
    std::printf("  stretch (surface scaled to 4 pi): L2 %.4f, Linf %.4g\n", m.stretch_l2,
                m.stretch_linf);
    std::printf("  SH fit at degree %d: RMS %.4g, max %.4g (surface units), volume %+.3f %%\n",
                e.degree, e.error.rms, e.error.max, 100.0 * e.error.volume_rel_error);
    std::printf("  held back (triangle centroids): RMS %.4g, max %.4g (surface units)\n",
                e.error.heldback_rms, e.error.heldback_max);
    return kExitOk;
}

}  // namespace voxsphere::apps
