// Golden check of the surface stage against SPHARM-PDM's own reference meshes
// (../shared/data/spharm-pdm-testing, see SOURCES.md there).
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "engine/errors.h"
#include "io/image_io.h"
#include "stages/extract.h"
#include "stages/surface.h"
#include "stages/topology.h"
#include "tests/helpers.h"

using namespace voxsphere;

namespace {

struct VtkCounts {
    int64_t points = 0, polygons = 0;
    std::array<double, 3> extent{0, 0, 0};
};

VtkCounts read_vtk(const std::string& path) {
    std::ifstream in(path);
    std::string line;
    VtkCounts c;
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    while (std::getline(in, line)) {
        std::istringstream ls(line);
        std::string key;
        ls >> key;
        if (key == "POINTS") {
            ls >> c.points;
            for (int64_t i = 0; i < c.points; ++i)
                for (int a = 0; a < 3; ++a) {
                    double v;
                    in >> v;
                    lo[a] = std::min(lo[a], v);
                    hi[a] = std::max(hi[a], v);
                }
        } else if (key == "POLYGONS") {
            ls >> c.polygons;
            break;
        }
    }
    for (int a = 0; a < 3; ++a) c.extent[a] = hi[a] - lo[a];
    return c;
}

engine::Surface surface_of(const std::string& nrrd, int32_t connectivity) {
    const auto image = io::read_label_image(nrrd);
    stages::ExtractOptions eo;
    eo.connectivity = connectivity;
    const auto ex = stages::extract_object(image, 0, eo);
    stages::SurfaceOptions so;
    so.connectivity = connectivity;
    return stages::build_surface(ex.mask, so);
}

std::array<double, 3> extent(const engine::Surface& s) {
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (int32_t v = 0; v < s.vertex_count(); ++v)
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], s.vertices[3 * v + a]);
            hi[a] = std::max(hi[a], s.vertices[3 * v + a]);
        }
    return {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
}

}  // namespace

TEST(SurfaceGoldenTest, genparamesh_well_composed_blob) {
    const auto nrrd = voxsphere::testing::shared_data("spharm-pdm-testing/InputImageTestForGen.nrrd");
    const auto vtk =
        voxsphere::testing::shared_data("spharm-pdm-testing/InputImageTestForGen_GenParaMesh_surf.vtk");
    if (nrrd.empty() || vtk.empty()) GTEST_SKIP() << "../shared/data absent";
    const auto ref = read_vtk(vtk);
    for (int32_t connectivity : {6, 26}) {
        SCOPED_TRACE(connectivity);
        const auto s = surface_of(nrrd, connectivity);
        EXPECT_EQ(s.vertex_count(), ref.points);       // 12,296
        EXPECT_EQ(s.triangle_count(), ref.polygons);   // 24,588
        EXPECT_EQ(stages::check_sphere_topology(s.triangles, s.vertex_count()).euler, 2);
        const auto e = extent(s);
        for (int a = 0; a < 3; ++a) EXPECT_NEAR(e[a], ref.extent[a], 1e-6);
    }
}

TEST(SurfaceGoldenTest, genparamesh_needs_26_for_corner_contacts) {
    const auto nrrd = voxsphere::testing::shared_data("spharm-pdm-testing/OutputImageTestToCompare.nrrd");
    const auto vtk = voxsphere::testing::shared_data(
        "spharm-pdm-testing/OutputImageTestToCompare_GenParaMesh_surf.vtk");
    if (nrrd.empty() || vtk.empty()) GTEST_SKIP() << "../shared/data absent";
    const auto ref = read_vtk(vtk);
    // 26: the 12 antipodal-background corners are split, as SPHARM-PDM does: 42,990 + 12.
    const auto s = surface_of(nrrd, 26);
    EXPECT_EQ(s.split_vertices, 12);
    EXPECT_EQ(s.vertex_count(), ref.points);      // 43,002
    EXPECT_EQ(s.triangle_count(), ref.polygons);  // 86,000
    EXPECT_EQ(stages::check_sphere_topology(s.triangles, s.vertex_count()).euler, 2);
    // 6: the background is 26-connected through those corners: 12 tunnels, not genus 0.
    try {
        (void)surface_of(nrrd, 6);
        FAIL() << "expected a TopologyError";
    } catch (const engine::TopologyError& e) {
        EXPECT_NE(std::string(e.what()).find("12 lattice point"), std::string::npos) << e.what();
    }
}
