// `voxsphere export --format spharm-pdm`: SPHARM-PDM's file set, its coefficients evaluated by an
// independent implementation of SPHARM-PDM's basis (scripts/spharm_pdm_check.py), the files
// read back through Debian's VTK, and our surface of SPHARM-PDM's test volume against
// GenParaMesh's.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include <Eigen/Dense>

#include "engine/phantoms.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "io/spharm_coef.h"
#include "io/store.h"
#include "stages/sh_fit.h"
#include "stages/spharm_pdm.h"
#include "tests/helpers.h"

namespace fs = std::filesystem;
using voxsphere::testing::shell;

namespace {

voxsphere::testing::ShellResult run(const std::string& args) {
    return shell(std::string(VOXSPHERE_BINARY) + " " + args + " 2>&1");
}

voxsphere::testing::ShellResult check(const fs::path& dir, const std::string& id,
                                      const std::string& extra = "") {
    return shell("/usr/bin/python3 " + std::string(VOXSPHERE_SOURCE_DIR) +
                 "/scripts/spharm_pdm_check.py " + dir.string() + " " + id + " " + extra + " 2>&1");
}

nlohmann::json first_json_line(const std::string& out) {
    return nlohmann::json::parse(out.substr(0, out.find('\n')));
}

/// A store of two objects: label 1 a tilted ellipsoid with a bump (no symmetry, so the
/// ellipsoid frame is well defined), label 2 a box; exported with --all.
struct Exported {
    fs::path dir, store, out;
    std::string id = "shapes_label1", box = "shapes_label2";
    voxsphere::testing::ShellResult export_all;
};

const Exported& exported() {
    static const Exported e = [] {
        Exported x;
        x.dir = voxsphere::testing::scratch_dir("spharm_export_test");
        auto image =
            voxsphere::engine::make_binary_image({44, 34, 28}, [](int64_t i, int64_t j, int64_t k) {
                const double di = static_cast<double>(i) - 17.0, dj = static_cast<double>(j) - 15.0;
                const double u = di * 0.94 + dj * 0.34, v = -di * 0.34 + dj * 0.94;
                const double w = static_cast<double>(k) - 13.5;
                const double a = u / 13.0, b = v / 8.5, c = w / 6.5;
                const double bx = u - 9.0, by = v - 3.0, bz = w - 3.0;
                return a * a + b * b + c * c <= 1.0 || bx * bx + by * by + bz * bz <= 16.0;
            });
        for (int64_t k = 3; k < 9; ++k)
            for (int64_t j = 3; j < 10; ++j)
                for (int64_t i = 34; i < 42; ++i) image.labels[image.frame.linear(i, j, k)] = 2;
        image.frame.spacing = {0.9, 0.9, 1.2};
        image.frame.origin = {-20.0, 5.0, 30.0};
        const auto nii = x.dir / "shapes.nii.gz";
        voxsphere::io::write_label_image(image, nii.string());
        x.store = x.dir / "s.h5";
        const auto r =
            run("run " + nii.string() + " --quiet --set sh.degree=12 -o " + x.store.string());
        EXPECT_EQ(r.code, 0) << r.out;
        x.out = x.dir / "pdm";
        x.export_all = run("export " + x.store.string() + " --all --format spharm-pdm --out-dir " +
                           x.out.string());
        return x;
    }();
    return e;
}

std::vector<double> points_of(const fs::path& p) {
    return voxsphere::io::read_mesh(p.string()).vertices;
}

}  // namespace

TEST(SpharmExportTest, all_writes_spharm_pdm_file_set_for_every_object) {
    const auto& e = exported();
    ASSERT_EQ(e.export_all.code, 0) << e.export_all.out;
    for (const auto& id : {e.id, e.box})
        for (const char* suffix : {"_surf.vtk", "_para.vtk", "_SPHARM.coef", "_SPHARM.vtk",
                                   "_SPHARM_ellalign.coef", "_SPHARM_ellalign.vtk"}) {
            const auto p = e.out / (id + suffix);
            EXPECT_TRUE(fs::exists(p)) << p;
            EXPECT_NE(e.export_all.out.find(p.string() + "\n"), std::string::npos) << p;
        }
    // The default subdivLevel 10: SPHARM-PDM's 1,002 correspondence points.
    const auto m = voxsphere::io::read_mesh((e.out / (e.id + "_SPHARM.vtk")).string());
    EXPECT_EQ(m.vertices.size(), 3u * 1002u);
    EXPECT_EQ(m.triangles.size(), 3u * 2000u);
}

