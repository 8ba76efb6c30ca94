#include "stages/pipeline.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>

#include "engine/errors.h"
#include "engine/phantoms.h"
#include "io/image_io.h"
#include "stages/sh_fit.h"
#include "tests/helpers.h"

using namespace voxsphere;

TEST(PipelineTest, phantoms_have_complete_records) {
    const engine::Config config;
    for (const auto& phantom : engine::demo_phantoms()) {
        SCOPED_TRACE(phantom.id);
        engine::ObjectRecord r;
        stages::run_pipeline(phantom.image, 0, config, r);
        EXPECT_TRUE(r.failed_stage.empty());
        // param.method=auto: Paper III weights where dead-end branches are pre-detected
        // (bent_bar's bend is one, but fails the cheap test convex.min_decades: harmonic).
        const bool branches = phantom.id == "protrusions";
        EXPECT_EQ(r.method, branches ? "convex" : "harmonic") << r.method_reason;
        EXPECT_FALSE(r.method_reason.empty());
        const auto nv = static_cast<size_t>(r.surface.vertex_count());
        EXPECT_EQ(r.sphere.size(), 3 * nv);
        EXPECT_EQ(r.theta.size(), nv);
        EXPECT_EQ(r.sh_degree, 20);
        EXPECT_EQ(r.coefficients.size(), 3u * stages::sh_count(20));
        ASSERT_EQ(r.reconstruction.size(), 3u);
        EXPECT_TRUE(r.latitude_report.converged);
        EXPECT_TRUE(r.longitude_report.converged);
        for (const char* stage : {"extract", "surface", "topology", "poles", "latitude",
                                  "longitude", "metrics", "sh_fit", "reconstruction"})
            EXPECT_TRUE(std::any_of(r.timings.begin(), r.timings.end(),
                                    [&](const auto& t) { return t.stage == stage; }))
                << stage;
        for (size_t i = 0; i < nv; ++i) {
            const double* u = &r.sphere[3 * i];
            ASSERT_NEAR(u[0] * u[0] + u[1] * u[1] + u[2] * u[2], 1.0, 1e-12);
        }
        EXPECT_DOUBLE_EQ(r.extract.voxel_volume,
                         static_cast<double>(std::count(phantom.image.labels.begin(),
                                                        phantom.image.labels.end(), 1)));
    }
}

TEST(PipelineTest, harmonic_map_of_compact_phantoms_is_bijective) {
    engine::Config config;
    config.optimize.enabled = false;  // the harmonic map itself
    for (const char* id : {"ellipsoid", "cube_concavity"}) {
        SCOPED_TRACE(id);
        engine::ObjectRecord r;
        stages::run_pipeline(engine::demo_phantom(id).image, 0, config, r);
        EXPECT_EQ(r.metrics.flips, 0);
        EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
        // Reconstruction at degree 20 follows the surface to within about a voxel
        // (measured 0.47 and 1.05 voxels RMS with the harmonic map).
        EXPECT_LT(r.reconstruction.back().rms_voxels, 1.5);
        EXPECT_LT(std::abs(r.reconstruction.back().volume_rel_error), 0.05);
    }
}

TEST(PipelineTest, elongated_phantom_clusters_and_says_so) {
    // Paper II: the harmonic map packs the protrusions into clusters; the report must show it
    // (auto takes the convex path, whose "before" is the harmonic map), the convex weights and
    // the relaxation after them must open them by at least 10^4 before the optimizer
    // (measured 6.3e-15 -> 7.0e-8), and the optimizer must end without a flip.
    engine::ObjectRecord r;
    stages::run_pipeline(engine::demo_phantom("protrusions").image, 0, engine::Config{}, r);
    EXPECT_EQ(r.method, "convex");
    EXPECT_LT(r.clusters.area_ratio_min_before, 1e-8);
    EXPECT_GE(r.optimize.before.area_ratio_min, 1e4 * r.clusters.area_ratio_min_before);
    EXPECT_EQ(r.optimize.before.flips, 0);
    EXPECT_EQ(r.metrics.flips, 0);
    // the final map (measured D_A 0.045 after 227 optimizer iterations)
    EXPECT_LT(r.metrics.area_distortion, 0.5);
    EXPECT_GT(r.metrics.area_ratio_min, 0.1);
}

TEST(PipelineTest, failures_name_their_stage) {
    engine::Config config;
    config.repair.mode = "off";  // strict: the torus fails in topology
    auto torus = engine::make_binary_image({9, 9, 5}, [](auto x, auto y, auto z) {
        return z == 2 && x >= 2 && x <= 6 && y >= 2 && y <= 6 && !(x == 4 && y == 4);
    });
    engine::ObjectRecord r;
    EXPECT_THROW(stages::run_pipeline(torus, 0, config, r), engine::TopologyError);
    EXPECT_EQ(r.failed_stage, "topology");
    engine::ObjectRecord e;
    EXPECT_THROW(stages::run_pipeline(torus, 9, config, e), engine::InvalidInput);
    EXPECT_EQ(e.failed_stage, "extract");
}

