// The fidelity measures on a real object of ../shared/data (skipped without it): a small AAL
// label, 546 vertices for the 441 coefficients per coordinate of the default degree-20 fit,
// where the fit follows the vertices and swings between them.
#include <gtest/gtest.h>

#include "engine/config.h"
#include "io/image_io.h"
#include "stages/pipeline.h"
#include "tests/helpers.h"

using namespace voxsphere;

TEST(MetricsSharedDataTest, small_object_overfits_at_degree_20_and_the_heldback_error_shows_it) {
    const auto path = voxsphere::testing::shared_data("debian-mricron-data/aal.nii.gz");
    if (path.empty()) GTEST_SKIP() << "../shared/data is absent";
    const auto image = io::read_label_image(path);
    engine::ObjectRecord r;
    stages::run_pipeline(image, 109, engine::Config{}, r);  // the defaults
    ASSERT_TRUE(r.failed_stage.empty()) << r.reason;
    EXPECT_EQ(r.surface.vertex_count(), 546);
    ASSERT_EQ(r.sh_degree, 20);
    ASSERT_EQ(r.reconstruction.size(), 3u);  // degrees 5, 10, 20
    const auto& l10 = r.reconstruction[1];
    const auto& l20 = r.reconstruction[2];
    ASSERT_EQ(l20.degree, 20);
    // Measured: degree 10 RMS 0.451 voxels at the vertices, 0.305 at the centroids (the
    // staircase's corners cost more than the faces); degree 20 0.183 and 0.402 (max 0.52 and
    // 1.53): the higher degree is better at the points it was fitted to and worse between them.
    EXPECT_LT(l10.heldback_rms_voxels, l10.rms_voxels);
    EXPECT_GT(l20.heldback_rms_voxels, 1.5 * l20.rms_voxels);
    EXPECT_GT(l20.heldback_rms_voxels, l10.heldback_rms_voxels);
    EXPECT_LT(l20.rms_voxels, l10.rms_voxels);
    EXPECT_GT(l20.heldback_max_voxels, 2.0 * l20.max_voxels);
    EXPECT_GE(r.metrics.stretch_l2, 1.0);
    EXPECT_GE(r.metrics.stretch_linf, r.metrics.stretch_l2);
}
