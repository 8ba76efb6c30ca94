#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include "apps/commands.h"
#include "apps/spharm_export.h"
#include "engine/errors.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "io/store.h"
#include "stages/reconstruct.h"
#include "stages/kernel.h"
#include "stages/sh_fit.h"

namespace voxsphere::apps {

namespace {

namespace fs = std::filesystem;

/// Writes the voxels #K×3 (source image indices) as a 0/1 mask cropped to their bounding box,
/// placed in the source image's physical frame.
void write_voxel_list_mask(const engine::ImageFrame& frame, const std::vector<int32_t>& voxels,
                           const std::string& path) {
    std::array<int32_t, 3> lo{voxels[0], voxels[1], voxels[2]}, hi = lo;
    for (size_t v = 0; v < voxels.size(); v += 3)
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], voxels[v + a]);
            hi[a] = std::max(hi[a], voxels[v + a]);
        }
    engine::LabelImage mask;
    mask.frame = frame;
    for (int a = 0; a < 3; ++a) mask.frame.size[a] = hi[a] - lo[a] + 1;
    mask.frame.origin = frame.to_physical(lo[0], lo[1], lo[2]);
    mask.labels.assign(static_cast<size_t>(mask.frame.voxel_count()), 0);
    for (size_t v = 0; v < voxels.size(); v += 3)
        mask.labels[static_cast<size_t>(mask.frame.linear(
            voxels[v] - lo[0], voxels[v + 1] - lo[1], voxels[v + 2] - lo[2]))] = 1;
    io::write_label_image(mask, path);
    std::printf("%s\n", path.c_str());
}

/// The kernel as a voxel list (CSV i,j,k, source image indices) and as a mask cropped to its
/// bounding box, placed in the source image's physical frame.
void export_kernel(const engine::ObjectRecord& record, const std::filesystem::path& dir,
                   const std::string& id) {
    if (!record.kernel.computed)
        throw engine::InvalidInput("object '" + id +
                                   "' has no kernel (param.method=starshaped computes it)");
    const auto voxels = stages::kernel_voxel_list(record.kernel_runs);
    const auto csv = (dir / (id + ".kernel.csv")).string();
    std::ofstream out(csv);
    out << "i,j,k\n";
    for (size_t v = 0; v < voxels.size(); v += 3)
        out << voxels[v] << ',' << voxels[v + 1] << ',' << voxels[v + 2] << '\n';
    out.close();
    if (!out) throw engine::IoError(csv + ": write failed");
    std::printf("%s\n", csv.c_str());
    if (voxels.empty()) return;  // no mask of an empty kernel
    write_voxel_list_mask(record.frame, voxels, (dir / (id + ".kernel.nii.gz")).string());
}

/// The topology-repaired mask (stages/repair.h) as NIfTI and its changed voxels as CSV
/// (i,j,k,change: +1 added, -1 removed; source image indices).
void export_repair(const engine::ObjectRecord& record, const std::filesystem::path& dir,
                   const std::string& id) {
    if (!record.repair.repaired)
        throw engine::InvalidInput("object '" + id + "' was not changed by topology repair (" +
                                   (record.repair.ran ? "mode " + record.repair.mode
                                                      : std::string("repair.mode=off")) +
                                   ")");
    const auto csv = (dir / (id + ".repair_changes.csv")).string();
    std::ofstream out(csv);
    out << "i,j,k,change\n";
    const auto& c = record.repair_changes;
    for (size_t v = 0; v + 3 < c.size(); v += 4)
        out << c[v] << ',' << c[v + 1] << ',' << c[v + 2] << ',' << c[v + 3] << '\n';
    out.close();
    if (!out) throw engine::IoError(csv + ": write failed");
    std::printf("%s\n", csv.c_str());
    write_voxel_list_mask(record.frame, stages::kernel_voxel_list(record.repair_runs),
                          (dir / (id + ".repaired.nii.gz")).string());
}

