// The star-shaped path on real cells: the 36 segmented nuclei of the Platynereis image in
// ../shared/data (Paper I's use case). Label "slow" (real data; ~5 s on one core).
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "engine/errors.h"
#include "io/image_io.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"

using namespace voxsphere;

TEST(StarshapedSharedDataTest, platynereis_nuclei_are_star_shaped_and_fit_within_a_voxel) {
    const auto path = voxsphere::testing::shared_data(
        "bioimage-notebooks-platynereis/Platynereis_tp7_channel1_rescaled_256x256x103_gt.tif");
    if (path.empty()) GTEST_SKIP() << "../shared/data is absent";
    const auto image = io::read_label_image(path);
    std::set<int32_t> labels(image.labels.begin(), image.labels.end());
    labels.erase(0);
    engine::Config config;
    config.param.method = "starshaped";
    config.optimize.enabled = false;
    int done = 0, radial_flipped = 0;
    for (int32_t label : labels) {
        SCOPED_TRACE(label);
        engine::ObjectRecord r;
        try {
            stages::run_pipeline(image, label, config, r);
        } catch (const engine::TopologyError&) {
            continue;  // not genus 0 (STATS.tsv: 2 of the 36 nuclei)
        }
        ++done;
        EXPECT_TRUE(r.kernel.star_shaped);
        EXPECT_EQ(r.metrics.flips, 0);
        EXPECT_NEAR(r.metrics.spherical_area_sum, 4 * M_PI, 1e-9);
        if (r.kernel.radial_flips > 0) ++radial_flipped;
        ASSERT_FALSE(r.reconstruction.empty());
        EXPECT_LT(r.reconstruction.back().rms_voxels, 1.0);  // measured max 0.86
    }
    EXPECT_EQ(done, 34);
    // Voxel faces on the nuclei's oblique flanks put planes on the wrong side of the centre:
    // the radial map alone is not a bijection there (all 34 measured), the repair makes it one.
    EXPECT_GT(radial_flipped, 0);
}
