// `voxsphere evaluate` against the store's own figures, the VTK export through Debian's VTK, and
// SPHARM-PDM's GenParaMesh map of its test volume.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "engine/phantoms.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using voxsphere::testing::shell;

namespace {

voxsphere::testing::ShellResult run(const std::string& args) {
    return shell(std::string(VOXSPHERE_BINARY) + " " + args + " 2>&1");
}

nlohmann::json last_json_line(std::string out) {
    while (!out.empty() && out.back() == '\n') out.pop_back();
    const size_t begin = out.rfind('\n');
    return nlohmann::json::parse(out.substr(begin == std::string::npos ? 0 : begin + 1));
}

/// A store of one 24×18×14-voxel ellipsoid (spacing 0.8 × 0.8 × 1.5) and its exported VTK meshes.
struct Exported {
    fs::path dir, surface, sphere;
    nlohmann::json record;
};

const Exported& exported() {
    static const Exported e = [] {
        Exported x;
        x.dir = voxsphere::testing::scratch_dir("evaluate_test");
        auto image = voxsphere::engine::make_binary_image({30, 24, 18}, [](int64_t i, int64_t j,
                                                                          int64_t k) {
            const double a = (i - 14.5) / 12.0, b = (j - 11.5) / 9.0, c = (k - 8.5) / 7.0;
            return a * a + b * b + c * c <= 1.0;
        });
        image.frame.spacing = {0.8, 0.8, 1.5};
        const auto nii = x.dir / "ellipsoid.nii.gz";
        voxsphere::io::write_label_image(image, nii.string());
        const auto store = (x.dir / "e.h5").string();
        EXPECT_EQ(run("run " + nii.string() + " --binary --quiet -o " + store).code, 0);
        const auto out = x.dir / "vtk";
        const auto r = run("export " + store + " ellipsoid --format vtk --out-dir " + out.string());
        EXPECT_EQ(r.code, 0) << r.out;
        x.surface = out / "ellipsoid.surface.vtk";
        x.sphere = out / "ellipsoid.sphere.vtk";
        x.record = last_json_line(run("inspect " + store + " ellipsoid --json").out);
        return x;
    }();
    return e;
}

}  // namespace

TEST(EvaluateTest, a_stored_map_measures_as_the_store_measured_it) {
    const auto& e = exported();
    const auto r = run("evaluate " + e.surface.string() + " " + e.sphere.string() + " --json");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = last_json_line(r.out);
    EXPECT_EQ(j["vertices"], e.record["vertices"]);
    EXPECT_EQ(j["flips"], 0);
    EXPECT_FALSE(j["triangles_reversed"].get<bool>());
    // The VTK round trip is exact and the metrics are the store's functions; what is left is
    // the rounding of normalizing the stored unit vectors once more (evaluate normalizes every
    // map it reads).
    const auto near = [](double a, double b) { return std::abs(a - b) <= 1e-12 * std::abs(b); };
    for (const char* key : {"area_distortion", "area_ratio_min", "area_ratio_max",
                            "area_ratio_outside", "length_distortion", "surface_area",
                            "spherical_area_sum", "stretch_l2", "stretch_linf"})
        EXPECT_PRED2(near, j[key].get<double>(), e.record[key].get<double>()) << key;
    // The fit at the store's degree, 20: the same RMS and max as the reconstruction error.
    EXPECT_EQ(j["sh_degree"], e.record["sh_degree"]);
    EXPECT_PRED2(near, j["sh_rms"].get<double>(), e.record["reconstruction_rms_L20"].get<double>());
    EXPECT_PRED2(near, j["sh_max"].get<double>(), e.record["reconstruction_max_L20"].get<double>());
    // The held-back points (triangle centroids) likewise.
    EXPECT_PRED2(near, j["sh_heldback_rms"].get<double>(),
                 e.record["heldback_rms_L20"].get<double>());
    EXPECT_PRED2(near, j["sh_heldback_max"].get<double>(),
                 e.record["heldback_max_L20"].get<double>());
}

TEST(EvaluateTest, inward_triangles_are_reversed_and_measure_the_same) {
    const auto& e = exported();
    auto surface = voxsphere::io::read_mesh(e.surface.string());
    const auto sphere = voxsphere::io::read_mesh(e.sphere.string());
    for (size_t t = 0; t < surface.triangles.size(); t += 3)
        std::swap(surface.triangles[t + 1], surface.triangles[t + 2]);
    const auto dir = e.dir / "inward";
    fs::create_directories(dir);
    const auto s = (dir / "s.obj").string(), u = (dir / "u.ply").string();
    voxsphere::io::write_mesh(s, voxsphere::io::MeshFormat::obj, surface.vertices, surface.triangles);
    voxsphere::io::write_mesh(u, voxsphere::io::MeshFormat::ply, sphere.vertices, surface.triangles);
    const auto r = run("evaluate " + s + " " + u + " --json");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = last_json_line(r.out);
    EXPECT_TRUE(j["triangles_reversed"].get<bool>());
    EXPECT_EQ(j["flips"], 0);
    EXPECT_NEAR(j["area_distortion"].get<double>(), e.record["area_distortion"].get<double>(), 1e-12);
}

