// The stress set of issue #5: the hierarchy reaches a bijective, area-faithful map of every
// object; harmonic + optimize is the comparison (README table).
#include <gtest/gtest.h>

#include "engine/config.h"
#include "engine/phantoms.h"
#include "stages/pipeline.h"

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
