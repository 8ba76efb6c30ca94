#include "stages/hierarchy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include "engine/config.h"
#include "engine/graph_util.h"
#include "engine/phantoms.h"
#include "stages/extract.h"
#include "stages/metrics.h"
#include "stages/pipeline.h"
#include "stages/poles.h"
#include "stages/surface.h"
#include "stages/topology.h"
#include "io/image_io.h"
#include "tests/helpers.h"
#include "tests/test_meshes.h"

using namespace voxsphere;

namespace {

engine::Surface surface_of(const engine::LabelImage& image) {
    return stages::build_surface(stages::extract_object(image, 0).mask, {});
}

/// Oriented triangles as sorted canonical rotations (smallest index first).
std::vector<std::array<int32_t, 3>> triangle_set(std::span<const int32_t> t) {
    std::vector<std::array<int32_t, 3>> out;
    for (size_t k = 0; k < t.size(); k += 3) {
        std::array<int32_t, 3> a{t[k], t[k + 1], t[k + 2]};
        std::rotate(a.begin(), std::min_element(a.begin(), a.end()), a.end());
        out.push_back(a);
    }
    std::sort(out.begin(), out.end());
    return out;
}

/// The hierarchy the pipeline builds: pre-detected branches as cluster vertices, poles kept.
stages::Hierarchy pipeline_hierarchy(const engine::Surface& s,
                                     const stages::HierarchyOptions& o = {}) {
    const auto g = engine::adjacency_from_triangles(s.triangles, s.vertex_count());
    const auto poles = stages::find_poles(g);
    const auto cluster = stages::detect_cluster_vertices(g, poles.north, poles.south, 3);
    const std::array<int32_t, 2> keep{poles.north, poles.south};
    return stages::build_hierarchy(s.vertices, s.triangles, cluster, keep, o);
}

double total(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

/// Every step of `h` reinserted from M0: each intermediate mesh is a sphere triangulation with
/// the surface's whole area in its targets, and the last is the surface itself.
void expect_valid_levels(const engine::Surface& s, const stages::Hierarchy& h) {
    const auto original = triangle_set(s.triangles);
    double area = 0.0;
    for (size_t t = 0; t < s.triangles.size(); t += 3) {
        const auto one = std::span<const int32_t>(s.triangles).subspan(t, 3);
        area += stages::compute_map_metrics(s.vertices, one, s.vertices).surface_area;
    }
    stages::LevelMesh mesh = h.base;
    size_t vertices_before = 0;
    for (size_t st = 0; st <= h.steps.size(); ++st) {
        if (st > 0) mesh = stages::reinsert(mesh, h.steps[st - 1]);
        const auto c = stages::compact(mesh.triangles, h.vertex_count);
        const auto report = stages::analyze_topology(c.triangles,
                                                     static_cast<int32_t>(c.vertices.size()));
        ASSERT_TRUE(report.is_sphere()) << "step " << st << ": euler " << report.euler;
        EXPECT_EQ(static_cast<int64_t>(c.vertices.size()) - report.edges + report.faces, 2);
        EXPECT_NEAR(total(mesh.targets), area, 1e-9 * area) << "step " << st;
        EXPECT_GT(c.vertices.size(), vertices_before);
        vertices_before = c.vertices.size();
    }
    EXPECT_EQ(triangle_set(mesh.triangles), original);
}

}  // namespace

TEST(HierarchyTest, every_level_of_the_phantoms_is_a_sphere_and_reinsertion_is_exact) {
    for (const auto& p : engine::demo_phantoms()) {
        SCOPED_TRACE(p.id);
        const auto s = surface_of(p.image);
        const auto h = pipeline_hierarchy(s);
        EXPECT_GE(h.level_count(), 2);
        EXPECT_LE(static_cast<int32_t>(stages::compact(h.base.triangles, h.vertex_count)
                                           .vertices.size()),
                  1000);
        EXPECT_EQ(h.clusters_left, 0);
        expect_valid_levels(s, h);
    }
}

TEST(HierarchyTest, every_level_of_real_objects_is_a_sphere_and_reinsertion_is_exact) {
    // The SPHARM-PDM blob, the niivue hippocampus and two TotalSegmentator-like torso labels whose
    // harmonic maps have extreme clusters (README: harmonic + optimize ends at D_A up to 1.7).
    const std::pair<const char*, int64_t> objects[] = {
        {"spharm-pdm-testing/InputImageTestForGen.nrrd", 0},
        {"niivue-demo-images/hippo.nii.gz", 0},
        {"niivue-demo-images/torsoLabel.nii.gz", 2},
        {"niivue-demo-images/torsoLabel.nii.gz", 9}};
    for (const auto& [file, label] : objects) {
        SCOPED_TRACE(std::string(file) + " label " + std::to_string(label));
        const auto path = voxsphere::testing::shared_data(file);
        if (path.empty()) { GTEST_SKIP() << "../shared/data absent"; }
        const auto image = io::read_label_image(path);
        const auto s = stages::build_surface(stages::extract_object(image, label).mask, {});
        const auto h = pipeline_hierarchy(s);
        if (s.vertex_count() > 1000 || h.cluster_vertices > 0) {
            EXPECT_GE(h.level_count(), 2);
        }
        expect_valid_levels(s, h);
    }
}

TEST(HierarchyTest, cluster_vertices_only_gives_papers_m0) {
    // base_vertices ≥ V: only the pre-detected cluster vertices are removed (Paper IV's M0).
    const auto s = surface_of(engine::demo_phantom("protrusions").image);
    stages::HierarchyOptions o;
    o.base_vertices = s.vertex_count();
    const auto h = pipeline_hierarchy(s, o);
    ASSERT_GT(h.cluster_vertices, 400);  // four arms (measured 577)
    EXPECT_EQ(h.clusters_left, 0);
    const auto m0 = stages::compact(h.base.triangles, h.vertex_count).vertices.size();
    EXPECT_EQ(static_cast<int32_t>(m0), s.vertex_count() - h.cluster_vertices);
    expect_valid_levels(s, h);
}

TEST(HierarchyTest, levels_group_steps_by_the_level_fraction) {
    const auto s = surface_of(engine::demo_phantom("ellipsoid").image);
    for (const double fraction : {0.1, 0.3}) {
        stages::HierarchyOptions o;
        o.level_fraction = fraction;
        const auto h = pipeline_hierarchy(s, o);
        stages::LevelMesh mesh = h.base;
        std::vector<size_t> sizes{
            stages::compact(mesh.triangles, h.vertex_count).vertices.size()};
        for (int32_t k = 0; k + 1 < h.level_count(); ++k) {
            for (int32_t st = h.level_steps[k]; st < h.level_steps[k + 1]; ++st)
                mesh = stages::reinsert(mesh, h.steps[st]);
            sizes.push_back(stages::compact(mesh.triangles, h.vertex_count).vertices.size());
        }
        ASSERT_EQ(sizes.back(), static_cast<size_t>(s.vertex_count()));
        // Each level above M0 adds at least `fraction` of itself (M0's level may add more).
        for (size_t k = 1; k + 1 < sizes.size(); ++k)
            EXPECT_GE(static_cast<double>(sizes[k + 1] - sizes[k]),
                      fraction * static_cast<double>(sizes[k + 1]) - 1.0)
                << "fraction " << fraction << " level " << k;
    }
}

TEST(HierarchyTest, safeguards_refuse_a_tetrahedron_and_keep_the_poles) {
    // A tetrahedron has no removable vertex: its one new triangle would duplicate a face.
    const std::vector<double> v{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    const std::vector<int32_t> t{0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    stages::HierarchyOptions o;
    o.base_vertices = 8;
    const auto h = stages::build_hierarchy(v, t, {}, {}, o);
    EXPECT_TRUE(h.steps.empty());
    EXPECT_EQ(h.level_count(), 1);

    // An icosphere decimates, never below 8 vertices, never removing the kept vertices.
    const auto ico = test::icosphere(3);
    const std::array<int32_t, 2> keep{0, 5};
    const auto g = stages::build_hierarchy(ico.vertices, ico.triangles, {}, keep, o);
    const auto m0 = stages::compact(g.base.triangles, g.vertex_count).vertices;
    EXPECT_GE(m0.size(), 8u);
    EXPECT_LT(m0.size(), 40u);
    EXPECT_TRUE(std::binary_search(m0.begin(), m0.end(), 0));
    EXPECT_TRUE(std::binary_search(m0.begin(), m0.end(), 5));
    for (const auto& step : g.steps) {
        // Independent sets: no removed vertex is in another's crown of the same step.
        std::vector<int32_t> removed = step.removed;
        std::sort(removed.begin(), removed.end());
        for (const int32_t u : step.crowns)
            EXPECT_FALSE(std::binary_search(removed.begin(), removed.end(), u));
    }
}

TEST(HierarchyTest, isometric_final_objective_lowers_length_distortion_without_flips) {
    const auto image = engine::demo_phantom("bent_bar").image;
    engine::Config area, isometric;
    area.param.method = isometric.param.method = "hierarchy";
    area.hierarchy.final_objective = "area";
    isometric.hierarchy.final_objective = "isometric";
    engine::ObjectRecord a, b;
    stages::run_pipeline(image, 0, area, a);
    stages::run_pipeline(image, 0, isometric, b);
    EXPECT_EQ(a.method, "hierarchy");
    EXPECT_EQ(a.metrics.flips, 0);
    EXPECT_EQ(b.metrics.flips, 0);
    EXPECT_LT(b.metrics.length_distortion, a.metrics.length_distortion);
    EXPECT_LE(b.metrics.area_distortion, 0.1);
    // The report has one entry per level, M last.
    const auto& h = b.hierarchy;
    ASSERT_TRUE(h.ran);
    ASSERT_EQ(h.vertices.size(), static_cast<size_t>(h.levels));
    EXPECT_EQ(h.vertices.back(), b.surface.vertex_count());
    EXPECT_EQ(h.flips.size(), h.vertices.size());
    EXPECT_EQ(h.flips.back(), 0);
    EXPECT_EQ(h.area_distortion.size(), h.vertices.size());
    EXPECT_EQ(h.seconds.size(), h.vertices.size());
    EXPECT_TRUE(std::is_sorted(h.vertices.begin(), h.vertices.end()));
}
