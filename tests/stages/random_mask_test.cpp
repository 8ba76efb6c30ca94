// Random-mask property test (issue #11): seeded random masks ≤ 16³ through extract → repair
// (off and minimal) → surface → topology → harmonic map; every result is a valid closed genus-0
// surface with a flip-free map and finite numbers (checked independently, random_mask.h), or a
// failure with a stage and a reason. The bigger run is random_mask_slow_test.
#include "tests/stages/random_mask.h"

#include <cstdio>

using voxsphere::testing::run_random_masks;

TEST(RandomMaskTest, every_result_is_a_valid_sphere_map_or_a_reasoned_failure) {
    const auto c = run_random_masks(11, 1500, false);
    std::printf("done %lld, failed %lld:", static_cast<long long>(c.done),
                static_cast<long long>(c.failed));
    for (const auto& [stage, n] : c.failed_stages) std::printf(" %s %lld", stage.c_str(), static_cast<long long>(n));
    std::printf("\n");
    // The family must exercise both outcomes (else it tests nothing): repair off fails the
    // masks with handles and several components' worth of dust, minimal maps most of them.
    EXPECT_GT(c.done, 200);
    EXPECT_GT(c.failed, 50);
    EXPECT_GT(c.failed_stages.count("topology") + c.failed_stages.count("surface"), 0u);
}

TEST(RandomMaskTest, optimized_maps_are_valid_too) {
    const auto c = run_random_masks(12, 40, true);
    EXPECT_GT(c.done, 8);
}