TEST(SpharmExportTest, coefficients_evaluate_with_an_independent_spharm_pdm_basis) {
    const auto& e = exported();
    ASSERT_EQ(e.export_all.code, 0) << e.export_all.out;
    for (const auto& id : {e.id, e.box}) {
        SCOPED_TRACE(id);
        const auto r = check(e.out, id);
        ASSERT_EQ(r.code, 0) << "python3-vtk9 or numpy missing? run scripts/setup.sh: " << r.out;
        const auto j = first_json_line(r.out);
        EXPECT_EQ(j["degree"].get<int>(), 12);
        EXPECT_LT(j["SPHARM_relative_error"].get<double>(), 1e-9);
        EXPECT_LT(j["SPHARM_ellalign_relative_error"].get<double>(), 1e-9);
        EXPECT_LT(j["ellalign_off_axis"].get<double>(), 1e-9);
        EXPECT_NEAR(j["ellalign_det"].get<double>(), 1.0, 1e-9);
    }
}

TEST(SpharmExportTest, the_independent_check_fails_on_a_changed_coefficient) {
    const auto& e = exported();
    ASSERT_EQ(e.export_all.code, 0) << e.export_all.out;
    const auto dir = e.dir / "changed";
    fs::create_directories(dir);
    for (const auto& f : fs::directory_iterator(e.out))
        if (f.path().filename().string().rfind(e.id, 0) == 0)
            fs::copy_file(f.path(), dir / f.path().filename(),
                          fs::copy_options::overwrite_existing);
    const auto coef = (dir / (e.id + "_SPHARM.coef")).string();
    auto c = voxsphere::io::read_spharm_coef(coef);
    c.coefficients[3 * 7 + 1] += 1e-4;  // one sine coefficient of degree 2
    voxsphere::io::write_spharm_coef(coef, c.coefficients);
    const auto r = check(dir, e.id);
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("_SPHARM.coef evaluated at SPHARM-PDM's points differs"),
              std::string::npos)
        << r.out;
}

TEST(SpharmExportTest, coef_reads_back_and_is_the_stored_expansion_at_the_same_points) {
    const auto& e = exported();
    ASSERT_EQ(e.export_all.code, 0) << e.export_all.out;
    const voxsphere::io::StoreReader store(e.store.string());
    const auto record = store.read_object(e.id);
    namespace st = voxsphere::stages;
    const auto aligned = st::spharm_pdm_alignment(record.coefficients, record.sh_degree);
    const auto coef = voxsphere::io::read_spharm_coef((e.out / (e.id + "_SPHARM.coef")).string());
    ASSERT_EQ(coef.degree, record.sh_degree);
    const auto expected = st::to_spharm_pdm_basis(aligned.parameter_aligned, record.sh_degree);
    for (size_t i = 0; i < expected.size(); ++i)
        EXPECT_NEAR(coef.coefficients[i], expected[i], 1e-12) << i;
    // Back in our basis, the file's expansion is the stored one at P·(−v_i), and that is
    // _SPHARM.vtk's point i.
    const auto ours = st::from_spharm_pdm_basis(coef.coefficients, coef.degree);
    const auto ico = st::spharm_pdm_icosahedron(10);
    const auto u = st::spharm_pdm_evaluation_points(ico.vertices);
    std::vector<double> pu(u.size());
    const auto& P = aligned.parameter_rotation;
    for (size_t i = 0; i < u.size(); i += 3)
        for (int r = 0; r < 3; ++r)
            pu[i + r] = P[3 * r] * u[i] + P[3 * r + 1] * u[i + 1] + P[3 * r + 2] * u[i + 2];
    const auto stored =
        st::evaluate_sh_expansion(record.coefficients, record.sh_degree, record.sh_degree, pu);
    const auto from_file = st::evaluate_sh_expansion(ours, coef.degree, coef.degree, u);
    const auto mesh = points_of(e.out / (e.id + "_SPHARM.vtk"));
    ASSERT_EQ(mesh.size(), stored.size());
    double scale = 0.0, err_file = 0.0, err_mesh = 0.0;
    for (size_t i = 0; i < stored.size(); ++i) {
        scale = std::max(scale, std::abs(stored[i]));
        err_file = std::max(err_file, std::abs(from_file[i] - stored[i]));
        err_mesh = std::max(err_mesh, std::abs(mesh[i] - stored[i]));
    }
    EXPECT_LT(err_file, 1e-9 * scale);
    EXPECT_LT(err_mesh, 1e-9 * scale);
    // _surf.vtk and _para.vtk are the stored surface and sphere map.
    EXPECT_EQ(points_of(e.out / (e.id + "_surf.vtk")), record.surface.vertices);
    EXPECT_EQ(points_of(e.out / (e.id + "_para.vtk")), record.sphere);
    EXPECT_EQ(voxsphere::io::read_mesh((e.out / (e.id + "_para.vtk")).string()).triangles,
              record.surface.triangles);
}