TEST(PipelineTest, real_spharm_pdm_blob) {
    const auto nrrd = voxsphere::testing::shared_data("spharm-pdm-testing/InputImageTestForGen.nrrd");
    if (nrrd.empty()) GTEST_SKIP() << "../shared/data absent";
    engine::ObjectRecord r;
    stages::run_pipeline(io::read_label_image(nrrd), 0, engine::Config{}, r);
    EXPECT_EQ(r.surface.vertex_count(), 12296);
    EXPECT_EQ(r.metrics.flips, 0);
    EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
    std::printf("[ blob     ] D_A %.3f, r_min %.3g, D_L %.3f, rms(L20) %.3f voxels\n",
                r.metrics.area_distortion, r.metrics.area_ratio_min, r.metrics.length_distortion,
                r.reconstruction.back().rms_voxels);
}

TEST(PipelineTest, auto_chooses_by_the_predictors_and_says_why) {
    engine::Config config;
    engine::ObjectRecord star, bar, protrusions;
    config.automatic.starshaped = true;
    stages::run_pipeline(engine::demo_phantom("ellipsoid").image, 0, config, star);
    EXPECT_EQ(star.method, "starshaped");
    EXPECT_NE(star.method_reason.find("star-shaped: kernel of"), std::string::npos);
    config.automatic.starshaped = false;
    stages::run_pipeline(engine::demo_phantom("bar").image, 0, config, bar);
    EXPECT_EQ(bar.method, "harmonic");
    EXPECT_EQ(bar.method_reason.rfind("harmonic min area ratio ", 0), 0u) << bar.method_reason;
    EXPECT_EQ(bar.method_reason.find("pre-detected"), std::string::npos) << bar.method_reason;
    // An area bound no optimized map meets sends the object to the hierarchy, and the better
    // result of the two is kept with the reason.
    config.automatic.area_bound = 1e-6;
    stages::run_pipeline(engine::demo_phantom("protrusions").image, 0, config, protrusions);
    EXPECT_NE(protrusions.method_reason.find("cluster regions pre-detected: convex"),
              std::string::npos);
    EXPECT_NE(protrusions.method_reason.find(": hierarchy"), std::string::npos)
        << protrusions.method_reason;
    EXPECT_TRUE(protrusions.hierarchy.ran);
    EXPECT_EQ(protrusions.metrics.flips, 0);
}

// auto.time_budget: once spent, no candidate after the first starts; the first one's result is
// kept as it is (the same map as param.method=convex) and the reason says what was left out.
TEST(PipelineTest, auto_time_budget_spent_keeps_the_first_candidate_and_says_so) {
    engine::Config config;
    config.descriptors.enabled = false;
    config.automatic.area_bound = 1e-6;    // no candidate meets it: the hierarchy would be next
    config.automatic.time_budget = 1e-9;   // spent by the first candidate
    const auto image = engine::demo_phantom("protrusions").image;
    engine::ObjectRecord bounded, convex;
    stages::run_pipeline(image, 0, config, bounded);
    EXPECT_EQ(bounded.method, "convex");
    EXPECT_NE(bounded.method_reason.find("auto.time_budget (1e-09 s) spent: hierarchy not tried"),
              std::string::npos)
        << bounded.method_reason;
    EXPECT_EQ(bounded.method_reason.find("area finish"), std::string::npos);
    EXPECT_FALSE(bounded.hierarchy.ran);
    EXPECT_EQ(bounded.metrics.flips, 0);
    config.param.method = "convex";
    stages::run_pipeline(image, 0, config, convex);
    EXPECT_EQ(bounded.sphere, convex.sphere);
    EXPECT_EQ(bounded.metrics.area_distortion, convex.metrics.area_distortion);
}

