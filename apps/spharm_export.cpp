/// `voxsphere export --format spharm-pdm`: one object's files under SPHARM-PDM's names
/// (GenParaMesh and ParaToSPHARMMesh; docs/spharm-pdm.md).
#include "apps/spharm_export.h"

#include <cstdio>
#include <filesystem>

#include "engine/errors.h"
#include "io/mesh_io.h"
#include "io/spharm_coef.h"
#include "stages/sh_fit.h"
#include "stages/spharm_pdm.h"

namespace voxsphere::apps {

namespace {

/// `<base>.coef` in SPHARM-PDM's basis and `<base>.vtk`: the expansion at SPHARM-PDM's
/// evaluation points of the icosahedron, with its triangles and its parameter arrays.
void write_expansion(const std::string& base, std::span<const double> coefficients, int32_t degree,
                     const stages::SphereMesh& icosahedron, std::span<const double> points,
                     std::span<const io::PointArray> arrays) {
    io::write_spharm_coef(base + ".coef", stages::to_spharm_pdm_basis(coefficients, degree));
    std::printf("%s.coef\n", base.c_str());
    const auto vertices = stages::evaluate_sh_expansion(coefficients, degree, degree, points);
    io::write_vtk_with_point_data(base + ".vtk", vertices, icosahedron.triangles, arrays);
    std::printf("%s.vtk\n", base.c_str());
}

}  // namespace

void export_spharm_pdm(const engine::ObjectRecord& record, const std::string& id,
                       const std::string& dir, int32_t subdivisions) {
    if (record.sh_degree < 1 || record.coefficients.empty())
        throw engine::InvalidInput("object '" + id + "' has no SH coefficients of degree ≥ 1 (" +
                                   std::to_string(record.sh_degree) + "): nothing to align");
    const stages::SphereMesh icosahedron = stages::spharm_pdm_icosahedron(subdivisions);
    const auto base = (std::filesystem::path(dir) / id).string();
    io::write_mesh(base + "_surf.vtk", io::MeshFormat::vtk, record.surface.vertices,
                   record.surface.triangles);
    std::printf("%s_surf.vtk\n", base.c_str());
    io::write_mesh(base + "_para.vtk", io::MeshFormat::vtk, record.sphere,
                   record.surface.triangles);
    std::printf("%s_para.vtk\n", base.c_str());
    stages::SpharmPdmAlignment aligned;
    try {
        aligned = stages::spharm_pdm_alignment(record.coefficients, record.sh_degree);
    } catch (const engine::InvalidInput& e) {
        throw engine::InvalidInput("object '" + id + "': " + e.what());
    }
    const auto points = stages::spharm_pdm_evaluation_points(icosahedron.vertices);
    auto angles = stages::spharm_pdm_parameter_arrays(icosahedron.vertices);
    const io::PointArray arrays[] = {{"_paraPhi", std::move(angles.phi)},
                                     {"_paraPhiHalf", std::move(angles.phi_half)},
                                     {"_paraTheta", std::move(angles.theta)},
                                     {"_paraMix", std::move(angles.mix)}};
    write_expansion(base + "_SPHARM", aligned.parameter_aligned, record.sh_degree, icosahedron,
                    points, arrays);
    write_expansion(base + "_SPHARM_ellalign", aligned.ellipsoid_aligned, record.sh_degree,
                    icosahedron, points, arrays);
}

}  // namespace voxsphere::apps