TEST(EvaluateTest, mismatched_or_broken_inputs_fail_with_one_line_naming_the_file) {
    const auto& e = exported();
    const auto dir = e.dir / "bad";
    fs::create_directories(dir);
    const auto mesh = voxsphere::io::read_mesh(e.sphere.string());
    // Fewer points than the surface.
    const auto few = (dir / "few.vtk").string();
    voxsphere::io::write_mesh(few, voxsphere::io::MeshFormat::vtk,
                              std::span<const double>(mesh.vertices).first(mesh.vertices.size() - 3),
                              std::vector<int32_t>{0, 1, 2});
    // The same points, other cells.
    auto other = mesh.triangles;
    std::swap(other[0], other[1]);
    const auto cells = (dir / "cells.vtk").string();
    voxsphere::io::write_mesh(cells, voxsphere::io::MeshFormat::vtk, mesh.vertices, other);
    // A point at the origin.
    auto zero = mesh.vertices;
    zero[0] = zero[1] = zero[2] = 0.0;
    const auto origin = (dir / "origin.vtk").string();
    voxsphere::io::write_mesh(origin, voxsphere::io::MeshFormat::vtk, zero, mesh.triangles);
    for (const auto& bad : {few, cells, origin, (dir / "missing.vtk").string()}) {
        SCOPED_TRACE(bad);
        const auto r = run("evaluate " + e.surface.string() + " " + bad);
        EXPECT_EQ(r.code, 1);
        EXPECT_NE(r.out.find(bad), std::string::npos) << r.out;
        EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    }
    // A surface that is not one closed genus-0 manifold (two tetrahedra): the topology check's
    // reason, naming the surface's file.
    const std::vector<double> two{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1,
                                  5, 0, 0, 6, 0, 0, 5, 1, 0, 5, 0, 1};
    const std::vector<int32_t> faces{0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3,
                                     4, 6, 5, 4, 5, 7, 4, 7, 6, 5, 6, 7};
    const auto tetras = (dir / "tetras.vtk").string();
    voxsphere::io::write_mesh(tetras, voxsphere::io::MeshFormat::vtk, two, faces);
    const auto r = run("evaluate " + tetras + " " + tetras);
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.out.find(tetras + ": "), std::string::npos) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
}

TEST(EvaluateTest, exported_vtk_reads_back_through_debians_vtk) {
    const auto& e = exported();
    // vtkPolyDataReader (python3-vtk9, installed by scripts/setup.sh): the same point count,
    // triangle count and first point as our own reader.
    const auto mesh = voxsphere::io::read_mesh(e.surface.string());
    const std::string script =
        "import sys, vtk\n"
        "r = vtk.vtkPolyDataReader(); r.SetFileName(sys.argv[1]); r.Update()\n"
        "p = r.GetOutput()\n"
        "ok = all(p.GetCell(i).GetNumberOfPoints() == 3 for i in range(p.GetNumberOfCells()))\n"
        "x = p.GetPoint(0)\n"
        "print(p.GetNumberOfPoints(), p.GetNumberOfPolys(), int(ok), '%.17g %.17g %.17g' % x)\n";
    const auto py = e.dir / "read_vtk.py";
    {
        std::ofstream out(py);
        out << script;
    }
    for (const auto& file : {e.surface, e.sphere}) {
        SCOPED_TRACE(file.string());
        const auto m = voxsphere::io::read_mesh(file.string());
        const auto r = shell("/usr/bin/python3 " + py.string() + " " + file.string() + " 2>&1");
        ASSERT_EQ(r.code, 0) << "python3-vtk9 missing? run scripts/setup.sh: " << r.out;
        char first[128];
        std::snprintf(first, sizeof first, "%.17g %.17g %.17g", m.vertices[0], m.vertices[1],
                      m.vertices[2]);
        EXPECT_EQ(r.out, std::to_string(m.vertices.size() / 3) + " " +
                             std::to_string(m.triangles.size() / 3) + " 1 " + first + "\n");
    }
    EXPECT_EQ(mesh.vertices.size(), static_cast<size_t>(e.record["vertices"].get<int64_t>()) * 3);
}

TEST(EvaluateTest, measures_spharm_pdm_genparamesh_output) {
    const std::string dir = voxsphere::testing::shared_data("spharm-pdm-testing");
    if (dir.empty()) GTEST_SKIP() << "../shared/data/spharm-pdm-testing is absent";
    const std::string surf = dir + "/OutputImageTestToCompare_GenParaMesh_surf.vtk";
    const std::string para = dir + "/OutputImageTestToCompare_GenParaMesh_para.vtk";
    const auto r = run("evaluate " + surf + " " + para + " --json");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto j = last_json_line(r.out);
    const auto mesh = voxsphere::io::read_mesh(surf);
    EXPECT_EQ(j["vertices"].get<size_t>(), mesh.vertices.size() / 3);
    // GenParaMesh writes unit vectors in float: within float rounding of the sphere.
    EXPECT_LT(j["max_radius_deviation"].get<double>(), 1e-6);
    for (const char* key : {"area_distortion", "length_distortion", "sh_rms", "sh_max"})
        EXPECT_TRUE(j[key].is_number() && std::isfinite(j[key].get<double>())) << key;
    // Σ E_t covers the sphere once (4π) only for a bijection; each flip adds its overlap.
    const double sum = j["spherical_area_sum"].get<double>();
    if (j["flips"].get<int64_t>() == 0) EXPECT_NEAR(sum, 4.0 * M_PI, 1e-6);
    else EXPECT_GT(sum, 4.0 * M_PI);
}