TEST(SpharmExportTest, every_vtk_file_reads_back_through_debians_vtk) {
    const auto& e = exported();
    const auto out = e.dir / "subdiv3";
    const auto r = run("export " + e.store.string() + " " + e.id +
                       " --format spharm-pdm --subdiv 3 --out-dir " + out.string());
    ASSERT_EQ(r.code, 0) << r.out;
    // And the other meshes `export` writes as VTK (--all: every object).
    const auto mesh = run("export " + e.store.string() +
                          " --all --what surface,sphere,reconstruction --level 2 --format vtk "
                          "--out-dir " +
                          out.string());
    ASSERT_EQ(mesh.code, 0) << mesh.out;
    std::vector<fs::path> files;
    for (const char* suffix : {"_surf.vtk", "_para.vtk", "_SPHARM.vtk", "_SPHARM_ellalign.vtk"})
        files.push_back(out / (e.id + suffix));
    for (const auto& id : {e.id, e.box})
        for (const char* suffix : {".surface.vtk", ".sphere.vtk", ".reconstruction_L12.vtk"})
            files.push_back(out / (id + suffix));
    const auto py = e.dir / "read_vtk.py";
    std::ofstream(py) << "import sys, vtk\n"
                         "r = vtk.vtkPolyDataReader(); r.SetFileName(sys.argv[1]); r.Update()\n"
                         "p = r.GetOutput()\n"
                         "print(p.GetNumberOfPoints(), p.GetNumberOfPolys(), "
                         "'%.17g' % p.GetPoint(p.GetNumberOfPoints() - 1)[2])\n";
    for (const auto& file : files) {
        SCOPED_TRACE(file.string());
        const auto m = voxsphere::io::read_mesh(file.string());
        const auto v = shell("/usr/bin/python3 " + py.string() + " " + file.string() + " 2>&1");
        ASSERT_EQ(v.code, 0) << "python3-vtk9 missing? run scripts/setup.sh: " << v.out;
        char last[64];
        std::snprintf(last, sizeof last, "%.17g", m.vertices.back());
        EXPECT_EQ(v.out, std::to_string(m.vertices.size() / 3) + " " +
                             std::to_string(m.triangles.size() / 3) + " " + last + "\n");
    }
    EXPECT_EQ(points_of(out / (e.id + "_SPHARM.vtk")).size(), 3u * 92u);  // 10·3² + 2
    EXPECT_EQ(check(out, e.id, "--subdiv 3").code, 0);
}

TEST(SpharmExportTest, bad_requests_fail_with_one_line) {
    const auto& e = exported();
    const std::string s = e.store.string(),
                      o = " --format spharm-pdm --out-dir " + (e.dir / "bad").string();
    for (const auto& args : {"export " + s + o, "export " + s + " " + e.id + " --all" + o,
                             "export " + s + " nosuchobject" + o}) {
        SCOPED_TRACE(args);
        const auto r = run(args);
        EXPECT_EQ(r.code, 1) << r.out;
        EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    }
    EXPECT_EQ(run("export " + s + " " + e.id + " --subdiv 0" + o).code, 2);
    // An expansion of degree 0 has no ellipsoid to align.
    const auto nii = e.dir / "shapes.nii.gz", store0 = e.dir / "d0.h5";
    ASSERT_EQ(run("run " + nii.string() +
                  " --quiet --labels 2 --set sh.degree=0 "
                  "--set sh.error_degrees=[0] --set descriptors.enabled=false -o " +
                  store0.string())
                  .code,
              0);
    const auto r = run("export " + store0.string() + " " + e.box + o);
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find("'" + e.box + "'"), std::string::npos) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
}

