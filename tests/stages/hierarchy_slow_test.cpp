// The stress set of issue #5: the hierarchy reaches a bijective, area-faithful map of every
// object; harmonic + optimize is the comparison (README table).
#include <gtest/gtest.h>

#include "engine/config.h"
#include "engine/phantoms.h"
#include "io/image_io.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"

using namespace voxsphere;

TEST(HierarchySlowTest, stress_set_reaches_no_flips_and_area_distortion_below_a_tenth) {
    engine::Config hierarchy, automatic;
    hierarchy.param.method = "hierarchy";
    for (const auto& p : engine::stress_phantoms()) {
        SCOPED_TRACE(p.id);
        engine::ObjectRecord h, a;
        stages::run_pipeline(p.image, 0, hierarchy, h);
        EXPECT_EQ(h.metrics.flips, 0);
        EXPECT_LE(h.metrics.area_distortion, 0.1);
        // auto: whichever path it takes, the same bounds.
        stages::run_pipeline(p.image, 0, automatic, a);
        EXPECT_EQ(a.metrics.flips, 0) << a.method_reason;
        EXPECT_LE(a.metrics.area_distortion, 0.1) << a.method_reason;
        std::printf("%-12s hierarchy D_A %.4f D_L %.3f | auto %s D_A %.4f D_L %.3f (%s)\n",
                    p.id.c_str(), h.metrics.area_distortion, h.metrics.length_distortion,
                    a.method.c_str(), a.metrics.area_distortion, a.metrics.length_distortion,
                    a.method_reason.c_str());
    }
}

TEST(HierarchySlowTest, torso_labels_that_defeat_harmonic_plus_optimize) {
    // torsoLabel labels 2 and 9: harmonic + optimize ends at D_A up to 1.7 on its budget (README,
    // issue #4); the hierarchy and auto must reach the bounds.
    const auto path = voxsphere::testing::shared_data("niivue-demo-images/torsoLabel.nii.gz");
    if (path.empty()) GTEST_SKIP() << "../shared/data absent";
    const auto image = io::read_label_image(path);
    engine::Config hierarchy, automatic;
    hierarchy.param.method = "hierarchy";
    for (const int64_t label : {2, 9}) {
        SCOPED_TRACE(label);
        engine::ObjectRecord h, a;
        stages::run_pipeline(image, label, hierarchy, h);
        EXPECT_EQ(h.metrics.flips, 0);
        EXPECT_LE(h.metrics.area_distortion, 0.1);
        stages::run_pipeline(image, label, automatic, a);
        EXPECT_EQ(a.metrics.flips, 0) << a.method_reason;
        EXPECT_LE(a.metrics.area_distortion, 0.1) << a.method_reason;
        std::printf("torso label %lld: V %d hierarchy D_A %.4f D_L %.3f (%d levels) | auto %s "
                    "D_A %.4f (%s)\n",
                    static_cast<long long>(label), h.surface.vertex_count(),
                    h.metrics.area_distortion, h.metrics.length_distortion, h.hierarchy.levels,
                    a.method.c_str(), a.metrics.area_distortion, a.method_reason.c_str());
    }
}
