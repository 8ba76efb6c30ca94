#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "apps/analysis.h"
#include "apps/commands.h"
#include "engine/errors.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "io/store.h"
#include "stages/reconstruct.h"
#include "stages/sh_fit.h"

namespace voxsphere::apps {

namespace {

std::string group_key(const io::IndexRow& r, const std::string& column) {
    if (column == "label") return std::to_string(r.label);
    if (column == "method") return r.method;
    if (column == "source") return io::file_stem(r.source);
    // Any other name: a metadata column of the manifest (issue #8).
    const auto metadata = nlohmann::json::parse(r.metadata.empty() ? "{}" : r.metadata, nullptr,
                                                /*allow_exceptions=*/false);
    if (metadata.is_object() && metadata.contains(column)) {
        const auto& v = metadata[column];
        return v.is_string() ? v.get<std::string>() : v.dump();
    }
    throw engine::InvalidInput("--group-by: object '" + r.id + "' has no column '" + column +
                               "' (label, source, method, or a manifest column)");
}

/// A group name usable in a file name.
std::string file_safe(std::string s) {
    for (char& c : s)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.'))
            c = '_';
    return s.empty() ? "_" : s;
}

struct Group {
    int32_t degree = 1 << 30;  ///< the lowest fitted degree in the group: all truncated to it
    std::vector<std::string> ids;
    std::vector<double> sum;
};

}  // namespace

std::vector<GroupMean> group_means(const io::StoreReader& store, const std::string& path,
                                   const std::string& group_by, int32_t level) {
    std::map<std::string, Group> groups;
    for (const auto& r : store.index()) {
        if (r.status != "done" || r.normalized_count == 0) continue;
        Group& g = groups[group_key(r, group_by)];
        g.degree = std::min(g.degree, r.sh_degree);
        g.ids.push_back(r.id);
    }
    if (groups.empty())
        throw engine::InvalidInput(path + ": no done object with normalized "
                                   "coefficients (descriptors.enabled)");
    if (level < 0)
        level = engine::parse_config(store.config_toml(), path + ": config").sh.reconstruction_level;
    const stages::SphereMesh sphere = stages::icosphere(level);
    std::vector<GroupMean> means;
    for (auto& [key, g] : groups) {
        const auto rows = static_cast<size_t>(stages::sh_count(g.degree));
        g.sum.assign(3 * rows, 0.0);
        for (const auto& id : g.ids) {
            const engine::ObjectRecord rec = store.read_object(id);
            for (size_t i = 0; i < 3 * rows; ++i) g.sum[i] += rec.normalized_coefficients[i];
        }
        for (double& v : g.sum) v /= static_cast<double>(g.ids.size());
        GroupMean m;
        m.group = key;
        m.degree = g.degree;
        m.mean = stages::reconstruct(g.sum, g.degree, sphere, {g.degree});
        m.ids = std::move(g.ids);
        m.coefficients = std::move(g.sum);
        means.push_back(std::move(m));
    }
    return means;
}

int stats_command(const StatsRequest& request) {
    namespace fs = std::filesystem;
    try {
        const io::StoreReader store(request.store);
        const auto means = group_means(store, request.store, request.group_by, request.level);
        const io::MeshFormat format = io::parse_mesh_format(request.format);
        if (!request.out_dir.empty()) fs::create_directories(request.out_dir);
        if (!request.json)
            std::printf("%-24s  %7s  %6s  %14s  %14s\n", request.group_by.c_str(), "objects",
                        "degree", "mean_volume", "mean_area");
        for (const auto& g : means) {
            const auto& mean = g.mean;
            if (request.json) {
                nlohmann::json j;
                j["group"] = g.group;
                j["objects"] = g.ids.size();
                j["degree"] = g.degree;
                j["mean_volume"] = mean.volume;
                j["mean_area"] = mean.area;
                j["ids"] = g.ids;
                std::printf("%s\n", j.dump().c_str());
            } else {
                std::printf("%-24s  %7zu  %6d  %14.6g  %14.6g\n", g.group.c_str(), g.ids.size(),
                            g.degree, mean.volume, mean.area);
            }
            if (!request.out_dir.empty()) {
                const fs::path dir(request.out_dir);
                const std::string stem = request.group_by + "_" + file_safe(g.group);
                io::write_coefficients_csv((dir / (stem + ".mean.coefficients.csv")).string(),
                                           g.coefficients, g.degree);
                io::write_mesh((dir / (stem + ".mean_L" + std::to_string(g.degree) + "." +
                                       request.format))
                                   .string(),
                               format, mean.vertices, mean.triangles);
            }
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