/// The files of one object that `request` asks for, in `dir`.
void export_object(const io::StoreReader& store, const ExportRequest& request,
                   const std::string& id, const fs::path& dir) {
    const engine::ObjectRecord record = store.read_object(id);
    if (record.status != engine::ObjectStatus::done)
        throw engine::InvalidInput(request.store + ": object '" + id + "' failed (" +
                                   record.reason + "): nothing to export");
    if (request.format == "spharm-pdm") {
        export_spharm_pdm(record, id, dir.string(), request.subdiv);
        return;
    }
    const io::MeshFormat format = io::parse_mesh_format(request.format);
    const std::string ext = request.format;
    for (const auto& what : request.what) {
        if (what == "surface") {
            const auto p = (dir / (id + ".surface." + ext)).string();
            io::write_mesh(p, format, record.surface.vertices, record.surface.triangles);
            std::printf("%s\n", p.c_str());
        } else if (what == "sphere") {
            const auto p = (dir / (id + ".sphere." + ext)).string();
            io::write_mesh(p, format, record.sphere, record.surface.triangles);
            std::printf("%s\n", p.c_str());
        } else if (what == "reconstruction") {
            const int32_t degree = request.degree < 0 ? record.sh_degree : request.degree;
            if (degree > record.sh_degree)
                throw engine::InvalidInput("--degree " + std::to_string(degree) +
                                           " exceeds the fitted degree " +
                                           std::to_string(record.sh_degree));
            // The store's icosphere level unless --level is given.
            const int32_t level =
                request.level >= 0
                    ? request.level
                    : engine::parse_config(store.config_toml(), request.store + ": config")
                          .sh.reconstruction_level;
            const stages::Reconstruction rec = stages::reconstruct(
                record.coefficients, record.sh_degree, stages::icosphere(level), {degree});
            const auto p =
                (dir / (id + ".reconstruction_L" + std::to_string(degree) + "." + ext)).string();
            io::write_mesh(p, format, rec.vertices, rec.triangles);
            std::printf("%s\n", p.c_str());
            std::fprintf(stderr,
                         "%s: degree %d on icosphere level %d: volume %.6g (voxel volume "
                         "%.6g, relative error %+.4f), area %.6g\n",
                         id.c_str(), degree, level, rec.volume, record.extract.voxel_volume,
                         (rec.volume - record.extract.voxel_volume) / record.extract.voxel_volume,
                         rec.area);
        } else if (what == "coefficients") {
            const auto p = (dir / (id + ".coefficients.csv")).string();
            io::write_coefficients_csv(p, record.coefficients, record.sh_degree);
            std::printf("%s\n", p.c_str());
        } else if (what == "kernel") {
            export_kernel(record, dir, id);
        } else if (what == "repair") {
            export_repair(record, dir, id);
        } else {
            throw engine::InvalidInput(
                "--what: unknown item '" + what +
                "' (surface, sphere, reconstruction, coefficients, kernel, repair)");
        }
    }
}

}  // namespace

int export_command(const ExportRequest& request) {
    try {
        if (request.all == !request.id.empty())
            throw engine::InvalidInput("export: give either an object id or --all");
        io::StoreReader store(request.store);
        std::error_code ec;
        fs::create_directories(request.out_dir, ec);
        if (ec)
            throw engine::IoError(request.out_dir + ": cannot create folder (" + ec.message() +
                                  ")");
        const fs::path dir(request.out_dir);
        if (!request.all) {
            export_object(store, request, request.id, dir);
            return kExitOk;
        }
        // --all: every object that is done; failures are listed, not exported.
        int64_t skipped = 0;
        for (const auto& row : store.index()) {
            if (row.status != "done") {
                std::fprintf(stderr, "voxsphere: %s: object '%s' failed (%s): skipped\n",
                             request.store.c_str(), row.id.c_str(), row.reason.c_str());
                ++skipped;
                continue;
            }
            export_object(store, request, row.id, dir);
        }
        if (skipped > 0) return kExitObjectsFailed;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