// auto's last step: the best flip-free result still above auto.area_bound continues with the
// area objective alone (auto.finish_iterations) towards optimize.area_bound, and keeps the
// lower D_A with the optimizer's report extended.
TEST(PipelineTest, auto_finishes_a_result_above_the_bound_with_the_area_objective) {
    engine::Config config;
    config.descriptors.enabled = false;
    config.automatic.area_bound = 1e-6;  // no candidate meets it
    config.optimize.area_bound = 0.02;   // the finish's target
    // Every candidate's optimizer cut short, so that each ends above the finish's target (with
    // the defaults the bar's harmonic + optimize result ends at the area objective's own
    // minimum from that start, D_A 0.0153, which the finish cannot lower: measured).
    config.optimize.max_iterations = 15;
    config.optimize.area_bound_iterations = 0;
    const auto image = engine::demo_phantom("bar").image;
    engine::ObjectRecord plain, finished;
    config.automatic.finish_iterations = 0;
    stages::run_pipeline(image, 0, config, plain);
    config.automatic.finish_iterations = 3000;
    stages::run_pipeline(image, 0, config, finished);
    EXPECT_EQ(plain.method_reason.find("area finish"), std::string::npos) << plain.method_reason;
    EXPECT_NE(finished.method_reason.find("area finish: D_A"), std::string::npos)
        << finished.method_reason;
    EXPECT_EQ(finished.metrics.flips, 0);
    EXPECT_LT(finished.metrics.area_distortion, plain.metrics.area_distortion);
    EXPECT_LE(finished.metrics.area_distortion, 0.02);
    EXPECT_GT(finished.optimize.iterations, plain.optimize.iterations);
    EXPECT_NE(finished.optimize.termination.find("auto finish: "), std::string::npos);
    EXPECT_NEAR(finished.optimize.after.area_distortion, finished.metrics.area_distortion, 1e-12);
    std::printf("bar: D_A %.4f -> %.4f with the finish (%d -> %d iterations)\n",
                plain.metrics.area_distortion, finished.metrics.area_distortion,
                plain.optimize.iterations, finished.optimize.iterations);
}

// Selection by need: an ellipsoidal blob of semi-axes 20 × 14 × 9 mm, sampled at 1 mm and at
// 0.6 × 0.6 × 3 mm (few thick slices, as prostate MRI), has a dead-end branch in its distance
// layers, so the pre-detection finds a cluster region, yet its harmonic map is flip-free with
// no cluster: auto takes the cheap path (harmonic + optimize) and the reason says why.
TEST(PipelineTest, auto_maps_a_convex_blob_by_the_cheap_path_despite_a_pre_detected_region) {
    for (const std::array<double, 3> spacing : {std::array<double, 3>{1.0, 1.0, 1.0},
                                                std::array<double, 3>{0.6, 0.6, 3.0}}) {
        SCOPED_TRACE(spacing[2]);
        engine::LabelImage image;
        const auto n = [&](double extent, int axis) {
            return static_cast<int64_t>(extent / spacing[static_cast<size_t>(axis)]);
        };
        image.frame.size = {n(40, 0) + 8, n(40, 1) + 8, n(42, 2) + 6};
        image.frame.spacing = spacing;
        const auto& size = image.frame.size;
        image.labels.assign(static_cast<size_t>(image.frame.voxel_count()), 0);
        for (int64_t z = 0; z < size[2]; ++z)
            for (int64_t y = 0; y < size[1]; ++y)
                for (int64_t x = 0; x < size[0]; ++x) {
                    const double u = (x - 0.5 * static_cast<double>(size[0])) * spacing[0] / 20.0;
                    const double v = (y - 0.5 * static_cast<double>(size[1])) * spacing[1] / 14.0;
                    const double w = (z - 0.5 * static_cast<double>(size[2])) * spacing[2] / 9.0;
                    if (u * u + v * v + w * w <= 1.0)
                        image.labels[static_cast<size_t>(image.frame.linear(x, y, z))] = 1;
                }
        engine::Config config;
        config.descriptors.enabled = false;
        engine::ObjectRecord convex, automatic;
        config.param.method = "convex";
        stages::run_pipeline(image, 0, config, convex);
        ASSERT_GT(convex.clusters.clusters, 0) << "the pre-detection finds no region here";
        config.param.method = "auto";
        stages::run_pipeline(image, 0, config, automatic);
        EXPECT_EQ(automatic.method, "harmonic") << automatic.method_reason;
        EXPECT_EQ(automatic.method_reason.rfind("harmonic min area ratio ", 0), 0u)
            << automatic.method_reason;
        EXPECT_EQ(automatic.method_reason.find("pre-detected"), std::string::npos);
        EXPECT_EQ(automatic.metrics.flips, 0);
        EXPECT_LE(automatic.metrics.area_distortion, config.automatic.area_bound);
        EXPECT_FALSE(automatic.clusters.ran);
        std::printf("[ blob     ] %lld vertices, %d region(s) pre-detected; auto: %s, D_A %.3f "
                    "(convex + optimize: D_A %.3f)\n",
                    static_cast<long long>(automatic.surface.vertex_count()),
                    convex.clusters.clusters, automatic.method_reason.c_str(),
                    automatic.metrics.area_distortion, convex.metrics.area_distortion);
    }
}