TEST(SpharmExportTest, surfaces_of_spharm_pdm_test_volumes_are_genparamesh_surfaces) {
    const std::string dir = voxsphere::testing::shared_data("spharm-pdm-testing");
    if (dir.empty()) GTEST_SKIP() << "../shared/data/spharm-pdm-testing is absent";
    const auto& e = exported();
    // InputImageTestForGen (1 mm, origin (−70, −53, −62)) is well-composed; OutputImageTestTo
    // Compare (0.125 mm) has 12 non-manifold spots that SPHARM-PDM splits as 26-connected.
    const std::pair<std::string, std::string> volumes[] = {
        {"InputImageTestForGen", ""}, {"OutputImageTestToCompare", " --connectivity 26"}};
    for (const auto& [id, options] : volumes) {
        SCOPED_TRACE(id);
        const std::string nrrd = dir + "/" + id + ".nrrd";
        const auto store = e.dir / (id + ".h5"), out = e.dir / id;
        ASSERT_EQ(run("run " + nrrd + " --binary --quiet" + options + " -o " + store.string()).code,
                  0);
        const auto r = run("export " + store.string() + " " + id +
                           " --format spharm-pdm --out-dir " + out.string());
        ASSERT_EQ(r.code, 0) << r.out;
        const auto ours = voxsphere::io::read_mesh((out / (id + "_surf.vtk")).string());
        const auto theirs = voxsphere::io::read_mesh(dir + "/" + id + "_GenParaMesh_surf.vtk");
        const auto frame = voxsphere::io::read_label_image(nrrd).frame;
        ASSERT_EQ(ours.vertices.size(), theirs.vertices.size());
        // Our vertices are voxel corners in the image's physical (LPS) frame, o + (k − 1/2)·s
        // for the integer corner index k. GenParaMesh's reference surfaces hold
        // (−k_x·s_x, −k_y·s_y, o_z + k_z·s_z): x and y negated (LPS to RAS), the origin in z
        // only; point i is our point i.
        double worst = 0.0;
        for (size_t i = 0; i < ours.vertices.size(); i += 3) {
            double k[3];
            for (int a = 0; a < 3; ++a)
                k[a] = (ours.vertices[i + a] - frame.origin[a]) / frame.spacing[a] + 0.5;
            const double mapped[3] = {-k[0] * frame.spacing[0], -k[1] * frame.spacing[1],
                                      frame.origin[2] + k[2] * frame.spacing[2]};
            for (int a = 0; a < 3; ++a)
                worst = std::max(worst, std::abs(mapped[a] - theirs.vertices[i + a]));
        }
        EXPECT_LT(worst, 1e-6);  // their files store floats
        // The same triangles (as vertex cycles: the same orientation), in another order, except
        // around the vertices that share a position (the split non-manifold spots), which the
        // two split into different copies.
        auto cycles = [](const std::vector<int32_t>& t) {
            std::set<std::array<int32_t, 3>> found;
            for (size_t i = 0; i < t.size(); i += 3) {
                const size_t s =
                    t[i] < t[i + 1] ? (t[i] < t[i + 2] ? 0 : 2) : (t[i + 1] < t[i + 2] ? 1 : 2);
                found.insert({t[i + s], t[i + (s + 1) % 3], t[i + (s + 2) % 3]});
            }
            return found;
        };
        std::map<std::array<double, 3>, int> at_position;
        for (size_t i = 0; i < ours.vertices.size(); i += 3)
            ++at_position[{ours.vertices[i], ours.vertices[i + 1], ours.vertices[i + 2]}];
        auto split = [&](int32_t v) {
            const size_t i = 3 * static_cast<size_t>(v);
            return at_position[{ours.vertices[i], ours.vertices[i + 1], ours.vertices[i + 2]}] > 1;
        };
        const auto theirs_cycles = cycles(theirs.triangles);
        int64_t differ = 0, differ_elsewhere = 0;
        for (const auto& t : cycles(ours.triangles)) {
            if (theirs_cycles.count(t)) continue;
            ++differ;
            differ_elsewhere += !(split(t[0]) || split(t[1]) || split(t[2]));
        }
        EXPECT_EQ(differ_elsewhere, 0) << differ << " triangles differ";
        if (options.empty()) {
            EXPECT_EQ(differ, 0);
        }
    }
}
