// The star-shaped path on real cells: the 36 segmented nuclei of the Platynereis image in
// ../shared/data (Paper I's use case). Label "slow" (real data; ~5 s on one core).
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "engine/errors.h"
#include "io/image_io.h"
#include "stages/pipeline.h"
#include "stages/sh_fit.h"
#include "stages/starshaped.h"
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
    config.repair.mode = "off";  // the strict behaviour: the 2 nuclei with handles are refused
    int done = 0, radial_flipped = 0;
    // Between the vertices too: the degree-20 expansion against the surface (interpolated along
    // the map) on a dense grid. Fitting at the vertices only (resample = none) diverges there
    // (measured grid RMS up to 2.8e9 voxels on one nucleus, median max error 6.3 voxels).
    const auto grid = stages::fibonacci_sphere(40'000);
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
        const auto truth = stages::interpolate_on_sphere(r.surface.vertices, r.surface.triangles,
                                                         r.sphere, grid);
        const auto fit =
            stages::evaluate_sh_expansion(r.coefficients, r.sh_degree, r.sh_degree, grid);
        double sum = 0.0;
        for (size_t p = 0; p < grid.size(); ++p) sum += std::pow(fit[p] - truth.values[p], 2);
        const double grid_rms = std::sqrt(sum / static_cast<double>(grid.size() / 3));
        EXPECT_LT(grid_rms, 0.5);  // spacing 1; measured median 0.24, max 0.36
    }
    EXPECT_EQ(done, 34);
    // Voxel faces on the nuclei's oblique flanks put planes on the wrong side of the centre:
    // the radial map alone is not a bijection there (all 34 measured), the repair makes it one.
    EXPECT_GT(radial_flipped, 0);
}
